"""The Dask engine (apf_experiments.runs.distributed): a distributed run gives the serial run's
records,
byte for byte and in the same order, on a local cluster, on an existing one, and when a worker
dies in the middle; on the shapes and on the LiDAR (its sensor and map travel with the tasks)."""

from __future__ import annotations

from collections.abc import Iterator
import dataclasses
import importlib.util
import logging
import os
from pathlib import Path
import signal
import threading
import time

from distributed import Client, LocalCluster
import pytest

from apf_experiments.reports.benchmark import benchmark_rows, fly_all, fly_all_on_engine
from apf_experiments.runs import distributed as engine_mod
from apf_experiments.runs.backends import run_inprocess
from apf_experiments.runs.distributed import (
    Engine,
    EngineError,
    fly_block_task,
    random_blocks,
    records_of,
    row_blocks,
    run_random,
)
from apf_experiments.runs.suites import Row, rows_of
from apf_experiments.sim.perception import Perception
from apf_experiments.worlds.cache import cached_world
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_planner.core.local_map import MapParams
from quad_sim.core.scenario import paper_suite

ROOT = Path(__file__).resolve().parents[1]


def _experiments():
    spec = importlib.util.spec_from_file_location('experiments_script',
                                                  ROOT / 'scripts' / 'experiments.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module', autouse=True)
def own_world_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """A world cache of this module's own (the workers inherit the variable)."""
    mp = pytest.MonkeyPatch()
    mp.setenv('APF_WORLD_CACHE_DIR', str(tmp_path_factory.mktemp('world_cache')))
    yield
    mp.undo()


@pytest.fixture(scope='module')
def cluster(own_world_cache: None) -> Iterator[Engine]:
    with Engine(workers=2) as engine:
        yield engine


def test_random_suite_json_is_the_serial_one_on_two_local_workers(tmp_path: Path) -> None:
    """experiments.py --workers 2 writes the serial run's JSON, byte for byte (70 worlds: a
    block of 64 and one of 6)."""
    experiments = _experiments()
    common = ['--suite', 'random', '--seed', '2', '--count', '70', '--model', 'point']
    assert experiments.main([*common, '--json', str(tmp_path / 'serial.json')]) == 0
    assert experiments.main([*common, '--workers', '2', '--json', str(tmp_path / 'dask.json'),
                             '--markdown', str(tmp_path / 'dask.md')]) == 0
    serial = (tmp_path / 'serial.json').read_bytes()
    assert serial == (tmp_path / 'dask.json').read_bytes()
    assert serial.count(b'"scenario"') == 70
    assert '70' in (tmp_path / 'dask.md').read_text()  # the worlds came back for the report


def test_small_blocks_come_back_in_order(cluster: Engine) -> None:
    """6-DOF flights in blocks of 3 over both workers: the serial records, in order."""
    worlds = [cached_world(1, k) for k in range(9)]
    serial = run_inprocess(rows_of(worlds), '6dof')
    results = cluster.run(random_blocks(1, 9, '6dof', size=3), 'test')
    runs, finals = records_of(results)
    assert runs == serial.runs
    assert [f.tobytes() for f in finals] == [f.tobytes() for f in serial.final_positions]
    assert [r.index for r in results] == [0, 1, 2]
    assert cluster.stats.flights == 9 and cluster.stats.blocks == 3


def test_results_are_put_in_block_order_whatever_order_they_arrive(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Engine.run orders by block index, not by arrival: blocks that come back last first
    are the serial records in block order."""
    blocks = random_blocks(1, 9, 'point', size=3)
    serial = [fly_block_task(b) for b in blocks]
    monkeypatch.setattr(Engine, '_results', lambda self, bs: iter(serial[::-1]))
    results = Engine().run(blocks, 'test')
    assert [r.index for r in results] == [0, 1, 2]
    assert records_of(results)[0] == records_of(serial)[0]


def test_paper_rows_travel_with_their_tasks(cluster: Engine) -> None:
    rows = rows_of(paper_suite(), 'robust')[:10]
    serial = run_inprocess(rows, 'point')
    runs, _ = records_of(cluster.run(row_blocks(rows, 'point', size=4), 'test'))
    assert runs == serial.runs


def test_gains_reach_the_workers(cluster: Engine) -> None:
    """A block's ApfParams overrides change the flights the same way serially and on a worker."""
    blocks = random_blocks(1, 4, 'point', 'new', apf=[('influence_radius_m', 2.0)], size=2)
    distributed, _ = records_of(cluster.run(blocks, 'test'))
    serial, _ = records_of([fly_block_task(b) for b in blocks])
    default, _ = records_of([fly_block_task(dataclasses.replace(b, apf=())) for b in blocks])
    assert distributed == serial
    assert distributed != default


def test_an_existing_cluster_by_its_address(tmp_path: Path) -> None:
    """--scheduler takes the address the cluster prints (tcp://host:port)."""
    experiments = _experiments()
    common = ['--suite', 'random', '--seed', '3', '--count', '6', '--model', 'point']
    assert experiments.main([*common, '--json', str(tmp_path / 'serial.json')]) == 0
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=':0', silence_logs=logging.ERROR) as local:
        address = local.scheduler_address
        assert address.startswith('tcp://')
        assert experiments.main([*common, '--scheduler', address,
                                 '--json', str(tmp_path / 'remote.json')]) == 0
    assert (tmp_path / 'serial.json').read_bytes() == (tmp_path / 'remote.json').read_bytes()


def test_a_worker_that_dies_has_its_blocks_flown_again(cluster: Engine) -> None:
    # Through the engine's own path (Engine.run): once a worker is busy with a block, it is
    # killed; the blocks it held unfinished are flown again on the other worker, and the run's
    # records are the serial ones, in order.
    blocks = random_blocks(1, 24, '6dof', size=3)
    serial, _ = records_of([fly_block_task(b) for b in blocks])
    client: Client = cluster._client
    pids = client.run(os.getpid)
    done: list[object] = []

    def run() -> None:
        try:
            done.append(cluster.run(blocks, 'kill test'))
        except Exception as exc:  # noqa: BLE001 (said below, in the test's thread)
            done.append(exc)

    runner = threading.Thread(target=run)
    runner.start()
    deadline = time.monotonic() + 120.0
    victim, held = None, 0
    while victim is None and time.monotonic() < deadline and runner.is_alive():
        for address, keys in client.processing().items():
            if keys:
                victim, held = pids[address], len(keys)
                break
        time.sleep(0.01)
    assert victim is not None, 'no worker was ever busy'
    os.kill(victim, signal.SIGKILL)
    runner.join(300.0)
    assert done, 'the run did not finish after the worker died'
    results = done[0]
    assert isinstance(results, list), f'the run failed after the worker died: {results!r}'
    assert [r.index for r in results] == [b.index for b in blocks]
    assert records_of(results)[0] == serial
    # The blocks it held unfinished came back from a live worker.
    others = [r for r in results if not r.worker.endswith(f':{victim}')]
    assert held >= 1 and len(others) >= held


def test_a_worker_with_other_code_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    def foreign(block):
        return dataclasses.replace(fly_block_task(block), fingerprint='0' * 16)

    monkeypatch.setattr(engine_mod, 'fly_block_task', foreign)
    with pytest.raises(EngineError, match='other project code'):
        Engine().run(random_blocks(1, 1, 'point'), 'test')


def test_serial_engine_and_options() -> None:
    with Engine() as engine:
        run, worlds = run_random(engine, 1, 3, 'point', keep_worlds=True)
        assert engine.serial and 'serial' in engine.describe()
    assert [w.name for w in worlds] == [cached_world(1, k).name for k in range(3)]
    assert run.runs == run_inprocess(rows_of(worlds), 'point').runs
    with pytest.raises(ValueError, match='not both'):
        Engine(workers=2, scheduler='tcp://127.0.0.1:8786')
    with pytest.raises(ValueError, match='unknown ApfParams field'):
        fly_block_task(dataclasses.replace(random_blocks(1, 1, 'point')[0],
                                           apf=(('no_such_gain', 1.0),)))


def test_an_unreachable_scheduler_is_a_clear_error() -> None:
    # A short connection timeout: the refusal is the point, not how long the default waits.
    with pytest.raises(EngineError, match='cannot reach the Dask scheduler'):
        with Engine(scheduler='tcp://127.0.0.1:9', connect_timeout_s=2.0):
            pass


def test_the_benchmark_reports_flights_on_the_engine(cluster: Engine) -> None:
    """benchmark_report.py --workers: every method on the paper rows and the worlds, the serial
    records in the serial order, the worlds generated on the workers."""
    paper = paper_suite()
    worlds = [cached_world(1, k) for k in range(3)]
    serial = fly_all(benchmark_rows(paper, worlds), 'point')
    flights, kept = fly_all_on_engine(cluster, paper, 1, 3, 'point')
    assert flights.runs == serial.runs
    assert [w.name for w in kept] == [w.name for w in worlds]
    assert [r.scenario.name for r in flights.rows] == [r.scenario.name for r in serial.rows]


def test_multi_vehicle_rows_fly_in_the_swarm_loop_on_a_worker(cluster: Engine) -> None:
    from quad_sim.core.scenario import swarm_suite

    rows = rows_of(swarm_suite()[:2], 'robust')
    serial = run_inprocess(rows, 'point')
    runs, _ = records_of(cluster.run(row_blocks(rows, 'point', size=1), 'test'))
    assert runs == serial.runs


# --- on the LiDAR ----------------------------------------------------------------------------

LIDAR_LIMIT_S = 6.0
"""Simulated s of the LiDAR flights below (a LiDAR flight costs far more than one on shapes)."""


def _short(rows: list[Row], limit_s: float = LIDAR_LIMIT_S) -> list[Row]:
    return [dataclasses.replace(r, scenario=dataclasses.replace(r.scenario,
                                                                 time_limit_s=limit_s))
            for r in rows]


def test_lidar_suite_json_is_the_serial_one_on_two_local_workers(tmp_path: Path) -> None:
    """experiments.py --perception lidar --workers 2 writes the serial lidar JSON, byte for
    byte (worlds generated on the workers, flown there on the LiDAR and the local map)."""
    experiments = _experiments()
    common = ['--suite', 'random', '--seed', '2', '--count', '3', '--model', 'point',
              '--perception', 'lidar']
    assert experiments.main([*common, '--json', str(tmp_path / 'serial.json')]) == 0
    assert experiments.main([*common, '--workers', '2',
                             '--json', str(tmp_path / 'dask.json')]) == 0
    serial = (tmp_path / 'serial.json').read_bytes()
    assert serial == (tmp_path / 'dask.json').read_bytes()
    assert serial.count(b'"scenario"') == 3 and b'"perception": "lidar"' in serial


def test_lidar_sensor_and_map_reach_the_workers(cluster: Engine) -> None:
    """Blocks of LiDAR flights over both workers with a sensor and a map of their own: the
    serial records, in order, and not those of the default sensor and map (nor the shapes')."""
    rows = _short(rows_of([cached_world(1, k) for k in range(4)]))
    own = Perception('lidar', sensor=LidarSpec(columns=600, range_noise_m=0.1, seed=7),
                     map=MapParams(voxel_m=0.3))
    serial = run_inprocess(rows, '6dof', perception=own)
    results = cluster.run(row_blocks(rows, '6dof', size=1, perception=own), 'test')
    runs, finals = records_of(results)
    assert runs == serial.runs
    assert [f.tobytes() for f in finals] == [f.tobytes() for f in serial.final_positions]
    default, _ = records_of([fly_block_task(b) for b in
                             row_blocks(rows, '6dof', size=4, perception=Perception('lidar'))])
    assert runs != default
    assert runs != run_inprocess(rows, '6dof').runs


def test_multi_vehicle_rows_on_the_lidar_fly_as_in_process() -> None:
    from quad_sim.core.scenario import swarm_suite

    scenario = dataclasses.replace(swarm_suite()[0], time_limit_s=2.0)
    rows = rows_of([scenario], 'robust')[:1]
    lidar = Perception('lidar')
    serial = run_inprocess(rows, 'point', perception=lidar)
    runs, _ = records_of([fly_block_task(b) for b in
                          row_blocks(rows, 'point', perception=lidar)])
    assert serial.perception == 'lidar'
    assert runs == serial.runs
    assert runs != run_inprocess(rows, 'point').runs  # the planner flew on its sensors


def test_the_benchmark_reports_lidar_rows_on_the_engine(cluster: Engine) -> None:
    """benchmark_report.py --workers: its LiDAR rows (--lidar-methods) on the engine are the
    in-process ones, in the same order."""
    paper = [dataclasses.replace(paper_suite()[0], time_limit_s=LIDAR_LIMIT_S)]
    worlds = [cached_world(1, k) for k in range(2)]
    serial = fly_all(benchmark_rows(paper, worlds, ['robust']), '6dof', 'lidar')
    flights, kept = fly_all_on_engine(cluster, paper, 1, 2, '6dof', worlds, ['robust'],
                                      'lidar')
    assert flights.runs == serial.runs and flights.perception == 'lidar'
    assert kept == worlds
    assert {r.method for r in flights.runs} == {'robust'}
    assert len(flights.runs) == len(paper[0].tests) + 2

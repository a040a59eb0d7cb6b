"""The sweep throughput benchmark (issue #15): robust flights per wall second over random worlds
of seed 1 on the 6-DOF model, world generation included, serially and on a local Dask cluster of
two worker processes.

Three keys of ``out/bench.json`` come from one measurement (:func:`measure`, run once per
configuration and shared):

- ``sweep_flights_per_s``: the serial run, as ``scripts/experiments.py --suite random --seed 1
  --count N`` flies it without ``--workers`` (worlds generated in process, then
  ``backends.run_inprocess``);
- ``sweep_flights_per_s_workers2``: the same flights on ``Engine(workers=2)`` (blocks of 64,
  worlds generated on the workers), the cluster's start-up and one warm-up flight per worker
  (numba loading its kernels, which the serial run also does before it is timed) excluded (both
  are in the details);
- ``sweep_workers2_ratio``: the second over the first (target >= 1.8 on two cores).

Each repeat also records the CPU seconds per flight (the serial process's, the workers'
summed), which other jobs on the machine change far less than the wall time: the serial run
flies on one core (its chunks of 8 flights make one numba block), so ``1 / cpu_s_per_flight`` of
the serial run and ``2 / cpu_s_per_flight`` of the two workers are what an idle two-core machine
would give.

The world cache is off (``APF_WORLD_CACHE=0``) while they run, so every world is generated: the
figures include world generation at its full cost. The load average before and after each
measurement is in the details, since other jobs on the machine change these figures most.
"""

from __future__ import annotations

import contextlib
from functools import lru_cache
import io
import os
import time
from typing import Any

from apf_experiments.perf.results import BenchConfig, BenchResult
from apf_experiments.runs.backends import run_inprocess
from apf_experiments.runs.distributed import Engine, run_random
from apf_experiments.runs.suites import generate_worlds, rows_of
from apf_experiments.worlds.cache import ENV_SWITCH

SWEEP_SEED = 1
SWEEP_WORKERS = 2


def _load() -> float:
    return round(os.getloadavg()[0], 2) if hasattr(os, 'getloadavg') else float('nan')


@contextlib.contextmanager
def _no_world_cache() -> Any:
    old = os.environ.get(ENV_SWITCH)
    os.environ[ENV_SWITCH] = '0'
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENV_SWITCH, None)
        else:
            os.environ[ENV_SWITCH] = old


def _serial(count: int) -> dict[str, Any]:
    load = _load()
    c0 = time.process_time()
    t0 = time.perf_counter()
    worlds = generate_worlds(SWEEP_SEED, count)
    t1 = time.perf_counter()
    run = run_inprocess(rows_of(worlds), '6dof')
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {'flights_per_s': count / wall, 'wall_s': wall, 'worlds_s': t1 - t0,
            'cpu_s_per_flight': cpu / count, 'load_before': load, 'load_after': _load(),
            'succeeded': sum(r.succeeded for r in run.runs)}


def _workers(count: int, workers: int) -> dict[str, Any]:
    load = _load()
    t0 = time.perf_counter()
    with Engine(workers=workers) as engine:
        tw = time.perf_counter()
        engine.warm_up()  # load the numba kernels in each worker, as the serial run did
        t1 = time.perf_counter()
        run, _ = run_random(engine, SWEEP_SEED, count, '6dof')
        wall = time.perf_counter() - t1
        stats = engine.stats
    return {'flights_per_s': count / wall, 'wall_s': wall, 'cluster_start_s': tw - t0,
            'warm_up_s': t1 - tw,
            'worker_generate_s': stats.generate_s, 'worker_fly_s': stats.fly_s,
            'cpu_s_per_flight': stats.cpu_s / count,
            'blocks': stats.blocks, 'load_before': load, 'load_after': _load(),
            'succeeded': sum(r.succeeded for r in run.runs)}


@lru_cache(maxsize=4)
def measure(cfg: BenchConfig) -> dict[str, Any]:
    """Serial and two-worker repeats, alternating (so a change of load hits both alike)."""
    count = cfg.sweep_count
    with _no_world_cache(), contextlib.redirect_stderr(io.StringIO()):
        run_inprocess(rows_of(generate_worlds(SWEEP_SEED, 2)), '6dof')  # compile / load caches
        serial, parallel = [], []
        for _ in range(cfg.sweep_repeats):
            serial.append(_serial(count))
            parallel.append(_workers(count, SWEEP_WORKERS))
    best_serial = max(serial, key=lambda m: m['flights_per_s'])
    best_parallel = max(parallel, key=lambda m: m['flights_per_s'])
    return {'count': count, 'seed': SWEEP_SEED, 'method': 'robust', 'model': '6dof',
            'workers': SWEEP_WORKERS, 'serial': serial, 'parallel': parallel,
            'best_serial': best_serial['flights_per_s'],
            'best_parallel': best_parallel['flights_per_s']}


def bench_sweep_serial(cfg: BenchConfig) -> BenchResult:
    m = measure(cfg)
    return BenchResult(m['best_serial'], 'flights / wall s (serial, worlds generated)',
                       {'repeats': m['serial'], 'count': m['count']})


def bench_sweep_workers2(cfg: BenchConfig) -> BenchResult:
    m = measure(cfg)
    return BenchResult(m['best_parallel'], 'flights / wall s (2 Dask workers, worlds generated)',
                       {'repeats': m['parallel'], 'count': m['count']})


def bench_sweep_ratio(cfg: BenchConfig) -> BenchResult:
    m = measure(cfg)
    return BenchResult(m['best_parallel'] / m['best_serial'], '2 workers / serial',
                       {'serial': m['best_serial'], 'workers2': m['best_parallel']})

"""How the rows of an experiment are flown: in process (the numba closed loop of
``apf_experiments.sim.runner``, on all cores) or through the three-node ROS graph
(``scripts/launch.py`` per flight, a few graphs at a time on distinct domain ids).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import importlib.util
import itertools
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
from typing import Any

import numba
import numpy as np

from apf_experiments.runs.progress_bar import ProgressBar
from apf_experiments.runs.record import ERROR, RunRecord, VehicleRun, finite_or_none
from apf_experiments.runs.suites import Row, UsageError
from apf_experiments.sim.perception import Perception, fly_batch_lidar
from apf_experiments.sim.runner import FlightResult, FlightSetup, Model, fly, fly_batch
from apf_experiments.sim.swarm_runner import SwarmResult, fly_swarm
from apf_msgs_py.launching import DomainLease
from apf_planner.core.fields import Method

BACKENDS = ('inprocess', 'ros')
ROS_DOMAIN_IDS = tuple(range(60, 100))
"""Domain ids the ROS backend gives its graphs, one fresh id per flight (cycled)."""
ROS_STARTUP_ALLOWANCE_S = 60.0
"""Wall time allowed for a graph to start and stop, on top of the flight's own allowance."""
ROS_MIN_REAL_TIME_FACTOR = 0.25
"""Slowest simulated-s per wall-s a lockstep graph may run at before a flight is abandoned."""
FLIGHTS_PER_THREAD = 4
"""Default flights per numba thread per ``fly_batch`` call of :func:`run_inprocess`."""
RECORD_EVERY_S = 0.02
"""Trajectory sample period of :func:`recorded_flight`, s."""


@dataclass
class ModelRun:
    """The runs of one model on one backend, with what they cost."""

    backend: str
    model: str
    runs: list[RunRecord]
    wall_s: float
    final_positions: list[np.ndarray | None]
    """Where each flight ended (None after an ERROR), in the order of ``runs``."""
    perception: str = 'truth'
    """What the planner flew on (``truth`` or ``lidar``)."""


# --- in process ------------------------------------------------------------------------------

def run_inprocess(rows: Sequence[Row], model: str, chunk: int | None = None,
                  perception: Perception | None = None) -> ModelRun:
    """All rows with ``fly_batch`` (numba ``prange`` over the flights, all cores), in chunks of
    ``chunk`` flights (default ``FLIGHTS_PER_THREAD`` per thread) so the progress bar moves.
    Larger chunks balance the threads better when flight lengths differ (``prange`` splits a
    chunk evenly by count). Multi-vehicle rows (tests with ``vehicles``) are flown by
    :func:`run_swarm_inprocess`; the runs keep the rows' order. With ``perception`` ``lidar``
    the flights fly on the simulated LiDAR and the local map (``fly_batch_lidar``, and each
    vehicle of a multi-vehicle test on its own)."""
    perception = perception or Perception()
    lidar = perception.mode == 'lidar'
    if any(r.test.is_swarm for r in rows):
        return _run_mixed(rows, model, chunk, perception)
    setup = FlightSetup(model=Model(model), record_every_s=0.0)
    chunk = chunk or FLIGHTS_PER_THREAD * numba.get_num_threads()
    bar = ProgressBar(len(rows), f'in-process {model:5s}{" lidar" if lidar else ""}')
    runs: list[RunRecord] = []
    finals: list[np.ndarray | None] = []
    for lo in range(0, len(rows), chunk):
        part = rows[lo:lo + chunk]
        records, positions = fly_rows(part, setup, perception)
        runs.extend(records)
        finals.extend(positions)
        bar.advance(len(part), f'{part[-1].scenario.name}')
    return ModelRun('inprocess', model, runs, bar.close(), finals, perception.mode)


def fly_rows(rows: Sequence[Row], setup: FlightSetup, perception: Perception | None = None
             ) -> tuple[list[RunRecord], list[np.ndarray | None]]:
    """The run records and final positions of ``rows`` flown in one ``fly_batch`` call (or
    ``fly_batch_lidar`` with ``perception`` ``lidar``) with ``setup``'s model, gains and rates
    (each row's own method, time limit and ground). A flight's result does not depend on the
    flights beside it, so any split of the rows into calls gives the same records."""
    lidar = perception is not None and perception.mode == 'lidar'
    batch = fly_batch_lidar if lidar else fly_batch
    extra: dict[str, Any] = {'perception': perception} if lidar else {}
    results = batch(
        np.array([r.test.start for r in rows]), np.array([r.test.goal for r in rows]),
        [r.scenario.obstacles for r in rows], setup,
        methods=[Method.parse(r.method) for r in rows],
        time_limits_s=[r.scenario.time_limit_s for r in rows],
        grounds_z_m=[r.scenario.ground_z_m for r in rows], **extra)
    runs: list[RunRecord] = []
    finals: list[np.ndarray | None] = []
    for row, res in zip(rows, results, strict=True):
        runs.append(row.record(
            reached=res.reached, outcome=res.outcome.value,
            time_to_goal_s=res.time_to_goal_s, final_distance_m=res.final_distance_m,
            path_length_m=res.path_length_m, min_clearance_m=res.min_clearance_m,
            collided=res.collided, escape_plans=res.escape_plans,
            final_position=res.final_position, ground_impact_m_s=res.ground_impact_m_s))
        finals.append(res.final_position)
    return runs, finals


def _run_mixed(rows: Sequence[Row], model: str, chunk: int | None,
               perception: Perception) -> ModelRun:
    """:func:`run_inprocess` of single- and multi-vehicle rows together, in the rows' order."""
    single = [k for k, r in enumerate(rows) if not r.test.is_swarm]
    multi = [k for k, r in enumerate(rows) if r.test.is_swarm]
    parts = []
    if single:
        parts.append((single, run_inprocess([rows[k] for k in single], model, chunk,
                                            perception)))
    parts.append((multi, run_swarm_inprocess([rows[k] for k in multi], model,
                                             perception=perception)))
    runs: list[RunRecord | None] = [None] * len(rows)
    finals: list[np.ndarray | None] = [None] * len(rows)
    for index, part in parts:
        for k, run, final in zip(index, part.runs, part.final_positions, strict=True):
            runs[k] = run
            finals[k] = final
    return ModelRun('inprocess', model, [r for r in runs if r is not None],
                    sum(part.wall_s for _, part in parts), finals, perception.mode)


def swarm_record(row: Row, res: SwarmResult) -> RunRecord:
    """The run record of a multi-vehicle flight of ``row`` (:mod:`apf_experiments.runs.record`)."""
    impacts = [v.ground_impact_m_s for v in res.vehicles if v.ground_impact_m_s is not None]
    return row.record(
        reached=res.reached, outcome=res.outcome.value, time_to_goal_s=res.time_to_goal_s,
        final_distance_m=res.final_distance_m, path_length_m=res.path_length_m,
        min_clearance_m=res.min_clearance_m, collided=res.collided,
        escape_plans=res.escape_plans, final_position=res.vehicles[0].final_position,
        ground_impact_m_s=max(impacts) if impacts else None,
        min_separation_m=res.min_separation_m, agent_collided=res.agent_collided,
        per_vehicle=[VehicleRun(reached=v.reached, outcome=v.outcome.value,
                                time_to_goal_s=v.time_to_goal_s,
                                path_length_m=v.path_length_m,
                                min_clearance_m=finite_or_none(v.min_clearance_m))
                     for v in res.vehicles])


def swarm_flight(row: Row, model: str = '6dof', record_every_s: float = 0.0,
                 perception: Perception | None = None) -> SwarmResult:
    """The multi-vehicle flight of ``row`` in process (its method, time limit and ground), on
    ``perception`` (default: the true shapes)."""
    setup = FlightSetup(method=Method.parse(row.method), model=Model(model),
                        time_limit_s=row.scenario.time_limit_s, record_every_s=record_every_s,
                        ground_z_m=row.scenario.ground_z_m)
    tasks = row.test.tasks
    return fly_swarm([t.start for t in tasks], [t.goal for t in tasks], row.scenario.obstacles,
                     setup, perception)


def run_swarm_inprocess(rows: Sequence[Row], model: str, threads: int | None = None,
                        perception: Perception | None = None) -> ModelRun:
    """Multi-vehicle rows, each in one closed loop (:func:`fly_swarm`), ``threads`` at a time
    (default: numba's thread count; the kernel releases the GIL), on ``perception`` (default:
    the true shapes)."""
    perception = perception or Perception()
    bar = ProgressBar(len(rows), f'swarm {model:5s}{" lidar" if perception.lidar else "   "}')
    lock = threading.Lock()

    def one(row: Row) -> SwarmResult:
        res = swarm_flight(row, model, perception=perception)
        with lock:
            bar.advance(1, f'{row.scenario.name}: {res.outcome.value}')
        return res

    with ThreadPoolExecutor(max_workers=threads or numba.get_num_threads()) as pool:
        results = list(pool.map(one, rows))
    runs = [swarm_record(row, res) for row, res in zip(rows, results, strict=True)]
    return ModelRun('inprocess', model, runs, bar.close(),
                    [res.vehicles[0].final_position for res in results], perception.mode)


def trajectories(rows: Sequence[Row]) -> list[np.ndarray]:
    """6-DOF trajectories ``(K, 7)`` of every row (``fly`` records them, ``fly_batch`` not)."""
    bar = ProgressBar(len(rows), 'trajectories  ')
    out = []
    for row in rows:
        setup = FlightSetup(method=Method.parse(row.method),
                            time_limit_s=row.scenario.time_limit_s,
                            ground_z_m=row.scenario.ground_z_m)
        out.append(fly(row.test.start, row.test.goal, row.scenario.obstacles, setup).trajectory)
        bar.advance(1, row.scenario.name)
    bar.close()
    return out


def recorded_flight(row: Row, model: str) -> FlightResult:
    """The flight of ``row`` with its trajectory sampled every ``RECORD_EVERY_S``."""
    setup = FlightSetup(method=Method.parse(row.method), model=Model(model),
                        time_limit_s=row.scenario.time_limit_s, record_every_s=RECORD_EVERY_S,
                        ground_z_m=row.scenario.ground_z_m)
    return fly(row.test.start, row.test.goal, row.scenario.obstacles, setup)


# --- ROS graph -------------------------------------------------------------------------------

def check_ros_environment() -> None:
    """UsageError unless rclpy and the project's nodes can be imported."""
    for module in ('rclpy', 'apf_msgs_py', 'quad_sim.node'):
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            raise UsageError(f'--backend ros: cannot import {module}; run through the project\'s '
                             'environment: scripts/ros_env.sh python scripts/experiments.py ...')


class DomainIds:
    """Leases domain ids (``apf_msgs_py.launching.DomainLease``) trying them in turn from a
    moving start (thread-safe), so back-to-back graphs never share one and no other process on
    this machine that leases (the topic tests, the graph benchmarks) uses one at the same time."""

    def __init__(self, ids: Sequence[int]):
        self._ids = tuple(ids)
        self._starts = itertools.count()
        self._lock = threading.Lock()

    def lease(self) -> DomainLease:
        with self._lock:
            start = next(self._starts) % len(self._ids)
        return DomainLease(self._ids, start=start)


def ros_flight(launch_script: Path, row: Row, out_dir: Path, domain_id: int,
               perception: str = 'truth') -> tuple[dict[str, Any] | None, str]:
    """One flight through ``launch_script`` (``scripts/launch.py``, with ``--perception``);
    ``(its summary.json or None, the problem)``."""
    if row.scenario.source is None:
        return None, 'scenario has no file to hand to the simulator'
    limit_s = row.scenario.time_limit_s
    cmd = [sys.executable, str(launch_script), '--scenario', str(row.scenario.source),
           '--test-id', str(row.test.id), '--method', row.method, '--fast',
           '--goal', *(repr(float(v)) for v in row.test.goal), '--exit-on-reached',
           '--time-limit', repr(float(limit_s)), '--out', str(out_dir),
           '--domain-id', str(domain_id),
           *(['--perception', perception] if perception != 'truth' else [])]
    wall_limit_s = ROS_STARTUP_ALLOWANCE_S + limit_s / ROS_MIN_REAL_TIME_FACTOR
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / 'launch.log', 'w', encoding='utf-8') as log:
        # A session of its own, so a flight over its wall allowance is stopped with its nodes.
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            rc = proc.wait(timeout=wall_limit_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            return None, f'no result within {wall_limit_s:g} wall s'
    summary_path = out_dir / 'summary.json'
    if rc not in (0, 1) or not summary_path.is_file():
        return None, f'launch.py exit code {rc} (log: {out_dir / "launch.log"})'
    summary: dict[str, Any] = json.loads(summary_path.read_text(encoding='utf-8'))
    return summary, ''


def run_ros(rows: Sequence[Row], jobs: int, out_root: Path, launch_script: Path,
            domain_ids: Sequence[int] = ROS_DOMAIN_IDS,
            perception: str = 'truth') -> tuple[ModelRun, list[str]]:
    """Every row through the three-node graph of ``launch_script``, ``jobs`` graphs at a time,
    each on a domain id of ``domain_ids`` leased for the flight; a flight whose graph fails is
    retried once on a fresh domain id. Returns the runs and one line per flight that could not
    run (its record's outcome is ``ERROR``)."""
    ids = DomainIds(domain_ids)
    bar = ProgressBar(len(rows), 'ros graph 6dof')
    problems: list[str] = []

    def one(index: int) -> tuple[RunRecord, np.ndarray | None]:
        row = rows[index]
        folder = out_root / f'{index:03d}_{row.scenario.name}_test{row.test.id}'
        summary, problem = None, ''
        for attempt in range(2):
            lease = ids.lease()
            try:
                summary, problem = ros_flight(launch_script, row,
                                              folder / f'attempt{attempt + 1}', lease.domain_id,
                                              perception)
            finally:
                lease.release()
            if summary is not None:
                break
        if summary is None:
            problems.append(f'{row.scenario.name} test {row.test.id}: {problem}')
            bar.advance(1, f'{row.scenario.name} test {row.test.id}: {ERROR}')
            return row.record(reached=False, outcome=ERROR, time_to_goal_s=None,
                              final_distance_m=None, path_length_m=0.0,
                              min_clearance_m=math.nan, collided=False), None
        final = summary.get('final_position')
        bar.advance(1, f'{row.scenario.name} test {row.test.id}: {summary["outcome"]}')
        return row.record(
            reached=summary['reached'], outcome=summary['outcome'],
            time_to_goal_s=summary['time_to_goal_s'],
            final_distance_m=summary['final_distance_m'], path_length_m=summary['path_length_m'],
            min_clearance_m=summary['min_clearance_m'], collided=summary['collided'],
            escape_plans=summary.get('escape_plans'), final_position=final,
            ground_impact_m_s=summary.get('ground_impact_m_s'),
        ), None if final is None else np.asarray(final, dtype=np.float64)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(one, range(len(rows))))
    wall = bar.close()
    return ModelRun('ros', '6dof', [r for r, _ in results], wall,
                    [f for _, f in results], perception), problems

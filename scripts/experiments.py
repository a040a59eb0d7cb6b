#!/usr/bin/env python3
"""Fly the paper's experiments (Tables I-VIII), random worlds or scenario files.

Every test of every scenario is flown once, in-process (the numba closed loop of
``apf_experiments.core.runner``, on all cores) or through the three-node ROS graph
(``scripts/launch.py`` per flight, at most ``--jobs`` graphs at a time on distinct domain ids). The
results go to a JSON file, a Markdown report that sets them against the paper's "reach goal"
column, and figures.

``--suite random --seed S --count N`` flies worlds 0 .. N-1 of the seeded generator
(``apf_experiments.core.worlds``: clutter, symmetric starts, gaps, U-walls, goals near obstacles
and obstacles crossing the path, each with a collision-free path checked when it is generated),
each with the generated scenario's method (``robust``) unless ``--method`` says otherwise. Its
report groups the runs by world category and lists every failure; its figures are top views of
failed flights. ``scripts/benchmark_report.py`` flies every method on both suites for
``docs/benchmark.md``.

Examples::

    python scripts/experiments.py --suite paper --json out/paper.json
    python scripts/experiments.py --suite paper --model both --markdown docs/paper-results.md \\
        --plots docs/figures
    scripts/ros_env.sh python scripts/experiments.py --suite paper --backend ros \\
        --json out/paper-ros.json
    python scripts/experiments.py --scenario my_world.yaml --method new --json out/mine.json
    python scripts/experiments.py --suite random --seed 1 --count 1000 --method new \
        --json out/random-new.json --markdown out/random-new.md

The JSON holds one model's runs::

    {"suite": str, "backend": str, "model": str,
     "runs": [{"scenario": str, "test": int, "method": str, "start": [x, y, z],
               "goal": [x, y, z], "paper_reached": bool or null, "reached": bool,
               "outcome": str, "time_to_goal_s": float or null, "final_distance_m": float,
               "path_length_m": float, "min_clearance_m": float, "collided": bool}]}

``outcome`` is an ``apf_msgs_py.core.progress.Outcome`` value (REACHED, STUCK, COLLIDED,
TIMEOUT), or ERROR when a ROS graph could not fly the test. ``min_clearance_m`` is null only in a
world without obstacles (where it is infinite), and ``final_distance_m`` only after an ERROR.

The random suite adds ``"seed": int, "count": int`` after ``runs`` at the top level, and to each
run, after the keys above, the world's tags and what the flight left behind::

    "index": int, "category": str, "density": float, "moving": bool,
    "escape_plans": int or null, "final_position": [x, y, z] or null

(``density`` is the fraction of the world volume inside obstacles; ``escape_plans`` counts the
robust method's grid searches, 0 for the other methods, null when the ROS graph does not say).

Exit code: 0 when every flight ran (whatever its outcome), 1 when a ROS flight could not run, 2 on
a usage or scenario error.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
import importlib.util
import itertools
import json
import math
import os
from pathlib import Path
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, TextIO

import numpy as np

SUITES = ('paper', 'random')
BACKENDS = ('inprocess', 'ros')
MODELS = ('6dof', 'point', 'both')
LAUNCH_SCRIPT = Path(__file__).resolve().parent / 'launch.py'
ROS_DOMAIN_IDS = tuple(range(60, 100))
"""Domain ids the ROS backend gives its graphs, one fresh id per flight (cycled)."""
ROS_STARTUP_ALLOWANCE_S = 60.0
"""Wall time allowed for a graph to start and stop, on top of the flight's own allowance."""
ROS_MIN_REAL_TIME_FACTOR = 0.25
"""Slowest simulated-s per wall-s a lockstep graph may run at before a flight is abandoned."""
SYMMETRY_TOLERANCE_M = 1e-3
"""A flight that ends this close to the start-goal line never left it."""
LATE_CLOCK_S = 0.2
"""A median time-to-goal lag (s) of the other backend above which the report explains it."""
SADDLE_PROBE_M = 0.01
"""Offset across the start-goal line at which a stationary point is probed (saddle or minimum)."""

# Line colours of the paper's Tables I-VIII, by test id (the tables print them beside each row).
PAPER_COLOURS: dict[str, tuple[str, ...]] = {
    'table_i': ('Green', 'Blue', 'Red', 'Purple', 'Cyan', 'Yellow'),
    'table_ii': ('Red', 'Yellow', 'Blue', 'Green', 'Purple', 'Cyan'),
    'table_iii': ('Green', 'Purple', 'Blue', 'Yellow', 'Red', 'Cyan'),
    'table_iv': ('Red', 'Yellow', 'Blue', 'Green', 'Purple', 'Cyan'),
    'table_v': ('Green', 'Purple', 'Blue', 'Yellow', 'Red', 'Cyan'),
    'table_vi': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
    'table_vii': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
    'table_viii': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
}
PAPER_FIGURES = {
    'table_i': 13, 'table_ii': 14, 'table_iii': 15, 'table_iv': 16,
    'table_v': 17, 'table_vi': 18, 'table_vii': 19, 'table_viii': 20,
}
# Printed colour names as matplotlib colours that read on white (pure yellow and cyan do not).
PLOT_COLOURS = {
    'Green': '#2ca02c', 'Blue': '#1f5fd0', 'Red': '#d62728', 'Purple': '#8e44ad',
    'Cyan': '#17becf', 'Yellow': '#e0b000',
}
FALLBACK_COLOURS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b',
                    '#e377c2', '#7f7f7f', '#bcbd22', '#17becf')
METHOD_TITLES = {
    'khatib': 'Khatib', 'virtual': 'virtual force', 'virtual_printed': 'virtual force (printed)',
    'new': 'New APF', 'robust': 'robust',
}

ERRATA = (
    'Eqs 20-21 and 25-27 drop the minus of eq 19: the velocity command is the negative gradient '
    '`v = sat(-grad U)`, saturated to `v_max` with its direction kept.',
    'Eqs 32-33 are not the gradient of eq 28 (wrong sign, a factor `1/rho` missing): Khatib\'s '
    'repulsive velocity is `+k_r (1/rho - 1/r_O) / rho^2 * n`.',
    'Eqs 39-42 print a sign that pulls toward the obstacle. The default `virtual` method is '
    'the gradient of eq 38 (`+k_v / rho^2 * n`, extra repulsion); the printed sign is kept only '
    'as the explicit option `virtual_printed`.',
    'Eq 43 has a stray leading minus and an unsquared bracket; New APF is Ge & Cui\'s '
    'goal-distance-weighted repulsion with n = 2: '
    '`U_rep = 1/2 k_r (1/rho - 1/r_O)^2 rho_G^2`.',
    'Eqs 47-48 write `k_v` for `k_r` and put the goal-pull term in the `rho > r_O` branch, where '
    'the potential is zero: the velocity is `+k_r (1/rho - 1/r_O) rho_G^2 / rho^2 * n - k_r '
    '(1/rho - 1/r_O)^2 (p - g)` inside `r_O` and zero outside.',
    'Eqs 1-3 and 7-9 are garbled (Euler rates vs body rates): the simulator uses the standard '
    'rigid-body equations of Corke\'s quadrotor.',
    'Eqs 13-14 and 36-37 swap roll and pitch and add a velocity to a torque, eq 16 has no gravity '
    'feed-forward, eq 17 must map to squared rotor speeds: the controller is a physically '
    'consistent cascade (velocity -> acceleration -> tilt -> attitude PD, altitude PD with '
    'gravity feed-forward over `cos(phi) cos(theta)`, mixer to squared rotor speeds).',
)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


class UsageError(Exception):
    """A problem with the arguments or a scenario file (exit code 2)."""


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    from quad_sim.core.scenario import METHODS

    parser = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0],
        epilog='Exit code: 0 all flights ran, 1 a ROS flight could not run, 2 usage error.')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--suite', choices=SUITES,
                        help='a built-in suite: paper (Tables I-VIII, the default) or random')
    source.add_argument('--scenario', action='append', type=Path, metavar='FILE',
                        help='a scenario YAML file (repeatable)')
    parser.add_argument('--seed', type=int, help='random suite: generator seed')
    parser.add_argument('--count', type=int, help='random suite: number of worlds')
    parser.add_argument('--backend', choices=BACKENDS, default='inprocess',
                        help='inprocess (numba closed loop, default) or ros (three-node graph)')
    parser.add_argument('--model', choices=MODELS, default='6dof',
                        help='vehicle model: 6dof (default), point, or both (report only)')
    parser.add_argument('--method', choices=METHODS,
                        help='planner method for every test (default: each file\'s own)')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the runs as JSON')
    parser.add_argument('--markdown', type=Path, metavar='FILE',
                        help='write the Markdown report (agreement with the paper, reasons)')
    parser.add_argument('--plots', type=Path, metavar='DIR',
                        help='write figures (trajectories per scenario, 6-DOF in-process; with '
                             'the paper suite also potential and velocity-field figures)')
    parser.add_argument('--compare-json', type=Path, metavar='FILE',
                        help='runs JSON of another backend to set against the 6-DOF runs in '
                             'the report (e.g. a --backend ros run)')
    parser.add_argument('--jobs', type=int, default=2,
                        help='ros backend: graphs flown at the same time (default 2, at most 4)')
    parser.add_argument('--ros-out', type=Path, metavar='DIR',
                        help='ros backend: keep each flight\'s summary and node logs here '
                             '(default: a temporary folder, kept only if a flight fails)')
    args = parser.parse_args(argv)
    if args.suite is None and not args.scenario:
        args.suite = 'paper'
    if args.suite != 'random' and (args.seed is not None or args.count is not None):
        parser.error('--seed and --count go with --suite random')
    if args.suite == 'random':
        if args.seed is None or args.count is None:
            parser.error('--suite random needs --seed S and --count N')
        if args.seed < 0:
            parser.error(f'--seed must be >= 0, got {args.seed}')
        if args.count < 1:
            parser.error(f'--count must be >= 1, got {args.count}')
    if not 1 <= args.jobs <= 4:
        parser.error(f'--jobs must lie in [1, 4], got {args.jobs}')
    if args.backend == 'ros' and args.model != '6dof':
        parser.error('--backend ros flies the 6-DOF simulator only: use --model 6dof')
    if args.backend == 'ros' and args.plots is not None:
        parser.error('--plots needs trajectories from --backend inprocess')
    if args.model == 'both' and args.json is not None:
        parser.error('--json holds one model\'s runs: use --model 6dof or --model point')
    if args.compare_json is not None and args.markdown is None:
        parser.error('--compare-json only feeds the --markdown report')
    return args


def command_line(argv: Sequence[str] | None) -> str:
    """The command as typed, for the report (paths relative to the working directory)."""
    words = list(sys.argv[1:] if argv is None else argv)
    return 'python scripts/experiments.py ' + ' '.join(shlex.quote(w) for w in words)


# --------------------------------------------------------------------------------------------
# What to fly
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Row:
    """One flight to make: a test of a scenario with the method it is flown with."""

    scenario: Any  # quad_sim.core.scenario.Scenario
    test: Any  # quad_sim.core.scenario.ScenarioTest
    method: str

    @property
    def colour(self) -> str | None:
        """The paper's line colour of this test, if it is one of the paper's tables."""
        colours = PAPER_COLOURS.get(self.scenario.name)
        if colours is None or not 1 <= self.test.id <= len(colours):
            return None
        return colours[self.test.id - 1]


def load_rows(args: argparse.Namespace) -> tuple[str, list[Any], list[Row]]:
    """``(suite name, scenarios, rows)``; raises UsageError for unreadable or invalid files."""
    from quad_sim.core.scenario import load_scenario, paper_suite

    if args.suite == 'random':
        suite, scenarios = 'random', generate_worlds(args.seed, args.count)
    elif args.suite == 'paper':
        suite, scenarios = 'paper', paper_suite()
    else:
        suite, scenarios = 'custom', []
        for path in args.scenario:
            try:
                scenarios.append(load_scenario(path))
            except (OSError, ValueError) as exc:
                raise UsageError(str(exc)) from exc
    rows = [Row(s, t, args.method or s.method) for s in scenarios for t in s.tests]
    return suite, scenarios, rows


def generate_worlds(seed: int, count: int) -> list[Any]:
    """Worlds ``0 .. count - 1`` of the random generator, with a progress bar."""
    from apf_experiments.core.worlds import random_world

    bar = ProgressBar(count, 'random worlds ')
    worlds = []
    for k in range(count):
        worlds.append(random_world(seed, k))
        bar.advance(1, worlds[-1].tags['category'])
    bar.close()
    return worlds


def write_world_files(scenarios: Sequence[Any], folder: Path) -> list[Any]:
    """Each scenario as ``folder/<name>.yaml``, read back (so each has a ``source`` file)."""
    from quad_sim.core.scenario import load_scenario, scenario_to_yaml

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for scenario in scenarios:
        path = folder / f'{scenario.name}.yaml'
        path.write_text(scenario_to_yaml(scenario), encoding='utf-8')
        out.append(load_scenario(path))
    return out


def is_random_world(scenario: Any) -> bool:
    """Whether ``scenario`` came from the random world generator (its tags say so)."""
    return scenario.tags.get('generator') == 'random'


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class ProgressBar:
    """A one-line text bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None, width: int = 30):
        self.total = max(total, 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.done = 0
        self.t0 = time.monotonic()
        self.tty = self.stream.isatty()
        self._last_tenth = -1
        self._lock = threading.Lock()
        self._draw('')

    def advance(self, n: int = 1, note: str = '') -> None:
        with self._lock:
            self.done = min(self.total, self.done + n)
            self._draw(note)

    def close(self) -> float:
        """End the line; returns the elapsed wall time, s."""
        elapsed = time.monotonic() - self.t0
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
        return elapsed

    def _draw(self, note: str) -> None:
        filled = int(self.width * self.done / self.total)
        bar = '#' * filled + '-' * (self.width - filled)
        line = (f'{self.label} [{bar}] {self.done}/{self.total} '
                f'{time.monotonic() - self.t0:6.1f} s {note}')
        if self.tty:
            self.stream.write('\r' + line[:150].ljust(150))
        else:
            tenth = 10 * self.done // self.total
            if tenth == self._last_tenth and self.done != self.total:
                return
            self._last_tenth = tenth
            self.stream.write(line + '\n')
        self.stream.flush()


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def run_record(row: Row, *, reached: bool, outcome: str, time_to_goal_s: float | None,
               final_distance_m: float | None, path_length_m: float, min_clearance_m: float,
               collided: bool, escape_plans: int | None = None,
               final_position: Sequence[float] | None = None) -> dict[str, Any]:
    """One entry of the JSON ``runs`` list (the schema of the module docstring, in its order);
    a random world's run also gets its tags, ``escape_plans`` and ``final_position``."""
    record = {
        'scenario': row.scenario.name,
        'test': int(row.test.id),
        'method': row.method,
        'start': [float(v) for v in row.test.start],
        'goal': [float(v) for v in row.test.goal],
        'paper_reached': row.test.paper_reached,
        'reached': bool(reached),
        'outcome': str(outcome),
        'time_to_goal_s': _finite_or_none(time_to_goal_s),
        'final_distance_m': _finite_or_none(final_distance_m),
        'path_length_m': float(path_length_m),
        'min_clearance_m': _finite_or_none(min_clearance_m),
        'collided': bool(collided),
    }
    if is_random_world(row.scenario):
        tags = row.scenario.tags
        record.update({
            'index': int(tags['index']),
            'category': str(tags['category']),
            'density': float(tags['density']),
            'moving': bool(tags['moving']),
            'escape_plans': None if escape_plans is None else int(escape_plans),
            'final_position': None if final_position is None else [float(v)
                                                                   for v in final_position],
        })
    return record


@dataclass
class ModelRun:
    """The runs of one model on one backend, with what they cost."""

    backend: str
    model: str
    runs: list[dict[str, Any]]
    wall_s: float
    final_positions: list[np.ndarray | None]


# --------------------------------------------------------------------------------------------
# In-process backend
# --------------------------------------------------------------------------------------------


def run_inprocess(rows: Sequence[Row], model: str, chunk: int | None = None) -> ModelRun:
    """All rows with ``fly_batch`` (numba ``prange`` over the flights, all cores), in chunks of
    ``chunk`` flights (default 4 per thread) so the progress bar moves. Larger chunks balance
    the threads better when flight lengths differ (``prange`` splits a chunk evenly by count)."""
    import numba

    from apf_experiments.core.runner import FlightSetup, Model, fly_batch
    from apf_planner.core.fields import Method

    setup = FlightSetup(model=Model(model), record_every_s=0.0)
    chunk = chunk or 4 * numba.get_num_threads()
    bar = ProgressBar(len(rows), f'in-process {model:5s}')
    runs: list[dict[str, Any]] = []
    finals: list[np.ndarray | None] = []
    for lo in range(0, len(rows), chunk):
        part = rows[lo:lo + chunk]
        results = fly_batch(
            np.array([r.test.start for r in part]), np.array([r.test.goal for r in part]),
            [r.scenario.obstacles for r in part], setup,
            methods=[Method.parse(r.method) for r in part],
            time_limits_s=[r.scenario.time_limit_s for r in part])
        for row, res in zip(part, results, strict=True):
            runs.append(run_record(
                row, reached=res.reached, outcome=res.outcome.value,
                time_to_goal_s=res.time_to_goal_s, final_distance_m=res.final_distance_m,
                path_length_m=res.path_length_m, min_clearance_m=res.min_clearance_m,
                collided=res.collided, escape_plans=res.escape_plans,
                final_position=res.final_position))
            finals.append(res.final_position)
        bar.advance(len(part), f'{part[-1].scenario.name}')
    return ModelRun('inprocess', model, runs, bar.close(), finals)


def trajectories(rows: Sequence[Row]) -> list[np.ndarray]:
    """6-DOF trajectories ``(K, 7)`` of every row (``fly`` records them, ``fly_batch`` not)."""
    from apf_experiments.core.runner import FlightSetup, fly
    from apf_planner.core.fields import Method

    bar = ProgressBar(len(rows), 'trajectories  ')
    out = []
    for row in rows:
        setup = FlightSetup(method=Method.parse(row.method),
                            time_limit_s=row.scenario.time_limit_s)
        out.append(fly(row.test.start, row.test.goal, row.scenario.obstacles, setup).trajectory)
        bar.advance(1, row.scenario.name)
    bar.close()
    return out


# --------------------------------------------------------------------------------------------
# ROS backend
# --------------------------------------------------------------------------------------------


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


class _DomainIds:
    """Hands out domain ids in turn (thread-safe), so back-to-back graphs never share one."""

    def __init__(self, ids: Sequence[int]):
        self._ids = itertools.cycle(ids)
        self._lock = threading.Lock()

    def next(self) -> int:
        with self._lock:
            return next(self._ids)


def _ros_flight(row: Row, out_dir: Path, domain_id: int) -> tuple[dict[str, Any] | None, str]:
    """One flight through ``scripts/launch.py``; ``(summary or None, problem)``."""
    if row.scenario.source is None:
        return None, 'scenario has no file to hand to the simulator'
    limit_s = row.scenario.time_limit_s
    cmd = [sys.executable, str(LAUNCH_SCRIPT), '--scenario', str(row.scenario.source),
           '--test-id', str(row.test.id), '--method', row.method, '--fast',
           '--goal', *(repr(float(v)) for v in row.test.goal), '--exit-on-reached',
           '--time-limit', repr(float(limit_s)), '--out', str(out_dir),
           '--domain-id', str(domain_id)]
    wall_limit_s = ROS_STARTUP_ALLOWANCE_S + limit_s / ROS_MIN_REAL_TIME_FACTOR
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / 'launch.log', 'w', encoding='utf-8') as log:
        # A session of its own, so a flight over its wall allowance is stopped with its nodes.
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            rc = proc.wait(timeout=wall_limit_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 15)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, 9)
                proc.wait()
            return None, f'no result within {wall_limit_s:g} wall s'
    summary_path = out_dir / 'summary.json'
    if rc not in (0, 1) or not summary_path.is_file():
        return None, f'launch.py exit code {rc} (log: {out_dir / "launch.log"})'
    return json.loads(summary_path.read_text(encoding='utf-8')), ''


def run_ros(rows: Sequence[Row], jobs: int, out_root: Path) -> tuple[ModelRun, list[str]]:
    """Every row through the three-node graph, ``jobs`` graphs at a time; a flight whose graph
    fails is retried once on a fresh domain id."""
    ids = _DomainIds(ROS_DOMAIN_IDS)
    bar = ProgressBar(len(rows), 'ros graph 6dof')
    problems: list[str] = []

    def one(index: int) -> tuple[dict[str, Any], np.ndarray | None]:
        row = rows[index]
        folder = out_root / f'{index:03d}_{row.scenario.name}_test{row.test.id}'
        summary, problem = None, ''
        for attempt in range(2):
            summary, problem = _ros_flight(row, folder / f'attempt{attempt + 1}', ids.next())
            if summary is not None:
                break
        if summary is None:
            problems.append(f'{row.scenario.name} test {row.test.id}: {problem}')
            bar.advance(1, f'{row.scenario.name} test {row.test.id}: ERROR')
            return run_record(row, reached=False, outcome='ERROR', time_to_goal_s=None,
                              final_distance_m=None, path_length_m=0.0,
                              min_clearance_m=math.nan, collided=False), None
        final = summary.get('final_position')
        bar.advance(1, f'{row.scenario.name} test {row.test.id}: {summary["outcome"]}')
        return run_record(
            row, reached=summary['reached'], outcome=summary['outcome'],
            time_to_goal_s=summary['time_to_goal_s'],
            final_distance_m=summary['final_distance_m'], path_length_m=summary['path_length_m'],
            min_clearance_m=summary['min_clearance_m'], collided=summary['collided'],
            escape_plans=summary.get('escape_plans'), final_position=final,
        ), None if final is None else np.asarray(final, dtype=np.float64)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(one, range(len(rows))))
    wall = bar.close()
    return ModelRun('ros', '6dof', [r for r, _ in results], wall,
                    [f for _, f in results]), problems


# --------------------------------------------------------------------------------------------
# Why a run disagrees with the paper
# --------------------------------------------------------------------------------------------


def _segment_clearance(row: Row, samples: int = 2001) -> float:
    """Smallest obstacle-surface distance (m) along the straight start-goal segment."""
    from apf_msgs_py.core.obstacles import min_clearance

    obs = row.scenario.obstacles
    s = np.linspace(0.0, 1.0, samples)[:, None]
    points = row.test.start[None, :] * (1.0 - s) + row.test.goal[None, :] * s
    return min(min_clearance(obs.rows, obs.vertices, p) for p in points)


def _off_line_distance(row: Row, q: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance (m) of ``q`` from the start-goal line and the unit normal to the line pointing
    to ``q`` in the horizontal plane (an arbitrary normal when ``q`` is on the line)."""
    a, b = row.test.start, row.test.goal
    u = (b - a) / np.linalg.norm(b - a)
    rel = q - a
    off = rel - np.dot(rel, u) * u
    dist = float(np.linalg.norm(off))
    normal = np.array([-u[1], u[0], 0.0])
    norm = np.linalg.norm(normal)
    normal = normal / norm if norm > 0.0 else np.array([1.0, 0.0, 0.0])
    return dist, normal


def explain(row: Row, run: dict[str, Any], final: np.ndarray | None,
            other: dict[str, Any] | None) -> str:
    """A reason, computed from the geometry and the field, why ``run`` differs from the paper.

    ``other`` is the same row flown by the other model, if it was flown.
    """
    from apf_planner.core.fields import evaluate_command
    from apf_planner.core.params import ApfParams

    r_o = ApfParams().influence_radius_m
    if run['reached'] and row.test.paper_reached is False:
        clearance = _segment_clearance(row)
        if clearance > r_o:
            return (f'cannot fail with the printed geometry: the straight path from '
                    f'{_xy(row.test.start)} to {_xy(row.test.goal)} stays {clearance:.2f} m from '
                    f'the nearest obstacle, more than r_O = {r_o:g} m, so no repulsion ever acts '
                    f'and the attraction alone brings the vehicle straight to the goal '
                    f'(docs/design.md §6; the text names the second test as the failure).')
        return 'reached although the paper says not: not explained by the geometry alone.'
    if not run['reached'] and row.test.paper_reached and final is not None:
        off, normal = _off_line_distance(row, final)
        if off < SYMMETRY_TOLERANCE_M:
            prm = ApfParams()
            v_plus = evaluate_command(row.method, prm, final + SADDLE_PROBE_M * normal,
                                      row.test.goal, row.scenario.obstacles)
            unstable = float(np.dot(v_plus, normal)) > 0.0
            kind = ('a saddle: a step of 1 cm across the line is pushed further off it'
                    if unstable else 'a true local minimum: a step across the line is pulled '
                    'back')
            escape = ''
            if other is not None and other['reached']:
                escape = (f' The 6-DOF model leaves it by drifting off the line and '
                          f'reaches the goal at {other["time_to_goal_s"]:.1f} s.')
            return (f'the start lies on a symmetry line of the scene (start, goal and the '
                    f'obstacles that act on the line are aligned): the field has no component '
                    f'across the line, so the point model slides along it and stops at '
                    f'{_xy(final)}, {run["final_distance_m"]:.2f} m short of the goal, never '
                    f'leaving it (off-line distance {off:.1e} m). That point is {kind}.{escape}')
        return (f'not reached (ends at {_xy(final)}, {off:.2f} m off the start-goal line): not '
                f'explained by symmetry.')
    return 'not explained.'


def _table_title(name: str) -> str:
    """``table_iv`` -> ``Table IV``; other names unchanged."""
    head, _, tail = name.partition('_')
    return f'Table {tail.upper()}' if head == 'table' and tail else name


def _xy(p: Sequence[float] | np.ndarray) -> str:
    return f'({p[0]:.3g}, {p[1]:.3g})'


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _draw_obstacles(ax, obstacles, r_o: float, label: bool = True) -> None:  # noqa: ANN001
    from apf_msgs_py.core.obstacles import (
        COL_CX,
        COL_CY,
        COL_KIND,
        COL_RADIUS,
        KIND_CYLINDER,
        KIND_SPHERE,
    )

    plt = _pyplot()
    for i, row in enumerate(obstacles.rows):
        c = (row[COL_CX], row[COL_CY])
        if int(row[COL_KIND]) in (KIND_CYLINDER, KIND_SPHERE):
            ax.add_patch(plt.Circle(c, row[COL_RADIUS] + r_o, fill=False, ls='--', lw=1.0,
                                    color='0.45',
                                    label=f'influence radius r_O = {r_o:g} m'
                                    if label and i == 0 else None))
            ax.add_patch(plt.Circle(c, max(row[COL_RADIUS], 0.0), color='k'))
            ax.plot(*c, 'k^', ms=8, label='obstacle' if label and i == 0 else None)
        else:
            ax.plot(*c, 'ks', ms=8, label='obstacle' if label and i == 0 else None)


INSET_RADIUS_M = 1.5
"""An inset zooms on the goal when a flight that did not reach it ends this close to it."""


def _draw_paths(ax, rows: Sequence[Row], runs: Sequence[dict[str, Any]],  # noqa: ANN001
                trajs: Sequence[np.ndarray], labels: bool) -> None:
    seen_starts: dict[tuple[float, float], int] = {}
    goals = set()
    for k, (row, run, traj) in enumerate(zip(rows, runs, trajs, strict=True)):
        colour_name = row.colour
        colour = PLOT_COLOURS.get(colour_name or '', FALLBACK_COLOURS[k % len(FALLBACK_COLOURS)])
        key = (round(float(row.test.start[0]), 6), round(float(row.test.start[1]), 6))
        repeat = seen_starts.get(key, 0)
        seen_starts[key] = repeat + 1
        state = run['outcome'].lower()
        if run['reached'] and run['collided']:
            state = 'reached, collided'
        label = f'Test {row.test.id}' + (f' {colour_name}' if colour_name else '') + \
            f': {state}' + (' (repeated start)' if repeat else '')
        # A repeated start retraces the same path: draw it dashed on top so both show.
        ax.plot(traj[:, 1], traj[:, 2], color=colour, lw=2.2 - 0.8 * min(repeat, 1),
                ls=('-', (0, (4, 3)), ':')[min(repeat, 2)], label=label if labels else None,
                zorder=3 + repeat)
        ax.plot(*row.test.start[:2], 'o', color=colour, ms=9, mec='k', zorder=5)
        if not run['reached'] and len(traj):
            ax.plot(traj[-1, 1], traj[-1, 2], 'X', color=colour, ms=10, mec='k', zorder=7)
        goals.add((float(row.test.goal[0]), float(row.test.goal[1])))
    for i, g in enumerate(sorted(goals)):
        ax.plot(*g, '*', color='gold', mec='k', ms=18, zorder=6,
                label='goal' if labels and i == 0 else None)


def plot_scenario(scenario, rows: Sequence[Row], runs: Sequence[dict[str, Any]],  # noqa: ANN001
                  trajs: Sequence[np.ndarray], path: Path) -> None:
    """Top view of one scenario like the paper's Figs 13-20: every test's 6-DOF path in its
    table colour, with an inset on the goal when flights stop short of it."""
    from apf_planner.core.params import ApfParams

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    r_o = ApfParams().influence_radius_m
    _draw_obstacles(ax, scenario.obstacles, r_o)
    _draw_paths(ax, rows, runs, trajs, labels=True)
    ax.plot([], [], 'o', color='0.7', mec='k', ms=9, label='start')
    if any(not r['reached'] for r in runs):
        ax.plot([], [], 'X', color='0.7', mec='k', ms=10, label='end point (not reached)')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    fig_no = PAPER_FIGURES.get(scenario.name)
    methods = sorted({METHOD_TITLES.get(r.method, r.method) for r in rows})
    ax.set_title(f'{_table_title(scenario.name)}'
                 f'{f" (paper Fig. {fig_no})" if fig_no else ""}: {", ".join(methods)}, '
                 f'6-DOF in-process')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='center left', bbox_to_anchor=(1.02, 0.5), fontsize=9, framealpha=0.9)
    short = [(row, traj) for row, run, traj in zip(rows, runs, trajs, strict=True)
             if not run['reached'] and len(traj)
             and np.linalg.norm(traj[-1, 1:3] - row.test.goal[:2]) < INSET_RADIUS_M]
    if short:
        inset = ax.inset_axes((0.58, 0.03, 0.4, 0.4))
        _draw_obstacles(inset, scenario.obstacles, r_o, label=False)
        _draw_paths(inset, rows, runs, trajs, labels=False)
        centre = np.mean([row.test.goal[:2] for row, _ in short], axis=0)
        half = max(0.3, 1.25 * max(float(np.max(np.abs(traj[-1, 1:3] - centre)))
                                   for _, traj in short))
        inset.set_xlim(centre[0] - half, centre[0] + half)
        inset.set_ylim(centre[1] - half, centre[1] + half)
        inset.set_aspect('equal')
        inset.tick_params(labelsize=7)
        inset.set_title('near the goal', fontsize=8)
        inset.grid(True, alpha=0.3)
        ax.indicate_inset_zoom(inset, edgecolor='0.3')
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)


@dataclass(frozen=True)
class FieldScene:
    """A scene for the potential and velocity-field figures."""

    name: str
    title: str
    obstacles_xy: tuple[tuple[float, float], ...]
    goal_xy: tuple[float, float]
    extent: tuple[float, float, float, float]
    """x0, x1, y0, y1 of the velocity-field view, m."""
    surface_extent: tuple[float, float, float, float]
    """x0, x1, y0, y1 of the potential-surface view, m."""
    paper_figs: str


FIELD_SCENES = (
    FieldScene('local_minimum', 'local-minimum scene (Tables IV, VI): obstacles (-0.8, 0.8), '
               '(0.8, -0.8), goal (4, 4)', ((-0.8, 0.8), (0.8, -0.8)), (4.0, 4.0),
               (-6.0, 8.0, -6.0, 8.0), (-4.0, 6.0, -4.0, 6.0), 'Figs 6 and 7'),
    FieldScene('gnron', 'GNRON scene (Tables III, V): obstacle (0, 0), goal (2, 2)',
               ((0.0, 0.0),), (2.0, 2.0), (-5.0, 7.0, -5.0, 7.0), (-3.0, 5.0, -3.0, 5.0),
               'Figs 9, 10 and 12'),
)
FIELD_METHODS = ('khatib', 'virtual', 'new')
FIELD_GRID = 241
FIELD_ALTITUDE_M = 2.0
NEWTON_STEP_M = 1e-6
"""Finite-difference step of the Jacobian used to refine stationary points, m."""


def _field_context(scene: FieldScene, method: str) -> tuple[int, np.ndarray, np.ndarray, Any]:
    from apf_msgs_py.core.obstacles import ObstacleSet, cylinder
    from apf_planner.core.fields import Method
    from apf_planner.core.params import ApfParams

    obs = ObstacleSet.of([cylinder(c, 0.0) for c in scene.obstacles_xy])
    goal = np.array([*scene.goal_xy, FIELD_ALTITUDE_M])
    return int(Method.parse(method)), ApfParams().as_array(), goal, obs


def _field_grids(scene: FieldScene, method: str, extent: tuple[float, float, float, float],
                 n: int) -> tuple[np.ndarray, ...]:
    """``(X, Y, U, VX, VY)`` on an n x n grid at the flight altitude; U in m^2/s, V the
    saturated command (m/s)."""
    from apf_planner.core.fields import command, potential

    m, prm, goal, obs = _field_context(scene, method)
    x0, x1, y0, y1 = extent
    X, Y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    U = np.empty_like(X)
    VX = np.empty_like(X)
    VY = np.empty_like(X)
    p = np.array([0.0, 0.0, FIELD_ALTITUDE_M])
    for i in range(n):
        for j in range(n):
            p[0], p[1] = X[i, j], Y[i, j]
            U[i, j] = potential(m, prm, p, goal, obs.rows, obs.vertices)
            v = command(m, prm, p, goal, obs.rows, obs.vertices)
            VX[i, j], VY[i, j] = v[0], v[1]
    return X, Y, U, VX, VY


def stationary_points(scene: FieldScene, method: str, X: np.ndarray, Y: np.ndarray,
                      VX: np.ndarray, VY: np.ndarray) -> list[tuple[float, float, str]]:
    """Zeros of the velocity field other than the goal: ``(x, y, 'minimum' | 'saddle')``.

    Grid minima of the speed seed a Newton iteration on ``velocity(p) = 0``; the eigenvalues of
    the velocity Jacobian (= minus the Hessian of U) say whether the point traps (both negative:
    a minimum of U) or lets a vehicle off it on one side (opposite signs: a saddle).
    """
    from apf_planner.core.fields import velocity

    m, prm, goal, obs = _field_context(scene, method)

    def v2(q: np.ndarray) -> np.ndarray:
        return velocity(m, prm, np.array([q[0], q[1], FIELD_ALTITUDE_M]), goal, obs.rows,
                        obs.vertices)[:2]

    def jac(q: np.ndarray) -> np.ndarray:
        h = NEWTON_STEP_M
        return np.column_stack([(v2(q + h * e) - v2(q - h * e)) / (2 * h) for e in np.eye(2)])

    speed = np.hypot(VX, VY)
    core = speed[1:-1, 1:-1]
    is_min = core < 0.2
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                is_min &= core <= speed[1 + di:speed.shape[0] - 1 + di,
                                        1 + dj:speed.shape[1] - 1 + dj]
    found: list[tuple[float, float, str]] = []
    for i, j in zip(*np.nonzero(is_min), strict=True):
        q = np.array([X[i + 1, j + 1], Y[i + 1, j + 1]])
        for _ in range(30):
            try:
                q = q - np.linalg.solve(jac(q), v2(q))
            except np.linalg.LinAlgError:
                break
        if not np.all(np.isfinite(q)) or np.linalg.norm(v2(q)) > 1e-8:
            continue
        if math.dist(q, scene.goal_xy) < 1e-3 or \
                any(math.dist(q, o) < 0.05 for o in scene.obstacles_xy):
            continue
        if any(math.dist(q, f[:2]) < 1e-3 for f in found):
            continue
        eig = np.linalg.eigvals(jac(q)).real
        if np.all(eig < 0.0):
            found.append((float(q[0]), float(q[1]), 'minimum'))
        elif eig.min() < 0.0 < eig.max():
            found.append((float(q[0]), float(q[1]), 'saddle'))
    return found


def _potential_clip(scene: FieldScene, extent: tuple[float, float, float, float]) -> float:
    """Display clip, m^2/s: the largest attractive potential in the view (the obstacle terms are
    infinite at a point obstacle and would flatten everything else)."""
    from apf_planner.core.params import ApfParams

    k_a = ApfParams().attractive_gain_1_s
    x0, x1, y0, y1 = extent
    gx, gy = scene.goal_xy
    return 0.5 * k_a * (max(abs(x0 - gx), abs(x1 - gx)) ** 2 + max(abs(y0 - gy),
                                                                   abs(y1 - gy)) ** 2)


def plot_fields(out_dir: Path) -> list[Path]:
    """Potential surfaces and velocity fields of Khatib, virtual force and New APF in the
    local-minimum and GNRON scenes (the paper's Figs 6, 7, 9, 10 and 12)."""
    from matplotlib.lines import Line2D

    from apf_planner.core.params import ApfParams

    plt = _pyplot()
    prm = ApfParams()
    r_o = prm.influence_radius_m
    written = []
    for scene in FIELD_SCENES:
        # Velocity field: clipped potential contours with streamlines of the command.
        clip = _potential_clip(scene, scene.extent)
        levels = np.linspace(0.0, math.sqrt(clip), 40) ** 2  # finer near the goal
        fig, axes = plt.subplots(1, 3, figsize=(17, 6.3), constrained_layout=True)
        for ax, method in zip(axes, FIELD_METHODS, strict=True):
            X, Y, U, VX, VY = _field_grids(scene, method, scene.extent, FIELD_GRID)
            cs = ax.contourf(X, Y, np.minimum(U, clip), levels=levels, cmap='viridis',
                             extend='max')
            speed = np.hypot(VX, VY)
            ax.streamplot(X, Y, VX, VY, color='w', density=1.4, arrowsize=0.9,
                          linewidth=0.3 + 0.8 * speed / prm.max_speed_m_s)
            for o in scene.obstacles_xy:
                ax.add_patch(plt.Circle(o, r_o, fill=False, ls='--', lw=1.3, color='k'))
                ax.plot(*o, 'r^', ms=10, mec='k')
            ax.plot(*scene.goal_xy, '*', color='gold', mec='k', ms=18)
            stationary = stationary_points(scene, method, X, Y, VX, VY)
            for x, y, kind in stationary:
                if kind == 'minimum':
                    ax.plot(x, y, 'o', color='r', mec='w', mew=1.5, ms=11)
                else:
                    ax.plot(x, y, 'X', color='r', mec='w', mew=1.0, ms=12)
            notes = ', '.join(f'{kind} at ({x:.2f}, {y:.2f})' for x, y, kind in stationary)
            ax.set_title(f'{METHOD_TITLES[method]}\n{notes or "no stationary point but the goal"}',
                         fontsize=10)
            ax.set_aspect('equal')
            ax.set_xlim(scene.extent[0], scene.extent[1])
            ax.set_ylim(scene.extent[2], scene.extent[3])
            ax.set_xlabel('x (m)')
            ax.set_ylabel('y (m)')
        handles = [
            Line2D([], [], ls='', marker='^', color='r', mec='k', ms=10, label='obstacle'),
            Line2D([], [], ls='--', color='k', label=f'influence radius r_O = {r_o:g} m'),
            Line2D([], [], ls='', marker='*', color='gold', mec='k', ms=14, label='goal'),
            Line2D([], [], ls='', marker='o', color='r', mec='w', ms=10,
                   label='local minimum (trap)'),
            Line2D([], [], ls='', marker='X', color='r', mec='w', ms=10, label='saddle'),
            Line2D([], [], color='w', lw=1.0, label='streamline of the command'),
        ]
        axes[0].legend(handles=handles, loc='lower left', fontsize=8, facecolor='0.85')
        cbar = fig.colorbar(cs, ax=axes, shrink=0.85,
                            ticks=[t for t in (0, 1, 2, 5, 10, 20, 50, 100, 200) if t <= clip])
        cbar.set_label(f'potential U (m$^2$/s), clipped at {clip:g}')
        fig.suptitle(f'Potential and velocity field, {scene.title} (paper {scene.paper_figs}); '
                     'streamline width grows with speed', fontsize=12)
        path = out_dir / f'field_{scene.name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

        # Potential surfaces (the paper's "force graphs"), over a closer view.
        clip = _potential_clip(scene, scene.surface_extent)
        fig = plt.figure(figsize=(17, 6.0))
        for k, method in enumerate(FIELD_METHODS):
            ax = fig.add_subplot(1, 3, k + 1, projection='3d')
            X, Y, U, _, _ = _field_grids(scene, method, scene.surface_extent, 121)
            ax.plot_surface(X, Y, np.minimum(U, clip), cmap='viridis', vmin=0.0, vmax=clip,
                            linewidth=0, rcount=121, ccount=121, antialiased=False)
            ax.set_zlim(0.0, clip)
            ax.set_title(METHOD_TITLES[method])
            ax.set_xlabel('x (m)')
            ax.set_ylabel('y (m)')
            ax.set_zlabel('U (m$^2$/s)')
            ax.view_init(elev=30, azim=45)  # from behind the goal toward the obstacles
        fig.suptitle(f'Potential U, clipped at {clip:g} m$^2$/s (it is infinite at a point '
                     f'obstacle), {scene.title} (paper {scene.paper_figs})', fontsize=12, y=0.98)
        fig.subplots_adjust(left=0.02, right=0.98, top=0.88, bottom=0.02, wspace=0.05)
        path = out_dir / f'potential_{scene.name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def make_plots(out_dir: Path, suite: str, scenarios: Sequence[Any], rows: Sequence[Row],
               runs_6dof: Sequence[dict[str, Any]] | None) -> list[Path]:
    """Every figure; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if suite == 'random':
        if runs_6dof is None:
            runs_6dof = run_inprocess(rows, '6dof').runs
        return plot_random_failures(out_dir, rows, runs_6dof, '6dof')
    trajs = trajectories(rows)
    if runs_6dof is None:  # the trajectories are 6-DOF; label them with their own outcomes
        runs_6dof = run_inprocess(rows, '6dof').runs
    written = []
    for scenario in scenarios:
        idx = [k for k, r in enumerate(rows) if r.scenario is scenario]
        path = out_dir / f'{scenario.name}.png'
        plot_scenario(scenario, [rows[k] for k in idx], [runs_6dof[k] for k in idx],
                      [trajs[k] for k in idx], path)
        written.append(path)
    if suite == 'paper':
        written += plot_fields(out_dir)
    return written


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def _yes_no(value: bool | None) -> str:
    return '-' if value is None else ('yes' if value else 'no')


def _cell(run: dict[str, Any]) -> str:
    text = _yes_no(run['reached'])
    if run['outcome'] not in ('REACHED',):
        text += f' ({run["outcome"].lower()})'
    return text


def _agrees(run: dict[str, Any]) -> bool | None:
    paper = run['paper_reached']
    return None if paper is None else run['reached'] == paper


def _params_table(obj: Any) -> list[str]:
    return [f'| `{f.name}` | {getattr(obj, f.name):g} |' for f in fields(obj)]


def write_markdown(path: Path, *, suite: str, rows: Sequence[Row], model_runs: Sequence[ModelRun],
                   figures: Sequence[Path], total_wall_s: float, command: str,
                   compare: dict[str, Any] | None) -> None:
    """The report: rows against the paper, agreement, reasons, collisions, errata, gains."""
    from apf_msgs_py.core.progress import ProgressRule
    from apf_msgs_py.core.rates import LoopRates
    from apf_msgs_py.core.vehicle import QuadrotorParams
    from apf_planner.core.params import ApfParams
    from quad_controller.core.params import ControllerParams

    by_model = {mr.model: mr for mr in model_runs}
    models = [m for m in ('6dof', 'point') if m in by_model]
    names = {'6dof': '6-DOF', 'point': 'point'}
    radius = QuadrotorParams().vehicle_radius_m
    backend = model_runs[0].backend
    lines = [
        '# Paper results: ours against the paper',
        '',
        f'Generated by `scripts/experiments.py`; do not edit by hand. Command: `{command}`.',
        '',
        f'Suite `{suite}`, backend `{backend}`, {len(rows)} rows x {len(models)} model(s) '
        f'({", ".join(names[m] for m in models)}). The 6-DOF model is Corke\'s quadrotor under '
        'the cascaded controller (1 kHz RK4, controller 250 Hz, planner 50 Hz); the point model '
        'is kinematic (`p\' = v_cmd`, held over a planner period). A row is reached when the '
        'vehicle is within 0.1 m of the goal at under 0.1 m/s for 1 s within 60 simulated s.',
        '',
        '## Agreement with the paper\'s "reach goal" column',
        '',
        f'| model | rows agreeing | disagreeing | collisions (clearance < {radius:.2f} m) | '
        'flight wall time |',
        '|---|---|---|---|---|',
    ]
    cores = os.cpu_count() or 1
    for m in models:
        runs = by_model[m].runs
        agree = sum(1 for r in runs if _agrees(r))
        known = sum(1 for r in runs if _agrees(r) is not None)
        coll = sum(1 for r in runs if r['collided'])
        lines.append(f'| {names[m]} | **{agree} / {known}** | {known - agree} | {coll} | '
                     f'{by_model[m].wall_s:.1f} s |')
    lines += [
        '',
        f'Whole run (imports, numba cache load, flights of every model, figures, this report): '
        f'**{total_wall_s:.1f} s wall** on {cores} core(s). One gain set per method (below) '
        'serves every row.',
        '',
        '## Rows',
        '',
        'Paper: the table\'s "reach goal" (Tables II and III print it; for the others the text '
        'says every goal was or was not reached). Ours: reached, with the outcome when it is not '
        f'a clean REACHED; COLLIDED means the centre came within the vehicle radius ({radius:.2f} '
        'm) of an obstacle point (the flight goes on: the paper\'s obstacles have no body). '
        '"=" agrees with the paper, "**x**" does not.',
        '',
    ]
    header = '| table | test | colour | method | start | goal | paper |'
    rule = '|---|---|---|---|---|---|---|'
    for m in models:
        header += f' {names[m]} | {names[m]} t goal (s) | {names[m]} clearance (m) |'
        rule += '---|---|---|'
    lines += [header, rule]
    for k, row in enumerate(rows):
        line = (f'| {row.scenario.name} | {row.test.id} | {row.colour or "-"} | {row.method} | '
                f'{_xy(row.test.start)} | {_xy(row.test.goal)} | '
                f'{_yes_no(row.test.paper_reached)} |')
        for m in models:
            run = by_model[m].runs[k]
            mark = {True: ' =', False: ' **x**', None: ''}[_agrees(run)]
            ttg = run['time_to_goal_s']
            clear = run['min_clearance_m']
            line += (f' {_cell(run)}{mark} | {"-" if ttg is None else f"{ttg:.1f}"} | '
                     f'{"-" if clear is None else f"{clear:.2f}"} |')
        lines.append(line)

    lines += ['', '## Disagreements and why', '']
    any_dis = False
    for m in models:
        other = 'point' if m == '6dof' else '6dof'
        for k, row in enumerate(rows):
            run = by_model[m].runs[k]
            if _agrees(run) is not False:
                continue
            any_dis = True
            other_run = by_model[other].runs[k] if other in by_model else None
            reason = explain(row, run, by_model[m].final_positions[k], other_run)
            lines.append(f'- **{names[m]}, {row.scenario.name} test {row.test.id}** (paper '
                         f'{_yes_no(row.test.paper_reached)}, ours {_yes_no(run["reached"])}): '
                         f'{reason}')
    if not any_dis:
        lines.append('None.')

    lines += ['', '## Collisions', '', (
        'Clearance is the smallest distance from the vehicle centre to an obstacle surface; below '
        f'the vehicle radius ({radius:.2f} m, arm + rotor) the rotors would have hit the '
        'obstacle. The APF command ignores how fast the vehicle can brake, so the 6-DOF vehicle '
        'overshoots toward obstacles. These rows count as reached for the paper\'s column (its '
        'obstacles are points with no body) but are reported here as reached-but-collided.'), '']
    any_coll = False
    for m in models:
        for k, row in enumerate(rows):
            run = by_model[m].runs[k]
            if run['collided']:
                any_coll = True
                state = 'reached but collided' if run['reached'] else 'collided, not reached'
                why = ''
                final = by_model['point'].final_positions[k] if 'point' in by_model else None
                if final is not None and _off_line_distance(row, final)[0] < \
                        SYMMETRY_TOLERANCE_M and not by_model['point'].runs[k]['reached']:
                    why = (f' The start is on a symmetry line: the vehicle first slides to the '
                           f'saddle at {_xy(final)} next to the obstacle and leaves it sideways, '
                           'passing close.')
                lines.append(f'- {names[m]}, {row.scenario.name} test {row.test.id} from '
                             f'{_xy(row.test.start)}: {state}, min clearance '
                             f'{run["min_clearance_m"]:.2f} m.{why}')
    if not any_coll:
        lines.append('None.')

    if compare is not None and '6dof' in by_model:
        lines += _comparison(rows, by_model['6dof'], compare)

    lines += ['', '## The paper\'s errata, as implemented', '',
              'Where the printed paper is wrong (docs/design.md §4), the code implements the '
              'mathematically consistent version:', '']
    lines += [f'{i}. {e}' for i, e in enumerate(ERRATA, 1)]
    lines += [
        '',
        'Also: Table II row 1 prints "No" for a start from which no APF can fail (see above); '
        'Table I\'s text says "five times" but the table prints six rows; Tables III-VIII repeat '
        'start points; every row is kept as printed.',
        '',
        '## Gain set',
        '',
        'One set for every row (`ApfParams`, `ControllerParams`, `ProgressRule` and `LoopRates` '
        'defaults; the ROS nodes read the same values from `src/*/config/*.yaml`).',
        '',
        '| APF (`apf_planner.core.params.ApfParams`) | value |',
        '|---|---|',
        *_params_table(ApfParams()),
        '',
        '| controller (`quad_controller.core.params.ControllerParams`) | value |',
        '|---|---|',
        *_params_table(ControllerParams()),
        '',
        '| success rule (`ProgressRule`) and loop rates (`LoopRates`) | value |',
        '|---|---|',
        *_params_table(ProgressRule()),
        *_params_table(LoopRates()),
        '',
    ]
    if figures:
        lines += ['## Figures', '']
        for fig in figures:
            rel = os.path.relpath(fig, path.parent)
            lines += [f'![{fig.stem}]({rel})', '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')


def _comparison(rows: Sequence[Row], ours: ModelRun, compare: dict[str, Any]) -> list[str]:
    """Section setting another backend's runs (``compare``) against ours, row by row."""
    theirs = {(r['scenario'], r['test']): r for r in compare.get('runs', [])}
    other = compare.get('backend', 'other')
    lines = ['', f'## Backend `{other}` against `{ours.backend}` (6-DOF)', '',
             f'| table | test | {ours.backend} | {other} | {other} t goal (s) | '
             f'{other} clearance (m) | same reached flag |', '|---|---|---|---|---|---|---|']
    same = total = 0
    for row, run in zip(rows, ours.runs, strict=True):
        t = theirs.get((row.scenario.name, row.test.id))
        if t is None:
            lines.append(f'| {row.scenario.name} | {row.test.id} | {_cell(run)} | missing | - | '
                         '- | - |')
            continue
        total += 1
        ok = t['reached'] == run['reached']
        same += ok
        ttg, clear = t['time_to_goal_s'], t['min_clearance_m']
        lines.append(f'| {row.scenario.name} | {row.test.id} | {_cell(run)} | {_cell(t)} | '
                     f'{"-" if ttg is None else f"{ttg:.1f}"} | '
                     f'{"-" if clear is None else f"{clear:.2f}"} | '
                     f'{"yes" if ok else "**no**"} |')
    dt = [theirs[(row.scenario.name, row.test.id)]['time_to_goal_s'] - run['time_to_goal_s']
          for row, run in zip(rows, ours.runs, strict=True)
          if (row.scenario.name, row.test.id) in theirs and run['time_to_goal_s'] is not None
          and theirs[(row.scenario.name, row.test.id)]['time_to_goal_s'] is not None]
    intro = [f'Same reached flag on **{same} / {total}** rows.']
    if dt:
        intro.append(
            f'Time to goal, {other} minus {ours.backend}: median {np.median(dt):+.2f} s, range '
            f'{min(dt):+.2f} to {max(dt):+.2f} s over {len(dt)} reached rows.')
    if dt and min(dt) > 0.0 and np.median(dt) > LATE_CLOCK_S:
        intro.append(
            '(`scripts/launch.py` reports the simulated time at which the final hold began, '
            'counted from the simulator\'s start rather than from the goal, so it includes the '
            'time the graph ran before the goal was sent; the in-process runner sends the goal at '
            't = 0.)')
    intro.append('A start on a symmetry line leaves its saddle by numerical drift, which differs '
                 'between the two backends, so those paths (and their clearances) may differ.')
    lines[3:3] = [' '.join(intro), '']
    return lines


# --------------------------------------------------------------------------------------------
# Random worlds: figures and report
# --------------------------------------------------------------------------------------------

MODEL_TITLES = {'6dof': '6-DOF', 'point': 'point'}
MAX_FAILURE_FIGURES = 12
"""Top views of failed flights that ``--plots`` writes for the random suite, at most."""
MOVER_COLOUR = '#e07b00'
VIEW_MARGIN_M = 2.5
VIEW_MIN_M = 10.0
"""m: a top view shows start, goal and path with this margin, and at least this wide."""
APPROACH_WINDOW_S = 1.0
"""s: how far back from the closest approach its approach speed is looked for."""
LOW_TOP_M = 3.0
"""m: obstacles whose top is below this are drawn lighter (a vehicle may pass over them)."""


def recorded_flight(row: Row, model: str) -> Any:
    """The flight of ``row`` with its trajectory (``apf_experiments.core.runner.FlightResult``)."""
    from apf_experiments.core.runner import FlightSetup, Model, fly
    from apf_planner.core.fields import Method

    setup = FlightSetup(method=Method.parse(row.method), model=Model(model),
                        time_limit_s=row.scenario.time_limit_s, record_every_s=0.02)
    return fly(row.test.start, row.test.goal, row.scenario.obstacles, setup)


@dataclass(frozen=True)
class Approach:
    """Where a recorded flight came closest to an obstacle."""

    t_s: float
    position: np.ndarray
    clearance_m: float
    obstacle: int
    moving: bool
    speed_m_s: float
    """Vehicle speed there, m/s."""
    closing_m_s: float
    """Fastest the vehicle and that obstacle closed on each other in the ``APPROACH_WINDOW_S``
    before, m/s (the speed it came in at)."""


def closest_approach(obstacles: Any, traj: np.ndarray) -> Approach | None:
    """The sample of ``traj`` (K, 7) closest to any obstacle surface (obstacles moved to each
    sample's time); None without samples or obstacles."""
    from apf_msgs_py.core.obstacles import COL_VX, COL_VZ, obstacle_distance, surface_distances

    if len(traj) == 0 or len(obstacles) == 0:
        return None
    best: tuple[float, int, int, np.ndarray] | None = None
    for k, sample in enumerate(traj):
        moved = obstacles.moved(float(sample[0]))
        dist, normal = surface_distances(moved.rows, moved.vertices, sample[1:4].copy())
        i = int(np.argmin(dist))
        if best is None or dist[i] < best[0]:
            best = (float(dist[i]), k, i, normal[i].copy())
    assert best is not None
    clearance_m, k, i, _ = best
    velocity = obstacles.rows[i, COL_VX:COL_VZ + 1]
    closing = 0.0
    for j in range(k, -1, -1):
        if traj[k, 0] - traj[j, 0] > APPROACH_WINDOW_S:
            break
        moved = obstacles.moved(float(traj[j, 0]))
        _, nx, ny, nz = obstacle_distance(moved.rows, moved.vertices, i, *traj[j, 1:4])
        closing = max(closing, -float(np.dot(traj[j, 4:7] - velocity, (nx, ny, nz))))
    return Approach(t_s=float(traj[k, 0]), position=traj[k, 1:4].copy(), clearance_m=clearance_m,
                    obstacle=i, moving=bool(np.any(velocity != 0.0)),
                    speed_m_s=float(np.linalg.norm(traj[k, 4:7])), closing_m_s=closing)


def draw_world(ax, obstacles, t_s: float = 0.0) -> None:  # noqa: ANN001
    """Top view of ``obstacles`` at time ``t_s``: footprints (spheres as their equator), dark if
    they reach above ``LOW_TOP_M``, moving ones in orange with their start outline (dashed),
    their track and their velocity."""
    from matplotlib.patches import Circle, Polygon

    from apf_msgs_py.core.obstacles import (
        COL_CX,
        COL_CY,
        COL_CZ,
        COL_HX,
        COL_HY,
        COL_HZ,
        COL_KIND,
        COL_RADIUS,
        COL_VCOUNT,
        COL_VSTART,
        COL_VX,
        COL_VY,
        COL_YAW,
        COL_ZMAX,
        KIND_BOX,
        KIND_PRISM,
        KIND_SPHERE,
    )

    def outline(row: np.ndarray, offset: np.ndarray, **kw: Any) -> Any:
        kind = int(row[COL_KIND])
        if kind == KIND_BOX:
            c, s = math.cos(row[COL_YAW]), math.sin(row[COL_YAW])
            hx, hy = row[COL_HX], row[COL_HY]
            corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
            pts = corners @ np.array([[c, s], [-s, c]]) + row[COL_CX:COL_CY + 1] + offset
            return Polygon(pts, closed=True, **kw)
        if kind == KIND_PRISM:
            a, n = int(row[COL_VSTART]), int(row[COL_VCOUNT])
            return Polygon(obstacles.vertices[a:a + n] + offset, closed=True, **kw)
        centre = row[COL_CX:COL_CY + 1] + offset
        return Circle(tuple(centre), max(float(row[COL_RADIUS]), 0.05), **kw)

    for row in obstacles.rows:
        kind = int(row[COL_KIND])
        velocity = row[COL_VX:COL_VY + 1]
        moving = bool(np.any(velocity != 0.0))
        if kind == KIND_SPHERE:
            top = row[COL_CZ] + row[COL_RADIUS]
        elif kind == KIND_BOX:
            top = row[COL_CZ] + row[COL_HZ]
        else:
            top = row[COL_ZMAX]
        face = MOVER_COLOUR if moving else ('0.3' if top >= LOW_TOP_M else '0.65')
        if kind == KIND_SPHERE and not moving:
            face = '#5b8fc9'
        ax.add_patch(outline(row, velocity * t_s, fc=face, ec='k', lw=0.6, alpha=0.85,
                             zorder=2))
        if moving:
            ax.add_patch(outline(row, np.zeros(2), fill=False, ec=MOVER_COLOUR, ls='--', lw=1.0,
                                 zorder=2))
            c0 = row[COL_CX:COL_CY + 1]
            track = np.array([c0 - 30.0 * velocity, c0 + 30.0 * velocity])
            ax.plot(track[:, 0], track[:, 1], ls=':', color=MOVER_COLOUR, lw=0.8, zorder=1)
            ax.annotate('', xy=tuple(c0 + 2.0 * velocity), xytext=tuple(c0),
                        arrowprops={'arrowstyle': '->', 'color': MOVER_COLOUR, 'lw': 1.5},
                        zorder=3)


def plot_flight(row: Row, model: str, path: Path, title: str | None = None,
                result: Any = None) -> Any:
    """Top view of a random-world flight (``result``, or flown again with its trajectory) and
    its clearance and distance to the goal over time; returns the ``FlightResult``."""
    from apf_msgs_py.core.vehicle import QuadrotorParams

    plt = _pyplot()
    res = result if result is not None else recorded_flight(row, model)
    traj = res.trajectory
    radius = QuadrotorParams().vehicle_radius_m
    approach = closest_approach(row.scenario.obstacles, traj)
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(13.0, 6.0),
                                   gridspec_kw={'width_ratios': [1.35, 1.0]})
    draw_world(ax, row.scenario.obstacles, approach.t_s if approach and approach.moving else 0.0)
    start, goal = row.test.start, row.test.goal
    ax.plot([start[0], goal[0]], [start[1], goal[1]], ls=':', color='0.5', lw=1.0)
    if len(traj):
        ax.plot(traj[:, 1], traj[:, 2], color='#1f5fd0', lw=1.8, zorder=4, label='path')
        ax.plot(traj[-1, 1], traj[-1, 2], 'X', color='#1f5fd0', mec='k', ms=11, zorder=6,
                label=f'end ({res.outcome.value.lower()})')
    ax.plot(*start[:2], 'o', color='#2ca02c', mec='k', ms=10, zorder=6, label='start')
    ax.plot(*goal[:2], '*', color='gold', mec='k', ms=18, zorder=6, label='goal')
    if approach is not None:
        hit = approach.clearance_m < radius
        ax.add_patch(_pyplot().Circle(tuple(approach.position[:2]), radius, fill=False,
                                      ec='r' if hit else '0.4', lw=1.6, zorder=5,
                                      label=f'vehicle radius at closest approach '
                                            f'({approach.clearance_m:.2f} m, '
                                            f't = {approach.t_s:.1f} s)'))
    # Zoom on start, goal and path (a square view, at least VIEW_MIN_M wide).
    points = np.vstack([start[:2], goal[:2], traj[:, 1:3]]) if len(traj) else \
        np.vstack([start[:2], goal[:2]])
    lo, hi = points.min(axis=0) - VIEW_MARGIN_M, points.max(axis=0) + VIEW_MARGIN_M
    centre, half = 0.5 * (lo + hi), max(0.5 * float(np.max(hi - lo)), 0.5 * VIEW_MIN_M)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8,
              framealpha=0.9)
    tags = row.scenario.tags
    ax.set_title(title or f'{row.scenario.name} ({tags.get("category", "-")}): '
                 f'{METHOD_TITLES.get(row.method, row.method)}, {MODEL_TITLES[model]}',
                 fontsize=10)
    if len(traj):
        from apf_msgs_py.core.obstacles import min_clearance

        clear = [min_clearance(*_moved_arrays(row.scenario.obstacles, s[0]), s[1:4].copy())
                 for s in traj]
        dist = np.linalg.norm(traj[:, 1:4] - goal[None, :], axis=1)
        ax_t.plot(traj[:, 0], clear, color='k', lw=1.4, label='clearance (m)')
        ax_t.plot(traj[:, 0], dist, color='#1f5fd0', lw=1.4, label='distance to goal (m)')
        ax_t.plot(traj[:, 0], traj[:, 3], color='#2ca02c', lw=1.0, ls='--', label='altitude (m)')
        ax_t.axhline(radius, color='r', lw=1.0, ls=':', label=f'vehicle radius {radius:.2f} m')
        ax_t.set_ylim(0.0, max(4.0, min(12.0, float(np.max(dist)) * 1.05)))
    ax_t.set_xlabel('t (s)')
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(loc='upper right', fontsize=8)
    ax_t.set_title(f'{res.outcome.value}: final distance {res.final_distance_m:.2f} m, min '
                   f'clearance {res.min_clearance_m:.2f} m, escape plans {res.escape_plans}',
                   fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return res


def _moved_arrays(obstacles: Any, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    moved = obstacles.moved(float(t_s))
    return moved.rows, moved.vertices


def plot_random_failures(out_dir: Path, rows: Sequence[Row], runs: Sequence[dict[str, Any]],
                         model: str) -> list[Path]:
    """Top views of the first ``MAX_FAILURE_FIGURES`` failed flights of ``model``."""
    from apf_experiments.core.benchmark import succeeded

    written = []
    failed = [k for k, run in enumerate(runs) if not succeeded(run)]
    for k in failed[:MAX_FAILURE_FIGURES]:
        path = out_dir / f'{rows[k].scenario.name}_{rows[k].method}_{model}.png'
        plot_flight(rows[k], model, path)
        written.append(path)
    return written


def percent(part: int, whole: int) -> str:
    """``part`` of ``whole`` as a percentage with one decimal, '-' for an empty whole."""
    return '-' if whole == 0 else f'{100.0 * part / whole:.1f} %'


def num_text(value: float | None, fmt: str = '.1f') -> str:
    """``value`` formatted, '-' for None, NaN or an infinity."""
    if value is None:
        return '-'
    return '-' if not math.isfinite(value) else format(value, fmt)


SUMMARY_HEADER = ('flights | success | collisions | median t goal (s) | median path / straight '
                  '| stuck | timeout')


def summary_cells(runs: Sequence[dict[str, Any]]) -> str:
    """The cells of ``SUMMARY_HEADER`` for ``runs`` (Markdown, no outer pipes)."""
    from apf_experiments.core.benchmark import summarize

    s = summarize(runs)
    return (f'{s.flights} | {percent(s.successes, s.flights)} | '
            f'{percent(s.collisions, s.flights)} | {num_text(s.median_time_to_goal_s)} | '
            f'{num_text(s.median_path_ratio, ".2f")} | {s.outcomes.get("STUCK", 0)} | '
            f'{s.outcomes.get("TIMEOUT", 0)}')


def failure_line(run: dict[str, Any], model: str) -> str:
    """One Markdown list item naming a failed random-world flight and what it left behind."""
    from apf_experiments.core.benchmark import failure_kind

    final = run.get('final_position')
    where = '' if final is None else f', ended at {xyz_text(final)}'
    plans = run.get('escape_plans')
    return (f'- world **{run["index"]}** (`{run["scenario"]}`, {run["category"]}'
            f'{", moving" if run["moving"] else ""}), {run["method"]}, {MODEL_TITLES[model]}: '
            f'{run["outcome"]} ({failure_kind(run)}), final distance '
            f'{num_text(run["final_distance_m"], ".2f")} m, min clearance '
            f'{num_text(run["min_clearance_m"], ".2f")} m'
            f'{"" if plans is None else f", {plans} escape plan(s)"}{where}')


def xyz_text(p: Sequence[float]) -> str:
    """``(x, y, z)`` in m with two decimals."""
    return f'({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})'


def write_random_markdown(path: Path, *, rows: Sequence[Row], model_runs: Sequence[ModelRun],
                          figures: Sequence[Path], total_wall_s: float, command: str, seed: int,
                          count: int) -> None:
    """The random-suite report: figures per model, per category, the moving-obstacle worlds and
    every failed flight."""
    from apf_experiments.core.benchmark import succeeded
    from apf_experiments.core.worlds import CATEGORIES

    methods = sorted({r.method for r in rows})
    lines = [
        f'# Random worlds: seed {seed}, {count} worlds',
        '',
        f'Generated by `scripts/experiments.py`; do not edit by hand. Command: `{command}`. '
        f'Method(s): {", ".join(methods)}; backend `{model_runs[0].backend}`. Whole run '
        f'{total_wall_s:.1f} s wall on {os.cpu_count() or 1} core(s).',
        '',
        'A flight succeeds when it reaches the goal (within 0.1 m at under 0.1 m/s for 1 s, '
        'within the time limit) and its clearance never falls below the vehicle radius; it '
        'collides when the clearance does. Median time to goal and path length over the '
        'straight start-goal distance are over the successful flights.',
        '',
        '## Summary',
        '',
        f'| model | method | {SUMMARY_HEADER} | flight wall time |',
        '|---|---|' + '---|' * (SUMMARY_HEADER.count('|') + 1) + '---|',
    ]
    for mr in model_runs:
        for method in methods:
            runs = [r for r in mr.runs if r['method'] == method]
            lines.append(f'| {MODEL_TITLES[mr.model]} | {method} | {summary_cells(runs)} | '
                         f'{mr.wall_s:.1f} s |')
    for mr in model_runs:
        lines += ['', f'## By category ({MODEL_TITLES[mr.model]})', '',
                  f'| category | method | {SUMMARY_HEADER} |',
                  '|---|---|' + '---|' * (SUMMARY_HEADER.count('|') + 1)]
        for category in CATEGORIES:
            for method in methods:
                runs = [r for r in mr.runs if r['category'] == category and r['method'] == method]
                if runs:
                    lines.append(f'| {category} | {method} | {summary_cells(runs)} |')
        for method in methods:
            runs = [r for r in mr.runs if r['moving'] and r['method'] == method]
            if runs:
                lines.append(f'| *moving obstacles* | {method} | {summary_cells(runs)} |')
    lines += ['', '## Failed flights', '']
    any_failure = False
    for mr in model_runs:
        for run in mr.runs:
            if not succeeded(run):
                any_failure = True
                lines.append(failure_line(run, mr.model))
    if not any_failure:
        lines.append('None.')
    if figures:
        lines += ['', '## Figures', '']
        for fig in figures:
            lines += [f'![{fig.stem}]({os.path.relpath(fig, path.parent)})', '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------


def write_json(path: Path, suite: str, run: ModelRun, seed: int | None = None,
               count: int | None = None) -> None:
    doc: dict[str, Any] = {'suite': suite, 'backend': run.backend, 'model': run.model,
                           'runs': run.runs}
    if suite == 'random':
        doc.update(seed=seed, count=count)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + '\n', encoding='utf-8')


def _summary_line(run: ModelRun, write: Callable[[str], None]) -> None:
    from apf_experiments.core.benchmark import succeeded

    known = [r for r in run.runs if r['paper_reached'] is not None]
    if not known:
        ok = sum(succeeded(r) for r in run.runs)
        coll = sum(r['collided'] for r in run.runs)
        write(f'{run.backend} {run.model}: {len(run.runs)} flights in {run.wall_s:.1f} s wall, '
              f'{ok} succeeded, {coll} collided')
        return
    agree = sum(r['reached'] == r['paper_reached'] for r in known)
    coll = sum(r['collided'] for r in run.runs)
    write(f'{run.backend} {run.model}: {len(run.runs)} flights in {run.wall_s:.1f} s wall, '
          f'{agree}/{len(known)} agree with the paper, {coll} collided')


def main(argv: Sequence[str] | None = None) -> int:
    t0 = time.monotonic()
    args = parse_args(argv)
    try:
        suite, scenarios, rows = load_rows(args)
        compare = None
        if args.compare_json is not None:
            try:
                compare = json.loads(args.compare_json.read_text(encoding='utf-8'))
            except (OSError, ValueError) as exc:
                raise UsageError(f'--compare-json {args.compare_json}: {exc}') from exc
        if args.backend == 'ros':
            check_ros_environment()
    except UsageError as exc:
        print(f'experiments.py: error: {exc}', file=sys.stderr)
        return 2

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    code = 0
    model_runs: list[ModelRun] = []
    if args.backend == 'inprocess':
        for model in (('6dof', 'point') if args.model == 'both' else (args.model,)):
            model_runs.append(run_inprocess(rows, model))
            _summary_line(model_runs[-1], say)
    else:
        keep = args.ros_out is not None
        out_root = args.ros_out or Path(tempfile.mkdtemp(prefix='apf_experiments_ros_'))
        if suite == 'random':  # the simulator reads its world from a file
            scenarios = write_world_files(scenarios, out_root / 'worlds')
            rows = [Row(s, t, args.method or s.method) for s in scenarios for t in s.tests]
        run, problems = run_ros(rows, args.jobs, out_root)
        model_runs.append(run)
        _summary_line(run, say)
        if problems:
            code = 1
            say(f'{len(problems)} flight(s) could not run (logs kept in {out_root}):')
            for p in problems:
                say(f'  {p}')
        elif not keep:
            shutil.rmtree(out_root, ignore_errors=True)
    if args.json is not None:
        write_json(args.json, suite, model_runs[0], args.seed, args.count)
        say(f'wrote {args.json}')
    figures: list[Path] = []
    if args.plots is not None:
        six = next((mr.runs for mr in model_runs if mr.model == '6dof'), None)
        figures = make_plots(args.plots, suite, scenarios, rows, six)
        say(f'wrote {len(figures)} figures to {args.plots}')
    if args.markdown is not None and suite == 'random':
        write_random_markdown(args.markdown, rows=rows, model_runs=model_runs, figures=figures,
                              total_wall_s=time.monotonic() - t0, command=command_line(argv),
                              seed=args.seed, count=args.count)
        say(f'wrote {args.markdown}')
    elif args.markdown is not None:
        write_markdown(args.markdown, suite=suite, rows=rows, model_runs=model_runs,
                       figures=figures, total_wall_s=time.monotonic() - t0,
                       command=command_line(argv), compare=compare)
        say(f'wrote {args.markdown}')
    return code


if __name__ == '__main__':
    sys.exit(main())

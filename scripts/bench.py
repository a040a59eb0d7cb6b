#!/usr/bin/env python3
"""Benchmarks of the numba cores: field evaluations, one flight, a batch of flights.

Usage::

    python scripts/bench.py                    # full run, readable table
    python scripts/bench.py --quick            # fewer repeats
    python scripts/bench.py --json out/bench.json
    python scripts/bench.py --only sim_rtf_single apf_evals_per_s

Every benchmark compiles (warms up) before it is timed, repeats its measurement and reports the
best repeat (the least disturbed by other processes on the machine); the median is kept beside it
in the JSON details. Wall time comes from ``time.perf_counter``; simulated time from the runner's
results, never from the clock.

Benchmarks are named functions in :data:`BENCHMARKS` (in-process cores) and
:data:`GRAPH_BENCHMARKS` (the three-node ROS graph, run with ``--graph``). Each takes a
:class:`BenchConfig` and returns a :class:`BenchResult`; adding one is adding an entry. The graph
benchmarks ``graph_rtf_fast`` and ``graph_latency_p99_ms`` belong in ``GRAPH_BENCHMARKS``.

JSON keys read by other tools (top level): ``apf_evals_per_s`` (object keyed by obstacle count
"2", "10", "100", "1000"), ``sim_rtf_single``, ``batch_scenario_s_per_s``. ``details`` holds the
per-benchmark measurements, ``environment`` the machine and library versions. Graph keys:
``graph_rtf_fast``, ``graph_latency_p99_ms`` (planner RViz topics on, the default),
``graph_latency_p99_ms_viz_off`` (off) and ``graph_latency_p99_ms_recording`` (with --record).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import numba
import numpy as np

from apf_experiments.core.runner import FlightSetup, fly, fly_batch
from apf_msgs_py.core.obstacles import ObstacleSet, ObstacleSpec, cylinder, min_clearance
from apf_msgs_py.core.rates import LoopRates
from apf_msgs_py.core.vehicle import IW1, IW4
from apf_planner.core.fields import Method, command
from apf_planner.core.params import ApfParams
from quad_controller.core.controller import control
from quad_sim.core.dynamics import initial_state, rk4_steps
from quad_sim.core.scenario import builtin_scenario, paper_suite

SEED = 20240611
"""Seed of every random draw in the benchmarks."""

OBSTACLE_COUNTS = (2, 10, 100, 1000)
"""Obstacle counts of ``apf_evals_per_s``."""
OBSTACLE_FIELD_HALF_WIDTH_M = 10.0
"""Random obstacles are drawn in a square of this half width around the evaluation point, m."""
POINT_OBSTACLE_SHARE = 0.5
"""Share of the random obstacles that are the paper's points (radius 0); the rest are poles."""
MAX_POLE_RADIUS_M = 1.0
"""Radius of the random poles is uniform in (0, this], m."""
EVAL_POINT = np.array([0.0, 0.0, 2.0])
"""Where the field is evaluated (ENU m); obstacles are kept clear of it."""
EVAL_GOAL = np.array([6.0, -4.0, 2.0])
"""Goal of the field evaluations (ENU m)."""
EVAL_CLEARANCE_M = 0.5
"""Random obstacles keep at least this distance from the evaluation point and goal, m."""

DEMO_SCENARIO = 'demo'
BATCH_SIZE = 1000
"""Scenarios per batch for ``batch_scenario_s_per_s``."""
BATCH_START_JITTER_M = 0.3
"""Standard deviation of the horizontal jitter added to the tiled paper start points, m."""

TARGETS = {
    'apf_evals_per_s': ('10', 100_000.0),
    'sim_rtf_single': (None, 50.0),
    'batch_scenario_s_per_s': (None, 20_000.0),
    'graph_rtf_fast': (None, 4.0),
}
"""Target per benchmark: (entry of a keyed result or None, minimum value)."""
MAX_TARGETS = {'graph_latency_p99_ms': 3.0}
"""Targets that are upper bounds (strictly under)."""


@dataclass(frozen=True)
class BenchConfig:
    """How hard to measure."""

    repeats: int = 5
    """Timed repeats per measurement (the best is reported)."""
    apf_calls: int = 200_000
    """Field evaluations per repeat at the smallest obstacle count (fewer at larger counts)."""
    single_flights: int = 20
    """Flights per repeat of ``sim_rtf_single``."""
    batch_size: int = BATCH_SIZE
    graph_runs: int = 3
    """Launches per graph benchmark (RTF: the best is reported; latency: the median p99)."""

    @classmethod
    def quick(cls) -> BenchConfig:
        return cls(repeats=2, apf_calls=50_000, single_flights=5, graph_runs=1)


@dataclass
class BenchResult:
    """One benchmark's headline value (a number or an object of numbers) and its details."""

    value: float | dict[str, float]
    unit: str
    details: dict[str, Any] = field(default_factory=dict)


def _best_and_median(samples: list[float]) -> tuple[float, float]:
    return max(samples), statistics.median(samples)


# --------------------------------------------------------------------------------------------
# In-process benchmarks
# --------------------------------------------------------------------------------------------


def random_obstacles(count: int, rng: np.random.Generator) -> ObstacleSet:
    """``count`` vertical poles around :data:`EVAL_POINT`: about half are the paper's points
    (radius 0), the rest cylinders of random radius; none within :data:`EVAL_CLEARANCE_M` of
    the evaluation point or the goal."""
    specs: list[ObstacleSpec] = []
    while len(specs) < count:
        xy = EVAL_POINT[:2] + rng.uniform(-OBSTACLE_FIELD_HALF_WIDTH_M,
                                          OBSTACLE_FIELD_HALF_WIDTH_M, 2)
        radius = 0.0 if rng.random() < POINT_OBSTACLE_SHARE else \
            rng.uniform(0.0, MAX_POLE_RADIUS_M)
        if min(np.linalg.norm(xy - EVAL_POINT[:2]), np.linalg.norm(xy - EVAL_GOAL[:2])) \
                < radius + EVAL_CLEARANCE_M:
            continue
        specs.append(cylinder(xy, radius))
    return ObstacleSet.of(specs)


def bench_apf_evals(cfg: BenchConfig) -> BenchResult:
    """Velocity commands per second (New APF) at one point, called from Python."""
    rng = np.random.default_rng(SEED)
    prm = ApfParams().as_array()
    method = int(Method.NEW)
    p = EVAL_POINT.copy()
    goal = EVAL_GOAL.copy()
    value: dict[str, float] = {}
    details: dict[str, Any] = {}
    for count in OBSTACLE_COUNTS:
        obstacles = random_obstacles(count, rng)
        rows, vertices = obstacles.rows, obstacles.vertices
        command(method, prm, p, goal, rows, vertices)  # compile
        calls = max(1000, cfg.apf_calls // max(1, count // 10))
        rates = []
        for _ in range(cfg.repeats):
            t0 = time.perf_counter()
            for _ in range(calls):
                command(method, prm, p, goal, rows, vertices)
            rates.append(calls / (time.perf_counter() - t0))
        best, median = _best_and_median(rates)
        value[str(count)] = best
        details[str(count)] = {'best': best, 'median': median, 'calls_per_repeat': calls,
                               'ns_per_call_best': 1e9 / best}
    return BenchResult(value, 'evaluations/s', details)


def bench_sim_single(cfg: BenchConfig) -> BenchResult:
    """Simulated s per wall s of one 6-DOF flight of the demo scene at the default rates."""
    scenario = builtin_scenario(DEMO_SCENARIO)
    test = scenario.tests[0]
    setup = FlightSetup(method=Method.parse(scenario.method), time_limit_s=scenario.time_limit_s)
    first = time.perf_counter()
    result = fly(test.start, test.goal, scenario.obstacles, setup)  # compile (or load cache)
    first_s = time.perf_counter() - first
    rates = []
    for _ in range(cfg.repeats):
        sim_s = 0.0
        t0 = time.perf_counter()
        for _ in range(cfg.single_flights):
            sim_s += fly(test.start, test.goal, scenario.obstacles, setup).sim_time_s
        rates.append(sim_s / (time.perf_counter() - t0))
    best, median = _best_and_median(rates)
    rl = setup.rates
    return BenchResult(best, 'sim s / wall s', {
        'best': best, 'median': median, 'scenario': DEMO_SCENARIO,
        'outcome': result.outcome.name, 'sim_time_s': result.sim_time_s,
        'flights_per_repeat': cfg.single_flights, 'first_call_wall_s': first_s,
        'physics_hz': 1.0 / rl.physics_dt_s, 'control_hz': rl.control_rate_hz,
        'plan_hz': rl.plan_rate_hz,
    })


def paper_batch(size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray,
                                                              list[ObstacleSet], list[Method]]:
    """The paper's 48 rows (Tables I-VIII) tiled to ``size`` flights, each start jittered
    horizontally by N(0, :data:`BATCH_START_JITTER_M`)."""
    starts, goals, sets, methods = [], [], [], []
    for scenario in paper_suite():
        for test in scenario.tests:
            starts.append(test.start)
            goals.append(test.goal)
            sets.append(scenario.obstacles)
            methods.append(Method.parse(scenario.method))
    idx = np.arange(size) % len(starts)
    batch_starts = np.array(starts)[idx]
    batch_starts[:, :2] += rng.normal(0.0, BATCH_START_JITTER_M, (size, 2))
    return (batch_starts, np.array(goals)[idx], [sets[i] for i in idx],
            [methods[i] for i in idx])


def bench_batch(cfg: BenchConfig) -> BenchResult:
    """Scenario-seconds per wall second of ``fly_batch`` over the jittered paper rows."""
    rng = np.random.default_rng(SEED)
    starts, goals, sets, methods = paper_batch(cfg.batch_size, rng)
    fly_batch(starts[:2], goals[:2], sets[:2], methods=methods[:2])  # compile
    rates = []
    scenario_s = 0.0
    outcomes: dict[str, int] = {}
    for _ in range(cfg.repeats):
        t0 = time.perf_counter()
        results = fly_batch(starts, goals, sets, methods=methods)
        wall = time.perf_counter() - t0
        scenario_s = sum(r.sim_time_s for r in results)
        rates.append(scenario_s / wall)
    for r in results:
        outcomes[r.outcome.name] = outcomes.get(r.outcome.name, 0) + 1
    best, median = _best_and_median(rates)
    return BenchResult(best, 'scenario s / wall s', {
        'best': best, 'median': median, 'scenarios': cfg.batch_size,
        'scenario_s_per_batch': scenario_s, 'wall_s_best': scenario_s / best,
        'numba_threads': numba.get_num_threads(), 'outcomes': outcomes,
    })


COARSE_PHYSICS_DT_S = 0.004
"""Physics step of ``batch_scenario_s_per_s_dt4ms``: one RK4 step per controller tick
(docs/design.md §5: 1, 2 or 5 ms change no outcome of the paper's scenes)."""


def bench_batch_coarse(cfg: BenchConfig) -> BenchResult:
    """``batch_scenario_s_per_s`` with :data:`COARSE_PHYSICS_DT_S` physics (for comparison)."""
    rng = np.random.default_rng(SEED)
    starts, goals, sets, methods = paper_batch(cfg.batch_size, rng)
    setup = FlightSetup(rates=LoopRates(physics_dt_s=COARSE_PHYSICS_DT_S))
    fly_batch(starts[:2], goals[:2], sets[:2], setup, methods=methods[:2])  # compile
    rates = []
    for _ in range(cfg.repeats):
        t0 = time.perf_counter()
        results = fly_batch(starts, goals, sets, setup, methods=methods)
        wall = time.perf_counter() - t0
        rates.append(sum(r.sim_time_s for r in results) / wall)
    best, median = _best_and_median(rates)
    return BenchResult(best, 'scenario s / wall s', {
        'best': best, 'median': median, 'scenarios': cfg.batch_size,
        'physics_dt_s': COARSE_PHYSICS_DT_S})


@numba.njit(cache=True)
def _time_rk4(state, veh, dt_s, per_control, n):  # type: ignore[no-untyped-def]
    rotor = state[IW1:IW4 + 1].copy()
    for _ in range(n):
        state = rk4_steps(state, rotor, veh, dt_s, per_control)
    return state


@numba.njit(cache=True)
def _time_control(ctrl, veh, state, dt_s, n):  # type: ignore[no-untyped-def]
    v_sp = np.array([1.0, 0.0, 0.0])
    yaw_ref = 0.0
    acc = 0.0
    for _ in range(n):
        rotor, yaw_ref = control(ctrl, veh, state, v_sp, 0.0, yaw_ref, dt_s)
        acc += rotor[0]
    return acc


@numba.njit(cache=True)
def _time_clearance(rows, vertices, p, n):  # type: ignore[no-untyped-def]
    acc = 0.0
    for _ in range(n):
        acc += min_clearance(rows, vertices, p)
    return acc


@numba.njit(cache=True)
def _time_command(method, prm, p, goal, rows, vertices, n):  # type: ignore[no-untyped-def]
    acc = 0.0
    for _ in range(n):
        acc += command(method, prm, p, goal, rows, vertices)[0]
    return acc


def bench_loop_profile(cfg: BenchConfig) -> BenchResult:
    """Where one simulated second of the closed loop goes: ns per call of each kernel inside
    numba (demo scene) times its calls per simulated second, in microseconds."""
    scenario = builtin_scenario(DEMO_SCENARIO)
    test = scenario.tests[0]
    setup = FlightSetup(method=Method.parse(scenario.method))
    rl = setup.rates
    rows = np.ascontiguousarray(scenario.obstacles.rows)
    vertices = np.ascontiguousarray(scenario.obstacles.vertices)
    state = initial_state(test.start, 0.0, setup.vehicle)
    veh = setup.vehicle.as_array()
    ctrl = setup.controller.as_array()
    apf = setup.apf.as_array()
    p = state[0:3].copy()
    control_dt = rl.physics_dt_s * rl.physics_per_control
    n = max(1000, cfg.apf_calls)
    kernels = {
        'rk4_steps (one control period)': (
            rl.control_rate_hz,
            lambda k: _time_rk4(state, veh, rl.physics_dt_s, rl.physics_per_control, k)),
        'control': (rl.control_rate_hz, lambda k: _time_control(ctrl, veh, state, control_dt, k)),
        'min_clearance': (rl.control_rate_hz, lambda k: _time_clearance(rows, vertices, p, k)),
        'command': (rl.plan_rate_hz,
                    lambda k: _time_command(int(setup.method), apf, p, test.goal, rows, vertices,
                                            k)),
    }
    ns: dict[str, float] = {}
    us_per_sim_s: dict[str, float] = {}
    for name, (calls_per_s, run) in kernels.items():
        run(10)  # compile
        best = math.inf
        for _ in range(cfg.repeats):
            t0 = time.perf_counter()
            run(n)
            best = min(best, (time.perf_counter() - t0) / n)
        ns[name] = best * 1e9
        us_per_sim_s[name] = best * calls_per_s * 1e6
    total = sum(us_per_sim_s.values())
    share = {name: v / total for name, v in us_per_sim_s.items()}
    return BenchResult(us_per_sim_s, 'us per simulated s (one core)', {
        'ns_per_call': ns, 'share': share, 'total_us_per_sim_s': total,
        'predicted_rtf_one_core': 1e6 / total})


BENCHMARKS: dict[str, Callable[[BenchConfig], BenchResult]] = {
    'apf_evals_per_s': bench_apf_evals,
    'sim_rtf_single': bench_sim_single,
    'batch_scenario_s_per_s': bench_batch,
    'batch_scenario_s_per_s_dt4ms': bench_batch_coarse,
    'loop_profile_us_per_sim_s': bench_loop_profile,
}
"""In-process benchmarks, by JSON key, in the order they run."""

GRAPH_DOMAIN_ID = 90
"""ROS domain of the graph benchmarks."""
GRAPH_LATENCY_SIM_S = 10.0
"""Simulated (= wall, at real time) seconds of the latency run."""
LATENCY_LINE = re.compile(r'latency odom->rotor command: n=(\d+) median=([\d.]+) ms '
                          r'p99=([\d.]+) ms max=([\d.]+) ms')


def _launch(out: Path, *flags: str) -> dict[str, Any]:
    """Run ``scripts/launch.py`` on the demo scene; return its summary and the sim's log."""
    cmd = [sys.executable, str(Path(__file__).with_name('launch.py')), '--goal',
           *(str(v) for v in builtin_scenario(DEMO_SCENARIO).tests[0].goal),
           '--domain-id', str(GRAPH_DOMAIN_ID), '--out', str(out), *flags]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    summary_path = out / 'summary.json'
    if not summary_path.exists():
        raise RuntimeError(f'launch.py wrote no summary (exit {proc.returncode}):\n'
                           f'{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}')
    summary = json.loads(summary_path.read_text())
    summary['sim_log'] = (out / 'logs' / 'quad_sim.log').read_text()
    return summary


def bench_graph_rtf_fast(cfg: BenchConfig) -> BenchResult:
    """Simulated s per wall s of the three-process graph in lockstep on the demo flight
    (1 kHz physics, 250 Hz control, 50 Hz planning), and its outcome against in-process: the
    best of ``cfg.graph_runs`` launches (a shared machine only ever slows a run down)."""
    sc = builtin_scenario(DEMO_SCENARIO)
    ref = fly(sc.tests[0].start, sc.tests[0].goal, sc.obstacles,
              FlightSetup(method=Method.parse(sc.method)))
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = _launch(Path(tmp), '--fast', '--exit-on-reached')
        runs.append({'rtf': s['flight_sim_s'] / s['flight_wall_s'], 'outcome': s['outcome'],
                     'time_to_goal_s': s['time_to_goal_s'], 'path_length_m': s['path_length_m'],
                     'flight_sim_s': s['flight_sim_s'], 'flight_wall_s': s['flight_wall_s']})
    rates = [r['rtf'] for r in runs]
    best, median = _best_and_median(rates)
    return BenchResult(best, 'simulated s / wall s', {
        'best': best, 'median': median, 'runs': runs,
        'in_process_outcome': ref.outcome.value,
        'outcomes_equal': all(r['outcome'] == ref.outcome.value for r in runs),
        'in_process_time_to_goal_s': ref.time_to_goal_s,
        'in_process_path_length_m': ref.path_length_m})


def _latency(cfg: BenchConfig, *flags: str) -> BenchResult:
    """p99 of the simulator's odometry-to-rotor-command latency over a real-time flight: the
    median over ``cfg.graph_runs`` launches (a tail is what is measured; a best-of would hide
    it)."""
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = _launch(Path(tmp), '--rtf', '1', '--time-limit', str(GRAPH_LATENCY_SIM_S),
                        *flags)
        match = LATENCY_LINE.search(s['sim_log'])
        if match is None:
            raise RuntimeError('the simulator reported no latency line')
        n, median, p99, worst = match.groups()
        runs.append({'samples': int(n), 'median_ms': float(median), 'p99_ms': float(p99),
                     'max_ms': float(worst)})
    p99s = sorted(r['p99_ms'] for r in runs)
    return BenchResult(p99s[len(p99s) // 2], 'ms', {'runs': runs, 'flags': list(flags)})


def bench_graph_latency(cfg: BenchConfig) -> BenchResult:
    """Odometry stamp (publish) to rotor command receipt at the simulator, wall ms, p99, in
    real-time mode: the simulator measures each answered odometry. The planner publishes its
    RViz topics (``path``, ``planner_markers``), as by default."""
    return _latency(cfg)


def bench_graph_latency_viz_off(cfg: BenchConfig) -> BenchResult:
    """``graph_latency_p99_ms`` with the planner's RViz topics switched off (``viz.enabled``
    false): the difference is what publishing them costs the control loop."""
    return _latency(cfg, '-p', 'apf_planner:viz.enabled=false')


def bench_graph_latency_recording(cfg: BenchConfig) -> BenchResult:
    """``graph_latency_p99_ms`` with the flight recorded (``--record``): what the recorder
    costs the control loop."""
    with tempfile.TemporaryDirectory() as tmp:
        return _latency(cfg, '--record', str(Path(tmp) / 'bag'))


GRAPH_BENCHMARKS: dict[str, Callable[[BenchConfig], BenchResult]] = {
    'graph_rtf_fast': bench_graph_rtf_fast,
    'graph_latency_p99_ms': bench_graph_latency,
    'graph_latency_p99_ms_viz_off': bench_graph_latency_viz_off,
    'graph_latency_p99_ms_recording': bench_graph_latency_recording,
}
"""Benchmarks of the three-node ROS graph, run with ``--graph`` (they start processes)."""


# --------------------------------------------------------------------------------------------
# Reporting
# --------------------------------------------------------------------------------------------


def environment() -> dict[str, Any]:
    return {
        'python': platform.python_version(),
        'numpy': np.__version__,
        'numba': numba.__version__,
        'numba_threads': numba.get_num_threads(),
        'numba_threading_layer': getattr(numba.config, 'THREADING_LAYER', 'unknown'),
        'cpu_count': os.cpu_count(),
        'machine': platform.machine(),
        'processor': platform.processor() or platform.machine(),
        'timing': 'best of repeats (median in details)',
    }


def _format(value: float) -> str:
    return f'{value:,.0f}' if value >= 100 else f'{value:,.2f}'


def _verdict(name: str, value: float | dict[str, float]) -> str:
    if name in MAX_TARGETS and not isinstance(value, dict):
        bound = MAX_TARGETS[name]
        return f'target < {_format(bound)}: {"ok" if value < bound else "ABOVE"}'
    if name not in TARGETS:
        return ''
    entry, target = TARGETS[name]
    if isinstance(value, dict):
        got = value[entry] if entry is not None else min(value.values())
    else:
        got = value
    where = f' at {entry}' if entry is not None else ''
    return f'target >= {_format(target)}{where}: {"ok" if got >= target else "BELOW"}'


def print_table(results: dict[str, BenchResult]) -> None:
    lines = []
    for name, res in results.items():
        if isinstance(res.value, dict):
            lines.append(f'{name} ({res.unit})  {_verdict(name, res.value)}')
            for key, v in res.value.items():
                lines.append(f'    {key:<32} {_format(v):>14}')
        else:
            lines.append(f'{name:<26} {_format(res.value):>14}  {res.unit}  '
                         f'{_verdict(name, res.value)}')
    print('\n'.join(lines))


def main(argv: list[str] | None = None) -> int:
    names = list(BENCHMARKS) + list(GRAPH_BENCHMARKS)
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the results to FILE')
    parser.add_argument('--quick', action='store_true', help='fewer repeats (a rough figure)')
    parser.add_argument('--only', nargs='+', choices=names, metavar='NAME',
                        help=f'run only these benchmarks ({", ".join(names)})')
    parser.add_argument('--graph', action='store_true',
                        help='also run the ROS graph benchmarks (GRAPH_BENCHMARKS)')
    args = parser.parse_args(argv)

    cfg = BenchConfig.quick() if args.quick else BenchConfig()
    env = environment()
    print(f"numba {env['numba']} ({env['numba_threads']} threads, layer "
          f"{env['numba_threading_layer']}), numpy {env['numpy']}, python {env['python']}, "
          f"{env['cpu_count']} CPUs; {cfg.repeats} repeats, best reported")

    selected = dict(BENCHMARKS)
    if args.graph:
        selected.update(GRAPH_BENCHMARKS)
    if args.only:
        selected = {n: f for n, f in {**BENCHMARKS, **GRAPH_BENCHMARKS}.items()
                    if n in args.only}
    results: dict[str, BenchResult] = {}
    for name, bench in selected.items():
        t0 = time.perf_counter()
        results[name] = bench(cfg)
        results[name].details['benchmark_wall_s'] = time.perf_counter() - t0
    print_table(results)
    if args.graph and not GRAPH_BENCHMARKS:
        print('graph benchmarks: none registered yet (graph_rtf_fast, graph_latency_p99_ms)')
    elif not args.graph:
        print('graph benchmarks: see --graph')

    if args.json:
        doc: dict[str, Any] = {name: res.value for name, res in results.items()}
        doc['units'] = {name: res.unit for name, res in results.items()}
        doc['details'] = {name: res.details for name, res in results.items()}
        doc['environment'] = env
        doc['config'] = {'quick': args.quick, 'repeats': cfg.repeats, 'seed': SEED}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + '\n', encoding='utf-8')
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

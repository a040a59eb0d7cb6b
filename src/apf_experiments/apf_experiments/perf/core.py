"""In-process benchmarks of the numba cores: field evaluations, one flight, a batch of flights,
where one simulated second of the closed loop goes, and perception (one LiDAR scan, one map
update, one planner command from the map).

Each benchmark takes a :class:`~apf_experiments.perf.results.BenchConfig` and returns a
:class:`~apf_experiments.perf.results.BenchResult`; :data:`BENCHMARKS` lists them by their
``out/bench.json`` key. Wall time comes from ``time.perf_counter``; simulated time from the
runner's results, never from the clock. The ``_time_*`` kernels are numba loops over one kernel
each, so that a call's cost is measured without Python's call overhead.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numba
import numpy as np

from apf_experiments.perf.results import (
    SEED,
    BenchConfig,
    Benchmark,
    BenchResult,
    best_and_median,
)
from apf_experiments.perf.sweep import (
    bench_sweep_ratio,
    bench_sweep_serial,
    bench_sweep_workers2,
)
from apf_experiments.sim.runner import FlightSetup, fly, fly_batch
from apf_experiments.sim.swarm_runner import fly_swarm
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import ObstacleSet, ObstacleSpec, cylinder, min_clearance
from apf_msgs_py.core.rates import LoopRates
from apf_msgs_py.core.vehicle import IW1, IW4, POSITION
from apf_planner.core.fields import Method, command
from apf_planner.core.local_map import LocalMap, MapParams
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import RobustPlanner
from quad_controller.core.controller import control
from quad_sim.core.dynamics import initial_state, rk4_steps
from quad_sim.core.lidar import Lidar, scan_ranges
from quad_sim.core.scenario import builtin_scenario, paper_suite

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
BATCH_START_JITTER_M = 0.3
"""Standard deviation of the horizontal jitter added to the tiled paper start points, m."""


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
        best, median = best_and_median(rates)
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
    best, median = best_and_median(rates)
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
    best, median = best_and_median(rates)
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
    best, median = best_and_median(rates)
    return BenchResult(best, 'scenario s / wall s', {
        'best': best, 'median': median, 'scenarios': cfg.batch_size,
        'physics_dt_s': COARSE_PHYSICS_DT_S})


@numba.njit(cache=True)
def _time_rk4(state, veh, dt_s, per_control, n):
    rotor = state[IW1:IW4 + 1].copy()
    for _ in range(n):
        state = rk4_steps(state, rotor, veh, dt_s, per_control)
    return state


@numba.njit(cache=True)
def _time_control(ctrl, veh, state, dt_s, n):
    v_sp = np.array([1.0, 0.0, 0.0])
    yaw_ref = 0.0
    acc = 0.0
    for _ in range(n):
        rotor, yaw_ref = control(ctrl, veh, state, v_sp, 0.0, yaw_ref, dt_s)
        acc += rotor[0]
    return acc


@numba.njit(cache=True)
def _time_clearance(rows, vertices, p, n):
    acc = 0.0
    for _ in range(n):
        acc += min_clearance(rows, vertices, p)
    return acc


@numba.njit(cache=True)
def _time_command(method, prm, p, goal, rows, vertices, n):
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
    p = state[POSITION].copy()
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


SWARM_SCENARIO = 'swap_16'
"""The scene of ``swarm_vehicle_s_per_s``: the 16-vehicle antipodal swap."""


def bench_swarm(cfg: BenchConfig) -> BenchResult:
    """Simulated vehicle-seconds per wall second of the 16-vehicle swap in process
    (:func:`apf_experiments.sim.swarm_runner.fly_swarm`, one core: the vehicles of a test
    share one loop), its scenario's method (``robust``)."""
    scenario = builtin_scenario(SWARM_SCENARIO)
    tasks = scenario.tests[0].tasks
    starts = [t.start for t in tasks]
    goals = [t.goal for t in tasks]
    setup = FlightSetup(method=Method.parse(scenario.method), time_limit_s=scenario.time_limit_s,
                        record_every_s=0.0)
    first = time.perf_counter()
    result = fly_swarm(starts, goals, scenario.obstacles, setup)  # compile (or load cache)
    first_s = time.perf_counter() - first
    rates = []
    for _ in range(cfg.repeats):
        t0 = time.perf_counter()
        res = fly_swarm(starts, goals, scenario.obstacles, setup)
        rates.append(len(tasks) * res.sim_time_s / (time.perf_counter() - t0))
    best, median = best_and_median(rates)
    return BenchResult(best, 'vehicle s / wall s', {
        'best': best, 'median': median, 'scenario': SWARM_SCENARIO, 'vehicles': len(tasks),
        'outcome': result.outcome.name, 'sim_time_s': result.sim_time_s,
        'min_separation_m': result.min_separation_m, 'first_call_wall_s': first_s,
    })


LIDAR_OBSTACLES = 50
"""Obstacles of the perception benchmarks' scene (:func:`random_obstacles`)."""
MAP_WARM_SCANS = 10
"""Scans integrated into the map (from points along a line) before one is timed."""


def _perception_scene() -> tuple[ObstacleSet, np.ndarray, np.ndarray]:
    """The scene, sensor spec and map parameters of the perception benchmarks."""
    obstacles = random_obstacles(LIDAR_OBSTACLES, np.random.default_rng(SEED))
    return obstacles, LidarSpec().as_array(), MapParams().as_array()


CPU_MS: dict[str, float] = {}
"""The last :func:`_best_ms`'s best CPU time per call (``time.process_time``), ms: on a
loaded machine wall time also counts the waits for a core."""


def _best_ms(run: Any, calls: int, repeats: int) -> tuple[float, float]:
    """Best and median wall ms per call of ``run`` over ``repeats`` timed loops."""
    samples = []
    cpu = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        c0 = time.process_time()
        for _ in range(calls):
            run()
        cpu.append((time.process_time() - c0) / calls)
        samples.append(calls / (time.perf_counter() - t0))
    best, median = best_and_median(samples)
    CPU_MS['last'] = 1e3 * min(cpu)
    return 1e3 / best, 1e3 / median


def bench_lidar_scan(cfg: BenchConfig) -> BenchResult:
    """One scan of the default LiDAR (Ouster OS0-32: 32 x 1024 beams, noise on) among 50 obstacles
    (about half the paper's points, half poles up to 1 m), level, 2 m up: ms. Target: under a
    tenth of the 100 ms scan period, on one core."""
    obstacles, spec, _ = _perception_scene()
    ranges = np.empty((LidarSpec().channels, LidarSpec().columns))
    eye = np.eye(3)
    p = EVAL_POINT.copy()
    scan_ranges(spec, obstacles.rows, obstacles.vertices, 0.0, p, eye, 0, ranges)  # compile
    best, median = _best_ms(lambda: scan_ranges(spec, obstacles.rows, obstacles.vertices, 0.0,
                                                p, eye, 1, ranges), 20, cfg.repeats)
    return BenchResult(best, 'ms per scan', {
        'best': best, 'median': median, 'cpu_ms': CPU_MS['last'], 'obstacles': LIDAR_OBSTACLES,
        'beams': int(ranges.size), 'returns': int(np.isfinite(ranges).sum()),
        'target_ms': 1e3 / LidarSpec().rate_hz / 10.0})


def bench_map_update(cfg: BenchConfig) -> BenchResult:
    """Integrating one default scan (its cloud in odom, binned into the beams as the planner
    node does) into a map holding the ten scans before it: ms. Target: under 5 ms."""
    obstacles, spec, _ = _perception_scene()
    lidar = Lidar()
    local = LocalMap()
    eye = np.eye(3)
    for k in range(MAP_WARM_SCANS):
        o = EVAL_POINT + np.array([-2.0 + 0.2 * k, 0.0, 0.0])
        local.integrate(lidar.points(obstacles, 0.0, o, eye, k) + o, o, eye, 0.1 * k, 0.0)
    o = EVAL_POINT.copy()
    cloud = lidar.points(obstacles, 0.0, o, eye, MAP_WARM_SCANS) + o
    t = [0.1 * MAP_WARM_SCANS]

    def once() -> None:
        t[0] += 1e-6  # the same scan again, a microsecond later: nothing decays
        local.integrate(cloud, o, eye, t[0], 0.0)

    once()
    best, median = _best_ms(once, 10, cfg.repeats)
    return BenchResult(best, 'ms per scan', {
        'best': best, 'median': median, 'cpu_ms': CPU_MS['last'], 'points': len(cloud),
        'cells': local.cells,
        'clusters': local.clusters, 'hard_rows': len(local.hard_set()), 'target_ms': 5.0})


def bench_apf_eval_map(cfg: BenchConfig) -> BenchResult:
    """One planner command from the map of :func:`bench_map_update`'s scene: the field set
    (nearest point per cluster) and the robust method's command (New APF, the safety filter
    over the hard set): us. Target: under 200 us."""
    obstacles, _, _ = _perception_scene()
    lidar = Lidar()
    local = LocalMap()
    eye = np.eye(3)
    for k in range(MAP_WARM_SCANS + 1):
        o = EVAL_POINT + np.array([-2.0 + 0.2 * k, 0.0, 0.0])
        local.integrate(lidar.points(obstacles, 0.0, o, eye, k) + o, o, eye, 0.1 * k, 0.0)
    prm = ApfParams().as_array()
    planner = RobustPlanner()
    p = EVAL_POINT.copy()
    goal = EVAL_GOAL.copy()
    hard = local.hard_set()
    reach = ApfParams().influence_radius_m

    def once() -> None:
        planner.command(prm, 0.0, p, goal, local.field_set(p, reach), hard=hard)

    once()
    calls = max(100, cfg.apf_calls // 200)
    best_ms, median_ms = _best_ms(once, calls, cfg.repeats)
    return BenchResult(best_ms * 1e3, 'us per command', {
        'best': best_ms * 1e3, 'median': median_ms * 1e3, 'cpu_us': CPU_MS['last'] * 1e3,
        'hard_rows': len(hard),
        'clusters': local.clusters, 'target_us': 200.0})


BENCHMARKS: dict[str, Benchmark] = {
    'apf_evals_per_s': bench_apf_evals,
    'sim_rtf_single': bench_sim_single,
    'batch_scenario_s_per_s': bench_batch,
    'batch_scenario_s_per_s_dt4ms': bench_batch_coarse,
    'swarm_vehicle_s_per_s': bench_swarm,
    'loop_profile_us_per_sim_s': bench_loop_profile,
    'sweep_flights_per_s': bench_sweep_serial,
    'sweep_flights_per_s_workers2': bench_sweep_workers2,
    'sweep_workers2_ratio': bench_sweep_ratio,
    'lidar_scan_ms': bench_lidar_scan,
    'map_update_ms': bench_map_update,
    'apf_eval_map_us': bench_apf_eval_map,
}
"""In-process benchmarks, by JSON key, in the order they run."""

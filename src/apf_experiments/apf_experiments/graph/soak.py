"""A long run of one graph: does it stay flat? (The library behind ``scripts/soak.py``.)

One graph (simulator, planner, controller, as processes; lockstep fast mode) flies in one random
world (:func:`apf_experiments.worlds.generator.random_world`) for a given number of simulated
hours.
The first goal is the world's own; whenever a goal ends (reached, or stuck or still tracking at
its time limit) the next one is drawn between free points of the world, and sent. The run
reports the goals sent and reached and their outcomes, each node's resident memory (``VmRSS`` of
``/proc/PID/status``) at the start, along the way and at the end, the deadline misses the
controller logs (lockstep fallbacks, position holds), the log lines per node, and the nodes that
died, then judges it against the criteria of issue #12 (:data:`CRITERIA`).

Choices (stated here and in the README, "Long runs"):

- A goal is drawn uniformly in the world's box (x, y inside the square by
  ``WorldParams.edge_margin_m``, z in ``WorldParams.z_range_m``), at least
  ``min_goal_distance_m`` (4 m) from the vehicle, at least ``WorldParams.goal_clearance_m``
  (0.8 m) from every obstacle where it is now, and with a collision-free path from the vehicle's
  position through the static obstacles by the world generator's own grid check
  (:func:`apf_experiments.worlds.rules.free_path`). Up to :data:`GOAL_DRAWS` draws; if none
  has a free path (the vehicle may have ended stuck in a trap), the last free point is sent and
  marked unreachable. So the goals judged are those the grid says are reachable.
- A goal ends when the flight monitor says REACHED, or at the world's ``time_limit_s`` (60 s),
  as a flight of the in-process runner does: STUCK is a state, not an end (the robust method
  escapes from it), so a goal that is stuck at its limit ends STUCK, one still moving TIMEOUT.
  The outcome is :func:`~apf_msgs_py.core.progress.classify_outcome` of the monitor's state and
  its collision verdict over that goal, the rule every backend uses.
- The goal in flight when the soak's time is up is not judged (``cut``: it had no chance to end);
  so is the one in flight on Ctrl-C or SIGTERM, after which the run is reported as it stands
  (``interrupted``).
- Memory is read right after the graph connects (the nodes have compiled or loaded their
  kernels by then) and after the last goal, before the nodes are stopped.
- Deadline misses are the controller's log lines :data:`FALLBACK_LINE` (lockstep: the planner
  was gone and the controller answered an odometry without its setpoint) and
  :data:`HOLD_LINE` (no setpoint within ``setpoint_timeout_s``: it held position).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import time
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException

from apf_experiments.graph.flight_monitor import FlightMonitor
from apf_experiments.worlds.generator import random_world
from apf_experiments.worlds.rules import WorldParams, free_path, is_moving
from apf_msgs_py import names
from apf_msgs_py.core.obstacles import ObstacleSet, min_clearance
from apf_msgs_py.core.progress import FlightState, Outcome, classify_outcome
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_msgs_py.launching import DomainLease, Graph
from quad_sim.core.scenario import Scenario, obstacle_geometry, scenario_to_yaml

SOAK_DOMAIN_IDS = tuple(range(200, 220))
"""Domain ids the soak leases when none is given (the tests use 100-199, the ROS backend 60-99)."""
MEMORY_GROWTH_LIMIT_MB = 20.0
"""Criterion: each node's resident memory grows by less than this over the run (issue #12)."""
MIN_GOAL_DISTANCE_M = 4.0
"""A new goal is at least this far from the vehicle."""
GOAL_DRAWS = 50
"""Random points tried for a reachable goal before an unreachable one is sent."""
RSS_SAMPLE_PERIOD_S = 300.0
"""Simulated seconds between memory samples along the run."""
CONNECT_TIMEOUT_S = 180.0
"""Wall seconds the graph gets to connect (a cold Numba cache compiles the kernels first)."""
SPIN_S = 0.05
FALLBACK_LINE = 'lockstep fallback'
"""What the controller logs when it answers an odometry without the planner's setpoint in
lockstep (the planner is gone)."""
HOLD_LINE = 'no setpoint for'
"""What the controller logs when it holds position because its setpoints stopped (not the hold
before the first setpoint, ``no setpoint yet``)."""
CRITERIA = ('no_node_died', 'memory_flat', 'no_deadline_miss', 'reachable_goals_reached')
"""The report's ``criteria`` keys, each true when the run met it."""


@dataclass(frozen=True)
class SoakOptions:
    """What to fly (``scripts/soak.py``'s flags)."""

    hours: float
    """Simulated hours to fly."""
    seed: int = 1
    world: int = 0
    """World ``world`` of generator ``seed`` (``random_world(seed, world)``)."""
    method: str = 'robust'
    domain_id: int | None = None
    """ROS domain id; None: lease one of :data:`SOAK_DOMAIN_IDS`."""
    out: Path = Path('out/soak')
    """Folder for the node logs and the world's scenario file."""
    min_goal_distance_m: float = MIN_GOAL_DISTANCE_M
    wall_timeout_s: float | None = None
    """Stop after this many wall seconds whatever the simulated time (None: no limit)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hours) and self.hours > 0.0):
            raise ValueError(f'hours must be finite and > 0, got {self.hours!r}')
        for name in ('seed', 'world'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{name} must be an integer >= 0, got {value!r}')
        if not (math.isfinite(self.min_goal_distance_m) and self.min_goal_distance_m >= 0.0):
            raise ValueError('min_goal_distance_m must be finite and >= 0, got '
                             f'{self.min_goal_distance_m!r}')


def rss_mb(pid: int) -> float | None:
    """Resident memory of process ``pid`` (``VmRSS``), MB (10^6 bytes); None if it is gone."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024 / 1e6
    return None


def count_lines(path: Path | None, needle: str | None = None) -> int:
    """Lines of the file at ``path`` (those containing ``needle``, if given); 0 if none."""
    if path is None or not path.exists():
        return 0
    with path.open('rb') as f:
        if needle is None:
            return sum(1 for _ in f)
        key = needle.encode()
        return sum(1 for line in f if key in line)


class GoalPicker:
    """Draws the soak's goals in a world (see the module docstring), from its own seeded stream
    (so a soak's goals follow from seed and world, given where the vehicle is)."""

    def __init__(self, scenario: Scenario, seed: int, world: int,
                 min_distance_m: float = MIN_GOAL_DISTANCE_M,
                 params: WorldParams | None = None) -> None:
        self.params = params or WorldParams()
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(world, 1)))
        specs = scenario.obstacle_specs
        self._all = scenario.obstacles
        self._static = ObstacleSet.of([g for g, s in zip(obstacle_geometry(scenario), specs,
                                                         strict=True) if not is_moving(s)])
        self.min_distance_m = min_distance_m

    def reachable(self, start: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the grid finds a collision-free path from ``start`` to ``goal``."""
        return len(free_path(self._static, start, goal, params=self.params)) >= 2

    def _free(self, goal: np.ndarray, t_s: float) -> bool:
        obs = self._all.moved(t_s) if self._all.moving else self._all
        return len(obs) == 0 or float(min_clearance(obs.rows, obs.vertices, goal)) >= \
            self.params.goal_clearance_m

    def pick(self, position: np.ndarray, t_s: float) -> tuple[np.ndarray, bool, int]:
        """A goal from ``position`` at simulated time ``t_s``: (goal, reachable, draws)."""
        p = self.params
        lo = np.array([-p.half_width_m + p.edge_margin_m, -p.half_width_m + p.edge_margin_m,
                       p.z_range_m[0]])
        hi = np.array([p.half_width_m - p.edge_margin_m, p.half_width_m - p.edge_margin_m,
                       p.z_range_m[1]])
        candidate: np.ndarray | None = None
        for draw in range(1, GOAL_DRAWS + 1):
            goal = lo + (hi - lo) * self._rng.random(3)
            if np.linalg.norm(goal - position) < self.min_distance_m or not self._free(goal, t_s):
                continue
            candidate = goal
            if self.reachable(position, goal):
                return goal, True, draw
        if candidate is None:
            raise RuntimeError(f'no free goal point in {GOAL_DRAWS} draws from '
                               f'{np.round(position, 2).tolist()}')
        return candidate, False, GOAL_DRAWS


def _rss_all(graph: Graph) -> dict[str, float | None]:
    return {name: (None if node.process is None else rss_mb(node.process.pid))
            for name, node in graph.nodes.items()}


def judge(report: dict[str, Any]) -> dict[str, bool]:
    """The criteria of issue #12 over a soak report (:data:`CRITERIA`)."""
    growth = [v['growth'] for v in report['rss_mb'].values()]
    misses = report['deadline_misses']
    return {
        'no_node_died': not report['nodes_died'],
        'memory_flat': bool(growth) and all(g is not None and g < MEMORY_GROWTH_LIMIT_MB
                                            for g in growth),
        'no_deadline_miss': misses['lockstep_fallbacks'] == 0 and misses['controller_holds'] == 0,
        'reachable_goals_reached': report['reachable_not_reached'] == 0,
    }


def run_soak(opt: SoakOptions, say: Callable[[str], None] = print) -> dict[str, Any]:
    """Fly the soak and return its report (see :func:`judge` for ``criteria``).

    Raises:
        RuntimeError: the graph did not connect.
    """
    scenario = random_world(opt.seed, opt.world)
    opt.out.mkdir(parents=True, exist_ok=True)
    world_file = opt.out / f'{scenario.name}.yaml'
    world_file.write_text(scenario_to_yaml(scenario))
    lease = DomainLease(SOAK_DOMAIN_IDS, start=os.getpid() % len(SOAK_DOMAIN_IDS)) \
        if opt.domain_id is None else None
    domain_id = opt.domain_id if lease is None else lease.domain_id
    log_dir = opt.out / 'logs'
    for old in log_dir.glob('*.log'):
        old.unlink()  # NodeProcess appends: a log of an earlier soak would count here
    picker = GoalPicker(scenario, opt.seed, opt.world, opt.min_goal_distance_m)
    # The grid check compiles its kernels on first use (a minute from a cold cache): before
    # simulated time starts, not while the vehicle waits for its next goal.
    first_reachable = picker.reachable(scenario.tests[0].start, scenario.tests[0].goal)
    graph = Graph(domain_id, {'scenario': str(world_file), 'lockstep': True},
                  {'method': opt.method}, {}, log_dir=log_dir)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    monitor = FlightMonitor('soak_monitor', context=context)
    say(f'soak: {scenario.name} ({scenario.description}); {opt.method}; {opt.hours:g} simulated '
        f'h on domain {domain_id}')
    wall0 = time.monotonic()
    previous = signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM reports as Ctrl-C does
    try:
        graph.start()
        return _fly(opt, scenario, graph, monitor, picker, first_reachable, wall0, say)
    finally:
        signal.signal(signal.SIGTERM, previous)
        graph.stop()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)
        if lease is not None:
            lease.release()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _planner_listens(monitor: FlightMonitor) -> bool:
    return any(i.node_name == names.PLANNER_NODE
               for i in monitor.get_subscriptions_info_by_topic(names.GOAL_POSE))


def _fly(opt: SoakOptions, scenario: Scenario, graph: Graph, monitor: FlightMonitor,
         picker: GoalPicker, first_reachable: bool, wall0: float,
         say: Callable[[str], None]) -> dict[str, Any]:
    deadline = wall0 + CONNECT_TIMEOUT_S
    while not (monitor.odom_count > 0 and monitor.status.state and _planner_listens(monitor)):
        if graph.dead():
            raise RuntimeError(f'node(s) died before the graph connected: {graph.dead()}; logs '
                               f'in {graph.log_dir}')
        if time.monotonic() > deadline:
            raise RuntimeError(f'the graph did not connect within {CONNECT_TIMEOUT_S:g} s; logs '
                               f'in {graph.log_dir}')
        monitor.spin_once(SPIN_S)
    rss_start = _rss_all(graph)
    t0, wall_fly0 = monitor.t_s, time.monotonic()
    end_s = t0 + opt.hours * 3600.0
    radius = QuadrotorParams().vehicle_radius_m
    limit_s = scenario.time_limit_s
    goals: list[dict[str, Any]] = []
    rss_samples = [{'t_s': 0.0, **rss_start}]
    next_rss_s = t0 + RSS_SAMPLE_PERIOD_S
    goal = scenario.tests[0].goal
    reachable, draws = first_reachable, 1
    dead: dict[str, int] = {}
    interrupted = False
    while True:
        monitor.spin_once(0.0)  # catch up with the odometry sent while the goal was drawn
        start_p, goal_t0 = monitor.position.copy(), monitor.t_s
        monitor.min_clearance_m = math.inf  # this goal's clearance
        monitor.send_goal(goal)
        cut = False
        try:
            while True:
                monitor.spin_once(SPIN_S)
                dead = graph.dead()
                if monitor.state is FlightState.REACHED or dead:
                    break
                if monitor.t_s - goal_t0 > limit_s:
                    break
                if monitor.t_s >= end_s or (opt.wall_timeout_s is not None
                                            and time.monotonic() - wall0 > opt.wall_timeout_s):
                    cut = True
                    break
                if monitor.t_s >= next_rss_s:
                    next_rss_s += RSS_SAMPLE_PERIOD_S
                    rss_samples.append({'t_s': round(monitor.t_s - t0, 1), **_rss_all(graph)})
        except (KeyboardInterrupt, ExternalShutdownException):
            # Ctrl-C or SIGTERM: the goal in flight is cut and the run reported as it stands.
            cut = interrupted = True
        collided = monitor.min_clearance_m < radius
        outcome = classify_outcome(monitor.state, collided)
        entry = {'index': len(goals), 'start': _r(start_p), 'goal': _r(goal),
                 'reachable': bool(reachable), 'draws': draws,
                 'outcome': 'cut' if cut else outcome.name,
                 'time_s': round(monitor.t_s - goal_t0, 3),
                 'min_clearance_m': round(float(monitor.min_clearance_m), 3),
                 'final_distance_m': round(float(np.linalg.norm(monitor.position - goal)), 3)}
        goals.append(entry)
        say(f"goal {entry['index']} {entry['goal']} {entry['outcome']} after "
            f"{entry['time_s']:.1f} s (t = {monitor.t_s - t0:.0f} s simulated, "
            f'{time.monotonic() - wall0:.0f} s wall)')
        if cut or dead:
            break
        goal, reachable, draws = picker.pick(monitor.position, monitor.t_s)
    rss_end = _rss_all(graph)
    rss_samples.append({'t_s': round(monitor.t_s - t0, 1), **rss_end})
    wall_s = time.monotonic() - wall_fly0
    sim_s = monitor.t_s - t0
    ctrl_log = graph.nodes[names.CONTROLLER_NODE].log_path
    judged = [g for g in goals if g['outcome'] != 'cut']
    outcomes = {o.name: sum(g['outcome'] == o.name for g in judged) for o in Outcome}
    report: dict[str, Any] = {
        'world': scenario.name,
        'seed': opt.seed,
        'world_index': opt.world,
        'category': scenario.tags.get('category'),
        'method': opt.method,
        'hours': opt.hours,
        'sim_time_s': round(sim_s, 3),
        'wall_time_s': round(wall_s, 3),
        'real_time_factor': round(sim_s / wall_s, 3) if wall_s > 0 else None,
        'goals_sent': len(goals),
        'goals_judged': len(judged),
        'goals_reached': sum(g['outcome'] == Outcome.REACHED.name for g in judged),
        'goals_reachable': sum(g['reachable'] for g in judged),
        'reachable_not_reached': sum(g['reachable'] and g['outcome'] != Outcome.REACHED.name
                                     for g in judged),
        'outcomes': {k: v for k, v in outcomes.items() if v},
        'rss_mb': {n: {'start': _mb(rss_start[n]), 'end': _mb(rss_end[n]),
                       'growth': None if rss_start[n] is None or rss_end[n] is None
                       else round(rss_end[n] - rss_start[n], 2)} for n in graph.nodes},
        'rss_samples': [{k: (_mb(v) if k != 't_s' else v) for k, v in s.items()}
                        for s in rss_samples],
        'deadline_misses': {'lockstep_fallbacks': count_lines(ctrl_log, FALLBACK_LINE),
                            'controller_holds': count_lines(ctrl_log, HOLD_LINE)},
        'log_lines': {n: count_lines(p.log_path) for n, p in graph.nodes.items()},
        'nodes_died': dead,
        'interrupted': interrupted,
        'goals': goals,
    }
    report['criteria'] = judge(report)
    report['passed'] = all(report['criteria'].values())
    return report


def _r(v: np.ndarray) -> list[float]:
    return [round(float(x), 3) for x in v]


def _mb(v: float | None) -> float | None:
    return None if v is None else round(v, 2)


def report_text(report: dict[str, Any]) -> str:
    """The report's figures as a few lines of text."""
    lines = [
        f"{report['world']} ({report['category']}), {report['method']}: "
        f"{report['sim_time_s'] / 3600:.3f} simulated h in {report['wall_time_s']:.0f} s wall "
        f"({report['real_time_factor']}x)",
        f"goals: {report['goals_sent']} sent, {report['goals_judged']} judged, "
        f"{report['goals_reached']} reached, {report['goals_reachable']} reachable by the grid, "
        f"{report['reachable_not_reached']} of those not reached; outcomes {report['outcomes']}",
        'memory (MB): ' + ', '.join(f"{n} {v['start']} -> {v['end']} ({v['growth']:+})"
                                    if v['growth'] is not None else f'{n} gone'
                                    for n, v in report['rss_mb'].items()),
        f"deadline misses: {report['deadline_misses']}; log lines: {report['log_lines']}; "
        f"nodes died: {report['nodes_died'] or 'none'}",
        'criteria: ' + ', '.join(f"{k} {'ok' if v else 'FAILED'}"
                                 for k, v in report['criteria'].items()),
    ]
    return '\n'.join(lines)


def write_report(report: dict[str, Any], path: Path) -> None:
    """Write the report as JSON (a non-finite clearance as null)."""
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(clean(report), indent=2) + '\n')


def main_exit_code(report: dict[str, Any]) -> int:
    """0 when every criterion held, 1 otherwise, 2 when a node died."""
    if report['nodes_died']:
        return 2
    return 0 if report['passed'] else 1


"""The launcher's multi-vehicle flight: one flight monitor per vehicle, every goal sent, the
flight judged as a whole (:func:`swarm_summary`, the in-process record's keys).

``scripts/launch.py --scenario swap_4 --fast --exit-on-reached`` comes here
(:class:`apf_experiments.graph.launcher.Launcher` with a test that lists ``vehicles``): the graph
is a
:class:`~apf_msgs_py.launching.SwarmGraph`; each vehicle's monitor listens in its namespace
(``/uavK``), with the world's ``/obstacles``. The flight ends when every vehicle has reached its
goal (``--exit-on-reached``) or crashed, at the time limit or at ``--timeout``; one vehicle's
crash does not end the others' flight.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException

from apf_experiments.graph.flight_monitor import FlightMonitor
from apf_experiments.graph.session import (
    DISCOVERY_CHECK_S,
    EXIT_GRAPH_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NOT_REACHED,
    EXIT_REACHED,
    GRAPH_NODES,
    PROGRESS_PERIOD_S,
    SLOW_STARTUP_NOTE_S,
    SPIN_PERIOD_S,
    STARTUP_TIMEOUT_S,
    TAKE_RACE,
    plot_trajectories,
)
from apf_experiments.sim.swarm_runner import swarm_outcome_of
from apf_msgs_py import names
from apf_msgs_py.core.progress import FlightState, Outcome, classify_outcome
from apf_msgs_py.core.vehicle import QuadrotorParams

if TYPE_CHECKING:
    from apf_experiments.graph.launcher import Launcher


def vehicle_monitor(k: int, node_name: str = 'launch_monitor', **kwargs: object) -> FlightMonitor:
    """A flight monitor in vehicle ``k``'s namespace, hearing the world's obstacles."""
    return FlightMonitor(node_name, namespace=names.vehicle_namespace(k),
                         cli_args=['--ros-args', '-r', f'{names.OBSTACLES}:=/{names.OBSTACLES}'],
                         use_global_arguments=False, **kwargs)


def spin_all(monitors: list[FlightMonitor], timeout_s: float) -> None:
    """Serve every monitor: the first waits up to ``timeout_s``, the others take what is
    there."""
    monitors[0].spin_once(timeout_s)
    for m in monitors[1:]:
        m.spin_once(0.0)


def min_separation_m(monitors: list[FlightMonitor]) -> float:
    """The closest centre-to-centre distance of any pair at any odometry time the monitors all
    heard, m (inf with fewer than two trajectories)."""
    trajs = [m.trajectory() for m in monitors]
    if len(trajs) < 2 or any(len(t) == 0 for t in trajs):
        return math.inf
    keys = [np.round(t[:, 0] * 1e6).astype(np.int64) for t in trajs]
    common = keys[0]
    for k in keys[1:]:
        common = np.intersect1d(common, k)
    if not len(common):
        return math.inf
    pos = []
    for k, t in zip(keys, trajs, strict=True):
        _, idx = np.unique(k, return_index=True)
        order = np.searchsorted(k[idx], common)
        pos.append(t[idx[order], 1:4])
    p = np.stack(pos)  # (N, T, 3)
    best = math.inf
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            best = min(best, float(np.linalg.norm(p[i] - p[j], axis=1).min()))
    return best


def swarm_summary(monitors: list[FlightMonitor], goals: list[tuple[float, float, float]],
                  scenario: str, method: str, wall_time_s: float, flight_sim_s: float,
                  flight_wall_s: float) -> dict[str, object]:
    """The multi-vehicle flight's ``summary.json``: today's keys for the flight as a whole
    (``reached``: every vehicle; ``collided``: any with an obstacle; ``time_to_goal_s``: the
    last arrival; ``min_clearance_m``: the lowest) plus ``vehicles``, ``min_separation_m``,
    ``agent_collided`` and ``per_vehicle``, as the in-process record has them."""
    radius = QuadrotorParams().vehicle_radius_m
    per = []
    outcomes = []
    finals = []
    for m in monitors:
        reached = m.state is FlightState.REACHED
        collided = m.min_clearance_m < radius
        outcome = classify_outcome(m.state, collided, m.sim_status.crashed)
        outcomes.append(outcome)
        p, g = m.position, m.goal
        finals.append(math.nan if p is None or g is None else float(np.linalg.norm(p - g)))
        per.append({'reached': reached, 'outcome': outcome.value,
                    'time_to_goal_s': m.time_to_goal_s,
                    'path_length_m': float(m.path_length_m),
                    'min_clearance_m': None if not math.isfinite(m.min_clearance_m)
                    else float(m.min_clearance_m)})
    sep = min_separation_m(monitors)
    agent = sep < 2.0 * radius
    reached_all = all(v['reached'] for v in per)
    ttg = [v['time_to_goal_s'] for v in per]
    clearance = min(m.min_clearance_m for m in monitors)
    impacts = [m.sim_status.ground_impact_m_s for m in monitors
               if m.sim_status.ground_impact_m_s is not None]
    return {
        'scenario': scenario,
        'method': method,
        'goal': [list(g) for g in goals],
        'outcome': swarm_outcome_of(outcomes, agent).value,
        'reached': reached_all,
        'collided': any(m.min_clearance_m < radius for m in monitors),
        'time_to_goal_s': max(t for t in ttg if t is not None) if reached_all else None,
        'final_distance_m': max(finals),
        'final_position': [None if m.position is None else [float(v) for v in m.position]
                           for m in monitors],
        'min_clearance_m': float(clearance) if math.isfinite(clearance) else None,
        'path_length_m': float(sum(m.path_length_m for m in monitors)),
        'sim_time_s': float(max(m.t_s for m in monitors)),
        'wall_time_s': wall_time_s,
        'flight_sim_s': float(flight_sim_s),
        'flight_wall_s': flight_wall_s,
        'vehicles': len(monitors),
        'min_separation_m': sep if math.isfinite(sep) else None,
        'agent_collided': bool(agent),
        'per_vehicle': per,
        'ground_impact_m_s': max(impacts) if impacts else None,
    }


def swarm_summary_line(s: dict[str, object]) -> str:
    """The one-line verdict of a multi-vehicle flight."""
    ttg = s['time_to_goal_s']
    sep = s['min_separation_m']
    per = s['per_vehicle']
    reached = sum(1 for v in per if v['reached'])  # type: ignore[union-attr]
    return (f"{s['outcome']}: {s['scenario']} with {s['method']}, {reached}/{s['vehicles']} "
            f"vehicles reached, last arrival {'-' if ttg is None else f'{ttg:.2f} s'}, min "
            f"separation {'-' if sep is None else f'{sep:.3f} m'}, "
            f"{s['sim_time_s']:.1f} simulated s in {s['wall_time_s']:.1f} wall s")


def run_swarm(launcher: Launcher) -> int:
    """Start the multi-vehicle graph, send every goal, watch the flight, stop and report."""
    monitors = [vehicle_monitor(k) for k in range(len(launcher.goals))]
    running = _already_running(monitors[0], len(monitors))
    if running:
        for m in monitors:
            m.destroy_node()
        rclpy.try_shutdown()
        print(f'domain {launcher.options.domain_id} already runs {", ".join(running)}: this '
              'graph does not start; choose another domain with --domain-id',
              file=sys.stderr, flush=True)
        return EXIT_GRAPH_FAILED
    launcher.graph.start()
    launcher.say_view()
    launcher.monitors = monitors
    launcher.wall0 = time.monotonic()
    code = EXIT_GRAPH_FAILED
    try:
        if not _wait_connected(launcher, monitors):
            return EXIT_GRAPH_FAILED
        launcher.flight_wall0 = time.monotonic()
        launcher.flight_sim0 = min(m.t_s for m in monitors)
        for m, g in zip(monitors, launcher.goals, strict=True):
            m.send_goal(np.array(g))
        print(f'{len(monitors)} goals sent ({launcher.method})', flush=True)
        code = _fly(launcher, monitors, EXIT_REACHED, EXIT_NOT_REACHED, EXIT_GRAPH_FAILED)
        launcher.flight_wall_end = time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException, RuntimeError) as exc:
        if isinstance(exc, RuntimeError) and rclpy.ok() and TAKE_RACE not in str(exc):
            raise
        print('\ninterrupted', flush=True)
        code = EXIT_INTERRUPTED
    finally:
        launcher.graph.stop()
        _report(launcher, monitors)
        for m in monitors:
            m.destroy_node()
        rclpy.try_shutdown()
    return code


def _already_running(m: FlightMonitor, count: int) -> list[str]:
    spaces = {'/'} | {names.vehicle_namespace(k) for k in range(count)}
    deadline = time.monotonic() + DISCOVERY_CHECK_S
    found: list[str] = []
    while not found and time.monotonic() < deadline:
        m.spin_once(SPIN_PERIOD_S)
        found = sorted({f"{ns.rstrip('/')}/{name}" for name, ns in
                        m.get_node_names_and_namespaces()
                        if ns in spaces and name in GRAPH_NODES})
    return found


def _wait_connected(launcher: Launcher, monitors: list[FlightMonitor]) -> bool:
    checks = {}
    for k, m in enumerate(monitors):
        ns = names.vehicle_namespace(k)
        checks[f'{ns}: odometry'] = lambda m=m: m.odom_count > 0
        checks[f'{ns}: planner status'] = lambda m=m: bool(m.status.state)
        checks[f'{ns}: planner on goal_pose'] = \
            lambda m=m: m.count_subscribers(names.GOAL_POSE) >= 1
        checks[f'{ns}: controller on cmd_vel'] = \
            lambda m=m: m.count_subscribers(names.CMD_VEL) >= 1
        checks[f'{ns}: rotor commands'] = \
            lambda m=m: m.count_publishers(names.CMD_ROTOR_SPEEDS) >= 1
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    noted = False
    missing = list(checks)
    while time.monotonic() < deadline:
        spin_all(monitors, SPIN_PERIOD_S)
        if launcher.dead():
            return False
        missing = [k for k, ok in checks.items() if not ok()]
        if missing and not noted and time.monotonic() - launcher.wall0 > SLOW_STARTUP_NOTE_S:
            noted = True
            print(f'still waiting for {", ".join(missing[:4])}{" ..." if len(missing) > 4 else ""}'
                  ' (the first run after a change compiles the Numba kernels)', flush=True)
        if not missing:
            print(f'graph of {len(monitors)} vehicles connected in '
                  f'{time.monotonic() - launcher.wall0:.1f} s (domain '
                  f'{launcher.options.domain_id})', flush=True)
            return True
    print(f'graph did not connect within {STARTUP_TIMEOUT_S:g} s; missing: '
          f'{", ".join(missing)}', file=sys.stderr, flush=True)
    return False


def _fly(launcher: Launcher, monitors: list[FlightMonitor], reached_code: int,
         not_reached_code: int, failed_code: int) -> int:
    opt = launcher.options
    t_start = min(m.t_s for m in monitors)
    next_print = time.monotonic()
    while True:
        spin_all(monitors, SPIN_PERIOD_S)
        now = time.monotonic()
        if launcher.dead(recorder_fatal=False):
            return failed_code
        if now >= next_print:
            next_print = now + PROGRESS_PERIOD_S
            _progress(monitors)
        all_reached = all(m.state is FlightState.REACHED for m in monitors)
        code = reached_code if all_reached else not_reached_code
        if opt.timeout_s is not None and now - launcher.wall0 > opt.timeout_s:
            print(f'\n--timeout {opt.timeout_s:g} s reached', flush=True)
            return code
        done = all(m.state is FlightState.REACHED or m.sim_status.crashed for m in monitors)
        if done and (opt.exit_on_reached or not all_reached):
            _progress(monitors)
            return code
        if min(m.t_s for m in monitors) - t_start > launcher.time_limit_s:
            _progress(monitors)
            print(f'\ntime limit of {launcher.time_limit_s:g} simulated s reached', flush=True)
            return code


def _progress(monitors: list[FlightMonitor]) -> None:
    parts = []
    for k, m in enumerate(monitors):
        d = math.nan if m.goal is None or m.position is None else \
            float(np.linalg.norm(m.position - m.goal))
        parts.append(f'uav{k + 1} {m.status.state or "?"} {d:.2f} m')
    t = min(m.t_s for m in monitors)
    print(f't={t:7.2f} s  ' + '  '.join(parts), flush=True)


def _report(launcher: Launcher, monitors: list[FlightMonitor]) -> None:
    import json  # noqa: PLC0415

    if not monitors or any(m.odom_count == 0 for m in monitors):
        return
    s = launcher.summary()
    print('\n' + swarm_summary_line(s), flush=True)
    out = launcher.options.out
    if out is None:
        return
    out.mkdir(parents=True, exist_ok=True)
    (out / 'summary.json').write_text(json.dumps(s, indent=2) + '\n')
    plot_trajectories([m.trajectory() for m in monitors], launcher.scenario,
                      [np.array(g) for g in launcher.goals], out / 'trajectory.png',
                      f"{s['scenario']} / {s['method']}: {s['outcome']}")
    print(f'wrote {out}/summary.json and trajectory.png', flush=True)


__all__ = ['Outcome', 'min_separation_m', 'run_swarm', 'swarm_summary', 'vehicle_monitor']

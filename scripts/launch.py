#!/usr/bin/env python3
"""Start the APF quadrotor graph (simulator, planner, controller) and fly it.

A plain-Python stand-in for ``ros2 launch``: each node runs as its own process with its installed
params file, discovery stays on this machine, and the launcher watches the flight over the same
topics any ROS tool would see.

Examples::

    scripts/ros_env.sh python scripts/launch.py --fast --goal 2 -2 2 --exit-on-reached
    scripts/ros_env.sh python scripts/launch.py --scenario table_iii --method khatib --goal 2 2 2
    scripts/ros_env.sh python scripts/launch.py          # then send goals with ros2 topic pub
    scripts/ros_env.sh python scripts/launch.py --fast --goal 2 -2 2 --record out/bag

Exit code: 0 when the goal was reached (or, with no goal, on Ctrl-C / --timeout), 1 when it was
not, 2 when the graph could not start or a node died, 130 on Ctrl-C during a flight.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import signal
import sys
import time

import numpy as np

STARTUP_TIMEOUT_S = 180.0
"""Wall time the graph gets to connect. The nodes compile their Numba kernels before they join
(the planner's escape search among them): seconds from a warm cache, but on a fresh clone the
first run compiles from scratch, 30-60 s on a 2-core machine."""
SLOW_STARTUP_NOTE_S = 10.0
TAKE_RACE = 'Unable to convert call argument'
"""What rclpy's take_message says when a signal shuts the context down under it."""
PROGRESS_PERIOD_S = 1.0
SPIN_PERIOD_S = 0.05


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='demo',
                        help='built-in scenario (demo, table_i..table_viii) or a YAML file')
    parser.add_argument('--test-id', type=int, default=0,
                        help='test of the scenario whose start is used (0: the first)')
    parser.add_argument('--goal', type=float, nargs=3, metavar=('X', 'Y', 'Z'),
                        help='goal in odom (ENU, m); without it, wait for goals on goal_pose')
    parser.add_argument('--method', help='planner method (default: the scenario\'s)')
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument('--fast', action='store_true',
                       help='lockstep: run as fast as the graph can exchange messages')
    speed.add_argument('--rtf', type=float, default=1.0,
                       help='real-time factor in real-time mode (default 1)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='stop after this many wall seconds')
    parser.add_argument('--time-limit', type=float, default=None,
                        help='simulated seconds a flight may take (default: the scenario\'s)')
    parser.add_argument('--exit-on-reached', action='store_true',
                        help='stop as soon as the goal is reached')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0),
                        help='ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID or 0)')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for summary.json, trajectory.png and the node logs')
    parser.add_argument('--record', type=Path, default=None, metavar='DIR',
                        help='record every topic to the rosbag2 folder DIR (MCAP, simulated '
                             'time), replacing an earlier recording there')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME=VALUE',
                        help='extra parameter, e.g. apf_planner:apf.max_speed_m_s=1.5')
    args = parser.parse_args(argv)
    if args.goal is not None and not all(math.isfinite(v) for v in args.goal):
        parser.error(f'--goal must be finite, got {args.goal}')
    if not (math.isfinite(args.rtf) and 0.01 <= args.rtf <= 100.0):
        parser.error(f'--rtf must lie in [0.01, 100], got {args.rtf}')
    return args


def extra_params(items: list[str]) -> dict[str, dict[str, object]]:
    """``NODE:NAME=VALUE`` strings to per-node parameter dicts (values parsed as YAML)."""
    import yaml

    out: dict[str, dict[str, object]] = {}
    for item in items:
        node, sep, rest = item.partition(':')
        name, eq, value = rest.partition('=')
        if not sep or not eq or not name:
            raise SystemExit(f'--param {item!r}: expected NODE:NAME=VALUE')
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


class Launcher:
    """Runs one graph and its flight monitor."""

    def __init__(self, args: argparse.Namespace) -> None:
        from apf_msgs_py import names
        from apf_msgs_py.launching import Graph
        from quad_sim.node import resolve_scenario

        self.args = args
        self.scenario = resolve_scenario(args.scenario)
        self.method = args.method or self.scenario.method
        self.time_limit_s = args.time_limit or self.scenario.time_limit_s
        params = extra_params(args.param)
        unknown = set(params) - {names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE}
        if unknown:
            raise SystemExit(f'--param: unknown node(s) {sorted(unknown)}')
        sim = {'scenario': str(self.scenario.source or args.scenario), 'test_id': args.test_id,
               'lockstep': bool(args.fast), 'real_time_factor': float(args.rtf),
               **params.get(names.SIM_NODE, {})}
        planner = {'method': self.method, **params.get(names.PLANNER_NODE, {})}
        log_dir = args.out / 'logs' if args.out else None
        if args.record is not None:
            self._prepare_recording(args.record)
        self.graph = Graph(args.domain_id, sim, planner, params.get(names.CONTROLLER_NODE, {}),
                           log_dir=log_dir, record_dir=args.record)

    @staticmethod
    def _prepare_recording(bag: Path) -> None:
        """Fail before flying if ``bag`` cannot be written; replace an earlier recording."""
        from apf_msgs_py.recorder import prepare_bag_path

        try:
            done = prepare_bag_path(bag)
        except ValueError as exc:
            print(f'--record {bag}: {exc}', file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        if done:
            print(done, flush=True)

    def run(self) -> int:
        import rclpy
        from rclpy.executors import ExternalShutdownException

        from apf_experiments.flight_monitor import FlightMonitor

        os.environ.update(self.graph.env)
        # SIGTERM stops the launcher as Ctrl-C does (the graph stopped, a recording closed):
        # rclpy's own SIGTERM handler only shuts the context down, and the next spin then fails
        # with an RCLError; installed first, this handler is the one rclpy's hands on to.
        signal.signal(signal.SIGTERM, _interrupt)
        rclpy.init()
        self.graph.start()
        monitor = FlightMonitor('launch_monitor')
        self.monitor = monitor
        self.wall0 = time.monotonic()
        code = 2
        try:
            if not self._wait_connected():
                return 2
            self.flight_wall0, self.flight_sim0 = time.monotonic(), monitor.t_s
            if self.args.goal is not None:
                monitor.send_goal(np.array(self.args.goal))
                print(f'goal {self.args.goal} sent ({self.method})', flush=True)
            else:
                print('waiting for goals on goal_pose (Ctrl-C to stop)', flush=True)
            code = self._fly()
            self.flight_wall_end = time.monotonic()  # before the graph stops
        except (KeyboardInterrupt, ExternalShutdownException, RuntimeError) as exc:
            # A message being taken when the signal shuts the context down fails inside rclpy
            # with a RuntimeError: then it is the interruption, not a fault (as in run_node).
            # The context may not be shut down yet when that take fails (the signal's handlers
            # run in turn), so the take failure itself counts as the interruption too.
            if isinstance(exc, RuntimeError) and rclpy.ok() and TAKE_RACE not in str(exc):
                raise
            print('\ninterrupted', flush=True)
            code = 130 if self.args.goal is not None else 0
        finally:
            self.graph.stop()
            self._report(code)
            monitor.destroy_node()
            rclpy.try_shutdown()
        return code

    def _dead(self) -> bool:
        dead = self.graph.dead()
        if dead:
            for name, rc in dead.items():
                log = self.graph.nodes[name].log_path
                where = f' (log: {log})' if log else ''
                print(f'node {name} died with exit code {rc}{where}', file=sys.stderr, flush=True)
        return bool(dead)

    def _wait_connected(self) -> bool:
        from apf_msgs_py import names

        m = self.monitor
        checks = {
            'odometry from quad_sim': lambda: m.odom_count > 0,
            'status from apf_planner': lambda: bool(m.status.state),
            'apf_planner on goal_pose': lambda: m.count_subscribers(names.GOAL_POSE) >= 1,
            'quad_controller on cmd_vel': lambda: m.count_subscribers(names.CMD_VEL) >= 1,
            'rotor commands from quad_controller':
                lambda: m.count_publishers(names.CMD_ROTOR_SPEEDS) >= 1,
        }
        if self.args.record is not None:
            checks['graph_recorder on odom'] = lambda: any(
                info.node_name == names.RECORDER_NODE
                for info in m.get_subscriptions_info_by_topic(names.ODOM))
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        noted = False
        while time.monotonic() < deadline:
            self.monitor.spin_once(SPIN_PERIOD_S)
            if self._dead():
                return False
            missing = [k for k, ok in checks.items() if not ok()]
            if missing and not noted and time.monotonic() - self.wall0 > SLOW_STARTUP_NOTE_S:
                noted = True
                print(f'still waiting for {", ".join(missing)} (the first run after a change '
                      'compiles the Numba kernels; up to a minute)', flush=True)
            if not missing:
                print(f'graph connected in {time.monotonic() - self.wall0:.1f} s '
                      f'(domain {self.args.domain_id})', flush=True)
                return True
        print(f'graph did not connect within {STARTUP_TIMEOUT_S:g} s; missing: '
              f'{", ".join(missing)}', file=sys.stderr, flush=True)
        return False

    def _fly(self) -> int:
        from apf_msgs_py.core.progress import FlightState

        m = self.monitor
        t_start = m.t_s
        next_print = time.monotonic()
        while True:
            self.monitor.spin_once(SPIN_PERIOD_S)
            now = time.monotonic()
            if self._dead():
                return 2
            if now >= next_print:
                next_print = now + PROGRESS_PERIOD_S
                self._progress()
            if self.args.timeout is not None and now - self.wall0 > self.args.timeout:
                print(f'\n--timeout {self.args.timeout:g} s reached', flush=True)
                return 0 if m.goal is None else (0 if m.state is FlightState.REACHED else 1)
            if m.goal is None:
                continue
            if m.state is FlightState.REACHED and self.args.exit_on_reached:
                self._progress()
                return 0
            if self.args.goal is not None and m.t_s - t_start > self.time_limit_s:
                self._progress()
                print(f'\ntime limit of {self.time_limit_s:g} simulated s reached', flush=True)
                return 0 if m.state is FlightState.REACHED else 1

    def _progress(self) -> None:
        m = self.monitor
        d = math.nan if m.goal is None or m.position is None else \
            float(np.linalg.norm(m.position - m.goal))
        line = (f't={m.t_s:7.2f} s  {m.status.state or "?":8s}  to goal {d:7.3f} m  '
                f'clearance {m.status.clearance_m:6.2f} m')
        print(('\r' + line) if sys.stdout.isatty() else line, end='' if sys.stdout.isatty()
              else '\n', flush=True)

    def summary(self) -> dict[str, object]:
        from apf_msgs_py.core.progress import FlightState, classify_outcome
        from apf_msgs_py.core.vehicle import QuadrotorParams

        m = self.monitor
        reached = m.state is FlightState.REACHED
        collided = m.min_clearance_m < QuadrotorParams().vehicle_radius_m
        outcome = classify_outcome(m.state, collided)
        final = m.position
        return {
            'scenario': self.scenario.name,
            'method': self.method,
            'goal': None if m.goal is None else [float(v) for v in m.goal],
            'outcome': outcome.value,
            'reached': reached,
            'collided': bool(collided),
            'time_to_goal_s': m.time_to_goal_s,
            'final_distance_m': None if final is None or m.goal is None else
            float(np.linalg.norm(final - m.goal)),
            'final_position': None if final is None else [float(v) for v in final],
            'min_clearance_m': float(m.min_clearance_m),
            'path_length_m': float(m.path_length_m),
            'sim_time_s': float(m.t_s),
            'wall_time_s': time.monotonic() - self.wall0,
            # The flight alone (from the goal or the connected graph on to its end, not to the
            # end of stopping the nodes), for the RTF figure.
            'flight_sim_s': float(m.t_s - getattr(self, 'flight_sim0', 0.0)),
            'flight_wall_s': getattr(self, 'flight_wall_end', time.monotonic())
            - getattr(self, 'flight_wall0', self.wall0),
        }

    def _report(self, code: int) -> None:
        if self.args.record is not None:
            closed = (self.args.record / 'metadata.yaml').exists()
            print(f'recording {self.args.record} ' + ('written' if closed else
                  'NOT closed (no metadata.yaml; see the graph_recorder log)'),
                  file=sys.stdout if closed else sys.stderr, flush=True)
        if not hasattr(self, 'monitor') or self.monitor.odom_count == 0:
            return
        s = self.summary()
        ttg = s['time_to_goal_s']
        print(f"\n{s['outcome']}: {s['scenario']} with {s['method']}, "
              f"time to goal {'-' if ttg is None else f'{ttg:.2f} s'}, final distance "
              f"{s['final_distance_m'] if s['final_distance_m'] is None else round(s['final_distance_m'], 3)} m, "  # noqa: E501
              f"min clearance {s['min_clearance_m']:.3f} m, path {s['path_length_m']:.2f} m, "
              f"{s['sim_time_s']:.1f} simulated s in {s['wall_time_s']:.1f} wall s", flush=True)
        if self.args.out is None:
            return
        self.args.out.mkdir(parents=True, exist_ok=True)
        (self.args.out / 'summary.json').write_text(json.dumps(s, indent=2) + '\n')
        plot_trajectory(self.monitor.trajectory(), self.scenario, self.monitor.goal,
                        self.args.out / 'trajectory.png', f"{s['scenario']} / {s['method']}: "
                        f"{s['outcome']}")
        print(f'wrote {self.args.out}/summary.json and trajectory.png', flush=True)


def _interrupt(signum: int, frame: object) -> None:
    """A signal handler that raises KeyboardInterrupt, as Python's own does for SIGINT."""
    raise KeyboardInterrupt


def plot_trajectory(traj: np.ndarray, scenario, goal, path: Path, title: str) -> None:  # noqa: ANN001
    """Top view of the flight: obstacles, their influence radius, start, goal and path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from apf_msgs_py.core.obstacles import COL_CX, COL_CY, COL_RADIUS, KIND_CYLINDER, KIND_SPHERE
    from apf_planner.core.params import ApfParams

    fig, ax = plt.subplots(figsize=(6, 6))
    r_o = ApfParams().influence_radius_m
    for row in scenario.obstacles.rows:
        c = (row[COL_CX], row[COL_CY])
        if int(row[0]) in (KIND_CYLINDER, KIND_SPHERE):
            ax.add_patch(plt.Circle(c, max(row[COL_RADIUS], 0.05), color='k'))
            ax.add_patch(plt.Circle(c, row[COL_RADIUS] + r_o, fill=False, ls='--', color='0.6'))
        else:
            ax.plot(*c, 'ks')
    if len(traj):
        ax.plot(traj[:, 1], traj[:, 2], '-', color='tab:blue', lw=1.5, label='flown path')
        ax.plot(traj[0, 1], traj[0, 2], 'o', color='tab:green', label='start')
    if goal is not None:
        ax.plot(goal[0], goal[1], '*', color='tab:red', ms=14, label='goal')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return Launcher(args).run()


if __name__ == '__main__':
    sys.exit(main())

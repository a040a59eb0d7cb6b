"""Start the three-node graph (simulator, planner, controller), fly it and judge the flight.

The library behind ``scripts/launch.py``: :class:`Launcher` runs one :class:`Graph` and a
:class:`~apf_experiments.graph.flight_monitor.FlightMonitor` on its domain, prints the progress
line,
and at the end the flight summary (:func:`flight_summary`, written as ``summary.json``) and a top
view (:func:`plot_trajectory`, ``trajectory.png``). The summary's outcome is
:func:`apf_msgs_py.core.progress.classify_outcome` of the monitor's flight state and the collision
verdict, the same rule as the planner's status and the in-process runner.

Faults the launcher handles (README, "Faults and failsafes"):

- one vehicle, one set of commands: before starting, it looks for the graph's nodes on its domain
  (for :data:`DISCOVERY_CHECK_S` wall seconds, ``get_node_names_and_namespaces``) and refuses to
  start a second graph there, naming the domain and how to choose another;
- a node that dies is named and the launcher exits 2 (:data:`EXIT_GRAPH_FAILED`), except the
  recorder: the flight goes on without it, the launcher says the recording is incomplete, and at
  the end makes what it wrote readable (:func:`apf_experiments.graph.bag_salvage.salvage_bag`);
  and the live view (``--foxglove``): the launcher says it died and flies on.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
import yaml

from apf_experiments.graph.bag_salvage import salvage_bag
from apf_experiments.graph.flight_monitor import FlightMonitor
from apf_experiments.graph.launch_swarm import run_swarm, swarm_summary
from apf_experiments.graph.session import (
    DISCOVERY_CHECK_S,
    EXIT_GRAPH_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NOT_REACHED,
    EXIT_REACHED,
    GRAPH_NODES,
    MANAGED_NODES,
    PROGRESS_PERIOD_S,
    SLOW_STARTUP_NOTE_S,
    SPIN_PERIOD_S,
    STARTUP_TIMEOUT_S,
    TAKE_RACE,
    plot_trajectory,
    reached_code,
)
from apf_experiments.runs.suites import UsageError
from apf_msgs_py import names
from apf_msgs_py.core.progress import FlightState, classify_outcome
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_msgs_py.launching import Graph, SwarmGraph
from apf_msgs_py.lifecycle_manager import LifecycleManager
from apf_msgs_py.recorder import prepare_bag_path
from apf_view.core.params import DEFAULT_HOST as VIEW_DEFAULT_HOST
from apf_view.core.params import DEFAULT_PORT as VIEW_DEFAULT_PORT
from quad_sim.node import resolve_scenario


class LaunchError(Exception):
    """The launch cannot go ahead; ``exit_code`` is what the program exits with."""

    def __init__(self, message: str, exit_code: int = 1) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass(frozen=True)
class LaunchOptions:
    """What to fly and how (``scripts/launch.py``'s flags)."""

    scenario: str = 'demo'
    """Built-in scenario name or a YAML file."""
    test_id: int = 0
    goal: tuple[float, float, float] | None = None
    """Goal in odom (ENU, m); None: wait for goals on goal_pose."""
    method: str | None = None
    """Planner method (None: the scenario's)."""
    fast: bool = False
    """Lockstep: as fast as the graph can exchange messages."""
    real_time_factor: float = 1.0
    timeout_s: float | None = None
    """Wall seconds after which the launcher stops."""
    time_limit_s: float | None = None
    """Simulated seconds a flight may take (None: the scenario's)."""
    exit_on_reached: bool = False
    domain_id: int = 0
    out: Path | None = None
    """Folder for summary.json, trajectory.png and the node logs."""
    record: Path | None = None
    """rosbag2 folder to record every topic to."""
    params: tuple[str, ...] = ()
    """Extra ``NODE:NAME=VALUE`` parameters."""
    perception: str = 'truth'
    """``truth``: the planner avoids the ``obstacles`` markers; ``lidar``: the simulator runs its
    LiDAR (``lidar_enabled``) and the planner flies on ``points`` alone
    (``obstacles.source`` points); the markers are still published, for display."""
    foxglove_port: int | None = None
    """Serve the graph live to Foxglove on this port (``apf_view``; 0: a free one); None: no
    live view (unless ``foxglove_mcap``)."""
    foxglove_host: str = VIEW_DEFAULT_HOST
    """Address the live view binds to."""
    foxglove_mcap: Path | None = None
    """MCAP file the live view writes its channels to (starts the view, on ``foxglove_port``
    or Foxglove's default port)."""


def extra_params(items: tuple[str, ...] | list[str]) -> dict[str, dict[str, object]]:
    """``NODE:NAME=VALUE`` strings to per-node parameter dicts (values parsed as YAML).

    Raises:
        LaunchError: an item is not of that form.
    """

    out: dict[str, dict[str, object]] = {}
    for item in items:
        node, sep, rest = item.partition(':')
        name, eq, value = rest.partition('=')
        if not sep or not eq or not name:
            raise LaunchError(f'--param {item!r}: expected NODE:NAME=VALUE')
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


@dataclass(frozen=True)
class FlightFacts:
    """What the monitor knows of a flight when it is judged (positions ENU m, times sim s)."""

    state: FlightState
    goal: tuple[float, float, float] | None
    position: tuple[float, float, float] | None
    """The last odometry position, or None before the first."""
    time_to_goal_s: float | None
    min_clearance_m: float
    path_length_m: float
    t_s: float
    """Simulated time of the last odometry."""
    crashed: bool = False
    """Whether the simulator said CRASHED (``sim_status``)."""
    ground_impact_m_s: float | None = None
    """The impact speed of a ground crash, m/s (None: none)."""

    @classmethod
    def of(cls, monitor: FlightMonitor) -> FlightFacts:
        p, g = monitor.position, monitor.goal
        return cls(monitor.state, None if g is None else _vec3(g),
                   None if p is None else _vec3(p), monitor.time_to_goal_s,
                   float(monitor.min_clearance_m), float(monitor.path_length_m),
                   float(monitor.t_s), monitor.sim_status.crashed,
                   monitor.sim_status.ground_impact_m_s)


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def flight_summary(facts: FlightFacts, scenario: str, method: str, wall_time_s: float,
                   flight_sim_s: float, flight_wall_s: float,
                   vehicle_radius_m: float | None = None) -> dict[str, object]:
    """The flight's ``summary.json``: outcome, goal, clearance, path, times.

    A flight whose clearance ever fell below ``vehicle_radius_m`` (default: Corke's quadrotor's)
    collided; :func:`classify_outcome` then says COLLIDED even if it reached the goal
    (``reached`` still says whether it did). A flight the simulator ended (``sim_status``
    CRASHED) is CRASHED, whatever else; ``ground_impact_m_s`` (the last key) is its impact speed,
    None when it did not crash on the ground.
    """
    radius = QuadrotorParams().vehicle_radius_m if vehicle_radius_m is None else vehicle_radius_m
    reached = facts.state is FlightState.REACHED
    collided = facts.min_clearance_m < radius
    outcome = classify_outcome(facts.state, collided, facts.crashed)
    final = None if facts.position is None else np.array(facts.position)
    goal = None if facts.goal is None else np.array(facts.goal)
    return {
        'scenario': scenario,
        'method': method,
        'goal': None if goal is None else [float(v) for v in goal],
        'outcome': outcome.value,
        'reached': reached,
        'collided': bool(collided),
        'time_to_goal_s': facts.time_to_goal_s,
        'final_distance_m': None if final is None or goal is None else
        float(np.linalg.norm(final - goal)),
        'final_position': None if final is None else [float(v) for v in final],
        'min_clearance_m': float(facts.min_clearance_m),
        'path_length_m': float(facts.path_length_m),
        'sim_time_s': float(facts.t_s),
        'wall_time_s': wall_time_s,
        # The flight alone (from the goal or the connected graph on to its end, not to the end
        # of stopping the nodes), for the RTF figure.
        'flight_sim_s': float(flight_sim_s),
        'flight_wall_s': flight_wall_s,
        'ground_impact_m_s': facts.ground_impact_m_s,
    }


def summary_line(s: dict[str, object]) -> str:
    """The one-line verdict printed at the end of a flight, from :func:`flight_summary`."""
    ttg = s['time_to_goal_s']
    final = s['final_distance_m']
    return (f"{s['outcome']}: {s['scenario']} with {s['method']}, "
            f"time to goal {'-' if ttg is None else f'{ttg:.2f} s'}, final distance "
            f"{final if final is None else round(final, 3)} m, "  # type: ignore[call-overload]
            f"min clearance {s['min_clearance_m']:.3f} m, path {s['path_length_m']:.2f} m, "
            f"{s['sim_time_s']:.1f} simulated s in {s['wall_time_s']:.1f} wall s")


def progress_line(t_s: float, state: str, distance_m: float, clearance_m: float,
                  vehicle_state: str = '') -> str:
    """The progress line printed every :data:`PROGRESS_PERIOD_S` during a flight
    (``vehicle_state``: the planner's state machine, when it says it)."""
    return (f't={t_s:7.2f} s  {state or "?":8s}  to goal {distance_m:7.3f} m  '
            f'clearance {clearance_m:6.2f} m' + (f'  {vehicle_state}' if vehicle_state else ''))


class Launcher:
    """Runs one graph and its flight monitor."""

    def __init__(self, options: LaunchOptions) -> None:
        """Resolve the scenario and the nodes' parameters.

        Raises:
            LaunchError: an unknown node in ``params``, or a recording that cannot be written.
            UsageError: a scenario file that cannot be read or has an error (the message is
                the one ``experiments.py`` prints for the same file).
        """

        self.options = opt = options
        try:
            self.scenario = resolve_scenario(opt.scenario)
        except (OSError, ValueError) as exc:
            raise UsageError(str(exc)) from None
        tests = self.scenario.tests
        test = next((t for t in tests if t.id == opt.test_id), tests[0] if opt.test_id == 0
                    else None)
        self.swarm = test is not None and test.is_swarm
        """A multi-vehicle test: every vehicle flies to its own goal (the scenario's)."""
        self.goals = [] if test is None else [tuple(float(v) for v in t.goal)
                                              for t in test.tasks]
        if self.swarm and opt.goal is not None:
            raise LaunchError(f'--goal: {self.scenario.name} test {test.id} lists '
                              f'{len(self.goals)} vehicles, each with its own goal (sent by '
                              'the launcher; send others with send_goal.py --namespace /uavK)')
        if self.swarm and opt.record is not None:
            raise LaunchError('--record: the recorder records one vehicle\'s topics so far; a '
                              'multi-vehicle graph is not recorded yet')
        self.method = opt.method or self.scenario.method
        self.time_limit_s = opt.time_limit_s or self.scenario.time_limit_s
        params = extra_params(opt.params)
        unknown = set(params) - {names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE}
        if unknown:
            raise LaunchError(f'--param: unknown node(s) {sorted(unknown)}')
        lidar = opt.perception == 'lidar'
        sim = {'scenario': str(self.scenario.source or opt.scenario), 'test_id': opt.test_id,
               'lockstep': bool(opt.fast), 'real_time_factor': float(opt.real_time_factor),
               **({'lidar_enabled': True} if lidar else {}), **params.get(names.SIM_NODE, {})}
        # The planner keeps its safety radius above the scenario's ground (its ground filter).
        planner = {'method': self.method, 'workspace.ground_z_m': self.scenario.ground_z_m,
                   **({'obstacles.source': 'points'} if lidar else {}),
                   **params.get(names.PLANNER_NODE, {})}
        log_dir = opt.out / 'logs' if opt.out else None
        if opt.record is not None:
            self._prepare_recording(opt.record)
        view = view_params(opt)
        self.graph: Graph | SwarmGraph
        if self.swarm:
            self.graph = SwarmGraph(opt.domain_id, len(self.goals), sim, planner,
                                    params.get(names.CONTROLLER_NODE, {}), log_dir=log_dir,
                                    view_params=view)
        else:
            self.graph = Graph(opt.domain_id, sim, planner,
                               params.get(names.CONTROLLER_NODE, {}), log_dir=log_dir,
                               record_dir=opt.record, view_params=view, managed=True)
        self.monitors: list[FlightMonitor] = []
        self.monitor: FlightMonitor | None = None
        self.wall0 = time.monotonic()
        self.flight_wall0: float | None = None
        self.flight_sim0 = 0.0
        self.flight_wall_end: float | None = None
        self.recorder_died: int | None = None
        """The recorder's exit code if it died during the flight (the flight goes on)."""
        self.view_died: int | None = None
        """The live view's exit code if it died (the flight goes on)."""

    @staticmethod
    def _prepare_recording(bag: Path) -> None:
        """Fail before flying if ``bag`` cannot be written; replace an earlier recording."""

        try:
            done = prepare_bag_path(bag)
        except ValueError as exc:
            raise LaunchError(f'--record {bag}: {exc}', EXIT_GRAPH_FAILED) from None
        if done:
            print(done, flush=True)

    def run(self) -> int:
        """Start the graph, send the goal, watch the flight, stop and report; the exit code."""


        os.environ.update(self.graph.env)
        # SIGTERM stops the launcher as Ctrl-C does (the graph stopped, a recording closed):
        # rclpy's own SIGTERM handler only shuts the context down, and the next spin then fails
        # with an RCLError; installed first, this handler is the one rclpy's hands on to.
        signal.signal(signal.SIGTERM, _interrupt)
        rclpy.init()
        if self.swarm:
            return self._run_swarm()
        monitor = FlightMonitor('launch_monitor')
        running = self._graph_already_running(monitor)
        if running:
            monitor.destroy_node()
            rclpy.try_shutdown()
            domain = self.options.domain_id
            print(f'domain {domain} already runs {", ".join(running)} (another launch.py?): '
                  'one vehicle takes one set of commands, so this graph does not start. Choose '
                  f'another domain with --domain-id (for example --domain-id '
                  f'{domain + 1 if domain < 232 else domain - 1}), or run the other graph in a '
                  'namespace', file=sys.stderr, flush=True)
            return EXIT_GRAPH_FAILED
        self.graph.start()
        self.say_view()
        self.monitor = monitor
        self.wall0 = time.monotonic()
        code = EXIT_GRAPH_FAILED
        goal = self.options.goal
        try:
            if not self._bring_up(monitor) or not self._wait_connected(monitor):
                return EXIT_GRAPH_FAILED
            self.flight_wall0, self.flight_sim0 = time.monotonic(), monitor.t_s
            if goal is not None:
                monitor.send_goal(np.array(goal))
                print(f'goal {list(goal)} sent ({self.method})', flush=True)
            else:
                print('waiting for goals on goal_pose (Ctrl-C to stop)', flush=True)
            code = self._fly(monitor)
            self.flight_wall_end = time.monotonic()  # before the graph stops
        except (KeyboardInterrupt, ExternalShutdownException, RuntimeError) as exc:
            # A message being taken when the signal shuts the context down fails inside rclpy
            # with a RuntimeError: then it is the interruption, not a fault (as in run_node).
            # The context may not be shut down yet when that take fails (the signal's handlers
            # run in turn), so the take failure itself counts as the interruption too.
            if isinstance(exc, RuntimeError) and rclpy.ok() and TAKE_RACE not in str(exc):
                raise
            print('\ninterrupted', flush=True)
            code = EXIT_INTERRUPTED if goal is not None else EXIT_REACHED
        finally:
            self.graph.stop()
            self._report()
            monitor.destroy_node()
            rclpy.try_shutdown()
        return code

    def say_view(self) -> None:
        """Where the live view serves, if there is one."""
        opt = self.options
        if names.VIEW_NODE not in self.graph.nodes:
            return
        port = opt.foxglove_port if opt.foxglove_port is not None else VIEW_DEFAULT_PORT
        where = f'ws://{opt.foxglove_host}:{port}' if port else \
            f'ws://{opt.foxglove_host} on a free port (said in the {names.VIEW_NODE} log)'
        mcap = f', writing {opt.foxglove_mcap}' if opt.foxglove_mcap else ''
        print(f'live view for Foxglove: {where}{mcap}', flush=True)

    @staticmethod
    def _graph_already_running(m: FlightMonitor) -> list[str]:
        """The graph's nodes that already run on this domain and namespace (looked for during
        :data:`DISCOVERY_CHECK_S`)."""
        namespace = m.get_namespace()
        deadline = time.monotonic() + DISCOVERY_CHECK_S
        found: list[str] = []
        while not found and time.monotonic() < deadline:
            m.spin_once(SPIN_PERIOD_S)
            found = sorted({name for name, ns in m.get_node_names_and_namespaces()
                            if ns == namespace and name in GRAPH_NODES})
        return [f"{namespace.rstrip('/')}/{name}" for name in found]

    def dead(self, recorder_fatal: bool = True) -> bool:
        dead = self.graph.dead()
        if names.VIEW_NODE in dead:  # an observer: the flight goes on without it
            rc = dead.pop(names.VIEW_NODE)
            if self.view_died is None:
                self.view_died = rc
                log = self.graph.nodes[names.VIEW_NODE].log_path
                lost = f'; {self.options.foxglove_mcap} is incomplete' \
                    if self.options.foxglove_mcap else ''
                print(f'\nnode {names.VIEW_NODE} died with exit code {rc}'
                      f'{f" (log: {log})" if log else ""}: the live view is gone{lost}; the '
                      'flight goes on', file=sys.stderr, flush=True)
        if not recorder_fatal and names.RECORDER_NODE in dead:
            rc = dead.pop(names.RECORDER_NODE)
            if self.recorder_died is None:
                self.recorder_died = rc
                print(f'\nnode {names.RECORDER_NODE} died with exit code {rc}: the recording '
                      f'{self.options.record} is incomplete; the flight goes on',
                      file=sys.stderr, flush=True)
        if dead:
            for name, rc in dead.items():
                log = self.graph.nodes[name].log_path
                where = f' (log: {log})' if log else ''
                lines = log.read_text().strip().splitlines() if log and log.exists() else []
                said = f': {lines[-1]}' if lines else ''
                print(f'node {name} died with exit code {rc}{where}{said}', file=sys.stderr,
                      flush=True)
        return bool(dead)

    def _bring_up(self, m: FlightMonitor) -> bool:
        """The managed nodes in order (:class:`LifecycleManager`: configure all, then activate
        the planner, the controller and last the simulator, whose time then starts); say which
        node failed and why."""
        namespace = m.get_namespace().rstrip('/')
        targets = [f'{namespace}/{n}' for n in MANAGED_NODES]
        manager = LifecycleManager(m, targets, lambda: m.spin_once(SPIN_PERIOD_S))
        error = manager.bring_up(STARTUP_TIMEOUT_S, dead=self.dead)
        if error:
            print(f'graph not brought up: {error}', file=sys.stderr, flush=True)
            return False
        print(f'graph ready in {time.monotonic() - self.wall0:.1f} s: '
              f'{", ".join(MANAGED_NODES)} configured and active', flush=True)
        return True

    def _wait_connected(self, m: FlightMonitor) -> bool:

        checks = {
            'odometry from quad_sim': lambda: m.odom_count > 0,
            'status from apf_planner': lambda: bool(m.status.state),
            'apf_planner on goal_pose': lambda: m.count_subscribers(names.GOAL_POSE) >= 1,
            'quad_controller on cmd_vel': lambda: m.count_subscribers(names.CMD_VEL) >= 1,
            'rotor commands from quad_controller':
                lambda: m.count_publishers(names.CMD_ROTOR_SPEEDS) >= 1,
        }
        if self.options.record is not None:
            checks['graph_recorder on odom'] = lambda: any(
                info.node_name == names.RECORDER_NODE
                for info in m.get_subscriptions_info_by_topic(names.ODOM))
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        noted = False
        missing = list(checks)
        while time.monotonic() < deadline:
            m.spin_once(SPIN_PERIOD_S)
            if self.dead():
                return False
            missing = [k for k, ok in checks.items() if not ok()]
            if missing and not noted and time.monotonic() - self.wall0 > SLOW_STARTUP_NOTE_S:
                noted = True
                print(f'still waiting for {", ".join(missing)} (the first run after a change '
                      'compiles the Numba kernels; up to a minute)', flush=True)
            if not missing:
                print(f'graph connected in {time.monotonic() - self.wall0:.1f} s '
                      f'(domain {self.options.domain_id})', flush=True)
                return True
        print(f'graph did not connect within {STARTUP_TIMEOUT_S:g} s; missing: '
              f'{", ".join(missing)}', file=sys.stderr, flush=True)
        return False

    def _fly(self, m: FlightMonitor) -> int:
        opt = self.options
        t_start = m.t_s
        next_print = time.monotonic()
        while True:
            m.spin_once(SPIN_PERIOD_S)
            now = time.monotonic()
            if self.dead(recorder_fatal=False):
                return EXIT_GRAPH_FAILED
            if now >= next_print:
                next_print = now + PROGRESS_PERIOD_S
                self._progress(m)
            if opt.timeout_s is not None and now - self.wall0 > opt.timeout_s:
                print(f'\n--timeout {opt.timeout_s:g} s reached', flush=True)
                return EXIT_REACHED if m.goal is None else reached_code(m.state)
            if m.sim_status.crashed:  # the simulator has stopped: the flight is over
                self._progress(m)
                print(f'\nCRASHED: {m.sim_status.reason}', flush=True)
                return EXIT_NOT_REACHED
            if m.goal is None:
                continue
            if m.state is FlightState.REACHED and opt.exit_on_reached:
                self._progress(m)
                return EXIT_REACHED
            if opt.goal is not None and m.t_s - t_start > self.time_limit_s:
                self._progress(m)
                print(f'\ntime limit of {self.time_limit_s:g} simulated s reached', flush=True)
                return reached_code(m.state)

    @staticmethod
    def _progress(m: FlightMonitor) -> None:
        d = math.nan if m.goal is None or m.position is None else \
            float(np.linalg.norm(m.position - m.goal))
        line = progress_line(m.t_s, m.status.state, d, m.status.clearance_m,
                             m.status.values.get('vehicle_state', ''))
        tty = sys.stdout.isatty()
        print(('\r' + line) if tty else line, end='' if tty else '\n', flush=True)

    def _salvage(self, record: Path) -> None:
        """The recorder died mid-flight, or did not close its recording at the stop: make what
        it wrote readable, and say what is there."""
        why = (f'{names.RECORDER_NODE} died with exit code {self.recorder_died} during the flight'
               if self.recorder_died is not None else
               f'{names.RECORDER_NODE} did not close it at the stop (see its log)')
        try:
            count = salvage_bag(record)
        except (OSError, ValueError) as exc:
            print(f'recording {record} INCOMPLETE ({why}) and not readable: {exc}',
                  file=sys.stderr, flush=True)
            return
        print(f'recording {record} INCOMPLETE: {why}; the {count} messages it wrote are '
              'readable (rewritten as a closed recording from its complete MCAP records)',
              file=sys.stderr, flush=True)

    def _run_swarm(self) -> int:
        """A multi-vehicle test (:func:`apf_experiments.graph.launch_swarm.run_swarm`)."""
        return run_swarm(self)

    def summary(self) -> dict[str, object]:
        """The flight's summary so far (:func:`flight_summary` of the monitor's facts; several
        vehicles: :func:`apf_experiments.graph.launch_swarm.swarm_summary`)."""
        if self.swarm:
            if not self.monitors:
                raise RuntimeError('Launcher.summary: the graph was not run')
            now = time.monotonic()
            end = self.flight_wall_end if self.flight_wall_end is not None else now
            start = self.flight_wall0 if self.flight_wall0 is not None else self.wall0
            return swarm_summary(self.monitors, self.goals, self.scenario.name, self.method,
                                 wall_time_s=now - self.wall0,
                                 flight_sim_s=max(m.t_s for m in self.monitors) -
                                 self.flight_sim0, flight_wall_s=end - start)
        if self.monitor is None:
            raise RuntimeError('Launcher.summary: the graph was not run')
        m = self.monitor
        now = time.monotonic()
        end = self.flight_wall_end if self.flight_wall_end is not None else now
        start = self.flight_wall0 if self.flight_wall0 is not None else self.wall0
        return flight_summary(FlightFacts.of(m), self.scenario.name, self.method,
                              wall_time_s=now - self.wall0,
                              flight_sim_s=m.t_s - self.flight_sim0, flight_wall_s=end - start)

    def _report(self) -> None:
        out, record = self.options.out, self.options.record
        if record is not None:
            if self.recorder_died is None and (record / 'metadata.yaml').exists():
                print(f'recording {record} written', flush=True)
            else:  # died, or not closed at the stop: its complete records are still readable
                self._salvage(record)
        if self.monitor is None or self.monitor.odom_count == 0:
            return
        s = self.summary()
        print('\n' + summary_line(s), flush=True)
        if out is None:
            return
        out.mkdir(parents=True, exist_ok=True)
        (out / 'summary.json').write_text(json.dumps(s, indent=2) + '\n')
        plot_trajectory(self.monitor.trajectory(), self.scenario, self.monitor.goal,
                        out / 'trajectory.png', f"{s['scenario']} / {s['method']}: "
                        f"{s['outcome']}")
        print(f'wrote {out}/summary.json and trajectory.png', flush=True)


def view_params(opt: LaunchOptions) -> dict[str, object] | None:
    """The live view's parameters for ``--foxglove`` / ``--foxglove-mcap`` (None: no view).

    Raises:
        LaunchError: an MCAP path that is a folder or whose folder cannot be made.
    """
    if opt.foxglove_port is None and opt.foxglove_mcap is None:
        return None
    view: dict[str, object] = {'host': opt.foxglove_host}
    if opt.foxglove_port is not None:
        view['port'] = opt.foxglove_port
    if opt.foxglove_mcap is not None:
        path = opt.foxglove_mcap
        if path.is_dir():
            raise LaunchError(f'--foxglove-mcap {path}: is a folder', EXIT_GRAPH_FAILED)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LaunchError(f'--foxglove-mcap {path}: {exc}', EXIT_GRAPH_FAILED) from None
        view['mcap_path'] = str(path.resolve())
    return view


def _interrupt(signum: int, frame: object) -> None:
    """A signal handler that raises KeyboardInterrupt, as Python's own does for SIGINT."""
    raise KeyboardInterrupt

"""The simulator node: Corke's quadrotor integrated from the rotor speeds it is sent.

Publishes ``odom`` (nav_msgs/Odometry) at ``odom_rate_hz``, with ``lidar_enabled`` each scan of
the simulated LiDAR (:mod:`quad_sim.core.lidar`, ``lidar.*`` parameters, an Ouster OS0-32 at
10 Hz by default) on ``points`` (sensor_msgs/PointCloud2, x y z float32 in ``base_link``, stamped
with the scan's simulated time and sent before the odometry of that stamp), the world's
``obstacles``
(visualization_msgs/MarkerArray, transient local, republished while any obstacle moves) and
``/clock`` (rosgraph_msgs/Clock, the simulation time every other node can follow with
``use_sim_time``). Subscribes ``cmd_rotor_speeds`` (sensor_msgs/JointState).

Several vehicles: a test that lists ``vehicles`` is simulated whole in this one node, vehicle K
(1-based) with its topics under ``uavK/`` (``/uavK/odom``, ``/uavK/cmd_rotor_speeds``,
``/uavK/sim_status``; obstacles and ``/clock`` once), each a :class:`SimVehicle` with what is
said below of "the vehicle": its own rotor command and one-driver attribution, ESC timeout,
crash and ground state. Lockstep advances when every vehicle's controller has answered the
current odometry, real time ticks once every one has (or the answer wait runs out); two
vehicles within twice the radius are reported (``VEHICLE COLLISION``), and the closest pair
at exit. A single-vehicle test is one vehicle with no prefix, as before.

The ground (the scenario's ``ground_z_m``) stops the vehicle (:mod:`quad_sim.core.dynamics`); a
start on it starts landed with idle rotors. ``sim_status`` (diagnostic_msgs/DiagnosticArray,
latched) says the vehicle's state, ``FLYING``, ``LANDED`` or ``CRASHED``, once at start and at
every change: an impact faster than ``CRASH_SPEED_M_S`` (``ground_impact_m_s``) or a state no
quadrotor can be in (``reason``) is a crash, logged once; the simulator then stops integrating
(the vehicle lies where it ended) and keeps publishing that state, so the graph still runs.

Two ways to run (``lockstep`` parameter):

- real time (default): a wall-clock timer advances the physics by one odometry period every
  ``1 / (odom_rate_hz * real_time_factor)`` wall seconds, with the latest rotor command, but
  never ahead of the controller (:mod:`quad_sim.core.pace`): a tick whose odometry is not yet
  answered waits for the answer (at most ``real_time_answer_wait_s`` wall seconds), so a factor
  the machine cannot sustain drops to what the graph sustains, and the simulator says which
  factor it achieves. Rotors whose command stops coming for ``esc_timeout_s`` of simulated time
  are commanded to 0 rad/s (a real ESC stops a motor whose signal is lost) and the vehicle
  falls.
- lockstep (fast mode): the simulator publishes odometry and waits for the rotor command stamped
  with that odometry's time, then advances one period. The loop runs as fast as the three
  processes can exchange messages, and the controller always acts on the state it was sent, as
  in the in-process runner (and, with ``lockstep_setpoint_period_s`` set, on the planner's
  setpoint for that state). Time starts only once ``lockstep_min_subscribers`` subscribers listen
  to odometry (the launcher counts the planner, the controller, its flight monitor and a
  recorder), so that no node misses the beginning. If no answer comes for
  ``lockstep_resend_s`` wall seconds (at start, or while a controller restarts), the same
  odometry is sent again; simulated time does not move without the controller.

One driver: ``cmd_rotor_speeds`` may have one publisher. With a second one, the simulator says so
at once (naming both) and from then on acts only on a command it can attribute to its own loop
(:class:`~apf_msgs_py.hot_path.CommandAttribution`): a valid command that answers an odometry
this simulator sent, newer than the last command acted on, in its publisher's sequence. Invalid
messages (a hostile flood) are refused as always and cost the vehicle nothing. Two valid
commands answering one odometry (sent once), or out of sequence, prove two controllers: then no
command is acted on until one publisher is left, so in real time the ESC timeout spins the rotors
down, and in lockstep time does not advance. The vehicle is never driven by two controllers.

Every parameter (:class:`quad_sim.core.params.SimParams`: declared there once, with its range and
description) is read at start-up only; a run-time set is refused with that reason.

The simulator owns simulated time, so its own stepping runs on the steady wall clock. The rotor
commands and the stepping period are served by one loop on the main thread
(:mod:`apf_msgs_py.hot_path`), apart from rclpy's executor, whose per-message overhead was most of
a lockstep period.
"""

from __future__ import annotations

from collections import deque
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import (
    COL_VCOUNT,
    COL_VSTART,
    COL_VX,
    COL_VZ,
    ObstacleSet,
    ObstacleSpec,
    min_clearance,
)
from apf_msgs_py.core.parameters import ParameterValueError
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IZ, POSITION, QuadrotorParams
from apf_msgs_py.diagnostics import Diagnostics, refused_values
from apf_msgs_py.hot_path import CommandAttribution, HotPath, spin_hot_path
from apf_msgs_py.lifecycle import LifecycleParams, ManagedNode
from apf_msgs_py.obstacle_markers import marker_array_from_specs
from apf_msgs_py.point_clouds import cloud_from_points
from apf_msgs_py.runtime import run_node
from apf_msgs_py.throttled_log import ThrottledLog, reason_key
from quad_sim.core.dynamics import (
    FAULT_NAMES,
    FAULT_NONE,
    initial_state,
    rk4_steps_ground,
    rotation_matrix,
    state_fault,
)
from quad_sim.core.lidar import Lidar
from quad_sim.core.pace import RealTimePace
from quad_sim.core.params import CRASH_SPEED_M_S, SimParams
from quad_sim.core.scenario import (
    Scenario,
    builtin_names,
    builtin_scenario,
    load_scenario,
    obstacle_geometry,
)

LIDAR_PREFIX = 'lidar'
PARAMETERS = (('', SimParams), (LIDAR_PREFIX, LidarSpec), ('', LifecycleParams))
"""The node's parameters: (prefix, the dataclass that declares them)."""
# Latency samples kept for the report (the most recent ones).
LATENCY_SAMPLES = 100_000

# Vehicle states of sim_status.
FLYING = 'FLYING'
LANDED = 'LANDED'
CRASHED = 'CRASHED'


def resolve_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name (``demo``, ``table_viii``...) or a YAML file by path."""
    if name_or_path in builtin_names():
        return builtin_scenario(name_or_path)
    return load_scenario(name_or_path)


class SimVehicle:
    """One simulated vehicle: its state, its topics (``prefix``: '' for the only vehicle of a
    single-vehicle test, ``uavK/`` for vehicle K of a multi-vehicle one), its rotor command and
    its one-driver bookkeeping. The node owns time, obstacles and the loop."""

    def __init__(self, node: QuadSimNode, index: int, prefix: str, position: np.ndarray,
                 yaw_rad: float, landed: bool) -> None:
        self.node = node
        self.index = index
        self.prefix = prefix
        self.label = prefix.rstrip('/') or 'vehicle'
        vehicle = node._vehicle
        self.state = initial_state(position, yaw_rad, vehicle, landed)
        self.rotor_cmd = np.zeros(4) if landed else np.full(4, vehicle.hover_rotor_speed_rad_s)
        self.vehicle_state = ''
        self.impact_m_s: float | None = None
        self.crash_reason = ''
        self.collided = False
        self.answered = False             # the current odometry has its rotor command
        self.last_command_t_ns: int | None = None   # simulated time of the last command
        self.esc_cut = False
        # One driver: several publishers on its cmd_rotor_speeds; lockstep: the stamp of an
        # odometry sent again (one controller may answer it twice).
        self.rotor_publishers_conflict = False
        self.resent_ns: int | None = None
        self.odom_pub = node.create_publisher(Odometry, prefix + names.ODOM, qos.STATE)
        self.status_pub = node.create_publisher(DiagnosticArray, prefix + names.SIM_STATUS,
                                                qos.LATCHED)
        self.odom_writer = serialized.OdometryWriter()
        label = f'{self.label} ' if prefix else ''
        self.odom_stream = node.diagnostics.stream(f'{label}odometry', node._odom_rate_hz)
        self.rotor_stream = node.diagnostics.stream(f'{label}rotor commands',
                                                    node._odom_rate_hz)
        self.rotor_sub = node.hot_path.subscribe(
            JointState, prefix + names.CMD_ROTOR_SPEEDS, self.on_rotor_speeds, qos.COMMAND,
            raw=True, exclusive=True, attributed=True, on_conflict=self.on_rotor_conflict)
        self.attribution = CommandAttribution(node.hot_path, self.rotor_sub.topic_name)

    def log_prefix(self) -> str:
        return f'{self.label}: ' if self.prefix else ''

    def on_rotor_speeds(self, data: bytes) -> None:
        # A refused command (unreadable, negative, beyond ROTOR_COMMAND_BOUND_FACTOR x the
        # rotor limit) changes nothing: the motors keep the last valid command. Within the
        # bound, a speed saturates at the rotor limits, as an ESC does.
        node = self.node
        lo, hi = node._vehicle.min_rotor_speed_rad_s, node._vehicle.max_rotor_speed_rad_s
        topic = self.prefix + names.CMD_ROTOR_SPEEDS
        try:
            answered_ns, speeds = serialized.rotor_speeds_from_serialized(data)
            bounded, saturated = conv.bounded_rotor_speeds(speeds, lo, hi)
        except ValueError as exc:
            node._refusals.refuse(topic, reason_key(str(exc)),
                                  f'{self.log_prefix()}rotor command refused, keeping the '
                                  f'previous one: {exc}')
            return
        if self.rotor_publishers_conflict and not self.attributed(answered_ns):
            return
        if saturated:
            node._refusals.refuse(f'{topic} saturated', 'saturated',
                                  f'{self.log_prefix()}rotor command '
                                  f'{np.round(speeds, 1).tolist()} saturated at '
                                  f'[{lo:g}, {hi:g}] rad/s')
        self.rotor_cmd = bounded
        self.rotor_stream.tick()
        self.attribution.acted(answered_ns)
        self.last_command_t_ns = node._t_ns
        if answered_ns == node._t_ns and not self.answered:
            self.answered = True
            node._vehicle_answered()

    def on_rotor_conflict(self, conflict: bool) -> None:
        """Several publishers on this vehicle's cmd_rotor_speeds (True), or one again."""
        self.rotor_publishers_conflict = conflict
        if not conflict:
            self.attribution.reset()

    def attributed(self, answered_ns: int) -> bool:
        """Several publishers: whether a valid command answering ``answered_ns`` is this
        vehicle's controller's; says once when two controllers are proven."""
        ok, proof = self.attribution.attribute(answered_ns, newest_ns=self.node._t_ns,
                                               repeated_ok=answered_ns == self.resent_ns)
        if proof:
            self.node.get_logger().error(
                f'{self.log_prefix()}two controllers drive this vehicle ({proof}); acting on '
                f'no rotor command until one publisher is left on {self.attribution.topic}')
        return ok

    def esc_check(self) -> None:
        """Real time: rotors whose command stopped coming for ``esc_timeout_s`` of simulated
        time are commanded to 0 (armed by the first command), until commands come back."""
        last = self.last_command_t_ns
        if last is None:
            return
        node = self.node
        lost = node._t_ns - last >= node._esc_timeout_ns
        if lost and not self.esc_cut:
            self.esc_cut = True
            node.get_logger().error(
                f'{self.log_prefix()}ESC timeout: no rotor command for '
                f'{node._esc_timeout_ns * 1e-9:g} s at t={node.t_s:.3f} s (last at '
                f't={last * 1e-9:.3f} s); rotors commanded to 0 rad/s, the vehicle falls')
        elif not lost and self.esc_cut:
            self.esc_cut = False
            node.get_logger().warning(f'{self.log_prefix()}rotor commands back at '
                                      f't={node.t_s:.3f} s')
        if self.esc_cut:
            self.rotor_cmd = np.zeros(4)

    def step(self) -> None:
        """One odometry period of physics (nothing for a crashed vehicle: it lies where it
        ended)."""
        if self.vehicle_state == CRASHED:
            return
        node = self.node
        state, impact = rk4_steps_ground(self.state, self.rotor_cmd, node._vehicle_array,
                                         node._dt_s, node._substeps, node._ground_z_m)
        fault = FAULT_NONE if impact == impact else state_fault(state)  # (NaN: no impact)
        if fault == FAULT_NONE:
            self.state = state
        if impact == impact:
            self.crash(f'ground impact at {impact:.2f} m/s vertical, above the crash speed '
                       f'{CRASH_SPEED_M_S:g} m/s', impact)
        elif fault != FAULT_NONE:
            self.crash(f'{FAULT_NAMES[fault]} (state {np.round(state, 3).tolist()}); the '
                       'last physical state is kept', None)
        else:
            self.update_vehicle_state()

    def crash(self, reason: str, impact_m_s: float | None) -> None:
        self.impact_m_s = impact_m_s
        self.crash_reason = reason
        self.node.get_logger().error(f'{self.log_prefix()}CRASHED at t={self.node.t_s:.3f} s: '
                                     f'{reason}; the simulator stops integrating it')
        self.set_vehicle_state(CRASHED)

    def update_vehicle_state(self) -> None:
        self.set_vehicle_state(LANDED if self.state[IZ] <= self.node._ground_z_m else FLYING)

    def set_vehicle_state(self, state: str) -> None:
        """Publish ``sim_status`` when the vehicle's state changes (latched: a late subscriber
        hears the last one)."""
        if state == self.vehicle_state:
            return
        node = self.node
        self.vehicle_state = state
        level = DiagnosticStatus.ERROR if state == CRASHED else DiagnosticStatus.OK
        impact = '' if self.impact_m_s is None else f'{self.impact_m_s:.4f}'
        status = DiagnosticStatus(
            level=level, name=node.get_fully_qualified_name(),
            hardware_id=names.SIM_NODE + ('/' + self.label if self.prefix else ''),
            message=self.crash_reason or state.lower(),
            values=[KeyValue(key='state', value=state),
                    KeyValue(key='ground_impact_m_s', value=impact),
                    KeyValue(key='ground_z_m', value=f'{node._ground_z_m:g}'),
                    KeyValue(key='reason', value=self.crash_reason),
                    KeyValue(key='t_s', value=f'{node.t_s:.3f}')])
        self.status_pub.publish(DiagnosticArray(
            header=Header(stamp=conv.s_to_stamp(node.t_s), frame_id=names.WORLD_FRAME),
            status=[status]))

    def check_collision(self, obstacles: ObstacleSet) -> None:
        node = self.node
        radius = node._vehicle.vehicle_radius_m
        clearance = float(min_clearance(obstacles.rows, obstacles.vertices,
                                        self.state[POSITION]))
        if clearance < radius and not self.collided:
            self.collided = True
            node.get_logger().error(
                f'{self.log_prefix()}COLLISION at t={node.t_s:.3f} s: vehicle centre '
                f'{clearance:.3f} m from an obstacle surface, inside its radius {radius:.2f} m')
        elif clearance >= radius:
            self.collided = False

    def publish_odometry(self) -> None:
        self.odom_pub.publish(self.odom_writer.write(self.state, self.node._t_ns))
        self.odom_stream.tick()


class QuadSimNode(ManagedNode):
    """Thin ROS wrapper of :mod:`quad_sim.core.dynamics`: one vehicle, or every vehicle of a
    multi-vehicle test, each under its own namespace (:class:`SimVehicle`)."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(names.SIM_NODE, **node_kwargs)
        self.params = params = self.declare_params(SimParams)
        self._dt_s = params.physics_dt_s
        odom_rate_hz = params.odom_rate_hz
        rtf = params.real_time_factor
        self._lockstep = params.lockstep
        self._resend_s = params.lockstep_resend_s
        self._min_listeners = params.lockstep_min_subscribers
        self._all_listening = False
        clock_rate_hz = params.clock_rate_hz

        try:
            self._scenario = resolve_scenario(params.scenario)
        except (OSError, ValueError) as exc:
            raise ParameterValueError(f'scenario {params.scenario!r}: {exc}') from None
        test = self._pick_test(params.test_id)
        start = params.start_position
        if test.is_swarm and len(start) == 3:
            raise ParameterValueError(
                f'start_position {list(start)}: test {test.id} lists {len(test.vehicles)} '
                'vehicles, each with its start; start_position applies to one vehicle only')
        positions = [np.array(start, dtype=float)] if len(start) == 3 else \
            [np.array(t.start, dtype=float) for t in test.tasks]
        self._vehicle = QuadrotorParams(motor_time_constant_s=params.motor_time_constant_s)
        self._vehicle_array = self._vehicle.as_array()
        self._ground_z_m = self._scenario.ground_z_m
        for position in positions:
            if not position[2] >= self._ground_z_m:
                raise ParameterValueError(
                    f'start_position z {position[2]:g} m lies below the scenario\'s ground at '
                    f'ground_z_m={self._ground_z_m:g} m')
        self._period_s = params.odom_period_s
        self._substeps = params.substeps
        self._step_ns = round(self._period_s * 1e9)
        self._t_ns = 0
        self._geometry = obstacle_geometry(self._scenario)
        self._obstacles0 = self._scenario.obstacles
        self._moving = bool(len(self._obstacles0)) and bool(
            np.any(self._obstacles0.rows[:, COL_VX:COL_VZ + 1] != 0.0))
        self._obstacle_every = max(1, round(1.0 / (params.obstacle_rate_hz * self._period_s)))
        # /clock at a lower rate than odometry: every node with use_sim_time wakes for each
        # message in rclpy's executor (about 0.5 ms of CPU each, measured in lockstep), and the
        # nodes time everything they do by odometry stamps, not by their clock. It goes with
        # every round(odom_rate_hz / clock_rate_hz)-th odometry (50 Hz: every fifth one, between
        # the planning instants, see _publish_state).
        self._clock_every = max(1, round(odom_rate_hz / clock_rate_hz))
        # Refused and saturated rotor commands: a line a second per reason at most, counted.
        self._refusals = ThrottledLog(self.get_logger().error)
        self._last_publish_wall_ns = 0
        self._latencies_ms: deque[float] = deque(maxlen=LATENCY_SAMPLES)
        # Real time: the pace (never ahead of the controllers' answers) and the ESC timeout.
        self._pace = RealTimePace(rtf, params.real_time_answer_wait_s)
        self._odom_rate_hz = odom_rate_hz
        # /diagnostics (apf_msgs_py.diagnostics): rates in simulated time.
        self.diagnostics = Diagnostics(self, now_s=lambda: self._t_ns * 1e-9,
                                       state=lambda: 'LOCKSTEP' if self._lockstep else
                                       'REAL_TIME', values=self._diagnostic_values)
        self._tick_pending = False        # a tick waits for the answers
        self._esc_timeout_ns = round(params.esc_timeout_s * 1e9)
        # Several vehicles: the pairs within twice the radius now, the closest pair ever.
        self._touching: set[tuple[int, int]] = set()
        self.min_separation_m = math.inf

        self._start_position = positions[0]
        self._started = False  # the first odometry went out (on the first activation)
        self._clock_pub = self.create_publisher(ClockMsg, names.CLOCK, qos.STATE)
        self._obstacle_pub = self.create_publisher(MarkerArray, names.OBSTACLES, qos.LATCHED)
        # The stepping loop: rotor commands and the stepping period (lockstep: the resend check;
        # real time: one odometry period per tick) on the main thread, apart from the executor
        # (which serves only the parameter services here), so all of the simulation runs on one
        # thread.
        self.hot_path = HotPath(
            self, period_s=self._resend_s if self._lockstep else self._period_s / rtf,
            on_period=self._resend if self._lockstep else self._tick)
        prefixes = [names.vehicle_prefix(k) for k in range(len(positions))] \
            if test.is_swarm else ['']
        self.vehicles = [
            SimVehicle(self, k, prefix, position, params.start_yaw_rad,
                       self._scenario.starts_landed(position))
            for k, (prefix, position) in enumerate(zip(prefixes, positions, strict=True))]
        self._publish_obstacles()
        for v in self.vehicles:
            v.update_vehicle_state()
        self._setup_lidar(params.lidar_enabled)
        mode = 'lockstep' if self._lockstep else f'real time x{rtf:g}'
        starts = '; '.join(
            f'{v.log_prefix()}start {np.round(v.state[POSITION], 3).tolist()}'
            f'{" (landed)" if v.vehicle_state == LANDED else ""}' for v in self.vehicles)
        self.get_logger().info(
            f'scenario {self._scenario.name!r} test {test.id}: {starts}, ground z '
            f'{self._ground_z_m:g} m, {len(self._obstacles0)} obstacles, {mode}, '
            f'physics {1.0 / self._dt_s:g} Hz, odometry {odom_rate_hz:g} Hz')
        self.start_lifecycle()

    # --- lifecycle (apf_msgs_py.lifecycle) ---------------------------------------------------

    def configure(self) -> None:
        self._warm_up(self._start_position)

    def activate(self) -> None:
        """Simulated time may run: the first activation sends the first scan and odometry
        (lockstep then waits for its listeners as always); a later one goes on from where the
        deactivation stopped it."""
        if not self._started:
            self._started = True
            self._publish_scan()
            self._publish_state()

    def _diagnostic_values(self) -> list[tuple[str, str]]:
        """The simulator's status on /diagnostics: each vehicle's state, the real-time ticks that
        waited for (or went without) the controllers' answer, refused commands by input."""
        out = [(f'{v.label} state', v.vehicle_state) for v in self.vehicles]
        out += [('sim_time_s', f'{self._t_ns * 1e-9:.3f}'),
                ('deadline_misses', str(self._pace.waits + self._pace.gave_up)),
                ('answers_given_up', str(self._pace.gave_up))]
        out += refused_values(self._refusals.counts)
        return out

    def _warm_up(self, position: np.ndarray) -> None:
        """Compile (or load from Numba's cache) the stepping kernels before the first odometry,
        as the planner and the controller do: the first real-time step is then not seconds
        late, and the compiler's memory (about 50 MB on a cold cache) is taken before anyone
        measures the node's memory (``scripts/soak.py``)."""
        state = initial_state(position, 0.0, self._vehicle, False)
        state, _ = rk4_steps_ground(state, np.full(4, self._vehicle.hover_rotor_speed_rad_s),
                                    self._vehicle_array, self._dt_s, self._substeps,
                                    self._ground_z_m)
        state_fault(state)
        obstacles = self._obstacles0
        if len(obstacles):
            min_clearance(obstacles.rows, obstacles.vertices, position)

    def _setup_lidar(self, enabled: bool) -> None:
        """The simulated LiDAR (:mod:`quad_sim.core.lidar`), if ``lidar_enabled``: a scan every
        ``1 / lidar.rate_hz`` of simulated time, which must be a whole number of odometry
        periods."""
        spec = self.declare_params(LidarSpec, LIDAR_PREFIX)
        self._lidar: Lidar | None = None
        if not enabled:
            return
        if len(self.vehicles) > 1:
            raise ParameterValueError(
                f'lidar_enabled: this test has {len(self.vehicles)} vehicles; the '
                'simulated LiDAR serves a single-vehicle test only (so far)')
        every = spec.period_s / self._period_s
        if abs(every - round(every)) > 1e-6 or round(every) < 1:
            raise ParameterValueError(
                f'lidar.rate_hz {spec.rate_hz:g} must divide the odometry rate '
                f'{1.0 / self._period_s:g} Hz')
        self._lidar = Lidar(spec)
        # The scan's kernels loaded (or compiled) now, as _warm_up loads the stepping's: the
        # first real-time scan must not be seconds late.
        self._lidar.points(self._obstacles0, self._ground_z_m, self.vehicles[0].state[POSITION],
                           np.eye(3), 0)
        self._scan_every = round(every)
        self._scan_index = 0
        self._points_pub = self.create_publisher(PointCloud2, names.POINTS, qos.CLOUD_OUT)

    def _publish_scan(self) -> None:
        """One scan from the vehicle's pose now, on ``points`` in ``base_link``, stamped with
        the simulated time (before the odometry of the same stamp goes out)."""
        if self._lidar is None:
            return
        st = self.vehicles[0].state
        rot = rotation_matrix(st[IPHI], st[ITHETA], st[IPSI])
        pts = self._lidar.points(self._current_obstacles(), self._ground_z_m, st[POSITION], rot,
                                 self._scan_index)
        self._scan_index += 1
        self._points_pub.publish(cloud_from_points(pts, conv.ns_to_stamp(self._t_ns)))

    def _pick_test(self, test_id: int):  # noqa: ANN202
        tests = self._scenario.tests
        if test_id == 0:
            return tests[0]
        for t in tests:
            if t.id == test_id:
                return t
        raise ParameterValueError(f'test_id {test_id}: scenario {self._scenario.name!r} has no '
                                  f'such test; ids are {[t.id for t in tests]}')

    @property
    def t_s(self) -> float:
        """Simulated time, s."""
        return self._t_ns * 1e-9

    @property
    def vehicle_state(self) -> str:
        """The (first) vehicle's ``FLYING``, ``LANDED`` or ``CRASHED``."""
        return self.vehicles[0].vehicle_state

    # --- stepping ----------------------------------------------------------------------------

    def _all_answered(self) -> bool:
        return all(v.answered for v in self.vehicles)

    def _vehicle_answered(self) -> None:
        """A vehicle's controller answered the current odometry: once every one has, time
        goes on (lockstep) or the waiting tick goes (real time); not while inactive."""
        if not self._all_answered() or not self.active:
            return
        now = time.monotonic_ns()
        self._latencies_ms.append((now - self._last_publish_wall_ns) * 1e-6)
        if self._lockstep and self._listening():
            self._advance()
        elif not self._lockstep:
            self._pace.answered(now)
            if self._tick_pending:
                self._advance_real_time()

    def _tick(self) -> None:
        """Real-time mode: one odometry period with the latest rotor commands, once every
        controller has answered the current odometry (:class:`RealTimePace`)."""
        if not self.active:
            return
        if self._pace.may_advance(time.monotonic_ns(), self._all_answered()):
            self._advance_real_time()
        else:
            self._tick_pending = True

    def _advance_real_time(self) -> None:
        self._tick_pending = False
        for v in self.vehicles:
            v.esc_check()
        self._advance()
        report = self._pace.advanced(time.monotonic_ns(), self._t_ns)
        # (rclpy's logger wants one severity per call site.)
        if report is not None and report.sustained:
            self.get_logger().info(report.text())
        elif report is not None:
            self.get_logger().warning(report.text())

    def _listening(self) -> bool:
        """Lockstep: whether ``lockstep_min_subscribers`` listen to every vehicle's odometry
        (checked until they first do; the resend brings the first odometry back meanwhile)."""
        if not self._all_listening:
            self._all_listening = all(v.odom_pub.get_subscription_count() >= self._min_listeners
                                      for v in self.vehicles)
            if self._all_listening:
                self.get_logger().info(
                    f'{self._min_listeners} subscriber(s) on odometry: simulated time starts')
        return self._all_listening

    def _resend(self) -> None:
        """Lockstep mode: send the current odometry again to every vehicle whose controller
        has not answered it (to every vehicle while simulated time waits for its listeners)."""
        if not self.active:
            return
        if time.monotonic_ns() - self._last_publish_wall_ns < self._resend_s * 1e9:
            return
        if self._all_answered():
            if self._listening():
                self._advance()
                return
            for v in self.vehicles:
                v.answered = False
        waiting = [v for v in self.vehicles if not v.answered]
        for v in waiting:
            v.resent_ns = self._t_ns
        self._publish_state(waiting)

    def _advance(self) -> None:
        for v in self.vehicles:
            v.step()
            v.answered = False
        self._t_ns += self._step_ns
        step = self._t_ns // self._step_ns
        if self._moving and step % self._obstacle_every == 0:
            self._publish_obstacles()
        if self._lidar is not None and step % self._scan_every == 0:
            self._publish_scan()
        self._check_collision()
        self._publish_state()

    # --- outputs -----------------------------------------------------------------------------

    def _current_obstacles(self) -> ObstacleSet:
        return self._obstacles0.moved(self.t_s) if self._moving else self._obstacles0

    def _publish_obstacles(self) -> None:
        stamp = conv.s_to_stamp(self.t_s)
        specs = self._geometry
        if self._moving:
            moved = self._current_obstacles()
            specs = [self._moved_spec(spec, moved, i) for i, spec in enumerate(specs)]
        self._obstacle_pub.publish(marker_array_from_specs(specs, stamp))

    @staticmethod
    def _moved_spec(spec: ObstacleSpec, moved: ObstacleSet, i: int) -> ObstacleSpec:
        row = moved.rows[i].copy()
        start, count = int(row[COL_VSTART]), int(row[COL_VCOUNT])
        vertices = moved.vertices[start:start + count].copy() if count else spec.vertices
        row[COL_VSTART] = 0
        return ObstacleSpec(kind=spec.kind, row=row, vertices=vertices)

    def _check_collision(self) -> None:
        obstacles = self._current_obstacles()
        if len(obstacles):
            for v in self.vehicles:
                v.check_collision(obstacles)
        if len(self.vehicles) > 1:
            self._check_separation()

    def _check_separation(self) -> None:
        """Several vehicles: say when two come within twice the vehicle radius (once per
        contact), and keep the closest centre-to-centre distance."""
        limit = 2.0 * self._vehicle.vehicle_radius_m
        p = np.stack([v.state[POSITION] for v in self.vehicles])
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        n = len(self.vehicles)
        iu = np.triu_indices(n, 1)
        self.min_separation_m = min(self.min_separation_m, float(d[iu].min()))
        for i, j in zip(*iu, strict=True):
            pair = (int(i), int(j))
            if d[i, j] < limit and pair not in self._touching:
                self._touching.add(pair)
                self.get_logger().error(
                    f'VEHICLE COLLISION at t={self.t_s:.3f} s: {self.vehicles[i].label} and '
                    f'{self.vehicles[j].label} {d[i, j]:.3f} m apart, within twice the radius '
                    f'{limit:.2f} m')
            elif d[i, j] >= limit:
                self._touching.discard(pair)

    def _publish_state(self, vehicles: list[SimVehicle] | None = None) -> None:
        # Half a /clock period off the planning instants (the multiples of clock_every steps at
        # the defaults): every node handles /clock in its executor thread, and at a planning
        # instant the planner and the controller have better things to do with the GIL.
        if (self._t_ns // self._step_ns + self._clock_every // 2) % self._clock_every == 0:
            self._clock_pub.publish(ClockMsg(clock=conv.ns_to_stamp(self._t_ns)))
        self._last_publish_wall_ns = time.monotonic_ns()
        for v in self.vehicles if vehicles is None else vehicles:
            v.publish_odometry()

    def latency_report(self) -> str:
        """Odometry publish to the last rotor command of that step, wall time: median and p99,
        ms."""
        if not self._latencies_ms:
            return 'latency: no answered odometry'
        lat = np.asarray(self._latencies_ms)
        return (f'latency odom->rotor command: n={lat.size} median={np.median(lat):.3f} ms '
                f'p99={np.percentile(lat, 99):.3f} ms max={lat.max():.3f} ms')

    def destroy_node(self) -> None:
        """Report the loop latency before going (to stderr: by now the context that carries
        ``/rosout`` may already be shut down)."""
        print(f'[quad_sim] {self.latency_report()}', file=sys.stderr, flush=True)
        refused = ', '.join(f'{k} {v}' for k, v in sorted(self._refusals.counts.items()))
        print(f'[quad_sim] refused: {refused or "none"}', file=sys.stderr, flush=True)
        unattributed = sum(self.hot_path.unattributed.values())
        if unattributed:
            print(f'[quad_sim] rotor commands not acted on (several publishers): {unattributed}',
                  file=sys.stderr, flush=True)
        if len(self.vehicles) > 1:
            print(f'[quad_sim] {len(self.vehicles)} vehicles: min separation '
                  f'{self.min_separation_m:.3f} m', file=sys.stderr, flush=True)
        if not self._lockstep:
            pace = self._pace
            print(f'[quad_sim] real time x{pace.target_rtf:g}: achieved '
                  f'x{pace.achieved_rtf:.2f}; {pace.waits} ticks waited for the controller, '
                  f'{pace.gave_up} went on without it', file=sys.stderr, flush=True)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``quad_sim_node``."""
    run_node(QuadSimNode, args, spin=spin_hot_path)


if __name__ == '__main__':
    main()

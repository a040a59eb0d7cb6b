"""The APF planner node: odometry + goal + obstacles in, a velocity setpoint out.

Subscribes ``odom`` (nav_msgs/Odometry), ``goal_pose`` (geometry_msgs/PoseStamped) and
``obstacles`` (visualization_msgs/MarkerArray); publishes ``cmd_vel`` (geometry_msgs/TwistStamped,
world ``odom`` frame) and ``planner_status`` (diagnostic_msgs/DiagnosticArray: state, distance to
goal, nearest clearance, method). For RViz (frame ``odom``, switch off with ``viz.enabled``) it
also publishes the flown ``path`` (nav_msgs/Path) and ``planner_markers``
(visualization_msgs/MarkerArray: goal, influence rings, the velocity terms, the state), see
:mod:`apf_planner.viz`.

Operating it (docs/reference/services.md): the planner serves the vehicle's commands
``takeoff``, ``land``, ``hold``, ``resume``, ``cancel`` and ``emergency_stop``
(std_srvs/srv/Trigger, relative names, each answered at once), flies a ``mission``
(nav_msgs/Path: waypoints in order) and runs the vehicle's state machine
(:mod:`apf_planner.core.operations`): the field flies toward its target (the goal, a waypoint,
the take-off, hover or hold point) as toward a goal, so a goal alone flies as before. It hears
``sim_status`` (landed, crashed) and tells the controller to turn the rotors off or on
(``rotors_enabled``, std_msgs/Bool, latched). ``planner_status`` adds ``vehicle_state``,
``speed_m_s``, ``waypoint_index``, ``waypoint_count`` and ``rotors``; its ``time_to_goal_s``
counts from the goal's acceptance (the newest odometry when it came), not its header stamp.

Planning runs at ``plan_rate_hz`` on odometry time: each odometry message whose stamp reaches the
next planning instant triggers one evaluation of the field, so the planner follows the simulator's
clock (real time, faster than real time or lockstep) without a timer of its own, and stops
commanding when odometry stops (the controller then holds position).

Stale odometry: when no odometry has come for ``odom_timeout_s`` wall seconds (simulated time
stops with the simulator, so the watchdog runs on the steady clock), the planner says so once
(log and ``planner_status`` state ``STALE`` with a ``reason``, stamped with the last odometry)
and publishes nothing else until odometry returns; then it says so once and plans afresh from the
new odometry (a restarted simulator starts its time again), toward the same goal.

One driver: ``odom`` may have one publisher (:class:`~apf_msgs_py.hot_path.HotPath`,
``exclusive``); with two simulators on the domain it acts on neither, says so, and its status is
``CONFLICT`` until one is left (the controller then holds, its setpoints having stopped).

The ``robust`` method keeps state across planning steps (:class:`RobustPlanner`: stuck detection
and its escape path), reset by a new goal or a parameter change; it reads the obstacles' velocities
that the registry estimates from successive marker updates, and the status adds its mode and how
many escape paths it planned.

Several vehicles: ``neighbours`` names the other vehicles' odometry topics (``/uav2/odom,
/uav3/odom``). Each is heard as it arrives; at a planning instant the planner takes, of each
neighbour, the newest sample stamped before its own odometry (one odometry period old in
lockstep, as the in-process runner has it, so the two fly the same flight), its position and
velocity, as a moving obstacle of radius ``neighbour_radius_m`` (every method;
``robust`` shares the braking room and keeps right, :mod:`apf_planner.core.robust`). A
neighbour not heard for ``NEIGHBOUR_TIMEOUT_S`` of odometry time is left out. Only those
topics, the vehicle's own odometry, goal and obstacles: no central plan.

Every parameter is declared once, as a field of its dataclass (:data:`PARAMETERS`), with a range
and a description; ``ros2 param set`` changes the method or a gain at run time, and a value the
core refuses is refused with its reason. ``plan_rate_hz`` is read at start-up only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
import threading
import time
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool, Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import ObstacleSet, cylinder, min_clearance
from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.core.progress import FlightState, ProgressRule, ReachMonitor
from apf_msgs_py.core.rates import DEFAULT_RATES
from apf_msgs_py.core.vehicle import EULER, POSITION, VELOCITY
from apf_msgs_py.diagnostics import Diagnostics, refused_values
from apf_msgs_py.hot_path import HotPath, spin_hot_path
from apf_msgs_py.lifecycle import LifecycleParams, ManagedNode
from apf_msgs_py.runtime import dataclass_update, run_node, set_result
from apf_msgs_py.throttled_log import ThrottledLog, reason_key
from apf_planner import viz
from apf_planner.core import fields
from apf_planner.core.local_map import LocalMap, MapParams
from apf_planner.core.operations import (
    LAND_PREFIX,
    MAX_WAYPOINTS,
    TAKEOFF_PREFIX,
    LandParams,
    Mode,
    Operations,
    TakeoffParams,
)
from apf_planner.core.params import WORKSPACE_PREFIX, ApfParams, WorkspaceParams
from apf_planner.core.robust import RobustPlanner, ground_filter, plan_escape
from apf_planner.obstacle_registry import ObstacleRegistry
from apf_planner.perception import OBSTACLES_PREFIX, CloudInput, ObstacleSourceParams

APF_PREFIX = 'apf'
PROGRESS_PREFIX = 'progress'
MAP_PREFIX = 'map'
LIDAR_PREFIX = 'lidar'  # the beam layout the map clears along (the simulator's sensor)
DEFAULT_METHOD = 'new'


@dataclass(frozen=True)
class PlannerNodeParams:
    """The planner node's own parameters (besides ``apf.*``, ``progress.*`` and ``viz.*``)."""

    method: str = param(DEFAULT_METHOD, description='APF method: ' + ', '.join(
        m.name.lower() for m in fields.Method))
    """The APF method, by its lower-case name (changes at run time)."""
    plan_rate_hz: float = param(
        DEFAULT_RATES.plan_rate_hz, 0.1, 1000.0, 'planning rate on odometry time, Hz',
        runtime=False)
    """Planning rate, Hz of odometry time (start-up only)."""
    odom_timeout_s: float = param(
        0.5, 0.01, 60.0, 'odometry is stale when none has come for this long, wall s (sim time '
        'stops with the simulator): said once, state STALE, nothing published until it returns',
        runtime=False)
    """Stale odometry watchdog, wall s (start-up only)."""
    neighbours: str = param(
        '', description='other vehicles\' odometry topics, comma-separated (e.g. '
        '/uav2/odom,/uav3/odom): each a moving obstacle of neighbour_radius_m', runtime=False)
    """The other vehicles' odometry topics, comma-separated (start-up only; '' for none)."""
    neighbour_radius_m: float = param(
        0.48, 0.0, 10.0, 'radius of every neighbour (vehicle radius), m', runtime=False)
    """m: the neighbours' radius (Corke's quadrotor: 0.48 m)."""

    def __post_init__(self) -> None:
        check_declared(self)
        fields.Method.parse(self.method)  # refuses an unknown method, naming the valid ones

    @property
    def neighbour_topics(self) -> tuple[str, ...]:
        """``neighbours`` split at commas, blanks dropped."""
        return tuple(t.strip() for t in self.neighbours.split(',') if t.strip())


PARAMETERS = (('', PlannerNodeParams), (APF_PREFIX, ApfParams), (PROGRESS_PREFIX, ProgressRule),
              (viz.VIZ_PREFIX, viz.VizParams), (WORKSPACE_PREFIX, WorkspaceParams),
              (OBSTACLES_PREFIX, ObstacleSourceParams), (MAP_PREFIX, MapParams),
              (LIDAR_PREFIX, LidarSpec), (TAKEOFF_PREFIX, TakeoffParams),
              (LAND_PREFIX, LandParams), ('', LifecycleParams))
"""The node's parameters: (prefix, the dataclass that declares them)."""

# Stamps are nanosecond integers; this absorbs float rounding of the planning instants.
STAMP_EPSILON_S = 1e-6
# Wall seconds between two looks of the stale-odometry watchdog.
WATCHDOG_PERIOD_S = 0.02
# planner_status states beyond the flight's (FlightState): no odometry, or two sources of it.
STATE_STALE = 'STALE'
STATE_CONFLICT = 'CONFLICT'
NEIGHBOUR_TIMEOUT_S = 1.0
"""A neighbour whose newest sample is older than this (s of odometry time) is left out."""
LAND_SINK_M = 1.0
"""A landing flies the field toward a point this far below the ground under its landing point
(the ground filter off), its descent limited to ``land.speed_m_s``."""
ZERO_COMMAND = np.zeros(3)


class Neighbour:
    """The last two odometry samples heard of one other vehicle (raw, read when planning)."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.samples: list[tuple[int, bytes]] = []  # (stamp ns, serialized odometry), oldest first

    def hear(self, data: bytes) -> None:
        stamp = serialized.stamp_ns(data)
        if stamp is None:
            return
        self.samples.append((stamp, bytes(data)))
        if len(self.samples) > 2:
            del self.samples[0]

    def before(self, t_ns: int) -> np.ndarray | None:
        """Position and velocity (6,) of the newest sample stamped before ``t_ns`` (else the
        oldest kept), None when none is within ``NEIGHBOUR_TIMEOUT_S`` or it is unreadable."""
        if not self.samples:
            return None
        older = [s for s in self.samples if s[0] < t_ns]
        stamp, data = older[-1] if older else self.samples[0]
        if abs(t_ns - stamp) > NEIGHBOUR_TIMEOUT_S * 1e9:
            return None
        try:
            _, state = serialized.state_from_serialized_odometry(data)
        except ValueError:
            return None
        return np.concatenate([state[POSITION], state[VELOCITY]])


class ApfPlannerNode(ManagedNode):
    """Thin ROS wrapper of :mod:`apf_planner.core.fields` and :mod:`apf_planner.core.robust`."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(names.PLANNER_NODE, **node_kwargs)
        self._own = self.declare_params(PlannerNodeParams)
        self._method = fields.Method.parse(self._own.method)
        self._apf = self.declare_params(ApfParams, APF_PREFIX)
        self._apf_array = self._apf.as_array()
        rule = self.declare_params(ProgressRule, PROGRESS_PREFIX)
        self._workspace = self.declare_params(WorkspaceParams, WORKSPACE_PREFIX)
        self._source = self.declare_params(ObstacleSourceParams, OBSTACLES_PREFIX)
        map_params = self.declare_params(MapParams, MAP_PREFIX)
        layout = self.declare_params(LidarSpec, LIDAR_PREFIX)
        self._takeoff = self.declare_params(TakeoffParams, TAKEOFF_PREFIX)
        self._land = self.declare_params(LandParams, LAND_PREFIX)
        rate = self._own.plan_rate_hz
        self._plan_period_s = 1.0 / rate
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._monitor = ReachMonitor(rule)
        self._obstacles = ObstacleRegistry()
        self._clouds = CloudInput(self._source, LocalMap(map_params, layout),
                                  lambda key, text: self._refusals.refuse(names.POINTS, key, text))
        self._robust = RobustPlanner()
        # The vehicle's mode and targets (apf_planner.core.operations); the goal is its own.
        self._ops = Operations()
        self._state: np.ndarray | None = None  # the last odometry state planned on
        self._commanding = False  # a setpoint went out: one goes out at every instant now
        self._rotors_sent: bool | None = None  # the last rotors_enabled published
        self._goal_key: tuple | None = None
        self._mission_key: tuple | None = None
        self._next_plan_s = -np.inf
        # Refusals (goals, markers, odometry): at most a line a second per source and reason,
        # with the count of the rest (apf_msgs_py.throttled_log); counted in planner_status.
        self._refusals = ThrottledLog(self.get_logger().error)
        self._last_obstacles: bytes | None = None
        self._odom_timeout_ns = round(self._own.odom_timeout_s * 1e9)
        self._last_odom_wall_ns: int | None = None
        self._last_odom_stamp: Time | None = None
        # The newest odometry stamp heard (every message, planning instant or not): the
        # simulated "now" at which a goal is accepted; None before the first odometry.
        self._newest_odom_ns: int | None = None
        self._accept_pending = False  # a goal taken before any odometry: accepted at the first
        self._odom_stale = False
        # Odometry, goals and obstacles are served on the main thread (HotPath); parameter sets
        # come from the executor's thread and change what planning reads: both hold this lock.
        self._lock = threading.Lock()

        self._cmd_writer = serialized.TwistWriter()  # cmd_vel goes out serialized
        self._cmd_pub: Any = None  # created on activation, destroyed on deactivation
        self._status_pub = self.create_publisher(DiagnosticArray, names.PLANNER_STATUS,
                                                 qos.STATUS)
        self._rotors_pub = self.create_publisher(Bool, names.ROTORS_ENABLED, qos.LATCHED)
        # /diagnostics (apf_msgs_py.diagnostics): rates in odometry time.
        self._vehicle_state = self._ops.mode.value
        self._diagnostics = Diagnostics(
            self, now_s=lambda: (self._newest_odom_ns or 0) * 1e-9,
            state=lambda: self._vehicle_state, values=self._diagnostic_values,
            level=self._diagnostic_level)
        self._odom_stream = self._diagnostics.stream('odometry', DEFAULT_RATES.control_rate_hz)
        self._setpoint_stream = self._diagnostics.stream('setpoints', rate, from_start=False)
        self._points_stream = self._diagnostics.stream('points', layout.rate_hz,
                                                       from_start=False) \
            if self._source.uses_points else None
        for verb in names.COMMANDS:  # served on the executor's thread, under the lock
            self.create_service(Trigger, verb, partial(self._on_command, verb))
        # Inputs on one thread apart from rclpy's executor (apf_msgs_py.hot_path). Odometry comes
        # serialized: only the messages at planning instants (1 in 5 at the defaults) are read
        # beyond their stamp (apf_msgs_py.serialized).
        self.hot_path = HotPath(self, period_s=WATCHDOG_PERIOD_S, on_period=self._watch_odom)
        # One subscription of each durability feed one callback (docs/design.md §2, QoS rule).
        # Obstacles come serialized: an array beyond the marker bound is refused from its count,
        # unread, and the same sample through the other durability is not read twice.
        # Odometry first: each round serves the subscriptions in order, so a planning instant is
        # planned before a burst of user input (a flood of refused goals or markers) is read.
        self.hot_path.subscribe(Odometry, names.ODOM, self._on_odom, qos.STATE, raw=True,
                                exclusive=True, on_conflict=self._on_odom_conflict)
        qos.subscribe_user_input(self.hot_path.subscribe, PoseStamped, names.GOAL_POSE,
                                 self._on_goal)
        qos.subscribe_user_input(self.hot_path.subscribe, MarkerArray, names.OBSTACLES,
                                 self._on_obstacles, raw=True)
        qos.subscribe_user_input(self.hot_path.subscribe, Path, names.MISSION, self._on_mission)
        self.hot_path.subscribe(DiagnosticArray, names.SIM_STATUS, self._on_sim_status,
                                qos.LATCHED)
        own_odom = self.resolve_topic_name(names.ODOM)
        self._neighbours = [Neighbour(self.resolve_topic_name(t))
                            for t in self._own.neighbour_topics]
        self._neighbours = [n for n in self._neighbours if n.topic != own_odom]
        for neighbour in self._neighbours:
            self.hot_path.subscribe(Odometry, neighbour.topic, neighbour.hear, qos.STATE,
                                    raw=True)
        self._heard = 0
        if self._source.uses_points:
            self.hot_path.subscribe(PointCloud2, names.POINTS, self._on_points, qos.CLOUD_IN)
            self._map_pub = self.create_publisher(MarkerArray, names.PLANNER_MAP, qos.STATUS)
        self._setup_viz()
        if self._neighbours:
            self.get_logger().info('neighbours: ' + ', '.join(n.topic for n in self._neighbours))
        self.start_lifecycle()  # with autostart: warm, active, then ready for goals
        self.get_logger().info(
            f'planning with method {self._method.name.lower()} at {rate:g} Hz on '
            f'{self._source.source}; waiting for a goal '
            f'on {self.resolve_topic_name(names.GOAL_POSE)}')

    # --- lifecycle (apf_msgs_py.lifecycle) ---------------------------------------------------

    def configure(self) -> None:
        self._warm_up()

    def activate(self) -> None:
        """Setpoints start: cmd_vel's publisher appears (planning resumes from the next
        odometry, the progress rule watching afresh)."""
        with self._lock:
            self._cmd_pub = self.create_publisher(TwistStamped, names.CMD_VEL, qos.COMMAND)
            if self._ops.judged and self._newest_odom_ns is not None:
                self._monitor.resume(self._newest_odom_ns * 1e-9)

    def deactivate(self) -> None:
        """Setpoints stop, goal and mode kept: cmd_vel's publisher goes, so the controller
        knows at once that no setpoint will come (it holds; in lockstep it answers without
        one) rather than following the last one."""
        with self._lock:
            if self._cmd_pub is not None:
                self.destroy_publisher(self._cmd_pub)
                self._cmd_pub = None

    def _warm_up(self) -> None:
        """Compile (or load from Numba's cache) every kernel the planner calls, escape search
        included, before the first odometry: a real-time flight must not wait seconds for the
        first setpoint or the first escape."""
        start = time.perf_counter()  # wall time: the node's clock may be sim time, not running yet
        obs = ObstacleSet.of([cylinder((0.0, 0.0), 0.5)])
        p, goal = np.array([-2.0, 0.0, 2.0]), np.array([2.0, 0.0, 2.0])
        fields.command(int(fields.Method.NEW), self._apf_array, p, goal, obs.rows, obs.vertices)
        fields.velocity_terms(int(fields.Method.NEW), self._apf_array, p, goal, obs.rows,
                              obs.vertices)
        min_clearance(obs.rows, obs.vertices, p)
        planner = RobustPlanner()
        planner.command(self._apf_array, 0.0, p, goal, obs)
        nbrs = np.array([[0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.48]])
        planner.command(self._apf_array, 0.0, p, goal, obs, nbrs)
        fields.command_with_neighbours(int(fields.Method.NEW), self._apf_array, p, goal,
                                       obs.rows, obs.vertices, nbrs)
        plan_escape(self._apf_array, planner.state, planner.path, p, goal, obs.rows,
                    obs.vertices)
        if self._source.uses_points:  # the map's kernels
            local = LocalMap(self._clouds.map.params, self._clouds.map.sensor)
            local.integrate(np.array([[1.0, 0.0, 2.0], [1.0, 0.1, 2.0]]), p, np.eye(3), 0.0,
                            0.0)
            planner.command(self._apf_array, 0.0, p, goal, local.field_set(p, 4.0),
                            hard=local.hard_set())
        self.get_logger().debug(f'kernels ready in {time.perf_counter() - start:.2f} s')

    # --- inputs ------------------------------------------------------------------------------

    def _on_goal(self, msg: PoseStamped) -> None:
        with self._lock:
            self._take_goal(msg)

    def _take_goal(self, msg: PoseStamped) -> None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
               msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)
        if key == self._goal_key:
            return  # the same sample through the other durability's subscription
        try:
            goal = conv.goal_from_pose(msg)
            outside = self._workspace.refusal(goal)
            if outside:
                raise ValueError(outside)
            goal = fields.validate_goal(goal, self._obstacles.obstacle_set(),
                                        self._workspace.ground_z_m,
                                        self._apf.robust_safety_radius_m)
            refusal = self._ops.fly([goal])
            if refusal:
                raise ValueError(refusal)
        except ValueError as exc:
            self._refuse_goal(names.GOAL_POSE, 'goal', str(exc))
            return
        self._goal_key, self._mission_key = key, None
        self._fly()
        self.get_logger().info(f'new goal {goal.tolist()} ({self._method.name.lower()})')

    @property
    def _goal(self) -> np.ndarray | None:
        """The goal (or the mission's waypoint) flown or held, None without one."""
        return self._ops.goal

    def _refuse_goal(self, topic: str, what: str, reason: str) -> None:
        goal = self._ops.goal
        kept = 'no goal' if goal is None else f'goal {goal.tolist()}'
        self._refusals.refuse(topic, reason_key(reason), f'{what} refused: {reason}; keeping '
                              f'{kept} ({self._ops.mode.value})')

    def _fly(self) -> None:
        """A goal or a mission taken (:meth:`Operations.fly`): timed from now, planned afresh."""
        self._accept(self._newest_odom_ns)
        self._robust.reset()
        self._next_plan_s = -np.inf
        self._sync_rotors()

    def _on_mission(self, msg: Path) -> None:
        poses = msg.poses
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id, len(poses),
               tuple((p.pose.position.x, p.pose.position.y, p.pose.position.z)
                     for p in poses[:MAX_WAYPOINTS + 1]))
        with self._lock:
            if key == self._mission_key:
                return  # the same sample through the other durability's subscription
            try:
                waypoints = conv.waypoints_from_path(msg, MAX_WAYPOINTS)
                for k, w in enumerate(waypoints):
                    try:
                        outside = self._workspace.refusal(w)
                        if outside:
                            raise ValueError(outside)
                        fields.validate_goal(w, self._obstacles.obstacle_set(),
                                             self._workspace.ground_z_m,
                                             self._apf.robust_safety_radius_m)
                    except ValueError as exc:
                        raise ValueError(f'waypoint {k}: {exc}') from None
                refusal = self._ops.fly(waypoints)
                if refusal:
                    raise ValueError(refusal)
            except ValueError as exc:
                self._refuse_goal(names.MISSION, 'mission', str(exc))
                return
            self._mission_key, self._goal_key = key, None
            self._fly()
            self.get_logger().info(f'new mission of {len(waypoints)} waypoints, the first '
                                   f'{waypoints[0].tolist()} ({self._method.name.lower()})')

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        state = next((kv.value for kv in msg.status[0].values if kv.key == 'state'), '')
        with self._lock:
            line = self._ops.sim_state(state)
            if line and self._ops.mode is Mode.CRASHED:
                self._monitor.clear()
                self.get_logger().error(line)
            elif line:
                self.get_logger().info(line)
            self._sync_rotors()

    def _sync_rotors(self) -> None:
        """Tell the controller (``rotors_enabled``, latched) when the rotors go off or on."""
        enabled = not self._ops.rotors_off
        if enabled == self._rotors_sent or (self._rotors_sent is None and enabled):
            return  # the controller starts with its rotors on: nothing to say before a change
        self._rotors_sent = enabled
        self._rotors_pub.publish(Bool(data=enabled))

    # --- commands (std_srvs/Trigger, on the executor's thread) -------------------------------

    def _on_command(self, verb: str, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            ok, message = self._command(verb)
            self._sync_rotors()
        response.success, response.message = ok, message
        # (rclpy's logger wants one severity per call site)
        if verb == names.EMERGENCY_STOP:
            self.get_logger().error(f'{verb}: {message}')
        elif ok:
            self.get_logger().info(f'{verb}: {message}')
        else:
            self.get_logger().warning(f'{verb} refused: {message}')
        return response

    def _command(self, verb: str) -> tuple[bool, str]:
        """One command on the state machine (:class:`Operations`), with what it means for the
        progress rule and the robust planner's memory."""
        ops, state = self._ops, self._state
        decel = self._apf.robust_brake_accel_m_s2
        now_s = 0.0 if self._newest_odom_ns is None else self._newest_odom_ns * 1e-9
        if verb == names.TAKEOFF:
            ground = self._workspace.ground_z_m
            if state is not None and ops.mode not in (Mode.CRASHED,):
                point = np.array([state[0], state[1], ground + self._takeoff.height_m])
                try:
                    fields.validate_goal(point, self._obstacles.obstacle_set(), ground,
                                         self._apf.robust_safety_radius_m)
                except ValueError as exc:
                    return False, f'the take-off point is refused: {exc}'
            ok, message = ops.takeoff(state, ground, self._takeoff.height_m)
            if ok:
                self._goal_key = self._mission_key = None
                self._monitor.reset(now_s)
        elif verb == names.LAND:
            ok, message = ops.land(state, decel, self._land.speed_m_s)
            if ok:
                self._goal_key = self._mission_key = None
                self._monitor.clear()
        elif verb == names.HOLD:
            ok, message = ops.hold(state, decel)
        elif verb == names.RESUME:
            ok, message = ops.resume()
            if ok:
                self._monitor.resume(now_s)
        elif verb == names.CANCEL:
            ok, message = ops.cancel(state, decel)
            if ok:
                self._goal_key = self._mission_key = None
                self._monitor.clear()
        else:
            ok, message = ops.emergency_stop()
            self._goal_key = self._mission_key = None
            self._monitor.clear()
        if ok:
            self._robust.reset()
        return ok, message

    def _accept(self, now_ns: int | None) -> None:
        """Time the goal from its acceptance, the simulated ``now_ns`` (the newest odometry
        heard), not from its header stamp (``ros2 topic pub`` sends stamp 0): before any
        odometry, from the first one."""
        self._accept_pending = now_ns is None
        self._monitor.reset(0.0 if now_ns is None else now_ns * 1e-9)

    def _on_obstacles(self, data: bytes) -> None:
        if data == self._last_obstacles:
            return  # the same sample through the other durability's subscription
        self._last_obstacles = data
        try:
            msg = serialized.marker_array_from_serialized(data)
        except ValueError as exc:
            self._refusals.refuse(names.OBSTACLES, reason_key(str(exc)),
                                  f'obstacles array refused whole: {exc}; keeping '
                                  f'{len(self._obstacles)} obstacles')
            return
        with self._lock:
            self._take_obstacles(msg)

    def _on_points(self, msg: PointCloud2) -> None:
        if self._points_stream is not None:
            self._points_stream.tick()
        with self._lock:
            self._clouds.on_cloud(msg)

    def _take_obstacles(self, msg: MarkerArray) -> None:
        count = len(self._obstacles)
        before = self._obstacles.version
        rejected = self._obstacles.apply(msg)
        # Each refused marker names itself and its reason; the rate limit is per reason, so a
        # flood of one fault is one line a second with its count, while a marker refused for
        # another reason is still named.
        for rejection in rejected:
            self._refusals.refuse(names.OBSTACLES, reason_key(rejection.reason), str(rejection))
        # Moving obstacles change the set at every update: say only what changes the count.
        if self._obstacles.version != before and (len(self._obstacles) != count or before == 0):
            self.get_logger().info(f'{len(self._obstacles)} obstacles')

    def _watch_odom(self) -> None:
        """Steady clock: say once that odometry is stale, in the log and on planner_status."""
        last = self._last_odom_wall_ns
        if last is None or self._odom_stale or not self.active:
            return
        if time.monotonic_ns() - last < self._odom_timeout_ns:
            return
        with self._lock:
            self._odom_stale = True
            stamp = self._last_odom_stamp or Time()
            reason = (f'no odometry for {self._odom_timeout_ns * 1e-9:g} s wall (the last at '
                      f't={conv.stamp_to_s(stamp):.3f} s); not planning until it returns')
            self.get_logger().error(f'odometry stale: {reason}')
            self._publish_status(stamp, STATE_STALE, float('nan'), float('nan'), reason)

    def _on_odom_conflict(self, conflict: bool) -> None:
        """Two publishers on odom (HotPath hands neither on): say so on planner_status."""
        if conflict:
            with self._lock:
                self._publish_status(self._last_odom_stamp or Time(), STATE_CONFLICT,
                                     float('nan'), float('nan'),
                                     'more than one publisher on odom; not planning')

    def _odom_returned(self, stamp_ns: int | None) -> None:
        """Odometry after a stale spell: say so once. A simulator that started again (its
        time went back) is planned for afresh; one that only paused (a loaded machine, a slow
        lockstep step) is planned for as if nothing happened, so a fast flight stays the
        in-process flight whatever the load."""
        self._odom_stale = False
        last = self._last_odom_stamp
        restarted = stamp_ns is not None and last is not None and \
            stamp_ns < conv.stamp_to_ns(last)
        at = '' if stamp_ns is None else f' at t={stamp_ns * 1e-9:.3f} s'
        self.get_logger().warning(f'odometry back{at}: ' + (
            'its time started again, planning afresh' if restarted else 'planning again'))
        if not restarted:
            return
        with self._lock:
            self._next_plan_s = -np.inf
            self._robust.reset()
            if self._goal is not None and stamp_ns is not None:
                self._monitor.reset(stamp_ns * 1e-9)

    def _diagnostic_values(self) -> list[tuple[str, str]]:
        """The planner's status on /diagnostics: the goal's progress, refused messages by
        input."""
        return [('flight', self._monitor.state.name),
                ('rotors', 'off' if self._ops.rotors_off else 'on')] + \
            refused_values(self._refusals.counts)

    def _diagnostic_level(self) -> bytes:
        state = self._vehicle_state
        if state in (STATE_STALE, STATE_CONFLICT, Mode.CRASHED.value, Mode.EMERGENCY.value):
            return DiagnosticStatus.ERROR
        return DiagnosticStatus.WARN if state == FlightState.STUCK.name else DiagnosticStatus.OK

    def _on_odom(self, data: bytes) -> None:
        self._odom_stream.tick()
        stamp_ns = serialized.stamp_ns(data)
        # The watchdog is armed once simulated time runs (a stamp after 0): the simulator's
        # first odometry goes out before its loop starts, seconds earlier on a loaded machine.
        if self._last_odom_wall_ns is not None or stamp_ns:
            self._last_odom_wall_ns = time.monotonic_ns()
        if self._odom_stale:
            self._odom_returned(stamp_ns)
        if stamp_ns is not None:
            self._newest_odom_ns = stamp_ns
            if self._accept_pending:
                with self._lock:
                    self._accept(stamp_ns)
        if stamp_ns is not None and stamp_ns * 1e-9 < self._next_plan_s - STAMP_EPSILON_S:
            if self._source.uses_points and self._clouds.wants(stamp_ns):
                self._pose_only(data)
            return  # not a planning instant: not even read
        try:
            t_ns, state = serialized.state_from_serialized_odometry(data)
        except ValueError as exc:
            self._refusals.refuse(names.ODOM, reason_key(str(exc)),
                                  f'odometry refused, not planning: {exc}')
            return
        stamp = conv.ns_to_stamp(t_ns)
        self._last_odom_stamp = stamp
        t_s = conv.stamp_to_s(stamp)
        if t_s < self._next_plan_s - STAMP_EPSILON_S:
            return
        with self._lock:
            if not self.active or self._cmd_pub is None:
                return  # inactive (lifecycle): no planning, nothing published
            self._next_plan_s = t_s + self._plan_period_s
            if self._source.uses_points:
                self._clouds.on_pose(t_ns, state[POSITION], state[EULER],
                                     self._workspace.ground_z_m)
            self._plan(stamp, t_s, state)
            self._publish_viz(stamp, t_s, state)
            if self._source.uses_points:
                markers = self._clouds.map_markers(stamp, t_s, state[POSITION])
                if markers is not None:
                    self._map_pub.publish(markers)

    def _pose_only(self, data: bytes) -> None:
        """The pose of an odometry that is no planning instant, to place a cloud with it."""
        try:
            t_ns, state = serialized.state_from_serialized_odometry(data)
        except ValueError:
            return  # refused (and said) when it is read for planning
        with self._lock:
            self._clouds.on_pose(t_ns, state[POSITION], state[EULER], self._workspace.ground_z_m)

    # --- planning ----------------------------------------------------------------------------

    def _plan(self, stamp: Time, t_s: float, state: np.ndarray) -> None:
        """One planning step on the odometry state at ``stamp``: the setpoint goes out first
        (in lockstep the controller waits for it), the status after. The field flies toward
        the state machine's target (:class:`Operations`: the goal, a waypoint, the take-off,
        hover or hold point) as toward a goal; a landing descends; without a target, once
        setpoints have begun, a zero setpoint keeps the controller's lockstep going."""
        position, velocity = state[POSITION], state[VELOCITY]
        self._state = state
        line = self._ops.state(state, self._workspace.ground_z_m)
        if line:
            self.get_logger().info(line)
            self._sync_rotors()
        field, obs = self._clouds.obstacle_sets(self._obstacles.obstacle_set_at(t_s), position,
                                                self._apf.influence_radius_m)
        target = self._ops.target
        landing = self._ops.mode is Mode.LANDING
        if target is None and not landing:
            if self._commanding:
                self._cmd_pub.publish(self._cmd_writer.write(ZERO_COMMAND, 0.0,
                                                             conv.stamp_to_ns(stamp)))
                self._setpoint_stream.tick()
            clearance = float(min_clearance(obs.rows, obs.vertices, position))
            self._publish_status(stamp, FlightState.IDLE.name, float('nan'), clearance)
            return
        nbrs = self._neighbour_rows(conv.stamp_to_ns(stamp))
        if landing:
            command = self._landing_command(position, field, obs, nbrs)
        elif self._method is fields.Method.ROBUST:
            plans = self._robust.escape_plans
            command = self._robust.command(self._apf_array, t_s, position, target, field,
                                           nbrs, hard=obs)
            if self._robust.escape_plans != plans:
                self._log_escape(t_s)
        elif nbrs is not None:
            command = fields.command_with_neighbours(int(self._method), self._apf_array,
                                                     position, target, obs.rows,
                                                     obs.vertices, nbrs)
        else:
            command = fields.command(int(self._method), self._apf_array, position, target,
                                     field.rows, field.vertices)
        if self._source.uses_points:  # no steeper than the sensor fan sees (local_map)
            self._clouds.fov_filter(command)
        # The ground is a half-space obstacle for every method (apf_planner.core.robust),
        # except for a landing, which is meant to reach it.
        if not landing:
            ground_filter(self._apf_array, self._workspace.ground_z_m, position, command)
        if not np.all(np.isfinite(command)):
            self.get_logger().error(f'non-finite command {command.tolist()} not sent')
            return
        self._cmd_pub.publish(self._cmd_writer.write(command, 0.0, conv.stamp_to_ns(stamp)))
        self._setpoint_stream.tick()
        self._commanding = True
        self._last_command = command  # shown by _publish_viz
        clearance = float(min_clearance(obs.rows, obs.vertices, position))
        judged = self._judged_point()
        distance = float('nan') if judged is None else float(np.linalg.norm(position - judged))
        if judged is None or not self._ops.judged:
            self._publish_status(stamp, self._monitor.state.name, distance, clearance)
            return
        previous = self._monitor.state
        flight = self._monitor.update(t_s, distance, float(np.linalg.norm(velocity)))
        if flight is not previous:
            self.get_logger().info(f'{flight.name} at t={t_s:.2f} s, {distance:.3f} m to '
                                   f'{"goal" if self._ops.goal is not None else "target"}')
        if flight is FlightState.REACHED and self._ops.mode in (Mode.FLYING, Mode.TAKING_OFF):
            mode = self._ops.mode
            if self._ops.reached():  # the mission's next waypoint: judged afresh
                self._monitor.resume(t_s)
                self._robust.reset()
                flight = self._monitor.state
                self.get_logger().info(
                    f'waypoint {self._ops.index} of {len(self._ops.waypoints)} reached at '
                    f't={t_s:.2f} s; on to {self._ops.target.tolist()}')
            elif mode is Mode.TAKING_OFF:
                self.get_logger().info(f'take-off done at t={t_s:.2f} s: HOVERING')
        self._publish_status(stamp, flight.name, distance, clearance)

    def _judged_point(self) -> np.ndarray | None:
        """The point the progress rule judges: the goal (waypoint), or the take-off point."""
        if self._ops.goal is not None:
            return self._ops.goal
        return self._ops.point if self._ops.mode is Mode.TAKING_OFF else None

    def _landing_command(self, position: np.ndarray, field: ObstacleSet, obs: ObstacleSet,
                         nbrs: np.ndarray | None) -> np.ndarray:
        """Down over the landing point: the field (obstacles and neighbours avoided; the robust
        method's stateless New APF field) toward :data:`LAND_SINK_M` below the ground there,
        the descent no faster than ``land.speed_m_s``."""
        point = self._ops.point
        assert point is not None
        sink = np.array([point[0], point[1], self._workspace.ground_z_m - LAND_SINK_M])
        method = fields.Method.NEW if self._method is fields.Method.ROBUST else self._method
        if nbrs is not None:
            command = fields.command_with_neighbours(int(method), self._apf_array, position,
                                                     sink, obs.rows, obs.vertices, nbrs)
        else:
            command = fields.command(int(method), self._apf_array, position, sink, field.rows,
                                     field.vertices)
        command[2] = max(command[2], -self._land.speed_m_s)
        return command

    def _neighbour_rows(self, t_ns: int) -> np.ndarray | None:
        """The neighbours as heard before ``t_ns`` (K, NB_COLS), None when none is configured;
        sets the count heard (planner_status ``neighbours``)."""
        if not self._neighbours:
            return None
        heard = [n.before(t_ns) for n in self._neighbours]
        rows = [np.concatenate([h, [self._own.neighbour_radius_m]]) for h in heard
                if h is not None]
        self._heard = len(rows)
        return np.array(rows) if rows else np.zeros((0, fields.NB_COLS))

    def _log_escape(self, t_s: float) -> None:
        path = self._robust.escape_path
        if len(path):
            length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
            self.get_logger().info(
                f'robust: stuck at t={t_s:.2f} s; escape path {self._robust.escape_plans} with '
                f'{len(path)} way points, {length:.2f} m')
        else:
            self.get_logger().warning(
                f'robust: stuck at t={t_s:.2f} s and the escape grid holds no path; flying the '
                'field and trying again after the stuck window')

    def _publish_status(self, stamp: Time, state: str, distance_m: float,
                        clearance_m: float, reason: str = '') -> None:
        """``state``: a :class:`FlightState` name, or STALE / CONFLICT (then ``reason``);
        ``vehicle_state`` the state machine's mode (STUCK, STALE, CONFLICT on top)."""
        faulty = state in (STATE_STALE, STATE_CONFLICT)
        ops = self._ops
        vehicle = state if faulty else FlightState.STUCK.name if (
            state == FlightState.STUCK.name and ops.mode is Mode.FLYING) else ops.mode.value
        speed = float('nan') if self._state is None else \
            float(np.linalg.norm(self._state[VELOCITY]))
        self._vehicle_state = vehicle
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if faulty else DiagnosticStatus.WARN
            if state == FlightState.STUCK.name else DiagnosticStatus.OK,
            name=self.get_fully_qualified_name(),
            message=reason or state,
            hardware_id='apf_planner',
            values=[
                KeyValue(key='state', value=state),
                KeyValue(key='method', value=self._method.name.lower()),
                KeyValue(key='distance_to_goal_m', value=f'{distance_m:.4f}'),
                KeyValue(key='clearance_m', value=f'{clearance_m:.4f}'),
                KeyValue(key='goal', value='' if self._goal is None else
                         ' '.join(f'{v:.4f}' for v in self._goal)),
                KeyValue(key='time_to_goal_s', value='' if self._monitor.time_to_goal_s is None
                         else f'{self._monitor.time_to_goal_s:.3f}'),
                KeyValue(key='vehicle_state', value=vehicle),
                KeyValue(key='speed_m_s', value=f'{speed:.4f}'),
                KeyValue(key='waypoint_index', value=str(ops.index)),
                KeyValue(key='waypoint_count', value=str(len(ops.waypoints))),
                KeyValue(key='rotors', value='off' if ops.rotors_off else 'on'),
            ],
        )
        status.values += [KeyValue(key=f'refused_{source}', value=str(count))
                          for source, count in sorted(self._refusals.counts.items())]
        status.values += self._clouds.status_values(conv.stamp_to_s(stamp))
        if reason:
            status.values.append(KeyValue(key='reason', value=reason))
        if self._neighbours:
            status.values.append(KeyValue(key='neighbours', value=str(self._heard)))
        if self._method is fields.Method.ROBUST:
            status.values += [KeyValue(key='robust_mode', value=self._robust.mode),
                              KeyValue(key='escape_plans', value=str(self._robust.escape_plans))]
        self._status_pub.publish(DiagnosticArray(
            header=Header(stamp=stamp, frame_id=names.WORLD_FRAME), status=[status]))

    # --- parameters --------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]):  # noqa: ANN202 (rclpy result type)
        with self._lock:
            return self._set_parameters(params)

    def _set_parameters(self, params: list[Parameter]):  # noqa: ANN202 (rclpy result type)
        own, reason = dataclass_update(self._own, '', params)
        if own is None:
            return set_result(reason)
        method = fields.Method.parse(own.method)
        apf, reason = dataclass_update(self._apf, APF_PREFIX, params)
        if apf is None:
            return set_result(reason)
        rule, reason = dataclass_update(self._monitor.rule, PROGRESS_PREFIX, params)
        if rule is None:
            return set_result(reason)
        workspace, reason = dataclass_update(self._workspace, WORKSPACE_PREFIX, params)
        if workspace is None:
            return set_result(reason)
        takeoff, reason = dataclass_update(self._takeoff, TAKEOFF_PREFIX, params)
        if takeoff is None:
            return set_result(reason)
        land, reason = dataclass_update(self._land, LAND_PREFIX, params)
        if land is None:
            return set_result(reason)
        self._takeoff, self._land = takeoff, land
        self._workspace = workspace  # a goal taken before keeps flying (it was valid then)
        if method is not self._method:
            self.get_logger().info(f'method {self._method.name.lower()} -> '
                                   f'{method.name.lower()}')
        if method is not self._method or apf is not self._apf:
            self._robust.reset()
        self._own, self._method = own, method
        self._apf, self._apf_array = apf, apf.as_array()
        if rule is not self._monitor.rule:
            accepted = self._monitor.accepted_s
            self._monitor = ReachMonitor(rule)
            if self._goal is not None:  # the same goal, judged by the new rule from here
                self._monitor.reset(accepted)
                self._monitor.resume(self._next_plan_s)
        return set_result('')

    # --- visualisation (RViz: path and planner markers in odom) ------------------------------

    def _setup_viz(self) -> None:
        """Declare ``viz.*`` and create the ``path`` and ``planner_markers`` publishers."""
        self._viz = viz.declare_viz_params(self)
        self._viz_path = viz.DecimatedPath(self._viz.path_min_step_m, self._viz.path_max_poses)
        self._next_viz_s = self._next_path_s = -np.inf
        self._last_command: np.ndarray | None = None
        self._path_pub = self.create_publisher(Path, names.PATH, qos.STATUS)
        self._markers_pub = self.create_publisher(MarkerArray, names.PLANNER_MARKERS, qos.STATUS)
        self.add_on_set_parameters_callback(self._check_viz_parameters)
        self.add_post_set_parameters_callback(self._apply_viz_parameters)

    def _publish_viz(self, stamp: Time, t_s: float, state: np.ndarray) -> None:
        """After planning (the setpoint is already out): extend the path, publish it at
        ``viz.path_rate_hz`` and the markers at ``viz.rate_hz`` of odometry time."""
        if not self._viz.enabled:
            return
        position = state[POSITION]
        self._viz_path.add(stamp, position, conv.quaternion_from_euler(*state[EULER]))
        if t_s >= self._next_path_s - STAMP_EPSILON_S:
            self._next_path_s = t_s + 1.0 / self._viz.path_rate_hz
            self._path_pub.publish(self._viz_path.message(stamp))
        if t_s < self._next_viz_s - STAMP_EPSILON_S:
            return
        self._next_viz_s = t_s + 1.0 / self._viz.rate_hz
        obs = self._obstacles.obstacle_set_at(t_s)
        clearance = float(min_clearance(obs.rows, obs.vertices, position))
        terms, distance, flight = None, float('nan'), FlightState.IDLE
        if self._goal is not None and self._last_command is not None:
            attractive, repulsive = fields.velocity_terms(int(self._method), self._apf_array,
                                                          position, self._goal, obs.rows,
                                                          obs.vertices)
            terms = viz.VelocityTerms(attractive, repulsive, self._last_command)
            distance = float(np.linalg.norm(position - self._goal))
            flight = self._monitor.state
        robust = self._method is fields.Method.ROBUST
        text = viz.state_text(flight.name, self._method.name.lower() + (
            f' {self._robust.mode}' if robust else ''), distance, clearance)
        self._markers_pub.publish(viz.planner_markers(
            stamp, position, self._goal, obs, self._apf.influence_radius_m,
            self._monitor.rule.goal_tolerance_m, terms, text,
            self._robust.escape_path if robust else None,
            vehicle=self.get_namespace().strip('/').replace('/', '_')))

    def _check_viz_parameters(self, params: list[Parameter]):  # noqa: ANN202 (rclpy type)
        return set_result(viz.update_viz_params(self._viz, params)[1])

    def _apply_viz_parameters(self, params: list[Parameter]) -> None:
        with self._lock:
            self._apply_viz(params)

    def _apply_viz(self, params: list[Parameter]) -> None:
        new, _ = viz.update_viz_params(self._viz, params)
        if new is None or new is self._viz:
            return
        if (new.path_min_step_m, new.path_max_poses) != (self._viz.path_min_step_m,
                                                          self._viz.path_max_poses):
            self._viz_path = viz.DecimatedPath(new.path_min_step_m, new.path_max_poses)
        self._viz = new


def main(args: list[str] | None = None) -> None:
    """Entry point of ``apf_planner_node``."""
    run_node(ApfPlannerNode, args, spin=spin_hot_path)


if __name__ == '__main__':
    main()

"""A node that watches a flight over the graph's topics and sends goals.

Used by ``scripts/launch.py`` (progress line and summary) and by the topic-level tests. It counts
success with the same rule as the planner and the in-process runner
(:mod:`apf_msgs_py.core.progress`) and measures clearance with the same geometry, so a flight
over DDS and a flight in process are judged alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core.obstacles import min_clearance
from apf_msgs_py.core.progress import FlightState, ProgressRule, ReachMonitor
from apf_msgs_py.core.vehicle import POSITION, VELOCITY
from apf_msgs_py.hot_path import HotPath
from apf_planner.core.params import WorkspaceParams
from apf_planner.obstacle_registry import ObstacleRegistry

# How often spin_once also serves the node's parameter services, wall s.
SERVICE_PERIOD_S = 0.1
# Trajectory samples kept: one per odometry message, at most this many (about 4 minutes of
# simulated flight at 250 Hz); older samples are thinned by half when it fills up.
MAX_SAMPLES = 60_000


@dataclass
class PlannerStatus:
    """The last ``planner_status`` message, parsed (``values``: every key as sent)."""

    state: str = ''
    method: str = ''
    distance_to_goal_m: float = math.nan
    clearance_m: float = math.nan
    time_to_goal_s: float | None = None
    """From the goal's acceptance to the start of its successful hold, s (None until then)."""
    values: dict[str, str] = field(default_factory=dict)

    def number(self, key: str) -> float:
        """``values[key]`` as a number (NaN when absent or not one)."""
        try:
            return float(self.values.get(key, 'nan'))
        except ValueError:
            return math.nan


@dataclass
class SimStatus:
    """The last ``sim_status`` message of the simulator, parsed."""

    state: str = ''
    """``FLYING``, ``LANDED`` or ``CRASHED`` ('' before the first message)."""
    ground_impact_m_s: float | None = None
    """Vertical speed of the impact that crashed the vehicle, m/s (None: no ground crash)."""
    reason: str = ''
    """Why it crashed ('' unless CRASHED)."""

    @property
    def crashed(self) -> bool:
        return self.state == 'CRASHED'


class FlightMonitor(Node):
    """Subscribes odometry, obstacles and the planner's status; publishes latched goals.

    Spin it with :meth:`spin_once`, not with an executor: its subscriptions are served by a
    :class:`~apf_msgs_py.hot_path.HotPath` (it reads every odometry message, as fast as the
    simulator sends them, and reads them straight from their serialized bytes).
    """

    def __init__(self, node_name: str = 'flight_monitor', rule: ProgressRule | None = None,
                 **node_kwargs: object) -> None:
        super().__init__(node_name, **node_kwargs)  # type: ignore[arg-type]
        self.rule = rule or ProgressRule()
        # Goals outside the planner's default workspace are refused by the planner: the
        # monitor does not judge the flight toward them either.
        self.workspace = WorkspaceParams()
        self._reach = ReachMonitor(self.rule)
        self.obstacles = ObstacleRegistry()
        self.refused_markers = 0
        """Obstacle markers (or whole arrays) the registry refused, not logged here."""
        self.goal: np.ndarray | None = None
        self.status = PlannerStatus()
        self.sim_status = SimStatus()
        self.samples: list[tuple[float, float, float, float, float, float, float]] = []
        self.odom_count = 0
        self.t_s = math.nan
        self.path_length_m = 0.0
        self.min_clearance_m = math.inf
        self.state = FlightState.IDLE
        self._goal_pub = self.create_publisher(PoseStamped, names.GOAL_POSE, qos.LATCHED)
        self.hot_path = HotPath(self)
        # Obstacles from every publisher the planner hears, latched (the simulator) and volatile
        # (``ros2 topic pub``, RViz tools): the clearance and the collision verdict are taken
        # against every obstacle the planner was given, as it stood at each odometry sample.
        qos.subscribe_user_input(self.hot_path.subscribe, MarkerArray, names.OBSTACLES,
                                 self._on_obstacles, raw=True)
        self.hot_path.subscribe(DiagnosticArray, names.PLANNER_STATUS, self._on_status,
                                qos.STATUS)
        for profile in (qos.USER_INPUT_VOLATILE, qos.LATCHED):  # latched, like obstacles
            self.hot_path.subscribe(DiagnosticArray, names.SIM_STATUS, self._on_sim_status,
                                    profile)
        # Goals that others send (ros2 topic pub, send_goal.py) are judged too.
        self._goal_key: tuple | None = None
        self._goal_t_s = 0.0
        qos.subscribe_user_input(self.hot_path.subscribe, PoseStamped, names.GOAL_POSE,
                                 self._on_goal)
        self.hot_path.subscribe(Odometry, names.ODOM, self._on_odom, qos.MONITOR, raw=True)
        self._service_executor = SingleThreadedExecutor(context=self.context)
        self._service_executor.add_node(self)
        self._next_service_s = 0.0

    def spin_once(self, timeout_s: float) -> None:
        """Serve the subscriptions: wait up to ``timeout_s`` wall seconds for messages, handle
        every one that is there; every :data:`SERVICE_PERIOD_S` also the node's parameter
        services."""
        self.hot_path.spin_once(timeout_s)
        now = time.monotonic()
        if now >= self._next_service_s:
            self._next_service_s = now + SERVICE_PERIOD_S
            self._service_executor.spin_once(timeout_sec=0.0)

    def destroy_node(self) -> None:
        """Release the loop's handles, then the node."""
        self._service_executor.shutdown()
        self.hot_path.destroy()
        super().destroy_node()

    # --- goals -------------------------------------------------------------------------------

    def send_goal(self, goal: np.ndarray | list[float]) -> None:
        """Publish a goal (latched, so a planner that starts or restarts later still gets it)
        and start judging the flight toward it from the current time."""
        t = 0.0 if math.isnan(self.t_s) else self.t_s
        msg = conv.pose_from_goal(np.asarray(goal, dtype=np.float64), conv.s_to_stamp(t))
        self._on_goal(msg)
        self._goal_pub.publish(msg)

    def _on_goal(self, msg: PoseStamped) -> None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
               msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)
        if key == self._goal_key:
            return
        self._goal_key = key
        try:
            goal = conv.goal_from_pose(msg)
        except ValueError:
            return  # the planner refuses it too, and keeps its last goal
        if self.workspace.refusal(goal):
            return  # as the planner does
        self.goal = goal
        self._goal_t_s = 0.0 if math.isnan(self.t_s) else self.t_s
        self._reach.reset(self._goal_t_s)
        self.state = FlightState.TRACKING

    # --- callbacks ---------------------------------------------------------------------------

    def _on_obstacles(self, msg: MarkerArray | bytes) -> None:
        # The planner says why it refuses a marker (rate-limited); the monitor judges with the
        # same registry and only counts them, so that a refusal is not shown twice. Serialized,
        # an array beyond the marker bound is refused from its count, unread.
        if isinstance(msg, bytes):
            try:
                msg = serialized.marker_array_from_serialized(msg)
            except ValueError:
                self.refused_markers += 1
                return
        self.refused_markers += len(self.obstacles.apply(msg))

    def _on_status(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        values = {kv.key: kv.value for kv in msg.status[0].values}
        status = PlannerStatus(values.get('state', ''), values.get('method', ''), values=values)
        status.distance_to_goal_m = status.number('distance_to_goal_m')
        status.clearance_m = status.number('clearance_m')
        ttg = status.number('time_to_goal_s')
        status.time_to_goal_s = None if math.isnan(ttg) else ttg
        self.status = status

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        if not msg.status or self.sim_status.crashed:  # a crash is the end of the flight
            return
        values = {kv.key: kv.value for kv in msg.status[0].values}
        try:
            impact: float | None = float(values.get('ground_impact_m_s', ''))
        except ValueError:
            impact = None
        self.sim_status = SimStatus(values.get('state', ''), impact, values.get('reason', ''))
        if self.sim_status.crashed:
            self.get_logger().error(f'the simulator says CRASHED: {self.sim_status.reason}')

    def _on_odom(self, data: bytes) -> None:
        try:
            t_ns, state = serialized.state_from_serialized_odometry(data)
        except ValueError as exc:
            self.get_logger().error(f'odometry refused: {exc}')
            return
        t = t_ns * 1e-9
        p, v = state[POSITION], state[VELOCITY]
        if self.samples:
            last = self.samples[-1]
            self.path_length_m += math.dist(p, last[1:4])
        self.t_s = t
        self.odom_count += 1
        self.samples.append((t, *p, *v))
        if len(self.samples) > MAX_SAMPLES:
            self.samples = self.samples[::2]
        obs = self.obstacles.obstacle_set_at(t)  # moving obstacles where they are now
        self.min_clearance_m = min(self.min_clearance_m,
                                   float(min_clearance(obs.rows, obs.vertices, p)))
        if self.goal is not None:
            self.state = self._reach.update(t, float(np.linalg.norm(p - self.goal)),
                                            float(np.linalg.norm(v)))

    # --- results -----------------------------------------------------------------------------

    @property
    def position(self) -> np.ndarray | None:
        """The last odometry position (3,) m, or None before the first."""
        return np.array(self.samples[-1][1:4]) if self.samples else None

    @property
    def time_to_goal_s(self) -> float | None:
        """Simulated time from the goal's arrival to the start of the successful hold, s (None
        until reached), as the in-process runner counts it from the start of its flight."""
        return self._reach.time_to_goal_s

    def trajectory(self) -> np.ndarray:
        """(K, 7): t s, position m, velocity m/s."""
        return np.asarray(self.samples, dtype=np.float64).reshape(-1, 7)

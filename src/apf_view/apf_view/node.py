"""``foxglove_view``: the graph served live to Foxglove over its WebSocket protocol.

A node like any observer of the graph (RViz, ``ros2 bag record``): it subscribes to the graph's
topics, publishes nothing on them and gates nothing. In lockstep the simulator starts simulated
time once ``lockstep_min_subscribers`` listen to odometry (the planner, the controller, the
launcher's monitor); so that the view never stands in for one of them, it subscribes to odometry
only once ``/clock`` has passed 0, when that count no longer matters. It serves, with
foxglove-sdk, on ``ws://host:port`` (:class:`~apf_view.core.params.ViewParams`; the channels
and frames are :mod:`apf_view.topics`'):

- ``/world`` (SceneUpdate): every obstacle with its true shape, as the ``obstacles`` markers say
  (moving ones each time the simulator moves them), and the ground plane at the scenario's
  ``ground_z_m`` (``sim_status``);
- per vehicle, ``vehicle`` (SceneUpdate, ``scene_rate_hz``): the body with its heading and its
  radius, the flown ``path``, and the planner's ``planner_markers`` (goal, attractive, repulsive
  and commanded velocity arrows, influence rings, the robust method's escape path, the state
  text); ``scan`` (PointCloud): each LiDAR scan of ``points`` as it came, in the body frame;
  ``local_map`` (PointCloud): the planner's occupied cells (``planner_map``); ``telemetry``
  (JSON, :func:`apf_view.core.series.telemetry`, ``transform_rate_hz``);
- ``/tf`` (FrameTransforms, ``transform_rate_hz``): ``odom`` -> each body frame, so that a
  follow camera works and each scan sits where it was taken;
- the server's time is the simulated time of the first vehicle's odometry (``broadcast_time``,
  at ``scene_rate_hz``), so Foxglove's timeline follows simulated time, in fast mode too.
  Every message is logged at the simulated time it describes.

With ``mcap_path`` the same channels are written to that MCAP file (closed at the stop; a view
killed mid-flight leaves it without its summary).

What a client costs the flight: nothing that can block it. The view's subscriptions are best
effort (or, for the latched inputs, reliable keep-last), so a view that falls behind or stops
loses its own samples and no publisher waits for it; a slow or stopped client costs the server a
bounded backlog (``backlog_messages`` per client, the oldest message dropped when full; the
largest message is a scan, 12 bytes a point), never the view's loop, which hands each message to
the server and goes on. Messages a client sends are the SDK's to refuse; the view offers no
capability beyond the server's time, so a client can publish nothing into the graph.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import math
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import foxglove
from foxglove.channels import FrameTransformsChannel, PointCloudChannel, SceneUpdateChannel
from foxglove.websocket import Capability
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core.parameters import ParameterValueError
from apf_msgs_py.hot_path import HotPath, spin_hot_path
from apf_msgs_py.runtime import ParameterNode, run_node
from apf_msgs_py.throttled_log import ThrottledLog, reason_key
from apf_view import inputs, topics
from apf_view import scene_messages as fm
from apf_view.core import scene as sc
from apf_view.core.params import ViewParams
from apf_view.core.series import telemetry

PARAMETERS = (('', ViewParams),)
"""The node's parameter groups (prefix, dataclass), as the other nodes list theirs."""
HOUSEKEEPING_S = 0.1
"""Wall period of the loop's own work: what a client that just subscribed must get (the world,
the vehicles' scenes, the map), and the world when odometry does not flow."""

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
"""The view's subscription to what streams (odometry, commands, status, markers): best effort
matches reliable publishers and never makes one wait or resend."""

TELEMETRY_SCHEMA: dict[str, Any] = {
    'title': 'apf_view.Telemetry',
    'type': 'object',
    'properties': {
        't_s': {'type': 'number'},
        'position_m': {'type': 'array', 'items': {'type': ['number', 'null']}},
        'speed_m_s': {'type': ['number', 'null']},
        'distance_to_goal_m': {'type': ['number', 'null']},
        'clearance_m': {'type': ['number', 'null']},
        'rotor_speeds_rad_s': {'type': ['array', 'null'], 'items': {'type': ['number', 'null']}},
        'state': {'type': 'string'},
        'method': {'type': 'string'},
        'robust_mode': {'type': 'string'},
    },
}
"""JSON schema of the ``telemetry`` channels (:mod:`apf_view.core.series`)."""


def _bound(handler: Callable[[_Vehicle, Any], None], v: _Vehicle) -> Callable[[Any], None]:
    """``handler`` with its vehicle given."""
    return lambda msg: handler(v, msg)


def next_tick(t_ns: int, period_ns: int) -> int:
    """The first multiple of ``period_ns`` after ``t_ns``."""
    return (t_ns // period_ns + 1) * period_ns


class _Listener:
    """The server's callbacks (on its own thread): which channels were just subscribed."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribed: set[int] = set()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._subscribed.add(int(channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None

    def take(self) -> set[int]:
        """The channels subscribed since the last call."""
        with self._lock:
            out, self._subscribed = self._subscribed, set()
        return out


@dataclass
class _Vehicle:
    """What the view knows and serves of one vehicle."""

    label: str
    frame: str
    scene: SceneUpdateChannel
    scan: PointCloudChannel
    local_map: PointCloudChannel
    telemetry: foxglove.Channel
    t_ns: int = -1
    odom: bytes | None = None
    """The last odometry, as it came (read in full only at the instants it is served)."""
    state: np.ndarray | None = None
    state_t_ns: int = -1
    """The simulated time of ``state``."""
    status: dict[str, str] = field(default_factory=dict)
    rotors: bytes | None = None
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    plan: tuple[sc.Shape, ...] = ()
    plan_t_ns: int = 0
    cells: tuple[int, np.ndarray] | None = None
    next_tf_ns: int = 0
    next_scene_ns: int = 0

    def entity_id(self, part: str) -> str:
        return f'{self.label or "vehicle"}/{part}'


class FoxgloveView(ParameterNode):
    """The live view (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(names.VIEW_NODE)
        self.params = p = self.declare_params(ViewParams)
        self._log = ThrottledLog(self.get_logger().warning)
        self._tf_ns = round(1e9 / p.transform_rate_hz)
        self._scene_ns = round(1e9 / p.scene_rate_hz)
        self._world_ns = round(p.world_period_s * 1e9)
        self._fox = foxglove.Context()
        self._listener = _Listener()
        self._mcap: Any = None
        try:
            self._server = foxglove.start_server(
                name='apf_quadrotor', host=p.host, port=p.port, capabilities=[Capability.Time],
                server_listener=self._listener, message_backlog_size=p.backlog_messages,
                context=self._fox)
        except Exception as exc:  # noqa: BLE001 (the SDK raises its own types)
            raise ParameterValueError(f'port: cannot serve on {p.host}:{p.port} ({exc})') \
                from None
        if p.mcap_path:
            try:
                self._mcap = foxglove.open_mcap(p.mcap_path, allow_overwrite=True,
                                                context=self._fox)
            except Exception as exc:  # noqa: BLE001 (the SDK raises its own types)
                self._server.stop()
                raise ParameterValueError(f'mcap_path: cannot write {p.mcap_path} ({exc})') \
                    from None
        ctx = self._fox
        self._world = SceneUpdateChannel(topics.WORLD_TOPIC, context=ctx)
        self._tf = FrameTransformsChannel(topics.TF_TOPIC, context=ctx)
        self.vehicles = [_Vehicle(
            label, topics.body_frame(label),
            SceneUpdateChannel(topics.vehicle_topic(label, topics.VEHICLE), context=ctx),
            PointCloudChannel(topics.vehicle_topic(label, topics.SCAN), context=ctx),
            PointCloudChannel(topics.vehicle_topic(label, topics.LOCAL_MAP), context=ctx),
            foxglove.Channel(topics.vehicle_topic(label, topics.TELEMETRY),
                             schema=TELEMETRY_SCHEMA, context=ctx))
            for label in topics.vehicle_labels(p.vehicles)]
        self._obstacles = inputs.ObstacleTable()
        self._ground_z = 0.0
        self._world_dirty = True
        self._next_world_ns = 0
        self._odometry_subscribed = False
        self.hot_path = HotPath(self, period_s=HOUSEKEEPING_S, on_period=self._housekeeping)
        self._subscribe()
        where = f'ws://{p.host}:{self._server.port}'
        self.get_logger().info(
            f'serving {where} ({len(self.vehicles)} vehicle(s); backlog {p.backlog_messages} '
            f'messages per client)' + (f'; writing {p.mcap_path}' if p.mcap_path else ''))

    # --- subscriptions ---------------------------------------------------------------------------

    def _subscribe(self) -> None:
        hp = self.hot_path
        hp.subscribe(ClockMsg, names.CLOCK, self._on_clock, STREAM, raw=True)
        qos.subscribe_user_input(hp.subscribe, MarkerArray, names.OBSTACLES, self._on_obstacles)
        first = self.vehicles[0]
        qos.subscribe_user_input(hp.subscribe, DiagnosticArray,
                                 topics.ros_topic(first.label, names.SIM_STATUS),
                                 self._on_sim_status)
        for v in self.vehicles:
            for msg_type, topic, handler, profile, raw in (
                    (JointState, names.CMD_ROTOR_SPEEDS, self._on_rotors, STREAM, True),
                    (DiagnosticArray, names.PLANNER_STATUS, self._on_status, STREAM, False),
                    (MarkerArray, names.PLANNER_MARKERS, self._on_markers, STREAM, True),
                    (Path, names.PATH, self._on_path, STREAM, True),
                    (PointCloud2, names.POINTS, self._on_points, qos.CLOUD_IN, True),
                    (MarkerArray, names.PLANNER_MAP, self._on_map, STREAM, True)):
                hp.subscribe(msg_type, topics.ros_topic(v.label, topic), _bound(handler, v),
                             profile, raw=raw)

    def _on_clock(self, data: bytes) -> None:
        """Subscribe to odometry once simulated time runs (see the module docstring)."""
        if self._odometry_subscribed:
            return
        t_ns = serialized.stamp_ns(data)
        if t_ns is None or t_ns <= 0:
            return
        self._odometry_subscribed = True
        for v in self.vehicles:
            self.hot_path.subscribe(Odometry, topics.ros_topic(v.label, names.ODOM),
                                    _bound(self._on_odom, v), STREAM, raw=True)

    def _refuse(self, source: str, text: str) -> None:
        self._log.refuse(source, reason_key(text), f'{source}: {text}; not shown')

    # --- inputs ----------------------------------------------------------------------------------

    def _on_obstacles(self, msg: MarkerArray) -> None:
        before = self._obstacles.obstacles
        for r in self._obstacles.apply(msg):
            self._refuse(names.OBSTACLES, str(r))
        after = self._obstacles.obstacles
        if not (np.array_equal(before.rows, after.rows) and
                np.array_equal(before.vertices, after.vertices)):
            self._world_dirty = True
            self._log_world(max(self.vehicles[0].t_ns, 0))

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        try:
            ground = float(inputs.status_values(msg).get('ground_z_m', 'nan'))
        except ValueError:
            return
        if math.isfinite(ground) and ground != self._ground_z:
            self._ground_z = ground
            self._world_dirty = True

    def _on_status(self, v: _Vehicle, msg: DiagnosticArray) -> None:
        v.status = inputs.status_values(msg)

    def _on_rotors(self, v: _Vehicle, data: bytes) -> None:
        v.rotors = data

    def _on_markers(self, v: _Vehicle, data: bytes) -> None:
        try:
            t_ns, v.plan = inputs.plan_shapes(data)
        except ValueError as exc:
            self._refuse(names.PLANNER_MARKERS, str(exc))
            return
        v.plan_t_ns = t_ns or v.plan_t_ns

    def _on_path(self, v: _Vehicle, data: bytes) -> None:
        try:
            v.path = inputs.path_positions(data)
        except ValueError as exc:
            self._refuse(names.PATH, str(exc))

    def _on_points(self, v: _Vehicle, data: bytes) -> None:
        if not v.scan.has_sinks():
            return
        try:
            cloud = inputs.cloud(data, self.params.max_cloud_points)
        except ValueError as exc:
            self._refuse(names.POINTS, str(exc))
            return
        frame = v.frame if cloud.frame_id == names.BODY_FRAME else cloud.frame_id
        v.scan.log(fm.point_cloud(cloud.t_ns, frame, cloud.fields, cloud.point_step, cloud.data),
                   log_time=cloud.t_ns)

    def _on_map(self, v: _Vehicle, data: bytes) -> None:
        try:
            v.cells = inputs.map_cells(data)
        except ValueError as exc:
            self._refuse(names.PLANNER_MAP, str(exc))
            return
        self._log_map(v)

    def _on_odom(self, v: _Vehicle, data: bytes) -> None:
        t_ns = serialized.stamp_ns(data)
        if t_ns is None:  # not classic CDR: read it in full to know its time
            try:
                t_ns, _ = serialized.state_from_serialized_odometry(data)
            except ValueError as exc:
                self._refuse(names.ODOM, str(exc))
                return
        if t_ns < v.t_ns:  # time went back: a restarted simulator; serve it afresh
            v.next_tf_ns = v.next_scene_ns = 0
            self._next_world_ns = 0
        v.t_ns, v.odom = t_ns, data
        tick, scene = t_ns >= v.next_tf_ns, t_ns >= v.next_scene_ns
        if (tick or scene) and not self._read_state(v):
            return
        if tick:
            v.next_tf_ns = next_tick(t_ns, self._tf_ns)
            self._log_tick(v)
        if scene:
            v.next_scene_ns = next_tick(t_ns, self._scene_ns)
            if v is self.vehicles[0]:  # the server's time, at the scene rate (it costs)
                self._server.broadcast_time(v.state_t_ns)
            self._log_vehicle(v)
        if v is self.vehicles[0] and (t_ns >= self._next_world_ns or self._world_dirty):
            self._log_world(t_ns)

    def _read_state(self, v: _Vehicle) -> bool:
        """Read the last odometry in full: ``v.state`` and ``v.state_t_ns`` (its time)."""
        assert v.odom is not None
        try:
            v.state_t_ns, v.state = serialized.state_from_serialized_odometry(v.odom)
        except ValueError as exc:
            self._refuse(names.ODOM, str(exc))
            return False
        return True

    # --- what is served --------------------------------------------------------------------------

    def _log_tick(self, v: _Vehicle) -> None:
        """The body frame and the time series at the time of ``v.state``."""
        assert v.state is not None
        t = v.state_t_ns
        self._tf.log(fm.frame_transforms(t, names.WORLD_FRAME,
                                         [(v.frame, sc.vehicle_pose(v.state))]), log_time=t)
        if v.telemetry.has_sinks():
            rotors = None
            if v.rotors is not None:
                try:
                    rotors = serialized.rotor_speeds_from_serialized(v.rotors)[1]
                except ValueError as exc:
                    self._refuse(names.CMD_ROTOR_SPEEDS, str(exc))
            v.telemetry.log(telemetry(t, v.state, v.status, rotors), log_time=t)

    def _log_vehicle(self, v: _Vehicle) -> None:
        """The vehicle's scene at the time of ``v.state``: body, path, plan."""
        if not v.scene.has_sinks():
            return
        assert v.state is not None
        t = v.state_t_ns
        p = self.params
        path = sc.path_shape(v.path)
        entities = [
            sc.Entity(v.entity_id('body'), names.WORLD_FRAME, t,
                      sc.body_shapes(v.state, p.arm_length_m, p.vehicle_radius_m)),
            sc.Entity(v.entity_id('path'), names.WORLD_FRAME, t, () if path is None else (path,)),
            sc.Entity(v.entity_id('plan'), names.WORLD_FRAME, v.plan_t_ns, v.plan),
        ]
        v.scene.log(fm.scene_update(entities, t), log_time=t)

    def _log_map(self, v: _Vehicle) -> None:
        if v.cells is None or not v.local_map.has_sinks():
            return
        t, cells = v.cells
        v.local_map.log(fm.xyz_cloud(t, names.WORLD_FRAME, cells), log_time=t)

    def _log_world(self, t_ns: int) -> None:
        """Obstacles and ground, replacing what the world showed."""
        self._world_dirty = False
        self._next_world_ns = next_tick(t_ns, self._world_ns)
        if not self._world.has_sinks():
            return
        obstacles = self._obstacles.obstacles
        z_low, z_high = self._ground_z, self._ground_z + self.params.ceiling_m
        known = [v.state[:3] for v in self.vehicles if v.state is not None]
        low, high = sc.footprint(obstacles, np.array(known).reshape(-1, 3))
        entities = [sc.ground_entity(low, high, self._ground_z, t_ns, names.WORLD_FRAME)]
        # The obstacles at the time their positions hold (the markers' stamp).
        entities += sc.obstacle_entities(obstacles, self._obstacles.stamp_ns or t_ns, z_low,
                                         z_high, names.WORLD_FRAME)
        self._world.log(fm.scene_update(entities, t_ns, replace=True), log_time=t_ns)

    def _housekeeping(self) -> None:
        """Serve a client that just subscribed what it would otherwise wait for."""
        fresh = self._listener.take()
        if self._world.id() in fresh:
            self._world_dirty = True
        for v in self.vehicles:
            if v.scene.id() in fresh and v.state is not None:
                self._log_vehicle(v)
            if v.local_map.id() in fresh:
                self._log_map(v)
        if self._world_dirty:
            self._log_world(max(self.vehicles[0].t_ns, 0))

    # --- shutdown --------------------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Stop the server and close the MCAP file (its summary written) before going."""
        try:
            self.hot_path.destroy()
            self._server.stop()
            if self._mcap is not None:
                self._mcap.close()
                self._mcap = None
                print(f'[{names.VIEW_NODE}] wrote {self.params.mcap_path}', flush=True)
            refused = self._log.counts
            if refused:
                print(f'[{names.VIEW_NODE}] refused {refused}', flush=True)
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``foxglove_view``: :func:`apf_msgs_py.runtime.run_node` with the view's
    loop; the server stops and the MCAP file closes on a normal end, Ctrl-C and SIGTERM."""
    run_node(FoxgloveView, args, spin=spin_hot_path)


if __name__ == '__main__':
    main()

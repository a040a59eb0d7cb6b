"""The planner's point-cloud input: clouds on ``points`` into the local map, and the obstacle sets
the methods read from it (rclpy side of :mod:`apf_planner.core.local_map`).

``obstacles.source`` chooses what the planner avoids: ``markers`` (the ``obstacles`` MarkerArray,
today's behaviour and the default), ``points`` (only the local map built from the clouds: an
obstacle that exists only as a marker is not avoided) or ``both`` (the union).

A cloud (sensor_msgs/PointCloud2, x y z float32, :mod:`apf_msgs_py.point_clouds`) comes in
``odom`` (registered) or ``base_link`` (the sensor's frame: the sensor at the vehicle's centre,
its axes the body's). Either way it is integrated with the vehicle's pose at the cloud's stamp,
taken from the odometry of that stamp (the planner keeps the poses of its recent planning
instants and of every odometry at a scan instant or at a held cloud's stamp): ``base_link``
points are placed in ``odom`` with it, and the map clears along beams from that origin. A cloud
is held until the odometry of its stamp has come (at most ``max_cloud_age_s``), and refused,
with its reason in the log, when it is older than ``max_cloud_age_s`` against the newest
odometry, is in another frame, holds more than ``max_cloud_points`` points or a non-finite one,
or no odometry within 10 ms of its stamp was seen: the map keeps what it had.

``planner_status`` says ``map`` = ``off`` (markers only), ``empty`` (no cell yet), ``stale`` (the
last cloud integrated is older than ``max_cloud_age_s``) or ``ok``, with ``map_cells``,
``map_clusters`` and ``map_age_s``; ``planner_map`` (MarkerArray, one CUBE_LIST of the occupied
cells in ``odom``) goes out at ``map_rate_hz`` of odometry time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import Point, Vector3
import numpy as np
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.point_clouds import points_from_cloud
from apf_msgs_py.throttled_log import reason_key
from apf_planner.core.local_map import MAX_CLOUD_POINTS, LocalMap, fov_filter

SOURCES = ('markers', 'points', 'both')
OBSTACLES_PREFIX = 'obstacles'
POSES_KEPT = 128
"""Planning-instant poses kept to place clouds (2.5 s at 50 Hz)."""
PENDING_KEPT = 4
"""Clouds held while their odometry has not come (the newest are kept)."""
MAP_MARKERS_MAX = 20000
"""Most cells drawn in ``planner_map`` (the nearest to the vehicle)."""


@dataclass(frozen=True)
class ObstacleSourceParams:
    """What the planner avoids and how it takes clouds (the ``obstacles.*`` parameters)."""

    source: str = param('markers', description='obstacles avoided: markers (the obstacles '
                        'MarkerArray), points (the local map of the clouds on points) or both',
                        runtime=False)
    max_cloud_age_s: float = param(
        0.5, 0.01, 60.0, 'a cloud older than this against the newest odometry is refused, and '
        'the map is stale when its last cloud is older, s', runtime=False)
    max_cloud_points: int = param(500_000, 1, MAX_CLOUD_POINTS,
                                  'a cloud of more points is refused', runtime=False)
    map_rate_hz: float = param(1.0, 0.01, 50.0, 'planner_map publish rate, Hz of odometry time',
                               runtime=False)

    def __post_init__(self) -> None:
        check_declared(self, OBSTACLES_PREFIX)
        if self.source not in SOURCES:
            raise ValueError(f'obstacles.source must be one of {", ".join(SOURCES)}, got '
                             f'{self.source!r}')

    @property
    def uses_points(self) -> bool:
        return self.source != 'markers'

    @property
    def uses_markers(self) -> bool:
        return self.source != 'points'


def _concat(a: ObstacleSet, b: ObstacleSet) -> ObstacleSet:
    """``a`` then ``b`` (``b`` has no prisms: its rows need no vertex offset)."""
    if not len(b):
        return a
    if not len(a):
        return b
    rows = np.concatenate([a.rows, b.rows])
    rows.setflags(write=False)
    return ObstacleSet(rows, a.vertices)


class CloudInput:
    """Clouds -> local map -> obstacle sets, for one planner (not thread-safe: the node calls it
    under its lock)."""

    def __init__(self, params: ObstacleSourceParams, local: LocalMap,
                 refuse: Callable[[str, str], None]) -> None:
        self.params = params
        self.map = local
        self._refuse = refuse  # (reason key, message)
        self._poses: deque[tuple[int, np.ndarray, np.ndarray]] = deque(maxlen=POSES_KEPT)
        self._pending: deque[tuple[int, str, np.ndarray]] = deque(maxlen=PENDING_KEPT)
        self._latest_ns: int | None = None
        self._next_map_s = -math.inf
        self._scan_ns = max(1, round(1e9 / local.sensor.rate_hz))
        self.integrated = 0

    # --- clouds ------------------------------------------------------------------------------

    def on_cloud(self, msg: PointCloud2) -> None:
        """A cloud as received: validated, then held until its odometry has come."""
        try:
            pts = points_from_cloud(msg, self.params.max_cloud_points)
        except ValueError as exc:
            self._refuse(reason_key(str(exc)),
                         f'cloud refused: {exc}; the map keeps its {self.map.cells} cells')
            return
        self._pending.append((conv.stamp_to_ns(msg.header.stamp), msg.header.frame_id, pts))

    def wants(self, t_ns: int) -> bool:
        """Whether the odometry of stamp ``t_ns`` should be read for its pose although it is no
        planning instant: a held cloud has that stamp, or it is a scan instant of the sensor
        layout (``lidar.rate_hz``: the simulator scans at its multiples)."""
        if t_ns % self._scan_ns == 0:
            return True
        return any(abs(stamp - t_ns) <= 1000 for stamp, _, _ in self._pending)

    def on_pose(self, t_ns: int, position: np.ndarray, euler: np.ndarray,
                ground_z_m: float) -> None:
        """The vehicle's pose at a planning instant; integrates the clouds it places."""
        rot = conv.rotation_body_to_world(*euler)
        self._poses.append((t_ns, position.copy(), rot))
        self._latest_ns = t_ns
        if self._pending:
            self._integrate_pending(ground_z_m)

    def _pose_at(self, t_ns: int, tolerance_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        best = None
        gap = tolerance_ns + 1
        for stamp, p, rot in self._poses:
            d = abs(stamp - t_ns)
            if d < gap:
                gap, best = d, (p, rot)
        return best

    def _integrate_pending(self, ground_z_m: float) -> None:
        assert self._latest_ns is not None
        max_age_ns = round(self.params.max_cloud_age_s * 1e9)
        keep: list[tuple[int, str, np.ndarray]] = []
        for t_ns, frame, pts in self._pending:
            age_ns = self._latest_ns - t_ns
            if age_ns > max_age_ns:
                self._refuse('stale', f'cloud of t={t_ns * 1e-9:.3f} s refused: '
                             f'{age_ns * 1e-9:.3f} s older than the newest odometry, more than '
                             f'max_cloud_age_s={self.params.max_cloud_age_s:g} s')
                continue
            pose = self._pose_at(t_ns, 1000)  # the odometry of its stamp (1 us)
            if pose is None and t_ns > self._latest_ns:
                keep.append((t_ns, frame, pts))  # its odometry has not come yet
                continue
            if pose is None:
                pose = self._pose_at(t_ns, 10_000_000)  # within 10 ms (half a 50 Hz period)
            if pose is None:
                self._refuse('no_pose', f'cloud of t={t_ns * 1e-9:.3f} s refused: no odometry '
                             'within 10 ms of its stamp to place it')
                continue
            position, rot = pose
            world = pts if frame == names.WORLD_FRAME else pts @ rot.T + position
            self.map.integrate(world, position, rot, t_ns * 1e-9, ground_z_m)
            self.integrated += 1
        self._pending.clear()
        self._pending.extend(keep)

    # --- what the methods read ---------------------------------------------------------------

    def obstacle_sets(self, markers: ObstacleSet, position: np.ndarray,
                      reach_m: float) -> tuple[ObstacleSet, ObstacleSet]:
        """``(field set, hard set)`` of ``obstacles.source`` at ``position``."""
        if not self.params.uses_points:
            return markers, markers
        field, hard = self.map.field_set(position, reach_m), self.map.hard_set()
        if self.params.uses_markers:
            return _concat(markers, field), _concat(markers, hard)
        return field, hard

    def fov_filter(self, command: np.ndarray) -> None:
        """:func:`apf_planner.core.local_map.fov_filter` of the map's layout, in place."""
        fov_filter(self.map.params.as_array(), self.map.sensor.as_array(), command)

    def map_state(self, t_s: float) -> tuple[str, float]:
        """``(off | empty | stale | ok, age of the last cloud integrated s)``."""
        if not self.params.uses_points:
            return 'off', math.nan
        stamp = self.map.stamp_s
        age = math.nan if stamp is None else t_s - stamp
        if stamp is None or self.map.cells == 0:
            return ('stale' if age > self.params.max_cloud_age_s else 'empty'), age
        return ('stale' if age > self.params.max_cloud_age_s else 'ok'), age

    def status_values(self, t_s: float) -> list[KeyValue]:
        state, age = self.map_state(t_s)
        values = [KeyValue(key='obstacle_source', value=self.params.source),
                  KeyValue(key='map', value=state)]
        if self.params.uses_points:
            values += [KeyValue(key='map_cells', value=str(self.map.cells)),
                       KeyValue(key='map_clusters', value=str(self.map.clusters)),
                       KeyValue(key='map_age_s', value='' if math.isnan(age) else f'{age:.3f}')]
        return values

    def map_markers(self, stamp: Time, t_s: float, position: np.ndarray) -> MarkerArray | None:
        """``planner_map`` when it is due (``map_rate_hz``), else None."""
        if not self.params.uses_points or t_s < self._next_map_s - 1e-6:
            return None
        self._next_map_s = t_s + 1.0 / self.params.map_rate_hz
        pts = self.map.points()
        if len(pts) > MAP_MARKERS_MAX:
            order = np.argsort(np.linalg.norm(pts - position, axis=1))
            pts = pts[order[:MAP_MARKERS_MAX]]
        voxel = self.map.params.voxel_m
        marker = Marker(header=Header(stamp=stamp, frame_id=names.WORLD_FRAME),
                        ns='planner_map', id=0, type=Marker.CUBE_LIST, action=Marker.ADD,
                        scale=Vector3(x=voxel, y=voxel, z=voxel),
                        color=ColorRGBA(r=0.9, g=0.4, b=0.1, a=0.8),
                        points=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts])
        marker.pose.orientation.w = 1.0
        return MarkerArray(markers=[marker])

"""The graph's messages as the view's values: obstacles, the planner's markers and path, status,
clouds and the local map.

Every reader takes what came over DDS (a message, or its serialized bytes for the high-rate and
large ones) and returns plain values for :mod:`apf_view.core`, or raises ``ValueError`` naming
what is wrong; the node counts and logs the refusal (at most once a second per input) and keeps
what it had. Bounds: an obstacles array is read under the contract's
:data:`~apf_msgs_py.obstacle_markers.MAX_MARKERS_PER_ARRAY`, each marker under its geometry
bounds (:func:`~apf_msgs_py.obstacle_markers.spec_from_marker`); a cloud has at most
``max_points`` points; a map at most :data:`MAX_MAP_POINTS` cells; a planner marker array at most
:data:`MAX_PLAN_MARKERS` markers of at most :data:`MAX_LINE_POINTS` points each.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import names
from apf_msgs_py.conversions import stamp_to_ns
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.obstacle_markers import Key, Rejection, check_marker_count, spec_from_marker
from apf_view.core import scene as sc
from apf_view.core.series import packed_fields

MAX_MAP_POINTS = 200_000
"""Occupied cells of one local map served at most (the planner sends at most 20,000)."""
MAX_PLAN_MARKERS = 1_000
"""Markers of one planner_markers array read at most."""
MAX_LINE_POINTS = 10_000
"""Points of one planner line (influence ring, escape path) read at most."""
MAX_PATH_POSES = 100_000
"""Poses of one flown path read at most (the planner keeps 500 by default)."""


class ObstacleTable:
    """The obstacles as the markers on ``obstacles`` say, keyed by ``(ns, id)`` (ADD replaces,
    DELETE removes, DELETEALL clears), in key order; the contract's reading of each marker."""

    def __init__(self) -> None:
        self._specs: dict[Key, geo.ObstacleSpec] = {}
        self.obstacles = geo.ObstacleSet.empty()
        """The current set, the markers' obstacles in ``(ns, id)`` order."""

    def apply(self, array: MarkerArray) -> list[Rejection]:
        """Apply one array; return the markers refused (the rest applies)."""
        try:
            check_marker_count(len(array.markers))
        except ValueError as exc:
            return [Rejection('', -1, str(exc), whole_array=True)]
        refused = []
        for m in array.markers:
            key = (m.ns, int(m.id))
            if m.action == Marker.DELETEALL:
                self._specs.clear()
            elif m.action == Marker.DELETE:
                self._specs.pop(key, None)
            else:
                try:
                    self._specs[key] = spec_from_marker(m)
                except ValueError as exc:
                    refused.append(Rejection(m.ns, int(m.id), str(exc)))
        self.obstacles = geo.ObstacleSet.of(self._specs[k] for k in sorted(self._specs))
        return refused


def status_values(msg: DiagnosticArray) -> dict[str, str]:
    """The key/value pairs of a status array's first status (``{}`` if it has none)."""
    if not msg.status:
        return {}
    return {kv.key: kv.value for kv in msg.status[0].values}


def _rgba(m: Marker) -> sc.Color:
    return float(m.color.r), float(m.color.g), float(m.color.b), float(m.color.a)


def _xyz(points: list, what: str) -> np.ndarray:
    if len(points) > MAX_LINE_POINTS:
        raise ValueError(f'{what} has {len(points)} points; at most {MAX_LINE_POINTS} are read')
    return np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64).reshape(-1, 3)


def plan_shapes(array: MarkerArray) -> tuple[sc.Shape, ...]:
    """The planner's markers (:mod:`apf_planner.viz`: goal sphere, influence rings, velocity
    arrows, escape path, state text) as shapes in ``odom``; markers of any other type or frame
    are left out.

    Raises:
        ValueError: more than :data:`MAX_PLAN_MARKERS` markers, a line of more than
            :data:`MAX_LINE_POINTS` points.
    """
    if len(array.markers) > MAX_PLAN_MARKERS:
        raise ValueError(f'planner_markers has {len(array.markers)} markers; at most '
                         f'{MAX_PLAN_MARKERS} are read')
    shapes: list[sc.Shape] = []
    for m in array.markers:
        if m.action != Marker.ADD or m.header.frame_id != names.WORLD_FRAME:
            continue
        p = m.pose.position
        if m.type == Marker.SPHERE:
            shapes.append(sc.Ball(sc.Pose((p.x, p.y, p.z)), (m.scale.x, m.scale.y, m.scale.z),
                                  _rgba(m)))
        elif m.type == Marker.ARROW and len(m.points) == 2:
            a, b = _xyz(m.points, 'ARROW')
            arrow = sc.arrow(a, b - a, _rgba(m), float(m.scale.x), float(m.scale.y))
            if arrow is not None:
                shapes.append(arrow)
        elif m.type == Marker.LINE_STRIP and len(m.points) >= 2:
            shapes.append(sc.Polyline(_xyz(m.points, f'LINE_STRIP {m.ns}'), float(m.scale.x),
                                      _rgba(m)))
        elif m.type == Marker.TEXT_VIEW_FACING:
            shapes.append(sc.Label(sc.Pose((p.x, p.y, p.z)), m.text, float(m.scale.z),
                                   _rgba(m)))
    return tuple(shapes)


def path_positions(data: bytes) -> np.ndarray:
    """The positions (K, 3) m of a serialized nav_msgs/Path in ``odom``.

    Raises:
        ValueError: another frame, more than :data:`MAX_PATH_POSES` poses, bytes that are not a
            Path.
    """
    try:
        msg = deserialize_message(data, Path)
    except Exception as exc:  # noqa: BLE001 (rclpy raises several types for bad bytes)
        raise ValueError(f'path: {len(data)} bytes are not a serialized Path ({exc})') from None
    if msg.header.frame_id != names.WORLD_FRAME:
        raise ValueError(f'path frame {msg.header.frame_id!r} is not {names.WORLD_FRAME!r}')
    if len(msg.poses) > MAX_PATH_POSES:
        raise ValueError(f'path has {len(msg.poses)} poses; at most {MAX_PATH_POSES} are read')
    pts = np.array([(q.pose.position.x, q.pose.position.y, q.pose.position.z)
                    for q in msg.poses], dtype=np.float64).reshape(-1, 3)
    return pts[np.all(np.isfinite(pts), axis=1)]


@dataclass(frozen=True)
class Cloud:
    """A scan as Foxglove takes it: its time, frame, packed fields, point size and bytes."""

    t_ns: int
    frame_id: str
    fields: list[tuple[str, int, int]]
    point_step: int
    data: bytes

    @property
    def count(self) -> int:
        """Points in the scan."""
        return len(self.data) // self.point_step if self.point_step else 0


def cloud(data: bytes, max_points: int) -> Cloud:
    """A serialized sensor_msgs/PointCloud2 as a :class:`Cloud` (its bytes as they came).

    Raises:
        ValueError: not a PointCloud2, big-endian, more than ``max_points`` points, a field
            that does not fit a point, or a buffer shorter than its points.
    """
    try:
        msg = deserialize_message(data, PointCloud2)
    except Exception as exc:  # noqa: BLE001 (rclpy raises several types for bad bytes)
        raise ValueError(f'points: {len(data)} bytes are not a serialized PointCloud2 '
                         f'({exc})') from None
    n = int(msg.height) * int(msg.width)
    if n > max_points:
        raise ValueError(f'cloud of {n} points is more than the {max_points} served')
    if msg.is_bigendian:
        raise ValueError('cloud is big-endian; only little-endian clouds are served')
    step = int(msg.point_step)
    if step <= 0 and n:
        raise ValueError(f'cloud point_step {step} must be > 0')
    fields = packed_fields([(f.name, int(f.offset), int(f.datatype), int(f.count))
                            for f in msg.fields], step)
    row_step = int(msg.row_step)
    buf = bytes(msg.data)
    if n and (row_step < step * int(msg.width) or len(buf) < row_step * int(msg.height)):
        raise ValueError(f'cloud buffer of {len(buf)} bytes is short of {n} points of {step} '
                         f'bytes (row_step {row_step})')
    if row_step != step * int(msg.width):  # padded rows: keep the points only
        rows = [buf[r * row_step:r * row_step + step * int(msg.width)]
                for r in range(int(msg.height))]
        buf = b''.join(rows)
    else:
        buf = buf[:n * step]
    return Cloud(stamp_to_ns(msg.header.stamp), msg.header.frame_id, fields, step, buf)


# --- the local map, read from its bytes ----------------------------------------------------------

_CDR = {b'\x00\x01': '<', b'\x00\x00': '>'}


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) & ~(size - 1)


def map_cells(data: bytes) -> tuple[int, np.ndarray]:
    """``(stamp ns, cell centres (K, 3) m)`` of a serialized ``planner_map`` (a MarkerArray
    whose first marker is a CUBE_LIST in ``odom``; an empty array: no cells), read from the
    bytes: deserializing tens of thousands of points as message objects costs tens of ms.

    Raises:
        ValueError: not classic CDR, not such an array, another frame, or more than
            :data:`MAX_MAP_POINTS` cells.
    """
    order = _CDR.get(bytes(data[0:2]))
    body = memoryview(data)[4:]
    try:
        if order is None:
            raise ValueError('not classic CDR')
        u32 = struct.Struct(order + 'I')
        (markers,) = u32.unpack_from(body, 0)
        if markers == 0:
            return 0, np.zeros((0, 3))
        sec, nsec = struct.unpack_from(order + 'iI', body, 4)
        off = 12
        strings = []
        for _ in range(2):  # header.frame_id, ns
            off = _align(off, 4)
            (length,) = u32.unpack_from(body, off)
            strings.append(bytes(body[off + 4:off + 4 + max(length - 1, 0)]).decode())
            off += 4 + length
        off = _align(off, 4)
        (_, kind, _) = struct.unpack_from(order + 'iii', body, off)  # id, type, action
        off = _align(off + 12, 8) + 10 * 8 + 4 * 4 + 8 + 1  # pose, scale, color, lifetime, lock
        off = _align(off, 4)
        (count,) = u32.unpack_from(body, off)
        start = _align(off + 4, 8)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'planner_map: {len(data)} bytes are not a MarkerArray ({exc})') \
            from None
    if strings[0] != names.WORLD_FRAME:
        raise ValueError(f'planner_map frame {strings[0]!r} is not {names.WORLD_FRAME!r}')
    if kind != Marker.CUBE_LIST:
        raise ValueError(f'planner_map marker type {kind} is not a CUBE_LIST')
    if count > MAX_MAP_POINTS:
        raise ValueError(f'planner_map has {count} cells; at most {MAX_MAP_POINTS} are served')
    if start + 24 * count > len(body):
        raise ValueError(f'planner_map: {len(data)} bytes are short of {count} cells')
    pts = np.frombuffer(body, dtype=np.dtype(order + 'f8'), count=3 * count,
                        offset=start).reshape(-1, 3)
    return sec * 1_000_000_000 + nsec, pts.astype(np.float64)

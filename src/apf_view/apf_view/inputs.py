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
        self.stamp_ns = 0
        """The newest marker stamp applied, ns (the simulator stamps moving obstacles with the
        simulated time of their positions)."""

    def apply(self, array: MarkerArray) -> list[Rejection]:
        """Apply one array; return the markers refused (the rest applies)."""
        try:
            check_marker_count(len(array.markers))
        except ValueError as exc:
            return [Rejection('', -1, str(exc), whole_array=True)]
        refused = []
        for m in array.markers:
            self.stamp_ns = max(self.stamp_ns, stamp_to_ns(m.header.stamp))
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


def plan_shapes(data: bytes) -> tuple[int, tuple[sc.Shape, ...]]:
    """``(newest stamp ns, shapes)`` of a serialized ``planner_markers`` (:mod:`apf_planner.viz`:
    goal sphere, influence rings, velocity arrows, escape path, state text) in ``odom``; markers
    of any other type, action or frame are left out.

    Raises:
        ValueError: not a MarkerArray, more than :data:`MAX_PLAN_MARKERS` markers, a line of
            more than :data:`MAX_LINE_POINTS` points.
    """
    try:
        markers = read_markers(data, MAX_PLAN_MARKERS, MAX_LINE_POINTS)
    except ValueError as exc:
        raise ValueError(f'planner_markers: {exc}') from None
    shapes: list[sc.Shape] = []
    for m in markers:
        if m.action != Marker.ADD or m.frame_id != names.WORLD_FRAME:
            continue
        position = (float(m.pose[0]), float(m.pose[1]), float(m.pose[2]))
        if m.type == Marker.SPHERE:
            shapes.append(sc.Ball(sc.Pose(position), (float(m.scale[0]), float(m.scale[1]),
                                                      float(m.scale[2])), m.color))
        elif m.type == Marker.ARROW and len(m.points) == 2:
            a, b = m.points
            arrow = sc.arrow(a, b - a, m.color, float(m.scale[0]), float(m.scale[1]))
            if arrow is not None:
                shapes.append(arrow)
        elif m.type == Marker.LINE_STRIP and len(m.points) >= 2:
            shapes.append(sc.Polyline(m.points, float(m.scale[0]), m.color))
        elif m.type == Marker.TEXT_VIEW_FACING:
            shapes.append(sc.Label(sc.Pose(position), m.text, float(m.scale[2]), m.color))
    return max((m.t_ns for m in markers), default=0), tuple(shapes)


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


# --- markers and paths, read from their bytes -------------------------------------------------

_CDR = {b'\x00\x01': '<', b'\x00\x00': '>'}


class _Reader:
    """Classic CDR read field by field (alignment from the body's start, after the 4-byte
    encapsulation); ``struct.error`` past the end."""

    def __init__(self, data: bytes) -> None:
        order = _CDR.get(bytes(data[0:2]))
        if order is None:
            raise ValueError('not classic CDR')
        self.o = order
        self.body = memoryview(data)[4:]
        self.at = 0

    def align(self, size: int) -> None:
        self.at = (self.at + size - 1) & ~(size - 1)

    def unpack(self, fmt: str, size: int, align: int) -> tuple:
        self.align(align)
        out = struct.unpack_from(self.o + fmt, self.body, self.at)
        self.at += size
        return out

    def u32(self) -> int:
        return int(self.unpack('I', 4, 4)[0])

    def string(self) -> str:
        n = self.u32()
        if self.at + n > len(self.body):
            raise struct.error(f'a string of {n} bytes')
        text = bytes(self.body[self.at:self.at + max(n - 1, 0)]).decode()
        self.at += n
        return text

    def skip_sequence(self, item_size: int, align: int) -> None:
        n = self.u32()
        if n:
            self.align(align)
        self.at += n * item_size
        if self.at > len(self.body):
            raise struct.error(f'a sequence of {n} items')

    def doubles(self, count: int) -> np.ndarray:
        if count == 0:  # an empty sequence has no element to align
            return np.zeros(0)
        self.align(8)
        end = self.at + 8 * count
        if end > len(self.body):
            raise struct.error(f'{count} doubles')
        out = np.frombuffer(self.body, dtype=np.dtype(self.o + 'f8'), count=count,
                            offset=self.at)
        self.at = end
        return out.astype(np.float64)

    def stamp_ns(self) -> int:
        sec, nsec = self.unpack('iI', 8, 4)
        return int(sec) * 1_000_000_000 + int(nsec)


@dataclass(frozen=True)
class RawMarker:
    """The fields of a visualization_msgs/Marker the view draws, read from its bytes."""

    t_ns: int
    frame_id: str
    ns: str
    id: int
    type: int
    action: int
    pose: np.ndarray
    """(7,): position x y z, orientation x y z w."""
    scale: np.ndarray
    color: sc.Color
    points: np.ndarray
    """(K, 3) m."""
    text: str


def _marker(r: _Reader, max_points: int) -> RawMarker:
    t_ns = r.stamp_ns()
    frame_id, ns = r.string(), r.string()
    marker_id, kind, action = r.unpack('iii', 12, 4)
    pose, scale = r.doubles(7), r.doubles(3)
    red, green, blue, alpha = r.unpack('4f', 16, 4)
    r.unpack('iIB', 9, 4)  # lifetime, frame_locked
    count = r.u32()
    if count > max_points:
        raise ValueError(f'marker {ns!r} {marker_id} has {count} points; at most {max_points} '
                         'are read')
    points = r.doubles(3 * count).reshape(-1, 3)
    r.skip_sequence(16, 4)  # colors
    r.string()  # texture_resource
    r.stamp_ns()  # texture: its header, format and data
    r.string()
    r.string()
    r.skip_sequence(1, 1)
    r.skip_sequence(8, 4)  # uv_coordinates
    text = r.string()
    r.string()  # mesh_resource
    r.string()  # mesh_file: filename and data
    r.skip_sequence(1, 1)
    r.unpack('B', 1, 1)  # mesh_use_embedded_materials
    return RawMarker(t_ns, frame_id, ns, int(marker_id), int(kind), int(action), pose, scale,
                     (float(red), float(green), float(blue), float(alpha)), points, text)


def read_markers(data: bytes, max_markers: int, max_points: int) -> list[RawMarker]:
    """The markers of a serialized visualization_msgs/MarkerArray, read from the bytes (as
    message objects, a marker of a thousand points costs a millisecond).

    Raises:
        ValueError: not classic CDR or no MarkerArray, more than ``max_markers`` markers or a
            marker of more than ``max_points`` points.
    """
    try:
        r = _Reader(data)
        count = r.u32()
        if count > max_markers:
            raise ValueError(f'{count} markers; at most {max_markers} are read')
        return [_marker(r, max_points) for _ in range(count)]
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'{len(data)} bytes are not a MarkerArray ({exc})') from None


def path_positions(data: bytes) -> np.ndarray:
    """The positions (K, 3) m of a serialized nav_msgs/Path in ``odom``, read from the bytes.

    Raises:
        ValueError: another frame, more than :data:`MAX_PATH_POSES` poses, bytes that are not a
            Path.
    """
    try:
        r = _Reader(data)
        r.stamp_ns()
        frame = r.string()
        count = r.u32()
        if count > MAX_PATH_POSES:
            raise ValueError(f'path has {count} poses; at most {MAX_PATH_POSES} are read')
        pts = np.empty((count, 3))
        for k in range(count):
            r.stamp_ns()
            r.string()
            pts[k] = r.doubles(7)[:3]
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'path: {len(data)} bytes are not a serialized Path ({exc})') from None
    if frame != names.WORLD_FRAME:
        raise ValueError(f'path frame {frame!r} is not {names.WORLD_FRAME!r}')
    return pts[np.all(np.isfinite(pts), axis=1)]


def map_cells(data: bytes) -> tuple[int, np.ndarray]:
    """``(stamp ns, cell centres (K, 3) m)`` of a serialized ``planner_map`` (a MarkerArray
    whose first marker is a CUBE_LIST in ``odom``; an empty array: no cells).

    Raises:
        ValueError: not such an array, another frame, or more than :data:`MAX_MAP_POINTS`
            cells.
    """
    try:
        markers = read_markers(data, MAX_PLAN_MARKERS, MAX_MAP_POINTS)
    except ValueError as exc:
        raise ValueError(f'planner_map: {exc}') from None
    if not markers:
        return 0, np.zeros((0, 3))
    m = markers[0]
    if m.frame_id != names.WORLD_FRAME:
        raise ValueError(f'planner_map frame {m.frame_id!r} is not {names.WORLD_FRAME!r}')
    if m.type != Marker.CUBE_LIST:
        raise ValueError(f'planner_map marker type {m.type} is not a CUBE_LIST')
    return m.t_ns, m.points

"""Obstacles as visualization_msgs/MarkerArray, read the way RViz draws them (docs/design.md §2).

``pose`` is the centre (a CUBE's yaw in its orientation), ``scale`` the full size (SPHERE and
CYLINDER diameter in ``scale.x``, height in ``scale.z``); a closed LINE_STRIP's ``points`` are a
polygon's vertices in the marker's frame, extruded over ``scale.z`` centred on
``pose.position.z`` (a prism). ``ns`` + ``id`` identify an obstacle; DELETE and DELETEALL remove.

A marker that cannot be read as an obstacle is refused with its ``ns``/``id`` and the reason;
the rest of the array still applies. Absurd geometry is refused too (bounds below, stated in the
README's topic table): a centre or vertex more than :data:`MAX_CENTRE_DISTANCE_M` from the
origin, a size above :data:`MAX_OBSTACLE_SIZE_M`, a polygon of more than
:data:`MAX_PRISM_VERTICES` vertices. An array of more than :data:`MAX_MARKERS_PER_ARRAY` markers
is refused whole, before any marker is read (:func:`check_marker_count`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import names
from apf_msgs_py.conversions import (
    check_world_frame,
    euler_from_quaternion,
    finite_vector,
    quaternion_from_euler,
    quaternion_xyzw,
)
from apf_msgs_py.core import obstacles as geo

# Height given to an unbounded obstacle (the paper's vertical poles) when it is published:
# "tall enough to cover the flight space", centred on z = 0.
UNBOUNDED_HEIGHT_M = 200.0
# Tilt (rad) under which a CYLINDER or CUBE still counts as upright.
UPRIGHT_TOLERANCE_RAD = 1e-6
# Line width of a prism outline in RViz (scale.x of a LINE_STRIP), m.
PRISM_LINE_WIDTH_M = 0.05

OBSTACLE_COLOR = (0.8, 0.2, 0.2, 0.8)

# --- bounds (chosen numbers, README topic table) ------------------------------------------------
# An obstacle centre (or prism vertex) farther than this from the odom origin is refused: 10x the
# planner's default workspace half-width, so anything a flight can meet is well inside it.
MAX_CENTRE_DISTANCE_M = 10_000.0
# An obstacle larger than this in any dimension (diameter, box side, height, polygon span) is
# refused: the default workspace is 1 km across. The simulator publishes unbounded poles as
# UNBOUNDED_HEIGHT_M (200 m) tall.
MAX_OBSTACLE_SIZE_M = 1_000.0
# A prism polygon with more vertices than this is refused (its distance is O(vertices) at every
# planning instant).
MAX_PRISM_VERTICES = 256
# A MarkerArray with more markers than this is refused whole, unread: reading and checking a
# marker costs tens of microseconds, and the planner reads obstacles on its control thread.
MAX_MARKERS_PER_ARRAY = 1_000

Key = tuple[str, int]


@dataclass(frozen=True)
class Rejection:
    """A marker refused as an obstacle: its key and why."""

    ns: str
    id: int
    reason: str

    whole_array: bool = False
    """The whole array was refused (``ns`` and ``id`` are then empty and -1)."""

    def __str__(self) -> str:
        if self.whole_array:
            return f'obstacles array refused whole: {self.reason}'
        return f'obstacle marker ns={self.ns!r} id={self.id} refused: {self.reason}'


def check_marker_count(count: int) -> None:
    """Refuse an array of more than :data:`MAX_MARKERS_PER_ARRAY` markers (``ValueError``)."""
    if count > MAX_MARKERS_PER_ARRAY:
        raise ValueError(f'obstacles markers: {count} markers exceeds the bound '
                         f'{MAX_MARKERS_PER_ARRAY}')


def _check_position(xyz: np.ndarray, what: str) -> None:
    distance = float(np.linalg.norm(xyz))
    if distance > MAX_CENTRE_DISTANCE_M:
        raise ValueError(f'{what} {np.round(xyz, 3).tolist()} is {distance:.6g} m from the '
                         f'origin; the bound is {MAX_CENTRE_DISTANCE_M:g} m')


def _check_size(size: float, what: str) -> None:
    if size > MAX_OBSTACLE_SIZE_M:
        raise ValueError(f'{what} {size:.6g} m exceeds the bound {MAX_OBSTACLE_SIZE_M:g} m')


def _yaw_of_upright(marker: Marker, what: str) -> float:
    roll, pitch, yaw = euler_from_quaternion(quaternion_xyzw(marker.pose.orientation,
                                                             f'{what} pose.orientation'))
    if abs(roll) > UPRIGHT_TOLERANCE_RAD or abs(pitch) > UPRIGHT_TOLERANCE_RAD:
        raise ValueError(f'{what} must be upright (roll and pitch 0), got roll {roll:.3g} rad, '
                         f'pitch {pitch:.3g} rad')
    return yaw


def _height_bounds(marker: Marker, what: str) -> tuple[float, float]:
    height = float(marker.scale.z)
    if not math.isfinite(height) or height <= 0.0:
        raise ValueError(f'{what} scale.z (height) must be finite and > 0, got {height!r}')
    zc = float(marker.pose.position.z)
    return zc - 0.5 * height, zc + 0.5 * height


def spec_from_marker(marker: Marker) -> geo.ObstacleSpec:
    """The obstacle a marker stands for.

    Raises:
        ValueError: an unsupported type, an unknown frame, a non-finite or negative size, a
            tilted cylinder or box, a polygon of fewer than three vertices, or geometry beyond
            the bounds (centre, size, vertex count).
    """
    check_world_frame(marker.header.frame_id, 'marker header.frame_id')
    pos = marker.pose.position
    centre = finite_vector((pos.x, pos.y, pos.z), 'marker pose.position')
    _check_position(centre, 'marker pose.position')
    scale = np.array((marker.scale.x, marker.scale.y, marker.scale.z), dtype=np.float64)
    if not np.all(np.isfinite(scale)) or np.any(scale < 0.0):
        raise ValueError(f'marker scale must be finite and >= 0, got {scale.tolist()}')
    if marker.type != Marker.LINE_STRIP:  # a LINE_STRIP's scale.x is its line width
        _check_size(float(scale.max()), 'marker scale')
    else:
        _check_size(float(scale[2]), 'marker scale.z')
    if marker.type == Marker.SPHERE:
        if not (scale[0] == scale[1] == scale[2]):
            raise ValueError(f'SPHERE needs equal scale.x, y, z (ellipsoids are not supported), '
                             f'got {scale.tolist()}')
        return geo.sphere(centre, 0.5 * scale[0])
    if marker.type == Marker.CYLINDER:
        if scale[0] != scale[1]:
            raise ValueError(f'CYLINDER needs scale.x == scale.y (elliptic cylinders are not '
                             f'supported), got {scale.tolist()}')
        _yaw_of_upright(marker, 'CYLINDER')
        z_min, z_max = _height_bounds(marker, 'CYLINDER')
        return geo.cylinder(centre[:2], 0.5 * scale[0], z_min, z_max)
    if marker.type == Marker.CUBE:
        yaw = _yaw_of_upright(marker, 'CUBE')
        return geo.box(centre, scale, yaw)
    if marker.type == Marker.LINE_STRIP:
        yaw = _yaw_of_upright(marker, 'LINE_STRIP prism')
        z_min, z_max = _height_bounds(marker, 'LINE_STRIP prism')
        if len(marker.points) > MAX_PRISM_VERTICES + 1:  # + 1: a closed strip repeats one
            raise ValueError(f'LINE_STRIP prism has {len(marker.points)} points; the bound is '
                             f'{MAX_PRISM_VERTICES} vertices')
        local = finite_vector([(p.x, p.y) for p in marker.points], 'LINE_STRIP points') \
            if marker.points else np.zeros((0, 2))
        if len(local) >= 2 and np.allclose(local[0], local[-1]):
            local = local[:-1]  # a closed strip repeats its first vertex
        if len(local) < 3:
            raise ValueError(f'LINE_STRIP prism needs at least 3 distinct vertices, '
                             f'got {len(local)}')
        c, s = math.cos(yaw), math.sin(yaw)
        world = local @ np.array([[c, s], [-s, c]]) + centre[:2]
        far = int(np.argmax(np.linalg.norm(world, axis=1)))
        _check_position(world[far], 'LINE_STRIP prism vertex')
        _check_size(float(np.max(np.ptp(world, axis=0))), 'LINE_STRIP prism span')
        return geo.prism(world, z_min, z_max)
    raise ValueError(f'marker type {marker.type} is not an obstacle; use SPHERE, CYLINDER, CUBE '
                     f'or a LINE_STRIP polygon')


def marker_from_spec(spec: geo.ObstacleSpec, ns: str, marker_id: int, stamp: Time) -> Marker:
    """The marker of an obstacle, in ``odom``, that :func:`spec_from_marker` reads back."""
    row = spec.row
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = names.WORLD_FRAME
    m.ns = ns
    m.id = marker_id
    m.action = Marker.ADD
    m.color.r, m.color.g, m.color.b, m.color.a = OBSTACLE_COLOR
    m.pose.orientation.w = 1.0
    z_min, z_max = float(row[geo.COL_ZMIN]), float(row[geo.COL_ZMAX])
    # Only the unbounded side is replaced: a pole from the ground up keeps its base.
    if not math.isfinite(z_min):
        z_min = min(-0.5 * UNBOUNDED_HEIGHT_M, z_max - UNBOUNDED_HEIGHT_M)
    if not math.isfinite(z_max):
        z_max = max(0.5 * UNBOUNDED_HEIGHT_M, z_min + UNBOUNDED_HEIGHT_M)
    if spec.kind == geo.KIND_SPHERE:
        m.type = Marker.SPHERE
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (
            float(v) for v in row[geo.COL_CX:geo.COL_CZ + 1])
        d = 2.0 * float(row[geo.COL_RADIUS])
        m.scale.x = m.scale.y = m.scale.z = d
    elif spec.kind == geo.KIND_CYLINDER:
        m.type = Marker.CYLINDER
        m.pose.position.x, m.pose.position.y = float(row[geo.COL_CX]), float(row[geo.COL_CY])
        m.pose.position.z = 0.5 * (z_min + z_max)
        d = 2.0 * float(row[geo.COL_RADIUS])
        m.scale.x = m.scale.y = d
        m.scale.z = z_max - z_min
    elif spec.kind == geo.KIND_BOX:
        m.type = Marker.CUBE
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (
            float(v) for v in row[geo.COL_CX:geo.COL_CZ + 1])
        m.pose.orientation = quaternion_from_euler(0.0, 0.0, float(row[geo.COL_YAW]))
        m.scale.x, m.scale.y, m.scale.z = (2.0 * float(v) for v in row[geo.COL_HX:geo.COL_HZ + 1])
    elif spec.kind == geo.KIND_PRISM:
        m.type = Marker.LINE_STRIP
        m.pose.position.z = 0.5 * (z_min + z_max)
        m.scale.x = PRISM_LINE_WIDTH_M
        m.scale.z = z_max - z_min
        pts = [Point(x=float(x), y=float(y), z=0.0) for x, y in spec.vertices]
        m.points = pts + pts[:1]
    else:
        raise ValueError(f'unknown obstacle kind {spec.kind}')
    return m


def marker_array_from_specs(
    specs: Iterable[geo.ObstacleSpec], stamp: Time, ns: str = 'world'
) -> MarkerArray:
    """A MarkerArray that replaces whatever the receiver had: DELETEALL, then one ADD each."""
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = names.WORLD_FRAME
    clear.action = Marker.DELETEALL
    markers = [clear]
    markers += [marker_from_spec(s, ns, i, stamp) for i, s in enumerate(specs)]
    return MarkerArray(markers=markers)

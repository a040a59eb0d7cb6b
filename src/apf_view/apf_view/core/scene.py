"""The scene of a flight as plain shapes: obstacles, ground, vehicles, paths, arrows (no ROS, no
Foxglove).

What goes in: the contract's packed obstacles (:class:`apf_msgs_py.core.obstacles.ObstacleSet`),
the core state vector of a vehicle (:mod:`apf_msgs_py.core.vehicle`), positions and vectors in
the world frame ``odom`` (ENU, m), times in ns of simulated time. What comes out: frozen
:class:`Entity` values, each a list of shapes in one frame, which :mod:`apf_view.scene_messages`
turns into Foxglove ``SceneEntity`` messages one to one (same poses, sizes, colours), so every
number the view shows is computed, and tested, here.

Conventions (those of Foxglove's primitives): a shape's ``pose`` is its centre in the entity's
frame; ``size`` is the full extent along the shape's own axes (a sphere's and a cylinder's
diameter in x and y, a cylinder's height in z); an arrow starts at its pose and points along
the pose's +x; a quaternion is ``(x, y, z, w)``, unit.

Unbounded obstacles (``z_min = -inf`` or ``z_max = inf``, the paper's poles) and every z extent
are drawn clipped to the display band ``[z_low, z_high]`` (:func:`clipped_z`): the ground and a
ceiling above the flight; an obstacle wholly outside the band is not drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IVX, IVZ, IX, IZ

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Color = tuple[float, float, float, float]

IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)

OBSTACLE_COLOR: Color = (0.8, 0.2, 0.2, 0.8)
MOVING_OBSTACLE_COLOR: Color = (0.9, 0.5, 0.1, 0.8)
GROUND_COLOR: Color = (0.35, 0.4, 0.35, 0.5)
BODY_COLOR: Color = (0.2, 0.2, 0.25, 1.0)
HEADING_COLOR: Color = (1.0, 0.55, 0.0, 1.0)
SAFETY_COLOR: Color = (0.3, 0.6, 1.0, 0.2)
PATH_COLOR: Color = (0.1, 0.9, 0.9, 1.0)

GROUND_THICKNESS_M = 0.02
"""The ground plane is a slab this thick whose top is the ground."""
GROUND_MARGIN_M = 5.0
"""The ground reaches this far beyond every obstacle, vehicle and goal it is sized to."""
BODY_HEIGHT_M = 0.08
"""Height of the drawn body (two crossed arms and the hub), m."""
ARM_WIDTH_M = 0.05
HEADING_SHAFT_M = 0.04
HEADING_HEAD_M = 0.1
PATH_THICKNESS_M = 0.04
POINT_DIAMETER_M = 0.05
"""A cylinder or sphere of radius 0 (the paper's point obstacle) is drawn this wide, so that it
shows; any other is drawn at its size."""
MIN_ARROW_M = 1e-3
"""Vectors shorter than this get no arrow (they have no direction to draw)."""
HEAD_FRACTION = 0.25
"""An arrow's head is this fraction of its length, at most ``MAX_HEAD_M``."""
MAX_HEAD_M = 0.3


@dataclass(frozen=True)
class Pose:
    """A position (m) and an orientation (unit quaternion x, y, z, w) in an entity's frame."""

    position: Vec3
    orientation: Quat = IDENTITY


@dataclass(frozen=True)
class Box:
    """A box centred on ``pose``; ``size`` its full extent along its axes, m."""

    pose: Pose
    size: Vec3
    color: Color


@dataclass(frozen=True)
class Ball:
    """An ellipsoid centred on ``pose`` (a sphere: equal sizes); ``size`` its diameters, m."""

    pose: Pose
    size: Vec3
    color: Color


@dataclass(frozen=True)
class Cylinder:
    """A cylinder centred on ``pose``, axis along its z; ``size`` (diameter x, diameter y,
    height), m."""

    pose: Pose
    size: Vec3
    color: Color


@dataclass(frozen=True)
class Arrow:
    """An arrow from ``pose.position`` along the pose's +x, ``shaft_length + head_length`` m
    long in all."""

    pose: Pose
    shaft_length: float
    shaft_diameter: float
    head_length: float
    head_diameter: float
    color: Color


@dataclass(frozen=True)
class Polyline:
    """A line through ``points`` (K, 3) m in the entity's frame; ``closed`` joins the last to
    the first."""

    points: np.ndarray
    thickness: float
    color: Color
    closed: bool = False


@dataclass(frozen=True)
class Triangles:
    """Triangles, three consecutive rows of ``points`` (3T, 3) m each, in the entity's frame."""

    points: np.ndarray
    color: Color


@dataclass(frozen=True)
class Label:
    """Text at ``pose``, facing the camera, ``font_size`` m high."""

    pose: Pose
    text: str
    font_size: float
    color: Color


Shape = Box | Ball | Cylinder | Arrow | Polyline | Triangles | Label


@dataclass(frozen=True)
class Entity:
    """Shapes in one frame at one time, under one id (a later entity of the same id replaces
    it); ``t_ns`` simulated time, ns."""

    id: str
    frame_id: str
    t_ns: int
    shapes: tuple[Shape, ...]


# --- rotations -----------------------------------------------------------------------------------

def quaternion_of_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """The unit quaternion ``(x, y, z, w)`` of ZYX Euler angles (rad), as the odometry carries
    the attitude (``apf_msgs_py.conversions.quaternion_from_euler``, without the message)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def quaternion_product(a: Quat, b: Quat) -> Quat:
    """The Hamilton product ``a b`` (rotate by ``b``, then by ``a``)."""
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def quaternion_of_direction(direction: np.ndarray) -> Quat:
    """The shortest rotation that turns +x onto ``direction`` (3,), not zero."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / float(np.linalg.norm(d))
    w = 1.0 + float(d[0])
    if w < 1e-12:  # opposite to +x: half a turn about z
        return (0.0, 0.0, 1.0, 0.0)
    # q = (x cross d, 1 + x . d), normalised.
    q = np.array([0.0, -float(d[2]), float(d[1]), w])
    q /= float(np.linalg.norm(q))
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def rotate(q: Quat, v: np.ndarray) -> np.ndarray:
    """``v`` (3,) rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=np.float64)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _vec3(v: Sequence[float] | np.ndarray) -> Vec3:
    return float(v[0]), float(v[1]), float(v[2])


def arrow(start: np.ndarray, vector: np.ndarray, color: Color, shaft_diameter: float,
          head_diameter: float) -> Arrow | None:
    """An arrow from ``start`` to ``start + vector`` (m; a velocity in m/s is drawn as one
    second of travel), or None when ``vector`` is shorter than :data:`MIN_ARROW_M`."""
    length = float(np.linalg.norm(vector))
    if not math.isfinite(length) or length < MIN_ARROW_M:
        return None
    head = min(HEAD_FRACTION * length, MAX_HEAD_M)
    return Arrow(Pose(_vec3(start), quaternion_of_direction(vector)), length - head,
                 shaft_diameter, head, head_diameter, color)


# --- obstacles -----------------------------------------------------------------------------------

def clipped_z(z_min: float, z_max: float, z_low: float,
              z_high: float) -> tuple[float, float] | None:
    """``[z_min, z_max]`` cut to the display band ``[z_low, z_high]``; None if nothing is
    left."""
    a, b = max(z_min, z_low), min(z_max, z_high)
    return (a, b) if b > a else None


def _triangulated(polygon: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear clipping of a simple counter-clockwise polygon (K, 2): K - 2 index triples."""
    idx = list(range(len(polygon)))
    out: list[tuple[int, int, int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3 and guard < 4 * len(polygon) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            i, j, m = idx[k - 1], idx[k], idx[(k + 1) % n]
            a, b, c = polygon[i], polygon[j], polygon[m]
            if cross(a, b, c) <= 0.0:
                continue  # reflex or flat: not an ear
            inside = False
            for r in idx:
                if r in (i, j, m):
                    continue
                p = polygon[r]
                if cross(a, b, p) >= 0.0 and cross(b, c, p) >= 0.0 and cross(c, a, p) >= 0.0:
                    inside = True
                    break
            if not inside:
                out.append((i, j, m))
                del idx[k]
                break
        else:  # no ear (a degenerate polygon): fan the rest
            break
    out += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    return out


def prism_triangles(polygon: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """The closed surface of ``polygon`` (K, 2) m (counter-clockwise, simple) extruded over
    ``[z_min, z_max]``: walls, bottom and top, as (3T, 3) points (T = 2K + 2 (K - 2))."""
    poly = np.asarray(polygon, dtype=np.float64)
    k = len(poly)
    low = np.column_stack([poly, np.full(k, z_min)])
    high = np.column_stack([poly, np.full(k, z_max)])
    tris: list[np.ndarray] = []
    for i in range(k):
        j = (i + 1) % k
        tris += [low[i], low[j], high[j], low[i], high[j], high[i]]
    for a, b, c in _triangulated(poly):
        tris += [low[a], low[c], low[b], high[a], high[b], high[c]]
    return np.array(tris).reshape(-1, 3)


def obstacle_shape(obstacles: geo.ObstacleSet, i: int, z_low: float, z_high: float,
                   color: Color) -> Shape | None:
    """Obstacle ``i`` of ``obstacles`` as one shape in ``odom`` (z cut to the band), or None
    when it lies outside the band."""
    row = obstacles.rows[i]
    kind = int(row[geo.COL_KIND])
    centre = row[geo.COL_CX:geo.COL_CZ + 1]
    if kind == geo.KIND_SPHERE:
        r = float(row[geo.COL_RADIUS])
        if clipped_z(centre[2] - r, centre[2] + r, z_low, z_high) is None:
            return None
        d = max(2.0 * r, POINT_DIAMETER_M)
        return Ball(Pose(_vec3(centre)), (d, d, d), color)
    if kind == geo.KIND_BOX:
        half = row[geo.COL_HX:geo.COL_HZ + 1]
        if clipped_z(centre[2] - half[2], centre[2] + half[2], z_low, z_high) is None:
            return None
        return Box(Pose(_vec3(centre), quaternion_of_euler(0.0, 0.0, float(row[geo.COL_YAW]))),
                   _vec3(2.0 * half), color)
    band = clipped_z(float(row[geo.COL_ZMIN]), float(row[geo.COL_ZMAX]), z_low, z_high)
    if band is None:
        return None
    z_mid, height = 0.5 * (band[0] + band[1]), band[1] - band[0]
    if kind == geo.KIND_CYLINDER:
        d = max(2.0 * float(row[geo.COL_RADIUS]), POINT_DIAMETER_M)
        return Cylinder(Pose((float(centre[0]), float(centre[1]), z_mid)), (d, d, height), color)
    if kind == geo.KIND_PRISM:
        start, count = int(row[geo.COL_VSTART]), int(row[geo.COL_VCOUNT])
        return Triangles(prism_triangles(obstacles.vertices[start:start + count], *band), color)
    raise ValueError(f'obstacle {i}: unknown kind {kind}')


def obstacle_entities(obstacles: geo.ObstacleSet, t_ns: int, z_low: float, z_high: float,
                      frame_id: str) -> list[Entity]:
    """One entity per drawable obstacle, id ``obstacle/<index in the set>``; moving obstacles
    (a non-zero velocity column) in their own colour."""
    out = []
    for i in range(len(obstacles)):
        moving = bool(np.any(obstacles.rows[i, geo.COL_VX:geo.COL_VZ + 1] != 0.0))
        shape = obstacle_shape(obstacles, i, z_low, z_high,
                               MOVING_OBSTACLE_COLOR if moving else OBSTACLE_COLOR)
        if shape is not None:
            out.append(Entity(f'obstacle/{i}', frame_id, t_ns, (shape,)))
    return out


def footprint(obstacles: geo.ObstacleSet, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lowest x y, highest x y)`` (2,) m covering the obstacles' centres and prism vertices
    and ``points`` (K, 3) (vehicles, goals); ``(0, 0)`` twice if there is nothing."""
    xy = [obstacles.rows[:, geo.COL_CX:geo.COL_CY + 1], obstacles.vertices,
          np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, :2]]
    stacked = np.vstack([a.reshape(-1, 2) for a in xy])
    finite = stacked[np.all(np.isfinite(stacked), axis=1)]
    if not len(finite):
        return np.zeros(2), np.zeros(2)
    return finite.min(axis=0), finite.max(axis=0)


def ground_entity(low_xy: np.ndarray, high_xy: np.ndarray, ground_z: float, t_ns: int,
                  frame_id: str) -> Entity:
    """The ground plane: a slab whose top is ``ground_z``, :data:`GROUND_MARGIN_M` beyond the
    rectangle ``low_xy``..``high_xy`` on every side."""
    lo = np.asarray(low_xy, dtype=np.float64) - GROUND_MARGIN_M
    hi = np.asarray(high_xy, dtype=np.float64) + GROUND_MARGIN_M
    centre = (float(0.5 * (lo[0] + hi[0])), float(0.5 * (lo[1] + hi[1])),
              ground_z - 0.5 * GROUND_THICKNESS_M)
    size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), GROUND_THICKNESS_M)
    return Entity('ground', frame_id, t_ns, (Box(Pose(centre), size, GROUND_COLOR),))


# --- vehicles ------------------------------------------------------------------------------------

def vehicle_pose(state: np.ndarray) -> Pose:
    """The pose of a vehicle in ``odom`` from its core state (position, ZYX Euler angles)."""
    return Pose(_vec3(state[IX:IZ + 1]),
                quaternion_of_euler(float(state[IPHI]), float(state[ITHETA]), float(state[IPSI])))


def body_shapes(state: np.ndarray, arm_length_m: float, radius_m: float) -> tuple[Shape, ...]:
    """A vehicle drawn in ``odom`` at its state: two crossed arms of ``2 arm_length_m`` (the
    '+' layout, FLU), a heading arrow along the body's x (front), and the sphere of
    ``radius_m`` (the vehicle's radius: a clearance below it is a collision)."""
    pose = vehicle_pose(state)
    span = 2.0 * arm_length_m
    # The second arm: the body's orientation times a quarter turn about its z.
    across = quaternion_product(pose.orientation, quaternion_of_euler(0.0, 0.0, 0.5 * math.pi))
    heading = arrow(np.array(pose.position), rotate(pose.orientation, np.array([span, 0, 0])),
                    HEADING_COLOR, HEADING_SHAFT_M, HEADING_HEAD_M)
    shapes: list[Shape] = [
        Box(pose, (span, ARM_WIDTH_M, BODY_HEIGHT_M), BODY_COLOR),
        Box(Pose(pose.position, across), (span, ARM_WIDTH_M, BODY_HEIGHT_M), BODY_COLOR),
        Ball(Pose(pose.position), (2 * radius_m,) * 3, SAFETY_COLOR),
    ]
    if heading is not None:
        shapes.append(heading)
    return tuple(shapes)


def path_shape(positions: np.ndarray, color: Color = PATH_COLOR) -> Polyline | None:
    """The flown path through ``positions`` (K, 3) m, or None with fewer than two."""
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return Polyline(pts, PATH_THICKNESS_M, color) if len(pts) >= 2 else None


def speed_m_s(state: np.ndarray) -> float:
    """The vehicle's speed over ground and air alike, m/s (norm of the world velocity)."""
    return float(np.linalg.norm(state[IVX:IVZ + 1]))

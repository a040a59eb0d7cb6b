"""RViz-ready visualisation of a flight: the flown ``path`` and the ``planner_markers``.

Pure builders (message <- core data) and the small buffer that decimates the path; no node and no
clock here. Everything is in the world frame ``odom`` (ENU, m), so RViz or Foxglove with ``odom``
as fixed frame needs no TF tree.

``planner_markers`` (visualization_msgs/MarkerArray) starts with a DELETEALL, so obstacles that
went away disappear, then holds, by namespace:

- ``goal`` 0: SPHERE at the goal, diameter twice the goal tolerance (the sphere the vehicle has to
  rest in to reach it);
- ``influence`` i: closed LINE_STRIP around obstacle i at the vehicle's altitude, where the surface
  distance equals the influence radius ``r_O`` (outside it the obstacle does not act);
- ``attractive``, ``repulsive``, ``command`` 0: ARROW from the vehicle position ``p`` to
  ``p + v`` for each velocity term (m/s drawn as m: one second of travel at that velocity);
- ``state`` 0: TEXT_VIEW_FACING above the vehicle: flight state, method, distance, clearance;
- ``escape`` 0: LINE_STRIP of the ``robust`` method's escape path, while it follows one.

Without a goal the goal and the three arrows are left out (the DELETEALL removes old ones), and
so is an arrow shorter than :data:`MIN_ARROW_M` (RViz cannot orient it) and the ring of an
obstacle that the vehicle's altitude does not come within ``r_O`` of.

The planner node declares :class:`VizParams` as ``viz.*`` parameters with
:func:`declare_viz_params` and takes run-time changes through :func:`update_viz_params`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import Path
import numpy as np
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import names
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.runtime import ParameterNode, dataclass_update
from apf_planner.core.rings import influence_ring

# Line width of the influence rings and the path, m.
RING_LINE_WIDTH_M = 0.03
# Arrow shaft and head diameters, m.
ARROW_SHAFT_M = 0.05
ARROW_HEAD_M = 0.12
# Arrows shorter than this are left out, m.
MIN_ARROW_M = 1e-3
# Height of the state text and its offset above the vehicle, m.
TEXT_HEIGHT_M = 0.3
TEXT_OFFSET_M = 0.8

Color = tuple[float, float, float, float]
GOAL_COLOR: Color = (0.1, 0.8, 0.2, 0.8)
INFLUENCE_COLOR: Color = (0.6, 0.6, 0.6, 0.6)
ATTRACTIVE_COLOR: Color = (0.2, 0.4, 1.0, 1.0)
REPULSIVE_COLOR: Color = (1.0, 0.3, 0.2, 1.0)
COMMAND_COLOR: Color = (1.0, 0.9, 0.1, 1.0)
TEXT_COLOR: Color = (1.0, 1.0, 1.0, 1.0)

NS_GOAL = 'goal'
NS_INFLUENCE = 'influence'
NS_ATTRACTIVE = 'attractive'
NS_REPULSIVE = 'repulsive'
NS_COMMAND = 'command'
NS_STATE = 'state'
NS_ESCAPE = 'escape'
ESCAPE_COLOR: Color = (0.9, 0.2, 0.9, 1.0)


VIZ_PREFIX = 'viz'


@dataclass(frozen=True)
class VizParams:
    """What the planner publishes for RViz, and how often (each field a ``viz.*`` parameter of
    the planner node, declared here once)."""

    enabled: bool = param(
        True, description='publish path and planner_markers (RViz, fixed frame odom)')
    """Publish ``path`` and ``planner_markers`` at all."""
    rate_hz: float = param(10.0, 0.1, 100.0, 'rate of planner_markers on odometry time, Hz')
    """Rate of ``planner_markers`` on odometry (simulated) time, Hz; at most the planning rate."""
    path_rate_hz: float = param(2.0, 0.1, 100.0, 'rate of path on odometry time, Hz')
    """Rate of ``path``, Hz of odometry time. A path message's cost grows with its poses, so it
    goes out less often than the markers."""
    path_min_step_m: float = param(
        0.1, 0.0, 10.0, 'distance the vehicle moves before the path gets a new pose, m')
    """A pose joins the path when the vehicle has moved this far from the last one kept, m."""
    path_max_poses: int = param(
        500, 2, 100_000, 'poses the path keeps at most (the oldest go first)')
    """Poses the path keeps at most (the oldest go first)."""

    def __post_init__(self) -> None:
        check_declared(self, VIZ_PREFIX)


def declare_viz_params(node: ParameterNode, prefix: str = VIZ_PREFIX) -> VizParams:
    """Declare one ``viz.*`` parameter per field of :class:`VizParams` and return them.

    Raises:
        ParameterValueError: a declared value (params file, command line) is refused, with the
            reason.
    """
    return node.declare_params(VizParams, prefix)


def update_viz_params(current: VizParams, params: Iterable[Parameter],
                      prefix: str = VIZ_PREFIX) -> tuple[VizParams | None, str]:
    """Apply the ``viz.*`` parameters of one set request: ``(new, '')`` (``current`` when none
    is in it) or ``(None, reason)``."""
    return dataclass_update(current, prefix, params)


@dataclass(frozen=True)
class VelocityTerms:
    """The planner's velocity terms at the vehicle, m/s, world ENU, each (3,)."""

    attractive: np.ndarray
    repulsive: np.ndarray
    command: np.ndarray
    """The setpoint that was sent on ``cmd_vel`` (the saturated field; for ``robust`` also
    filtered for braking, or the escape path's)."""


# --- path ------------------------------------------------------------------------------------

class DecimatedPath:
    """The flown trajectory, decimated by distance and bounded in length.

    A pose is kept when it lies at least ``min_step_m`` from the last kept one (the first is
    always kept), so a hovering vehicle adds nothing; at most ``max_poses`` are kept, the oldest
    dropped first.
    """

    def __init__(self, min_step_m: float, max_poses: int) -> None:
        self.min_step_m = float(min_step_m)
        self._poses: deque[PoseStamped] = deque(maxlen=int(max_poses))
        self._last: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, stamp: Time, position: np.ndarray, orientation: Quaternion) -> bool:
        """Offer one odometry pose (position (3,) m in ``odom``); return whether it was kept."""
        p = np.asarray(position, dtype=np.float64)
        if self._last is not None and float(np.linalg.norm(p - self._last)) < self.min_step_m:
            return False
        pose = PoseStamped()
        pose.header.stamp = stamp
        pose.header.frame_id = names.WORLD_FRAME
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in p)
        pose.pose.orientation = Quaternion(x=orientation.x, y=orientation.y, z=orientation.z,
                                           w=orientation.w)
        self._poses.append(pose)
        self._last = p.copy()
        return True

    def positions(self) -> np.ndarray:
        """The kept positions (K, 3), m, oldest first."""
        return np.array([(q.pose.position.x, q.pose.position.y, q.pose.position.z)
                         for q in self._poses]).reshape(-1, 3)

    def message(self, stamp: Time) -> Path:
        """The nav_msgs/Path of the kept poses, in ``odom``."""
        msg = Path()
        msg.header.stamp = stamp
        msg.header.frame_id = names.WORLD_FRAME
        msg.poses = list(self._poses)
        return msg


# --- markers ---------------------------------------------------------------------------------

def _marker(kind: int, ns: str, marker_id: int, stamp: Time, color: Color) -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = names.WORLD_FRAME
    m.ns = ns
    m.id = marker_id
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = color
    return m


def _point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def arrow_marker(ns: str, start: np.ndarray, vector: np.ndarray, stamp: Time,
                 color: Color) -> Marker:
    """An ARROW from ``start`` (3,) m to ``start + vector`` (``vector`` (3,) in m/s drawn as m)."""
    m = _marker(Marker.ARROW, ns, 0, stamp, color)
    m.points = [_point(start), _point(np.asarray(start) + np.asarray(vector))]
    m.scale.x, m.scale.y, m.scale.z = ARROW_SHAFT_M, ARROW_HEAD_M, 0.0   # head length: default
    return m


def ring_marker(ns: str, marker_id: int, ring_xy: np.ndarray, z_m: float, stamp: Time,
                color: Color = INFLUENCE_COLOR) -> Marker:
    """A closed LINE_STRIP through the points (K, 2) m at height ``z_m``."""
    m = _marker(Marker.LINE_STRIP, ns, marker_id, stamp, color)
    m.scale.x = RING_LINE_WIDTH_M
    m.points = [Point(x=float(x), y=float(y), z=float(z_m)) for x, y in ring_xy]
    if m.points:
        m.points.append(m.points[0])
    return m


def state_text(state: str, method: str, distance_m: float, clearance_m: float) -> str:
    """The text shown above the vehicle."""
    lines = [f'{state} ({method})']
    if math.isfinite(distance_m):
        lines.append(f'{distance_m:.2f} m to goal')
    if math.isfinite(clearance_m):
        lines.append(f'clearance {clearance_m:.2f} m')
    return '\n'.join(lines)


def planner_markers(stamp: Time, position: np.ndarray, goal: np.ndarray | None,
                    obstacles: geo.ObstacleSet, influence_radius_m: float,
                    goal_tolerance_m: float, terms: VelocityTerms | None,
                    text: str, escape_path: np.ndarray | None = None,
                    vehicle: str = '') -> MarkerArray:
    """The ``planner_markers`` array (see the module docstring) at vehicle ``position`` (3,) m.

    ``goal`` (3,) m or None, ``terms`` None when there is no goal (no arrows then), radii m,
    ``escape_path`` (K, 3) m way points or None. ``vehicle`` (the node's namespace without
    slashes, ``uav1``; '' for a graph of one vehicle) prefixes every marker namespace
    (``uav1/goal``), so that a tool showing several vehicles' markers together tells them apart.
    """
    p = np.asarray(position, dtype=np.float64)
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = names.WORLD_FRAME
    clear.action = Marker.DELETEALL
    markers = [clear]
    if goal is not None:
        m = _marker(Marker.SPHERE, NS_GOAL, 0, stamp, GOAL_COLOR)
        m.pose.position = _point(goal)
        m.scale.x = m.scale.y = m.scale.z = 2.0 * goal_tolerance_m
        markers.append(m)
    for i in range(len(obstacles)):
        ring = influence_ring(obstacles, i, float(p[2]), influence_radius_m)
        if len(ring):
            markers.append(ring_marker(NS_INFLUENCE, i, ring, float(p[2]), stamp))
    if terms is not None:
        for ns, vector, color in ((NS_ATTRACTIVE, terms.attractive, ATTRACTIVE_COLOR),
                                  (NS_REPULSIVE, terms.repulsive, REPULSIVE_COLOR),
                                  (NS_COMMAND, terms.command, COMMAND_COLOR)):
            if float(np.linalg.norm(vector)) >= MIN_ARROW_M:
                markers.append(arrow_marker(ns, p, vector, stamp, color))
    if escape_path is not None and len(escape_path) >= 2:
        m = _marker(Marker.LINE_STRIP, NS_ESCAPE, 0, stamp, ESCAPE_COLOR)
        m.scale.x = 2.0 * RING_LINE_WIDTH_M
        m.points = [_point(q) for q in escape_path]
        markers.append(m)
    m = _marker(Marker.TEXT_VIEW_FACING, NS_STATE, 0, stamp, TEXT_COLOR)
    m.pose.position = _point(p + np.array([0.0, 0.0, TEXT_OFFSET_M]))
    m.scale.z = TEXT_HEIGHT_M
    m.text = text
    markers.append(m)
    if vehicle:
        for m in markers[1:]:
            m.ns = f'{vehicle}/{m.ns}'
        text_marker = markers[-1]
        text_marker.text = f'{vehicle} {text_marker.text}'
    return MarkerArray(markers=markers)

"""The world categories' builders: the obstacle shapes of the random worlds (scenario-file
entries: plain dicts of floats) and, per category, how a draft world (start, goal, obstacles,
extra tags) is drawn from a world's random stream (:func:`draw_world`). What the categories are
is described in :mod:`.worlds`; whether a draft is a valid world is :mod:`.world_rules`.
numpy only, no rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from apf_experiments.worlds.rules import WorldParams, clearance, geometry, occupied_cells
from apf_msgs_py.core.obstacles import ObstacleSet

BURIED_M = 2.0
"""m: how far below the ground (z = 0) obstacles that stand on it reach."""
PLACE_TOLERANCE_M = 1e-4
"""m: accuracy of placing an obstacle surface at a chosen distance from a point."""
PLACE_REACH_M = 30.0
"""m: farthest an obstacle is moved to put its surface at a chosen distance from a point."""
SHAPE_TRIES = 200
"""Obstacles drawn at most per world attempt before the attempt gives up filling its density."""


def as_floats(values: Any) -> list[float]:
    return [float(v) for v in values]


def _cylinder(xy: np.ndarray, radius: float, top: float | None) -> dict[str, Any]:
    """A pole, unbounded when ``top`` is None, else standing on the ground up to ``top``."""
    spec: dict[str, Any] = {'type': 'cylinder', 'center': as_floats(xy), 'radius': float(radius)}
    if top is not None:
        spec['z_min'] = -BURIED_M
        spec['z_max'] = float(top)
    return spec


def _sphere(centre: np.ndarray, radius: float) -> dict[str, Any]:
    return {'type': 'sphere', 'center': as_floats(centre), 'radius': float(radius)}


def _box(xy: np.ndarray, length: float, width: float, z_lo: float, z_hi: float,
         yaw: float) -> dict[str, Any]:
    """A box of footprint ``length`` (along yaw) x ``width`` m from ``z_lo`` to ``z_hi``."""
    return {'type': 'box', 'center': [float(xy[0]), float(xy[1]), 0.5 * (z_lo + z_hi)],
            'size': [float(length), float(width), float(z_hi - z_lo)], 'yaw': float(yaw)}


def _prism(local: np.ndarray, xy: np.ndarray, yaw: float, z_lo: float,
           z_hi: float) -> dict[str, Any]:
    """Polygon ``local`` (K, 2) m rotated by ``yaw`` and moved to ``xy``, from z_lo to z_hi."""
    c, s = math.cos(yaw), math.sin(yaw)
    world = local @ np.array([[c, s], [-s, c]]) + xy
    return {'type': 'prism', 'vertices': [as_floats(v) for v in world], 'z_min': float(z_lo),
            'z_max': float(z_hi)}


def _regular_polygon(count: int, radius: float, phase: float,
                     rng: np.random.Generator | None = None) -> np.ndarray:
    """A convex polygon (count, 2) m: ``count`` vertices on a circle, jittered when ``rng`` is
    given (by at most a fifth of the spacing: the vertex order and the circle's centre inside
    the polygon are kept)."""
    step = 2.0 * math.pi / count
    angles = phase + step * np.arange(count)
    if rng is not None:
        angles = angles + rng.uniform(-0.2, 0.2, count) * step
    return radius * np.column_stack([np.cos(angles), np.sin(angles)])


def _l_shape(arm_a: float, arm_b: float, thickness: float) -> np.ndarray:
    """An L polygon (6, 2) m, its corner near the origin."""
    t = thickness
    poly = np.array([[0.0, 0.0], [arm_a, 0.0], [arm_a, t], [t, t], [t, arm_b], [0.0, arm_b]])
    return poly - poly.mean(axis=0)


def _u_shape(width: float, depth: float, thickness: float) -> np.ndarray:
    """A U polygon (8, 2) m: inner width ``width`` across y, side walls ``depth`` long toward -x,
    back wall inner face at x = 0, open toward -x."""
    half, t = 0.5 * width, thickness
    return np.array([[-depth, -half - t], [t, -half - t], [t, half + t], [-depth, half + t],
                     [-depth, half], [0.0, half], [0.0, -half], [-depth, -half]])


def _shifted(spec: Mapping[str, Any], d: np.ndarray) -> dict[str, Any]:
    """``spec`` moved horizontally by ``d`` (2,) m."""
    out = dict(spec)
    if spec['type'] == 'prism':
        out['vertices'] = [[v[0] + float(d[0]), v[1] + float(d[1])] for v in spec['vertices']]
    else:
        centre = list(spec['center'])
        centre[0] += float(d[0])
        centre[1] += float(d[1])
        out['center'] = centre
    return out


def _mirrored(spec: Mapping[str, Any], origin: np.ndarray, u: np.ndarray) -> dict[str, Any]:
    """``spec`` reflected across the vertical plane through ``origin`` (2,) along ``u`` (2,)."""
    reflect = 2.0 * np.outer(u, u) - np.eye(2)

    def mirror(xy: Sequence[float]) -> list[float]:
        return as_floats(origin + reflect @ (np.asarray(xy[:2], dtype=np.float64) - origin))

    out = dict(spec)
    if spec['type'] == 'prism':
        out['vertices'] = [mirror(v) for v in spec['vertices']]
        return out
    centre = mirror(spec['center'])
    out['center'] = centre + list(spec['center'][2:])
    if spec['type'] == 'box':
        out['yaw'] = 2.0 * math.atan2(u[1], u[0]) - spec['yaw']
    return out


def _place(spec: Mapping[str, Any], anchor: np.ndarray, direction: np.ndarray,
           distance: float) -> dict[str, Any] | None:
    """``spec`` (built around ``anchor``) moved along ``direction`` (2,) until its surface is
    ``distance`` m from ``anchor`` (3,), by bisection; None if it never is."""
    def gap(t: float) -> float:
        return clearance(ObstacleSet.of([geometry(_shifted(spec, t * direction))]), anchor)

    lo, hi = 0.0, PLACE_REACH_M
    if gap(lo) >= distance or gap(hi) <= distance:
        return None
    while hi - lo > PLACE_TOLERANCE_M:
        mid = 0.5 * (lo + hi)
        if gap(mid) < distance:
            lo = mid
        else:
            hi = mid
    return _shifted(spec, hi * direction)


# --------------------------------------------------------------------------------------------
# Shapes
# --------------------------------------------------------------------------------------------


def _top(rng: np.random.Generator, lo: float, hi: float) -> float | None:
    """A pole's top: unbounded half of the time, else a cap in [lo, hi] m."""
    return None if rng.random() < 0.5 else float(rng.uniform(lo, hi))


def _random_shape(rng: np.random.Generator, xy: np.ndarray, params: WorldParams,
                  scale: float = 1.0) -> dict[str, Any]:
    """A clutter obstacle of random kind around ``xy`` (2,) m; ``scale`` multiplies its size."""
    kind = rng.choice(5, p=(0.3, 0.15, 0.3, 0.15, 0.1))
    height = params.height_m
    if kind == 0:
        return _cylinder(xy, scale * rng.uniform(0.25, 1.0), _top(rng, 1.5, height))
    if kind == 1:
        centre = np.array([xy[0], xy[1], rng.uniform(1.0, height - 1.0)])
        return _sphere(centre, scale * rng.uniform(0.4, 1.3))
    if kind == 2:
        length, width = scale * rng.uniform(0.4, 2.5, 2)
        yaw = rng.uniform(0.0, math.pi)
        if rng.random() < 0.2:  # a floating beam
            z_lo = rng.uniform(1.0, 3.5)
            return _box(xy, length, width, z_lo, z_lo + rng.uniform(0.4, 1.5), yaw)
        return _box(xy, length, width, -BURIED_M, rng.uniform(1.5, height), yaw)
    top = rng.uniform(1.5, height)
    if kind == 3:
        poly = _regular_polygon(int(rng.integers(3, 7)), scale * rng.uniform(0.5, 1.4),
                                rng.uniform(0.0, 2.0 * math.pi), rng)
        return _prism(poly, xy, 0.0, -BURIED_M, top)
    arm_a, arm_b = scale * rng.uniform(1.2, 3.0, 2)
    poly = _l_shape(arm_a, arm_b, scale * rng.uniform(0.3, 0.7))
    return _prism(poly, xy, rng.uniform(0.0, 2.0 * math.pi), -BURIED_M, top)


def _tall(rng: np.random.Generator, kind: str, xy: np.ndarray, z: float, size: float,
          yaw: float, params: WorldParams) -> dict[str, Any]:
    """A trap obstacle of ``kind`` ('cylinder', 'sphere', 'box', 'prism') of characteristic
    size ``size`` m around ``xy``, tall enough that the vehicle at its flight altitude meets it
    (a sphere is centred at ``z``)."""
    height = params.height_m
    if kind == 'cylinder':
        return _cylinder(xy, size, _top(rng, height - 1.0, height))
    if kind == 'sphere':
        return _sphere(np.array([xy[0], xy[1], z]), size)
    if kind == 'box':
        return _box(xy, rng.uniform(0.5, 1.5) * size, rng.uniform(1.0, 2.5) * size, -BURIED_M,
                    rng.uniform(height - 1.5, height), yaw)
    poly = _regular_polygon(int(rng.integers(3, 7)), size, rng.uniform(0.0, 2.0 * math.pi), rng)
    return _prism(poly, xy, 0.0, -BURIED_M, rng.uniform(height - 1.5, height))


# --------------------------------------------------------------------------------------------
# Worlds
# --------------------------------------------------------------------------------------------


@dataclass
class Draft:
    """A world being built: start, goal (3,) m, obstacle entries and extra tags."""

    start: np.ndarray
    goal: np.ndarray
    specs: list[dict[str, Any]]
    tags: dict[str, Any]

    @property
    def u(self) -> np.ndarray:
        """Horizontal unit vector from start to goal."""
        d = self.goal[:2] - self.start[:2]
        return d / np.linalg.norm(d)

    @property
    def n(self) -> np.ndarray:
        """Horizontal unit normal to the start-goal line (to its left)."""
        u = self.u
        return np.array([-u[1], u[0]])

    @property
    def heading(self) -> float:
        """Direction of the start-goal line, rad."""
        return math.atan2(self.u[1], self.u[0])

    @property
    def length(self) -> float:
        """Horizontal start-goal distance, m."""
        return float(np.linalg.norm(self.goal[:2] - self.start[:2]))

    def along(self, f: float) -> np.ndarray:
        """The point (3,) at fraction ``f`` of the start-goal segment."""
        return self.start + f * (self.goal - self.start)


def draw_start_goal(rng: np.random.Generator, params: WorldParams) -> Draft:
    edge = params.half_width_m - params.edge_margin_m
    while True:
        heading = rng.uniform(0.0, 2.0 * math.pi)
        length = rng.uniform(*params.line_length_m)
        mid = rng.uniform(-1.5, 1.5, 2)
        u = np.array([math.cos(heading), math.sin(heading)])
        a, b = mid - 0.5 * length * u, mid + 0.5 * length * u
        if np.all(np.abs(a) <= edge) and np.all(np.abs(b) <= edge):
            break
    z = rng.uniform(*params.z_range_m, 2)
    return Draft(np.array([a[0], a[1], z[0]]), np.array([b[0], b[1], z[1]]), [], {})


def fill_clutter(rng: np.random.Generator, draft: Draft, target: float, params: WorldParams,
          keep_out: Sequence[tuple[np.ndarray, float]] = (), mirror: bool = False) -> None:
    """Add clutter at uniform positions until the density reaches ``target``: each obstacle
    keeps the start and goal clearance rules and stays ``r`` m from every ``(point (3,), r)`` of
    ``keep_out``; with ``mirror`` each comes with its image across the start-goal plane."""
    occupied = occupied_cells(ObstacleSet.of([geometry(s) for s in draft.specs]), params)
    start_rule = (draft.start, params.start_clearance_m)
    goal_rule = (draft.goal, params.goal_clearance_m)
    rules = [start_rule, goal_rule, *keep_out]
    for _ in range(SHAPE_TRIES):
        if np.count_nonzero(occupied) >= target * occupied.size:
            return
        xy = rng.uniform(-params.half_width_m, params.half_width_m, 2)
        new = [_random_shape(rng, xy, params)]
        if mirror:
            new.append(_mirrored(new[0], draft.start[:2], draft.u))
        shapes = ObstacleSet.of([geometry(s) for s in new])
        if any(clearance(shapes, p) < r for p, r in rules):
            continue
        draft.specs.extend(new)
        occupied |= occupied_cells(shapes, params)


def _symmetric(rng: np.random.Generator, draft: Draft, params: WorldParams) -> None:
    """One obstacle centred on the start-goal line, the rest mirrored across its plane."""
    centre = draft.along(rng.uniform(0.35, 0.65))
    kind = str(rng.choice(['cylinder', 'sphere', 'box', 'prism', 'chevron']))
    yaw = draft.heading
    if kind == 'cylinder':
        spec = _cylinder(centre[:2], rng.uniform(0.4, 1.5), _top(rng, params.height_m - 1.0,
                                                                   params.height_m))
    elif kind == 'sphere':
        spec = _sphere(centre, rng.uniform(0.8, 1.8))
    elif kind == 'box':  # faces square to the line: symmetric about its plane
        spec = _box(centre[:2], rng.uniform(0.5, 2.0), rng.uniform(1.0, 3.5), -BURIED_M,
                    rng.uniform(params.height_m - 1.5, params.height_m), yaw)
    elif kind == 'prism':  # a regular polygon with a vertex or a face toward the start
        count = int(rng.integers(3, 7))
        phase = math.pi + (math.pi / count if rng.random() < 0.5 else 0.0)
        poly = _regular_polygon(count, rng.uniform(0.6, 1.6), phase)
        spec = _prism(poly, centre[:2], yaw, -BURIED_M,
                      rng.uniform(params.height_m - 1.5, params.height_m))
    else:  # a chevron (non-convex), its tip or its pocket toward the start
        half, depth, t = rng.uniform(0.8, 1.8), rng.uniform(0.5, 1.5), rng.uniform(0.3, 0.6)
        poly = np.array([[-depth, 0.0], [0.0, -half], [t, -half], [t - depth, 0.0], [t, half],
                         [0.0, half]])
        if rng.random() < 0.5:
            poly[:, 0] = -poly[:, 0]
        spec = _prism(poly - poly.mean(axis=0), centre[:2], yaw, -BURIED_M,
                      rng.uniform(params.height_m - 1.5, params.height_m))
    draft.specs.append(spec)
    draft.tags['trap'] = kind
    target = rng.uniform(*params.background_density)
    fill_clutter(rng, draft, target, params, keep_out=[(centre, 2.0)], mirror=True)


def _gap(rng: np.random.Generator, draft: Draft, params: WorldParams) -> None:
    """Two obstacles either side of a point of the start-goal line."""
    width = rng.uniform(0.6, 3.2)
    centre = draft.along(rng.uniform(0.35, 0.65))
    centre[:2] += draft.n * rng.uniform(-0.25, 0.25) * width
    kinds = ['cylinder', 'box', 'prism', 'sphere']
    first = str(rng.choice(kinds, p=(0.35, 0.3, 0.2, 0.15)))
    second = first if rng.random() < 0.7 else str(rng.choice(kinds, p=(0.35, 0.3, 0.2, 0.15)))
    for kind, side in ((first, 1.0), (second, -1.0)):
        size = rng.uniform(0.8, 1.6) if kind == 'sphere' else rng.uniform(0.4, 1.5)
        yaw = draft.heading + rng.uniform(-0.3, 0.3)
        spec = _tall(rng, kind, centre[:2], centre[2], size, yaw, params)
        placed = _place(spec, centre, side * draft.n, 0.5 * width)
        if placed is None:
            raise RedrawError
        draft.specs.append(placed)
    draft.tags['gap_m'] = float(width)
    target = rng.uniform(*params.background_density)
    fill_clutter(rng, draft, target, params, keep_out=[(centre, 2.5 + width)])


def _u_wall(rng: np.random.Generator, draft: Draft, params: WorldParams) -> None:
    """A U open toward the start with the goal behind its back wall."""
    width, depth = rng.uniform(2.0, 5.0), rng.uniform(1.5, 4.0)
    t = rng.uniform(0.25, 0.6)
    behind = rng.uniform(1.0, 3.0)
    yaw = draft.heading + rng.uniform(-0.2, 0.2)
    ax = np.array([math.cos(yaw), math.sin(yaw)])
    ay = np.array([-ax[1], ax[0]])
    origin = draft.goal[:2] - (t + behind) * ax + rng.uniform(-0.15, 0.15) * width * ay
    top = rng.uniform(params.height_m - 1.5, params.height_m + 0.5)
    half = 0.5 * width
    if rng.random() < 0.5:
        draft.specs.append(_box(origin + 0.5 * t * ax, t, width + 2.0 * t, -BURIED_M, top, yaw))
        for side in (1.0, -1.0):
            xy = origin - 0.5 * depth * ax + side * (half + 0.5 * t) * ay
            draft.specs.append(_box(xy, depth, t, -BURIED_M, top, yaw))
        draft.tags['trap'] = 'boxes'
    else:
        draft.specs.append(_prism(_u_shape(width, depth, t), origin, yaw, -BURIED_M, top))
        draft.tags['trap'] = 'prism'
    inside = np.array([*(origin - 0.5 * depth * ax), draft.goal[2]])
    target = rng.uniform(*params.background_density)
    fill_clutter(rng, draft, target, params, keep_out=[(inside, 1.5 + max(width, depth)),
                                                (draft.goal, 2.0)])


def _goal_near(rng: np.random.Generator, draft: Draft, params: WorldParams) -> None:
    """The goal 0.85-1.2 m from an obstacle surface (and sometimes a second one nearby)."""
    count = 1 if rng.random() < 0.7 else 2
    heading = rng.uniform(0.0, 2.0 * math.pi)
    for k in range(count):
        direction = heading + k * rng.uniform(0.6, 1.4) * math.pi
        d = np.array([math.cos(direction), math.sin(direction)])
        distance = rng.uniform(0.85, 1.2) if k == 0 else rng.uniform(0.85, 2.0)
        kind = rng.choice(4, p=(0.3, 0.3, 0.2, 0.2))
        if kind == 0:
            spec = _cylinder(draft.goal[:2], rng.uniform(0.3, 1.5),
                             _top(rng, draft.goal[2] + 1.0, params.height_m))
        elif kind == 1:
            spec = _box(draft.goal[:2], rng.uniform(0.6, 3.0), rng.uniform(0.6, 3.0), -BURIED_M,
                        rng.uniform(draft.goal[2] + 1.0, params.height_m),
                        rng.uniform(0.0, math.pi))
        elif kind == 2:
            z = draft.goal[2] + rng.uniform(-0.5, 0.5)
            spec = _sphere(np.array([draft.goal[0], draft.goal[1], z]), rng.uniform(0.5, 1.5))
        else:
            top = rng.uniform(draft.goal[2] + 1.0, params.height_m)
            if rng.random() < 0.5:
                poly = _regular_polygon(int(rng.integers(3, 7)), rng.uniform(0.5, 1.4),
                                        rng.uniform(0.0, 2.0 * math.pi), rng)
            else:
                arm_a, arm_b = rng.uniform(1.2, 3.0, 2)
                poly = _l_shape(arm_a, arm_b, rng.uniform(0.3, 0.7))
            spec = _prism(poly, draft.goal[:2], rng.uniform(0.0, 2.0 * math.pi), -BURIED_M, top)
        placed = _place(spec, draft.goal, d, distance)
        if placed is None:
            raise RedrawError
        draft.specs.append(placed)
    target = rng.uniform(*params.background_density)
    fill_clutter(rng, draft, target, params, keep_out=[(draft.goal, 2.5)])


def _crossing(rng: np.random.Generator, draft: Draft, params: WorldParams) -> None:
    """Obstacles at constant velocity that cross the start-goal line near where the vehicle
    could be at 3-8 s (it cruises at 1.2-2 m/s)."""
    count = int(rng.choice([1, 2, 3], p=(0.5, 0.3, 0.2)))
    target = rng.uniform(*params.background_density)
    fill_clutter(rng, draft, target, params)
    for _ in range(count):
        f = rng.uniform(0.3, 0.7)
        cross = draft.along(f)
        t_cross = float(np.clip(f * draft.length / rng.uniform(1.2, 2.0), 3.0, 8.0))
        speed = rng.uniform(0.3, 0.8)
        angle = draft.heading + rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 3, 2 * math.pi / 3)
        v = speed * np.array([math.cos(angle), math.sin(angle)])
        xy = cross[:2] - v * t_cross
        kind = rng.choice(4, p=(0.3, 0.3, 0.25, 0.15))
        if kind == 0:
            spec = _sphere(np.array([xy[0], xy[1], cross[2] + rng.uniform(-0.3, 0.3)]),
                           rng.uniform(0.5, 1.2))
        elif kind == 1:
            spec = _cylinder(xy, rng.uniform(0.3, 1.0), _top(rng, cross[2] + 1.0,
                                                             params.height_m))
        elif kind == 2:
            spec = _box(xy, rng.uniform(0.6, 2.0), rng.uniform(0.6, 2.0), -BURIED_M,
                        rng.uniform(cross[2] + 1.0, params.height_m), rng.uniform(0.0, math.pi))
        else:
            poly = _regular_polygon(int(rng.integers(4, 7)), rng.uniform(0.5, 1.2),
                                    rng.uniform(0.0, 2.0 * math.pi), rng)
            spec = _prism(poly, xy, 0.0, -BURIED_M, rng.uniform(cross[2] + 1.0, params.height_m))
        spec['velocity'] = [float(v[0]), float(v[1]), 0.0]
        draft.specs.append(spec)


def _clutter(rng: np.random.Generator, draft: Draft, params: WorldParams, attempt: int) -> None:
    """Mixed obstacles up to a target density (lowered a little after each rejected draw)."""
    target = rng.uniform(*params.clutter_density) * 0.97 ** attempt
    fill_clutter(rng, draft, target, params)


class RedrawError(Exception):
    """A draw that cannot be completed; the generator draws the world again."""


def draw_world(rng: np.random.Generator, category: str, params: WorldParams,
               attempt: int) -> Draft:
    """A draft world of ``category`` (attempt ``attempt`` of its world) from ``rng``.

    Raises:
        RedrawError: an obstacle of the draft could not be placed.
    """
    draft = draw_start_goal(rng, params)
    if category == 'clutter':
        _clutter(rng, draft, params, attempt)
    elif category == 'symmetric':
        _symmetric(rng, draft, params)
    elif category == 'gap':
        _gap(rng, draft, params)
    elif category == 'u_wall':
        _u_wall(rng, draft, params)
    elif category == 'goal_near':
        _goal_near(rng, draft, params)
    else:
        _crossing(rng, draft, params)
    return draft

"""Seeded random worlds for the benchmark: cluttered 3-D scenes of mixed shapes with traps.

:func:`random_world` builds world ``index`` of generator ``seed`` as a :class:`Scenario` with one
test (start, goal); :func:`random_suite` builds worlds ``0 .. count - 1``. World ``index`` draws
from its own stream, ``np.random.SeedSequence(seed, spawn_key=(index,))`` (the ``index``-th child
of ``SeedSequence(seed).spawn``), so it is the same whatever the count and on every machine.

The world is a ``2 half_width_m`` x ``2 half_width_m`` x ``height_m`` volume (ENU m, ground at z
= 0; by default 20 m x 20 m x 6 m) holding cylinders (unbounded poles and capped ones), spheres,
yawed boxes and prisms (convex polygons and L-shapes). Obstacles that stand on the ground reach
``BURIED_M`` below it, since the simulator has no ground a vehicle could otherwise slip under.
Start and goal fly at z in ``z_range_m``. Each world has one category (``CATEGORIES``):

- ``clutter``: random mixed obstacles up to a density drawn per world (the density sweep);
- ``symmetric``: start, one obstacle and goal collinear, the rest of the world mirrored across the
  vertical plane through start and goal (the saddle trap of the paper's Tables II, IV, VI);
- ``gap``: two obstacles with a gap on the start-goal line, passable or not (``gap_m`` tag: twice
  the gap centre's clearance);
- ``u_wall``: a U of three boxes or one U-shaped prism open toward the start, the goal behind it;
- ``goal_near``: the goal 0.85-1.2 m from an obstacle surface (GNRON);
- ``crossing``: one to three obstacles moving at constant velocity (0.3-0.8 m/s) across the
  start-goal line, timed to cross it near where the vehicle could be at 3-8 s.

Every category but ``clutter`` adds a little background clutter kept away from its trap.

A world is kept only if it is valid (:func:`world_problem`), else it is drawn again from the same
stream (rejection sampling, at most ``max_attempts`` times): start and goal far enough apart and
clear of every obstacle at t = 0 (the goal also during the whole time limit, so a moving obstacle
never sits on it), and a collision-free path for the vehicle around the static obstacles
(:func:`free_path`): the grid search of the robust method's escape planner
(:func:`apf_planner.core.grid.grid_path`) over the same search box, keeping
``robust_safety_radius_m + path_slack_m`` of clearance. A failure on a generated world is
therefore the planner's. The worlds are not tuned to any planner beyond that.

``Scenario.tags`` carries ``seed``, ``index``, ``category``, ``density`` (the fraction of the world
volume inside obstacles at t = 0, :func:`occupancy`) and ``moving``.

This module is part of the ``quad_sim`` core: numpy and numba only, it never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from apf_msgs_py.core.obstacles import (
    ObstacleSet,
    ObstacleSpec,
    box,
    cylinder,
    prism,
    sphere,
    surface_distances,
)
from apf_planner.core.grid import MAX_CELLS, clearance_grid, fit_resolution, grid_path
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import search_box
from quad_sim.core.scenario import Scenario, parse_scenario

CATEGORIES: tuple[str, ...] = ('clutter', 'symmetric', 'gap', 'u_wall', 'goal_near', 'crossing')
CATEGORY_WEIGHTS: tuple[float, ...] = (0.30, 0.14, 0.14, 0.14, 0.14, 0.14)
"""Probability of each category, in the order of ``CATEGORIES``."""

BURIED_M = 2.0
"""m: how far below the ground (z = 0) obstacles that stand on it reach."""
WORLD_METHOD = 'robust'
"""The method a generated scenario names (the runner's ``--method`` overrides it)."""
PLACE_TOLERANCE_M = 1e-4
"""m: accuracy of placing an obstacle surface at a chosen distance from a point."""
PLACE_REACH_M = 30.0
"""m: farthest an obstacle is moved to put its surface at a chosen distance from a point."""
GOAL_WATCH_STEP_S = 0.2
"""s: time step at which the goal's clearance from moving obstacles is checked."""
SHAPE_TRIES = 200
"""Obstacles drawn at most per world attempt before the attempt gives up filling its density."""


@dataclass(frozen=True)
class WorldParams:
    """The world volume, the validity rules and the ranges of the generator (SI units)."""

    half_width_m: float = 10.0
    """m: the world spans x, y in [-half_width_m, half_width_m]."""
    height_m: float = 6.0
    """m: the world spans z in [0, height_m] (the volume of the density)."""
    z_range_m: tuple[float, float] = (1.0, 4.0)
    """m: start and goal altitude range."""
    line_length_m: tuple[float, float] = (10.0, 18.0)
    """m: start-goal distance range drawn (horizontal)."""
    edge_margin_m: float = 0.5
    """m: start and goal keep at least this far inside the square."""
    min_start_goal_m: float = 8.0
    """m: validity rule: smallest start-goal distance."""
    start_clearance_m: float = 1.0
    """m: validity rule: smallest start clearance (every obstacle at t = 0)."""
    goal_clearance_m: float = 0.8
    """m: validity rule: smallest goal clearance (every obstacle, over the time limit)."""
    path_slack_m: float = 0.15
    """m: the free path keeps ``robust_safety_radius_m`` plus this (the robust planner's own
    grid, with another origin, then finds a path too)."""
    path_cell_m: float = 0.25
    """m: cell size of the free-path grid (coarsened like the planner's for huge boxes)."""
    density_cell_m: float = 0.25
    """m: cell size of the occupancy grid behind the density figure."""
    clutter_density: tuple[float, float] = (0.01, 0.16)
    """Range of the target density of a clutter world (fraction of the world volume)."""
    background_density: tuple[float, float] = (0.0, 0.04)
    """Range of the target density of the background clutter of the trap categories."""
    time_limit_s: float = 60.0
    """s: time limit of each world's test (docs/design.md §6)."""
    max_attempts: int = 60
    """Draws of a world before the generator gives up (RuntimeError)."""

    def __post_init__(self) -> None:
        for name in ('half_width_m', 'height_m', 'min_start_goal_m', 'path_cell_m',
                     'density_cell_m', 'time_limit_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'WorldParams {name} must be finite and > 0, got {value!r}')
        if self.max_attempts < 1:
            raise ValueError(f'WorldParams max_attempts must be >= 1, got {self.max_attempts!r}')


# --------------------------------------------------------------------------------------------
# Validity
# --------------------------------------------------------------------------------------------


def escape_search_box(apf: ApfParams, start: np.ndarray,
                      goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` (3,) m: the box the robust method's escape planner first searches when it is
    stuck at ``start`` (:func:`apf_planner.core.robust.search_box` with the vehicle at the
    flight's start): the bounds of start and goal grown by ``robust_grid_margin_m``
    horizontally and half of it vertically, no lower than ``robust_min_altitude_m`` (or the
    lower of the two points)."""
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    lo, hi = search_box(apf.as_array(), start, goal, start, apf.robust_grid_margin_m)
    return lo, hi


def free_path(obstacles: ObstacleSet, start: np.ndarray, goal: np.ndarray,
              apf: ApfParams | None = None, params: WorldParams | None = None) -> np.ndarray:
    """A collision-free path (K, 3) m from ``start`` to ``goal`` among ``obstacles`` as they are
    (pass the static ones), or (0, 3) when there is none: A* over the clearance grid of the
    escape search box, keeping ``robust_safety_radius_m + path_slack_m`` (``grid_path`` lowers
    that to the start's or goal's own clearance when one is closer)."""
    apf = apf or ApfParams()
    params = params or WorldParams()
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    lo, hi = escape_search_box(apf, start, goal)
    res, shape = fit_resolution(lo, hi, params.path_cell_m, MAX_CELLS)
    hard = apf.robust_safety_radius_m + params.path_slack_m
    way: np.ndarray = grid_path(obstacles.rows, obstacles.vertices, start, goal, lo, res, shape,
                                hard, hard, 0.0)
    return way


def clearance(obstacles: ObstacleSet, p: np.ndarray) -> float:
    """Smallest surface distance (m) from ``p`` (3,) to the obstacles; +inf if there are none."""
    if len(obstacles) == 0:
        return math.inf
    dist, _ = surface_distances(obstacles.rows, obstacles.vertices, np.asarray(p, np.float64))
    return float(dist.min())


def world_problem(specs: Sequence[Mapping[str, Any]], start: np.ndarray, goal: np.ndarray,
                  apf: ApfParams | None = None, params: WorldParams | None = None) -> str | None:
    """Why obstacles ``specs`` (scenario-file entries) with ``start``/``goal`` (3,) m do not make
    a valid world, or None when they do (the rules of the module docstring)."""
    apf = apf or ApfParams()
    params = params or WorldParams()
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    distance = float(np.linalg.norm(goal - start))
    if distance < params.min_start_goal_m:
        return f'start-goal distance {distance:.2f} m < {params.min_start_goal_m:g} m'
    shapes = [geometry(s) for s in specs]
    moving = [_is_moving(s) for s in specs]
    everything = ObstacleSet.of(shapes)
    c_start = clearance(everything, start)
    if c_start < params.start_clearance_m:
        return f'start clearance {c_start:.2f} m < {params.start_clearance_m:g} m'
    c_goal = clearance(everything, goal)
    if c_goal < params.goal_clearance_m:
        return f'goal clearance {c_goal:.2f} m < {params.goal_clearance_m:g} m'
    if any(moving):
        movers = ObstacleSet.of([g for g, m in zip(shapes, moving, strict=True) if m])
        steps = int(math.ceil(params.time_limit_s / GOAL_WATCH_STEP_S))
        c_goal = min(clearance(movers.moved(k * GOAL_WATCH_STEP_S), goal)
                     for k in range(1, steps + 1))
        if c_goal < params.goal_clearance_m:
            return (f'a moving obstacle comes {c_goal:.2f} m from the goal '
                    f'(< {params.goal_clearance_m:g} m)')
    static = ObstacleSet.of([g for g, m in zip(shapes, moving, strict=True) if not m])
    if len(free_path(static, start, goal, apf, params)) < 2:
        return 'no collision-free path around the static obstacles'
    return None


def occupancy(obstacles: ObstacleSet, params: WorldParams | None = None) -> float:
    """The fraction of the world volume inside obstacles (cell centres of a ``density_cell_m``
    grid over the world volume)."""
    return float(np.mean(_occupied(obstacles, params or WorldParams())))


def _occupied(obstacles: ObstacleSet, params: WorldParams) -> np.ndarray:
    res = params.density_cell_m
    n_xy = max(1, round(2.0 * params.half_width_m / res))
    n_z = max(1, round(params.height_m / res))
    origin = np.array([-params.half_width_m, -params.half_width_m, 0.0])
    shape = np.array([n_xy, n_xy, n_z], dtype=np.int64)
    if len(obstacles) == 0:
        return np.zeros((n_xy, n_xy, n_z), dtype=bool)
    grid = clearance_grid(obstacles.rows, obstacles.vertices, origin, res, shape, 1e-9)
    return np.asarray(grid < 0.0)


# --------------------------------------------------------------------------------------------
# Obstacle entries (scenario-file form: plain dicts, lists of floats)
# --------------------------------------------------------------------------------------------


def geometry(spec: Mapping[str, Any]) -> ObstacleSpec:
    """The validated geometry of one scenario-file obstacle entry (z bounds and velocity
    optional as in the file)."""
    kind = spec['type']
    velocity = spec.get('velocity', (0.0, 0.0, 0.0))
    if kind == 'cylinder':
        return cylinder(spec['center'], spec['radius'], spec.get('z_min', -math.inf),
                        spec.get('z_max', math.inf), velocity=velocity)
    if kind == 'sphere':
        return sphere(spec['center'], spec['radius'], velocity=velocity)
    if kind == 'box':
        return box(spec['center'], spec['size'], spec.get('yaw', 0.0), velocity=velocity)
    return prism(spec['vertices'], spec['z_min'], spec['z_max'], velocity=velocity)


def _is_moving(spec: Mapping[str, Any]) -> bool:
    return any(v != 0.0 for v in spec.get('velocity', (0.0, 0.0, 0.0)))


def _floats(values: Any) -> list[float]:
    return [float(v) for v in values]


def _cylinder(xy: np.ndarray, radius: float, top: float | None) -> dict[str, Any]:
    """A pole, unbounded when ``top`` is None, else standing on the ground up to ``top``."""
    spec: dict[str, Any] = {'type': 'cylinder', 'center': _floats(xy), 'radius': float(radius)}
    if top is not None:
        spec['z_min'] = -BURIED_M
        spec['z_max'] = float(top)
    return spec


def _sphere(centre: np.ndarray, radius: float) -> dict[str, Any]:
    return {'type': 'sphere', 'center': _floats(centre), 'radius': float(radius)}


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
    return {'type': 'prism', 'vertices': [_floats(v) for v in world], 'z_min': float(z_lo),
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
        return _floats(origin + reflect @ (np.asarray(xy[:2], dtype=np.float64) - origin))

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
class _Draft:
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


def _start_goal(rng: np.random.Generator, params: WorldParams) -> _Draft:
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
    return _Draft(np.array([a[0], a[1], z[0]]), np.array([b[0], b[1], z[1]]), [], {})


def _fill(rng: np.random.Generator, draft: _Draft, target: float, params: WorldParams,
          keep_out: Sequence[tuple[np.ndarray, float]] = (), mirror: bool = False) -> None:
    """Add clutter at uniform positions until the density reaches ``target``: each obstacle
    keeps the start and goal clearance rules and stays ``r`` m from every ``(point (3,), r)`` of
    ``keep_out``; with ``mirror`` each comes with its image across the start-goal plane."""
    occupied = _occupied(ObstacleSet.of([geometry(s) for s in draft.specs]), params)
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
        occupied |= _occupied(shapes, params)


def _symmetric(rng: np.random.Generator, draft: _Draft, params: WorldParams) -> None:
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
    _fill(rng, draft, target, params, keep_out=[(centre, 2.0)], mirror=True)


def _gap(rng: np.random.Generator, draft: _Draft, params: WorldParams) -> None:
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
            raise _RedrawError
        draft.specs.append(placed)
    draft.tags['gap_m'] = float(width)
    target = rng.uniform(*params.background_density)
    _fill(rng, draft, target, params, keep_out=[(centre, 2.5 + width)])


def _u_wall(rng: np.random.Generator, draft: _Draft, params: WorldParams) -> None:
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
    _fill(rng, draft, target, params, keep_out=[(inside, 1.5 + max(width, depth)),
                                                (draft.goal, 2.0)])


def _goal_near(rng: np.random.Generator, draft: _Draft, params: WorldParams) -> None:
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
            raise _RedrawError
        draft.specs.append(placed)
    target = rng.uniform(*params.background_density)
    _fill(rng, draft, target, params, keep_out=[(draft.goal, 2.5)])


def _crossing(rng: np.random.Generator, draft: _Draft, params: WorldParams) -> None:
    """Obstacles at constant velocity that cross the start-goal line near where the vehicle
    could be at 3-8 s (it cruises at 1.2-2 m/s)."""
    count = int(rng.choice([1, 2, 3], p=(0.5, 0.3, 0.2)))
    target = rng.uniform(*params.background_density)
    _fill(rng, draft, target, params)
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


def _clutter(rng: np.random.Generator, draft: _Draft, params: WorldParams, attempt: int) -> None:
    """Mixed obstacles up to a target density (lowered a little after each rejected draw)."""
    target = rng.uniform(*params.clutter_density) * 0.97 ** attempt
    _fill(rng, draft, target, params)


class _RedrawError(Exception):
    """A draw that cannot be completed; the generator draws the world again."""


def _draw(rng: np.random.Generator, category: str, params: WorldParams, attempt: int) -> _Draft:
    draft = _start_goal(rng, params)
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


def world_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of world ``index`` of ``seed`` (both >= 0)."""
    for name, value in (('seed', seed), ('index', index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{name} must be an integer >= 0, got {value!r}')
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def random_world(seed: int, index: int, params: WorldParams | None = None,
                 apf: ApfParams | None = None) -> Scenario:
    """World ``index`` of generator ``seed``: a valid scenario with one test (id 1).

    Raises:
        ValueError: a negative or non-integer seed or index.
        RuntimeError: no valid world in ``params.max_attempts`` draws (does not happen with the
            default parameters; the message names the world and the last reason).
    """
    params = params or WorldParams()
    apf = apf or ApfParams()
    rng = world_rng(seed, index)
    category = CATEGORIES[int(rng.choice(len(CATEGORIES), p=CATEGORY_WEIGHTS))]
    reason = ''
    for attempt in range(params.max_attempts):
        try:
            draft = _draw(rng, category, params, attempt)
        except _RedrawError:
            reason = 'an obstacle could not be placed'
            continue
        problem = world_problem(draft.specs, draft.start, draft.goal, apf, params)
        if problem is None:
            return _scenario(seed, index, category, draft, params, attempt)
        reason = problem
    raise RuntimeError(f'random world {index} of seed {seed} ({category}): no valid world in '
                       f'{params.max_attempts} draws (last: {reason})')


def random_suite(seed: int, count: int, params: WorldParams | None = None,
                 apf: ApfParams | None = None) -> list[Scenario]:
    """Worlds ``0 .. count - 1`` of generator ``seed``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f'count must be an integer >= 0, got {count!r}')
    return [random_world(seed, k, params, apf) for k in range(int(count))]


def world_name(seed: int, index: int) -> str:
    """The scenario name of world ``index`` of ``seed``: ``random_<seed>_<index>``."""
    return f'random_{seed}_{index:04d}'


def _scenario(seed: int, index: int, category: str, draft: _Draft, params: WorldParams,
              attempt: int) -> Scenario:
    obstacles = ObstacleSet.of([geometry(s) for s in draft.specs])
    density = occupancy(obstacles, params)
    moving = sum(_is_moving(s) for s in draft.specs)
    tags: dict[str, Any] = {'generator': 'random', 'seed': int(seed), 'index': int(index),
                            'category': category, 'density': round(density, 5),
                            'moving': moving > 0}
    tags.update(draft.tags)
    kinds = ', '.join(f'{sum(s["type"] == k for s in draft.specs)} {k}'
                      for k in ('cylinder', 'sphere', 'box', 'prism')
                      if any(s['type'] == k for s in draft.specs))
    doc = {
        'name': world_name(seed, index),
        'description': (f'random world {index} of seed {seed}: {category}, '
                        f'{len(draft.specs)} obstacles ({kinds or "none"}; {moving} moving), '
                        f'density {100.0 * density:.1f} %, draw {attempt + 1}'),
        'altitude_m': float(draft.start[2]),
        'method': WORLD_METHOD,
        'time_limit_s': params.time_limit_s,
        'obstacles': draft.specs,
        'tests': [{'id': 1, 'start': _floats(draft.start), 'goal': _floats(draft.goal)}],
        'tags': tags,
    }
    return parse_scenario(doc, source=f'random world {index} of seed {seed}')

"""What makes a random world valid: the world volume and the generator's ranges
(:class:`WorldParams`), the validity rules (:func:`world_problem`, with the free-path check
:func:`free_path` over the robust method's escape search box), the density figure
(:func:`occupancy`) and the scenario-file obstacle entries' geometry (:func:`geometry`).

The categories that draw worlds are in :mod:`.world_categories`; the seeded generator that
draws, checks and redraws them is :mod:`.worlds`. numpy and numba only, no rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import heapq
import math
from typing import Any

import numba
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
from apf_planner.core.grid import (
    MAX_CELLS,
    RELAX_RADIUS_M,
    clearance_grid,
    fit_resolution,
    grid_path,
)
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import search_box

GOAL_WATCH_STEP_S = 0.2
"""s: time step at which the goal's clearance from moving obstacles is checked."""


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


def path_exists(obstacles: ObstacleSet, start: np.ndarray, goal: np.ndarray,
                apf: ApfParams | None = None, params: WorldParams | None = None) -> bool:
    """Whether :func:`free_path` finds a path (``len(free_path(...)) >= 2``), decided without
    building it: the same clearance grid (``clearance_grid`` over the same box, cells and cap),
    the same cells of start and goal and the same rule for which step from cell to cell is
    allowed as the A* of ``grid_path``; a greedy best-first search over those steps (toward the
    goal, every reachable cell at most once) reaches the goal exactly when A* does, since both
    explore until the goal or every reachable cell is taken. ``grid_path``'s line-of-sight
    shortening never removes start or goal, so a path found has at least two points. About
    eight times cheaper than ``free_path``: this is what the world generator checks."""
    apf = apf or ApfParams()
    params = params or WorldParams()
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    lo, hi = escape_search_box(apf, start, goal)
    res, shape = fit_resolution(lo, hi, params.path_cell_m, MAX_CELLS)
    hard = apf.robust_safety_radius_m + params.path_slack_m
    grid = clearance_grid(obstacles.rows, obstacles.vertices, lo, res, shape, hard)
    return bool(_reachable(grid, _cell(start, lo, res, shape), _cell(goal, lo, res, shape),
                           hard, int(math.ceil(RELAX_RADIUS_M / res))))


@numba.njit(cache=True)
def _cell(p, origin, res, shape):
    """The grid cell (3,) int64 of ``p``, clipped into the grid (``grid._cell_of``)."""
    out = np.empty(3, dtype=np.int64)
    for k in range(3):
        c = int(math.floor((p[k] - origin[k]) / res))
        out[k] = min(max(c, 0), shape[k] - 1)
    return out


@numba.njit(cache=True)
def _reachable(grid, start, goal, hard_m, relax_cells):
    """Whether cell ``goal`` is reachable from cell ``start`` by the steps the A* of
    ``apf_planner.core.grid`` allows (26-connected; a cell below ``hard_m`` only as the goal,
    within ``relax_cells`` of the start when it keeps at least the start's relaxed limit and
    no less than the cell the step comes from, or within ``relax_cells`` of the goal when it
    keeps the goal's relaxed limit)."""
    nx, ny, nz = grid.shape
    relax_start = min(hard_m, grid[start[0], start[1], start[2]]) - 1e-9
    relax_goal = min(hard_m, grid[goal[0], goal[1], goal[2]]) - 1e-9
    seen = np.zeros(nx * ny * nz, dtype=np.bool_)
    s = (start[0] * ny + start[1]) * nz + start[2]
    g = (goal[0] * ny + goal[1]) * nz + goal[2]
    seen[s] = True
    heap = [(0.0, s)]
    while len(heap) > 0:
        _, cur = heapq.heappop(heap)
        if cur == g:
            return True
        ci = cur // (ny * nz)
        cj = (cur // nz) % ny
        ck = cur % nz
        for di in range(-1, 2):
            a = ci + di
            if a < 0 or a >= nx:
                continue
            for dj in range(-1, 2):
                b = cj + dj
                if b < 0 or b >= ny:
                    continue
                for dk in range(-1, 2):
                    c = ck + dk
                    if c < 0 or c >= nz or (di == 0 and dj == 0 and dk == 0):
                        continue
                    nxt = (a * ny + b) * nz + c
                    if seen[nxt]:
                        continue
                    clear = grid[a, b, c]
                    if clear < hard_m and nxt != g:
                        near_s = max(abs(a - start[0]), abs(b - start[1]),
                                     abs(c - start[2])) <= relax_cells
                        near_g = max(abs(a - goal[0]), abs(b - goal[1]),
                                     abs(c - goal[2])) <= relax_cells
                        climbing = near_s and clear >= max(relax_start, grid[ci, cj, ck])
                        if not (climbing or (near_g and clear >= relax_goal)):
                            continue
                    seen[nxt] = True
                    h = math.sqrt((a - goal[0]) ** 2 + (b - goal[1]) ** 2 + (c - goal[2]) ** 2)
                    heapq.heappush(heap, (h, nxt))
    return False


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
    moving = [is_moving(s) for s in specs]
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
    if not path_exists(static, start, goal, apf, params):
        return 'no collision-free path around the static obstacles'
    return None


def occupancy(obstacles: ObstacleSet, params: WorldParams | None = None) -> float:
    """The fraction of the world volume inside obstacles (cell centres of a ``density_cell_m``
    grid over the world volume)."""
    return float(np.mean(occupied_cells(obstacles, params or WorldParams())))


def occupied_cells(obstacles: ObstacleSet, params: WorldParams) -> np.ndarray:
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


def is_moving(spec: Mapping[str, Any]) -> bool:
    return any(v != 0.0 for v in spec.get('velocity', (0.0, 0.0, 0.0)))

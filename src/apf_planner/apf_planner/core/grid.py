"""Grid search over inflated obstacles: the escape planner of the ``robust`` method and the
free-path check of the random world generator.

The world inside a search box is sampled on a regular 3-D grid of cell size ``res`` (m). Each cell
holds the clearance of its centre (signed distance to the nearest obstacle surface, m), capped at
``cap``: only cells inside an obstacle's axis-aligned bounding box grown by ``cap`` are evaluated,
so the cost grows with the obstacles' volume, not with the box.

:func:`grid_path` runs A* over the 26-connected cells from a start to a goal:

- a cell whose clearance is below ``hard_m`` is blocked, except within ``RELAX_RADIUS_M`` of the
  start, where a step may keep less if it loses no clearance (a vehicle near a surface climbs out
  of the tight spot, and is not sent on through a gap narrower than the limit), and within
  ``RELAX_RADIUS_M`` of the goal, where the limit drops to the goal's own clearance (a goal near an
  obstacle stays reachable);
- a step into a cell of clearance ``c`` costs its length times ``1 + weight * max(0, soft_m - c) /
  soft_m``, so among the free paths the search prefers those that keep away from surfaces;
- the heuristic is the straight-line distance, admissible since every cost factor is >= 1.

The path is then shortened by line of sight (a shortcut is taken only where every sample along
it keeps, by exact distance, at least the clearance the A* path had there, or ``soft_m``), which
removes the grid's staircase. Everything is deterministic: the same world gives the same path on
every run.
"""

from __future__ import annotations

import heapq
import math

import numba
import numpy as np

from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HX,
    COL_HY,
    COL_HZ,
    COL_KIND,
    COL_RADIUS,
    COL_VCOUNT,
    COL_VSTART,
    COL_YAW,
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_SPHERE,
    min_clearance,
    obstacle_distance,
)

RELAX_RADIUS_M = 1.5
"""Within this distance (m) of the start or the goal a path may keep less than ``hard_m``, down to
that point's own clearance (see the module docstring)."""
MAX_CELLS = 1_500_000
"""Largest grid searched; :func:`fit_resolution` coarsens the cell size to stay under it."""


@numba.njit(cache=True)
def obstacle_aabb(rows, vertices, i):
    """Axis-aligned bounds of obstacle ``i``: ``(xlo, ylo, zlo, xhi, yhi, zhi)`` (m; z may be
    infinite for unbounded cylinders and prisms)."""
    kind = int(rows[i, COL_KIND])
    cx = rows[i, COL_CX]
    cy = rows[i, COL_CY]
    cz = rows[i, COL_CZ]
    if kind == KIND_SPHERE:
        r = rows[i, COL_RADIUS]
        return cx - r, cy - r, cz - r, cx + r, cy + r, cz + r
    if kind == KIND_CYLINDER:
        r = rows[i, COL_RADIUS]
        return cx - r, cy - r, rows[i, COL_ZMIN], cx + r, cy + r, rows[i, COL_ZMAX]
    if kind == KIND_BOX:
        c = abs(math.cos(rows[i, COL_YAW]))
        s = abs(math.sin(rows[i, COL_YAW]))
        ex = c * rows[i, COL_HX] + s * rows[i, COL_HY]
        ey = s * rows[i, COL_HX] + c * rows[i, COL_HY]
        ez = rows[i, COL_HZ]
        return cx - ex, cy - ey, cz - ez, cx + ex, cy + ey, cz + ez
    start = int(rows[i, COL_VSTART])
    count = int(rows[i, COL_VCOUNT])
    xlo = math.inf
    ylo = math.inf
    xhi = -math.inf
    yhi = -math.inf
    for k in range(start, start + count):
        xlo = min(xlo, vertices[k, 0])
        xhi = max(xhi, vertices[k, 0])
        ylo = min(ylo, vertices[k, 1])
        yhi = max(yhi, vertices[k, 1])
    return xlo, ylo, rows[i, COL_ZMIN], xhi, yhi, rows[i, COL_ZMAX]


@numba.njit(cache=True)
def _index_range(lo_world, hi_world, origin, res, n):
    """Cells whose centres lie in [lo_world, hi_world], clipped to [0, n)."""
    if hi_world < origin or lo_world > origin + n * res:
        return 0, 0
    a = 0 if lo_world == -math.inf else int(math.floor((lo_world - origin) / res - 0.5)) + 1
    b = n if hi_world == math.inf else int(math.floor((hi_world - origin) / res - 0.5)) + 1
    return max(a, 0), min(b, n)


@numba.njit(cache=True)
def clearance_grid(rows, vertices, origin, res, shape, cap):
    """Clearance (m) of each cell centre ``origin + (i + 1/2) res``, capped at ``cap``:
    float64 array of ``shape`` (nx, ny, nz)."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    grid = np.full((nx, ny, nz), cap)
    for i in range(rows.shape[0]):
        xlo, ylo, zlo, xhi, yhi, zhi = obstacle_aabb(rows, vertices, i)
        ia, ib = _index_range(xlo - cap, xhi + cap, origin[0], res, nx)
        ja, jb = _index_range(ylo - cap, yhi + cap, origin[1], res, ny)
        ka, kb = _index_range(zlo - cap, zhi + cap, origin[2], res, nz)
        for a in range(ia, ib):
            x = origin[0] + (a + 0.5) * res
            for b in range(ja, jb):
                y = origin[1] + (b + 0.5) * res
                for c in range(ka, kb):
                    z = origin[2] + (c + 0.5) * res
                    d, _, _, _ = obstacle_distance(rows, vertices, i, x, y, z)
                    if d < grid[a, b, c]:
                        grid[a, b, c] = d
    return grid


@numba.njit(cache=True)
def _cell_of(p, origin, res, shape):
    out = np.empty(3, dtype=np.int64)
    for k in range(3):
        c = int(math.floor((p[k] - origin[k]) / res))
        out[k] = min(max(c, 0), shape[k] - 1)
    return out


@numba.njit(cache=True)
def _astar(grid, start, goal, hard_m, soft_m, weight, relax_start, relax_goal,
           relax_cells):
    """Cell path (K, 3) int64 from ``start`` to ``goal`` cells; (0, 3) if none. A cell below
    ``hard_m`` is passable within ``relax_cells`` of the start if its clearance is at least
    ``relax_start`` and no less than the cell the step comes from, and within ``relax_cells`` of
    the goal if its clearance is at least ``relax_goal``."""
    nx, ny, nz = grid.shape
    n = nx * ny * nz
    cost = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    s = (start[0] * ny + start[1]) * nz + start[2]
    g = (goal[0] * ny + goal[1]) * nz + goal[2]
    cost[s] = 0.0
    heap = [(0.0, s)]
    found = False
    while len(heap) > 0:
        _, cur = heapq.heappop(heap)
        if closed[cur]:
            continue
        if cur == g:
            found = True
            break
        closed[cur] = True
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
                    if closed[nxt]:
                        continue
                    clear = grid[a, b, c]
                    if clear < hard_m and nxt != g:
                        near_s = max(abs(a - start[0]), abs(b - start[1]),
                                     abs(c - start[2])) <= relax_cells
                        near_g = max(abs(a - goal[0]), abs(b - goal[1]),
                                     abs(c - goal[2])) <= relax_cells
                        # Near the start only a step that does not lose clearance: climbing out
                        # of a tight spot, never through a gap narrower than the limit.
                        climbing = near_s and clear >= max(relax_start, grid[ci, cj, ck])
                        if not (climbing or (near_g and clear >= relax_goal)):
                            continue
                    step = math.sqrt(di * di + dj * dj + dk * dk)
                    factor = 1.0
                    if clear < soft_m:
                        factor += weight * (soft_m - clear) / soft_m
                    new = cost[cur] + step * factor
                    if new < cost[nxt]:
                        cost[nxt] = new
                        parent[nxt] = cur
                        h = math.sqrt((a - goal[0]) ** 2 + (b - goal[1]) ** 2 + (c - goal[2]) ** 2)
                        heapq.heappush(heap, (new + h, nxt))
    if not found:
        return np.zeros((0, 3), dtype=np.int64)
    count = 1
    cur = g
    while cur != s:
        cur = parent[cur]
        count += 1
    cells = np.empty((count, 3), dtype=np.int64)
    cur = g
    for k in range(count - 1, -1, -1):
        cells[k, 0] = cur // (ny * nz)
        cells[k, 1] = (cur // nz) % ny
        cells[k, 2] = cur % nz
        cur = parent[cur]
    return cells


@numba.njit(cache=True)
def segment_clear(rows, vertices, p, q, spacing, need):
    """Whether every sample (at most ``spacing`` apart) of segment pq has an exact clearance
    of at least ``need`` (m)."""
    length = math.sqrt((q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2 + (q[2] - p[2]) ** 2)
    steps = max(1, int(math.ceil(length / spacing)))
    x = np.empty(3)
    for k in range(steps + 1):
        t = k / steps
        for a in range(3):
            x[a] = p[a] + t * (q[a] - p[a])
        if min_clearance(rows, vertices, x) < need:
            return False
    return True


@numba.njit(cache=True)
def grid_path(rows, vertices, start, goal, origin, res, shape, hard_m, soft_m,
              weight):
    """A path from ``start`` (3,) to ``goal`` (3,) (m) that keeps clearance >= ``hard_m`` where
    it can (see the module docstring): float64 (K, 3) way points, ``start`` first and ``goal``
    last, or (0, 3) if the grid holds no such path."""
    grid = clearance_grid(rows, vertices, origin, res, shape, soft_m)
    s = _cell_of(start, origin, res, shape)
    g = _cell_of(goal, origin, res, shape)
    c_start = grid[s[0], s[1], s[2]]
    c_goal = grid[g[0], g[1], g[2]]
    relax_cells = int(math.ceil(RELAX_RADIUS_M / res))
    cells = _astar(grid, s, g, hard_m, soft_m, weight, min(hard_m, c_start) - 1e-9,
                   min(hard_m, c_goal) - 1e-9, relax_cells)
    k = cells.shape[0]
    if k == 0:
        return np.zeros((0, 3))
    dense = np.empty((k + 2, 3))
    dense[0] = start
    for i in range(k):
        for a in range(3):
            dense[i + 1, a] = origin[a] + (cells[i, a] + 0.5) * res
    dense[k + 1] = goal
    # Clearance the A* path holds at each dense point (start and goal: their cells).
    held = np.empty(k + 2)
    held[0] = c_start
    for i in range(k):
        held[i + 1] = grid[cells[i, 0], cells[i, 1], cells[i, 2]]
    held[k + 1] = c_goal
    # Line-of-sight shortcut: from way point i jump as far along as a straight segment keeps,
    # by exact distance, the smaller of soft_m and the least clearance the A* path held between
    # i and j (a shortcut never passes closer to a surface than the grid path did).
    keep = np.empty(k + 2, dtype=np.int64)
    keep[0] = 0
    kept = 1
    i = 0
    while i < k + 1:
        best = i + 1
        least = min(held[i], held[i + 1])
        for j in range(i + 2, k + 2):
            least = min(least, held[j])
            if not segment_clear(rows, vertices, dense[i], dense[j], 0.5 * res,
                                  min(soft_m, least)):
                break
            best = j
        keep[kept] = best
        kept += 1
        i = best
    out = np.empty((kept, 3))
    for i in range(kept):
        out[i] = dense[keep[i]]
    return out


@numba.njit(cache=True)
def fit_resolution(lo, hi, res, max_cells):
    """The cell size (>= ``res``, m) that keeps the box [lo, hi] (m) under ``max_cells`` cells,
    and the grid shape (3,) int64."""
    shape = np.empty(3, dtype=np.int64)
    while True:
        total = 1
        for k in range(3):
            extent = max(hi[k] - lo[k], res)
            shape[k] = max(int(math.ceil(extent / res)), 1)
            total *= shape[k]
        if total <= max_cells:
            return res, shape
        res *= 1.25

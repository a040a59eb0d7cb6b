"""The ``robust`` method: New APF that does not get stuck and does not hit.

New APF (Ge & Cui, docs/design.md §3) keeps its property that a goal near an obstacle is the global
minimum, and keeps the classic failures of a gradient field: a start on a symmetry line stops on a
saddle, a gap turns into a true minimum once the repulsion gain is high enough, a U-shaped wall
traps outright, and the command ignores how fast the vehicle can brake. ``robust`` adds three
things on top of New APF, each deterministic (no reliance on numerical noise):

1. **Stuck detection.** The method tracks a progress measure: the distance to the goal, or, while
   it follows an escape path, the length of the path still ahead. It is stuck when the field
   vanishes away from the goal (``|-grad U| < robust_stall_speed_m_s``: a saddle or a minimum) or
   when the measure has not improved by ``robust_stuck_progress_m`` for ``robust_stuck_window_s``
   (a minimum the vehicle circles in, oscillation, or a wall the safety filter holds it at).

2. **Escape by a virtual sub-goal.** When stuck, an A* search over a 3-D clearance grid
   (:mod:`apf_planner.core.grid`) finds a path from the vehicle to the goal that keeps the safety
   radius and prefers more clearance, and the method flies New APF toward a sub-goal on that path:
   the farthest point up to ``robust_lookahead_m`` ahead that the vehicle sees along a line
   keeping the safety radius; the last stretch is New APF to the goal itself. We chose a grid
   sub-goal over the alternatives the literature offers: a vortex or tangential field escapes a
   convex obstacle but not a U-shaped wall, boundary following needs a turning rule that fails in
   3-D, and a navigation function needs a sphere world. The grid
   search is complete at its resolution (it finds a path whenever the inflated free space holds
   one), its tie-breaking is fixed, and it runs only when the field has failed.

3. **Braking-aware safety filter.** Every command is filtered so that the speed at which the
   vehicle closes on any obstacle, relative to the obstacle's own velocity, lets it stop before
   the obstacle's surface plus ``robust_safety_radius_m`` (vehicle radius and margin): with
   braking deceleration ``a`` and velocity lag ``tau``, a closing speed ``u`` needs ``u tau +
   u^2 / (2 a)`` of room, so with ``h = d - r_safe`` the limit is ``u <= a (sqrt(tau^2 + 2 h / a)
   - tau)``; inside the margin (``h < 0``) the vehicle must move away at ``-h / tau``. Each limit
   is a half-space ``n . v >= n . v_obs - u_max`` for the obstacle's outward normal ``n``; the
   command is projected onto their intersection (cyclic projection), which removes only the
   components that point into obstacles and never speeds up toward one. This is a control-barrier
   style filter on the setpoint. An obstacle closer to the goal than the safety radius keeps a
   margin just under the goal's own clearance, so such goals stay reachable.

Other vehicles (**neighbours**, :mod:`apf_planner.core.fields` ``NB_*`` columns: position,
velocity, radius, from their odometry) are moving sphere obstacles of their radius for the field,
the stuck detection and the escape search (:func:`robust_command_swarm`); two additions make
several vehicles share the sky:

- **Shared responsibility** (:func:`neighbour_limit`): both vehicles of a pair run this filter, so
  each answers for half the room to the other's body plus the safety radius; together they stop
  within it, where a filter that treated the neighbour as an obstacle moving at its measured
  velocity would make each vehicle take the whole room (twice the braking). A neighbour that
  comes faster than its share (one that does not brake, or has no planner) leaves this vehicle
  the rest of the pair's budget.
- **Right-hand rule** (:func:`right_hand`): a neighbour ahead adds a sideways command to the
  right, so a head-on pair passes and the antipodal swap becomes a roundabout instead of the
  classic APF deadlock; it depends on positions and the command only, so a run repeats exactly.

Moving obstacles: rows carry each obstacle's velocity (``COL_VX..COL_VZ``); the filter uses it as
above. The planner node estimates it from successive updates of the same marker
(``apf_planner.obstacle_registry.ObstacleRegistry``, with :func:`apf_msgs_py.core.obstacles.
displacement`); the in-process runner passes the true velocity, which is what
that estimate converges to for an obstacle at constant velocity.

Deviation from the paper: the paper's New APF has none of this; ``robust`` is this project's
extension and is labelled as such wherever results are reported.

The state of a flight lives in two arrays (``state`` (R_SIZE,), ``path`` (MAX_PATH, PATH_COLS))
so the same kernels serve the planner node and the numba runner; :class:`RobustPlanner` wraps them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.obstacles import (
    COL_KIND,
    COL_VCOUNT,
    COL_VSTART,
    COL_VX,
    COL_VY,
    COL_VZ,
    COL_ZMAX,
    COL_ZMIN,
    KIND_PRISM,
    ObstacleSet,
    extruded_distance,
    min_clearance,
    obstacle_distance,
)
from apf_planner.core.fields import (
    NB_RADIUS,
    NB_VX,
    NB_X,
    NEW,
    saturate,
    velocity,
    with_neighbours,
)
from apf_planner.core.grid import MAX_CELLS, fit_resolution, grid_path, segment_clear
from apf_planner.core.params import (
    P_BRAKE,
    P_GRID,
    P_GRID_MARGIN,
    P_KA,
    P_LOOKAHEAD,
    P_MIN_ALT,
    P_RESPONSE,
    P_RIGHT_RANGE,
    P_RIGHT_SPEED,
    P_RO,
    P_SAFE,
    P_STALL,
    P_STUCK_PROGRESS,
    P_STUCK_WINDOW,
    P_VMAX,
    ApfParams,
)

# Layout of the state vector.
R_MODE = 0       # MODE_FIELD or MODE_PATH
R_BEST = 1       # best progress measure so far, m
R_T_BEST = 2     # time of the last progress, s (NaN: not started)
R_COUNT = 3      # escape path way points
R_SEG = 4        # segment of the escape path the vehicle is on
R_PLANS = 5      # escape plans made for this goal
R_GX = 6         # goal this state belongs to (3 entries)
R_STUCK = 9      # 1.0 on the planning step that found the flight stuck, else 0.0
R_SX = 10        # where the vehicle was when the goal came (3 entries)
R_SIZE = 13

# R_MODE values.
MODE_FIELD = 0
MODE_PATH = 1

# Columns of the escape path array (MAX_PATH, PATH_COLS): a way point and its arc length.
PATH_X = 0       # way point x, y, z (3 columns), m
PATH_S = 3       # arc length from the first way point, m
PATH_COLS = 4
MAX_PATH = 1024
"""Most way points an escape path keeps (after the line-of-sight shortcut)."""

HARD_EXTRA_M = 0.1
"""The escape grid's hard limit lies this much (m) above the safety radius (see plan_escape)."""
SOFT_EXTRA_M = 0.75
"""The escape grid prefers clearance up to the safety radius plus this (m)."""
SOFT_WEIGHT = 2.0
"""Cost factor of the escape grid at the safety radius: a step costs up to 1 + this."""
GOAL_MARGIN_M = 0.05
SIGHT_SLACK_M = 0.001
"""How much less than the safety radius the line to a sub-goal may keep (m)."""
SIGHT_SPACING_M = 0.1
"""Sample spacing of that line-of-sight check (m)."""
SIGHT_STEP_M = 0.1
"""Step (m) by which the sub-goal comes closer until the vehicle sees it."""
HOLDING_SPEED_M_S = 0.1
"""A neighbour slower than this (m/s) holds still: the escape search plans around it."""
REACH_SLACK_M = 1e-6
"""Margin (m, or m/s) by which a neighbour beyond every reach is still evaluated."""



@numba.njit(cache=True)
def robust_reset(state, t_s, goal, p):
    """Start a new goal (3,) at time ``t_s`` with the vehicle at ``p`` (3,)."""
    state[R_MODE] = MODE_FIELD
    state[R_BEST] = np.inf
    state[R_T_BEST] = t_s
    state[R_COUNT] = 0.0
    state[R_SEG] = 0.0
    state[R_PLANS] = 0.0
    state[R_GX] = goal[0]
    state[R_GX + 1] = goal[1]
    state[R_GX + 2] = goal[2]
    state[R_STUCK] = 0.0
    state[R_SX] = p[0]
    state[R_SX + 1] = p[1]
    state[R_SX + 2] = p[2]


@numba.njit(cache=True)
def _norm(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@numba.njit(cache=True)
def _segment_projection(path, k, p):
    """Projection of ``p`` on segment k of ``path``: ``(t in [0, 1], distance m)``."""
    ax = path[k, PATH_X]
    ay = path[k, PATH_X + 1]
    az = path[k, PATH_X + 2]
    dx = path[k + 1, PATH_X] - ax
    dy = path[k + 1, PATH_X + 1] - ay
    dz = path[k + 1, PATH_X + 2] - az
    length2 = dx * dx + dy * dy + dz * dz
    t = 0.0
    if length2 > 0.0:
        t = ((p[0] - ax) * dx + (p[1] - ay) * dy + (p[2] - az) * dz) / length2
        t = min(max(t, 0.0), 1.0)
    return t, _norm(p[0] - ax - t * dx, p[1] - ay - t * dy, p[2] - az - t * dz)


@numba.njit(cache=True)
def _point_at(path, k, s_target):
    """The point of ``path`` at arc length ``s_target`` (m), searching from segment k on."""
    n = path.shape[0]
    target = np.empty(3)
    j = k
    while j < n - 2 and path[j + 1, PATH_S] < s_target:
        j += 1
    span = path[j + 1, PATH_S] - path[j, PATH_S]
    f = min(max((s_target - path[j, PATH_S]) / span, 0.0), 1.0) if span > 0.0 else 1.0
    for a in range(3):
        target[a] = path[j, PATH_X + a] + f * (path[j + 1, PATH_X + a] - path[j, PATH_X + a])
    return target


@numba.njit(cache=True)
def rows_within(rows, vertices, p, reach):
    """The rows of ``rows`` (in their order) whose surface lies within ``reach`` (m) of ``p``
    (3,), and every prism (a prism row indexes ``vertices``, which the copy shares). A signed
    surface distance changes by at most the distance moved, so within ``reach - r`` of ``p`` no
    row left out comes nearer than ``r``."""
    keep = np.zeros(rows.shape[0], dtype=np.bool_)
    for i in range(rows.shape[0]):
        if int(rows[i, COL_KIND]) == KIND_PRISM:
            keep[i] = True
        else:
            d, _, _, _ = obstacle_distance(rows, vertices, i, p[0], p[1], p[2])
            keep[i] = d <= reach
    return _kept(rows, keep)


@numba.njit(cache=True)
def _kept(rows, keep):
    """The rows of ``rows`` (K, C) where ``keep`` (K,) is true, in their order (a copy)."""
    out = np.empty((np.count_nonzero(keep), rows.shape[1]))
    k = 0
    for i in range(rows.shape[0]):
        if keep[i]:
            out[k] = rows[i]
            k += 1
    return out


@numba.njit(cache=True)
def _sub_goal(prm, state, path, p, rows, vertices):
    """The sub-goal (3,) up to ``robust_lookahead_m`` ahead of the vehicle's projection on the
    escape path, and the path length still ahead of the vehicle (m, its offset from the path
    included). Moves the current segment forward (never back).

    The sub-goal is the farthest point within the look-ahead that the vehicle sees along a
    straight line keeping the safety radius (or its own clearance, if less): a sub-goal chased
    around a corner or over an obstacle's top would cut the corner into the obstacle, where the
    safety filter stops the vehicle."""
    n = int(state[R_COUNT])
    k = int(state[R_SEG])
    t, off = _segment_projection(path, k, p)
    while k < n - 2:
        t_next, off_next = _segment_projection(path, k + 1, p)
        if off_next > off:
            break
        k += 1
        t = t_next
        off = off_next
    state[R_SEG] = k
    s = path[k, PATH_S] + t * (path[k + 1, PATH_S] - path[k, PATH_S])
    total = path[n - 1, PATH_S]
    view = path[:n]
    look = prm[P_LOOKAHEAD]
    # Every sample of a line of sight lies within off + look of p (the sub-goal is at most
    # look along the path from p's projection), so a surface farther than that plus the
    # safety radius can neither be the one that sets ``need`` nor block a line: leaving it out
    # changes no bit, and a map of thousands of columns is checked only near the vehicle.
    near = rows_within(rows, vertices, p, off + look + prm[P_SAFE] + REACH_SLACK_M)
    need = min(prm[P_SAFE], min_clearance(near, vertices, p)) - SIGHT_SLACK_M
    target = _point_at(view, k, min(s + look, total))
    while look > SIGHT_STEP_M:
        if segment_clear(near, vertices, p, target, SIGHT_SPACING_M, need):
            break
        look -= SIGHT_STEP_M
        target = _point_at(view, k, min(s + look, total))
    return target, (total - s) + off


@numba.njit(cache=True)
def search_box(prm, p, goal, start, grow):
    """The escape grid's box ``(lo (3,), hi (3,))`` (m): the bounds of the vehicle ``p``, the
    ``goal`` and where the flight began (``start``), grown by ``grow`` horizontally and half of
    it vertically, never below ``robust_min_altitude_m`` unless a point is."""
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        g = grow if a < 2 else 0.5 * grow
        lo[a] = min(p[a], goal[a], start[a]) - g
        hi[a] = max(p[a], goal[a], start[a]) + g
    lo[2] = max(lo[2], min(prm[P_MIN_ALT], p[2], goal[2], start[2]))
    return lo, hi


@numba.njit(cache=True)
def plan_escape(prm, state, path, p, goal, rows, vertices):
    """Search an escape path from ``p`` to ``goal`` into ``path``; return its way point count
    (0 when the grid holds no path; the state is then left in field mode).

    The path keeps ``HARD_EXTRA_M`` more than the safety radius at the grid's cell centres, so
    the safety filter (which holds the vehicle at the safety radius) leaves room to pass between
    them. The box always holds where the flight began, so a world that had a free path from
    there still has one in the box wherever the vehicle has got to. If the search finds none, it
    runs again at the bare safety radius, then in a box grown twice as much."""
    safe = prm[P_SAFE]
    start = state[R_SX:R_SX + 3].copy()
    way = np.zeros((0, 3))
    for attempt in range(3):
        grow = prm[P_GRID_MARGIN] * (2.0 if attempt == 2 else 1.0)
        hard = safe + HARD_EXTRA_M if attempt == 0 else safe
        lo, hi = search_box(prm, p, goal, start, grow)
        res, shape = fit_resolution(lo, hi, prm[P_GRID], MAX_CELLS)
        way = grid_path(rows, vertices, p, goal, lo, res, shape, hard, safe + SOFT_EXTRA_M,
                        SOFT_WEIGHT)
        if way.shape[0] >= 2:
            break
    n = min(way.shape[0], MAX_PATH)
    state[R_PLANS] += 1.0
    if n < 2:
        state[R_COUNT] = 0.0
        state[R_MODE] = MODE_FIELD
        return 0
    s = 0.0
    for i in range(n):
        if i > 0:
            s += _norm(way[i, 0] - way[i - 1, 0], way[i, 1] - way[i - 1, 1],
                       way[i, 2] - way[i - 1, 2])
        path[i, PATH_X:PATH_X + 3] = way[i]
        path[i, PATH_S] = s
    # A path cut at MAX_PATH ends at its last kept point; the goal is the final target anyway.
    path[n - 1, PATH_X:PATH_X + 3] = goal
    state[R_COUNT] = n
    state[R_SEG] = 0.0
    state[R_MODE] = MODE_PATH
    return n


@numba.njit(cache=True)
def _closing_limit(h, a, tau):
    """Closing speed (m/s) from which the vehicle stops within ``h`` (m) with deceleration
    ``a`` and lag ``tau``; negative (move away) when ``h < 0``."""
    if h >= 0.0:
        return a * (math.sqrt(tau * tau + 2.0 * h / a) - tau)
    return h / max(tau, 0.1)


@numba.njit(cache=True)
def ground_filter(prm, ground_z, p, v):
    """Limit ``v`` (3,) in place so the vehicle at ``p`` (3,) can brake before the ground plane
    ``z = ground_z`` plus ``robust_safety_radius_m``: the ground is a half-space obstacle under
    the same braking model as the robust safety filter (``robust_brake_accel_m_s2``,
    ``robust_response_s``, :func:`_closing_limit`), applied to every method's command. Returns
    1 if the limit bound (``v`` changed), else 0 (``v`` untouched, bit for bit).

    Below the safe height the limit is negative: the command climbs away from the ground at
    least at ``(safe height - z) / max(robust_response_s, 0.1)`` (how a landed vehicle takes
    off), at most at ``max_speed_m_s``; the horizontal part then gives way so the command stays
    within ``max_speed_m_s``. The ground is not added to the APF repulsion (it would change the
    paper's level flights)."""
    limit = _closing_limit(p[2] - (ground_z + prm[P_SAFE]), prm[P_BRAKE], prm[P_RESPONSE])
    if -v[2] <= limit:  # (a NaN command is left to the caller's checks)
        return 0
    v_max = prm[P_VMAX]
    vz = -limit
    if vz > v_max:
        vz = v_max
    v[2] = vz
    room = v_max * v_max - vz * vz
    horizontal = v[0] * v[0] + v[1] * v[1]
    if horizontal > room:
        scale = math.sqrt(max(room, 0.0) / horizontal)
        v[0] *= scale
        v[1] *= scale
    return 1


@numba.njit(cache=True)
def _edge_distance(vertices, k, k_next, px, py):
    """Distance (m, >= 0) from (px, py) to polygon edge k -> k_next and the unit direction from
    the edge's closest point to the point (the edge's outward normal when on it)."""
    ax = vertices[k, 0]
    ay = vertices[k, 1]
    ex = vertices[k_next, 0] - ax
    ey = vertices[k_next, 1] - ay
    length2 = ex * ex + ey * ey
    t = min(max(((px - ax) * ex + (py - ay) * ey) / length2, 0.0), 1.0)
    dx = px - (ax + t * ex)
    dy = py - (ay + t * ey)
    d = math.sqrt(dx * dx + dy * dy)
    if d == 0.0:
        length = math.sqrt(length2)
        return 0.0, ey / length, -ex / length
    return d, dx / d, dy / d


@numba.njit(cache=True)
def _obstacle_constraints(prm, p, goal, rows, vertices, cons, m):
    """Write the obstacles' braking limits into ``cons`` from row ``m`` on (``n . v >= c`` as
    ``[nx, ny, nz, c]``); return the new row count."""
    safe = prm[P_SAFE]
    a = prm[P_BRAKE]
    tau = prm[P_RESPONSE]
    v_max = prm[P_VMAX]
    for i in range(rows.shape[0]):
        vx = rows[i, COL_VX]
        vy = rows[i, COL_VY]
        vz = rows[i, COL_VZ]
        d, nx, ny, nz = obstacle_distance(rows, vertices, i, p[0], p[1], p[2])
        prism = int(rows[i, COL_KIND]) == KIND_PRISM
        # Beyond the room in which it brakes from max_speed_m_s plus the obstacle's own speed
        # (the margin is never above the safety radius), an obstacle's limit is below
        # -max_speed_m_s and is not written: skip it before the goal's distance is computed.
        w = v_max + _norm(vx, vy, vz)
        if not prism and d - safe > w * tau + 0.5 * w * w / a + REACH_SLACK_M:
            continue
        margin = safe
        dg, _, _, _ = obstacle_distance(rows, vertices, i, goal[0], goal[1], goal[2])
        if dg < safe + GOAL_MARGIN_M:
            margin = max(dg - GOAL_MARGIN_M, 0.0)
        c = nx * vx + ny * vy + nz * vz - _closing_limit(d - margin, a, tau)
        if c > -v_max:  # else any command within v_max satisfies this limit
            cons[m, 0] = nx
            cons[m, 1] = ny
            cons[m, 2] = nz
            cons[m, 3] = c
            m += 1
        if not prism:
            continue
        start = int(rows[i, COL_VSTART])
        count = int(rows[i, COL_VCOUNT])
        for k in range(count):
            k_next = start + k + 1 if k + 1 < count else start
            dr, ux, uy = _edge_distance(vertices, start + k, k_next, p[0], p[1])
            dw, wx, wy, wz = extruded_distance(dr, ux, uy, p[2], rows[i, COL_ZMIN],
                                               rows[i, COL_ZMAX])
            c = wx * vx + wy * vy + wz * vz - _closing_limit(dw - margin, a, tau)
            if c > -v_max:
                cons[m, 0] = wx
                cons[m, 1] = wy
                cons[m, 2] = wz
                cons[m, 3] = c
                m += 1
    return m


@numba.njit(cache=True)
def _constraint_rows(rows):
    """Most limits the obstacles ``rows`` give: one each, and one more per prism wall."""
    walls = 0
    for i in range(rows.shape[0]):
        if int(rows[i, COL_KIND]) == KIND_PRISM:
            walls += int(rows[i, COL_VCOUNT])
    return rows.shape[0] + walls


@numba.njit(cache=True)
def _project(cons, m, v, v_max):
    """Project ``v`` in place cyclically onto the half-spaces ``cons[:m]`` (at most 64 sweeps),
    then cap its norm at ``v_max`` or the largest required speed."""
    cap = v_max
    for _ in range(64):
        changed = False
        for j in range(m):
            s = cons[j, 0] * v[0] + cons[j, 1] * v[1] + cons[j, 2] * v[2]
            if s < cons[j, 3] - 1e-12:
                step = cons[j, 3] - s
                v[0] += step * cons[j, 0]
                v[1] += step * cons[j, 1]
                v[2] += step * cons[j, 2]
                changed = True
        if not changed:
            break
    for j in range(m):
        cap = max(cap, cons[j, 3])
    saturate(v, cap)


@numba.njit(cache=True)
def safety_filter(prm, p, goal, v, rows, vertices):
    """Limit ``v`` (3,) in place so the vehicle can brake before every obstacle's surface plus
    the safety radius (see the module docstring); returns the number of active limits.

    Convex obstacles give one limit, at their closest point. A prism's polygon may be concave
    (an L, a U), where the closest point jumps from one wall to another as the vehicle moves, so
    each of its walls (edge extruded over the prism's z range) gives a limit of its own: the
    closest wall alone would let the vehicle close on the next one at full speed.
    """
    if rows.shape[0] == 0:
        return 0
    cons = np.empty((_constraint_rows(rows), 4))
    m = _obstacle_constraints(prm, p, goal, rows, vertices, cons, 0)
    if m == 0:
        return 0
    _project(cons, m, v, prm[P_VMAX])
    return m


@numba.njit(cache=True)
def neighbour_limit(prm, h, s):
    """The least speed (m/s) at which this vehicle must move away from a neighbour (along the
    unit vector from the neighbour to it) when the room left to the neighbour's body plus the
    safety radius is ``h`` (m) and the neighbour comes toward it at ``s`` (m/s).

    Shared responsibility: each vehicle of a pair answers for half the room, so it may close at
    ``w`` with ``w tau + w^2 / (2 a) = h / 2`` (:func:`_closing_limit` of ``h / 2``); two vehicles
    that both do so stop within ``h`` together, without each keeping the whole of it. Coming
    faster than its own share ``w``, the neighbour uses up this vehicle's: the pair's closing
    speed stays within ``2 w`` (``-max(-w, s - 2 w)``), so a neighbour that does not brake (or
    has no planner) is left more room, and one that holds still is approached at ``w``."""
    w = _closing_limit(0.5 * h, prm[P_BRAKE], prm[P_RESPONSE])
    return max(-w, s - 2.0 * w)


@numba.njit(cache=True)
def _neighbour_constraints(prm, p, nbrs, cons, m):
    """Write the neighbours' shared limits (:func:`neighbour_limit`) into ``cons`` from row
    ``m`` on; return the new row count."""
    safe = prm[P_SAFE]
    v_max = prm[P_VMAX]
    for j in range(nbrs.shape[0]):
        dx = p[0] - nbrs[j, NB_X]
        dy = p[1] - nbrs[j, NB_X + 1]
        dz = p[2] - nbrs[j, NB_X + 2]
        d = _norm(dx, dy, dz)
        if d > 0.0:
            nx = dx / d
            ny = dy / d
            nz = dz / d
        else:  # on top of each other: move apart along a fixed axis (never happens in flight)
            nx = 1.0
            ny = 0.0
            nz = 0.0
        s = -(nx * nbrs[j, NB_VX] + ny * nbrs[j, NB_VX + 1] + nz * nbrs[j, NB_VX + 2])
        c = neighbour_limit(prm, d - nbrs[j, NB_RADIUS] - safe, s)
        if c > -v_max:
            cons[m, 0] = nx
            cons[m, 1] = ny
            cons[m, 2] = nz
            cons[m, 3] = c
            m += 1
    return m


@numba.njit(cache=True)
def swarm_safety_filter(prm, p, goal, v, rows, vertices, nbrs):
    """:func:`safety_filter` with the neighbours' shared limits as well (one projection onto
    all of them); returns the number of active limits."""
    cons = np.empty((_constraint_rows(rows) + nbrs.shape[0], 4))
    m = _obstacle_constraints(prm, p, goal, rows, vertices, cons, 0)
    m = _neighbour_constraints(prm, p, nbrs, cons, m)
    if m == 0:
        return 0
    _project(cons, m, v, prm[P_VMAX])
    return m


@numba.njit(cache=True)
def right_hand(prm, p, v, nbrs):
    """Add the right-hand rule to the command ``v`` (3,) in place: for every neighbour ahead
    (its horizontal bearing within 90 degrees of the command's horizontal direction) whose
    body is within ``robust_right_hand_range_m`` of this vehicle's safety radius, a sideways
    velocity to the right of the line to it: ``robust_right_hand_m_s`` times how far ahead it
    is (the cosine of the bearing), how near (1 at the safety radius, 0 at the range) and how
    strong the command is (its horizontal speed over ``max_speed_m_s``, so the rule fades as
    the vehicle settles on its goal instead of circling it).

    Two vehicles meeting head on both keep right and pass; vehicles on a circle swapping
    places turn into a roundabout. The rule reads positions and the command only, so the
    symmetric swap breaks the same way every run (no noise, no ordering by index)."""
    hx = v[0]
    hy = v[1]
    speed = math.sqrt(hx * hx + hy * hy)
    if speed < 1e-9:
        return
    hx /= speed
    hy /= speed
    urge = min(speed / prm[P_VMAX], 1.0)  # fades with the command: none at the goal
    safe = prm[P_SAFE]
    reach = prm[P_RIGHT_RANGE]
    gain = prm[P_RIGHT_SPEED]
    for j in range(nbrs.shape[0]):
        dx = p[0] - nbrs[j, NB_X]
        dy = p[1] - nbrs[j, NB_X + 1]
        dz = p[2] - nbrs[j, NB_X + 2]
        dist_h = math.sqrt(dx * dx + dy * dy)
        if dist_h < 1e-9:
            continue
        h = _norm(dx, dy, dz) - nbrs[j, NB_RADIUS] - safe
        if h > reach:
            continue
        nx = dx / dist_h  # from the neighbour to this vehicle, horizontal
        ny = dy / dist_h
        ahead = -(nx * hx + ny * hy)
        if ahead <= 0.0:
            continue
        near = 1.0 - max(h, 0.0) / reach
        k = gain * ahead * near * urge
        v[0] += -ny * k  # z x n: to the right of the line toward the neighbour
        v[1] += nx * k


@numba.njit(cache=True)
def _robust_field(prm, state, path, t_s, p, goal, rows, vertices, escape_rows,
                  escape_vertices):
    """The robust method before its filter: stuck detection, escape, New APF toward the goal
    or the sub-goal, saturated; updates ``state`` and ``path``. The field sees
    ``rows``/``vertices``, the escape search and the sub-goal's line of sight
    ``escape_rows``/``escape_vertices`` (the same set with shapes; with neighbours also the
    held-still ones; from the local map every occupied column)."""
    if (np.isnan(state[R_T_BEST]) or state[R_GX] != goal[0] or state[R_GX + 1] != goal[1]
            or state[R_GX + 2] != goal[2]):
        robust_reset(state, t_s, goal, p)
    state[R_STUCK] = 0.0
    dist_goal = _norm(p[0] - goal[0], p[1] - goal[1], p[2] - goal[2])
    if state[R_MODE] == MODE_PATH:
        target, measure = _sub_goal(prm, state, path, p, escape_rows, escape_vertices)
    else:
        target = goal.copy()
        measure = dist_goal
    v = velocity(NEW, prm, p, target, rows, vertices)
    raw = _norm(v[0], v[1], v[2])
    if measure < state[R_BEST] - prm[P_STUCK_PROGRESS]:
        state[R_BEST] = measure
        state[R_T_BEST] = t_s
    stalled = (state[R_MODE] == MODE_FIELD and raw < prm[P_STALL]
               and dist_goal * max(prm[P_KA], 1e-9) > 5.0 * prm[P_STALL])
    # Within 2 progress steps of the goal the attraction's exponential approach improves by less
    # than one step per window: that is arrival, not a trap.
    slow = (t_s - state[R_T_BEST] > prm[P_STUCK_WINDOW]
            and dist_goal > 2.0 * prm[P_STUCK_PROGRESS])
    if stalled or slow:
        state[R_STUCK] = 1.0
        state[R_T_BEST] = t_s
        if plan_escape(prm, state, path, p, goal, escape_rows, escape_vertices) > 0:
            target, measure = _sub_goal(prm, state, path, p, escape_rows, escape_vertices)
            state[R_BEST] = measure
            v = velocity(NEW, prm, p, target, rows, vertices)
    saturate(v, prm[P_VMAX])
    return v


@numba.njit(cache=True)
def robust_command(prm, state, path, t_s, p, goal, rows, vertices):
    """The robust velocity setpoint (3,) m/s at time ``t_s`` for position ``p`` (3,) and
    ``goal`` (3,); updates ``state`` and ``path``. A new goal resets the state."""
    return robust_command_sets(prm, state, path, t_s, p, goal, rows, vertices, rows, vertices)


@numba.njit(cache=True)
def robust_command_sets(prm, state, path, t_s, p, goal, rows, vertices, hard_rows,
                        hard_vertices):
    """:func:`robust_command` with the New APF field computed from ``rows``/``vertices`` and
    everything that needs the whole geometry (the escape grid, its line-of-sight checks, the
    safety filter) from ``hard_rows``/``hard_vertices``. With shapes the two are the same set;
    from the local map (:mod:`apf_planner.core.local_map`) the field set has one nearest point
    per cluster and the hard set every occupied column."""
    v = _robust_field(prm, state, path, t_s, p, goal, rows, vertices, hard_rows, hard_vertices)
    safety_filter(prm, p, goal, v, hard_rows, hard_vertices)
    return v


@numba.njit(cache=True)
def robust_command_swarm(prm, state, path, t_s, p, goal, rows, vertices,
                         nbrs):
    """:func:`robust_command` among neighbours ``nbrs`` (K, NB_COLS): they are moving sphere
    obstacles of their radius for the field and the stuck detection; those that hold still
    (slower than ``HOLDING_SPEED_M_S``: arrived, hovering, or without a planner) are spheres of
    the escape search too, where a path around a moving one would be stale a moment later (the
    field and the filter answer for those); the right-hand rule (:func:`right_hand`) is added
    to the saturated command, saturated again; then the safety filter holds the obstacles'
    limits and the neighbours' shared ones (:func:`swarm_safety_filter`). With no neighbours
    it is :func:`robust_command`, bit for bit."""
    return robust_command_swarm_sets(prm, state, path, t_s, p, goal, rows, vertices, rows,
                                     vertices, nbrs)


@numba.njit(cache=True)
def robust_command_swarm_sets(prm, state, path, t_s, p, goal, rows, vertices, hard_rows,
                              hard_vertices, nbrs):
    """:func:`robust_command_swarm` with the field set ``rows``/``vertices`` and the hard set
    ``hard_rows``/``hard_vertices`` of :func:`robust_command_sets` (the same set with shapes;
    from the local map, one nearest point per cluster and every occupied column). With no
    neighbours it is :func:`robust_command_sets`, bit for bit."""
    if nbrs.shape[0] == 0:
        return robust_command_sets(prm, state, path, t_s, p, goal, rows, vertices, hard_rows,
                                   hard_vertices)
    near = _neighbours_in_reach(prm, p, nbrs)
    every = with_neighbours(rows, near)
    holding = 0
    for j in range(nbrs.shape[0]):
        if _norm(nbrs[j, NB_VX], nbrs[j, NB_VX + 1], nbrs[j, NB_VX + 2]) < HOLDING_SPEED_M_S:
            holding += 1
    still = np.empty((holding, nbrs.shape[1]))
    k = 0
    for j in range(nbrs.shape[0]):
        if _norm(nbrs[j, NB_VX], nbrs[j, NB_VX + 1], nbrs[j, NB_VX + 2]) < HOLDING_SPEED_M_S:
            still[k] = nbrs[j]
            k += 1
    v = _robust_field(prm, state, path, t_s, p, goal, every, vertices,
                      with_neighbours(hard_rows, still), hard_vertices)
    right_hand(prm, p, v, near)
    saturate(v, prm[P_VMAX])
    swarm_safety_filter(prm, p, goal, v, hard_rows, hard_vertices, near)
    return v


@numba.njit(cache=True)
def _neighbours_in_reach(prm, p, nbrs):
    """The rows of ``nbrs`` that can change the command at ``p``: within the influence radius
    of the field, the right-hand rule's range, or giving an active limit of the filter
    (:func:`neighbour_limit` above ``-max_speed_m_s``). The others contribute exactly nothing,
    so leaving them out changes no bit of the command, and a vehicle among many neighbours
    evaluates only the near ones."""
    safe = prm[P_SAFE]
    v_max = prm[P_VMAX]
    keep = np.zeros(nbrs.shape[0], dtype=np.bool_)
    for j in range(nbrs.shape[0]):
        dx = p[0] - nbrs[j, NB_X]
        dy = p[1] - nbrs[j, NB_X + 1]
        dz = p[2] - nbrs[j, NB_X + 2]
        d = _norm(dx, dy, dz)
        surface = d - nbrs[j, NB_RADIUS]
        h = surface - safe
        # (REACH_SLACK_M: a neighbour on the edge of a reach is kept, whatever the rounding)
        if (surface <= prm[P_RO] + REACH_SLACK_M or h <= prm[P_RIGHT_RANGE] + REACH_SLACK_M
                or d == 0.0):
            keep[j] = True
        else:
            s = -(dx / d * nbrs[j, NB_VX] + dy / d * nbrs[j, NB_VX + 1]
                  + dz / d * nbrs[j, NB_VX + 2])
            keep[j] = neighbour_limit(prm, h, s) > -v_max - REACH_SLACK_M
    return _kept(nbrs, keep)


class RobustPlanner:
    """The robust method's state for one vehicle, for Python callers (the planner node).

    Not thread-safe; one instance per vehicle.
    """

    def __init__(self) -> None:
        self.state = np.full(R_SIZE, np.nan)
        self.path = np.zeros((MAX_PATH, PATH_COLS))

    def reset(self) -> None:
        """Forget the goal (the next command starts afresh)."""
        self.state[:] = np.nan

    def command(self, params: ApfParams | np.ndarray, t_s: float, p: np.ndarray,
                goal: np.ndarray, obstacles: ObstacleSet,
                neighbours: np.ndarray | None = None, *,
                hard: ObstacleSet | None = None) -> np.ndarray:
        """The setpoint (3,) m/s at time ``t_s`` (s); ``params`` as :class:`ApfParams` or its
        packed array; ``neighbours`` (K, NB_COLS) the other vehicles (none by default).
        ``hard``: the set for the grid and the safety filter when it is not ``obstacles``
        (:func:`robust_command_sets`; with neighbours, ``obstacles`` serves both: perception
        and several vehicles are not combined yet). Inputs validated by the caller (finite
        ``p``/``goal``, :func:`fields.as_neighbours`)."""
        prm = params.as_array() if isinstance(params, ApfParams) else params
        p3 = np.asarray(p, dtype=np.float64)
        g3 = np.asarray(goal, dtype=np.float64)
        if neighbours is not None and len(neighbours):
            out: np.ndarray = robust_command_swarm(prm, self.state, self.path, float(t_s), p3,
                                                   g3, obstacles.rows, obstacles.vertices,
                                                   np.asarray(neighbours, dtype=np.float64))
            return out
        other = obstacles if hard is None else hard
        out = robust_command_sets(prm, self.state, self.path, float(t_s), p3, g3,
                                  obstacles.rows, obstacles.vertices, other.rows, other.vertices)
        return out

    @property
    def mode(self) -> str:
        """``field`` (New APF to the goal) or ``path`` (following an escape path)."""
        return 'path' if self.state[R_MODE] == MODE_PATH else 'field'

    @property
    def escape_plans(self) -> int:
        """Escape paths planned for the current goal."""
        plans = self.state[R_PLANS]
        return 0 if math.isnan(plans) else int(plans)

    @property
    def escape_path(self) -> np.ndarray:
        """The current escape path's way points (K, 3) m (empty in field mode)."""
        if self.state[R_MODE] != MODE_PATH:
            return np.zeros((0, 3))
        return self.path[:int(self.state[R_COUNT]), PATH_X:PATH_X + 3].copy()

"""The stages of the closed loop (:func:`apf_experiments.sim.loop.fly_lanes`), each a kernel over
the lanes of a block (structure of arrays, ``LANES`` values a row) and the bundles of
:mod:`apf_experiments.sim.bundles`.

- :func:`world_now`, :func:`obstacles_at`: a block's copy of its obstacles, moved to a time;
- :func:`lane_clearance`: a lane's clearance to the true shapes;
- :func:`new_maps`, :func:`scan_lane`: each lane's LiDAR scan into its own local map;
- :func:`plan_lanes`: every lane's planner (true shapes or its map, neighbours in a group);
- :func:`control_lanes`: the controller; :func:`integrate_lanes`: the physics;
- :func:`crash_check`: ground impacts and non-physical states;
- :func:`min_separation`, :func:`others_as_neighbours`: what vehicles of a group know of each
  other.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_experiments.sim.bundles import BK_VSP, BK_YAW_REF, Maps, Now
from apf_msgs_py.core.lidar_spec import L_CHANNELS, L_COLUMNS
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HX,
    COL_HY,
    COL_HZ,
    COL_KIND,
    COL_RADIUS,
    COL_VX,
    COL_VY,
    COL_VZ,
    COL_YAW,
    COL_ZMAX,
    COL_ZMIN,
    KIND_PRISM,
    moved_into,
    obstacle_distance,
    solid_distance,
)
from apf_msgs_py.core.vehicle import (
    IP,
    IPHI,
    IPSI,
    IQ,
    IR,
    ITHETA,
    IVX,
    IVY,
    IVZ,
    IX,
    IY,
    IZ,
    STATE_SIZE,
    V_MAX_ROTOR_SPEED,
    V_MIN_ROTOR_SPEED,
)
from apf_planner.core.fields import (
    NB_COLS,
    NB_RADIUS,
    NB_VX,
    NB_X,
    ROBUST,
    command,
    command_with_neighbours,
    with_neighbours,
)
from apf_planner.core.local_map import (
    MP_VOXEL,
    MT_HARD,
    fov_filter,
    image_of_ranges,
    map_arrays,
    map_field_rows,
    map_integrate,
    map_track,
)
from apf_planner.core.params import P_RO
from apf_planner.core.robust import (
    ground_filter,
    robust_command_swarm_sets,
)
from quad_controller.core.controller import control_law
from quad_sim.core.dynamics import (
    BK_CMD,
    BK_GROUND,
    BK_IMPACT,
    BK_TRIG,
    FAULT_NONE,
    LANES,
    rk4_lanes,
    rk4_lanes_exact,
    rotation_matrix,
    state_fault,
)
from quad_sim.core.lidar import ranges_to_points, scan_ranges


@numba.njit(cache=True)
def world_now(world, nb):
    """The block's own copy of the obstacles of lanes ``0 .. nb-1`` (a view would count
    references on its parent, shared with blocks on other cores), each lane's slice of it,
    whether they move and the fastest speed."""
    r_lo = world.row_lo[0]
    r_hi = world.row_hi[0]
    v_lo = world.vertex_lo[0]
    v_hi = world.vertex_hi[0]
    for b in range(nb):
        r_lo = min(r_lo, world.row_lo[b])
        r_hi = max(r_hi, world.row_hi[b])
        v_lo = min(v_lo, world.vertex_lo[b])
        v_hi = max(v_hi, world.vertex_hi[b])
    rows = world.rows[r_lo:r_hi].copy()
    vertices = world.vertices[v_lo:v_hi].copy()
    moving = np.zeros(nb, dtype=np.bool_)
    speed = np.zeros(nb)
    r0 = world.row_lo[:nb] - r_lo
    r1 = world.row_hi[:nb] - r_lo
    for b in range(nb):
        for i in range(r0[b], r1[b]):
            for c in range(COL_VX, COL_VZ + 1):
                if rows[i, c] != 0.0:
                    moving[b] = True
            s = math.sqrt(rows[i, COL_VX] ** 2 + rows[i, COL_VY] ** 2 + rows[i, COL_VZ] ** 2)
            speed[b] = max(speed[b], s)
    return Now(rows, vertices, rows.copy(), vertices.copy(), r0, r1,
               world.vertex_lo[:nb] - v_lo, world.vertex_hi[:nb] - v_lo, moving, speed)


@numba.njit(cache=True)
def obstacles_at(now, b, t):
    """Lane ``b``'s obstacles and vertices at time ``t`` (views; moving ones moved)."""
    r0 = now.r0[b]
    r1 = now.r1[b]
    v0 = now.v0[b]
    v1 = now.v1[b]
    if now.moving[b]:
        moved_into(now.rows[r0:r1], now.vertices[v0:v1], t, now.rows_now[r0:r1],
                   now.vertices_now[v0:v1])
        return now.rows_now[r0:r1], now.vertices_now[v0:v1]
    return now.rows[r0:r1], now.vertices[v0:v1]


@numba.njit(cache=True, inline='always')
def lane_clearance(now, b, t, p):
    """``min_clearance`` at ``p`` of lane ``b``'s obstacles at time ``t``: the same loop, but
    it neither slices the arrays nor passes them to a kernel for the spheres, cylinders and
    boxes (``solid_distance``), since in the hot loop either costs reference counting."""
    r0 = now.r0[b]
    r1 = now.r1[b]
    v0 = now.v0[b]
    v1 = now.v1[b]
    if now.moving[b]:
        moved_into(now.rows[r0:r1], now.vertices[v0:v1], t, now.rows_now[r0:r1],
                   now.vertices_now[v0:v1])
    elif v1 == v0:  # the same loop, written out: no array crosses a call
        rows = now.rows
        best = math.inf
        for i in range(r0, r1):
            d, _, _, _ = solid_distance(
                int(rows[i, COL_KIND]), rows[i, COL_CX], rows[i, COL_CY], rows[i, COL_CZ],
                rows[i, COL_RADIUS], rows[i, COL_HX], rows[i, COL_HY], rows[i, COL_HZ],
                rows[i, COL_YAW], rows[i, COL_ZMIN], rows[i, COL_ZMAX], p[0], p[1], p[2])
            if d < best:
                best = d
        return best
    obs = now.rows_now if now.moving[b] else now.rows
    best = math.inf
    for i in range(r0, r1):
        kind = int(obs[i, COL_KIND])
        if kind == KIND_PRISM:  # its vertex slice counts from the lane's first vertex
            obs_v = now.vertices_now[v0:v1] if now.moving[b] else now.vertices[v0:v1]
            d, _, _, _ = obstacle_distance(obs[r0:r1], obs_v, i - r0, p[0], p[1], p[2])
        else:
            d, _, _, _ = solid_distance(kind, obs[i, COL_CX], obs[i, COL_CY], obs[i, COL_CZ],
                                        obs[i, COL_RADIUS], obs[i, COL_HX], obs[i, COL_HY],
                                        obs[i, COL_HZ], obs[i, COL_YAW], obs[i, COL_ZMIN],
                                        obs[i, COL_ZMAX], p[0], p[1], p[2])
        if d < best:
            best = d
    return best


@numba.njit(cache=True)
def new_maps(sensing, nb):
    """Each of ``nb`` lanes' map (``Sensing.capacity`` cells; one cell and a 1 x 1 sensor when
    the LiDAR is off, so that the types are the same) and the scan's scratch."""
    lidar = sensing.lidar
    cap = sensing.capacity if lidar else 1
    nch = int(sensing.spec[L_CHANNELS]) if lidar else 1
    ncol = int(sensing.spec[L_COLUMNS]) if lidar else 1
    (keys, pts, score, t_hit, table, meta, hard, hard_label, field_rows, tk, tk_image,
     tk_rows, tk_vel, tk_norm) = map_arrays(nb, cap, nch, ncol)
    return Maps(keys, pts, score, t_hit, table, meta, hard, hard_label, field_rows, tk,
                tk_image, tk_rows, tk_vel, tk_norm, np.zeros(nb, dtype=np.int64),
                np.empty((nch, ncol)), np.empty((nch * ncol, 3)), np.empty((nch * ncol, 3)))


@numba.njit(cache=True)
def lane_attitude(blk, j, point_model):
    """The body -> world rotation of lane ``j`` (identity for the point model)."""
    if point_model:
        return np.eye(3)
    L = LANES
    return rotation_matrix(blk[IPHI * L + j], blk[ITHETA * L + j], blk[IPSI * L + j])


@numba.njit(cache=True)
def others_as_neighbours(blk, n, j, radius_m, state, out):
    """Every lane of ``0 .. n-1`` but ``j`` as a neighbour row (NB_COLS) of ``out``: its
    position and velocity from ``state`` (rows ``0 .. 5`` per lane: the block itself, or
    what was heard of it) and the vehicle radius."""
    L = LANES
    k = 0
    for b in range(n):
        if b == j:
            continue
        for i in range(3):
            out[k, NB_X + i] = state[i * L + b]
            out[k, NB_VX + i] = state[(3 + i) * L + b]
        out[k, NB_RADIUS] = radius_m
        k += 1
    return out[:k]


@numba.njit(cache=True)
def scan_lane(loop, sensing, maps, now, blk, n, j, b, t, ground):
    """Lane ``j`` (flight ``b``) scans its world at time ``t`` (its obstacles where they are,
    the other vehicles of a group as spheres of the vehicle radius, the ground) from its pose,
    and integrates and tracks the cloud in its map (the planner node's kernels)."""
    L = LANES
    obs, obs_v = obstacles_at(now, b, t)
    if loop.group and n > 1:
        nbrs = np.empty((n - 1, NB_COLS))
        obs = with_neighbours(obs, others_as_neighbours(blk, n, j, loop.radius_m, blk, nbrs))
    p = np.empty(3)
    for i in range(3):
        p[i] = blk[i * L + j]
    rot = lane_attitude(blk, j, loop.point_model)
    spec = sensing.spec
    mp = sensing.mp
    scan_ranges(spec, obs, obs_v, ground, p, rot, maps.scans[b], maps.ranges)
    count = ranges_to_points(spec, maps.ranges, maps.body)
    body = maps.body
    world = maps.world
    for i in range(count):
        for a in range(3):
            world[i, a] = (rot[a, 0] * body[i, 0] + rot[a, 1] * body[i, 1]
                           + rot[a, 2] * body[i, 2] + p[a])
    image = image_of_ranges(mp, spec, maps.ranges)
    map_integrate(mp, spec, maps.keys[b], maps.pts[b], maps.score[b], maps.t_hit[b],
                  maps.table[b], maps.meta[b], maps.hard[b], maps.hard_label[b], image,
                  world[:count], p, rot, t, ground)
    map_track(mp, spec, maps.meta[b], maps.hard[b], maps.hard_label[b], image, p, rot, t,
              ground, maps.tk[b], maps.tk_image[b], maps.tk_rows[b], maps.tk_vel[b],
              maps.tk_norm[b])
    maps.scans[b] += 1


@numba.njit(cache=True)
def plan_lanes(loop, lanes, sensing, maps, now, planners, blk, n, ids, crashed,
               t):
    """A planner tick of lanes ``0 .. n-1`` (flights ``ids``; a group's crashed vehicles
    skipped): each method's command from the true shapes or the lane's map (and the fan's
    slope), with a group's neighbours, through the ground filter, into rows ``BK_VSP``; for
    the point model, the kinematic step."""
    L = LANES
    apf = loop.apf
    plan_dt = loop.dt_s * loop.physics_per_control * loop.control_per_plan
    no_vertices = np.zeros((0, 2))
    p = np.empty(3)
    for j in range(n):
        b = ids[j]
        if crashed[b]:
            continue
        for i in range(3):
            p[i] = blk[i * L + j]
        goal = lanes.goals[b]
        method = lanes.methods[b]
        robust = method == ROBUST
        if loop.group:
            nbrs = others_as_neighbours(blk, n, j, loop.radius_m, planners.heard,
                                        planners.nbrs)
        else:
            nbrs = planners.nbrs[:0]
        if sensing.lidar:  # the map's field set (a point per cluster) and hard set
            nf = map_field_rows(maps.hard[b], maps.hard_label[b], maps.meta[b], p,
                                apf[P_RO], sensing.mp[MP_VOXEL], maps.field_rows[b])
            rows = maps.field_rows[b][:nf]
            hard = maps.hard[b][:maps.meta[b, MT_HARD]]
            vertices = no_vertices
            hard_vertices = no_vertices
        else:  # the true shapes, both sets
            rows, vertices = obstacles_at(now, b, t)
            hard = rows
            hard_vertices = vertices
        if robust:
            v = robust_command_swarm_sets(apf, planners.rstate[b], planners.rpath[b], t, p,
                                          goal, rows, vertices, hard, hard_vertices, nbrs)
        elif loop.group:
            v = command_with_neighbours(method, apf, p, goal, rows, vertices, nbrs)
        else:
            v = command(method, apf, p, goal, rows, vertices)
        if sensing.lidar:
            fov_filter(sensing.mp, sensing.spec, v)
        ground_filter(apf, lanes.grounds[b], p, v)
        for i in range(3):
            blk[(BK_VSP + i) * L + j] = v[i]
        if loop.point_model:
            # Kinematic model: p' = v_cmd, held over one planning period.
            for i in range(3):
                blk[i * L + j] = p[i] + v[i] * plan_dt
                blk[(3 + i) * L + j] = v[i]


@numba.njit(cache=True, error_model='numpy')
def control_lanes(blk, n, ctrl_prm, veh_prm, dt_s, tan_tilt,
                  cos_tilt):
    """The controller for lanes ``0 .. n-1`` of a block: rotor commands, clipped to the rotor
    limits as ``rk4_steps`` clips them, into rows ``BK_CMD``; new yaw references. Vectorised
    over the lanes (``control_law`` is plain arithmetic); reads the attitude's sines and
    cosines from rows ``BK_TRIG``."""
    L = LANES
    lo = veh_prm[V_MIN_ROTOR_SPEED]
    hi = veh_prm[V_MAX_ROTOR_SPEED]
    for j in range(n):
        w1, w2, w3, w4, ref = control_law(
            ctrl_prm, veh_prm, blk[IVX * L + j], blk[IVY * L + j], blk[IVZ * L + j],
            blk[IPHI * L + j], blk[ITHETA * L + j], blk[IPSI * L + j], blk[IP * L + j],
            blk[IQ * L + j], blk[IR * L + j], blk[BK_VSP * L + j], blk[(BK_VSP + 1) * L + j],
            blk[(BK_VSP + 2) * L + j], 0.0, blk[BK_YAW_REF * L + j], dt_s,
            blk[BK_TRIG * L + j], blk[(BK_TRIG + 1) * L + j], blk[(BK_TRIG + 3) * L + j],
            blk[(BK_TRIG + 4) * L + j], blk[(BK_TRIG + 5) * L + j], tan_tilt, cos_tilt)
        blk[BK_CMD * L + j] = lo if w1 < lo else (hi if w1 > hi else w1)
        blk[(BK_CMD + 1) * L + j] = lo if w2 < lo else (hi if w2 > hi else w2)
        blk[(BK_CMD + 2) * L + j] = lo if w3 < lo else (hi if w3 > hi else w3)
        blk[(BK_CMD + 3) * L + j] = lo if w4 < lo else (hi if w4 > hi else w4)
        blk[BK_YAW_REF * L + j] = ref


@numba.njit(cache=True, inline='always')
def integrate_lanes(loop, blk, n, ids, crashed):
    """The physics of lanes ``0 .. n-1`` over one controller period, each over its ground (a
    group's crashed vehicles with idle rotors)."""
    L = LANES
    if loop.group:
        for j in range(n):
            if crashed[ids[j]]:
                for i in range(4):
                    blk[(BK_CMD + i) * L + j] = 0.0
    if loop.exact:
        rk4_lanes_exact(blk, n, loop.veh, loop.dt_s, loop.physics_per_control, True)
    else:
        rk4_lanes(blk, n, loop.veh, loop.dt_s, loop.physics_per_control, True)


@numba.njit(cache=True, inline='always')
def crash_check(loop, blk, n, ids, crashed, impact, fault, t_crash, prev, t_next,
                st):
    """After the physics: a lane that hit the ground too fast (impact speed) or left the
    physically possible states (``state_fault``) has crashed at ``t_next``; in a group a
    faulted vehicle is put at rest on the ground under its last position (a wreck the others
    still see). ``st`` (STATE_SIZE,) is scratch."""
    L = LANES
    for j in range(n):
        b = ids[j]
        if crashed[b]:
            continue
        if not math.isnan(blk[BK_IMPACT * L + j]):
            impact[b] = blk[BK_IMPACT * L + j]
            crashed[b] = True
        else:
            for i in range(STATE_SIZE):
                st[i] = blk[i * L + j]
            fault[b] = state_fault(st)
            crashed[b] = fault[b] != FAULT_NONE
            if crashed[b] and loop.group:
                for i in range(STATE_SIZE):
                    blk[i * L + j] = 0.0
                blk[IX * L + j] = prev[b, 0]
                blk[IY * L + j] = prev[b, 1]
                blk[IZ * L + j] = blk[BK_GROUND * L + j]
        if crashed[b]:
            t_crash[b] = t_next


@numba.njit(cache=True)
def min_separation(blk, n, best):
    """The smaller of ``best`` and the closest centre-to-centre distance of lanes
    ``0 .. n-1``, m."""
    L = LANES
    for a in range(n):
        for b in range(a + 1, n):
            d = 0.0
            for i in range(3):
                d += (blk[i * L + a] - blk[i * L + b]) ** 2
            d = math.sqrt(d)
            if d < best:
                best = d
    return best

"""The closed loop, written once: lanes of vehicles flown tick by tick from stages (numba).

:func:`fly_lanes` flies a block of lanes (at most ``LANES``; structure of arrays, the layout of
:mod:`quad_sim.core.dynamics`) at the graph's rates. One controller tick:

1. for each lane in the air (:func:`lane_pass` below): the path of the last tick's motion, the
   end of its flight (time limit, crash), its clearance and collision against the true shapes
   (:func:`lane_clearance`, skipped when provably unchanged), its trajectory sample, at scan
   instants its LiDAR scan into its local map (:func:`scan_lane`), at planner instants the
   progress rule, and the sines and cosines of its attitude;
2. at planner instants, every lane's planner (:func:`plan_lanes`);
3. the controller (:func:`control_lanes`), the physics (:func:`integrate_lanes`) and the crash
   check (:func:`crash_check`).

What varies is an input, never a copy of the loop:

- ``Sensing.lidar``: the planner flies on the true shapes, or on its own simulated LiDAR and
  local map (the planner node's kernels), one map per lane;
- ``Loop.group``: the lanes are independent flights (a lane leaves the block when its flight
  ends), or the vehicles of one multi-vehicle test (each hears the others as neighbours one
  odometry period late, the LiDAR sees them as bodies, and all fly until every one has
  reached, or the time is up; a crashed vehicle lies on the ground, rotors idle);
- ``Loop.exact``: the physics of :func:`quad_sim.core.dynamics.rk4_lanes` (vectorised), or
  :func:`quad_sim.core.dynamics.rk4_lanes_exact` (``math.sin`` at every stage, the arithmetic
  of ``rk4_steps_ground``).

Kernels take their arrays as the named bundles below; :func:`fly_blocks` spreads blocks over
the cores. Results are the ``RES_*`` vectors of :mod:`apf_experiments.sim.results`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from apf_experiments.sim.results import (
    SW_MIN_SEP,
    SW_RECORDS,
    SW_SIZE,
    SW_T_END,
    TRAJ_COLS,
    TRAJ_T,
    TRAJ_VX,
    TRAJ_X,
    block_result,
)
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
from apf_msgs_py.core.progress import M_SIZE, REACHED, TRACKING, progress_reset, progress_update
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
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    ground_filter,
    robust_command_swarm_sets,
    robust_reset,
)
from quad_controller.core.controller import control_law
from quad_controller.core.params import C_MAX_TILT
from quad_sim.core.dynamics import (
    BK_CMD,
    BK_GROUND,
    BK_IMPACT,
    BK_ROWS,
    BK_TRIG,
    FAULT_NONE,
    LANES,
    rk4_lanes,
    rk4_lanes_exact,
    rotation_matrix,
    state_fault,
)
from quad_sim.core.lidar import ranges_to_points, scan_ranges


class Loop(NamedTuple):
    """What every lane of a block shares: gains, vehicle, rules, rates and the loop's modes."""

    apf: np.ndarray
    """``ApfParams.as_array()``."""
    ctrl: np.ndarray
    """``ControllerParams.as_array()``."""
    veh: np.ndarray
    """``QuadrotorParams.as_array()``."""
    rule: np.ndarray
    """``ProgressRule.as_array()``."""
    dt_s: float
    """Physics step, s."""
    physics_per_control: int
    control_per_plan: int
    radius_m: float
    """Vehicle radius: a collision is a centre closer than it to an obstacle, m."""
    record_every: int
    """Trajectory sampling period in controller ticks (0: none)."""
    point_model: bool
    """Kinematic point model (``p' = v_cmd`` at the planner rate) instead of the 6-DOF body."""
    group: bool
    """The lanes are the vehicles of one multi-vehicle test (module docstring)."""
    exact: bool
    """Physics by ``rk4_lanes_exact`` rather than ``rk4_lanes``."""


class Lanes(NamedTuple):
    """One row per lane (flight or vehicle)."""

    states0: np.ndarray
    """(B, STATE_SIZE) start states."""
    goals: np.ndarray
    """(B, 3) validated goals, ENU m."""
    methods: np.ndarray
    """(B,) int64 ``Method`` codes."""
    time_limits: np.ndarray
    """(B,) s."""
    grounds: np.ndarray
    """(B,) ground heights, m."""


class World(NamedTuple):
    """The obstacles: lane ``b`` flies among ``rows[row_lo[b]:row_hi[b]]``, its prisms' vertex
    slices relative to ``vertices[vertex_lo[b]:vertex_hi[b]]``."""

    rows: np.ndarray
    vertices: np.ndarray
    row_lo: np.ndarray
    row_hi: np.ndarray
    vertex_lo: np.ndarray
    vertex_hi: np.ndarray


class Sensing(NamedTuple):
    """What the planner flies on."""

    lidar: bool
    """True: its simulated LiDAR and local map; False: the true shapes."""
    spec: np.ndarray
    """``LidarSpec.as_array()``."""
    mp: np.ndarray
    """``MapParams.as_array()``."""
    capacity: int
    """Cells of each lane's map."""
    scan_ticks: int
    """Controller ticks between two scans."""


class Output(NamedTuple):
    """Where :func:`fly_lanes` writes."""

    res: np.ndarray
    """(B, RES_SIZE) each lane's result vector."""
    traj: np.ndarray
    """(T, K, TRAJ_COLS): lanes ``b < T`` record up to K trajectory samples."""
    swarm: np.ndarray
    """(SW_SIZE,) the multi-vehicle figures (written with ``Loop.group``)."""


class Maps(NamedTuple):
    """Each lane's local map and tracker (leading axis: lane), from ``map_arrays``, and the
    scratch of a scan."""

    keys: np.ndarray
    pts: np.ndarray
    score: np.ndarray
    t_hit: np.ndarray
    table: np.ndarray
    meta: np.ndarray
    hard: np.ndarray
    hard_label: np.ndarray
    field_rows: np.ndarray
    tk: np.ndarray
    tk_image: np.ndarray
    tk_rows: np.ndarray
    tk_vel: np.ndarray
    tk_norm: np.ndarray
    scans: np.ndarray
    """(B,) int64 scans taken."""
    ranges: np.ndarray
    body: np.ndarray
    world: np.ndarray


class Now(NamedTuple):
    """The obstacles where they are now (moving ones moved), per lane's slice of a copy of
    ``World`` local to the block, and whether each lane's obstacles move."""

    rows: np.ndarray
    vertices: np.ndarray
    rows_now: np.ndarray
    vertices_now: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    v0: np.ndarray
    v1: np.ndarray
    moving: np.ndarray
    speed: np.ndarray
    """(B,) the fastest obstacle's speed, m/s."""


CLEARANCE_SLACK_M = 1e-9
"""Margin of the clearance skip of :func:`fly_lanes`, m: far above the rounding error of a
computed clearance (about 1e-15 of the coordinates), far below anything the figures show."""

# Rows of a block after those of rk4_lanes: what else a lane carries from tick to tick.
BK_VSP = BK_ROWS
"""3 rows: the velocity setpoint, m/s (from the planner, held between its ticks)."""
BK_YAW_REF = BK_ROWS + 3
"""1 row: the controller's yaw reference, rad."""
BK_LOOP_ROWS = BK_ROWS + 4
CARRIED = (*range(STATE_SIZE), BK_VSP, BK_VSP + 1, BK_VSP + 2, BK_YAW_REF, BK_GROUND)
"""Rows that move with a lane when the block is compacted (the others are refilled each tick)."""


@numba.njit(cache=True)
def world_now(world, nb):  # type: ignore[no-untyped-def]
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
def obstacles_at(now, b, t):  # type: ignore[no-untyped-def]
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


@numba.njit(cache=True)
def lane_clearance(now, b, t, p):  # type: ignore[no-untyped-def]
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
def new_maps(sensing, nb):  # type: ignore[no-untyped-def]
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
def lane_attitude(blk, j, point_model):  # type: ignore[no-untyped-def]
    """The body -> world rotation of lane ``j`` (identity for the point model)."""
    if point_model:
        return np.eye(3)
    L = LANES
    return rotation_matrix(blk[IPHI * L + j], blk[ITHETA * L + j], blk[IPSI * L + j])


@numba.njit(cache=True)
def others_as_neighbours(blk, n, j, radius_m, state, out):  # type: ignore[no-untyped-def]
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
def scan_lane(loop, sensing, maps, now, blk, n, j, b, t, ground):  # type: ignore[no-untyped-def]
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


class Planners(NamedTuple):
    """Each lane's planner state: the robust method's (``R_*``) and escape path, the progress
    monitor's (``M_*``), and in a group what each heard of the others (rows ``0 .. 5`` of a
    block: position and velocity one odometry period old)."""

    rstate: np.ndarray
    rpath: np.ndarray
    mstate: np.ndarray
    heard: np.ndarray
    nbrs: np.ndarray


@numba.njit(cache=True)
def plan_lanes(loop, lanes, sensing, maps, now, planners, blk, n, ids, crashed,
               t):  # type: ignore[no-untyped-def]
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
        if sensing.lidar:
            nf = map_field_rows(maps.hard[b], maps.hard_label[b], maps.meta[b], p,
                                apf[P_RO], sensing.mp[MP_VOXEL], maps.field_rows[b])
            field = maps.field_rows[b][:nf]
            hard = maps.hard[b][:maps.meta[b, MT_HARD]]
            if robust:
                v = robust_command_swarm_sets(apf, planners.rstate[b], planners.rpath[b], t, p,
                                              goal, field, no_vertices, hard, no_vertices, nbrs)
            elif loop.group:
                v = command_with_neighbours(method, apf, p, goal, field, no_vertices, nbrs)
            else:
                v = command(method, apf, p, goal, field, no_vertices)
            fov_filter(sensing.mp, sensing.spec, v)
        else:
            obs, obs_v = obstacles_at(now, b, t)
            if robust:
                v = robust_command_swarm_sets(apf, planners.rstate[b], planners.rpath[b], t, p,
                                              goal, obs, obs_v, obs, obs_v, nbrs)
            elif loop.group:
                v = command_with_neighbours(method, apf, p, goal, obs, obs_v, nbrs)
            else:
                v = command(method, apf, p, goal, obs, obs_v)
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
                  cos_tilt):  # type: ignore[no-untyped-def]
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


@numba.njit(cache=True)
def integrate_lanes(loop, blk, n, ids, crashed):  # type: ignore[no-untyped-def]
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


@numba.njit(cache=True)
def crash_check(loop, blk, n, ids, crashed, impact, fault, t_crash, prev, t_next,
                st):  # type: ignore[no-untyped-def]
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
def min_separation(blk, n, best):  # type: ignore[no-untyped-def]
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


@numba.njit(cache=True, nogil=True)
def fly_lanes(loop, lanes, world, sensing, out):  # type: ignore[no-untyped-def]
    """Fly lanes ``0 .. B-1`` (``B <= LANES``) in lockstep (the module docstring); write each
    lane's result vector into ``out.res``, trajectories into ``out.traj`` and, for a group,
    ``out.swarm``.

    Independent lanes (not ``loop.group``) leave the block when their flight ends: the last
    lane in the air moves into its place, so the vector loops only run over lanes in the air;
    flight ``b`` keeps its own goal, method, time limit, ground and obstacles.

    Clearance skip (exact): the distance from a point to a fixed set is 1-Lipschitz in the
    point, and the nearest of several obstacles moved by at most ``u`` is at most ``u`` nearer.
    So, ``c`` computed at some tick, the clearance now is at least ``c - s - v dt`` with ``s``
    the path flown since (at least the straight distance), ``v`` the fastest obstacle's speed
    and ``dt`` the time since. While that bound (less ``CLEARANCE_SLACK_M`` for rounding)
    stays at or above both the smallest clearance so far and the vehicle radius, the clearance
    now can neither lower the minimum nor be a collision, and is not computed: the minimum and
    the collision flag are exactly those of computing it every tick.
    """
    nb = lanes.states0.shape[0]
    L = LANES
    # Own copies of what the loop reads through array views: a view counts references on its
    # parent, and blocks on other cores sharing that counter would slow each other down.
    loop = Loop(loop.apf.copy(), loop.ctrl.copy(), loop.veh.copy(), loop.rule.copy(), loop.dt_s,
                loop.physics_per_control, loop.control_per_plan, loop.radius_m,
                loop.record_every, loop.point_model, loop.group, loop.exact)
    lanes = Lanes(lanes.states0, lanes.goals.copy(), lanes.methods, lanes.time_limits,
                  lanes.grounds)
    now = world_now(world, nb)
    maps = new_maps(sensing, nb)
    blk = np.zeros(BK_LOOP_ROWS * L)
    ids = np.arange(nb)  # lane -> flight; lanes 0 .. n-1 are in the air
    any_robust = False
    for b in range(nb):
        if lanes.methods[b] == ROBUST:
            any_robust = True
    planners = Planners(np.empty((nb, R_SIZE)),
                        np.empty((nb, MAX_PATH if any_robust else 1, PATH_COLS)),
                        np.empty((nb, M_SIZE)), np.zeros(6 * L), np.empty((nb, NB_COLS)))
    n_ticks = np.empty(nb, dtype=np.int64)
    control_dt = loop.dt_s * loop.physics_per_control
    for b in range(nb):
        for i in range(STATE_SIZE):
            blk[i * L + b] = lanes.states0[b, i]
        for i in range(6):
            planners.heard[i * L + b] = lanes.states0[b, i]
        blk[BK_YAW_REF * L + b] = lanes.states0[b, IPSI]
        blk[BK_GROUND * L + b] = lanes.grounds[b]
        robust_reset(planners.rstate[b], 0.0, lanes.goals[b], lanes.states0[b, 0:3])
        progress_reset(planners.mstate[b], 0.0)
        n_ticks[b] = int(math.floor(lanes.time_limits[b] / control_dt + 0.5))
    path = np.zeros(nb)
    prev = lanes.states0[:, 0:3].copy()
    min_clear = np.full(nb, np.inf)
    collided = np.zeros(nb, dtype=np.bool_)
    flight = np.full(nb, TRACKING, dtype=np.int64)
    clear_then = np.full(nb, -np.inf)  # clearance last computed, and the path and time then
    path_then = np.zeros(nb)
    t_then = np.zeros(nb)
    impact = np.full(nb, np.nan)  # crash on the ground: impact speed, m/s
    fault = np.full(nb, FAULT_NONE, dtype=np.int64)  # non-physical state
    crashed = np.zeros(nb, dtype=np.bool_)
    t_crash = np.zeros(nb)
    records = np.zeros(nb, dtype=np.int64)
    traj = out.traj
    tan_tilt = math.tan(loop.ctrl[C_MAX_TILT])
    cos_tilt = math.cos(loop.ctrl[C_MAX_TILT])
    min_sep = math.inf
    p = np.empty(3)
    st = np.empty(STATE_SIZE)
    n = nb
    tick = 0
    t = 0.0
    while n > 0:
        t = tick * control_dt
        if loop.group and tick > n_ticks[0]:  # the group's time is up
            t = n_ticks[0] * control_dt
            break
        plan_tick = tick % loop.control_per_plan == 0
        scan_tick = sensing.lidar and tick % sensing.scan_ticks == 0
        j = 0
        while j < n:
            b = ids[j]
            for i in range(3):
                p[i] = blk[i * L + j]
            if tick > 0:  # the path of the last tick's motion
                path[b] += math.sqrt((p[0] - prev[b, 0]) ** 2 + (p[1] - prev[b, 1]) ** 2
                                     + (p[2] - prev[b, 2]) ** 2)
                prev[b, 0] = p[0]
                prev[b, 1] = p[1]
                prev[b, 2] = p[2]
            # flown through its last tick, or crashed (a group's crashed vehicles stay)
            done = not loop.group and (tick > n_ticks[b] or crashed[b])
            t_end = t_crash[b] if crashed[b] else n_ticks[b] * control_dt
            if not done:
                bound = (clear_then[b] - (path[b] - path_then[b])
                         - now.speed[b] * (t - t_then[b]) - CLEARANCE_SLACK_M)
                if not crashed[b] and (not bound >= min_clear[b]
                                       or not bound >= loop.radius_m):
                    clear = lane_clearance(now, b, t, p)
                    clear_then[b] = clear
                    path_then[b] = path[b]
                    t_then[b] = t
                    if clear < min_clear[b]:
                        min_clear[b] = clear
                    if clear < loop.radius_m:
                        collided[b] = True
                if loop.record_every > 0 and tick % loop.record_every == 0 \
                        and b < traj.shape[0] and records[b] < traj.shape[1]:
                    k = records[b]
                    traj[b, k, TRAJ_T] = t
                    for i in range(3):
                        traj[b, k, TRAJ_X + i] = p[i]
                        traj[b, k, TRAJ_VX + i] = blk[(IVX + i) * L + j]
                    records[b] += 1
                if scan_tick and not crashed[b]:
                    scan_lane(loop, sensing, maps, now, blk, n, j, b, t, lanes.grounds[b])
                if plan_tick and not crashed[b]:  # the progress rule (the command follows)
                    vx = blk[IVX * L + j]
                    vy = blk[IVY * L + j]
                    vz = blk[IVZ * L + j]
                    goal = lanes.goals[b]
                    dist = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2
                                     + (p[2] - goal[2]) ** 2)
                    speed = math.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
                    flight[b] = progress_update(planners.mstate[b], loop.rule, t, dist, speed)
                    if not loop.group and (flight[b] == REACHED or tick == n_ticks[b]):
                        done = True
                        t_end = t
            if done:
                for i in range(STATE_SIZE):
                    st[i] = blk[i * L + j]
                block_result(out.res[b], st, lanes.goals[b], flight[b], collided[b],
                             planners.mstate[b], path[b], min_clear[b], records[b], t_end,
                             planners.rstate[b], lanes.methods[b] == ROBUST, impact[b],
                             fault[b])
                n -= 1
                if j < n:  # the last lane in the air takes this one's place
                    for i in CARRIED:
                        blk[i * L + j] = blk[i * L + n]
                    ids[j] = ids[n]
                continue
            if not loop.point_model:  # (read first: each sin, cos pair is then one sincos)
                phi = blk[IPHI * L + j]
                theta = blk[ITHETA * L + j]
                psi = blk[IPSI * L + j]
                sph = math.sin(phi)
                cph = math.cos(phi)
                sth = math.sin(theta)
                cth = math.cos(theta)
                sps = math.sin(psi)
                cps = math.cos(psi)
                blk[BK_TRIG * L + j] = sph
                blk[(BK_TRIG + 1) * L + j] = cph
                blk[(BK_TRIG + 2) * L + j] = sth
                blk[(BK_TRIG + 3) * L + j] = cth
                blk[(BK_TRIG + 4) * L + j] = sps
                blk[(BK_TRIG + 5) * L + j] = cps
            j += 1
        if loop.group:
            min_sep = min_separation(blk, n, min_sep)
            if plan_tick:  # every vehicle that has not crashed has reached, or time is up
                every = True
                for b in range(nb):
                    if not crashed[b] and flight[b] != REACHED:
                        every = False
                if every or tick == n_ticks[0]:
                    break
        if plan_tick and n > 0:
            plan_lanes(loop, lanes, sensing, maps, now, planners, blk, n, ids, crashed, t)
        if loop.group:  # what the planners hear at the next tick
            for i in range(6):
                for j in range(n):
                    planners.heard[i * L + j] = blk[i * L + j]
        if not loop.point_model and n > 0:
            control_lanes(blk, n, loop.ctrl, loop.veh, control_dt, tan_tilt, cos_tilt)
            integrate_lanes(loop, blk, n, ids, crashed)
            crash_check(loop, blk, n, ids, crashed, impact, fault, t_crash, prev,
                        (tick + 1) * control_dt, st)
        tick += 1
    if loop.group:
        for b in range(nb):
            for i in range(STATE_SIZE):
                st[i] = blk[i * L + b]
            block_result(out.res[b], st, lanes.goals[b], flight[b], collided[b],
                         planners.mstate[b], path[b], min_clear[b], records[b],
                         t_crash[b] if crashed[b] else t, planners.rstate[b],
                         lanes.methods[b] == ROBUST, impact[b], fault[b])
        out.swarm[SW_MIN_SEP] = min_sep
        out.swarm[SW_T_END] = t
        out.swarm[SW_RECORDS] = records[0] if nb > 0 else 0


@numba.njit(cache=True, parallel=True)
def fly_blocks(loop, lanes, world, sensing, res, block):  # type: ignore[no-untyped-def]
    """:func:`fly_lanes` over blocks of ``block`` independent lanes (no trajectories), the
    blocks spread over the cores; each lane's result vector into ``res`` (B, RES_SIZE)."""
    n = lanes.states0.shape[0]
    for k in numba.prange((n + block - 1) // block):
        lo = k * block
        hi = min(n, lo + block)
        fly_lanes(loop,
                  Lanes(lanes.states0[lo:hi], lanes.goals[lo:hi], lanes.methods[lo:hi],
                        lanes.time_limits[lo:hi], lanes.grounds[lo:hi]),
                  World(world.rows, world.vertices, world.row_lo[lo:hi], world.row_hi[lo:hi],
                        world.vertex_lo[lo:hi], world.vertex_hi[lo:hi]),
                  sensing, Output(res[lo:hi], np.empty((0, 0, TRAJ_COLS)), np.empty(SW_SIZE)))


"""The closed loop, written once: lanes of vehicles flown tick by tick from stages (numba).

:func:`fly_lanes` flies a block of lanes (at most ``LANES``; structure of arrays, the layout of
:mod:`quad_sim.core.dynamics`) at the graph's rates. One controller tick:

1. for each lane in the air: the path of the last tick's motion, the end of its flight (time
   limit, crash), its clearance and collision against the true shapes (:func:`lane_clearance`,
   skipped when provably unchanged), its trajectory sample, at scan instants its LiDAR scan
   into its local map (:func:`scan_lane`), at planner instants the progress rule, and the sines
   and cosines of its attitude;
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

The stages are the kernels of :mod:`apf_experiments.sim.stages`; they and the loop take their
arrays as the named bundles of :mod:`apf_experiments.sim.bundles`; :func:`fly_blocks` spreads
blocks over the cores. Results are the ``RES_*`` vectors of :mod:`apf_experiments.sim.results`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_experiments.sim.bundles import (
    BK_LOOP_ROWS,
    BK_YAW_REF,
    CARRIED,
    CLEARANCE_SLACK_M,
    Lanes,
    Loop,
    Output,
    Planners,
    World,
)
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
from apf_experiments.sim.stages import (
    control_lanes,
    crash_check,
    integrate_lanes,
    lane_clearance,
    min_separation,
    new_maps,
    plan_lanes,
    scan_lane,
    world_now,
)
from apf_msgs_py.core.progress import M_SIZE, REACHED, TRACKING, progress_reset, progress_update
from apf_msgs_py.core.vehicle import (
    IPHI,
    IPSI,
    ITHETA,
    IVX,
    IVY,
    IVZ,
    STATE_SIZE,
)
from apf_planner.core.fields import (
    NB_COLS,
    ROBUST,
)
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    robust_reset,
)
from quad_controller.core.params import C_MAX_TILT
from quad_sim.core.dynamics import (
    BK_GROUND,
    BK_TRIG,
    FAULT_NONE,
    LANES,
)


@numba.njit(cache=True, nogil=True)
def fly_lanes(loop, lanes, world, sensing, out):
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
def fly_blocks(loop, lanes, world, sensing, res, block):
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

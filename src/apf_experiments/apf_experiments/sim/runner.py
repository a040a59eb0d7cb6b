"""In-process flights: planner core -> controller core -> simulator core, no ROS.

The loop runs at the graph's default rates (each a parameter of :class:`LoopRates`): physics at
1 kHz, the controller once per odometry period (250 Hz), the planner at 50 Hz, exactly as the
three nodes do in lockstep mode, so the graph and this runner agree on outcomes. A kinematic
point model (``p' = v_cmd``, integrated at the planner rate) stands beside the 6-DOF model for
comparison.

How a flight ends (:class:`Outcome`):

- ``REACHED``: the success rule of :mod:`apf_msgs_py.core.progress` (0.1 m, 0.1 m/s, held 1 s)
  within the time limit, and no collision on the way.
- ``COLLIDED``: the vehicle's centre came closer to an obstacle surface than the vehicle radius
  (0.48 m for Corke's quadrotor). The flight is not stopped there: the paper's obstacles are
  points with no body and the simulator models no contact, so ``reached`` is still reported
  (the paper's tables count such runs as reached).
- ``STUCK``: not reached at the time limit and no progress over the last stuck window.
- ``TIMEOUT``: not reached at the time limit, still making progress.
- ``CRASHED``: the vehicle hit the ground faster than ``quad_sim.core.params.CRASH_SPEED_M_S``
  (the flight ends there, ``ground_impact_m_s`` is the impact speed), or its state left the
  physically possible (:func:`quad_sim.core.dynamics.state_fault`: non-finite, a speed or a body
  rate no quadrotor reaches; ``fault`` says which). It outranks the other outcomes.

The ground (``FlightSetup.ground_z_m``, the scenario's ``ground_z_m``) is the simulator's contact
plane (:mod:`quad_sim.core.dynamics`) and, for the planner, a half-space every method's command
keeps its braking distance from (:func:`apf_planner.core.robust.ground_filter`). A start on the
ground starts landed, rotors idle; a start below it, or a goal below the ground plus
``robust_safety_radius_m``, is refused. The point model has no contact (the filter keeps its
commands off the ground).

Obstacles that carry a velocity move at it (the same motion ``quad_sim`` gives them), and the
clearance and the planner see them where they are at each tick. The ``robust`` method keeps its
state (stuck detection, escape path) across the planner ticks of a flight; it gets each
obstacle's true velocity, which is what the planner node's estimate from marker updates converges
to for constant-velocity obstacles.

:func:`fly` and :func:`fly_batch` run the loop in :func:`fly_block`, which flies up to
``LANES`` flights in lockstep with their physics vectorised over the flights; ``fly_batch`` spreads
such blocks over all cores, and a flight's result does not depend on the flights beside it (``fly``
is a block of one). :func:`fly_kernel` is the same loop written plainly for one flight, kept as
the reference: the two differ only in how the integrator finds the sines and cosines of its stage
angles (:func:`quad_sim.core.dynamics.rk4_lanes`), so they agree to rounding (test_runner checks
whole flights).

Why one module of about 730 lines (over the project's 600): most of it is numba kernels that
call one another and are compiled together (``fly_block`` calls ``control_lanes``,
``_plan_lanes``, ``_lane_clearance`` and ``block_result`` every tick; ``fly_kernel`` shares
``block_result`` and the ``RES_*``/``TRAJ_*``/``BK_*`` layouts with it), and the reference
loop is kept beside the fast one on purpose, so that a change to one is seen next to the
other. The Python side (:class:`FlightSetup`, :class:`FlightResult`, :func:`fly`,
:func:`fly_batch`) is a thin wrapper over them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum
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
    COL_VX,
    COL_VY,
    COL_VZ,
    COL_YAW,
    COL_ZMAX,
    COL_ZMIN,
    KIND_PRISM,
    ObstacleSet,
    min_clearance,
    moved_into,
    obstacle_distance,
    solid_distance,
)
from apf_msgs_py.core.progress import (
    M_REACHED,
    M_SIZE,
    OUTCOMES,
    REACHED,
    TRACKING,
    Outcome,
    ProgressRule,
    outcome_code,
    progress_reset,
    progress_update,
)
from apf_msgs_py.core.rates import LoopRates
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
    QuadrotorParams,
)
from apf_planner.core.fields import ROBUST, Method, command
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_PLANS,
    R_SIZE,
    ground_filter,
    robust_command,
    robust_reset,
)
from quad_controller.core.controller import control, control_law
from quad_controller.core.params import C_MAX_TILT, ControllerParams
from quad_sim.core.dynamics import (
    BK_CMD,
    BK_GROUND,
    BK_IMPACT,
    BK_ROWS,
    BK_TRIG,
    FAULT_NAMES,
    FAULT_NONE,
    LANES,
    initial_state,
    rk4_lanes,
    rk4_steps_ground,
    state_fault,
)
from quad_sim.core.scenario import DEFAULT_GROUND_Z_M


class Model(Enum):
    """Vehicle model of an in-process flight."""

    SIX_DOF = '6dof'
    POINT = 'point'


@dataclass(frozen=True)
class FlightSetup:
    """Everything that defines one flight besides start, goal and obstacles."""

    method: Method = Method.NEW
    model: Model = Model.SIX_DOF
    apf: ApfParams = ApfParams()
    controller: ControllerParams = ControllerParams()
    vehicle: QuadrotorParams = QuadrotorParams()
    rates: LoopRates = LoopRates()
    rule: ProgressRule = ProgressRule()
    time_limit_s: float = 60.0
    record_every_s: float = 0.02
    """Trajectory sampling period, s (0: no trajectory)."""
    ground_z_m: float = DEFAULT_GROUND_Z_M
    """Height of the ground plane, m (the scenario's ``ground_z_m``)."""


@dataclass(frozen=True)
class FlightResult:
    """The result of one flight (SI units; positions in the world ENU frame)."""

    outcome: Outcome
    reached: bool
    collided: bool
    time_to_goal_s: float | None
    final_distance_m: float
    path_length_m: float
    min_clearance_m: float
    """Smallest distance from the vehicle centre to an obstacle surface, m."""
    final_position: np.ndarray
    trajectory: np.ndarray
    """(K, TRAJ_COLS): t s, position (3,) m, velocity (3,) m/s (columns ``TRAJ_*``)."""
    sim_time_s: float
    escape_plans: int = 0
    """Escape paths the robust method planned (0 for the other methods)."""
    ground_impact_m_s: float | None = None
    """Vertical speed of the impact that crashed the flight, m/s (None: no crash on the
    ground)."""
    fault: str | None = None
    """What non-physical state ended the flight as CRASHED (``FAULT_NAMES``), None if none."""


# Layout of the kernels' result vector (one prefix, RES_; the robust method's state is R_).
RES_OUTCOME = 0       # OUTCOME_* code of apf_msgs_py.core.progress
RES_TIME_TO_GOAL = 1  # s (NaN: not reached)
RES_FINAL_DIST = 2    # m
RES_PATH = 3          # path length, m
RES_MIN_CLEAR = 4     # m
RES_COLLIDED = 5      # 1.0 or 0.0
RES_RECORDS = 6       # trajectory samples written
RES_T_END = 7         # simulated time at the end, s
RES_X, RES_Y, RES_Z = 8, 9, 10  # final position, m
RES_ESCAPES = 11      # escape plans of the robust method
RES_IMPACT = 12       # impact speed of a crash on the ground, m/s (NaN: none)
RES_FAULT = 13        # FAULT_* code of a non-physical state that ended the flight
RES_SIZE = 14

# Columns of a flight's trajectory (FlightResult.trajectory and the kernels' ``traj``).
TRAJ_T = 0            # time, s
TRAJ_X = 1            # position x, y, z (3 columns), m
TRAJ_VX = 4           # velocity vx, vy, vz (3 columns), m/s
TRAJ_COLS = 7


@numba.njit(cache=True)
def any_moving(rows):  # type: ignore[no-untyped-def]
    """Whether any obstacle row has a velocity (its positions then change with time)."""
    for i in range(rows.shape[0]):
        for k in range(COL_VX, COL_VZ + 1):
            if rows[i, k] != 0.0:
                return True
    return False


@numba.njit(cache=True)
def fly_kernel(state0, goal, method, point_model, apf_prm, ctrl_prm, veh_prm, rows, vertices,
               rule, dt_s, physics_per_control, control_per_plan, time_limit_s, radius_m,
               record_every, traj, ground_z):  # type: ignore[no-untyped-def]
    """One closed-loop flight over the ground at ``ground_z``; returns the result vector
    (RES_SIZE,), fills ``traj``.

    ``record_every`` is in controller ticks (0: no recording); ``traj`` has shape
    (K, TRAJ_COLS) and receives at most K samples. The reference loop (:func:`fly_reference`);
    :func:`fly_block` is the fast one.
    """
    state = state0.copy()
    robust = method == ROBUST
    rstate = np.empty(R_SIZE)
    rpath = np.empty((MAX_PATH if robust else 1, PATH_COLS))
    robust_reset(rstate, 0.0, goal, state0[IX:IZ + 1])
    moving = any_moving(rows)
    rows_t = rows.copy()
    vertices_t = vertices.copy()
    mstate = np.empty(M_SIZE)
    progress_reset(mstate, 0.0)
    control_dt = dt_s * physics_per_control
    plan_dt = control_dt * control_per_plan
    n_ticks = int(math.floor(time_limit_s / control_dt + 0.5))
    v_sp = np.zeros(3)
    yaw_ref = state[IPSI]
    path = 0.0
    min_clear = np.inf
    collided = False
    flight = TRACKING
    records = 0
    t = 0.0
    impact = math.nan
    fault = FAULT_NONE
    prev = state[IX:IZ + 1].copy()
    for tick in range(n_ticks + 1):
        t = tick * control_dt
        p = state[IX:IZ + 1]
        if moving:
            moved_into(rows, vertices, t, rows_t, vertices_t)
        clear = min_clearance(rows_t, vertices_t, p)
        if clear < min_clear:
            min_clear = clear
        if clear < radius_m:
            collided = True
        if record_every > 0 and tick % record_every == 0 and records < traj.shape[0]:
            traj[records, TRAJ_T] = t
            traj[records, TRAJ_X:TRAJ_X + 3] = p
            traj[records, TRAJ_VX:TRAJ_VX + 3] = state[IVX:IVZ + 1]
            records += 1
        if tick % control_per_plan == 0:
            dist = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2
                             + (p[2] - goal[2]) ** 2)
            speed = math.sqrt(state[IVX] ** 2 + state[IVY] ** 2 + state[IVZ] ** 2)
            flight = progress_update(mstate, rule, t, dist, speed)
            if flight == REACHED or tick == n_ticks:
                break
            if robust:
                v_sp = robust_command(apf_prm, rstate, rpath, t, p, goal, rows_t, vertices_t)
            else:
                v_sp = command(method, apf_prm, p, goal, rows_t, vertices_t)
            ground_filter(apf_prm, ground_z, p, v_sp)
            if point_model:
                # Kinematic model: p' = v_cmd, held over one planning period.
                state[IX:IZ + 1] = p + v_sp * plan_dt
                state[IVX:IVZ + 1] = v_sp
        if not point_model:
            rotor, yaw_ref = control(ctrl_prm, veh_prm, state, v_sp, 0.0, yaw_ref, control_dt)
            state, impact = rk4_steps_ground(state, rotor, veh_prm, dt_s, physics_per_control,
                                             ground_z)
            if math.isnan(impact):
                fault = state_fault(state)
        cur = state[IX:IZ + 1]
        path += math.sqrt((cur[0] - prev[0]) ** 2 + (cur[1] - prev[1]) ** 2
                          + (cur[2] - prev[2]) ** 2)
        prev[:] = cur
        if not math.isnan(impact) or fault != FAULT_NONE:  # crashed: the flight ends here
            t = (tick + 1) * control_dt
            break
    out = np.empty(RES_SIZE)
    block_result(out, state, goal, flight, collided, mstate, path, min_clear, records, t,
                  rstate, robust, impact, fault)
    return out


CLEARANCE_SLACK_M = 1e-9
"""Margin of the clearance skip of :func:`fly_block`, m: far above the rounding error of a
computed clearance (about 1e-15 of the coordinates), far below anything the figures show."""


# Rows of the lockstep block after those of rk4_lanes: what else a lane carries from tick to tick.
BK_VSP = BK_ROWS
"""3 rows: the velocity setpoint, m/s (from the planner, held between its ticks)."""
BK_YAW_REF = BK_ROWS + 3
"""1 row: the controller's yaw reference, rad."""
BK_LOOP_ROWS = BK_ROWS + 4
_CARRIED = (*range(STATE_SIZE), BK_VSP, BK_VSP + 1, BK_VSP + 2, BK_YAW_REF, BK_GROUND)
"""Rows that move with a lane when the block is compacted (the others are refilled each tick)."""


@numba.njit(cache=True, error_model='numpy')
def control_lanes(blk, n, ctrl_prm, veh_prm, dt_s, tan_tilt, cos_tilt):  # type: ignore[no-untyped-def]
    """The controller for lanes ``0 .. n-1`` of a lockstep block: rotor commands, clipped to
    the rotor limits as ``rk4_steps`` clips them, into rows ``BK_CMD``; new yaw references.
    Vectorised over the lanes (``control_law`` is plain arithmetic)."""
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
def fly_block(states0, goals, methods, point_model, apf_prm, ctrl_prm, veh_prm, rows,
              row_offsets, vertices, vertex_offsets, rule, dt_s, physics_per_control,
              control_per_plan, time_limits, radius_m, record_every, traj,
              out, grounds):  # type: ignore[no-untyped-def]
    """Flights ``0 .. B-1`` (``B <= LANES``) flown together in lockstep; writes their result
    vectors into ``out`` (B, RES_SIZE) and the trajectory of flight 0 into ``traj``. Flight
    ``b`` flies over the ground at ``grounds[b]`` (m); a crash ends it at the next tick.

    The same closed loop as :func:`fly_kernel`, tick for tick, with the vehicles in one block
    of lanes (structure of arrays, :mod:`quad_sim.core.dynamics`) so that the controller and the
    physics, the bulk of the work, run vectorised over the flights. Each controller tick is a
    scalar pass over the flights still in the air (path, clearance, recording, the progress
    rule at the planner's rate, the sines and cosines of the attitude), then, at planner ticks,
    :func:`_plan_lanes`, then :func:`control_lanes` and
    :func:`quad_sim.core.dynamics.rk4_lanes` for all of them. A flight that ends leaves the
    block: the last lane in the air moves into its place, so the vector loops only run over
    flights in the air. Flight ``b`` has its own goal, method and time limit, obstacles
    ``rows[row_offsets[b]:row_offsets[b + 1]]`` and vertices
    ``vertices[vertex_offsets[b]:vertex_offsets[b + 1]]`` (prism vertex slices relative to
    it, see :func:`pack_obstacle_sets`).

    Clearance skip (exact): the distance from a point to a fixed set is 1-Lipschitz in the
    point, and the nearest of several obstacles moved by at most ``u`` is at most ``u`` nearer.
    So, ``c`` computed at some tick, the clearance now is at least ``c - s - v dt`` with ``s``
    the path flown since (at least the straight distance), ``v`` the fastest obstacle's speed
    and ``dt`` the time since. While that bound (less ``CLEARANCE_SLACK_M`` for rounding)
    stays at or above both the smallest clearance so far and the vehicle radius, the clearance
    now can neither lower the minimum nor be a collision, and is not computed: the minimum and
    the collision flag are exactly those of computing it every tick.
    """
    nb = states0.shape[0]
    L = LANES
    # Own copies of what the loop reads through array views: a view counts references on its
    # parent, and blocks on other cores sharing that counter would slow each other down.
    goals = goals.copy()
    apf_prm = apf_prm.copy()
    ctrl_prm = ctrl_prm.copy()
    veh_prm = veh_prm.copy()
    rule = rule.copy()
    r_lo = row_offsets[0]
    v_lo = vertex_offsets[0]
    rows = rows[r_lo:row_offsets[nb]].copy()  # indexed from r_lo, vertices from v_lo
    vertices = vertices[v_lo:vertex_offsets[nb]].copy()
    rows_now = rows.copy()  # moving obstacles where they are now
    vertices_now = vertices.copy()
    blk = np.zeros(BK_LOOP_ROWS * L)
    ids = np.arange(nb)  # lane -> flight; lanes 0 .. n-1 are in the air
    any_robust = False
    for b in range(nb):
        if methods[b] == ROBUST:
            any_robust = True
    rstate = np.empty((nb, R_SIZE))
    rpath = np.empty((nb, MAX_PATH if any_robust else 1, PATH_COLS))
    mstate = np.empty((nb, M_SIZE))
    # per flight: whether its obstacles move, and the fastest one's speed
    moving = np.zeros(nb, dtype=np.bool_)
    obstacle_speed = np.zeros(nb)
    n_ticks = np.empty(nb, dtype=np.int64)
    control_dt = dt_s * physics_per_control
    plan_dt = control_dt * control_per_plan
    for b in range(nb):
        for i in range(row_offsets[b] - r_lo, row_offsets[b + 1] - r_lo):
            for c in range(COL_VX, COL_VZ + 1):
                if rows[i, c] != 0.0:
                    moving[b] = True
            speed = math.sqrt(rows[i, COL_VX] ** 2 + rows[i, COL_VY] ** 2 + rows[i, COL_VZ] ** 2)
            obstacle_speed[b] = max(obstacle_speed[b], speed)
        for i in range(STATE_SIZE):
            blk[i * L + b] = states0[b, i]
        blk[BK_YAW_REF * L + b] = states0[b, IPSI]
        blk[BK_GROUND * L + b] = grounds[b]
        robust_reset(rstate[b], 0.0, goals[b], states0[b, 0:3])
        progress_reset(mstate[b], 0.0)
        n_ticks[b] = int(math.floor(time_limits[b] / control_dt + 0.5))
    path = np.zeros(nb)
    prev = states0[:, 0:3].copy()
    min_clear = np.full(nb, np.inf)
    collided = np.zeros(nb, dtype=np.bool_)
    flight = np.full(nb, TRACKING, dtype=np.int64)
    clear_then = np.full(nb, -np.inf)  # clearance last computed, and the path and time then
    path_then = np.zeros(nb)
    t_then = np.zeros(nb)
    impact = np.full(nb, np.nan)  # crash on the ground: impact speed, m/s
    fault = np.full(nb, FAULT_NONE, dtype=np.int64)  # non-physical state
    crashed = np.zeros(nb, dtype=np.bool_)
    records = 0
    tan_tilt = math.tan(ctrl_prm[C_MAX_TILT])
    cos_tilt = math.cos(ctrl_prm[C_MAX_TILT])
    p = np.empty(3)
    st = np.empty(STATE_SIZE)
    n = nb
    tick = 0
    while n > 0:
        t = tick * control_dt
        plan_tick = tick % control_per_plan == 0
        j = 0
        while j < n:
            b = ids[j]
            p[0] = blk[IX * L + j]
            p[1] = blk[IY * L + j]
            p[2] = blk[IZ * L + j]
            if tick > 0:  # the path of the last tick's motion
                path[b] += math.sqrt((p[0] - prev[b, 0]) ** 2 + (p[1] - prev[b, 1]) ** 2
                                     + (p[2] - prev[b, 2]) ** 2)
                prev[b, 0] = p[0]
                prev[b, 1] = p[1]
                prev[b, 2] = p[2]
            done = tick > n_ticks[b] or crashed[b]  # flown through its last tick, or crashed
            t_end = t if crashed[b] else n_ticks[b] * control_dt
            if not done:
                bound = (clear_then[b] - (path[b] - path_then[b])
                         - obstacle_speed[b] * (t - t_then[b]) - CLEARANCE_SLACK_M)
                r0 = row_offsets[b] - r_lo
                r1 = row_offsets[b + 1] - r_lo
                v0 = vertex_offsets[b] - v_lo
                v1 = vertex_offsets[b + 1] - v_lo
                if not bound >= min_clear[b] or not bound >= radius_m:
                    if moving[b] or v1 > v0:  # moving obstacles or prisms
                        clear = _lane_clearance(rows, vertices, rows_now, vertices_now, moving[b],
                                                r0, r1, v0, v1, t, p)
                    else:  # the same loop, written out: no array crosses a call (see below)
                        clear = math.inf
                        for i in range(r0, r1):
                            d, _, _, _ = solid_distance(
                                int(rows[i, COL_KIND]), rows[i, COL_CX], rows[i, COL_CY],
                                rows[i, COL_CZ], rows[i, COL_RADIUS], rows[i, COL_HX],
                                rows[i, COL_HY], rows[i, COL_HZ], rows[i, COL_YAW],
                                rows[i, COL_ZMIN], rows[i, COL_ZMAX], p[0], p[1], p[2])
                            if d < clear:
                                clear = d
                    clear_then[b] = clear
                    path_then[b] = path[b]
                    t_then[b] = t
                    if clear < min_clear[b]:
                        min_clear[b] = clear
                    if clear < radius_m:
                        collided[b] = True
                if b == 0 and record_every > 0 and tick % record_every == 0 \
                        and records < traj.shape[0]:
                    traj[records, TRAJ_T] = t
                    traj[records, TRAJ_X:TRAJ_X + 3] = p
                    for i in range(3):
                        traj[records, TRAJ_VX + i] = blk[(IVX + i) * L + j]
                    records += 1
                if plan_tick:  # the progress rule (the command follows, for all lanes)
                    vx = blk[IVX * L + j]
                    vy = blk[IVY * L + j]
                    vz = blk[IVZ * L + j]
                    dist = math.sqrt((p[0] - goals[b, 0]) ** 2 + (p[1] - goals[b, 1]) ** 2
                                     + (p[2] - goals[b, 2]) ** 2)
                    speed = math.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
                    flight[b] = progress_update(mstate[b], rule, t, dist, speed)
                    if flight[b] == REACHED or tick == n_ticks[b]:
                        done = True
                        t_end = t
            if done:
                for i in range(STATE_SIZE):
                    st[i] = blk[i * L + j]
                block_result(out[b], st, goals[b], flight[b], collided[b], mstate[b], path[b],
                              min_clear[b], records if b == 0 else 0, t_end, rstate[b],
                              methods[b] == ROBUST, impact[b], fault[b])
                n -= 1
                if j < n:  # the last lane in the air takes this one's place
                    for i in _CARRIED:
                        blk[i * L + j] = blk[i * L + n]
                    ids[j] = ids[n]
                continue
            if not point_model:  # (read first: each sin, cos pair is then one sincos call)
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
        if plan_tick and n > 0:
            _plan_lanes(blk, n, ids, methods, point_model, apf_prm, rstate, rpath, t, goals, rows,
                        vertices, rows_now, vertices_now, moving, row_offsets, vertex_offsets,
                        plan_dt, grounds)
        if not point_model and n > 0:
            control_lanes(blk, n, ctrl_prm, veh_prm, control_dt, tan_tilt, cos_tilt)
            rk4_lanes(blk, n, veh_prm, dt_s, physics_per_control, True)
            for j in range(n):  # crashes end their flights at the next tick
                b = ids[j]
                if not math.isnan(blk[BK_IMPACT * L + j]):
                    impact[b] = blk[BK_IMPACT * L + j]
                    crashed[b] = True
                else:
                    for i in range(STATE_SIZE):
                        st[i] = blk[i * L + j]
                    fault[b] = state_fault(st)
                    crashed[b] = fault[b] != FAULT_NONE
        tick += 1


@numba.njit(cache=True)
def _lane_clearance(rows, vertices, rows_now, vertices_now, moving, r0, r1, v0, v1, t,
                    p):  # type: ignore[no-untyped-def]
    """``min_clearance`` at ``p`` of the obstacles ``r0 .. r1-1`` of a block (with vertices
    ``v0 .. v1-1``) at time ``t``: the same loop, but it neither slices the arrays nor passes
    them to a kernel for the spheres, cylinders and boxes (``solid_distance``), since in the hot
    loop of :func:`fly_block` either costs reference counting on every tick."""
    if moving:
        moved_into(rows[r0:r1], vertices[v0:v1], t, rows_now[r0:r1], vertices_now[v0:v1])
    obs = rows_now if moving else rows
    best = math.inf
    for i in range(r0, r1):
        kind = int(obs[i, COL_KIND])
        if kind == KIND_PRISM:  # its vertex slice counts from the lane's first vertex
            obs_v = vertices_now[v0:v1] if moving else vertices[v0:v1]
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
def _plan_lanes(blk, n, ids, methods, point_model, apf_prm, rstate, rpath, t, goals, rows,
                vertices, rows_now, vertices_now, moving, row_offsets,
                vertex_offsets, plan_dt, grounds):  # type: ignore[no-untyped-def]
    """A planner tick of lanes ``0 .. n-1`` of a block (flights ``ids``): the velocity setpoint
    into rows ``BK_VSP`` and, for the point model, the kinematic step. One call for the block
    (rather than one per lane: a kernel called with arrays counts references to each)."""
    L = LANES
    r_lo = row_offsets[0]
    v_lo = vertex_offsets[0]
    p = np.empty(3)
    for j in range(n):
        b = ids[j]
        for i in range(3):
            p[i] = blk[i * L + j]
        r0 = row_offsets[b] - r_lo
        r1 = row_offsets[b + 1] - r_lo
        v0 = vertex_offsets[b] - v_lo
        v1 = vertex_offsets[b + 1] - v_lo
        if moving[b]:
            obs = rows_now[r0:r1]
            obs_v = vertices_now[v0:v1]
            moved_into(rows[r0:r1], vertices[v0:v1], t, obs, obs_v)
        else:
            obs = rows[r0:r1]
            obs_v = vertices[v0:v1]
        if methods[b] == ROBUST:
            v = robust_command(apf_prm, rstate[b], rpath[b], t, p, goals[b], obs, obs_v)
        else:
            v = command(methods[b], apf_prm, p, goals[b], obs, obs_v)
        ground_filter(apf_prm, grounds[b], p, v)
        for i in range(3):
            blk[(BK_VSP + i) * L + j] = v[i]
        if point_model:
            # Kinematic model: p' = v_cmd, held over one planning period.
            for i in range(3):
                blk[i * L + j] = p[i] + v[i] * plan_dt
                blk[(3 + i) * L + j] = v[i]


@numba.njit(cache=True)
def block_result(out, state, goal, flight, collided, mstate, path, min_clear, records, t_end,
                  rstate, robust, impact, fault):  # type: ignore[no-untyped-def]
    """Fill ``out`` (RES_SIZE,) with the result vector of a finished flight (both
    :func:`fly_kernel` and :func:`fly_block` end with it)."""
    crashed = not math.isnan(impact) or fault != FAULT_NONE
    out[RES_OUTCOME] = outcome_code(flight, collided, crashed)
    out[RES_TIME_TO_GOAL] = mstate[M_REACHED]
    out[RES_FINAL_DIST] = math.sqrt((state[IX] - goal[0]) ** 2 + (state[IY] - goal[1]) ** 2
                                  + (state[IZ] - goal[2]) ** 2)
    out[RES_PATH] = path
    out[RES_MIN_CLEAR] = min_clear
    out[RES_COLLIDED] = 1.0 if collided else 0.0
    out[RES_RECORDS] = records
    out[RES_T_END] = t_end
    out[RES_X] = state[IX]
    out[RES_Y] = state[IY]
    out[RES_Z] = state[IZ]
    out[RES_ESCAPES] = rstate[R_PLANS] if robust else 0.0
    out[RES_IMPACT] = impact
    out[RES_FAULT] = fault


def flight_result(vec: np.ndarray, traj: np.ndarray) -> FlightResult:
    t_goal = float(vec[RES_TIME_TO_GOAL])
    return FlightResult(
        outcome=OUTCOMES[int(vec[RES_OUTCOME])],
        reached=not math.isnan(t_goal),
        collided=bool(vec[RES_COLLIDED]),
        time_to_goal_s=None if math.isnan(t_goal) else t_goal,
        final_distance_m=float(vec[RES_FINAL_DIST]),
        path_length_m=float(vec[RES_PATH]),
        min_clearance_m=float(vec[RES_MIN_CLEAR]),
        final_position=vec[RES_X:RES_Z + 1].copy(),
        trajectory=traj[:int(vec[RES_RECORDS])].copy(),
        sim_time_s=float(vec[RES_T_END]),
        escape_plans=int(vec[RES_ESCAPES]),
        ground_impact_m_s=None if math.isnan(vec[RES_IMPACT]) else float(vec[RES_IMPACT]),
        fault=None if int(vec[RES_FAULT]) == FAULT_NONE else FAULT_NAMES[int(vec[RES_FAULT])],
    )


def kernel_inputs(setup: FlightSetup) -> tuple:
    if not (math.isfinite(setup.time_limit_s) and setup.time_limit_s > 0.0):
        raise ValueError(f'time_limit_s must be finite and > 0, got {setup.time_limit_s!r}')
    return (int(setup.method), setup.model is Model.POINT, setup.apf.as_array(),
            setup.controller.as_array(), setup.vehicle.as_array())


def start_state(start: Sequence[float] | np.ndarray, setup: FlightSetup) -> np.ndarray:
    """The initial state at ``start``: landed (rotors idle) on the ground, hovering above it;
    ValueError for a start below the ground."""
    state = initial_state(start, 0.0, setup.vehicle)
    ground = setup.ground_z_m
    if not state[IZ] >= ground:
        raise ValueError(f'start z {state[IZ]:g} m lies below the ground at ground_z_m='
                         f'{ground:g} m')
    return initial_state(start, 0.0, setup.vehicle, landed=True) if state[IZ] == ground \
        else state


def validated_goal(goal: Sequence[float] | np.ndarray, obstacles: ObstacleSet,
          setup: FlightSetup, ground_z_m: float | None = None) -> np.ndarray:
    """``validate_goal`` with the ground (``setup``'s unless given) and the safety radius."""
    from apf_planner.core.fields import validate_goal

    return validate_goal(goal, obstacles, setup.ground_z_m if ground_z_m is None else ground_z_m,
                         setup.apf.robust_safety_radius_m)


def record_every_ticks(setup: FlightSetup) -> int:
    if setup.record_every_s <= 0.0:
        return 0
    return max(1, round(setup.record_every_s * setup.rates.control_rate_hz))


def _one_flight(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
                obstacles: ObstacleSet, setup: FlightSetup
                ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """What :func:`fly` and :func:`fly_reference` both start from: the validated start state and
    goal, the trajectory's sampling period (control ticks) and its empty buffer."""
    state0 = start_state(start, setup)
    goal3 = validated_goal(goal, obstacles, setup)
    every = record_every_ticks(setup)
    n = int(setup.time_limit_s * setup.rates.control_rate_hz) // every + 2 if every else 0
    return state0, goal3, every, np.zeros((n, TRAJ_COLS))


def fly(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
        obstacles: ObstacleSet, setup: FlightSetup | None = None) -> FlightResult:
    """Fly from ``start`` (3,) to ``goal`` (3,) (ENU m) among ``obstacles``.

    Raises:
        ValueError: a non-finite start or goal, or a goal inside an obstacle.
    """
    setup = setup or FlightSetup()
    state0, goal3, every, traj = _one_flight(start, goal, obstacles, setup)
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    out = np.empty((1, RES_SIZE))
    fly_block(state0[None, :], goal3[None, :], np.array([method]), point, apf, ctrl, veh,
              np.ascontiguousarray(obstacles.rows), np.array([0, len(obstacles)]),
              np.ascontiguousarray(obstacles.vertices),
              np.array([0, len(obstacles.vertices)]), setup.rule.as_array(),
              setup.rates.physics_dt_s, setup.rates.physics_per_control,
              setup.rates.control_per_plan, np.array([setup.time_limit_s]),
              setup.vehicle.vehicle_radius_m, every, traj, out, np.array([setup.ground_z_m]))
    return flight_result(out[0], traj)


def fly_reference(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
                  obstacles: ObstacleSet, setup: FlightSetup | None = None) -> FlightResult:
    """:func:`fly` with the plain one-flight loop :func:`fly_kernel` (``math.sin`` and
    ``math.cos`` at every RK4 stage): slower, the reference that ``fly`` is tested against."""
    setup = setup or FlightSetup()
    state0, goal3, every, traj = _one_flight(start, goal, obstacles, setup)
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    vec = fly_kernel(state0, goal3, method, point, apf, ctrl, veh, obstacles.rows,
                     obstacles.vertices, setup.rule.as_array(), setup.rates.physics_dt_s,
                     setup.rates.physics_per_control, setup.rates.control_per_plan,
                     setup.time_limit_s, setup.vehicle.vehicle_radius_m, every, traj,
                     setup.ground_z_m)
    return flight_result(vec, traj)


@numba.njit(cache=True, parallel=True)
def _fly_many(states0, goals, methods, point_model, apf_prm, ctrl_prm, veh_prm, rows,
              row_offsets, vertices, vertex_offsets, rule, dt_s, physics_per_control,
              control_per_plan, time_limits, radius_m, grounds):  # type: ignore[no-untyped-def]
    """:func:`fly_block` over blocks of ``LANES`` flights, the blocks spread over the cores."""
    n = states0.shape[0]
    out = np.empty((n, RES_SIZE))
    traj = np.empty((0, TRAJ_COLS))
    for k in numba.prange((n + LANES - 1) // LANES):
        lo = k * LANES
        hi = min(n, lo + LANES)
        fly_block(states0[lo:hi], goals[lo:hi], methods[lo:hi], point_model, apf_prm, ctrl_prm,
                  veh_prm, rows, row_offsets[lo:hi + 1], vertices, vertex_offsets[lo:hi + 1],
                  rule, dt_s, physics_per_control, control_per_plan, time_limits[lo:hi],
                  radius_m, 0, traj, out[lo:hi], grounds[lo:hi])
    return out


def pack_obstacle_sets(sets: Sequence[ObstacleSet]) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """Concatenate obstacle sets: ``(rows, row_offsets, vertices, vertex_offsets)``; set k is
    ``rows[row_offsets[k]:row_offsets[k + 1]]`` with its prisms' vertex slices relative to
    ``vertices[vertex_offsets[k]:vertex_offsets[k + 1]]`` (the offsets have ``len(sets) + 1``
    entries)."""
    rows = [s.rows for s in sets]
    verts = [s.vertices for s in sets]
    row_offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    vertex_offsets = np.concatenate([[0], np.cumsum([len(v) for v in verts])]).astype(np.int64)
    return (np.ascontiguousarray(np.concatenate(rows)) if rows else np.zeros((0, 16)),
            row_offsets,
            np.ascontiguousarray(np.concatenate(verts)) if verts else np.zeros((0, 2)),
            vertex_offsets)


def fly_batch(starts: np.ndarray, goals: np.ndarray, obstacle_sets: Sequence[ObstacleSet],
              setup: FlightSetup | None = None,
              methods: Sequence[Method] | None = None,
              time_limits_s: Sequence[float] | None = None,
              grounds_z_m: Sequence[float] | None = None) -> list[FlightResult]:
    """Many flights at once on all cores (no trajectories recorded).

    Args:
        starts, goals: (B, 3) ENU m.
        obstacle_sets: B obstacle sets.
        setup: shared gains and rates (its method and time limit are the defaults).
        methods: per-flight method (default: ``setup.method`` for all).
        time_limits_s: per-flight time limit, s (default: ``setup.time_limit_s``).
        grounds_z_m: per-flight ground height, m (default: ``setup.ground_z_m``).
    """
    setup = setup or FlightSetup()
    starts = np.asarray(starts, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    b = len(obstacle_sets)
    if starts.shape != (b, 3) or goals.shape != (b, 3):
        raise ValueError(f'starts and goals must have shape ({b}, 3), got {starts.shape} and '
                         f'{goals.shape}')
    grounds = np.full(b, float(setup.ground_z_m)) if grounds_z_m is None else \
        np.asarray(grounds_z_m, dtype=np.float64)
    if grounds.shape != (b,) or not np.all(np.isfinite(grounds)):
        raise ValueError(f'grounds_z_m must be {b} finite heights, got {grounds_z_m!r}')
    states0 = np.stack([start_state(s, replace(setup, ground_z_m=float(z)))
                        for s, z in zip(starts, grounds, strict=True)]) if b else \
        np.zeros((0, 16))
    for g, obs, z in zip(goals, obstacle_sets, grounds, strict=True):
        validated_goal(g, obs, setup, float(z))
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    meth = np.full(b, method, dtype=np.int64) if methods is None else \
        np.array([int(m) for m in methods], dtype=np.int64)
    limits = np.full(b, setup.time_limit_s) if time_limits_s is None else \
        np.asarray(time_limits_s, dtype=np.float64)
    rows, row_offsets, vertices, vertex_offsets = pack_obstacle_sets(obstacle_sets)
    # Blocks take unequal times (a block lasts as long as its longest flight): the cores take
    # them one at a time rather than in two fixed halves.
    with numba.parallel_chunksize(1):
        out = _fly_many(states0, goals, meth, point, apf, ctrl, veh, rows, row_offsets,
                        vertices, vertex_offsets, setup.rule.as_array(),
                        setup.rates.physics_dt_s, setup.rates.physics_per_control,
                        setup.rates.control_per_plan, limits, setup.vehicle.vehicle_radius_m,
                        grounds)
    empty = np.zeros((0, TRAJ_COLS))
    return [flight_result(v, empty) for v in out]

"""In-process flights of several vehicles at once: every vehicle of a test in one closed loop.

Each vehicle has its own planner (its own robust state), controller and 6-DOF body, as in the
graph, where each vehicle's planner and controller run under its namespace. Decentralised: a
vehicle's planner reads its own state, its own goal, the obstacles and its neighbours' odometry,
nothing else. The neighbours' odometry is delayed as it is over topics: the planner of a tick
sees the other vehicles as they were one odometry period before (the simulator publishes every
vehicle's odometry at the controller rate, and a planner hears a neighbour's sample after its
own), their position and velocity; the neighbour's radius is the vehicle radius.

The loop is :func:`apf_experiments.sim.runner.fly_block`'s, with these differences:

- the vehicles of one test share the block's lanes and all stay in it until the flight as a
  whole ends: a vehicle that has reached its goal keeps holding it under its planner (it is
  still an obstacle the others fly around), the way the nodes keep flying;
- the flight ends when every vehicle has reached its goal (each by the progress rule of
  :mod:`apf_msgs_py.core.progress`), or at the time limit; a vehicle that crashes lies on the
  ground, rotors idle, and the others fly on;
- every controller tick also takes the distance between the centres of every pair
  (``min_separation_m``); a pair closer than twice the vehicle radius is an agent collision.

Per vehicle the result is the single-vehicle result (:class:`FlightResult`, its own outcome,
obstacle collisions only); the flight as a whole (:class:`SwarmResult`) is REACHED only when
every vehicle reached with no collision of either kind; CRASHED if one crashed, COLLIDED if one
came within its radius of an obstacle or two came within twice the radius of each other, else
STUCK if one is stuck, else TIMEOUT.

Methods: ``robust`` uses :func:`apf_planner.core.robust.robust_command_swarm` (shared
responsibility, right-hand rule); the paper's methods see neighbours as moving point obstacles
with the vehicle's radius (:func:`apf_planner.core.fields.command_with_neighbours`).

Part of the ``apf_experiments`` core: it never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numba
import numpy as np

from apf_experiments.sim.runner import (
    BK_LOOP_ROWS,
    BK_VSP,
    BK_YAW_REF,
    RES_SIZE,
    TRAJ_COLS,
    TRAJ_T,
    TRAJ_VX,
    TRAJ_X,
    FlightResult,
    FlightSetup,
    any_moving,
    block_result,
    control_lanes,
    flight_result,
    kernel_inputs,
    record_every_ticks,
    start_state,
    validated_goal,
)
from apf_msgs_py.core.obstacles import ObstacleSet, min_clearance, moved_into
from apf_msgs_py.core.progress import (
    M_SIZE,
    REACHED,
    TRACKING,
    Outcome,
    progress_reset,
    progress_update,
)
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IVX, IX, IZ, STATE_SIZE
from apf_planner.core.fields import (
    NB_COLS,
    NB_RADIUS,
    NB_VX,
    NB_X,
    ROBUST,
    command_with_neighbours,
)
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    ground_filter,
    robust_command_swarm,
    robust_reset,
)
from quad_controller.core.params import C_MAX_TILT
from quad_sim.core.dynamics import (
    BK_CMD,
    BK_GROUND,
    BK_IMPACT,
    BK_TRIG,
    FAULT_NONE,
    LANES,
    rk4_lanes,
    state_fault,
)

MAX_VEHICLES = LANES
"""Most vehicles of one test (the lanes of one block)."""

# The swarm kernel's own result vector (SW_*), beside each vehicle's RES_* vector.
SW_MIN_SEP = 0    # closest centre-to-centre distance of any pair at any tick, m (inf for one)
SW_T_END = 1      # simulated time at the end, s
SW_RECORDS = 2    # trajectory samples written per vehicle
SW_SIZE = 3


@numba.njit(cache=True, nogil=True)
def fly_swarm_kernel(states0, goals, method, point_model, apf_prm, ctrl_prm, veh_prm, rows,
                     vertices, rule, dt_s, physics_per_control, control_per_plan, time_limit_s,
                     radius_m, record_every, traj, ground_z, out):  # type: ignore[no-untyped-def]
    """The vehicles ``0 .. N-1`` (``N <= LANES``) of one test in one closed loop over the ground
    at ``ground_z``; writes each vehicle's result vector into ``out`` (N, RES_SIZE), its
    trajectory into ``traj[k]`` (N, K, TRAJ_COLS; ``record_every`` controller ticks, 0: none)
    and returns the SW_* vector. See the module docstring."""
    nv = states0.shape[0]
    L = LANES
    robust = method == ROBUST
    blk = np.zeros(BK_LOOP_ROWS * L)
    rstate = np.empty((nv, R_SIZE))
    rpath = np.empty((nv, MAX_PATH if robust else 1, PATH_COLS))
    mstate = np.empty((nv, M_SIZE))
    moving = any_moving(rows)
    rows_t = rows.copy()
    vertices_t = vertices.copy()
    for b in range(nv):
        for i in range(STATE_SIZE):
            blk[i * L + b] = states0[b, i]
        blk[BK_YAW_REF * L + b] = states0[b, IPSI]
        blk[BK_GROUND * L + b] = ground_z
        robust_reset(rstate[b], 0.0, goals[b], states0[b, 0:3])
        progress_reset(mstate[b], 0.0)
    control_dt = dt_s * physics_per_control
    plan_dt = control_dt * control_per_plan
    n_ticks = int(math.floor(time_limit_s / control_dt + 0.5))
    # What each planner hears of the others: position and velocity one odometry period old.
    heard = np.empty((nv, 6))
    for b in range(nv):
        for i in range(6):
            heard[b, i] = states0[b, i]
    nbrs = np.empty((max(nv - 1, 0), NB_COLS))
    path = np.zeros(nv)
    prev = states0[:, 0:3].copy()
    min_clear = np.full(nv, np.inf)
    collided = np.zeros(nv, dtype=np.bool_)
    flight = np.full(nv, TRACKING, dtype=np.int64)
    impact = np.full(nv, np.nan)
    fault = np.full(nv, FAULT_NONE, dtype=np.int64)
    crashed = np.zeros(nv, dtype=np.bool_)
    t_end = np.zeros(nv)
    min_sep = np.inf
    records = 0
    tan_tilt = math.tan(ctrl_prm[C_MAX_TILT])
    cos_tilt = math.cos(ctrl_prm[C_MAX_TILT])
    p = np.empty(3)
    st = np.empty(STATE_SIZE)
    t = 0.0
    for tick in range(n_ticks + 1):
        t = tick * control_dt
        plan_tick = tick % control_per_plan == 0
        if moving:
            moved_into(rows, vertices, t, rows_t, vertices_t)
        for j in range(nv):
            if tick > 0:
                d = 0.0
                for i in range(3):
                    d += (blk[i * L + j] - prev[j, i]) ** 2
                    prev[j, i] = blk[i * L + j]
                path[j] += math.sqrt(d)
            if rows.shape[0] > 0 and not crashed[j]:
                for i in range(3):
                    p[i] = blk[i * L + j]
                clear = min_clearance(rows_t, vertices_t, p)
                if clear < min_clear[j]:
                    min_clear[j] = clear
                if clear < radius_m:
                    collided[j] = True
            if record_every > 0 and tick % record_every == 0 and records < traj.shape[1]:
                traj[j, records, TRAJ_T] = t
                for i in range(3):
                    traj[j, records, TRAJ_X + i] = blk[(IX + i) * L + j]
                    traj[j, records, TRAJ_VX + i] = blk[(IVX + i) * L + j]
        if record_every > 0 and tick % record_every == 0 and records < traj.shape[1]:
            records += 1
        for a in range(nv):
            for b in range(a + 1, nv):
                d = 0.0
                for i in range(3):
                    d += (blk[i * L + a] - blk[i * L + b]) ** 2
                d = math.sqrt(d)
                if d < min_sep:
                    min_sep = d
        if plan_tick:
            every = True
            for j in range(nv):
                if crashed[j]:
                    continue
                dist = 0.0
                speed = 0.0
                for i in range(3):
                    dist += (blk[i * L + j] - goals[j, i]) ** 2
                    speed += blk[(IVX + i) * L + j] ** 2
                flight[j] = progress_update(mstate[j], rule, t, math.sqrt(dist), math.sqrt(speed))
                if flight[j] != REACHED:
                    every = False
            if every or tick == n_ticks:
                break
            for j in range(nv):
                if crashed[j]:
                    continue
                k = 0
                for b in range(nv):
                    if b == j:
                        continue
                    for i in range(3):
                        nbrs[k, NB_X + i] = heard[b, i]
                        nbrs[k, NB_VX + i] = heard[b, 3 + i]
                    nbrs[k, NB_RADIUS] = radius_m
                    k += 1
                for i in range(3):
                    p[i] = blk[i * L + j]
                if robust:
                    v = robust_command_swarm(apf_prm, rstate[j], rpath[j], t, p, goals[j],
                                             rows_t, vertices_t, nbrs)
                else:
                    v = command_with_neighbours(method, apf_prm, p, goals[j], rows_t,
                                                vertices_t, nbrs)
                ground_filter(apf_prm, ground_z, p, v)
                for i in range(3):
                    blk[(BK_VSP + i) * L + j] = v[i]
                if point_model:
                    for i in range(3):
                        blk[i * L + j] = p[i] + v[i] * plan_dt
                        blk[(3 + i) * L + j] = v[i]
        for b in range(nv):  # what the planners hear at the next tick
            for i in range(6):
                heard[b, i] = blk[i * L + b]
        if not point_model:
            for j in range(nv):
                sph = math.sin(blk[IPHI * L + j])
                cph = math.cos(blk[IPHI * L + j])
                sth = math.sin(blk[ITHETA * L + j])
                cth = math.cos(blk[ITHETA * L + j])
                sps = math.sin(blk[IPSI * L + j])
                cps = math.cos(blk[IPSI * L + j])
                blk[BK_TRIG * L + j] = sph
                blk[(BK_TRIG + 1) * L + j] = cph
                blk[(BK_TRIG + 2) * L + j] = sth
                blk[(BK_TRIG + 3) * L + j] = cth
                blk[(BK_TRIG + 4) * L + j] = sps
                blk[(BK_TRIG + 5) * L + j] = cps
            control_lanes(blk, nv, ctrl_prm, veh_prm, control_dt, tan_tilt, cos_tilt)
            for j in range(nv):
                if crashed[j]:  # it lies on the ground, rotors idle
                    for i in range(4):
                        blk[(BK_CMD + i) * L + j] = 0.0
            rk4_lanes(blk, nv, veh_prm, dt_s, physics_per_control, True)
            for j in range(nv):
                if crashed[j]:
                    continue
                if not math.isnan(blk[BK_IMPACT * L + j]):
                    impact[j] = blk[BK_IMPACT * L + j]
                    crashed[j] = True
                else:
                    for i in range(STATE_SIZE):
                        st[i] = blk[i * L + j]
                    fault[j] = state_fault(st)
                    if fault[j] != FAULT_NONE:
                        crashed[j] = True
                        _rest(blk, j, ground_z, prev[j])
                if crashed[j]:
                    t_end[j] = (tick + 1) * control_dt
    for j in range(nv):
        for i in range(STATE_SIZE):
            st[i] = blk[i * L + j]
        block_result(out[j], st, goals[j], flight[j], collided[j], mstate[j], path[j],
                      min_clear[j], records, t_end[j] if crashed[j] else t, rstate[j], robust,
                      impact[j], fault[j])
    res = np.empty(SW_SIZE)
    res[SW_MIN_SEP] = min_sep
    res[SW_T_END] = t
    res[SW_RECORDS] = records
    return res


@numba.njit(cache=True)
def _rest(blk, j, ground_z, last):  # type: ignore[no-untyped-def]
    """Lane ``j`` left the physical states: put it at rest on the ground under ``last`` (3,),
    level, rotors stopped (a crashed vehicle is a wreck the others still see)."""
    L = LANES
    for i in range(STATE_SIZE):
        blk[i * L + j] = 0.0
    blk[IX * L + j] = last[0]
    blk[(IX + 1) * L + j] = last[1]
    blk[IZ * L + j] = ground_z


@dataclass(frozen=True)
class SwarmResult:
    """The result of one multi-vehicle flight: each vehicle's and the flight's as a whole."""

    vehicles: tuple[FlightResult, ...]
    """Each vehicle's own result (outcome, obstacle collisions, time to goal, ...)."""
    outcome: Outcome
    """The flight as a whole (module docstring)."""
    min_separation_m: float
    """Closest centre-to-centre distance of any pair at any tick, m (inf for one vehicle)."""
    agent_collided: bool
    """``min_separation_m`` below twice the vehicle radius."""
    sim_time_s: float

    @property
    def reached(self) -> bool:
        """Every vehicle reached its goal."""
        return all(v.reached for v in self.vehicles)

    @property
    def collided(self) -> bool:
        """Some vehicle came within its radius of an obstacle."""
        return any(v.collided for v in self.vehicles)

    @property
    def time_to_goal_s(self) -> float | None:
        """The last arrival, s (None unless every vehicle reached)."""
        if not self.reached:
            return None
        return max(v.time_to_goal_s for v in self.vehicles if v.time_to_goal_s is not None)

    @property
    def min_clearance_m(self) -> float:
        """The lowest clearance to an obstacle over the vehicles, m."""
        return min(v.min_clearance_m for v in self.vehicles)

    @property
    def final_distance_m(self) -> float:
        """The farthest any vehicle ended from its goal, m."""
        return max(v.final_distance_m for v in self.vehicles)

    @property
    def path_length_m(self) -> float:
        """The vehicles' paths together, m."""
        return sum(v.path_length_m for v in self.vehicles)

    @property
    def escape_plans(self) -> int:
        """The robust method's grid searches over all vehicles."""
        return sum(v.escape_plans for v in self.vehicles)


def swarm_outcome(vehicles: Sequence[FlightResult], agent_collided: bool) -> Outcome:
    """The outcome of the flight as a whole (see the module docstring)."""
    return swarm_outcome_of([v.outcome for v in vehicles], agent_collided)


def swarm_outcome_of(outcomes: Sequence[Outcome], agent_collided: bool) -> Outcome:
    """The outcome of the flight as a whole from each vehicle's (the graph's launcher judges
    with this rule too)."""
    if Outcome.CRASHED in outcomes:
        return Outcome.CRASHED
    if agent_collided or Outcome.COLLIDED in outcomes:
        return Outcome.COLLIDED
    if all(o is Outcome.REACHED for o in outcomes):
        return Outcome.REACHED
    return Outcome.STUCK if Outcome.STUCK in outcomes else Outcome.TIMEOUT


def fly_swarm(starts: Sequence[Sequence[float]] | np.ndarray,
              goals: Sequence[Sequence[float]] | np.ndarray, obstacles: ObstacleSet,
              setup: FlightSetup | None = None) -> SwarmResult:
    """Fly vehicle ``k`` from ``starts[k]`` to ``goals[k]`` (N, 3) ENU m, all at once, among
    ``obstacles``; ``setup`` as for :func:`apf_experiments.sim.runner.fly` (one method, model,
    time limit and ground for every vehicle; trajectories per vehicle when it records).

    Raises:
        ValueError: shapes, more than ``MAX_VEHICLES`` vehicles, a start below the ground, a
            non-finite point or a goal inside an obstacle.
    """
    setup = setup or FlightSetup()
    s = np.asarray(starts, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 3 or g.shape != s.shape or not 1 <= len(s) <= MAX_VEHICLES:
        raise ValueError(f'starts and goals must have the same shape (N, 3), 1 <= N <= '
                         f'{MAX_VEHICLES}; got {s.shape} and {g.shape}')
    states0 = np.stack([start_state(p, setup) for p in s])
    goals3 = np.stack([validated_goal(p, obstacles, setup) for p in g])
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    every = record_every_ticks(setup)
    k = int(setup.time_limit_s * setup.rates.control_rate_hz) // every + 2 if every else 0
    traj = np.zeros((len(s), k, TRAJ_COLS))
    out = np.empty((len(s), RES_SIZE))
    res = fly_swarm_kernel(states0, goals3, method, point, apf, ctrl, veh,
                           np.ascontiguousarray(obstacles.rows),
                           np.ascontiguousarray(obstacles.vertices), setup.rule.as_array(),
                           setup.rates.physics_dt_s, setup.rates.physics_per_control,
                           setup.rates.control_per_plan, setup.time_limit_s,
                           setup.vehicle.vehicle_radius_m, every, traj, setup.ground_z_m, out)
    vehicles = tuple(flight_result(out[j], traj[j]) for j in range(len(s)))
    min_sep = float(res[SW_MIN_SEP])
    agent = min_sep < 2.0 * setup.vehicle.vehicle_radius_m
    return SwarmResult(vehicles=vehicles, outcome=swarm_outcome(vehicles, agent),
                       min_separation_m=min_sep, agent_collided=agent,
                       sim_time_s=float(res[SW_T_END]))


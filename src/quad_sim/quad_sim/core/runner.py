"""In-process flights: planner core -> controller core -> simulator core, no ROS.

The loop runs at the graph's default rates (each a parameter of :class:`LoopRates`): physics at
1 kHz, the controller once per odometry period (250 Hz), the planner at 50 Hz, exactly as the
three nodes do in lockstep mode, so the graph and this runner agree on outcomes. A kinematic
point model (``p' = v_cmd``, integrated at the planner rate) stands beside the 6-DOF model for
comparison.

How a flight ends (:class:`Outcome`):

- ``REACHED``: the success rule of :mod:`apf_planner.core.progress` (0.1 m, 0.1 m/s, held 1 s)
  within the time limit, and no collision on the way.
- ``COLLIDED``: the vehicle's centre came closer to an obstacle surface than the vehicle radius
  (0.48 m for Corke's quadrotor). The flight is not stopped there: the paper's obstacles are
  points with no body and the simulator models no contact, so ``reached`` is still reported
  (the paper's tables count such runs as reached).
- ``STUCK``: not reached at the time limit and no progress over the last stuck window.
- ``TIMEOUT``: not reached at the time limit, still making progress.

Obstacles that carry a velocity move at it (the same motion ``quad_sim`` gives them), and the
clearance and the planner see them where they are at each tick. The ``robust`` method keeps its
state (stuck detection, escape path) across the planner ticks of a flight; it gets each
obstacle's true velocity, which is what the planner node's estimate from marker updates converges
to for constant-velocity obstacles.

The loop is one numba kernel (:func:`fly_kernel`); :func:`fly_batch` runs many scenarios with it
on all cores.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
import math

import numba
import numpy as np

from apf_planner.core.fields import Method, command
from apf_planner.core.obstacles import (
    COL_VSTART,
    COL_VX,
    COL_VZ,
    ObstacleSet,
    min_clearance,
    moved_into,
)
from apf_planner.core.params import ApfParams
from apf_planner.core.progress import (
    M_REACHED,
    M_SIZE,
    ProgressRule,
    progress_reset,
    progress_update,
)
from apf_planner.core.robust import MAX_PATH, R_PLANS, R_SIZE, robust_command, robust_reset
from quad_controller.core.controller import control
from quad_controller.core.params import ControllerParams
from quad_sim.core.dynamics import initial_state, rk4_steps
from quad_sim.core.params import QuadrotorParams


class Model(Enum):
    """Vehicle model of an in-process flight."""

    SIX_DOF = '6dof'
    POINT = 'point'


class Outcome(Enum):
    """How a flight ended (see the module docstring)."""

    REACHED = 'REACHED'
    STUCK = 'STUCK'
    COLLIDED = 'COLLIDED'
    TIMEOUT = 'TIMEOUT'


@dataclass(frozen=True)
class LoopRates:
    """Rates of the closed loop."""

    physics_dt_s: float = 0.001
    """Physics (RK4) step, s."""
    control_rate_hz: float = 250.0
    """Controller rate = odometry rate, Hz; must divide the physics rate."""
    plan_rate_hz: float = 50.0
    """Planner rate, Hz; must divide the control rate."""

    def __post_init__(self) -> None:
        for name in ('physics_dt_s', 'control_rate_hz', 'plan_rate_hz'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'LoopRates {name} must be finite and > 0, got {value!r}')
        if abs(self.physics_per_control * self.physics_dt_s * self.control_rate_hz - 1.0) > 1e-9:
            raise ValueError(f'LoopRates: control_rate_hz {self.control_rate_hz} must divide the '
                             f'physics rate {1.0 / self.physics_dt_s}')
        if abs(self.control_per_plan * self.plan_rate_hz / self.control_rate_hz - 1.0) > 1e-9:
            raise ValueError(f'LoopRates: plan_rate_hz {self.plan_rate_hz} must divide '
                             f'control_rate_hz {self.control_rate_hz}')

    @property
    def physics_per_control(self) -> int:
        """Physics steps per controller tick."""
        return max(1, round(1.0 / (self.physics_dt_s * self.control_rate_hz)))

    @property
    def control_per_plan(self) -> int:
        """Controller ticks per planner tick."""
        return max(1, round(self.control_rate_hz / self.plan_rate_hz))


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
    """(K, 7): t s, position (3,) m, velocity (3,) m/s."""
    sim_time_s: float
    escape_plans: int = 0
    """Escape paths the robust method planned (0 for the other methods)."""


# Layout of the kernel's result vector.
R_OUTCOME, R_TIME_TO_GOAL, R_FINAL_DIST, R_PATH, R_MIN_CLEAR, R_COLLIDED, R_RECORDS, R_T_END, \
    R_X, R_Y, R_Z, R_ESCAPES = range(12)
RESULT_SIZE = 12
_ROBUST = int(Method.ROBUST)
_OUTCOME_CODES = (Outcome.REACHED, Outcome.STUCK, Outcome.COLLIDED, Outcome.TIMEOUT)


@numba.njit(cache=True)
def fly_kernel(state0, goal, method, point_model, apf_prm, ctrl_prm, veh_prm, rows, vertices,
               rule, dt_s, physics_per_control, control_per_plan, time_limit_s, radius_m,
               record_every, traj):  # type: ignore[no-untyped-def]
    """One closed-loop flight; returns the result vector (RESULT_SIZE,), fills ``traj``.

    ``record_every`` is in controller ticks (0: no recording); ``traj`` has shape (K, 7) and
    receives at most K samples.
    """
    state = state0.copy()
    robust = method == _ROBUST
    rstate = np.empty(R_SIZE)
    rpath = np.empty((MAX_PATH if robust else 1, 4))
    robust_reset(rstate, 0.0, goal, state0[0:3])
    moving = False
    for i in range(rows.shape[0]):
        for k in range(COL_VX, COL_VZ + 1):
            if rows[i, k] != 0.0:
                moving = True
    rows_t = rows.copy()
    vertices_t = vertices.copy()
    mstate = np.empty(M_SIZE)
    progress_reset(mstate, 0.0)
    control_dt = dt_s * physics_per_control
    plan_dt = control_dt * control_per_plan
    n_ticks = int(math.floor(time_limit_s / control_dt + 0.5))
    v_sp = np.zeros(3)
    yaw_ref = state[8]
    path = 0.0
    min_clear = np.inf
    collided = False
    flight = 1
    records = 0
    t = 0.0
    prev = state[0:3].copy()
    for tick in range(n_ticks + 1):
        t = tick * control_dt
        p = state[0:3]
        if moving:
            moved_into(rows, vertices, t, rows_t, vertices_t)
        clear = min_clearance(rows_t, vertices_t, p)
        if clear < min_clear:
            min_clear = clear
        if clear < radius_m:
            collided = True
        if record_every > 0 and tick % record_every == 0 and records < traj.shape[0]:
            traj[records, 0] = t
            traj[records, 1:4] = p
            traj[records, 4:7] = state[3:6]
            records += 1
        if tick % control_per_plan == 0:
            dist = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2
                             + (p[2] - goal[2]) ** 2)
            speed = math.sqrt(state[3] ** 2 + state[4] ** 2 + state[5] ** 2)
            flight = progress_update(mstate, rule, t, dist, speed)
            if flight == 2 or tick == n_ticks:
                break
            if robust:
                v_sp = robust_command(apf_prm, rstate, rpath, t, p, goal, rows_t, vertices_t)
            else:
                v_sp = command(method, apf_prm, p, goal, rows_t, vertices_t)
            if point_model:
                # Kinematic model: p' = v_cmd, held over one planning period.
                state[0:3] = p + v_sp * plan_dt
                state[3:6] = v_sp
        if not point_model:
            rotor, yaw_ref = control(ctrl_prm, veh_prm, state, v_sp, 0.0, yaw_ref, control_dt)
            state = rk4_steps(state, rotor, veh_prm, dt_s, physics_per_control)
        cur = state[0:3]
        path += math.sqrt((cur[0] - prev[0]) ** 2 + (cur[1] - prev[1]) ** 2
                          + (cur[2] - prev[2]) ** 2)
        prev[:] = cur
    out = np.empty(RESULT_SIZE)
    p = state[0:3]
    if flight == 2:
        out[R_OUTCOME] = 2.0 if collided else 0.0
    elif collided:
        out[R_OUTCOME] = 2.0
    else:
        out[R_OUTCOME] = 1.0 if flight == 3 else 3.0
    out[R_TIME_TO_GOAL] = mstate[M_REACHED]
    out[R_FINAL_DIST] = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2
                                  + (p[2] - goal[2]) ** 2)
    out[R_PATH] = path
    out[R_MIN_CLEAR] = min_clear
    out[R_COLLIDED] = 1.0 if collided else 0.0
    out[R_RECORDS] = records
    out[R_T_END] = t
    out[R_X] = p[0]
    out[R_Y] = p[1]
    out[R_Z] = p[2]
    out[R_ESCAPES] = rstate[R_PLANS] if robust else 0.0
    return out


def _result(vec: np.ndarray, traj: np.ndarray) -> FlightResult:
    t_goal = float(vec[R_TIME_TO_GOAL])
    return FlightResult(
        outcome=_OUTCOME_CODES[int(vec[R_OUTCOME])],
        reached=not math.isnan(t_goal),
        collided=bool(vec[R_COLLIDED]),
        time_to_goal_s=None if math.isnan(t_goal) else t_goal,
        final_distance_m=float(vec[R_FINAL_DIST]),
        path_length_m=float(vec[R_PATH]),
        min_clearance_m=float(vec[R_MIN_CLEAR]),
        final_position=vec[R_X:R_Z + 1].copy(),
        trajectory=traj[:int(vec[R_RECORDS])].copy(),
        sim_time_s=float(vec[R_T_END]),
        escape_plans=int(vec[R_ESCAPES]),
    )


def _inputs(setup: FlightSetup) -> tuple:
    if not (math.isfinite(setup.time_limit_s) and setup.time_limit_s > 0.0):
        raise ValueError(f'time_limit_s must be finite and > 0, got {setup.time_limit_s!r}')
    return (int(setup.method), setup.model is Model.POINT, setup.apf.as_array(),
            setup.controller.as_array(), setup.vehicle.as_array())


def _record_every(setup: FlightSetup) -> int:
    if setup.record_every_s <= 0.0:
        return 0
    return max(1, round(setup.record_every_s * setup.rates.control_rate_hz))


def fly(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
        obstacles: ObstacleSet, setup: FlightSetup | None = None) -> FlightResult:
    """Fly from ``start`` (3,) to ``goal`` (3,) (ENU m) among ``obstacles``.

    Raises:
        ValueError: a non-finite start or goal, or a goal inside an obstacle.
    """
    from apf_planner.core.fields import validate_goal

    setup = setup or FlightSetup()
    state0 = initial_state(start, 0.0, setup.vehicle)
    goal3 = validate_goal(goal, obstacles)
    method, point, apf, ctrl, veh = _inputs(setup)
    every = _record_every(setup)
    n = int(setup.time_limit_s * setup.rates.control_rate_hz) // every + 2 if every else 0
    traj = np.zeros((n, 7))
    vec = fly_kernel(state0, goal3, method, point, apf, ctrl, veh, obstacles.rows,
                     obstacles.vertices, setup.rule.as_array(), setup.rates.physics_dt_s,
                     setup.rates.physics_per_control, setup.rates.control_per_plan,
                     setup.time_limit_s, setup.vehicle.vehicle_radius_m, every, traj)
    return _result(vec, traj)


@numba.njit(cache=True, parallel=True)
def _fly_many(states0, goals, methods, point_model, apf_prm, ctrl_prm, veh_prm, rows,
              row_offsets, vertices, rule, dt_s, physics_per_control, control_per_plan,
              time_limits, radius_m):  # type: ignore[no-untyped-def]
    n = states0.shape[0]
    out = np.empty((n, RESULT_SIZE))
    for b in numba.prange(n):
        traj = np.empty((0, 7))
        out[b] = fly_kernel(states0[b], goals[b], methods[b], point_model, apf_prm, ctrl_prm,
                            veh_prm, rows[row_offsets[b]:row_offsets[b + 1]], vertices, rule,
                            dt_s, physics_per_control, control_per_plan, time_limits[b],
                            radius_m, 0, traj)
    return out


def pack_obstacle_sets(sets: Sequence[ObstacleSet]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate obstacle sets: ``(rows, row_offsets (len+1,), vertices)`` with each prism's
    vertex slice rebased into the shared vertex array."""
    rows, verts, offsets = [], [], [0]
    base = 0
    for s in sets:
        r = s.rows.copy()
        r[:, COL_VSTART] += base
        rows.append(r)
        verts.append(s.vertices)
        base += len(s.vertices)
        offsets.append(offsets[-1] + len(r))
    return (np.ascontiguousarray(np.concatenate(rows)) if rows else np.zeros((0, 16)),
            np.asarray(offsets, dtype=np.int64),
            np.ascontiguousarray(np.concatenate(verts)) if verts else np.zeros((0, 2)))


def fly_batch(starts: np.ndarray, goals: np.ndarray, obstacle_sets: Sequence[ObstacleSet],
              setup: FlightSetup | None = None,
              methods: Sequence[Method] | None = None,
              time_limits_s: Sequence[float] | None = None) -> list[FlightResult]:
    """Many flights at once on all cores (no trajectories recorded).

    Args:
        starts, goals: (B, 3) ENU m.
        obstacle_sets: B obstacle sets.
        setup: shared gains and rates (its method and time limit are the defaults).
        methods: per-flight method (default: ``setup.method`` for all).
        time_limits_s: per-flight time limit, s (default: ``setup.time_limit_s``).
    """
    from apf_planner.core.fields import validate_goal

    setup = setup or FlightSetup()
    starts = np.asarray(starts, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    b = len(obstacle_sets)
    if starts.shape != (b, 3) or goals.shape != (b, 3):
        raise ValueError(f'starts and goals must have shape ({b}, 3), got {starts.shape} and '
                         f'{goals.shape}')
    states0 = np.stack([initial_state(s, 0.0, setup.vehicle) for s in starts]) if b else \
        np.zeros((0, 16))
    for g, obs in zip(goals, obstacle_sets, strict=True):
        validate_goal(g, obs)
    method, point, apf, ctrl, veh = _inputs(setup)
    meth = np.full(b, method, dtype=np.int64) if methods is None else \
        np.array([int(m) for m in methods], dtype=np.int64)
    limits = np.full(b, setup.time_limit_s) if time_limits_s is None else \
        np.asarray(time_limits_s, dtype=np.float64)
    rows, offsets, vertices = pack_obstacle_sets(obstacle_sets)
    out = _fly_many(states0, goals, meth, point, apf, ctrl, veh, rows, offsets, vertices,
                    setup.rule.as_array(), setup.rates.physics_dt_s,
                    setup.rates.physics_per_control, setup.rates.control_per_plan, limits,
                    setup.vehicle.vehicle_radius_m)
    empty = np.zeros((0, 7))
    return [_result(v, empty) for v in out]

"""The plain closed loop that whole in-process flights are compared with (test oracle).

:func:`fly_kernel` is one flight written plainly, with the scalar controller
(``quad_controller.core.controller.control``) and the scalar integrator
(``quad_sim.core.dynamics.rk4_steps_ground``, ``math.sin``/``math.cos`` at every RK4 stage),
the clearance computed every tick. :func:`apf_experiments.sim.loop.fly_lanes` must fly the
same flight: to rounding with its vectorised physics, bit for bit with ``Loop.exact``.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

import numba
import numpy as np

from apf_experiments.sim.results import (
    RES_SIZE,
    TRAJ_T,
    TRAJ_VX,
    TRAJ_X,
    FlightResult,
    block_result,
    flight_result,
)
from apf_experiments.sim.runner import (
    FlightSetup,
    Model,
    start_state,
    trajectory_buffer,
    validated_goal,
)
from apf_msgs_py.core.obstacles import COL_VX, COL_VZ, ObstacleSet, min_clearance, moved_into
from apf_msgs_py.core.progress import M_SIZE, REACHED, TRACKING, progress_reset, progress_update
from apf_msgs_py.core.vehicle import IPSI, IVX, IVY, IVZ, IX, IZ
from apf_planner.core.fields import ROBUST, command
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    ground_filter,
    robust_command,
    robust_reset,
)
from quad_controller.core.controller import control
from quad_sim.core.dynamics import FAULT_NONE, rk4_steps_ground, state_fault


@numba.njit(cache=True)
def moves(rows):
    """Whether any obstacle row has a velocity."""
    for i in range(rows.shape[0]):
        for k in range(COL_VX, COL_VZ + 1):
            if rows[i, k] != 0.0:
                return True
    return False


@numba.njit(cache=True)
def fly_kernel(state0, goal, method, point_model, apf_prm, ctrl_prm, veh_prm, rows, vertices,
               rule, dt_s, physics_per_control, control_per_plan, time_limit_s, radius_m,
               record_every, traj, ground_z):
    """One closed-loop flight over the ground at ``ground_z``; returns the result vector
    (RES_SIZE,), fills ``traj``.

    ``record_every`` is in controller ticks (0: no recording); ``traj`` has shape
    (K, TRAJ_COLS) and receives at most K samples (:func:`fly_reference` calls it).
    """
    state = state0.copy()
    robust = method == ROBUST
    rstate = np.empty(R_SIZE)
    rpath = np.empty((MAX_PATH if robust else 1, PATH_COLS))
    robust_reset(rstate, 0.0, goal, state0[IX:IZ + 1])
    moving = moves(rows)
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


def fly_reference(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
                  obstacles: ObstacleSet, setup: FlightSetup | None = None) -> FlightResult:
    """``apf_experiments.sim.runner.fly`` with the plain one-flight loop :func:`fly_kernel`:
    slower, the reference that ``fly`` is tested against."""
    setup = setup or FlightSetup()
    state0 = start_state(start, setup)
    goal3 = validated_goal(goal, obstacles, setup)
    every, traj = trajectory_buffer(setup)
    vec = fly_kernel(state0, goal3, int(setup.method), setup.model is Model.POINT,
                     setup.apf.as_array(), setup.controller.as_array(),
                     setup.vehicle.as_array(), obstacles.rows, obstacles.vertices,
                     setup.rule.as_array(), setup.rates.physics_dt_s,
                     setup.rates.physics_per_control, setup.rates.control_per_plan,
                     setup.time_limit_s, setup.vehicle.vehicle_radius_m, every, traj[0],
                     setup.ground_z_m)
    return flight_result(vec, traj[0])

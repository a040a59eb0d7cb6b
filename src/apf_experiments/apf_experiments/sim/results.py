"""What an in-process flight returns: the kernels' result vectors and their Python form.

A finished lane of :func:`apf_experiments.sim.loop.fly_lanes` writes its ``RES_*`` vector with
:func:`block_result`; :func:`flight_result` turns it, with the lane's trajectory (``TRAJ_*``
columns), into a :class:`FlightResult`. A multi-vehicle test adds the ``SW_*`` vector.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from apf_msgs_py.core.progress import M_REACHED, OUTCOMES, Outcome, outcome_code
from apf_msgs_py.core.vehicle import IX, IY, IZ
from apf_planner.core.robust import R_PLANS
from quad_sim.core.dynamics import FAULT_NAMES, FAULT_NONE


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


# Layout of a lane's result vector (one prefix, RES_; the robust method's state is R_).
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

# A multi-vehicle test's own vector (SW_*), beside each vehicle's RES_* vector.
SW_MIN_SEP = 0    # closest centre-to-centre distance of any pair at any tick, m (inf for one)
SW_T_END = 1      # simulated time at the end, s
SW_RECORDS = 2    # trajectory samples written per vehicle
SW_SIZE = 3


@numba.njit(cache=True)
def block_result(out, state, goal, flight, collided, mstate, path, min_clear, records, t_end,
                 rstate, robust, impact, fault):
    """Fill ``out`` (RES_SIZE,) with the result vector of a finished flight: its final state
    (16,), goal (3,), ``FlightState``, collision flag, progress monitor (``M_*``), path (m),
    smallest clearance (m), trajectory samples, end time (s), robust state (``R_*``, read when
    ``robust``), impact speed (m/s, NaN: none) and ``FAULT_*`` code."""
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
    """The :class:`FlightResult` of a result vector (RES_SIZE,) and its trajectory buffer
    (K, TRAJ_COLS), of which the first ``RES_RECORDS`` rows were written."""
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

"""How a flight is going (reached, stuck or still tracking) and how it ended.

One rule serves the planner node (its status topic), the in-process runner, the batch runner and
the launcher's summary, so "reached" means the same everywhere (docs/design.md, "The
experiments"):

- REACHED: within ``goal_tolerance_m`` of the goal at under ``speed_tolerance_m_s``, held for
  ``hold_s`` without a break. The time to goal is when that hold began.
- STUCK: not reached, and the distance to the goal has not improved by ``stuck_progress_m`` for
  ``stuck_window_s`` (a local minimum, a saddle, or a GNRON end point). A stuck flight may get
  going again (a 6-DOF vehicle drifting off a saddle), so STUCK is a state, not an end.

How a flight ended (:class:`Outcome`, the ``outcome`` of every run record) follows from the
last state, the crash and the collision verdicts, by :func:`outcome_code` (one definition for
the runner's kernels, the launcher's summary and the reports), in this order of precedence:

- ``CRASHED``: the flight ended on the ground after an impact faster than the simulator's crash
  speed, or in a state no quadrotor can be in (non-finite, too fast, spinning too fast); it
  outranks everything else, since the vehicle is lost whatever else happened;
- ``REACHED``: reached, and no collision on the way;
- ``COLLIDED``: the vehicle came within its radius of an obstacle surface (reached or not);
- ``STUCK``: not reached, and stuck at the end;
- ``TIMEOUT``: not reached, still making progress at the end.

The rule is a numba kernel over a small state vector so the batch runner can call it in its loop;
:class:`ReachMonitor` wraps it for Python callers. Kernels use the named integers below
(``TRACKING``, ``REACHED``, ... and ``OUTCOME_*``), never bare numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum
import math

import numba
import numpy as np

from apf_msgs_py.core.parameters import param


class FlightState(IntEnum):
    """The planner's view of the flight."""

    IDLE = 0
    TRACKING = 1
    REACHED = 2
    STUCK = 3


# FlightState as numba compile-time constants.
IDLE = int(FlightState.IDLE)
TRACKING = int(FlightState.TRACKING)
REACHED = int(FlightState.REACHED)
STUCK = int(FlightState.STUCK)


class Outcome(Enum):
    """How a flight ended (see the module docstring); the value is the run record's string."""

    REACHED = 'REACHED'
    STUCK = 'STUCK'
    COLLIDED = 'COLLIDED'
    TIMEOUT = 'TIMEOUT'
    CRASHED = 'CRASHED'


# Outcome codes of the kernels' result vectors: OUTCOMES[code] is the Outcome.
OUTCOME_REACHED = 0
OUTCOME_STUCK = 1
OUTCOME_COLLIDED = 2
OUTCOME_TIMEOUT = 3
OUTCOME_CRASHED = 4
OUTCOMES = (Outcome.REACHED, Outcome.STUCK, Outcome.COLLIDED, Outcome.TIMEOUT, Outcome.CRASHED)


@numba.njit(cache=True)
def outcome_code(state: int, collided: bool, crashed: bool = False) -> int:
    """The ``OUTCOME_*`` code of a flight that ended in FlightState ``state`` (precedence:
    crashed, collided, reached, stuck, timeout; see the module docstring)."""
    if crashed:
        return OUTCOME_CRASHED
    if collided:
        return OUTCOME_COLLIDED
    if state == REACHED:
        return OUTCOME_REACHED
    return OUTCOME_STUCK if state == STUCK else OUTCOME_TIMEOUT


def classify_outcome(state: FlightState, collided: bool, crashed: bool = False) -> Outcome:
    """How a flight ended, from its last :class:`FlightState`, the collision verdict and
    whether it crashed."""
    return OUTCOMES[outcome_code(int(state), bool(collided), bool(crashed))]


@dataclass(frozen=True)
class ProgressRule:
    """When a flight counts as reached or stuck.

    Each field is also the planner node's ``progress.*`` parameter (declared here once).
    """

    goal_tolerance_m: float = param(0.1, 1e-3, 10.0, 'distance at which the goal is reached, m')
    """Distance to the goal under which the vehicle is at the goal, m."""
    speed_tolerance_m_s: float = param(
        0.1, 1e-3, 10.0, 'speed under which the vehicle rests, m/s')
    """Speed under which the vehicle is at rest, m/s."""
    hold_s: float = param(1.0, 0.0, 60.0, 'time both must hold to count as reached, s')
    """How long both must hold without a break, s."""
    stuck_window_s: float = param(
        5.0, 0.1, 600.0, 'time without progress that means stuck, s')
    """Time without progress after which a flight is stuck, s."""
    stuck_progress_m: float = param(
        0.05, 1e-4, 10.0, 'improvement that counts as progress, m')
    """Improvement of the distance to the goal that counts as progress, m."""

    def __post_init__(self) -> None:
        for name in ('goal_tolerance_m', 'speed_tolerance_m_s', 'stuck_window_s',
                     'stuck_progress_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'ProgressRule {name} must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0.0):
            raise ValueError(f'ProgressRule hold_s must be finite and >= 0, got {self.hold_s!r}')

    def as_array(self) -> np.ndarray:
        """Packed for :func:`progress_update` (float64, indexed by the ``PR_*`` constants)."""
        out = np.empty(PR_SIZE, dtype=np.float64)
        out[PR_GOAL_TOL] = self.goal_tolerance_m
        out[PR_SPEED_TOL] = self.speed_tolerance_m_s
        out[PR_HOLD] = self.hold_s
        out[PR_STUCK_WINDOW] = self.stuck_window_s
        out[PR_STUCK_PROGRESS] = self.stuck_progress_m
        return out


# Layout of ProgressRule.as_array().
PR_GOAL_TOL = 0
PR_SPEED_TOL = 1
PR_HOLD = 2
PR_STUCK_WINDOW = 3
PR_STUCK_PROGRESS = 4
PR_SIZE = 5

# Layout of the monitor state vector.
M_BEST = 0       # best distance to the goal so far, m
M_T_BEST = 1     # time of the last progress, s
M_HOLD = 2       # start of the current at-goal hold, s (NaN when not at the goal)
M_REACHED = 3    # time to goal, s (NaN until reached)
M_SIZE = 4


@numba.njit(cache=True)
def progress_reset(mstate: np.ndarray, t_s: float) -> None:
    """Start watching a new goal at time ``t_s``."""
    mstate[M_BEST] = np.inf
    mstate[M_T_BEST] = t_s
    mstate[M_HOLD] = np.nan
    mstate[M_REACHED] = np.nan


@numba.njit(cache=True)
def progress_update(mstate: np.ndarray, rule: np.ndarray, t_s: float, distance_m: float,
                    speed_m_s: float) -> int:
    """Feed one sample; return the :class:`FlightState` value (TRACKING, REACHED or STUCK).

    Once reached, a flight stays reached (the time to goal is kept).
    """
    if not np.isnan(mstate[M_REACHED]):
        return REACHED
    if distance_m < mstate[M_BEST] - rule[PR_STUCK_PROGRESS]:
        mstate[M_BEST] = distance_m
        mstate[M_T_BEST] = t_s
    if distance_m < rule[PR_GOAL_TOL] and speed_m_s < rule[PR_SPEED_TOL]:
        if np.isnan(mstate[M_HOLD]):
            mstate[M_HOLD] = t_s
        if t_s - mstate[M_HOLD] >= rule[PR_HOLD]:
            mstate[M_REACHED] = mstate[M_HOLD]
            return REACHED
    else:
        mstate[M_HOLD] = np.nan
    if t_s - mstate[M_T_BEST] > rule[PR_STUCK_WINDOW]:
        return STUCK
    return TRACKING


class ReachMonitor:
    """Python wrapper of the progress rule for one goal at a time.

    The time to goal counts from the goal's acceptance (``reset``), whatever the clock's origin:
    a goal accepted at 30 s and held from 35 s took 5 s. ``resume`` watches the same goal afresh
    (a hold or a pause is no lack of progress) and keeps its acceptance time.
    """

    def __init__(self, rule: ProgressRule | None = None) -> None:
        self.rule = rule if rule is not None else ProgressRule()
        self._rule = self.rule.as_array()
        self._m = np.full(M_SIZE, np.nan)  # no goal yet: nothing reached
        self.state = FlightState.IDLE
        self.accepted_s = math.nan
        """When the goal was accepted, s of the clock fed to :meth:`update` (NaN: no goal)."""

    def reset(self, t_s: float) -> None:
        """Start watching a new goal, accepted at ``t_s``."""
        progress_reset(self._m, float(t_s))
        self.accepted_s = float(t_s)
        self.state = FlightState.TRACKING

    def resume(self, t_s: float) -> None:
        """Watch the same goal afresh from ``t_s`` (progress and hold forgotten, the acceptance
        time kept); a monitor with no goal stays IDLE."""
        if self.state is FlightState.IDLE:
            return
        progress_reset(self._m, float(t_s))
        self.state = FlightState.TRACKING

    def clear(self) -> None:
        """No goal any more: IDLE, nothing reached."""
        self._m[:] = np.nan
        self.accepted_s = math.nan
        self.state = FlightState.IDLE

    def update(self, t_s: float, distance_m: float, speed_m_s: float) -> FlightState:
        """Feed one sample (time s, distance to goal m, speed m/s); return the state."""
        if self.state is FlightState.IDLE:
            return self.state
        self.state = FlightState(progress_update(self._m, self._rule, float(t_s),
                                                 float(distance_m), float(speed_m_s)))
        return self.state

    @property
    def time_to_goal_s(self) -> float | None:
        """From the goal's acceptance to the start of the successful hold, s (``None`` until
        reached)."""
        t = float(self._m[M_REACHED])
        return None if math.isnan(t) else t - self.accepted_s

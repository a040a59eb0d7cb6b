"""How a flight is going: reached, stuck or still tracking (DESIGN.md §5).

One rule serves the planner node (its status topic), the in-process runner, the batch runner and
the launcher's summary, so "reached" means the same everywhere:

- REACHED: within ``goal_tolerance_m`` of the goal at under ``speed_tolerance_m_s``, held for
  ``hold_s`` without a break. The time to goal is when that hold began.
- STUCK: not reached, and the distance to the goal has not improved by ``stuck_progress_m`` for
  ``stuck_window_s`` (a local minimum, a saddle, or a GNRON end point). A stuck flight may get
  going again (a 6-DOF vehicle drifting off a saddle), so STUCK is a state, not an end.

The rule is a numba kernel over a small state vector so the batch runner can call it in its loop;
:class:`ReachMonitor` wraps it for Python callers.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
import math

import numba
import numpy as np


class FlightState(IntEnum):
    """The planner's view of the flight."""

    IDLE = 0
    TRACKING = 1
    REACHED = 2
    STUCK = 3


@dataclass(frozen=True)
class ProgressRule:
    """When a flight counts as reached or stuck."""

    goal_tolerance_m: float = 0.1
    """Distance to the goal under which the vehicle is at the goal, m."""
    speed_tolerance_m_s: float = 0.1
    """Speed under which the vehicle is at rest, m/s."""
    hold_s: float = 1.0
    """How long both must hold without a break, s."""
    stuck_window_s: float = 5.0
    """Time without progress after which a flight is stuck, s."""
    stuck_progress_m: float = 0.05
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
        """Packed for :func:`progress_update`."""
        return np.array([self.goal_tolerance_m, self.speed_tolerance_m_s, self.hold_s,
                         self.stuck_window_s, self.stuck_progress_m])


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
        return 2
    if distance_m < mstate[M_BEST] - rule[4]:
        mstate[M_BEST] = distance_m
        mstate[M_T_BEST] = t_s
    if distance_m < rule[0] and speed_m_s < rule[1]:
        if np.isnan(mstate[M_HOLD]):
            mstate[M_HOLD] = t_s
        if t_s - mstate[M_HOLD] >= rule[2]:
            mstate[M_REACHED] = mstate[M_HOLD]
            return 2
    else:
        mstate[M_HOLD] = np.nan
    if t_s - mstate[M_T_BEST] > rule[3]:
        return 3
    return 1


class ReachMonitor:
    """Python wrapper of the progress rule for one goal at a time."""

    def __init__(self, rule: ProgressRule | None = None) -> None:
        self.rule = rule if rule is not None else ProgressRule()
        self._rule = self.rule.as_array()
        self._m = np.full(M_SIZE, np.nan)  # no goal yet: nothing reached
        self.state = FlightState.IDLE

    def reset(self, t_s: float) -> None:
        """Start watching a new goal."""
        progress_reset(self._m, float(t_s))
        self.state = FlightState.TRACKING

    def update(self, t_s: float, distance_m: float, speed_m_s: float) -> FlightState:
        """Feed one sample (time s, distance to goal m, speed m/s); return the state."""
        if self.state is FlightState.IDLE:
            return self.state
        self.state = FlightState(progress_update(self._m, self._rule, float(t_s),
                                                 float(distance_m), float(speed_m_s)))
        return self.state

    @property
    def time_to_goal_s(self) -> float | None:
        """When the successful hold began, s (``None`` until reached)."""
        t = float(self._m[M_REACHED])
        return None if math.isnan(t) else t

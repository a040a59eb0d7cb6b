"""The rates of the closed loop: one definition for the nodes, the runner and the reports.

The graph in lockstep and the in-process runner run the same loop: physics (RK4) at
``1 / physics_dt_s``, odometry and the controller at ``control_rate_hz``, the planner at
``plan_rate_hz``. The simulator node's ``physics_dt_s`` and ``odom_rate_hz`` and the planner
node's ``plan_rate_hz`` default to :data:`DEFAULT_RATES`; ``/clock`` goes out at
:data:`CLOCK_RATE_HZ` (the nodes time their work by odometry stamps, not by ``/clock``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math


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


DEFAULT_RATES = LoopRates()
"""The graph's and the runner's default rates."""

CLOCK_RATE_HZ = 50.0
"""Default rate of the simulator's ``/clock``, Hz (with every fifth odometry)."""

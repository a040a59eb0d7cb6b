"""APF planner core: gains, the APF field kernels, the robust method and its grid (numpy + numba,
no ROS). Obstacle geometry is the contract's (:mod:`apf_msgs_py.core.obstacles`).

Positions are world ENU (``odom``) metres, velocities m/s. See docs/architecture.md.
"""

from apf_planner.core.fields import (
    Method,
    command,
    evaluate_command,
    evaluate_potential,
    evaluate_velocity,
    evaluate_velocity_terms,
    potential,
    validate_goal,
    velocity,
    velocity_terms,
)
from apf_planner.core.params import ApfParams

__all__ = [
    "ApfParams",
    "Method",
    "command",
    "evaluate_command",
    "evaluate_potential",
    "evaluate_velocity",
    "evaluate_velocity_terms",
    "potential",
    "validate_goal",
    "velocity",
    "velocity_terms",
]

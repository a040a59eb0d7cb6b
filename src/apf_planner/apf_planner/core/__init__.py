"""APF planner core: obstacle geometry, gains and the APF field kernels (numpy + numba, no ROS).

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
from apf_planner.core.obstacles import (
    ObstacleSet,
    ObstacleSpec,
    box,
    containing_obstacle,
    contains,
    cylinder,
    min_clearance,
    prism,
    sphere,
    surface_distances,
)
from apf_planner.core.params import ApfParams

__all__ = [
    "ApfParams",
    "Method",
    "ObstacleSet",
    "ObstacleSpec",
    "box",
    "command",
    "contains",
    "containing_obstacle",
    "cylinder",
    "evaluate_command",
    "evaluate_potential",
    "evaluate_velocity",
    "evaluate_velocity_terms",
    "min_clearance",
    "potential",
    "prism",
    "sphere",
    "surface_distances",
    "validate_goal",
    "velocity",
    "velocity_terms",
]

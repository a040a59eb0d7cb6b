"""Numerical core of the quadrotor simulator (numpy + numba, no ROS).

``params`` holds Corke's vehicle (:class:`QuadrotorParams`), ``dynamics`` the 6-DOF model, its
16-element state layout and the RK4 integrator.
"""

from quad_sim.core.dynamics import (
    STATE_SIZE,
    body_velocity,
    derivative,
    initial_state,
    quaternion,
    rk4_step,
    rk4_steps,
    rotation_matrix,
)
from quad_sim.core.params import PARAMS_SIZE, QuadrotorParams

__all__ = [
    'PARAMS_SIZE',
    'QuadrotorParams',
    'STATE_SIZE',
    'body_velocity',
    'derivative',
    'initial_state',
    'quaternion',
    'rk4_step',
    'rk4_steps',
    'rotation_matrix',
]

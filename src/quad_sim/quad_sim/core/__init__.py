"""Numerical core of the quadrotor simulator (numpy + numba, no ROS).

``dynamics`` holds the 6-DOF model and the RK4 integrator, ``scenario`` the world files. The
vehicle's parameters and the state layout are the contract's (:mod:`apf_msgs_py.core.vehicle`).
"""

from quad_sim.core.dynamics import (
    body_velocity,
    derivative,
    initial_state,
    quaternion,
    rk4_step,
    rk4_steps,
    rotation_matrix,
)

__all__ = [
    'body_velocity',
    'derivative',
    'initial_state',
    'quaternion',
    'rk4_step',
    'rk4_steps',
    'rotation_matrix',
]

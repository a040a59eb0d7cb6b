"""Numerical core of the quadrotor controller (numpy + numba, no ROS).

``params`` holds the gains (:class:`ControllerParams`), ``mixer`` the control allocation of the
'+' layout, ``controller`` the velocity -> attitude -> rotor-speed cascade.
"""

from apf_msgs_py.core.vehicle import vehicle_array
from quad_controller.core.controller import control, hold_position_setpoint, wrap_angle
from quad_controller.core.mixer import (
    allocation_matrix,
    allocation_matrix_inverse,
    mix,
    rotor_speeds_to_wrench,
    unmix,
    wrench_to_rotor_speeds,
)
from quad_controller.core.params import ControllerParams

__all__ = [
    'ControllerParams',
    'allocation_matrix',
    'allocation_matrix_inverse',
    'control',
    'hold_position_setpoint',
    'mix',
    'rotor_speeds_to_wrench',
    'unmix',
    'vehicle_array',
    'wrap_angle',
    'wrench_to_rotor_speeds',
]

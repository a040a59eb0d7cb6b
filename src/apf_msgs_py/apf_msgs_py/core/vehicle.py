"""The vehicle: Corke's quadrotor, and the array layouts every package shares.

This module is the one definition of the vehicle's physical parameters (:class:`QuadrotorParams`),
of their packed layout for the kernels (the ``V_*`` indices) and of the 16-element state vector
(the ``I*`` indices). The simulator integrates it, the controller reads the same layouts (its own
*estimate* of the vehicle is a separate object in the same layout), and the in-process runner
hands the same arrays to both.

The default vehicle is Peter Corke's quadrotor from the Robotics Toolbox for MATLAB
(``mdl_quadrotor.m``, P. Corke, *Robotics, Vision and Control*, Springer, 2011/2017,
section 4.2), whose numbers come from Paul Pounds' X-4 Flyer (P. Pounds, R. Mahony and
P. Corke, "Modelling and control of a large quadrotor robot", Control Engineering Practice
18(7), 2010). It is the vehicle simulated by the paper this project implements ("Artificial
Potential Field Algorithm Implementation for Quadrotor Path Planning"); see ``docs/design.md``.

Kernels take the parameters packed as a float64 array (:meth:`QuadrotorParams.as_array`), indexed
by the ``P_*`` constants of this module.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

# Layout of QuadrotorParams.as_array(): one prefix, V_, for the packed vehicle vector.
V_MASS = 0
V_JXX = 1
V_JYY = 2
V_JZZ = 3
V_ARM = 4
V_ROTOR_RADIUS = 5
V_THRUST_COEFF = 6
V_DRAG_TORQUE_COEFF = 7
V_MAX_ROTOR_SPEED = 8
V_MIN_ROTOR_SPEED = 9
V_MOTOR_TIME_CONSTANT = 10
V_GRAVITY = 11
V_LINEAR_DRAG = 12
VEHICLE_SIZE = 13

# The 16-element state vector (float64), shared by the simulator, the controller, the runner and
# the odometry conversions:
#   0-2   IX IY IZ          position of the centre of mass in the world (ENU), m
#   3-5   IVX IVY IVZ       velocity in the world (ENU), m/s
#   6-8   IPHI ITHETA IPSI  ZYX Euler angles of the FLU body in ENU (roll, pitch, yaw), rad
#   9-11  IP IQ IR          body rates about the FLU axes, rad/s
#   12-15 IW1..IW4          actual rotor speeds (the motor-lag state), rad/s
IX, IY, IZ = 0, 1, 2
IVX, IVY, IVZ = 3, 4, 5
IPHI, ITHETA, IPSI = 6, 7, 8
IP, IQ, IR = 9, 10, 11
IW1, IW2, IW3, IW4 = 12, 13, 14, 15
STATE_SIZE = 16
ODOM_STATE_SIZE = 12
"""The part of the state that odometry carries (pose and twist: no rotor speeds)."""

POSITION = slice(IX, IZ + 1)
VELOCITY = slice(IVX, IVZ + 1)
EULER = slice(IPHI, IPSI + 1)
BODY_RATES = slice(IP, IR + 1)
ROTOR_SPEEDS = slice(IW1, IW4 + 1)


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid-body quadrotor in '+' layout (Corke's ``mdl_quadrotor``).

    Attributes:
        mass_kg: total mass m, kg.
        inertia_xx_kg_m2: body (FLU) inertia J_xx about the forward axis, kg m^2.
        inertia_yy_kg_m2: J_yy about the left axis, kg m^2.
        inertia_zz_kg_m2: J_zz about the up axis, kg m^2.
        arm_length_m: distance d from the centre of mass to each rotor axis, m.
        rotor_radius_m: rotor blade radius, m.
        thrust_coeff_n_s2: b in T_i = b w_i^2, N/(rad/s)^2.
        drag_torque_coeff_n_m_s2: k in Q_i = k w_i^2 (rotor reaction torque), N m/(rad/s)^2.
        max_rotor_speed_rad_s: upper rotor speed limit, rad/s.
        min_rotor_speed_rad_s: lower rotor speed limit, rad/s.
        motor_time_constant_s: first-order motor lag tau, s; 0 means the rotor speed follows the
            command instantly.
        gravity_m_s2: gravitational acceleration g, m/s^2.
        linear_drag_n_s_m: linear translational drag c (force -c v, world frame), N s/m.
    """

    mass_kg: float = 4.0
    inertia_xx_kg_m2: float = 0.082
    inertia_yy_kg_m2: float = 0.082
    inertia_zz_kg_m2: float = 0.149
    arm_length_m: float = 0.315
    rotor_radius_m: float = 0.165
    thrust_coeff_n_s2: float = 1.323e-5
    drag_torque_coeff_n_m_s2: float = 1.070e-7
    max_rotor_speed_rad_s: float = 1000.0
    min_rotor_speed_rad_s: float = 0.0
    motor_time_constant_s: float = 0.0
    gravity_m_s2: float = 9.81
    linear_drag_n_s_m: float = 0.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f'{name} must be a real number, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        for name in ('mass_kg', 'inertia_xx_kg_m2', 'inertia_yy_kg_m2', 'inertia_zz_kg_m2',
                     'arm_length_m', 'thrust_coeff_n_s2', 'drag_torque_coeff_n_m_s2',
                     'max_rotor_speed_rad_s', 'gravity_m_s2'):
            if getattr(self, name) <= 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('rotor_radius_m', 'min_rotor_speed_rad_s', 'motor_time_constant_s',
                     'linear_drag_n_s_m'):
            if getattr(self, name) < 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        if self.min_rotor_speed_rad_s >= self.max_rotor_speed_rad_s:
            raise ValueError(
                f'min_rotor_speed_rad_s ({self.min_rotor_speed_rad_s}) must be below '
                f'max_rotor_speed_rad_s ({self.max_rotor_speed_rad_s})')
        hover = self.hover_rotor_speed_rad_s
        if not self.min_rotor_speed_rad_s <= hover < self.max_rotor_speed_rad_s:
            raise ValueError(
                f'max_rotor_speed_rad_s ({self.max_rotor_speed_rad_s}) and '
                f'min_rotor_speed_rad_s ({self.min_rotor_speed_rad_s}) must bracket the hover '
                f'rotor speed {hover:.1f} rad/s')

    @property
    def vehicle_radius_m(self) -> float:
        """Radius of the circle enclosing the rotor discs (arm + rotor radius), m."""
        return self.arm_length_m + self.rotor_radius_m

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which the four rotors together carry the weight, rad/s."""
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff_n_s2))

    @property
    def max_thrust_n(self) -> float:
        """Total thrust with all rotors at their maximum speed, N."""
        return 4.0 * self.thrust_coeff_n_s2 * self.max_rotor_speed_rad_s ** 2

    def as_array(self) -> np.ndarray:
        """Pack for the kernels: float64 array of shape (VEHICLE_SIZE,), indexed by ``P_*``."""
        out = np.empty(VEHICLE_SIZE, dtype=np.float64)
        out[V_MASS] = self.mass_kg
        out[V_JXX] = self.inertia_xx_kg_m2
        out[V_JYY] = self.inertia_yy_kg_m2
        out[V_JZZ] = self.inertia_zz_kg_m2
        out[V_ARM] = self.arm_length_m
        out[V_ROTOR_RADIUS] = self.rotor_radius_m
        out[V_THRUST_COEFF] = self.thrust_coeff_n_s2
        out[V_DRAG_TORQUE_COEFF] = self.drag_torque_coeff_n_m_s2
        out[V_MAX_ROTOR_SPEED] = self.max_rotor_speed_rad_s
        out[V_MIN_ROTOR_SPEED] = self.min_rotor_speed_rad_s
        out[V_MOTOR_TIME_CONSTANT] = self.motor_time_constant_s
        out[V_GRAVITY] = self.gravity_m_s2
        out[V_LINEAR_DRAG] = self.linear_drag_n_s_m
        return out


def vehicle_array(vehicle: object) -> np.ndarray:
    """The vehicle model as a kernel array: ``vehicle.as_array()`` if it has one, else the
    array-like itself, checked for shape (VEHICLE_SIZE,) and finite entries.

    Raises:
        ValueError: naming ``vehicle`` if the shape or values are wrong.
    """
    as_array = getattr(vehicle, 'as_array', None)
    raw: ArrayLike = as_array() if callable(as_array) else vehicle  # type: ignore[assignment]
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'vehicle must be a QuadrotorParams or array, got {vehicle!r}') from exc
    if arr.shape != (VEHICLE_SIZE,):
        raise ValueError(f'vehicle must have shape ({VEHICLE_SIZE},), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError('vehicle must be finite')
    for idx, name in ((V_MASS, 'mass'), (V_JXX, 'Jxx'), (V_JYY, 'Jyy'), (V_JZZ, 'Jzz'),
                      (V_ARM, 'arm length'), (V_THRUST_COEFF, 'thrust coefficient'),
                      (V_DRAG_TORQUE_COEFF, 'drag-torque coefficient'),
                      (V_MAX_ROTOR_SPEED, 'max rotor speed'), (V_GRAVITY, 'gravity')):
        if arr[idx] <= 0.0:
            raise ValueError(f'vehicle {name} (index {idx}) must be > 0, got {arr[idx]}')
    if not 0.0 <= arr[V_MIN_ROTOR_SPEED] < arr[V_MAX_ROTOR_SPEED]:
        raise ValueError('vehicle min rotor speed must be in [0, max rotor speed)')
    return arr

"""Physical parameters of the simulated quadrotor.

The default vehicle is Peter Corke's quadrotor from the Robotics Toolbox for MATLAB
(``mdl_quadrotor.m``, P. Corke, *Robotics, Vision and Control*, Springer, 2011/2017,
section 4.2), whose numbers come from Paul Pounds' X-4 Flyer (P. Pounds, R. Mahony and
P. Corke, "Modelling and control of a large quadrotor robot", Control Engineering Practice
18(7), 2010). It is the vehicle simulated by the APF paper this project implements; see
``DESIGN.md`` section 4.

Kernels take the parameters packed as a float64 array (:meth:`QuadrotorParams.as_array`), indexed
by the ``P_*`` constants of this module.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

# Layout of QuadrotorParams.as_array() (quad_controller.core.params mirrors it; a test checks).
P_MASS = 0
P_JXX = 1
P_JYY = 2
P_JZZ = 3
P_ARM = 4
P_ROTOR_RADIUS = 5
P_THRUST_COEFF = 6
P_DRAG_TORQUE_COEFF = 7
P_MAX_ROTOR_SPEED = 8
P_MIN_ROTOR_SPEED = 9
P_MOTOR_TIME_CONSTANT = 10
P_GRAVITY = 11
P_LINEAR_DRAG = 12
PARAMS_SIZE = 13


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
        """Pack for the kernels: float64 array of shape (PARAMS_SIZE,), indexed by ``P_*``."""
        out = np.empty(PARAMS_SIZE, dtype=np.float64)
        out[P_MASS] = self.mass_kg
        out[P_JXX] = self.inertia_xx_kg_m2
        out[P_JYY] = self.inertia_yy_kg_m2
        out[P_JZZ] = self.inertia_zz_kg_m2
        out[P_ARM] = self.arm_length_m
        out[P_ROTOR_RADIUS] = self.rotor_radius_m
        out[P_THRUST_COEFF] = self.thrust_coeff_n_s2
        out[P_DRAG_TORQUE_COEFF] = self.drag_torque_coeff_n_m_s2
        out[P_MAX_ROTOR_SPEED] = self.max_rotor_speed_rad_s
        out[P_MIN_ROTOR_SPEED] = self.min_rotor_speed_rad_s
        out[P_MOTOR_TIME_CONSTANT] = self.motor_time_constant_s
        out[P_GRAVITY] = self.gravity_m_s2
        out[P_LINEAR_DRAG] = self.linear_drag_n_s_m
        return out

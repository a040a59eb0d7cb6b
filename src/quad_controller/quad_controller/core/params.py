"""Gains and limits of the quadrotor velocity controller, and the vehicle-model array layout.

The controller also needs a model of the vehicle (mass, inertia, rotor coefficients and limits).
It takes that as a separate float64 array in the layout of
``quad_sim.core.params.QuadrotorParams.as_array()``, so the vehicle's numbers live in one place.
The ``P_*`` indices below restate that layout (quad_sim depends on quad_controller for its
in-process runner, so quad_controller must not import quad_sim); ``test_controller.py`` checks
that the two agree.

Default gains: DESIGN.md section 4 (a working set on Corke's quadrotor: K_v = 2 1/s, acceleration
limit 4 m/s^2, attitude natural frequency 12 rad/s with damping 0.8).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

# Vehicle-model layout, identical to quad_sim.core.params (checked by a test).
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

# Layout of ControllerParams.as_array().
C_VELOCITY_GAIN = 0
C_MAX_ACCEL = 1
C_MAX_VERTICAL_ACCEL = 2
C_MAX_TILT = 3
C_ATT_WN = 4
C_ATT_ZETA = 5
C_YAW_WN = 6
C_YAW_ZETA = 7
C_POSITION_GAIN = 8
C_HOLD_MAX_SPEED = 9
C_MIN_THRUST_ACCEL = 10
C_MAX_ANGULAR_ACCEL = 11
CONTROLLER_SIZE = 12


@dataclass(frozen=True)
class ControllerParams:
    """Cascade gains (DESIGN.md section 4).

    Attributes:
        velocity_gain_1_s: K_v, desired acceleration per unit velocity error, 1/s.
        max_accel_m_s2: limit on the norm of the horizontal desired acceleration, m/s^2.
        max_vertical_accel_m_s2: limit on the magnitude of the vertical desired acceleration,
            m/s^2.
        max_tilt_rad: limit on the angle between the thrust axis and the vertical, rad.
        attitude_natural_freq_rad_s: roll/pitch loop natural frequency w_n, rad/s.
        attitude_damping: roll/pitch loop damping ratio zeta, 1.
        yaw_natural_freq_rad_s: yaw loop natural frequency, rad/s.
        yaw_damping: yaw loop damping ratio, 1.
        position_gain_1_s: position-hold gain (velocity per unit position error), 1/s.
        hold_max_speed_m_s: speed limit of the position-hold loop, m/s.
        min_thrust_accel_m_s2: lower bound on the commanded vertical specific thrust g + a_z,
            m/s^2; keeps the thrust vector pointing up (and attitude authority) in fast descents.
        max_angular_accel_rad_s2: limit on the roll and pitch angular acceleration the attitude
            PD asks for, rad/s^2. A step in the velocity setpoint is a step in the desired tilt;
            unlimited, the PD torque of that step drives the rotors into saturation (on Corke's
            vehicle the roll/pitch headroom at hover is about 26 rad/s^2).
    """

    velocity_gain_1_s: float = 2.0
    max_accel_m_s2: float = 4.0
    max_vertical_accel_m_s2: float = 4.0
    max_tilt_rad: float = float(np.deg2rad(30.0))
    attitude_natural_freq_rad_s: float = 12.0
    attitude_damping: float = 0.8
    yaw_natural_freq_rad_s: float = 4.0
    yaw_damping: float = 1.0
    position_gain_1_s: float = 2.0
    hold_max_speed_m_s: float = 1.0
    min_thrust_accel_m_s2: float = 1.0
    max_angular_accel_rad_s2: float = 20.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f'{name} must be a real number, got {value!r}')
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if self.max_tilt_rad >= 0.5 * math.pi:
            raise ValueError(f'max_tilt_rad must be below pi/2, got {self.max_tilt_rad!r}')

    def as_array(self) -> np.ndarray:
        """Pack for the kernels: float64 array (CONTROLLER_SIZE,), indexed by ``C_*``."""
        out = np.empty(CONTROLLER_SIZE, dtype=np.float64)
        out[C_VELOCITY_GAIN] = self.velocity_gain_1_s
        out[C_MAX_ACCEL] = self.max_accel_m_s2
        out[C_MAX_VERTICAL_ACCEL] = self.max_vertical_accel_m_s2
        out[C_MAX_TILT] = self.max_tilt_rad
        out[C_ATT_WN] = self.attitude_natural_freq_rad_s
        out[C_ATT_ZETA] = self.attitude_damping
        out[C_YAW_WN] = self.yaw_natural_freq_rad_s
        out[C_YAW_ZETA] = self.yaw_damping
        out[C_POSITION_GAIN] = self.position_gain_1_s
        out[C_HOLD_MAX_SPEED] = self.hold_max_speed_m_s
        out[C_MIN_THRUST_ACCEL] = self.min_thrust_accel_m_s2
        out[C_MAX_ANGULAR_ACCEL] = self.max_angular_accel_rad_s2
        return out


def vehicle_array(vehicle: object) -> np.ndarray:
    """The vehicle model as a kernel array: ``vehicle.as_array()`` if it has one, else the
    array-like itself, checked for shape (PARAMS_SIZE,) and finite entries.

    Raises:
        ValueError: naming ``vehicle`` if the shape or values are wrong.
    """
    as_array = getattr(vehicle, 'as_array', None)
    raw: ArrayLike = as_array() if callable(as_array) else vehicle  # type: ignore[assignment]
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'vehicle must be a QuadrotorParams or array, got {vehicle!r}') from exc
    if arr.shape != (PARAMS_SIZE,):
        raise ValueError(f'vehicle must have shape ({PARAMS_SIZE},), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError('vehicle must be finite')
    for idx, name in ((P_MASS, 'mass'), (P_JXX, 'Jxx'), (P_JYY, 'Jyy'), (P_JZZ, 'Jzz'),
                      (P_ARM, 'arm length'), (P_THRUST_COEFF, 'thrust coefficient'),
                      (P_DRAG_TORQUE_COEFF, 'drag-torque coefficient'),
                      (P_MAX_ROTOR_SPEED, 'max rotor speed'), (P_GRAVITY, 'gravity')):
        if arr[idx] <= 0.0:
            raise ValueError(f'vehicle {name} (index {idx}) must be > 0, got {arr[idx]}')
    if not 0.0 <= arr[P_MIN_ROTOR_SPEED] < arr[P_MAX_ROTOR_SPEED]:
        raise ValueError('vehicle min rotor speed must be in [0, max rotor speed)')
    return arr


@dataclass(frozen=True)
class VehicleModel:
    """The controller's model of the vehicle (what it believes the plant is).

    The defaults are Corke's quadrotor, the same numbers as ``quad_sim.core.params`` (a test
    checks they agree); the controller node declares each as a parameter so a run can give the
    controller a model that differs from the simulated vehicle. Fields the controller does not
    use (rotor radius, motor lag, drag) are not part of the model and pack as 0.

    Attributes:
        mass_kg: m, kg.
        inertia_xx_kg_m2, inertia_yy_kg_m2, inertia_zz_kg_m2: FLU body inertia, kg m^2.
        arm_length_m: rotor arm d, m.
        thrust_coeff_n_s2: b, N/(rad/s)^2.
        drag_torque_coeff_n_m_s2: k, N m/(rad/s)^2.
        max_rotor_speed_rad_s, min_rotor_speed_rad_s: rotor limits, rad/s.
        gravity_m_s2: g, m/s^2.
    """

    mass_kg: float = 4.0
    inertia_xx_kg_m2: float = 0.082
    inertia_yy_kg_m2: float = 0.082
    inertia_zz_kg_m2: float = 0.149
    arm_length_m: float = 0.315
    thrust_coeff_n_s2: float = 1.323e-5
    drag_torque_coeff_n_m_s2: float = 1.070e-7
    max_rotor_speed_rad_s: float = 1000.0
    min_rotor_speed_rad_s: float = 0.0
    gravity_m_s2: float = 9.81

    def __post_init__(self) -> None:
        vehicle_array(self)  # validates, naming the field

    def as_array(self) -> np.ndarray:
        """Pack in the vehicle-array layout (``P_*``), unused entries 0."""
        out = np.zeros(PARAMS_SIZE, dtype=np.float64)
        out[P_MASS] = self.mass_kg
        out[P_JXX] = self.inertia_xx_kg_m2
        out[P_JYY] = self.inertia_yy_kg_m2
        out[P_JZZ] = self.inertia_zz_kg_m2
        out[P_ARM] = self.arm_length_m
        out[P_THRUST_COEFF] = self.thrust_coeff_n_s2
        out[P_DRAG_TORQUE_COEFF] = self.drag_torque_coeff_n_m_s2
        out[P_MAX_ROTOR_SPEED] = self.max_rotor_speed_rad_s
        out[P_MIN_ROTOR_SPEED] = self.min_rotor_speed_rad_s
        out[P_GRAVITY] = self.gravity_m_s2
        return out

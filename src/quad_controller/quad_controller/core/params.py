"""Gains and limits of the quadrotor velocity controller, and the vehicle-model array layout.

The controller also needs a model of the vehicle (mass, inertia, rotor coefficients and limits).
It takes that as a separate float64 array in the layout of
``apf_msgs_py.core.vehicle.QuadrotorParams.as_array()`` (the ``V_*`` indices of that module, the
one definition of the layout). :class:`VehicleModel` is the controller's own *estimate* of the
vehicle, which defaults to the simulated vehicle's numbers and may be set apart from them.

Default gains: docs/design.md, "The vehicle" (a working set on Corke's quadrotor: K_v = 2 1/s,
acceleration limit 4 m/s^2, attitude natural frequency 12 rad/s with damping 0.8).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.core.vehicle import (
    V_ARM,
    V_DRAG_TORQUE_COEFF,
    V_GRAVITY,
    V_JXX,
    V_JYY,
    V_JZZ,
    V_MASS,
    V_MAX_ROTOR_SPEED,
    V_MIN_ROTOR_SPEED,
    V_THRUST_COEFF,
    VEHICLE_SIZE,
    QuadrotorParams,
    vehicle_array,
)

_CORKE = QuadrotorParams()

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
    """Cascade gains (docs/design.md, "The vehicle").

    Each field is also the controller node's ``gains.*`` parameter: default, range and
    description are declared here once (:func:`apf_msgs_py.core.parameters.param`).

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

    velocity_gain_1_s: float = param(2.0, 0.01, 50.0, 'K_v, acceleration per velocity error, 1/s')
    max_accel_m_s2: float = param(4.0, 0.01, 50.0, 'horizontal acceleration limit, m/s^2')
    max_vertical_accel_m_s2: float = param(4.0, 0.01, 50.0, 'vertical acceleration limit, m/s^2')
    max_tilt_rad: float = param(float(np.deg2rad(30.0)), 0.01, 1.5, 'tilt limit, rad')
    attitude_natural_freq_rad_s: float = param(12.0, 0.1, 200.0, 'roll/pitch loop w_n, rad/s')
    attitude_damping: float = param(0.8, 0.01, 10.0, 'roll/pitch loop damping ratio')
    yaw_natural_freq_rad_s: float = param(4.0, 0.1, 200.0, 'yaw loop w_n, rad/s')
    yaw_damping: float = param(1.0, 0.01, 10.0, 'yaw loop damping ratio')
    position_gain_1_s: float = param(2.0, 0.01, 50.0, 'position-hold gain, 1/s')
    hold_max_speed_m_s: float = param(1.0, 0.01, 20.0, 'position-hold speed limit, m/s')
    min_thrust_accel_m_s2: float = param(1.0, 0.01, 9.81, 'lowest vertical specific thrust, m/s^2')
    max_angular_accel_rad_s2: float = param(
        20.0, 0.1, 1000.0, 'roll/pitch angular accel limit, rad/s^2')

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


@dataclass(frozen=True)
class VehicleModel:
    """The controller's model of the vehicle (what it believes the plant is).

    The defaults are the simulated vehicle's numbers, read from
    :class:`apf_msgs_py.core.vehicle.QuadrotorParams` (not restated); the controller node
    declares each as a parameter so a run can give the controller a model that differs from the
    simulated vehicle (each field is its ``vehicle.*`` parameter, declared here once). Fields the
    controller does not use (rotor radius, motor lag, drag) are not part of the model and pack
    as 0.

    Attributes:
        mass_kg: m, kg.
        inertia_xx_kg_m2, inertia_yy_kg_m2, inertia_zz_kg_m2: FLU body inertia, kg m^2.
        arm_length_m: rotor arm d, m.
        thrust_coeff_n_s2: b, N/(rad/s)^2.
        drag_torque_coeff_n_m_s2: k, N m/(rad/s)^2.
        max_rotor_speed_rad_s, min_rotor_speed_rad_s: rotor limits, rad/s.
        gravity_m_s2: g, m/s^2.
    """

    mass_kg: float = param(_CORKE.mass_kg, 0.01, 1000.0, 'vehicle mass, kg')
    inertia_xx_kg_m2: float = param(_CORKE.inertia_xx_kg_m2, 1e-06, 100.0, 'roll inertia, kg m^2')
    inertia_yy_kg_m2: float = param(_CORKE.inertia_yy_kg_m2, 1e-06, 100.0, 'pitch inertia, kg m^2')
    inertia_zz_kg_m2: float = param(_CORKE.inertia_zz_kg_m2, 1e-06, 100.0, 'yaw inertia, kg m^2')
    arm_length_m: float = param(_CORKE.arm_length_m, 0.001, 10.0, 'rotor arm length, m')
    thrust_coeff_n_s2: float = param(
        _CORKE.thrust_coeff_n_s2, 1e-12, 1.0, 'thrust coefficient b, N/(rad/s)^2')
    drag_torque_coeff_n_m_s2: float = param(
        _CORKE.drag_torque_coeff_n_m_s2, 1e-12, 1.0, 'drag-torque coefficient k, N m/(rad/s)^2')
    max_rotor_speed_rad_s: float = param(
        _CORKE.max_rotor_speed_rad_s, 1.0, 100000.0, 'rotor speed limit, rad/s')
    min_rotor_speed_rad_s: float = param(
        _CORKE.min_rotor_speed_rad_s, 0.0, 100000.0, 'lowest rotor speed, rad/s')
    gravity_m_s2: float = param(_CORKE.gravity_m_s2, 0.0, 100.0, 'gravity, m/s^2')

    def __post_init__(self) -> None:
        vehicle_array(self)  # validates, naming the field

    def as_array(self) -> np.ndarray:
        """Pack in the vehicle-array layout (``V_*``), unused entries 0."""
        out = np.zeros(VEHICLE_SIZE, dtype=np.float64)
        out[V_MASS] = self.mass_kg
        out[V_JXX] = self.inertia_xx_kg_m2
        out[V_JYY] = self.inertia_yy_kg_m2
        out[V_JZZ] = self.inertia_zz_kg_m2
        out[V_ARM] = self.arm_length_m
        out[V_THRUST_COEFF] = self.thrust_coeff_n_s2
        out[V_DRAG_TORQUE_COEFF] = self.drag_torque_coeff_n_m_s2
        out[V_MAX_ROTOR_SPEED] = self.max_rotor_speed_rad_s
        out[V_MIN_ROTOR_SPEED] = self.min_rotor_speed_rad_s
        out[V_GRAVITY] = self.gravity_m_s2
        return out


@dataclass(frozen=True)
class ControllerNodeParams:
    """The controller node's own parameters (besides its gains and its vehicle model)."""

    setpoint_timeout_s: float = param(
        0.5, 0.0, 60.0, 'hold position when no valid setpoint has come for this long, s of '
        'odometry time (> 0)', runtime=False)
    """Setpoint watchdog, s of odometry time, in (0, 60]."""
    lockstep_setpoint_period_s: float = param(
        0.0, 0.0, 10.0, 'lockstep: planner period whose setpoints each odometry at a planning '
        'instant waits for, s (0: off)', runtime=False)
    """Lockstep with the planner: its period, s; 0 turns it off (set by the launcher)."""
    odom_timeout_s: float = param(
        0.5, 0.01, 60.0, 'odometry is stale when none has come for this long, wall s (sim time '
        'stops with the simulator): said once, no rotor command until it returns',
        runtime=False)
    """Stale odometry watchdog, wall s."""

    def __post_init__(self) -> None:
        check_declared(self)
        if not self.setpoint_timeout_s > 0.0:
            raise ValueError(f'setpoint_timeout_s must lie in (0, 60], got '
                             f'{self.setpoint_timeout_s!r}')

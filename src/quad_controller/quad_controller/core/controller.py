"""Cascaded velocity controller for the '+' quadrotor (docs/design.md §5).

From a world-frame (ENU) velocity setpoint and a yaw-rate setpoint to four rotor speeds::

    a      = sat(K_v (v_sp - v))               horizontal norm <= max_accel, |a_z| <= max_vertical
    f      = a + g e_z                         specific thrust vector, ENU, m/s^2
    f_yaw  = Rz(psi)^T f                       in the heading frame of the current yaw
    tilt   : |f_yaw,xy| <= tan(max_tilt) f_z   (horizontal part scaled down, exact tilt limit)
    theta_d = atan2(f_x, f_z)                  pitch (about FLU +y, + = nose down, accelerates +x)
    phi_d   = atan2(-f_y, hypot(f_x, f_z))     roll  (about FLU +x, + = left side up, accel -y)
    tau_x  = Jxx sat(wn^2 (phi_d - phi) - 2 zeta wn p)      + (Jzz - Jyy) q r
    tau_y  = Jyy sat(wn^2 (theta_d - theta) - 2 zeta wn q)  + (Jxx - Jzz) r p
    psi_ref <- wrap(psi_ref + yaw_rate_sp dt)
    tau_z  = Jzz (wy^2 wrap(psi_ref - psi) + 2 zeta_y wy (yaw_rate_sp - psi_dot)) + (Jyy - Jxx) p q
    T      = m f_z / max(cos phi cos theta, cos max_tilt)
    w      = mixer(T, tau)                     (quad_controller.core.mixer)

``phi_d, theta_d`` are the exact ZYX angles that point the body z axis along ``f`` at yaw
``psi`` (R e_z = Rz(psi) [cos phi sin theta, -sin phi, cos phi cos theta]); the last terms of the
torques cancel the gyroscopic coupling ``omega x J omega``; ``sat`` limits the commanded roll and
pitch angular acceleration to ``max_angular_accel_rad_s2``, so that a step in the velocity
setpoint (a step in the desired tilt) does not saturate the rotors. Yaw has little authority on
this vehicle (drag torque only); when it saturates, the mixer lets yaw give way first.

Deviations from the printed paper (docs/design.md §4): eqs 13-14 (and 36-37) pair the x
acceleration with roll and the y acceleration with pitch and add a velocity error directly to a
torque; here a velocity error sets an acceleration, the acceleration sets the attitude (x with
pitch, y with roll, at the current yaw) and only attitude errors and body rates make torques.
Eq 16 has no gravity feed-forward; here the thrust carries ``m g`` divided by
``cos(phi) cos(theta)``. Eq 17 maps to squared rotor speeds (see the mixer).

The controller takes two float64 arrays: its gains (``ControllerParams.as_array()``) and its
model of the vehicle (``apf_msgs_py.core.vehicle.QuadrotorParams.as_array()`` layout). It reads
the 16-element state in the layout of :mod:`apf_msgs_py.core.vehicle` (the ``I*`` indices).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.vehicle import (
    IP,
    IPHI,
    IPSI,
    IQ,
    IR,
    ITHETA,
    IVX,
    IVY,
    IVZ,
    IX,
    IY,
    IZ,
    V_GRAVITY,
    V_JXX,
    V_JYY,
    V_JZZ,
    V_MASS,
)
from quad_controller.core.mixer import speeds_for_wrench
from quad_controller.core.params import (
    C_ATT_WN,
    C_ATT_ZETA,
    C_HOLD_MAX_SPEED,
    C_MAX_ACCEL,
    C_MAX_ANGULAR_ACCEL,
    C_MAX_TILT,
    C_MAX_VERTICAL_ACCEL,
    C_MIN_THRUST_ACCEL,
    C_POSITION_GAIN,
    C_VELOCITY_GAIN,
    C_YAW_WN,
    C_YAW_ZETA,
)

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, inline='always')
def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi), rad.

    ``x - 2 pi floor(x / 2 pi)`` with ``x = a + pi`` rather than ``x % (2 pi)``: the same value
    (exactly so for ``a`` in [-pi, pi), where the floor is 0), but plain arithmetic, which
    vectorises (``%`` on floats is a call to ``fmod``)."""
    x = a + math.pi
    return x - _TWO_PI * np.floor(x / _TWO_PI) - math.pi


@numba.njit(cache=True, inline='always')
def _max(a: float, b: float) -> float:
    """``max(a, b)`` (the same value, NaN included) as a plain select: numba's builtin, chained,
    kept LLVM from vectorising the law."""
    return b if b > a else a


@numba.njit(cache=True, inline='always')
def _min(a: float, b: float) -> float:
    """``min(a, b)`` as a plain select (see :func:`_max`)."""
    return b if b < a else a


# Cephes' atan (S. L. Moshier, Cephes Math Library, atan.c): a rational approximation on
# |t| <= 0.66 after range reduction, relative error about 2e-16.
_ATAN_P0 = -8.750608600031904122785e-1
_ATAN_P1 = -1.615753718733365076637e1
_ATAN_P2 = -7.500855792314704667340e1
_ATAN_P3 = -1.228866684490136173410e2
_ATAN_P4 = -6.485021904942025371773e1
_ATAN_Q0 = 2.485846490142306297962e1
_ATAN_Q1 = 1.650270098316988542046e2
_ATAN_Q2 = 4.328810604912902668951e2
_ATAN_Q3 = 4.853903996359136964868e2
_ATAN_Q4 = 1.945506571482613964425e2
_TAN_3PI_8 = 2.41421356237309504880
_PI_2_LOW = 6.123233995736765886130e-17
"""pi/2 minus its float64 value."""


@numba.njit(cache=True, inline='always')
def atan_of_ratio(y: float, x: float) -> float:
    """``atan2(y, x)`` for ``x > 0`` (the only case the controller has), rad, to within a few
    units in the last place of ``math.atan2``.

    ``atan(y / x)`` by Cephes' method: plain arithmetic and selects, no library call, so the
    batch runner's loop over vehicles vectorises (numba has no vector ``atan2`` without SVML).
    """
    t = y / x
    a = abs(t)
    # The three reductions are all computed and one is selected (no branches, so that the
    # loop over vehicles vectorises). Neither division can be by 0: a + 1 >= 1, and the
    # max() changes nothing where 1/a is selected (a > 2.4).
    big = a > _TAN_3PI_8  # atan a = pi/2 - atan(1/a)
    mid = a > 0.66  # atan a = pi/4 + atan((a - 1)/(a + 1))
    u_big = -1.0 / _max(a, 1.0)
    u_mid = (a - 1.0) / (a + 1.0)
    u = u_big if big else (u_mid if mid else a)
    base = 0.5 * math.pi if big else (0.25 * math.pi if mid else 0.0)
    low = _PI_2_LOW if big else (0.5 * _PI_2_LOW if mid else 0.0)
    z = u * u
    pz = (((_ATAN_P0 * z + _ATAN_P1) * z + _ATAN_P2) * z + _ATAN_P3) * z + _ATAN_P4
    qz = ((((z + _ATAN_Q0) * z + _ATAN_Q1) * z + _ATAN_Q2) * z + _ATAN_Q3) * z + _ATAN_Q4
    r = base + ((u * (z * pz / qz) + u) + low)
    return math.copysign(r, t)


@numba.njit(cache=True, inline='always')
def _hypot(x: float, y: float) -> float:
    """``sqrt(x^2 + y^2)``: plain arithmetic, unlike ``math.hypot`` (a C call); fine for the
    controller's accelerations, far from overflow. The ``abs`` changes no value (the sum is
    >= 0) but shows LLVM that the root cannot fail, so that it needs no C ``sqrt`` either."""
    return math.sqrt(abs(x * x + y * y))


@numba.njit(cache=True, inline='always')
def control_law(cp, vp, vx, vy, vz, phi, theta, psi, p, q, r, vx_sp, vy_sp, vz_sp, yaw_rate_sp,
                yaw_ref, dt_s, sph, cph, cth, sps, cps, tan_tilt,
                cos_tilt):
    """The control law (module docstring) on scalars: ``(w1, w2, w3, w4, new yaw_ref)``.

    Takes the state's velocity, attitude and body rates, the sines and cosines of roll, pitch
    and yaw (``sph`` .. ``cps``) and ``tan``, ``cos`` of ``max_tilt``. Plain arithmetic only
    (:func:`_hypot`, :func:`atan_of_ratio`, :func:`wrap_angle`), so that a loop of it over many
    vehicles vectorises; :func:`control_into` is it for one.
    """
    m = vp[V_MASS]
    g = vp[V_GRAVITY]
    Jxx = vp[V_JXX]
    Jyy = vp[V_JYY]
    Jzz = vp[V_JZZ]

    # velocity loop -> desired acceleration (world ENU), saturated
    kv = cp[C_VELOCITY_GAIN]
    ax = kv * (vx_sp - vx)
    ay = kv * (vy_sp - vy)
    az = kv * (vz_sp - vz)
    amax = cp[C_MAX_ACCEL]
    ah = _hypot(ax, ay)
    if ah > amax:
        scale = amax / ah
        ax *= scale
        ay *= scale
    azmax = cp[C_MAX_VERTICAL_ACCEL]
    az = _min(_max(az, -azmax), azmax)

    # specific thrust in the heading frame, tilt-limited
    fx = cps * ax + sps * ay
    fy = -sps * ax + cps * ay
    fz = _max(g + az, cp[C_MIN_THRUST_ACCEL])  # > 0: min_thrust_accel_m_s2 is
    fh = _hypot(fx, fy)
    fh_max = tan_tilt * fz
    if fh > fh_max:
        scale = fh_max / fh
        fx *= scale
        fy *= scale
    theta_d = atan_of_ratio(fx, fz)
    phi_d = atan_of_ratio(-fy, _hypot(fx, fz))

    # attitude PD (+ gyroscopic cancellation)
    wn = cp[C_ATT_WN]
    kp_att = wn * wn
    kd_att = 2.0 * cp[C_ATT_ZETA] * wn
    alpha_max = cp[C_MAX_ANGULAR_ACCEL]
    alpha_x = kp_att * (phi_d - phi) - kd_att * p
    alpha_y = kp_att * (theta_d - theta) - kd_att * q
    alpha_x = _min(_max(alpha_x, -alpha_max), alpha_max)
    alpha_y = _min(_max(alpha_y, -alpha_max), alpha_max)
    tau_x = Jxx * alpha_x + (Jzz - Jyy) * q * r
    tau_y = Jyy * alpha_y + (Jxx - Jzz) * r * p

    # yaw: integrate the reference, PD on the wrapped error
    new_ref = wrap_angle(yaw_ref + yaw_rate_sp * dt_s)
    wy = cp[C_YAW_WN]
    e_psi = wrap_angle(new_ref - psi)
    psi_dot = (sph * q + cph * r) / cth  # ZYX kinematics
    tau_z = (Jzz * (wy * wy * e_psi + 2.0 * cp[C_YAW_ZETA] * wy * (yaw_rate_sp - psi_dot))
             + (Jyy - Jxx) * p * q)

    # thrust with gravity feed-forward over the tilt
    cc = _max(cph * cth, cos_tilt)
    thrust = m * fz / cc

    w1, w2, w3, w4 = speeds_for_wrench(vp, thrust, tau_x, tau_y, tau_z)
    return w1, w2, w3, w4, new_ref


@numba.njit(cache=True)
def control_into(cp, vp, state, vx_sp, vy_sp, vz_sp, yaw_rate_sp, yaw_ref, dt_s, out):
    """Allocation-free kernel of :func:`control`: writes rotor speeds (4,) rad/s into ``out``
    and returns the new yaw reference, rad."""
    phi = state[IPHI]
    theta = state[ITHETA]
    psi = state[IPSI]
    max_tilt = cp[C_MAX_TILT]
    w1, w2, w3, w4, new_ref = control_law(
        cp, vp, state[IVX], state[IVY], state[IVZ], phi, theta, psi, state[IP], state[IQ],
        state[IR], vx_sp, vy_sp, vz_sp, yaw_rate_sp, yaw_ref, dt_s, math.sin(phi),
        math.cos(phi), math.cos(theta), math.sin(psi), math.cos(psi), math.tan(max_tilt),
        math.cos(max_tilt))
    out[0] = w1
    out[1] = w2
    out[2] = w3
    out[3] = w4
    return new_ref


@numba.njit(cache=True)
def control(ctrl_prm: np.ndarray, vehicle_prm: np.ndarray, state: np.ndarray,
            v_sp: np.ndarray, yaw_rate_sp: float, yaw_ref: float,
            dt_s: float) -> tuple[np.ndarray, float]:
    """One controller update.

    Args:
        ctrl_prm: ``ControllerParams.as_array()``.
        vehicle_prm: the controller's vehicle model, ``QuadrotorParams.as_array()`` layout.
        state: vehicle state (16,), layout of ``quad_sim.core.dynamics``.
        v_sp: velocity setpoint (3,), world ENU, m/s.
        yaw_rate_sp: yaw-rate setpoint, rad/s.
        yaw_ref: yaw reference carried from the previous call, rad (start with the current yaw).
        dt_s: time since the previous call, s (the reference integrates ``yaw_rate_sp dt_s``).

    Returns:
        (rotor speed commands (4,) rad/s, within the rotor limits; the new yaw reference, rad).
    """
    out = np.empty(4)
    new_ref = control_into(ctrl_prm, vehicle_prm, state, v_sp[0], v_sp[1], v_sp[2],
                           yaw_rate_sp, yaw_ref, dt_s, out)
    return out, new_ref


@numba.njit(cache=True)
def hold_position_setpoint(ctrl_prm: np.ndarray, state: np.ndarray,
                           hold_position: np.ndarray) -> np.ndarray:
    """Velocity setpoint (3,) ENU m/s that returns the vehicle to ``hold_position`` (3,) ENU m:
    ``K_p (p_hold - p)``, its norm limited to ``hold_max_speed_m_s`` (direction kept). Used when
    velocity setpoints time out."""
    kp = ctrl_prm[C_POSITION_GAIN]
    vx = kp * (hold_position[0] - state[IX])
    vy = kp * (hold_position[1] - state[IY])
    vz = kp * (hold_position[2] - state[IZ])
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    vmax = ctrl_prm[C_HOLD_MAX_SPEED]
    out = np.empty(3)
    scale = vmax / n if n > vmax else 1.0
    out[0] = vx * scale
    out[1] = vy * scale
    out[2] = vz * scale
    return out


@numba.njit(cache=True)
def braking_point(ctrl_prm: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Where the vehicle comes to rest if it brakes now at the acceleration limit, ENU m (3,).

    ``p + v |v| / (2 a_max)`` per axis group (horizontal with ``max_accel_m_s2``, vertical with
    ``max_vertical_accel_m_s2``). Holding this point rather than the current position lets a
    vehicle that loses its setpoints at speed stop without overshooting and coming back.
    """
    out = np.empty(3)
    vh = math.sqrt(state[IVX] ** 2 + state[IVY] ** 2)
    kh = vh / (2.0 * ctrl_prm[C_MAX_ACCEL])
    out[0] = state[IX] + state[IVX] * kh
    out[1] = state[IY] + state[IVY] * kh
    out[2] = state[IZ] + state[IVZ] * abs(state[IVZ]) / (2.0 * ctrl_prm[C_MAX_VERTICAL_ACCEL])
    return out

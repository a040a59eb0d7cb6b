"""6-DOF quadrotor rigid-body dynamics and a fixed-step RK4 integrator.

State, float64 array of shape ``(STATE_SIZE,) = (16,)``:

====== ================ =====================================================
index  name             meaning
====== ================ =====================================================
0-2    ``IX IY IZ``     position of the centre of mass in the world (ENU), m
3-5    ``IVX IVY IVZ``  velocity in the world (ENU), m/s
6-8    ``IPHI ITHETA    ZYX Euler angles of the FLU body in ENU: roll, pitch, yaw,
       IPSI``           rad (``R = Rz(psi) Ry(theta) Rx(phi)``, body -> world)
9-11   ``IP IQ IR``     body rates about the FLU axes, rad/s
12-15  ``IW1..IW4``     actual rotor speeds (the motor-lag state), rad/s
====== ================ =====================================================

Equations (standard rigid body; the paper's eqs 1-3 and 7-9 mix Euler rates and body rates and are
not used, see DESIGN.md section 3)::

    p_dot     = v
    m v_dot   = R(phi, theta, psi) [0, 0, T] - m g e_z - c v
    eta_dot   = W(phi, theta) omega            (ZYX kinematics, singular at theta = +-90 deg)
    J w_dot   = tau - omega x J omega
    w_i_dot   = (clip(w_cmd_i) - w_i) / tau_m  (tau_m > 0; with tau_m = 0, w_i = clip(w_cmd_i))

Rotor layout '+' in FLU: rotor 1 front (+x), 2 left (+y), 3 rear (-x), 4 right (-y). Rotors 1 and 3
spin clockwise seen from above (angular velocity along -z), rotors 2 and 4 counter-clockwise. The
aerodynamic drag torque on a rotor opposes its spin, and the body feels it: a clockwise rotor
pushes the body counter-clockwise (+z). Hence, with ``s_i = w_i^2``::

    T     = b (s1 + s2 + s3 + s4)
    tau_x = d b (s2 - s4)         # more thrust on the left (2) lifts the left side: +roll
    tau_y = d b (s3 - s1)         # more thrust at the rear (3) drops the nose: +pitch (FLU)
    tau_z = k (s1 - s2 + s3 - s4) # the clockwise pair 1, 3 yaws the body counter-clockwise

The same signs are in ``quad_controller.core.mixer``; tests check that the two agree.
Rotor gyroscopic and blade-flapping effects are not modelled (Corke's model has none either).

Kernels are ``numba.njit(cache=True)`` and assume validated input; :func:`initial_state` is the
validating Python entry point.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

from quad_sim.core.params import (
    P_ARM,
    P_DRAG_TORQUE_COEFF,
    P_GRAVITY,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_LINEAR_DRAG,
    P_MASS,
    P_MAX_ROTOR_SPEED,
    P_MIN_ROTOR_SPEED,
    P_MOTOR_TIME_CONSTANT,
    P_THRUST_COEFF,
    QuadrotorParams,
)

IX, IY, IZ = 0, 1, 2
IVX, IVY, IVZ = 3, 4, 5
IPHI, ITHETA, IPSI = 6, 7, 8
IP, IQ, IR = 9, 10, 11
IW1, IW2, IW3, IW4 = 12, 13, 14, 15
STATE_SIZE = 16

POSITION = slice(IX, IZ + 1)
VELOCITY = slice(IVX, IVZ + 1)
EULER = slice(IPHI, IPSI + 1)
BODY_RATES = slice(IP, IR + 1)
ROTOR_SPEEDS = slice(IW1, IW4 + 1)


@numba.njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@numba.njit(cache=True)
def _derivative_into(s, c1, c2, c3, c4, prm, out):
    """Write ds/dt into ``out`` (16,) for the clipped rotor commands c1..c4 (rad/s)."""
    m = prm[P_MASS]
    Jxx = prm[P_JXX]
    Jyy = prm[P_JYY]
    Jzz = prm[P_JZZ]
    d = prm[P_ARM]
    b = prm[P_THRUST_COEFF]
    k = prm[P_DRAG_TORQUE_COEFF]
    tau_m = prm[P_MOTOR_TIME_CONSTANT]

    if tau_m > 0.0:
        w1 = s[IW1]
        w2 = s[IW2]
        w3 = s[IW3]
        w4 = s[IW4]
        out[IW1] = (c1 - w1) / tau_m
        out[IW2] = (c2 - w2) / tau_m
        out[IW3] = (c3 - w3) / tau_m
        out[IW4] = (c4 - w4) / tau_m
    else:
        w1, w2, w3, w4 = c1, c2, c3, c4
        out[IW1] = 0.0
        out[IW2] = 0.0
        out[IW3] = 0.0
        out[IW4] = 0.0
    s1 = w1 * w1
    s2 = w2 * w2
    s3 = w3 * w3
    s4 = w4 * w4
    thrust = b * (s1 + s2 + s3 + s4)
    tx = d * b * (s2 - s4)
    ty = d * b * (s3 - s1)
    tz = k * (s1 - s2 + s3 - s4)

    phi = s[IPHI]
    theta = s[ITHETA]
    psi = s[IPSI]
    cph = math.cos(phi)
    sph = math.sin(phi)
    cth = math.cos(theta)
    sth = math.sin(theta)
    cps = math.cos(psi)
    sps = math.sin(psi)

    vx = s[IVX]
    vy = s[IVY]
    vz = s[IVZ]
    c_lin = prm[P_LINEAR_DRAG]
    a_t = thrust / m
    out[IX] = vx
    out[IY] = vy
    out[IZ] = vz
    # third column of R = Rz Ry Rx: the body z axis in the world
    out[IVX] = a_t * (cps * sth * cph + sps * sph) - c_lin * vx / m
    out[IVY] = a_t * (sps * sth * cph - cps * sph) - c_lin * vy / m
    out[IVZ] = a_t * (cth * cph) - prm[P_GRAVITY] - c_lin * vz / m

    p = s[IP]
    q = s[IQ]
    r = s[IR]
    tth = sth / cth
    out[IPHI] = p + (sph * q + cph * r) * tth
    out[ITHETA] = cph * q - sph * r
    out[IPSI] = (sph * q + cph * r) / cth

    out[IP] = (tx - (Jzz - Jyy) * q * r) / Jxx
    out[IQ] = (ty - (Jxx - Jzz) * r * p) / Jyy
    out[IR] = (tz - (Jyy - Jxx) * p * q) / Jzz


@numba.njit(cache=True)
def derivative(state: np.ndarray, rotor_cmd: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Time derivative of the state (16,) for rotor commands (4,) rad/s, clipped to the limits.

    With no motor lag the rotor-speed rows are 0 and the forces use the clipped command.
    """
    lo = prm[P_MIN_ROTOR_SPEED]
    hi = prm[P_MAX_ROTOR_SPEED]
    out = np.empty(STATE_SIZE)
    _derivative_into(state, _clip(rotor_cmd[0], lo, hi), _clip(rotor_cmd[1], lo, hi),
                     _clip(rotor_cmd[2], lo, hi), _clip(rotor_cmd[3], lo, hi), prm, out)
    return out


@numba.njit(cache=True)
def _rk4_into(s, c1, c2, c3, c4, prm, dt, work, out):
    """One RK4 step from ``s`` into ``out``; ``work`` is a (5, 16) scratch array."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    _derivative_into(s, c1, c2, c3, c4, prm, k1)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    _derivative_into(tmp, c1, c2, c3, c4, prm, k2)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    _derivative_into(tmp, c1, c2, c3, c4, prm, k3)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + dt * k3[i]
    _derivative_into(tmp, c1, c2, c3, c4, prm, k4)
    h6 = dt / 6.0
    for i in range(STATE_SIZE):
        out[i] = s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if prm[P_MOTOR_TIME_CONSTANT] <= 0.0:
        out[IW1] = c1
        out[IW2] = c2
        out[IW3] = c3
        out[IW4] = c4


@numba.njit(cache=True)
def rk4_step(state: np.ndarray, rotor_cmd: np.ndarray, prm: np.ndarray,
             dt_s: float) -> np.ndarray:
    """Advance the state (16,) by one classical RK4 step of ``dt_s`` seconds.

    ``rotor_cmd`` (4,) rad/s is held constant over the step and clipped to the rotor limits.
    Returns a new array; ``state`` is not modified.
    """
    lo = prm[P_MIN_ROTOR_SPEED]
    hi = prm[P_MAX_ROTOR_SPEED]
    work = np.empty((5, STATE_SIZE))
    out = np.empty(STATE_SIZE)
    _rk4_into(state, _clip(rotor_cmd[0], lo, hi), _clip(rotor_cmd[1], lo, hi),
              _clip(rotor_cmd[2], lo, hi), _clip(rotor_cmd[3], lo, hi), prm, dt_s, work, out)
    return out


@numba.njit(cache=True)
def rk4_steps(state: np.ndarray, rotor_cmd: np.ndarray, prm: np.ndarray, dt_s: float,
              n: int) -> np.ndarray:
    """Advance the state by ``n`` RK4 steps of ``dt_s`` with a constant rotor command (4,)."""
    lo = prm[P_MIN_ROTOR_SPEED]
    hi = prm[P_MAX_ROTOR_SPEED]
    c1 = _clip(rotor_cmd[0], lo, hi)
    c2 = _clip(rotor_cmd[1], lo, hi)
    c3 = _clip(rotor_cmd[2], lo, hi)
    c4 = _clip(rotor_cmd[3], lo, hi)
    work = np.empty((5, STATE_SIZE))
    a = state.copy()
    bb = np.empty(STATE_SIZE)
    for _ in range(n):
        _rk4_into(a, c1, c2, c3, c4, prm, dt_s, work, bb)
        a, bb = bb, a
    return a


@numba.njit(cache=True)
def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body (FLU) -> world (ENU) rotation ``Rz(psi) Ry(theta) Rx(phi)``, shape (3, 3)."""
    cph = math.cos(phi)
    sph = math.sin(phi)
    cth = math.cos(theta)
    sth = math.sin(theta)
    cps = math.cos(psi)
    sps = math.sin(psi)
    R = np.empty((3, 3))
    R[0, 0] = cps * cth
    R[0, 1] = cps * sth * sph - sps * cph
    R[0, 2] = cps * sth * cph + sps * sph
    R[1, 0] = sps * cth
    R[1, 1] = sps * sth * sph + cps * cph
    R[1, 2] = sps * sth * cph - cps * sph
    R[2, 0] = -sth
    R[2, 1] = cth * sph
    R[2, 2] = cth * cph
    return R


@numba.njit(cache=True)
def body_velocity(state: np.ndarray) -> np.ndarray:
    """World (ENU) velocity expressed in the body (FLU) frame, ``R^T v``, shape (3,), m/s.

    This is the linear twist of ``nav_msgs/Odometry`` (child frame ``base_link``).
    """
    R = rotation_matrix(state[IPHI], state[ITHETA], state[IPSI])
    out = np.empty(3)
    for j in range(3):
        out[j] = R[0, j] * state[IVX] + R[1, j] * state[IVY] + R[2, j] * state[IVZ]
    return out


@numba.njit(cache=True)
def quaternion(state: np.ndarray) -> np.ndarray:
    """Orientation of the body in the world as a unit quaternion ``(x, y, z, w)``, shape (4,)."""
    hr = 0.5 * state[IPHI]
    hp = 0.5 * state[ITHETA]
    hy = 0.5 * state[IPSI]
    cr = math.cos(hr)
    sr = math.sin(hr)
    cp = math.cos(hp)
    sp = math.sin(hp)
    cy = math.cos(hy)
    sy = math.sin(hy)
    out = np.empty(4)
    out[0] = sr * cp * cy - cr * sp * sy
    out[1] = cr * sp * cy + sr * cp * sy
    out[2] = cr * cp * sy - sr * sp * cy
    out[3] = cr * cp * cy + sr * sp * sy
    return out


def initial_state(position: ArrayLike, yaw_rad: float = 0.0,
                  prm: QuadrotorParams | None = None) -> np.ndarray:
    """Hovering state at ``position`` (3,) ENU m with yaw ``yaw_rad``: at rest, level, rotors at
    the hover speed of ``prm`` (default :class:`QuadrotorParams`). Returns shape (16,).

    Raises:
        ValueError: naming ``position`` or ``yaw_rad`` if it is not finite or of the wrong shape.
    """
    if prm is None:
        prm = QuadrotorParams()
    try:
        p = np.asarray(position, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'position must be 3 real numbers, got {position!r}') from exc
    if p.shape != (3,):
        raise ValueError(f'position must have shape (3,), got {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError(f'position must be finite, got {p.tolist()}')
    try:
        yaw = float(yaw_rad)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'yaw_rad must be a real number, got {yaw_rad!r}') from exc
    if not math.isfinite(yaw):
        raise ValueError(f'yaw_rad must be finite, got {yaw_rad!r}')
    s = np.zeros(STATE_SIZE)
    s[POSITION] = p
    s[IPSI] = yaw
    s[ROTOR_SPEEDS] = prm.hover_rotor_speed_rad_s
    return s

"""6-DOF quadrotor rigid-body dynamics and a fixed-step RK4 integrator.

State, float64 array of shape ``(STATE_SIZE,) = (16,)``, in the layout that
:mod:`apf_msgs_py.core.vehicle` defines:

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
not used, see docs/design.md)::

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

Ground contact: the integrators take the height of a ground plane, ``ground_z_m`` (default
``-inf``: no ground, the free rigid body above). After each RK4 step whose end point lies below
it, the step is cut at the ground (:func:`_ground_contact`): the centre is put on the plane, the
velocity and the body rates are zeroed and the attitude levelled (the skids hold the vehicle;
yaw and rotor speeds are kept), so the vehicle rests there while its thrust is below its weight
and lifts off when the thrust exceeds it. The vertical speed at the crossing (linear in the
step) is the impact speed; above :data:`~quad_sim.core.params.CRASH_SPEED_M_S` the contact is a
crash and the integration stops there (the vehicle lies on the ground). A step that stays above
the ground does not enter that branch, so the arithmetic far from the ground is exactly that of
the free body. :func:`state_fault` says whether a state left the physically possible.

Kernels are ``numba.njit(cache=True)`` and assume validated input; :func:`initial_state` is the
validating Python entry point.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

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
    IW1,
    IW2,
    IW3,
    IW4,
    IX,
    IY,
    IZ,
    POSITION,
    ROTOR_SPEEDS,
    STATE_SIZE,
    V_ARM,
    V_DRAG_TORQUE_COEFF,
    V_GRAVITY,
    V_JXX,
    V_JYY,
    V_JZZ,
    V_LINEAR_DRAG,
    V_MASS,
    V_MAX_ROTOR_SPEED,
    V_MIN_ROTOR_SPEED,
    V_MOTOR_TIME_CONSTANT,
    V_THRUST_COEFF,
    QuadrotorParams,
)
from quad_sim.core.params import (
    CRASH_SPEED_M_S,
    MAX_PHYSICAL_BODY_RATE_RAD_S,
    MAX_PHYSICAL_SPEED_M_S,
)

NO_GROUND = -math.inf
"""``ground_z_m`` of an integration without a ground (the integrators' default)."""

# Faults of a state (state_fault): one prefix, FAULT_.
FAULT_NONE = 0
FAULT_NONFINITE = 1   # a non-finite value in the state
FAULT_SPEED = 2       # speed above MAX_PHYSICAL_SPEED_M_S
FAULT_BODY_RATE = 3   # a body rate above MAX_PHYSICAL_BODY_RATE_RAD_S
FAULT_NAMES = ('none', 'non-finite state', 'speed above the physical bound',
               'body rate above the physical bound')
"""FAULT_NAMES[code] says what the fault is, for logs and status messages."""


@numba.njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@numba.njit(cache=True)
def _derivative_into(s, c1, c2, c3, c4, prm, out):
    """Write ds/dt into ``out`` (16,) for the clipped rotor commands c1..c4 (rad/s)."""
    m = prm[V_MASS]
    Jxx = prm[V_JXX]
    Jyy = prm[V_JYY]
    Jzz = prm[V_JZZ]
    d = prm[V_ARM]
    b = prm[V_THRUST_COEFF]
    k = prm[V_DRAG_TORQUE_COEFF]
    tau_m = prm[V_MOTOR_TIME_CONSTANT]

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
    c_lin = prm[V_LINEAR_DRAG]
    a_t = thrust / m
    out[IX] = vx
    out[IY] = vy
    out[IZ] = vz
    # third column of R = Rz Ry Rx: the body z axis in the world
    out[IVX] = a_t * (cps * sth * cph + sps * sph) - c_lin * vx / m
    out[IVY] = a_t * (sps * sth * cph - cps * sph) - c_lin * vy / m
    out[IVZ] = a_t * (cth * cph) - prm[V_GRAVITY] - c_lin * vz / m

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
    lo = prm[V_MIN_ROTOR_SPEED]
    hi = prm[V_MAX_ROTOR_SPEED]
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
    if prm[V_MOTOR_TIME_CONSTANT] <= 0.0:
        out[IW1] = c1
        out[IW2] = c2
        out[IW3] = c3
        out[IW4] = c4


@numba.njit(cache=True)
def _ground_contact(s0, out, ground_z):
    """Cut the step ``s0 -> out`` (``out[IZ] < ground_z``) at the ground, in place in ``out``;
    returns the vertical impact speed, m/s (>= 0), interpolated at the crossing."""
    dz = s0[IZ] - out[IZ]
    frac = (s0[IZ] - ground_z) / dz if dz > 0.0 else 0.0
    frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
    vz = s0[IVZ] + frac * (out[IVZ] - s0[IVZ])
    out[IZ] = ground_z
    out[IVX] = 0.0
    out[IVY] = 0.0
    out[IVZ] = 0.0
    out[IPHI] = 0.0
    out[ITHETA] = 0.0
    out[IP] = 0.0
    out[IQ] = 0.0
    out[IR] = 0.0
    return -vz if vz < 0.0 else 0.0


@numba.njit(cache=True)
def _rk4_ground_steps(a, c1, c2, c3, c4, prm, dt_s, n, ground_z, work, bb):
    """``n`` RK4 steps from ``a`` (overwritten with the result) over a ground at ``ground_z``;
    returns the impact speed of a crash (the steps stop there), NaN when there was none."""
    for _ in range(n):
        _rk4_into(a, c1, c2, c3, c4, prm, dt_s, work, bb)
        if bb[IZ] < ground_z:  # not taken above the ground: free-body arithmetic
            impact = _ground_contact(a, bb, ground_z)
            a[:] = bb
            if impact > CRASH_SPEED_M_S:
                return impact
        else:
            a[:] = bb
    return math.nan


@numba.njit(cache=True)
def rk4_step(state: np.ndarray, rotor_cmd: np.ndarray, prm: np.ndarray,
             dt_s: float, ground_z_m: float = NO_GROUND) -> np.ndarray:
    """Advance the state (16,) by one classical RK4 step of ``dt_s`` seconds.

    ``rotor_cmd`` (4,) rad/s is held constant over the step and clipped to the rotor limits;
    the ground at ``ground_z_m`` (default none) stops the vehicle (module docstring).
    Returns a new array; ``state`` is not modified.
    """
    out, _ = rk4_steps_ground(state, rotor_cmd, prm, dt_s, 1, ground_z_m)
    return out


@numba.njit(cache=True)
def rk4_steps(state: np.ndarray, rotor_cmd: np.ndarray, prm: np.ndarray, dt_s: float,
              n: int, ground_z_m: float = NO_GROUND) -> np.ndarray:
    """Advance the state by ``n`` RK4 steps of ``dt_s`` with a constant rotor command (4,),
    over the ground at ``ground_z_m`` (default none; a crash stops the steps there)."""
    out, _ = rk4_steps_ground(state, rotor_cmd, prm, dt_s, n, ground_z_m)
    return out


@numba.njit(cache=True)
def rk4_steps_ground(state, rotor_cmd, prm, dt_s, n, ground_z_m):
    """:func:`rk4_steps` over the ground at ``ground_z_m`` that also says whether it crashed:
    ``(state (16,), impact)``, ``impact`` the vertical speed (m/s) of an impact faster than
    ``CRASH_SPEED_M_S`` (the steps stop there, the vehicle on the ground), NaN when none."""
    lo = prm[V_MIN_ROTOR_SPEED]
    hi = prm[V_MAX_ROTOR_SPEED]
    c1 = _clip(rotor_cmd[0], lo, hi)
    c2 = _clip(rotor_cmd[1], lo, hi)
    c3 = _clip(rotor_cmd[2], lo, hi)
    c4 = _clip(rotor_cmd[3], lo, hi)
    work = np.empty((5, STATE_SIZE))
    a = state.copy()
    bb = np.empty(STATE_SIZE)
    impact = _rk4_ground_steps(a, c1, c2, c3, c4, prm, dt_s, n, ground_z_m, work, bb)
    return a, impact


@numba.njit(cache=True)
def state_fault(state):
    """The ``FAULT_*`` code of a state (16,): ``FAULT_NONE`` for one a quadrotor can be in."""
    for i in range(STATE_SIZE):
        if not math.isfinite(state[i]):
            return FAULT_NONFINITE
    if (state[IVX] * state[IVX] + state[IVY] * state[IVY] + state[IVZ] * state[IVZ]
            > MAX_PHYSICAL_SPEED_M_S * MAX_PHYSICAL_SPEED_M_S):
        return FAULT_SPEED
    for i in (IP, IQ, IR):
        if abs(state[i]) > MAX_PHYSICAL_BODY_RATE_RAD_S:
            return FAULT_BODY_RATE
    return FAULT_NONE


# --------------------------------------------------------------------------------------------
# Many vehicles at once: RK4 over a block of lanes (structure of arrays)
# --------------------------------------------------------------------------------------------

LANES = 64
"""Vehicles (lanes) per block of :func:`rk4_lanes`."""

# A block is a flat float64 array of BK_ROWS rows of LANES values: lane j of row r is at
# ``r * LANES + j``. Rows 0-15 are the state (``IX`` .. ``IW4``). Because the row stride is a
# compile-time constant, LLVM can prove that the rows do not overlap and vectorises the loops over
# the lanes (with runtime-sized rows it gives up: "too many memory checks").
BK_CMD = STATE_SIZE
"""4 rows: rotor commands, rad/s, already clipped to the rotor limits."""
BK_TRIG = BK_CMD + 4
"""6 rows: sin, cos of roll, sin, cos of pitch, sin, cos of yaw at the start of the call (the
caller fills them, with ``math.sin``/``math.cos``: it needs them for the controller anyway)."""
BK_START = BK_TRIG + 6
"""16 rows: the state at the start of the call (scratch)."""
BK_DELTA = BK_START + STATE_SIZE
"""1 row: the largest angle change over the call, rad (scratch)."""
BK_GROUND = BK_DELTA + 1
"""1 row: the height of the lane's ground, m (read when :func:`rk4_lanes` is called with
``ground=True``; the caller fills it)."""
BK_ZMIN = BK_GROUND + 1
"""1 row: the lowest z at the end of a step over the call, m (scratch)."""
BK_IMPACT = BK_ZMIN + 1
"""1 row: out, with ``ground=True``: the impact speed of a crash in the call, m/s (the lane
stopped there, on the ground), NaN when none."""
BK_ROWS = BK_IMPACT + 1
BLOCK_SIZE = BK_ROWS * LANES
"""Length of a block array."""

DELTA_MAX_RAD = 0.1
"""Largest angle change over one :func:`rk4_lanes` call for which the series of
:func:`_sincos_shifted` is exact to rounding; a lane that turns further is integrated again by
:func:`rk4_steps`'s own code (``math.sin``/``math.cos`` at every stage)."""

# Taylor coefficients of sin and cos about 0.
_S3 = -1.0 / 6.0
_S5 = 1.0 / 120.0
_S7 = -1.0 / 5040.0
_S9 = 1.0 / 362880.0
_C2 = -0.5
_C4 = 1.0 / 24.0
_C6 = -1.0 / 720.0
_C8 = 1.0 / 40320.0
_C10 = -1.0 / 3628800.0


@numba.njit(cache=True, inline='always')
def _sincos_shifted(s0, c0, d):
    """``(sin(a0 + d), cos(a0 + d))`` from ``s0 = sin a0``, ``c0 = cos a0`` and a small ``d``.

    Angle addition with the Taylor series of sin d (to d^9) and cos d (to d^10). For
    ``|d| <= DELTA_MAX_RAD`` the first omitted terms, d^11/11! and d^12/12!, are below 3e-18
    of the value, far under the rounding of float64 (1.1e-16): the result differs from
    ``math.sin``/``math.cos`` only by rounding. Plain multiplications and additions, so LLVM
    vectorises it over lanes (there is no vector ``sin`` without SVML).
    """
    d2 = d * d
    sd = d + d * d2 * (_S3 + d2 * (_S5 + d2 * (_S7 + d2 * _S9)))
    cd = 1.0 + d2 * (_C2 + d2 * (_C4 + d2 * (_C6 + d2 * (_C8 + d2 * _C10))))
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@numba.njit(cache=True, inline='always')
def _lane_derivative(vx, vy, vz, p, q, r, w1, w2, w3, w4, c1, c2, c3, c4, sph, cph, sth, cth,
                     sps, cps, m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin):
    """:func:`_derivative_into` for one lane, the sines and cosines given, as a 16-tuple.

    The same expressions in the same order as :func:`_derivative_into` (so the same rounding),
    except that the position rows, ``ds/dt = v``, are left to the caller."""
    if tau_m > 0.0:
        dw1 = (c1 - w1) / tau_m
        dw2 = (c2 - w2) / tau_m
        dw3 = (c3 - w3) / tau_m
        dw4 = (c4 - w4) / tau_m
    else:
        w1, w2, w3, w4 = c1, c2, c3, c4
        dw1 = 0.0
        dw2 = 0.0
        dw3 = 0.0
        dw4 = 0.0
    s1 = w1 * w1
    s2 = w2 * w2
    s3 = w3 * w3
    s4 = w4 * w4
    thrust = b * (s1 + s2 + s3 + s4)
    tx = d * b * (s2 - s4)
    ty = d * b * (s3 - s1)
    tz = k * (s1 - s2 + s3 - s4)
    a_t = thrust / m
    dvx = a_t * (cps * sth * cph + sps * sph) - c_lin * vx / m
    dvy = a_t * (sps * sth * cph - cps * sph) - c_lin * vy / m
    dvz = a_t * (cth * cph) - g - c_lin * vz / m
    tth = sth / cth
    dphi = p + (sph * q + cph * r) * tth
    dtheta = cph * q - sph * r
    dpsi = (sph * q + cph * r) / cth
    dp = (tx - (Jzz - Jyy) * q * r) / Jxx
    dq = (ty - (Jxx - Jzz) * r * p) / Jyy
    dr = (tz - (Jyy - Jxx) * p * q) / Jzz
    return (vx, vy, vz, dvx, dvy, dvz, dphi, dtheta, dpsi, dp, dq, dr, dw1, dw2, dw3, dw4)


@numba.njit(cache=True, inline='always')
def _lane_axpy(s, h, k):
    """The stage state ``s + h k`` of one lane (16-tuples), as :func:`_rk4_into` forms it."""
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3],
            s[4] + h * k[4], s[5] + h * k[5], s[6] + h * k[6], s[7] + h * k[7],
            s[8] + h * k[8], s[9] + h * k[9], s[10] + h * k[10], s[11] + h * k[11],
            s[12] + h * k[12], s[13] + h * k[13], s[14] + h * k[14], s[15] + h * k[15])


@numba.njit(cache=True, inline='always')
def _lane_stage(x, sph0, cph0, ph0, sth0, cth0, th0, sps0, cps0, ps0, c1, c2, c3, c4,
                m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin):
    """One RK4 stage of one lane: the derivative at the stage state ``x`` (16-tuple), the sines
    and cosines of its angles shifted from those at the start of the call (``*0``)."""
    sph, cph = _sincos_shifted(sph0, cph0, x[6] - ph0)
    sth, cth = _sincos_shifted(sth0, cth0, x[7] - th0)
    sps, cps = _sincos_shifted(sps0, cps0, x[8] - ps0)
    return _lane_derivative(x[3], x[4], x[5], x[9], x[10], x[11], x[12], x[13], x[14], x[15],
                            c1, c2, c3, c4, sph, cph, sth, cth, sps, cps,
                            m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin)


@numba.njit(cache=True, error_model='numpy')
def _rk4_lanes_step(blk, n, prm, dt):
    """One RK4 step of every lane ``j < n`` of the block, in place (see :func:`rk4_lanes`)."""
    m = prm[V_MASS]
    Jxx = prm[V_JXX]
    Jyy = prm[V_JYY]
    Jzz = prm[V_JZZ]
    d = prm[V_ARM]
    b = prm[V_THRUST_COEFF]
    k = prm[V_DRAG_TORQUE_COEFF]
    tau_m = prm[V_MOTOR_TIME_CONSTANT]
    g = prm[V_GRAVITY]
    c_lin = prm[V_LINEAR_DRAG]
    h = 0.5 * dt
    h6 = dt / 6.0
    L = LANES
    for j in range(n):
        c1 = blk[(BK_CMD + 0) * L + j]
        c2 = blk[(BK_CMD + 1) * L + j]
        c3 = blk[(BK_CMD + 2) * L + j]
        c4 = blk[(BK_CMD + 3) * L + j]
        sph0 = blk[(BK_TRIG + 0) * L + j]
        cph0 = blk[(BK_TRIG + 1) * L + j]
        sth0 = blk[(BK_TRIG + 2) * L + j]
        cth0 = blk[(BK_TRIG + 3) * L + j]
        sps0 = blk[(BK_TRIG + 4) * L + j]
        cps0 = blk[(BK_TRIG + 5) * L + j]
        ph0 = blk[(BK_START + IPHI) * L + j]
        th0 = blk[(BK_START + ITHETA) * L + j]
        ps0 = blk[(BK_START + IPSI) * L + j]
        s = (blk[IX * L + j], blk[IY * L + j], blk[IZ * L + j],
             blk[IVX * L + j], blk[IVY * L + j], blk[IVZ * L + j],
             blk[IPHI * L + j], blk[ITHETA * L + j], blk[IPSI * L + j],
             blk[IP * L + j], blk[IQ * L + j], blk[IR * L + j],
             blk[IW1 * L + j], blk[IW2 * L + j], blk[IW3 * L + j], blk[IW4 * L + j])

        # k1 at s, k2 at s + dt/2 k1, k3 at s + dt/2 k2, k4 at s + dt k3 (as _rk4_into)
        k1 = _lane_stage(s, sph0, cph0, ph0, sth0, cth0, th0, sps0, cps0, ps0, c1, c2, c3, c4,
                         m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin)
        k2 = _lane_stage(_lane_axpy(s, h, k1), sph0, cph0, ph0, sth0, cth0, th0, sps0, cps0,
                         ps0, c1, c2, c3, c4, m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin)
        k3 = _lane_stage(_lane_axpy(s, h, k2), sph0, cph0, ph0, sth0, cth0, th0, sps0, cps0,
                         ps0, c1, c2, c3, c4, m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin)
        k4 = _lane_stage(_lane_axpy(s, dt, k3), sph0, cph0, ph0, sth0, cth0, th0, sps0, cps0,
                         ps0, c1, c2, c3, c4, m, Jxx, Jyy, Jzz, d, b, k, tau_m, g, c_lin)
        blk[0 * L + j] = s[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        blk[1 * L + j] = s[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        blk[2 * L + j] = s[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        blk[3 * L + j] = s[3] + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        blk[4 * L + j] = s[4] + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        blk[5 * L + j] = s[5] + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
        blk[6 * L + j] = s[6] + h6 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
        blk[7 * L + j] = s[7] + h6 * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7])
        blk[8 * L + j] = s[8] + h6 * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8])
        blk[9 * L + j] = s[9] + h6 * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9])
        blk[10 * L + j] = s[10] + h6 * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10])
        blk[11 * L + j] = s[11] + h6 * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11])
        blk[12 * L + j] = s[12] + h6 * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12])
        blk[13 * L + j] = s[13] + h6 * (k1[13] + 2.0 * k2[13] + 2.0 * k3[13] + k4[13])
        blk[14 * L + j] = s[14] + h6 * (k1[14] + 2.0 * k2[14] + 2.0 * k3[14] + k4[14])
        blk[15 * L + j] = s[15] + h6 * (k1[15] + 2.0 * k2[15] + 2.0 * k3[15] + k4[15])
        if tau_m <= 0.0:
            blk[IW1 * L + j] = c1
            blk[IW2 * L + j] = c2
            blk[IW3 * L + j] = c3
            blk[IW4 * L + j] = c4
        turned = max(abs(blk[IPHI * L + j] - ph0),
                     max(abs(blk[ITHETA * L + j] - th0), abs(blk[IPSI * L + j] - ps0)))
        blk[BK_DELTA * L + j] = max(blk[BK_DELTA * L + j], turned)
        blk[BK_ZMIN * L + j] = min(blk[BK_ZMIN * L + j], blk[IZ * L + j])


@numba.njit(cache=True, error_model='numpy')
def rk4_lanes(blk, n, prm, dt_s, steps, ground=False):
    """Advance lanes ``0 .. n-1`` of a block (``BLOCK_SIZE``, layout ``BK_*``) by ``steps`` RK4
    steps of ``dt_s``, each lane with its own constant rotor command (rows ``BK_CMD``); with
    ``ground`` each over its ground at row ``BK_GROUND``, crashes into row ``BK_IMPACT``.

    The same integration as :func:`rk4_steps` lane by lane, vectorised over the lanes. The
    only difference is how the sines and cosines of the stage angles are found: from those of
    the angles at the start of the call (rows ``BK_TRIG``) by :func:`_sincos_shifted`, since
    ``math.sin`` would stop the vectorisation. Results agree with :func:`rk4_steps` to rounding;
    a lane whose angles move by more than ``DELTA_MAX_RAD`` over the call, or (with ``ground``)
    that went below its ground at the end of a step, is integrated again from its start state
    with :func:`rk4_steps_ground`'s own code (exactly its result, the contact included).
    """
    L = LANES
    for i in range(STATE_SIZE):
        for j in range(n):
            blk[(BK_START + i) * L + j] = blk[i * L + j]
    for j in range(n):
        blk[BK_DELTA * L + j] = 0.0
        blk[BK_ZMIN * L + j] = math.inf
    for _ in range(steps):
        _rk4_lanes_step(blk, n, prm, dt_s)
    for j in range(n):
        below = False
        if ground:
            blk[BK_IMPACT * L + j] = math.nan
            below = not blk[BK_ZMIN * L + j] >= blk[BK_GROUND * L + j]  # also NaN
        if below or not blk[BK_DELTA * L + j] <= DELTA_MAX_RAD:  # also NaN
            _rk4_lane_again(blk, j, prm, dt_s, steps, ground)


@numba.njit(cache=True)
def rk4_lanes_exact(blk, n, prm, dt_s, steps, ground=False):
    """:func:`rk4_lanes` with :func:`rk4_steps_ground`'s own arithmetic for every lane
    (``math.sin``/``math.cos`` at every stage, not vectorised): lane by lane exactly the result
    of :func:`rk4_steps_ground` from the lane's state and its command (rows ``BK_CMD``, already
    within the rotor limits), the crash (with ``ground``) into row ``BK_IMPACT``."""
    L = LANES
    for i in range(STATE_SIZE):
        for j in range(n):
            blk[(BK_START + i) * L + j] = blk[i * L + j]
    for j in range(n):
        _rk4_lane_again(blk, j, prm, dt_s, steps, ground)


@numba.njit(cache=True)
def _rk4_lane_again(blk, j, prm, dt_s, steps, ground):
    """Lane ``j`` of a block integrated again from its start state (rows ``BK_START``) with
    :func:`rk4_steps_ground`'s arithmetic (over the lane's ground if ``ground``)."""
    L = LANES
    work = np.empty((5, STATE_SIZE))
    a = np.empty(STATE_SIZE)
    bb = np.empty(STATE_SIZE)
    for i in range(STATE_SIZE):
        a[i] = blk[(BK_START + i) * L + j]
    c1 = blk[BK_CMD * L + j]
    c2 = blk[(BK_CMD + 1) * L + j]
    c3 = blk[(BK_CMD + 2) * L + j]
    c4 = blk[(BK_CMD + 3) * L + j]
    ground_z = blk[BK_GROUND * L + j] if ground else NO_GROUND
    impact = _rk4_ground_steps(a, c1, c2, c3, c4, prm, dt_s, steps, ground_z, work, bb)
    for i in range(STATE_SIZE):
        blk[i * L + j] = a[i]
    if ground:
        blk[BK_IMPACT * L + j] = impact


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
                  prm: QuadrotorParams | None = None, landed: bool = False) -> np.ndarray:
    """Hovering state at ``position`` (3,) ENU m with yaw ``yaw_rad``: at rest, level, rotors at
    the hover speed of ``prm`` (default :class:`QuadrotorParams`); ``landed``: standing on the
    ground there, rotors idle (speed 0). Returns shape (16,).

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
    s[ROTOR_SPEEDS] = 0.0 if landed else prm.hover_rotor_speed_rad_s
    return s

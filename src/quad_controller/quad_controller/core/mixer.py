"""Control allocation ("mixer") for the '+' quadrotor: wrench <-> rotor speeds.

Rotor layout in FLU (same as ``quad_sim.core.dynamics``): rotor 1 front (+x), 2 left (+y),
3 rear (-x), 4 right (-y); rotors 1 and 3 spin clockwise seen from above, 2 and 4
counter-clockwise, so the reaction torque of 1 and 3 on the body is +z. With squared speeds
``s_i = w_i^2`` the allocation matrix ``A`` maps ``s`` to the wrench ``[T, tau_x, tau_y, tau_z]``::

    [T    ]   [ b     b     b     b  ] [s1]
    [tau_x] = [ 0     d b   0    -d b] [s2]
    [tau_y]   [-d b   0     d b   0  ] [s3]
    [tau_z]   [ k    -k     k    -k  ] [s4]

Its inverse ``Gamma = A^-1`` is the paper's eq 17, which maps the wrench to the *squared* rotor
speeds (the printed eq 17 is read as giving speeds; see docs/design.md §4). The square root is
taken after the limits are applied.

Saturation (priorities, cheapest that keeps the vehicle upright): roll/pitch torque first, then
thrust, then yaw torque. If the roll/pitch-and-thrust part does not fit in
``[w_min^2, w_max^2]`` but its spread does, all four are shifted by the same amount (only thrust
changes); then the yaw part is scaled into the remaining headroom; finally every squared speed is
clipped to ``[w_min^2, w_max^2]``.

Kernels (``numba.njit``) take the vehicle array of ``apf_msgs_py.core.vehicle.QuadrotorParams``;
:func:`mix` and :func:`unmix` are validating wrappers for Python callers.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

from apf_msgs_py.core.vehicle import (
    V_ARM,
    V_DRAG_TORQUE_COEFF,
    V_MAX_ROTOR_SPEED,
    V_MIN_ROTOR_SPEED,
    V_THRUST_COEFF,
    vehicle_array,
)

# Sign of tau_z per rotor (clockwise rotors 1, 3 push the body counter-clockwise).
YAW_SIGNS = (1.0, -1.0, 1.0, -1.0)


@numba.njit(cache=True)
def allocation_matrix(vp: np.ndarray) -> np.ndarray:
    """``A`` (4, 4): squared rotor speeds [w1^2..w4^2] (rad/s)^2 -> [T N, tau_x, tau_y, tau_z N m].
    """
    b = vp[V_THRUST_COEFF]
    db = vp[V_ARM] * b
    k = vp[V_DRAG_TORQUE_COEFF]
    A = np.zeros((4, 4))
    A[0, 0] = b
    A[0, 1] = b
    A[0, 2] = b
    A[0, 3] = b
    A[1, 1] = db
    A[1, 3] = -db
    A[2, 0] = -db
    A[2, 2] = db
    A[3, 0] = k
    A[3, 1] = -k
    A[3, 2] = k
    A[3, 3] = -k
    return A


@numba.njit(cache=True)
def allocation_matrix_inverse(vp: np.ndarray) -> np.ndarray:
    """``Gamma = A^-1`` (4, 4), closed form: wrench -> squared rotor speeds (eq 17, corrected)."""
    qb = 0.25 / vp[V_THRUST_COEFF]
    hdb = 0.5 / (vp[V_ARM] * vp[V_THRUST_COEFF])
    qk = 0.25 / vp[V_DRAG_TORQUE_COEFF]
    G = np.zeros((4, 4))
    G[0, 0] = qb
    G[0, 2] = -hdb
    G[0, 3] = qk
    G[1, 0] = qb
    G[1, 1] = hdb
    G[1, 3] = -qk
    G[2, 0] = qb
    G[2, 2] = hdb
    G[2, 3] = qk
    G[3, 0] = qb
    G[3, 1] = -hdb
    G[3, 3] = -qk
    return G


@numba.njit(cache=True, inline='always')
def speeds_for_wrench(vp, thrust, tau_x, tau_y, tau_z):
    """The rotor speeds ``(w1, w2, w3, w4)`` rad/s for the wrench, with the saturation
    priorities of the module docstring. Scalar kernel for other kernels (plain arithmetic: it
    vectorises in a loop over vehicles)."""
    b = vp[V_THRUST_COEFF]
    db = vp[V_ARM] * b
    k = vp[V_DRAG_TORQUE_COEFF]
    smin = vp[V_MIN_ROTOR_SPEED] * vp[V_MIN_ROTOR_SPEED]
    smax = vp[V_MAX_ROTOR_SPEED] * vp[V_MAX_ROTOR_SPEED]
    t0 = 0.25 * thrust / b
    rx = 0.5 * tau_x / db
    ry = 0.5 * tau_y / db
    # thrust + roll/pitch part
    s1 = t0 - ry
    s2 = t0 + rx
    s3 = t0 + ry
    s4 = t0 - rx
    lo = min(min(s1, s2), min(s3, s4))
    hi = max(max(s1, s2), max(s3, s4))
    if hi - lo <= smax - smin:
        shift = 0.0
        if hi > smax:
            shift = smax - hi
        elif lo < smin:
            shift = smin - lo
        s1 += shift
        s2 += shift
        s3 += shift
        s4 += shift
    # yaw part y * (+1, -1, +1, -1), limited to the headroom left
    y = 0.25 * tau_z / k
    ylo = max(max(smin - s1, smin - s3), max(s2 - smax, s4 - smax))
    yhi = min(min(smax - s1, smax - s3), min(s2 - smin, s4 - smin))
    if ylo <= yhi:
        y = min(max(y, ylo), yhi)
    else:
        y = 0.0
    s1 += y
    s2 -= y
    s3 += y
    s4 -= y
    # abs() of a value already >= smin >= 0: it only shows LLVM that the square root cannot
    # fail, so that it uses the vector instruction rather than a call to the C library's.
    return (math.sqrt(abs(min(max(s1, smin), smax))), math.sqrt(abs(min(max(s2, smin), smax))),
            math.sqrt(abs(min(max(s3, smin), smax))), math.sqrt(abs(min(max(s4, smin), smax))))


@numba.njit(cache=True)
def wrench_to_rotor_speeds_into(vp, thrust, tau_x, tau_y, tau_z, out):
    """Write :func:`speeds_for_wrench` (4,) rad/s for the wrench into ``out``."""
    out[0], out[1], out[2], out[3] = speeds_for_wrench(vp, thrust, tau_x, tau_y, tau_z)


@numba.njit(cache=True)
def wrench_to_rotor_speeds(vp: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Rotor speeds (4,) rad/s for ``wrench`` = [T N, tau_x, tau_y, tau_z N m] (FLU), saturated
    to the rotor limits (see the module docstring)."""
    out = np.empty(4)
    wrench_to_rotor_speeds_into(vp, wrench[0], wrench[1], wrench[2], wrench[3], out)
    return out


@numba.njit(cache=True)
def rotor_speeds_to_wrench(vp: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
    """Wrench [T N, tau_x, tau_y, tau_z N m] (FLU) produced by rotor speeds (4,) rad/s."""
    b = vp[V_THRUST_COEFF]
    db = vp[V_ARM] * b
    k = vp[V_DRAG_TORQUE_COEFF]
    s1 = rotor_speeds[0] * rotor_speeds[0]
    s2 = rotor_speeds[1] * rotor_speeds[1]
    s3 = rotor_speeds[2] * rotor_speeds[2]
    s4 = rotor_speeds[3] * rotor_speeds[3]
    out = np.empty(4)
    out[0] = b * (s1 + s2 + s3 + s4)
    out[1] = db * (s2 - s4)
    out[2] = db * (s3 - s1)
    out[3] = k * (s1 - s2 + s3 - s4)
    return out


def _vector4(value: ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be 4 real numbers, got {value!r}') from exc
    if arr.shape != (4,):
        raise ValueError(f'{name} must have shape (4,), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be finite, got {arr.tolist()}')
    return arr


def mix(vehicle: object, wrench: ArrayLike) -> np.ndarray:
    """Validating wrapper of :func:`wrench_to_rotor_speeds`; ``vehicle`` is a
    ``QuadrotorParams`` or its array. Raises ValueError naming ``vehicle`` or ``wrench``."""
    return wrench_to_rotor_speeds(vehicle_array(vehicle), _vector4(wrench, 'wrench'))


def unmix(vehicle: object, rotor_speeds: ArrayLike) -> np.ndarray:
    """Validating wrapper of :func:`rotor_speeds_to_wrench`. Raises ValueError naming
    ``vehicle`` or ``rotor_speeds``."""
    return rotor_speeds_to_wrench(vehicle_array(vehicle), _vector4(rotor_speeds, 'rotor_speeds'))

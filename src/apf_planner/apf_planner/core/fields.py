"""The APF methods (docs/design.md §3, corrected equations) as numba kernels.

Notation: robot position ``p``, goal ``g`` (world ENU, m), ``rho_G = |p - g|``; for obstacle j,
``rho`` is the surface distance from :func:`obstacle_distance` clamped below at
``min_distance_m``, ``n`` its outward unit normal, ``b = 1/rho - 1/r_O``. Obstacle terms are zero
where the (unclamped) distance exceeds ``r_O``.

==================  ===========================  =========================================
method              potential U (per obstacle)   velocity -grad U (per obstacle)
==================  ===========================  =========================================
attraction (all)    1/2 k_a rho_G^2 (once)       -k_a (p - g) (once)
KHATIB              1/2 k_r b^2                  k_r b / rho^2 n
VIRTUAL             KHATIB + k_v / rho           KHATIB + k_v / rho^2 n
VIRTUAL_PRINTED     KHATIB - k_v / rho           KHATIB - k_v / rho^2 n
NEW, ROBUST         1/2 k_r b^2 rho_G^2          k_r b rho_G^2 / rho^2 n - k_r b^2 (p - g)
==================  ===========================  =========================================

VIRTUAL_PRINTED is the sign printed in the paper's eqs 39-42, which pulls toward the obstacle.
It is offered for comparison only and is not a sensible default; its potential ``-k_v / rho`` is
chosen so that velocity = -grad potential still holds.

The virtual potential ``+-k_v / rho`` is cut to zero outside ``r_O`` as in the paper's eq 38, so
the VIRTUAL and VIRTUAL_PRINTED potentials jump by ``k_v / r_O`` on the shell ``rho = r_O`` and
their velocity jumps by ``k_v / r_O^2``. The Khatib and New terms are continuous there.

ROBUST's field is NEW's: these stateless kernels evaluate it exactly like NEW. The robust method
itself (stuck detection, escape sub-goals, the braking-aware safety filter) keeps state across
planning steps and lives in :mod:`apf_planner.core.robust`; the runner and the planner node call
it there.

**Neighbours** (other vehicles) come as a float64 array ``nbrs`` (K, NB_COLS): each one's position,
velocity (m/s, as its odometry says) and radius (columns ``NB_*``). Every method treats a
neighbour as a moving point obstacle with the vehicle's radius: a sphere of that radius at its
position, moving at its velocity (:func:`with_neighbours` appends those rows to the obstacles;
:func:`command_with_neighbours` is :func:`command` over them). The robust method adds shared
responsibility and a right-hand rule (:mod:`apf_planner.core.robust`).

Below ``min_distance_m`` (on or inside a surface) the distance is clamped: the potential is that
of ``rho = min_distance_m`` and the velocity the worst-case repulsion along the outward normal
(a deviation from the paper, whose potential is infinite there).
"""

from __future__ import annotations

from enum import IntEnum
import math

import numba
import numpy as np

from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_KIND,
    COL_RADIUS,
    COL_VX,
    COL_ZMAX,
    COL_ZMIN,
    KIND_NAMES,
    KIND_SPHERE,
    OBSTACLE_COLS,
    ObstacleSet,
    as_finite_vector,
    containing_obstacle,
    obstacle_distance,
)
from apf_planner.core.params import (
    P_DMIN,
    P_KA,
    P_KR_KHATIB,
    P_KR_NEW,
    P_KV,
    P_RO,
    P_VMAX,
    ApfParams,
)


class Method(IntEnum):
    """The APF method; pass ``int(method)`` to the kernels."""

    KHATIB = 0
    VIRTUAL = 1
    VIRTUAL_PRINTED = 2
    NEW = 3
    ROBUST = 4

    @classmethod
    def parse(cls, name: str) -> Method:
        """The method of a lower-case name: khatib, virtual, virtual_printed, new, robust."""
        key = str(name).strip().upper()
        if key in cls.__members__:
            return cls[key]
        valid = ", ".join(m.name.lower() for m in cls)
        raise ValueError(f"method must be one of {valid}; got {name!r}")


# Plain ints for the kernels (numba freezes module globals at compile time).
KHATIB = int(Method.KHATIB)
VIRTUAL = int(Method.VIRTUAL)
VIRTUAL_PRINTED = int(Method.VIRTUAL_PRINTED)
NEW = int(Method.NEW)
ROBUST = int(Method.ROBUST)


# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _obstacle_terms(method, prm, p, goal, rows, vertices):
    """Sum of the obstacle terms: ``(U_rep, vx, vy, vz)`` (potential m^2/s, velocity m/s)."""
    if method < KHATIB or method > ROBUST:
        raise ValueError("method must be a Method value (0..4)")
    r_o = prm[P_RO]
    inv_ro = 1.0 / r_o
    d_min = prm[P_DMIN]
    gx = p[0] - goal[0]
    gy = p[1] - goal[1]
    gz = p[2] - goal[2]
    rho_g2 = gx * gx + gy * gy + gz * gz
    if method == NEW or method == ROBUST:
        k_r = prm[P_KR_NEW]
    else:
        k_r = prm[P_KR_KHATIB]
    k_v = prm[P_KV]
    u = 0.0
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for i in range(rows.shape[0]):
        d, nx, ny, nz = obstacle_distance(rows, vertices, i, p[0], p[1], p[2])
        if d > r_o:
            continue
        rho = d if d > d_min else d_min
        inv_rho = 1.0 / rho
        b = inv_rho - inv_ro
        if method == NEW or method == ROBUST:
            u += 0.5 * k_r * b * b * rho_g2
            s = k_r * b * rho_g2 * inv_rho * inv_rho
            w = k_r * b * b
            vx += s * nx - w * gx
            vy += s * ny - w * gy
            vz += s * nz - w * gz
        else:
            u += 0.5 * k_r * b * b
            s = k_r * b * inv_rho * inv_rho
            if method == VIRTUAL:
                u += k_v * inv_rho
                s += k_v * inv_rho * inv_rho
            elif method == VIRTUAL_PRINTED:
                u -= k_v * inv_rho
                s -= k_v * inv_rho * inv_rho
            vx += s * nx
            vy += s * ny
            vz += s * nz
    return u, vx, vy, vz


@numba.njit(cache=True)
def potential(method, prm, p, goal, rows, vertices):
    """Total potential U (m^2/s) of ``method`` at ``p`` (3,) for ``goal`` (3,)."""
    gx = p[0] - goal[0]
    gy = p[1] - goal[1]
    gz = p[2] - goal[2]
    u_rep, _, _, _ = _obstacle_terms(method, prm, p, goal, rows, vertices)
    return 0.5 * prm[P_KA] * (gx * gx + gy * gy + gz * gz) + u_rep


@numba.njit(cache=True)
def velocity_terms(method, prm, p, goal, rows, vertices):
    """``(attractive (3,), repulsive (3,))`` velocity terms (m/s); their sum is
    :func:`velocity`. The repulsive term holds every obstacle term (New APF's goal pull too)."""
    _, vx, vy, vz = _obstacle_terms(method, prm, p, goal, rows, vertices)
    k_a = prm[P_KA]
    attractive = np.empty(3)
    repulsive = np.empty(3)
    for k in range(3):
        attractive[k] = -k_a * (p[k] - goal[k])
    repulsive[0] = vx
    repulsive[1] = vy
    repulsive[2] = vz
    return attractive, repulsive


@numba.njit(cache=True)
def velocity(method, prm, p, goal, rows, vertices):
    """Unsaturated velocity -grad U (m/s), float64 (3,)."""
    _, vx, vy, vz = _obstacle_terms(method, prm, p, goal, rows, vertices)
    k_a = prm[P_KA]
    out = np.empty(3)
    out[0] = vx - k_a * (p[0] - goal[0])
    out[1] = vy - k_a * (p[1] - goal[1])
    out[2] = vz - k_a * (p[2] - goal[2])
    return out


@numba.njit(cache=True)
def saturate(v, limit):
    """Scale ``v`` (3,) in place to at most ``limit`` in norm, its direction kept."""
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if speed > limit:
        scale = limit / speed
        v[0] *= scale
        v[1] *= scale
        v[2] *= scale


@numba.njit(cache=True)
def command(method, prm, p, goal, rows, vertices):
    """:func:`velocity` saturated to ``max_speed_m_s`` with its direction kept, float64 (3,)."""
    out = velocity(method, prm, p, goal, rows, vertices)
    saturate(out, prm[P_VMAX])
    return out


# Columns of a neighbour array (K, NB_COLS): another vehicle as this one's planner hears it.
NB_X = 0         # position x, y, z (3 columns), ENU m
NB_VX = 3        # velocity vx, vy, vz (3 columns), ENU m/s
NB_RADIUS = 6    # the neighbour's radius, m
NB_COLS = 7


@numba.njit(cache=True)
def with_neighbours(rows, nbrs):
    """The obstacle rows (N, OBSTACLE_COLS) followed by one sphere row per neighbour of
    ``nbrs`` (K, NB_COLS): centre at its position, its radius, moving at its velocity. Spheres
    use no vertices, so the prisms' vertex slices stay valid."""
    n = rows.shape[0]
    out = np.empty((n + nbrs.shape[0], OBSTACLE_COLS))
    out[:n] = rows
    for j in range(nbrs.shape[0]):
        r = n + j
        for c in range(OBSTACLE_COLS):
            out[r, c] = 0.0
        out[r, COL_KIND] = KIND_SPHERE
        out[r, COL_ZMIN] = -np.inf
        out[r, COL_ZMAX] = np.inf
        for a in range(3):
            out[r, COL_CX + a] = nbrs[j, NB_X + a]
            out[r, COL_VX + a] = nbrs[j, NB_VX + a]
        out[r, COL_RADIUS] = nbrs[j, NB_RADIUS]
    return out


@numba.njit(cache=True)
def command_with_neighbours(method, prm, p, goal, rows, vertices, nbrs):
    """:func:`command` with the neighbours ``nbrs`` (K, NB_COLS) as moving point obstacles of
    their radius (a paper method's view of other vehicles)."""
    return command(method, prm, p, goal, with_neighbours(rows, nbrs), vertices)


# --------------------------------------------------------------------------------------------
# Validating wrappers
# --------------------------------------------------------------------------------------------


def _method(method: Method | str | int) -> int:
    if isinstance(method, str):
        return int(Method.parse(method))
    try:
        return int(Method(method))
    except ValueError as exc:
        valid = ", ".join(f"{m.name.lower()}={m.value}" for m in Method)
        raise ValueError(f"method must be one of {valid}; got {method!r}") from exc


def _checked(
    method: Method | str | int, params: ApfParams, p: object, goal: object, obstacles: ObstacleSet
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, ObstacleSet]:
    if not isinstance(params, ApfParams):
        raise ValueError(f"params must be an ApfParams, got {type(params).__name__}")
    if not isinstance(obstacles, ObstacleSet):
        raise ValueError(f"obstacles must be an ObstacleSet, got {type(obstacles).__name__}")
    return (
        _method(method),
        params.as_array(),
        as_finite_vector(p, "p"),
        as_finite_vector(goal, "goal"),
        obstacles,
    )


def evaluate_potential(
    method: Method | str | int, params: ApfParams, p: object, goal: object, obstacles: ObstacleSet
) -> float:
    """Validated :func:`potential` (m^2/s)."""
    m, prm, p3, g3, obs = _checked(method, params, p, goal, obstacles)
    return float(potential(m, prm, p3, g3, obs.rows, obs.vertices))


def evaluate_velocity(
    method: Method | str | int, params: ApfParams, p: object, goal: object, obstacles: ObstacleSet
) -> np.ndarray:
    """Validated :func:`velocity` (m/s), float64 (3,)."""
    m, prm, p3, g3, obs = _checked(method, params, p, goal, obstacles)
    out: np.ndarray = velocity(m, prm, p3, g3, obs.rows, obs.vertices)
    return out


def evaluate_command(
    method: Method | str | int, params: ApfParams, p: object, goal: object, obstacles: ObstacleSet,
    neighbours: object = None,
) -> np.ndarray:
    """Validated :func:`command` (m/s), float64 (3,): the saturated velocity setpoint; with
    ``neighbours`` (K, NB_COLS), :func:`command_with_neighbours`."""
    m, prm, p3, g3, obs = _checked(method, params, p, goal, obstacles)
    if neighbours is not None:
        nb = as_neighbours(neighbours)
        out: np.ndarray = command_with_neighbours(m, prm, p3, g3, obs.rows, obs.vertices, nb)
        return out
    out = command(m, prm, p3, g3, obs.rows, obs.vertices)
    return out


def as_neighbours(neighbours: object) -> np.ndarray:
    """``neighbours`` as a finite float64 (K, NB_COLS) array with radii >= 0 (ValueError
    naming the problem otherwise)."""
    nb = np.ascontiguousarray(neighbours, dtype=np.float64)
    if nb.ndim != 2 or nb.shape[1] != NB_COLS:
        raise ValueError(f"neighbours must have shape (K, {NB_COLS}), got {nb.shape}")
    if not np.all(np.isfinite(nb)):
        raise ValueError("neighbours must be finite")
    if np.any(nb[:, NB_RADIUS] < 0.0):
        raise ValueError("neighbour radii must be >= 0")
    return nb


def evaluate_velocity_terms(
    method: Method | str | int, params: ApfParams, p: object, goal: object, obstacles: ObstacleSet
) -> tuple[np.ndarray, np.ndarray]:
    """Validated :func:`velocity_terms` (m/s): ``(attractive (3,), repulsive (3,))``."""
    m, prm, p3, g3, obs = _checked(method, params, p, goal, obstacles)
    terms: tuple[np.ndarray, np.ndarray] = velocity_terms(m, prm, p3, g3, obs.rows, obs.vertices)
    return terms


def validate_goal(goal: object, obstacles: ObstacleSet, ground_z_m: float | None = None,
                  safety_radius_m: float = 0.0) -> np.ndarray:
    """``goal`` as a finite float64 (3,) array (m); ValueError if it is not, if it lies inside
    or on the surface of an obstacle, or (given ``ground_z_m``) below the ground plus the
    vehicle's safety radius ``safety_radius_m`` (the planner's ``robust_safety_radius_m``),
    where the ground filter would never let the vehicle reach it."""
    g3 = as_finite_vector(goal, "goal")
    if ground_z_m is not None and not g3[2] >= ground_z_m + safety_radius_m:
        raise ValueError(
            f"goal z {g3[2]:g} m lies below the ground at ground_z_m={ground_z_m:g} m plus the "
            f"safety radius robust_safety_radius_m={safety_radius_m:g} m (lowest goal z "
            f"{ground_z_m + safety_radius_m:g} m)")
    k = containing_obstacle(obstacles, g3)
    if k >= 0:
        kind = KIND_NAMES.get(int(obstacles.rows[k, COL_KIND]), "obstacle")
        raise ValueError(f"goal {g3.tolist()} lies inside obstacle {k} ({kind})")
    return g3

"""APF gains and limits as a frozen dataclass, packed into a float64 array for the kernels.

The defaults are the gain set of docs/design.md §4 with which the paper's qualitative claims
hold on its scenes (point obstacles, influence radius 4 m).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np

from apf_msgs_py.core.parameters import check_declared, param

# Indices into ApfParams.as_array(), in field order. Kernels read the gains through these.
P_KA = 0
P_RO = 1
P_VMAX = 2
P_KR_KHATIB = 3
P_KV = 4
P_KR_NEW = 5
P_DMIN = 6
P_SAFE = 7
P_BRAKE = 8
P_RESPONSE = 9
P_STUCK_WINDOW = 10
P_STUCK_PROGRESS = 11
P_STALL = 12
P_LOOKAHEAD = 13
P_GRID = 14
P_GRID_MARGIN = 15
P_MIN_ALT = 16
P_RIGHT_SPEED = 17
P_RIGHT_RANGE = 18
PARAM_COUNT = 19


@dataclass(frozen=True)
class ApfParams:
    """Gains and limits of the APF methods (SI units, see each field).

    Each field is also the planner node's ``apf.*`` parameter: default, range and description
    are declared here once (:func:`apf_msgs_py.core.parameters.param`).

    Deviation from the paper: the paper's repulsive potentials are infinite on an obstacle's
    surface. Here the obstacle distance ``rho`` is clamped below at ``min_distance_m``, so a point
    on or inside a surface gets the finite, worst-case repulsion of ``rho = min_distance_m``,
    pointing out of the obstacle. Below the clamp the command is that worst-case value, not the
    gradient of the (there constant) clamped potential.
    """

    attractive_gain_1_s: float = param(1.0, 0.0, 100.0, 'k_a, attraction gain, 1/s')
    """k_a, 1/s: attraction ``v = -k_a (p - g)``."""

    influence_radius_m: float = param(4.0, 0.01, 100.0, 'r_O, obstacle influence radius, m')
    """r_O, m: obstacle terms are zero where the surface distance exceeds it."""

    max_speed_m_s: float = param(2.0, 0.01, 20.0, 'v_max, speed limit of the command, m/s')
    """v_max, m/s: the command is saturated to this speed with its direction kept."""

    khatib_repulsive_gain_m4_s: float = param(15.0, 0.0, 10000.0, 'k_r of khatib/virtual, m^4/s')
    """k_r of Khatib, virtual and virtual_printed, m^4/s: ``k_r (1/rho - 1/r_O) / rho^2``."""

    virtual_gain_m3_s: float = param(1.0, 0.0, 10000.0, 'k_v of the virtual force, m^3/s')
    """k_v, m^3/s: virtual potential ``k_v / rho``, velocity ``k_v / rho^2``."""

    new_repulsive_gain_m2_s: float = param(0.25, 0.0, 10000.0, 'k_r of New APF / robust, m^2/s')
    """k_r of New APF (and robust), m^2/s: ``k_r (1/rho - 1/r_O) rho_G^2 / rho^2``."""

    min_distance_m: float = param(0.01, 1e-06, 10.0, 'lower clamp of obstacle distance, m')
    """m, in (0, r_O): lower clamp of the obstacle distance rho (see the class docstring)."""

    # --- robust method only (apf_planner.core.robust) ---------------------------------------

    robust_safety_radius_m: float = param(
        0.68, 0.01, 10.0, 'robust: clearance kept (vehicle radius + margin), m')
    """m: clearance (vehicle centre to obstacle surface) the robust method keeps: Corke's
    vehicle radius 0.48 m plus a 0.2 m margin."""

    robust_brake_accel_m_s2: float = param(
        2.0, 0.1, 50.0, 'robust: braking deceleration assumed, m/s^2')
    """m/s^2: braking deceleration the robust speed limit assumes (half the controller's
    4 m/s^2 acceleration limit, leaving room for tracking error)."""

    robust_response_s: float = param(0.8, 0.0, 5.0, 'robust: velocity lag behind the setpoint, s')
    """s: lag of the vehicle's velocity behind the setpoint that the speed limit allows for:
    1/K_v = 0.5 s of the velocity loop, plus the attitude loop, the acceleration limit and one
    planner period. Calibrated on the paper suite: at 0.5 s the 6-DOF vehicle dipped 0.08 m into
    the safety radius, at 0.8 s it stays outside."""

    robust_stuck_window_s: float = param(
        2.0, 0.1, 60.0, 'robust: time without progress that means stuck, s')
    """s: the robust method is stuck when it has not progressed for this long."""

    robust_stuck_progress_m: float = param(
        0.1, 0.001, 10.0, 'robust: progress that resets the stuck window, m')
    """m: progress (toward the goal, or along the escape path) that resets the stuck window."""

    robust_stall_speed_m_s: float = param(
        0.02, 0.0001, 1.0, 'robust: field speed under which it is stuck at once, m/s')
    """m/s: a field weaker than this away from the goal is a saddle or a minimum: stuck at
    once."""

    robust_lookahead_m: float = param(
        1.5, 0.1, 20.0, 'robust: sub-goal distance along the escape path, m')
    """m: how far ahead along the escape path the virtual sub-goal runs."""

    robust_grid_m: float = param(0.25, 0.05, 5.0, 'robust: escape grid cell size, m')
    """m: cell size of the escape planner's grid (coarsened for very large worlds)."""

    robust_grid_margin_m: float = param(
        5.0, 0.5, 100.0, 'robust: escape grid margin around vehicle and goal, m')
    """m: the escape grid spans the box of vehicle and goal grown by this much horizontally
    (and by half of it vertically)."""

    robust_min_altitude_m: float = param(
        0.3, -1000.0, 1000.0, 'robust: lowest z of the escape grid, m')
    """m: lowest z of the escape grid (above the ground: the grid keeps the vehicle off it)."""

    robust_right_hand_m_s: float = param(
        1.5, 0.0, 20.0, 'robust: sideways speed of the right-hand rule for a neighbour ahead, m/s')
    """m/s: the right-hand rule's sideways command for another vehicle straight ahead at the
    safety radius (:func:`apf_planner.core.robust.right_hand`; 0 turns the rule off)."""

    robust_right_hand_range_m: float = param(
        4.0, 0.01, 100.0, 'robust: room beyond the safety radius where the right-hand rule acts, '
        'm')
    """m: room to another vehicle's body beyond the safety radius within which the right-hand
    rule acts, fading linearly to zero there."""

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"ApfParams {field.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"ApfParams {field.name} must be finite, got {value!r}")
        for name in (
            "attractive_gain_1_s",
            "khatib_repulsive_gain_m4_s",
            "virtual_gain_m3_s",
            "new_repulsive_gain_m2_s",
        ):
            if getattr(self, name) < 0.0:
                raise ValueError(f"ApfParams {name} must be >= 0, got {getattr(self, name)!r}")
        if self.influence_radius_m <= 0.0:
            raise ValueError(
                f"ApfParams influence_radius_m must be > 0, got {self.influence_radius_m!r}"
            )
        for name in (
            "robust_safety_radius_m",
            "robust_brake_accel_m_s2",
            "robust_stuck_window_s",
            "robust_stuck_progress_m",
            "robust_stall_speed_m_s",
            "robust_lookahead_m",
            "robust_grid_m",
            "robust_grid_margin_m",
        ):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"ApfParams {name} must be > 0, got {getattr(self, name)!r}")
        if self.robust_response_s < 0.0:
            raise ValueError(
                f"ApfParams robust_response_s must be >= 0, got {self.robust_response_s!r}"
            )
        if self.max_speed_m_s <= 0.0:
            raise ValueError(f"ApfParams max_speed_m_s must be > 0, got {self.max_speed_m_s!r}")
        if not 0.0 < self.min_distance_m < self.influence_radius_m:
            raise ValueError(
                "ApfParams min_distance_m must lie in (0, influence_radius_m="
                f"{self.influence_radius_m!r}), got {self.min_distance_m!r}"
            )

    def as_array(self) -> np.ndarray:
        """The gains as a float64 array of shape (PARAM_COUNT,), indexed by the P_* constants."""
        # Field by field: dataclasses.astuple deep-copies and costs ~15x more per call.
        return np.array([getattr(self, field.name) for field in fields(self)], dtype=np.float64)

    @classmethod
    def from_array(cls, values: np.ndarray) -> ApfParams:
        """Inverse of :meth:`as_array` (validates like the constructor)."""
        array = np.asarray(values, dtype=np.float64)
        if array.shape != (PARAM_COUNT,):
            raise ValueError(
                f"ApfParams array must have shape ({PARAM_COUNT},), got {array.shape}"
            )
        return cls(*(float(v) for v in array))

WORKSPACE_PREFIX = 'workspace'
"""Prefix of the planner node's workspace parameters."""


@dataclass(frozen=True)
class WorkspaceParams:
    """Where the vehicle may fly (the planner node's ``workspace.*`` parameters): goals within
    ``|x|, |y| <= half_width_m`` around the odom origin and ``z <= max_altitude_m``, above the
    ground, a half-space below ``ground_z_m`` that every method's command keeps out of
    (:func:`apf_planner.core.robust.ground_filter`) and no goal may lie in.

    Chosen defaults: 1 km across and 120 m high, what a small site (and the usual 120 m ceiling
    for small unmanned aircraft) allows; the ground at z = 0. A goal outside the box is refused,
    naming the coordinate, its value and the bound; the planner keeps its last valid goal.
    """

    half_width_m: float = param(
        500.0, 1.0, 100_000.0, 'workspace: goals within |x|, |y| <= this of the odom origin, m')
    """m: half the side of the workspace square, centred on the odom origin."""

    max_altitude_m: float = param(
        120.0, 0.1, 100_000.0, 'workspace: highest goal z in odom, m')
    """m: highest goal altitude (z in odom)."""

    ground_z_m: float = param(
        0.0, -10000.0, 10000.0, 'height of the ground plane, m (the scenario\'s ground_z_m)')
    """m: height of the ground plane (ENU z); the launcher and the runner pass the scenario's."""

    def __post_init__(self) -> None:
        check_declared(self, WORKSPACE_PREFIX)
    def refusal(self, goal: np.ndarray) -> str:
        """Why ``goal`` (3,) m lies outside the workspace ('' when it is inside)."""
        for axis, value in zip('xy', goal[:2], strict=True):
            if abs(float(value)) > self.half_width_m:
                return (f'goal {axis} {float(value):.6g} m is outside the workspace '
                        f'[-{self.half_width_m:g}, {self.half_width_m:g}] m '
                        f'(workspace.half_width_m)')
        if float(goal[2]) > self.max_altitude_m:
            return (f'goal z {float(goal[2]):.6g} m is above the workspace ceiling '
                    f'{self.max_altitude_m:g} m (workspace.max_altitude_m)')
        return ''

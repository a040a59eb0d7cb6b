"""APF gains and limits as a frozen dataclass, packed into a float64 array for the kernels.

The defaults are the gain set of DESIGN.md section 3 with which the paper's qualitative claims
hold on its scenes (point obstacles, influence radius 4 m).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np

# Indices into ApfParams.as_array(), in field order. Kernels read the gains through these.
P_KA = 0
P_RO = 1
P_VMAX = 2
P_KR_KHATIB = 3
P_KV = 4
P_KR_NEW = 5
P_DMIN = 6
PARAM_COUNT = 7


@dataclass(frozen=True)
class ApfParams:
    """Gains and limits of the APF methods (SI units, see each field).

    Deviation from the paper: the paper's repulsive potentials are infinite on an obstacle's
    surface. Here the obstacle distance ``rho`` is clamped below at ``min_distance_m``, so a point
    on or inside a surface gets the finite, worst-case repulsion of ``rho = min_distance_m``,
    pointing out of the obstacle. Below the clamp the command is that worst-case value, not the
    gradient of the (there constant) clamped potential.
    """

    attractive_gain_1_s: float = 1.0
    """k_a, 1/s: attraction ``v = -k_a (p - g)``."""

    influence_radius_m: float = 4.0
    """r_O, m: obstacle terms are zero where the surface distance exceeds it."""

    max_speed_m_s: float = 2.0
    """v_max, m/s: the command is saturated to this speed with its direction kept."""

    khatib_repulsive_gain_m4_s: float = 15.0
    """k_r of Khatib, virtual and virtual_printed, m^4/s: ``k_r (1/rho - 1/r_O) / rho^2``."""

    virtual_gain_m3_s: float = 1.0
    """k_v, m^3/s: virtual potential ``k_v / rho``, velocity ``k_v / rho^2``."""

    new_repulsive_gain_m2_s: float = 0.25
    """k_r of New APF (and robust), m^2/s: ``k_r (1/rho - 1/r_O) rho_G^2 / rho^2``."""

    min_distance_m: float = 0.01
    """m, in (0, r_O): lower clamp of the obstacle distance rho (see the class docstring)."""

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

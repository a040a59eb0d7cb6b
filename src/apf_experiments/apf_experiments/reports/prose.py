"""Sentences of the reports formatted from the objects that hold their numbers (the loop rates,
the progress rule, the world generator), so the text follows the code."""

from __future__ import annotations

from collections.abc import Iterable

from apf_experiments.worlds.generator import WorldParams
from apf_msgs_py.core.progress import ProgressRule
from apf_msgs_py.core.rates import LoopRates


def rate_text(rate_hz: float) -> str:
    """``1000.0`` -> ``'1 kHz'``, ``250.0`` -> ``'250 Hz'``."""
    if rate_hz >= 1000.0 and rate_hz % 1000.0 == 0.0:
        return f'{rate_hz / 1000.0:g} kHz'
    return f'{rate_hz:g} Hz'


def physics_rate_text(rates: LoopRates) -> str:
    """The physics (RK4) rate, e.g. ``'1 kHz'``."""
    return rate_text(round(1.0 / rates.physics_dt_s, 9))


def goal_rule_text(rule: ProgressRule) -> str:
    """``'within 0.1 m of the goal at under 0.1 m/s for 1 s'``."""
    return (f'within {rule.goal_tolerance_m:g} m of the goal at under '
            f'{rule.speed_tolerance_m_s:g} m/s for {rule.hold_s:g} s')


def time_limit_text(limits_s: Iterable[float]) -> str:
    """``'60 simulated s'`` when every limit is the same, else ``"each scenario's time limit"``."""
    unique = set(limits_s)
    if len(unique) == 1:
        return f'{unique.pop():g} simulated s'
    return 'each scenario\'s time limit'


def range_text(bounds: tuple[float, float], unit: str) -> str:
    """``(1.0, 4.0), 'm'`` -> ``'1-4 m'``."""
    return f'{bounds[0]:g}-{bounds[1]:g} {unit}'


def world_volume_text(params: WorldParams) -> str:
    """``'20 m x 20 m x 6 m'``."""
    side = 2.0 * params.half_width_m
    return f'{side:g} m x {side:g} m x {params.height_m:g} m'

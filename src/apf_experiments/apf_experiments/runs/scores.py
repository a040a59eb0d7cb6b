"""Benchmark figures of flight records: success, collisions, time to goal, path length, failures.

A flight record is one entry of the ``runs`` list that ``scripts/experiments.py`` writes (a
mapping with at least ``outcome``, ``reached``, ``collided``, ``time_to_goal_s``,
``path_length_m``, ``start`` and ``goal``; random-world runs add ``category``, ``density``,
``moving``, ``final_position`` and ``escape_plans``).

- A flight **succeeds** when its outcome is ``REACHED``: the goal rule held within the time limit
  and the vehicle never came closer to an obstacle surface than its radius.
- A flight **collides** when that clearance fell below the vehicle radius (``collided``), whether
  it reached the goal or not.
- Time to goal and the path ratio (path length over the straight start-goal distance) are
  medians over the successful flights.

:func:`failure_kind` sorts a failed flight into one of ``FAILURE_KINDS`` from its record alone.

Pure Python and numpy: part of the ``quad_sim`` core, it never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

SUCCESS = 'REACHED'
"""The outcome of a successful flight (``apf_experiments.sim.runner.Outcome.REACHED``)."""

FAILURE_KINDS: tuple[str, ...] = ('collision', 'stopped short of the goal', 'saddle',
                                  'local minimum', 'timeout', 'crash')
"""What a failed flight looks like, in the order the report lists them:

- ``collision``: the vehicle came within its radius of an obstacle surface (reached or not);
- ``stopped short of the goal``: it came to rest within ``NEAR_GOAL_M`` of the goal (a goal near
  an obstacle: repulsion balances the attraction before the goal, GNRON);
- ``saddle``: it came to rest on the vertical plane through start and goal of a symmetric world
  (within ``ON_PLANE_M``): the field has no component across the plane;
- ``local minimum``: it came to rest elsewhere (between two obstacles, in a U, in a pocket of
  clutter);
- ``timeout``: still moving at the time limit (oscillating or circling);
- ``crash``: the flight ended CRASHED (hit the ground too fast, or left the physical states);
  it outranks the others, and is listed last so the older columns keep their places.
"""

NEAR_GOAL_M = 1.5
"""m: a failed flight ending closer than this to the goal stopped short of it."""
ON_PLANE_M = 0.05
"""m: a failed flight ending closer than this to the start-goal plane of a symmetric world sat on
the saddle."""


@dataclass(frozen=True)
class Summary:
    """Figures of a set of flights (rates are fractions in [0, 1]; NaN when there are none)."""

    flights: int
    successes: int
    collisions: int
    median_time_to_goal_s: float
    """Median over the successful flights, s (NaN if none)."""
    median_path_ratio: float
    """Median path length over straight-line distance, successful flights (NaN if none)."""
    outcomes: Mapping[str, int]

    @property
    def success_rate(self) -> float:
        return self.successes / self.flights if self.flights else math.nan

    @property
    def collision_rate(self) -> float:
        return self.collisions / self.flights if self.flights else math.nan


def succeeded(run: Mapping[str, Any]) -> bool:
    """Whether the flight reached its goal without a collision."""
    return bool(run['outcome'] == SUCCESS)


def path_ratio(run: Mapping[str, Any]) -> float:
    """Path length over the straight start-goal distance (NaN for a zero distance)."""
    straight = math.dist(run['start'], run['goal'])
    return float(run['path_length_m']) / straight if straight > 0.0 else math.nan


def summarize(runs: Iterable[Mapping[str, Any]]) -> Summary:
    """The figures of ``runs`` (see the module docstring)."""
    runs = list(runs)
    good = [r for r in runs if succeeded(r)]
    outcomes: dict[str, int] = {}
    for r in runs:
        outcomes[r['outcome']] = outcomes.get(r['outcome'], 0) + 1
    times = [r['time_to_goal_s'] for r in good if r['time_to_goal_s'] is not None]
    ratios = [path_ratio(r) for r in good]
    return Summary(
        flights=len(runs),
        successes=len(good),
        collisions=sum(bool(r['collided']) for r in runs),
        median_time_to_goal_s=float(np.median(times)) if times else math.nan,
        median_path_ratio=float(np.nanmedian(ratios)) if ratios else math.nan,
        outcomes=outcomes,
    )


def off_plane_distance(start: Sequence[float], goal: Sequence[float],
                       p: Sequence[float]) -> float:
    """Horizontal distance (m) of ``p`` from the vertical plane through ``start`` and ``goal``
    (from the vertical line through ``start`` when the two share x and y)."""
    a = np.asarray(start, dtype=np.float64)[:2]
    d = np.asarray(goal, dtype=np.float64)[:2] - a
    q = np.asarray(p, dtype=np.float64)[:2] - a
    length = float(np.linalg.norm(d))
    if length == 0.0:
        return float(np.linalg.norm(q))
    return abs(float(d[0] * q[1] - d[1] * q[0])) / length


def failure_kind(run: Mapping[str, Any]) -> str | None:
    """The kind (one of ``FAILURE_KINDS``) of a failed flight; None for a successful one.

    Uses ``final_position`` and ``category`` when the record has them (random worlds); without a
    final position a resting failure counts as a local minimum.
    """
    if succeeded(run):
        return None
    if run['outcome'] == 'CRASHED':
        return 'crash'
    if run['collided']:
        return 'collision'
    if run['outcome'] == 'TIMEOUT':
        return 'timeout'
    final_distance = run.get('final_distance_m')
    if final_distance is not None and final_distance < NEAR_GOAL_M:
        return 'stopped short of the goal'
    final = run.get('final_position')
    if (final is not None and run.get('category') == 'symmetric'
            and off_plane_distance(run['start'], run['goal'], final) < ON_PLANE_M):
        return 'saddle'
    return 'local minimum'


def failure_counts(runs: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """How many of ``runs`` failed in each of ``FAILURE_KINDS`` (every kind present)."""
    counts = dict.fromkeys(FAILURE_KINDS, 0)
    for r in runs:
        kind = failure_kind(r)
        if kind is not None:
            counts[kind] += 1
    return counts


def density_bins(densities: Sequence[float], edges: Sequence[float],
                 flags: Sequence[bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Success rate per density bin: ``(bin centres, rates (NaN for an empty bin), counts)``.

    ``edges`` (K + 1,) are the bin edges (a density equal to the last edge falls in the last
    bin); ``flags`` says, per flight, whether it succeeded.
    """
    d = np.asarray(densities, dtype=np.float64)
    ok = np.asarray(flags, dtype=bool)
    e = np.asarray(edges, dtype=np.float64)
    index = np.clip(np.searchsorted(e, d, side='right') - 1, 0, len(e) - 2)
    counts = np.bincount(index, minlength=len(e) - 1)
    hits = np.bincount(index, weights=ok.astype(np.float64), minlength=len(e) - 1)
    with np.errstate(invalid='ignore', divide='ignore'):
        rates = np.where(counts > 0, hits / np.maximum(counts, 1), np.nan)
    return 0.5 * (e[:-1] + e[1:]), rates, counts


@dataclass(frozen=True)
class SwarmSummary:
    """Figures of a set of multi-vehicle flights (rates are fractions; NaN when there are
    none). A flight succeeds when every vehicle reached its goal with no collision of either
    kind (its outcome is REACHED)."""

    flights: int
    successes: int
    agent_collisions: int
    """Flights in which two vehicles came within twice the vehicle radius."""
    obstacle_collisions: int
    """Flights in which a vehicle came within its radius of an obstacle."""
    median_time_to_goal_s: float
    """Median last arrival over the successful flights, s."""
    median_path_ratio: float
    """Median over the successful flights of the vehicles' paths together over their
    straight start-goal distances together."""
    min_separation_m: float
    """Closest two vehicles came over all the flights, m."""

    @property
    def success_rate(self) -> float:
        return self.successes / self.flights if self.flights else math.nan


def swarm_summary(runs: Sequence[Mapping[str, Any]],
                  straight_m: Sequence[float]) -> SwarmSummary:
    """The figures of multi-vehicle ``runs``; ``straight_m[k]``: the sum of run k's vehicles'
    straight start-goal distances, m (a run record holds the first vehicle's start and goal
    only)."""
    good = [(r, s) for r, s in zip(runs, straight_m, strict=True) if succeeded(r)]
    times = [r['time_to_goal_s'] for r, _ in good if r['time_to_goal_s'] is not None]
    ratios = [float(r['path_length_m']) / s for r, s in good if s > 0.0]
    seps = [r['min_separation_m'] for r in runs if r['min_separation_m'] is not None]
    return SwarmSummary(
        flights=len(runs), successes=len(good),
        agent_collisions=sum(bool(r['agent_collided']) for r in runs),
        obstacle_collisions=sum(bool(r['collided']) for r in runs),
        median_time_to_goal_s=float(np.median(times)) if times else math.nan,
        median_path_ratio=float(np.median(ratios)) if ratios else math.nan,
        min_separation_m=float(min(seps)) if seps else math.nan)

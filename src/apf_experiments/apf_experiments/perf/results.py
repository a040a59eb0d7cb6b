"""What every benchmark shares: its configuration, its result, the targets and the report.

The benchmarks themselves are in :mod:`apf_experiments.perf.core` (in-process cores) and
:mod:`apf_experiments.perf.graph` (the three-node ROS graph); ``scripts/bench.py`` runs them and
prints :func:`format_table` and writes :func:`bench_document` as ``out/bench.json``.

Every benchmark compiles (warms up) before it is timed, repeats its measurement and reports the
best repeat (the least disturbed by other processes on the machine); the median is kept beside it
in the details.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import os
import platform
import statistics
from typing import Any

import numba
import numpy as np

SEED = 20240611
"""Seed of every random draw in the benchmarks."""
BATCH_SIZE = 1000
"""Scenarios per batch for ``batch_scenario_s_per_s``."""

TARGETS: dict[str, tuple[str | None, float]] = {
    'apf_evals_per_s': ('10', 100_000.0),
    'sim_rtf_single': (None, 50.0),
    'batch_scenario_s_per_s': (None, 20_000.0),
    'swarm_vehicle_s_per_s': (None, 2_000.0),
    'graph_rtf_fast': (None, 4.0),
    'graph_hostile_on_time_pct': (None, 99.0),
    'sweep_workers2_ratio': (None, 1.8),
}
"""Target per benchmark: (entry of a keyed result or None, minimum value)."""
MAX_TARGETS: dict[str, float] = {'graph_latency_p99_ms': 3.0, 'lidar_scan_ms': 10.0,
                                  'map_update_ms': 5.0, 'apf_eval_map_us': 200.0}
"""Targets that are upper bounds (strictly under)."""


@dataclass(frozen=True)
class BenchConfig:
    """How hard to measure."""

    repeats: int = 5
    """Timed repeats per measurement (the best is reported)."""
    apf_calls: int = 200_000
    """Field evaluations per repeat at the smallest obstacle count (fewer at larger counts)."""
    single_flights: int = 20
    """Flights per repeat of ``sim_rtf_single``."""
    batch_size: int = BATCH_SIZE
    graph_runs: int = 3
    """Launches per graph benchmark (RTF: the best is reported; latency: the median p99)."""
    sweep_count: int = 1000
    """Worlds of ``sweep_flights_per_s`` (seed 1, robust, 6-DOF)."""
    sweep_repeats: int = 2
    """Repeats of the sweep measurements (each one serial and one two-worker run)."""

    @classmethod
    def quick(cls) -> BenchConfig:
        return cls(repeats=2, apf_calls=50_000, single_flights=5, graph_runs=1,
                   sweep_count=200, sweep_repeats=1)


@dataclass
class BenchResult:
    """One benchmark's headline value (a number or an object of numbers) and its details."""

    value: float | dict[str, float]
    unit: str
    details: dict[str, Any] = field(default_factory=dict)


Benchmark = Callable[[BenchConfig], BenchResult]
"""A benchmark: measures under a :class:`BenchConfig`, returns a :class:`BenchResult`."""


def best_and_median(samples: list[float]) -> tuple[float, float]:
    """The best (largest) of rate samples and their median.

    Raises:
        ValueError: no samples.
    """
    if not samples:
        raise ValueError('best_and_median: no samples')
    return max(samples), statistics.median(samples)


def environment() -> dict[str, Any]:
    """The machine and library versions the benchmarks ran on."""
    return {
        'python': platform.python_version(),
        'numpy': np.__version__,
        'numba': numba.__version__,
        'numba_threads': numba.get_num_threads(),
        'numba_threading_layer': getattr(numba.config, 'THREADING_LAYER', 'unknown'),
        'cpu_count': os.cpu_count(),
        'machine': platform.machine(),
        'processor': platform.processor() or platform.machine(),
        'timing': 'best of repeats (median in details)',
    }


def format_value(value: float) -> str:
    """A figure for the table: thousands separated, two decimals under 100."""
    return f'{value:,.0f}' if value >= 100 else f'{value:,.2f}'


def verdict(name: str, value: float | dict[str, float]) -> str:
    """The benchmark's target and whether ``value`` meets it ('' when it has none)."""
    if name in MAX_TARGETS and not isinstance(value, dict):
        bound = MAX_TARGETS[name]
        return f'target < {format_value(bound)}: {"ok" if value < bound else "ABOVE"}'
    if name not in TARGETS:
        return ''
    entry, target = TARGETS[name]
    if isinstance(value, dict):
        got = value[entry] if entry is not None else min(value.values())
    else:
        got = value
    where = f' at {entry}' if entry is not None else ''
    return f'target >= {format_value(target)}{where}: {"ok" if got >= target else "BELOW"}'


def format_table(results: dict[str, BenchResult]) -> str:
    """The printed table: one line per benchmark, one more per entry of a keyed result."""
    lines = []
    for name, res in results.items():
        if isinstance(res.value, dict):
            lines.append(f'{name} ({res.unit})  {verdict(name, res.value)}')
            for key, v in res.value.items():
                lines.append(f'    {key:<32} {format_value(v):>14}')
        else:
            lines.append(f'{name:<26} {format_value(res.value):>14}  {res.unit}  '
                         f'{verdict(name, res.value)}')
    return '\n'.join(lines)


def bench_document(results: dict[str, BenchResult], env: dict[str, Any], cfg: BenchConfig,
                   quick: bool) -> dict[str, Any]:
    """The JSON document (``out/bench.json``): each benchmark's value under its name (the keys
    other tools read), then ``units``, ``details``, ``environment`` and ``config``."""
    doc: dict[str, Any] = {name: res.value for name, res in results.items()}
    doc['units'] = {name: res.unit for name, res in results.items()}
    doc['details'] = {name: res.details for name, res in results.items()}
    doc['environment'] = env
    doc['config'] = {'quick': quick, 'repeats': cfg.repeats, 'seed': SEED}
    return doc

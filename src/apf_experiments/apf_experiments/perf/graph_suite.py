"""The graph benchmarks of ``make bench --graph``, by JSON key: the graph's own
(:mod:`apf_experiments.perf.graph`) and the live view's (:mod:`apf_experiments.perf.view`, which
builds on the graph's launch)."""

from __future__ import annotations

import functools
from pathlib import Path

from apf_experiments.perf.graph import (
    bench_graph_hostile_on_time,
    bench_graph_latency,
    bench_graph_latency_recording,
    bench_graph_latency_viz_off,
    bench_graph_rtf_fast,
    bench_graph_rtf_swarm4,
)
from apf_experiments.perf.results import Benchmark
from apf_experiments.perf.view import bench_foxglove_view_cpu_pct, bench_graph_latency_foxglove

GRAPH_BENCHMARK_NAMES = ('graph_rtf_fast', 'graph_latency_p99_ms', 'graph_latency_p99_ms_viz_off',
                         'graph_latency_p99_ms_recording', 'graph_hostile_on_time_pct',
                         'graph_rtf_swarm4', 'graph_latency_p99_ms_foxglove',
                         'foxglove_view_cpu_pct')
"""The graph benchmarks' JSON keys, in the order they run."""


def graph_benchmarks(launch_script: Path) -> dict[str, Benchmark]:
    """The graph benchmarks by JSON key, each running ``launch_script`` (``scripts/launch.py``)."""
    benches = (bench_graph_rtf_fast, bench_graph_latency, bench_graph_latency_viz_off,
               bench_graph_latency_recording, bench_graph_hostile_on_time,
               bench_graph_rtf_swarm4, bench_graph_latency_foxglove, bench_foxglove_view_cpu_pct)
    return {name: functools.partial(bench, launch_script)
            for name, bench in zip(GRAPH_BENCHMARK_NAMES, benches, strict=True)}

#!/usr/bin/env python3
"""Benchmarks of the numba cores: field evaluations, one flight, a batch of flights.

Usage::

    python scripts/bench.py                    # full run, readable table
    python scripts/bench.py --quick            # fewer repeats
    python scripts/bench.py --json out/bench.json
    python scripts/bench.py --only sim_rtf_single apf_evals_per_s

Every benchmark compiles (warms up) before it is timed, repeats its measurement and reports the
best repeat (the least disturbed by other processes on the machine); the median is kept beside it
in the JSON details. Wall time comes from ``time.perf_counter``; simulated time from the runner's
results, never from the clock.

Benchmarks are named functions in :data:`apf_experiments.perf.core.BENCHMARKS` (in-process
cores) and :func:`apf_experiments.perf.graph_suite.graph_benchmarks` (the three-node ROS graph, run
with ``--graph``). Each takes a :class:`~apf_experiments.perf.results.BenchConfig` and returns a
:class:`~apf_experiments.perf.results.BenchResult`; adding one is adding an entry.

JSON keys read by other tools (top level): ``apf_evals_per_s`` (object keyed by obstacle count
"2", "10", "100", "1000"), ``sim_rtf_single``, ``batch_scenario_s_per_s``. ``details`` holds the
per-benchmark measurements, ``environment`` the machine and library versions. Graph keys:
``graph_rtf_fast``, ``graph_latency_p99_ms`` (planner RViz topics on, the default),
``graph_latency_p99_ms_viz_off`` (off), ``graph_latency_p99_ms_recording`` (with --record),
``graph_hostile_on_time_pct`` (setpoints on time under a hostile flood of every input topic) and
``graph_rtf_swarm4`` (the 4-vehicle swap through the graph in lockstep, reported), and the live
view's (``apf_experiments.perf.view``): ``graph_latency_p99_ms_foxglove`` (``--foxglove`` with a
client subscribed to everything) and ``foxglove_view_cpu_pct`` (the view's CPU, % of one core,
on a real-time LiDAR flight with that client).
Sweep keys (``apf_experiments.perf.sweep``): ``sweep_flights_per_s`` (robust flights per wall s
on 1000 seed-1 worlds, 6-DOF, world generation included, serial), ``sweep_flights_per_s_workers2``
(the same on a local Dask cluster of two workers) and ``sweep_workers2_ratio`` (their ratio).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

from apf_experiments.perf.core import BENCHMARKS
from apf_experiments.perf.graph_suite import graph_benchmarks
from apf_experiments.perf.results import (
    BenchConfig,
    BenchResult,
    bench_document,
    environment,
    format_table,
)

GRAPH_BENCHMARKS = graph_benchmarks(Path(__file__).with_name('launch.py'))
"""Benchmarks of the three-node ROS graph, run with ``--graph`` (they start processes)."""


def main(argv: list[str] | None = None) -> int:
    names = list(BENCHMARKS) + list(GRAPH_BENCHMARKS)
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the results to FILE')
    parser.add_argument('--quick', action='store_true', help='fewer repeats (a rough figure)')
    parser.add_argument('--only', nargs='+', choices=names, metavar='NAME',
                        help=f'run only these benchmarks ({", ".join(names)})')
    parser.add_argument('--graph', action='store_true',
                        help='also run the ROS graph benchmarks (GRAPH_BENCHMARKS)')
    args = parser.parse_args(argv)

    cfg = BenchConfig.quick() if args.quick else BenchConfig()
    env = environment()
    print(f"numba {env['numba']} ({env['numba_threads']} threads, layer "
          f"{env['numba_threading_layer']}), numpy {env['numpy']}, python {env['python']}, "
          f"{env['cpu_count']} CPUs; {cfg.repeats} repeats, best reported")

    selected = dict(BENCHMARKS)
    if args.graph:
        selected.update(GRAPH_BENCHMARKS)
    if args.only:
        selected = {n: f for n, f in {**BENCHMARKS, **GRAPH_BENCHMARKS}.items()
                    if n in args.only}
    results: dict[str, BenchResult] = {}
    for name, bench in selected.items():
        t0 = time.perf_counter()
        results[name] = bench(cfg)
        results[name].details['benchmark_wall_s'] = time.perf_counter() - t0
    print(format_table(results))
    if not args.graph:
        print('graph benchmarks: see --graph')

    if args.json:
        doc = bench_document(results, env, cfg, args.quick)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + '\n', encoding='utf-8')
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

#!/usr/bin/env python3
"""Gain study: fly every combination of a spec's planner parameters over a suite.

Usage::

    scripts/ros_env.sh python scripts/sweep.py SPEC.yaml --json OUT.json \\
        [--workers N | --scheduler ADDRESS] [--markdown F] [--plot F]

The spec (``apf_experiments.runs.sweep``; unknown keys are an error)::

    method: robust            # any method
    model: 6dof               # 6dof | point
    suite: random             # random | paper
    seed: 1
    count: 200                # worlds (random suite)
    grid:                     # ROS parameter names of the planner (apf.*, progress.*)
      apf.influence_radius_m: [2.0, 3.0, 4.0]
      apf.robust_safety_radius_m: [0.6, 0.68]
    random: {samples: 8, seed: 7, ranges: {apf.new_repulsive_gain_m2_s: [0.1, 1.0]}}

Without ``--workers`` or ``--scheduler`` the flights run in this process; ``--workers N`` starts
a local Dask cluster of N worker processes, ``--scheduler tcp://host:8786`` uses an existing one.
The JSON is the same on each. It holds ``combinations`` (per combination: ``params``,
``flights``, ``success_rate``, ``collision_rate``, ``median_time_to_goal_s``,
``median_path_ratio``, ``pareto``) and ``best`` (its ``index`` and the same keys), chosen by
``best_rule``: the highest success rate among the combinations without a collision, then the
shortest median time to goal. ``--markdown`` writes the table, ``--plot`` success against median
time to goal with the Pareto front.

Exit code: 0 on success, 1 when the cluster fails, 2 on a usage or spec error.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys
import time

from apf_experiments.runs.distributed import Engine, EngineError
from apf_experiments.runs.sweep import SpecError, load_spec, markdown, plot, run_sweep, write_json


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0],
                                     epilog='Exit code: 0 done, 1 cluster failure, 2 usage.')
    parser.add_argument('spec', type=Path, metavar='SPEC.yaml', help='the sweep spec')
    parser.add_argument('--json', type=Path, metavar='OUT.json', required=True,
                        help='write the combinations and the best one here')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--workers', type=int, metavar='N',
                        help='fly on a local Dask cluster of N worker processes')
    engine.add_argument('--scheduler', metavar='ADDRESS',
                        help='fly on the Dask cluster at ADDRESS (tcp://host:8786)')
    parser.add_argument('--markdown', type=Path, metavar='F', help='write the table here')
    parser.add_argument('--plot', type=Path, metavar='F',
                        help='write success against median time to goal here (PNG)')
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        print(f'sweep.py: error: {exc}', file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        with Engine(workers=args.workers, scheduler=args.scheduler) as engine:
            print(f'engine: {engine.describe()}', file=sys.stderr, flush=True)
            doc = run_sweep(spec, engine)
            stats = engine.stats
    except EngineError as exc:
        print(f'sweep.py: error: {exc}', file=sys.stderr)
        return 1
    wall = time.monotonic() - t0
    write_json(args.json, doc)
    best = doc['best']
    print(f'{len(doc["combinations"])} combinations, {stats.flights} flights in {wall:.1f} s '
          f'({stats.flights / max(wall, 1e-9):.1f} flights/s); best #{best["index"]} '
          f'{best["params"]}: success {best["success_rate"]}, collisions '
          f'{best["collision_rate"]}, median time {best["median_time_to_goal_s"]} s',
          file=sys.stderr)
    print(f'wrote {args.json}', file=sys.stderr)
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(doc), encoding='utf-8')
        print(f'wrote {args.markdown}', file=sys.stderr)
    if args.plot is not None:
        plot(args.plot, doc)
        print(f'wrote {args.plot}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())

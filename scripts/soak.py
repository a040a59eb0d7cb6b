#!/usr/bin/env python3
"""Fly one graph for hours of simulated time in a random world and check that it stays flat.

Fast (lockstep) mode; a new goal between free points of the world whenever the last one ends.
Reports goals sent and reached, outcomes, each node's resident memory at start and end, deadline
misses and log lines per node (library: ``apf_experiments.graph.soak``).

Examples::

    scripts/ros_env.sh python scripts/soak.py --hours 1 --json out/soak.json
    scripts/ros_env.sh python scripts/soak.py --hours 0.01 --seed 3 --world 7

Exit code: 0 when every criterion held (no node died, memory growth under 20 MB per node, no
deadline miss, every goal the grid says is reachable reached), 1 when one did not, 2 when the
graph could not start or a node died.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from apf_experiments.graph.soak import (
    SoakOptions,
    main_exit_code,
    report_text,
    run_soak,
    write_report,
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--hours', type=float, required=True, help='simulated hours to fly')
    parser.add_argument('--seed', type=int, default=1, help='random world generator seed')
    parser.add_argument('--world', type=int, default=0, help='world index of that seed')
    parser.add_argument('--method', default='robust', help='planner method (default robust)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: lease a free one of 200-219)')
    parser.add_argument('--out', type=Path, default=Path('out/soak'),
                        help='folder for the node logs and the world file (default out/soak)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='stop after this many wall seconds')
    parser.add_argument('--json', type=Path, default=None, metavar='OUT',
                        help='write the report as JSON to OUT')
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        opt = SoakOptions(hours=args.hours, seed=args.seed, world=args.world,
                          method=args.method, domain_id=args.domain_id, out=args.out,
                          wall_timeout_s=args.timeout)
    except ValueError as exc:
        print(f'soak: {exc}', file=sys.stderr)
        return 2
    try:
        report = run_soak(opt)
    except (RuntimeError, ValueError) as exc:
        print(f'soak: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('soak: interrupted', file=sys.stderr)
        return 130
    print(report_text(report), flush=True)
    if args.json is not None:
        write_report(report, args.json)
        print(f'wrote {args.json}', flush=True)
    return main_exit_code(report)


if __name__ == '__main__':
    sys.exit(main())

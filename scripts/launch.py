#!/usr/bin/env python3
"""Start the APF quadrotor graph (simulator, planner, controller) and fly it.

A plain-Python stand-in for ``ros2 launch``: each node runs as its own process with its installed
params file, discovery stays on this machine, and the launcher watches the flight over the same
topics any ROS tool would see.

Examples::

    scripts/ros_env.sh python scripts/launch.py --fast --goal 2 -2 2 --exit-on-reached
    scripts/ros_env.sh python scripts/launch.py --scenario table_iii --method khatib --goal 2 2 2
    scripts/ros_env.sh python scripts/launch.py          # then send goals with ros2 topic pub
    scripts/ros_env.sh python scripts/launch.py --fast --goal 2 -2 2 --record out/bag
    scripts/ros_env.sh python scripts/launch.py --fast --goal 2 -2 2 --perception lidar
    scripts/ros_env.sh python scripts/launch.py --goal 2 -2 2 --foxglove   # ws://localhost:8765

Exit code: 0 when the goal was reached (or, with no goal, on Ctrl-C / --timeout), 1 when it was
not, 2 when the graph could not start or a node died, 130 on Ctrl-C during a flight.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys

from apf_experiments.graph.launcher import (
    VIEW_DEFAULT_HOST,
    VIEW_DEFAULT_PORT,
    Launcher,
    LaunchError,
    LaunchOptions,
)
from apf_experiments.runs.suites import UsageError


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='demo',
                        help='built-in scenario (demo, table_i..table_viii) or a YAML file')
    parser.add_argument('--test-id', type=int, default=0,
                        help='test of the scenario whose start is used (0: the first)')
    parser.add_argument('--goal', type=float, nargs=3, metavar=('X', 'Y', 'Z'),
                        help='goal in odom (ENU, m); without it, wait for goals on goal_pose')
    parser.add_argument('--method', help='planner method (default: the scenario\'s)')
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument('--fast', action='store_true',
                       help='lockstep: run as fast as the graph can exchange messages')
    speed.add_argument('--rtf', type=float, default=1.0,
                       help='real-time factor in real-time mode (default 1)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='stop after this many wall seconds')
    parser.add_argument('--time-limit', type=float, default=None,
                        help='simulated seconds a flight may take (default: the scenario\'s)')
    parser.add_argument('--exit-on-reached', action='store_true',
                        help='stop as soon as the goal is reached')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0),
                        help='ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID or 0)')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for summary.json, trajectory.png and the node logs')
    parser.add_argument('--record', type=Path, default=None, metavar='DIR',
                        help='record every topic to the rosbag2 folder DIR (MCAP, simulated '
                             'time), replacing an earlier recording there')
    parser.add_argument('--perception', choices=('truth', 'lidar'), default='truth',
                        help='truth: the planner avoids the obstacles markers (default); lidar: '
                             'the simulator publishes its LiDAR on points and the planner flies '
                             'on points alone')
    parser.add_argument('--foxglove', type=int, nargs='?', const=VIEW_DEFAULT_PORT,
                        default=None, metavar='PORT',
                        help='serve the flight live to Foxglove on ws://HOST:PORT (default port '
                             f'{VIEW_DEFAULT_PORT}; 0: a free one); see docs/guide/live-view.md')
    parser.add_argument('--foxglove-host', default=VIEW_DEFAULT_HOST, metavar='HOST',
                        help=f'address the live view binds to (default {VIEW_DEFAULT_HOST}: this '
                             'machine only)')
    parser.add_argument('--foxglove-mcap', type=Path, default=None, metavar='FILE',
                        help='write the live view\'s channels to this MCAP file too (starts the '
                             'view), replacing an earlier one')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME=VALUE',
                        help='extra parameter, e.g. apf_planner:apf.max_speed_m_s=1.5')
    args = parser.parse_args(argv)
    if args.goal is not None and not all(math.isfinite(v) for v in args.goal):
        parser.error(f'--goal must be finite, got {args.goal}')
    if not (math.isfinite(args.rtf) and 0.01 <= args.rtf <= 100.0):
        parser.error(f'--rtf must lie in [0.01, 100], got {args.rtf}')
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        parser.error(f'--foxglove PORT must lie in [0, 65535], got {args.foxglove}')
    return args


def options(args: argparse.Namespace) -> LaunchOptions:
    """The parsed flags as the library's :class:`LaunchOptions`."""
    return LaunchOptions(
        scenario=args.scenario, test_id=args.test_id,
        goal=None if args.goal is None else tuple(args.goal), method=args.method,
        fast=args.fast, real_time_factor=args.rtf, timeout_s=args.timeout,
        time_limit_s=args.time_limit, exit_on_reached=args.exit_on_reached,
        domain_id=args.domain_id, out=args.out, record=args.record, params=tuple(args.param),
        perception=args.perception, foxglove_port=args.foxglove,
        foxglove_host=args.foxglove_host, foxglove_mcap=args.foxglove_mcap)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        launcher = Launcher(options(args))
    except LaunchError as exc:
        print(exc, file=sys.stderr, flush=True)
        return exc.exit_code
    except UsageError as exc:  # a scenario file with an error: experiments.py's message
        print(f'launch.py: error: {exc}', file=sys.stderr, flush=True)
        return 2
    return launcher.run()


if __name__ == '__main__':
    sys.exit(main())

#!/usr/bin/env python3
"""Send a goal, a mission or a command to a running graph (docs/guide/operations.md).

    scripts/send_goal.py X Y Z                  a goal (odom frame, ENU, metres)
    scripts/send_goal.py mission FILE.yaml      a mission: waypoints flown in order
    scripts/send_goal.py takeoff|land|hold|resume|cancel|emergency_stop [--all]

``--namespace /uavK`` addresses one vehicle of a multi-vehicle graph; ``--all`` sends a command
to every vehicle (``/all/<command>``). For machines without the ``ros2`` CLI. A goal or a mission
is published latched (transient local) and the script waits until every subscription the graph
has on it has matched it; a command is a std_srvs/srv/Trigger call whose answer is printed. Exit
status: 0 sent (a command: it succeeded), 1 no graph or the command refused, 2 bad arguments. On
a full ROS 2 install the equivalents are::

    ros2 topic pub --once /goal_pose geometry_msgs/msg/PoseStamped \\
      "{header: {frame_id: odom}, pose: {position: {x: 2.0, y: -2.0, z: 2.0}}}"
    ros2 service call /land std_srvs/srv/Trigger

A mission file lists the waypoints, each ``[x, y, z]`` in ``odom``::

    waypoints:
      - [1.5, 8.0, 2.0]
      - [1.5, 6.5, 2.5]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from apf_msgs_py import names

MATCH_TIMEOUT_S = 10.0
MISSION = 'mission'
MAX_WAYPOINTS = 1000  # the planner's bound (apf_planner.core.operations.MAX_WAYPOINTS)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in (*names.COMMANDS, MISSION):
        return _command(argv)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('xyz', type=float, nargs=3, metavar='X Y Z')
    parser.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    args = parser.parse_args(argv)
    if not all(math.isfinite(v) for v in args.xyz):
        parser.error(f'the goal must be finite, got {args.xyz}')
    return _publish(args.namespace, 'goal', args.xyz)


def _command(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('verb', choices=(*names.COMMANDS, MISSION))
    parser.add_argument('file', nargs='?', type=Path, help='mission: the waypoints (YAML)')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    where.add_argument('--all', action='store_true',
                       help='a command for every vehicle of a multi-vehicle graph')
    args = parser.parse_args(argv)
    if args.verb == MISSION:
        if args.file is None:
            parser.error('mission needs a FILE.yaml of waypoints')
        if args.all:
            parser.error('--all is for commands; a mission goes to one vehicle (--namespace)')
        try:
            waypoints = load_waypoints(args.file)
        except (OSError, ValueError) as exc:
            parser.error(f'{args.file}: {exc}')
        return _publish(args.namespace, MISSION, waypoints)
    if args.file is not None:
        parser.error(f'{args.verb} takes no file')
    service = f'{names.ALL_NAMESPACE}/{args.verb}' if args.all else \
        f'{args.namespace.rstrip("/")}/{args.verb}'
    return _call(service)


def load_waypoints(path: Path) -> list[list[float]]:
    """The waypoints of a mission file (see the module docstring).

    Raises:
        OSError: the file cannot be read.
        ValueError: not a mapping with ``waypoints``, a waypoint that is not three finite
            numbers, none or more than :data:`MAX_WAYPOINTS`.
    """
    import yaml

    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or not isinstance(data.get('waypoints'), list):
        raise ValueError('expected a mapping with a list "waypoints" of [x, y, z]')
    out = []
    for k, w in enumerate(data['waypoints']):
        if not (isinstance(w, list) and len(w) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in w)):
            raise ValueError(f'waypoint {k} must be three finite numbers [x, y, z], got {w!r}')
        out.append([float(v) for v in w])
    if not 1 <= len(out) <= MAX_WAYPOINTS:
        raise ValueError(f'a mission has 1 to {MAX_WAYPOINTS} waypoints, got {len(out)}')
    return out


def _publish(namespace: str, what: str, value: list) -> int:
    """A goal (X Y Z) or a mission (waypoints), latched, once every subscriber has matched."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as NavPath
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from apf_msgs_py import conversions as conv
    from apf_msgs_py import qos

    rclpy.init()
    node = rclpy.create_node('send_goal', namespace=namespace or None)
    try:
        if what == MISSION:
            msg = NavPath()
            msg.header.frame_id = names.WORLD_FRAME
            msg.poses = [conv.pose_from_goal(w, conv.s_to_stamp(0.0)) for w in value]
            pub = node.create_publisher(NavPath, names.MISSION, qos.LATCHED)
        else:
            msg = conv.pose_from_goal(value, conv.s_to_stamp(0.0))
            pub = node.create_publisher(PoseStamped, names.GOAL_POSE, qos.LATCHED)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        start = node.get_clock().now()
        # Wait until every subscription the graph knows of (the planner's, a launcher's) has
        # matched this publisher: graph events, not a sleep.
        while not 0 < node.count_subscribers(pub.topic_name) <= pub.get_subscription_count():
            executor.spin_once(timeout_sec=0.05)
            if (node.get_clock().now() - start).nanoseconds * 1e-9 > MATCH_TIMEOUT_S:
                print(f'no subscriber on {pub.topic_name} within {MATCH_TIMEOUT_S:g} s: is the '
                      f'graph running on this ROS_DOMAIN_ID?', file=sys.stderr)
                return 1
        pub.publish(msg)
        # Latched: wait until the sample is acknowledged by every matched reader.
        pub.wait_for_all_acked(Duration(seconds=MATCH_TIMEOUT_S))
        if what == MISSION:
            print(f'mission of {len(value)} waypoints sent on {pub.topic_name}')
        else:
            print(f'goal {value} sent on {pub.topic_name}')
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _call(service: str) -> int:
    """Call the std_srvs/Trigger ``service``; print its answer."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    rclpy.init()
    node = rclpy.create_node('send_command')
    try:
        client = node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=MATCH_TIMEOUT_S):
            print(f'no {service} service within {MATCH_TIMEOUT_S:g} s: is the graph running on '
                  'this ROS_DOMAIN_ID (and the namespace right)?', file=sys.stderr)
            return 1
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=MATCH_TIMEOUT_S)
        result = future.result()
        if result is None:
            print(f'{service}: no answer within {MATCH_TIMEOUT_S:g} s', file=sys.stderr)
            return 1
        if result.success:
            print(f'{service}: {result.message}')
            return 0
        print(f'{service} refused: {result.message}', file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())

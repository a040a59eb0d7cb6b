#!/usr/bin/env python3
"""Send a goal to a running graph: ``scripts/send_goal.py X Y Z`` (odom frame, ENU, metres).

For machines without the ``ros2`` CLI. The goal is published latched (transient local) and the
script waits until the planner's subscription has matched it, then exits; on a full ROS 2 install
the equivalent is::

    ros2 topic pub --once /goal_pose geometry_msgs/msg/PoseStamped \\
      "{header: {frame_id: odom}, pose: {position: {x: 2.0, y: -2.0, z: 2.0}}}"
"""

from __future__ import annotations

import argparse
import math
import sys

MATCH_TIMEOUT_S = 10.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('xyz', type=float, nargs=3, metavar='X Y Z')
    parser.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    args = parser.parse_args(argv)
    if not all(math.isfinite(v) for v in args.xyz):
        parser.error(f'the goal must be finite, got {args.xyz}')

    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from apf_msgs_py import conversions as conv
    from apf_msgs_py import names, qos

    rclpy.init()
    node = rclpy.create_node('send_goal', namespace=args.namespace or None)
    try:
        pub = node.create_publisher(PoseStamped, names.GOAL_POSE, qos.LATCHED)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        start = node.get_clock().now()
        # Wait until every goal_pose subscription the graph knows of (the planner's, a
        # launcher's) has matched this publisher: graph events, not a sleep.
        while not 0 < node.count_subscribers(pub.topic_name) <= pub.get_subscription_count():
            executor.spin_once(timeout_sec=0.05)
            if (node.get_clock().now() - start).nanoseconds * 1e-9 > MATCH_TIMEOUT_S:
                print(f'no subscriber on {pub.topic_name} within {MATCH_TIMEOUT_S:g} s: is the '
                      f'graph running on this ROS_DOMAIN_ID?', file=sys.stderr)
                return 1
        pub.publish(conv.pose_from_goal(args.xyz, conv.s_to_stamp(0.0)))
        # Latched: wait until the sample is acknowledged by every matched reader.
        pub.wait_for_all_acked(Duration(seconds=MATCH_TIMEOUT_S))
        print(f'goal {args.xyz} sent on {pub.topic_name}')
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())

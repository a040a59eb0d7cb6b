"""``scripts/send_goal.py`` over real DDS: a node in the test hears the goal as the planner does
(one volatile and one latched subscription on ``goal_pose``), on a ROS domain of its own."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
from graph_harness import lease_domain
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from apf_msgs_py import names, qos

ROOT = Path(__file__).resolve().parents[1]
SEND_GOAL = ROOT / 'scripts' / 'send_goal.py'
WALL_LIMIT_S = 60.0
GOAL = (2.5, -1.25, 3.0)


def send_goal(*argv: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, str(SEND_GOAL), *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize('namespace', ['', '/uav1'])
def test_the_goal_reaches_both_kinds_of_subscriber(namespace: str) -> None:
    lease = lease_domain()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    node = rclpy.create_node('goal_listener', namespace=namespace or None, context=context)
    heard: dict[str, list[PoseStamped]] = {'volatile': [], 'latched': []}
    for kind, profile in (('volatile', qos.USER_INPUT_VOLATILE),
                          ('latched', qos.USER_INPUT_LATCHED)):
        node.create_subscription(PoseStamped, names.GOAL_POSE,
                                 lambda msg, k=kind: heard[k].append(msg), profile)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        flags = ('--namespace', namespace) if namespace else ()
        proc = send_goal(*(str(v) for v in GOAL), *flags,
                         env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id)))
        deadline = time.monotonic() + WALL_LIMIT_S
        while proc.poll() is None or not all(heard.values()):
            assert time.monotonic() < deadline, f'no goal heard: {heard}'
            executor.spin_once(timeout_sec=0.05)
        out, err = proc.communicate()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    assert proc.returncode == 0, err
    topic = f'{namespace}/{names.GOAL_POSE}'
    assert out.strip() == f'goal {list(GOAL)} sent on {topic}'
    for kind, msgs in heard.items():
        assert len(msgs) == 1, kind
        msg = msgs[0]
        assert msg.header.frame_id == names.WORLD_FRAME
        p, q = msg.pose.position, msg.pose.orientation
        assert (p.x, p.y, p.z) == GOAL
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize(('argv', 'message'), [
    (('nan', '0', '2'), 'the goal must be finite'),
    (('1', 'inf', '2'), 'the goal must be finite'),
    (('1', '2'), 'the following arguments are required: X Y Z'),
    (('1', 'two', '3'), "invalid float value: 'two'"),
])
def test_a_bad_goal_exits_with_a_message(argv: tuple[str, ...], message: str) -> None:
    proc = send_goal(*argv)
    out, err = proc.communicate(timeout=WALL_LIMIT_S)
    assert proc.returncode == 2 and message in err
    assert 'sent' not in out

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


# --- commands and missions ------------------------------------------------------------------

def _serve_and_run(namespace: str, served: dict[str, tuple[bool, str]], argv: tuple[str, ...],
                   listen_mission: bool = False):
    """Serve std_srvs/Trigger ``served`` (service name -> its answer) and, with
    ``listen_mission``, listen on ``mission``, in ``namespace`` on a domain of its own; run
    ``send_goal.py argv`` there. (returncode, stdout, stderr, calls heard, missions heard)."""
    from nav_msgs.msg import Path as NavPath
    from std_srvs.srv import Trigger

    lease = lease_domain()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    node = rclpy.create_node('command_stub', namespace=namespace or None, context=context)
    calls: list[str] = []
    missions: list[NavPath] = []

    def answer(name: str, request, response):
        calls.append(name)
        response.success, response.message = served[name]
        return response

    for name in served:
        node.create_service(Trigger, name, lambda rq, rs, n=name: answer(n, rq, rs))
    if listen_mission:
        node.create_subscription(NavPath, names.MISSION, missions.append, qos.LATCHED)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        proc = send_goal(*argv, env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id)))
        deadline = time.monotonic() + WALL_LIMIT_S
        while proc.poll() is None or (listen_mission and not missions):
            assert time.monotonic() < deadline, 'send_goal.py did not finish'
            executor.spin_once(timeout_sec=0.05)
        out, err = proc.communicate()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    return proc.returncode, out, err, calls, missions


def test_a_command_is_called_and_its_answer_printed() -> None:
    rc, out, err, calls, _ = _serve_and_run(
        '/uav2', {'land': (True, 'landing at [0.00, 1.00]'), 'hold': (False, 'x')},
        ('land', '--namespace', '/uav2'))
    assert rc == 0 and calls == ['land'], err
    assert out.strip() == '/uav2/land: landing at [0.00, 1.00]'


def test_a_refused_command_exits_1_with_its_reason() -> None:
    rc, out, err, calls, _ = _serve_and_run('', {'resume': (False, 'nothing to resume')},
                                            ('resume',))
    assert rc == 1 and calls == ['resume']
    assert '/resume refused: nothing to resume' in err and out == ''


def test_all_calls_the_fleet_service() -> None:
    rc, out, _, calls, _ = _serve_and_run(
        '/all', {'emergency_stop': (True, 'uav1: EMERGENCY STOP; uav2: EMERGENCY STOP')},
        ('emergency_stop', '--all'))
    assert rc == 0 and calls == ['emergency_stop']
    assert out.startswith('/all/emergency_stop: uav1: EMERGENCY STOP')


def test_a_mission_file_is_published_as_a_path(tmp_path) -> None:
    mission = tmp_path / 'square.yaml'
    mission.write_text('waypoints:\n  - [1.5, 8.0, 2.0]\n  - [1.5, 6.5, 2.5]\n  - [0, 6.5, 2.5]\n')
    rc, out, err, _, missions = _serve_and_run('/uav1', {}, ('mission', str(mission),
                                                             '--namespace', '/uav1'),
                                               listen_mission=True)
    assert rc == 0, err
    assert out.strip() == 'mission of 3 waypoints sent on /uav1/mission'
    (path,) = missions
    assert path.header.frame_id == names.WORLD_FRAME
    assert [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in path.poses] == \
        [(1.5, 8.0, 2.0), (1.5, 6.5, 2.5), (0.0, 6.5, 2.5)]


@pytest.mark.parametrize(('text', 'message'), [
    ('waypoints: []\n', 'a mission has 1 to 1000 waypoints, got 0'),
    ('waypoints:\n  - [1, 2]\n', 'waypoint 0 must be three finite numbers'),
    ('waypoints:\n  - [1, 2, .nan]\n', 'waypoint 0 must be three finite numbers'),
    ('- [1, 2, 3]\n', 'expected a mapping with a list "waypoints"'),
])
def test_a_bad_mission_file_exits_2_with_a_message(tmp_path, text: str, message: str) -> None:
    mission = tmp_path / 'bad.yaml'
    mission.write_text(text)
    proc = send_goal('mission', str(mission))
    out, err = proc.communicate(timeout=WALL_LIMIT_S)
    assert proc.returncode == 2 and message in err, err
    assert 'sent' not in out


def test_all_with_a_mission_or_a_namespace_is_refused(tmp_path) -> None:
    proc = send_goal('land', '--all', '--namespace', '/uav1')
    _, err = proc.communicate(timeout=WALL_LIMIT_S)
    assert proc.returncode == 2 and 'not allowed with argument' in err

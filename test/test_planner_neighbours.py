"""The planner node among other vehicles: neighbours heard on their odometry topics become the
core's neighbour rows (the sample stamped before the planning instant, the configured radius),
without DDS traffic (the node's callbacks are fed directly)."""

from __future__ import annotations

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from apf_msgs_py import conversions as conv
from apf_msgs_py import serialized
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_msgs_py.core.vehicle import STATE_SIZE
from apf_planner import node as planner_node
from apf_planner.core.fields import NB_COLS, Method, command, command_with_neighbours
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import RobustPlanner

T_NS = 2_000_000_000
ODOM_NS = 4_000_000  # one odometry period
GOAL = np.array([6.0, 0.0, 2.0])
OWN = np.array([0.0, 0.0, 2.0])


def state_at(position, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    state = np.zeros(STATE_SIZE)
    state[0:3] = position
    state[3:6] = velocity
    return state


@pytest.fixture
def planner(context):
    made = []

    def make(method='robust', neighbours='/uav2/odom,/uav3/odom,/uav1/odom'):
        node = planner_node.ApfPlannerNode(context=context, namespace='uav1', parameter_overrides=[
            Parameter('method', value=method), Parameter('neighbours', value=neighbours),
            Parameter('viz.enabled', value=False)])
        sent: list[bytes] = []
        node._cmd_pub.publish = sent.append  # type: ignore[method-assign]
        node._take_goal(conv.pose_from_goal(GOAL, conv.ns_to_stamp(0)))
        made.append(node)
        return node, sent

    yield make
    for node in made:
        node.hot_path.destroy()
        node.destroy_node()


def plan(node, sent) -> np.ndarray:
    node._on_odom(serialized.OdometryWriter().write(state_at(OWN), T_NS))
    msg = deserialize_message(sent[-1], TwistStamped)
    return np.array([msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z])


def hear(node, index, stamp_ns, position, velocity=(0.0, 0.0, 0.0)) -> None:
    node._neighbours[index].hear(serialized.OdometryWriter().write(
        state_at(position, velocity), stamp_ns))


def test_own_odometry_is_no_neighbour(planner):
    node, _ = planner()
    assert [n.topic for n in node._neighbours] == ['/uav2/odom', '/uav3/odom']


def test_robust_plans_with_the_sample_before_the_planning_instant(planner):
    node, sent = planner()
    hear(node, 0, T_NS - ODOM_NS, (2.0, 0.0, 2.0), (-1.0, 0.0, 0.0))
    hear(node, 0, T_NS, (1.0, 0.0, 2.0), (-1.0, 0.0, 0.0))  # same instant: not yet used
    got = plan(node, sent)
    expected = RobustPlanner().command(ApfParams(), T_NS * 1e-9, OWN, GOAL, ObstacleSet.of([]),
                                       np.array([[2.0, 0.0, 2.0, -1.0, 0.0, 0.0, 0.48]]))
    assert np.allclose(got, expected, rtol=0, atol=1e-12)
    assert got[1] < -0.1  # the right-hand rule: a neighbour ahead, keep right


def test_a_silent_neighbour_is_left_out(planner):
    node, sent = planner()
    hear(node, 1, T_NS - 2_000_000_000, (2.0, 0.0, 2.0))  # 2 s old
    got = plan(node, sent)
    alone = RobustPlanner().command(ApfParams(), T_NS * 1e-9, OWN, GOAL, ObstacleSet.of([]))
    assert np.allclose(got, alone, rtol=0, atol=1e-12)
    assert node._heard == 0


def test_paper_methods_see_neighbours_as_moving_points(planner):
    node, sent = planner(method='new')
    hear(node, 0, T_NS - ODOM_NS, (1.2, 0.8, 2.0))
    got = plan(node, sent)
    prm = ApfParams().as_array()
    nb = np.array([[1.2, 0.8, 2.0, 0.0, 0.0, 0.0, 0.48]])
    expected = command_with_neighbours(int(Method.NEW), prm, OWN, GOAL, np.zeros((0, 16)),
                                       np.zeros((0, 2)), nb)
    assert np.allclose(got, expected, rtol=0, atol=1e-12)
    assert not np.allclose(got, command(int(Method.NEW), prm, OWN, GOAL, np.zeros((0, 16)),
                                        np.zeros((0, 2))))
    assert NB_COLS == nb.shape[1]

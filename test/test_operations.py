"""Operating the graph over real topics and services (lockstep): the time to goal counted from
the goal's acceptance, the vehicle's state machine and its std_srvs/Trigger commands, missions.

Each test runs its own graph on its own domain and waits on what it hears (odometry time,
planner_status, service answers), never on fixed sleeps; budgets are simulated seconds, the
wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from graph_harness import GraphHarness
import numpy as np

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py.core.progress import FlightState

# 2 m from the demo start (0, 8, 2), in the open: reached (and held) in about 5 simulated s.
SHORT_GOAL = np.array([0.0, 6.0, 2.0])
BUDGET_S = 20.0
WALL_LIMIT_S = 180.0
# The planner and the probe each time the flight from the newest odometry they heard when the
# goal came: they may differ by the odometry periods between their two arrivals.
ACCEPTANCE_TOL_S = 0.1


def volatile_goal_publisher(h: GraphHarness):
    """A publisher with ``ros2 topic pub``'s default QoS (reliable, volatile), matched."""
    pub = h.probe.create_publisher(PoseStamped, names.GOAL_POSE, qos.USER_INPUT_VOLATILE)
    h.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, 'goal subscribers to match')
    return pub


def test_a_goal_stamped_zero_is_timed_from_its_acceptance(harnesses):
    # ros2 topic pub sends stamp 0; the goal goes out 3 simulated s into the run. The planner's
    # time to goal is the flight's, not the time since 0 (issue 24).
    h = harnesses()
    pub = volatile_goal_publisher(h)
    h.wait_sim_time(3.0)
    pub.publish(conv.pose_from_goal(SHORT_GOAL, conv.s_to_stamp(0.0)))
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.status.time_to_goal_s is not None
               or h.probe.t_s - t0 > BUDGET_S, WALL_LIMIT_S, 'the planner to say REACHED')
    planner = h.probe.status.time_to_goal_s
    assert planner is not None and h.probe.status.state == FlightState.REACHED.name
    probe = h.probe.time_to_goal_s
    assert probe is not None
    assert abs(planner - probe) < ACCEPTANCE_TOL_S, (planner, probe)
    assert planner < h.probe.t_s - 3.0 - 1.0, 'timed from the stamp, not from the acceptance'

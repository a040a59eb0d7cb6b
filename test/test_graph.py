"""Topic-level tests: the three nodes as separate processes over real DDS (lockstep mode).

Each test runs its own graph on its own ROS_DOMAIN_ID and waits on what it hears (odometry time,
planner status, log lines), never on fixed sleeps. Budgets are simulated seconds; the wall-clock
limits only catch a hung graph.
"""

from __future__ import annotations

import re

from geometry_msgs.msg import PoseStamped
from graph_harness import GraphHarness
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from visualization_msgs.msg import Marker, MarkerArray

from apf_experiments.sim.runner import FlightSetup, fly
from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py.core.progress import FlightState, Outcome
from apf_planner.core.fields import Method
from quad_sim.core.scenario import builtin_scenario

DEMO_GOAL = np.array([2.0, -2.0, 2.0])
# 2 m from the demo start (0, 8, 2), in the open: reached (and held) in about 5 simulated s.
SHORT_GOAL = np.array([0.0, 6.0, 2.0])
# The demo flight reaches its goal after about 8 simulated seconds.
DEMO_BUDGET_S = 20.0
WALL_LIMIT_S = 120.0
# Position hold after the planner dies (issue: altitude error < 0.2 m, drift < 0.3 m over 3 s).
HOLD_ALTITUDE_TOL_M = 0.2
HOLD_DRIFT_TOL_M = 0.3
HOLD_WINDOW_S = 3.0
# Time the vehicle gets to brake onto its hold point before the drift window starts.
HOLD_BRAKE_S = 1.5
# Agreement of the graph with the in-process runner on the final position.
FINAL_POSITION_TOL_M = 0.1
LOCKSTEP_PATH_TOL_M = 0.005
LOCKSTEP_CLEARANCE_TOL_M = 0.001
# Simulated time of the agreement flights (Khatib's GNRON end point is stuck well before).
AGREEMENT_LIMIT_S = 15.0


def reached(h: GraphHarness) -> bool:
    return h.probe.state is FlightState.REACHED


def volatile_goal_publisher(h: GraphHarness):
    """A publisher with ``ros2 topic pub``'s default QoS (reliable, volatile), matched."""
    pub = h.probe.create_publisher(PoseStamped, names.GOAL_POSE, qos.USER_INPUT_VOLATILE)
    # The probe's own volatile subscription and the planner's.
    h.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, 'goal subscribers to match')
    return pub


def test_volatile_goal_is_reached_within_budget(harnesses):
    h = harnesses()
    pub = volatile_goal_publisher(h)
    pub.publish(conv.pose_from_goal(SHORT_GOAL, conv.s_to_stamp(h.probe.t_s)))
    t0 = h.probe.t_s
    h.wait_for(lambda: reached(h) or h.probe.t_s - t0 > DEMO_BUDGET_S, WALL_LIMIT_S, 'the goal')
    assert reached(h), f'not reached within {DEMO_BUDGET_S} simulated s'
    assert np.linalg.norm(h.probe.position - SHORT_GOAL) < 0.1
    h.wait_for(lambda: h.probe.status.state == 'REACHED', 10.0, 'the planner to say REACHED')


def test_bad_inputs_are_refused_and_the_flight_goes_on(harnesses):
    h = harnesses()
    h.probe.send_goal(DEMO_GOAL)
    h.wait_sim_time(h.probe.t_s + 1.0)
    pub = volatile_goal_publisher(h)
    stamp = conv.s_to_stamp(h.probe.t_s)
    nan_goal = conv.pose_from_goal(np.array([np.nan, 0.0, 2.0]), stamp)
    map_goal = conv.pose_from_goal(np.array([-5.0, -5.0, 2.0]), stamp)
    map_goal.header.frame_id = 'map'
    pub.publish(nan_goal)
    pub.publish(map_goal)
    marker_pub = h.probe.create_publisher(MarkerArray, names.OBSTACLES, qos.USER_INPUT_VOLATILE)
    h.wait_for(lambda: marker_pub.get_subscription_count() >= 1, 10.0, 'obstacle subscribers')
    bad = Marker(type=Marker.CYLINDER, action=Marker.ADD, ns='bad', id=7)
    bad.header.frame_id = names.WORLD_FRAME
    bad.pose.orientation.w = 1.0
    bad.scale.x = bad.scale.y = -1.0
    bad.scale.z = 4.0
    arrow = Marker(type=Marker.ARROW, action=Marker.ADD, ns='bad', id=8)
    arrow.header.frame_id = names.WORLD_FRAME
    arrow.pose.orientation.w = 1.0
    marker_pub.publish(MarkerArray(markers=[bad, arrow]))

    def logged() -> bool:
        log = h.log(names.PLANNER_NODE)
        return ('goal refused' in log and 'nan' in log and "'map'" in log
                and "ns='bad' id=7 refused" in log and "ns='bad' id=8 refused" in log)

    h.wait_for(logged, 20.0, 'the refusals in the planner log')
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.status.state == 'REACHED' or h.probe.t_s - t0 > DEMO_BUDGET_S,
               WALL_LIMIT_S, 'the planner to reach the last valid goal')
    assert h.probe.status.state == 'REACHED'
    assert np.linalg.norm(h.probe.position - DEMO_GOAL) < 0.1


RESUMED = re.compile(r'setpoints resumed at t=([\d.]+) s')


def held_position(controller_log: str) -> tuple[np.ndarray, float]:
    """The position the controller announced it holds after losing its setpoints, and the
    simulated time it began to (from its log line: the probe's own clock may lag behind)."""
    match = re.search(r'no setpoint for [^:]*: holding position \[([^\]]*)\] at t=([\d.]+) s',
                      controller_log)
    assert match, 'the controller did not announce the position it holds'
    return np.array([float(v) for v in match.group(1).split(',')]), float(match.group(2))


def test_planner_killed_controller_holds_and_restarted_planner_resumes(harnesses):
    h = harnesses()
    h.probe.send_goal(DEMO_GOAL)  # latched: a restarted planner gets it again
    h.wait_for(lambda: h.probe.status.state == FlightState.TRACKING.name, 30.0,
               'the planner to track the goal')
    h.wait_sim_time(h.probe.t_s + 3.0)  # three seconds into the flight, at speed
    h.kill(names.PLANNER_NODE)
    h.wait_for(lambda: 'holding position' in h.log(names.CONTROLLER_NODE).split(
        'setpoints resumed')[-1], 20.0, 'the controller to hold position')
    hold, t_hold = held_position(h.log(names.CONTROLLER_NODE))
    h.wait_sim_time(t_hold + HOLD_BRAKE_S + HOLD_WINDOW_S)
    samples = np.asarray(h.probe.samples)
    window = samples[samples[:, 0] >= t_hold + HOLD_BRAKE_S]
    drift = np.max(np.linalg.norm(window[:, 1:3] - hold[:2], axis=1))
    altitude_error = np.max(np.abs(window[:, 3] - hold[2]))
    assert drift < HOLD_DRIFT_TOL_M, f'horizontal drift {drift:.3f} m while holding'
    assert altitude_error < HOLD_ALTITUDE_TOL_M, f'altitude error {altitude_error:.3f} m'
    assert not reached(h)

    # Whether the controller held once before the first setpoint ("no setpoint yet", then
    # "setpoints resumed") depends on which node the simulator's start found first: count the
    # resumes from here on.
    resumed_before = len(RESUMED.findall(h.log(names.CONTROLLER_NODE)))
    h.restart(names.PLANNER_NODE)
    h.wait_for(lambda: len(RESUMED.findall(h.log(names.CONTROLLER_NODE))) == resumed_before + 1,
               30.0, 'the controller to resume')
    # The budget runs from the resumed setpoints (the controller's time of it: the probe's own
    # clock may lag behind), not from the restart.
    t0 = float(RESUMED.findall(h.log(names.CONTROLLER_NODE))[-1])
    h.wait_for(lambda: reached(h) or h.probe.t_s - t0 > DEMO_BUDGET_S, WALL_LIMIT_S,
               'the goal after the restart')
    assert reached(h)


@pytest.mark.parametrize(('scenario', 'test_id', 'method', 'expect'), [
    ('table_viii', 1, 'new', Outcome.REACHED),
    ('table_iii', 2, 'khatib', Outcome.STUCK),  # GNRON: stops 0.15 m short of the goal
])
def test_graph_agrees_with_in_process_runner(harnesses, scenario, test_id, method, expect):
    sc = builtin_scenario(scenario)
    test = next(t for t in sc.tests if t.id == test_id)
    setup = FlightSetup(method=Method.parse(method), time_limit_s=AGREEMENT_LIMIT_S)
    ref = fly(test.start, test.goal, sc.obstacles, setup)
    assert ref.outcome is expect
    h = harnesses(sim={'scenario': scenario, 'test_id': test.id}, planner={'method': method})
    h.probe.send_goal(test.goal)
    t0 = h.probe.t_s
    if expect is Outcome.REACHED:
        h.wait_for(lambda: reached(h) or h.probe.t_s - t0 > setup.time_limit_s, WALL_LIMIT_S,
                   'the goal')
        assert reached(h)
    else:
        h.wait_sim_time(t0 + ref.sim_time_s, WALL_LIMIT_S)
        assert h.probe.state is FlightState.STUCK
    error = np.linalg.norm(h.probe.position - ref.final_position)
    assert error < FINAL_POSITION_TOL_M, f'graph ends {error:.3f} m from the in-process run'
    # Lockstep with the planner: the graph flies the runner's path, not merely its outcome.
    # (Measured: 0.1 mm and 1e-7 m; the first setpoint acts one control period late.)
    assert abs(h.probe.path_length_m - ref.path_length_m) < LOCKSTEP_PATH_TOL_M
    assert abs(h.probe.min_clearance_m - ref.min_clearance_m) < LOCKSTEP_CLEARANCE_TOL_M


def set_parameter(h: GraphHarness, name: str, value: str) -> tuple[bool, str]:
    """``ros2 param set /apf_planner NAME VALUE`` for a string value, over the service."""
    client = h.probe.create_client(SetParameters, f'/{names.PLANNER_NODE}/set_parameters')
    h.wait_for(client.service_is_ready, 10.0, 'the parameter service')
    request = SetParameters.Request(parameters=[ParameterMsg(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                        string_value=value))])
    future = client.call_async(request)
    h.wait_for(future.done, 10.0, 'the parameter service to answer')
    result = future.result().results[0]
    return result.successful, result.reason


def test_method_set_at_run_time_changes_behaviour(harnesses):
    # GNRON (Table VII): Khatib stops short of a goal next to an obstacle; New APF reaches it.
    sc = builtin_scenario('table_vii')
    test = sc.tests[0]
    h = harnesses(sim={'scenario': 'table_vii', 'test_id': test.id},
                  planner={'method': 'khatib'})
    ok, reason = set_parameter(h, 'method', 'no_such_method')
    assert not ok and 'must be one of' in reason
    h.probe.send_goal(test.goal)
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.state is FlightState.STUCK, WALL_LIMIT_S, 'Khatib to get stuck')
    assert h.probe.status.method == 'khatib'
    assert np.linalg.norm(h.probe.position - test.goal) > 0.1
    ok, reason = set_parameter(h, 'method', 'new')
    assert ok, reason
    h.probe.send_goal(test.goal)  # judge the flight afresh from here
    t0 = h.probe.t_s
    h.wait_for(lambda: reached(h) or h.probe.t_s - t0 > DEMO_BUDGET_S, WALL_LIMIT_S,
               'New APF to reach the goal')
    assert reached(h)
    assert h.probe.status.method == 'new'


CROSSING_SCENARIO = """
name: crossing_box
description: a box crossing the straight path at 0.3 m/s (robust graph test)
altitude_m: 2.0
method: robust
time_limit_s: 60
obstacles:
  - {type: box, center: [5.0, -1.5, 2.0], size: [1.0, 1.0, 4.0], velocity: [0.0, 0.3, 0.0]}
tests:
  - {id: 1, start: [0, 0], goal: [10, 0]}
"""
# Whenever the goal is sent in the first 4 simulated seconds, the box stands on the straight
# path when the vehicle gets there (in-process New APF then collides, robust goes around).
CROSSING_BUDGET_S = 30.0


def test_robust_avoids_a_moving_obstacle_through_the_graph(harnesses, tmp_path):
    world = tmp_path / 'crossing.yaml'
    world.write_text(CROSSING_SCENARIO)
    h = harnesses(sim={'scenario': str(world), 'obstacle_rate_hz': 10.0},
                  planner={'method': 'robust'})
    goal = np.array([10.0, 0.0, 2.0])
    assert h.probe.t_s < 4.0, 'the graph took too long to connect for this scene'
    h.probe.send_goal(goal)
    t0 = h.probe.t_s
    h.wait_for(lambda: reached(h) or h.probe.t_s - t0 > CROSSING_BUDGET_S, WALL_LIMIT_S,
               'the goal past the moving box')
    assert reached(h), (h.probe.state, h.probe.t_s, t0, h.probe.position)
    assert h.probe.min_clearance_m >= 0.58, f'{h.probe.min_clearance_m:.3f} m from the box'
    # It had to go around: the straight line would have met the box.
    assert np.max(np.abs(h.probe.trajectory()[:, 2])) > 1.0
    assert 'COLLISION' not in h.log('quad_sim')


def test_lockstep_time_waits_for_every_listener(harnesses):
    # The planner, the controller and the probe listen; the simulator is told to wait for one
    # more: it keeps sending the first odometry (t = 0) and time does not start.
    h = harnesses(sim={'lockstep_min_subscribers': 4})
    count = h.probe.odom_count
    h.wait_for(lambda: h.probe.odom_count >= count + 3, 10.0, 'the first odometry resent')
    assert h.probe.t_s == 0.0
    assert 'simulated time starts' not in h.log(names.SIM_NODE)

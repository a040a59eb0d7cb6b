"""Operating the graph over real topics and services (lockstep): the time to goal counted from
the goal's acceptance, the vehicle's state machine and its std_srvs/Trigger commands, missions.

Each test runs its own graph on its own domain and waits on what it hears (odometry time,
planner_status, service answers), never on fixed sleeps; budgets are simulated seconds, the
wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from graph_harness import GraphHarness
from nav_msgs.msg import Path as NavPath
import numpy as np
from std_srvs.srv import Trigger

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py.core.progress import FlightState
from quad_sim.core.params import CRASH_SPEED_M_S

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


# --- commands -------------------------------------------------------------------------------

def trigger(h, node, service: str) -> tuple[bool, str]:
    """``ros2 service call SERVICE std_srvs/srv/Trigger`` from ``node`` (spun by
    ``h.wait_for``): (success, message)."""
    client = node.create_client(Trigger, service)
    try:
        h.wait_for(client.service_is_ready, 30.0, f'the {service} service')
        future = client.call_async(Trigger.Request())
        h.wait_for(future.done, 30.0, f'{service} to answer')
        result = future.result()
        return result.success, result.message
    finally:
        node.destroy_client(client)


def call(h: GraphHarness, verb: str) -> tuple[bool, str]:
    """The single vehicle's ``/<verb>``."""
    return trigger(h, h.probe, f'/{verb}')


def vehicle_state(h: GraphHarness) -> str:
    return h.probe.status.values.get('vehicle_state', '')


def wait_state(h: GraphHarness, state: str, budget_s: float = BUDGET_S) -> None:
    t0 = h.probe.t_s
    h.wait_for(lambda: vehicle_state(h) == state or h.probe.t_s - t0 > budget_s,
               WALL_LIMIT_S, f'vehicle_state {state}')
    assert vehicle_state(h) == state, (vehicle_state(h), h.probe.status.values)


def drift_after(h: GraphHarness, t_from: float, window_s: float) -> float:
    """The largest distance from the position at ``t_from`` over the next ``window_s``."""
    h.wait_sim_time(t_from + window_s)
    samples = np.asarray(h.probe.samples)
    window = samples[(samples[:, 0] >= t_from) & (samples[:, 0] <= t_from + window_s)]
    return float(np.max(np.linalg.norm(window[:, 1:4] - window[0, 1:4], axis=1)))


def touchdown_speed(h: GraphHarness, ground_z_m: float) -> float:
    """The vertical speed of the last sample above the ground before the first on it."""
    samples = np.asarray(h.probe.samples)
    on = np.flatnonzero(samples[:, 3] <= ground_z_m)
    on = on[on > 0]
    assert len(on), 'never touched the ground'
    return float(abs(samples[on[0] - 1, 6]))


TAKEOFF = {'sim': {'scenario': 'takeoff'}, 'planner': {'workspace.ground_z_m': 0.0}}
TAKEOFF_GOAL = np.array([3.0, 2.0, 2.0])
# Braking onto the hold point before the drift window starts; then the window (the issue: a
# drift under 0.3 m over 3 s while holding).
BRAKE_S = 1.5
HOLD_WINDOW_S = 3.0
HOLD_DRIFT_TOL_M = 0.3


def test_from_the_ground_takeoff_goal_hold_resume_reached_land(harnesses):
    h = harnesses(**TAKEOFF)
    wait_state(h, 'LANDED')
    ok, message = call(h, 'takeoff')
    assert ok and 'taking off' in message, message
    wait_state(h, 'HOVERING')
    assert abs(h.probe.position[2] - 1.0) < 0.1  # takeoff.height_m above the ground
    ok, message = call(h, 'takeoff')
    assert not ok and 'already airborne' in message

    h.probe.send_goal(TAKEOFF_GOAL)
    wait_state(h, 'FLYING')
    h.wait_sim_time(h.probe.t_s + 1.5)  # at speed
    speed = h.probe.status.number('speed_m_s')
    ok, message = call(h, 'hold')
    assert ok and 'holding at' in message and 'resume continues' in message, message
    wait_state(h, 'HOLDING')
    assert speed > 0.3, f'not at speed when told to hold ({speed} m/s)'
    drift = drift_after(h, h.probe.t_s + BRAKE_S, HOLD_WINDOW_S)
    assert drift < HOLD_DRIFT_TOL_M, f'drift {drift:.3f} m while holding'
    assert np.linalg.norm(h.probe.position - TAKEOFF_GOAL) > 0.5  # held short of the goal
    assert h.probe.status.values['goal']  # the goal is kept

    ok, message = call(h, 'resume')
    assert ok and 'resuming' in message, message
    wait_state(h, 'HOVERING', 30.0)  # the goal reached, and held
    assert h.probe.status.state == 'REACHED'
    assert np.linalg.norm(h.probe.position - TAKEOFF_GOAL) < 0.1

    ok, message = call(h, 'land')
    assert ok and 'landing at' in message, message
    wait_state(h, 'LANDED', 30.0)
    h.wait_for(lambda: h.probe.sim_status.state == 'LANDED', 20.0, 'sim_status LANDED')
    assert touchdown_speed(h, 0.0) < CRASH_SPEED_M_S
    assert h.probe.status.values['rotors'] == 'off'
    assert not h.probe.sim_status.crashed
    ok, message = call(h, 'land')
    assert not ok and 'already landed' in message
    assert 'ROTORS OFF' in h.log(names.CONTROLLER_NODE)

    # An emergency stop on the ground; takeoff from the ground leaves it.
    ok, message = call(h, 'emergency_stop')
    assert ok and 'EMERGENCY' in message
    wait_state(h, 'EMERGENCY')
    h.probe.send_goal(TAKEOFF_GOAL)  # refused: only takeoff leaves an emergency stop
    h.wait_for(lambda: 'goal refused: emergency stop' in h.log(names.PLANNER_NODE), 20.0,
               'the goal refused')
    assert vehicle_state(h) == 'EMERGENCY' and h.probe.position[2] == 0.0
    ok, message = call(h, 'takeoff')
    assert ok, message
    wait_state(h, 'HOVERING')
    assert h.probe.position[2] > 0.9


DEMO_GOAL = np.array([2.0, -2.0, 2.0])
# A square in the open around the demo start (0, 8, 2), flown in order.
MISSION = [np.array(p) for p in ([1.5, 8.0, 2.0], [1.5, 6.5, 2.5], [0.0, 6.5, 2.5],
                                 [0.0, 8.0, 2.0])]
# The progress rule's goal tolerance (a waypoint is reached within it, at rest).
WAYPOINT_TOL_M = 0.1


def mission_message(waypoints: list[np.ndarray]) -> NavPath:
    msg = NavPath()
    msg.header.frame_id = names.WORLD_FRAME
    msg.poses = [conv.pose_from_goal(w, conv.s_to_stamp(0.0)) for w in waypoints]
    for pose in msg.poses[1:]:
        pose.header.frame_id = ''  # the path's frame, as ros2 topic pub users write it
    return msg


def first_passes(h: GraphHarness, waypoints: list[np.ndarray], t_from: float) -> list[float]:
    """When the vehicle first came within :data:`WAYPOINT_TOL_M` of each waypoint, in turn
    (each searched for after the previous one): NaN for one never passed."""
    samples = np.asarray(h.probe.samples)
    samples = samples[samples[:, 0] >= t_from]
    times, k = [], 0
    for w in waypoints:
        near = np.flatnonzero(np.linalg.norm(samples[k:, 1:4] - w, axis=1) < WAYPOINT_TOL_M)
        if not len(near):
            times.append(float('nan'))
            continue
        k += int(near[0])
        times.append(float(samples[k, 0]))
    return times


def test_cancel_hovers_a_mission_is_flown_in_order_and_a_goal_replaces_it(harnesses):
    h = harnesses()
    h.probe.send_goal(DEMO_GOAL)
    wait_state(h, 'FLYING')
    h.wait_sim_time(h.probe.t_s + 1.5)
    ok, message = call(h, 'cancel')
    assert ok and 'hovering at' in message and 'dropped' in message, message
    wait_state(h, 'HOVERING')
    assert h.probe.status.values['goal'] == '' and h.probe.status.state == 'IDLE'
    drift = drift_after(h, h.probe.t_s + BRAKE_S, HOLD_WINDOW_S)
    assert drift < HOLD_DRIFT_TOL_M, f'drift {drift:.3f} m while hovering'
    ok, message = call(h, 'cancel')
    assert not ok and 'nothing to cancel' in message
    ok, message = call(h, 'resume')
    assert not ok and 'nothing to resume' in message

    pub = h.probe.create_publisher(NavPath, names.MISSION, qos.USER_INPUT_VOLATILE)
    h.wait_for(lambda: pub.get_subscription_count() >= 1, 10.0, 'the mission subscriber')
    t_mission = h.probe.t_s
    pub.publish(mission_message(MISSION))
    h.wait_for(lambda: h.probe.status.values.get('waypoint_count') == '4', 20.0,
               'the mission taken')
    indices = set()
    t0 = h.probe.t_s

    def done() -> bool:
        indices.add(h.probe.status.values.get('waypoint_index'))
        return vehicle_state(h) == 'HOVERING' or h.probe.t_s - t0 > 60.0

    h.wait_for(done, WALL_LIMIT_S, 'the mission flown')
    assert vehicle_state(h) == 'HOVERING' and h.probe.status.state == 'REACHED'
    assert indices >= {'0', '1', '2', '3'}, indices
    times = first_passes(h, MISSION, t_mission)
    assert all(np.isfinite(times)) and times == sorted(times), times
    assert np.linalg.norm(h.probe.position - MISSION[-1]) < WAYPOINT_TOL_M

    # A goal while a mission runs replaces it.
    pub.publish(mission_message(MISSION[::-1]))
    h.wait_for(lambda: h.probe.status.values.get('waypoint_index') == '1', 60.0,
               'the second mission under way')
    goal = np.array([-1.0, 7.0, 2.0])
    h.probe.send_goal(goal)
    h.wait_for(lambda: h.probe.status.values.get('waypoint_count') == '1', 20.0,
               'the goal to replace the mission')
    wait_state(h, 'HOVERING', 30.0)
    assert np.linalg.norm(h.probe.position - goal) < WAYPOINT_TOL_M


def test_refusals_after_an_emergency_stop_and_a_crash(harnesses):
    h = harnesses()
    ok, message = call(h, 'resume')
    assert not ok and 'nothing to resume' in message
    h.probe.send_goal(DEMO_GOAL)
    wait_state(h, 'FLYING')
    h.wait_sim_time(h.probe.t_s + 1.0)
    ok, message = call(h, 'emergency_stop')
    assert ok and 'EMERGENCY STOP' in message, message
    wait_state(h, 'EMERGENCY')
    assert h.probe.status.values['rotors'] == 'off'
    # The rotors are off: the vehicle falls (2 m: it lands at over 6 m/s, a crash).
    t_stop = h.probe.t_s
    h.wait_for(lambda: h.probe.sim_status.crashed or h.probe.t_s - t_stop > 5.0,
               WALL_LIMIT_S, 'the fall')
    assert h.probe.sim_status.crashed
    assert 'ROTORS OFF' in h.log(names.CONTROLLER_NODE)
    wait_state(h, 'CRASHED')
    for verb, reason in (('takeoff', 'crashed'), ('land', 'crashed'), ('hold', 'nothing'),
                         ('resume', 'nothing to resume'), ('cancel', 'nothing to cancel')):
        ok, message = call(h, verb)
        assert not ok and reason in message, (verb, message)
    h.probe.send_goal(np.array([0.0, 6.0, 2.0]))
    h.wait_for(lambda: 'goal refused: the vehicle has crashed' in h.log(names.PLANNER_NODE),
               20.0, 'the goal refused')
    assert h.probe.status.values['goal'] == ''
    position = h.probe.position
    h.wait_sim_time(h.probe.t_s + 1.0)
    assert np.array_equal(h.probe.position, position)  # nothing moves


# --- several vehicles -----------------------------------------------------------------------

def test_all_land_lands_every_vehicle_of_swap_4_mid_flight_apart(tmp_path):
    from graph_harness import SwarmHarness

    from apf_experiments.graph.launch_swarm import min_separation_m
    from apf_msgs_py.core.vehicle import QuadrotorParams
    from quad_sim.core.scenario import builtin_scenario

    h = SwarmHarness(tmp_path / 'swarm', 'swap_4', 4, {'method': 'robust'})
    try:
        h.start()
        tasks = builtin_scenario('swap_4').tests[0].tasks
        for p, task in zip(h.probes, tasks, strict=True):
            p.send_goal(np.array(task.goal))
        h.wait_for(lambda: all(p.status.values.get('vehicle_state') == 'FLYING'
                               for p in h.probes), 60.0, 'every vehicle flying')
        t0 = h.probes[0].t_s
        h.wait_for(lambda: h.probes[0].t_s > t0 + 2.0, WALL_LIMIT_S, 'mid-flight')
        land = f'{names.ALL_NAMESPACE}/{names.LAND}'
        ok, message = trigger(h, h.probes[0], land)
        assert ok, message
        assert all(f'uav{k}: landing at' in message for k in range(1, 5)), message
        h.wait_for(lambda: all(p.status.values.get('vehicle_state') == 'LANDED'
                               for p in h.probes), WALL_LIMIT_S, 'every vehicle landed')
        assert all(p.sim_status.state == 'LANDED' for p in h.probes)
        assert min_separation_m(h.probes) > 2 * QuadrotorParams().vehicle_radius_m
        assert 'COLLISION' not in h.graph.nodes[names.SIM_NODE].log_path.read_text()
        assert 'CRASHED' not in h.graph.nodes[names.SIM_NODE].log_path.read_text()
        ok, message = trigger(h, h.probes[0], land)
        assert not ok and message.count('already landed') == 4, message
    finally:
        h.close()

"""Reports tell the truth: an obstacle a user adds mid-flight from a volatile publisher (as
``ros2 topic pub --once`` publishes) is in the launcher's verdict, the test probe's, and the
recording.

One real ``scripts/launch.py`` flight (lockstep, with ``--record``) on a leased ROS domain; the
test sends the goal and, once the vehicle is moving, a pole on its path, both from volatile
publishers. The pole is published while the vehicle is still beyond the planner's influence
radius from it, so the flight is the in-process runner's flight with the pole there from the
start, and the summary's clearance and collision verdict are checked against that flight. Waits
are on what the probe hears or the launcher prints, never fixed sleeps.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import math
from pathlib import Path
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
from graph_harness import lease_domain
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import MarkerArray
import yaml

from apf_experiments.graph.flight_monitor import FlightMonitor
from apf_experiments.sim.runner import FlightSetup, fly
from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py.core.obstacles import ObstacleSet, ObstacleSpec, cylinder, min_clearance
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_msgs_py.obstacle_markers import marker_from_spec
from apf_planner.core.fields import Method
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import obstacle_geometry, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'scripts' / 'launch.py'
START = (0.0, 0.0, 2.0)
GOAL = (12.0, 0.0, 2.0)
# A far pole in the scenario, 6 m off the straight path (beyond the 4 m influence radius): the
# clearance the launcher reported before it heard volatile publishers.
SCENE_POLE_XY = (0.0, -6.0)
# The hand-added pole: 0.1 m off the straight path, radius 0.2 m. New APF passes it about 0.31 m
# from its surface, inside the vehicle's 0.48 m radius (in-process runner), and reaches the goal.
USER_POLE_XY = (7.0, 0.1)
USER_POLE_RADIUS_M = 0.2
USER_POLE_HEIGHT_M = 4.0
# Published once the vehicle has moved this far from the start (the flight is under way).
MOVING_M = 0.3
# The pole must be heard before it can act on the planner: at publication the vehicle is farther
# than the influence radius plus this margin from its surface.
INFLUENCE_MARGIN_M = 0.5
# Agreement of the graph with the in-process runner on the minimum clearance (as in
# test_launcher.py's demo flight).
CLEARANCE_TOL_M = 0.05
# What the controller logs when it answers an odometry without the planner's setpoint in
# lockstep (only when the planner is gone).
LOCKSTEP_FALLBACK = 'lockstep fallback'
# The probe and the launcher hear the pole a few odometry samples apart at most.
PROBE_TOL_M = 0.02
CONNECT_WALL_S = 240.0  # a cold Numba cache: the nodes compile their kernels first
FLIGHT_WALL_S = 240.0
# Volatile subscriptions on goal_pose before the test publishes: the planner, the launcher's
# monitor, the recorder and this test's probe.
GOAL_SUBSCRIBERS = 4

SCENARIO = {
    'name': 'open_field',
    'description': 'One far pole; the test adds another on the path mid-flight.',
    'altitude_m': START[2],
    'method': 'new',
    'time_limit_s': 40,
    'obstacles': [{'type': 'cylinder', 'center': list(SCENE_POLE_XY), 'radius': 0.0}],
    'tests': [{'id': 1, 'start': list(START[:2]), 'goal': list(GOAL[:2])}],
}


def user_pole_spec() -> ObstacleSpec:
    return cylinder(USER_POLE_XY, USER_POLE_RADIUS_M, z_min_m=0.0, z_max_m=USER_POLE_HEIGHT_M)


def user_pole() -> MarkerArray:
    """The pole as a user adds it by hand: one ADD marker, stamp zero, frame odom."""
    return MarkerArray(markers=[marker_from_spec(user_pole_spec(), 'by_hand', 1,
                                                 conv.s_to_stamp(0.0))])


def wait(probe: FlightMonitor, launcher: subprocess.Popen, predicate: Callable[[], bool],
         timeout_s: float, what: str, log: Path) -> None:
    """Spin the probe until ``predicate()``; fail naming ``what`` on timeout or if the launcher
    exits first."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if launcher.poll() is not None:
            raise AssertionError(f'launch.py exited ({launcher.returncode}) while waiting for '
                                 f'{what}:\n{log.read_text()}')
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}:\n'
                                 f'{log.read_text()}')
        probe.spin_once(0.02)


def volatile_subscribers(node: FlightMonitor, topic: str) -> list[str]:
    """Nodes with a volatile subscription on ``topic`` (the ones a volatile publisher reaches)."""
    return sorted(i.node_name for i in node.get_subscriptions_info_by_topic(topic)
                  if i.qos_profile.durability == DurabilityPolicy.VOLATILE)


@pytest.fixture(scope='module')
def flight(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp('monitor')
    scenario = tmp / 'open_field.yaml'
    scenario.write_text(yaml.safe_dump(SCENARIO, sort_keys=False))
    out, bag, log = tmp / 'out', tmp / 'bag', tmp / 'launch.log'
    lease = lease_domain()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    probe = FlightMonitor('test_probe', context=context)
    goal_pub = probe.create_publisher(PoseStamped, names.GOAL_POSE, qos.USER_INPUT_VOLATILE)
    pole_pub = probe.create_publisher(MarkerArray, names.OBSTACLES, qos.USER_INPUT_VOLATILE)
    with log.open('w') as log_file:
        launcher = subprocess.Popen(
            [sys.executable, str(LAUNCH), '--scenario', str(scenario), '--fast',
             '--exit-on-reached', '--timeout', str(CONNECT_WALL_S + FLIGHT_WALL_S), '--out',
             str(out), '--record', str(bag), '--domain-id', str(lease.domain_id)],
            stdout=log_file, stderr=subprocess.STDOUT, text=True)
    try:
        wait(probe, launcher, lambda: 'waiting for goals on goal_pose' in log.read_text(),
             CONNECT_WALL_S, 'the launcher to connect', log)
        # Every volatile subscription matched, whichever nodes have one: a monitor that
        # subscribes transient local only must fail on the summary below, not here. (Each node
        # creates its obstacle subscriptions before its goal ones, so once the goal publisher
        # has matched all four nodes their obstacle subscriptions are known too.)
        wait(probe, launcher, lambda: goal_pub.get_subscription_count() >= GOAL_SUBSCRIBERS
             and {names.PLANNER_NODE, names.RECORDER_NODE}
             <= set(volatile_subscribers(probe, names.OBSTACLES))
             and pole_pub.get_subscription_count()
             >= len(volatile_subscribers(probe, names.OBSTACLES)),
             30.0, 'the volatile publishers to match', log)
        wait(probe, launcher, lambda: probe.odom_count > 0, 30.0, 'odometry', log)
        goal_pub.publish(conv.pose_from_goal(np.array(GOAL), conv.s_to_stamp(probe.t_s)))
        wait(probe, launcher, lambda: probe.position is not None and
             math.dist(probe.position, START) >= MOVING_M, 60.0, 'the vehicle to move', log)
        published_at = probe.position.copy()
        pole_pub.publish(user_pole())
        t_published = probe.t_s
        # The probe follows the flight to its end (it keeps only the last few odometry samples
        # it has not read, as every subscriber of odom does).
        deadline = time.monotonic() + FLIGHT_WALL_S
        while launcher.poll() is None and time.monotonic() < deadline:
            probe.spin_once(0.02)
        traj = probe.trajectory()
        probe_clearance = probe.min_clearance_m
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    text = log.read_text()
    assert launcher.returncode == 0, text
    return {'summary': json.loads((out / 'summary.json').read_text()), 'bag': bag,
            'published_at': published_at, 't_published': t_published, 'traj': traj,
            'probe_clearance': probe_clearance,
            'controller_log': (out / 'logs' / f'{names.CONTROLLER_NODE}.log').read_text(),
            'scenario': parse_scenario(SCENARIO)}


def user_pole_set() -> ObstacleSet:
    return ObstacleSet.of([user_pole_spec()])


def reference():
    """The in-process flight with the hand-added pole there from the start."""
    sc = parse_scenario(SCENARIO)
    obstacles = ObstacleSet.of([*obstacle_geometry(sc), user_pole_spec()])
    return fly(START, GOAL, obstacles, FlightSetup(method=Method.NEW))


def test_the_pole_was_published_before_it_could_act_on_the_planner(flight) -> None:
    pole = user_pole_set()
    d = float(min_clearance(pole.rows, pole.vertices, flight['published_at']))
    assert d > ApfParams().influence_radius_m + INFLUENCE_MARGIN_M, \
        f'the pole was published {d:.2f} m from the vehicle: too late to compare with the runner'


def test_the_collision_verdict_follows_the_clearance(flight) -> None:
    s = flight['summary']
    radius = QuadrotorParams().vehicle_radius_m
    assert s['collided'] is (s['min_clearance_m'] < radius)
    assert s['outcome'] == (Outcome.COLLIDED.name if s['collided'] else Outcome.REACHED.name)
    assert s['reached'] is True


def test_the_summary_is_the_in_process_flight_with_the_pole(flight) -> None:
    """In lockstep the graph flies the runner's flight (README, fast mode), however loaded the
    machine: the pole added mid-flight then gives the runner's clearance, inside the vehicle's
    radius."""
    ref = reference()
    radius = QuadrotorParams().vehicle_radius_m
    assert ref.collided and ref.reached and ref.min_clearance_m < radius - 3 * CLEARANCE_TOL_M
    assert LOCKSTEP_FALLBACK not in flight['controller_log'], \
        'the controller fell out of lockstep with a live planner'
    s = flight['summary']
    assert s['min_clearance_m'] == pytest.approx(ref.min_clearance_m, abs=CLEARANCE_TOL_M), \
        'the summary clearance is not the clearance to every obstacle the planner was given'
    assert s['collided'] is True and s['outcome'] == Outcome.COLLIDED.name


def test_the_clearance_is_to_the_obstacles_in_force_at_each_sample(flight) -> None:
    """From the probe's own trajectory: the scenario's pole over the whole flight, the pole
    added by hand only from its publication on. The launcher's figure is that minimum."""
    sc = flight['scenario']
    traj = flight['traj']
    pole = user_pole_set()
    scene = min(float(min_clearance(sc.obstacles.rows, sc.obstacles.vertices, row[1:4]))
                for row in traj)
    after = traj[traj[:, 0] >= flight['t_published']]
    added = min(float(min_clearance(pole.rows, pole.vertices, row[1:4])) for row in after)
    # The pole sets the minimum: the vehicle passes it much closer than the scenario's pole
    # (6 m, the figure the launcher gave when it heard only latched publishers).
    assert added < scene - 1.0
    assert flight['summary']['min_clearance_m'] == pytest.approx(added, abs=PROBE_TOL_M)
    assert flight['probe_clearance'] == pytest.approx(added, abs=PROBE_TOL_M), \
        "the test probe (graph_harness's FlightMonitor) missed the pole"


def test_the_recording_holds_the_obstacle_added_by_hand(flight) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(flight['bag']) as reader:
        conns = [c for c in reader.connections if c.topic == '/obstacles']
        namespaces = {m.ns for _, _, raw in reader.messages(connections=conns)
                      for m in store.deserialize_cdr(raw, conns[0].msgtype).markers}
    assert 'by_hand' in namespaces, f'the bag has obstacles of {sorted(namespaces)} only'

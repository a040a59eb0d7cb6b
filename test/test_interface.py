"""apf_msgs_py without DDS: message conversions, obstacle markers, the registry, QoS, plumbing.

No ``rclpy.init`` and no nodes: only message objects and the functions that read and write them
(docs/design.md §2).
"""

from dataclasses import dataclass
import math

from geometry_msgs.msg import Point, PoseStamped, Quaternion, TwistStamped
from marker_fixtures import NS, valid_marker
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py import obstacle_markers as om
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core import vehicle
from apf_msgs_py.launching import param_arg, ros_environment
from apf_msgs_py.runtime import dataclass_update
from quad_sim.core.dynamics import rotation_matrix

SEED = 20240607
N_RANDOM = 50
TILT_LIMIT_RAD = np.deg2rad(40.0)
POSITION_RANGE_M = 50.0
SPEED_RANGE_M_S = 5.0
RATE_RANGE_RAD_S = 3.0
ROTOR_SPEED_RANGE_RAD_S = (300.0, 900.0)
ROUND_TRIP_TOL = 1e-9
STAMP = conv.s_to_stamp(12.5)
OTHER_FRAME = 'map'
BAD_QUATERNION_NORM = 0.9
FLIGHT_ALTITUDE_M = 1.5


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def random_state(rng: np.random.Generator) -> np.ndarray:
    state = np.zeros(vehicle.STATE_SIZE)
    state[0:3] = rng.uniform(-POSITION_RANGE_M, POSITION_RANGE_M, 3)
    state[3:6] = rng.uniform(-SPEED_RANGE_M_S, SPEED_RANGE_M_S, 3)
    state[6:8] = rng.uniform(-TILT_LIMIT_RAD, TILT_LIMIT_RAD, 2)
    state[8] = rng.uniform(-np.pi, np.pi)
    state[9:12] = rng.uniform(-RATE_RANGE_RAD_S, RATE_RANGE_RAD_S, 3)
    state[12:16] = rng.uniform(*ROTOR_SPEED_RANGE_RAD_S, 4)
    return state


def hover_odometry() -> Odometry:
    state = np.zeros(vehicle.STATE_SIZE)
    state[2] = FLIGHT_ALTITUDE_M
    return conv.odometry_from_state(state, STAMP)


def distance(spec: geo.ObstacleSpec, p: np.ndarray) -> float:
    obs = geo.ObstacleSet.of([spec])
    d, _ = geo.surface_distances(obs.rows, obs.vertices, np.asarray(p, dtype=np.float64))
    return float(d[0])


# --- odometry ------------------------------------------------------------------------------------

def test_odometry_round_trip_random_states():
    rng = np.random.default_rng(SEED)
    for _ in range(N_RANDOM):
        state = random_state(rng)
        msg = conv.odometry_from_state(state, STAMP)
        assert msg.header.frame_id == names.WORLD_FRAME == 'odom'
        assert msg.child_frame_id == names.BODY_FRAME == 'base_link'
        assert conv.stamp_to_s(msg.header.stamp) == conv.stamp_to_s(STAMP)
        back = conv.state_from_odometry(msg)
        assert back.shape == (vehicle.STATE_SIZE,)
        np.testing.assert_allclose(back[0:6], state[0:6], atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(back[6:8], state[6:8], atol=ROUND_TRIP_TOL)
        assert abs(wrap_angle(back[8] - state[8])) < ROUND_TRIP_TOL
        np.testing.assert_allclose(back[9:12], state[9:12], atol=ROUND_TRIP_TOL)
        np.testing.assert_array_equal(back[12:16], 0.0)  # odometry carries no rotor speeds


def test_odometry_twist_is_in_body_frame():
    yaw = np.deg2rad(30.0)
    speed = 2.0
    state = np.zeros(vehicle.STATE_SIZE)
    state[3] = speed  # moving east (ENU x)
    state[8] = yaw
    lin = conv.odometry_from_state(state, STAMP).twist.twist.linear
    # FLU body: forward cos(yaw), and the motion is to the vehicle's right (negative y).
    assert lin.x == pytest.approx(speed * math.cos(yaw))
    assert lin.y == pytest.approx(-speed * math.sin(yaw))
    assert lin.z == pytest.approx(0.0, abs=ROUND_TRIP_TOL)


def test_odometry_twist_matches_rotation_transpose():
    rng = np.random.default_rng(SEED + 1)
    state = random_state(rng)
    msg = conv.odometry_from_state(state, STAMP)
    rot = conv.rotation_body_to_world(*state[6:9])
    lin = msg.twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], rot.T @ state[3:6], atol=ROUND_TRIP_TOL)
    ang = msg.twist.twist.angular
    np.testing.assert_allclose([ang.x, ang.y, ang.z], state[9:12], atol=0.0)


def test_odometry_fills_a_given_message():
    msg = Odometry()
    out = conv.odometry_from_state(np.zeros(vehicle.STATE_SIZE), STAMP, msg)
    assert out is msg


@pytest.mark.parametrize('frame', [OTHER_FRAME, ''])
def test_odometry_refuses_header_frame(frame):
    msg = hover_odometry()
    msg.header.frame_id = frame
    with pytest.raises(ValueError, match='frame_id') as err:
        conv.state_from_odometry(msg)
    if frame:
        assert repr(frame) in str(err.value)
    else:
        assert 'empty' in str(err.value)


def test_odometry_refuses_wrong_child_frame():
    msg = hover_odometry()
    msg.child_frame_id = 'base_footprint'
    with pytest.raises(ValueError, match='child_frame_id.*base_footprint'):
        conv.state_from_odometry(msg)


def test_odometry_refuses_nan_position():
    msg = hover_odometry()
    msg.pose.pose.position.y = math.nan
    with pytest.raises(ValueError, match='pose.position'):
        conv.state_from_odometry(msg)


def test_odometry_refuses_non_finite_twist():
    msg = hover_odometry()
    msg.twist.twist.linear.x = math.inf
    with pytest.raises(ValueError, match='twist.linear'):
        conv.state_from_odometry(msg)
    msg = hover_odometry()
    msg.twist.twist.angular.z = math.nan
    with pytest.raises(ValueError, match='twist.angular'):
        conv.state_from_odometry(msg)


@pytest.mark.parametrize('norm', [0.0, BAD_QUATERNION_NORM])
def test_odometry_refuses_non_unit_quaternion(norm):
    msg = hover_odometry()
    msg.pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=norm)
    with pytest.raises(ValueError, match='pose.orientation.*unit quaternion'):
        conv.state_from_odometry(msg)


def test_odometry_accepts_slightly_unnormalised_quaternion():
    msg = hover_odometry()
    scale = 1.0 + 0.5 * conv.QUATERNION_NORM_TOLERANCE
    msg.pose.pose.orientation.w *= scale
    state = conv.state_from_odometry(msg)
    np.testing.assert_allclose(state[6:9], 0.0, atol=ROUND_TRIP_TOL)


# --- goal ----------------------------------------------------------------------------------------

def test_goal_round_trip():
    rng = np.random.default_rng(SEED + 2)
    for _ in range(N_RANDOM):
        goal = rng.uniform(-POSITION_RANGE_M, POSITION_RANGE_M, 3)
        msg = conv.pose_from_goal(goal, STAMP)
        assert msg.header.frame_id == names.WORLD_FRAME
        assert msg.pose.orientation.w == 1.0
        np.testing.assert_array_equal(conv.goal_from_pose(msg), goal)


def test_goal_accepts_odom_and_a_zero_orientation():
    msg = PoseStamped()  # what a hand-written ros2 topic pub gives: orientation all zero
    msg.header.frame_id = 'odom'
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, 2.0, 3.0
    np.testing.assert_array_equal(conv.goal_from_pose(msg), [1.0, 2.0, 3.0])


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_goal_refuses_non_finite(bad):
    msg = conv.pose_from_goal(np.zeros(3), STAMP)
    msg.pose.position.z = bad
    with pytest.raises(ValueError, match='goal_pose pose.position.*finite'):
        conv.goal_from_pose(msg)


@pytest.mark.parametrize('frame', [OTHER_FRAME, 'world', 'base_link'])
def test_goal_refuses_unknown_frame(frame):
    msg = conv.pose_from_goal(np.zeros(3), STAMP)
    msg.header.frame_id = frame
    with pytest.raises(ValueError, match=f"goal_pose header.frame_id.*'{frame}'"):
        conv.goal_from_pose(msg)


def test_goal_refuses_empty_frame():
    msg = conv.pose_from_goal(np.zeros(3), STAMP)
    msg.header.frame_id = ''
    with pytest.raises(ValueError, match='empty frame_id'):
        conv.goal_from_pose(msg)


def _mission(points, frame='odom', pose_frames=None):
    from nav_msgs.msg import Path as NavPath
    msg = NavPath()
    msg.header.frame_id = frame
    msg.poses = [conv.pose_from_goal(np.array(p, dtype=float), STAMP) for p in points]
    for pose, f in zip(msg.poses, pose_frames or [], strict=False):
        pose.header.frame_id = f
    return msg


def test_mission_waypoints_in_order_with_empty_or_odom_pose_frames():
    msg = _mission([(1, 2, 3), (4, 5, 6)], pose_frames=['', 'odom'])
    got = conv.waypoints_from_path(msg, 10)
    assert [w.tolist() for w in got] == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]


@pytest.mark.parametrize(('msg', 'match'), [
    (_mission([(1, 2, 3)], frame='map'), "mission header.frame_id.*'map'"),
    (_mission([(1, 2, 3)], pose_frames=['base_link']), r'mission poses\[0\].header.frame_id'),
    (_mission([(1, 2, 3), (0, math.nan, 1)]), r'mission poses\[1\].pose.position.*finite'),
    (_mission([]), 'a mission has 1 to 3 waypoints, got 0'),
    (_mission([(0, 0, 1)] * 4), 'a mission has 1 to 3 waypoints, got 4'),
])
def test_mission_refusals_name_the_waypoint(msg, match):
    with pytest.raises(ValueError, match=match):
        conv.waypoints_from_path(msg, 3)


# --- cmd_vel -------------------------------------------------------------------------------------

def test_twist_round_trip():
    rng = np.random.default_rng(SEED + 3)
    for _ in range(N_RANDOM):
        velocity = rng.uniform(-SPEED_RANGE_M_S, SPEED_RANGE_M_S, 3)
        yaw_rate = float(rng.uniform(-RATE_RANGE_RAD_S, RATE_RANGE_RAD_S))
        msg = conv.twist_from_velocity(velocity, yaw_rate, STAMP)
        assert msg.header.frame_id == names.WORLD_FRAME
        v, r = conv.velocity_from_twist(msg)
        np.testing.assert_array_equal(v, velocity)
        assert r == yaw_rate


def test_twist_refusals():
    msg = conv.twist_from_velocity(np.ones(3), 0.1, STAMP)
    msg.header.frame_id = OTHER_FRAME
    with pytest.raises(ValueError, match=f"cmd_vel header.frame_id.*'{OTHER_FRAME}'"):
        conv.velocity_from_twist(msg)
    msg = conv.twist_from_velocity(np.ones(3), 0.1, STAMP)
    msg.twist.linear.y = math.nan
    with pytest.raises(ValueError, match='cmd_vel twist.linear'):
        conv.velocity_from_twist(msg)
    msg = TwistStamped()
    msg.header.frame_id = names.WORLD_FRAME
    msg.twist.angular.x = math.inf
    with pytest.raises(ValueError, match='cmd_vel twist.angular'):
        conv.velocity_from_twist(msg)


# --- cmd_rotor_speeds ----------------------------------------------------------------------------

def test_joint_state_round_trip_any_order():
    rng = np.random.default_rng(SEED + 4)
    for _ in range(N_RANDOM):
        speeds = rng.uniform(*ROTOR_SPEED_RANGE_RAD_S, len(names.ROTOR_NAMES))
        msg = conv.joint_state_from_rotor_speeds(speeds, STAMP)
        assert list(msg.name) == list(names.ROTOR_NAMES)
        np.testing.assert_array_equal(conv.rotor_speeds_from_joint_state(msg), speeds)
        order = rng.permutation(len(names.ROTOR_NAMES))
        shuffled = JointState()
        shuffled.name = [names.ROTOR_NAMES[i] for i in order]
        shuffled.velocity = [float(speeds[i]) for i in order]
        np.testing.assert_array_equal(conv.rotor_speeds_from_joint_state(shuffled), speeds)


def rotor_msg(joint_names, velocities) -> JointState:
    msg = JointState()
    msg.name = list(joint_names)
    msg.velocity = [float(v) for v in velocities]
    return msg


def test_joint_state_refuses_missing_rotor():
    msg = rotor_msg(names.ROTOR_NAMES[:3], [500.0] * 3)
    with pytest.raises(ValueError, match=r"missing \['rotor_4'\]"):
        conv.rotor_speeds_from_joint_state(msg)


def test_joint_state_refuses_unknown_rotor():
    msg = rotor_msg([*names.ROTOR_NAMES, 'rotor_5'], [500.0] * 5)
    with pytest.raises(ValueError, match=r"unknown \['rotor_5'\]"):
        conv.rotor_speeds_from_joint_state(msg)
    msg = rotor_msg([*names.ROTOR_NAMES[:3], 'prop_4'], [500.0] * 4)
    with pytest.raises(ValueError, match=r"missing \['rotor_4'\], unknown \['prop_4'\]"):
        conv.rotor_speeds_from_joint_state(msg)


def test_joint_state_refuses_repeated_rotor():
    msg = rotor_msg([*names.ROTOR_NAMES, 'rotor_1'], [500.0] * 5)
    with pytest.raises(ValueError, match=r"more than once: \['rotor_1'\]"):
        conv.rotor_speeds_from_joint_state(msg)


def test_joint_state_refuses_length_mismatch():
    msg = rotor_msg(names.ROTOR_NAMES, [500.0] * 3)
    with pytest.raises(ValueError, match='4 names but 3 velocities'):
        conv.rotor_speeds_from_joint_state(msg)
    msg = rotor_msg(names.ROTOR_NAMES, [])  # a position-only JointState
    with pytest.raises(ValueError, match='4 names but 0 velocities'):
        conv.rotor_speeds_from_joint_state(msg)


def test_joint_state_refuses_nan():
    msg = rotor_msg(names.ROTOR_NAMES, [500.0, math.nan, 500.0, 500.0])
    with pytest.raises(ValueError, match='cmd_rotor_speeds velocity.*finite'):
        conv.rotor_speeds_from_joint_state(msg)


# --- stamps --------------------------------------------------------------------------------------

def test_stamp_round_trip():
    rng = np.random.default_rng(SEED + 5)
    for t_s in rng.uniform(0.0, 1e5, N_RANDOM):
        stamp = conv.s_to_stamp(t_s)
        assert 0 <= stamp.nanosec < 1_000_000_000
        assert conv.stamp_to_s(stamp) == pytest.approx(t_s, abs=1e-9)


def test_stamp_nanoseconds_round_trip_exactly():
    rng = np.random.default_rng(SEED + 6)
    for t_ns in rng.integers(0, 10**15, N_RANDOM):
        stamp = conv.ns_to_stamp(int(t_ns))
        assert conv.stamp_to_ns(stamp) == int(t_ns)
        assert 0 <= stamp.nanosec < 1_000_000_000


def test_stamp_nanosecond_values_and_carry():
    stamp = conv.s_to_stamp(12.345678901)
    assert (stamp.sec, stamp.nanosec) == (12, 345678901)
    carried = conv.s_to_stamp(1.9999999996)  # rounds up to the next whole second
    assert (carried.sec, carried.nanosec) == (2, 0)
    zero = conv.s_to_stamp(0.0)
    assert (zero.sec, zero.nanosec) == (0, 0)
    assert conv.stamp_to_s(conv.s_to_stamp(3.000000001)) == pytest.approx(3.000000001, abs=1e-12)


# --- orientation ---------------------------------------------------------------------------------

def quaternion_matrix(q: Quaternion) -> np.ndarray:
    """Rotation matrix of a unit quaternion (standard formula)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(SEED + 6)
    for _ in range(N_RANDOM):
        roll, pitch = rng.uniform(-TILT_LIMIT_RAD, TILT_LIMIT_RAD, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        q = conv.quaternion_from_euler(roll, pitch, yaw)
        xyzw = np.array([q.x, q.y, q.z, q.w])
        assert np.linalg.norm(xyzw) == pytest.approx(1.0, abs=1e-12)
        r2, p2, y2 = conv.euler_from_quaternion(xyzw)
        assert r2 == pytest.approx(roll, abs=ROUND_TRIP_TOL)
        assert p2 == pytest.approx(pitch, abs=ROUND_TRIP_TOL)
        assert abs(wrap_angle(y2 - yaw)) < ROUND_TRIP_TOL


def test_rotation_body_to_world():
    rng = np.random.default_rng(SEED + 7)
    for _ in range(N_RANDOM):
        roll, pitch = rng.uniform(-TILT_LIMIT_RAD, TILT_LIMIT_RAD, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        rot = conv.rotation_body_to_world(roll, pitch, yaw)
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(rot, rotation_matrix(roll, pitch, yaw), atol=1e-14)
        q = conv.quaternion_from_euler(roll, pitch, yaw)
        np.testing.assert_allclose(rot, quaternion_matrix(q), atol=1e-12)


def test_rotation_conventions_flu_enu():
    # Yaw +90 deg: body forward (x) points north (world y), body left (y) points west.
    rot = conv.rotation_body_to_world(0.0, 0.0, np.deg2rad(90.0))
    np.testing.assert_allclose(rot @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rot @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-15)
    # Positive pitch (about body y, left) tilts the nose down: forward gains -z.
    rot = conv.rotation_body_to_world(0.0, np.deg2rad(10.0), 0.0)
    assert (rot @ [1.0, 0.0, 0.0])[2] < 0.0


# --- obstacle markers ----------------------------------------------------------------------------

SQUARE_XY = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)]
L_SHAPE_XY = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)]
CW_TRIANGLE_XY = [(0.0, 0.0), (0.0, 2.0), (2.0, 0.0)]
BOWTIE_XY = [(0.0, 0.0), (2.0, 2.0), (2.0, 0.0), (0.0, 2.0)]

BOUNDED_SPECS = {
    'sphere': geo.sphere((1.0, -2.0, 3.0), 0.75),
    'bounded cylinder': geo.cylinder((-1.0, 4.0), 0.4, 0.5, 6.0),
    'box with yaw': geo.box((2.0, 1.0, 1.5), (2.0, 1.0, 3.0), np.deg2rad(35.0)),
    'box with negative yaw': geo.box((-3.0, 0.0, 1.0), (1.0, 4.0, 2.0), np.deg2rad(-120.0)),
    'convex prism': geo.prism(SQUARE_XY, 0.0, 4.0),
    'clockwise convex prism': geo.prism(CW_TRIANGLE_XY, 1.0, 2.0),
    'non-convex prism': geo.prism(L_SHAPE_XY, -1.0, 5.0),
}
ROW_COLS = [c for c in range(geo.OBSTACLE_COLS) if c != geo.COL_VSTART]


@pytest.mark.parametrize('label', sorted(BOUNDED_SPECS))
def test_marker_round_trip_bounded(label):
    spec = BOUNDED_SPECS[label]
    marker = om.marker_from_spec(spec, NS, 7, STAMP)
    assert marker.header.frame_id == names.WORLD_FRAME
    assert (marker.ns, marker.id, marker.action) == (NS, 7, Marker.ADD)
    back = om.spec_from_marker(marker)
    assert back.kind == spec.kind
    np.testing.assert_allclose(back.row[ROW_COLS], spec.row[ROW_COLS], atol=1e-12)
    np.testing.assert_allclose(back.vertices, spec.vertices, atol=1e-12)


def test_marker_types_and_scale_follow_rviz():
    sphere = om.marker_from_spec(BOUNDED_SPECS['sphere'], NS, 0, STAMP)
    assert sphere.type == Marker.SPHERE
    assert sphere.scale.x == sphere.scale.y == sphere.scale.z == 1.5  # diameter
    cyl = om.marker_from_spec(BOUNDED_SPECS['bounded cylinder'], NS, 0, STAMP)
    assert cyl.type == Marker.CYLINDER
    assert (cyl.scale.x, cyl.scale.z, cyl.pose.position.z) == (0.8, 5.5, 3.25)
    box = om.marker_from_spec(BOUNDED_SPECS['box with yaw'], NS, 0, STAMP)
    assert box.type == Marker.CUBE
    assert (box.scale.x, box.scale.y, box.scale.z) == (2.0, 1.0, 3.0)  # full size
    prism = om.marker_from_spec(BOUNDED_SPECS['convex prism'], NS, 0, STAMP)
    assert prism.type == Marker.LINE_STRIP
    assert len(prism.points) == len(SQUARE_XY) + 1  # closed
    assert prism.points[0] == prism.points[-1]


@pytest.mark.parametrize('radius_m', [0.0, 0.3])
def test_marker_round_trip_unbounded_cylinder(radius_m):
    spec = geo.cylinder((2.0, -1.0), radius_m)
    marker = om.marker_from_spec(spec, NS, 1, STAMP)
    assert marker.scale.z == om.UNBOUNDED_HEIGHT_M
    assert marker.pose.position.z == 0.0
    back = om.spec_from_marker(marker)
    assert back.kind == geo.KIND_CYLINDER
    assert back.row[geo.COL_RADIUS] == radius_m
    assert back.row[geo.COL_ZMAX] - back.row[geo.COL_ZMIN] == om.UNBOUNDED_HEIGHT_M
    rng = np.random.default_rng(SEED + 8)
    for xy in rng.uniform(-10.0, 10.0, (N_RANDOM, 2)):
        p = np.array([xy[0], xy[1], FLIGHT_ALTITUDE_M])
        assert distance(back, p) == pytest.approx(distance(spec, p), abs=1e-12)


@pytest.mark.parametrize(('z_min_m', 'z_max_m'), [(2.0, math.inf), (-math.inf, 3.0)])
def test_marker_half_bounded_cylinder_keeps_its_finite_end(z_min_m, z_max_m):
    spec = geo.cylinder((0.0, 0.0), 0.5, z_min_m, z_max_m)
    back = om.spec_from_marker(om.marker_from_spec(spec, NS, 2, STAMP))
    finite = z_min_m if math.isfinite(z_min_m) else z_max_m
    col = geo.COL_ZMIN if math.isfinite(z_min_m) else geo.COL_ZMAX
    assert back.row[col] == pytest.approx(finite)
    assert back.row[geo.COL_ZMAX] - back.row[geo.COL_ZMIN] >= om.UNBOUNDED_HEIGHT_M
    for z in (z_min_m - 1.0 if math.isfinite(z_min_m) else z_max_m + 1.0, FLIGHT_ALTITUDE_M):
        p = np.array([1.0, 0.0, z])
        assert distance(back, p) == pytest.approx(distance(spec, p), abs=1e-12)


def test_marker_unbounded_prism_comes_back_tall():
    spec = geo.prism(L_SHAPE_XY, -math.inf, math.inf)
    back = om.spec_from_marker(om.marker_from_spec(spec, NS, 3, STAMP))
    np.testing.assert_allclose(back.vertices, spec.vertices)
    assert back.row[geo.COL_ZMAX] - back.row[geo.COL_ZMIN] == om.UNBOUNDED_HEIGHT_M
    p = np.array([2.0, 2.0, FLIGHT_ALTITUDE_M])
    assert distance(back, p) == pytest.approx(distance(spec, p), abs=1e-12)


def prism_marker(points_xy, yaw_rad=0.0, centre=(0.0, 0.0, 0.0), height_m=4.0) -> Marker:
    m = Marker()
    m.header.frame_id = names.WORLD_FRAME
    m.ns, m.id = NS, 10
    m.type = Marker.LINE_STRIP
    m.action = Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = centre
    m.pose.orientation = conv.quaternion_from_euler(0.0, 0.0, yaw_rad)
    m.scale.x = om.PRISM_LINE_WIDTH_M
    m.scale.z = height_m
    m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points_xy]
    return m


def test_line_strip_local_points_with_yawed_pose():
    centre = (5.0, 3.0, 2.0)
    spec = om.spec_from_marker(prism_marker(SQUARE_XY, np.deg2rad(90.0), centre))
    # Rotate each local vertex by +90 deg, (x, y) -> (-y, x), then move to the centre.
    expected = [(centre[0] - y, centre[1] + x) for x, y in SQUARE_XY]
    np.testing.assert_allclose(spec.vertices, expected, atol=1e-12)
    assert (spec.row[geo.COL_ZMIN], spec.row[geo.COL_ZMAX]) == (0.0, 4.0)
    # A point just outside the rotated footprint's west edge (x = 4): 0.5 m clear.
    assert distance(spec, (3.5, 4.0, 2.0)) == pytest.approx(0.5)
    assert distance(spec, (4.5, 4.0, 2.0)) < 0.0


def test_line_strip_open_and_closed_are_the_same_prism():
    open_spec = om.spec_from_marker(prism_marker(L_SHAPE_XY))
    closed_spec = om.spec_from_marker(prism_marker([*L_SHAPE_XY, L_SHAPE_XY[0]]))
    np.testing.assert_array_equal(open_spec.vertices, closed_spec.vertices)


def test_hand_published_marker_without_orientation_is_upright():
    # A ROS 2 Quaternion defaults to identity (w = 1), so ros2 topic pub without an orientation
    # gives an upright marker.
    assert Marker().pose.orientation.w == 1.0
    for marker_type in (Marker.CYLINDER, Marker.CUBE, Marker.LINE_STRIP):
        m = Marker()
        m.header.frame_id = names.WORLD_FRAME
        m.type = marker_type
        m.scale.x = m.scale.y = 1.0
        m.scale.z = 2.0
        m.points = [Point(x=float(x), y=float(y)) for x, y in SQUARE_XY]
        spec = om.spec_from_marker(m)
        assert spec.row[geo.COL_YAW] == 0.0


def test_marker_refusals():
    cases = []

    m = valid_marker(Marker.ARROW)
    cases.append((m, 'marker type 0 is not an obstacle'))

    m = valid_marker()
    m.scale.x = m.scale.y = -1.0
    cases.append((m, 'scale must be finite and >= 0'))

    m = valid_marker(Marker.SPHERE)
    m.scale.z = math.nan
    cases.append((m, 'scale must be finite and >= 0'))

    m = valid_marker(Marker.SPHERE)
    m.scale.y = 2.0
    cases.append((m, 'SPHERE needs equal scale'))

    m = valid_marker()
    m.scale.y = 2.0
    cases.append((m, r'CYLINDER needs scale.x == scale.y'))

    m = valid_marker()
    m.scale.z = 0.0
    cases.append((m, r'CYLINDER scale.z \(height\) must be finite and > 0'))

    m = valid_marker()
    m.pose.orientation = conv.quaternion_from_euler(np.deg2rad(10.0), 0.0, 0.0)
    cases.append((m, 'CYLINDER must be upright'))

    m = valid_marker(Marker.CUBE)
    m.pose.orientation = conv.quaternion_from_euler(0.0, np.deg2rad(5.0), np.deg2rad(30.0))
    cases.append((m, 'CUBE must be upright'))

    m = valid_marker(Marker.CUBE)
    m.pose.orientation.w = BAD_QUATERNION_NORM
    cases.append((m, 'CUBE pose.orientation must be a unit quaternion'))

    m = valid_marker(Marker.CUBE)
    m.scale.y = 0.0
    cases.append((m, 'box size must be > 0'))

    m = prism_marker([SQUARE_XY[0], SQUARE_XY[1], SQUARE_XY[0]])
    cases.append((m, 'at least 3 distinct vertices, got 2'))

    m = prism_marker([])
    cases.append((m, 'at least 3 distinct vertices, got 0'))

    m = prism_marker(SQUARE_XY)
    m.points[1].x = math.inf
    cases.append((m, 'LINE_STRIP points must be finite'))

    m = prism_marker(BOWTIE_XY)
    cases.append((m, 'self-intersecting'))

    m = prism_marker(SQUARE_XY)
    m.pose.orientation = conv.quaternion_from_euler(np.deg2rad(3.0), 0.0, 0.0)
    cases.append((m, 'LINE_STRIP prism must be upright'))

    m = valid_marker(Marker.SPHERE)
    m.header.frame_id = OTHER_FRAME
    cases.append((m, f"unknown frame '{OTHER_FRAME}'"))

    m = valid_marker(Marker.SPHERE)
    m.header.frame_id = ''
    cases.append((m, 'empty frame_id'))

    m = valid_marker(Marker.SPHERE)
    m.pose.position.x = math.nan
    cases.append((m, 'marker pose.position must be finite'))

    for marker, reason in cases:
        with pytest.raises(ValueError, match=reason):
            om.spec_from_marker(marker)


def test_marker_array_from_specs_starts_with_deleteall():
    array = om.marker_array_from_specs([BOUNDED_SPECS['sphere']], STAMP, ns='sim')
    assert array.markers[0].action == Marker.DELETEALL
    assert [(m.ns, m.id) for m in array.markers[1:]] == [('sim', 0)]


# --- runtime and launching -----------------------------------------------------------------------

PREFIX = 'gains'


@dataclass(frozen=True)
class Gains:
    """A parameter dataclass that validates itself, like the cores' ones."""

    kp: float = 1.0
    ki: float = 0.5

    def __post_init__(self) -> None:
        if not self.kp > 0.0:
            raise ValueError(f'kp must be > 0, got {self.kp}')


def test_dataclass_update_applies_prefixed_fields():
    current = Gains()
    new, reason = dataclass_update(current, PREFIX, [Parameter(f'{PREFIX}.kp', value=2.5),
                                                     Parameter(f'{PREFIX}.ki', value=3)])
    assert reason == ''
    assert new == Gains(kp=2.5, ki=3.0)
    assert isinstance(new.ki, float)
    assert current == Gains()  # frozen, untouched


def test_dataclass_update_same_object_when_nothing_under_prefix():
    current = Gains()
    unrelated = [Parameter('other.kp', value=9.0), Parameter(f'{PREFIX}x.kp', value=9.0),
                 Parameter('kp', value=9.0), Parameter(f'{PREFIX}.not_a_field', value=9.0),
                 Parameter('use_sim_time', value=True)]
    new, reason = dataclass_update(current, PREFIX, unrelated)
    assert new is current and reason == ''
    new, reason = dataclass_update(current, PREFIX, [])
    assert new is current and reason == ''


@pytest.mark.parametrize(('value', 'reason'), [
    ('fast', 'gains.kp must be a number'),
    (True, 'gains.kp must be a number'),
    ([1.0, 2.0], 'gains.kp must be a number'),
    (math.nan, 'gains.kp must be finite'),
    (math.inf, 'gains.kp must be finite'),
    (-1.0, 'kp must be > 0, got -1.0'),
])
def test_dataclass_update_refusals(value, reason):
    new, got = dataclass_update(Gains(), PREFIX, [Parameter('other.kp', value=1.0),
                                                  Parameter(f'{PREFIX}.kp', value=value)])
    assert new is None
    assert reason in got


def test_param_arg_formatting():
    assert param_arg('use_sim_time', True) == 'use_sim_time:=true'
    assert param_arg('flag', False) == 'flag:=false'
    assert param_arg('sim.start', [1, 2.5, -3]) == 'sim.start:=[1.0, 2.5, -3.0]'
    assert param_arg('sim.start', (0.0, 1e-7)) == 'sim.start:=[0.0, 1e-07]'
    assert param_arg('apf.gain', 2.5) == 'apf.gain:=2.5'
    assert param_arg('rate', 50) == 'rate:=50'
    assert param_arg('method', 'improved') == 'method:=improved'


def test_ros_environment():
    base = {'HOME': '/home/user'}
    env = ros_environment(42, base)
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['HOME'] == '/home/user'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_localhost.xml')
    assert base == {'HOME': '/home/user'}  # not modified
    assert ros_environment(0, {})['ROS_DOMAIN_ID'] == '0'
    assert ros_environment(232, {})['ROS_DOMAIN_ID'] == '232'
    for bad in (-1, 233):
        with pytest.raises(ValueError, match=f'domain id.*{bad}'):
            ros_environment(bad, {})


# --- QoS -----------------------------------------------------------------------------------------

def test_user_input_subscriptions_one_of_each_durability():
    profiles = (qos.USER_INPUT_VOLATILE, qos.USER_INPUT_LATCHED)
    assert {p.durability for p in profiles} == {DurabilityPolicy.VOLATILE,
                                                DurabilityPolicy.TRANSIENT_LOCAL}
    assert all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    # The volatile one matches ros2 topic pub / RViz (reliable + volatile publishers).
    assert qos.USER_INPUT_VOLATILE.durability == DurabilityPolicy.VOLATILE


def test_latched_profile():
    assert qos.LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.LATCHED.history == HistoryPolicy.KEEP_LAST
    assert qos.LATCHED.depth == 1
    assert qos.LATCHED.reliability == ReliabilityPolicy.RELIABLE


def test_state_and_command_profiles_are_volatile_reliable():
    for profile in (qos.STATE, qos.COMMAND, qos.STATUS):
        assert profile.durability == DurabilityPolicy.VOLATILE
        assert profile.reliability == ReliabilityPolicy.RELIABLE


def test_domain_leases_are_exclusive():
    """Two ids leased from the test pool (so no parallel run is using them) are refused to a
    third lease until one is released, which the next lease then gets."""
    from graph_harness import lease_domain

    from apf_msgs_py.launching import DomainLease

    a = lease_domain()
    b = lease_domain()
    ids = (a.domain_id, b.domain_id)
    assert ids[0] != ids[1]
    with pytest.raises(RuntimeError, match='leased'):
        DomainLease(ids)
    a.release()
    c = DomainLease(ids)
    assert c.domain_id == ids[0]
    with pytest.raises(RuntimeError, match='leased'):
        DomainLease(ids)
    b.release()
    c.release()

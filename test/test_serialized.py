"""apf_msgs_py.serialized: the control loop's messages as bytes, against rclpy's serializer.

Reading must give what deserializing and converting gives (same numbers, same refusals); writing
must give bytes that deserialize to the message the conversions build, and that strict readers
(rosbags, as the recorder's bags are read) accept. No DDS: only rclpy's serialization.
"""

import struct

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py import serialized as ser
from apf_msgs_py.core import vehicle

SEED = 20261214
N_RANDOM = 100
TILT_LIMIT_RAD = np.deg2rad(40.0)
STAMP_MAX_NS = 10**13


def random_state(rng: np.random.Generator) -> np.ndarray:
    state = np.zeros(vehicle.STATE_SIZE)
    state[0:3] = rng.uniform(-50.0, 50.0, 3)
    state[3:6] = rng.uniform(-5.0, 5.0, 3)
    state[6:8] = rng.uniform(-TILT_LIMIT_RAD, TILT_LIMIT_RAD, 2)
    state[8] = rng.uniform(-np.pi, np.pi)
    state[9:12] = rng.uniform(-3.0, 3.0, 3)
    return state


def odometry(state: np.ndarray, t_ns: int) -> Odometry:
    return conv.odometry_from_state(state, conv.ns_to_stamp(t_ns))


def big_endian(data: bytes) -> bytes:
    """The same Odometry in big-endian classic CDR (a peer on another CPU could send it)."""
    msg = deserialize_message(data, Odometry)
    out = bytearray(b'\x00\x00\x00\x00')
    body = bytearray()

    def align(n: int) -> None:
        body.extend(b'\x00' * (-len(body) % n))

    def string(text: str) -> None:
        align(4)
        raw = text.encode() + b'\x00'
        body.extend(struct.pack('>I', len(raw)) + raw)

    body.extend(struct.pack('>iI', msg.header.stamp.sec, msg.header.stamp.nanosec))
    string(msg.header.frame_id)
    string(msg.child_frame_id)
    align(8)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    body.extend(struct.pack('>7d', p.x, p.y, p.z, q.x, q.y, q.z, q.w))
    body.extend(struct.pack('>36d', *msg.pose.covariance))
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    body.extend(struct.pack('>6d', lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
    body.extend(struct.pack('>36d', *msg.twist.covariance))
    return bytes(out + body)


# --- odometry ------------------------------------------------------------------------------------

def test_read_odometry_equals_deserialize_and_convert():
    rng = np.random.default_rng(SEED)
    for _ in range(N_RANDOM):
        state, t_ns = random_state(rng), int(rng.integers(0, STAMP_MAX_NS))
        data = serialize_message(odometry(state, t_ns))
        got = ser.read_odometry(data)
        assert got is not None
        assert got[0] == t_ns == ser.stamp_ns(data)
        assert np.array_equal(got[1], conv.state_from_odometry(deserialize_message(data,
                                                                                   Odometry)))


def test_read_odometry_reads_strings_of_any_length():
    # The numbers come after the two strings: a frame of another length moves them.
    msg = odometry(random_state(np.random.default_rng(SEED)), 5)
    msg.header.frame_id = 'a_much_longer_world_frame_name'
    with pytest.raises(ValueError, match="unknown frame 'a_much_longer_world_frame_name'"):
        ser.read_odometry(serialize_message(msg))
    msg.header.frame_id = names.WORLD_FRAME
    msg.child_frame_id = 'b'
    with pytest.raises(ValueError, match="got 'b'"):
        ser.read_odometry(serialize_message(msg))


def test_read_odometry_big_endian():
    state = random_state(np.random.default_rng(SEED + 1))
    data = serialize_message(odometry(state, 123_456_789_012))
    got = ser.read_odometry(big_endian(data))
    assert got is not None
    assert got[0] == 123_456_789_012
    assert np.array_equal(got[1], ser.read_odometry(data)[1])


def test_unknown_encapsulation_falls_back_to_deserialization():
    state = random_state(np.random.default_rng(SEED + 2))
    data = serialize_message(odometry(state, 42))
    xcdr2 = b'\x00\x07' + data[2:]
    assert ser.read_odometry(xcdr2) is None
    assert ser.stamp_ns(xcdr2) is None


@pytest.mark.parametrize(('edit', 'reason'), [
    (lambda m: setattr(m.header, 'frame_id', 'map'), 'unknown frame'),
    (lambda m: setattr(m, 'child_frame_id', 'imu'), 'child_frame_id'),
    (lambda m: setattr(m.pose.pose.position, 'y', float('nan')), 'odom pose.position'),
    (lambda m: setattr(m.twist.twist.linear, 'z', float('inf')), 'odom twist.linear'),
    (lambda m: setattr(m.twist.twist.angular, 'x', float('nan')), 'odom twist.angular'),
    (lambda m: setattr(m.pose.pose.orientation, 'w', 3.0), 'unit quaternion'),
])
def test_read_odometry_refuses_what_the_conversion_refuses(edit, reason):
    msg = odometry(random_state(np.random.default_rng(SEED + 3)), 7)
    edit(msg)
    with pytest.raises(ValueError, match=reason):
        conv.state_from_odometry(msg)
    with pytest.raises(ValueError, match=reason):
        ser.read_odometry(serialize_message(msg))


@pytest.mark.parametrize('cut', [0, 3, 30, 200, 700])
def test_read_odometry_refuses_truncated_bytes(cut):
    data = serialize_message(odometry(np.zeros(vehicle.STATE_SIZE), 1))
    with pytest.raises(ValueError, match='not a serialized Odometry'):
        ser.read_odometry(data[:2] + data[2:cut] if cut > 2 else data[:2] + b'\x00\x00')


def test_odometry_writer_gives_the_converted_message():
    writer = ser.OdometryWriter()
    rng = np.random.default_rng(SEED + 4)
    for _ in range(N_RANDOM):
        state, t_ns = random_state(rng), int(rng.integers(0, STAMP_MAX_NS))
        data = writer.write(state, t_ns)
        assert deserialize_message(data, Odometry) == odometry(state, t_ns)
        assert len(data) == len(serialize_message(odometry(state, t_ns)))


# --- rotor commands ------------------------------------------------------------------------------

def test_joint_state_writer_gives_the_converted_message():
    writer = ser.JointStateWriter()
    rng = np.random.default_rng(SEED + 5)
    for _ in range(N_RANDOM):
        speeds, t_ns = rng.uniform(0.0, 1000.0, 4), int(rng.integers(0, STAMP_MAX_NS))
        data = writer.write(speeds, t_ns)
        assert deserialize_message(data, JointState) == \
            conv.joint_state_from_rotor_speeds(speeds, conv.ns_to_stamp(t_ns))
        assert ser.read_rotor_speeds(data) == (t_ns, pytest.approx(speeds, abs=0.0))


def test_written_messages_are_what_strict_readers_expect():
    # rclpy's serialize_message leaves 4 bytes past a JointState; the middleware does not, and
    # rosbags (which reads the recorder's bags) refuses them. The writers send exact sizes.
    store = get_typestore(Stores.ROS2_JAZZY)
    speeds = np.array([400.0, 410.0, 420.0, 430.0])
    rotor = store.deserialize_cdr(ser.JointStateWriter().write(speeds, 3),
                                  'sensor_msgs/msg/JointState')
    assert list(rotor.name) == list(names.ROTOR_NAMES)
    assert np.array_equal(rotor.velocity, speeds)
    state = random_state(np.random.default_rng(SEED + 6))
    odom = store.deserialize_cdr(ser.OdometryWriter().write(state, 3), 'nav_msgs/msg/Odometry')
    assert odom.pose.pose.position.x == state[0]


def test_read_rotor_speeds_any_order_and_other_fields():
    msg = JointState()
    msg.header.stamp = conv.ns_to_stamp(99)
    msg.name = ['rotor_3', 'rotor_1', 'rotor_4', 'rotor_2']
    msg.velocity = [3.0, 1.0, 4.0, 2.0]
    msg.position = [0.1, 0.2]
    msg.effort = [5.0, 6.0, 7.0, 8.0]
    t_ns, speeds = ser.read_rotor_speeds(serialize_message(msg))
    assert t_ns == 99
    assert speeds.tolist() == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize(('joint_names', 'velocity', 'reason'), [
    (['rotor_1', 'rotor_2', 'rotor_3'], [1.0, 2.0, 3.0], 'missing'),
    (['rotor_1', 'rotor_2', 'rotor_3', 'rotor_9'], [1.0] * 4, 'unknown'),
    (['rotor_1', 'rotor_1', 'rotor_3', 'rotor_4'], [1.0] * 4, 'more than once'),
    (list(names.ROTOR_NAMES), [1.0] * 3, 'names but'),
    (list(names.ROTOR_NAMES), [1.0, float('nan'), 1.0, 1.0], 'finite'),
])
def test_read_rotor_speeds_refuses_what_the_conversion_refuses(joint_names, velocity, reason):
    msg = JointState()
    msg.name = joint_names
    msg.velocity = velocity
    with pytest.raises(ValueError, match=reason):
        conv.rotor_speeds_from_joint_state(msg)
    with pytest.raises(ValueError, match=reason):
        ser.read_rotor_speeds(serialize_message(msg))


def test_read_rotor_speeds_refuses_garbage():
    data = ser.JointStateWriter().write(np.ones(4), 1)
    with pytest.raises(ValueError, match='not a serialized JointState'):
        ser.read_rotor_speeds(data[:40])
    assert ser.rotor_speeds_from_serialized(data)[1].tolist() == [1.0] * 4


def test_twist_writer_gives_the_converted_message():
    writer = ser.TwistWriter()
    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(SEED + 7)
    for _ in range(N_RANDOM):
        velocity, yaw_rate = rng.uniform(-3.0, 3.0, 3), float(rng.uniform(-1.0, 1.0))
        t_ns = int(rng.integers(0, STAMP_MAX_NS))
        data = writer.write(velocity, yaw_rate, t_ns)
        expected = conv.twist_from_velocity(velocity, yaw_rate, conv.ns_to_stamp(t_ns))
        assert deserialize_message(data, TwistStamped) == expected
        assert store.deserialize_cdr(data, 'geometry_msgs/msg/TwistStamped').twist.linear.x == \
            velocity[0]

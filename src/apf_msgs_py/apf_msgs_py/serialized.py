"""The control loop's messages read and written as serialized bytes (classic CDR).

Why: in rclpy a message object crosses into C field by field, so publishing, taking and
deserializing a message costs several times what publishing its bytes and reading the dozen
numbers the graph needs from them does (docs/design.md §10 has the figures). At 250 Hz in
lockstep that difference is most of a control period, so the simulator, the controller and the
flight monitor use this module for odometry and rotor commands; everything else keeps message
objects.

Writing: :class:`OdometryWriter` and :class:`JointStateWriter` keep one message serialized by
rclpy itself (so padding, string lengths and encapsulation are rclpy's), find where the numbers
live in it from sentinel values, and overwrite only those. Reading: the layout of a message that
starts with a ``std_msgs/Header``, followed field by field; any encapsulation other than classic
CDR (XCDR2 adds headers) makes the reader return None and the caller deserializes in full.

Every reader validates what it reads as :mod:`apf_msgs_py.conversions` does and raises the same
``ValueError``; tests check bytes and values against rclpy's own serialization.
"""

from __future__ import annotations

from collections.abc import Callable
import struct

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.obstacle_markers import check_marker_count

# Classic CDR encapsulations (the first two bytes): big and little endian.
CDR_BE, CDR_LE = b'\x00\x00', b'\x00\x01'
# Alignment counts from the end of the 4-byte encapsulation.
BODY = 4

_ORDER = {CDR_LE: '<', CDR_BE: '>'}
_STAMP = {o: struct.Struct(o + 'iI') for o in '<>'}
_U32 = {o: struct.Struct(o + 'I') for o in '<>'}
_POSE = {o: struct.Struct(o + '7d') for o in '<>'}
_TWIST = {o: struct.Struct(o + '6d') for o in '<>'}
# Odometry after its strings (8-byte aligned): position (3 doubles) and orientation (4), their
# covariance (36), then twist linear (3) and angular (3).
_TWIST_AFTER_POSE = (7 + 36) * 8


def stamp_ns(data: bytes) -> int | None:
    """``header.stamp`` in ns of a serialized message that starts with a ``std_msgs/Header``
    (Odometry, JointState, PoseStamped...), or None if it is not classic CDR."""
    order = _ORDER.get(bytes(data[0:2]))
    if order is None:
        return None
    sec, nanosec = _STAMP[order].unpack_from(data, BODY)
    return sec * 1_000_000_000 + nanosec


def _string(data: bytes, offset: int, order: str) -> tuple[str, int]:
    """A CDR string at body ``offset``: 4-byte length (with the NUL), then the bytes."""
    offset = (offset + 3) & ~3
    (length,) = _U32[order].unpack_from(data, BODY + offset)
    start = offset + 4
    if length < 1 or BODY + start + length > len(data):
        raise struct.error(f'a string of {length} bytes at {offset}')
    return bytes(data[BODY + start:BODY + start + length - 1]).decode(), start + length


def read_odometry(data: bytes) -> tuple[int, np.ndarray] | None:
    """``(stamp ns, core state (16,))`` of a serialized Odometry, as
    ``conversions.state_from_odometry`` would give it; None if it is not classic CDR.

    Raises:
        ValueError: what ``state_from_odometry`` refuses, or bytes that are no Odometry.
    """
    order = _ORDER.get(bytes(data[0:2]))
    if order is None:
        return None
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, BODY)
        frame_id, offset = _string(data, 8, order)
        child_frame_id, offset = _string(data, offset, order)
        offset = (offset + 7) & ~7
        end = BODY + offset + _TWIST_AFTER_POSE + (6 + 36) * 8
        if len(data) < end:
            raise struct.error(f'{end} bytes needed')
        pose = _POSE[order].unpack_from(data, BODY + offset)
        twist = _TWIST[order].unpack_from(data, BODY + offset + _TWIST_AFTER_POSE)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'odom: {len(data)} bytes are not a serialized Odometry ({exc})') \
            from None
    state = conv.state_from_fields(frame_id, child_frame_id, pose[0:3], pose[3:7], twist[0:3],
                                   twist[3:6])
    return sec * 1_000_000_000 + nanosec, state


def _odometry_end(data: bytes, order: str) -> int:
    """Where a classic-CDR Odometry ends in ``data`` (after the twist covariance)."""
    _, offset = _string(data, 8, order)
    _, offset = _string(data, offset, order)
    return BODY + ((offset + 7) & ~7) + _TWIST_AFTER_POSE + (6 + 36) * 8


def state_from_serialized_odometry(data: bytes) -> tuple[int, np.ndarray]:
    """:func:`read_odometry`, or a full deserialization when it cannot read the bytes.

    Raises:
        ValueError: as :func:`read_odometry`.
    """
    fast = read_odometry(data)
    if fast is not None:
        return fast
    msg = deserialize_message(data, Odometry)
    return conv.stamp_to_ns(msg.header.stamp), conv.state_from_odometry(msg)


def _sequence_count(data: bytes, offset: int, order: str) -> tuple[int, int]:
    offset = (offset + 3) & ~3
    (count,) = _U32[order].unpack_from(data, BODY + offset)
    if count > len(data):
        raise struct.error(f'a sequence of {count} elements at {offset}')
    return count, offset + 4


def _doubles(data: bytes, offset: int, order: str) -> tuple[tuple[float, ...], int]:
    """A CDR ``sequence<double>`` at body ``offset``: 4-byte count, then 8-byte aligned data."""
    count, offset = _sequence_count(data, offset, order)
    if count:
        offset = (offset + 7) & ~7
    values = struct.unpack_from(f'{order}{count}d', data, BODY + offset)
    return values, offset + 8 * count


def _parse_joint_state(data: bytes, order: str) -> tuple[int, list[str], tuple[float, ...], int]:
    """``(stamp ns, names, velocities, end offset in data)`` of a classic-CDR JointState."""
    sec, nanosec = _STAMP[order].unpack_from(data, BODY)
    _, offset = _string(data, 8, order)  # header.frame_id
    count, offset = _sequence_count(data, offset, order)
    joint_names = []
    for _ in range(count):
        name, offset = _string(data, offset, order)
        joint_names.append(name)
    _, offset = _doubles(data, offset, order)  # position
    velocity, offset = _doubles(data, offset, order)
    _, offset = _doubles(data, offset, order)  # effort: present, or the bytes are not a JointState
    return sec * 1_000_000_000 + nanosec, joint_names, velocity, BODY + offset


def read_rotor_speeds(data: bytes) -> tuple[int, np.ndarray] | None:
    """``(stamp ns, rotor speeds (4,) rad/s)`` of a serialized ``cmd_rotor_speeds``
    (sensor_msgs/JointState), as ``conversions.rotor_speeds_from_joint_state`` gives them;
    None if it is not classic CDR.

    Raises:
        ValueError: what ``rotor_speeds_from_joint_state`` refuses, or bytes that are no
            JointState.
    """
    order = _ORDER.get(bytes(data[0:2]))
    if order is None:
        return None
    try:
        t_ns, joint_names, velocity, _ = _parse_joint_state(data, order)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'cmd_rotor_speeds: {len(data)} bytes are not a serialized JointState '
                         f'({exc})') from None
    return t_ns, conv.rotor_speeds_from_fields(joint_names, list(velocity))


def rotor_speeds_from_serialized(data: bytes) -> tuple[int, np.ndarray]:
    """:func:`read_rotor_speeds`, or a full deserialization when it cannot read the bytes."""
    fast = read_rotor_speeds(data)
    if fast is not None:
        return fast
    msg = deserialize_message(data, JointState)
    return conv.stamp_to_ns(msg.header.stamp), conv.rotor_speeds_from_joint_state(msg)


def marker_count(data: bytes) -> int | None:
    """The number of markers in a serialized ``visualization_msgs/MarkerArray`` (its first
    field, a sequence), read without deserializing; None if it is not classic CDR."""
    order = _ORDER.get(bytes(data[0:2]))
    if order is None or len(data) < BODY + 4:
        return None
    (count,) = _U32[order].unpack_from(data, BODY)
    return int(count)


def marker_array_from_serialized(data: bytes) -> MarkerArray:
    """A serialized MarkerArray, deserialized only if its marker count is within
    ``MAX_MARKERS_PER_ARRAY``: a flood of huge arrays costs a read of four bytes each.

    Raises:
        ValueError: more markers than the bound (the array is not read), or bytes that are not
            a MarkerArray.
    """
    count = marker_count(data)
    if count is not None:
        check_marker_count(count)
    try:
        return deserialize_message(data, MarkerArray)
    except Exception as exc:  # noqa: BLE001 (rclpy raises several types for bad bytes)
        raise ValueError(f'obstacles: {len(data)} bytes are not a serialized MarkerArray '
                         f'({exc})') from None


class _Template:
    """One message serialized by rclpy; numbers are overwritten in place at fixed offsets.

    ``sentinels`` are doubles set in ``msg`` before serializing, each distinct; their offsets
    are found in the bytes, so the layout is rclpy's and not restated here.
    """

    def __init__(self, msg: object, sentinels: tuple[float, ...],
                 end: Callable[[bytes, str], int]) -> None:
        data = serialize_message(msg)
        order = _ORDER.get(data[0:2])
        if order is None:
            raise RuntimeError(f'rclpy serializes with encapsulation {data[0:2]!r}; only '
                               'classic CDR is written here')
        # serialize_message may leave bytes past the message (a JointState came out 4 bytes
        # longer than the middleware sends it, which strict readers such as rosbags refuse)
        self._buf = bytearray(data[:end(data, order)])
        self.order = order
        packed = struct.pack(f'{order}{len(sentinels)}d', *sentinels)
        at = self._buf.find(packed)
        if at < 0 or self._buf.find(packed, at + 1) >= 0:
            raise RuntimeError('serialized template: the sentinel values are not found once')
        self.values_at = at
        self._values = struct.Struct(f'{order}{len(sentinels)}d')

    def write(self, stamp_ns: int, values: tuple[float, ...]) -> bytes:
        _STAMP[self.order].pack_into(self._buf, BODY, stamp_ns // 1_000_000_000,
                                     stamp_ns % 1_000_000_000)
        self._values.pack_into(self._buf, self.values_at, *values)
        return bytes(self._buf)


class OdometryWriter:
    """Serialized Odometry of the core state (what ``conversions.odometry_from_state`` fills):
    pose in ``odom``, twist in ``base_link``, covariances zero (unknown)."""

    def __init__(self) -> None:
        msg = Odometry()
        msg.header.frame_id = names.WORLD_FRAME
        msg.child_frame_id = names.BODY_FRAME
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z, q.x, q.y, q.z, q.w = 1.25, 2.25, 3.25, 4.25, 5.25, 6.25, 7.25
        self._pose = _Template(msg, (1.25, 2.25, 3.25, 4.25, 5.25, 6.25, 7.25), _odometry_end)
        twist_at = self._pose.values_at + _TWIST_AFTER_POSE
        self._twist = struct.Struct(self._pose.order + '6d')
        self._twist_at = twist_at

    def write(self, state: np.ndarray, stamp_ns: int) -> bytes:
        """The serialized Odometry of ``state`` (16,) stamped ``stamp_ns``."""
        position, orientation, linear, angular = conv.odometry_fields(state)
        self._twist.pack_into(self._pose._buf, self._twist_at, *linear, *angular)
        return self._pose.write(stamp_ns, (*position, *orientation))


class TwistWriter:
    """Serialized ``cmd_vel`` (what ``conversions.twist_from_velocity`` makes): world-frame
    (``odom``) linear velocity m/s and yaw rate rad/s."""

    def __init__(self) -> None:
        sentinels = (1.25, 2.25, 3.25, 4.25, 5.25, 6.25)
        msg = TwistStamped()
        msg.header.frame_id = names.WORLD_FRAME
        lin, ang = msg.twist.linear, msg.twist.angular
        lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = sentinels
        self._template = _Template(msg, sentinels, _twist_stamped_end)

    def write(self, velocity: np.ndarray, yaw_rate: float, stamp_ns: int) -> bytes:
        """The serialized setpoint ``velocity`` (3,) m/s, ``yaw_rate`` rad/s, stamped."""
        return self._template.write(stamp_ns, (float(velocity[0]), float(velocity[1]),
                                               float(velocity[2]), 0.0, 0.0, float(yaw_rate)))


def _twist_stamped_end(data: bytes, order: str) -> int:
    """Where a classic-CDR TwistStamped ends in ``data``."""
    _, offset = _string(data, 8, order)
    return BODY + ((offset + 7) & ~7) + 6 * 8


class JointStateWriter:
    """Serialized ``cmd_rotor_speeds`` (what ``conversions.joint_state_from_rotor_speeds``
    makes): joints ``rotor_1``..``rotor_4``, their ``velocity`` in rad/s, frame ``base_link``."""

    def __init__(self) -> None:
        sentinels = (1.25, 2.25, 3.25, 4.25)
        msg = JointState()
        msg.header.frame_id = names.BODY_FRAME
        msg.name = list(names.ROTOR_NAMES)
        msg.velocity = list(sentinels)
        self._template = _Template(msg, sentinels,
                                   lambda data, order: _parse_joint_state(data, order)[3])

    def write(self, speeds: np.ndarray, stamp_ns: int) -> bytes:
        """The serialized rotor command of ``speeds`` (4,) rad/s stamped ``stamp_ns``."""
        return self._template.write(stamp_ns, (float(speeds[0]), float(speeds[1]),
                                               float(speeds[2]), float(speeds[3])))

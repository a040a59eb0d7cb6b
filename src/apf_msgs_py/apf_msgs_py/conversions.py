"""Validated conversions between ROS messages and the cores' numpy types.

Every ``*_from_*`` function that reads a message raises ``ValueError`` with a reason a user can act
on (which field, what was wrong); a node logs that reason and keeps its last valid input, so the
vehicle never receives garbage.

Frames (REP-103): world ``odom`` is ENU, body ``base_link`` is FLU. Odometry carries its pose in
``odom`` and its twist in ``base_link``, as nav_msgs defines it; the cores work with world-frame
velocity, so the rotation happens here, once.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from sensor_msgs.msg import JointState

from apf_msgs_py import names
from apf_msgs_py.core.vehicle import (
    BODY_RATES,
    EULER,
    ODOM_STATE_SIZE,
    POSITION,
    STATE_SIZE,
    VELOCITY,
)

# Tolerance on |q| for an orientation to count as a rotation.
QUATERNION_NORM_TOLERANCE = 1e-3

# --- bounds on commands (README, topic table) ---------------------------------------------------
# A velocity setpoint faster than this is refused by the controller: 10x the planner's default
# speed limit (2 m/s) and above any speed Corke's 4 kg quadrotor reaches; no planner of this
# graph asks for it, so such a setpoint is a fault, not a command.
MAX_SETPOINT_SPEED_M_S = 20.0
# A yaw-rate setpoint beyond this is refused (the planner sends 0; 10 rad/s is beyond what the
# yaw loop tracks).
MAX_SETPOINT_YAW_RATE_RAD_S = 10.0
# A rotor command beyond this multiple of the rotor limit (or negative) is refused by the
# simulator; within it, it saturates at the limit as an ESC does.
ROTOR_COMMAND_BOUND_FACTOR = 2.0


def stamp_to_s(stamp: Time) -> float:
    """A message stamp in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def s_to_stamp(t_s: float) -> Time:
    """Seconds to a message stamp (non-negative times)."""
    return ns_to_stamp(int(round(t_s * 1e9)))


def ns_to_stamp(t_ns: int) -> Time:
    """Nanoseconds to a message stamp (non-negative times)."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_to_ns(stamp: Time) -> int:
    """A message stamp in integer nanoseconds (exact, unlike :func:`stamp_to_s`)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def check_world_frame(frame_id: str, what: str) -> None:
    """Refuse a frame the graph does not know (no TF here: world data must be in ``odom``)."""
    if frame_id not in names.ACCEPTED_WORLD_FRAMES:
        shown = repr(frame_id) if frame_id else 'an empty frame_id'
        raise ValueError(
            f'{what}: unknown frame {shown}; expected {names.WORLD_FRAME!r} (world ENU)')


def finite_vector(values: list[float] | tuple[float, ...], what: str) -> np.ndarray:
    """``values`` as a float64 array, or ``ValueError`` naming ``what`` if any is not finite."""
    arr = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} must be finite, got {arr.tolist()}')
    return arr


# --- orientation -----------------------------------------------------------------------------

def quaternion_xyzw(q: Quaternion, what: str = 'orientation') -> np.ndarray:
    """A unit quaternion ``(x, y, z, w)``, or ``ValueError`` if it is not finite or not unit."""
    return _unit_quaternion((q.x, q.y, q.z, q.w), what)


def _unit_quaternion(xyzw: tuple[float, ...], what: str) -> np.ndarray:
    arr = finite_vector(xyzw, what)
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f'{what} must be a unit quaternion, got |q| = {norm:.6g}')
    return arr / norm


def euler_from_quaternion(xyzw: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` rad of the unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(c) for c in xyzw)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> Quaternion:
    """The quaternion message of ZYX Euler angles (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return Quaternion(
        x=sr * cp * cy - cr * sp * sy,
        y=cr * sp * cy + sr * cp * sy,
        z=cr * cp * sy - sr * sp * cy,
        w=cr * cp * cy + sr * sp * sy,
    )


def rotation_body_to_world(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) from FLU body to ENU world for ZYX Euler angles (rad)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


# --- odometry --------------------------------------------------------------------------------

# The core state vector is apf_msgs_py.core.vehicle's (STATE_SIZE entries: position ENU, velocity
# ENU, ZYX Euler angles, FLU body rates, rotor speeds); odometry carries its first
# ODOM_STATE_SIZE.


def odometry_from_state(state: np.ndarray, stamp: Time, msg: Odometry | None = None) -> Odometry:
    """Fill an Odometry from the core state: pose in ``odom``, twist in ``base_link``."""
    out = msg if msg is not None else Odometry()
    out.header.stamp = stamp
    out.header.frame_id = names.WORLD_FRAME
    out.child_frame_id = names.BODY_FRAME
    (x, y, z), (qx, qy, qz, qw), (vx, vy, vz), (p, q, r) = odometry_fields(state)
    out.pose.pose.position.x, out.pose.pose.position.y, out.pose.pose.position.z = x, y, z
    out.pose.pose.orientation = Quaternion(x=qx, y=qy, z=qz, w=qw)
    lin = out.twist.twist.linear
    lin.x, lin.y, lin.z = vx, vy, vz
    ang = out.twist.twist.angular
    ang.x, ang.y, ang.z = p, q, r
    return out


def odometry_fields(state: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """What Odometry carries of the core state: ``(position (3), orientation xyzw (4), body
    linear velocity (3), body rates (3))``, floats."""
    x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = (float(v) for v in state[:ODOM_STATE_SIZE])
    quat = quaternion_from_euler(roll, pitch, yaw)
    v_body = rotation_body_to_world(roll, pitch, yaw).T @ np.array([vx, vy, vz])
    return ((x, y, z), (quat.x, quat.y, quat.z, quat.w),
            (float(v_body[0]), float(v_body[1]), float(v_body[2])), (p, q, r))


def state_from_odometry(msg: Odometry) -> np.ndarray:
    """The core state (16,) of an Odometry (rotor speeds, which it does not carry, are 0).

    Raises:
        ValueError: wrong frames, a non-finite field or a non-unit orientation.
    """
    pose, twist = msg.pose.pose, msg.twist.twist
    p, q, lin, ang = pose.position, pose.orientation, twist.linear, twist.angular
    return state_from_fields(msg.header.frame_id, msg.child_frame_id, (p.x, p.y, p.z),
                              (q.x, q.y, q.z, q.w), (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z))


def state_from_fields(frame_id: str, child_frame_id: str, position: tuple[float, ...],
                      orientation: tuple[float, ...], linear: tuple[float, ...],
                      angular: tuple[float, ...]) -> np.ndarray:
    """The core state (16,) of Odometry's fields (see :func:`state_from_odometry`)."""
    check_world_frame(frame_id, 'odom header.frame_id')
    if child_frame_id != names.BODY_FRAME:
        raise ValueError(
            f'odom child_frame_id must be {names.BODY_FRAME!r}, got {child_frame_id!r}')
    if not all(map(math.isfinite, (*position, *orientation, *linear, *angular))):
        finite_vector(position, 'odom pose.position')  # each raises naming its field
        finite_vector(orientation, 'odom pose.orientation')
        finite_vector(linear, 'odom twist.linear')
        finite_vector(angular, 'odom twist.angular')
    roll, pitch, yaw = euler_from_quaternion(_unit_quaternion(orientation,
                                                              'odom pose.orientation'))
    state = np.zeros(STATE_SIZE)
    state[POSITION] = position
    state[VELOCITY] = rotation_body_to_world(roll, pitch, yaw) @ np.array(linear, dtype=np.float64)
    state[EULER] = (roll, pitch, yaw)
    state[BODY_RATES] = angular
    return state


# --- goal ------------------------------------------------------------------------------------

def goal_from_pose(msg: PoseStamped) -> np.ndarray:
    """The goal position (3,) m in ``odom`` of a PoseStamped (RViz "Goal Pose" convention).

    The goal's orientation is not used by the planner (the APF steers position only); it is not
    validated either, so a zero quaternion from a hand-written ``ros2 topic pub`` is accepted.

    Raises:
        ValueError: an unknown frame or a non-finite position.
    """
    check_world_frame(msg.header.frame_id, 'goal_pose header.frame_id')
    p = msg.pose.position
    return finite_vector((p.x, p.y, p.z), 'goal_pose pose.position')


def waypoints_from_path(msg: Path, max_count: int) -> list[np.ndarray]:
    """The waypoints (each (3,) m in ``odom``) of a mission, in order.

    The path's ``header.frame_id`` must be ``odom``; a pose's own frame may be ``odom`` or empty
    (it then is the path's, as ``ros2 topic pub`` users write it).

    Raises:
        ValueError: no pose or more than ``max_count``, an unknown frame or a non-finite
            position (naming the waypoint, 0-based).
    """
    check_world_frame(msg.header.frame_id, 'mission header.frame_id')
    if not 1 <= len(msg.poses) <= max_count:
        raise ValueError(f'a mission has 1 to {max_count} waypoints, got {len(msg.poses)}')
    out = []
    for k, pose in enumerate(msg.poses):
        if pose.header.frame_id:
            check_world_frame(pose.header.frame_id, f'mission poses[{k}].header.frame_id')
        p = pose.pose.position
        out.append(finite_vector((p.x, p.y, p.z), f'mission poses[{k}].pose.position'))
    return out


def pose_from_goal(goal: np.ndarray, stamp: Time) -> PoseStamped:
    """A PoseStamped in ``odom`` at ``goal`` (identity orientation)."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in goal)
    msg.pose.orientation.w = 1.0
    return msg


# --- velocity setpoint -----------------------------------------------------------------------

def twist_from_velocity(velocity: np.ndarray, yaw_rate: float, stamp: Time) -> TwistStamped:
    """The cmd_vel message: world-frame (``odom``) linear velocity m/s and yaw rate rad/s."""
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    lin = msg.twist.linear
    lin.x, lin.y, lin.z = (float(v) for v in velocity)
    msg.twist.angular.z = float(yaw_rate)
    return msg


def velocity_from_twist(msg: TwistStamped, max_speed_m_s: float = math.inf,
                        max_yaw_rate_rad_s: float = math.inf) -> tuple[np.ndarray, float]:
    """``(velocity (3,) m/s in odom, yaw rate rad/s)`` of a cmd_vel message.

    ``max_speed_m_s`` bounds the norm of the linear velocity and ``max_yaw_rate_rad_s`` the
    magnitude of the yaw rate (the controller passes :data:`MAX_SETPOINT_SPEED_M_S` and
    :data:`MAX_SETPOINT_YAW_RATE_RAD_S`).

    Raises:
        ValueError: an unknown frame, a non-finite component or a value beyond its bound,
            naming the field, the value and the bound.
    """
    check_world_frame(msg.header.frame_id, 'cmd_vel header.frame_id')
    lin = msg.twist.linear
    velocity = finite_vector((lin.x, lin.y, lin.z), 'cmd_vel twist.linear')
    ang = msg.twist.angular
    finite_vector((ang.x, ang.y, ang.z), 'cmd_vel twist.angular')
    speed = float(np.linalg.norm(velocity))
    if speed > max_speed_m_s:
        raise ValueError(f'cmd_vel twist.linear speed {speed:.6g} m/s exceeds the bound '
                         f'{max_speed_m_s:g} m/s')
    if abs(ang.z) > max_yaw_rate_rad_s:
        raise ValueError(f'cmd_vel twist.angular.z {ang.z:.6g} rad/s exceeds the bound '
                         f'{max_yaw_rate_rad_s:g} rad/s')
    return velocity, float(ang.z)


# --- rotor speeds ----------------------------------------------------------------------------

def joint_state_from_rotor_speeds(speeds: np.ndarray, stamp: Time) -> JointState:
    """The cmd_rotor_speeds message: ``rotor_1``..``rotor_4`` with ``velocity`` in rad/s."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = names.BODY_FRAME
    msg.name = list(names.ROTOR_NAMES)
    msg.velocity = [float(w) for w in speeds]
    return msg


def rotor_speeds_from_joint_state(msg: JointState) -> np.ndarray:
    """Rotor speeds (4,) rad/s in rotor order, matched by joint name (any order).

    Raises:
        ValueError: a missing, unknown or repeated rotor name, a length mismatch or a non-finite
            speed.
    """
    return rotor_speeds_from_fields(list(msg.name), list(msg.velocity))


def rotor_speeds_from_fields(joint_names: list[str], velocities: list[float]) -> np.ndarray:
    """:func:`rotor_speeds_from_joint_state` of the message's ``name`` and ``velocity``."""
    if len(joint_names) != len(velocities):
        raise ValueError(
            f'cmd_rotor_speeds has {len(joint_names)} names but {len(velocities)} velocities')
    by_name = dict(zip(joint_names, velocities, strict=True))
    if len(by_name) != len(joint_names):
        duplicated = sorted({n for n in joint_names if joint_names.count(n) > 1})
        raise ValueError(f'cmd_rotor_speeds names a joint more than once: {duplicated}')
    unknown = sorted(set(by_name) - set(names.ROTOR_NAMES))
    missing = [n for n in names.ROTOR_NAMES if n not in by_name]
    if unknown or missing:
        raise ValueError(
            f'cmd_rotor_speeds needs joints {list(names.ROTOR_NAMES)}; '
            f'missing {missing}, unknown {unknown}')
    return finite_vector([by_name[n] for n in names.ROTOR_NAMES], 'cmd_rotor_speeds velocity')


def bounded_rotor_speeds(speeds: np.ndarray, low: float, high: float,
                         factor: float = ROTOR_COMMAND_BOUND_FACTOR) -> tuple[np.ndarray, bool]:
    """A rotor command as the motors take it: ``(speeds clipped to [low, high], whether any
    was clipped)``; a command that is no command is refused.

    A negative speed, or one above ``factor * high``, cannot come from a controller that knows
    the vehicle: it is refused whole (the simulator keeps its last valid command). Within the
    bound a speed saturates at the rotor limit, as an ESC does.

    Raises:
        ValueError: naming the rotor, the value and the bound.
    """
    bound = factor * high
    for name, w in zip(names.ROTOR_NAMES, speeds, strict=True):
        if w < 0.0:
            raise ValueError(f'cmd_rotor_speeds {name} {w:.6g} rad/s is negative (bound >= 0)')
        if w > bound:
            raise ValueError(f'cmd_rotor_speeds {name} {w:.6g} rad/s exceeds the bound '
                             f'{bound:g} rad/s ({factor:g} x the rotor limit {high:g} rad/s)')
    clipped = np.clip(speeds, low, high)
    return clipped, bool(np.any(clipped != speeds))

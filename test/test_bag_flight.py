"""Reading a recorded flight back (:mod:`apf_experiments.graph.bag_flight`) from a bag written
here,
message by message, with the contract's own conversions (no graph needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from apf_experiments.graph.bag_flight import (
    CMD_VEL,
    GOAL,
    OBSTACLES,
    ODOM,
    ROTORS,
    BagError,
    read_flight,
)
from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.core.obstacles import cylinder
from apf_msgs_py.core.vehicle import STATE_SIZE
from apf_msgs_py.obstacle_markers import marker_array_from_specs
from apf_msgs_py.recorder import type_name

POLE_XY = (1.0, 0.0)
POLE_RADIUS_M = 0.5


def state(p: tuple[float, float, float], v: tuple[float, float, float]) -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    s[0:3], s[3:6] = p, v
    return s


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def rotor_message(t_s: float, speeds: list[float]) -> object:
    """The rotor command as a rosbags message. (rclpy's ``serialize_message`` of this JointState,
    which ends in an empty ``effort``, gives 4 bytes more than its CDR, and rosbags' reader refuses
    the size; what the recorder writes is the bytes DDS delivered, which it reads.)"""
    t = TYPESTORE.types
    sec, nanosec = divmod(round(t_s * 1e9), 10**9)
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=sec,
                                                                            nanosec=nanosec),
                                      frame_id=names.BODY_FRAME)
    return t['sensor_msgs/msg/JointState'](
        header=header, name=list(names.ROTOR_NAMES), position=np.zeros(0),
        velocity=np.array(speeds), effort=np.zeros(0))


def write_bag(path: Path, messages: list[tuple[str, float, object]]) -> Path:
    """A rosbag2 folder (MCAP, as the recorder writes) of (topic, time s, rclpy message or
    rosbags message of the given type name)."""
    typestore = TYPESTORE
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {}
    for topic, t_s, msg in messages:
        rosbags_type = getattr(msg, '__msgtype__', None)
        if topic not in connections:
            connections[topic] = writer.add_connection(
                topic, rosbags_type or type_name(type(msg)), typestore=typestore)
        data = typestore.serialize_cdr(msg, rosbags_type) if rosbags_type else \
            serialize_message(msg)
        writer.write(connections[topic], round(t_s * 1e9), data)
    writer.close()
    return path


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    stamp = conv.s_to_stamp
    return write_bag(tmp_path / 'bag', [
        (ODOM, 0.05, conv.odometry_from_state(state((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)),
                                              stamp(0.05))),
        (OBSTACLES, 0.06, marker_array_from_specs([cylinder(POLE_XY, POLE_RADIUS_M)],
                                                  stamp(0.06))),
        (GOAL, 0.07, conv.pose_from_goal(np.array([5.0, 0.0, 2.0]), stamp(0.07))),
        (ODOM, 0.1, conv.odometry_from_state(state((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)),
                                             stamp(0.1))),
        (CMD_VEL, 0.1, conv.twist_from_velocity(np.array([0.3, 0.4, 0.0]), 0.0, stamp(0.1))),
        (ROTORS, 0.1, rotor_message(0.1, [400.0, 401.0, 402.0, 403.0])),
        (ODOM, 0.2, conv.odometry_from_state(state((0.0, 1.0, 2.0), (0.0, 2.0, 0.0)),
                                             stamp(0.2))),
    ])


def test_read_flight_reads_every_topic_in_recording_order(bag: Path) -> None:
    f = read_flight(bag)
    assert f.t_s == pytest.approx([0.05, 0.1, 0.2])
    assert f.position == [(0.0, 0.0, 2.0), (0.0, 0.0, 2.0), (0.0, 1.0, 2.0)]
    assert f.speed_m_s == pytest.approx([0.0, 1.0, 2.0])
    assert f.cmd_t_s == pytest.approx([0.1]) and f.cmd_speed_m_s == pytest.approx([0.5])
    assert f.rotor_t_s == pytest.approx([0.1])
    assert f.rotor_rad_s == [[400.0, 401.0, 402.0, 403.0]]
    assert len(f.goals) == 1 and f.goals[0][0] == pytest.approx(0.07)
    np.testing.assert_array_equal(f.goals[0][1], [5.0, 0.0, 2.0])
    assert f.obstacles is not None and len(f.obstacles) == 1
    assert f.rings == []  # no planner_markers recorded


def test_clearance_is_to_the_obstacles_in_force_at_each_sample(bag: Path) -> None:
    f = read_flight(bag)
    assert f.clearance_m[0] == math.inf  # before the obstacles arrived
    assert f.clearance_m[1] == pytest.approx(1.0 - POLE_RADIUS_M)
    assert f.clearance_m[2] == pytest.approx(math.sqrt(2.0) - POLE_RADIUS_M)


def test_a_bag_without_odometry_is_refused(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'bag', [
        (GOAL, 0.0, conv.pose_from_goal(np.array([5.0, 0.0, 2.0]), conv.s_to_stamp(0.0)))])
    with pytest.raises(BagError, match=f'no {ODOM} in this recording'):
        read_flight(bag)

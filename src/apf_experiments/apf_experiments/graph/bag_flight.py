"""A recorded flight (a rosbag2 folder from ``scripts/launch.py --record``) read back.

:func:`read_flight` reads the topics ``scripts/plot_bag.py`` plots into a :class:`Flight`, with
the ``rosbags`` library and its ROS 2 Jazzy types (no rclpy needed). Clearance is the planner's
own geometry (:func:`apf_msgs_py.core.obstacles.min_clearance`) over the obstacles in force when
each odometry sample was recorded, read from ``obstacles`` as the planner reads them
(:class:`apf_planner.obstacle_registry.ObstacleRegistry`); the influence rings are the planner's
own (its last ``planner_markers``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from apf_msgs_py import names
from apf_msgs_py.core.obstacles import ObstacleSet, min_clearance
from apf_planner.obstacle_registry import ObstacleRegistry
from apf_planner.viz import NS_INFLUENCE

# The graph's topics as a recording names them (absolute: the graph runs in no namespace).
ODOM = '/' + names.ODOM
CMD_VEL = '/' + names.CMD_VEL
ROTORS = '/' + names.CMD_ROTOR_SPEEDS
OBSTACLES = '/' + names.OBSTACLES
GOAL = '/' + names.GOAL_POSE
MARKERS = '/' + names.PLANNER_MARKERS


@dataclass
class Flight:
    """What the plots need from a bag; times in simulated s, lengths in m."""

    t_s: list[float] = field(default_factory=list)
    position: list[tuple[float, float, float]] = field(default_factory=list)
    speed_m_s: list[float] = field(default_factory=list)
    clearance_m: list[float] = field(default_factory=list)
    cmd_t_s: list[float] = field(default_factory=list)
    cmd_speed_m_s: list[float] = field(default_factory=list)
    rotor_t_s: list[float] = field(default_factory=list)
    rotor_rad_s: list[list[float]] = field(default_factory=list)
    goals: list[tuple[float, np.ndarray]] = field(default_factory=list)
    obstacles: ObstacleSet | None = None
    """The last :class:`ObstacleSet` in force (None until :func:`read_flight` is done)."""
    rings: list[np.ndarray] = field(default_factory=list)
    """The planner's last influence rings, (K, 2) each."""


class BagError(ValueError):
    """A recording that holds no flight."""


def stamp_s(stamp) -> float:  # noqa: ANN001 (a rosbags Time)
    """A message stamp (rclpy's or rosbags') in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def read_flight(bag: Path) -> Flight:
    """Read the topics the plots need, in recording order.

    Raises:
        BagError: the recording has no odometry.
    """
    typestore = get_typestore(Stores.ROS2_JAZZY)
    registry = ObstacleRegistry()
    flight = Flight()
    wanted = {ODOM, CMD_VEL, ROTORS, OBSTACLES, GOAL, MARKERS}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        if not any(c.topic == ODOM for c in connections):
            raise BagError(f'{bag}: no {ODOM} in this recording; topics: '
                           f'{sorted(reader.topics)}')
        for conn, _, raw in reader.messages(connections):
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == ODOM:
                p = msg.pose.pose.position
                lin = msg.twist.twist.linear
                obs = registry.obstacle_set()
                flight.t_s.append(stamp_s(msg.header.stamp))
                flight.position.append((p.x, p.y, p.z))
                flight.speed_m_s.append(math.sqrt(lin.x**2 + lin.y**2 + lin.z**2))  # |v| any frame
                flight.clearance_m.append(float(min_clearance(obs.rows, obs.vertices,
                                                              np.array([p.x, p.y, p.z]))))
            elif conn.topic == CMD_VEL:
                lin = msg.twist.linear
                flight.cmd_t_s.append(stamp_s(msg.header.stamp))
                flight.cmd_speed_m_s.append(math.sqrt(lin.x**2 + lin.y**2 + lin.z**2))
            elif conn.topic == ROTORS:
                by_name = dict(zip(msg.name, msg.velocity, strict=False))
                if all(n in by_name for n in names.ROTOR_NAMES):
                    flight.rotor_t_s.append(stamp_s(msg.header.stamp))
                    flight.rotor_rad_s.append([float(by_name[n]) for n in names.ROTOR_NAMES])
            elif conn.topic == OBSTACLES:
                # rosbags messages carry the same fields as rclpy's, which is all the registry
                # reads; a marker it refuses here was refused by the planner too.
                registry.apply(msg)
            elif conn.topic == GOAL:
                g = msg.pose.position
                flight.goals.append((stamp_s(msg.header.stamp), np.array([g.x, g.y, g.z])))
            elif conn.topic == MARKERS:
                rings = [np.array([(q.x, q.y) for q in m.points]) for m in msg.markers
                         if m.ns == NS_INFLUENCE and len(m.points)]
                if rings:
                    flight.rings = rings
    flight.obstacles = registry.obstacle_set()
    return flight

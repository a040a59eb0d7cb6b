"""A hostile publisher: floods every input topic of the graph with invalid messages.

For the hostile-input test (``test/test_hostile.py``) and the ``graph_hostile_on_time_pct``
benchmark. At ``rate_hz`` (200 by default) per topic it publishes, in turn, each message of a
fixed catalogue of bad inputs (:func:`catalogue`) on ``goal_pose``, ``obstacles``, ``cmd_vel``
and ``cmd_rotor_speeds``: non-finite and absurd values, wrong frames and joint names,
oversized marker arrays. Every message is one the graph must refuse: none is a valid goal,
obstacle, setpoint or rotor command, so a flight under the flood must fly as without it.

Bounded: it stops after ``duration_s`` wall seconds or ``max_messages`` messages, whichever comes
first, and only on this machine (it refuses to start unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is
``LOCALHOST``, as :func:`apf_msgs_py.launching.ros_environment` sets it). Messages are serialized
once and published as bytes, so the flood costs the publisher little.

Run it as a process on a graph's domain::

    python -m apf_experiments.graph.hostile --duration 5 --rate 200   # in the graph's environment

:func:`start_hostile` does that from a library caller, with a graph's ``env``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
import os
import subprocess
import sys

from geometry_msgs.msg import Point, PoseStamped, TwistStamped
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import names, qos
from apf_msgs_py.obstacle_markers import (
    MAX_CENTRE_DISTANCE_M,
    MAX_MARKERS_PER_ARRAY,
    MAX_OBSTACLE_SIZE_M,
    MAX_PRISM_VERTICES,
)

RATE_HZ = 200.0
"""Messages per second on each topic."""
DURATION_S = 5.0
"""Wall seconds of a flood."""
MAX_MESSAGES = 100_000
"""Most messages of one flood, every topic together (a bound whatever the rate)."""
HUGE_ARRAY_MARKERS = 2 * MAX_MARKERS_PER_ARRAY
"""Markers in the oversized array (refused whole, unread)."""
LOCAL_ONLY = 'LOCALHOST'
HOSTILE_NS = 'hostile'


def _pose(x: float, y: float, z: float, frame: str = names.WORLD_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
    msg.pose.orientation.w = 1.0
    return msg


def _marker(i: int, kind: int = Marker.SPHERE,
            centre: tuple[float, float, float] = (1.0, 1.0, 2.0), size: float = 1.0,
            frame: str = names.WORLD_FRAME) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = HOSTILE_NS, i, kind, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = centre
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = size
    return m


def _twist(vx: float, wz: float = 0.0, frame: str = names.WORLD_FRAME) -> TwistStamped:
    msg = TwistStamped()
    msg.header.frame_id = frame
    msg.twist.linear.x = vx
    msg.twist.angular.z = wz
    return msg


def _rotors(speeds: Sequence[float], joint_names: Sequence[str] = names.ROTOR_NAMES
            ) -> JointState:
    msg = JointState()
    msg.header.frame_id = names.BODY_FRAME
    msg.name = list(joint_names)
    msg.velocity = [float(w) for w in speeds]
    return msg


def catalogue() -> dict[str, list[object]]:
    """The bad messages per topic, each one the graph must refuse (see the module docstring)."""
    nan, inf = math.nan, math.inf
    far = 2.0 * MAX_CENTRE_DISTANCE_M
    huge = MarkerArray(markers=[_marker(i, centre=(far, 0.0, 0.0))
                                for i in range(HUGE_ARRAY_MARKERS)])
    prism = _marker(0, Marker.LINE_STRIP)
    prism.points = [Point(x=math.cos(k * 0.01), y=math.sin(k * 0.01), z=0.0)
                    for k in range(MAX_PRISM_VERTICES + 10)]
    tilted = _marker(1, Marker.CYLINDER)
    tilted.pose.orientation.x = tilted.pose.orientation.w = math.sqrt(0.5)
    goals = [_pose(nan, 0.0, 2.0), _pose(inf, 0.0, 2.0), _pose(1e12, 1e12, 1e12),
             _pose(1e308, 0.0, 2.0), _pose(2.0, -2.0, 2.0, frame='map'),
             _pose(2.0, -2.0, 2.0, frame=''), _pose(600.0, 0.0, 2.0),
             _pose(0.0, -600.0, 2.0), _pose(0.0, 0.0, 500.0)]
    obstacles = [
        huge,
        MarkerArray(markers=[_marker(0, centre=(nan, 0.0, 2.0))]),
        MarkerArray(markers=[_marker(1, centre=(far, 0.0, 2.0))]),
        MarkerArray(markers=[_marker(2, size=2.0 * MAX_OBSTACLE_SIZE_M)]),
        MarkerArray(markers=[_marker(3, size=inf)]),
        MarkerArray(markers=[_marker(4, size=-1.0)]),
        MarkerArray(markers=[_marker(5, kind=Marker.TEXT_VIEW_FACING)]),
        MarkerArray(markers=[_marker(6, frame='map'), _marker(7, frame='')]),
        MarkerArray(markers=[prism, tilted]),
    ]
    setpoints = [_twist(nan), _twist(inf), _twist(1e9), _twist(25.0), _twist(0.5, wz=50.0),
                 _twist(0.5, frame=names.BODY_FRAME), _twist(0.5, frame='')]
    rotors = [_rotors([-100.0] * 4), _rotors([1e9] * 4), _rotors([2500.0] * 4),
              _rotors([nan] * 4), _rotors([inf] * 4), _rotors([500.0] * 4, ['a', 'b', 'c', 'd']),
              _rotors([500.0] * 3, names.ROTOR_NAMES[:3]),
              _rotors([500.0] * 4, ['rotor_1'] * 4), _rotors([500.0] * 5,
                                                             [*names.ROTOR_NAMES, 'rotor_5'])]
    return {names.GOAL_POSE: goals, names.OBSTACLES: obstacles, names.CMD_VEL: setpoints,
            names.CMD_ROTOR_SPEEDS: rotors}


@dataclass(frozen=True)
class FloodReport:
    """What a flood sent."""

    messages: int
    per_topic: dict[str, int]


class HostilePublisher(Node):
    """Publishes :func:`catalogue` on every input topic at ``rate_hz`` for ``duration_s``.

    The user inputs (``goal_pose``, ``obstacles``) go out on one publisher of each durability,
    as a user's tools would (the planner hears both); the commands with the graph's QoS.
    """

    def __init__(self, rate_hz: float = RATE_HZ, duration_s: float = DURATION_S,
                 max_messages: int = MAX_MESSAGES, topics: Sequence[str] | None = None,
                 **node_kwargs: object) -> None:
        super().__init__('hostile_publisher', **node_kwargs)  # type: ignore[arg-type]
        if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 1000.0):
            raise ValueError(f'hostile rate_hz must lie in (0, 1000], got {rate_hz!r}')
        if not (math.isfinite(duration_s) and 0.0 < duration_s <= 600.0):
            raise ValueError(f'hostile duration_s must lie in (0, 600], got {duration_s!r}')
        types = {names.GOAL_POSE: PoseStamped, names.OBSTACLES: MarkerArray,
                 names.CMD_VEL: TwistStamped, names.CMD_ROTOR_SPEEDS: JointState}
        unknown = set(topics or ()) - set(types)
        if unknown:
            raise ValueError(f'hostile topics: unknown {sorted(unknown)}; use {list(types)}')
        types = {t: m for t, m in types.items() if topics is None or t in topics}
        profiles = {names.GOAL_POSE: (qos.USER_INPUT_VOLATILE, qos.LATCHED),
                    names.OBSTACLES: (qos.USER_INPUT_VOLATILE, qos.LATCHED),
                    names.CMD_VEL: (qos.COMMAND,), names.CMD_ROTOR_SPEEDS: (qos.COMMAND,)}
        self._payloads = {topic: [serialize_message(m) for m in msgs]
                          for topic, msgs in catalogue().items() if topic in types}
        self._flood_pubs = {topic: [self.create_publisher(types[topic], topic, p)
                                    for p in profiles[topic]] for topic in types}
        self._max_messages = max_messages
        self._ticks = max(1, round(duration_s * rate_hz))
        self._tick = 0
        self.sent: dict[str, int] = dict.fromkeys(types, 0)
        self.done = False
        self._timer = self.create_timer(1.0 / rate_hz, self._on_tick)

    @property
    def messages(self) -> int:
        """Messages sent so far, every topic together."""
        return sum(self.sent.values())

    def _on_tick(self) -> None:
        if self.done:
            return
        for topic, pubs in self._flood_pubs.items():
            payloads = self._payloads[topic]
            data = payloads[self._tick % len(payloads)]
            for pub in pubs:
                if self.messages >= self._max_messages:
                    break
                pub.publish(data)
                self.sent[topic] += 1
        self._tick += 1
        if self._tick >= self._ticks or self.messages >= self._max_messages:
            self.done = True
            self._timer.cancel()

    def report(self) -> FloodReport:
        return FloodReport(self.messages, dict(self.sent))


def check_local(env: Mapping[str, str]) -> None:
    """Refuse to flood anything but this machine (``ValueError``)."""
    found = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if found != LOCAL_ONLY:
        raise ValueError(f'the hostile publisher runs only with ROS_AUTOMATIC_DISCOVERY_RANGE='
                         f'{LOCAL_ONLY} (this machine), got {found!r}')


def flood(rate_hz: float = RATE_HZ, duration_s: float = DURATION_S,
          max_messages: int = MAX_MESSAGES, topics: Sequence[str] | None = None) -> FloodReport:
    """Run one flood in this process (rclpy initialised here) and return what it sent
    (``topics``: a subset of the input topics; None: all)."""
    check_local(os.environ)
    rclpy.init()
    node = HostilePublisher(rate_hz, duration_s, max_messages, topics)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        report = node.report()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return report


def start_hostile(env: Mapping[str, str], rate_hz: float = RATE_HZ,
                  duration_s: float = DURATION_S) -> subprocess.Popen:
    """Start a flood as a process in ``env`` (a graph's, e.g. ``Graph.env``); its one output
    line (stdout) says what it sent."""
    check_local(env)
    return subprocess.Popen(
        [sys.executable, '-m', 'apf_experiments.graph.hostile', '--rate', str(rate_hz),
         '--duration', str(duration_s)], env=dict(env), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=RATE_HZ, help='messages/s per topic')
    parser.add_argument('--duration', type=float, default=DURATION_S, help='wall seconds')
    parser.add_argument('--max-messages', type=int, default=MAX_MESSAGES)
    parser.add_argument('--topic', action='append', default=None,
                        help='flood only this input topic (repeatable; default: all four)')
    args = parser.parse_args(argv)
    try:
        report = flood(args.rate, args.duration, args.max_messages, args.topic)
    except ValueError as exc:
        print(f'hostile: error: {exc}', file=sys.stderr)
        return 2
    per_topic = ' '.join(f'{t}={n}' for t, n in report.per_topic.items())
    print(f'hostile: sent {report.messages} messages: {per_topic}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Record the graph to a rosbag2 folder in MCAP storage, the way ``ros2 bag record`` would.

The ``graph_recorder`` node writes ``BAG/metadata.yaml`` and ``BAG/BAG.mcap`` with the maintained
``rosbags`` library (rosbag2 format version 9, the one Jazzy writes), so ``ros2 bag info``,
``ros2 bag play`` and Foxglove read it. Every message goes to the bag as the CDR bytes it came in
(raw subscriptions: nothing is deserialised). The bag's time axis is simulated time: what the
graph stamps with the simulated time it describes (odometry, rotor commands, setpoints, status,
path, ``/clock`` itself) is written at that stamp, read from its bytes; anything else at the
recorder's ROS clock at receipt, which follows the simulator's ``/clock`` (``use_sim_time``) to
its period. (Receipt time alone would put the control loop's messages up to a clock period, or
the recorder's own lag, off the time they describe.)

What is recorded:

- the graph's topics (:data:`GRAPH_TOPICS`), subscribed from the start so nothing early is lost;
  ``obstacles`` and ``goal_pose``, which a user may publish by hand as well as latched, once per
  durability as the planner does (docs/design.md §2), the transient-local one getting the latched
  sample; a sample that arrives through both is written once;
- any other topic that appears on the domain (``/rosout``, another node's), found every
  ``discovery_period_s`` and subscribed with the QoS its publishers offer.

Each topic's ``offered_qos_profiles`` in the bag are those of its publishers when its first
message arrives (so ``ros2 bag play`` latches ``obstacles`` again). Subscriptions are reliable
keep-last of ``queue_depth``: a publisher never waits for the recorder (only keep-all would make
it), so a recorder that falls behind loses its own samples but cannot stall the control loop.

:func:`prepare_bag_path` is what the launcher calls before flying: a folder that cannot be written
fails there, with the reason, and an earlier recording in the way is replaced.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
import importlib
from pathlib import Path
import shutil
import sys
import tempfile

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import names, qos, serialized
from apf_msgs_py.hot_path import HotPath, spin_hot_path
from apf_msgs_py.runtime import run_node

# rosbag2 metadata version written (Jazzy's).
BAG_VERSION = 9
STORAGE = StoragePlugin.MCAP
TYPESTORE = Stores.ROS2_JAZZY
DEFAULT_QUEUE_DEPTH = 100
DEFAULT_DISCOVERY_PERIOD_S = 0.5
# Payloads remembered per doubly subscribed topic to write a sample only once.
DUPLICATE_WINDOW = 8
# What a rosbag2 folder may hold for prepare_bag_path to replace it.
BAG_FILE_SUFFIXES = ('.mcap', '.db3', '.yaml', '.zstd')

VOLATILE = (DurabilityPolicy.VOLATILE,)
BOTH = (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class GraphTopic:
    """A topic of the graph: its type, what its publishers offer, how to subscribe to it."""

    name: str
    msg_type: type
    offered: QoSProfile
    """The publishers' QoS, written to the bag if they cannot be asked."""
    durabilities: tuple[DurabilityPolicy, ...] = VOLATILE
    """One subscription per durability."""
    sim_stamped: bool = False
    """Whether the graph stamps it with the simulated time it describes (a header stamp, or
    the clock itself): the bag then stamps it so too."""


GRAPH_TOPICS = (
    GraphTopic(names.CLOCK, ClockMsg, qos.STATE, sim_stamped=True),
    GraphTopic(names.ODOM, Odometry, qos.STATE, sim_stamped=True),
    GraphTopic(names.CMD_VEL, TwistStamped, qos.COMMAND, sim_stamped=True),
    GraphTopic(names.CMD_ROTOR_SPEEDS, JointState, qos.COMMAND, sim_stamped=True),
    GraphTopic(names.PLANNER_STATUS, DiagnosticArray, qos.STATUS, sim_stamped=True),
    # Latched and sent at start (stamped t = 0), so like the other latched topics it takes the
    # clock at which the recorder heard it: a recorder that joined late would otherwise start
    # the bag before the first odometry it has.
    GraphTopic(names.SIM_STATUS, DiagnosticArray, qos.LATCHED, BOTH),
    GraphTopic(names.PATH, PathMsg, qos.STATUS, sim_stamped=True),
    GraphTopic(names.PLANNER_MARKERS, MarkerArray, qos.STATUS),
    GraphTopic(names.OBSTACLES, MarkerArray, qos.LATCHED, BOTH),
    GraphTopic(names.GOAL_POSE, PoseStamped, qos.LATCHED, BOTH),
    # The simulated LiDAR's scans (with lidar_enabled) and the planner's map (obstacles.source
    # points or both): recorded from the start like the rest when they are there.
    GraphTopic(names.POINTS, PointCloud2, qos.CLOUD_OUT, sim_stamped=True),
    GraphTopic(names.PLANNER_MAP, MarkerArray, qos.STATUS),
)
"""The topics of the graph (docs/design.md §2 and the visualisation), recorded from the start."""
OPERATION_TOPICS = (
    GraphTopic(names.MISSION, PathMsg, qos.LATCHED, BOTH),
    GraphTopic(names.ROTORS_ENABLED, Bool, qos.LATCHED, BOTH),
    GraphTopic(names.DIAGNOSTICS, DiagnosticArray, qos.STATUS),
)
"""The operations surface (a mission, the planner's rotor switch, every node's diagnostics):
recorded like any other topic once it appears on the domain, with its publishers' QoS."""


def type_name(msg_type: type) -> str:
    """``pkg/msg/Name`` of a generated rclpy message class."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def import_type(name: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``; ImportError or AttributeError if none."""
    package, kind, base = name.split('/')
    msg_type: type = getattr(importlib.import_module(f'{package}.{kind}'), base)
    return msg_type


def _qos_time(duration_ns: int) -> QosTime:
    sec, nsec = divmod(int(duration_ns), 1_000_000_000)
    return QosTime(sec, nsec)


def bag_qos(profile: QoSProfile) -> Qos:
    """A QoS profile as rosbag2 metadata holds it (infinite durations as 2^63 - 1 ns)."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_qos_time(profile.deadline.nanoseconds),
        lifespan=_qos_time(profile.lifespan.nanoseconds),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def recording_profile(durability: DurabilityPolicy, depth: int,
                      reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE) -> QoSProfile:
    """The recorder's subscription: keep-last ``depth`` (never blocks a publisher)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def prepare_bag_path(path: Path) -> str:
    """Make ``path`` ready for a new recording; return what was done (for the user), or ''.

    An earlier recording there (a folder of bag files only) or an empty folder is removed; the
    parent folder is created and must be writable.

    Raises:
        ValueError: ``path`` is a file or a folder that is not a recording, or its parent cannot
            be created or written, with the reason.
    """
    done = ''
    if path.is_symlink() or path.is_file():
        raise ValueError(f'{path} exists and is not a folder; not replacing it')
    if path.is_dir():
        entries = list(path.iterdir())
        if any(e.is_dir() or not e.name.endswith(BAG_FILE_SUFFIXES) for e in entries):
            raise ValueError(f'{path} exists and is not a rosbag2 recording (it holds other '
                             f'files); not replacing it')
        try:
            shutil.rmtree(path)
        except OSError as exc:
            raise ValueError(f'cannot replace the earlier recording {path}: {exc}') from exc
        done = f'replaced the earlier recording in {path}' if entries else ''
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # The only sure test of writability is to write.
        Path(tempfile.mkdtemp(prefix='.bag-probe-', dir=path.parent)).rmdir()
    except OSError as exc:
        raise ValueError(f'cannot write a recording under {path.parent}: {exc}') from exc
    return done


class GraphRecorder(Node):
    """Subscribes every topic of the graph raw and writes what arrives to a rosbag2 MCAP."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE)
        bag_path = str(self.declare_parameter('bag_path', '', ParameterDescriptor(
            description='rosbag2 folder to create (must not exist)', read_only=True)).value)
        self._depth = int(self.declare_parameter('queue_depth', DEFAULT_QUEUE_DEPTH,
                                                 ParameterDescriptor(
            description='messages each subscription queues before the oldest is dropped',
            integer_range=[IntegerRange(from_value=1, to_value=10_000, step=1)],
            read_only=True)).value)
        discovery_s = float(self.declare_parameter(
            'discovery_period_s', DEFAULT_DISCOVERY_PERIOD_S, ParameterDescriptor(
                description='wall seconds between looks for new topics; 0: graph topics only',
                read_only=True)).value)
        if not bag_path:
            raise ValueError('parameter bag_path is required (the rosbag2 folder to write)')
        if not 0.0 <= discovery_s <= 60.0:
            raise ValueError(f'discovery_period_s must lie in [0, 60], got {discovery_s}')

        self._typestore = get_typestore(TYPESTORE)
        self._writer: Writer | None = Writer(bag_path, version=BAG_VERSION,
                                             storage_plugin=STORAGE)
        self._writer.open()
        self._path = bag_path
        self._connections: dict[str, Connection] = {}
        self._recent: dict[str, deque[bytes]] = {}
        self._subscribed: set[str] = set()
        self._skipped: set[str] = set()
        self._offered_fallback: dict[str, QoSProfile] = {}
        # Raw subscriptions on a loop of their own (apf_msgs_py.hot_path): in lockstep the graph
        # sends a few thousand messages a wall second, more than rclpy's executors let one node
        # take; discovery runs on the same loop, every discovery_s of the steady clock.
        self.hot_path = HotPath(self, period_s=discovery_s or None,
                                on_period=self._discover if discovery_s > 0.0 else None)
        for topic in GRAPH_TOPICS:
            self._subscribe(self.resolve_topic_name(topic.name), topic.msg_type,
                            [recording_profile(d, self._depth) for d in topic.durabilities],
                            topic.offered, topic.sim_stamped)
        self.get_logger().info(f'recording to {bag_path} ({len(self._subscribed)} topics, '
                               f'more as they appear)')

    # --- subscriptions -----------------------------------------------------------------------

    def _subscribe(self, topic: str, msg_type: type, profiles: list[QoSProfile],
                   offered: QoSProfile | None, sim_stamped: bool = False) -> None:
        tname = type_name(msg_type)
        if tname not in self._typestore.fielddefs:
            self._skip(topic, f'type {tname} is not in the {TYPESTORE.name} typestore')
            return
        if offered is not None:
            self._offered_fallback[topic] = offered
        if len(profiles) > 1:
            self._recent[topic] = deque(maxlen=DUPLICATE_WINDOW)
        callback = self._callback(topic, tname, sim_stamped)
        for profile in profiles:
            self.hot_path.subscribe(msg_type, topic, callback, profile, raw=True)
        self._subscribed.add(topic)

    def _callback(self, topic: str, tname: str, sim_stamped: bool) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            self._write(topic, tname, data, serialized.stamp_ns(data) if sim_stamped else None)
        return on_message

    def _skip(self, topic: str, reason: str) -> None:
        if topic not in self._skipped:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {reason}')

    def _discover(self) -> None:
        """Subscribe the topics that appeared since the last look, with their publishers' QoS."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscribed or topic in self._skipped:
                continue
            if any(part.startswith('_') for part in topic.split('/')):
                continue  # hidden (actions, ...), as ros2 bag record -a leaves them
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # subscribers only so far: nothing to record yet
            if len(types) != 1:
                self._skip(topic, f'it has more than one type {types}')
                continue
            try:
                msg_type = import_type(types[0])
            except (ImportError, AttributeError, ValueError) as exc:
                self._skip(topic, f'type {types[0]} cannot be imported ({exc})')
                continue
            offered = [p.qos_profile for p in publishers]
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
            profile = recording_profile(
                DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
                self._depth,
                ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
            self._subscribe(topic, msg_type, [profile], None)
            if topic in self._subscribed:
                self.get_logger().info(f'recording {topic} ({types[0]}) too')

    # --- writing -----------------------------------------------------------------------------

    def _connection(self, topic: str, tname: str) -> Connection:
        assert self._writer is not None
        offered = [bag_qos(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
        if not offered and topic in self._offered_fallback:
            offered = [bag_qos(self._offered_fallback[topic])]
        conn = self._writer.add_connection(topic, tname, typestore=self._typestore,
                                           offered_qos_profiles=offered)
        self._connections[topic] = conn
        return conn

    def _write(self, topic: str, tname: str, data: bytes, t_ns: int | None) -> None:
        """Write one message at ``t_ns`` (None: the recorder's clock now)."""
        if self._writer is None:
            return
        recent = self._recent.get(topic)
        if recent is not None:
            if data in recent:
                return  # the same sample through the other durability's subscription
            recent.append(data)
        if t_ns is None:
            t_ns = self.get_clock().now().nanoseconds
        try:
            conn = self._connections.get(topic) or self._connection(topic, tname)
            self._writer.write(conn, t_ns, data)
        except OSError as exc:
            self.get_logger().error(f'recording stopped, cannot write {self._path}: {exc}')
            self._close()

    def _close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is None:
            return
        writer.close()
        counts = {c.topic: writer.counts[c.id] for c in writer.connections}
        # To stderr: by now the context that carries /rosout may be shut down.
        print(f'[{names.RECORDER_NODE}] wrote {self._path}: {sum(counts.values())} messages on '
              f'{len(counts)} topics', file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        """Close the bag (MCAP summary and metadata.yaml) before going. :func:`main` ignores
        further signals by now, so a second Ctrl-C cannot cut the closing short."""
        try:
            self._close()
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``graph_recorder``: :func:`apf_msgs_py.runtime.run_node` with the
    recorder's loop; the bag is closed on a normal end, Ctrl-C (SIGINT) and SIGTERM alike."""
    run_node(GraphRecorder, args, spin=spin_hot_path)


if __name__ == '__main__':
    main()

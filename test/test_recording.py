"""Recording a flight: ``launch.py --record`` over real DDS (a LiDAR flight: ``--perception
lidar``, so ``points`` and ``planner_map`` are in the bag), read back with the rosbags reader,
then plotted; the recorder's bad-input checks; and what a frozen recorder does to the loop.

Each graph runs on its own ROS_DOMAIN_ID (the harness's scheme) in lockstep, so the bag's time is
simulated time and a topic's count over it follows its rate. Waits are on what the launcher
prints or what the probe hears, never fixed sleeps.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import queue
import re
import signal
import subprocess
import sys
import threading
import time

from ament_index_python.packages import get_package_share_directory
from graph_harness import GraphHarness, lease_domain
from launch_script import refused_launch
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import Marker
import yaml

from apf_msgs_py import names, qos
from apf_msgs_py.recorder import (
    GRAPH_TOPICS,
    bag_qos,
    import_type,
    prepare_bag_path,
    type_name,
)
from apf_planner.viz import NS_GOAL, NS_INFLUENCE, VizParams

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'scripts' / 'launch.py'
PLOT_BAG = ROOT / 'scripts' / 'plot_bag.py'
# 2 m from the demo start (0, 8, 2), clear of the obstacles' influence: reached (and held for
# 1 s) in about 5 simulated s.
SHORT_GOAL = (0.0, 6.0, 2.0)
GOAL_TOL_M = 0.1
LAUNCH_WALL_S = 120.0
ODOM_HZ = 250.0
PLAN_HZ = 50.0
# The simulator's /clock: every round(odom / clock_rate_hz)-th odometry step, from its installed
# defaults (125 Hz: every second odometry).
_SIM = yaml.safe_load((Path(get_package_share_directory('quad_sim')) / 'config' /
                       'quad_sim.yaml').read_text())['quad_sim']['ros__parameters']
CLOCK_HZ = ODOM_HZ / max(1, round(ODOM_HZ / float(_SIM['clock_rate_hz'])))
VIZ = VizParams()
# Odometry and rotor commands come one per simulated step in lockstep, /clock one every few. A
# publisher keeps 10 samples (qos.STATE) for a late reader, so a recorder that the machine starves
# for longer than 10 steps while the loop runs loses the rest: seen once, 1.9 % of odometry, with
# the 2 cores loaded 2-3 times over. Double or missing recording is off by far more.
LOCKSTEP_COUNT_TOL = 0.05
# The planner is not in the lockstep: on a loaded machine it may skip planning instants, never
# add any. Its topics must hold at least this share of their nominal count.
PLANNER_MIN_SHARE = 0.5
STAMP_EPS_S = 1e-6
# Sim time starts at 0; a wall-clock stamp would be decades past the epoch.
SIM_TIME_LIMIT_NS = 3600 * 10**9
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
MIN_PNG_BYTES = 10_000
FROZEN_S = 3.0
# Simulated time the loop runs, recorder listening, before the launcher is stopped.
MIN_RECORDED_S = 0.5
PROGRESS = re.compile(r't=\s*([\d.]+) s')
# points and planner_map have publishers only on a LiDAR flight (launch.py --perception lidar):
# the recorded flight is one, so every graph topic is in its bag.
EXPECTED_TOPICS = {f'/{t.name.lstrip("/")}': type_name(t.msg_type) for t in GRAPH_TOPICS}
SCAN_HZ = 10.0  # the simulator's LiDAR (lidar.rate_hz)
MAP_HZ = 1.0  # the planner's planner_map (obstacles.map_rate_hz)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass
class Recording:
    bag: Path
    out: Path
    stdout: str


@contextlib.contextmanager
def leased_domain() -> Iterator[int]:
    """A ROS domain of its own for one launcher run (the harness's leases)."""
    lease = lease_domain()
    try:
        yield lease.domain_id
    finally:
        lease.release()


def launch_cmd(domain_id: int, *flags: str) -> list[str]:
    return [sys.executable, str(LAUNCH), '--domain-id', str(domain_id), *flags]


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Recording:
    """One short demo flight on the LiDAR (the planner on points alone), recorded."""
    out = tmp_path_factory.mktemp('recorded')
    bag = out / 'bag'
    with leased_domain() as domain_id:
        proc = subprocess.run(
            launch_cmd(domain_id, '--goal', *(str(v) for v in SHORT_GOAL), '--fast',
                       '--exit-on-reached', '--timeout', str(LAUNCH_WALL_S - 30), '--out',
                       str(out), '--record', str(bag), '--perception', 'lidar'),
            capture_output=True, text=True, timeout=LAUNCH_WALL_S)
    assert proc.returncode == 0, \
        f'launch failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}'
    return Recording(bag, out, proc.stdout)


def _planner_state(msg) -> str:  # noqa: ANN001
    return next(kv.value for kv in msg.status[0].values if kv.key == 'state')


def stamps_s(reader: Reader, topic: str, skip_state: str | None = None) -> np.ndarray:
    """Header (or /clock) stamps of every message on ``topic``, in recording order, s
    (``planner_status``: without those whose state is ``skip_state``)."""
    out = []
    for conn, _, raw in reader.messages([c for c in reader.connections if c.topic == topic]):
        msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
        if skip_state is not None and _planner_state(msg) == skip_state:
            continue
        if topic == names.CLOCK:
            stamp = msg.clock
        elif hasattr(msg, 'markers'):
            stamp = msg.markers[0].header.stamp     # MarkerArray: its DELETEALL's stamp
        else:
            stamp = msg.header.stamp
        out.append(stamp.sec + 1e-9 * stamp.nanosec)
    return np.asarray(out)


def last_message(reader: Reader, topic: str):  # noqa: ANN201
    conns = [c for c in reader.connections if c.topic == topic]
    *_, (conn, _, raw) = reader.messages(conns)
    return TYPESTORE.deserialize_cdr(raw, conn.msgtype)


# --- the recorded flight ---------------------------------------------------------------------

def test_bag_folder_and_metadata(recorded):
    meta_path = recorded.bag / 'metadata.yaml'
    info = yaml.safe_load(meta_path.read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    (mcap,) = info['relative_file_paths']
    assert mcap.endswith('.mcap') and (recorded.bag / mcap).stat().st_size > 0
    assert [p.name for p in recorded.bag.iterdir() if p.suffix == '.mcap'] == [mcap]
    per_topic = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert info['message_count'] == sum(t['message_count'] for t in per_topic.values())
    for topic, tname in EXPECTED_TOPICS.items():
        assert per_topic[topic]['topic_metadata']['type'] == tname
        assert per_topic[topic]['topic_metadata']['serialization_format'] == 'cdr'
        assert per_topic[topic]['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    with Reader(recorded.bag) as reader:
        assert reader.message_count == info['message_count']
    assert f'recording {recorded.bag} written' in recorded.stdout


def test_expected_topics_types_and_messages_read_back(recorded):
    with Reader(recorded.bag) as reader:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        for topic, tname in EXPECTED_TOPICS.items():
            assert topics.get(topic) == tname, f'{topic}: {topics.get(topic)} != {tname}'
        # Everything else the recorder found on the domain (rosout, parameter events).
        assert '/rosout' in topics
        for conn, _, raw in reader.messages():
            TYPESTORE.deserialize_cdr(raw, conn.msgtype)   # every message is whole CDR
        assert reader.start_time < SIM_TIME_LIMIT_NS, 'the bag is not stamped in sim time'
        obstacles = next(c for c in reader.connections if c.topic == '/obstacles')
        assert {q.durability.name for q in obstacles.ext.offered_qos_profiles} == \
            {'TRANSIENT_LOCAL'}, 'obstacles must replay latched'


def test_counts_follow_the_rates(recorded):
    with Reader(recorded.bag) as reader:
        odom = stamps_s(reader, '/odom')
        span = float(odom.max() - odom.min())
        assert span > 2.0
        assert abs(reader.duration * 1e-9 - span) < 0.1, 'bag time is not odometry time'
        for topic, rate_hz in (('/odom', ODOM_HZ), ('/clock', CLOCK_HZ),
                               ('/cmd_rotor_speeds', ODOM_HZ)):
            expected = span * rate_hz + 1
            distinct = len(np.unique(stamps_s(reader, topic)))
            assert abs(distinct - expected) <= LOCKSTEP_COUNT_TOL * expected + 1, \
                f'{topic}: {distinct} distinct stamps over {span:.3f} s at {rate_hz:g} Hz'
        # The planner's status restarts its schedule when the goal arrives: one extra message.
        for topic, rate_hz, extra in (('/cmd_vel', PLAN_HZ, 0), ('/planner_status', PLAN_HZ, 1),
                                      ('/planner_markers', VIZ.rate_hz, 0),
                                      ('/path', VIZ.path_rate_hz, 0)):
            # The simulator stops first; if that takes longer than the planner's odometry
            # watchdog (0.5 s wall, as it can on the LiDAR), the planner says STALE once, with
            # the last odometry's stamp: no planning instant.
            stamps = stamps_s(reader, topic,
                              skip_state='STALE' if topic == '/planner_status' else None)
            active = float(stamps.max() - stamps.min())
            nominal = active * rate_hz + 1
            assert PLANNER_MIN_SHARE * nominal <= len(stamps) <= nominal + extra + STAMP_EPS_S, \
                f'{topic}: {len(stamps)} messages over {active:.2f} s at {rate_hz} Hz'
            if not extra:
                assert np.all(np.diff(stamps) >= 1.0 / rate_hz - STAMP_EPS_S), f'{topic} too fast'
        assert reader.topics['/obstacles'].msgcount >= 1
        assert reader.topics['/goal_pose'].msgcount == 1
        # One scan every 0.1 simulated s (the simulator is in the lockstep); the planner's map
        # at 1 Hz of its planning instants (it may skip some, never add any).
        # A cloud is 240 kB, the recorder's queue two deep (qos.CLOUD_OUT): a starved recorder
        # may lose some, never record one twice.
        scans = stamps_s(reader, '/points')
        nominal = span * SCAN_HZ + 1
        assert PLANNER_MIN_SHARE * nominal <= len(np.unique(scans)) == len(scans) \
            <= nominal + 1, f'/points: {len(scans)} scans over {span:.3f} s'
        maps = stamps_s(reader, '/planner_map')
        assert 1 <= len(maps) <= span * MAP_HZ + 2, f'/planner_map: {len(maps)} messages'


def test_recorded_content(recorded):
    with Reader(recorded.bag) as reader:
        goal = last_message(reader, '/goal_pose').pose.position
        np.testing.assert_allclose([goal.x, goal.y, goal.z], SHORT_GOAL)
        odom = last_message(reader, '/odom').pose.pose.position
        assert np.linalg.norm(np.array([odom.x, odom.y, odom.z]) - SHORT_GOAL) < GOAL_TOL_M
        obstacles = last_message(reader, '/obstacles')
        assert [m.type for m in obstacles.markers[1:]] == [Marker.CYLINDER] * 2   # demo's poles
        path = last_message(reader, '/path')
        assert path.header.frame_id == names.WORLD_FRAME
        assert 2 <= len(path.poses) <= VIZ.path_max_poses
        markers = last_message(reader, '/planner_markers')
        assert {m.header.frame_id for m in markers.markers} == {names.WORLD_FRAME}
        assert {NS_GOAL, NS_INFLUENCE} <= {m.ns for m in markers.markers}
        # The LiDAR's scans in the body frame, x y z float32, and the map the planner built
        # from them: occupied cells (the demo's poles) in odom.
        cloud = last_message(reader, '/points')
        assert cloud.header.frame_id == names.BODY_FRAME
        assert [(f.name, f.offset) for f in cloud.fields] == [('x', 0), ('y', 4), ('z', 8)]
        assert cloud.point_step == 12 and cloud.width * cloud.height > 1000
        (cells,) = last_message(reader, '/planner_map').markers
        assert cells.header.frame_id == names.WORLD_FRAME and cells.type == Marker.CUBE_LIST
        assert len(cells.points) > 0


def test_plot_bag_makes_its_pngs(recorded, tmp_path):
    out = tmp_path / 'plots'
    proc = subprocess.run([sys.executable, str(PLOT_BAG), str(recorded.bag), '--out', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in ('trajectory.png', 'speed.png', 'clearance.png', 'rotor_speeds.png'):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > MIN_PNG_BYTES, name


def test_plot_bag_refuses_a_folder_without_metadata(tmp_path):
    proc = subprocess.run([sys.executable, str(PLOT_BAG), str(tmp_path)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode != 0 and 'no metadata.yaml' in proc.stderr


# --- stopping ----------------------------------------------------------------------------------

def _lines(proc: subprocess.Popen) -> queue.Queue:
    lines: queue.Queue = queue.Queue()

    def pump() -> None:
        for line in proc.stdout:
            lines.put(line)
    threading.Thread(target=pump, daemon=True).start()
    return lines


def wait_line(lines: queue.Queue, text: str | re.Pattern, timeout_s: float) -> str:
    """Read the launcher's output until a line holds ``text`` (or matches it)."""
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.1)
        except queue.Empty:
            continue
        seen.append(line)
        if (text.search(line) if isinstance(text, re.Pattern) else text in line):
            return line
    raise AssertionError(f'no {text!r} within {timeout_s:g} s; got:\n{"".join(seen)}')


def wait_sim_time(lines: queue.Queue, t_s: float, timeout_s: float) -> None:
    """Read the launcher's progress lines until simulated time reaches ``t_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        line = wait_line(lines, PROGRESS, max(0.1, deadline - time.monotonic()))
        if float(PROGRESS.search(line).group(1)) >= t_s:
            return


def drain(lines: queue.Queue) -> str:
    """What the launcher printed since the last read (its end, once it has exited)."""
    out = []
    with contextlib.suppress(queue.Empty):
        while True:
            out.append(lines.get(timeout=1.0))
    return ''.join(out)[-3000:]


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_bag_closes_when_the_launcher_is_stopped(tmp_path, sig):
    bag = tmp_path / 'bag'
    with leased_domain() as domain_id:
        proc = subprocess.Popen(launch_cmd(domain_id, '--fast', '--record', str(bag), '--out',
                                           str(tmp_path)),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            lines = _lines(proc)
            wait_line(lines, 'waiting for goals', 60.0)   # connected, the recorder listening
            wait_sim_time(lines, MIN_RECORDED_S, 60.0)
            proc.send_signal(sig)
            code = proc.wait(timeout=30)
            assert code == 0, f'launcher exited {code}:\n{drain(lines)}'
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] > 0
    with Reader(bag) as reader:
        assert reader.topics['/odom'].msgcount > 0


# --- bad input -------------------------------------------------------------------------------

def test_record_into_an_unwritable_place_fails_before_flying(tmp_path, monkeypatch):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    with leased_domain() as domain_id:
        code, stderr = refused_launch(monkeypatch, '--domain-id', str(domain_id), '--goal', '0',
                                      '6', '2', '--fast', '--record', str(blocker / 'bag'),
                                      '--out', str(tmp_path / 'out'))
    assert code == 2
    assert f'--record {blocker / "bag"}: cannot write a recording under {blocker}' in stderr
    assert not (tmp_path / 'out' / 'logs').exists(), 'the graph was started'


def test_prepare_bag_path(tmp_path):
    fresh = tmp_path / 'new' / 'bag'
    assert prepare_bag_path(fresh) == '' and fresh.parent.is_dir() and not fresh.exists()
    old = tmp_path / 'old'
    old.mkdir()
    (old / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (old / 'old.mcap').write_bytes(b'\x89MCAP0\r\n')
    assert prepare_bag_path(old) == f'replaced the earlier recording in {old}'
    assert not old.exists()
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert prepare_bag_path(empty) == '' and not empty.exists()
    other = tmp_path / 'other'
    other.mkdir()
    (other / 'notes.txt').write_text('mine')
    with pytest.raises(ValueError, match='not a rosbag2 recording'):
        prepare_bag_path(other)
    assert (other / 'notes.txt').exists()
    with pytest.raises(ValueError, match='not a folder'):
        prepare_bag_path(other / 'notes.txt')


def test_bag_qos_and_type_names():
    latched = bag_qos(qos.LATCHED)
    assert (latched.history, latched.depth, latched.reliability, latched.durability) == \
        (QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    infinite = QoSProfile(depth=1, deadline=Duration(nanoseconds=2**63 - 1),
                          lifespan=Duration(seconds=10))
    q = bag_qos(infinite)
    assert q.deadline == QosTime(9_223_372_036, 854_775_807)   # as rosbag2 writes infinity
    assert q.lifespan == QosTime(10, 0)
    assert type_name(Odometry) == 'nav_msgs/msg/Odometry'
    assert import_type('nav_msgs/msg/Odometry') is Odometry
    with pytest.raises(ImportError):
        import_type('no_such_pkg/msg/Thing')


# --- the recorder and the loop ---------------------------------------------------------------

def test_frozen_recorder_does_not_stall_the_loop_and_viz_off_publishes_nothing(tmp_path):
    """A recorder stopped dead (SIGSTOP) for FROZEN_S simulated seconds: the loop goes on, and
    the bag still closes afterwards. The same run has viz.enabled false: no path and no planner
    markers reach the bag."""
    bag = tmp_path / 'bag'
    h = GraphHarness(tmp_path / 'logs', planner={'viz.enabled': False}, record_dir=bag)
    try:
        h.start()
        h.probe.send_goal(np.array(SHORT_GOAL))
        h.wait_sim_time(h.probe.t_s + 0.5)
        # The recorder has matched the planner's status before it is frozen (the probe is the
        # other subscriber); a frozen process does no discovery.
        h.wait_for(lambda: h.probe.count_subscribers(names.PLANNER_STATUS) >= 2, 20.0,
                   'the recorder to subscribe to the planner status')
        recorder = h.graph.nodes[names.RECORDER_NODE].process
        assert recorder is not None
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            t0 = h.probe.t_s
            h.wait_sim_time(t0 + FROZEN_S, timeout_s=60.0)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        # Let it drain what queued while it was frozen before the graph stops.
        h.wait_sim_time(h.probe.t_s + 0.5, timeout_s=60.0)
    finally:
        h.close()
    with Reader(bag) as reader:
        assert reader.topics['/odom'].msgcount > 0
        assert '/path' not in reader.topics and '/planner_markers' not in reader.topics
        assert '/planner_status' in reader.topics

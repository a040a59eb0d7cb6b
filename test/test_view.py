"""The live view over real DDS and a real WebSocket: a client speaks Foxglove's protocol to the
view of a running graph and checks what it serves against the scenario, the odometry and the
simulator's scans; the MCAP the view writes is read back; faulty clients and a killed view leave
the flight as it was (the in-process runner's flight, as test_graph.py checks it).

One lockstep flight (:func:`shared`) carries most checks: a good client, one that never reads,
ones that send garbage and one that connects and disconnects at random all share it. The view
killed mid-flight and the multi-vehicle view fly through the launcher.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import threading

from foxglove_client import FoxgloveClient, Message, protobuf_decoder, time_ns, view_port
from graph_harness import GraphHarness, lease_domain
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from apf_experiments.sim.runner import FlightSetup, fly
from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.progress import FlightState
from apf_msgs_py.core.rates import DEFAULT_RATES
from apf_planner.core.fields import Method
from apf_view.core import scene as sc
from apf_view.core.params import ViewParams
from quad_sim.core.scenario import builtin_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'scripts' / 'launch.py'
WORLD = """
name: view_shapes
description: one obstacle of each shape beside a straight flight (live view test)
altitude_m: 2.0
method: new
time_limit_s: 40
obstacles:
  - {type: cylinder, center: [4.0, 2.6], radius: 0.5}
  - {type: sphere, center: [6.0, -2.6, 2.0], radius: 0.6}
  - {type: box, center: [3.0, -2.6, 1.0], size: [1.0, 1.5, 2.0], yaw: 0.5}
  - {type: prism, vertices: [[7, 2.2], [8.5, 2.2], [8.5, 3.2], [7.8, 2.7], [7, 3.2]],
     z_min: 0.0, z_max: 3.0}
  - {type: sphere, center: [2.0, -9.0, 2.0], radius: 0.4, velocity: [0.3, 0.0, 0.0]}
tests:
  - {id: 1, start: [0, 0], goal: [10, 0]}
"""
GOAL = np.array([10.0, 0.0, 2.0])
BUDGET_S = 30.0
WALL_S = 240.0
CONTROL_PERIOD_S = 1.0 / DEFAULT_RATES.control_rate_hz
# Agreement with the in-process runner (test_graph.py's bounds).
PATH_TOL_M = 0.005
CLEARANCE_TOL_M = 0.001
FINAL_TOL_M = 0.1
CHANNELS = ('/world', '/vehicle', '/scan', '/tf', '/telemetry', '/local_map')
PROGRESS = re.compile(r't=\s*([\d.]+) s')
"""The launcher's progress line (its simulated time)."""
SUBSCRIBED = ('/world', '/vehicle', '/scan', '/tf', '/telemetry')


def in_process(scenario, start, goal, method='new'):
    return fly(np.asarray(start), np.asarray(goal), scenario.obstacles,
               FlightSetup(method=Method.parse(method), time_limit_s=BUDGET_S))


def assert_same_flight(ref, path_length_m, min_clearance_m, final_position):
    assert abs(path_length_m - ref.path_length_m) < PATH_TOL_M, (path_length_m, ref)
    assert abs(min_clearance_m - ref.min_clearance_m) < CLEARANCE_TOL_M, (min_clearance_m, ref)
    assert np.linalg.norm(np.asarray(final_position) - ref.final_position) < FINAL_TOL_M


# --- the clients ---------------------------------------------------------------------------------

class Collector(threading.Thread):
    """A good client's reads on a thread of its own, until told to stop."""

    def __init__(self, client: FoxgloveClient) -> None:
        super().__init__(daemon=True)
        self.client = client
        self.messages: list[Message] = []
        self.stop = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                msg = self.client._receive(0.2)
                if msg is not None:
                    self.messages.append(msg)
        except BaseException as exc:  # noqa: BLE001 (reported by the test)
            self.error = exc

    def of(self, topic: str) -> list[Message]:
        return [m for m in self.messages if m.topic == topic]


class RandomClients(threading.Thread):
    """Clients that connect, subscribe to a random few channels, read a random few frames and go,
    some without a closing handshake, until told to stop (seeded)."""

    def __init__(self, port: int, seed: int = 25) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.rng = np.random.default_rng(seed)
        self.stop = threading.Event()
        self.sessions = 0

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                c = FoxgloveClient.open(self.port, timeout_s=5.0, want=CHANNELS[:1])
                picks = [t for t in c.channels if self.rng.random() < 0.5]
                if picks:
                    c.subscribe(picks)
                for _ in range(int(self.rng.integers(0, 20))):
                    c._receive(0.05)
                if self.rng.random() < 0.5:
                    c.ws.socket.close()  # gone without a word
                else:
                    c.close()
                self.sessions += 1
            except (OSError, TimeoutError, AssertionError, Exception):  # noqa: BLE001
                continue


def garbage(port: int) -> None:
    """Bytes that are no WebSocket handshake, then a WebSocket client that sends garbage."""
    with socket.create_connection(('127.0.0.1', port), timeout=5.0) as s:
        s.sendall(bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8)))
        s.sendall(b'GET / HTTP/1.1\r\nHost: x\r\n\r\n' * 3)
    c = FoxgloveClient.open(port, timeout_s=5.0, want=CHANNELS[:1])
    try:
        for text in ('{not json', '{"op": "subscribe", "subscriptions": [{"id": 1, '
                     '"channelId": 99999}]}', '{"op": "no such op"}', '[1, 2, 3]',
                     json.dumps({'op': 'subscribe', 'subscriptions': 'x' * 100_000})):
            c.ws.send(text)
        c.ws.send(b'\x07' + bytes(range(256)) * 64)
        c.ws.send(b'\x01\x00')
        c._receive(1.0)
    except Exception:  # noqa: BLE001 (the server may close on it: that is its right)
        pass
    finally:
        try:
            c.close()
        except Exception:  # noqa: BLE001
            pass


# --- the shared flight ---------------------------------------------------------------------------

@dataclass
class Shared:
    scenario: object
    probe_trajectory: np.ndarray
    probe_scans: dict[int, int]
    path_length_m: float
    min_clearance_m: float
    final_position: np.ndarray
    state: FlightState
    server_info: dict
    channels: dict
    subprotocol: str
    good: Collector
    times_ns: list[int]
    view_alive: bool
    random_sessions: int
    mcap: Path
    view_log: str
    extra: dict = field(default_factory=dict)


@pytest.fixture(scope='module')
def shared(tmp_path_factory) -> Shared:
    tmp = tmp_path_factory.mktemp('view')
    world = tmp / 'view_shapes.yaml'
    world.write_text(WORLD)
    mcap = tmp / 'view.mcap'
    h = GraphHarness(tmp / 'graph', sim={'scenario': str(world), 'lidar_enabled': True},
                     view={'port': 0, 'mcap_path': str(mcap)})
    scans: dict[int, int] = {}

    def on_scan(data: bytes) -> None:
        msg = deserialize_message(data, PointCloud2)
        scans[serialized.stamp_ns(data)] = int(msg.width) * int(msg.height)

    h.probe.hot_path.subscribe(PointCloud2, names.POINTS, on_scan, qos.CLOUD_IN, raw=True)
    threads: list[threading.Thread] = []
    try:
        h.start()
        h.wait_for(lambda: view_port(h.log(names.VIEW_NODE)) is not None, 60.0, 'the view')
        port = view_port(h.log(names.VIEW_NODE))
        good_client = FoxgloveClient.open(port, want=CHANNELS)
        good_client.subscribe(list(SUBSCRIBED))
        good = Collector(good_client)
        good.start()
        # One that subscribes to everything and never reads (its socket's buffers fill).
        from websockets.sync.client import connect
        stalled = connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                          max_queue=1, ping_interval=None, max_size=None, legacy=True)
        stalled.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': k + 1, 'channelId': c['id']}
            for k, c in enumerate(good_client.channels.values())]}))
        randoms = RandomClients(port)
        randoms.start()
        threads = [good, randoms]
        garbage(port)
        h.probe.send_goal(GOAL)
        t0 = h.probe.t_s
        h.wait_for(lambda: h.probe.state is FlightState.REACHED or h.probe.t_s - t0 > BUDGET_S,
                   WALL_S, 'the goal')
        garbage(port)
        # Wait until the good client has seen the view's last scene of the flight.
        t_end = h.probe.t_s
        h.wait_for(lambda: any(time_ns(e.timestamp) >= (t_end - 0.2) * 1e9
                               for m in good.of('/vehicle') for e in m.data.entities) and
                   any(m.data['state'] == 'REACHED' for m in good.of('/telemetry')),
                   30.0, 'the last scenes and the planner\'s REACHED')
        view_alive = names.VIEW_NODE not in h.graph.dead()
        randoms.stop.set()
        good.stop.set()
        for t in threads:
            t.join(timeout=10.0)
        stalled.socket.close()
        result = Shared(
            load_scenario(world), h.probe.trajectory(), dict(scans), h.probe.path_length_m,
            h.probe.min_clearance_m, h.probe.position.copy(), h.probe.state,
            good_client.server_info, good_client.channels, good_client.ws.subprotocol, good,
            list(good_client.times_ns), view_alive, randoms.sessions, mcap, '')
        good_client.close()
    finally:
        for t in threads:
            t.stop.set()
        h.close()
    result.view_log = h.log(names.VIEW_NODE)
    return result


def test_the_flight_with_faulty_clients_is_the_in_process_flight(shared):
    assert shared.state is FlightState.REACHED
    ref = in_process(shared.scenario, shared.scenario.tests[0].start, GOAL)
    assert_same_flight(ref, shared.path_length_m, shared.min_clearance_m, shared.final_position)
    assert shared.view_alive, shared.view_log
    assert shared.random_sessions > 0
    assert shared.good.error is None, repr(shared.good.error)


def test_handshake_and_advertised_channels(shared):
    assert shared.subprotocol == 'foxglove.sdk.v1'
    assert shared.server_info['op'] == 'serverInfo'
    assert 'time' in shared.server_info['capabilities']
    schemas = {t: c['schemaName'] for t, c in shared.channels.items()}
    assert schemas == {'/world': 'foxglove.SceneUpdate', '/vehicle': 'foxglove.SceneUpdate',
                       '/scan': 'foxglove.PointCloud', '/local_map': 'foxglove.PointCloud',
                       '/tf': 'foxglove.FrameTransforms', '/telemetry': 'apf_view.Telemetry'}


def test_world_holds_the_scenario_s_obstacles_with_their_shapes(shared):
    worlds = shared.good.of('/world')
    assert worlds, 'no world'
    update = worlds[-1].data
    assert [d.type for d in update.deletions] == [1]  # ALL: the world is replaced whole
    entities = {e.id: e for e in update.entities}
    obstacles = shared.scenario.obstacles
    assert sorted(entities) == sorted(['ground'] + [f'obstacle/{i}'
                                                    for i in range(len(obstacles))])
    ceiling = ViewParams().ceiling_m
    for i, row in enumerate(obstacles.rows):
        e = entities[f'obstacle/{i}']
        kind = int(row[geo.COL_KIND])
        if kind == geo.KIND_CYLINDER:
            (c,) = e.cylinders
            assert (c.pose.position.x, c.pose.position.y) == (row[geo.COL_CX], row[geo.COL_CY])
            assert c.size.x == c.size.y == 2 * row[geo.COL_RADIUS]
            assert c.size.z == pytest.approx(ceiling)  # unbounded: ground to ceiling
        elif kind == geo.KIND_SPHERE:
            (s,) = e.spheres
            # A moving one where its velocity has taken it by the entity's time.
            centre = row[geo.COL_CX:geo.COL_CZ + 1] + \
                row[geo.COL_VX:geo.COL_VZ + 1] * time_ns(e.timestamp) * 1e-9
            assert [s.pose.position.x, s.pose.position.y, s.pose.position.z] == \
                pytest.approx(centre.tolist(), abs=1e-9)
            assert s.size.x == s.size.y == s.size.z == 2 * row[geo.COL_RADIUS]
        elif kind == geo.KIND_BOX:
            (b,) = e.cubes
            assert [b.size.x, b.size.y, b.size.z] == pytest.approx(
                (2 * row[geo.COL_HX:geo.COL_HZ + 1]).tolist())
            q = (b.pose.orientation.x, b.pose.orientation.y, b.pose.orientation.z,
                 b.pose.orientation.w)
            heading = sc.rotate(q, np.array([1.0, 0.0, 0.0]))
            assert np.arctan2(heading[1], heading[0]) == pytest.approx(row[geo.COL_YAW])
        else:
            (t,) = e.triangles
            start, count = int(row[geo.COL_VSTART]), int(row[geo.COL_VCOUNT])
            polygon = obstacles.vertices[start:start + count]
            pts = np.array([(p.x, p.y, p.z) for p in t.points])
            assert len(pts) == 3 * (2 * count + 2 * (count - 2))
            assert {tuple(p) for p in pts[:, :2]} == {tuple(p) for p in polygon}
            assert sorted(set(pts[:, 2])) == [row[geo.COL_ZMIN], row[geo.COL_ZMAX]]


def flown(trajectory: np.ndarray, t_ns: int) -> bool:
    """Whether the probe's trajectory covers ``t_ns`` (the view goes on after it was taken)."""
    return trajectory[0, 0] <= t_ns * 1e-9 <= trajectory[-1, 0]


def test_moving_obstacles_move_in_the_world(shared):
    moving = [i for i, row in enumerate(shared.scenario.obstacles.rows)
              if np.any(row[geo.COL_VX:geo.COL_VZ + 1] != 0.0)]
    assert moving
    xs = {}
    for m in shared.good.of('/world'):
        for e in m.data.entities:
            if e.id == f'obstacle/{moving[0]}':
                xs[time_ns(e.timestamp)] = e.spheres[0].pose.position.x
    assert len(xs) > 5 and len(set(xs.values())) > 5  # it was drawn at many places


def nearest(trajectory: np.ndarray, t_ns: int) -> np.ndarray:
    k = int(np.argmin(np.abs(trajectory[:, 0] - t_ns * 1e-9)))
    assert abs(trajectory[k, 0] - t_ns * 1e-9) <= CONTROL_PERIOD_S, 'no odometry that near'
    return trajectory[k]


def test_vehicle_pose_in_the_scene_is_the_odometry_of_its_time(shared):
    bodies = [e for m in shared.good.of('/vehicle') for e in m.data.entities
              if e.id == 'vehicle/body' and flown(shared.probe_trajectory, time_ns(e.timestamp))]
    assert len(bodies) > 10
    for e in bodies:
        p = e.cubes[0].pose.position
        row = nearest(shared.probe_trajectory, time_ns(e.timestamp))
        # Within a control period of travel (the probe may have missed that very sample).
        speed = float(np.linalg.norm(row[4:7]))
        assert np.linalg.norm([p.x - row[1], p.y - row[2], p.z - row[3]]) <= \
            speed * CONTROL_PERIOD_S + 1e-9
    # The plan came too: the goal sphere where the goal is.
    plans = [e for m in shared.good.of('/vehicle') for e in m.data.entities
             if e.id == 'vehicle/plan' and e.spheres]
    assert plans
    g = plans[-1].spheres[0].pose.position
    assert [g.x, g.y, g.z] == pytest.approx(GOAL.tolist())


def test_transforms_place_base_link_at_the_odometry(shared):
    tfs = [t for m in shared.good.of('/tf') for t in m.data.transforms]
    assert len(tfs) > 50
    assert {(t.parent_frame_id, t.child_frame_id) for t in tfs} == {('odom', 'base_link')}
    for t in tfs:
        if not flown(shared.probe_trajectory, time_ns(t.timestamp)):
            continue
        row = nearest(shared.probe_trajectory, time_ns(t.timestamp))
        speed = float(np.linalg.norm(row[4:7]))
        d = [t.translation.x - row[1], t.translation.y - row[2], t.translation.z - row[3]]
        assert np.linalg.norm(d) <= speed * CONTROL_PERIOD_S + 1e-9
    # The server's time is the simulated time, in order.
    assert shared.times_ns == sorted(shared.times_ns) and shared.times_ns[-1] > 1e9


def test_scan_point_counts_are_the_simulator_s(shared):
    scans = shared.good.of('/scan')
    assert scans
    matched = 0
    for m in scans:
        cloud = m.data
        assert cloud.frame_id == 'base_link' and cloud.point_stride == 12
        t = time_ns(cloud.timestamp)
        assert m.log_time_ns == t
        if t in shared.probe_scans:
            matched += 1
            assert len(cloud.data) // cloud.point_stride == shared.probe_scans[t]
    assert matched > 0


def test_telemetry_follows_the_flight(shared):
    series = [m.data for m in shared.good.of('/telemetry')]
    assert {'TRACKING', 'REACHED'} <= {s['state'] for s in series}
    last = series[-1]
    assert last['distance_to_goal_m'] < 0.2 and len(last['rotor_speeds_rad_s']) == 4
    assert all(s['clearance_m'] is None or s['clearance_m'] > 0 for s in series)


def test_mcap_holds_the_same_channels(shared):
    from mcap.reader import make_reader

    with shared.mcap.open('rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[k].topic: n
                  for k, n in summary.statistics.channel_message_counts.items()}
        # Every channel that had something to say (no map: the planner flew on the markers).
        assert topics == {t: c['schemaName'] for t, c in shared.channels.items()
                          if t != '/local_map'}
        assert all(n > 0 for n in counts.values())
        schema = next(s for s in summary.schemas.values() if s.name == 'foxglove.SceneUpdate')
        decode = protobuf_decoder(schema.data, schema.name)
        last = None
        for _, _, message in reader.iter_messages(topics=['/world']):
            last = decode(message.data)
        assert last is not None
        assert len([e for e in last.entities if e.id.startswith('obstacle/')]) == \
            len(shared.scenario.obstacles)


# --- the view killed mid-flight, through the launcher --------------------------------------------

def view_pids(domain_id: int) -> list[int]:
    """The foxglove_view processes of one ROS domain (by their command line and environment)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / 'cmdline').read_bytes()
            env = (entry / 'environ').read_bytes()
        except OSError:
            continue
        if b'foxglove_view' in cmd and f'ROS_DOMAIN_ID={domain_id}\0'.encode() in env:
            pids.append(int(entry.name))
    return pids


def test_the_view_killed_mid_flight_is_said_and_the_flight_goes_on(tmp_path):
    demo = builtin_scenario('demo')
    lease = lease_domain()
    try:
        proc = subprocess.Popen(
            [sys.executable, str(LAUNCH), '--fast', '--goal', '2', '-2', '2',
             '--exit-on-reached', '--timeout', str(WALL_S), '--out', str(tmp_path),
             '--domain-id', str(lease.domain_id), '--foxglove', '0'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
        killed = False
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:
            lines.append(line)
            progress = PROGRESS.match(line)
            if not killed and progress and float(progress.group(1)) >= 2.0:
                pids = view_pids(lease.domain_id)
                assert len(pids) == 1, pids
                os.kill(pids[0], signal.SIGKILL)
                killed = True
        stderr = proc.stderr.read() if proc.stderr else ''
        code = proc.wait(timeout=60)
    finally:
        lease.release()
    out = ''.join(lines)
    assert killed, out
    assert code == 0, f'{out}\n{stderr}'
    assert f'node {names.VIEW_NODE} died with exit code -9' in stderr
    assert 'the flight goes on' in stderr and 'REACHED' in out
    s = json.loads((tmp_path / 'summary.json').read_text())
    ref = in_process(demo, demo.tests[0].start, [2.0, -2.0, 2.0])
    assert_same_flight(ref, s['path_length_m'], s['min_clearance_m'], s['final_position'])


# --- several vehicles, through the launcher ------------------------------------------------------

def test_the_view_of_a_multi_vehicle_graph_serves_every_vehicle(tmp_path):
    mcap = tmp_path / 'swap.mcap'
    lease = lease_domain()
    try:
        proc = subprocess.run(
            [sys.executable, str(LAUNCH), '--scenario', 'swap_2', '--fast', '--exit-on-reached',
             '--timeout', str(WALL_S), '--domain-id', str(lease.domain_id), '--foxglove', '0',
             '--foxglove-mcap', str(mcap)], capture_output=True, text=True,
            timeout=WALL_S + 60, check=False)
    finally:
        lease.release()
    assert proc.returncode == 0, f'{proc.stdout}\n{proc.stderr}'
    from mcap.reader import make_reader

    with mcap.open('rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert {'/world', '/tf', '/uav1/vehicle', '/uav2/vehicle', '/uav1/telemetry',
                '/uav2/telemetry'} <= topics
        schema = next(s for s in summary.schemas.values()
                      if s.name == 'foxglove.FrameTransforms')
        decode = protobuf_decoder(schema.data, schema.name)
        frames = set()
        for _, _, message in reader.iter_messages(topics=['/tf']):
            frames |= {(t.parent_frame_id, t.child_frame_id)
                       for t in decode(message.data).transforms}
    assert frames == {('odom', 'uav1/base_link'), ('odom', 'uav2/base_link')}


# --- the launcher's flags ------------------------------------------------------------------------

def test_view_params_of_the_launcher_flags(tmp_path, monkeypatch):
    from launch_script import refused_launch

    from apf_experiments.graph.launcher import LaunchError, LaunchOptions, view_params

    assert view_params(LaunchOptions()) is None
    assert view_params(LaunchOptions(foxglove_port=0)) == {'host': '127.0.0.1', 'port': 0}
    mcap = tmp_path / 'sub' / 'flight.mcap'
    got = view_params(LaunchOptions(foxglove_host='0.0.0.0', foxglove_mcap=mcap))
    assert got == {'host': '0.0.0.0', 'mcap_path': str(mcap.resolve())}
    assert mcap.parent.is_dir()  # made before flying
    with pytest.raises(LaunchError, match='is a folder'):
        view_params(LaunchOptions(foxglove_mcap=tmp_path))
    code, stderr = refused_launch(monkeypatch, '--foxglove', '70000')
    assert code == 2 and '--foxglove PORT must lie in [0, 65535]' in stderr

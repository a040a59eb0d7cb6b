"""What the live view (``launch.py --foxglove``) costs: the control loop's latency with the view
on and a client subscribed to everything, and the view's own CPU.

Both fly the demo through ``scripts/launch.py`` in real time (as ``graph_latency_p99_ms``) with
:class:`SubscribeAll` connected: a plain WebSocket client (subprotocol ``foxglove.sdk.v1``) that
subscribes to every channel the view advertises and reads everything, as Foxglove does.
:func:`bench_graph_latency_foxglove` is the simulator's odometry-to-rotor-command p99 then;
:func:`bench_foxglove_view_cpu_pct` flies on the LiDAR (``--perception lidar``: scans and map
served too) and reads the view process's CPU time from ``/proc`` while the client is connected,
as a percentage of one core.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import socket
import tempfile
import threading
import time

from apf_experiments.perf.graph import (
    GRAPH_DOMAIN_ID,
    GRAPH_LATENCY_SIM_S,
    launch,
    median_p99_ms,
    parse_latency,
)
from apf_experiments.perf.results import BenchConfig, BenchResult
from apf_msgs_py import names

SUBPROTOCOL = 'foxglove.sdk.v1'
CONNECT_RETRY_S = 0.2
"""Wall s between attempts to reach the view while it starts."""
CPU_SAMPLE_S = 0.5
"""Wall s between two reads of the view's CPU time."""


def free_port() -> int:
    """A TCP port free on this machine now (the view binds it a moment later)."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def view_pid(domain_id: int) -> int | None:
    """The ``foxglove_view`` process of ``domain_id`` (by its command line and environment)."""
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / 'cmdline').read_bytes()
            env = (entry / 'environ').read_bytes()
        except OSError:
            continue
        if names.VIEW_NODE.encode() in cmd and f'ROS_DOMAIN_ID={domain_id}\0'.encode() in env:
            return int(entry.name)
    return None


def cpu_s(pid: int) -> float | None:
    """User + system CPU time of ``pid`` so far, s (None once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class SubscribeAll(threading.Thread):
    """A client of the view on ``port`` that subscribes to every channel and reads all it is
    sent until :attr:`stop` is set; with ``domain_id``, it also samples the view's CPU time
    while it is connected (:attr:`cpu_pct`)."""

    def __init__(self, port: int, domain_id: int | None = None) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.domain_id = domain_id
        self.stop = threading.Event()
        self.frames = 0
        self.bytes = 0
        self.cpu: list[tuple[float, float]] = []
        """(wall s, view CPU s) samples while connected."""

    @property
    def cpu_pct(self) -> float | None:
        """The view's CPU over the connected samples, % of one core."""
        if len(self.cpu) < 2:
            return None
        (t0, c0), (t1, c1) = self.cpu[0], self.cpu[-1]
        return 100.0 * (c1 - c0) / (t1 - t0)

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        while not self.stop.is_set():
            try:
                ws = connect(f'ws://127.0.0.1:{self.port}', subprotocols=[SUBPROTOCOL],
                             open_timeout=2.0, max_size=None, ping_interval=None, legacy=True)
            except OSError:
                self.stop.wait(CONNECT_RETRY_S)
                continue
            try:
                self._serve(ws, ConnectionClosed)
            finally:
                ws.close()
            return

    def _serve(self, ws: object, closed: type[Exception]) -> None:
        pid = view_pid(self.domain_id) if self.domain_id is not None else None
        subscribed: set[int] = set()
        next_sample = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if pid is not None and now >= next_sample:
                next_sample = now + CPU_SAMPLE_S
                c = cpu_s(pid)
                if c is not None:
                    self.cpu.append((now, c))
            try:
                frame = ws.recv(timeout=0.2)  # type: ignore[attr-defined]
            except TimeoutError:
                continue
            except closed:
                return
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get('op') == 'advertise':
                    new = [c['id'] for c in msg['channels'] if c['id'] not in subscribed]
                    subscribed |= set(new)
                    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [  # type: ignore[attr-defined]
                        {'id': cid, 'channelId': cid} for cid in new]}))
                continue
            self.frames += 1
            self.bytes += len(frame)


def _flight_with_client(launch_script: Path, *flags: str) -> tuple[dict, SubscribeAll]:
    port = free_port()
    client = SubscribeAll(port, GRAPH_DOMAIN_ID)
    client.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            s = launch(launch_script, Path(tmp), '--rtf', '1', '--time-limit',
                       str(GRAPH_LATENCY_SIM_S), '--foxglove', str(port), *flags)
    finally:
        client.stop.set()
        client.join(timeout=10.0)
    return s, client


def bench_graph_latency_foxglove(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """``graph_latency_p99_ms`` with the live view on and one client subscribed to every
    channel: what serving Foxglove costs the control loop (median over ``cfg.graph_runs``)."""
    runs, clients = [], []
    for _ in range(cfg.graph_runs):
        s, client = _flight_with_client(launch_script)
        runs.append(parse_latency(s['sim_log']))
        clients.append({'frames': client.frames, 'bytes': client.bytes,
                        'outcome': s['outcome']})
    return BenchResult(median_p99_ms(runs), 'ms', {'runs': [r.as_dict() for r in runs],
                                                   'clients': clients})


def bench_foxglove_view_cpu_pct(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """The view's CPU, % of one core, while one client subscribed to everything reads it,
    during a real-time single-vehicle demo flight on the LiDAR (scans and map served): the
    median over ``cfg.graph_runs`` (target: under 15)."""
    runs = []
    for _ in range(cfg.graph_runs):
        s, client = _flight_with_client(launch_script, '--perception', 'lidar')
        pct = client.cpu_pct
        if pct is None:
            raise RuntimeError('the client never reached the view; no CPU figure')
        runs.append({'cpu_pct': pct, 'frames': client.frames, 'bytes': client.bytes,
                     'seconds': client.cpu[-1][0] - client.cpu[0][0],
                     'outcome': s['outcome']})
    pcts = sorted(r['cpu_pct'] for r in runs)
    return BenchResult(pcts[len(pcts) // 2], '% of one core', {'runs': runs})

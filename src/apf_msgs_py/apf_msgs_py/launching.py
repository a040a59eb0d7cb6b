"""Start the three-node graph as separate processes, the way ``ros2 launch`` would.

ROS 2 launch is not available on every machine this project runs on, so the launcher
(``scripts/launch.py``) and the topic-level tests share this small process manager: it finds the
installed executables through the ament index (as ``ros2 run`` does), passes each node its
installed params file plus overrides, sets discovery for this machine and can stop, kill and
restart any node. With ``record_dir`` the graph gets one more process, the recorder
(:mod:`apf_msgs_py.recorder`), which writes every topic to a rosbag2 folder; with ``view_params``
one more, the live view for Foxglove (``apf_view``), an observer that gates nothing: the
simulator's lockstep does not count it among the listeners it waits for.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import fcntl
import json
import os
from pathlib import Path
import signal
import subprocess
import tempfile

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from apf_msgs_py import names
from apf_msgs_py.core.rates import DEFAULT_RATES

# How long a node gets to exit after SIGINT before it is killed, s.
STOP_GRACE_S = 5.0

NODE_EXECUTABLES = {
    names.SIM_NODE: ('quad_sim', 'quad_sim_node'),
    names.PLANNER_NODE: ('apf_planner', 'apf_planner_node'),
    names.CONTROLLER_NODE: ('quad_controller', 'quad_controller_node'),
    names.RECORDER_NODE: ('apf_msgs_py', 'graph_recorder'),
    names.VIEW_NODE: ('apf_view', 'foxglove_view'),
    names.FLEET_NODE: ('apf_msgs_py', 'fleet_commander'),
}


def fastdds_profile() -> Path:
    """The installed Fast DDS profile that makes discovery on this machine quick."""
    return Path(get_package_share_directory('apf_msgs_py')) / 'dds' / 'fastdds_localhost.xml'


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for a graph on ``domain_id``: discovery stays on this machine."""
    if not 0 <= domain_id <= 232:
        raise ValueError(f'ROS domain id must lie in [0, 232], got {domain_id}')
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(fastdds_profile()))
    env['PYTHONUNBUFFERED'] = '1'
    return env


DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'apf_ros_domains'
"""One lock file per leased ROS domain id (see :class:`DomainLease`)."""


class DomainLease:
    """Exclusive use of one ROS domain id on this machine, among every process that leases
    through this class (the topic tests, the graph benchmarks, the experiments' ROS backend),
    so parallel runs never share a domain: with ``LOCALHOST`` discovery two graphs on one
    domain hear each other's odometry.

    The lease is an ``flock`` on ``DOMAIN_LOCK_DIR/<id>.lock``; the kernel drops it when the
    holder exits, however it exits, so a crashed run leaves no stale lease behind.
    """

    def __init__(self, ids: Sequence[int], start: int = 0) -> None:
        """Lease the first free id of ``ids``, trying them from position ``start`` on.

        Raises:
            RuntimeError: every id is leased.
        """
        if not ids:
            raise ValueError('DomainLease needs at least one domain id')
        DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = None
        for k in range(len(ids)):
            domain_id = ids[(start + k) % len(ids)]
            fd = os.open(DOMAIN_LOCK_DIR / f'{domain_id}.lock', os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self._fd = fd
            self.domain_id = int(domain_id)
            return
        raise RuntimeError(f'every ROS domain id in {list(ids)[0]}..{list(ids)[-1]} is leased by '
                           'another run on this machine')

    def release(self) -> None:
        """Give the id back (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def param_arg(name: str, value: object) -> str:
    """One ``-p name:=value`` override in ROS command-line syntax."""
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, (list, tuple)):
        text = '[' + ', '.join(repr(float(v)) for v in value) + ']'
    else:
        text = str(value)
    return f'{name}:={text}'


@dataclass
class NodeProcess:
    """One node running as a child process."""

    name: str
    params: dict[str, object] = field(default_factory=dict)
    params_file: Path | None = None
    log_path: Path | None = None
    process: subprocess.Popen | None = None

    def command(self) -> list[str]:
        """The command line: the installed executable with its ROS arguments."""
        package, executable = NODE_EXECUTABLES[self.name]
        exe = Path(get_package_prefix(package)) / 'lib' / package / executable
        params_file = self.params_file or (
            Path(get_package_share_directory(package)) / 'config' / f'{package}.yaml')
        args = [str(exe), '--ros-args', '--params-file', str(params_file)]
        for key, value in self.params.items():
            args += ['-p', param_arg(key, value)]
        return args

    def start(self, env: Mapping[str, str]) -> None:
        """Start (or restart) the node; its output goes to ``log_path`` (else inherited)."""
        out = open(self.log_path, 'ab') if self.log_path else None  # noqa: SIM115
        try:
            # A session of its own: the launcher, not the terminal, decides when it stops.
            self.process = subprocess.Popen(self.command(), env=dict(env), stdout=out,
                                            stderr=subprocess.STDOUT if out else None,
                                            start_new_session=True)
        finally:
            if out is not None:
                out.close()

    @property
    def returncode(self) -> int | None:
        """The exit code once the process has ended, else None."""
        return None if self.process is None else self.process.poll()

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the running process."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(sig)

    def stop(self, grace_s: float = STOP_GRACE_S) -> int | None:
        """SIGINT, then SIGKILL after ``grace_s``; return the exit code."""
        if self.process is None:
            return None
        self.signal(signal.SIGINT)
        return self.wait(grace_s)

    def wait(self, grace_s: float = STOP_GRACE_S) -> int | None:
        """Wait up to ``grace_s`` for the process to end, then SIGKILL; return the exit code."""
        if self.process is None:
            return None
        try:
            return self.process.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()

    def kill(self) -> None:
        """SIGKILL: the node dies without a chance to clean up (a crash)."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()


@dataclass
class Graph:
    """The simulator, planner and controller as processes on one ROS domain."""

    domain_id: int
    sim_params: dict[str, object] = field(default_factory=dict)
    planner_params: dict[str, object] = field(default_factory=dict)
    controller_params: dict[str, object] = field(default_factory=dict)
    log_dir: Path | None = None
    record_dir: Path | None = None
    """rosbag2 folder to record to (it must not exist); None: no recorder."""
    nodes: dict[str, NodeProcess] = field(default_factory=dict)
    view_params: dict[str, object] | None = None
    """Parameters of the live view (``apf_view``); None: no view."""
    managed: bool = False
    """Start the simulator, the planner and the controller unconfigured (``autostart`` false),
    for a lifecycle manager to bring up (:mod:`apf_msgs_py.lifecycle_manager`)."""

    def __post_init__(self) -> None:
        self.env = ros_environment(self.domain_id)
        # The recorder first, so that it is listening when the simulator starts publishing.
        recorder = {} if self.record_dir is None else {
            names.RECORDER_NODE: {'use_sim_time': True,
                                 'bag_path': str(Path(self.record_dir).resolve())}}
        controller: dict[str, object] = {'use_sim_time': True}
        sim: dict[str, object] = {}
        if self.sim_params.get('lockstep'):
            # The controller waits at each planning instant for the planner's setpoint, so a
            # lockstep flight is the in-process runner's (see quad_controller.node).
            rate = float(self.planner_params.get('plan_rate_hz',
                                                 DEFAULT_RATES.plan_rate_hz))
            controller['lockstep_setpoint_period_s'] = 1.0 / rate
            # Simulated time starts once every node that follows odometry listens: the
            # planner, the controller, the recorder and the launcher's (or the test's) flight
            # monitor. Otherwise the simulator runs seconds ahead with the controller alone
            # while the others still discover it.
            sim['lockstep_min_subscribers'] = len(recorder) + 3
        managed: dict[str, object] = {'autostart': False} if self.managed else {}
        per_node = {
            **recorder,
            names.SIM_NODE: {**managed, **sim, **self.sim_params},
            names.PLANNER_NODE: {**managed, 'use_sim_time': True, **self.planner_params},
            names.CONTROLLER_NODE: {**managed, **controller, **self.controller_params},
            **({} if self.view_params is None else {names.VIEW_NODE: dict(self.view_params)}),
        }
        for name, params in per_node.items():
            log = None if self.log_dir is None else self.log_dir / f'{name}.log'
            self.nodes[name] = NodeProcess(name, params, log_path=log)
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, only: Sequence[str] | None = None) -> None:
        """Start the nodes (all, or those named in ``only``)."""
        for name in (only or list(self.nodes)):
            self.nodes[name].start(self.env)

    def dead(self) -> dict[str, int]:
        """The nodes that have exited, with their exit codes."""
        return {n: p.returncode for n, p in self.nodes.items()
                if p.process is not None and p.returncode is not None}

    def stop(self) -> dict[str, int | None]:
        """Stop every node: the simulator first, so that with the physics stopped no node's
        exit is a fault the others react to (a controller gone first lets the vehicle fall in
        real time, its ESC timeout; a planner gone first leaves the controller an odometry to
        answer without a setpoint in lockstep, a fallback), then one SIGINT to each of the
        others, so they shut down in parallel, then wait (a second SIGINT would interrupt a
        node's own clean-up)."""
        codes: dict[str, int | None] = {}
        first = self.nodes.get(names.SIM_NODE)
        if first is not None:
            first.signal(signal.SIGINT)
            codes[names.SIM_NODE] = first.wait()
        rest = {n: p for n, p in self.nodes.items() if n not in codes}
        for p in rest.values():
            p.signal(signal.SIGINT)
        codes.update({n: p.wait() for n, p in rest.items()})
        return {n: codes[n] for n in self.nodes}


CONTAINER_EXECUTABLE = ('apf_msgs_py', 'component_container')
"""The process that carries several nodes (:mod:`apf_msgs_py.container`)."""
VEHICLES_PER_CONTAINER = 2
"""Default composition of a multi-vehicle graph: the planners and controllers of this many
vehicles share one process (docs/design.md §8)."""


@dataclass
class ContainerProcess(NodeProcess):
    """Several nodes in one child process (:mod:`apf_msgs_py.container`); ``spec`` lists them
    (node, namespace, params, remap), written to ``spec_path`` when it starts."""

    spec: list[dict[str, object]] = field(default_factory=list)
    spec_path: Path | None = None

    def command(self) -> list[str]:
        package, executable = CONTAINER_EXECUTABLE
        exe = Path(get_package_prefix(package)) / 'lib' / package / executable
        assert self.spec_path is not None
        return [str(exe), '--spec', str(self.spec_path)]

    def start(self, env: Mapping[str, str]) -> None:
        assert self.spec_path is not None
        self.spec_path.parent.mkdir(parents=True, exist_ok=True)
        self.spec_path.write_text(json.dumps(self.spec, indent=1) + '\n')
        super().start(env)


def vehicle_groups(count: int, per_process: int = VEHICLES_PER_CONTAINER) -> list[list[int]]:
    """Vehicles 0..count-1 in consecutive groups of ``per_process``."""
    return [list(range(k, min(count, k + per_process))) for k in range(0, count, per_process)]


@dataclass
class SwarmGraph:
    """A multi-vehicle graph on one ROS domain: one simulator (every vehicle, topics under
    ``/uavK``) and, per vehicle, a planner (its ``neighbours`` the other vehicles' odometry)
    and a controller in that vehicle's namespace, carried by containers (``groups``: the
    vehicles whose nodes share a process; ``alone``: ``(vehicle, node)`` pairs that get a
    process of their own, so that a test can kill one node). The interface of :class:`Graph`
    (``nodes`` are the processes)."""

    domain_id: int
    vehicles: int
    sim_params: dict[str, object] = field(default_factory=dict)
    planner_params: dict[str, object] = field(default_factory=dict)
    controller_params: dict[str, object] = field(default_factory=dict)
    log_dir: Path | None = None
    groups: list[list[int]] | None = None
    alone: frozenset[tuple[int, str]] = frozenset()
    nodes: dict[str, NodeProcess] = field(default_factory=dict)
    record_dir: Path | None = None
    """Recording is not offered for a multi-vehicle graph yet (always None)."""
    view_params: dict[str, object] | None = None
    """Parameters of the live view (``apf_view``, serving every vehicle); None: no view."""

    def __post_init__(self) -> None:
        if self.vehicles < 2:
            raise ValueError(f'SwarmGraph needs 2 vehicles or more, got {self.vehicles}')
        self.env = ros_environment(self.domain_id)
        self._spec_tmp: tempfile.TemporaryDirectory[str] | None = None
        lockstep = bool(self.sim_params.get('lockstep'))
        sim: dict[str, object] = {}
        controller: dict[str, object] = {'use_sim_time': True}
        if lockstep:
            rate = float(self.planner_params.get('plan_rate_hz', DEFAULT_RATES.plan_rate_hz))
            controller['lockstep_setpoint_period_s'] = 1.0 / rate
            # Each vehicle's odometry: its planner, its controller, the flight monitor and the
            # other vehicles' planners.
            sim['lockstep_min_subscribers'] = 3 + self.vehicles - 1
        self.nodes[names.SIM_NODE] = NodeProcess(
            names.SIM_NODE, {**sim, **self.sim_params}, log_path=self._log(names.SIM_NODE))
        # /all/<command> for every vehicle (apf_msgs_py.fleet).
        self.nodes[names.FLEET_NODE] = NodeProcess(
            names.FLEET_NODE, {'vehicles': self.vehicles}, log_path=self._log(names.FLEET_NODE))
        groups = self.groups or vehicle_groups(self.vehicles)
        self.placement: dict[tuple[int, str], str] = {}
        """(vehicle, node) -> the process that carries it."""
        for group in groups:
            entries = []
            for k in group:
                for node in (names.PLANNER_NODE, names.CONTROLLER_NODE):
                    entry = self._entry(k, node, controller)
                    if (k, node) in self.alone:
                        name = f'uav{k + 1}_{node}'
                        self._container(name, [entry])
                        self.placement[(k, node)] = name
                    else:
                        entries.append(entry)
            if entries:
                name = 'vehicles_' + '_'.join(str(k + 1) for k in group)
                self._container(name, entries)
                for k in group:
                    for node in (names.PLANNER_NODE, names.CONTROLLER_NODE):
                        self.placement.setdefault((k, node), name)
        if self.view_params is not None:
            self.nodes[names.VIEW_NODE] = NodeProcess(
                names.VIEW_NODE, {'vehicles': self.vehicles, **self.view_params},
                log_path=self._log(names.VIEW_NODE))
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)

    def _log(self, name: str) -> Path | None:
        return None if self.log_dir is None else self.log_dir / f'{name}.log'

    def _entry(self, k: int, node: str, controller: dict[str, object]) -> dict[str, object]:
        ns = names.vehicle_namespace(k)
        if node == names.PLANNER_NODE:
            others = ','.join(names.vehicle_namespace(j) + '/' + names.ODOM
                              for j in range(self.vehicles) if j != k)
            params = {'use_sim_time': True, 'neighbours': others, **self.planner_params}
            return {'node': node, 'namespace': ns, 'params': params,
                    'remap': {names.OBSTACLES: '/' + names.OBSTACLES}}
        return {'node': node, 'namespace': ns,
                'params': {**controller, **self.controller_params}}

    def _container(self, name: str, entries: list[dict[str, object]]) -> None:
        if self.log_dir is not None:
            spec_dir = self.log_dir
        else:  # no log folder: the specs go to a temporary one, removed by stop()
            if self._spec_tmp is None:
                self._spec_tmp = tempfile.TemporaryDirectory(prefix='apf_swarm_')
            spec_dir = Path(self._spec_tmp.name)
        self.nodes[name] = ContainerProcess(name, log_path=self._log(name), spec=entries,
                                            spec_path=spec_dir / f'{name}.json')

    def log_of(self, k: int, node: str) -> str:
        """What vehicle ``k``'s ``node`` has logged so far (its lines in its process's log)."""
        path = self.nodes[self.placement[(k, node)]].log_path
        if path is None or not path.exists():
            return ''
        tag = f'[{names.vehicle_namespace(k).lstrip("/")}.{node}]'
        return '\n'.join(line for line in path.read_text().splitlines() if tag in line)

    def start(self, only: Sequence[str] | None = None) -> None:
        """Start the processes (all, or those named in ``only``)."""
        for name in (only or list(self.nodes)):
            self.nodes[name].start(self.env)

    def dead(self) -> dict[str, int]:
        """The processes that have exited, with their exit codes."""
        return {n: p.returncode for n, p in self.nodes.items()
                if p.process is not None and p.returncode is not None}

    def stop(self) -> dict[str, int | None]:
        """The simulator first (as :meth:`Graph.stop`, for the same reason), then one SIGINT
        to every vehicle process; then wait."""
        sim = self.nodes[names.SIM_NODE]
        sim.signal(signal.SIGINT)
        codes = {names.SIM_NODE: sim.wait()}
        rest = [n for n in self.nodes if n != names.SIM_NODE]
        for n in rest:
            self.nodes[n].signal(signal.SIGINT)
        codes.update({n: self.nodes[n].wait() for n in rest})
        if self._spec_tmp is not None:
            self._spec_tmp.cleanup()
            self._spec_tmp = None
        return codes

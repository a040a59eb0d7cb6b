"""The kill matrix and one vehicle, one set of commands, over real topics in real time.

Each fault is one ``kill -9`` of one process mid-flight (the planner's case is in
``test_graph.py``): the controller (the simulator's ESC timeout spins the rotors down and the
vehicle falls; the launcher names the dead node and exits 2), the simulator (the planner and the
controller detect stale odometry, say so once, publish nothing from stale state and recover when
it returns) and the recorder (the flight goes on, the recording is incomplete but readable). Then
two graphs on one domain: the launcher refuses the second, and nodes started anyway act on
neither controller. Plus real time itself: a healthy flight at twice real time (the factor
achieved, every tick answered, no ESC timeout) and a slow-but-alive controller (stopped for
longer than the ESC timeout) that slows the flight instead of crashing it.

Every wait is on a condition (log lines, topic samples, process exit) with a generous wall budget;
no test asserts wall-clock timing (the machine is shared).
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import TwistStamped
from graph_harness import GraphHarness, lease_domain
import numpy as np
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from apf_experiments.graph.bag_flight import read_flight
from apf_msgs_py import names, qos
from apf_msgs_py.launching import Graph
from quad_sim import node as sim_node

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'scripts' / 'launch.py'
DEMO_GOAL = np.array([2.0, -2.0, 2.0])
# The harness's flights (the demo scene, from (0, 8, 2)) fly 3 m toward the poles, in the
# open: about 5 simulated seconds to the goal instead of the demo goal's 10, in real time.
NEAR_GOAL = np.array([0.0, 5.0, 2.0])
REAL_TIME = {'lockstep': False}
WALL_S = 120.0          # budget of one wait (a loaded two-core machine)
LAUNCH_WALL_S = 300.0   # a whole launch, kernels compiled from a cold cache included
FALL_M = 1.0            # how far the vehicle must fall once its rotors are cut


ESC_LINE = re.compile(r'ESC timeout: no rotor command for 0\.1 s at t=(?P<at>[\d.]+) s '
                      r'\(last at t=(?P<last>[\d.]+) s\)')


def fly_a_while(h: GraphHarness, seconds: float = 1.0) -> None:
    h.probe.send_goal(NEAR_GOAL)
    h.wait_for(lambda: h.probe.status.state == 'TRACKING', WALL_S, 'the planner to track')
    h.wait_sim_time(h.probe.t_s + seconds, WALL_S)


# --- controller killed ----------------------------------------------------------------------

def test_controller_killed_the_rotors_spin_down_and_the_vehicle_falls(harnesses):
    h = harnesses(sim=REAL_TIME)
    fly_a_while(h)
    z0 = float(h.probe.position[2])
    h.kill(names.CONTROLLER_NODE)
    h.wait_for(lambda: 'ESC timeout' in h.log(names.SIM_NODE), WALL_S, 'the ESC timeout')
    # Cut esc_timeout_s (0.1 s) of simulated time after the last command, within a tick.
    cut = ESC_LINE.search(h.log(names.SIM_NODE))
    assert cut, h.log(names.SIM_NODE)[-2000:]
    assert 0.1 - 1e-6 <= float(cut['at']) - float(cut['last']) < 0.1 + 0.01, cut.group(0)
    # Physics goes on without the controller (it is not waited for), and the vehicle falls.
    h.wait_for(lambda: h.probe.position[2] < z0 - FALL_M, WALL_S, 'the vehicle to fall')
    assert h.log(names.SIM_NODE).count('ESC timeout') == 1


def children(pid: int) -> dict[int, str]:
    """The child processes of ``pid`` and their command lines (from /proc)."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out[int(entry.name)] = (entry / 'cmdline').read_bytes().replace(
                    b'\0', b' ').decode()
        except (OSError, ValueError, IndexError):
            continue
    return out


class Launch:
    """``scripts/launch.py`` as a process whose output lines are collected as they come."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(LAUNCH), *args], stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, env={**os.environ, 'PYTHONUNBUFFERED': '1'})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return ''.join(self.lines)

    def wait_for(self, text: str, count: int = 1, timeout_s: float = LAUNCH_WALL_S) -> None:
        deadline = time.monotonic() + timeout_s
        while self.output.count(text) < count:
            assert self.proc.poll() is None or self.output.count(text) >= count, \
                f'launch.py ended ({self.proc.returncode}) before {text!r}:\n{self.output}'
            assert time.monotonic() < deadline, f'no {text!r} within {timeout_s:g} s:\n' \
                f'{self.output}'
            self._reader.join(0.05)

    def node_pid(self, executable: str) -> int:
        pids = [pid for pid, cmd in children(self.proc.pid).items() if executable in cmd]
        assert len(pids) == 1, (executable, children(self.proc.pid))
        return pids[0]

    def finish(self, timeout_s: float = LAUNCH_WALL_S) -> int:
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        self._reader.join(5.0)
        return rc


def test_launcher_names_a_killed_controller_and_exits_2(tmp_path):
    lease = lease_domain()
    try:
        launch = Launch('--goal', *map(str, DEMO_GOAL), '--domain-id', str(lease.domain_id),
                        '--out', str(tmp_path), '--timeout', str(LAUNCH_WALL_S))
        launch.wait_for('sent')
        launch.wait_for('to goal', count=2)  # two progress lines: flying
        os.kill(launch.node_pid('quad_controller_node'), signal.SIGKILL)
        rc = launch.finish()
    finally:
        lease.release()
    assert rc == 2, launch.output
    assert 'node quad_controller died with exit code -9' in launch.output


# --- simulator killed -----------------------------------------------------------------------

def test_simulator_killed_stale_odometry_is_said_once_and_the_flight_recovers(harnesses):
    h = harnesses(sim=REAL_TIME)
    heard: dict[str, list[float]] = {names.CMD_VEL: [], names.CMD_ROTOR_SPEEDS: []}
    for topic, msg_type in ((names.CMD_VEL, TwistStamped),
                            (names.CMD_ROTOR_SPEEDS, JointState)):
        h.probe.hot_path.subscribe(msg_type, topic,
                                   lambda _m, t=topic: heard[t].append(time.monotonic()),
                                   qos.COMMAND)
    fly_a_while(h)
    h.kill(names.SIM_NODE)
    killed_at = time.monotonic()

    def stale() -> bool:
        return ('odometry stale' in h.log(names.PLANNER_NODE)
                and 'odometry stale' in h.log(names.CONTROLLER_NODE)
                and h.probe.status.state == 'STALE')

    h.wait_for(stale, WALL_S, 'the planner and the controller to detect stale odometry')
    said_at = time.monotonic()
    # Nothing derived from stale state: no setpoint nor rotor command after the stale verdict
    # (messages already on their way when the simulator died are heard before it). A window of
    # a second of wall time to listen in: an absence is all it checks.
    h.wait_for(lambda: time.monotonic() > said_at + 1.0, WALL_S, 'a second of silence')
    for topic, times in heard.items():
        late = [t for t in times if t > said_at]
        assert not late, f'{len(late)} messages on {topic} after stale odometry was detected'
    assert any(t < killed_at for t in heard[names.CMD_VEL])  # the listener did hear the flight
    h.restart(names.SIM_NODE)

    def back() -> bool:
        return ('odometry back' in h.log(names.PLANNER_NODE)
                and 'odometry back' in h.log(names.CONTROLLER_NODE))

    h.wait_for(back, WALL_S, 'odometry to return to the planner and the controller')
    # The restarted simulator starts at the start again; the planner flies to the same goal.
    h.wait_for(lambda: h.probe.status.state == 'REACHED', WALL_S, 'the goal after the restart')
    # Said once per stale spell: never repeated while stale. (On a machine loaded many times
    # over, a live simulator can be preempted for longer than the timeout: a spell of its own,
    # said and ended the same way.)
    for node in (names.PLANNER_NODE, names.CONTROLLER_NODE):
        log = h.log(node)
        spells = log.count('odometry stale')
        assert spells >= 1 and log.count('odometry back') == spells, log


# --- recorder killed ------------------------------------------------------------------------

def test_recorder_killed_the_flight_goes_on_and_the_recording_is_readable(tmp_path):
    bag = tmp_path / 'bag'
    lease = lease_domain()
    try:
        launch = Launch('--goal', *map(str, DEMO_GOAL), '--exit-on-reached', '--domain-id',
                        str(lease.domain_id), '--record', str(bag), '--timeout',
                        str(LAUNCH_WALL_S))
        launch.wait_for('sent')
        # Mid-flight, once the recorder has written more than its first 1 MB chunk (rosbags
        # writes MCAP in chunks of that size: a recorder killed earlier leaves no whole one).
        deadline = time.monotonic() + LAUNCH_WALL_S
        while not (bag.is_dir() and sum(f.stat().st_size for f in bag.glob('*.mcap')) > 2**21):
            assert launch.proc.poll() is None and time.monotonic() < deadline, launch.output
            launch.wait_for('to goal', count=launch.output.count('to goal') + 1)
        os.kill(launch.node_pid('graph_recorder'), signal.SIGKILL)
        rc = launch.finish()
    finally:
        lease.release()
    out = launch.output
    assert rc == 0, out  # the flight went on and reached its goal
    assert 'graph_recorder died with exit code -9' in out and 'is incomplete' in out, out
    assert 'INCOMPLETE' in out and 'readable' in out, out
    flight = read_flight(bag)
    assert len(flight.t_s) > 100, 'no odometry written before the fault could be read'
    assert all(np.isfinite(flight.t_s))


# --- one vehicle, one set of commands -------------------------------------------------------

def test_two_graphs_on_one_domain_do_not_both_fly(harnesses, tmp_path):
    h = harnesses(sim=REAL_TIME)
    fly_a_while(h, 0.5)
    # A second launch on the same domain is refused, naming the domain and the way out.
    second = subprocess.run(
        [sys.executable, str(LAUNCH), '--goal', '-3', '3', '2', '--domain-id',
         str(h.domain_id), '--timeout', '60'], capture_output=True, text=True,
        timeout=LAUNCH_WALL_S)
    assert second.returncode == 2, second.stdout + second.stderr
    assert f'domain {h.domain_id} already runs' in second.stderr
    assert '--domain-id' in second.stderr and 'namespace' in second.stderr
    assert any(f'/{node}' in second.stderr for node in (
        names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE))  # it names what runs there
    # Started anyway (bypassing the launcher), the second graph's simulator is a second source of
    # odometry: each controller and planner says so and acts on neither, so no rotor command
    # goes out and the flying simulator's ESC timeout spins its rotors down (neither vehicle is
    # driven by two controllers, nor a controller by two vehicles' states).
    esc_before = h.log(names.SIM_NODE).count('ESC timeout')
    other = Graph(h.domain_id, dict(REAL_TIME), {}, {}, log_dir=tmp_path / 'other')
    other.start()
    try:
        def other_log(node: str) -> str:
            path = other.nodes[node].log_path
            return path.read_text() if path and path.exists() else ''

        conflict = 'publishers on /odom'
        h.wait_for(lambda: all(conflict in log for log in (
            h.log(names.CONTROLLER_NODE), h.log(names.PLANNER_NODE),
            other_log(names.CONTROLLER_NODE), other_log(names.PLANNER_NODE))), WALL_S,
            'both controllers and both planners to refuse two sources of odometry')
        h.wait_for(lambda: h.log(names.SIM_NODE).count('ESC timeout') > esc_before, WALL_S,
                   'the flying vehicle\'s rotors to spin down')
    finally:
        other.stop()
    # One source again: the first graph's nodes say so.
    h.wait_for(lambda: 'one publisher on /odom again' in h.log(names.CONTROLLER_NODE), WALL_S,
               'the controller to act on odometry again')


def start_second(h: GraphHarness, node: str, tmp_path: Path) -> Graph:
    """A second copy of one of the graph's nodes, on its domain and namespace."""
    other = Graph(h.domain_id, dict(REAL_TIME), {}, {}, log_dir=tmp_path / f'second_{node}')
    other.start([node])
    return other


def test_a_second_controller_is_found_out_and_drives_nothing(harnesses, tmp_path):
    # Two controllers answer every odometry: the simulator takes the first answer, the second
    # one for the same odometry proves two drivers, and from then on it acts on neither; the ESC
    # timeout spins the rotors down and the vehicle comes down (never through the ground).
    h = harnesses(sim=REAL_TIME)
    fly_a_while(h, 0.5)
    z0 = float(h.probe.position[2])
    other = start_second(h, names.CONTROLLER_NODE, tmp_path)
    try:
        h.wait_for(lambda: 'publishers on /cmd_rotor_speeds' in h.log(names.SIM_NODE), WALL_S,
                   'the simulator to say there are two publishers')
        h.wait_for(lambda: 'two controllers drive this vehicle' in h.log(names.SIM_NODE), WALL_S,
                   'the simulator to find two controllers out')
        h.wait_for(lambda: 'ESC timeout' in h.log(names.SIM_NODE), WALL_S, 'the ESC timeout')
        h.wait_for(lambda: h.probe.position[2] < min(z0 - FALL_M, 0.5), WALL_S,
                   'the vehicle to come down')
        assert h.probe.position[2] >= -1e-9  # on the ground at worst, never through it
    finally:
        other.stop()
    h.wait_for(lambda: 'one publisher on /cmd_rotor_speeds again' in h.log(names.SIM_NODE),
               WALL_S, 'the simulator to act on one controller again')


def test_a_second_planner_makes_the_controller_hold(harnesses, tmp_path):
    # Two planners flying to one latched goal stamp their setpoints with the same odometry: the
    # controller takes the first, finds the second stamped alike, holds, and flies on to the
    # goal once one planner is left.
    h = harnesses(sim=REAL_TIME)
    other = start_second(h, names.PLANNER_NODE, tmp_path)
    try:
        second_log = other.nodes[names.PLANNER_NODE].log_path
        assert second_log is not None
        h.wait_for(lambda: second_log.exists() and 'waiting for a goal' in second_log.read_text(),
                   WALL_S, 'the second planner to start')
        start = h.probe.position.copy()
        h.probe.send_goal(NEAR_GOAL)
        h.wait_for(lambda: 'two planners drive this vehicle' in h.log(names.CONTROLLER_NODE),
                   WALL_S, 'the controller to find two planners out')
        h.wait_for(lambda: 'two planners publish on /cmd_vel: holding position'
                   in h.log(names.CONTROLLER_NODE), WALL_S, 'the controller to hold')
        h.wait_sim_time(h.probe.t_s + 1.0, WALL_S)
        assert np.linalg.norm(h.probe.position - start) < 0.5  # it holds; nobody drives it
        assert h.probe.status.state != 'REACHED'
    finally:
        other.stop()
    h.wait_for(lambda: 'one publisher on /cmd_vel again' in h.log(names.CONTROLLER_NODE),
               WALL_S, 'the controller to act on one planner again')
    h.wait_for(lambda: h.probe.status.state == 'REACHED', WALL_S, 'the goal after the hold')
    assert np.linalg.norm(h.probe.position - NEAR_GOAL) < 0.1


# --- real time at a factor --------------------------------------------------------------------

PACE_LINE = re.compile(r'real time x(?P<target>[\d.]+): achieved x(?P<achieved>[\d.]+|nan); '
                       r'(?P<waits>\d+) ticks waited for the controller, (?P<gave_up>\d+) '
                       r'went on without it')


def stop_sim_and_read_pace(h: GraphHarness) -> dict[str, float]:
    """Stop the simulator (it reports its pace as it goes) and read that report."""
    h.killed.add(names.SIM_NODE)
    # A generous grace: killed before it exits, the node never writes its report.
    rc = h.graph.nodes[names.SIM_NODE].stop(grace_s=WALL_S)
    m = PACE_LINE.search(h.log(names.SIM_NODE))
    assert rc is not None and rc >= 0, f'the simulator did not exit on SIGINT ({rc})'
    assert m, h.log(names.SIM_NODE)[-2000:]
    return {k: float(v) for k, v in m.groupdict().items()}


def test_a_flight_at_twice_real_time_reaches_its_goal(harnesses):
    # Healthy: every tick had its answer in time (none went on without it), no ESC timeout,
    # and the simulator ran faster than real time (a timer that ignored the factor ticks at
    # the odometry period and achieves x1 at most).
    h = harnesses(sim={**REAL_TIME, 'real_time_factor': 2.0})
    h.probe.send_goal(NEAR_GOAL)
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.status.state == 'REACHED' or h.probe.t_s - t0 > 30.0, WALL_S,
               'the goal at x2')
    assert h.probe.status.state == 'REACHED'
    assert np.linalg.norm(h.probe.position - NEAR_GOAL) < 0.1
    pace = stop_sim_and_read_pace(h)
    assert pace['target'] == 2.0 and pace['gave_up'] == 0, pace
    # x2 achieved, or the shortfall is the graph's: ticks waited for the controller (a loaded
    # machine drops the factor to what the graph sustains, by design). The tick period itself
    # is checked in process below, free of the machine's load.
    assert pace['achieved'] >= 0.9 * 2.0 or pace['waits'] > 0, pace
    assert 'ESC timeout' not in h.log(names.SIM_NODE)


def test_in_process_ticks_come_at_the_factor_and_wait_for_the_answer(context):
    # The real-time timer's period is the odometry period over real_time_factor; once the
    # controller has answered once, a tick whose odometry is unanswered does not advance.
    node = sim_node.QuadSimNode(context=context, parameter_overrides=[
        Parameter('real_time_factor', value=2.0)])
    try:
        assert node.hot_path._period_ns == round(node._period_s / 2.0 * 1e9)
        node._pace.answered(time.monotonic_ns())
        t_ns = node._t_ns
        node._tick()
        assert node._t_ns == t_ns and node._tick_pending
    finally:
        node.hot_path.destroy()
        node.destroy_node()


STALL_S = 3.0         # wall s the controller is stopped: thirty ESC timeouts at x1
SETTLE_S = 2.0        # wall s into the stall by which the probe has heard all there was to hear
ANSWER_WAIT_S = 10.0  # the simulator's answer wait, well over the stall


def test_a_slow_but_alive_controller_slows_the_flight_and_does_not_crash_it(harnesses):
    # The controller stopped (SIGSTOP) for longer than the ESC timeout in wall time, then let
    # go: the simulator waits for its answer instead of flying on without it, so simulated
    # time stops with the controller; no ESC timeout, the goal reached. The probe may lag the
    # simulator on a loaded machine, so time is read once the probe has caught up (SETTLE_S
    # into the stall) and must not move over the rest of it.
    h = harnesses(sim={**REAL_TIME, 'real_time_answer_wait_s': ANSWER_WAIT_S})
    fly_a_while(h, 0.5)
    proc = h.graph.nodes[names.CONTROLLER_NODE].process
    assert proc is not None
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        start = time.monotonic()
        h.wait_for(lambda: time.monotonic() > start + SETTLE_S, WALL_S, 'the probe to catch up')
        t_stop = h.probe.t_s
        h.wait_for(lambda: time.monotonic() > start + STALL_S, WALL_S, 'the stall')
        stalled_to = h.probe.t_s
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    assert stalled_to == t_stop, (t_stop, stalled_to)  # time waited for the controller
    h.wait_for(lambda: h.probe.status.state == 'REACHED', WALL_S, 'the goal after the stall')
    assert 'ESC timeout' not in h.log(names.SIM_NODE)
    assert np.linalg.norm(h.probe.position - NEAR_GOAL) < 0.1
    pace = stop_sim_and_read_pace(h)
    assert pace['waits'] > 0 and pace['gave_up'] == 0, pace

"""Topic-level test fixture: the three nodes as processes plus a probe node, in the style of
launch_testing (and of ros2cli's tests, which do without it).

Each harness runs on a ROS domain of its own, with a private rclpy ``Context``; the probe spins in
the test's thread only while the test waits for something (a predicate over what the probe has
heard), so there are no fixed sleeps: every wait ends as soon as its condition holds, or fails
with a message after a wall-clock budget.

Lockstep graphs (the default) are checked at :meth:`GraphHarness.close` for lockstep fallbacks:
the controller answers an odometry without the planner's setpoint only when the planner is gone
(``lockstep fallback N`` in its log), so a test that did not kill the planner must end with none,
or its flight may have diverged from the in-process one. Real-time graphs:
``sim={'lockstep': False}``.
"""

from __future__ import annotations

from collections.abc import Callable
import itertools
import os
from pathlib import Path
import time

import rclpy
from rclpy.context import Context

from apf_experiments.graph.flight_monitor import FlightMonitor
from apf_msgs_py import names
from apf_msgs_py.launching import DomainLease, Graph

# Domain ids 100..199 for tests, leased so that parallel runs on this machine never share one;
# the process id spreads the starting point.
TEST_DOMAINS = tuple(range(100, 200))
_NEXT = itertools.count((os.getpid() * 7) % len(TEST_DOMAINS))
CONNECT_TIMEOUT_S = 180.0  # a cold Numba cache: the nodes compile their kernels first


def lease_domain() -> DomainLease:
    """A domain id of its own for the next harness (released by :meth:`GraphHarness.close`)."""
    return DomainLease(TEST_DOMAINS, start=next(_NEXT))


class GraphHarness:
    """A running graph and a probe (:class:`FlightMonitor`) on its domain."""

    def __init__(self, log_dir: Path, sim: dict | None = None, planner: dict | None = None,
                 controller: dict | None = None, record_dir: Path | None = None,
                 view: dict | None = None) -> None:
        self.lease = lease_domain()
        self.domain_id = self.lease.domain_id
        self.graph = Graph(self.domain_id, {'lockstep': True, **(sim or {})}, planner or {},
                           controller or {}, log_dir=log_dir, record_dir=record_dir,
                           view_params=view)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.probe = FlightMonitor('test_probe', context=self.context)
        self.killed: set[str] = set()
        self.ever_killed: set[str] = set()
        self.lockstep = bool(self.graph.nodes[names.SIM_NODE].params.get('lockstep'))

    def start(self) -> None:
        """Start the nodes and wait until the loop runs (odometry and planner status seen)."""
        self.graph.start()
        self.wait_for(lambda: self.probe.odom_count > 0 and bool(self.probe.status.state),
                      CONNECT_TIMEOUT_S, 'the graph to connect')
        if self.graph.record_dir is not None:
            self.wait_for(lambda: any(
                i.node_name == names.RECORDER_NODE
                for i in self.probe.get_subscriptions_info_by_topic(names.ODOM)),
                CONNECT_TIMEOUT_S, 'the recorder to subscribe')

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin the probe until ``predicate()`` holds; fail naming ``what`` after ``timeout_s``
        wall seconds, or at once if a node has died."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            dead = {n: rc for n, rc in self.graph.dead().items() if n not in self.killed}
            if dead:
                raise AssertionError(f'while waiting for {what}: node(s) died {dead}; '
                                     f'logs in {self.graph.log_dir}')
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}; '
                                     f'logs in {self.graph.log_dir}')
            self.probe.spin_once(0.05)

    def kill(self, node: str) -> None:
        """SIGKILL a node, as a crash would."""
        self.killed.add(node)
        self.ever_killed.add(node)
        self.graph.nodes[node].kill()

    def restart(self, node: str) -> None:
        """Start a killed node again."""
        self.killed.discard(node)
        self.graph.start([node])

    def wait_sim_time(self, t_s: float, timeout_s: float = 60.0) -> None:
        """Spin until odometry time reaches ``t_s``."""
        self.wait_for(lambda: self.probe.t_s >= t_s, timeout_s, f'simulated time {t_s:g} s')

    def log(self, node: str) -> str:
        """What a node has written to its log so far."""
        path = self.graph.nodes[node].log_path
        return path.read_text() if path and path.exists() else ''

    def lockstep_fallbacks(self) -> int:
        """How many odometry messages the controller answered without the planner's setpoint
        in lockstep (it logs each one)."""
        return self.log(names.CONTROLLER_NODE).count('lockstep fallback')

    def close(self) -> None:
        """Stop the nodes and the probe; then fail if a lockstep flight whose planner was never
        killed fell back (counted before the stop: a planner that exits first leaves the
        controller a last odometry to answer without it, a fallback of the shutdown)."""
        fallbacks = self.lockstep_fallbacks()
        try:
            self.graph.stop()
        finally:
            self.probe.destroy_node()
            rclpy.try_shutdown(context=self.context)
            self.lease.release()
        if self.lockstep and names.PLANNER_NODE not in self.ever_killed:
            assert fallbacks == 0, (f'{fallbacks} lockstep fallback(s) with a live planner; '
                                    f'logs in {self.graph.log_dir}')


class SwarmHarness:
    """A running multi-vehicle graph (:class:`SwarmGraph`: one simulator, each vehicle's
    planner and controller in ``/uavK``) and one probe per vehicle in its namespace.

    ``alone``: ``(vehicle, node)`` pairs in a process of their own, so that :meth:`kill` can
    kill that node alone. At :meth:`close` a lockstep graph fails if the controller of a
    vehicle whose planner was never killed fell back."""

    def __init__(self, log_dir: Path, scenario: str, vehicles: int,
                 planner: dict | None = None, alone: frozenset = frozenset(),
                 lockstep: bool = True, sim: dict | None = None) -> None:
        from apf_experiments.graph.launch_swarm import vehicle_monitor
        from apf_msgs_py.launching import SwarmGraph

        self.lease = lease_domain()
        self.domain_id = self.lease.domain_id
        self.graph = SwarmGraph(self.domain_id, vehicles,
                                {'scenario': scenario, 'lockstep': lockstep, **(sim or {})},
                                {'workspace.ground_z_m': 0.0, **(planner or {})}, {},
                                log_dir=log_dir, alone=alone)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.probes = [vehicle_monitor(k, 'test_probe', context=self.context)
                       for k in range(vehicles)]
        self.killed: set[str] = set()
        self.planners_killed: set[int] = set()
        self.lockstep = lockstep

    def start(self) -> None:
        """Start the processes and wait until every vehicle's loop runs."""
        self.graph.start()
        self.wait_for(lambda: all(p.odom_count > 0 and bool(p.status.state)
                                  for p in self.probes), CONNECT_TIMEOUT_S,
                      'every vehicle to connect')

    def spin(self, timeout_s: float) -> None:
        self.probes[0].spin_once(timeout_s)
        for p in self.probes[1:]:
            p.spin_once(0.0)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin the probes until ``predicate()`` holds (fail after ``timeout_s`` wall s, or at
        once if a process died that was not killed)."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            dead = {n: rc for n, rc in self.graph.dead().items() if n not in self.killed}
            if dead:
                raise AssertionError(f'while waiting for {what}: process(es) died {dead}; '
                                     f'logs in {self.graph.log_dir}')
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}; '
                                     f'logs in {self.graph.log_dir}')
            self.spin(0.05)

    def kill_planner(self, k: int) -> None:
        """SIGKILL vehicle ``k``'s planner (it must have been placed ``alone``)."""
        name = self.graph.placement[(k, names.PLANNER_NODE)]
        assert self.graph.nodes[name].spec == [e for e in self.graph.nodes[name].spec
                                               if e['node'] == names.PLANNER_NODE], \
            f'{name} carries more than the planner of vehicle {k}'
        self.killed.add(name)
        self.planners_killed.add(k)
        self.graph.nodes[name].kill()

    def lockstep_fallbacks(self, k: int) -> int:
        """Odometry answered without the planner's setpoint by vehicle ``k``'s controller."""
        return self.graph.log_of(k, names.CONTROLLER_NODE).count('lockstep fallback')

    def close(self) -> None:
        fallbacks = {k: self.lockstep_fallbacks(k) for k in range(len(self.probes))}
        try:
            self.graph.stop()
        finally:
            for p in self.probes:
                p.destroy_node()
            rclpy.try_shutdown(context=self.context)
            self.lease.release()
        if self.lockstep:
            live = {k: n for k, n in fallbacks.items() if k not in self.planners_killed and n}
            assert not live, (f'lockstep fallback(s) with a live planner {live}; logs in '
                              f'{self.graph.log_dir}')

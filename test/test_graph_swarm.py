"""Topic-level tests of the multi-vehicle graph over real DDS (lockstep, and one in real time):
one simulator with every vehicle under ``/uavK``, each vehicle's planner and controller in its
namespace, carried by component containers (issue #14).

Budgets are simulated seconds; the wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

import os
import signal
import time

from graph_harness import SwarmHarness
import numpy as np
import pytest

from apf_experiments.graph.launch_swarm import min_separation_m
from apf_experiments.sim.runner import FlightSetup
from apf_experiments.sim.swarm_runner import fly_swarm
from apf_msgs_py import names
from apf_msgs_py.core.progress import FlightState
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.fields import Method
from quad_sim.core.scenario import builtin_scenario

SCENARIO = 'swap_4'
WALL_LIMIT_S = 600.0
RADIUS_M = QuadrotorParams().vehicle_radius_m
KILLED = 1  # uav2
KILL_AT_S = 2.0
HOLD_WINDOW_S = 3.0
HOLD_DRIFT_TOL_M = 0.3
HOLD_BRAKE_S = 1.5  # time the vehicle gets to brake onto its hold point (as test_graph)
TIME_TOL_S = 0.1  # the graph's arrival times against the in-process runner's


@pytest.fixture
def swarm(tmp_path):
    made: list[SwarmHarness] = []

    def make(**kwargs) -> SwarmHarness:
        h = SwarmHarness(tmp_path / f'swarm{len(made)}', SCENARIO, 4, {'method': 'robust'},
                         **kwargs)
        made.append(h)
        h.start()
        return h

    yield make
    for h in made:
        h.close()


def goals() -> list[np.ndarray]:
    return [np.array(t.goal) for t in builtin_scenario(SCENARIO).tests[0].tasks]


def test_swap_4_reaches_apart_as_in_process(swarm) -> None:
    h = swarm()
    for p, g in zip(h.probes, goals(), strict=True):
        p.send_goal(g)
    h.wait_for(lambda: all(p.state is FlightState.REACHED for p in h.probes), WALL_LIMIT_S,
               'every vehicle to reach')
    sep = min_separation_m(h.probes)
    assert sep > 2.0 * RADIUS_M
    test = builtin_scenario(SCENARIO).tests[0]
    ref = fly_swarm([t.start for t in test.tasks], [t.goal for t in test.tasks],
                    builtin_scenario(SCENARIO).obstacles,
                    FlightSetup(method=Method.ROBUST, time_limit_s=60.0))
    assert ref.reached
    for p, v in zip(h.probes, ref.vehicles, strict=True):
        assert p.time_to_goal_s == pytest.approx(v.time_to_goal_s, abs=TIME_TOL_S)
    assert sep == pytest.approx(ref.min_separation_m, abs=0.05)


def test_killed_planner_holds_and_the_others_reach(swarm) -> None:
    h = swarm(alone=frozenset({(KILLED, names.PLANNER_NODE)}))
    for p, g in zip(h.probes, goals(), strict=True):
        p.send_goal(g)
    victim = h.probes[KILLED]
    h.wait_for(lambda: victim.t_s >= KILL_AT_S, WALL_LIMIT_S, f't={KILL_AT_S} s')
    h.kill_planner(KILLED)
    # Its controller answers without setpoints once DDS has dropped the planner, then holds.
    h.wait_for(lambda: h.lockstep_fallbacks(KILLED) > 0 and 'no setpoint for' in
               h.graph.log_of(KILLED, names.CONTROLLER_NODE), WALL_LIMIT_S, 'uav2 to hold')
    t0 = victim.t_s + HOLD_BRAKE_S
    h.wait_for(lambda: victim.t_s >= t0, WALL_LIMIT_S, 'the brake')
    held = victim.position.copy()
    others = [p for k, p in enumerate(h.probes) if k != KILLED]
    h.wait_for(lambda: all(p.state is FlightState.REACHED for p in others), WALL_LIMIT_S,
               'the others to reach')
    traj = victim.trajectory()
    window = traj[traj[:, 0] >= t0]
    drift = np.linalg.norm(window[:, 1:4] - held, axis=1)
    print(f'uav2 held {held.round(3).tolist()} from t={t0:.2f} s to t={window[-1, 0]:.2f} s: '
          f'drift max {drift.max():.3f} m, speed at t0 {np.linalg.norm(window[0, 4:7]):.3f} m/s')
    assert drift.max() < HOLD_DRIFT_TOL_M, f'uav2 drifted {drift.max():.3f} m while holding'
    assert window[-1, 0] - t0 >= HOLD_WINDOW_S
    assert victim.state is not FlightState.REACHED
    assert min_separation_m(h.probes) > 2.0 * RADIUS_M
    for k in range(len(h.probes)):
        if k != KILLED:
            assert h.lockstep_fallbacks(k) == 0


STALL_S = 1.0          # wall s one controller is stopped: ten ESC timeouts at x1
ANSWER_WAIT_S = 10.0   # the simulator's answer wait, well over the stall


def test_a_real_time_swarm_waits_for_every_vehicle_and_times_out_each_alone(tmp_path) -> None:
    """Real time, two vehicles: one vehicle's controller stopped (SIGSTOP) for longer than the
    ESC timeout stops simulated time for both (every vehicle's answer is waited for), no ESC
    timeout, both reach; then that controller killed: its vehicle's ESC timeout alone (the
    other keeps its rotors), and its vehicle comes down."""
    slow = 1  # uav2
    h = SwarmHarness(tmp_path / 'swarm', 'swap_2', 2, {'method': 'robust'},
                     alone=frozenset({(slow, names.CONTROLLER_NODE)}), lockstep=False,
                     sim={'real_time_answer_wait_s': ANSWER_WAIT_S})
    try:
        h.start()
        sim_log = h.graph.nodes[names.SIM_NODE].log_path
        assert sim_log is not None
        test = builtin_scenario('swap_2').tests[0]
        for p, t in zip(h.probes, test.tasks, strict=True):
            p.send_goal(np.array(t.goal))
        h.wait_for(lambda: all(p.t_s > 0.5 for p in h.probes), WALL_LIMIT_S, 't = 0.5 s')
        name = h.graph.placement[(slow, names.CONTROLLER_NODE)]
        proc = h.graph.nodes[name].process
        assert proc is not None
        before = [p.t_s for p in h.probes]
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            until = time.monotonic() + STALL_S  # (the stall; the probes listen meanwhile)
            h.wait_for(lambda: time.monotonic() > until, WALL_LIMIT_S, 'the stall')
            during = [p.t_s for p in h.probes]
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        assert all(d - b < 0.1 for b, d in zip(before, during, strict=True)), (before, during)
        h.wait_for(lambda: all(p.state is FlightState.REACHED for p in h.probes), WALL_LIMIT_S,
                   'both vehicles to reach after the stall')
        assert 'ESC timeout' not in sim_log.read_text()
        assert min_separation_m(h.probes) > 2.0 * RADIUS_M
        # Killed: after the answer wait, time goes on; that vehicle's rotors alone are cut.
        z0 = float(h.probes[slow].position[2])
        h.killed.add(name)
        h.graph.nodes[name].kill()
        h.wait_for(lambda: 'ESC timeout' in sim_log.read_text(), WALL_LIMIT_S,
                   'the ESC timeout of uav2')
        h.wait_for(lambda: h.probes[slow].position[2] < z0 - 1.0, WALL_LIMIT_S,
                   'uav2 to come down')
        log = sim_log.read_text()
        assert 'uav2: ESC timeout' in log and 'uav1: ESC timeout' not in log, log[-3000:]
        assert np.linalg.norm(h.probes[0].position - np.array(test.tasks[0].goal)) < 0.2
    finally:
        h.close()

"""Topic-level tests of the multi-vehicle graph over real DDS (lockstep): one simulator with
every vehicle under ``/uavK``, each vehicle's planner and controller in its namespace, carried
by component containers (issue #14).

Budgets are simulated seconds; the wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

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

"""The ground over real DDS (lockstep): a landed take-off to the goal, and a crash that the
simulator reports on ``sim_status`` and then lies still (issue 12, item 1).

Each test waits on what the probe hears (``sim_status``, odometry, the planner's status), never
on fixed sleeps; the wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

import numpy as np
import pytest

from apf_experiments.sim.runner import FlightSetup, fly
from apf_msgs_py.core.progress import FlightState, Outcome
from apf_planner.core.fields import Method
from apf_planner.core.params import ApfParams
from quad_sim.core.params import CRASH_SPEED_M_S
from quad_sim.core.scenario import builtin_scenario

WALL_LIMIT_S = 300.0
TAKEOFF_BUDGET_S = 30.0
# A braking model the vehicle cannot follow (as test_ground's dive): from 40 m to the lowest goal.
DIVE_APF = {'attractive_gain_1_s': 5.0, 'max_speed_m_s': 10.0, 'robust_brake_accel_m_s2': 50.0,
            'robust_response_s': 0.0}
DIVE_START = [6.0, 6.0, 40.0]
DIVE_GOAL = np.array([6.0, 6.0, 0.68])


def test_graph_takes_off_from_the_ground_and_reaches_the_goal(harnesses):
    sc = builtin_scenario('takeoff')
    test = sc.tests[0]
    h = harnesses(sim={'scenario': 'takeoff'},
                planner={'method': sc.method, 'workspace.ground_z_m': sc.ground_z_m})
    h.wait_for(lambda: h.probe.sim_status.state == 'LANDED', 30.0, 'sim_status LANDED')
    np.testing.assert_allclose(h.probe.position, test.start, atol=1e-9)
    h.probe.send_goal(test.goal)
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.state is FlightState.REACHED
               or h.probe.t_s - t0 > TAKEOFF_BUDGET_S, WALL_LIMIT_S, 'the goal')
    assert h.probe.state is FlightState.REACHED, f'not reached within {TAKEOFF_BUDGET_S} s'
    assert h.probe.sim_status.state == 'FLYING' and not h.probe.sim_status.crashed
    traj = h.probe.trajectory()
    assert traj[:, 3].min() >= sc.ground_z_m
    ref = fly(test.start, test.goal, sc.obstacles,
              FlightSetup(method=Method.parse(sc.method), ground_z_m=sc.ground_z_m))
    assert ref.outcome is Outcome.REACHED
    assert 'CRASHED' not in h.log('quad_sim')


def test_graph_crash_is_reported_once_and_the_vehicle_lies_on_the_ground(harnesses):
    apf = ApfParams(**DIVE_APF)
    ref = fly(DIVE_START, DIVE_GOAL, builtin_scenario('demo').obstacles,
              FlightSetup(apf=apf, time_limit_s=30.0))
    assert ref.outcome is Outcome.CRASHED  # the in-process runner says so too
    h = harnesses(sim={'scenario': 'demo', 'start_position': DIVE_START},
                planner={'method': 'new', **{f'apf.{k}': v for k, v in DIVE_APF.items()}})
    h.wait_for(lambda: h.probe.sim_status.state == 'FLYING', 30.0, 'sim_status FLYING')
    h.probe.send_goal(DIVE_GOAL)
    h.wait_for(lambda: h.probe.sim_status.crashed, WALL_LIMIT_S, 'sim_status CRASHED')
    impact = h.probe.sim_status.ground_impact_m_s
    assert impact is not None and CRASH_SPEED_M_S < impact < 20.0
    assert impact == pytest.approx(ref.ground_impact_m_s, abs=1.0)
    # The simulator stays up, time goes on and the vehicle does not move from the ground.
    t_crash = h.probe.t_s
    h.wait_sim_time(t_crash + 1.0, timeout_s=WALL_LIMIT_S)
    assert h.probe.position[2] == 0.0
    tail = h.probe.trajectory()
    assert np.all(tail[tail[:, 0] > t_crash + 0.1, 3] == 0.0)
    log = h.log('quad_sim')
    assert log.count('CRASHED at t=') == 1 and 'ground impact at' in log

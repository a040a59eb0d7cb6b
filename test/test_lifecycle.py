"""Managed nodes over real DDS (apf_msgs_py.lifecycle): the lifecycle services of every node,
the planner deactivated mid-flight (the controller holds) and activated again (the flight goes
on), the launcher's ordered bring-up and a node that cannot start named with its reason.

Each test waits on what it hears (service answers, odometry time, log lines), never on fixed
sleeps; the wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

from graph_harness import GraphHarness, lease_domain
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
from test_faults import Launch

from apf_msgs_py import names
from apf_msgs_py.core.progress import FlightState

DEMO_GOAL = np.array([2.0, -2.0, 2.0])
WALL_LIMIT_S = 180.0
BUDGET_S = 30.0
BRAKE_S = 1.5
HOLD_WINDOW_S = 3.0
HOLD_DRIFT_TOL_M = 0.3


def request(h: GraphHarness, srv_type, service: str, req):
    client = h.probe.create_client(srv_type, service)
    try:
        h.wait_for(client.service_is_ready, 30.0, f'the {service} service')
        future = client.call_async(req)
        h.wait_for(future.done, 30.0, f'{service} to answer')
        return future.result()
    finally:
        h.probe.destroy_client(client)


def state_of(h: GraphHarness, node: str) -> str:
    """``ros2 lifecycle get /<node>``: the state's label."""
    return request(h, GetState, f'/{node}/get_state', GetState.Request()).current_state.label


def change(h: GraphHarness, node: str, transition: int) -> bool:
    """``ros2 lifecycle set /<node> <transition>``: whether it succeeded."""
    return request(h, ChangeState, f'/{node}/change_state',
                   ChangeState.Request(transition=Transition(id=transition))).success


def test_deactivating_the_planner_makes_the_controller_hold_and_activating_resumes(harnesses):
    h = harnesses()
    for node in (names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE):
        assert state_of(h, node) == 'active', node  # autostart: a graph run without a manager
    h.probe.send_goal(DEMO_GOAL)
    h.wait_for(lambda: h.probe.status.state == FlightState.TRACKING.name, 30.0, 'tracking')
    h.wait_sim_time(h.probe.t_s + 2.0)
    # Its cmd_vel publisher goes, as a killed planner's does: the lockstep controller answers
    # without it (a fallback the harness must not count as a fault of a live planner).
    h.ever_killed.add(names.PLANNER_NODE)
    assert change(h, names.PLANNER_NODE, Transition.TRANSITION_DEACTIVATE)
    assert state_of(h, names.PLANNER_NODE) == 'inactive'
    h.wait_for(lambda: 'no setpoint for' in h.log(names.CONTROLLER_NODE), 60.0,
               'the controller to hold')
    t_hold = h.probe.t_s
    h.wait_sim_time(t_hold + BRAKE_S + HOLD_WINDOW_S)
    samples = np.asarray(h.probe.samples)
    window = samples[samples[:, 0] >= t_hold + BRAKE_S]
    drift = float(np.max(np.linalg.norm(window[:, 1:4] - window[0, 1:4], axis=1)))
    assert drift < HOLD_DRIFT_TOL_M, f'drift {drift:.3f} m while the planner is inactive'
    assert h.probe.state is not FlightState.REACHED
    assert change(h, names.PLANNER_NODE, Transition.TRANSITION_ACTIVATE)
    h.wait_for(lambda: 'setpoints resumed' in h.log(names.CONTROLLER_NODE).split(
        'no setpoint for')[-1], 60.0, 'the controller to follow the planner again')
    t0 = h.probe.t_s
    h.wait_for(lambda: h.probe.state is FlightState.REACHED or h.probe.t_s - t0 > BUDGET_S,
               WALL_LIMIT_S, 'the goal')
    assert h.probe.state is FlightState.REACHED


def test_the_launcher_brings_the_graph_up_in_order_then_sends_the_goal(tmp_path):
    lease = lease_domain()
    try:
        launch = Launch('--fast', '--goal', *map(str, DEMO_GOAL), '--exit-on-reached',
                        '--domain-id', str(lease.domain_id), '--out', str(tmp_path),
                        '--timeout', str(WALL_LIMIT_S))
        rc = launch.finish(WALL_LIMIT_S + 30.0)
    finally:
        lease.release()
    out = launch.output
    assert rc == 0, out
    ready = out.index('graph ready')
    assert 'apf_planner, quad_controller, quad_sim configured and active' in out
    assert ready < out.index('goal [2.0, -2.0, 2.0] sent')
    for node in (names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE):
        log = (tmp_path / 'logs' / f'{node}.log').read_text()
        assert 'waiting for a lifecycle manager' in log and 'configured' in log, node
        assert log.index('configured') < log.index('] active') if '] active' in log else True
    sim = (tmp_path / 'logs' / f'{names.SIM_NODE}.log').read_text()
    assert sim.index('active') < sim.index('simulated time starts')


def test_a_node_that_cannot_start_is_named_with_its_reason(tmp_path):
    lease = lease_domain()
    try:
        launch = Launch('--fast', '--goal', *map(str, DEMO_GOAL), '--domain-id',
                        str(lease.domain_id), '--out', str(tmp_path), '--param',
                        'apf_planner:apf.max_speed_m_s=-1.0', '--timeout', str(WALL_LIMIT_S))
        rc = launch.finish(WALL_LIMIT_S + 30.0)
    finally:
        lease.release()
    assert rc == 2, launch.output
    assert 'node apf_planner died with exit code 1' in launch.output
    assert 'max_speed_m_s' in launch.output.split('node apf_planner died')[-1]
    assert 'sent' not in launch.output

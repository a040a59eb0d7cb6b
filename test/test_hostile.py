"""Hostile input over real topics, in REAL-TIME mode (the simulator's default, ``lockstep`` off):
while the graph flies, :mod:`apf_experiments.graph.hostile` floods every input topic
(``goal_pose``,
``obstacles``, ``cmd_vel``, ``cmd_rotor_speeds``) with invalid messages at 200 Hz for a few
seconds. The vehicle must fly on as without it: odometry finite, the vehicle inside the
workspace and above z = 0, every refusal counted (the planner's status, the nodes' logs and
their final reports) and rate-limited, and the goal reached afterwards.

No wall-clock figure is asserted (the machine is shared); the timing under the flood is
``make bench --graph``'s ``graph_hostile_on_time_pct``.
"""

from __future__ import annotations

from pathlib import Path
import re

from diagnostic_msgs.msg import DiagnosticArray
from graph_harness import GraphHarness
import numpy as np
import pytest

from apf_experiments.graph.hostile import start_hostile
from apf_msgs_py import names, qos
from apf_msgs_py.core.progress import FlightState
from apf_msgs_py.throttled_log import PERIOD_S, reason_key
from apf_planner.core.params import WorkspaceParams
from quad_sim.core.scenario import builtin_scenario

FLOOD_S = 4.0
# A node's log line (the default RCUTILS console format: severity, wall stamp, name, message).
LOG_LINE = re.compile(r'^\[(?P<severity>[A-Z]+)\] \[(?P<stamp>\d+\.\d+)\] \[[^\]]+\]: '
                      r'(?P<message>.*)$', re.MULTILINE)
SUPPRESSED = re.compile(r' \(\d+ more like it suppressed since the last such line\)$')
STAMP_SLACK_S = 0.05  # between the throttle's clock read and the log's stamp
FLIGHT_TIMEOUT_S = 240.0  # wall: real time on a loaded two-core machine


def test_a_flood_of_invalid_input_is_refused_and_the_goal_is_reached(tmp_path: Path) -> None:
    scenario = builtin_scenario('demo')
    goal = scenario.tests[0].goal
    harness = GraphHarness(tmp_path / 'logs', sim={'lockstep': False})
    statuses: list[dict[str, str]] = []
    harness.probe.hot_path.subscribe(
        DiagnosticArray, names.PLANNER_STATUS,
        lambda m: statuses.append({kv.key: kv.value for kv in m.status[0].values}), qos.STATUS)
    flood = None
    try:
        harness.start()
        probe = harness.probe
        probe.send_goal(goal)
        harness.wait_for(lambda: probe.status.state == 'TRACKING', 120.0, 'tracking')
        flood = start_hostile(harness.graph.env, duration_s=FLOOD_S)
        harness.wait_for(lambda: flood.poll() is not None, 120.0, 'the flood to end')
        out, err = flood.communicate()
        assert flood.returncode == 0, err
        sent = dict(re.findall(r'(\w+)=(\d+)', out))
        assert set(sent) == {names.GOAL_POSE, names.OBSTACLES, names.CMD_VEL,
                             names.CMD_ROTOR_SPEEDS}, out
        assert all(int(n) > 100 for n in sent.values()), out
        harness.wait_for(lambda: probe.state is FlightState.REACHED, FLIGHT_TIMEOUT_S,
                         'the goal after the flood')
        harness.wait_for(lambda: bool(statuses) and 'refused_obstacles' in statuses[-1], 30.0,
                         'a status with the refusal counts')
        status = statuses[-1]
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        harness.close()

    traj = harness.probe.trajectory()
    assert len(traj) > 100 and np.all(np.isfinite(traj))
    box = WorkspaceParams()
    assert np.all(np.abs(traj[:, 1:3]) <= box.half_width_m)
    assert np.all(traj[:, 3] > 0.0) and np.all(traj[:, 3] <= box.max_altitude_m)
    assert float(np.linalg.norm(traj[-1, 1:4] - goal)) < 0.2
    # Counted: the planner's status (goals and markers), the controller's and the simulator's
    # final reports (setpoints, rotor commands).
    assert int(status['refused_goal_pose']) > 0 and int(status['refused_obstacles']) > 0
    planner, controller, sim = (harness.log(n) for n in (
        names.PLANNER_NODE, names.CONTROLLER_NODE, names.SIM_NODE))
    cmd_vel = re.search(r'refused: .*cmd_vel (\d+)', controller)
    rotors = re.search(r'refused: .*cmd_rotor_speeds (\d+)', sim)
    assert cmd_vel and int(cmd_vel.group(1)) > 0, controller[-2000:]
    assert rotors and int(rotors.group(1)) > 0, sim[-2000:]
    # Said, with the reasons, and rate-limited: at most about a line a second per reason.
    for text, log in (('goal refused', planner), ('obstacles array refused whole', planner),
                      ('obstacle marker', planner), ('setpoint refused', controller),
                      ('rotor command refused', sim)):
        assert text in log, f'{text!r} not in the log:\n{log[-2000:]}'
    assert 'suppressed since the last such line' in planner + controller + sim
    # The documented rate, whatever the machine's flooding speed: two lines of one node and
    # one reason (the message with its values and the suppression count taken out) are at
    # least PERIOD_S apart by the log's own stamps.
    lines = 0
    for log in (planner, controller, sim):
        last: dict[str, float] = {}
        for m in LOG_LINE.finditer(log):
            text = SUPPRESSED.sub('', m['message'])
            if 'refused' not in text:
                continue
            lines += 1
            key, t = reason_key(text), float(m['stamp'])
            assert key not in last or t - last[key] >= PERIOD_S - STAMP_SLACK_S, \
                (f'two refusal lines {t - last[key]:.3f} s apart: {text}')
            last[key] = t
    assert lines > 0
    # The goal the planner flies is the valid one, never a refused one.
    assert [float(v) for v in status['goal'].split()] == pytest.approx(list(goal))

"""``/diagnostics`` (apf_msgs_py.diagnostics): the frequency rule, and every node of a real-time
graph over real DDS, a starved stream going WARN and back to OK.

The graph test waits on what it hears (``/diagnostics``, odometry time), never on fixed sleeps;
the wall-clock limits only catch a hung graph.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest

from apf_msgs_py import names, qos
from apf_msgs_py.diagnostics import (
    DIAGNOSTICS_TOPIC,
    NO_EVENTS,
    NOT_STARTED,
    OK,
    TOO_HIGH,
    TOO_LOW,
    Stream,
)

WALL_LIMIT_S = 180.0


def _window(stream: Stream, t0: float, t1: float, events: int):
    for _ in range(events):
        stream.tick()
    return stream.judge(t1)


def test_the_frequency_rule_says_what_diagnostic_updater_says() -> None:
    s = Stream('odometry', 250.0, from_start=True)
    assert s.judge(0.0)[:2] == (DiagnosticStatus.ERROR, NO_EVENTS)  # the first look: no window
    assert _window(s, 0.0, 1.0, 250)[:2] == (DiagnosticStatus.OK, OK)
    assert _window(s, 1.0, 2.0, 226)[:2] == (DiagnosticStatus.OK, OK)   # within 10 %
    assert _window(s, 2.0, 3.0, 224)[:2] == (DiagnosticStatus.WARN, TOO_LOW)
    assert _window(s, 3.0, 4.0, 300)[:2] == (DiagnosticStatus.WARN, TOO_HIGH)
    assert _window(s, 4.0, 5.0, 0) == (DiagnosticStatus.ERROR, NO_EVENTS, 0.0)
    level, message, rate = _window(s, 5.0, 5.5, 125)
    assert (level, message) == (DiagnosticStatus.OK, OK) and rate == pytest.approx(250.0)
    # Time did not move (a paused simulator): the last verdict is kept.
    assert _window(s, 5.5, 5.5, 0)[:2] == (DiagnosticStatus.OK, OK)


def test_a_stream_expected_once_begun_is_not_started_until_its_first_event() -> None:
    s = Stream('setpoints', 50.0, from_start=False)
    s.judge(0.0)
    assert _window(s, 0.0, 1.0, 0)[:2] == (DiagnosticStatus.OK, NOT_STARTED)
    assert _window(s, 1.0, 2.0, 50)[:2] == (DiagnosticStatus.OK, OK)
    assert _window(s, 2.0, 3.0, 0)[:2] == (DiagnosticStatus.ERROR, NO_EVENTS)


def test_a_stream_needs_a_positive_rate() -> None:
    with pytest.raises(ValueError, match='expected_hz must be finite and > 0'):
        Stream('x', 0.0, from_start=True)


def test_every_node_reports_and_a_starved_setpoint_stream_warns_then_recovers(harnesses):
    h = harnesses(sim={'lockstep': False})
    heard: dict[str, DiagnosticStatus] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            heard[status.name] = status

    h.probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diagnostics, qos.STATUS)
    setpoints = f'/{names.CONTROLLER_NODE}: setpoints frequency'

    def level(name: str) -> bytes | None:
        status = heard.get(name)
        return None if status is None else status.level

    h.probe.send_goal(np.array([2.0, -2.0, 2.0]))  # latched: a restarted planner gets it
    h.wait_for(lambda: level(setpoints) == DiagnosticStatus.OK and
               heard[setpoints].message == OK, 60.0, 'the setpoints at their rate')
    expected = {f'/{node}: {stream} frequency' for node, stream in (
        (names.SIM_NODE, 'odometry'), (names.SIM_NODE, 'rotor commands'),
        (names.PLANNER_NODE, 'odometry'), (names.PLANNER_NODE, 'setpoints'),
        (names.CONTROLLER_NODE, 'odometry'), (names.CONTROLLER_NODE, 'rotor commands'))}
    expected |= {f'/{node}: state' for node in (names.SIM_NODE, names.PLANNER_NODE,
                                                  names.CONTROLLER_NODE)}
    h.wait_for(lambda: expected <= set(heard), 30.0, 'every node and stream')
    assert all(heard[n].hardware_id == '/' for n in expected)
    planner = {kv.key: kv.value for kv in heard[f'/{names.PLANNER_NODE}: state'].values}
    assert planner['state'] == 'FLYING' and 'flight' in planner
    controller = {kv.key: kv.value for kv in heard[f'/{names.CONTROLLER_NODE}: state'].values}
    assert controller['deadline_misses'] == '0'

    h.kill(names.PLANNER_NODE)
    h.wait_for(lambda: level(setpoints) in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR),
               30.0, 'the starved setpoint stream to warn')
    assert heard[setpoints].message in (TOO_LOW, NO_EVENTS)
    h.restart(names.PLANNER_NODE)
    h.wait_for(lambda: level(setpoints) == DiagnosticStatus.OK and
               heard[setpoints].message == OK, WALL_LIMIT_S, 'the setpoints back at their rate')

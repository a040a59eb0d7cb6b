"""The vehicle's state machine (apf_planner.core.operations), without ROS: every command from
every state it is refused in changes nothing, and the accepted ones go where the reference
(docs/reference/services.md) says."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from apf_msgs_py.core.vehicle import STATE_SIZE
from apf_planner.core.operations import AIRBORNE, Mode, Operations, braking_point

DECEL = 2.0
GROUND = 0.0


def state(p=(0.0, 0.0, 2.0), v=(0.0, 0.0, 0.0)) -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    s[0:3], s[3:6] = p, v
    return s


def in_mode(mode: Mode) -> Operations:
    """An Operations in ``mode``, reached by commands."""
    ops = Operations(landed=True)
    if mode is Mode.LANDED:
        return ops
    if mode is Mode.CRASHED:
        ops.sim_state('CRASHED')
        return ops
    if mode is Mode.EMERGENCY:
        ops.emergency_stop()
        ops.sim_state('FLYING')  # still falling
        return ops
    assert ops.takeoff(state((0, 0, 0)), GROUND, 1.0)[0]
    if mode is Mode.TAKING_OFF:
        return ops
    if mode is Mode.HOVERING:
        ops.reached()
        return ops
    assert ops.fly([np.array([5.0, 0.0, 2.0])]) == ''
    if mode is Mode.FLYING:
        return ops
    if mode is Mode.HOLDING:
        assert ops.hold(state(v=(1.0, 0.0, 0.0)), DECEL)[0]
        return ops
    assert ops.land(state(), DECEL, 0.5)[0]
    return ops


def test_braking_point_is_where_constant_deceleration_stops():
    p = braking_point(state((1.0, 2.0, 3.0), (2.0, 0.0, -1.0)), 2.0)
    np.testing.assert_allclose(p, [1.0 + 1.0, 2.0, 3.0 - 0.25])


def test_a_landed_start_takes_off_to_the_height_and_hovers():
    ops = Operations(landed=True)
    ok, message = ops.takeoff(state((1.0, 2.0, 0.0)), GROUND, 1.5)
    assert ok and ops.mode is Mode.TAKING_OFF and 'taking off' in message
    np.testing.assert_array_equal(ops.target, [1.0, 2.0, 1.5])
    assert ops.judged and not ops.reached()
    assert ops.mode is Mode.HOVERING and ops.goal is None
    np.testing.assert_array_equal(ops.target, [1.0, 2.0, 1.5])


def test_a_mission_moves_on_at_each_reached_waypoint_and_holds_the_last():
    ops = in_mode(Mode.HOVERING)
    wps = [np.array([k, 0.0, 2.0]) for k in range(3)]
    assert ops.fly(wps) == ''
    assert [ops.reached() for _ in range(3)] == [True, True, False]
    assert ops.mode is Mode.HOVERING and ops.index == 2
    np.testing.assert_array_equal(ops.target, wps[2])
    assert ops.judged  # a reached goal hovered over stays judged (REACHED is sticky)


def test_hold_keeps_the_goal_and_resume_continues_it():
    ops = in_mode(Mode.FLYING)
    goal = ops.target.copy()
    ok, message = ops.hold(state(v=(2.0, 0.0, 0.0)), DECEL)
    assert ok and ops.mode is Mode.HOLDING and 'resume continues' in message
    np.testing.assert_allclose(ops.target, [1.0, 0.0, 2.0])  # the braking point
    np.testing.assert_array_equal(ops.goal, goal)
    assert not ops.judged
    ok, _ = ops.resume()
    assert ok and ops.mode is Mode.FLYING
    np.testing.assert_array_equal(ops.target, goal)


def test_cancel_drops_the_goal_and_hovers_at_the_braking_point():
    ops = in_mode(Mode.FLYING)
    ok, message = ops.cancel(state(v=(0.0, 2.0, 0.0)), DECEL)
    assert ok and 'dropped' in message and ops.mode is Mode.HOVERING and ops.goal is None
    np.testing.assert_allclose(ops.target, [0.0, 1.0, 2.0])
    assert not ops.cancel(state(), DECEL)[0]


def test_land_touches_down_on_the_simulators_word_and_turns_the_rotors_off():
    ops = in_mode(Mode.LANDING)
    assert ops.target is None and not ops.rotors_off
    assert ops.sim_state('FLYING') == ''
    assert 'touchdown' in ops.sim_state('LANDED')
    assert ops.mode is Mode.LANDED and ops.rotors_off


def test_land_touches_down_at_rest_on_the_ground_without_a_simulator():
    ops = in_mode(Mode.LANDING)
    assert ops.state(state((0, 0, 0.5), (0, 0, -0.5)), GROUND) == ''
    assert 'touchdown' in ops.state(state((0, 0, 0.01), (0, 0, -0.05)), GROUND)
    assert ops.mode is Mode.LANDED


def test_emergency_stop_turns_the_rotors_off_and_only_takeoff_on_the_ground_leaves_it():
    ops = in_mode(Mode.FLYING)
    ops.sim_state('FLYING')
    ok, message = ops.emergency_stop()
    assert ok and 'EMERGENCY STOP' in message and ops.rotors_off and ops.goal is None
    assert 'emergency stop' in ops.fly([np.array([1.0, 0.0, 2.0])])
    ok, message = ops.takeoff(state(), GROUND, 1.0)
    assert not ok and 'still falling' in message
    ops.sim_state('LANDED')
    assert ops.mode is Mode.EMERGENCY  # on the ground, still stopped
    ok, _ = ops.takeoff(state((0, 0, 0)), GROUND, 1.0)
    assert ok and ops.mode is Mode.TAKING_OFF and not ops.rotors_off


def test_a_crash_ends_everything():
    ops = in_mode(Mode.FLYING)
    assert 'CRASHED' in ops.sim_state('CRASHED')
    assert ops.mode is Mode.CRASHED and ops.rotors_off and ops.goal is None
    assert 'crashed' in ops.fly([np.array([1.0, 0.0, 2.0])])
    assert ops.emergency_stop()[0] and ops.mode is Mode.CRASHED


REFUSED = [
    ('takeoff', Mode.TAKING_OFF), ('takeoff', Mode.HOVERING), ('takeoff', Mode.FLYING),
    ('takeoff', Mode.HOLDING), ('takeoff', Mode.LANDING), ('takeoff', Mode.CRASHED),
    ('takeoff', Mode.EMERGENCY),
    ('land', Mode.LANDED), ('land', Mode.EMERGENCY), ('land', Mode.CRASHED),
    ('hold', Mode.LANDED), ('hold', Mode.EMERGENCY), ('hold', Mode.CRASHED),
    ('resume', Mode.LANDED), ('resume', Mode.TAKING_OFF), ('resume', Mode.HOVERING),
    ('resume', Mode.FLYING), ('resume', Mode.LANDING), ('resume', Mode.EMERGENCY),
    ('resume', Mode.CRASHED),
    ('cancel', Mode.LANDED), ('cancel', Mode.HOVERING), ('cancel', Mode.EMERGENCY),
    ('cancel', Mode.CRASHED),
]


@pytest.mark.parametrize(('verb', 'mode'), REFUSED)
def test_a_refused_command_says_why_and_changes_nothing(verb, mode):
    ops = in_mode(mode)
    before = copy.deepcopy(ops.__dict__)
    args = {'takeoff': (state(), GROUND, 1.0), 'land': (state(), DECEL, 0.5),
            'hold': (state(), DECEL), 'resume': (), 'cancel': (state(), DECEL)}[verb]
    ok, message = getattr(ops, verb)(*args)
    assert not ok and message
    after = ops.__dict__
    assert before.keys() == after.keys()
    for key, value in before.items():
        if isinstance(value, np.ndarray) or isinstance(after[key], np.ndarray):
            np.testing.assert_array_equal(value, after[key])
        elif key == 'waypoints':
            assert len(value) == len(after[key])
        else:
            assert value == after[key], key


def test_every_airborne_mode_can_land_and_hold_or_says_it_already_does():
    for mode in AIRBORNE:
        assert in_mode(mode).land(state(), DECEL, 0.5)[0], mode
        assert in_mode(mode).hold(state(), DECEL)[0], mode

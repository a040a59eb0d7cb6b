"""The reached/stuck rule and the outcome classification (``apf_msgs_py.core.progress``).

The rule is docs/design.md §6: reached after ``hold_s`` at the goal at rest without a break (the
time to goal is when that hold began); stuck after ``stuck_window_s`` without an improvement of
``stuck_progress_m``; reached is sticky, stuck is not. The samples below are spaced by
``DT_S`` = 1/8 s (exact in binary), so "after" and "at" are exact comparisons.
"""

import math

import numpy as np
import pytest

from apf_msgs_py.core import progress as pg
from apf_msgs_py.core.progress import (
    FlightState,
    Outcome,
    ProgressRule,
    ReachMonitor,
    classify_outcome,
    outcome_code,
)

DT_S = 0.125
RULE = ProgressRule(goal_tolerance_m=0.1, speed_tolerance_m_s=0.1, hold_s=1.0,
                    stuck_window_s=5.0, stuck_progress_m=0.05)
AT_GOAL_M = 0.05       # inside goal_tolerance_m
AT_REST_M_S = 0.05     # under speed_tolerance_m_s
FAR_M = 3.0


def _monitor(t0_s: float = 0.0, rule: ProgressRule = RULE) -> ReachMonitor:
    m = ReachMonitor(rule)
    m.reset(t0_s)
    return m


def _feed(m: ReachMonitor, samples):
    """Feed ``(t_s, distance_m, speed_m_s)`` samples; the states returned."""
    return [m.update(t, d, v) for t, d, v in samples]


def _times(t0_s: float, t1_s: float):
    """Sample times t0, t0 + DT_S, ... up to and including t1."""
    return [t0_s + k * DT_S for k in range(round((t1_s - t0_s) / DT_S) + 1)]


# --- reached --------------------------------------------------------------------------------

def test_reached_only_once_the_hold_is_complete():
    m = _monitor()
    hold_start_s = 2.0
    _feed(m, [(t, FAR_M - t, 1.0) for t in _times(0.0, 1.875)])
    states = _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(hold_start_s, 3.0)])
    # 2.0 .. 2.875: still holding; 3.0 = 2.0 + hold_s: reached.
    assert states[:-1] == [FlightState.TRACKING] * (len(states) - 1)
    assert states[-1] is FlightState.REACHED
    assert m.time_to_goal_s == hold_start_s


def test_at_the_goal_but_too_fast_is_not_a_hold():
    m = _monitor()
    states = _feed(m, [(t, AT_GOAL_M, 0.2) for t in _times(0.0, 3.0)])
    assert FlightState.REACHED not in states
    assert m.time_to_goal_s is None


def test_a_break_in_the_hold_restarts_it_and_time_to_goal_is_the_new_start():
    m = _monitor()
    _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(1.0, 1.875)])  # 0.875 s of hold
    assert m.update(2.0, AT_GOAL_M, 0.5) is FlightState.TRACKING       # the break: too fast
    restart_s = 2.125
    states = _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(restart_s, 3.0)])
    assert FlightState.REACHED not in states                           # 1.0 + 1 s is not enough
    assert m.update(restart_s + RULE.hold_s, AT_GOAL_M, AT_REST_M_S) is FlightState.REACHED
    assert m.time_to_goal_s == restart_s


def test_a_break_by_distance_also_restarts_the_hold():
    m = _monitor()
    _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(0.0, 0.875)])
    assert m.update(1.0, 0.15, AT_REST_M_S) is FlightState.TRACKING    # out of the tolerance
    assert m.update(1.125, AT_GOAL_M, AT_REST_M_S) is FlightState.TRACKING
    assert m.update(2.0, AT_GOAL_M, AT_REST_M_S) is FlightState.TRACKING
    assert m.update(2.125, AT_GOAL_M, AT_REST_M_S) is FlightState.REACHED
    assert m.time_to_goal_s == 1.125


def test_zero_hold_is_reached_at_the_first_sample_at_the_goal():
    m = _monitor(rule=ProgressRule(hold_s=0.0))
    assert m.update(0.5, 1.0, AT_REST_M_S) is FlightState.TRACKING
    assert m.update(0.625, AT_GOAL_M, AT_REST_M_S) is FlightState.REACHED
    assert m.time_to_goal_s == 0.625


def test_reached_is_sticky_and_keeps_the_time_to_goal():
    m = _monitor()
    _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(0.5, 1.5)])
    assert m.state is FlightState.REACHED and m.time_to_goal_s == 0.5
    # Flying away and then sitting still far from the goal for longer than the stuck window.
    states = _feed(m, [(t, 10.0, 3.0) for t in _times(1.625, 20.0)])
    assert set(states) == {FlightState.REACHED}
    assert m.time_to_goal_s == 0.5


# --- stuck ----------------------------------------------------------------------------------

def test_stuck_after_the_window_without_progress():
    m = _monitor(t0_s=1.0)
    # The first sample is progress (from infinity) at t = 1.0; then nothing improves.
    states = _feed(m, [(t, FAR_M, 0.0) for t in _times(1.0, 6.0)])
    assert set(states) == {FlightState.TRACKING}                      # t - 1.0 <= 5.0
    assert m.update(6.125, FAR_M, 0.0) is FlightState.STUCK            # t - 1.0 > 5.0


def test_improvements_smaller_than_the_progress_step_do_not_count():
    m = _monitor()
    m.update(0.0, FAR_M, 0.0)
    # Creeping 0.04 m in all (< stuck_progress_m) over the window.
    creep = _times(0.125, 5.125)
    states = _feed(m, [(t, FAR_M - 0.04 * t / creep[-1], 0.0) for t in creep])
    assert states[-1] is FlightState.STUCK


def test_progress_resets_the_window():
    m = _monitor()
    m.update(0.0, FAR_M, 0.0)
    assert _feed(m, [(t, FAR_M, 0.0) for t in _times(0.125, 4.875)])[-1] is FlightState.TRACKING
    # Just over stuck_progress_m better at t = 4.875 + 1/8: the window starts again there.
    better_m = FAR_M - RULE.stuck_progress_m - 0.001
    t_progress_s = 5.0
    assert m.update(t_progress_s, better_m, 0.0) is FlightState.TRACKING
    states = _feed(m, [(t, better_m, 0.0) for t in _times(5.125, t_progress_s + 5.0)])
    assert set(states) == {FlightState.TRACKING}
    assert m.update(t_progress_s + 5.0 + DT_S, better_m, 0.0) is FlightState.STUCK


def test_exactly_the_progress_step_is_not_progress():
    # The rule is a strict improvement: distance < best - stuck_progress_m.
    rule = pg.ProgressRule(stuck_progress_m=0.5, stuck_window_s=1.0)
    m = _monitor(rule=rule)
    m.update(0.0, 4.0, 0.0)
    assert m.update(0.5, 3.5, 0.0) is FlightState.TRACKING
    assert m.update(1.125, 3.5, 0.0) is FlightState.STUCK


def test_a_stuck_flight_that_moves_on_is_tracking_again():
    m = _monitor()
    m.update(0.0, FAR_M, 0.0)
    assert m.update(5.5, FAR_M, 0.0) is FlightState.STUCK
    assert m.update(5.625, FAR_M - 0.01, 0.0) is FlightState.STUCK     # not enough
    assert m.update(5.75, FAR_M - 0.2, 0.3) is FlightState.TRACKING    # drifted off the saddle
    assert m.update(10.75, FAR_M - 0.2, 0.0) is FlightState.TRACKING   # window from 5.75
    assert m.update(10.875, FAR_M - 0.2, 0.0) is FlightState.STUCK


def test_a_stuck_flight_can_still_reach_the_goal():
    m = _monitor()
    m.update(0.0, 0.11, 0.0)                                          # just outside tolerance
    assert m.update(5.5, 0.11, 0.0) is FlightState.STUCK
    assert m.update(5.625, 0.09, 0.0) is FlightState.STUCK            # at the goal, no progress
    assert m.update(6.625, 0.09, 0.0) is FlightState.REACHED
    assert m.time_to_goal_s == 5.625


def test_reset_starts_a_new_goal():
    m = _monitor()
    _feed(m, [(t, AT_GOAL_M, AT_REST_M_S) for t in _times(0.0, 1.0)])
    assert m.state is FlightState.REACHED
    m.reset(10.0)
    assert m.state is FlightState.TRACKING and m.time_to_goal_s is None
    assert m.update(10.125, FAR_M, 0.0) is FlightState.TRACKING
    assert m.update(15.25, FAR_M, 0.0) is FlightState.STUCK


# --- ReachMonitor before a goal -------------------------------------------------------------

def test_monitor_without_a_goal_is_idle_whatever_it_is_fed():
    m = ReachMonitor()
    assert m.state is FlightState.IDLE and m.time_to_goal_s is None
    for t in _times(0.0, 10.0):
        assert m.update(t, AT_GOAL_M, 0.0) is FlightState.IDLE
    assert m.time_to_goal_s is None
    assert m.rule == ProgressRule()


# --- the kernel directly --------------------------------------------------------------------

def test_kernel_state_vector_layout():
    rule = RULE.as_array()
    mstate = np.zeros(pg.M_SIZE)
    pg.progress_reset(mstate, 2.0)
    assert mstate[pg.M_BEST] == math.inf and mstate[pg.M_T_BEST] == 2.0
    assert math.isnan(mstate[pg.M_HOLD]) and math.isnan(mstate[pg.M_REACHED])
    assert pg.progress_update(mstate, rule, 2.5, 1.0, 0.5) == pg.TRACKING
    assert (mstate[pg.M_BEST], mstate[pg.M_T_BEST]) == (1.0, 2.5)
    assert pg.progress_update(mstate, rule, 3.0, AT_GOAL_M, AT_REST_M_S) == pg.TRACKING
    assert mstate[pg.M_HOLD] == 3.0
    assert pg.progress_update(mstate, rule, 4.0, AT_GOAL_M, AT_REST_M_S) == pg.REACHED
    assert mstate[pg.M_REACHED] == 3.0


def test_state_constants_are_the_flight_states():
    assert (pg.IDLE, pg.TRACKING, pg.REACHED, pg.STUCK) == (0, 1, 2, 3)
    for name in ('IDLE', 'TRACKING', 'REACHED', 'STUCK'):
        assert getattr(pg, name) == int(FlightState[name])


# --- outcomes -------------------------------------------------------------------------------

EXPECTED_OUTCOMES = {
    (FlightState.IDLE, False): Outcome.TIMEOUT,
    (FlightState.TRACKING, False): Outcome.TIMEOUT,
    (FlightState.REACHED, False): Outcome.REACHED,
    (FlightState.STUCK, False): Outcome.STUCK,
    (FlightState.IDLE, True): Outcome.COLLIDED,
    (FlightState.TRACKING, True): Outcome.COLLIDED,
    (FlightState.REACHED, True): Outcome.COLLIDED,
    (FlightState.STUCK, True): Outcome.COLLIDED,
}


@pytest.mark.parametrize(('state', 'collided'), list(EXPECTED_OUTCOMES))
def test_outcome_of_every_state_and_collision_verdict(state, collided):
    expected = EXPECTED_OUTCOMES[(state, collided)]
    assert classify_outcome(state, collided) is expected
    code = outcome_code(int(state), collided)
    assert pg.OUTCOMES[code] is expected
    assert code == {Outcome.REACHED: pg.OUTCOME_REACHED, Outcome.STUCK: pg.OUTCOME_STUCK,
                    Outcome.COLLIDED: pg.OUTCOME_COLLIDED,
                    Outcome.TIMEOUT: pg.OUTCOME_TIMEOUT}[expected]


@pytest.mark.parametrize(('state', 'collided'), list(EXPECTED_OUTCOMES))
def test_a_crash_outranks_every_state_and_collision_verdict(state, collided):
    assert classify_outcome(state, collided, True) is Outcome.CRASHED
    assert outcome_code(int(state), collided, True) == pg.OUTCOME_CRASHED
    assert pg.OUTCOMES[pg.OUTCOME_CRASHED] is Outcome.CRASHED
    # without a crash the verdict is the one above
    assert classify_outcome(state, collided, False) is EXPECTED_OUTCOMES[(state, collided)]


def test_outcome_values_are_the_run_record_strings():
    assert [o.value for o in pg.OUTCOMES] == ['REACHED', 'STUCK', 'COLLIDED', 'TIMEOUT',
                                              'CRASHED']
    assert len(set(pg.OUTCOMES)) == len(Outcome)


# --- ProgressRule ---------------------------------------------------------------------------

def test_rule_packs_in_the_pr_layout():
    rule = ProgressRule(goal_tolerance_m=0.2, speed_tolerance_m_s=0.3, hold_s=1.5,
                        stuck_window_s=7.0, stuck_progress_m=0.11)
    a = rule.as_array()
    assert a.shape == (pg.PR_SIZE,) and a.dtype == np.float64
    assert pg.PR_SIZE == 5
    assert sorted((pg.PR_GOAL_TOL, pg.PR_SPEED_TOL, pg.PR_HOLD, pg.PR_STUCK_WINDOW,
                   pg.PR_STUCK_PROGRESS)) == list(range(pg.PR_SIZE))
    assert a[pg.PR_GOAL_TOL] == 0.2
    assert a[pg.PR_SPEED_TOL] == 0.3
    assert a[pg.PR_HOLD] == 1.5
    assert a[pg.PR_STUCK_WINDOW] == 7.0
    assert a[pg.PR_STUCK_PROGRESS] == 0.11


def test_rule_defaults():
    assert ProgressRule() == ProgressRule(goal_tolerance_m=0.1, speed_tolerance_m_s=0.1,
                                          hold_s=1.0, stuck_window_s=5.0, stuck_progress_m=0.05)


@pytest.mark.parametrize('field', ['goal_tolerance_m', 'speed_tolerance_m_s', 'stuck_window_s',
                                   'stuck_progress_m'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf])
def test_rule_refuses_non_positive_or_non_finite(field, value):
    with pytest.raises(ValueError, match=field):
        ProgressRule(**{field: value})


@pytest.mark.parametrize('value', [-0.5, math.nan, math.inf])
def test_rule_refuses_a_negative_or_non_finite_hold(value):
    with pytest.raises(ValueError, match='hold_s'):
        ProgressRule(hold_s=value)


def test_rule_is_frozen():
    with pytest.raises(AttributeError):
        RULE.hold_s = 2.0  # type: ignore[misc]

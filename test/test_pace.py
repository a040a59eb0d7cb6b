"""The simulator's real-time pace (:mod:`quad_sim.core.pace`), without DDS: a tick waits for the
controller's answer, never longer than the answer wait, and the achieved factor is reported."""

from __future__ import annotations

import pytest

from quad_sim.core.pace import RealTimePace

MS = 1_000_000
PERIOD_NS = 4 * MS  # one odometry period of simulated time at 250 Hz


def test_before_the_first_answer_the_physics_runs_free():
    pace = RealTimePace(8.0, answer_wait_s=0.1)
    assert all(pace.may_advance(k * MS, answered=False) for k in range(100))
    assert pace.waits == pace.gave_up == 0


def test_an_unanswered_tick_waits_until_the_answer_wait_is_over():
    pace = RealTimePace(8.0, answer_wait_s=0.1)
    pace.answered(0)
    assert pace.may_advance(1 * MS, answered=True)
    assert not pace.may_advance(2 * MS, answered=False)
    assert not pace.may_advance(99 * MS, answered=False)
    assert pace.waits == 2
    # The controller is gone: physics goes on (and the ESC timeout will spin the rotors down).
    assert pace.may_advance(100 * MS, answered=False)
    assert pace.may_advance(101 * MS, answered=False)
    assert pace.gave_up == 2
    pace.answered(102 * MS)  # it is back: ticks wait for it again
    assert not pace.may_advance(103 * MS, answered=False)


def fly(pace: RealTimePace, answer_ns: int, tick_ns: int, wall_s: float,
        start: tuple[int, int] = (0, 0)) -> list:
    """A controller that needs ``answer_ns`` of wall time per odometry, a simulator ticking every
    ``tick_ns``; the simulator advances at a tick if answered, else when the answer comes."""
    reports, (wall, sim) = [], start
    answer_at = wall + answer_ns
    fly.end = start
    next_tick = tick_ns
    while wall < start[0] + wall_s * 1e9:
        wall = max(next_tick, answer_at) if answer_at > next_tick else next_tick
        next_tick += tick_ns
        if wall >= answer_at:
            pace.answered(answer_at)
        if pace.may_advance(wall, answered=wall >= answer_at):
            sim += PERIOD_NS
            report = pace.advanced(wall, sim)
            if report is not None:
                reports.append(report)
            answer_at = wall + answer_ns
            fly.end = (wall, sim)
    return reports


def test_a_sustainable_factor_is_not_reported():
    pace = RealTimePace(1.0, answer_wait_s=0.1)
    assert fly(pace, answer_ns=2 * MS, tick_ns=PERIOD_NS, wall_s=10.0) == []
    assert pace.achieved_rtf == pytest.approx(1.0, rel=0.01)


def test_an_unsustainable_factor_drops_to_what_the_controller_answers_and_says_so():
    # x8 asks for an odometry every 0.5 ms of wall time; the controller answers in 2 ms: the
    # graph sustains x2 (4 ms of simulated time per 2 ms of wall time).
    pace = RealTimePace(8.0, answer_wait_s=0.1)
    reports = fly(pace, answer_ns=2 * MS, tick_ns=PERIOD_NS // 8, wall_s=10.0)
    assert len(reports) == 1, [r.text() for r in reports]  # said once, the factor stays
    assert not reports[0].sustained
    assert reports[0].achieved_rtf == pytest.approx(2.0, rel=0.1)
    assert 'x8 not sustained: x2.0' in reports[0].text()
    assert pace.achieved_rtf == pytest.approx(2.0, rel=0.1)
    assert pace.gave_up == 0  # every odometry was answered before the physics went on


def test_recovery_is_reported_once():
    pace = RealTimePace(4.0, answer_wait_s=0.1)
    slow = fly(pace, answer_ns=4 * MS, tick_ns=PERIOD_NS // 4, wall_s=5.0)
    assert [r.sustained for r in slow] == [False]
    # Then the controller answers in 0.5 ms: x4 again.
    reports = fly(pace, answer_ns=MS // 2, tick_ns=PERIOD_NS // 4, wall_s=5.0, start=fly.end)
    assert [r.sustained for r in reports] == [True]
    assert 'sustained again' in reports[0].text()


@pytest.mark.parametrize(('rtf', 'wait'), [(0.0, 0.1), (1.0, 0.0), (-1.0, 0.1)])
def test_bad_arguments_are_refused(rtf, wait):
    with pytest.raises(ValueError, match='must be > 0'):
        RealTimePace(rtf, wait)

"""Benchmark figures of flight records: rates, medians, failure kinds, density bins."""

import math

import numpy as np
import pytest

from apf_experiments.runs.scores import (
    FAILURE_KINDS,
    density_bins,
    failure_counts,
    failure_kind,
    off_plane_distance,
    path_ratio,
    summarize,
)

START = [0.0, 0.0, 2.0]
GOAL = [10.0, 0.0, 2.0]


def _run(outcome='REACHED', collided=False, t_goal=6.0, path_m=12.0, final=None,
         final_distance_m=0.05, category='clutter'):
    return {'outcome': outcome, 'reached': t_goal is not None, 'collided': collided,
            'time_to_goal_s': t_goal, 'path_length_m': path_m, 'start': START, 'goal': GOAL,
            'final_distance_m': final_distance_m, 'final_position': final,
            'category': category}


def test_summary_counts_success_only_without_collision():
    runs = [_run(t_goal=4.0, path_m=10.0), _run(t_goal=8.0, path_m=14.0),
            _run(outcome='COLLIDED', collided=True, t_goal=5.0),  # reached, but hit
            _run(outcome='STUCK', t_goal=None, final_distance_m=5.0)]
    s = summarize(runs)
    assert (s.flights, s.successes, s.collisions) == (4, 2, 1)
    assert s.success_rate == 0.5 and s.collision_rate == 0.25
    assert s.median_time_to_goal_s == 6.0  # of the two successes only
    assert s.median_path_ratio == pytest.approx(1.2)
    assert dict(s.outcomes) == {'REACHED': 2, 'COLLIDED': 1, 'STUCK': 1}


def test_empty_summary_is_nan():
    s = summarize([])
    assert s.flights == 0 and math.isnan(s.success_rate) and math.isnan(s.collision_rate)
    assert math.isnan(s.median_time_to_goal_s) and math.isnan(s.median_path_ratio)


def test_path_ratio_is_path_over_straight_distance():
    assert path_ratio(_run(path_m=15.0)) == pytest.approx(1.5)


def test_off_plane_distance_is_horizontal():
    assert off_plane_distance(START, GOAL, [5.0, 0.3, 9.0]) == pytest.approx(0.3)
    assert off_plane_distance([1.0, 1.0, 0.0], [1.0, 1.0, 5.0], [4.0, 5.0, 0.0]) == 5.0


@pytest.mark.parametrize('run, kind', [
    (_run(), None),
    (_run(outcome='COLLIDED', collided=True), 'collision'),
    (_run(outcome='COLLIDED', collided=True, t_goal=None, final_distance_m=0.5), 'collision'),
    (_run(outcome='TIMEOUT', t_goal=None, final_distance_m=3.0), 'timeout'),
    (_run(outcome='CRASHED', t_goal=None, final_distance_m=3.0), 'crash'),
    (_run(outcome='CRASHED', collided=True, t_goal=None, final_distance_m=0.5), 'crash'),
    (_run(outcome='STUCK', t_goal=None, final_distance_m=1.0), 'stopped short of the goal'),
    (_run(outcome='STUCK', t_goal=None, final_distance_m=6.0, final=[4.0, 0.01, 2.0],
          category='symmetric'), 'saddle'),
    (_run(outcome='STUCK', t_goal=None, final_distance_m=6.0, final=[4.0, 0.01, 2.0],
          category='gap'), 'local minimum'),
    (_run(outcome='STUCK', t_goal=None, final_distance_m=6.0, final=[4.0, 0.5, 2.0],
          category='symmetric'), 'local minimum'),
])
def test_failure_kinds(run, kind):
    assert failure_kind(run) == kind
    counts = failure_counts([run])
    assert list(counts) == list(FAILURE_KINDS)
    assert sum(counts.values()) == (kind is not None)


def test_density_bins():
    centres, rates, counts = density_bins([0.01, 0.015, 0.05, 0.2], [0.0, 0.02, 0.04, 0.06, 0.2],
                                          [True, False, True, True])
    np.testing.assert_allclose(centres, [0.01, 0.03, 0.05, 0.13])
    np.testing.assert_array_equal(counts, [2, 0, 1, 1])  # 0.2 is the last edge: last bin
    np.testing.assert_allclose(rates, [0.5, np.nan, 1.0, 1.0])

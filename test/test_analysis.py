"""apf_experiments.reports.analysis: explain, the saddle/minimum classification, the diagnosis of a
recorded flight and what the escape planner finds from where it stopped."""

from pathlib import Path

from experiments_fixtures import flight, rows_of_pole, straight
import numpy as np
import pytest

from apf_experiments.reports.analysis import (
    FIELD_SCENES,
    closest_approach,
    diagnose,
    escape_from,
    explain,
    is_saddle,
    obstacle_words,
    stationary_points,
)
from apf_experiments.reports.field_figures import field_grids
from apf_msgs_py.core.obstacles import ObstacleSet, box, cylinder, prism
from apf_msgs_py.core.progress import Outcome
from apf_planner.core.params import ApfParams


def _scene(name: str):
    return next(s for s in FIELD_SCENES if s.name == name)


@pytest.mark.parametrize('method, minimum', [('khatib', True), ('new', False)])
def test_gnron_scene_stationary_points(method: str, minimum: bool) -> None:
    # Khatib: a saddle behind the pole and a trap beside the goal (GNRON); New APF: the saddle
    # only (its repulsion fades at the goal).
    scene = _scene('gnron')
    X, Y, _, VX, VY = field_grids(scene, method, scene.extent, 121)
    found = stationary_points(scene, method, X, Y, VX, VY)
    saddles = [(x, y) for x, y, k in found if k == 'saddle']
    minima = [(x, y) for x, y, k in found if k == 'minimum']
    assert len(saddles) == 1
    x, y = saddles[0]
    assert x == pytest.approx(y) and x < 0.0  # on the diagonal, behind the pole
    assert len(minima) == int(minimum)
    for x, y in minima:
        assert x == pytest.approx(y) and 0.0 < np.hypot(x - 2.0, y - 2.0) < 0.3


def test_the_saddle_probe_tells_the_sides_apart(tmp_path: Path) -> None:
    row = rows_of_pole(tmp_path)[0]
    # Just before the pole on the diagonal: pushed off it sideways (a saddle).
    point = np.array([-0.5, -0.5, 2.0])
    normal = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0)
    assert is_saddle(row, point, normal)


def test_explain_a_reached_row_the_paper_says_fails(tmp_path: Path) -> None:
    rows = rows_of_pole(tmp_path)
    row = rows[1]  # passes the pole at 5 m, beyond r_O
    record = row.record(reached=True, outcome='REACHED', time_to_goal_s=9.0,
                        final_distance_m=0.05, path_length_m=9.9, min_clearance_m=0.7,
                        collided=False)
    text = explain(row, record, np.array([6.0, 5.0, 2.0]), None)
    r_o = ApfParams().influence_radius_m
    assert text.startswith('cannot fail with the printed geometry')
    assert f'more than r_O = {r_o:g} m' in text and '(-6, 5) to (6, 5)' in text


def test_explain_a_point_model_stuck_on_the_symmetry_line(tmp_path: Path) -> None:
    row = rows_of_pole(tmp_path)[0]
    final = np.array([-0.6, -0.6, 2.0])
    point = row.record(reached=False, outcome='STUCK', time_to_goal_s=None,
                       final_distance_m=float(np.linalg.norm(final - row.test.goal)),
                       path_length_m=3.4, min_clearance_m=0.85, collided=False)
    six = row.record(reached=True, outcome='REACHED', time_to_goal_s=12.3,
                     final_distance_m=0.05, path_length_m=9.0, min_clearance_m=0.4,
                     collided=False)
    text = explain(row, point, final, six)
    assert 'the start lies on a symmetry line' in text
    assert 'That point is a saddle: a step of 1 cm across the line' in text
    assert 'reaches the goal at 12.3 s' in text
    off = explain(row, point, final + np.array([0.3, -0.3, 0.0]), None)
    assert 'not explained by symmetry' in off


def test_closest_approach_and_a_collision_diagnosis(tmp_path: Path) -> None:
    row = rows_of_pole(tmp_path)[1]
    obs = ObstacleSet.of([cylinder((0.0, 0.0), 0.5), box((5.0, 5.0, 1.0), (1.0, 1.0, 2.0))])
    row = type(row)(type(row.scenario)(**{**row.scenario.__dict__, 'obstacles': obs}),
                    row.test, row.method)
    traj = straight(np.array([-3.0, 0.6, 2.0]), np.array([3.0, 0.6, 2.0]), 6.0)
    approach = closest_approach(obs, traj)
    assert approach is not None
    assert approach.obstacle == 0 and approach.clearance_m == pytest.approx(0.1)
    assert approach.closing_m_s == pytest.approx(0.0, abs=1e-9) or approach.closing_m_s > 0.0
    d = diagnose(row, flight(Outcome.COLLIDED, traj, row.test.goal, min_clearance_m=0.1))
    assert d.hit == 'cylinder' and d.escape is None
    assert 'hit cylinder 0 at t = 3.0 s (clearance 0.10 m' in d.text
    assert d.text.startswith('collided: ended')


def test_a_stuck_flight_gets_the_escape_planner_verdict(tmp_path: Path) -> None:
    row = rows_of_pole(tmp_path)[0]
    traj = straight(np.array([-3.0, -3.0, 2.0]), np.array([-0.6, -0.6, 2.0]), 5.0)
    result = flight(Outcome.STUCK, traj, row.test.goal, escape_plans=0)
    kind, sentence = escape_from(row, result)
    assert kind == 'a clear path'
    assert sentence.startswith('from where it stopped, the escape planner finds a ')
    d = diagnose(row, result)
    assert d.hit is None and d.escape == 'a clear path'
    assert d.text.startswith('stuck: ended ') and '0.00 m off the start-goal plane' in d.text
    assert '0 escape plan(s); from where it stopped' in d.text


def test_obstacle_words() -> None:
    l_shape = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)]
    obs = ObstacleSet.of([prism(l_shape, 0.0, 4.0), prism([(5, 0), (6, 0), (6, 1)], 0.0, 4.0),
                          cylinder((9.0, 0.0), 0.3, velocity=(0.5, 0.0, 0.0))])
    assert obstacle_words(obs, 0) == 'non-convex prism 0'
    assert obstacle_words(obs, 1) == 'prism 1'
    assert obstacle_words(obs, 2) == 'moving cylinder 2'

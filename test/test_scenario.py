"""Scenario files: the schema, its validation and the paper's Tables I-VIII."""

import copy
import math
import re

import numpy as np
import pytest
import yaml

from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_KIND,
    COL_RADIUS,
    COL_VX,
    COL_VY,
    COL_VZ,
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_PRISM,
    KIND_SPHERE,
)
from quad_sim.core.scenario import (
    METHODS,
    builtin_scenario,
    load_scenario,
    paper_suite,
    parse_scenario,
    scenario_dir,
    scenario_to_yaml,
)

SCHEMA_EXAMPLE = """
name: table_viii
description: New APF, local minimum and GNRON
altitude_m: 2.0
method: new
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}
  - {type: sphere, center: [1.0, 2.0, 2.0], radius: 0.5}
  - {type: box, center: [0.0, 0.0, 1.0], size: [1.0, 2.0, 2.0], yaw: 0.0}
  - {type: prism, vertices: [[0, 0], [1, 0], [0, 1]], z_min: 0.0, z_max: 4.0}
tests:
  - {id: 1, start: [0, 8], goal: [2, -2], paper_reached: true}
  - {id: 2, start: [-8, 8, 2.0], goal: [2, -2, 3.0]}
"""

BUILTIN = ['table_i', 'table_ii', 'table_iii', 'table_iv', 'table_v', 'table_vi', 'table_vii',
           'table_viii', 'demo']
ALTITUDE_M = 2.0
TWO_POLES_DIAGONAL = [(-0.8, 0.8), (0.8, -0.8)]
STARTS_VI_TO_VIII = [(0, 8), (-8, 8), (8, 0), (-8, -8), (8, 8), (8, 0)]


def _doc():
    """A fresh copy of the schema example as a document."""
    return yaml.safe_load(SCHEMA_EXAMPLE)


def _rows_2d(scenario):
    return [(t.id, tuple(t.start[:2]), tuple(t.goal[:2]), t.paper_reached)
            for t in scenario.tests]


def _poles(scenario):
    rows = scenario.obstacles.rows
    assert np.all(rows[:, COL_KIND] == KIND_CYLINDER)
    assert np.all(rows[:, COL_RADIUS] == 0.0)
    assert np.all(np.isneginf(rows[:, COL_ZMIN])) and np.all(np.isposinf(rows[:, COL_ZMAX]))
    return [(float(r[COL_CX]), float(r[COL_CY])) for r in rows]


# --- built-in files ---------------------------------------------------------------------------

@pytest.mark.parametrize('name', BUILTIN)
def test_builtin_files_load(name):
    scenario = builtin_scenario(name)
    assert scenario.name == name
    assert scenario.source == scenario_dir() / f'{name}.yaml'
    assert scenario.altitude_m == ALTITUDE_M
    assert scenario.time_limit_s == 60.0
    assert scenario.method in METHODS
    for test in scenario.tests:
        assert test.start.shape == (3,) and test.goal.shape == (3,)
        assert test.start[2] == ALTITUDE_M and test.goal[2] == ALTITUDE_M


def test_paper_suite_is_tables_i_to_viii_with_48_rows():
    suite = paper_suite()
    assert [s.name for s in suite] == BUILTIN[:8]
    assert [len(s.tests) for s in suite] == [6] * 8
    assert sum(len(s.tests) for s in suite) == 48
    assert [s.method for s in suite] == ['khatib'] * 3 + ['virtual'] * 2 + ['new'] * 3
    for scenario in suite:
        assert [t.id for t in scenario.tests] == [1, 2, 3, 4, 5, 6]


def test_paper_reached_per_table():
    reached = {s.name: [t.paper_reached for t in s.tests] for s in paper_suite()}
    assert reached['table_i'] == [True] * 6
    assert reached['table_ii'] == [False] + [True] * 5
    assert reached['table_iii'] == [False] * 6
    assert reached['table_iv'] == [True] * 6
    assert reached['table_v'] == [False] * 6
    for name in ('table_vi', 'table_vii', 'table_viii'):
        assert reached[name] == [True] * 6


def test_paper_obstacles_are_unbounded_point_poles():
    poles = {s.name: _poles(s) for s in paper_suite()}
    assert poles['table_i'] == [(-6.0, 6.0), (5.0, 5.0)]
    assert poles['table_ii'] == [(-0.8, 0.8), (0.8, 0.8)]
    assert poles['table_iii'] == poles['table_v'] == poles['table_vii'] == [(0.0, 0.0)]
    for name in ('table_iv', 'table_vi', 'table_viii'):
        assert poles[name] == TWO_POLES_DIAGONAL


def test_table_i_rows_exactly_as_printed():
    far = (-10.0, 10.0)
    assert _rows_2d(builtin_scenario('table_i')) == [
        (1, (-8.0, -8.0), (10.0, 10.0), True),
        (2, (0.0, -5.0), far, True),
        (3, (5.0, -8.0), far, True),
        (4, (8.0, -8.0), far, True),
        (5, (8.0, 0.0), far, True),
        (6, (0.0, 8.0), far, True),
    ]


def test_tables_ii_to_v_rows_exactly_as_printed():
    starts = {
        'table_ii': [(8, 8), (0, 8), (-8, -8), (-8, -8), (8, -8), (8, 0)],
        'table_iii': [(-8, -8), (8, 0), (-8, -8), (0, 8), (8, 8), (8, 0)],
        'table_iv': [(8, 8), (0, 8), (-8, 8), (-8, -8), (8, 0), (8, 0)],
        'table_v': [(-8, -8), (8, 0), (-8, 8), (0, 8), (8, 8), (8, 0)],
    }
    goals = {'table_ii': (-4, 4), 'table_iii': (2, 2), 'table_iv': (4, 4), 'table_v': (2, 2)}
    for name, expected in starts.items():
        rows = _rows_2d(builtin_scenario(name))
        assert [r[1] for r in rows] == [tuple(map(float, s)) for s in expected], name
        assert {r[2] for r in rows} == {tuple(map(float, goals[name]))}, name


@pytest.mark.parametrize('name, goal', [('table_vi', (5, 5)), ('table_vii', (2, -2)),
                                        ('table_viii', (2, -2))])
def test_tables_vi_to_viii_rows_exactly_as_printed(name, goal):
    rows = _rows_2d(builtin_scenario(name))
    assert [r[1] for r in rows] == [tuple(map(float, s)) for s in STARTS_VI_TO_VIII]
    assert {r[2] for r in rows} == {tuple(map(float, goal))}


def test_demo_is_table_viii_first_row():
    demo, viii = builtin_scenario('demo'), builtin_scenario('table_viii')
    assert demo.method == viii.method == 'new'
    np.testing.assert_array_equal(demo.obstacles.rows, viii.obstacles.rows)
    assert len(demo.tests) == 1
    np.testing.assert_array_equal(demo.tests[0].start, [0.0, 8.0, ALTITUDE_M])
    np.testing.assert_array_equal(demo.tests[0].goal, [2.0, -2.0, ALTITUDE_M])


def test_unknown_builtin_name():
    with pytest.raises(ValueError, match='no built-in scenario'):
        builtin_scenario('table_ix')
    with pytest.raises(ValueError, match='not a scenario name'):
        builtin_scenario('../table_i')


# --- the schema -------------------------------------------------------------------------------

def test_schema_example_parses_every_obstacle_kind():
    scenario = parse_scenario(_doc(), source='example.yaml')
    rows = scenario.obstacles.rows
    assert list(rows[:, COL_KIND]) == [KIND_CYLINDER, KIND_SPHERE, KIND_BOX, KIND_PRISM]
    assert [s['type'] for s in scenario.obstacle_specs] == ['cylinder', 'sphere', 'box', 'prism']
    assert scenario.obstacles.vertices.shape == (3, 2)
    assert scenario.source is None
    assert np.all(rows[:, [COL_VX, COL_VY, COL_VZ]] == 0.0)


def test_points_2d_get_altitude_and_3d_are_kept():
    doc = _doc()
    doc['altitude_m'] = 3.5
    first, second = parse_scenario(doc).tests
    np.testing.assert_array_equal(first.start, [0.0, 8.0, 3.5])
    np.testing.assert_array_equal(first.goal, [2.0, -2.0, 3.5])
    np.testing.assert_array_equal(second.start, [-8.0, 8.0, 2.0])
    np.testing.assert_array_equal(second.goal, [2.0, -2.0, 3.0])
    assert first.paper_reached is True
    assert second.paper_reached is None


def test_velocity_and_cylinder_height_bounds_parse():
    doc = _doc()
    doc['obstacles'][0].update(velocity=[0.5, -0.25, 0.0], z_min=0.0, z_max=3.0)
    doc['obstacles'][1]['velocity'] = [0, 0, 1]
    rows = parse_scenario(doc).obstacles.rows
    np.testing.assert_array_equal(rows[0, [COL_VX, COL_VY, COL_VZ]], [0.5, -0.25, 0.0])
    np.testing.assert_array_equal(rows[1, [COL_VX, COL_VY, COL_VZ]], [0.0, 0.0, 1.0])
    assert (rows[0, COL_ZMIN], rows[0, COL_ZMAX]) == (0.0, 3.0)


def test_yaml_round_trip():
    doc = _doc()
    doc['obstacles'][0]['velocity'] = [0.5, 0.0, 0.0]
    original = parse_scenario(doc)
    again = parse_scenario(yaml.safe_load(scenario_to_yaml(original)))
    np.testing.assert_array_equal(again.obstacles.rows, original.obstacles.rows)
    np.testing.assert_array_equal(again.obstacles.vertices, original.obstacles.vertices)
    for a, b in zip(again.tests, original.tests, strict=True):
        assert a.id == b.id and a.paper_reached == b.paper_reached
        np.testing.assert_array_equal(a.start, b.start)
        np.testing.assert_array_equal(a.goal, b.goal)
    assert (again.name, again.method, again.time_limit_s) == ('table_viii', 'new', 60.0)


# --- validation -------------------------------------------------------------------------------

def _set(path, value):
    """A mutation that sets doc[path...] = value (deleting the key when value is _DELETE)."""
    def mutate(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = copy.deepcopy(value)
    return mutate


_DELETE = object()

INVALID = [
    # (mutation, path expected in the message, reason fragment)
    (_set(('colour',), 'red'), 'colour', "unknown key 'colour'"),
    (_set(('obstacles', 1, 'colour'), 'red'), 'obstacles[1].colour', "unknown key 'colour'"),
    (_set(('tests', 0, 'colour'), 'red'), 'tests[0].colour', "unknown key 'colour'"),
    (_set(('obstacles', 2, 'radius'), 1.0), 'obstacles[2].radius', 'unknown key'),
    (_set(('method',), _DELETE), 'method', 'missing'),
    (_set(('tests', 1, 'goal'), _DELETE), 'tests[1].goal', 'missing'),
    (_set(('obstacles', 0, 'radius'), _DELETE), 'obstacles[0].radius', 'missing'),
    (_set(('obstacles', 3, 'z_max'), _DELETE), 'obstacles[3].z_max', 'missing'),
    (_set(('obstacles', 0, 'type'), 'cone'), 'obstacles[0].type', 'unknown obstacle type'),
    (_set(('obstacles', 1, 'radius'), -0.5), 'obstacles[1].radius', 'finite and >= 0'),
    (_set(('obstacles', 1, 'radius'), math.nan), 'obstacles[1].radius', 'finite'),
    (_set(('obstacles', 1, 'radius'), '0.5'), 'obstacles[1].radius', 'number'),
    (_set(('obstacles', 0, 'center'), [0.0, 0.0, 1.0]), 'obstacles[0].center', '2'),
    (_set(('obstacles', 1, 'center'), [1.0, 2.0]), 'obstacles[1].center', '3'),
    (_set(('obstacles', 2, 'size'), [1.0, 0.0, 1.0]), 'obstacles[2].size', '> 0'),
    (_set(('obstacles', 2, 'velocity'), [1.0, 0.0]), 'obstacles[2].velocity', '3'),
    (_set(('obstacles', 3, 'vertices'), [[0, 0], [1, 0]]), 'obstacles[3].vertices', 'at least 3'),
    (_set(('obstacles', 3, 'z_max'), -1.0), 'obstacles[3].z_max', 'z_min'),
    (_set(('obstacles',), {'type': 'sphere'}), 'obstacles', 'list'),
    (_set(('altitude_m',), math.inf), 'altitude_m', 'finite'),
    (_set(('altitude_m',), True), 'altitude_m', 'number'),
    (_set(('name',), 8), 'name', 'string'),
    (_set(('time_limit_s',), 0), 'time_limit_s', '> 0'),
    (_set(('time_limit_s',), -5.0), 'time_limit_s', '> 0'),
    (_set(('method',), 'dijkstra'), 'method', 'unknown method'),
    (_set(('tests',), []), 'tests', 'at least one'),
    (_set(('tests', 1, 'id'), 1), 'tests[1].id', 'duplicate test id 1'),
    (_set(('tests', 1, 'id'), 2.0), 'tests[1].id', 'integer'),
    (_set(('tests', 0, 'paper_reached'), 'yes'), 'tests[0].paper_reached', 'true, false'),
    (_set(('tests', 0, 'start'), [0.0, math.nan]), 'tests[0].start[1]', 'finite'),
    (_set(('tests', 0, 'goal'), [0.0, -math.inf, 2.0]), 'tests[0].goal[1]', 'finite'),
    (_set(('tests', 0, 'start'), [1.0]), 'tests[0].start', '2 or 3'),
    (_set(('tests', 0, 'start'), [1.0, 2.0, 2.0]), 'tests[0].start', 'inside or on obstacles[1]'),
    (_set(('tests', 1, 'goal'), [0.0, 0.0, 1.0]), 'tests[1].goal', 'inside or on obstacles[2]'),
    (_set(('tests', 0, 'goal'), [-0.8, 0.8]), 'tests[0].goal', 'inside or on obstacles[0]'),
    (_set(('tests', 0, 'goal'), [0.2, 0.2, 3.0]), 'tests[0].goal', 'inside or on obstacles[3]'),
]


@pytest.mark.parametrize('mutate, path, reason', INVALID,
                         ids=[f'{p}-{r}' for _, p, r in INVALID])
def test_invalid_documents_name_file_path_and_reason(mutate, path, reason):
    doc = _doc()
    mutate(doc)
    with pytest.raises(ValueError) as info:
        parse_scenario(doc, source='bad.yaml')
    message = str(info.value)
    assert message.startswith(f'bad.yaml: {path}: '), message
    assert reason in message, message


def test_top_level_must_be_a_mapping():
    with pytest.raises(ValueError, match='bad.yaml: must be a mapping'):
        parse_scenario(['name'], source='bad.yaml')


def test_point_outside_bounded_cylinder_height_is_free():
    doc = _doc()
    doc['obstacles'][0].update(z_min=0.0, z_max=1.0)
    doc['tests'][0]['goal'] = [-0.8, 0.8]  # above the pole at altitude 2 m
    parse_scenario(doc)


def test_load_scenario_names_the_file(tmp_path):
    path = tmp_path / 'table_i.yaml'
    doc = _doc()
    doc['obstacles'][1]['radius'] = -1.0
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ValueError, match=r'table_i\.yaml: obstacles\[1\]\.radius: must be finite'):
        load_scenario(path)


def test_load_scenario_rejects_duplicate_keys_and_bad_yaml(tmp_path):
    path = tmp_path / 'dup.yaml'
    path.write_text(SCHEMA_EXAMPLE + 'method: khatib\n')
    with pytest.raises(ValueError, match=r"dup\.yaml: invalid YAML: .*duplicate key 'method'"):
        load_scenario(path)
    path.write_text('name: [unclosed\n')
    with pytest.raises(ValueError, match=r'dup\.yaml: invalid YAML'):
        load_scenario(path)


def test_load_scenario_round_trips_a_file(tmp_path):
    path = tmp_path / 'example.yaml'
    path.write_text(SCHEMA_EXAMPLE)
    scenario = load_scenario(path)
    assert scenario.source == path
    assert len(scenario.tests) == 2


def test_points_are_read_only():
    test = builtin_scenario('demo').tests[0]
    with pytest.raises(ValueError):
        test.start[0] = 1.0


# --- several vehicles -------------------------------------------------------------------------

SWARM_TEST = {'id': 7, 'vehicles': [{'start': [5, 0], 'goal': [-5, 0]},
                                    {'start': [0, 5, 3.0], 'goal': [0, -5]}]}


def _swarm_doc():
    doc = _doc()
    doc['obstacles'] = []
    doc['tests'].append(copy.deepcopy(SWARM_TEST))
    return doc


def test_vehicles_form_parses_2d_and_3d_points():
    scenario = parse_scenario(_swarm_doc())
    single, swarm = scenario.tests[0], scenario.tests[2]
    assert not single.is_swarm and len(single.tasks) == 1
    assert single.tasks[0].start is single.start
    assert swarm.is_swarm and len(swarm.vehicles) == 2
    assert swarm.vehicles[0].start.tolist() == [5.0, 0.0, ALTITUDE_M]
    assert swarm.vehicles[1].start.tolist() == [0.0, 5.0, 3.0]
    assert swarm.vehicles[1].goal.tolist() == [0.0, -5.0, ALTITUDE_M]
    assert swarm.start is swarm.vehicles[0].start and swarm.goal is swarm.vehicles[0].goal


def test_vehicles_form_round_trips():
    scenario = parse_scenario(_swarm_doc())
    again = parse_scenario(yaml.safe_load(scenario_to_yaml(scenario)))
    assert [[(v.start.tolist(), v.goal.tolist()) for v in t.tasks] for t in again.tests] == \
        [[(v.start.tolist(), v.goal.tolist()) for v in t.tasks] for t in scenario.tests]
    assert [t.is_swarm for t in again.tests] == [False, False, True]


@pytest.mark.parametrize('mutate, path, reason', [
    (lambda t: t.update(start=[1, 1]), 'tests[2].start', 'unknown key'),
    (lambda t: t['vehicles'][0].update(speed=1.0), 'tests[2].vehicles[0].speed', 'unknown key'),
    (lambda t: t['vehicles'][1].pop('goal'), 'tests[2].vehicles[1].goal', 'missing'),
    (lambda t: t.update(vehicles=[]), 'tests[2].vehicles', 'at least one vehicle'),
    (lambda t: t.update(vehicles='a'), 'tests[2].vehicles', 'must be a list'),
    (lambda t: t['vehicles'][1].update(start=[5.5, 0.5]), 'tests[2].vehicles[1].start',
     'apart'),
    (lambda t: t['vehicles'][1].update(goal=[-5, 0.9]), 'tests[2].vehicles[1].goal', 'apart'),
    (lambda t: t['vehicles'][1].update(goal=[0, -5, -1]), 'tests[2].vehicles[1].goal',
     'below the ground'),
])
def test_invalid_vehicles_name_their_path(mutate, path, reason):
    doc = _swarm_doc()
    mutate(doc['tests'][2])
    with pytest.raises(ValueError, match=rf'<string>: {re.escape(path)}: .*{reason}'):
        parse_scenario(doc)


SWAPS = {'swap_2': 2, 'swap_4': 4, 'swap_8': 8, 'swap_16': 16, 'swap_4_pole': 4}


@pytest.mark.parametrize('name, n', SWAPS.items())
def test_shipped_swaps_are_antipodal_on_a_5_m_circle(name, n):
    (test,) = builtin_scenario(name).tests
    assert len(test.vehicles) == n
    for v in test.vehicles:
        assert math.hypot(v.start[0], v.start[1]) == pytest.approx(5.0, abs=1e-3)
        assert np.allclose(v.goal[:2], -v.start[:2], atol=1e-3)
        assert v.start[2] == v.goal[2] == ALTITUDE_M


def test_pole_swap_and_gap_crossing():
    pole = builtin_scenario('swap_4_pole')
    assert len(pole.obstacles) == 1 and pole.obstacles.rows[0, COL_KIND] == KIND_CYLINDER
    gap = builtin_scenario('gap_crossing')
    (test,) = gap.tests
    assert len(test.vehicles) == 6
    assert sorted(np.sign(v.start[0]) for v in test.vehicles) == [-1] * 3 + [1] * 3
    for v in test.vehicles:  # every vehicle crosses the wall at x = 0
        assert v.start[0] * v.goal[0] < 0.0

"""Multi-vehicle flights in process: the closed loop of every vehicle of a test, its run
record, the seeded multi-vehicle worlds and the swarm suite."""

import json
import math

import numpy as np
import pytest

from apf_experiments.runs.backends import run_inprocess, swarm_flight, swarm_record
from apf_experiments.runs.record import SWARM_KEYS, VEHICLE_KEYS, RunRecord
from apf_experiments.runs.suites import Row, load_suite, rows_of
from apf_experiments.sim.runner import FlightResult, FlightSetup, fly
from apf_experiments.sim.swarm_runner import MAX_VEHICLES, fly_swarm, swarm_outcome
from apf_experiments.worlds.swarm import SPACING_M, VEHICLES, random_swarm_world
from apf_msgs_py.core.obstacles import ObstacleSet, cylinder
from apf_msgs_py.core.progress import Outcome
from apf_planner.core.fields import Method
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import SWARM_SCENARIOS, builtin_scenario

RADIUS = 0.48


def _row(name):
    scenario = builtin_scenario(name)
    return Row(scenario, scenario.tests[0], scenario.method)


def test_one_vehicle_flies_as_the_single_vehicle_runner():
    obstacles = ObstacleSet.of([cylinder((2.0, 0.3), 0.3)])
    setup = FlightSetup(method=Method.ROBUST, record_every_s=0.0)
    one = fly((0.0, 0.0, 2.0), (5.0, 0.0, 2.0), obstacles, setup)
    swarm = fly_swarm([(0.0, 0.0, 2.0)], [(5.0, 0.0, 2.0)], obstacles, setup)
    (v,) = swarm.vehicles
    assert v.outcome is one.outcome is Outcome.REACHED
    assert v.time_to_goal_s == one.time_to_goal_s
    assert v.path_length_m == pytest.approx(one.path_length_m, rel=1e-9)
    assert v.min_clearance_m == pytest.approx(one.min_clearance_m, rel=1e-9)
    assert math.isinf(swarm.min_separation_m) and not swarm.agent_collided


def test_swap_4_reaches_apart_and_repeats_exactly():
    row = _row('swap_4')
    a = swarm_flight(row, record_every_s=0.1)
    b = swarm_flight(row, record_every_s=0.1)
    assert a.outcome is Outcome.REACHED and all(v.reached for v in a.vehicles)
    assert a.min_separation_m > 2.0 * RADIUS and not a.agent_collided
    for va, vb in zip(a.vehicles, b.vehicles, strict=True):
        assert np.array_equal(va.trajectory, vb.trajectory)
    # The separation figure is the closest pair over the recorded samples or closer.
    traj = np.stack([v.trajectory[:, 1:4] for v in a.vehicles])
    closest = min(np.linalg.norm(traj[i] - traj[j], axis=1).min()
                  for i in range(4) for j in range(i + 1, 4))
    assert a.min_separation_m <= closest + 1e-12


def test_point_model_flies_several_vehicles():
    row = _row('swap_2')
    res = swarm_flight(row, model='point')
    assert res.outcome is Outcome.REACHED and res.min_separation_m > 2.0 * RADIUS


HOVER = (2.5, 0.5, 2.0)  # a vehicle holding still 0.5 m beside the line (0,0,2) -> (5,0,2)


def test_a_paper_method_reacts_to_a_neighbour_it_would_fly_into_alone():
    # Alone, New APF flies the straight line and passes 0.5 m from where the other vehicle
    # hovers (a collision: under twice the radius). With the neighbour as a moving point of
    # its radius, the field pushes it round: the pair keeps more than twice the radius apart.
    none = ObstacleSet.of([])
    setup = FlightSetup(method=Method.NEW, record_every_s=0.02, time_limit_s=20.0)
    solo = fly((0.0, 0.0, 2.0), (5.0, 0.0, 2.0), none, setup)
    passes = np.linalg.norm(solo.trajectory[:, 1:4] - np.array(HOVER), axis=1).min()
    assert passes < 2.0 * RADIUS
    pair = fly_swarm([(0.0, 0.0, 2.0), HOVER], [(5.0, 0.0, 2.0), HOVER], none, setup)
    assert pair.outcome is Outcome.REACHED
    assert pair.min_separation_m > 2.0 * RADIUS and not pair.agent_collided


def test_a_swarm_that_collides_is_flagged_within_twice_the_radius():
    # Neighbour-blind gains (no repulsion): two vehicles swap ends on lanes 1.5 radii apart and
    # pass within twice the radius but not within one: a vehicle collision, the flight's
    # outcome COLLIDED although each vehicle reached its goal.
    apf = ApfParams(khatib_repulsive_gain_m4_s=0.0, new_repulsive_gain_m2_s=0.0,
                    virtual_gain_m3_s=0.0)
    setup = FlightSetup(method=Method.NEW, apf=apf, record_every_s=0.0, time_limit_s=20.0)
    off = 1.5 * RADIUS
    res = fly_swarm([(0.0, 0.0, 2.0), (5.0, off, 2.0)], [(5.0, 0.0, 2.0), (0.0, off, 2.0)],
                    ObstacleSet.of([]), setup)
    assert all(v.reached for v in res.vehicles)
    assert RADIUS < res.min_separation_m < 2.0 * RADIUS
    assert res.agent_collided and res.outcome is Outcome.COLLIDED


def test_inputs_are_checked():
    with pytest.raises(ValueError, match='shape'):
        fly_swarm(np.zeros((2, 3)), np.zeros((3, 3)), ObstacleSet.of([]))
    with pytest.raises(ValueError, match='shape'):
        fly_swarm(np.ones((MAX_VEHICLES + 1, 3)), np.ones((MAX_VEHICLES + 1, 3)),
                  ObstacleSet.of([]))


def flight_result(outcome):
    return FlightResult(outcome=outcome, reached=outcome is Outcome.REACHED,
                        collided=outcome is Outcome.COLLIDED, time_to_goal_s=None,
                        final_distance_m=0.0, path_length_m=0.0, min_clearance_m=1.0,
                        final_position=np.zeros(3), trajectory=np.zeros((0, 7)),
                        sim_time_s=1.0)


def test_outcome_of_the_flight_as_a_whole():
    r, s, c, t, x = (Outcome.REACHED, Outcome.STUCK, Outcome.COLLIDED, Outcome.TIMEOUT,
                     Outcome.CRASHED)
    assert swarm_outcome([flight_result(r), flight_result(r)], False) is r
    assert swarm_outcome([flight_result(r), flight_result(r)], True) is c  # the separation decides
    assert swarm_outcome([flight_result(r), flight_result(c)], False) is c
    assert swarm_outcome([flight_result(c), flight_result(x)], True) is x
    assert swarm_outcome([flight_result(r), flight_result(t), flight_result(s)], False) is s
    assert swarm_outcome([flight_result(r), flight_result(t)], False) is t


def test_swarm_record_keys_and_round_trip():
    row = _row('swap_4_pole')
    run = swarm_record(row, swarm_flight(row))
    doc = run.to_json()
    keys = list(doc)
    assert keys[-5:] == [*SWARM_KEYS, 'ground_impact_m_s']
    assert doc['vehicles'] == 4 and len(doc['per_vehicle']) == 4
    assert all(list(v) == list(VEHICLE_KEYS) for v in doc['per_vehicle'])
    assert doc['reached'] is all(v['reached'] for v in doc['per_vehicle'])
    assert doc['time_to_goal_s'] == max(v['time_to_goal_s'] for v in doc['per_vehicle'])
    assert doc['min_clearance_m'] == min(v['min_clearance_m'] for v in doc['per_vehicle'])
    assert doc['path_length_m'] == pytest.approx(sum(v['path_length_m']
                                                     for v in doc['per_vehicle']))
    assert doc['agent_collided'] is (doc['min_separation_m'] < 2.0 * RADIUS)
    again = RunRecord.from_json(json.loads(json.dumps(doc)))
    assert again.to_json() == doc and again.is_swarm


def test_single_vehicle_records_have_no_swarm_keys():
    scenario = builtin_scenario('table_i')
    run = run_inprocess(rows_of([scenario])[:1], '6dof').runs[0]
    assert not run.is_swarm and not set(SWARM_KEYS) & set(run.to_json())


@pytest.mark.parametrize('index', [0, 1, 2])
def test_random_swarm_worlds_are_seeded_and_spaced(index):
    world = random_swarm_world(1, index)
    again = random_swarm_world(1, index)
    tasks = world.tests[0].vehicles
    assert VEHICLES[0] <= len(tasks) <= VEHICLES[1]
    assert [t.start.tolist() for t in tasks] == [t.start.tolist() for t in again.tests[0].vehicles]
    for key in ('start', 'goal'):
        pts = np.array([getattr(t, key) for t in tasks])
        gaps = [np.linalg.norm(pts[i] - pts[j]) for i in range(len(pts))
                for j in range(i + 1, len(pts))]
        assert min(gaps) > SPACING_M
    assert world.tags['generator'] == 'random' and world.name == f'swarm_1_{index:04d}'


def test_swarm_suite_is_the_shipped_scenarios_then_the_random_worlds():
    name, scenarios = load_suite('swarm', seed=1, count=2)
    assert name == 'swarm'
    assert [s.name for s in scenarios] == [*SWARM_SCENARIOS, 'swarm_1_0000', 'swarm_1_0001']
    assert [s.name for s in load_suite('swarm')[1]] == list(SWARM_SCENARIOS)


def test_the_swarm_report_says_what_the_vehicles_flew_on_and_is_stamped(tmp_path):
    import dataclasses

    from apf_experiments.reports.swarm import write_swarm_markdown

    rows = [_row('swap_2')]
    run = run_inprocess(rows, 'point')
    for perception, title in (('truth', '# Several vehicles\n'), ('lidar', '# Several vehicles on '
                                                                  'the LiDAR\n')):
        path = tmp_path / f'{perception}.md'
        write_swarm_markdown(path, rows=rows,
                             model_runs=[dataclasses.replace(run, perception=perception)],
                             total_wall_s=1.0, command='experiments.py', revision='`abc1234`')
        text = path.read_text()
        assert text.startswith(title)
        assert 'Code `abc1234`, measured on ' in text
        assert ('own simulated LiDAR' in text) is (perception == 'lidar')
        assert '| swap_2 | robust | 2 | REACHED | 2/2 |' in text

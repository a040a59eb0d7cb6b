"""The in-process benchmarks' inputs (:mod:`apf_experiments.perf.core`): the random obstacle
fields and the paper batch are what the figures claim; no timing is asserted."""

from __future__ import annotations

import numpy as np

from apf_experiments.perf.core import (
    BATCH_START_JITTER_M,
    BENCHMARKS,
    EVAL_CLEARANCE_M,
    EVAL_GOAL,
    EVAL_POINT,
    OBSTACLE_FIELD_HALF_WIDTH_M,
    bench_swarm,
    paper_batch,
    random_obstacles,
)
from apf_experiments.perf.results import SEED, BenchConfig
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import COL_CX, COL_CY, COL_KIND, COL_RADIUS, KIND_CYLINDER
from quad_sim.core.scenario import paper_suite


def test_the_benchmarks_and_their_order() -> None:
    assert list(BENCHMARKS) == ['apf_evals_per_s', 'sim_rtf_single', 'batch_scenario_s_per_s',
                                'batch_scenario_s_per_s_dt4ms', 'swarm_vehicle_s_per_s',
                                'loop_profile_us_per_sim_s', 'sweep_flights_per_s',
                                'sweep_flights_per_s_workers2', 'sweep_workers2_ratio',
                                'lidar_scan_ms', 'map_update_ms', 'apf_eval_map_us']


def test_the_swarm_benchmark_flies_the_16_vehicle_swap_to_its_goals() -> None:
    result = bench_swarm(BenchConfig(repeats=1))
    assert result.unit == 'vehicle s / wall s' and result.value > 0.0
    assert result.details['vehicles'] == 16 and result.details['outcome'] == 'REACHED'
    assert result.details['min_separation_m'] > 0.96


def test_random_obstacles_keep_clear_of_the_evaluation_point_and_goal() -> None:
    obs = random_obstacles(200, np.random.default_rng(SEED))
    rows = obs.rows
    assert rows.shape[0] == 200 and np.all(rows[:, COL_KIND] == KIND_CYLINDER)
    xy = rows[:, [COL_CX, COL_CY]]
    assert np.all(np.abs(xy - EVAL_POINT[:2]) <= OBSTACLE_FIELD_HALF_WIDTH_M)
    for where in (EVAL_POINT, EVAL_GOAL):
        gap = np.linalg.norm(xy - where[:2], axis=1) - rows[:, COL_RADIUS]
        assert gap.min() >= EVAL_CLEARANCE_M
    points = np.mean(rows[:, COL_RADIUS] == 0.0)
    assert 0.35 < points < 0.65  # about half are the paper's points


def test_random_obstacles_follow_the_seed() -> None:
    a = random_obstacles(10, np.random.default_rng(SEED)).rows
    b = random_obstacles(10, np.random.default_rng(SEED)).rows
    c = random_obstacles(10, np.random.default_rng(SEED + 1)).rows
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_the_paper_batch_tiles_the_48_rows_with_jittered_starts() -> None:
    rows = [(t.start, t.goal) for s in paper_suite() for t in s.tests]
    assert len(rows) == 48
    starts, goals, sets, methods = paper_batch(100, np.random.default_rng(SEED))
    assert starts.shape == goals.shape == (100, 3) and len(sets) == len(methods) == 100
    for k in (0, 47, 48, 99):
        start, goal = rows[k % 48]
        np.testing.assert_array_equal(goals[k], goal)
        assert starts[k, 2] == start[2]  # the jitter is horizontal
    jitter = starts[:, :2] - np.array([rows[k % 48][0][:2] for k in range(100)])
    assert 0.0 < np.std(jitter) < 2 * BATCH_START_JITTER_M
    assert sets[48] is sets[0] and methods[48] is methods[0]


def test_the_perception_benchmarks_measure_a_scan_an_update_and_a_command() -> None:
    from apf_experiments.perf.results import BenchConfig

    cfg = BenchConfig(repeats=1, apf_calls=2000)
    scan = BENCHMARKS['lidar_scan_ms'](cfg)
    assert scan.value > 0.0 and scan.details['beams'] == LidarSpec().rays
    assert 0 < scan.details['returns'] <= scan.details['beams']
    update = BENCHMARKS['map_update_ms'](cfg)
    assert update.value > 0.0 and update.details['cells'] > 0 and update.details['clusters'] > 0
    command = BENCHMARKS['apf_eval_map_us'](cfg)
    assert command.value > 0.0 and command.details['hard_rows'] > 0
    assert all('cpu_ms' in r.details or 'cpu_us' in r.details for r in (scan, update, command))

"""The long-run check (:mod:`apf_experiments.graph.soak`, ``scripts/soak.py``): its goal drawing,
its
verdict, and a short run of the real graph (a few simulated seconds instead of an hour)."""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from apf_experiments.graph.soak import (
    CRITERIA,
    MEMORY_GROWTH_LIMIT_MB,
    GoalPicker,
    SoakOptions,
    count_lines,
    judge,
    main_exit_code,
    rss_mb,
)
from apf_experiments.worlds.generator import random_world
from apf_experiments.worlds.rules import WorldParams
from apf_msgs_py import names
from apf_msgs_py.core.obstacles import min_clearance

ROOT = Path(__file__).resolve().parents[1]
SOAK = ROOT / 'scripts' / 'soak.py'
SMOKE_HOURS = 0.002  # 7.2 simulated s: the plumbing of every figure, not a soak
SMOKE_WALL_S = 400.0
NODES = (names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE)


def test_goals_are_free_far_enough_reachable_and_follow_the_seed() -> None:
    sc = random_world(1, 0)
    params = WorldParams()
    position = sc.tests[0].start

    def draw() -> list[tuple[np.ndarray, bool, int]]:
        picker = GoalPicker(sc, 1, 0)
        return [picker.pick(position, 0.0) for _ in range(3)]

    first, again = draw(), draw()
    for (goal, reachable, _), (goal2, _, _) in zip(first, again, strict=True):
        assert np.array_equal(goal, goal2)
        assert reachable
        assert np.linalg.norm(goal - position) >= 4.0
        assert float(min_clearance(sc.obstacles.rows, sc.obstacles.vertices, goal)) >= \
            params.goal_clearance_m
        assert np.all(np.abs(goal[:2]) <= params.half_width_m - params.edge_margin_m)
        assert params.z_range_m[0] <= goal[2] <= params.z_range_m[1]
    other = GoalPicker(sc, 2, 0).pick(position, 0.0)[0]
    assert not np.array_equal(other, first[0][0])


def report(**changes: object) -> dict:
    base: dict = {'rss_mb': {n: {'start': 190.0, 'end': 191.0, 'growth': 1.0} for n in NODES},
                  'deadline_misses': {'lockstep_fallbacks': 0, 'controller_holds': 0},
                  'nodes_died': {}, 'reachable_not_reached': 0}
    base.update(changes)
    return base


def test_the_verdict_names_each_criterion() -> None:
    assert judge(report()) == dict.fromkeys(CRITERIA, True)
    grown = report(rss_mb={n: {'start': 190.0, 'end': 190.0 + MEMORY_GROWTH_LIMIT_MB,
                               'growth': MEMORY_GROWTH_LIMIT_MB} for n in NODES})
    assert judge(grown)['memory_flat'] is False
    gone = report(rss_mb={names.SIM_NODE: {'start': 190.0, 'end': None, 'growth': None}})
    assert judge(gone)['memory_flat'] is False
    assert judge(report(nodes_died={names.PLANNER_NODE: -9}))['no_node_died'] is False
    missed = report(deadline_misses={'lockstep_fallbacks': 0, 'controller_holds': 1})
    assert judge(missed)['no_deadline_miss'] is False
    assert judge(report(reachable_not_reached=1))['reachable_goals_reached'] is False


def test_memory_and_lines_are_read_from_proc_and_the_logs(tmp_path: Path) -> None:
    mine = rss_mb(os.getpid())
    assert mine is not None and mine > 1.0
    assert rss_mb(2 ** 22 + 7) is None  # above the kernel's pid_max: no such process
    log = tmp_path / 'node.log'
    log.write_text('a\nno setpoint for 0.5 s: holding\nb\n')
    assert count_lines(log) == 3 and count_lines(log, 'no setpoint for') == 1
    assert count_lines(tmp_path / 'missing.log') == 0


def test_bad_options_are_refused_with_the_value() -> None:
    with pytest.raises(ValueError, match='hours must be finite and > 0, got -1'):
        SoakOptions(hours=-1.0)
    with pytest.raises(ValueError, match='world must be an integer >= 0'):
        SoakOptions(hours=1.0, world=-2)
    proc = subprocess.run([sys.executable, str(SOAK), '--hours', 'nan'], capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.returncode == 2 and 'hours must be finite' in proc.stderr


def test_a_short_soak_reports_every_figure(tmp_path: Path) -> None:
    out = tmp_path / 'soak.json'
    proc = subprocess.run([sys.executable, str(SOAK), '--hours', str(SMOKE_HOURS), '--out',
                           str(tmp_path / 'run'), '--json', str(out)], capture_output=True,
                          text=True, timeout=SMOKE_WALL_S, check=False)
    r = json.loads(out.read_text())
    # A healthy graph on a short soak meets every criterion: a failing one (a deadline miss,
    # memory growth, a reachable goal left) fails the test, and the program exits 1 on it.
    failed = [c for c, ok in r['criteria'].items() if not ok]
    assert proc.returncode == 0 and not failed, f'{failed}\n{proc.stdout}\n{proc.stderr}'
    assert main_exit_code({**r, 'passed': False}) == 1
    assert r['sim_time_s'] >= SMOKE_HOURS * 3600.0
    assert r['goals_sent'] >= 1 and r['goals'][0]['goal'] == \
        [round(float(v), 3) for v in random_world(1, 0).tests[0].goal]
    assert r['nodes_died'] == {}
    assert set(r['rss_mb']) == set(NODES)
    for figures in r['rss_mb'].values():
        assert figures['start'] > 10.0 and figures['end'] > 10.0
    assert set(r['log_lines']) == set(NODES) and all(n > 0 for n in r['log_lines'].values())
    assert set(r['deadline_misses']) == {'lockstep_fallbacks', 'controller_holds'}
    assert list(r['criteria']) == list(CRITERIA)
    assert r['passed'] is all(r['criteria'].values())
    assert (proc.returncode == 0) is r['passed']
    assert 'criteria:' in proc.stdout

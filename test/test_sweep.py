"""Gain studies (apf_experiments.runs.sweep, scripts/sweep.py): the spec's checks, the
combinations,
the front and the best one, and the same JSON serially and on two local workers."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from apf_experiments.runs.distributed import Engine
from apf_experiments.runs.sweep import (
    SpecError,
    best_index,
    combinations,
    markdown,
    pareto_front,
    parse_spec,
    run_sweep,
)

ROOT = Path(__file__).resolve().parents[1]
BASE: dict[str, Any] = {'method': 'robust', 'model': 'point', 'suite': 'random', 'seed': 1,
                        'count': 3, 'grid': {'apf.influence_radius_m': [2.0, 4.0]}}


@pytest.fixture(autouse=True)
def own_world_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('APF_WORLD_CACHE_DIR', str(tmp_path / 'world_cache'))


def _script():
    spec = importlib.util.spec_from_file_location('sweep_script', ROOT / 'scripts' / 'sweep.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('change, message', [
    ({'colour': 'red'}, "unknown spec key 'colour'"),
    ({'grid': {'apf.no_such_gain': [1.0]}}, "unknown planner parameter 'apf.no_such_gain'"),
    ({'grid': {'viz.rate_hz': [1.0]}}, 'not a planner parameter the flights read'),
    ({'grid': {'apf.influence_radius_m': [2.0, 200.0]}},
     r'apf.influence_radius_m must lie in \[0.01, 100\], got 200.0'),
    ({'grid': {'apf.influence_radius_m': 2.0}}, 'give a non-empty list'),
    ({'grid': {'apf.influence_radius_m': [True]}}, 'must be a number'),
    ({'grid': {'apf.influence_radius_m': [0.005]}}, r'must lie in \[0.01, 100\]'),
    ({'grid': {'apf.min_distance_m': [5.0]}}, 'min_distance_m must lie in'),
    ({'suite': 'paper'}, 'seed and count go with suite random'),
    ({'model': 'both'}, 'model must be one of 6dof, point'),
    ({'method': 'magic'}, 'method must be one of'),
    ({'count': 0}, 'count must be a whole number >= 1'),
    ({'grid': {}}, 'needs a grid or a random block'),
    ({'random': {'samples': 2, 'seed': 1, 'ranges': {}, 'extra': 1}}, 'unknown key random.extra'),
    ({'random': {'samples': 2, 'seed': 1, 'ranges': {'apf.max_speed_m_s': [3.0, 1.0]}}},
     'low must be below high'),
])
def test_a_bad_spec_is_one_clear_line(change: dict[str, Any], message: str) -> None:
    with pytest.raises(SpecError, match=message) as err:
        parse_spec({**BASE, **change})
    assert '\n' not in str(err.value)


def test_every_planner_parameter_the_flights_read_can_be_swept() -> None:
    """The apf.* and progress.* names of the planner's config file are the sweep's names."""
    doc = yaml.safe_load((ROOT / 'src/apf_planner/config/apf_planner.yaml').read_text())
    params = doc['apf_planner']['ros__parameters']
    names = [f'{group}.{k}' for group in ('apf', 'progress') for k in params[group]]
    assert len(names) > 20
    grid = {n: [params[n.split('.')[0]][n.split('.')[1]]] for n in names}
    spec = parse_spec({**BASE, 'grid': grid})
    assert [n for n, _ in spec.grid] == names


def test_combinations_grid_product_then_random_samples() -> None:
    spec = parse_spec({**BASE, 'grid': {'apf.influence_radius_m': [2, 3],
                                        'apf.robust_safety_radius_m': [0.6, 0.68]},
                       'random': {'samples': 3, 'seed': 7,
                                  'ranges': {'apf.max_speed_m_s': [1.0, 3.0]}}})
    combos = combinations(spec)
    assert combos[:4] == [
        {'apf.influence_radius_m': 2.0, 'apf.robust_safety_radius_m': 0.6},
        {'apf.influence_radius_m': 2.0, 'apf.robust_safety_radius_m': 0.68},
        {'apf.influence_radius_m': 3.0, 'apf.robust_safety_radius_m': 0.6},
        {'apf.influence_radius_m': 3.0, 'apf.robust_safety_radius_m': 0.68}]
    drawn = [c['apf.max_speed_m_s'] for c in combos[4:]]
    assert len(drawn) == 3 and all(1.0 <= v <= 3.0 for v in drawn)
    assert combinations(spec) == combos  # a fixed seed draws the same samples


def _entry(success: float | None, time_s: float | None, collisions: float = 0.0) -> dict:
    return {'success_rate': success, 'median_time_to_goal_s': time_s,
            'collision_rate': collisions}


def test_front_and_best() -> None:
    entries = [_entry(0.9, 10.0), _entry(1.0, 12.0), _entry(0.8, 11.0), _entry(1.0, 9.0, 0.1),
               _entry(0.0, None), _entry(1.0, 12.0)]
    assert pareto_front(entries) == [False, False, False, True, False, False]
    assert best_index(entries) == 1  # no collision, highest success, then fastest, then first
    assert best_index([_entry(1.0, 9.0, 0.2), _entry(0.5, 9.0, 0.1)]) == 1


def test_the_sweep_json_is_the_same_serially_and_on_two_workers(tmp_path: Path) -> None:
    spec_file = tmp_path / 'spec.yaml'
    spec_file.write_text(yaml.safe_dump({**BASE, 'count': 4}), encoding='utf-8')
    script = _script()
    assert script.main([str(spec_file), '--json', str(tmp_path / 'serial.json'),
                        '--markdown', str(tmp_path / 'table.md'),
                        '--plot', str(tmp_path / 'front.png')]) == 0
    assert script.main([str(spec_file), '--json', str(tmp_path / 'dask.json'),
                        '--workers', '2']) == 0
    serial = (tmp_path / 'serial.json').read_bytes()
    assert serial == (tmp_path / 'dask.json').read_bytes()
    doc = json.loads(serial)
    assert [c['params'] for c in doc['combinations']] == [{'apf.influence_radius_m': 2.0},
                                                         {'apf.influence_radius_m': 4.0}]
    for c in doc['combinations']:
        assert set(c) == {'params', 'flights', 'success_rate', 'collision_rate',
                          'median_time_to_goal_s', 'median_path_ratio', 'pareto'}
        assert c['flights'] == 4
    assert doc['best']['index'] in (0, 1) and 'best_rule' in doc
    assert (tmp_path / 'table.md').read_text().count('\n| ') == 3
    assert (tmp_path / 'front.png').stat().st_size > 1000


def test_a_spec_error_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec_file = tmp_path / 'spec.yaml'
    spec_file.write_text(yaml.safe_dump({**BASE, 'grd': {}}), encoding='utf-8')
    assert _script().main([str(spec_file), '--json', str(tmp_path / 'x.json')]) == 2
    assert "unknown spec key 'grd'" in capsys.readouterr().err


def test_the_paper_suite_and_progress_rule() -> None:
    spec = parse_spec({'method': 'new', 'model': 'point', 'suite': 'paper',
                       'grid': {'progress.goal_tolerance_m': [1.0],
                                'progress.speed_tolerance_m_s': [1.0, 0.1]}})
    with Engine() as engine:
        doc = run_sweep(spec, engine)
    assert [c['flights'] for c in doc['combinations']] == [48, 48]
    assert doc['combinations'][0]['median_time_to_goal_s'] < \
        doc['combinations'][1]['median_time_to_goal_s']
    assert '| 0' in markdown(doc)

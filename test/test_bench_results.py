"""The benchmarks' shared pieces (:mod:`apf_experiments.perf.results`): best and median, the
targets and their verdicts, the printed table and the JSON document. No timing is asserted."""

from __future__ import annotations

import json

import pytest

from apf_experiments.perf.results import (
    MAX_TARGETS,
    SEED,
    TARGETS,
    BenchConfig,
    BenchResult,
    bench_document,
    best_and_median,
    environment,
    format_table,
    format_value,
    verdict,
)

HEADLINE_KEYS = ('apf_evals_per_s', 'sim_rtf_single', 'batch_scenario_s_per_s', 'graph_rtf_fast',
                 'graph_latency_p99_ms', 'graph_hostile_on_time_pct', 'swarm_vehicle_s_per_s',
                 'sweep_workers2_ratio', 'lidar_scan_ms', 'map_update_ms', 'apf_eval_map_us')
"""Keys of out/bench.json that other tools (the README's figures) read."""


def test_best_is_the_largest_rate_and_the_median_the_middle() -> None:
    assert best_and_median([3.0, 1.0, 2.0]) == (3.0, 2.0)
    assert best_and_median([4.0, 1.0, 2.0, 3.0]) == (4.0, 2.5)
    assert best_and_median([5.0]) == (5.0, 5.0)
    with pytest.raises(ValueError, match='no samples'):
        best_and_median([])


def test_every_headline_key_has_a_target() -> None:
    assert set(HEADLINE_KEYS) == set(TARGETS) | set(MAX_TARGETS)
    assert TARGETS['apf_evals_per_s'] == ('10', 100_000.0)
    assert MAX_TARGETS == {'graph_latency_p99_ms': 3.0, 'lidar_scan_ms': 10.0,
                           'map_update_ms': 5.0, 'apf_eval_map_us': 200.0}


def test_format_value() -> None:
    assert format_value(1234567.8) == '1,234,568'
    assert format_value(100.0) == '100'
    assert format_value(99.994) == '99.99'
    assert format_value(0.5) == '0.50'


@pytest.mark.parametrize(('name', 'value', 'text'), [
    ('sim_rtf_single', 50.0, 'target >= 50.00: ok'),
    ('sim_rtf_single', 49.9, 'target >= 50.00: BELOW'),
    ('batch_scenario_s_per_s', 25_000.0, 'target >= 20,000: ok'),
    ('apf_evals_per_s', {'2': 10.0, '10': 150_000.0}, 'target >= 100,000 at 10: ok'),
    ('apf_evals_per_s', {'2': 1e9, '10': 99_999.0}, 'target >= 100,000 at 10: BELOW'),
    ('graph_latency_p99_ms', 2.9, 'target < 3.00: ok'),
    ('graph_latency_p99_ms', 3.0, 'target < 3.00: ABOVE'),
    ('graph_hostile_on_time_pct', 99.0, 'target >= 99.00: ok'),
    ('graph_hostile_on_time_pct', 98.9, 'target >= 99.00: BELOW'),
    ('loop_profile_us_per_sim_s', {'control': 1.0}, ''),
    ('batch_scenario_s_per_s_dt4ms', 1.0, ''),
])
def test_verdict(name: str, value: float | dict[str, float], text: str) -> None:
    assert verdict(name, value) == text


def test_a_keyed_result_without_an_entry_is_judged_by_its_smallest(monkeypatch) -> None:
    monkeypatch.setitem(TARGETS, 'keyed', (None, 10.0))
    assert verdict('keyed', {'a': 50.0, 'b': 9.0}).endswith('BELOW')
    assert verdict('keyed', {'a': 50.0, 'b': 10.0}) == 'target >= 10.00: ok'


def test_the_table() -> None:
    results = {
        'sim_rtf_single': BenchResult(4321.0, 'sim s / wall s'),
        'apf_evals_per_s': BenchResult({'2': 900_000.0, '10': 700_000.0}, 'evaluations/s'),
    }
    assert format_table(results).split('\n') == [
        'sim_rtf_single                      4,321  sim s / wall s  target >= 50.00: ok',
        'apf_evals_per_s (evaluations/s)  target >= 100,000 at 10: ok',
        '    2                                       900,000',
        '    10                                      700,000',
    ]


def test_the_json_document_keeps_every_key() -> None:
    results = {'sim_rtf_single': BenchResult(50.0, 'sim s / wall s', {'best': 50.0}),
               'apf_evals_per_s': BenchResult({'10': 1.0}, 'evaluations/s')}
    env = environment()
    doc = bench_document(results, env, BenchConfig.quick(), quick=True)
    assert list(doc) == ['sim_rtf_single', 'apf_evals_per_s', 'units', 'details', 'environment',
                         'config']
    assert doc['sim_rtf_single'] == 50.0 and doc['apf_evals_per_s'] == {'10': 1.0}
    assert doc['units'] == {'sim_rtf_single': 'sim s / wall s', 'apf_evals_per_s': 'evaluations/s'}
    assert doc['details'] == {'sim_rtf_single': {'best': 50.0}, 'apf_evals_per_s': {}}
    assert doc['config'] == {'quick': True, 'repeats': 2, 'seed': SEED}
    assert set(env) == {'python', 'numpy', 'numba', 'numba_threads', 'numba_threading_layer',
                        'cpu_count', 'machine', 'processor', 'timing'}
    json.dumps(doc)


def test_quick_measures_less() -> None:
    full, quick = BenchConfig(), BenchConfig.quick()
    assert (quick.repeats, quick.apf_calls, quick.single_flights, quick.graph_runs) == \
        (2, 50_000, 5, 1)
    assert quick.batch_size == full.batch_size == 1000

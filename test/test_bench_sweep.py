"""The sweep throughput benchmark (apf_experiments.perf.sweep): one shared measurement behind its
three keys, the world cache off while it runs; no timing is asserted."""

from __future__ import annotations

import dataclasses
import os

import pytest

from apf_experiments.perf import sweep as bench_sweep
from apf_experiments.perf.results import BenchConfig
from apf_experiments.worlds.cache import ENV_SWITCH, cache_enabled


def test_three_keys_from_one_small_measurement(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_SWITCH, raising=False)
    seen = []
    real = bench_sweep._serial

    def serial(count: int):
        seen.append(cache_enabled())
        return real(count)

    monkeypatch.setattr(bench_sweep, '_serial', serial)
    cfg = dataclasses.replace(BenchConfig.quick(), sweep_count=4, sweep_repeats=1)
    serial_result = bench_sweep.bench_sweep_serial(cfg)
    workers = bench_sweep.bench_sweep_workers2(cfg)
    ratio = bench_sweep.bench_sweep_ratio(cfg)
    assert seen == [False]  # measured once, with every world generated
    assert ENV_SWITCH not in os.environ
    assert serial_result.value > 0 and workers.value > 0
    assert ratio.value == pytest.approx(workers.value / serial_result.value)
    run = workers.details['repeats'][0]
    assert run['succeeded'] == 4 and run['blocks'] == 1 and run['cluster_start_s'] > 0
    assert run['warm_up_s'] > 0
    assert {'load_before', 'load_after', 'worlds_s'} <= set(serial_result.details['repeats'][0])

"""The graph benchmarks' pure parts (:mod:`apf_experiments.perf.graph`): reading the simulator's
latency line, the median p99, the registry. The launches themselves run in ``make bench``."""

from __future__ import annotations

from pathlib import Path

import pytest

from apf_experiments.perf.graph import (
    LatencyRun,
    SetpointRun,
    median_p99_ms,
    parse_latency,
    parse_setpoints,
)
from apf_experiments.perf.graph_suite import GRAPH_BENCHMARK_NAMES, graph_benchmarks

# As quad_sim.node.QuadSimNode.latency_report writes it (three decimals).
LOG = ('[INFO] [quad_sim]: lockstep off\n'
       '[INFO] [quad_sim]: latency odom->rotor command: n=2496 median=0.412 ms p99=1.930 ms '
       'max=7.051 ms\n')


def test_parse_latency_reads_the_simulators_line() -> None:
    run = parse_latency(LOG)
    assert run == LatencyRun(samples=2496, median_ms=0.412, p99_ms=1.93, max_ms=7.051)
    assert run.as_dict() == {'samples': 2496, 'median_ms': 0.412, 'p99_ms': 1.93,
                            'max_ms': 7.051}


def test_a_log_without_the_line_is_an_error() -> None:
    with pytest.raises(RuntimeError, match='no latency line'):
        parse_latency('[INFO] [quad_sim]: latency: no answered odometry\n')


def test_the_median_p99_is_the_middle_run() -> None:
    def run(p99: float) -> LatencyRun:
        return LatencyRun(1, 0.1, p99, 9.0)

    assert median_p99_ms([run(3.0), run(1.0), run(2.0)]) == 2.0
    assert median_p99_ms([run(4.0), run(1.0)]) == 4.0
    assert median_p99_ms([run(0.5)]) == 0.5


def test_the_registry_runs_the_given_launch_script() -> None:
    script = Path('/somewhere/launch.py')
    benches = graph_benchmarks(script)
    assert list(benches) == list(GRAPH_BENCHMARK_NAMES) == [
        'graph_rtf_fast', 'graph_latency_p99_ms', 'graph_latency_p99_ms_viz_off',
        'graph_latency_p99_ms_recording', 'graph_hostile_on_time_pct', 'graph_rtf_swarm4',
        'graph_latency_p99_ms_foxglove', 'foxglove_view_cpu_pct']
    assert all(b.args == (script,) for b in benches.values())  # type: ignore[attr-defined]


def test_parse_setpoints_reads_the_controllers_line_and_counts_holds() -> None:
    log = ('[WARN] [quad_controller]: no setpoint yet: holding position [0.0, 8.0, 2.0]\n'
           '[WARN] [quad_controller]: no setpoint for 0.5 s: holding position [1.0, 2.0, 2.0]\n'
           '[quad_controller] setpoints: instants=400 on_time=398 on_time_pct=99.50 '
           'period=20.0 ms; refused: cmd_vel 812\n')
    run = parse_setpoints(log)
    assert run == SetpointRun(instants=400, on_time=398, on_time_pct=99.5, holds=1)
    with pytest.raises(RuntimeError, match='no setpoint line'):
        parse_setpoints('[quad_controller] setpoints: too few to judge; refused: none\n')

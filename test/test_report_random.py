"""apf_experiments.reports.random_worlds: the random-suite report and its shared cells."""

from dataclasses import replace
from pathlib import Path

from test_record import random_record

from apf_experiments.reports.random_worlds import (
    failure_line,
    num_text,
    percent,
    run_summary_line,
    summary_cells,
    write_random_markdown,
)
from apf_experiments.runs.backends import ModelRun


class _Row:
    def __init__(self, method: str) -> None:
        self.method = method


def _runs():
    ok = random_record(index=0, category='clutter', reached=True, outcome='REACHED',
                       time_to_goal_s=9.0, final_distance_m=0.05, path_length_m=12.0,
                       final_position=(10.0, 0.0, 2.0), escape_plans=0)
    stuck = random_record(index=1, category='gap')
    hit = random_record(index=2, category='crossing', moving=True, reached=True,
                        outcome='COLLIDED', collided=True, time_to_goal_s=11.0,
                        min_clearance_m=0.1, final_distance_m=0.05)
    return [ok, stuck, hit]


def test_cells_and_lines() -> None:
    assert percent(1, 3) == '33.3 %' and percent(0, 0) == '-'
    assert num_text(None) == '-' and num_text(float('nan')) == '-' and num_text(2.345) == '2.3'
    assert summary_cells(_runs()) == '3 | 33.3 % | 33.3 % | 9.0 | 1.20 | 1 | 0 | 0'
    crashed = replace(_runs()[1], outcome='CRASHED', ground_impact_m_s=4.0)
    assert summary_cells([*_runs(), crashed]).endswith(' | 1 | 0 | 1')
    assert failure_line(_runs()[1], 'point') == (
        '- world **1** (`random_1_0003`, gap), robust, point: STUCK (local minimum), final '
        'distance 4.00 m, min clearance 0.50 m, 2 escape plan(s), ended at (6.00, 0.10, 2.00)')
    run = ModelRun('inprocess', '6dof', _runs(), 2.0, [None] * 3)
    assert run_summary_line(run) == ('inprocess 6dof: 3 flights in 2.0 s wall, 1 succeeded, '
                                     '1 collided')


def test_random_report(tmp_path: Path) -> None:
    path = tmp_path / 'random.md'
    run = ModelRun('inprocess', '6dof', _runs(), 2.0, [None] * 3)
    write_random_markdown(path, rows=[_Row('robust')] * 3, model_runs=[run], figures=[],
                          total_wall_s=5.0, command='c', seed=1, count=3)
    text = path.read_text()
    assert text.startswith('# Random worlds: seed 1, 3 worlds\n')
    assert 'within 0.1 m at under 0.1 m/s for 1 s, within the time limit' in text
    assert '| 6-DOF | robust | 3 | 33.3 % | 33.3 % | 9.0 | 1.20 | 1 | 0 | 0 | 2.0 s |' in text
    assert '| gap | robust | 1 | 0.0 % |' in text
    assert '| *moving obstacles* | robust | 1 | 0.0 % | 100.0 % |' in text
    assert '- world **2** (`random_1_0003`, crossing, moving), robust, 6-DOF: COLLIDED' in text
    assert '- world **0**' not in text

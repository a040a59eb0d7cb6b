"""apf_experiments.reports.paper: the paper report's content on small hand-made runs."""

import os
from pathlib import Path

from experiments_fixtures import rows_of_pole
import numpy as np

from apf_experiments.reports.paper import write_markdown
from apf_experiments.reports.stamp import stamp_line
from apf_experiments.runs.backends import ModelRun
from apf_experiments.runs.record import RunsDocument


def _runs(rows, model, reached, finals):
    runs = [row.record(reached=ok, outcome='REACHED' if ok else 'STUCK',
                       time_to_goal_s=8.0 if ok else None, final_distance_m=0.05 if ok else 4.0,
                       path_length_m=8.5, min_clearance_m=0.2 if model == '6dof' and ok else 0.9,
                       collided=model == '6dof' and ok)
            for row, ok in zip(rows, reached, strict=True)]
    return ModelRun('inprocess', model, runs, 1.5, finals)


def test_paper_report(tmp_path: Path) -> None:
    rows = rows_of_pole(tmp_path)
    six = _runs(rows, '6dof', [True, True], [np.array([3.0, 3.0, 2.0]), np.array([6, 5, 2.0])])
    point = _runs(rows, 'point', [False, True], [np.array([-0.6, -0.6, 2.0]),
                                                 np.array([6.0, 5.0, 2.0])])
    ros = RunsDocument('paper', 'ros', '6dof', (six.runs[0],))
    path = tmp_path / 'report.md'
    fig = tmp_path / 'figs' / 'table_ii.png'
    write_markdown(path, suite='custom', rows=rows, model_runs=[six, point], figures=[fig],
                   total_wall_s=12.0, command='python scripts/experiments.py --x',
                   compare=ros, revision='`abc1234`')
    text = path.read_text()
    assert 'Command: `python scripts/experiments.py --x`' in text
    assert text.splitlines()[4] == stamp_line('`abc1234`')
    assert f'{os.cpu_count()} core' in text.splitlines()[4]
    assert ('cascaded controller (1 kHz RK4, controller 250 Hz, planner 50 Hz)' in text)
    assert ('within 0.1 m of the goal at under 0.1 m/s for 1 s within 20 simulated s' in text)
    assert '| 6-DOF | **1 / 2** | 1 | 2 | 1.5 s |' in text
    assert '| point | **0 / 2** | 2 | 0 | 1.5 s |' in text
    assert ('| table_ii | 1 | Red | new | (-3, -3) | (3, 3) | yes | yes = | 8.0 | 0.20 | '
            'no (stuck) **x** | - | 0.90 |') in text
    assert '- **6-DOF, table_ii test 2** (paper no, ours yes): cannot fail' in text
    assert '- **point, table_ii test 1** (paper yes, ours no): the start lies on a symmetry' \
        in text
    assert 'reaches the goal at 8.0 s' in text
    assert '- 6-DOF, table_ii test 1 from (-3, -3): reached but collided, min clearance 0.20 m.' \
        ' The start is on a symmetry line' in text
    assert '## Backend `ros` against `inprocess` (6-DOF)' in text
    assert 'Same reached flag on **1 / 1** rows.' in text
    assert '| table_ii | 2 | yes | missing | - | - | - |' in text
    assert '![table_ii](figs/table_ii.png)' in text
    assert '| `goal_tolerance_m` | 0.1 |' in text

"""apf_experiments.reports.benchmark: the choice of a typical failure and the report sections on
small hand-made runs."""

from test_record import paper_record, random_record

from apf_experiments.reports.analysis import Diagnosis
from apf_experiments.reports.benchmark import (
    Flights,
    _category_table,
    _robust_failure_section,
    _verdict,
    failure_item,
    typical_failure,
)


def _flights() -> Flights:
    runs = [paper_record(method=m) for m in ('khatib', 'virtual', 'new', 'robust')]
    runs += [random_record(index=k, method='new', final_distance_m=d)
             for k, d in enumerate((5.0, 3.0, 4.0))]
    runs += [random_record(index=3, method='new', outcome='COLLIDED', collided=True)]
    runs += [random_record(index=k, method='robust', reached=True, outcome='REACHED',
                           time_to_goal_s=9.0, final_distance_m=0.05, category='clutter')
             for k in range(4)]
    return Flights('6dof', [object()] * len(runs), runs, 1.0)  # type: ignore[list-item]


def test_suites_come_from_the_records() -> None:
    f = _flights()
    assert len(f.suite('paper')) == 4 and len(f.suite('random', 'new')) == 4
    assert f.row_of(f.runs[5]) is f.rows[5]


def test_typical_failure_is_the_median_of_the_commonest_kind() -> None:
    f = _flights()
    run, kind = typical_failure(f, 'new')
    assert kind == 'local minimum' and run.index == 2  # final distances 3, 4, 5
    assert typical_failure(f, 'robust') is None


def test_verdict_and_category_table() -> None:
    f = _flights()
    lines = _verdict(f)
    assert lines[0].startswith('- `robust`, 6-DOF, random suite: succeeds in **100.0 %** of 4 '
                               'worlds with **0** collision(s)')
    assert '**met**' in lines[0]
    table = _category_table(f)
    assert table[0] == '| category | worlds | khatib | virtual | new | robust |'
    assert '| gap | 0 | - (0) | - (0) | 0.0 % (1) | - (0) |' in table  # worlds: robust's


def test_failure_items() -> None:
    f = _flights()
    d = Diagnosis('stuck: ended 4.00 m from the goal', None, 'no path')
    run = f.runs[4]
    assert failure_item('6dof', f.rows[4], run, d) == (
        '- 6-DOF, world **0** (gap): STUCK (local minimum): stuck: ended 4.00 m from the goal.')
    lines = _robust_failure_section({'6dof': f}, [('6dof', run, d)])
    assert lines[0] == ('- 6-DOF: 1 failure(s) (0 on the paper suite, 1 on the random suite); '
                        'flights that came to rest, by what the escape planner finds from where '
                        'they stopped: no path 1.')

"""apf_experiments.runs.record: the run record and the runs document, exactly as the JSON holds
them."""

import json
from pathlib import Path

import pytest

from apf_experiments.runs.record import (
    CRASH_KEYS,
    ERROR,
    PAPER_KEYS,
    RANDOM_KEYS,
    SUITE_PAPER,
    SUITE_RANDOM,
    RunRecord,
    RunsDocument,
)


def paper_record(**kw) -> RunRecord:
    values = dict(suite=SUITE_PAPER, scenario='table_ii', test=1, method='khatib',
                  start=(-3.0, 3.0, 2.0), goal=(2.0, -2.0, 2.0), paper_reached=False,
                  reached=True, outcome='REACHED', time_to_goal_s=7.5, final_distance_m=0.04,
                  path_length_m=7.2, min_clearance_m=2.1, collided=False)
    values.update(kw)
    return RunRecord(**values)


def random_record(**kw) -> RunRecord:
    values = dict(suite=SUITE_RANDOM, scenario='random_1_0003', test=1, method='robust',
                  start=(0.0, 0.0, 2.0), goal=(10.0, 0.0, 2.0), paper_reached=None,
                  reached=False, outcome='STUCK', time_to_goal_s=None, final_distance_m=4.0,
                  path_length_m=6.0, min_clearance_m=0.5, collided=False, index=3,
                  category='gap', density=0.031, moving=False, escape_plans=2,
                  final_position=(6.0, 0.1, 2.0))
    values.update(kw)
    return RunRecord(**values)


def test_paper_record_round_trips_with_the_schema_keys_in_order() -> None:
    r = paper_record()
    doc = r.to_json()
    assert tuple(doc) == PAPER_KEYS + CRASH_KEYS
    assert doc['ground_impact_m_s'] is None
    assert doc['start'] == [-3.0, 3.0, 2.0]
    assert RunRecord.from_json(doc) == r
    assert RunRecord.from_json(json.loads(json.dumps(doc))) == r


def test_random_record_adds_the_world_keys_after_the_paper_keys() -> None:
    r = random_record()
    doc = r.to_json()
    assert tuple(doc) == PAPER_KEYS + RANDOM_KEYS + CRASH_KEYS
    assert doc['final_position'] == [6.0, 0.1, 2.0]
    assert RunRecord.from_json(doc) == r
    assert r.as_mapping()['category'] == 'gap'
    assert not r.succeeded and paper_record().succeeded


def test_error_record_of_a_ros_flight() -> None:
    r = random_record(outcome=ERROR, final_distance_m=None, min_clearance_m=None,
                      escape_plans=None, final_position=None)
    doc = r.to_json()
    assert doc['final_position'] is None and doc['escape_plans'] is None
    assert RunRecord.from_json(doc) == r


def test_crashed_record_carries_the_impact_speed_after_every_other_key() -> None:
    assert CRASH_KEYS == ('ground_impact_m_s',)
    for make in (paper_record, random_record):
        r = make(outcome='CRASHED', reached=False, ground_impact_m_s=6.26)
        doc = r.to_json()
        assert list(doc)[-1] == 'ground_impact_m_s' and doc['ground_impact_m_s'] == 6.26
        assert RunRecord.from_json(json.loads(json.dumps(doc))) == r
        assert not r.succeeded


def test_a_run_written_before_the_ground_reads_as_one_without_a_crash() -> None:
    for make in (paper_record, random_record):
        doc = make().to_json()
        del doc['ground_impact_m_s']
        assert RunRecord.from_json(doc) == make()


@pytest.mark.parametrize('bad', [
    {'outcome': 'LOST'},
    {'suite': 'custom'},
])
def test_invalid_records_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        paper_record(**bad)


def test_random_record_needs_its_tags() -> None:
    with pytest.raises(ValueError, match='random-suite'):
        random_record(category=None)


def test_unknown_key_order_is_refused() -> None:
    doc = paper_record().to_json()
    doc['extra'] = 1
    with pytest.raises(ValueError, match='keys'):
        RunRecord.from_json(doc)
    swapped = dict(reversed(list(paper_record().to_json().items())))
    with pytest.raises(ValueError):
        RunRecord.from_json(swapped)


def test_document_writes_seed_and_count_only_for_the_random_suite(tmp_path: Path) -> None:
    paper = RunsDocument('paper', 'inprocess', '6dof', (paper_record(),), seed=1, count=5)
    assert list(paper.to_json()) == ['suite', 'backend', 'model', 'runs', 'perception']
    rand = RunsDocument('random', 'inprocess', 'point', (random_record(),), seed=1, count=5)
    assert list(rand.to_json()) == ['suite', 'backend', 'model', 'runs', 'seed', 'count',
                                    'perception']
    path = tmp_path / 'sub' / 'runs.json'
    rand.write(path)
    text = path.read_text()
    assert text.endswith('}\n') and text.startswith('{\n "suite": "random"')
    assert RunsDocument.read(path) == rand


def test_document_refuses_non_finite_numbers(tmp_path: Path) -> None:
    doc = RunsDocument('paper', 'inprocess', '6dof', (paper_record(path_length_m=float('inf')),))
    with pytest.raises(ValueError):
        doc.write(tmp_path / 'x.json')


def test_reading_a_file_that_is_not_runs_json(tmp_path: Path) -> None:
    path = tmp_path / 'x.json'
    path.write_text('{"runs": 3}')
    with pytest.raises(ValueError):
        RunsDocument.read(path)

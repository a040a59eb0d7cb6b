"""scripts/experiments.py as a program: the JSON schema it writes and how it refuses bad input.

Runs the script as a subprocess on a one-test scenario, in-process only; the ROS backend's
library call (``run_ros``) flies one short row through ``scripts/launch.py`` on the shapes and on
the LiDAR, on the topic tests' domain ids. The refusals of bad arguments and the options test
call the script's ``main()`` in this process (the exit code, the message and the JSON are the
same; a subprocess would only add its start-up); one refusal still checks the program's own exit
code.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / 'scripts' / 'experiments.py'
SWAP_2 = SCRIPT.parents[1] / 'src' / 'quad_sim' / 'scenarios' / 'swap_2.yaml'  # two vehicles
RUN_TIMEOUT_S = 120.0  # a cold numba cache compiles the closed loop once (~20 s)

SMALL_SCENARIO = """\
name: small
description: one New APF test next to a pole
altitude_m: 2.0
method: new
time_limit_s: 20
obstacles:
  - {type: cylinder, center: [0, 0], radius: 0.0}
tests:
  - {id: 1, start: [-3, 3], goal: [2, -2], paper_reached: true}
  - {id: 2, start: [4, 4], goal: [2, -2]}
"""

RUN_KEYS = {
    'scenario': str, 'test': int, 'method': str, 'start': list, 'goal': list,
    'paper_reached': (bool, type(None)), 'reached': bool, 'outcome': str,
    'time_to_goal_s': (float, type(None)), 'final_distance_m': float,
    'path_length_m': float, 'min_clearance_m': float, 'collided': bool,
}
CRASH_KEYS = {'ground_impact_m_s': (float, type(None))}
OUTCOMES = {'REACHED', 'STUCK', 'COLLIDED', 'TIMEOUT', 'CRASHED'}


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    # The child imports what this interpreter imports: its PYTHONPATH, then its sys.path.
    paths = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) + sys.path if p]
    env['PYTHONPATH'] = os.pathsep.join(dict.fromkeys(paths))
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


def in_process(*args: str, cwd: Path) -> tuple[int, str]:
    """``main(args)`` in this process, run in ``cwd``: its exit code (argparse's ``SystemExit``
    included) and what it wrote to stderr."""
    import contextlib
    import io

    main = _experiments_main()
    err = io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(old)
    return code, err.getvalue()


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / 'small.yaml'
    path.write_text(SMALL_SCENARIO)
    return path


def test_json_schema_is_exact(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / 'runs.json'
    proc = run('--scenario', str(scenario_file), '--backend', 'inprocess', '--json', str(out),
               cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert list(doc) == ['suite', 'backend', 'model', 'runs', 'perception']
    assert isinstance(doc['suite'], str)
    assert doc['backend'] == 'inprocess'
    assert doc['model'] == '6dof'
    assert [r['test'] for r in doc['runs']] == [1, 2]
    for r in doc['runs']:
        assert list(r) == list(RUN_KEYS) + list(CRASH_KEYS)
        for key, kind in {**RUN_KEYS, **CRASH_KEYS}.items():
            assert isinstance(r[key], kind), (key, r[key])
        for key in ('start', 'goal'):
            assert len(r[key]) == 3 and all(isinstance(v, float) for v in r[key])
        assert r['scenario'] == 'small'
        assert r['method'] == 'new'
        assert r['outcome'] in OUTCOMES
        assert r['reached'] == (r['time_to_goal_s'] is not None)
    first, second = doc['runs']
    assert first['start'] == [-3.0, 3.0, 2.0] and first['goal'] == [2.0, -2.0, 2.0]
    assert first['paper_reached'] is True and second['paper_reached'] is None
    assert first['reached'] and first['final_distance_m'] < 0.1
    assert 'inprocess 6dof: 2 flights' in proc.stderr


def test_method_and_model_options(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / 'runs.json'
    # In process: the options' effect on the JSON is the point (the program is run above).
    code, stderr = in_process('--scenario', str(scenario_file), '--model', 'point',
                              '--method', 'khatib', '--json', str(out), cwd=tmp_path)
    assert code == 0, stderr
    doc = json.loads(out.read_text())
    assert doc['model'] == 'point'
    assert {r['method'] for r in doc['runs']} == {'khatib'}


def test_unknown_scenario_key_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SMALL_SCENARIO.replace('time_limit_s: 20', 'time_limit_s: 20\nspeed: 3'))
    out = tmp_path / 'runs.json'
    proc = run('--scenario', str(bad), '--json', str(out), cwd=tmp_path)
    assert proc.returncode == 2
    assert "unknown key 'speed'" in proc.stderr
    assert 'bad.yaml' in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize('args', [
    ('--model', 'rigid'),
    ('--backend', 'gazebo'),
    ('--method', 'magic'),
    ('--suite', 'paper', '--seed', '3'),
    ('--backend', 'ros', '--model', 'point'),
    ('--model', 'both', '--json', 'x.json'),
    ('--no-such-option',),
    ('--scenario', str(SWAP_2), '--perception', 'lidar', '--backend', 'ros'),
])
def test_bad_arguments_exit_2(tmp_path: Path, args: tuple[str, ...]) -> None:
    code, stderr = in_process(*args, cwd=tmp_path)
    assert code == 2
    assert 'error' in stderr


RANDOM_KEYS = {
    'index': int, 'category': str, 'density': float, 'moving': bool,
    'escape_plans': int, 'final_position': list,
}


def test_random_suite_json_schema(tmp_path: Path) -> None:
    out = tmp_path / 'random.json'
    report = tmp_path / 'random.md'
    proc = run('--suite', 'random', '--seed', '1', '--count', '6', '--json', str(out),
               '--markdown', str(report), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert list(doc) == ['suite', 'backend', 'model', 'runs', 'seed', 'count',
                                    'perception']
    assert (doc['suite'], doc['backend'], doc['model']) == ('random', 'inprocess', '6dof')
    assert (doc['seed'], doc['count']) == (1, 6)
    assert [r['index'] for r in doc['runs']] == list(range(6))
    for r in doc['runs']:
        assert list(r) == list(RUN_KEYS) + list(RANDOM_KEYS) + list(CRASH_KEYS)
        for key, kind in {**RUN_KEYS, **RANDOM_KEYS, **CRASH_KEYS}.items():
            assert isinstance(r[key], kind), (key, r[key])
        assert r['scenario'] == f'random_1_{r["index"]:04d}'
        assert r['method'] == 'robust'  # the generated scenarios' own method
        assert r['paper_reached'] is None and r['test'] == 1
        assert r['outcome'] in OUTCOMES
        assert 0.0 <= r['density'] < 1.0 and len(r['final_position']) == 3
    text = report.read_text()
    assert text.startswith('# Random worlds: seed 1, 6 worlds')
    assert '| 6-DOF | robust | 6 |' in text
    assert 'inprocess 6dof: 6 flights' in proc.stderr


@pytest.mark.parametrize('args, reason', [
    (('--suite', 'random', '--count', '5'), 'needs --seed'),
    (('--suite', 'random', '--seed', '1'), 'needs --seed'),
    (('--suite', 'random', '--seed', '-1', '--count', '5'), '--seed must be >= 0'),
    (('--suite', 'random', '--seed', '1', '--count', '0'), '--count must be >= 1'),
])
def test_random_suite_needs_seed_and_count(tmp_path: Path, args: tuple[str, ...],
                                           reason: str) -> None:
    code, stderr = in_process(*args, cwd=tmp_path)
    assert code == 2
    assert reason in stderr


def test_missing_file_is_refused(tmp_path: Path) -> None:
    code, stderr = in_process('--scenario', str(tmp_path / 'nope.yaml'), cwd=tmp_path)
    assert code == 2
    assert 'nope.yaml' in stderr


# --- main() in this process, and the ROS backend -------------------------------------------

def _experiments_main():
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import experiments  # noqa: PLC0415 (scripts/ is not a package)
    finally:
        sys.path.remove(str(SCRIPT.parent))
    return experiments.main


def test_model_both_and_compare_json(tmp_path: Path, scenario_file: Path) -> None:
    from apf_experiments.runs.record import RunsDocument

    main = _experiments_main()
    runs = tmp_path / 'runs.json'
    assert main(['--scenario', str(scenario_file), '--json', str(runs)]) == 0
    doc = RunsDocument.read(runs)
    # Pretend another backend flew the same rows, one second later.
    other = RunsDocument('custom', 'ros', '6dof', tuple(
        type(r)(**{**{f: getattr(r, f) for f in r.__dataclass_fields__ if f != '_mapping'},
                   'time_to_goal_s': None if r.time_to_goal_s is None
                   else r.time_to_goal_s + 1.0}) for r in doc.runs))
    other_path = tmp_path / 'ros.json'
    other.write(other_path)
    report = tmp_path / 'report.md'
    assert main(['--scenario', str(scenario_file), '--model', 'both', '--markdown', str(report),
                 '--compare-json', str(other_path)]) == 0
    text = report.read_text()
    assert text.splitlines()[4].startswith('Code `')  # the stamp: commit and machine
    assert 'core' in text.splitlines()[4] and 'measured on' in text.splitlines()[4]
    assert 'backend `inprocess`, 2 rows x 2 model(s) (6-DOF, point)' in text
    assert '| 6-DOF | **1 / 1** |' in text
    # The point model slides along the symmetry line onto the pole's saddle and stays.
    assert '| point | **0 / 1** |' in text
    assert '- **point, small test 1** (paper yes, ours no): the start lies on a symmetry' in text
    assert '## Backend `ros` against `inprocess` (6-DOF)' in text
    assert 'Same reached flag on **2 / 2** rows.' in text
    assert 'median +1.00 s' in text
    assert 'counted from the simulator\'s start' in text  # the lag is explained


def test_compare_json_that_is_not_runs_json_exits_2(tmp_path: Path, scenario_file: Path) -> None:
    bad = tmp_path / 'bad.json'
    bad.write_text('{"suite": "paper"}')
    main = _experiments_main()
    assert main(['--scenario', str(scenario_file), '--markdown', str(tmp_path / 'r.md'),
                 '--compare-json', str(bad)]) == 2


ROS_SCENARIO = """\
name: short
description: one short New APF flight past a pole
altitude_m: 2.0
method: new
time_limit_s: 20
obstacles:
  - {type: cylinder, center: [0, 5], radius: 0.2}
tests:
  - {id: 1, start: [0, 0, 2], goal: [2, 0, 2], paper_reached: true}
"""


def test_run_ros_flies_one_row_through_launch_py(tmp_path: Path) -> None:
    from apf_experiments.runs.backends import run_ros
    from apf_experiments.runs.suites import rows_of
    from quad_sim.core.scenario import load_scenario

    pytest.importorskip('rclpy')
    path = tmp_path / 'short.yaml'
    path.write_text(ROS_SCENARIO)
    rows = rows_of([load_scenario(path)])
    run, problems = run_ros(rows, 1, tmp_path / 'ros', SCRIPT.parent / 'launch.py',
                            domain_ids=tuple(range(100, 200)))
    assert problems == []
    (record,) = run.runs
    assert (run.backend, run.model) == ('ros', '6dof')
    assert record.outcome == 'REACHED' and record.reached and not record.collided
    assert record.final_distance_m < 0.1 and record.time_to_goal_s is not None
    assert record.min_clearance_m is not None and record.min_clearance_m > 4.0
    assert run.final_positions[0] is not None


def test_run_ros_flies_one_row_on_the_lidar(tmp_path: Path) -> None:
    """--backend ros --perception lidar: launch.py flies the row with the planner on points
    alone, and the record is the in-process lidar flight's but for the graph's timing (same
    outcome; the same path to 2 % and clearance to 5 cm)."""
    from apf_experiments.runs.backends import run_inprocess, run_ros
    from apf_experiments.runs.suites import rows_of
    from apf_experiments.sim.perception import Perception
    from quad_sim.core.scenario import load_scenario

    pytest.importorskip('rclpy')
    path = tmp_path / 'short.yaml'
    path.write_text(ROS_SCENARIO)
    rows = rows_of([load_scenario(path)])
    run, problems = run_ros(rows, 1, tmp_path / 'ros', SCRIPT.parent / 'launch.py',
                            domain_ids=tuple(range(100, 200)), perception='lidar')
    assert problems == []
    assert (run.backend, run.model, run.perception) == ('ros', '6dof', 'lidar')
    (record,) = run.runs
    assert record.outcome == 'REACHED' and not record.collided
    (log,) = (tmp_path / 'ros').glob('*/attempt*/logs/apf_planner.log')
    assert 'on points' in log.read_text()
    (alone,) = run_inprocess(rows, '6dof', perception=Perception('lidar')).runs
    assert alone.outcome == record.outcome
    assert abs(record.path_length_m - alone.path_length_m) < 0.02 * alone.path_length_m
    assert record.min_clearance_m is not None and alone.min_clearance_m is not None
    assert abs(record.min_clearance_m - alone.min_clearance_m) < 0.05

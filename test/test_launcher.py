"""The launcher library (:mod:`apf_experiments.graph.launcher`) and ``scripts/launch.py`` end to
end.

The summary is judged on hand-made flight facts (the monitor's state at the end of a flight),
including the reached-but-collided rule; then one real launch of the demo flight over DDS, on a
leased ROS domain, is checked against the in-process runner's flight of the same scene.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

from graph_harness import lease_domain
from launch_script import refused_launch
import pytest

from apf_experiments.graph.launcher import (
    FlightFacts,
    LaunchError,
    extra_params,
    flight_summary,
    progress_line,
    summary_line,
)
from apf_experiments.graph.session import EXIT_GRAPH_FAILED, EXIT_REACHED
from apf_experiments.runs.record import SWARM_KEYS, VEHICLE_KEYS
from apf_experiments.sim.runner import FlightSetup, fly
from apf_msgs_py.core.progress import FlightState, ProgressRule
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.fields import Method
from quad_sim.core.scenario import builtin_scenario

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'scripts' / 'launch.py'
SUMMARY_KEYS = ['scenario', 'method', 'goal', 'outcome', 'reached', 'collided', 'time_to_goal_s',
                'final_distance_m', 'final_position', 'min_clearance_m', 'path_length_m',
                'sim_time_s', 'wall_time_s', 'flight_sim_s', 'flight_wall_s', 'ground_impact_m_s']
"""summary.json's keys, in order (``scripts/bench.py`` and users' tools read them)."""
VEHICLE_RADIUS_M = 0.48
DEMO_GOAL = (2.0, -2.0, 2.0)
LAUNCH_WALL_S = 300.0
# The planner is not in the lockstep: on a loaded machine it skips planning instants, and the
# graph's time to goal drifts from the in-process runner's 7.76 s (measured: 7.756 s and 7.764 s
# on an idle machine, 8.204 s with the 2 cores loaded about 4 times over). A miscounted hold would
# be off by its whole second.
TIME_TO_GOAL_TOL_S = 0.8
# With --exit-on-reached the flight ends when the hold is complete: its simulated length is the
# time to goal plus the hold, to the few odometry samples the launcher reads after the verdict.
HOLD_END_TOL_S = 0.1


def facts(state: FlightState = FlightState.REACHED, clearance_m: float = 1.0,
          position: tuple[float, float, float] | None = (2.0, -2.0, 2.05),
          goal: tuple[float, float, float] | None = DEMO_GOAL,
          time_to_goal_s: float | None = 7.5) -> FlightFacts:
    return FlightFacts(state=state, goal=goal, position=position, time_to_goal_s=time_to_goal_s,
                       min_clearance_m=clearance_m, path_length_m=10.5, t_s=8.5)


def summary_of(f: FlightFacts) -> dict[str, object]:
    return flight_summary(f, 'demo', 'new', wall_time_s=3.0, flight_sim_s=8.4, flight_wall_s=2.0)


# --- the summary, on hand-made facts -----------------------------------------------------------

def test_the_vehicle_radius_is_corkes_quadrotors() -> None:
    assert QuadrotorParams().vehicle_radius_m == VEHICLE_RADIUS_M


def test_a_clear_reached_flight_is_reached() -> None:
    s = summary_of(facts())
    assert list(s) == SUMMARY_KEYS
    assert s['outcome'] == 'REACHED' and s['reached'] is True and s['collided'] is False
    assert s['goal'] == list(DEMO_GOAL) and s['final_position'] == [2.0, -2.0, 2.05]
    assert s['final_distance_m'] == pytest.approx(0.05)
    assert s['time_to_goal_s'] == 7.5 and s['min_clearance_m'] == 1.0
    assert (s['path_length_m'], s['sim_time_s'], s['wall_time_s']) == (10.5, 8.5, 3.0)
    assert (s['flight_sim_s'], s['flight_wall_s']) == (8.4, 2.0)
    json.dumps(s)  # it is the file's content


def test_reached_with_clearance_under_the_vehicle_radius_is_collided() -> None:
    s = summary_of(facts(clearance_m=VEHICLE_RADIUS_M - 0.01))
    assert s['outcome'] == 'COLLIDED'
    assert s['reached'] is True and s['collided'] is True


def test_clearance_of_exactly_the_radius_is_no_collision() -> None:
    s = summary_of(facts(clearance_m=VEHICLE_RADIUS_M))
    assert s['outcome'] == 'REACHED' and s['collided'] is False


def test_an_unfinished_flight_is_a_timeout_and_a_stuck_one_stuck() -> None:
    s = summary_of(facts(FlightState.TRACKING, time_to_goal_s=None))
    assert (s['outcome'], s['reached'], s['time_to_goal_s']) == ('TIMEOUT', False, None)
    assert summary_of(facts(FlightState.STUCK, time_to_goal_s=None))['outcome'] == 'STUCK'
    hit = summary_of(facts(FlightState.STUCK, clearance_m=0.1, time_to_goal_s=None))
    assert (hit['outcome'], hit['reached'], hit['collided']) == ('COLLIDED', False, True)


def test_a_crash_outranks_every_other_verdict_and_names_its_impact_speed() -> None:
    for state, clearance in ((FlightState.REACHED, 1.0), (FlightState.STUCK, 0.1),
                             (FlightState.TRACKING, 1.0)):
        f = facts(state, clearance_m=clearance)
        crashed = FlightFacts(**{**f.__dict__, 'crashed': True, 'ground_impact_m_s': 3.2})
        s = summary_of(crashed)
        assert list(s) == SUMMARY_KEYS
        assert s['outcome'] == 'CRASHED' and s['ground_impact_m_s'] == 3.2
    assert summary_of(facts())['ground_impact_m_s'] is None


def test_the_vehicle_radius_can_be_given() -> None:
    s = flight_summary(facts(clearance_m=0.6), 'demo', 'new', 1.0, 1.0, 1.0,
                       vehicle_radius_m=0.7)
    assert s['outcome'] == 'COLLIDED'


def test_no_goal_and_no_obstacles_leave_their_fields_empty() -> None:
    s = summary_of(facts(FlightState.IDLE, clearance_m=math.inf, goal=None, time_to_goal_s=None))
    assert s['goal'] is None and s['final_distance_m'] is None
    assert s['min_clearance_m'] == math.inf and s['outcome'] == 'TIMEOUT'
    s = summary_of(facts(position=None))
    assert s['final_position'] is None and s['final_distance_m'] is None


def test_the_printed_lines() -> None:
    s = summary_of(facts())
    assert summary_line(s) == (
        'REACHED: demo with new, time to goal 7.50 s, final distance 0.05 m, '
        'min clearance 1.000 m, path 10.50 m, 8.5 simulated s in 3.0 wall s')
    none = summary_of(facts(FlightState.TRACKING, goal=None, time_to_goal_s=None))
    assert 'time to goal -, final distance None m' in summary_line(none)
    assert progress_line(1.5, 'TRACKING', 2.25, 0.5) == \
        't=   1.50 s  TRACKING  to goal   2.250 m  clearance   0.50 m'
    assert progress_line(0.0, '', math.nan, math.nan).startswith('t=   0.00 s  ?         ')
    assert progress_line(1.5, 'TRACKING', 2.25, 0.5, 'HOLDING') == \
        't=   1.50 s  TRACKING  to goal   2.250 m  clearance   0.50 m  HOLDING'


def test_extra_params_parse_yaml_values_per_node() -> None:
    got = extra_params(['apf_planner:apf.max_speed_m_s=1.5', 'apf_planner:viz.enabled=false',
                        'quad_sim:scenario=demo'])
    assert got == {'apf_planner': {'apf.max_speed_m_s': 1.5, 'viz.enabled': False},
                   'quad_sim': {'scenario': 'demo'}}
    for bad in ('apf_planner', 'apf_planner:x', 'apf_planner:=1'):
        with pytest.raises(LaunchError, match='expected NODE:NAME=VALUE') as err:
            extra_params([bad])
        assert err.value.exit_code == 1


# --- the program ---------------------------------------------------------------------------------

def run_launch(*flags: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(LAUNCH), *flags], capture_output=True, text=True,
                          timeout=timeout_s, check=False)


def test_bad_flags_exit_before_starting_anything(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    # One refusal through the program (its exit code as a process), the others in process.
    proc = run_launch('--param', 'nonode:x=1')
    assert proc.returncode == 1 and "unknown node(s) ['nonode']" in proc.stderr
    code, stderr = refused_launch(monkeypatch, '--goal', '1', 'nan', '2')
    assert code == 2 and '--goal must be finite' in stderr
    (tmp_path / 'file').write_text('not a folder')
    code, stderr = refused_launch(monkeypatch, '--record', str(tmp_path / 'file'))
    assert code == EXIT_GRAPH_FAILED and '--record' in stderr


def test_a_multi_vehicle_scenario_takes_its_own_goals_and_no_recording(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code, stderr = refused_launch(monkeypatch, '--scenario', 'swap_4', '--fast', '--goal', '1',
                                  '1', '2')
    assert code == 1 and 'swap_4 test 1 lists 4 vehicles' in stderr
    code, stderr = refused_launch(monkeypatch, '--scenario', 'swap_4', '--fast', '--record',
                                  str(tmp_path / 'bag'))
    assert code == 1 and 'not recorded yet' in stderr


def test_the_swap_2_flight_writes_the_multi_vehicle_summary(tmp_path: Path) -> None:
    # Two vehicles are enough for the summary's multi-vehicle keys and their plumbing (the
    # 4-vehicle graph is flown in test_graph_swarm.py).
    lease = lease_domain()
    try:
        proc = run_launch('--scenario', 'swap_2', '--fast', '--exit-on-reached', '--timeout',
                          str(LAUNCH_WALL_S - 60), '--out', str(tmp_path), '--domain-id',
                          str(lease.domain_id), timeout_s=LAUNCH_WALL_S)
    finally:
        lease.release()
    assert proc.returncode == EXIT_REACHED, f'{proc.stdout}\n{proc.stderr}'
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert list(s) == SUMMARY_KEYS[:-1] + list(SWARM_KEYS) + SUMMARY_KEYS[-1:]
    assert s['vehicles'] == 2 and s['outcome'] == 'REACHED' and s['reached'] is True
    assert s['agent_collided'] is False and s['min_separation_m'] > 2 * VEHICLE_RADIUS_M
    assert [list(v) for v in s['per_vehicle']] == [list(VEHICLE_KEYS)] * 2
    assert s['time_to_goal_s'] == max(v['time_to_goal_s'] for v in s['per_vehicle'])
    assert (tmp_path / 'trajectory.png').exists()


def test_the_demo_flight_writes_its_summary(tmp_path: Path) -> None:
    lease = lease_domain()
    try:
        proc = run_launch('--scenario', 'demo', '--goal', *(str(v) for v in DEMO_GOAL), '--fast',
                          '--exit-on-reached', '--timeout', str(LAUNCH_WALL_S - 60), '--out',
                          str(tmp_path), '--domain-id', str(lease.domain_id),
                          timeout_s=LAUNCH_WALL_S)
    finally:
        lease.release()
    assert proc.returncode == EXIT_REACHED, f'{proc.stdout}\n{proc.stderr}'
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert list(s) == SUMMARY_KEYS
    assert (s['scenario'], s['method'], s['goal']) == ('demo', 'new', list(DEMO_GOAL))
    assert s['outcome'] == 'REACHED' and s['reached'] is True and s['collided'] is False
    assert s['min_clearance_m'] > VEHICLE_RADIUS_M
    assert s['final_distance_m'] < 0.1
    sc = builtin_scenario('demo')
    ref = fly(sc.tests[0].start, sc.tests[0].goal, sc.obstacles,
              FlightSetup(method=Method.parse(sc.method)))
    assert ref.time_to_goal_s is not None
    assert s['time_to_goal_s'] == pytest.approx(ref.time_to_goal_s, abs=TIME_TO_GOAL_TOL_S)
    assert s['min_clearance_m'] == pytest.approx(ref.min_clearance_m, abs=0.05)
    assert 0.0 < s['flight_sim_s'] <= s['sim_time_s'] and 0.0 < s['flight_wall_s']
    assert s['time_to_goal_s'] + ProgressRule().hold_s == \
        pytest.approx(s['flight_sim_s'], abs=HOLD_END_TOL_S)
    assert (tmp_path / 'trajectory.png').read_bytes().startswith(b'\x89PNG')
    assert f'wrote {tmp_path}/summary.json and trajectory.png' in proc.stdout
    assert 'REACHED: demo with new, time to goal' in proc.stdout

"""Benchmarks of the three-node ROS graph: ``scripts/launch.py`` runs the demo flight and its
``summary.json`` and the simulator's log are measured.

:func:`graph_benchmarks` lists them by their ``out/bench.json`` key, given the launch script to
run (they start processes, so ``scripts/bench.py`` runs them only with ``--graph``).
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import re
import subprocess
import sys
import tempfile
from typing import Any

from apf_experiments.graph.hostile import RATE_HZ, start_hostile
from apf_experiments.perf.core import DEMO_SCENARIO
from apf_experiments.perf.results import BenchConfig, BenchResult, best_and_median
from apf_experiments.sim.runner import FlightSetup, fly
from apf_experiments.sim.swarm_runner import fly_swarm
from apf_msgs_py.launching import ros_environment
from apf_planner.core.fields import Method
from quad_sim.core.scenario import builtin_scenario

GRAPH_DOMAIN_ID = 90
"""ROS domain of the graph benchmarks."""
GRAPH_LATENCY_SIM_S = 10.0
"""Simulated (= wall, at real time) seconds of the latency run."""
LAUNCH_WALL_S = 300.0
"""Wall time one launch may take."""
HOSTILE_FLOOD_S = 120.0
"""Longest flood of the hostile run, wall s (it is stopped when the flight ends)."""
SETPOINTS_LINE = re.compile(r'setpoints: instants=(\d+) on_time=(\d+) on_time_pct=([\d.]+)')
HOLD_LINE = 'no setpoint for'
"""What the controller logs when its hold engages after setpoints had come."""
LATENCY_LINE = re.compile(r'latency odom->rotor command: n=(\d+) median=([\d.]+) ms '
                          r'p99=([\d.]+) ms max=([\d.]+) ms')


@dataclass(frozen=True)
class LatencyRun:
    """The simulator's odometry-to-rotor-command latency over one flight, wall ms."""

    samples: int
    median_ms: float
    p99_ms: float
    max_ms: float

    def as_dict(self) -> dict[str, Any]:
        return {'samples': self.samples, 'median_ms': self.median_ms, 'p99_ms': self.p99_ms,
                'max_ms': self.max_ms}


def parse_latency(sim_log: str) -> LatencyRun:
    """The latency line of a simulator log.

    Raises:
        RuntimeError: the log has none.
    """
    match = LATENCY_LINE.search(sim_log)
    if match is None:
        raise RuntimeError('the simulator reported no latency line')
    n, median, p99, worst = match.groups()
    return LatencyRun(int(n), float(median), float(p99), float(worst))


@dataclass(frozen=True)
class SetpointRun:
    """The controller's setpoint timeliness over one flight (its final report)."""

    instants: int
    on_time: int
    on_time_pct: float
    holds: int
    """Times the controller's hold engaged after setpoints had come."""

    def as_dict(self) -> dict[str, Any]:
        return {'instants': self.instants, 'on_time': self.on_time,
                'on_time_pct': self.on_time_pct, 'holds': self.holds}


def parse_setpoints(controller_log: str) -> SetpointRun:
    """The setpoint line of a controller log (``QuadControllerNode.setpoint_report``) and its
    holds.

    Raises:
        RuntimeError: the log has no such line.
    """
    match = SETPOINTS_LINE.search(controller_log)
    if match is None:
        raise RuntimeError('the controller reported no setpoint line')
    instants, on_time, pct = match.groups()
    return SetpointRun(int(instants), int(on_time), float(pct), controller_log.count(HOLD_LINE))


def median_p99_ms(runs: list[LatencyRun]) -> float:
    """The median of the runs' p99 (the upper one of an even count)."""
    p99s = sorted(r.p99_ms for r in runs)
    return p99s[len(p99s) // 2]


def launch(launch_script: Path, out: Path, *flags: str) -> dict[str, Any]:
    """Run ``launch_script`` on the demo scene; return its summary and the sim's log."""
    cmd = [sys.executable, str(launch_script), '--goal',
           *(str(v) for v in builtin_scenario(DEMO_SCENARIO).tests[0].goal),
           '--domain-id', str(GRAPH_DOMAIN_ID), '--out', str(out), *flags]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=LAUNCH_WALL_S)
    summary_path = out / 'summary.json'
    if not summary_path.exists():
        raise RuntimeError(f'launch.py wrote no summary (exit {proc.returncode}):\n'
                           f'{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}')
    summary = json.loads(summary_path.read_text())
    summary['sim_log'] = (out / 'logs' / 'quad_sim.log').read_text()
    return summary


def bench_graph_rtf_fast(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """Simulated s per wall s of the three-process graph in lockstep on the demo flight
    (1 kHz physics, 250 Hz control, 50 Hz planning), and its outcome against in-process: the
    best of ``cfg.graph_runs`` launches (a shared machine only ever slows a run down)."""
    sc = builtin_scenario(DEMO_SCENARIO)
    ref = fly(sc.tests[0].start, sc.tests[0].goal, sc.obstacles,
              FlightSetup(method=Method.parse(sc.method)))
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = launch(launch_script, Path(tmp), '--fast', '--exit-on-reached')
        runs.append({'rtf': s['flight_sim_s'] / s['flight_wall_s'], 'outcome': s['outcome'],
                     'time_to_goal_s': s['time_to_goal_s'], 'path_length_m': s['path_length_m'],
                     'flight_sim_s': s['flight_sim_s'], 'flight_wall_s': s['flight_wall_s']})
    rates = [r['rtf'] for r in runs]
    best, median = best_and_median(rates)
    return BenchResult(best, 'simulated s / wall s', {
        'best': best, 'median': median, 'runs': runs,
        'in_process_outcome': ref.outcome.value,
        'outcomes_equal': all(r['outcome'] == ref.outcome.value for r in runs),
        'in_process_time_to_goal_s': ref.time_to_goal_s,
        'in_process_path_length_m': ref.path_length_m})


SWARM_SCENARIO = 'swap_4'
"""The multi-vehicle graph benchmark's scene: the 4-vehicle antipodal swap (robust)."""


def launch_swarm(launch_script: Path, out: Path, *flags: str) -> dict[str, Any]:
    """Run ``launch_script`` on :data:`SWARM_SCENARIO` (each vehicle flies to its own goal);
    return its summary."""
    cmd = [sys.executable, str(launch_script), '--scenario', SWARM_SCENARIO, '--domain-id',
           str(GRAPH_DOMAIN_ID), '--out', str(out), *flags]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=LAUNCH_WALL_S)
    summary_path = out / 'summary.json'
    if not summary_path.exists():
        raise RuntimeError(f'launch.py wrote no summary (exit {proc.returncode}):\n'
                           f'{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}')
    return dict(json.loads(summary_path.read_text()))


def bench_graph_rtf_swarm4(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """Simulated s per wall s of the 4-vehicle swap through the graph in lockstep (one
    simulator, the vehicles' planners and controllers in two containers), and its outcome,
    last arrival and separation against the in-process swarm runner: the best of
    ``cfg.graph_runs`` launches. Reported (no target)."""
    sc = builtin_scenario(SWARM_SCENARIO)
    tasks = sc.tests[0].tasks
    ref = fly_swarm([t.start for t in tasks], [t.goal for t in tasks], sc.obstacles,
                    FlightSetup(method=Method.parse(sc.method), time_limit_s=sc.time_limit_s))
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = launch_swarm(launch_script, Path(tmp), '--fast', '--exit-on-reached')
        runs.append({'rtf': s['flight_sim_s'] / s['flight_wall_s'], 'outcome': s['outcome'],
                     'time_to_goal_s': s['time_to_goal_s'],
                     'min_separation_m': s['min_separation_m'],
                     'flight_sim_s': s['flight_sim_s'], 'flight_wall_s': s['flight_wall_s']})
    best, median = best_and_median([r['rtf'] for r in runs])
    return BenchResult(best, 'simulated s / wall s', {
        'best': best, 'median': median, 'runs': runs,
        'in_process_outcome': ref.outcome.value,
        'outcomes_equal': all(r['outcome'] == ref.outcome.value for r in runs),
        'in_process_time_to_goal_s': ref.time_to_goal_s,
        'in_process_min_separation_m': ref.min_separation_m})


def _latency(launch_script: Path, cfg: BenchConfig, *flags: str) -> BenchResult:
    """p99 of the simulator's odometry-to-rotor-command latency over a real-time flight: the
    median over ``cfg.graph_runs`` launches (a tail is what is measured; a best-of would hide
    it)."""
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = launch(launch_script, Path(tmp), '--rtf', '1', '--time-limit',
                       str(GRAPH_LATENCY_SIM_S), *flags)
        runs.append(parse_latency(s['sim_log']))
    return BenchResult(median_p99_ms(runs), 'ms', {'runs': [r.as_dict() for r in runs],
                                                   'flags': list(flags)})


def hostile_launch(launch_script: Path, out: Path, rate_hz: float = RATE_HZ) -> dict[str, Any]:
    """The demo flight in real time with :mod:`apf_experiments.graph.hostile` flooding every input
    topic from the moment the goal is sent to the end of the flight; its summary, the
    controller's setpoint run and what the flood sent."""
    cmd = [sys.executable, str(launch_script), '--goal',
           *(str(v) for v in builtin_scenario(DEMO_SCENARIO).tests[0].goal),
           '--domain-id', str(GRAPH_DOMAIN_ID), '--out', str(out), '--exit-on-reached']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    flood = None
    lines = []
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # the launcher prints 'goal [...] sent' once it flies
            lines.append(line)
            if flood is None and line.startswith('goal ') and ' sent' in line:
                flood = start_hostile(ros_environment(GRAPH_DOMAIN_ID), rate_hz,
                                      HOSTILE_FLOOD_S)
        proc.wait(timeout=LAUNCH_WALL_S)
    finally:
        if proc.poll() is None:
            proc.kill()
        sent = ''
        if flood is not None:
            flood.terminate()  # the flood this function started, by its own handle
            sent = flood.communicate(timeout=30.0)[0]
    summary_path = out / 'summary.json'
    if flood is None or not summary_path.exists():
        raise RuntimeError(f'hostile launch did not fly (exit {proc.returncode}):\n'
                           f'{"".join(lines)[-2000:]}')
    summary = json.loads(summary_path.read_text())
    summary['setpoints'] = parse_setpoints((out / 'logs' / 'quad_controller.log').read_text())
    summary['flood'] = sent.strip()
    return summary


def bench_graph_hostile_on_time(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """Share of planning instants whose setpoint reached the controller within one planner
    period (before the controller answered the next instant's odometry) while a hostile
    publisher floods every input topic at 200 Hz, real time: the median over
    ``cfg.graph_runs`` demo flights, percent."""
    runs = []
    for _ in range(cfg.graph_runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = hostile_launch(launch_script, Path(tmp))
        runs.append({**s['setpoints'].as_dict(), 'outcome': s['outcome'],
                     'flood': s['flood']})
    pcts = sorted(r['on_time_pct'] for r in runs)
    return BenchResult(pcts[len(pcts) // 2], '%', {'runs': runs, 'rate_hz': RATE_HZ})


def bench_graph_latency(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """Odometry stamp (publish) to rotor command receipt at the simulator, wall ms, p99, in
    real-time mode: the simulator measures each answered odometry. The planner publishes its
    RViz topics (``path``, ``planner_markers``), as by default."""
    return _latency(launch_script, cfg)


def bench_graph_latency_viz_off(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """``graph_latency_p99_ms`` with the planner's RViz topics switched off (``viz.enabled``
    false): the difference is what publishing them costs the control loop."""
    return _latency(launch_script, cfg, '-p', 'apf_planner:viz.enabled=false')


def bench_graph_latency_recording(launch_script: Path, cfg: BenchConfig) -> BenchResult:
    """``graph_latency_p99_ms`` with the flight recorded (``--record``): what the recorder
    costs the control loop."""
    with tempfile.TemporaryDirectory() as tmp:
        return _latency(launch_script, cfg, '--record', str(Path(tmp) / 'bag'))

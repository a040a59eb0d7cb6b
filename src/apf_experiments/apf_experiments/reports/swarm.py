"""The multi-vehicle report: ``experiments.py --suite swarm --markdown`` and the swarm section of
``docs/results/benchmark.md`` (success, agent and obstacle collisions, median time and path ratio
per number of vehicles and per method; every shipped scenario's flight)."""

from __future__ import annotations

from collections.abc import Sequence
import math
from pathlib import Path

from apf_experiments.reports.stamp import stamp_line
from apf_experiments.runs.backends import ModelRun
from apf_experiments.runs.record import RunRecord
from apf_experiments.runs.scores import SwarmSummary, swarm_summary
from apf_experiments.runs.suites import MODEL_TITLES, Row, is_random_world
from apf_msgs_py.core.vehicle import QuadrotorParams


def straight_m(row: Row) -> float:
    """The vehicles' straight start-goal distances of ``row`` together, m."""
    return float(sum(math.dist(t.start, t.goal) for t in row.test.tasks))


def _num(value: float | None, fmt: str = '.2f') -> str:
    return '-' if value is None or not math.isfinite(value) else format(value, fmt)


def summary_cells(s: SwarmSummary) -> str:
    """``| flights | success | agent coll. | obstacle coll. | median time | path ratio |
    closest |`` cells of one group."""
    rate = f'{s.successes}/{s.flights} ({100.0 * s.success_rate:.1f} %)' if s.flights else '-'
    return (f'| {s.flights} | {rate} | {s.agent_collisions} | {s.obstacle_collisions} | '
            f'{_num(s.median_time_to_goal_s, ".1f")} | {_num(s.median_path_ratio)} | '
            f'{_num(s.min_separation_m)} |')


SUMMARY_HEAD = ['| method | vehicles | flights | success | agent collisions | obstacle '
                'collisions | median time to goal, s | median path ratio | closest pair, m |',
                '|---|---|---|---|---|---|---|---|---|']


def summary_table(rows: Sequence[Row], runs: Sequence[RunRecord],
                  methods: Sequence[str]) -> list[str]:
    """Per method and number of vehicles (then all of that method's flights)."""
    lines = list(SUMMARY_HEAD)
    for method in methods:
        mine = [(row, run) for row, run in zip(rows, runs, strict=True) if run.method == method]
        sizes = sorted({run.vehicles or 1 for _, run in mine})
        for n in [*sizes, None]:
            group = [(row, run) for row, run in mine if n is None or run.vehicles == n]
            s = swarm_summary([run.as_mapping() for _, run in group],
                              [straight_m(row) for row, _ in group])
            label = 'all' if n is None else str(n)
            lines.append(f'| {method} | {label} ' + summary_cells(s))
    return lines


def scenario_table(rows: Sequence[Row], runs: Sequence[RunRecord]) -> list[str]:
    """One line per flight of a shipped (not random) multi-vehicle scenario."""
    lines = ['| scenario | method | vehicles | outcome | reached | last arrival, s | closest '
             'pair, m | lowest clearance, m | path ratio |',
             '|---|---|---|---|---|---|---|---|---|']
    for row, run in zip(rows, runs, strict=True):
        if is_random_world(row.scenario):
            continue
        reached = sum(v.reached for v in run.per_vehicle or ())
        ratio = run.path_length_m / straight_m(row)
        lines.append(f'| {run.scenario} | {run.method} | {run.vehicles} | {run.outcome} | '
                     f'{reached}/{run.vehicles} | {_num(run.time_to_goal_s, ".2f")} | '
                     f'{_num(run.min_separation_m, ".3f")} | {_num(run.min_clearance_m, ".3f")} '
                     f'| {ratio:.2f} |')
    return lines


def swarm_section(rows: Sequence[Row], runs: Sequence[RunRecord], methods: Sequence[str],
                  model: str, heading: str = '##') -> list[str]:
    """The section's Markdown lines: what is flown, the shipped scenarios, the figures per N."""
    radius = QuadrotorParams().vehicle_radius_m
    random = [r for r in rows if is_random_world(r.scenario)]
    seeds = sorted({int(r.scenario.tags['seed']) for r in random})
    worlds = len({r.scenario.name for r in random})
    return [
        f'{heading} Several vehicles ({MODEL_TITLES[model]})', '',
        'Every vehicle of a test flies at once in one closed loop '
        '(`apf_experiments.sim.swarm_runner`), each with its own planner, controller and body, '
        'hearing the others\' odometry one odometry period late, as over topics. A flight '
        'succeeds when every vehicle reached its goal with no collision of either kind: an '
        f'**agent collision** is two centres closer than {2 * radius:g} m (twice the vehicle '
        f'radius), an **obstacle collision** a centre within {radius:g} m of an obstacle. The '
        'path ratio is the vehicles\' paths together over their straight start-goal distances '
        'together. `robust` shares the braking room of each pair and keeps right '
        '(docs/design.md, "Several vehicles"); the paper\'s methods see other vehicles as '
        'moving point obstacles with the vehicle\'s radius.', '',
        f'Shipped scenarios (`src/quad_sim/scenarios`) and {worlds} random multi-vehicle '
        f'worlds{" of seed " + ", ".join(map(str, seeds)) if seeds else ""} '
        '(`apf_experiments.worlds.swarm`: 3 to 8 vehicles in the random worlds\' '
        'clutter, every start and goal grid-checked).', '',
        *summary_table(rows, runs, methods), '',
        f'{heading}# The shipped multi-vehicle scenarios', '',
        *scenario_table(rows, runs), '']


def write_swarm_markdown(path: Path, *, rows: Sequence[Row], model_runs: Sequence[ModelRun],
                         total_wall_s: float, command: str, revision: str) -> None:
    """The report of ``experiments.py --suite swarm --markdown`` (``revision``: the code it was
    made with, :func:`apf_experiments.reports.stamp.git_revision`)."""
    lidar = any(run.perception == 'lidar' for run in model_runs)
    lines = ['# Several vehicles' + (' on the LiDAR' if lidar else ''), '',
             f'Generated by `{command}` in {total_wall_s:.0f} s wall; do not edit by hand.', '',
             stamp_line(revision), '']
    if lidar:
        lines += ['Each vehicle flies on its own simulated LiDAR and local map '
                  '(`apf_experiments.sim.perception`), which see the other vehicles as bodies, '
                  'and its planner also hears them as neighbours; clearances and collisions are '
                  'measured against the true shapes.', '']
    for run in model_runs:
        methods = sorted({r.method for r in run.runs})
        lines += swarm_section(rows, run.runs, methods, run.model)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')

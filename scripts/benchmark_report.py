#!/usr/bin/env python3
"""Regenerate ``docs/benchmark.md`` and its figures: every APF method, both models, both suites.

Flies ``khatib``, ``virtual``, ``new`` and ``robust`` on the 6-DOF and the point model over the
paper suite (all 48 rows of Tables I-VIII, each method on every row, not each table's own method)
and over worlds ``0 .. count - 1`` of the random generator (``apf_experiments.core.worlds``), with
the in-process runner of ``scripts/experiments.py`` (the same flights and the same run records as
its JSON). Then writes the report: success and collision rates, median time to goal and path ratio
per suite, per world category and for the moving-obstacle worlds; success against obstacle density;
a typical failure of each method; and every failure of ``robust`` with a diagnosis. Every number
and every statement about the numbers in the report is computed here, so the report stays true when
the code changes: rerun the command.

Example (the command behind ``docs/benchmark.md``)::

    scripts/ros_env.sh python scripts/benchmark_report.py --seed 1 --count 1000 --out docs

Writes ``OUT/benchmark.md``, ``OUT/figures/benchmark/*.png`` and the runs as experiments JSON
(one file per suite and model, every method in it) to ``--json-dir`` (default
``out/benchmark``). Exit code 0 on success, 2 on a usage error.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, fields
import json
import math
import os
from pathlib import Path
import platform
import shlex
import subprocess
import sys
import time
from typing import Any

import experiments as ex  # scripts/experiments.py: the runner, run records, top views
import numpy as np

METHODS = ('khatib', 'virtual', 'new', 'robust')
MODELS = ('6dof', 'point')
DENSITY_EDGES = (0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16)
"""Bin edges of the density figure (fraction of the world volume inside obstacles)."""
RESTING_M_S = 0.05
"""m/s: an approach slower than this is not worth a speed in a diagnosis."""
TARGET_SUCCESS = 0.99
"""The issue's target for ``robust`` on the random suite, 6-DOF (with zero collisions)."""
CHUNK_PER_THREAD = 64
"""Flights per thread per ``fly_batch`` call (large: threads balance over flights of unequal
length; the progress bar still moves)."""
METHOD_COLOURS = {'khatib': '#d62728', 'virtual': '#ff7f0e', 'new': '#2ca02c',
                  'robust': '#1f5fd0'}
FAILURE_TEXT = {
    'collision': (
        'The vehicle\'s centre came closer to an obstacle surface than its radius: the rotors '
        'would have struck it. With the 6-DOF model this is mostly overshoot: the APF command '
        'ignores how fast the vehicle can brake, so it flies into the steep part of the '
        'repulsion at full speed and bounces, or (New APF, whose repulsion fades near the goal) '
        'it flies through a thin wall in front of a goal behind it. Moving obstacles add hits '
        'from the side.'),
    'stopped short of the goal': (
        'The vehicle came to rest less than 1.5 m from the goal: an obstacle near the goal '
        'pushes harder than the goal pulls, so the field\'s minimum sits beside the goal '
        '(goals near obstacles, GNRON). Khatib and virtual force have this by construction; '
        'New APF removes it.'),
    'saddle': (
        'The vehicle came to rest on the plane through start and goal of a symmetric world: '
        'the field has no component across it, so a vehicle exactly on it slides to the saddle '
        'in front of the obstacle and stays. A point-model vehicle stays for good; the 6-DOF '
        'model drifts off the plane by millimetres and usually escapes (compare the two '
        'models\' counts).'),
    'local minimum': (
        'The vehicle came to rest away from the goal and off any symmetry plane: a true local '
        'minimum of the field, in a gap between two obstacles too narrow for the field, inside '
        'a U-shaped wall, or in a pocket of clutter.'),
    'timeout': (
        'The vehicle was still moving at the time limit: oscillating between obstacles or '
        'circling a minimum it cannot settle in or leave.'),
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=1, help='random suite seed (default 1)')
    parser.add_argument('--count', type=int, default=1000,
                        help='random worlds (default 1000)')
    parser.add_argument('--out', type=Path, default=Path('docs'),
                        help='folder of benchmark.md; figures go to OUT/figures/benchmark')
    parser.add_argument('--json-dir', type=Path, default=Path('out/benchmark'),
                        help='where the runs go as experiments JSON (default out/benchmark)')
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f'--seed must be >= 0, got {args.seed}')
    if args.count < 1:
        parser.error(f'--count must be >= 1, got {args.count}')
    return args


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# Flights
# --------------------------------------------------------------------------------------------


@dataclass
class Flights:
    """Every flight of one model: rows and run records, paper suite first."""

    model: str
    rows: list[ex.Row]
    runs: list[dict[str, Any]]
    wall_s: float

    def suite(self, name: str, method: str | None = None) -> list[dict[str, Any]]:
        """The runs of suite ``name`` ('paper' or 'random'), of one method if given."""
        return [r for r in self.runs if _suite_of(r) == name
                and (method is None or r['method'] == method)]

    def row_of(self, run: dict[str, Any]) -> ex.Row:
        """The row that ``run`` (one of ``runs``) flew."""
        return self.rows[next(k for k, r in enumerate(self.runs) if r is run)]


def _suite_of(run: dict[str, Any]) -> str:
    return 'random' if 'category' in run else 'paper'


def fly_all(rows: list[ex.Row], model: str) -> Flights:
    import numba

    t0 = time.monotonic()
    result = ex.run_inprocess(rows, model, chunk=CHUNK_PER_THREAD * numba.get_num_threads())
    return Flights(model, rows, result.runs, time.monotonic() - t0)


def write_runs_json(folder: Path, flights: Flights, seed: int, count: int) -> list[Path]:
    """The runs as experiments JSON, one file per suite (every method in it)."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for suite in ('paper', 'random'):
        doc: dict[str, Any] = {'suite': suite, 'backend': 'inprocess', 'model': flights.model,
                               'runs': flights.suite(suite)}
        if suite == 'random':
            doc.update(seed=seed, count=count)
        path = folder / f'{suite}_{flights.model}.json'
        path.write_text(json.dumps(doc, indent=1, allow_nan=False) + '\n', encoding='utf-8')
        written.append(path)
    return written


# --------------------------------------------------------------------------------------------
# Diagnosis of single flights
# --------------------------------------------------------------------------------------------


def _obstacle_words(obstacles: Any, i: int) -> str:
    """``'box 3'``, ``'non-convex prism 0'``, ``'moving sphere 2'``..."""
    from apf_msgs_py.core.obstacles import (
        COL_KIND,
        COL_VCOUNT,
        COL_VSTART,
        COL_VX,
        COL_VZ,
        KIND_NAMES,
        KIND_PRISM,
    )

    row = obstacles.rows[i]
    words = KIND_NAMES[int(row[COL_KIND])]
    if int(row[COL_KIND]) == KIND_PRISM:
        a, n = int(row[COL_VSTART]), int(row[COL_VCOUNT])
        poly = obstacles.vertices[a:a + n]
        edges = np.roll(poly, -1, axis=0) - poly
        turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - \
            edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        if np.any(turns < 0.0):
            words = 'non-convex ' + words
    if np.any(row[COL_VX:COL_VZ + 1] != 0.0):
        words = 'moving ' + words
    return f'{words} {i}'


@dataclass(frozen=True)
class Diagnosis:
    """What a recorded flight did, for the report."""

    text: str
    """One line: how it ended, where it came closest, the escape plans."""
    hit: str | None
    """What it collided with (``'non-convex prism'``, ``'box'``...), None without a collision."""
    escape: str | None
    """For a flight that came to rest: what a grid search from there finds (``'no path'``,
    ``'a path below the safety radius'`` or ``'a clear path'``), else None."""


def escape_from(row: ex.Row, result: Any) -> tuple[str, str]:
    """What the robust method's escape planner finds from where a flight ended: its own search
    (``apf_planner.core.robust.plan_escape``, for this flight's start and goal) from the end
    point, the obstacles where they are at the end. Returns ``(kind, sentence)``."""
    from apf_msgs_py.core.obstacles import min_clearance
    from apf_planner.core.params import ApfParams
    from apf_planner.core.robust import MAX_PATH, R_SIZE, plan_escape, robust_reset

    apf = ApfParams()
    end = np.asarray(result.final_position, dtype=np.float64)
    goal = row.test.goal
    moved = row.scenario.obstacles.moved(result.sim_time_s)
    state = np.empty(R_SIZE)
    path = np.zeros((MAX_PATH, 4))
    robust_reset(state, 0.0, goal, row.test.start)
    n = plan_escape(apf.as_array(), state, path, end, goal, moved.rows, moved.vertices)
    if n < 2:
        return 'no path', ('from where it stopped, the escape planner\'s own search finds no '
                           'path')
    way = path[:n, 0:3]
    samples = [a + t * (b - a) for a, b in zip(way[:-1], way[1:], strict=True)
               for t in np.linspace(0.0, 1.0, 21)]
    least = min(float(min_clearance(moved.rows, moved.vertices, q)) for q in samples)
    length = float(path[n - 1, 3])
    if least < apf.robust_safety_radius_m - 0.01:
        return 'a path below the safety radius', (
            f'from where it stopped, the escape planner finds a {length:.1f} m path whose exact '
            f'clearance dips to {least:.2f} m, under the {apf.robust_safety_radius_m:g} m the '
            'safety filter keeps')
    return 'a clear path', (f'from where it stopped, the escape planner finds a {length:.1f} m '
                            f'path with clearance >= {least:.2f} m')


def diagnose(row: ex.Row, model: str, result: Any) -> Diagnosis:
    """An account of a recorded flight: how it ended, where it came closest, and for a flight
    that came to rest what the escape grid finds from there."""
    from apf_experiments.core.benchmark import off_plane_distance
    from apf_msgs_py.core.vehicle import QuadrotorParams

    radius = QuadrotorParams().vehicle_radius_m
    obstacles = row.scenario.obstacles
    approach = ex.closest_approach(obstacles, result.trajectory)
    parts = []
    escape = None
    if result.reached:
        parts.append(f'reached the goal at {result.time_to_goal_s:.1f} s')
    else:
        final = result.final_position
        off = off_plane_distance(row.test.start, row.test.goal, final)
        parts.append(f'{result.outcome.value.lower()}: ended {result.final_distance_m:.2f} m '
                     f'from the goal at {ex.xyz_text(final)}, {off:.2f} m off the start-goal '
                     'plane')
    hit = None
    if approach is not None:
        words = _obstacle_words(obstacles, approach.obstacle)
        if approach.clearance_m < radius:
            hit = ' '.join(words.split()[:-1])
        speed = (f', came in at up to {approach.closing_m_s:.2f} m/s'
                 if approach.closing_m_s > RESTING_M_S else '')
        parts.append(f'{"hit" if hit else "closest to"} {words} at t = {approach.t_s:.1f} s '
                     f'(clearance {approach.clearance_m:.2f} m{speed})')
    parts.append(f'{result.escape_plans} escape plan(s)')
    if not result.reached and result.outcome.value != 'COLLIDED':
        escape, sentence = escape_from(row, result)
        parts.append(sentence)
    return Diagnosis('; '.join(parts), hit, escape)


def typical_failure(flights: Flights, method: str) -> tuple[dict[str, Any], str] | None:
    """The random-suite failure that stands for ``method``: of its most common failure kind,
    the run with the median final distance (collisions: the median clearance)."""
    from apf_experiments.core.benchmark import FAILURE_KINDS, failure_kind

    failed = [r for r in flights.suite('random', method) if failure_kind(r) is not None]
    if not failed:
        return None
    counts = {k: sum(failure_kind(r) == k for r in failed) for k in FAILURE_KINDS}
    kind = max(FAILURE_KINDS, key=lambda k: (counts[k], -FAILURE_KINDS.index(k)))
    of_kind = [r for r in failed if failure_kind(r) == kind]
    key = 'min_clearance_m' if kind == 'collision' else 'final_distance_m'
    of_kind.sort(key=lambda r: (r[key] if r[key] is not None else math.inf, r['index']))
    return of_kind[(len(of_kind) - 1) // 2], kind


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def plot_density(path: Path, flights: Flights) -> None:
    """Success rate against obstacle density per method: clutter worlds and all worlds."""
    from apf_experiments.core.benchmark import density_bins, succeeded

    plt = ex._pyplot()  # noqa: SLF001 (the figures share its matplotlib set-up)
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 5.0), sharey=True)
    edges = np.asarray(DENSITY_EDGES)
    for ax, subset, title in ((axes[0], 'clutter', 'clutter worlds (the density sweep)'),
                              (axes[1], None, 'all random worlds')):
        counts = None
        for method in METHODS:
            runs = [r for r in flights.suite('random', method)
                    if subset is None or r['category'] == subset]
            centres, rates, counts = density_bins([r['density'] for r in runs], edges,
                                                  [succeeded(r) for r in runs])
            ax.plot(100.0 * centres, 100.0 * rates, marker='o', lw=1.8,
                    color=METHOD_COLOURS[method], label=ex.METHOD_TITLES[method])
        if counts is not None:
            for c, n in zip(centres, counts, strict=True):
                ax.text(100.0 * c, -6.0, f'n={n}', ha='center', fontsize=8, color='0.35')
        ax.set_xticks(100.0 * edges)
        ax.set_xlim(100.0 * edges[0], 100.0 * edges[-1])
        ax.set_ylim(-9.0, 102.0)
        ax.set_xlabel('obstacle density (% of the 20 m x 20 m x 6 m volume inside obstacles)')
        ax.set_title(f'{title}, {ex.MODEL_TITLES[flights.model]}', fontsize=11)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('success rate (%)')
    axes[1].legend(loc='lower left', fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def _failure_item(model: str, row: ex.Row, run: dict[str, Any], found: Diagnosis) -> str:
    from apf_experiments.core.benchmark import failure_kind

    if _suite_of(run) == 'random':
        label = (f'world **{run["index"]}** ({run["category"]}'
                 f'{", moving" if run["moving"] else ""})')
    else:
        label = f'paper {row.scenario.name} test {row.test.id}'
    return (f'- {ex.MODEL_TITLES[model]}, {label}: {run["outcome"]} ({failure_kind(run)}): '
            f'{found.text}.')


def _robust_failure_section(flights_by_model: dict[str, Flights],
                            failures: list[tuple[str, dict[str, Any], Diagnosis]]) -> list[str]:
    """Every failure of robust, led by counts of what it hit and what the escape grid found."""
    if not failures:
        return ['None.']
    lines = []
    for model in flights_by_model:
        mine = [(run, d) for m, run, d in failures if m == model]
        if not mine:
            lines.append(f'- {ex.MODEL_TITLES[model]}: no failure.')
            continue
        suites = {s: sum(_suite_of(r) == s for r, _ in mine) for s in ('paper', 'random')}
        hits: dict[str, int] = {}
        for _, d in mine:
            if d.hit is not None:
                hits[d.hit] = hits.get(d.hit, 0) + 1
        escapes: dict[str, int] = {}
        for _, d in mine:
            if d.escape is not None:
                escapes[d.escape] = escapes.get(d.escape, 0) + 1
        text = (f'- {ex.MODEL_TITLES[model]}: {len(mine)} failure(s) ({suites["paper"]} on the '
                f'paper suite, {suites["random"]} on the random suite)')
        if hits:
            text += '; collisions by what was hit: ' + ', '.join(
                f'{k} {v}' for k, v in sorted(hits.items(), key=lambda kv: -kv[1]))
        if escapes:
            text += ('; flights that came to rest, by what the escape planner finds from '
                     'where they stopped: ' + ', '.join(f'{k} {v}' for k, v in sorted(
                         escapes.items(), key=lambda kv: -kv[1])))
        lines.append(text + '.')
    lines.append('')
    for model, run, found in failures:
        lines.append(_failure_item(model, flights_by_model[model].row_of(run), run, found))
    return lines


def _git_revision(outputs: Sequence[Path]) -> str:
    """The checked-out commit, and whether tracked files other than ``outputs`` (this report's
    own files, which a rerun replaces) differ from it."""
    root = Path(__file__).resolve().parents[1]
    excludes = [f':(exclude){os.path.relpath(p.resolve(), root)}' for p in outputs]
    try:
        rev = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, check=True,
                             capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no', '--',
                                '.', *excludes], cwd=root, check=True, capture_output=True,
                               text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return 'unknown (not a git checkout)'
    return f'`{rev}`' + (' with uncommitted changes' if dirty.strip() else '')


def _summary_table(flights_by_model: dict[str, Flights], suite: str) -> list[str]:
    lines = [f'| model | method | {ex.SUMMARY_HEADER} |',
             '|---|---|' + '---|' * (ex.SUMMARY_HEADER.count('|') + 1)]
    for model, flights in flights_by_model.items():
        for method in METHODS:
            lines.append(f'| {ex.MODEL_TITLES[model]} | {method} | '
                         f'{ex.summary_cells(flights.suite(suite, method))} |')
    return lines


def _category_table(flights: Flights) -> list[str]:
    """Success (collisions) per category and method, and the moving-obstacle worlds."""
    from apf_experiments.core.benchmark import summarize
    from apf_experiments.core.worlds import CATEGORIES

    head = '| category | worlds | ' + ' | '.join(METHODS) + ' |'
    lines = [head, '|---|---|' + '---|' * len(METHODS)]
    groups = [(c, lambda r, c=c: r['category'] == c) for c in CATEGORIES]
    groups.append(('*moving obstacles*', lambda r: r['moving']))
    groups.append(('**all**', lambda r: True))
    for label, keep in groups:
        cells = []
        worlds = 0
        for method in METHODS:
            s = summarize(r for r in flights.suite('random', method) if keep(r))
            worlds = s.flights
            cells.append(f'{ex.percent(s.successes, s.flights)} ({s.collisions})')
        lines.append(f'| {label} | {worlds} | ' + ' | '.join(cells) + ' |')
    return lines


def _failure_kind_table(flights_by_model: dict[str, Flights]) -> list[str]:
    from apf_experiments.core.benchmark import FAILURE_KINDS, failure_counts

    head = '| failure | ' + ' | '.join(f'{m} {ex.MODEL_TITLES[model]}' for model in
                                       flights_by_model for m in METHODS) + ' |'
    lines = [head, '|---|' + '---|' * (len(METHODS) * len(flights_by_model))]
    counts = {(model, m): failure_counts(f.suite('random', m))
              for model, f in flights_by_model.items() for m in METHODS}
    for kind in FAILURE_KINDS:
        lines.append(f'| {kind} | ' + ' | '.join(str(counts[(model, m)][kind])
                                                 for model in flights_by_model
                                                 for m in METHODS) + ' |')
    return lines


def _verdict(flights: Flights) -> list[str]:
    """The issue's done criterion, checked on these numbers."""
    from apf_experiments.core.benchmark import summarize

    s = summarize(flights.suite('random', 'robust'))
    moving = summarize(r for r in flights.suite('random', 'robust') if r['moving'])
    met = s.success_rate >= TARGET_SUCCESS and s.collisions == 0
    lines = [
        f'- `robust`, {ex.MODEL_TITLES[flights.model]}, random suite: succeeds in '
        f'**{ex.percent(s.successes, s.flights)}** of {s.flights} worlds with **{s.collisions}** '
        f'collision(s): the target (at least {100 * TARGET_SUCCESS:.0f} % with zero collisions) '
        f'is **{"met" if met else "not met"}**.',
        f'- With moving obstacles crossing the path ({moving.flights} worlds): '
        f'**{ex.percent(moving.successes, moving.flights)}** success, **{moving.collisions}** '
        f'collision(s) (target: zero collisions, '
        f'**{"met" if moving.collisions == 0 else "not met"}**).',
    ]
    return lines


def _world_section(worlds: Sequence[Any]) -> list[str]:
    from apf_experiments.core.worlds import CATEGORIES, CATEGORY_WEIGHTS, WorldParams

    params = WorldParams()
    lines = ['| category | share drawn | worlds here | density (min - median - max) |',
             '|---|---|---|---|']
    for category, weight in zip(CATEGORIES, CATEGORY_WEIGHTS, strict=True):
        dens = [w.tags['density'] for w in worlds if w.tags['category'] == category]
        spread = (f'{100 * min(dens):.1f} - {100 * float(np.median(dens)):.1f} - '
                  f'{100 * max(dens):.1f} %' if dens else '-')
        lines.append(f'| {category} | {100 * weight:.0f} % | {len(dens)} | {spread} |')
    lines += ['', '| generator parameter (`apf_experiments.core.worlds.WorldParams`) | value |',
              '|---|---|']
    lines += [f'| `{f.name}` | {getattr(params, f.name)} |' for f in fields(params)]
    return lines


def write_report(path: Path, *, args: argparse.Namespace, command: str, revision: str,
                 load: float, worlds: Sequence[Any],
                 flights_by_model: dict[str, Flights], figures: dict[str, Path],
                 failure_notes: dict[str, str],
                 robust_failures: list[tuple[str, dict[str, Any], Diagnosis]],
                 timings: dict[str, float]) -> None:
    from apf_experiments.core.benchmark import NEAR_GOAL_M, ON_PLANE_M
    from apf_msgs_py.core.vehicle import QuadrotorParams
    from apf_planner.core.params import ApfParams

    radius = QuadrotorParams().vehicle_radius_m
    apf = ApfParams()
    six = flights_by_model['6dof']
    moving = sum(bool(w.tags['moving']) for w in worlds)

    def fig(name: str) -> str:
        return os.path.relpath(figures[name], path.parent)

    lines = [
        '# Benchmark: the APF methods on the paper\'s scenes and on random worlds',
        '',
        f'Generated by `scripts/benchmark_report.py`; do not edit by hand. Command: '
        f'`{command}` (seed {args.seed}, {args.count} random worlds). Code {revision}. '
        f'It took **{timings["total"]:.0f} s** wall on {os.cpu_count() or 1} core(s) '
        f'({platform.python_implementation()} {platform.python_version()}, load average '
        f'{load:.1f} at the start): world generation {timings["worlds"]:.0f} s, flights '
        f'{timings["6dof"]:.0f} s (6-DOF) and {timings["point"]:.0f} s (point), figures and '
        f'diagnoses {timings["figures"]:.0f} s.',
        '',
        '## What is compared',
        '',
        '- Methods: `khatib` (Khatib\'s APF), `virtual` (the gradient of the paper\'s virtual '
        'force, eq 38), `new` (New APF, Ge & Cui), all as in docs/design.md §3, and `robust`, '
        '**this project\'s extension** (not in the paper): New APF with a braking-aware safety '
        'filter and grid-search escape sub-goals (`apf_planner.core.robust`). One gain set '
        f'(`ApfParams` defaults: `k_a` {apf.attractive_gain_1_s:g} 1/s, `r_O` '
        f'{apf.influence_radius_m:g} m, `v_max` {apf.max_speed_m_s:g} m/s) for every flight.',
        '- Models: the 6-DOF model is Corke\'s quadrotor under the cascaded controller (physics '
        '1 kHz, controller 250 Hz, planner 50 Hz, in process); the point model is kinematic '
        '(`p\' = v_cmd`).',
        '- **Success**: the goal is reached (within 0.1 m at under 0.1 m/s, held 1 s, within the '
        f'time limit) and the clearance never fell below the vehicle radius ({radius:.2f} m). '
        '**Collision**: the clearance (vehicle centre to obstacle surface) fell below the vehicle '
        'radius at some time, whether the goal was reached or not. Median time to goal and '
        'median path length over the straight start-goal distance are over the successful '
        'flights; stuck and timeout count the flights that ended without the goal and without a '
        'collision, resting or still moving.',
        f'- Paper suite: the 48 rows of Tables I-VIII (paper-point obstacles as poles, 60 s), '
        f'**every method on every row**, not each table\'s own method '
        f'(`docs/paper-results.md` has the rows against the paper). Random suite: worlds 0 - '
        f'{args.count - 1} of seed {args.seed} (`apf_experiments.core.worlds`, described at the '
        f'end), '
        f'{moving} of them with moving obstacles.',
        '',
        '## Verdict',
        '',
        *_verdict(six),
        '',
        '## Paper suite',
        '',
        *_summary_table(flights_by_model, 'paper'),
        '',
        '## Random suite',
        '',
        *_summary_table(flights_by_model, 'random'),
        '',
    ]
    for model, flights in flights_by_model.items():
        lines += [f'### By category, {ex.MODEL_TITLES[model]}: success (collisions)', '',
                  *_category_table(flights), '']
    lines += [
        '### Success rate against obstacle density',
        '',
        'Density is the fraction of the world volume inside obstacles at t = 0. Left: the '
        'clutter worlds, whose density is drawn per world (the sweep); right: every world (the '
        'trap categories carry little background clutter, so they sit at low density). The '
        'numbers at the bottom count the worlds per bin.',
        '',
        f'![success against density]({fig("density")})',
        '',
        '## Failures',
        '',
        '### What each failure type looks like',
        '',
        'A failed flight of the random suite is sorted by what it left behind '
        '(`apf_experiments.core.benchmark.failure_kind`): a collision first; else a timeout if it '
        f'was still moving; else where it came to rest: within {NEAR_GOAL_M:g} m of the goal, on '
        f'the symmetry plane of a symmetric world (within {ON_PLANE_M:g} m), or elsewhere. '
        'Counts:',
        '',
        *_failure_kind_table(flights_by_model),
        '',
    ]
    from apf_experiments.core.benchmark import FAILURE_KINDS

    for kind in FAILURE_KINDS:
        lines += [f'- **{kind}**: {FAILURE_TEXT[kind]}']
    lines += ['', f'### A typical failure of each method ({ex.MODEL_TITLES[six.model]}, random '
              'suite)', '',
              'Of each method\'s most common failure kind, the flight with the median final '
              'distance (for collisions, the median clearance). Left: top view (dark: obstacles '
              f'reaching above {ex.LOW_TOP_M:g} m; light: lower ones a vehicle may pass over; '
              'blue: spheres; orange: moving obstacles where they were at the closest approach, '
              'dashed where they started), the path, where it ended and the vehicle radius at '
              'the closest approach. Right: clearance, distance to the goal and altitude over '
              'time.', '']
    for method in METHODS:
        lines.append(f'#### {method}')
        lines.append('')
        lines.append(failure_notes[method])
        lines.append('')
        if method in figures:
            lines += [f'![typical failure of {method}]({fig(method)})', '']
    lines += ['### Every failure of `robust`', '',
              'Each flown again with its trajectory recorded (reproduce one with '
              '`scripts/experiments.py --suite random --seed S --count N --method robust` and '
              'the world index, or `apf_experiments.core.worlds.random_world(seed, index)`).', '']
    lines += _robust_failure_section(flights_by_model, robust_failures)
    lines += ['', '## The random worlds', '',
              'Each world is drawn from its own random stream (`SeedSequence(seed, spawn_key='
              '(index,))`), so world k is the same whatever the count. Mixed shapes (unbounded '
              'and capped cylinders, spheres, yawed boxes, convex and L-shaped prisms) in a '
              '20 m x 20 m x 6 m volume, start and goal at 1-4 m altitude; obstacles standing on '
              'the ground reach below it (the simulator has no ground). Categories: `clutter` '
              '(density drawn per world), `symmetric` (start, an obstacle and goal collinear, '
              'the world mirrored across their plane), `gap` (two obstacles with a gap on the '
              'line, passable or not), `u_wall` (a U of boxes or a U prism open toward the '
              'start, goal behind it), `goal_near` (goal 0.85-1.2 m from an obstacle surface), '
              '`crossing` (1-3 obstacles at 0.3-0.8 m/s crossing the line about when the vehicle '
              'could be there, at 3-8 s).', '',
              'A world is kept only if the start is at least 1 m and the goal at least 0.8 m '
              'from every obstacle (the goal for the whole time limit, moving obstacles '
              'included), start and goal are at least 8 m apart, and the grid search of the '
              'robust method\'s escape planner finds a path around the static obstacles over '
              'its own search box with clearance `robust_safety_radius_m` + '
              '`path_slack_m`; else it is drawn again. A failure is therefore the planner\'s, '
              'not the world\'s. The worlds are not tuned to any method beyond that.', '',
              *_world_section(worlds), '',
              '## Reproduce', '',
              '```bash',
              f'scripts/ros_env.sh python scripts/benchmark_report.py --seed {args.seed} '
              f'--count {args.count} --out {args.out}',
              f'scripts/ros_env.sh python scripts/experiments.py --suite random --seed '
              f'{args.seed} --count {args.count} --method robust --json out/robust.json '
              '--markdown out/robust.md',
              '```', '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    from apf_experiments.core.benchmark import failure_kind, succeeded
    from quad_sim.core.scenario import paper_suite

    t0 = time.monotonic()
    args = parse_args(argv)
    fig_dir = args.out / 'figures' / 'benchmark'
    # The code that runs, before anything is written (this report's own files excepted).
    revision = _git_revision([args.out / 'benchmark.md', fig_dir])
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else math.nan
    words = list(sys.argv[1:] if argv is None else argv)
    command = 'scripts/ros_env.sh python scripts/benchmark_report.py ' + \
        ' '.join(shlex.quote(w) for w in words)
    timings: dict[str, float] = {}

    t = time.monotonic()
    worlds = ex.generate_worlds(args.seed, args.count)
    timings['worlds'] = time.monotonic() - t
    paper = paper_suite()
    rows = [ex.Row(s, test, m) for m in METHODS for s in paper for test in s.tests]
    rows += [ex.Row(w, w.tests[0], m) for m in METHODS for w in worlds]

    flights_by_model: dict[str, Flights] = {}
    for model in MODELS:
        flights = fly_all(rows, model)
        flights_by_model[model] = flights
        timings[model] = flights.wall_s
        for suite in ('paper', 'random'):
            ok = [sum(succeeded(r) for r in flights.suite(suite, m)) for m in METHODS]
            say(f'{model} {suite}: ' + ', '.join(f'{m} {k}/{len(flights.suite(suite, m))}'
                                                  for m, k in zip(METHODS, ok, strict=True)))
        for path in write_runs_json(args.json_dir, flights, args.seed, args.count):
            say(f'wrote {path}')

    t = time.monotonic()
    for stale in fig_dir.glob('*.png'):  # the folder holds this run's figures only
        stale.unlink()
    figures = {'density': fig_dir / 'density.png'}
    six = flights_by_model['6dof']
    plot_density(figures['density'], six)
    failure_notes = {}
    for method in METHODS:
        pick = typical_failure(six, method)
        if pick is None:
            failure_notes[method] = (f'No failure on the random suite '
                                     f'({ex.MODEL_TITLES[six.model]}).')
            continue
        run, kind = pick
        row = six.row_of(run)
        figures[method] = fig_dir / f'failure_{method}.png'
        result = ex.plot_flight(row, six.model, figures[method])
        count = sum(failure_kind(r) == kind for r in six.suite('random', method))
        failure_notes[method] = (f'Most common failure: **{kind}** ({count} of '
                                 f'{len(six.suite("random", method))} worlds). Shown: world '
                                 f'{run["index"]} ({run["category"]}): '
                                 f'{diagnose(row, six.model, result).text}.')
    robust_failures: list[tuple[str, dict[str, Any], Diagnosis]] = []
    for model, flights in flights_by_model.items():
        for run in flights.runs:
            if run['method'] != 'robust' or succeeded(run):
                continue
            row = flights.row_of(run)
            found = diagnose(row, model, ex.recorded_flight(row, model))
            robust_failures.append((model, run, found))
            say(_failure_item(model, row, run, found))
    timings['figures'] = time.monotonic() - t
    timings['total'] = time.monotonic() - t0
    report = args.out / 'benchmark.md'
    write_report(report, args=args, command=command, revision=revision, load=load,
                 worlds=worlds,
                 flights_by_model=flights_by_model, figures=figures,
                 failure_notes=failure_notes, robust_failures=robust_failures, timings=timings)
    say(f'wrote {report} and {len(figures)} figures in {fig_dir} '
        f'({timings["total"]:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""The benchmark (``docs/results/benchmark.md``): every APF method on both models over the paper
suite and the random worlds; its flights, its figures, the choice of a typical failure per method
and the report writer. ``scripts/benchmark_report.py`` is the program over this module."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
import math
import os
from pathlib import Path
import time

import numba
import numpy as np

from apf_experiments.plotting import pyplot
from apf_experiments.reports.analysis import Diagnosis
from apf_experiments.reports.prose import (
    physics_rate_text,
    range_text,
    rate_text,
    world_volume_text,
)
from apf_experiments.reports.random_worlds import SUMMARY_HEADER, percent, summary_cells
from apf_experiments.reports.stamp import stamp_line
from apf_experiments.reports.topview import LOW_TOP_M
from apf_experiments.runs.backends import run_inprocess
from apf_experiments.runs.distributed import Engine, random_blocks, records_of, row_blocks
from apf_experiments.runs.record import SUITE_PAPER, SUITE_RANDOM, RunRecord, RunsDocument
from apf_experiments.runs.scores import (
    FAILURE_KINDS,
    NEAR_GOAL_M,
    ON_PLANE_M,
    density_bins,
    failure_counts,
    failure_kind,
    summarize,
)
from apf_experiments.runs.suites import METHOD_TITLES, MODEL_TITLES, Row
from apf_experiments.sim.perception import Perception
from apf_experiments.worlds.generator import CATEGORIES, CATEGORY_WEIGHTS, WorldParams
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.progress import ProgressRule
from apf_msgs_py.core.rates import DEFAULT_RATES
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.local_map import MapParams
from apf_planner.core.params import ApfParams
from quad_sim.core.params import CRASH_SPEED_M_S
from quad_sim.core.scenario import Scenario

METHODS = ('khatib', 'virtual', 'new', 'robust')
MODELS = ('6dof', 'point')
DENSITY_EDGES = (0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16)
"""Bin edges of the density figure (fraction of the world volume inside obstacles)."""
TARGET_SUCCESS = 0.99
"""The issue's target for ``robust`` on the random suite, 6-DOF (with zero collisions)."""
CHUNK_PER_THREAD = 64
LIDAR_CHUNK_PER_THREAD = 8
TARGET_LIDAR_SUCCESS = 0.97
"""The issue's target for ``robust`` on the 6-DOF model with the default LiDAR (static
worlds; zero collisions there and, as the target, on the moving-obstacle worlds)."""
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
        f'The vehicle came to rest less than {NEAR_GOAL_M:g} m from the goal: an obstacle near '
        'the goal pushes harder than the goal pulls, so the field\'s minimum sits beside the '
        'goal (goals near obstacles, GNRON). Khatib and virtual force have this by construction; '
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
    'crash': (
        'The flight ended CRASHED: the vehicle touched the ground faster than '
        f'{CRASH_SPEED_M_S:g} m/s vertically, or its state left what a quadrotor can be in '
        '(a non-finite value, an impossible speed or body rate).'),
}


# --- flights ---------------------------------------------------------------------------------

@dataclass
class Flights:
    """Every flight of one model: rows and run records, paper suite first."""

    model: str
    rows: list[Row]
    runs: list[RunRecord]
    wall_s: float
    perception: str = 'truth'
    """What the planner flew on: ``truth`` or ``lidar``."""
    _index: dict[int, int] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self._index = {id(r): k for k, r in enumerate(self.runs)}

    def suite(self, name: str, method: str | None = None) -> list[RunRecord]:
        """The runs of record suite ``name`` ('paper' or 'random'), of one method if given."""
        return [r for r in self.runs if r.suite == name
                and (method is None or r.method == method)]

    def row_of(self, run: RunRecord) -> Row:
        """The row that ``run`` (one of ``runs``) flew."""
        return self.rows[self._index[id(run)]]


def benchmark_rows(paper: Sequence[Scenario], worlds: Sequence[Scenario],
                   methods: Sequence[str] = METHODS) -> list[Row]:
    """Every method (of ``methods``, in the order of ``METHODS``) on every paper row, then
    every such method on every world's test."""
    chosen = [m for m in METHODS if m in methods]
    rows = [Row(s, test, m) for m in chosen for s in paper for test in s.tests]
    rows += [Row(w, w.tests[0], m) for m in chosen for w in worlds]
    return rows


def fly_all(rows: list[Row], model: str, perception: str = 'truth') -> Flights:
    """Every row in process (``CHUNK_PER_THREAD`` flights per thread per batch), on the true
    shapes or (``perception`` ``lidar``) on the simulated LiDAR and the local map."""
    t0 = time.monotonic()
    chunk = CHUNK_PER_THREAD * numba.get_num_threads()
    if perception == 'lidar':  # shorter chunks: a lidar flight costs far more than a truth one
        chunk = LIDAR_CHUNK_PER_THREAD * numba.get_num_threads()
    result = run_inprocess(rows, model, chunk=chunk, perception=Perception(perception))
    return Flights(model, rows, result.runs, time.monotonic() - t0, perception)


def fly_all_on_engine(engine: Engine, paper: Sequence[Scenario], seed: int, count: int,
                      model: str, worlds: Sequence[Scenario] | None = None,
                      methods: Sequence[str] = METHODS, perception: str = 'truth'
                      ) -> tuple[Flights, list[Scenario]]:
    """The flights of :func:`fly_all` over ``benchmark_rows(paper, worlds, methods)`` on a Dask
    engine (on ``perception``), the same records in the same order; the random worlds are
    generated on the workers (the first method's blocks send them back unless ``worlds`` are
    given). Returns the flights and the worlds."""
    t0 = time.monotonic()
    chosen = [m for m in METHODS if m in methods]
    sensing = Perception(perception)
    paper_rows = [Row(s, test, m) for m in chosen for s in paper for test in s.tests]
    blocks = row_blocks(paper_rows, model, perception=sensing)
    for k, method in enumerate(chosen):
        blocks += random_blocks(seed, count, model, method, first_index=len(blocks),
                                keep_worlds=worlds is None and k == 0, perception=sensing)
    lidar = ' lidar' if perception == 'lidar' else ''
    results = engine.run(blocks, f'dask {model:5s}{lidar}')
    runs, _ = records_of(results)
    kept = list(worlds) if worlds is not None else [w for r in results for w in r.worlds]
    return Flights(model, benchmark_rows(paper, kept, chosen), runs, time.monotonic() - t0,
                   perception), kept


def write_runs_json(folder: Path, flights: Flights, seed: int, count: int) -> list[Path]:
    """The runs as experiments JSON, one file per suite (every method in it)."""
    written = []
    for suite in (SUITE_PAPER, SUITE_RANDOM):
        doc = RunsDocument(suite=suite, backend='inprocess', model=flights.model,
                           runs=tuple(flights.suite(suite)), seed=seed, count=count,
                           perception=flights.perception)
        tail = '' if flights.perception == 'truth' else f'_{flights.perception}'
        path = folder / f'{suite}_{flights.model}{tail}.json'
        doc.write(path)
        written.append(path)
    return written


def typical_failure(flights: Flights, method: str) -> tuple[RunRecord, str] | None:
    """The random-suite failure that stands for ``method``: of its most common failure kind,
    the run with the median final distance (collisions: the median clearance)."""
    kinds = {id(r): failure_kind(r.as_mapping()) for r in flights.suite(SUITE_RANDOM, method)}
    failed = [r for r in flights.suite(SUITE_RANDOM, method) if kinds[id(r)] is not None]
    if not failed:
        return None
    counts = {k: sum(kinds[id(r)] == k for r in failed) for k in FAILURE_KINDS}
    kind = max(FAILURE_KINDS, key=lambda k: (counts[k], -FAILURE_KINDS.index(k)))
    of_kind = [r for r in failed if kinds[id(r)] == kind]

    def key(r: RunRecord) -> tuple[float, int]:
        value = r.min_clearance_m if kind == 'collision' else r.final_distance_m
        return (value if value is not None else math.inf, r.index or 0)

    of_kind.sort(key=key)
    return of_kind[(len(of_kind) - 1) // 2], kind


# --- figures ---------------------------------------------------------------------------------

def plot_density(path: Path, flights: Flights) -> None:
    """Success rate against obstacle density per method: clutter worlds and all worlds."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 5.0), sharey=True)
    edges = np.asarray(DENSITY_EDGES)
    volume = world_volume_text(WorldParams())
    for ax, subset, title in ((axes[0], 'clutter', 'clutter worlds (the density sweep)'),
                              (axes[1], None, 'all random worlds')):
        counts = None
        for method in METHODS:
            runs = [r for r in flights.suite(SUITE_RANDOM, method)
                    if subset is None or r.category == subset]
            centres, rates, counts = density_bins([r.density or 0.0 for r in runs], edges,
                                                  [r.succeeded for r in runs])
            ax.plot(100.0 * centres, 100.0 * rates, marker='o', lw=1.8,
                    color=METHOD_COLOURS[method], label=METHOD_TITLES[method])
        if counts is not None:
            for c, n in zip(centres, counts, strict=True):
                ax.text(100.0 * c, -6.0, f'n={n}', ha='center', fontsize=8, color='0.35')
        ax.set_xticks(100.0 * edges)
        ax.set_xlim(100.0 * edges[0], 100.0 * edges[-1])
        ax.set_ylim(-9.0, 102.0)
        ax.set_xlabel(f'obstacle density (% of the {volume} volume inside obstacles)')
        ax.set_title(f'{title}, {MODEL_TITLES[flights.model]}', fontsize=11)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('success rate (%)')
    axes[1].legend(loc='lower left', fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --- report ----------------------------------------------------------------------------------

def failure_item(model: str, row: Row, run: RunRecord, found: Diagnosis) -> str:
    """One Markdown list item: a failed flight and its diagnosis."""
    if run.suite == SUITE_RANDOM:
        label = (f'world **{run.index}** ({run.category}'
                 f'{", moving" if run.moving else ""})')
    else:
        label = f'paper {row.scenario.name} test {row.test.id}'
    return (f'- {MODEL_TITLES[model]}, {label}: {run.outcome} '
            f'({failure_kind(run.as_mapping())}): {found.text}.')


def _robust_failure_section(flights_by_model: dict[str, Flights],
                            failures: list[tuple[str, RunRecord, Diagnosis]]) -> list[str]:
    """Every failure of robust, led by counts of what it hit and what the escape grid found."""
    if not failures:
        return ['None.']
    lines = []
    for model in flights_by_model:
        mine = [(run, d) for m, run, d in failures if m == model]
        if not mine:
            lines.append(f'- {MODEL_TITLES[model]}: no failure.')
            continue
        suites = {s: sum(r.suite == s for r, _ in mine) for s in (SUITE_PAPER, SUITE_RANDOM)}
        hits: dict[str, int] = {}
        for _, d in mine:
            if d.hit is not None:
                hits[d.hit] = hits.get(d.hit, 0) + 1
        escapes: dict[str, int] = {}
        for _, d in mine:
            if d.escape is not None:
                escapes[d.escape] = escapes.get(d.escape, 0) + 1
        text = (f'- {MODEL_TITLES[model]}: {len(mine)} failure(s) ({suites["paper"]} on the '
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
        lines.append(failure_item(model, flights_by_model[model].row_of(run), run, found))
    return lines


def _summary_table(flights_by_model: dict[str, Flights], suite: str) -> list[str]:
    lines = [f'| model | method | {SUMMARY_HEADER} |',
             '|---|---|' + '---|' * (SUMMARY_HEADER.count('|') + 1)]
    for model, flights in flights_by_model.items():
        for method in METHODS:
            lines.append(f'| {MODEL_TITLES[model]} | {method} | '
                         f'{summary_cells(flights.suite(suite, method))} |')
    return lines


def _category_table(flights: Flights) -> list[str]:
    """Success (collisions) per category and method, and the moving-obstacle worlds."""
    head = '| category | worlds | ' + ' | '.join(METHODS) + ' |'
    lines = [head, '|---|---|' + '---|' * len(METHODS)]
    groups: list[tuple[str, Callable[[RunRecord], bool]]] = [
        (c, lambda r, c=c: r.category == c) for c in CATEGORIES]
    groups.append(('*moving obstacles*', lambda r: bool(r.moving)))
    groups.append(('**all**', lambda r: True))
    for label, keep in groups:
        cells = []
        worlds = 0
        for method in METHODS:
            s = summarize(r.as_mapping() for r in flights.suite(SUITE_RANDOM, method) if keep(r))
            worlds = s.flights
            cells.append(f'{percent(s.successes, s.flights)} ({s.collisions})')
        lines.append(f'| {label} | {worlds} | ' + ' | '.join(cells) + ' |')
    return lines


def _failure_kind_table(flights_by_model: dict[str, Flights]) -> list[str]:
    head = '| failure | ' + ' | '.join(f'{m} {MODEL_TITLES[model]}' for model in
                                       flights_by_model for m in METHODS) + ' |'
    lines = [head, '|---|' + '---|' * (len(METHODS) * len(flights_by_model))]
    counts = {(model, m): failure_counts(r.as_mapping() for r in f.suite(SUITE_RANDOM, m))
              for model, f in flights_by_model.items() for m in METHODS}
    for kind in FAILURE_KINDS:
        lines.append(f'| {kind} | ' + ' | '.join(str(counts[(model, m)][kind])
                                                 for model in flights_by_model
                                                 for m in METHODS) + ' |')
    return lines


def _verdict(flights: Flights) -> list[str]:
    """The issue's done criterion, checked on these numbers."""
    robust = flights.suite(SUITE_RANDOM, 'robust')
    s = summarize(r.as_mapping() for r in robust)
    moving = summarize(r.as_mapping() for r in robust if r.moving)
    met = s.success_rate >= TARGET_SUCCESS and s.collisions == 0
    return [
        f'- `robust`, {MODEL_TITLES[flights.model]}, random suite: succeeds in '
        f'**{percent(s.successes, s.flights)}** of {s.flights} worlds with **{s.collisions}** '
        f'collision(s): the target (at least {100 * TARGET_SUCCESS:.0f} % with zero collisions) '
        f'is **{"met" if met else "not met"}**.',
        f'- With moving obstacles crossing the path ({moving.flights} worlds): '
        f'**{percent(moving.successes, moving.flights)}** success, **{moving.collisions}** '
        f'collision(s) (target: zero collisions, '
        f'**{"met" if moving.collisions == 0 else "not met"}**).',
    ]


def _lidar_section(truth: Flights, lidar: Flights) -> list[str]:
    """The perception rows: each method on the LiDAR next to the same flights on the shapes,
    and the issue's target for ``robust``."""
    spec = LidarSpec()
    mp = MapParams()
    lines = [
        '## On the LiDAR',
        '',
        f'The same {MODEL_TITLES[lidar.model]} flights with the planner flying on a simulated '
        f'Ouster OS0-32 ({spec.channels} channels over {spec.vertical_min_deg:+g} to '
        f'{spec.vertical_max_deg:+g} deg, {spec.columns} columns, {spec.rate_hz:g} Hz, '
        f'{spec.min_range_m:g}-{spec.max_range_m:g} m, range noise sigma '
        f'{spec.range_noise_m:g} m, the paper\'s points seen as '
        f'{spec.point_obstacle_radius_m:g} m poles; `apf_msgs_py.core.lidar_spec`) and the '
        'local map (voxels of '
        f'{mp.voxel_m:g} m, decay {mp.decay_s:g} s, radius {mp.radius_m:g} m; '
        '`apf_planner.core.local_map`) instead of the exact shapes: '
        '`scripts/experiments.py --perception lidar`, in process '
        '(`apf_experiments.sim.perception`). Clearance and collisions are measured against '
        'the true shapes. Flights on the LiDAR took '
        f'{lidar.wall_s:.0f} s wall.',
        '',
        f'| suite | method | perception | {SUMMARY_HEADER} |',
        '|---|---|---|' + '---|' * (SUMMARY_HEADER.count('|') + 1),
    ]
    methods = sorted({r.method for r in lidar.runs}, key=METHODS.index)
    for suite in (SUITE_PAPER, SUITE_RANDOM):
        for method in methods:
            for flights in (truth, lidar):
                lines.append(f'| {suite} | {method} | {flights.perception} | '
                             f'{summary_cells(flights.suite(suite, method))} |')
    if 'robust' in methods:
        robust = lidar.suite(SUITE_RANDOM, 'robust')
        static = summarize(r.as_mapping() for r in robust if not r.moving)
        moving = summarize(r.as_mapping() for r in robust if r.moving)
        met = static.success_rate >= TARGET_LIDAR_SUCCESS and static.collisions == 0
        lines += [
            '',
            '- `robust` on the LiDAR, static worlds: '
            f'**{percent(static.successes, static.flights)}** success of {static.flights}, '
            f'**{static.collisions}** collision(s): the target '
            f'(at least {100 * TARGET_LIDAR_SUCCESS:.0f} % and zero collisions) is '
            f'**{"met" if met else "not met"}**.'
            + (' At 100 % these worlds no longer tell a better perception from a worse one '
               'for robust: the moving worlds below, the VLP-16 (`lidar_spec.VELODYNE_VLP16`, '
               'whose +-15 deg fan leaves climbs and descents blind) or denser worlds are the '
               'harder tests.' if static.successes == static.flights else ''),
            f'- Moving-obstacle worlds ({moving.flights}): '
            f'**{percent(moving.successes, moving.flights)}** success, **{moving.collisions}** '
            f'collision(s) (target: zero collisions, '
            f'**{"met" if moving.collisions == 0 else "not met"}**). The map sees a moving '
            'obstacle where it is now (the cells it leaves are seen through and cleared) and '
            'tracks each cluster\'s horizontal velocity from scan to scan (`map.track_*`), which '
            'the safety filter brakes for; a moving obstacle touching a static one is one '
            'cluster with one velocity.',
            '',
            '| category | worlds | success (collisions) truth | success (collisions) lidar |',
            '|---|---|---|---|',
        ]
        for category in CATEGORIES:
            cells = []
            worlds = 0
            for flights in (truth, lidar):
                su = summarize(r.as_mapping() for r in flights.suite(SUITE_RANDOM, 'robust')
                               if r.category == category)
                worlds = su.flights
                cells.append(f'{percent(su.successes, su.flights)} ({su.collisions})')
            lines.append(f'| {category} | {worlds} | {cells[0]} | {cells[1]} |')
    return lines


def _world_section(worlds: Sequence[Scenario]) -> list[str]:
    params = WorldParams()
    lines = ['| category | share drawn | worlds here | density (min - median - max) |',
             '|---|---|---|---|']
    for category, weight in zip(CATEGORIES, CATEGORY_WEIGHTS, strict=True):
        dens = [float(w.tags['density']) for w in worlds if w.tags['category'] == category]
        spread = (f'{100 * min(dens):.1f} - {100 * float(np.median(dens)):.1f} - '
                  f'{100 * max(dens):.1f} %' if dens else '-')
        lines.append(f'| {category} | {100 * weight:.0f} % | {len(dens)} | {spread} |')
    lines += ['',
              '| generator parameter (`apf_experiments.worlds.generator.WorldParams`) | value |',
              '|---|---|']
    lines += [f'| `{f.name}` | {getattr(params, f.name)} |' for f in fields(params)]
    return lines


@dataclass(frozen=True)
class BenchmarkRun:
    """What the report is written from, besides the flights."""

    seed: int
    count: int
    out: Path
    """The folder of ``benchmark.md`` as given on the command line."""
    command: str
    revision: str
    load: float
    """Load average at the start (NaN where the system has none)."""
    timings_s: dict[str, float]
    """Wall times: ``worlds``, ``6dof``, ``point``, ``figures``, ``total``."""


def write_report(path: Path, *, run: BenchmarkRun, paper: Sequence[Scenario],
                 worlds: Sequence[Scenario], flights_by_model: dict[str, Flights],
                 figures: dict[str, Path], failure_notes: dict[str, str],
                 robust_failures: list[tuple[str, RunRecord, Diagnosis]],
                 swarm_lines: Sequence[str] = (), swarm_count: int = 0,
                 lidar: Flights | None = None) -> None:
    """``benchmark.md``: what is compared, the verdict, both suites' tables, success against
    density, the failures, the random worlds and (``swarm_lines``, from
    :func:`apf_experiments.reports.swarm.swarm_section`) the multi-vehicle flights."""
    radius = QuadrotorParams().vehicle_radius_m
    apf = ApfParams()
    rule = ProgressRule()
    rates = DEFAULT_RATES
    world = WorldParams()
    timings = run.timings_s
    six = flights_by_model['6dof']
    moving = sum(bool(w.tags['moving']) for w in worlds)
    paper_limits = sorted({s.time_limit_s for s in paper})
    paper_limit = '/'.join(f'{t:g}' for t in paper_limits)

    def fig(name: str) -> str:
        return os.path.relpath(figures[name], path.parent)

    lines = [
        '# Benchmark: the APF methods on the paper\'s scenes and on random worlds',
        '',
        f'Generated by `scripts/benchmark_report.py`; do not edit by hand. Command: '
        f'`{run.command}` (seed {run.seed}, {run.count} random worlds).',
        '',
        stamp_line(run.revision),
        '',
        f'It took **{timings["total"]:.0f} s** wall (load average '
        f'{run.load:.1f} at the start): world generation {timings["worlds"]:.0f} s, flights '
        f'{timings["6dof"]:.0f} s (6-DOF) and {timings["point"]:.0f} s (point)'
        + (f', on the LiDAR {timings["lidar"]:.0f} s (6-DOF)' if 'lidar' in timings else '')
        + f', multi-vehicle flights {timings.get("swarm", 0.0):.0f} s, figures and '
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
        f'{physics_rate_text(rates)}, controller {rate_text(rates.control_rate_hz)}, planner '
        f'{rate_text(rates.plan_rate_hz)}, in process); the point model is kinematic '
        '(`p\' = v_cmd`).',
        f'- **Success**: the goal is reached (within {rule.goal_tolerance_m:g} m at under '
        f'{rule.speed_tolerance_m_s:g} m/s, held {rule.hold_s:g} s, within the '
        f'time limit) and the clearance never fell below the vehicle radius ({radius:.2f} m). '
        '**Collision**: the clearance (vehicle centre to obstacle surface) fell below the vehicle '
        'radius at some time, whether the goal was reached or not. Median time to goal and '
        'median path length over the straight start-goal distance are over the successful '
        'flights; stuck and timeout count the flights that ended without the goal and without a '
        'collision, resting or still moving.',
        f'- Paper suite: the {sum(len(s.tests) for s in paper)} rows of Tables I-VIII '
        f'(paper-point obstacles as poles, {paper_limit} s), '
        f'**every method on every row**, not each table\'s own method '
        f'(`docs/results/paper-results.md` has the rows against the paper). Random suite: '
        f'worlds 0 - {run.count - 1} of seed {run.seed} (`apf_experiments.worlds.generator`, '
        'described at the end), '
        f'{moving} of them with moving obstacles.',
        '',
        '## Verdict',
        '',
        *_verdict(six),
        '',
        '## Paper suite',
        '',
        *_summary_table(flights_by_model, SUITE_PAPER),
        '',
        '## Random suite',
        '',
        *_summary_table(flights_by_model, SUITE_RANDOM),
        '',
    ]
    for model, flights in flights_by_model.items():
        lines += [f'### By category, {MODEL_TITLES[model]}: success (collisions)', '',
                  *_category_table(flights), '']
    if lidar is not None:
        lines += [*_lidar_section(flights_by_model[lidar.model], lidar), '']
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
        '(`apf_experiments.runs.scores.failure_kind`): a collision first; else a timeout if it '
        f'was still moving; else where it came to rest: within {NEAR_GOAL_M:g} m of the goal, on '
        f'the symmetry plane of a symmetric world (within {ON_PLANE_M:g} m), or elsewhere. '
        'Counts:',
        '',
        *_failure_kind_table(flights_by_model),
        '',
    ]
    for kind in FAILURE_KINDS:
        lines += [f'- **{kind}**: {FAILURE_TEXT[kind]}']
    lines += ['', f'### A typical failure of each method ({MODEL_TITLES[six.model]}, random '
              'suite)', '',
              'Of each method\'s most common failure kind, the flight with the median final '
              'distance (for collisions, the median clearance). Left: top view (dark: obstacles '
              f'reaching above {LOW_TOP_M:g} m; light: lower ones a vehicle may pass over; '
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
              'the world index, or '
              '`apf_experiments.worlds.generator.random_world(seed, index)`).', '']
    lines += _robust_failure_section(flights_by_model, robust_failures)
    lines += ['', '## The random worlds', '',
              'Each world is drawn from its own random stream (`SeedSequence(seed, spawn_key='
              '(index,))`), so world k is the same whatever the count. Mixed shapes (unbounded '
              'and capped cylinders, spheres, yawed boxes, convex and L-shaped prisms) in a '
              f'{world_volume_text(world)} volume, start and goal at '
              f'{range_text(world.z_range_m, "m")} altitude; obstacles standing on '
              'the ground reach below it (the simulator has no ground). Categories: `clutter` '
              '(density drawn per world), `symmetric` (start, an obstacle and goal collinear, '
              'the world mirrored across their plane), `gap` (two obstacles with a gap on the '
              'line, passable or not), `u_wall` (a U of boxes or a U prism open toward the '
              'start, goal behind it), `goal_near` (goal 0.85-1.2 m from an obstacle surface), '
              '`crossing` (1-3 obstacles at 0.3-0.8 m/s crossing the line about when the vehicle '
              'could be there, at 3-8 s).', '',
              f'A world is kept only if the start is at least {world.start_clearance_m:g} m and '
              f'the goal at least {world.goal_clearance_m:g} m '
              'from every obstacle (the goal for the whole time limit, moving obstacles '
              f'included), start and goal are at least {world.min_start_goal_m:g} m apart, and '
              'the grid search of the '
              'robust method\'s escape planner finds a path around the static obstacles over '
              'its own search box with clearance `robust_safety_radius_m` + '
              '`path_slack_m`; else it is drawn again. A failure is therefore the planner\'s, '
              'not the world\'s. The worlds are not tuned to any method beyond that.', '',
              *_world_section(worlds), '',
              *swarm_lines,
              '## Reproduce', '',
              '```bash',
              f'scripts/ros_env.sh python scripts/benchmark_report.py --seed {run.seed} '
              f'--count {run.count} --swarm-count {swarm_count} --out {run.out}',
              f'scripts/ros_env.sh python scripts/experiments.py --suite random --seed '
              f'{run.seed} --count {run.count} --method robust --json out/robust.json '
              '--markdown out/robust.md',
              f'scripts/ros_env.sh python scripts/experiments.py --suite swarm --seed '
              f'{run.seed} --count {swarm_count} --json out/swarm.json --markdown out/swarm.md',
              '```', '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')

#!/usr/bin/env python3
"""Regenerate ``docs/results/benchmark.md`` and its figures: every APF method, both models and
suites.

Flies ``khatib``, ``virtual``, ``new`` and ``robust`` on the 6-DOF and the point model over the
paper suite (all 48 rows of Tables I-VIII, each method on every row, not each table's own method)
and over worlds ``0 .. count - 1`` of the random generator (``apf_experiments.worlds.generator``),
with
the in-process runner of ``scripts/experiments.py`` (the same flights and the same run records as
its JSON), and the 6-DOF flights once more on the simulated LiDAR and the planner's local map
(``--perception lidar``; ``--lidar-methods`` chooses the methods: ``robust`` by default, since
a LiDAR flight costs about 40 ms of CPU per simulated second against 0.5 ms on the shapes and
the paper's methods' stuck flights last their whole 60 s: the robust rows take about 6 of the
report's 8 minutes on two cores, and all four methods about three times that). Then writes the
report: success and collision rates, median time to goal and path ratio per suite, per world
category and for the moving-obstacle worlds; success against obstacle density; a typical failure
of each method; and every failure of ``robust`` with a diagnosis. Then, on the
6-DOF model, every method over the shipped multi-vehicle scenarios and ``--swarm-count``
multi-vehicle worlds of the seed (``apf_experiments.worlds.swarm``): success, agent and
obstacle collisions, median time and path ratio per number of vehicles. Every number
and every statement about the numbers in the report is computed here, so the report stays true when
the code changes: rerun the command.

Example (the command behind ``docs/results/benchmark.md``)::

    scripts/ros_env.sh python scripts/benchmark_report.py --seed 1 --count 1000

``--workers N`` flies on a local Dask cluster of N worker processes, ``--scheduler ADDRESS`` on an
existing one (``tcp://host:8786``, as ``dask scheduler`` prints it); the worlds are then generated
on the workers and the run records are those of a serial run
(``apf_experiments.runs.distributed``),
the LiDAR rows' too. The diagnosed re-flights of the failures and the multi-vehicle section stay
in this process.

Writes ``OUT/benchmark.md`` (default ``docs/results``), ``OUT/figures/benchmark/*.png`` and the
runs as experiments JSON (one file per suite and model, every method in it; ``swarm_6dof.json``
for the multi-vehicle flights) to ``--json-dir`` (default ``out/benchmark``). Exit code 0 on
success, 2 on a usage error.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
import os
from pathlib import Path
import shlex
import sys
import time

from apf_experiments.reports.analysis import Diagnosis, diagnose
from apf_experiments.reports.benchmark import (
    METHODS,
    MODELS,
    BenchmarkRun,
    Flights,
    benchmark_rows,
    failure_item,
    fly_all,
    fly_all_on_engine,
    plot_density,
    typical_failure,
    write_report,
    write_runs_json,
)
from apf_experiments.reports.flight_figures import plot_flight
from apf_experiments.reports.stamp import git_revision
from apf_experiments.reports.swarm import swarm_section
from apf_experiments.runs.backends import recorded_flight, run_swarm_inprocess
from apf_experiments.runs.distributed import Engine
from apf_experiments.runs.record import (
    SUITE_PAPER,
    SUITE_RANDOM,
    SUITE_SWARM,
    RunRecord,
    RunsDocument,
)
from apf_experiments.runs.scores import failure_kind
from apf_experiments.runs.suites import MODEL_TITLES, Row, generate_swarm_worlds, generate_worlds
from quad_sim.core.scenario import Scenario, paper_suite, swarm_suite

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=1, help='random suite seed (default 1)')
    parser.add_argument('--count', type=int, default=1000,
                        help='random worlds (default 1000)')
    parser.add_argument('--swarm-count', type=int, default=200,
                        help='random multi-vehicle worlds of the seed (default 200; 0: only the '
                             'shipped multi-vehicle scenarios)')
    parser.add_argument('--out', type=Path, default=Path('docs/results'),
                        help='folder of benchmark.md (default docs/results); figures go to '
                             'OUT/figures/benchmark')
    parser.add_argument('--json-dir', type=Path, default=Path('out/benchmark'),
                        help='where the runs go as experiments JSON (default out/benchmark)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--workers', type=int, metavar='N',
                        help='fly on a local Dask cluster of N worker processes')
    engine.add_argument('--scheduler', metavar='ADDRESS',
                        help='fly on the Dask cluster at ADDRESS (tcp://host:8786)')
    parser.add_argument('--lidar-methods', nargs='*', choices=METHODS, default=['robust'],
                        metavar='METHOD',
                        help='methods also flown on the simulated LiDAR (6-DOF, both suites; '
                             'default: robust, whose rows take about 6 of the report\'s 8 '
                             'minutes on 2 cores; all four about three times that; none: no '
                             'perception rows)')
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')
    if args.seed < 0:
        parser.error(f'--seed must be >= 0, got {args.seed}')
    if args.count < 1:
        parser.error(f'--count must be >= 1, got {args.count}')
    if args.swarm_count < 0:
        parser.error(f'--swarm-count must be >= 0, got {args.swarm_count}')
    return args


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def typical_failures(six: Flights, fig_dir: Path,
                     figures: dict[str, Path]) -> dict[str, str]:
    """Per method: its typical random-suite failure drawn to ``fig_dir`` (added to ``figures``)
    and a sentence on it."""
    notes = {}
    for method in METHODS:
        pick = typical_failure(six, method)
        if pick is None:
            notes[method] = f'No failure on the random suite ({MODEL_TITLES[six.model]}).'
            continue
        run, kind = pick
        row = six.row_of(run)
        figures[method] = fig_dir / f'failure_{method}.png'
        result = plot_flight(row, six.model, figures[method])
        random_runs = six.suite(SUITE_RANDOM, method)
        count = sum(failure_kind(r.as_mapping()) == kind for r in random_runs)
        notes[method] = (f'Most common failure: **{kind}** ({count} of {len(random_runs)} '
                         f'worlds). Shown: world {run.index} ({run.category}): '
                         f'{diagnose(row, result).text}.')
    return notes


def robust_failures(flights_by_model: dict[str, Flights]) -> list[tuple[str, RunRecord,
                                                                         Diagnosis]]:
    """Every failed flight of ``robust``, flown again with its trajectory and diagnosed."""
    found = []
    for model, flights in flights_by_model.items():
        for run in flights.runs:
            if run.method != 'robust' or run.succeeded:
                continue
            row = flights.row_of(run)
            diagnosis = diagnose(row, recorded_flight(row, model))
            found.append((model, run, diagnosis))
            say(failure_item(model, row, run, diagnosis))
    return found


def report_model(args: argparse.Namespace, flights: Flights) -> None:
    """Say how each method did and write the model's runs JSON."""
    for suite in (SUITE_PAPER, SUITE_RANDOM):
        ok = [sum(r.succeeded for r in flights.suite(suite, m)) for m in METHODS]
        say(f'{flights.model} {suite}: ' + ', '.join(f'{m} {k}/{len(flights.suite(suite, m))}'
                                                     for m, k in zip(METHODS, ok, strict=True)))
    for path in write_runs_json(args.json_dir, flights, args.seed, args.count):
        say(f'wrote {path}')


def main(argv: Sequence[str] | None = None) -> int:
    t0 = time.monotonic()
    args = parse_args(argv)
    fig_dir = args.out / 'figures' / 'benchmark'
    # The code that runs, before anything is written (this report's own files excepted).
    revision = git_revision(ROOT, [args.out / 'benchmark.md', fig_dir])
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else math.nan
    words = list(sys.argv[1:] if argv is None else argv)
    command = 'scripts/ros_env.sh python scripts/benchmark_report.py ' + \
        ' '.join(shlex.quote(w) for w in words)
    timings: dict[str, float] = {}

    paper = paper_suite()
    on_engine = args.workers is not None or args.scheduler is not None
    worlds: list[Scenario] | None = None
    if not on_engine:
        t = time.monotonic()
        worlds = generate_worlds(args.seed, args.count)
        timings['worlds'] = time.monotonic() - t
        rows = benchmark_rows(paper, worlds)

    flights_by_model: dict[str, Flights] = {}
    with Engine(workers=args.workers, scheduler=args.scheduler) as engine:
        for model in MODELS:
            if on_engine:
                say(f'engine: {engine.describe()}')
                generated = worlds is None
                flights, worlds = fly_all_on_engine(engine, paper, args.seed, args.count,
                                                    model, worlds)
                if generated:  # on the workers, within the first model's flights
                    timings['worlds'] = engine.stats.generate_s
            else:
                flights = fly_all(rows, model)
            flights_by_model[model] = flights
            timings[model] = flights.wall_s
            report_model(args, flights)
        assert worlds is not None
        lidar = None
        if args.lidar_methods:  # the 6-DOF flights again on the LiDAR, on the same engine
            if on_engine:
                lidar, _ = fly_all_on_engine(engine, paper, args.seed, args.count, '6dof',
                                             worlds, args.lidar_methods, 'lidar')
            else:
                lidar = fly_all(benchmark_rows(paper, worlds, args.lidar_methods), '6dof',
                                'lidar')
            timings['lidar'] = lidar.wall_s
            for suite in (SUITE_PAPER, SUITE_RANDOM):
                say(f'6dof lidar {suite}: ' + ', '.join(
                    f'{m} {sum(r.succeeded for r in lidar.suite(suite, m))}/'
                    f'{len(lidar.suite(suite, m))}' for m in METHODS
                    if m in args.lidar_methods))
            for path in write_runs_json(args.json_dir, lidar, args.seed, args.count):
                say(f'wrote {path}')

    t = time.monotonic()
    swarm_scenarios = [*swarm_suite(), *generate_swarm_worlds(args.seed, args.swarm_count)]
    swarm_rows = [Row(s, s.tests[0], m) for m in METHODS for s in swarm_scenarios]
    swarm = run_swarm_inprocess(swarm_rows, '6dof')
    path = args.json_dir / 'swarm_6dof.json'
    RunsDocument(suite=SUITE_SWARM, backend='inprocess', model='6dof', runs=tuple(swarm.runs),
                 seed=args.seed, count=args.swarm_count).write(path)
    say(f'wrote {path}')
    say('6dof swarm: ' + ', '.join(
        f'{m} {sum(r.succeeded for r in swarm.runs if r.method == m)}/{len(swarm_scenarios)}'
        for m in METHODS))
    swarm_lines = swarm_section(swarm_rows, swarm.runs, METHODS, '6dof')
    timings['swarm'] = time.monotonic() - t

    t = time.monotonic()
    for stale in fig_dir.glob('*.png'):  # the folder holds this run's figures only
        stale.unlink()
    figures = {'density': fig_dir / 'density.png'}
    six = flights_by_model['6dof']
    plot_density(figures['density'], six)
    failure_notes = typical_failures(six, fig_dir, figures)
    failures = robust_failures(flights_by_model)
    timings['figures'] = time.monotonic() - t
    timings['total'] = time.monotonic() - t0
    report = args.out / 'benchmark.md'
    write_report(report, run=BenchmarkRun(seed=args.seed, count=args.count, out=args.out,
                                          command=command, revision=revision, load=load,
                                          timings_s=timings),
                 paper=paper, worlds=worlds, flights_by_model=flights_by_model,
                 figures=figures, failure_notes=failure_notes, robust_failures=failures,
                 swarm_lines=swarm_lines, swarm_count=args.swarm_count, lidar=lidar)
    say(f'wrote {report} and {len(figures)} figures in {fig_dir} '
        f'({timings["total"]:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

#!/usr/bin/env python3
"""Fly the paper's experiments (Tables I-VIII), random worlds or scenario files.

Every test of every scenario is flown once, in-process (the numba closed loop of
``apf_experiments.sim.runner``, on all cores) or through the three-node ROS graph
(``scripts/launch.py`` per flight, at most ``--jobs`` graphs at a time on distinct domain ids). The
results go to a JSON file, a Markdown report that sets them against the paper's "reach goal"
column, and figures.

``--suite random --seed S --count N`` flies worlds 0 .. N-1 of the seeded generator
(``apf_experiments.worlds.generator``: clutter, symmetric starts, gaps, U-walls, goals near
obstacles
and obstacles crossing the path, each with a collision-free path checked when it is generated),
each with the generated scenario's method (``robust``) unless ``--method`` says otherwise. Its
report groups the runs by world category and lists every failure; its figures are top views of
failed flights. ``scripts/benchmark_report.py`` flies every method on both suites for
``docs/results/benchmark.md``.

Examples::

    python scripts/experiments.py --suite paper --json out/paper.json
    python scripts/experiments.py --suite paper --model both \\
        --markdown docs/results/paper-results.md --plots docs/results/figures
    scripts/ros_env.sh python scripts/experiments.py --suite paper --backend ros \\
        --json out/paper-ros.json
    python scripts/experiments.py --scenario my_world.yaml --method new --json out/mine.json
    python scripts/experiments.py --suite random --seed 1 --count 1000 --method new \
        --json out/random-new.json --markdown out/random-new.md
    python scripts/experiments.py --suite swarm --seed 1 --count 200 --json out/swarm.json \
        --markdown out/swarm.md

``--suite swarm`` flies the shipped multi-vehicle scenarios (antipodal swaps of 2, 4, 8 and 16
vehicles, a swap around a pole, two groups crossing through a gap) and, with ``--seed S --count
N``, multi-vehicle worlds 0 .. N-1 of ``apf_experiments.worlds.swarm`` (3 to 8 vehicles in
the random worlds' clutter), every vehicle of a test in one closed loop
(``apf_experiments.sim.swarm_runner``). Its runs carry ``vehicles``, ``min_separation_m``,
``agent_collided`` and ``per_vehicle`` before ``ground_impact_m_s``
(``apf_experiments.runs.record``).

The JSON holds one model's runs::

    {"suite": str, "backend": str, "model": str,
     "runs": [{"scenario": str, "test": int, "method": str, "start": [x, y, z],
               "goal": [x, y, z], "paper_reached": bool or null, "reached": bool,
               "outcome": str, "time_to_goal_s": float or null, "final_distance_m": float,
               "path_length_m": float, "min_clearance_m": float, "collided": bool,
               "ground_impact_m_s": float or null}]}

``outcome`` is an ``apf_msgs_py.core.progress.Outcome`` value (REACHED, STUCK, COLLIDED,
TIMEOUT, CRASHED), or ERROR when a ROS graph could not fly the test. ``min_clearance_m`` is null
only in a world without obstacles (where it is infinite), and ``final_distance_m`` only after an
ERROR.

The random suite adds ``"seed": int, "count": int`` after ``runs`` at the top level, and to each
run, after the keys above, the world's tags and what the flight left behind::

    "index": int, "category": str, "density": float, "moving": bool,
    "escape_plans": int or null, "final_position": [x, y, z] or null

(``density`` is the fraction of the world volume inside obstacles; ``escape_plans`` counts the
robust method's grid searches, 0 for the other methods, null when the ROS graph does not say).

The document ends with ``"perception": "truth" | "lidar"`` (``--perception``): what the planner
flew on, every obstacle as its exact shape or the simulated LiDAR (an Ouster OS0-32 at 10 Hz,
``apf_msgs_py.core.lidar_spec``) and the planner's local map (``apf_experiments.sim.perception``
in process, ``scripts/launch.py --perception lidar`` over ROS).

``ground_impact_m_s`` stays the last key of every run (after the random suite's): the vertical
speed, m/s, of the ground impact that crashed the flight, null when it did not crash on the
ground (a CRASHED run with null left the physically possible states instead).

``--workers N`` flies the in-process rows on a local Dask cluster of N worker processes and
``--scheduler ADDRESS`` on an existing one (``dask scheduler`` prints the address,
``tcp://host:8786``; ``dask worker ADDRESS`` joins a machine to it), in blocks of 64 flights,
on the shapes or (``--perception lidar``) on the LiDAR; random worlds are generated on the
workers too. The JSON is the serial run's, byte for byte (``apf_experiments.runs.distributed``).
With ``--perception lidar`` each vehicle of a multi-vehicle test flies on its own LiDAR and map,
which see the other vehicles as bodies; its planner hears them as neighbours too (in process;
``--backend ros`` flies single-vehicle tests only on the LiDAR and refuses the others).

Exit code: 0 when every flight ran (whatever its outcome), 1 when a ROS flight could not run or the
Dask cluster failed (unreachable, or a worker with other code), 2 on
a usage or scenario error.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
import shlex
import shutil
import sys
import tempfile
import time

from apf_experiments.reports.flight_figures import make_plots
from apf_experiments.reports.paper import write_markdown
from apf_experiments.reports.random_worlds import run_summary_line, write_random_markdown
from apf_experiments.reports.stamp import git_revision
from apf_experiments.reports.swarm import write_swarm_markdown
from apf_experiments.runs.backends import (
    BACKENDS,
    ModelRun,
    check_ros_environment,
    run_inprocess,
    run_ros,
)
from apf_experiments.runs.distributed import Engine, EngineError, run_random, run_rows
from apf_experiments.runs.record import RunsDocument
from apf_experiments.runs.suites import (
    SUITES,
    Row,
    UsageError,
    load_suite,
    rows_of,
    write_world_files,
)
from apf_experiments.sim.perception import PERCEPTIONS, Perception
from quad_sim.core.scenario import METHODS, Scenario

MODELS = ('6dof', 'point', 'both')
LAUNCH_SCRIPT = Path(__file__).resolve().parent / 'launch.py'
ROOT = LAUNCH_SCRIPT.parents[1]


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0],
        epilog='Exit code: 0 all flights ran, 1 a ROS flight could not run (or the Dask '
               'cluster failed), 2 usage error.')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--suite', choices=SUITES,
                        help='a built-in suite: paper (Tables I-VIII, the default), random or '
                             'swarm (multi-vehicle scenarios, and random ones with --seed, '
                             '--count)')
    source.add_argument('--scenario', action='append', type=Path, metavar='FILE',
                        help='a scenario YAML file (repeatable)')
    parser.add_argument('--seed', type=int, help='random suite: generator seed')
    parser.add_argument('--count', type=int, help='random suite: number of worlds')
    parser.add_argument('--backend', choices=BACKENDS, default='inprocess',
                        help='inprocess (numba closed loop, default) or ros (three-node graph)')
    parser.add_argument('--model', choices=MODELS, default='6dof',
                        help='vehicle model: 6dof (default), point, or both (report only)')
    parser.add_argument('--method', choices=METHODS,
                        help='planner method for every test (default: each file\'s own)')
    parser.add_argument('--perception', choices=PERCEPTIONS, default='truth',
                        help='what the planner flies on: truth (every obstacle as its exact '
                             'shape, the default) or lidar (the simulated OS0-32 and the local '
                             'map)')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the runs as JSON')
    parser.add_argument('--markdown', type=Path, metavar='FILE',
                        help='write the Markdown report (agreement with the paper, reasons)')
    parser.add_argument('--plots', type=Path, metavar='DIR',
                        help='write figures (trajectories per scenario, 6-DOF in-process; with '
                             'the paper suite also potential and velocity-field figures)')
    parser.add_argument('--compare-json', type=Path, metavar='FILE',
                        help='runs JSON of another backend to set against the 6-DOF runs in '
                             'the report (e.g. a --backend ros run)')
    parser.add_argument('--jobs', type=int, default=2,
                        help='ros backend: graphs flown at the same time (default 2, at most 4)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--workers', type=int, metavar='N',
                        help='inprocess backend: fly on a local Dask cluster of N worker '
                             'processes (default: serial, in this process)')
    engine.add_argument('--scheduler', metavar='ADDRESS',
                        help='inprocess backend: fly on the Dask cluster whose scheduler is at '
                             'ADDRESS (tcp://host:8786, as dask scheduler prints it)')
    parser.add_argument('--ros-out', type=Path, metavar='DIR',
                        help='ros backend: keep each flight\'s summary and node logs here '
                             '(default: a temporary folder, kept only if a flight fails)')
    args = parser.parse_args(argv)
    if args.suite is None and not args.scenario:
        args.suite = 'paper'
    if args.suite not in ('random', 'swarm') and (args.seed is not None
                                                   or args.count is not None):
        parser.error('--seed and --count go with --suite random or --suite swarm')
    if args.suite == 'swarm' and (args.seed is None) != (args.count is None):
        parser.error('--suite swarm takes --seed S and --count N together (or neither)')
    if args.suite == 'swarm' and args.backend == 'ros':
        parser.error('--suite swarm flies in process only (--backend inprocess)')
    if args.suite == 'swarm' and args.plots is not None:
        parser.error('--plots draws single-vehicle flights: not with --suite swarm')
    if args.suite == 'random' or (args.suite == 'swarm' and args.seed is not None):
        if args.seed is None or args.count is None:
            parser.error('--suite random needs --seed S and --count N')
        if args.seed < 0:
            parser.error(f'--seed must be >= 0, got {args.seed}')
        if args.count < 1:
            parser.error(f'--count must be >= 1, got {args.count}')
    if args.workers is not None and args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')
    if args.backend == 'ros' and (args.workers is not None or args.scheduler is not None):
        parser.error('--workers and --scheduler go with --backend inprocess')
    if not 1 <= args.jobs <= 4:
        parser.error(f'--jobs must lie in [1, 4], got {args.jobs}')
    if args.backend == 'ros' and args.model != '6dof':
        parser.error('--backend ros flies the 6-DOF simulator only: use --model 6dof')
    if args.backend == 'ros' and args.plots is not None:
        parser.error('--plots needs trajectories from --backend inprocess')
    if args.perception == 'lidar' and args.plots is not None:
        parser.error('--plots draws the truth flights: not with --perception lidar')
    if args.model == 'both' and args.json is not None:
        parser.error('--json holds one model\'s runs: use --model 6dof or --model point')
    if args.compare_json is not None and args.markdown is None:
        parser.error('--compare-json only feeds the --markdown report')
    return args


def command_line(argv: Sequence[str] | None) -> str:
    """The command as typed, for the report (paths relative to the working directory)."""
    words = list(sys.argv[1:] if argv is None else argv)
    return 'python scripts/experiments.py ' + ' '.join(shlex.quote(w) for w in words)


def on_engine(args: argparse.Namespace) -> bool:
    """Whether the flights go to a Dask engine (``--workers`` or ``--scheduler``)."""
    return args.workers is not None or args.scheduler is not None


def load_rows(args: argparse.Namespace) -> tuple[str, list[Scenario], list[Row]]:
    """``(suite name, scenarios, rows)``; raises UsageError for unreadable or invalid files.
    Random worlds flown on a Dask engine are generated there: none here."""
    if args.suite == 'random' and on_engine(args):
        return 'random', [], []
    suite, scenarios = load_suite(args.suite, scenario_files=args.scenario or (),
                                  seed=args.seed, count=args.count)
    rows = rows_of(scenarios, args.method)
    if args.backend == 'ros' and args.perception == 'lidar' and any(r.test.is_swarm for r in rows):
        raise UsageError('--backend ros --perception lidar flies single-vehicle tests only (the '
                         'simulator node has one LiDAR); several vehicles fly on the LiDAR in '
                         'process. Multi-vehicle test(s): ' + ', '.join(
                             f'{r.scenario.name} test {r.test.id}' for r in rows
                             if r.test.is_swarm))
    return suite, scenarios, rows


def fly_on_engine(args: argparse.Namespace, suite: str, scenarios: list[Scenario],
                  rows: list[Row], model_runs: list[ModelRun],
                  say: Callable[[str], None]) -> tuple[list[Scenario], list[Row]]:
    """Every model's flights on the Dask engine of ``--workers`` or ``--scheduler``, appended
    to ``model_runs``; returns the scenarios and rows (random worlds come back from the workers
    only when a report or figures need them)."""
    keep = args.markdown is not None or args.plots is not None
    perception = Perception(args.perception)
    with Engine(workers=args.workers, scheduler=args.scheduler) as engine:
        say(f'engine: {engine.describe()}')
        for model in (('6dof', 'point') if args.model == 'both' else (args.model,)):
            if suite == 'random':
                run, worlds = run_random(engine, args.seed, args.count, model, args.method,
                                         keep_worlds=keep and not scenarios,
                                         perception=perception)
                scenarios = scenarios or worlds
            else:
                run = run_rows(engine, rows, model, perception)
            model_runs.append(run)
            say(run_summary_line(run))
    if suite == 'random':
        rows = rows_of(scenarios, args.method)
    return scenarios, rows


def main(argv: Sequence[str] | None = None) -> int:
    t0 = time.monotonic()
    args = parse_args(argv)
    try:
        suite, scenarios, rows = load_rows(args)
        compare = None
        if args.compare_json is not None:
            try:
                compare = RunsDocument.read(args.compare_json)
            except (OSError, ValueError) as exc:
                raise UsageError(f'--compare-json {args.compare_json}: {exc}') from exc
        if args.backend == 'ros':
            check_ros_environment()
    except UsageError as exc:
        print(f'experiments.py: error: {exc}', file=sys.stderr)
        return 2

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    code = 0
    model_runs: list[ModelRun] = []
    if on_engine(args):
        try:
            scenarios, rows = fly_on_engine(args, suite, scenarios, rows, model_runs,
                                            say)
        except EngineError as exc:
            say(f'experiments.py: error: {exc}')
            return 1
    elif args.backend == 'inprocess':
        for model in (('6dof', 'point') if args.model == 'both' else (args.model,)):
            model_runs.append(run_inprocess(rows, model,
                                            perception=Perception(args.perception)))
            say(run_summary_line(model_runs[-1]))
    else:
        keep = args.ros_out is not None
        out_root = args.ros_out or Path(tempfile.mkdtemp(prefix='apf_experiments_ros_'))
        if suite == 'random':  # the simulator reads its world from a file
            scenarios = write_world_files(scenarios, out_root / 'worlds')
            rows = rows_of(scenarios, args.method)
        run, problems = run_ros(rows, args.jobs, out_root, LAUNCH_SCRIPT,
                                perception=args.perception)
        model_runs.append(run)
        say(run_summary_line(run))
        if problems:
            code = 1
            say(f'{len(problems)} flight(s) could not run (logs kept in {out_root}):')
            for p in problems:
                say(f'  {p}')
        elif not keep:
            shutil.rmtree(out_root, ignore_errors=True)
    if args.json is not None:
        first = model_runs[0]
        RunsDocument(suite=suite, backend=first.backend, model=first.model,
                     runs=tuple(first.runs), seed=args.seed, count=args.count,
                     perception=args.perception).write(args.json)
        say(f'wrote {args.json}')
    figures: list[Path] = []
    if args.plots is not None:
        six = next((mr.runs for mr in model_runs if mr.model == '6dof'), None)
        figures = make_plots(args.plots, suite, scenarios, rows, six)
        say(f'wrote {len(figures)} figures to {args.plots}')
    if args.markdown is not None and suite == 'swarm':
        write_swarm_markdown(args.markdown, rows=rows, model_runs=model_runs,
                             total_wall_s=time.monotonic() - t0, command=command_line(argv),
                             revision=git_revision(ROOT, [args.markdown]))
        say(f'wrote {args.markdown}')
    elif args.markdown is not None and suite == 'random':
        write_random_markdown(args.markdown, rows=rows, model_runs=model_runs, figures=figures,
                              total_wall_s=time.monotonic() - t0, command=command_line(argv),
                              seed=args.seed, count=args.count)
        say(f'wrote {args.markdown}')
    elif args.markdown is not None:
        own_figures = [] if args.plots is None else [args.plots]  # a rerun replaces them
        write_markdown(args.markdown, suite=suite, rows=rows, model_runs=model_runs,
                       figures=figures, total_wall_s=time.monotonic() - t0,
                       command=command_line(argv), compare=compare,
                       revision=git_revision(ROOT, [args.markdown, *own_figures]))
        say(f'wrote {args.markdown}')
    return code


if __name__ == '__main__':
    sys.exit(main())

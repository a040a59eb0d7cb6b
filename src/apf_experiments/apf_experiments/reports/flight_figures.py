"""Figures of flown rows: the paper-style top view of a scenario's tests (the paper's Figs 13-20)
and the top view with clearance over time of one random-world flight."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.patches import Circle
import numpy as np

from apf_experiments.plotting import pyplot
from apf_experiments.reports.analysis import closest_approach
from apf_experiments.reports.field_figures import plot_fields
from apf_experiments.reports.topview import LOW_TOP_M, draw_obstacles
from apf_experiments.runs.backends import recorded_flight, run_inprocess, trajectories
from apf_experiments.runs.record import RunRecord
from apf_experiments.runs.suites import (
    METHOD_TITLES,
    MODEL_TITLES,
    PAPER_FIGURES,
    Row,
    table_title,
)
from apf_experiments.sim.runner import FlightResult
from apf_msgs_py.core.obstacles import ObstacleSet, min_clearance
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario

__all__ = ['LOW_TOP_M', 'make_plots', 'plot_flight', 'plot_random_failures', 'plot_scenario']

# Printed colour names as matplotlib colours that read on white (pure yellow and cyan do not).
PLOT_COLOURS = {
    'Green': '#2ca02c', 'Blue': '#1f5fd0', 'Red': '#d62728', 'Purple': '#8e44ad',
    'Cyan': '#17becf', 'Yellow': '#e0b000',
}
FALLBACK_COLOURS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b',
                    '#e377c2', '#7f7f7f', '#bcbd22', '#17becf')
INSET_RADIUS_M = 1.5
"""An inset zooms on the goal when a flight that did not reach it ends this close to it."""
MAX_FAILURE_FIGURES = 12
"""Top views of failed flights that ``--plots`` writes for the random suite, at most."""
VIEW_MARGIN_M = 2.5
VIEW_MIN_M = 10.0
"""m: a top view shows start, goal and path with this margin, and at least this wide."""


def _draw_paths(ax: Axes, rows: Sequence[Row], runs: Sequence[RunRecord],
                trajs: Sequence[np.ndarray], labels: bool) -> None:
    seen_starts: dict[tuple[float, float], int] = {}
    goals = set()
    for k, (row, run, traj) in enumerate(zip(rows, runs, trajs, strict=True)):
        colour_name = row.colour
        colour = PLOT_COLOURS.get(colour_name or '', FALLBACK_COLOURS[k % len(FALLBACK_COLOURS)])
        key = (round(float(row.test.start[0]), 6), round(float(row.test.start[1]), 6))
        repeat = seen_starts.get(key, 0)
        seen_starts[key] = repeat + 1
        state = run.outcome.lower()
        if run.reached and run.collided:
            state = 'reached, collided'
        label = f'Test {row.test.id}' + (f' {colour_name}' if colour_name else '') + \
            f': {state}' + (' (repeated start)' if repeat else '')
        # A repeated start retraces the same path: draw it dashed on top so both show.
        ax.plot(traj[:, 1], traj[:, 2], color=colour, lw=2.2 - 0.8 * min(repeat, 1),
                ls=('-', (0, (4, 3)), ':')[min(repeat, 2)], label=label if labels else None,
                zorder=3 + repeat)
        ax.plot(*row.test.start[:2], 'o', color=colour, ms=9, mec='k', zorder=5)
        if not run.reached and len(traj):
            ax.plot(traj[-1, 1], traj[-1, 2], 'X', color=colour, ms=10, mec='k', zorder=7)
        goals.add((float(row.test.goal[0]), float(row.test.goal[1])))
    for i, g in enumerate(sorted(goals)):
        ax.plot(*g, '*', color='gold', mec='k', ms=18, zorder=6,
                label='goal' if labels and i == 0 else None)


def plot_scenario(scenario: Scenario, rows: Sequence[Row], runs: Sequence[RunRecord],
                  trajs: Sequence[np.ndarray], path: Path) -> None:
    """Top view of one scenario at its altitude like the paper's Figs 13-20: every test's 6-DOF
    path in its table colour, with an inset on the goal when flights stop short of it."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    r_o = ApfParams().influence_radius_m
    z_m = scenario.altitude_m
    draw_obstacles(ax, scenario.obstacles, z_m, influence_m=r_o, mark_centres=True)
    _draw_paths(ax, rows, runs, trajs, labels=True)
    ax.plot([], [], 'o', color='0.7', mec='k', ms=9, label='start')
    if any(not r.reached for r in runs):
        ax.plot([], [], 'X', color='0.7', mec='k', ms=10, label='end point (not reached)')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    fig_no = PAPER_FIGURES.get(scenario.name)
    methods = sorted({METHOD_TITLES.get(r.method, r.method) for r in rows})
    ax.set_title(f'{table_title(scenario.name)}'
                 f'{f" (paper Fig. {fig_no})" if fig_no else ""}: {", ".join(methods)}, '
                 f'6-DOF in-process')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='center left', bbox_to_anchor=(1.02, 0.5), fontsize=9, framealpha=0.9)
    short = [(row, traj) for row, run, traj in zip(rows, runs, trajs, strict=True)
             if not run.reached and len(traj)
             and np.linalg.norm(traj[-1, 1:3] - row.test.goal[:2]) < INSET_RADIUS_M]
    if short:
        inset = ax.inset_axes((0.58, 0.03, 0.4, 0.4))
        draw_obstacles(inset, scenario.obstacles, z_m, influence_m=r_o, mark_centres=True,
                       label=False)
        _draw_paths(inset, rows, runs, trajs, labels=False)
        centre = np.mean([row.test.goal[:2] for row, _ in short], axis=0)
        half = max(0.3, 1.25 * max(float(np.max(np.abs(traj[-1, 1:3] - centre)))
                                   for _, traj in short))
        inset.set_xlim(centre[0] - half, centre[0] + half)
        inset.set_ylim(centre[1] - half, centre[1] + half)
        inset.set_aspect('equal')
        inset.tick_params(labelsize=7)
        inset.set_title('near the goal', fontsize=8)
        inset.grid(True, alpha=0.3)
        ax.indicate_inset_zoom(inset, edgecolor='0.3')
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)


def _clearances(obstacles: ObstacleSet, traj: np.ndarray) -> list[float]:
    """Clearance (m) at every sample of ``traj`` (K, 7), obstacles moved to its time."""
    out = []
    for s in traj:
        moved = obstacles.moved(float(s[0]))
        out.append(float(min_clearance(moved.rows, moved.vertices, s[1:4].copy())))
    return out


def plot_flight(row: Row, model: str, path: Path, title: str | None = None,
                result: FlightResult | None = None) -> FlightResult:
    """Top view of a random-world flight (``result``, or flown again with its trajectory) at the
    altitude of its closest approach (else its start), and its clearance and distance to the
    goal over time; returns the ``FlightResult``."""
    plt = pyplot()
    res = result if result is not None else recorded_flight(row, model)
    traj = res.trajectory
    radius = QuadrotorParams().vehicle_radius_m
    approach = closest_approach(row.scenario.obstacles, traj)
    start, goal = row.test.start, row.test.goal
    z_m = float(approach.position[2]) if approach is not None else float(start[2])
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(13.0, 6.0),
                                   gridspec_kw={'width_ratios': [1.35, 1.0]})
    draw_obstacles(ax, row.scenario.obstacles, z_m,
                   t_s=approach.t_s if approach and approach.moving else 0.0, shade_by_top=True,
                   label=False)
    ax.plot([start[0], goal[0]], [start[1], goal[1]], ls=':', color='0.5', lw=1.0)
    if len(traj):
        ax.plot(traj[:, 1], traj[:, 2], color='#1f5fd0', lw=1.8, zorder=4, label='path')
        ax.plot(traj[-1, 1], traj[-1, 2], 'X', color='#1f5fd0', mec='k', ms=11, zorder=6,
                label=f'end ({res.outcome.value.lower()})')
    ax.plot(*start[:2], 'o', color='#2ca02c', mec='k', ms=10, zorder=6, label='start')
    ax.plot(*goal[:2], '*', color='gold', mec='k', ms=18, zorder=6, label='goal')
    if approach is not None:
        hit = approach.clearance_m < radius
        ax.add_patch(Circle(tuple(approach.position[:2]), radius, fill=False,
                            ec='r' if hit else '0.4', lw=1.6, zorder=5,
                            label=f'vehicle radius at closest approach '
                                  f'({approach.clearance_m:.2f} m, t = {approach.t_s:.1f} s)'))
    # Zoom on start, goal and path (a square view, at least VIEW_MIN_M wide).
    points = np.vstack([start[:2], goal[:2], traj[:, 1:3]]) if len(traj) else \
        np.vstack([start[:2], goal[:2]])
    lo, hi = points.min(axis=0) - VIEW_MARGIN_M, points.max(axis=0) + VIEW_MARGIN_M
    centre, half = 0.5 * (lo + hi), max(0.5 * float(np.max(hi - lo)), 0.5 * VIEW_MIN_M)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    ax.set_xlabel(f'x (m, east); obstacles cut at z = {z_m:.2f} m')
    ax.set_ylabel('y (m, north)')
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8,
              framealpha=0.9)
    tags = row.scenario.tags
    ax.set_title(title or f'{row.scenario.name} ({tags.get("category", "-")}): '
                 f'{METHOD_TITLES.get(row.method, row.method)}, {MODEL_TITLES[model]}',
                 fontsize=10)
    if len(traj):
        dist = np.linalg.norm(traj[:, 1:4] - goal[None, :], axis=1)
        ax_t.plot(traj[:, 0], _clearances(row.scenario.obstacles, traj), color='k', lw=1.4,
                  label='clearance (m)')
        ax_t.plot(traj[:, 0], dist, color='#1f5fd0', lw=1.4, label='distance to goal (m)')
        ax_t.plot(traj[:, 0], traj[:, 3], color='#2ca02c', lw=1.0, ls='--', label='altitude (m)')
        ax_t.axhline(radius, color='r', lw=1.0, ls=':', label=f'vehicle radius {radius:.2f} m')
        ax_t.set_ylim(0.0, max(4.0, min(12.0, float(np.max(dist)) * 1.05)))
    ax_t.set_xlabel('t (s)')
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(loc='upper right', fontsize=8)
    ax_t.set_title(f'{res.outcome.value}: final distance {res.final_distance_m:.2f} m, min '
                   f'clearance {res.min_clearance_m:.2f} m, escape plans {res.escape_plans}',
                   fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return res


def plot_random_failures(out_dir: Path, rows: Sequence[Row], runs: Sequence[RunRecord],
                         model: str) -> list[Path]:
    """Top views of the first ``MAX_FAILURE_FIGURES`` failed flights of ``model``."""
    written = []
    failed = [k for k, run in enumerate(runs) if not run.succeeded]
    for k in failed[:MAX_FAILURE_FIGURES]:
        path = out_dir / f'{rows[k].scenario.name}_{rows[k].method}_{model}.png'
        plot_flight(rows[k], model, path)
        written.append(path)
    return written


def make_plots(out_dir: Path, suite: str, scenarios: Sequence[Scenario], rows: Sequence[Row],
               runs_6dof: Sequence[RunRecord] | None) -> list[Path]:
    """Every figure of an experiments run; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if suite == 'random':
        if runs_6dof is None:
            runs_6dof = run_inprocess(rows, '6dof').runs
        return plot_random_failures(out_dir, rows, runs_6dof, '6dof')
    trajs = trajectories(rows)
    if runs_6dof is None:  # the trajectories are 6-DOF; label them with their own outcomes
        runs_6dof = run_inprocess(rows, '6dof').runs
    written = []
    for scenario in scenarios:
        idx = [k for k, r in enumerate(rows) if r.scenario is scenario]
        path = out_dir / f'{scenario.name}.png'
        plot_scenario(scenario, [rows[k] for k in idx], [runs_6dof[k] for k in idx],
                      [trajs[k] for k in idx], path)
        written.append(path)
    if suite == 'paper':
        written += plot_fields(out_dir)
    return written

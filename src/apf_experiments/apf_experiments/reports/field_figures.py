"""The potential surfaces and velocity fields of Khatib, virtual force and New APF in the paper's
local-minimum and GNRON scenes (the paper's Figs 6, 7, 9, 10 and 12), with their stationary
points classified (``analysis.stationary_points``)."""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.lines import Line2D
import numpy as np

from apf_experiments.plotting import pyplot
from apf_experiments.reports.analysis import (
    FIELD_ALTITUDE_M,
    FIELD_SCENES,
    FieldScene,
    field_context,
    stationary_points,
)
from apf_experiments.runs.suites import METHOD_TITLES
from apf_planner.core.fields import command, potential
from apf_planner.core.params import ApfParams

FIELD_METHODS = ('khatib', 'virtual', 'new')
FIELD_GRID = 241
"""Grid points per side of the velocity-field views."""
SURFACE_GRID = 121
"""Grid points per side of the potential surfaces."""


def field_grids(scene: FieldScene, method: str, extent: tuple[float, float, float, float],
                n: int) -> tuple[np.ndarray, ...]:
    """``(X, Y, U, VX, VY)`` on an n x n grid at the flight altitude; U in m^2/s, V the
    saturated command (m/s)."""
    m, prm, goal, obs = field_context(scene, method)
    x0, x1, y0, y1 = extent
    X, Y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    U = np.empty_like(X)
    VX = np.empty_like(X)
    VY = np.empty_like(X)
    p = np.array([0.0, 0.0, FIELD_ALTITUDE_M])
    for i in range(n):
        for j in range(n):
            p[0], p[1] = X[i, j], Y[i, j]
            U[i, j] = potential(m, prm, p, goal, obs.rows, obs.vertices)
            v = command(m, prm, p, goal, obs.rows, obs.vertices)
            VX[i, j], VY[i, j] = v[0], v[1]
    return X, Y, U, VX, VY


def potential_clip(scene: FieldScene, extent: tuple[float, float, float, float]) -> float:
    """Display clip, m^2/s: the largest attractive potential in the view (the obstacle terms are
    infinite at a point obstacle and would flatten everything else)."""
    k_a = ApfParams().attractive_gain_1_s
    x0, x1, y0, y1 = extent
    gx, gy = scene.goal_xy
    return 0.5 * k_a * (max(abs(x0 - gx), abs(x1 - gx)) ** 2 + max(abs(y0 - gy),
                                                                   abs(y1 - gy)) ** 2)


def plot_fields(out_dir: Path) -> list[Path]:
    """Potential surfaces and velocity fields of Khatib, virtual force and New APF in the
    local-minimum and GNRON scenes (the paper's Figs 6, 7, 9, 10 and 12)."""
    plt = pyplot()
    prm = ApfParams()
    r_o = prm.influence_radius_m
    written = []
    for scene in FIELD_SCENES:
        # Velocity field: clipped potential contours with streamlines of the command.
        clip = potential_clip(scene, scene.extent)
        levels = np.linspace(0.0, math.sqrt(clip), 40) ** 2  # finer near the goal
        fig, axes = plt.subplots(1, 3, figsize=(17, 6.3), constrained_layout=True)
        for ax, method in zip(axes, FIELD_METHODS, strict=True):
            X, Y, U, VX, VY = field_grids(scene, method, scene.extent, FIELD_GRID)
            cs = ax.contourf(X, Y, np.minimum(U, clip), levels=levels, cmap='viridis',
                             extend='max')
            speed = np.hypot(VX, VY)
            ax.streamplot(X, Y, VX, VY, color='w', density=1.4, arrowsize=0.9,
                          linewidth=0.3 + 0.8 * speed / prm.max_speed_m_s)
            for o in scene.obstacles_xy:
                ax.add_patch(plt.Circle(o, r_o, fill=False, ls='--', lw=1.3, color='k'))
                ax.plot(*o, 'r^', ms=10, mec='k')
            ax.plot(*scene.goal_xy, '*', color='gold', mec='k', ms=18)
            stationary = stationary_points(scene, method, X, Y, VX, VY)
            for x, y, kind in stationary:
                if kind == 'minimum':
                    ax.plot(x, y, 'o', color='r', mec='w', mew=1.5, ms=11)
                else:
                    ax.plot(x, y, 'X', color='r', mec='w', mew=1.0, ms=12)
            notes = ', '.join(f'{kind} at ({x:.2f}, {y:.2f})' for x, y, kind in stationary)
            ax.set_title(f'{METHOD_TITLES[method]}\n{notes or "no stationary point but the goal"}',
                         fontsize=10)
            ax.set_aspect('equal')
            ax.set_xlim(scene.extent[0], scene.extent[1])
            ax.set_ylim(scene.extent[2], scene.extent[3])
            ax.set_xlabel('x (m)')
            ax.set_ylabel('y (m)')
        handles = [
            Line2D([], [], ls='', marker='^', color='r', mec='k', ms=10, label='obstacle'),
            Line2D([], [], ls='--', color='k', label=f'influence radius r_O = {r_o:g} m'),
            Line2D([], [], ls='', marker='*', color='gold', mec='k', ms=14, label='goal'),
            Line2D([], [], ls='', marker='o', color='r', mec='w', ms=10,
                   label='local minimum (trap)'),
            Line2D([], [], ls='', marker='X', color='r', mec='w', ms=10, label='saddle'),
            Line2D([], [], color='w', lw=1.0, label='streamline of the command'),
        ]
        axes[0].legend(handles=handles, loc='lower left', fontsize=8, facecolor='0.85')
        cbar = fig.colorbar(cs, ax=axes, shrink=0.85,
                            ticks=[t for t in (0, 1, 2, 5, 10, 20, 50, 100, 200) if t <= clip])
        cbar.set_label(f'potential U (m$^2$/s), clipped at {clip:g}')
        fig.suptitle(f'Potential and velocity field, {scene.title} (paper {scene.paper_figs}); '
                     'streamline width grows with speed', fontsize=12)
        path = out_dir / f'field_{scene.name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

        # Potential surfaces (the paper's "force graphs"), over a closer view.
        clip = potential_clip(scene, scene.surface_extent)
        fig = plt.figure(figsize=(17, 6.0))
        for k, method in enumerate(FIELD_METHODS):
            ax = fig.add_subplot(1, 3, k + 1, projection='3d')
            X, Y, U, _, _ = field_grids(scene, method, scene.surface_extent, SURFACE_GRID)
            ax.plot_surface(X, Y, np.minimum(U, clip), cmap='viridis', vmin=0.0, vmax=clip,
                            linewidth=0, rcount=SURFACE_GRID, ccount=SURFACE_GRID,
                            antialiased=False)
            ax.set_zlim(0.0, clip)
            ax.set_title(METHOD_TITLES[method])
            ax.set_xlabel('x (m)')
            ax.set_ylabel('y (m)')
            ax.set_zlabel('U (m$^2$/s)')
            ax.view_init(elev=30, azim=45)  # from behind the goal toward the obstacles
        fig.suptitle(f'Potential U, clipped at {clip:g} m$^2$/s (it is infinite at a point '
                     f'obstacle), {scene.title} (paper {scene.paper_figs})', fontsize=12, y=0.98)
        fig.subplots_adjust(left=0.02, right=0.98, top=0.88, bottom=0.02, wspace=0.05)
        path = out_dir / f'potential_{scene.name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written

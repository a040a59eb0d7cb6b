"""Top views of a world: every obstacle cut truly by the horizontal plane of one altitude.

The cut of each obstacle at altitude ``z_m`` is ``apf_planner.core.rings.influence_ring`` at
surface distance 0 (the same geometry as the planner's influence rings in RViz):

- a cylinder is its circle, a capped one only where ``z_m`` lies within its z range;
- a sphere is the circle of its cross-section at ``z_m`` (none above or below it);
- a box is its rotated rectangle, a prism its polygon, each only within its z range;
- a point obstacle (a radius-0 pole) is drawn as a disc of :data:`POINT_RADIUS_M`.

Influence rings (optional) are the same function at the influence radius. Moving obstacles are
drawn where they are at ``t_s``, with their start outline, track and velocity.

:func:`draw_obstacles` and :func:`draw_flight` draw on a matplotlib axes; :func:`plot_top_view`
writes a whole figure of one flight (what a launcher or a bag plotter needs).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.patches import Polygon
import numpy as np

from apf_experiments.plotting import pyplot
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HZ,
    COL_KIND,
    COL_RADIUS,
    COL_VX,
    COL_VY,
    COL_ZMAX,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_SPHERE,
    ObstacleSet,
)
from apf_planner.core.rings import circle, influence_ring

POINT_RADIUS_M = 0.05
"""Drawn radius of an obstacle whose cut has no area (a radius-0 pole), m."""
LOW_TOP_M = 3.0
"""m: with ``shade_by_top``, obstacles whose top is below this are drawn lighter (a vehicle may
pass over them)."""
MOVER_COLOUR = '#e07b00'
SPHERE_COLOUR = '#5b8fc9'
RING_COLOUR = '0.45'
TRACK_HALF_S = 30.0
"""s: a moving obstacle's track is drawn this long either side of its start."""
ARROW_S = 2.0
"""s: a moving obstacle's velocity arrow is the way it goes in this time."""


def obstacle_top_m(row: np.ndarray) -> float:
    """The highest z of an obstacle row, m (infinite for an unbounded cylinder)."""
    kind = int(row[COL_KIND])
    if kind == KIND_SPHERE:
        return float(row[COL_CZ] + row[COL_RADIUS])
    if kind == KIND_BOX:
        return float(row[COL_CZ] + row[COL_HZ])
    return float(row[COL_ZMAX])


def cut(obstacles: ObstacleSet, index: int, z_m: float) -> np.ndarray:
    """The outline (K, 2) m of obstacle ``index`` in the plane at ``z_m``, not closed; (0, 2) when
    the plane misses it; a disc of ``POINT_RADIUS_M`` for a cut without area."""
    outline = influence_ring(obstacles, index, z_m, 0.0)
    if len(outline) and float(np.ptp(outline, axis=0).max()) <= 1e-9:
        return circle(outline[0], POINT_RADIUS_M)
    return outline


def _face(row: np.ndarray, moving: bool, shade_by_top: bool) -> str:
    if moving:
        return MOVER_COLOUR
    if not shade_by_top:
        return 'k'
    if int(row[COL_KIND]) == KIND_SPHERE:
        return SPHERE_COLOUR
    return '0.3' if obstacle_top_m(row) >= LOW_TOP_M else '0.65'


def draw_obstacles(ax: Axes, obstacles: ObstacleSet, z_m: float, *, t_s: float = 0.0,
                   influence_m: float | None = None, shade_by_top: bool = False,
                   mark_centres: bool = False, label: bool = True) -> list[Polygon | None]:
    """Draw ``obstacles`` cut at ``z_m`` where they are at ``t_s``; returns the patch of each
    obstacle (None where the plane misses it).

    ``influence_m``: also a dashed ring at that surface distance (the influence radius r_O).
    ``shade_by_top``: dark for obstacles reaching above ``LOW_TOP_M``, light below, spheres blue
    (else all black). ``mark_centres``: a triangle at the centre of every cylinder and sphere (the
    paper's obstacle marker). Moving obstacles are orange, with their outline at t = 0 (dashed),
    their track (dotted) and their velocity (an arrow). ``label``: legend entries.
    """
    now = obstacles.moved(float(t_s)) if t_s else obstacles
    patches: list[Polygon | None] = []
    ring_labelled = obstacle_labelled = False
    for i, row in enumerate(obstacles.rows):
        velocity = row[COL_VX:COL_VY + 1]
        moving = bool(np.any(velocity != 0.0))
        if influence_m is not None:
            ring = influence_ring(now, i, z_m, influence_m)
            if len(ring):
                text = f'influence radius r_O = {influence_m:g} m'
                ax.add_patch(Polygon(ring, closed=True, fill=False, ls='--', lw=1.0,
                                     ec=RING_COLOUR, zorder=1,
                                     label=text if label and not ring_labelled else None))
                ring_labelled = True
        outline = cut(now, i, z_m)
        if not len(outline):
            patches.append(None)
            continue
        name = None if not label or obstacle_labelled or mark_centres else 'obstacle'
        patch = Polygon(outline, closed=True, fc=_face(row, moving, shade_by_top), ec='k',
                        lw=0.6, alpha=0.85 if shade_by_top or moving else 1.0, zorder=2,
                        label=name)
        ax.add_patch(patch)
        patches.append(patch)
        if mark_centres and int(row[COL_KIND]) in (KIND_CYLINDER, KIND_SPHERE):
            centre = now.rows[i, COL_CX:COL_CY + 1]
            ax.plot(*centre, 'k^', ms=8, zorder=3,
                    label='obstacle' if label and not obstacle_labelled else None)
        obstacle_labelled = True
        if moving:
            start = cut(obstacles, i, z_m)
            if len(start):
                ax.add_patch(Polygon(start, closed=True, fill=False, ec=MOVER_COLOUR, ls='--',
                                     lw=1.0, zorder=2))
            c0 = row[COL_CX:COL_CY + 1]
            track = np.array([c0 - TRACK_HALF_S * velocity, c0 + TRACK_HALF_S * velocity])
            ax.plot(track[:, 0], track[:, 1], ls=':', color=MOVER_COLOUR, lw=0.8, zorder=1)
            ax.annotate('', xy=tuple(c0 + ARROW_S * velocity), xytext=tuple(c0),
                        arrowprops={'arrowstyle': '->', 'color': MOVER_COLOUR, 'lw': 1.5},
                        zorder=3)
    return patches


def draw_rings(ax: Axes, rings: Sequence[np.ndarray], label: str | None) -> None:
    """Closed dashed outlines (each (K, 2) m, not closed), e.g. the rings a planner reported."""
    labelled = False
    for ring in rings:
        if len(ring):
            closed = np.vstack([ring, ring[:1]])
            ax.plot(closed[:, 0], closed[:, 1], '--', color='0.6', lw=1,
                    label=label if not labelled else None)
            labelled = True


@dataclass(frozen=True)
class FlightStyle:
    """How :func:`draw_flight` draws one flight."""

    colour: str = 'tab:blue'
    start_colour: str = 'tab:green'
    goal_colour: str = 'tab:red'
    path_label: str = 'flown path'


def draw_flight(ax: Axes, path_xy: np.ndarray, start_xy: Sequence[float] | None,
                goals_xy: Sequence[Sequence[float]], style: FlightStyle = FlightStyle()) -> None:
    """A flown path (K, 2) m, its start (a dot) and its goals (stars)."""
    if len(path_xy):
        ax.plot(path_xy[:, 0], path_xy[:, 1], '-', color=style.colour, lw=1.5,
                label=style.path_label)
    if start_xy is not None:
        ax.plot(start_xy[0], start_xy[1], 'o', color=style.start_colour, ms=8, label='start')
    for k, g in enumerate(goals_xy):
        ax.plot(g[0], g[1], '*', color=style.goal_colour, ms=14,
                label='goal' if k == 0 else None)


def finish_axes(ax: Axes, title: str) -> None:
    """Equal aspect, east/north labels, a light grid, ``title``."""
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)


def plot_top_view(path: Path, obstacles: ObstacleSet, z_m: float, *, path_xy: np.ndarray,
                  start_xy: Sequence[float] | None, goals_xy: Sequence[Sequence[float]],
                  title: str, influence_m: float | None = None,
                  rings: Sequence[np.ndarray] | None = None, ring_label: str | None = None,
                  figsize_in: tuple[float, float] = (7.0, 7.0), dpi: int = 110) -> None:
    """One flight's top view as a PNG: obstacles cut at ``z_m``, their influence rings (computed
    at ``influence_m``, or the given ``rings``), the path, its start and goals."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize_in)
    if rings is not None:
        draw_rings(ax, rings, ring_label)
        influence_m = None
    draw_obstacles(ax, obstacles, z_m, influence_m=influence_m)
    draw_flight(ax, path_xy, start_xy, goals_xy)
    finish_axes(ax, title)
    ax.legend(loc='best', fontsize='small')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)

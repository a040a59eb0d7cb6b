"""Why a flight did what it did, computed from the geometry and the field.

- :func:`explain`: why a paper row's outcome differs from the paper's "reach goal" column;
- :func:`stationary_points`: the zeros of a scene's velocity field other than the goal, each a
  local minimum (a trap) or a saddle;
- :func:`closest_approach`, :func:`diagnose` and :func:`escape_from`: where a recorded flight came
  closest to an obstacle, how it ended, and what the robust method's escape planner finds from
  where it came to rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from apf_experiments.runs.record import RunRecord
from apf_experiments.runs.scores import off_plane_distance
from apf_experiments.runs.suites import Row
from apf_experiments.sim.runner import FlightResult
from apf_msgs_py.core.obstacles import (
    COL_KIND,
    COL_VCOUNT,
    COL_VSTART,
    COL_VX,
    COL_VZ,
    KIND_NAMES,
    KIND_PRISM,
    ObstacleSet,
    cylinder,
    min_clearance,
    obstacle_distance,
    surface_distances,
)
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.fields import Method, evaluate_command, velocity
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import MAX_PATH, R_SIZE, plan_escape, robust_reset

SYMMETRY_TOLERANCE_M = 1e-3
"""A flight that ends this close to the start-goal line never left it."""
SADDLE_PROBE_M = 0.01
"""Offset across the start-goal line at which a stationary point is probed (saddle or minimum)."""
NEWTON_STEP_M = 1e-6
"""Finite-difference step of the Jacobian used to refine stationary points, m."""
APPROACH_WINDOW_S = 1.0
"""s: how far back from the closest approach its approach speed is looked for."""
RESTING_M_S = 0.05
"""m/s: an approach slower than this is not worth a speed in a diagnosis."""


def xy_text(p: Sequence[float] | np.ndarray) -> str:
    """``(x, y)`` in m with three significant digits."""
    return f'({p[0]:.3g}, {p[1]:.3g})'


def xyz_text(p: Sequence[float] | np.ndarray) -> str:
    """``(x, y, z)`` in m with two decimals."""
    return f'({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})'


# --- a paper row against the paper -----------------------------------------------------------

def segment_clearance(row: Row, samples: int = 2001) -> float:
    """Smallest obstacle-surface distance (m) along the straight start-goal segment."""
    obs = row.scenario.obstacles
    s = np.linspace(0.0, 1.0, samples)[:, None]
    points = row.test.start[None, :] * (1.0 - s) + row.test.goal[None, :] * s
    return float(min(min_clearance(obs.rows, obs.vertices, p) for p in points))


def off_line_distance(row: Row, q: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance (m) of ``q`` from the start-goal line and the unit normal to the line pointing
    to ``q`` in the horizontal plane (an arbitrary normal when ``q`` is on the line)."""
    a, b = row.test.start, row.test.goal
    u = (b - a) / np.linalg.norm(b - a)
    rel = q - a
    off = rel - np.dot(rel, u) * u
    dist = float(np.linalg.norm(off))
    normal = np.array([-u[1], u[0], 0.0])
    norm = np.linalg.norm(normal)
    normal = normal / norm if norm > 0.0 else np.array([1.0, 0.0, 0.0])
    return dist, normal


def is_saddle(row: Row, point: np.ndarray, normal: np.ndarray) -> bool:
    """Whether a step of ``SADDLE_PROBE_M`` from ``point`` along ``normal`` (across the
    start-goal line) is pushed further off the line (a saddle) rather than pulled back (a
    true local minimum)."""
    v_plus = evaluate_command(row.method, ApfParams(), point + SADDLE_PROBE_M * normal,
                              row.test.goal, row.scenario.obstacles)
    return float(np.dot(v_plus, normal)) > 0.0


def explain(row: Row, run: RunRecord, final: np.ndarray | None,
            other: RunRecord | None) -> str:
    """A reason, computed from the geometry and the field, why ``run`` differs from the paper.

    ``other`` is the same row flown by the other model, if it was flown.
    """
    r_o = ApfParams().influence_radius_m
    if run.reached and row.test.paper_reached is False:
        clearance = segment_clearance(row)
        if clearance > r_o:
            return (f'cannot fail with the printed geometry: the straight path from '
                    f'{xy_text(row.test.start)} to {xy_text(row.test.goal)} stays '
                    f'{clearance:.2f} m from the nearest obstacle, more than r_O = {r_o:g} m, so '
                    f'no repulsion ever acts and the attraction alone brings the vehicle '
                    f'straight to the goal (docs/design.md §6; the text names the second test as '
                    f'the failure).')
        return 'reached although the paper says not: not explained by the geometry alone.'
    if not run.reached and row.test.paper_reached and final is not None:
        off, normal = off_line_distance(row, final)
        if off < SYMMETRY_TOLERANCE_M:
            probe_cm = f'{100.0 * SADDLE_PROBE_M:g} cm'
            kind = (f'a saddle: a step of {probe_cm} across the line is pushed further off it'
                    if is_saddle(row, final, normal) else 'a true local minimum: a step across '
                    'the line is pulled back')
            escape = ''
            if other is not None and other.reached and other.time_to_goal_s is not None:
                escape = (f' The 6-DOF model leaves it by drifting off the line and '
                          f'reaches the goal at {other.time_to_goal_s:.1f} s.')
            return (f'the start lies on a symmetry line of the scene (start, goal and the '
                    f'obstacles that act on the line are aligned): the field has no component '
                    f'across the line, so the point model slides along it and stops at '
                    f'{xy_text(final)}, {run.final_distance_m:.2f} m short of the goal, never '
                    f'leaving it (off-line distance {off:.1e} m). That point is {kind}.{escape}')
        return (f'not reached (ends at {xy_text(final)}, {off:.2f} m off the start-goal line): '
                f'not explained by symmetry.')
    return 'not explained.'


# --- stationary points of a scene's field ----------------------------------------------------

@dataclass(frozen=True)
class FieldScene:
    """A scene of point obstacles for the potential and velocity-field figures."""

    name: str
    title: str
    obstacles_xy: tuple[tuple[float, float], ...]
    goal_xy: tuple[float, float]
    extent: tuple[float, float, float, float]
    """x0, x1, y0, y1 of the velocity-field view, m."""
    surface_extent: tuple[float, float, float, float]
    """x0, x1, y0, y1 of the potential-surface view, m."""
    paper_figs: str


FIELD_SCENES = (
    FieldScene('local_minimum', 'local-minimum scene (Tables IV, VI): obstacles (-0.8, 0.8), '
               '(0.8, -0.8), goal (4, 4)', ((-0.8, 0.8), (0.8, -0.8)), (4.0, 4.0),
               (-6.0, 8.0, -6.0, 8.0), (-4.0, 6.0, -4.0, 6.0), 'Figs 6 and 7'),
    FieldScene('gnron', 'GNRON scene (Tables III, V): obstacle (0, 0), goal (2, 2)',
               ((0.0, 0.0),), (2.0, 2.0), (-5.0, 7.0, -5.0, 7.0), (-3.0, 5.0, -3.0, 5.0),
               'Figs 9, 10 and 12'),
)
FIELD_ALTITUDE_M = 2.0
"""Altitude of the field scenes' plane, m."""


def field_context(scene: FieldScene, method: str) -> tuple[int, np.ndarray, np.ndarray,
                                                           ObstacleSet]:
    """``(method code, packed ApfParams, goal (3,), obstacles)`` of ``scene``."""
    obs = ObstacleSet.of([cylinder(c, 0.0) for c in scene.obstacles_xy])
    goal = np.array([*scene.goal_xy, FIELD_ALTITUDE_M])
    return int(Method.parse(method)), ApfParams().as_array(), goal, obs


def stationary_points(scene: FieldScene, method: str, X: np.ndarray, Y: np.ndarray,
                      VX: np.ndarray, VY: np.ndarray) -> list[tuple[float, float, str]]:
    """Zeros of the velocity field other than the goal: ``(x, y, 'minimum' | 'saddle')``.

    ``X, Y, VX, VY`` is the field sampled on a grid (``field_figures.field_grids``). Grid minima
    of the speed seed a Newton iteration on ``velocity(p) = 0``; the eigenvalues of the velocity
    Jacobian (= minus the Hessian of U) say whether the point traps (both negative: a minimum of
    U) or lets a vehicle off it on one side (opposite signs: a saddle).
    """
    m, prm, goal, obs = field_context(scene, method)

    def v2(q: np.ndarray) -> np.ndarray:
        out: np.ndarray = velocity(m, prm, np.array([q[0], q[1], FIELD_ALTITUDE_M]), goal,
                                   obs.rows, obs.vertices)[:2]
        return out

    def jac(q: np.ndarray) -> np.ndarray:
        h = NEWTON_STEP_M
        return np.column_stack([(v2(q + h * e) - v2(q - h * e)) / (2 * h) for e in np.eye(2)])

    speed = np.hypot(VX, VY)
    core = speed[1:-1, 1:-1]
    is_min = core < 0.2
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                is_min &= core <= speed[1 + di:speed.shape[0] - 1 + di,
                                        1 + dj:speed.shape[1] - 1 + dj]
    found: list[tuple[float, float, str]] = []
    for i, j in zip(*np.nonzero(is_min), strict=True):
        q = np.array([X[i + 1, j + 1], Y[i + 1, j + 1]])
        for _ in range(30):
            try:
                q = q - np.linalg.solve(jac(q), v2(q))
            except np.linalg.LinAlgError:
                break
        if not np.all(np.isfinite(q)) or np.linalg.norm(v2(q)) > 1e-8:
            continue
        if math.dist(q, scene.goal_xy) < 1e-3 or \
                any(math.dist(q, o) < 0.05 for o in scene.obstacles_xy):
            continue
        if any(math.dist(q, f[:2]) < 1e-3 for f in found):
            continue
        eig = np.linalg.eigvals(jac(q)).real
        if np.all(eig < 0.0):
            found.append((float(q[0]), float(q[1]), 'minimum'))
        elif eig.min() < 0.0 < eig.max():
            found.append((float(q[0]), float(q[1]), 'saddle'))
    return found


# --- a recorded flight -----------------------------------------------------------------------

@dataclass(frozen=True)
class Approach:
    """Where a recorded flight came closest to an obstacle."""

    t_s: float
    position: np.ndarray
    clearance_m: float
    obstacle: int
    moving: bool
    speed_m_s: float
    """Vehicle speed there, m/s."""
    closing_m_s: float
    """Fastest the vehicle and that obstacle closed on each other in the ``APPROACH_WINDOW_S``
    before, m/s (the speed it came in at)."""


def closest_approach(obstacles: ObstacleSet, traj: np.ndarray) -> Approach | None:
    """The sample of ``traj`` (K, 7) closest to any obstacle surface (obstacles moved to each
    sample's time); None without samples or obstacles."""
    if len(traj) == 0 or len(obstacles) == 0:
        return None
    best: tuple[float, int, int] | None = None
    for k, sample in enumerate(traj):
        moved = obstacles.moved(float(sample[0]))
        dist, _ = surface_distances(moved.rows, moved.vertices, sample[1:4].copy())
        i = int(np.argmin(dist))
        if best is None or dist[i] < best[0]:
            best = (float(dist[i]), k, i)
    assert best is not None
    clearance_m, k, i = best
    obstacle_velocity = obstacles.rows[i, COL_VX:COL_VZ + 1]
    closing = 0.0
    for j in range(k, -1, -1):
        if traj[k, 0] - traj[j, 0] > APPROACH_WINDOW_S:
            break
        moved = obstacles.moved(float(traj[j, 0]))
        _, nx, ny, nz = obstacle_distance(moved.rows, moved.vertices, i, *traj[j, 1:4])
        closing = max(closing, -float(np.dot(traj[j, 4:7] - obstacle_velocity, (nx, ny, nz))))
    return Approach(t_s=float(traj[k, 0]), position=traj[k, 1:4].copy(), clearance_m=clearance_m,
                    obstacle=i, moving=bool(np.any(obstacle_velocity != 0.0)),
                    speed_m_s=float(np.linalg.norm(traj[k, 4:7])), closing_m_s=closing)


def obstacle_words(obstacles: ObstacleSet, i: int) -> str:
    """``'box 3'``, ``'non-convex prism 0'``, ``'moving sphere 2'``..."""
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


def escape_from(row: Row, result: FlightResult) -> tuple[str, str]:
    """What the robust method's escape planner finds from where a flight ended: its own search
    (``apf_planner.core.robust.plan_escape``, for this flight's start and goal) from the end
    point, the obstacles where they are at the end. Returns ``(kind, sentence)``."""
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


def diagnose(row: Row, result: FlightResult) -> Diagnosis:
    """An account of a recorded flight: how it ended, where it came closest, and for a flight
    that came to rest what the escape grid finds from there."""
    radius = QuadrotorParams().vehicle_radius_m
    obstacles = row.scenario.obstacles
    approach = closest_approach(obstacles, result.trajectory)
    parts = []
    escape = None
    if result.reached:
        parts.append(f'reached the goal at {result.time_to_goal_s:.1f} s')
    else:
        final = result.final_position
        off = off_plane_distance(row.test.start, row.test.goal, final)
        parts.append(f'{result.outcome.value.lower()}: ended {result.final_distance_m:.2f} m '
                     f'from the goal at {xyz_text(final)}, {off:.2f} m off the start-goal '
                     'plane')
    hit = None
    if approach is not None:
        words = obstacle_words(obstacles, approach.obstacle)
        if approach.clearance_m < radius:
            hit = ' '.join(words.split()[:-1])
        speed = (f', came in at up to {approach.closing_m_s:.2f} m/s'
                 if approach.closing_m_s > RESTING_M_S else '')
        parts.append(f'{"hit" if hit else "closest to"} {words} at t = {approach.t_s:.1f} s '
                     f'(clearance {approach.clearance_m:.2f} m{speed})')
    parts.append(f'{result.escape_plans} escape plan(s)')
    if not result.reached and result.outcome is not Outcome.COLLIDED:
        escape, sentence = escape_from(row, result)
        parts.append(sentence)
    return Diagnosis('; '.join(parts), hit, escape)

"""The robust method: escape cases pinned, the safety filter's limits, moving obstacles, the
escape grid, and the node-side velocity estimate of moving markers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_experiments.sim.runner import FlightSetup, Model, fly
from apf_msgs_py.core.obstacles import (
    ObstacleSet,
    box,
    cylinder,
    displacement,
    min_clearance,
    prism,
    sphere,
    with_velocity,
)
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.fields import Method
from apf_planner.core.grid import clearance_grid, fit_resolution, grid_path
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import MODE_PATH, R_MODE, RobustPlanner, safety_filter
from quad_sim.core.scenario import builtin_scenario

PRM = ApfParams()
SAFE_M = QuadrotorParams().vehicle_radius_m + 0.1  # the bound: radius + 0.1 m
U_WALL = ObstacleSet.of([
    box((3.0, 0.0, 2.0), (0.4, 4.4, 4.0)),
    box((1.6, 2.0, 2.0), (2.4, 0.4, 4.0)),
    box((1.6, -2.0, 2.0), (2.4, 0.4, 4.0)),
])


def _fly(start, goal, obstacles, method, model=Model.SIX_DOF, apf=PRM, record=0.0):  # noqa: ANN001, ANN202
    return fly(start, goal, obstacles,
               FlightSetup(method=method, model=model, apf=apf, record_every_s=record))


# --- escape cases: each fails without the escape and is pinned here ------------------------


def test_symmetric_start_saddle_is_escaped_on_the_point_model() -> None:
    # Table VIII test 2: start, both obstacles and the goal lie on one line; the point model
    # stops on the saddle with New APF and stays there.
    scene = builtin_scenario('table_viii')
    test = scene.tests[1]
    assert test.start[0] == -test.start[1]
    plain = _fly(test.start, test.goal, scene.obstacles, Method.NEW, Model.POINT)
    assert plain.outcome is Outcome.STUCK
    robust = _fly(test.start, test.goal, scene.obstacles, Method.ROBUST, Model.POINT)
    assert robust.outcome is Outcome.REACHED
    assert robust.escape_plans >= 1
    assert robust.min_clearance_m >= SAFE_M


def test_gap_trap_at_high_gain_is_escaped() -> None:
    # Above k_r ~0.6 the gap of Table VI becomes a true minimum (docs/design.md §4): the 6-DOF
    # vehicle does not drift out of it.
    apf = ApfParams(new_repulsive_gain_m2_s=0.8)
    scene = builtin_scenario('table_vi')
    test = scene.tests[3]
    plain = _fly(test.start, test.goal, scene.obstacles, Method.NEW, apf=apf)
    assert plain.outcome is Outcome.STUCK
    robust = _fly(test.start, test.goal, scene.obstacles, Method.ROBUST, apf=apf)
    assert robust.outcome is Outcome.REACHED
    assert robust.escape_plans >= 1
    assert robust.min_clearance_m >= SAFE_M


@pytest.mark.parametrize('model', [Model.SIX_DOF, Model.POINT])
def test_u_shaped_wall_is_escaped(model: Model) -> None:
    start, goal = (-4.0, 0.3, 2.0), (8.0, 0.0, 2.0)
    plain = _fly(start, goal, U_WALL, Method.NEW, model)
    assert not plain.reached
    robust = _fly(start, goal, U_WALL, Method.ROBUST, model, record=0.1)
    assert robust.outcome is Outcome.REACHED
    assert robust.escape_plans >= 1
    assert robust.min_clearance_m >= SAFE_M
    # It went around the wall, not through it.
    assert np.max(np.abs(robust.trajectory[:, 2])) > 2.2


def test_robust_is_deterministic() -> None:
    a = _fly((-4.0, 0.3, 2.0), (8.0, 0.0, 2.0), U_WALL, Method.ROBUST, record=0.02)
    b = _fly((-4.0, 0.3, 2.0), (8.0, 0.0, 2.0), U_WALL, Method.ROBUST, record=0.02)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_goal_near_an_obstacle_stays_reachable() -> None:
    # The goal lies 0.6 m from a surface, inside the 0.68 m safety radius: the filter keeps a
    # margin just under the goal's own clearance for that obstacle.
    obstacles = ObstacleSet.of([cylinder((0.0, 0.0), 0.5)])
    goal = (1.1, 0.0, 2.0)
    result = _fly((-6.0, 1.0, 2.0), goal, obstacles, Method.ROBUST)
    assert result.outcome is Outcome.REACHED
    assert result.min_clearance_m >= 0.6 - 0.05


def test_paper_collision_rows_keep_the_safety_radius() -> None:
    # Tables VII-VIII test 2: New APF's 6-DOF vehicle passes 0.16-0.22 m from an obstacle.
    for name in ('table_vii', 'table_viii'):
        scene = builtin_scenario(name)
        test = scene.tests[1]
        plain = _fly(test.start, test.goal, scene.obstacles, Method.NEW)
        assert plain.min_clearance_m < QuadrotorParams().vehicle_radius_m
        robust = _fly(test.start, test.goal, scene.obstacles, Method.ROBUST)
        assert robust.outcome is Outcome.REACHED
        assert robust.min_clearance_m >= SAFE_M


def test_crossing_obstacle_is_avoided() -> None:
    crossing = ObstacleSet.of([cylinder((5.0, -2.0), 0.5, 0.0, 4.0, velocity=(0.0, 0.8, 0.0))])
    plain = _fly((0.0, 0.0, 2.0), (10.0, 0.0, 2.0), crossing, Method.NEW)
    assert plain.collided
    robust = _fly((0.0, 0.0, 2.0), (10.0, 0.0, 2.0), crossing, Method.ROBUST)
    assert robust.outcome is Outcome.REACHED
    assert robust.min_clearance_m >= SAFE_M


# --- safety filter -------------------------------------------------------------------------


def _closing_limit(h: float, apf: ApfParams = PRM) -> float:
    a, tau = apf.robust_brake_accel_m_s2, apf.robust_response_s
    return a * (math.sqrt(tau * tau + 2.0 * h / a) - tau)


def _filtered(p, v, obstacles, goal=(50.0, 50.0, 2.0)):  # noqa: ANN001, ANN202
    out = np.array(v, dtype=np.float64)
    safety_filter(PRM.as_array(), np.array(p, dtype=np.float64), np.array(goal, dtype=np.float64),
                  out, obstacles.rows, obstacles.vertices)
    return out


@pytest.mark.parametrize('distance_m', [0.9, 1.2, 2.0])
def test_filter_limits_closing_speed_and_keeps_the_tangent(distance_m: float) -> None:
    obstacles = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 0.5)])
    p = (0.5 + distance_m, 0.0, 2.0)  # outward normal +x
    out = _filtered(p, (-2.0, 0.5, 0.0), obstacles)
    limit = _closing_limit(distance_m - PRM.robust_safety_radius_m)
    assert -out[0] == pytest.approx(min(2.0, limit), abs=1e-9)
    assert out[1] == pytest.approx(0.5)


def test_filter_inside_the_margin_moves_away() -> None:
    obstacles = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 0.5)])
    depth = 0.2
    p = (0.5 + PRM.robust_safety_radius_m - depth, 0.0, 2.0)
    out = _filtered(p, (0.0, 0.0, 0.0), obstacles)
    assert out[0] == pytest.approx(depth / PRM.robust_response_s)


def test_filter_accounts_for_obstacle_velocity() -> None:
    # An obstacle coming at the vehicle at 1 m/s: standing still is not enough.
    static = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 0.5)])
    coming = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 0.5, velocity=(1.0, 0.0, 0.0))])
    p = (2.0, 0.0, 2.0)
    limit = _closing_limit(1.5 - PRM.robust_safety_radius_m)
    assert _filtered(p, (0.0, 0.0, 0.0), static)[0] == pytest.approx(0.0)
    assert _filtered(p, (0.0, 0.0, 0.0), coming)[0] == pytest.approx(1.0 - limit)


def test_filter_limits_every_wall_of_a_concave_prism() -> None:
    # Inside a U open toward -x, nearer to a side wall (y = +1) than to the bottom (x = 3):
    # the closest point alone would leave the approach to the bottom unlimited.
    u = ObstacleSet.of([prism([(0, 1), (3, 1), (3, -1.6), (0, -1.6), (0, -2), (3.4, -2),
                               (3.4, 1.4), (0, 1.4)], 0.0, 4.0)])
    p = (1.9, 0.2, 2.0)
    out = _filtered(p, (2.0, 0.0, 0.0), u)
    assert out[0] <= _closing_limit(3.0 - 1.9 - PRM.robust_safety_radius_m) + 1e-9
    assert out[0] > 0.0


def test_filter_never_speeds_up_toward_obstacles() -> None:
    rng = np.random.default_rng(7)
    obstacles = ObstacleSet.of([
        sphere((0.0, 0.0, 2.0), 0.5), box((2.0, 1.0, 2.0), (1.0, 0.5, 3.0), 0.4),
        cylinder((-1.5, 1.5), 0.3), prism([(3, -2), (4, -2), (4, -1)], 0.0, 4.0),
    ])
    for _ in range(300):
        p = rng.uniform((-3.0, -3.0, 0.5), (5.0, 3.0, 3.5))
        if min_clearance(obstacles.rows, obstacles.vertices, p) < PRM.robust_safety_radius_m:
            continue
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, 2.0) / np.linalg.norm(v)
        out = _filtered(p, v, obstacles)
        assert np.linalg.norm(out) <= np.linalg.norm(v) + 1e-9
        for i in range(len(obstacles)):
            from apf_msgs_py.core.obstacles import obstacle_distance
            d, nx, ny, nz = obstacle_distance(obstacles.rows, obstacles.vertices, i, *p)
            closing = -(nx * out[0] + ny * out[1] + nz * out[2])
            assert closing <= max(_closing_limit(d - PRM.robust_safety_radius_m), 0.0) + 1e-6


# --- escape grid ---------------------------------------------------------------------------


def _grid(obstacles: ObstacleSet, lo, hi, res=0.25):  # noqa: ANN001, ANN202
    lo = np.array(lo, dtype=np.float64)
    res, shape = fit_resolution(lo, np.array(hi, dtype=np.float64), res, 2_000_000)
    return lo, res, shape


def test_grid_clearance_matches_exact_distance() -> None:
    obstacles = ObstacleSet.of([sphere((1.0, 1.0, 1.0), 0.4), box((-1.0, 0.0, 1.0), (1, 1, 1))])
    lo, res, shape = _grid(obstacles, (-2, -1.5, 0), (2, 2, 2), 0.5)
    grid = clearance_grid(obstacles.rows, obstacles.vertices, lo, res, shape, 1.0)
    for idx in np.ndindex(*grid.shape):
        centre = lo + (np.array(idx) + 0.5) * res
        exact = min_clearance(obstacles.rows, obstacles.vertices, centre)
        assert grid[idx] == pytest.approx(min(exact, 1.0))


def test_grid_path_goes_around_a_wall_with_clearance() -> None:
    wall = ObstacleSet.of([box((0.0, 0.0, 2.0), (0.4, 6.0, 4.0))])
    start, goal = np.array([-3.0, 0.0, 2.0]), np.array([3.0, 0.0, 2.0])
    lo, res, shape = _grid(wall, (-6, -7, 0.3), (6, 7, 3.5))
    path = grid_path(wall.rows, wall.vertices, start, goal, lo, res, shape, 0.68, 1.4, 2.0)
    assert len(path) >= 3
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    samples = np.concatenate([np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:],
                                                                    strict=True)])
    clear = [min_clearance(wall.rows, wall.vertices, q) for q in samples]
    assert min(clear) >= 0.68 - res  # grid steps between kept cell centres
    assert max(abs(path[:, 1])) > 3.0  # around an end of the wall, not through it


def test_grid_path_is_empty_when_the_goal_is_enclosed() -> None:
    cage = ObstacleSet.of([
        box((4.0, 0.0, 2.0), (0.3, 3.0, 3.0)), box((6.0, 0.0, 2.0), (0.3, 3.0, 3.0)),
        box((5.0, 1.5, 2.0), (2.3, 0.3, 3.0)), box((5.0, -1.5, 2.0), (2.3, 0.3, 3.0)),
        box((5.0, 0.0, 3.5), (2.3, 3.3, 0.3)), box((5.0, 0.0, 0.5), (2.3, 3.3, 0.3)),
    ])
    start, goal = np.array([-3.0, 0.0, 2.0]), np.array([5.0, 0.0, 2.0])
    lo, res, shape = _grid(cage, (-8, -5, 0.0), (10, 5, 4.5))
    path = grid_path(cage.rows, cage.vertices, start, goal, lo, res, shape, 0.68, 1.4, 2.0)
    assert path.shape == (0, 3)


def test_planner_wrapper_reports_mode_and_path() -> None:
    planner = RobustPlanner()
    scene = builtin_scenario('table_viii')
    test = scene.tests[1]
    # On the saddle line the field vanishes: the first command finds the flight stuck.
    saddle = np.array(test.start, dtype=np.float64)
    for t in np.arange(0.0, 40.0, 0.02):
        v = planner.command(PRM, t, saddle, np.array(test.goal), scene.obstacles)
        saddle = saddle + v * 0.02
        if planner.state[R_MODE] == MODE_PATH:
            break
    assert planner.mode == 'path'
    assert planner.escape_plans == 1
    path = planner.escape_path
    np.testing.assert_array_equal(path[-1], test.goal)
    planner.reset()
    assert planner.mode == 'field' and planner.escape_plans == 0


# --- velocity estimate of moving markers ---------------------------------------------------


def test_displacement_of_translated_shapes() -> None:
    a = prism([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], 0.0, 3.0)
    b = prism([(0.5, 0), (2.5, 0), (2.5, 1), (1.5, 1), (1.5, 2), (0.5, 2)], 0.2, 3.2)
    np.testing.assert_allclose(displacement(a, b), (0.5, 0.0, 0.2))
    assert displacement(a, prism([(0, 0), (3, 0), (0, 3)], 0.0, 3.0)) is None
    assert displacement(sphere((0, 0, 0), 1.0), sphere((1, 0, 0), 1.1)) is None
    assert displacement(cylinder((0, 0), 1.0), cylinder((0, 1), 1.0)).tolist() == [0, 1, 0]
    moving = with_velocity(box((0, 0, 0), (1, 1, 1)), (1.0, 2.0, 3.0))
    assert moving.row[13:16].tolist() == [1.0, 2.0, 3.0]

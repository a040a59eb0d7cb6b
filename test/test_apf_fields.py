"""APF fields: velocity = -grad U for every method and shape, the paper's GNRON facts, limits."""

from dataclasses import fields, replace
import math

import numpy as np
import pytest

from apf_msgs_py.core.obstacles import (
    ObstacleSet,
    ObstacleSpec,
    box,
    cylinder,
    prism,
    sphere,
    surface_distances,
)
from apf_planner.core import params as params_module
from apf_planner.core.fields import (
    Method,
    command,
    evaluate_command,
    evaluate_potential,
    evaluate_velocity,
    evaluate_velocity_terms,
    potential,
    validate_goal,
    velocity,
    velocity_terms,
)
from apf_planner.core.params import PARAM_COUNT, ApfParams

SEED = 7
PARAMS = ApfParams()
PRM = PARAMS.as_array()
R_O = PARAMS.influence_radius_m
GOAL = np.array([6.0, 5.0, 1.5])
FD_STEP_M = 1e-5
FD_RTOL = 1e-5
SURFACE_MARGIN_M = 0.3
SHELL_MARGIN_M = 0.05
SMOOTH_PROBE_M = 1e-4
SMOOTH_NORMAL_TOL = 1e-2
POINTS_PER_CASE = 12
SAMPLE_HALF_WIDTH_M = 5.0
ALL_METHODS = list(Method)
BOX_YAW_RAD = np.deg2rad(25.0)
U_SHAPE_XY = [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (2.0, 3.0), (2.0, 1.0), (1.0, 1.0), (1.0, 3.0),
              (0.0, 3.0)]
PENTAGON_XY = [(0.0, 0.0), (2.0, -0.5), (3.0, 1.0), (1.5, 2.5), (-0.5, 1.5)]
MIXED_SCENE = [
    cylinder((0.0, 0.0), 0.0),
    cylinder((3.0, 2.5), 0.5, z_min_m=0.0, z_max_m=3.0),
    sphere((2.0, -2.0, 1.0), 0.7),
    box((-2.0, 2.0, 1.0), (1.0, 2.0, 2.0), yaw_rad=BOX_YAW_RAD),
]

SHAPES: dict[str, ObstacleSpec] = {
    "point": cylinder((0.5, -0.5), 0.0),
    "cylinder_unbounded": cylinder((0.5, -0.5), 0.8),
    "cylinder_capped": cylinder((0.5, -0.5), 0.8, z_min_m=-1.0, z_max_m=1.5),
    "sphere": sphere((0.2, 0.3, 0.4), 1.1),
    "box_yaw": box((0.3, -0.2, 0.1), (2.0, 1.0, 1.5), yaw_rad=BOX_YAW_RAD),
    "prism_convex": prism(PENTAGON_XY, -1.0, 1.0),
    "prism_nonconvex": prism(U_SHAPE_XY, -0.5, 2.0),
}


def _smooth_at(obstacles: ObstacleSet, p: np.ndarray) -> bool:
    """Whether the distance field is smooth around p (no ridge of a non-convex shape nearby)."""
    _, n0 = surface_distances(obstacles.rows, obstacles.vertices, p)
    for k in range(3):
        for sign in (-1.0, 1.0):
            q = p.copy()
            q[k] += sign * SMOOTH_PROBE_M
            _, n = surface_distances(obstacles.rows, obstacles.vertices, q)
            if np.max(np.abs(n - n0)) > SMOOTH_NORMAL_TOL:
                return False
    return True


def _sample_in_influence(
    obstacles: ObstacleSet, rng: np.random.Generator, count: int
) -> list[np.ndarray]:
    """Points inside some obstacle's influence, away from every surface and r_O shell."""
    points: list[np.ndarray] = []
    centre = obstacles.rows[:, 1:4].mean(axis=0)
    for _ in range(100 * count):
        p = centre + rng.uniform(-SAMPLE_HALF_WIDTH_M, SAMPLE_HALF_WIDTH_M, 3)
        dist, _ = surface_distances(obstacles.rows, obstacles.vertices, p)
        if np.any(dist < SURFACE_MARGIN_M) or np.any(np.abs(dist - R_O) < SHELL_MARGIN_M):
            continue
        if not np.any(dist < R_O) or not _smooth_at(obstacles, p):
            continue
        points.append(p)
        if len(points) == count:
            return points
    raise AssertionError("could not sample enough points")


def _fd_gradient(method: Method, obstacles: ObstacleSet, p: np.ndarray) -> np.ndarray:
    grad = np.empty(3)
    for k in range(3):
        step = np.zeros(3)
        step[k] = FD_STEP_M
        u_plus = potential(int(method), PRM, p + step, GOAL, obstacles.rows, obstacles.vertices)
        u_minus = potential(int(method), PRM, p - step, GOAL, obstacles.rows, obstacles.vertices)
        grad[k] = (u_plus - u_minus) / (2.0 * FD_STEP_M)
    return grad


# --------------------------------------------------------------------------------------------
# Gradient consistency
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_velocity_is_minus_the_potential_gradient(method: Method, shape: str) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of([SHAPES[shape]])
    for p in _sample_in_influence(obstacles, rng, POINTS_PER_CASE):
        v = velocity(int(method), PRM, p, GOAL, obstacles.rows, obstacles.vertices)
        expected = -_fd_gradient(method, obstacles, p)
        err = np.linalg.norm(v - expected)
        assert err <= FD_RTOL * max(np.linalg.norm(v), 1.0), (p, v, expected)


@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_velocity_is_minus_the_potential_gradient_with_several_obstacles(method: Method) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of(MIXED_SCENE)
    for p in _sample_in_influence(obstacles, rng, POINTS_PER_CASE):
        v = velocity(int(method), PRM, p, GOAL, obstacles.rows, obstacles.vertices)
        expected = -_fd_gradient(method, obstacles, p)
        assert np.linalg.norm(v - expected) <= FD_RTOL * max(np.linalg.norm(v), 1.0)


# --------------------------------------------------------------------------------------------
# Plain oracle of the table in docs/design.md §3
# --------------------------------------------------------------------------------------------


def _reference(
    method: Method, prm: ApfParams, p: np.ndarray, goal: np.ndarray, obstacles: ObstacleSet
) -> tuple[float, np.ndarray]:
    u = 0.5 * prm.attractive_gain_1_s * float(np.dot(p - goal, p - goal))
    v = -prm.attractive_gain_1_s * (p - goal)
    dist, normal = surface_distances(obstacles.rows, obstacles.vertices, p)
    rho_g2 = float(np.dot(p - goal, p - goal))
    for d, n in zip(dist, normal, strict=True):
        if d > prm.influence_radius_m:
            continue
        rho = max(d, prm.min_distance_m)
        b = 1.0 / rho - 1.0 / prm.influence_radius_m
        if method in (Method.NEW, Method.ROBUST):
            k_r = prm.new_repulsive_gain_m2_s
            u += 0.5 * k_r * b**2 * rho_g2
            v = v + k_r * b * rho_g2 / rho**2 * n - k_r * b**2 * (p - goal)
            continue
        k_r, k_v = prm.khatib_repulsive_gain_m4_s, prm.virtual_gain_m3_s
        u += 0.5 * k_r * b**2
        v = v + k_r * b / rho**2 * n
        if method == Method.VIRTUAL:
            u += k_v / rho
            v = v + k_v / rho**2 * n
        elif method == Method.VIRTUAL_PRINTED:
            u -= k_v / rho
            v = v - k_v / rho**2 * n
    return u, v


@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_kernels_match_the_plain_oracle_including_inside_obstacles(method: Method) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of([*MIXED_SCENE, prism(U_SHAPE_XY, 0.0, 2.0)])
    for _ in range(200):
        p = rng.uniform(-4.0, 4.0, 3)
        u_ref, v_ref = _reference(method, PARAMS, p, GOAL, obstacles)
        args = (int(method), PRM, p, GOAL, obstacles.rows, obstacles.vertices)
        assert potential(*args) == pytest.approx(u_ref, rel=1e-12)
        np.testing.assert_allclose(velocity(*args), v_ref, rtol=1e-12, atol=1e-12)
        attractive, repulsive = velocity_terms(*args)
        np.testing.assert_allclose(attractive, -PARAMS.attractive_gain_1_s * (p - GOAL))
        np.testing.assert_allclose(attractive + repulsive, v_ref, rtol=1e-12, atol=1e-12)


def test_robust_behaves_like_new_for_now() -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of(MIXED_SCENE)
    for _ in range(20):
        p = rng.uniform(-4.0, 4.0, 3)
        new = velocity(int(Method.NEW), PRM, p, GOAL, obstacles.rows, obstacles.vertices)
        robust = velocity(int(Method.ROBUST), PRM, p, GOAL, obstacles.rows, obstacles.vertices)
        np.testing.assert_array_equal(new, robust)


# --------------------------------------------------------------------------------------------
# Influence radius, clamp, saturation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_obstacle_terms_vanish_outside_the_influence_radius(method: Method, shape: str) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of([SHAPES[shape]])
    empty = ObstacleSet.empty()
    tested = 0
    while tested < POINTS_PER_CASE:
        p = rng.uniform(-10.0, 10.0, 3)
        if surface_distances(obstacles.rows, obstacles.vertices, p)[0][0] <= R_O:
            continue
        args = (int(method), PRM, p, GOAL)
        _, repulsive = velocity_terms(*args, obstacles.rows, obstacles.vertices)
        np.testing.assert_array_equal(repulsive, np.zeros(3))
        assert potential(*args, obstacles.rows, obstacles.vertices) == potential(
            *args, empty.rows, empty.vertices
        )
        tested += 1


@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_inside_an_obstacle_the_command_is_finite_and_pushes_out(method: Method) -> None:
    obstacles = ObstacleSet.of([sphere((0.0, 0.0, 0.0), 1.0)])
    inside = np.array([0.3, 0.0, 0.0])  # 0.7 m deep, nearest surface point in +x
    goal = np.array([-5.0, 0.0, 0.0])  # behind the obstacle: attraction pulls through it
    _, repulsive = velocity_terms(int(method), PRM, inside, goal, obstacles.rows,
                                  obstacles.vertices)
    assert np.all(np.isfinite(repulsive))
    # Clamped to min_distance_m, the repulsion outweighs even the printed virtual pull and the
    # New APF goal pull.
    assert repulsive[0] > 0.0
    cmd = command(int(method), PRM, inside, goal, obstacles.rows, obstacles.vertices)
    assert np.all(np.isfinite(cmd)) and np.linalg.norm(cmd) <= PARAMS.max_speed_m_s + 1e-12


@pytest.mark.parametrize("method", ALL_METHODS, ids=lambda m: m.name.lower())
def test_saturation_keeps_direction_and_caps_speed(method: Method) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of(MIXED_SCENE)
    saturated = unsaturated = 0
    for _ in range(200):
        p = rng.uniform(-6.0, 6.0, 3)
        goal = rng.uniform(-3.0, 3.0, 3) * rng.choice([0.05, 1.0, 10.0])
        args = (int(method), PRM, p, goal, obstacles.rows, obstacles.vertices)
        v = velocity(*args)
        cmd = command(*args)
        speed = np.linalg.norm(v)
        if speed > PARAMS.max_speed_m_s:
            saturated += 1
            assert np.linalg.norm(cmd) == pytest.approx(PARAMS.max_speed_m_s, rel=1e-12)
            np.testing.assert_allclose(cmd / np.linalg.norm(cmd), v / speed, atol=1e-12)
        else:
            unsaturated += 1
            np.testing.assert_array_equal(cmd, v)
    assert saturated > 0 and unsaturated > 0


# --------------------------------------------------------------------------------------------
# The paper's facts (docs/design.md §4 and §6)
# --------------------------------------------------------------------------------------------

ALTITUDE_M = 1.0
POINT_OBSTACLE = ObstacleSet.of([cylinder((0.0, 0.0), 0.0)])
GNRON_GOALS = {
    "diagonal_2p83m": np.array([2.0, -2.0, ALTITUDE_M]),
    "exactly_2m": np.array([2.0, 0.0, ALTITUDE_M]),
}


@pytest.mark.parametrize("goal_name", sorted(GNRON_GOALS))
def test_new_apf_goal_is_a_zero_stationary_minimum_near_an_obstacle(goal_name: str) -> None:
    goal = GNRON_GOALS[goal_name]
    rows, vertices = POINT_OBSTACLE.rows, POINT_OBSTACLE.vertices
    assert potential(int(Method.NEW), PRM, goal, goal, rows, vertices) == 0.0
    np.testing.assert_allclose(velocity(int(Method.NEW), PRM, goal, goal, rows, vertices),
                               np.zeros(3), atol=1e-15)
    rng = np.random.default_rng(SEED)
    for _ in range(20):
        direction = rng.normal(size=3)
        nearby = goal + 1e-3 * direction / np.linalg.norm(direction)
        assert potential(int(Method.NEW), PRM, nearby, goal, rows, vertices) > 0.0
    # Khatib's repulsion is not goal-weighted: the goal is not an equilibrium (GNRON).
    khatib = velocity(int(Method.KHATIB), PRM, goal, goal, rows, vertices)
    assert np.linalg.norm(khatib) > 0.1
    assert np.dot(khatib, goal - np.array([0.0, 0.0, ALTITUDE_M])) > 0.0  # pushed away


def test_virtual_adds_repulsion_and_the_printed_sign_pulls_toward_the_obstacle() -> None:
    p = np.array([1.5, 0.0, ALTITUDE_M])
    goal = p.copy()  # isolate the obstacle terms
    rows, vertices = POINT_OBSTACLE.rows, POINT_OBSTACLE.vertices
    khatib = velocity(int(Method.KHATIB), PRM, p, goal, rows, vertices)[0]
    virtual = velocity(int(Method.VIRTUAL), PRM, p, goal, rows, vertices)[0]
    printed = velocity(int(Method.VIRTUAL_PRINTED), PRM, p, goal, rows, vertices)[0]
    extra = PARAMS.virtual_gain_m3_s / 1.5**2
    assert virtual == pytest.approx(khatib + extra)
    assert printed == pytest.approx(khatib - extra)


def test_virtual_potential_jumps_at_the_influence_radius() -> None:
    rows, vertices = POINT_OBSTACLE.rows, POINT_OBSTACLE.vertices
    goal = np.array([10.0, 0.0, ALTITUDE_M])
    eps_m = 1e-9
    inside = potential(int(Method.VIRTUAL), PRM, np.array([R_O - eps_m, 0.0, ALTITUDE_M]), goal,
                       rows, vertices)
    outside = potential(int(Method.VIRTUAL), PRM, np.array([R_O + eps_m, 0.0, ALTITUDE_M]), goal,
                        rows, vertices)
    assert inside - outside == pytest.approx(PARAMS.virtual_gain_m3_s / R_O, rel=1e-6)


# --------------------------------------------------------------------------------------------
# Methods, parameters and validating wrappers
# --------------------------------------------------------------------------------------------


def test_method_parse() -> None:
    assert [Method.parse(m.name.lower()) for m in Method] == list(Method)
    assert Method.parse("virtual_printed") is Method.VIRTUAL_PRINTED
    assert [int(m) for m in Method] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="khatib, virtual, virtual_printed, new, robust"):
        Method.parse("gnron")


def test_params_round_trip_and_index_constants() -> None:
    array = PARAMS.as_array()
    assert array.shape == (PARAM_COUNT,) and array.dtype == np.float64
    assert ApfParams.from_array(array) == PARAMS
    constants = {
        "attractive_gain_1_s": "P_KA",
        "influence_radius_m": "P_RO",
        "max_speed_m_s": "P_VMAX",
        "khatib_repulsive_gain_m4_s": "P_KR_KHATIB",
        "virtual_gain_m3_s": "P_KV",
        "new_repulsive_gain_m2_s": "P_KR_NEW",
        "min_distance_m": "P_DMIN",
        "robust_safety_radius_m": "P_SAFE",
        "robust_brake_accel_m_s2": "P_BRAKE",
        "robust_response_s": "P_RESPONSE",
        "robust_stuck_window_s": "P_STUCK_WINDOW",
        "robust_stuck_progress_m": "P_STUCK_PROGRESS",
        "robust_stall_speed_m_s": "P_STALL",
        "robust_lookahead_m": "P_LOOKAHEAD",
        "robust_grid_m": "P_GRID",
        "robust_grid_margin_m": "P_GRID_MARGIN",
        "robust_min_altitude_m": "P_MIN_ALT",
        "robust_right_hand_m_s": "P_RIGHT_SPEED",
        "robust_right_hand_range_m": "P_RIGHT_RANGE",
    }
    for field in fields(ApfParams):
        assert array[getattr(params_module, constants[field.name])] == getattr(PARAMS, field.name)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("attractive_gain_1_s", -1.0),
        ("attractive_gain_1_s", math.nan),
        ("influence_radius_m", 0.0),
        ("influence_radius_m", math.inf),
        ("max_speed_m_s", 0.0),
        ("khatib_repulsive_gain_m4_s", -0.1),
        ("virtual_gain_m3_s", -0.1),
        ("new_repulsive_gain_m2_s", math.inf),
        ("min_distance_m", 0.0),
        ("min_distance_m", 4.0),
    ],
)
def test_out_of_range_params_raise_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        replace(PARAMS, **{field: value})


@pytest.mark.parametrize(
    ("p", "goal", "field"),
    [
        ((math.nan, 0.0, 0.0), (1.0, 1.0, 1.0), "p"),
        ((0.0, math.inf, 0.0), (1.0, 1.0, 1.0), "p"),
        ((0.0, 0.0), (1.0, 1.0, 1.0), "p"),
        ((0.0, 0.0, 0.0), (1.0, -math.inf, 1.0), "goal"),
        ((0.0, 0.0, 0.0), "here", "goal"),
    ],
)
def test_wrappers_refuse_bad_points(p: object, goal: object, field: str) -> None:
    for wrapper in (evaluate_command, evaluate_velocity, evaluate_potential,
                    evaluate_velocity_terms):
        with pytest.raises(ValueError, match=rf"^{field} "):
            wrapper(Method.NEW, PARAMS, p, goal, POINT_OBSTACLE)


def test_wrappers_match_the_kernels_and_accept_method_names() -> None:
    obstacles = ObstacleSet.of(MIXED_SCENE)
    p = [1.0, 1.0, 1.0]
    expected = command(int(Method.NEW), PRM, np.array(p), GOAL, obstacles.rows, obstacles.vertices)
    np.testing.assert_array_equal(evaluate_command("new", PARAMS, p, GOAL, obstacles), expected)
    np.testing.assert_array_equal(evaluate_command(Method.NEW, PARAMS, p, GOAL, obstacles),
                                  expected)
    with pytest.raises(ValueError, match="method"):
        evaluate_command(9, PARAMS, p, GOAL, obstacles)


def test_goal_inside_an_obstacle_is_refused() -> None:
    obstacles = ObstacleSet.of(MIXED_SCENE)
    with pytest.raises(ValueError, match="goal .* lies inside obstacle 2"):
        validate_goal((2.0, -2.0, 1.2), obstacles)
    with pytest.raises(ValueError, match="lies inside obstacle 0"):
        validate_goal((0.0, 0.0, 5.0), obstacles)  # on the point obstacle's axis
    np.testing.assert_array_equal(validate_goal((6, 5, 1.5), obstacles), GOAL)

"""In-process closed loop (apf_experiments.sim.runner): batch = sequential, the paper's rows,
outcomes.

The paper rows below pin the agreement with the paper (docs/design.md §4 and §6) so that a
change to a gain, the controller or the dynamics cannot silently break it. Flights are
deterministic (no randomness inside the loop); the only random draw, the jitter of the mixed
batch, comes from a seeded generator.
"""

import math

import numpy as np
import pytest
from reference_loop import fly_reference

from apf_experiments.sim.runner import FlightSetup, Model, fly, fly_batch
from apf_msgs_py.core.obstacles import ObstacleSet, box, cylinder, prism, sphere
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.rates import LoopRates
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.fields import Method
from apf_planner.core.params import ApfParams
from quad_sim.core.dynamics import LANES
from quad_sim.core.scenario import builtin_scenario

SEED = 7
REFERENCE_TOLERANCE_M = 1e-9
"""``fly`` against the plain loop ``fly_reference`` (6-DOF), m or s: the two integrate the same
equations and differ only by rounding in the sines and cosines of the RK4 stage angles, which
stays far below this over a whole flight (about 1e-13 m seen on the paper's rows)."""
VEHICLE_RADIUS_M = QuadrotorParams().vehicle_radius_m
INFLUENCE_RADIUS_M = ApfParams().influence_radius_m
GOAL_TOLERANCE_M = 0.1
GNRON_MIN_FINAL_DISTANCE_M = 0.1
"""A GNRON failure ends farther than the goal tolerance from the goal."""
OVERSHOOT_CLEARANCE_M = (0.10, 0.30)
"""docs/design.md §4: in Tables VII-VIII test 2 the 6-DOF vehicle passes 0.16-0.22 m from the
obstacle point (band widened a little so that a harmless retune does not trip it)."""
SHORT_TIME_LIMIT_S = 3.0
"""Too short to fly the demo's ~10 m (at most 2 m/s)."""
SYMMETRY_LINE_TOLERANCE_M = 1e-9
"""The point model started on a symmetry line stays on it (to rounding)."""
GAP_SAMPLING_TOLERANCE_M = 1e-3
"""Clearance is sampled at the control rate, so the closest sample to the gap's midpoint misses
it by up to a fraction of a 4 cm planner step."""
POINT_VS_6DOF_MARGIN_S = 1.0
"""In free flight the 6-DOF vehicle arrives at most this much later than the point model: its
velocity loop (K_v = 2 1/s) and acceleration limit lag the command by well under a second."""


def _row(table: str, test_id: int):
    """(scenario, test, setup) of one printed row, flown at the table's method."""
    scenario = builtin_scenario(table)
    test = next(t for t in scenario.tests if t.id == test_id)
    return scenario, test, FlightSetup(method=Method.parse(scenario.method),
                                       time_limit_s=scenario.time_limit_s)


def _fly_row(table: str, test_id: int, model: Model = Model.SIX_DOF):
    scenario, test, setup = _row(table, test_id)
    setup = FlightSetup(method=setup.method, model=model, time_limit_s=setup.time_limit_s)
    return fly(test.start, test.goal, scenario.obstacles, setup)


# --------------------------------------------------------------------------------------------
# Batch = sequential
# --------------------------------------------------------------------------------------------


def _mixed_flights():
    """Six flights: paper rows from different tables and methods, and one non-paper scene with
    every obstacle kind (two prisms, so the batch must rebase the second one's vertices)."""
    flights = []
    for table, test_id in (('table_i', 2), ('table_iii', 1), ('table_v', 3), ('table_vii', 2),
                           ('table_viii', 4)):
        scenario, test, setup = _row(table, test_id)
        flights.append((test.start, test.goal, scenario.obstacles, setup.method, 60.0))
    rng = np.random.default_rng(SEED)
    mixed = ObstacleSet.of([
        prism([[2.0, 2.0], [3.0, 2.0], [2.5, 3.0]], 0.0, 5.0),
        box([-2.0, 3.0, 2.0], [1.0, 1.0, 4.0], yaw_rad=np.deg2rad(30.0)),
        prism([[-4.0, -1.0], [-3.0, -1.0], [-3.0, 0.0], [-4.0, 0.0]], 0.0, 4.0),
        sphere([1.0, -3.0, 2.0], 0.5),
        cylinder([4.0, -1.0], 0.3),
    ])
    start = np.array([-6.0, -5.0, 2.0]) + np.r_[rng.normal(0.0, 0.2, 2), 0.0]
    flights.append((start, np.array([5.0, 4.0, 2.5]), mixed, Method.KHATIB, 30.0))
    return flights


def _moving_flight():
    """A robust flight past a pole that crosses its path and a box that drifts (the clearance
    skip must allow for the obstacles' motion)."""
    obstacles = ObstacleSet.of([
        cylinder([0.0, 3.0], 0.3, velocity=[0.0, -0.5, 0.0]),
        box([3.0, -1.0, 2.0], [1.0, 1.0, 4.0], yaw_rad=0.3, velocity=[-0.2, 0.1, 0.0]),
    ])
    return np.array([-5.0, 0.2, 2.0]), np.array([5.0, 0.0, 2.0]), obstacles, Method.ROBUST, 30.0


def _same_result(got, want):
    """Every field equal, bit for bit."""
    assert got.outcome is want.outcome
    assert got.reached == want.reached
    assert got.collided == want.collided
    assert got.time_to_goal_s == want.time_to_goal_s
    assert got.final_distance_m == want.final_distance_m
    assert got.path_length_m == want.path_length_m
    assert got.min_clearance_m == want.min_clearance_m
    assert got.sim_time_s == want.sim_time_s
    assert got.escape_plans == want.escape_plans
    np.testing.assert_array_equal(got.final_position, want.final_position)


@pytest.mark.parametrize('model', [Model.SIX_DOF, Model.POINT])
def test_batch_agrees_with_sequential(model):
    """A flight's result does not depend on the flights flown beside it: exactly ``fly``'s."""
    flights = [*_mixed_flights(), _moving_flight()]
    starts = np.array([f[0] for f in flights])
    goals = np.array([f[1] for f in flights])
    sets = [f[2] for f in flights]
    methods = [f[3] for f in flights]
    limits = [f[4] for f in flights]
    batch = fly_batch(starts, goals, sets, FlightSetup(model=model), methods=methods,
                      time_limits_s=limits)
    assert len(batch) == len(flights)
    for (start, goal, obstacles, method, limit), got in zip(flights, batch, strict=True):
        want = fly(start, goal, obstacles,
                   FlightSetup(method=method, model=model, time_limit_s=limit))
        _same_result(got, want)
        assert len(got.trajectory) == 0 and len(want.trajectory) > 0


def test_batch_larger_than_a_block_agrees_with_sequential():
    """More flights than one lockstep block holds, of unequal lengths, so that blocks end at
    different times and lanes leave mid-block: still each flight's own result."""
    scenario = builtin_scenario('table_vi')
    rng = np.random.default_rng(SEED)
    count = LANES + 7
    tests = [scenario.tests[i % len(scenario.tests)] for i in range(count)]
    starts = np.array([t.start for t in tests])
    starts[:, :2] += rng.normal(0.0, 0.3, (count, 2))
    goals = np.array([t.goal for t in tests])
    limits = rng.uniform(5.0, 40.0, count)
    setup = FlightSetup(method=Method.parse(scenario.method))
    batch = fly_batch(starts, goals, [scenario.obstacles] * count, setup, time_limits_s=limits)
    for i in (0, 1, LANES - 1, LANES, count - 1):
        want = fly(starts[i], goals[i], scenario.obstacles,
                   FlightSetup(method=setup.method, time_limit_s=float(limits[i])))
        _same_result(batch[i], want)


@pytest.mark.parametrize('model', [Model.SIX_DOF, Model.POINT])
def test_fly_agrees_with_the_reference_loop(model):
    """``fly`` (the lockstep kernel) against the plain one-flight loop over whole flights: the
    point model exactly (the same arithmetic, so the clearance skip changes nothing), the 6-DOF
    model to REFERENCE_TOLERANCE_M (the integrator's sines and cosines differ by rounding)."""
    flights = [*_mixed_flights(), _moving_flight()]
    flights.append((np.array([-8.0, 8.0, 2.0]), np.array([2.0, -2.0, 2.0]),
                    builtin_scenario('table_viii').obstacles, Method.NEW, 60.0))
    tol = 0.0 if model is Model.POINT else REFERENCE_TOLERANCE_M
    for start, goal, obstacles, method, limit in flights:
        setup = FlightSetup(method=method, model=model, time_limit_s=limit)
        got = fly(start, goal, obstacles, setup)
        want = fly_reference(start, goal, obstacles, setup)
        if model is Model.POINT:
            _same_result(got, want)
            np.testing.assert_array_equal(got.trajectory, want.trajectory)
            continue
        assert got.outcome is want.outcome
        assert got.collided == want.collided
        assert got.escape_plans == want.escape_plans
        assert got.sim_time_s == want.sim_time_s
        assert (got.time_to_goal_s is None) == (want.time_to_goal_s is None)
        if want.time_to_goal_s is not None:
            assert got.time_to_goal_s == pytest.approx(want.time_to_goal_s, abs=tol)
        assert got.min_clearance_m == pytest.approx(want.min_clearance_m, abs=tol)
        assert got.path_length_m == pytest.approx(want.path_length_m, abs=tol)
        np.testing.assert_allclose(got.final_position, want.final_position, rtol=0.0, atol=tol)
        np.testing.assert_allclose(got.trajectory, want.trajectory, rtol=0.0, atol=tol)


def test_batch_outcomes_are_mixed():
    """The mixed batch is a real test of the batch path: it holds every outcome but TIMEOUT."""
    flights = _mixed_flights()
    batch = fly_batch(np.array([f[0] for f in flights]), np.array([f[1] for f in flights]),
                      [f[2] for f in flights], methods=[f[3] for f in flights],
                      time_limits_s=[f[4] for f in flights])
    assert {r.outcome for r in batch} >= {Outcome.REACHED, Outcome.STUCK, Outcome.COLLIDED}


def test_batch_of_none_and_shape_check():
    assert fly_batch(np.zeros((0, 3)), np.zeros((0, 3)), []) == []
    with pytest.raises(ValueError, match='shape'):
        fly_batch(np.zeros((2, 3)), np.zeros((1, 3)), [ObstacleSet.empty()] * 2)


# --------------------------------------------------------------------------------------------
# The paper's tables (6-DOF at the default gains and rates)
# --------------------------------------------------------------------------------------------


def test_table_iii_khatib_fails_gnron():
    r = _fly_row('table_iii', 1)
    assert not r.reached
    assert r.outcome is Outcome.STUCK
    assert r.final_distance_m > GNRON_MIN_FINAL_DISTANCE_M


def test_table_v_virtual_force_fails_gnron():
    r = _fly_row('table_v', 1)
    assert not r.reached
    assert r.outcome is Outcome.STUCK
    assert r.final_distance_m > GNRON_MIN_FINAL_DISTANCE_M
    # docs/design.md §4: the (repulsive) virtual force moves the GNRON end point further
    # from the goal than Khatib's.
    assert r.final_distance_m > _fly_row('table_iii', 1).final_distance_m


def test_table_viii_new_apf_reaches():
    r = _fly_row('table_viii', 1)
    assert r.reached
    assert r.outcome is Outcome.REACHED
    assert r.final_distance_m < GOAL_TOLERANCE_M
    assert r.min_clearance_m > VEHICLE_RADIUS_M


def test_table_vii_new_apf_reaches_gnron_goal():
    r = _fly_row('table_vii', 1)
    assert r.outcome is Outcome.REACHED
    assert r.final_distance_m < GOAL_TOLERANCE_M


def test_table_iv_symmetric_start_both_models_reach():
    """Row 4 starts at (-8, -8) toward (4, 4), on the line y = x about which the two obstacles
    (-0.8, 0.8) and (0.8, -0.8) are symmetric. With the virtual force at the default gains
    (k_r 15, below the ~20 at which the gap becomes a minimum, docs/design.md §4) the pull of
    the goal beyond the gap beats the repulsion along the line: the point model, which never
    leaves the line, flies straight through the gap's midpoint, and the 6-DOF vehicle reaches
    too."""
    six = _fly_row('table_iv', 4, Model.SIX_DOF)
    point = _fly_row('table_iv', 4, Model.POINT)
    assert six.outcome is Outcome.REACHED
    assert point.outcome is Outcome.REACHED
    xy = point.trajectory[:, 1:3]
    assert np.max(np.abs(xy[:, 0] - xy[:, 1])) < SYMMETRY_LINE_TOLERANCE_M
    half_gap_m = math.hypot(0.8, 0.8)  # the gap's midpoint is the origin
    assert point.min_clearance_m == pytest.approx(half_gap_m, abs=GAP_SAMPLING_TOLERANCE_M)


@pytest.mark.parametrize('table', ['table_vii', 'table_viii'])
def test_saddle_on_symmetry_line_traps_only_the_point_model(table):
    """Row 2 flies from (-8, 8) to (2, -2): the line y = -x passes through the obstacle points,
    so the scene is symmetric about the start-goal line and the repulsion ahead balances the
    pull on that line, a saddle. The point model never leaves the line and stays STUCK in front
    of the obstacle; the 6-DOF vehicle drifts off by millimetres and escapes
    (docs/design.md §4)."""
    point = _fly_row(table, 2, Model.POINT)
    assert point.outcome is Outcome.STUCK
    assert point.final_distance_m > 1.0
    assert _fly_row(table, 2, Model.SIX_DOF).reached


@pytest.mark.parametrize('table', ['table_vii', 'table_viii'])
def test_row_2_reached_but_collided(table):
    """The APF command ignores braking: escaping the saddle the vehicle overshoots toward the
    obstacle point, inside its own radius (docs/design.md §4: 0.16-0.22 m). The paper counts
    it as reached; so does the runner, with outcome COLLIDED."""
    r = _fly_row(table, 2)
    assert r.outcome is Outcome.COLLIDED
    assert r.reached and r.collided
    assert r.min_clearance_m < VEHICLE_RADIUS_M
    lo, hi = OVERSHOOT_CLEARANCE_M
    assert lo < r.min_clearance_m < hi


def test_table_ii_row_1_reaches_although_paper_says_no():
    """The paper prints "No" for (8, 8) -> (-4, 4), but the straight path stays more than r_O
    from both obstacles, so no APF can fail there (docs/design.md §6): the table is
    inconsistent with its own geometry, and the runner reports REACHED."""
    scenario, test, _ = _row('table_ii', 1)
    assert test.paper_reached is False
    r = _fly_row('table_ii', 1)
    assert r.outcome is Outcome.REACHED
    assert r.min_clearance_m > INFLUENCE_RADIUS_M  # the obstacles were never felt


# --------------------------------------------------------------------------------------------
# Outcomes and validation
# --------------------------------------------------------------------------------------------


def test_timeout_when_the_limit_is_too_short():
    scenario = builtin_scenario('demo')
    test = scenario.tests[0]
    r = fly(test.start, test.goal, scenario.obstacles,
            FlightSetup(time_limit_s=SHORT_TIME_LIMIT_S))
    assert r.outcome is Outcome.TIMEOUT
    assert not r.reached and r.time_to_goal_s is None
    assert r.sim_time_s == pytest.approx(SHORT_TIME_LIMIT_S)
    assert r.final_distance_m > GOAL_TOLERANCE_M


@pytest.mark.parametrize('rates', [
    {'physics_dt_s': 0.001, 'control_rate_hz': 300.0},   # 1000 / 300 is not an integer
    {'control_rate_hz': 250.0, 'plan_rate_hz': 40.0},    # 250 / 40 is not an integer
    {'physics_dt_s': 0.0},
    {'plan_rate_hz': float('nan')},
])
def test_loop_rates_that_do_not_divide_raise(rates):
    with pytest.raises(ValueError, match='LoopRates'):
        LoopRates(**rates)


def test_loop_rates_defaults():
    rates = LoopRates()
    assert rates.physics_per_control == 4
    assert rates.control_per_plan == 5


def test_goal_inside_an_obstacle_raises():
    obstacles = ObstacleSet.of([cylinder([2.0, 0.0], 1.0)])
    with pytest.raises(ValueError, match='goal'):
        fly([-5.0, 0.0, 2.0], [2.0, 0.5, 2.0], obstacles)
    with pytest.raises(ValueError, match='goal'):
        fly_batch(np.array([[-5.0, 0.0, 2.0]]), np.array([[2.0, 0.5, 2.0]]), [obstacles])


def test_non_positive_time_limit_raises():
    with pytest.raises(ValueError, match='time_limit_s'):
        fly([0.0, 0.0, 2.0], [1.0, 0.0, 2.0], ObstacleSet.empty(), FlightSetup(time_limit_s=0.0))


def test_point_and_6dof_agree_in_free_flight():
    start = np.array([-4.0, -3.0, 2.0])
    goal = np.array([5.0, 3.0, 3.0])
    free = ObstacleSet.empty()
    six = fly(start, goal, free, FlightSetup(model=Model.SIX_DOF))
    point = fly(start, goal, free, FlightSetup(model=Model.POINT))
    assert six.outcome is Outcome.REACHED and point.outcome is Outcome.REACHED
    assert six.time_to_goal_s is not None and point.time_to_goal_s is not None
    assert abs(six.time_to_goal_s - point.time_to_goal_s) < POINT_VS_6DOF_MARGIN_S
    straight_m = float(np.linalg.norm(goal - start))
    for r in (six, point):
        assert r.final_distance_m < GOAL_TOLERANCE_M
        assert straight_m - GOAL_TOLERANCE_M < r.path_length_m < 1.05 * straight_m
        assert math.isinf(r.min_clearance_m)


def test_trajectory_is_sampled_at_the_record_period():
    scenario = builtin_scenario('demo')
    test = scenario.tests[0]
    setup = FlightSetup(record_every_s=0.1)
    r = fly(test.start, test.goal, scenario.obstacles, setup)
    t = r.trajectory[:, 0]
    np.testing.assert_allclose(np.diff(t), setup.record_every_s, atol=1e-9)
    np.testing.assert_allclose(r.trajectory[0, 1:4], test.start)
    assert t[-1] <= r.sim_time_s

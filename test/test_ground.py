"""The ground: contact in the simulator core, CRASHED, the planner's ground filter and landed
starts (issue 12, item 1)."""

import math

import numpy as np
import pytest
from reference_loop import fly_reference

from apf_experiments.sim.runner import FlightSetup, Model, fly, fly_batch
from apf_msgs_py.core.obstacles import ObstacleSet, sphere
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.vehicle import BODY_RATES, VELOCITY, QuadrotorParams
from apf_planner.core.fields import Method, command, validate_goal
from apf_planner.core.params import P_SAFE, ApfParams, WorkspaceParams
from apf_planner.core.robust import RobustPlanner, ground_filter
from quad_sim.core import dynamics as dyn
from quad_sim.core.params import (
    CRASH_SPEED_M_S,
    MAX_PHYSICAL_BODY_RATE_RAD_S,
    MAX_PHYSICAL_SPEED_M_S,
)
from quad_sim.core.scenario import builtin_scenario, parse_scenario, scenario_to_dict

PRM = QuadrotorParams()
VP = PRM.as_array()
HOVER = PRM.hover_rotor_speed_rad_s
ROTORS_OFF = np.zeros(4)
DT_S = 1e-3
G = PRM.gravity_m_s2

def _free_fall(h_m: float, ground_z: float = 0.0, t_s: float = 1.5):
    s0 = dyn.initial_state([0.0, 0.0, ground_z + h_m])
    return dyn.rk4_steps_ground(s0, ROTORS_OFF, VP, DT_S, round(t_s / DT_S), ground_z)


# --- contact ---------------------------------------------------------------------------------

def test_a_drop_from_4_cm_lands_softly_and_rests_on_the_ground():
    """sqrt(2 g 0.04) = 0.89 m/s < 1 m/s: a landing, the vehicle rests at z = ground."""
    assert math.sqrt(2.0 * G * 0.04) < CRASH_SPEED_M_S
    s, impact = _free_fall(0.04, ground_z=0.5)
    assert math.isnan(impact)
    assert s[dyn.IZ] == 0.5
    assert np.all(s[VELOCITY] == 0.0) and np.all(s[BODY_RATES] == 0.0)


def test_a_drop_from_2_m_with_rotors_off_crashes_at_6_26_m_s():
    s, impact = _free_fall(2.0)
    assert impact == pytest.approx(math.sqrt(2.0 * G * 2.0), abs=0.02)  # 6.26 m/s
    assert impact == pytest.approx(6.26, abs=0.02)
    assert s[dyn.IZ] == 0.0 and np.all(s[VELOCITY] == 0.0)  # it lies on the ground


def test_the_integration_stops_at_the_crash():
    """The steps after the crash are not taken: the same state however long the call."""
    a, ia = _free_fall(2.0, t_s=1.0)
    b, ib = _free_fall(2.0, t_s=3.0)
    np.testing.assert_array_equal(a, b)
    assert ia == ib


def test_resting_under_idle_thrust_stays_on_the_ground():
    s0 = dyn.initial_state([1.0, 2.0, 0.0], yaw_rad=0.4, landed=True)
    assert np.all(s0[dyn.ROTOR_SPEEDS] == 0.0)
    for w in (0.0, 0.5 * HOVER, 0.99 * HOVER):
        s, impact = dyn.rk4_steps_ground(s0, np.full(4, w), VP, DT_S, 2000, 0.0)
        assert math.isnan(impact)
        assert s[dyn.IZ] == 0.0 and s[dyn.IX] == 1.0 and s[dyn.IY] == 2.0
        assert s[dyn.IPSI] == 0.4 and s[dyn.IPHI] == 0.0 and s[dyn.ITHETA] == 0.0


def test_lift_off_with_thrust_above_weight():
    s0 = dyn.initial_state([0.0, 0.0, 0.0], landed=True)
    s, impact = dyn.rk4_steps_ground(s0, np.full(4, 1.05 * HOVER), VP, DT_S, 1000, 0.0)
    assert math.isnan(impact)
    a = G * (1.05 ** 2 - 1.0)
    assert s[dyn.IZ] == pytest.approx(0.5 * a * 1.0 ** 2, rel=0.02)
    assert s[dyn.IVZ] == pytest.approx(a, rel=0.02)


def test_far_from_the_ground_the_integration_is_bit_identical():
    rng = np.random.default_rng(3)
    s0 = dyn.initial_state([0.3, -0.2, 5.0], yaw_rad=0.3)
    s0[VELOCITY] = rng.uniform(-1.0, 1.0, 3)
    s0[BODY_RATES] = rng.uniform(-0.5, 0.5, 3)
    w = HOVER * (1.0 + rng.uniform(-0.05, 0.05, 4))
    free = dyn.rk4_steps(s0, w, VP, DT_S, 500)
    np.testing.assert_array_equal(dyn.rk4_steps(s0, w, VP, DT_S, 500, 0.0), free)
    got, impact = dyn.rk4_steps_ground(s0, w, VP, DT_S, 500, 0.0)
    np.testing.assert_array_equal(got, free)
    assert math.isnan(impact)
    np.testing.assert_array_equal(dyn.rk4_step(s0, w, VP, DT_S, 0.0),
                                  dyn.rk4_step(s0, w, VP, DT_S))


def _block(states, commands, grounds):
    n = len(states)
    blk = np.zeros(dyn.BLOCK_SIZE)
    rows = blk.reshape(dyn.BK_ROWS, dyn.LANES)
    rows[:dyn.STATE_SIZE, :n] = np.asarray(states).T
    rows[dyn.BK_CMD:dyn.BK_CMD + 4, :n] = np.clip(np.asarray(commands).T, 0.0,
                                                  PRM.max_rotor_speed_rad_s)
    for k, angle in enumerate((dyn.IPHI, dyn.ITHETA, dyn.IPSI)):
        rows[dyn.BK_TRIG + 2 * k, :n] = np.sin(np.asarray(states)[:, angle])
        rows[dyn.BK_TRIG + 2 * k + 1, :n] = np.cos(np.asarray(states)[:, angle])
    rows[dyn.BK_GROUND, :n] = grounds
    return blk, rows


def test_rk4_lanes_applies_the_ground_lane_by_lane():
    """A lane that lands, one that crashes, one resting, one high up: each as rk4_steps_ground
    (the contact lanes take the fallback, exactly its result; the others agree to rounding)."""
    falling = dyn.initial_state([0.0, 0.0, 0.02])
    falling[dyn.IVZ] = -0.5
    crashing = dyn.initial_state([0.0, 0.0, 0.01])
    crashing[dyn.IVZ] = -3.0
    resting = dyn.initial_state([0.0, 0.0, -1.0], landed=True)
    high = dyn.initial_state([0.0, 0.0, 8.0])
    states = [falling, crashing, resting, high]
    commands = [ROTORS_OFF, ROTORS_OFF, np.full(4, 0.5 * HOVER), np.full(4, HOVER)]
    grounds = [0.0, 0.0, -1.0, 0.0]
    blk, rows = _block(states, commands, grounds)
    dyn.rk4_lanes(blk, 4, VP, DT_S, 40, True)
    for j in range(4):
        want, impact = dyn.rk4_steps_ground(states[j], commands[j], VP, DT_S, 40, grounds[j])
        if j < 3:
            np.testing.assert_array_equal(rows[:dyn.STATE_SIZE, j], want)
        else:
            np.testing.assert_allclose(rows[:dyn.STATE_SIZE, j], want, rtol=0, atol=1e-12)
        assert (math.isnan(impact) and math.isnan(rows[dyn.BK_IMPACT, j])) \
            or rows[dyn.BK_IMPACT, j] == impact
    assert rows[dyn.BK_IMPACT, 1] > CRASH_SPEED_M_S
    assert rows[dyn.IZ, 0] == 0.0 and rows[dyn.IZ, 2] == -1.0


def test_rk4_lanes_without_ground_ignores_the_ground_row():
    s = dyn.initial_state([0.0, 0.0, 0.01])
    blk, rows = _block([s], [ROTORS_OFF], [0.0])
    dyn.rk4_lanes(blk, 1, VP, DT_S, 100)
    assert rows[dyn.IZ, 0] < 0.0


def test_state_fault_bounds():
    s = dyn.initial_state([0.0, 0.0, 1.0])
    assert dyn.state_fault(s) == dyn.FAULT_NONE
    bad = s.copy()
    bad[dyn.IX] = math.nan
    assert dyn.state_fault(bad) == dyn.FAULT_NONFINITE
    bad = s.copy()
    bad[dyn.IVX] = MAX_PHYSICAL_SPEED_M_S * 0.8
    bad[dyn.IVY] = MAX_PHYSICAL_SPEED_M_S * 0.8
    assert dyn.state_fault(bad) == dyn.FAULT_SPEED
    bad = s.copy()
    bad[dyn.IR] = -1.01 * MAX_PHYSICAL_BODY_RATE_RAD_S
    assert dyn.state_fault(bad) == dyn.FAULT_BODY_RATE
    assert dyn.FAULT_NAMES[dyn.FAULT_BODY_RATE].startswith('body rate')


# --- the planner's ground filter -------------------------------------------------------------

APF = ApfParams()
PA = APF.as_array()


def _filtered(v, p, ground=0.0):
    v = np.array(v, dtype=np.float64)
    bound = ground_filter(PA, ground, np.asarray(p, dtype=np.float64), v)
    return v, bound


def _method_command(method, p, goal):
    p = np.asarray(p, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    obs = builtin_scenario('demo').obstacles
    if method is Method.ROBUST:
        return RobustPlanner().command(APF, 0.0, p, goal, obs)
    return command(int(method), PA, p, goal, obs.rows, obs.vertices)


@pytest.mark.parametrize('method', list(Method))
def test_every_method_s_downward_command_near_the_ground_is_limited(method):
    p, goal = [5.0, 5.0, 3.0], [5.0, 5.0, 0.7]
    v = _method_command(method, p, goal)
    assert v[2] < -1.9  # straight down at about v_max
    got, bound = _filtered(v, p)
    h = p[2] - PA[P_SAFE]
    a, tau = APF.robust_brake_accel_m_s2, APF.robust_response_s
    limit = a * (math.sqrt(tau * tau + 2.0 * h / a) - tau)
    assert bound == 1 and got[2] == pytest.approx(-limit) and -got[2] < -v[2]
    assert np.linalg.norm(got) <= APF.max_speed_m_s + 1e-12


@pytest.mark.parametrize('method', list(Method))
def test_far_above_the_ground_every_method_s_command_is_unchanged_bit_for_bit(method):
    p, goal = [5.0, 5.0, 12.0], [5.0, 5.0, 11.0]
    v = _method_command(method, p, goal)
    assert v[2] < 0.0
    got, bound = _filtered(v, p)
    assert bound == 0
    np.testing.assert_array_equal(got, v)


def test_on_the_ground_the_filter_commands_a_climb_within_v_max():
    got, bound = _filtered([2.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert bound == 1 and got[2] > 0.8
    assert np.linalg.norm(got) == pytest.approx(APF.max_speed_m_s)
    got, _ = _filtered([0.0, 0.0, -5.0], [0.0, 0.0, -100.0])  # far below: climb at v_max
    assert got[2] == APF.max_speed_m_s


def test_a_goal_below_the_ground_plus_the_safety_radius_is_refused():
    obs = builtin_scenario('demo').obstacles
    with pytest.raises(ValueError, match=r'goal z 0.5 m lies below the ground at ground_z_m=0 m '
                       r'plus the safety radius robust_safety_radius_m=0.68 m'):
        validate_goal([5.0, 5.0, 0.5], obs, 0.0, APF.robust_safety_radius_m)
    np.testing.assert_array_equal(validate_goal([5.0, 5.0, 0.68], obs, 0.0, 0.68),
                                  [5.0, 5.0, 0.68])
    with pytest.raises(ValueError, match='ground'):
        fly([0.0, 0.0, 2.0], [3.0, 0.0, 0.3], obs)


def test_workspace_params_refuse_a_non_finite_ground():
    assert WorkspaceParams().ground_z_m == 0.0
    with pytest.raises(ValueError, match='ground_z_m'):
        WorkspaceParams(ground_z_m=math.inf)


# --- scenarios -------------------------------------------------------------------------------

def test_scenario_ground_z_m_is_optional_parsed_and_round_trips():
    doc = scenario_to_dict(builtin_scenario('demo'))
    assert 'ground_z_m' not in doc and builtin_scenario('demo').ground_z_m == 0.0
    doc['ground_z_m'] = -1.5
    sc = parse_scenario(doc)
    assert sc.ground_z_m == -1.5
    assert scenario_to_dict(sc)['ground_z_m'] == -1.5
    doc['ground_z_m'] = 2.5  # above the tests' points
    with pytest.raises(ValueError, match=r'tests\[0\].start: z 2 m lies below the ground'):
        parse_scenario(doc)
    doc['ground_z_m'] = 'low'
    with pytest.raises(ValueError, match='ground_z_m'):
        parse_scenario(doc)


def test_the_takeoff_scenario_starts_landed():
    sc = builtin_scenario('takeoff')
    test = sc.tests[0]
    assert sc.ground_z_m == 0.0 and sc.starts_landed(test.start)
    np.testing.assert_array_equal(test.start, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(test.goal, [3.0, 2.0, 2.0])


# --- the runner ------------------------------------------------------------------------------

def test_runner_takes_off_from_the_ground_and_reaches_the_goal():
    sc = builtin_scenario('takeoff')
    test = sc.tests[0]
    setup = FlightSetup(method=Method.parse(sc.method), ground_z_m=sc.ground_z_m,
                        time_limit_s=sc.time_limit_s)
    res = fly(test.start, test.goal, sc.obstacles, setup)
    assert res.outcome is Outcome.REACHED and res.ground_impact_m_s is None and res.fault is None
    z = res.trajectory[:, 3]
    assert z.min() >= sc.ground_z_m and z[0] == sc.ground_z_m
    ref = fly_reference(test.start, test.goal, sc.obstacles, setup)
    assert ref.outcome is Outcome.REACHED
    assert ref.time_to_goal_s == pytest.approx(res.time_to_goal_s, abs=0.05)
    batch = fly_batch(np.array([test.start]), np.array([test.goal]), [sc.obstacles], setup,
                      grounds_z_m=[sc.ground_z_m])
    assert batch[0].outcome is Outcome.REACHED


SAFE_Z_M = ApfParams().robust_safety_radius_m  # the safe height over the ground at z = 0
SENT_LOW = {
    # A goal at the lowest allowed z from high up: the filter brakes the descent.
    'dive': (builtin_scenario('demo').obstacles, Method.ROBUST, [6.0, 6.0, 5.0],
             [6.0, 6.0, SAFE_Z_M]),
    # A sphere over the line to a goal at the safe height pushes the field's command below it
    # (without the filter: the point model to 0.12 m, the 6-DOF vehicle onto the ground).
    'pushed_down': (ObstacleSet.of([sphere([3.0, 0.0, 1.9], 0.6)]), Method.NEW,
                    [0.0, 0.0, 1.0], [6.0, 0.0, SAFE_Z_M]),
}


@pytest.mark.parametrize('flight', sorted(SENT_LOW))
@pytest.mark.parametrize('model', [Model.SIX_DOF, Model.POINT])
def test_runner_point_and_6dof_never_fly_below_the_safe_height_when_sent_low(model, flight):
    """The ground filter holds the command above the safe height (ground + safety radius).

    The point model flies its command: it never goes below the safe height. The 6-DOF vehicle
    follows the command with the PD controller's lag, which the filter's braking model
    (a first-order lag ``robust_response_s``) does not fully cover: it sinks under the safe
    height as it arrives (the dive: to 0.574 m) and the filter then commands the climb. That
    sink stays within the margin the safety radius keeps over the vehicle's radius, so its body
    never comes within its radius of the ground."""
    obs, method, start, goal = SENT_LOW[flight]
    setup = FlightSetup(model=model, method=method, time_limit_s=30.0)
    res = fly(start, goal, obs, setup)
    assert res.outcome is Outcome.REACHED and res.ground_impact_m_s is None
    low = res.trajectory[:, 3].min()
    if model is Model.POINT:
        assert low >= SAFE_Z_M - 1e-9, low
    else:
        assert low > PRM.vehicle_radius_m, low


def test_a_planner_that_dives_faster_than_it_can_brake_crashes_and_the_record_says_how_hard():
    """A braking model that the vehicle cannot follow (50 m/s^2, no lag, 10 m/s): diving from
    40 m to the lowest goal the vehicle hits the ground at several m/s: CRASHED, the impact
    speed recorded, the vehicle lying on the ground, the flight ended there."""
    apf = ApfParams(max_speed_m_s=10.0, robust_brake_accel_m_s2=50.0, robust_response_s=0.0,
                    attractive_gain_1_s=5.0)
    obs = builtin_scenario('demo').obstacles
    setup = FlightSetup(apf=apf, time_limit_s=30.0)
    results = [runner([6.0, 6.0, 40.0], [6.0, 6.0, 0.68], obs, setup)
               for runner in (fly, fly_reference)]
    for res in results:
        assert res.outcome is Outcome.CRASHED and res.fault is None
        assert CRASH_SPEED_M_S < res.ground_impact_m_s < 20.0
        assert res.final_position[2] == 0.0
        assert res.sim_time_s < 10.0
    assert results[0].ground_impact_m_s == pytest.approx(results[1].ground_impact_m_s, abs=0.1)
    batch = fly_batch(np.array([[6.0, 6.0, 40.0], [6.0, 6.0, 40.0]]),
                      np.array([[6.0, 6.0, 0.68], [6.0, 6.0, 20.68]]), [obs, obs],
                      setup, grounds_z_m=[0.0, 20.0])
    assert batch[0].outcome is Outcome.CRASHED
    assert batch[0].ground_impact_m_s == pytest.approx(results[0].ground_impact_m_s, abs=0.1)
    assert batch[1].outcome is Outcome.CRASHED  # each flight its own ground
    assert batch[1].final_position[2] == 20.0


def test_a_start_below_the_ground_is_refused():
    with pytest.raises(ValueError, match='start z -0.1 m lies below the ground'):
        fly([0.0, 0.0, -0.1], [3.0, 0.0, 2.0], builtin_scenario('demo').obstacles)

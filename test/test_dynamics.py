"""6-DOF dynamics and RK4: analytic cases, invariants, convergence, validation."""

import math

import numpy as np
import pytest

from apf_msgs_py.core import vehicle
from apf_msgs_py.core.vehicle import QuadrotorParams
from quad_controller.core.controller import control
from quad_controller.core.params import ControllerParams
from quad_sim.core import dynamics as dyn

PRM = QuadrotorParams()
VP = PRM.as_array()
HOVER = PRM.hover_rotor_speed_rad_s
ROTORS_OFF = np.zeros(4)
DT_S = 1e-3


def _state(**values):
    s = dyn.initial_state([0.0, 0.0, 10.0])
    for name, value in values.items():
        s[getattr(dyn, name)] = value
    return s


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _expm_so3(w, t):
    """Rodrigues: exp(t [w]x)."""
    angle = np.linalg.norm(w) * t
    K = _skew(w / np.linalg.norm(w))
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def test_params_defaults_and_derived_values():
    assert PRM.vehicle_radius_m == pytest.approx(0.48)
    assert HOVER == pytest.approx(math.sqrt(4.0 * 9.81 / (4 * 1.323e-5)))
    assert HOVER == pytest.approx(861.1, abs=0.1)
    assert VP.shape == (13,) and VP.dtype == np.float64


@pytest.mark.parametrize(('field', 'value'), [
    ('mass_kg', -1.0), ('mass_kg', float('nan')), ('inertia_zz_kg_m2', 0.0),
    ('thrust_coeff_n_s2', float('inf')), ('motor_time_constant_s', -0.01),
    ('min_rotor_speed_rad_s', -5.0), ('linear_drag_n_s_m', -1.0), ('gravity_m_s2', 0.0),
])
def test_params_out_of_range_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        QuadrotorParams(**{field: value})


def test_params_rotor_limits_must_allow_hover():
    with pytest.raises(ValueError, match='max_rotor_speed_rad_s'):
        QuadrotorParams(max_rotor_speed_rad_s=800.0)
    with pytest.raises(ValueError, match='min_rotor_speed_rad_s'):
        QuadrotorParams(min_rotor_speed_rad_s=1000.0)


def test_initial_state_hovers_at_position_and_yaw():
    s = dyn.initial_state([1.0, -2.0, 3.0], yaw_rad=0.5)
    assert s.shape == (vehicle.STATE_SIZE,)
    np.testing.assert_array_equal(s[vehicle.POSITION], [1.0, -2.0, 3.0])
    assert s[vehicle.IPSI] == 0.5
    np.testing.assert_allclose(s[vehicle.ROTOR_SPEEDS], HOVER)


@pytest.mark.parametrize(('kwargs', 'field'), [
    ({'position': [0.0, np.nan, 1.0]}, 'position'),
    ({'position': [0.0, np.inf, 1.0]}, 'position'),
    ({'position': [0.0, 1.0]}, 'position'),
    ({'position': 'abc'}, 'position'),
    ({'position': [0.0, 0.0, 1.0], 'yaw_rad': float('nan')}, 'yaw_rad'),
])
def test_initial_state_rejects_bad_input_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        dyn.initial_state(**kwargs)


def test_hover_stays_put():
    s0 = dyn.initial_state([1.0, 2.0, 3.0], yaw_rad=0.3)
    s = dyn.rk4_steps(s0, np.full(4, HOVER), VP, DT_S, 10_000)
    np.testing.assert_allclose(s, s0, atol=1e-9)


def test_free_fall_accelerates_at_g():
    t_s = 2.0
    s = dyn.rk4_steps(_state(), ROTORS_OFF, VP, DT_S, round(t_s / DT_S))
    g = PRM.gravity_m_s2
    assert s[vehicle.IZ] == pytest.approx(10.0 - 0.5 * g * t_s ** 2, abs=1e-9)
    assert s[vehicle.IVZ] == pytest.approx(-g * t_s, abs=1e-9)
    np.testing.assert_allclose(s[vehicle.ROTOR_SPEEDS], 0.0)
    np.testing.assert_allclose(s[vehicle.EULER], 0.0)


def test_constant_yaw_rate_integrates_to_psi_equals_r_t():
    r, t_s = 0.5, 3.0
    s = dyn.rk4_steps(_state(IR=r), np.full(4, HOVER), VP, DT_S, round(t_s / DT_S))
    assert s[vehicle.IPSI] == pytest.approx(r * t_s, abs=1e-9)
    assert s[vehicle.IR] == pytest.approx(r, abs=1e-12)
    np.testing.assert_allclose(s[vehicle.POSITION], [0.0, 0.0, 10.0], atol=1e-9)


def test_constant_roll_rate_integrates_to_phi_equals_p_t():
    p, t_s = 0.4, 1.5
    s = dyn.rk4_steps(_state(IP=p), ROTORS_OFF, VP, DT_S, round(t_s / DT_S))
    assert s[vehicle.IPHI] == pytest.approx(p * t_s, abs=1e-9)
    assert s[vehicle.ITHETA] == pytest.approx(0.0, abs=1e-12)
    assert s[vehicle.IPSI] == pytest.approx(0.0, abs=1e-12)


def test_constant_body_rate_matches_the_exponential_map():
    # Spherical inertia and no torque: omega stays constant in the body and R(t) = R0 exp(t[w]x).
    prm = QuadrotorParams(inertia_xx_kg_m2=0.1, inertia_yy_kg_m2=0.1, inertia_zz_kg_m2=0.1)
    w = np.array([0.3, -0.2, 0.5])
    euler0 = np.deg2rad([10.0, -5.0, 30.0])
    s0 = _state(IPHI=euler0[0], ITHETA=euler0[1], IPSI=euler0[2], IP=w[0], IQ=w[1], IR=w[2])
    t_s = 2.0
    s = dyn.rk4_steps(s0, ROTORS_OFF, prm.as_array(), DT_S, round(t_s / DT_S))
    expected = dyn.rotation_matrix(*euler0) @ _expm_so3(w, t_s)
    np.testing.assert_allclose(dyn.rotation_matrix(*s[vehicle.EULER]), expected, atol=1e-9)
    np.testing.assert_allclose(s[vehicle.BODY_RATES], w, atol=1e-12)


def test_torque_free_tumble_conserves_energy_and_angular_momentum():
    J = np.diag([PRM.inertia_xx_kg_m2, PRM.inertia_yy_kg_m2, PRM.inertia_zz_kg_m2])
    w0 = np.array([1.0, 0.2, 2.0])
    s = _state(IP=w0[0], IQ=w0[1], IR=w0[2])
    energy0 = 0.5 * w0 @ J @ w0
    # angular momentum in the world: R J omega
    h0 = dyn.rotation_matrix(*s[vehicle.EULER]) @ J @ w0
    s = dyn.rk4_steps(s, ROTORS_OFF, VP, DT_S, 1000)
    w = s[vehicle.BODY_RATES]
    assert 0.5 * w @ J @ w == pytest.approx(energy0, rel=1e-9)
    np.testing.assert_allclose(dyn.rotation_matrix(*s[vehicle.EULER]) @ J @ w, h0, atol=1e-8)
    assert not np.allclose(w, w0)  # the tumble is not trivial


def test_rotor_command_is_clipped():
    s = dyn.initial_state([0.0, 0.0, 0.0])
    over = dyn.rk4_step(s, np.full(4, 5000.0), VP, DT_S)
    at_max = dyn.rk4_step(s, np.full(4, PRM.max_rotor_speed_rad_s), VP, DT_S)
    np.testing.assert_array_equal(over, at_max)
    np.testing.assert_allclose(over[vehicle.ROTOR_SPEEDS], PRM.max_rotor_speed_rad_s)
    under = dyn.rk4_step(s, np.full(4, -50.0), VP, DT_S)
    np.testing.assert_allclose(under[vehicle.ROTOR_SPEEDS], 0.0)


def test_motor_lag_is_a_first_order_response():
    tau_s = 0.05
    vp = QuadrotorParams(motor_time_constant_s=tau_s).as_array()
    w_cmd = np.array([HOVER + 50.0, HOVER - 50.0, HOVER + 20.0, HOVER])
    s0 = dyn.initial_state([0.0, 0.0, 10.0])
    for t_s in (tau_s, 3.0 * tau_s):
        s = dyn.rk4_steps(s0, w_cmd, vp, DT_S, round(t_s / DT_S))
        expected = w_cmd + (HOVER - w_cmd) * math.exp(-t_s / tau_s)
        np.testing.assert_allclose(s[vehicle.ROTOR_SPEEDS], expected, rtol=1e-9)


def test_rk4_steps_equals_repeated_rk4_step():
    s = _state(IP=0.1, IQ=-0.2, IVX=1.0)
    cmd = np.array([870.0, 850.0, 860.0, 865.0])
    a = dyn.rk4_steps(s, cmd, VP, DT_S, 50)
    b = s.copy()
    for _ in range(50):
        b = dyn.rk4_step(b, cmd, VP, DT_S)
    np.testing.assert_array_equal(a, b)


def test_rk4_step_is_consistent_with_derivative():
    """The central difference of ``rk4_step`` in ``dt`` tends to ``derivative()``: this holds for
    any derivative function, so it only shows that the integrator steps along ``derivative()``;
    the tests below check ``derivative()`` itself against motions worked out by hand."""
    s = _state(IPHI=0.1, ITHETA=-0.2, IPSI=1.0, IP=0.3, IQ=0.1, IR=-0.4, IVX=1.0)
    cmd = np.array([870.0, 850.0, 860.0, 865.0])
    h = 1e-5
    fd = (dyn.rk4_step(s, cmd, VP, h) - dyn.rk4_step(s, cmd, VP, -h)) / (2.0 * h)
    ds = dyn.derivative(s, cmd, VP)
    np.testing.assert_allclose(fd[:12], ds[:12], rtol=1e-7, atol=1e-9)


# --- oracles independent of derivative(): closed-form motions and the integrator's order ----

B = PRM.thrust_coeff_n_s2
K = PRM.drag_torque_coeff_n_m_s2
ARM_M = PRM.arm_length_m
MASS_KG = PRM.mass_kg
G_M_S2 = PRM.gravity_m_s2
JXX, JYY, JZZ = PRM.inertia_xx_kg_m2, PRM.inertia_yy_kg_m2, PRM.inertia_zz_kg_m2


def test_hover_speed_is_weight_over_four_thrust_coefficients():
    # 4 b w^2 = m g, by hand; at that speed every derivative is zero.
    assert HOVER == pytest.approx(math.sqrt(MASS_KG * G_M_S2 / (4.0 * B)), rel=1e-15)
    s0 = dyn.initial_state([1.0, 2.0, 3.0], yaw_rad=-0.7)
    np.testing.assert_allclose(dyn.derivative(s0, np.full(4, HOVER), VP), 0.0, atol=1e-12)


def test_pure_yaw_torque_from_the_drag_torque_imbalance():
    # Clockwise rotors 1 and 3 faster by dw, 2 and 4 slower by dw: no roll or pitch torque,
    # tau_z = k ((H+dw)^2 - (H-dw)^2 + (H+dw)^2 - (H-dw)^2) = 8 k H dw, r_dot = tau_z / Jzz; the
    # thrust exceeds the weight by 4 b dw^2, so z rises at 4 b dw^2 / m.
    dw = 30.0
    w = np.array([HOVER + dw, HOVER - dw, HOVER + dw, HOVER - dw])
    tau_z = 8.0 * K * HOVER * dw
    r_dot = tau_z / JZZ
    a_z = 4.0 * B * dw * dw / MASS_KG
    ds = dyn.derivative(_state(), w, VP)
    assert ds[vehicle.IR] == pytest.approx(r_dot, rel=1e-12)
    assert ds[vehicle.IP] == 0.0 and ds[vehicle.IQ] == 0.0
    assert ds[vehicle.IVZ] == pytest.approx(a_z, rel=1e-9)
    t_s = 1.5
    s = dyn.rk4_steps(_state(), w, VP, DT_S, round(t_s / DT_S))
    assert s[vehicle.IR] == pytest.approx(r_dot * t_s, rel=1e-12)
    assert s[vehicle.IPSI] == pytest.approx(0.5 * r_dot * t_s ** 2, rel=1e-9)
    assert s[vehicle.IZ] == pytest.approx(10.0 + 0.5 * a_z * t_s ** 2, rel=1e-12)
    np.testing.assert_allclose(s[[vehicle.IPHI, vehicle.ITHETA]], 0.0, atol=1e-15)
    np.testing.assert_allclose(s[[vehicle.IX, vehicle.IY]], 0.0, atol=1e-12)


@pytest.mark.parametrize(('rotor', 'axis', 'sign'), [
    (1, vehicle.IQ, -1.0),   # front rotor: -x arm, thrust up -> nose up, -pitch
    (2, vehicle.IP, +1.0),   # left rotor: +roll
    (3, vehicle.IQ, +1.0),   # rear rotor: +pitch (nose down in FLU)
    (4, vehicle.IP, -1.0),   # right rotor: -roll
])
def test_one_rotor_faster_accelerates_about_its_arm(rotor, axis, sign):
    # Rotor i faster by dw: tau = d b ((H+dw)^2 - H^2) about its axis, sign from r x F.
    dw = 25.0
    w = np.full(4, HOVER)
    w[rotor - 1] += dw
    extra = B * ((HOVER + dw) ** 2 - HOVER ** 2)
    inertia = JXX if axis == vehicle.IP else JYY
    ds = dyn.derivative(_state(), w, VP)
    assert ds[axis] == pytest.approx(sign * ARM_M * extra / inertia, rel=1e-12)
    other = vehicle.IQ if axis == vehicle.IP else vehicle.IP
    assert ds[other] == 0.0
    yaw_sign = 1.0 if rotor in (1, 3) else -1.0  # clockwise rotors push the body to +z
    assert ds[vehicle.IR] == pytest.approx(yaw_sign * K * extra / B / JZZ, rel=1e-12)
    assert ds[vehicle.IVZ] == pytest.approx(extra / MASS_KG, rel=1e-9)


@pytest.mark.parametrize(('roll_rad', 'yaw_rad'), [(0.2, 0.0), (-0.35, 0.0), (0.3, 1.1)])
def test_thrust_tilted_by_a_known_roll_accelerates_sideways(roll_rad, yaw_rad):
    # Equal rotors (no torque), rolled by phi, yawed by psi: the body z axis in the world is
    # Rz(psi) (0, -sin phi, cos phi); the rotors are set so that T cos phi = m g, so the vehicle
    # keeps its height and accelerates horizontally at g tan phi along Rz(psi) (0, -1, 0).
    w_rad_s = math.sqrt(MASS_KG * G_M_S2 / (4.0 * B * math.cos(roll_rad)))
    a_m_s2 = G_M_S2 * math.tan(roll_rad)
    a_xy = a_m_s2 * np.array([math.sin(yaw_rad), -math.cos(yaw_rad)])
    s0 = _state(IPHI=roll_rad, IPSI=yaw_rad)
    ds = dyn.derivative(s0, np.full(4, w_rad_s), VP)
    np.testing.assert_allclose(ds[[vehicle.IVX, vehicle.IVY]], a_xy, rtol=1e-12, atol=1e-15)
    assert ds[vehicle.IVZ] == pytest.approx(0.0, abs=1e-12)
    t_s = 2.0
    s = dyn.rk4_steps(s0, np.full(4, w_rad_s), VP, DT_S, round(t_s / DT_S))
    np.testing.assert_allclose(s[[vehicle.IX, vehicle.IY]], 0.5 * a_xy * t_s ** 2, rtol=1e-9)
    np.testing.assert_allclose(s[[vehicle.IVX, vehicle.IVY]], a_xy * t_s, rtol=1e-9)
    assert s[vehicle.IZ] == pytest.approx(10.0, abs=1e-9)
    np.testing.assert_allclose(s[vehicle.EULER], [roll_rad, 0.0, yaw_rad], atol=1e-14)


def test_linear_drag_gives_the_exponential_velocity_decay():
    # Hover thrust, no torque, drag c: m v_dot = -c v, so v(t) = v0 exp(-c t / m).
    c = 0.8
    vp = QuadrotorParams(linear_drag_n_s_m=c).as_array()
    v0 = np.array([2.0, -1.0, 0.5])
    s0 = _state(IVX=v0[0], IVY=v0[1], IVZ=v0[2])
    t_s = 3.0
    s = dyn.rk4_steps(s0, np.full(4, HOVER), vp, DT_S, round(t_s / DT_S))
    decay = math.exp(-c * t_s / MASS_KG)
    np.testing.assert_allclose(s[vehicle.VELOCITY], v0 * decay, rtol=1e-10)
    travelled = v0 * MASS_KG / c * (1.0 - decay)
    np.testing.assert_allclose(s[vehicle.POSITION], [0.0, 0.0, 10.0] + travelled, rtol=1e-10)


def test_rk4_error_shrinks_as_dt_to_the_fourth():
    """The global error of a smooth nonlinear flight (a tumble with unequal rotors and motor
    lag) against a fine-step reference falls by 2^4 each time the step halves."""
    vp = QuadrotorParams(motor_time_constant_s=0.05).as_array()
    s0 = _state(IPHI=0.1, ITHETA=-0.2, IP=1.0, IQ=-0.5, IR=2.0, IVX=1.0)
    w = np.array([HOVER + 40.0, HOVER - 30.0, HOVER + 10.0, HOVER - 20.0])
    t_s = 1.0
    ref = dyn.rk4_steps(s0, w, vp, t_s / 6400, 6400)
    steps = (50, 100, 200, 400)
    err = [np.max(np.abs(dyn.rk4_steps(s0, w, vp, t_s / n, n) - ref)[:12]) for n in steps]
    assert err[-1] < 1e-9
    for coarse, fine in zip(err[:-1], err[1:], strict=True):
        assert 2.0 ** 3.7 < coarse / fine < 2.0 ** 4.3, err


def _fly(dt_s, t_end_s=5.0, control_period_s=4e-3):
    cp = ControllerParams().as_array()
    s = dyn.initial_state([0.0, 0.0, 5.0])
    steps = round(control_period_s / dt_s)
    yaw_ref = 0.0
    for i in range(round(t_end_s / control_period_s)):
        t = i * control_period_s
        v_sp = np.array([1.5 * math.sin(1.3 * t), math.cos(0.7 * t) - 1.0,
                         0.5 * math.sin(2.0 * t)])
        w, yaw_ref = control(cp, VP, s, v_sp, 0.3 * math.sin(t), yaw_ref, control_period_s)
        s = dyn.rk4_steps(s, w, VP, dt_s, steps)
    return s


def test_rk4_at_1ms_and_half_ms_agree_on_a_5s_controlled_flight():
    a = _fly(1e-3)
    b = _fly(5e-4)
    assert np.linalg.norm(a[vehicle.POSITION] - b[vehicle.POSITION]) < 1e-3
    assert np.linalg.norm(a[vehicle.POSITION] - [0.0, 0.0, 5.0]) > 0.5  # the vehicle did move


def test_rotation_matrix_is_orthonormal_and_body_velocity_rotates_into_flu():
    R = dyn.rotation_matrix(0.2, -0.3, 2.0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0)
    s = _state(IPSI=np.deg2rad(90.0), IVY=1.0)  # flying north with the nose north
    np.testing.assert_allclose(dyn.body_velocity(s), [1.0, 0.0, 0.0], atol=1e-15)
    s = _state(IPHI=0.2, ITHETA=-0.3, IPSI=2.0, IVX=1.0, IVY=-2.0, IVZ=0.5)
    np.testing.assert_allclose(dyn.body_velocity(s), R.T @ [1.0, -2.0, 0.5], atol=1e-14)


def test_quaternion_matches_the_rotation_matrix():
    rng = np.random.default_rng(11)
    for _ in range(50):
        euler = rng.uniform([-1.5, -1.5, -math.pi], [1.5, 1.5, math.pi])
        x, y, z, w = dyn.quaternion(_state(IPHI=euler[0], ITHETA=euler[1], IPSI=euler[2]))
        assert x * x + y * y + z * z + w * w == pytest.approx(1.0)
        Rq = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        np.testing.assert_allclose(Rq, dyn.rotation_matrix(*euler), atol=1e-12)


def _lane_block(states, commands, prm):
    """A block for ``rk4_lanes`` holding ``states`` (n, 16) and clipped ``commands`` (n, 4)."""
    blk = np.zeros(dyn.BLOCK_SIZE)
    rows = blk.reshape(dyn.BK_ROWS, dyn.LANES)
    n = len(states)
    rows[:vehicle.STATE_SIZE, :n] = states.T
    rows[dyn.BK_CMD:dyn.BK_CMD + 4, :n] = np.clip(commands.T, prm[dyn.V_MIN_ROTOR_SPEED],
                                                   prm[dyn.V_MAX_ROTOR_SPEED])
    for k, angle in enumerate((vehicle.IPHI, vehicle.ITHETA, vehicle.IPSI)):
        rows[dyn.BK_TRIG + 2 * k, :n] = np.sin(states[:, angle])
        rows[dyn.BK_TRIG + 2 * k + 1, :n] = np.cos(states[:, angle])
    return blk, rows


LANE_RTOL = 1e-13
"""``rk4_lanes`` against ``rk4_steps``: the same arithmetic but for the sines and cosines of the
stage angles, which differ by rounding (a few 1e-16 relative)."""


@pytest.mark.parametrize('prm', [PRM, QuadrotorParams(motor_time_constant_s=0.02,
                                                      linear_drag_n_s_m=0.3)],
                         ids=['default', 'motor_lag_and_drag'])
def test_rk4_lanes_agrees_with_rk4_steps_lane_by_lane(prm):
    rng = np.random.default_rng(3)
    vp = prm.as_array()
    n = dyn.LANES - 5  # a partly filled block
    states = np.array([dyn.initial_state(rng.uniform(-5.0, 5.0, 3), rng.uniform(-3.0, 3.0), prm)
                       for _ in range(n)])
    states[:, vehicle.VELOCITY] = rng.normal(scale=2.0, size=(n, 3))
    states[:, vehicle.IPHI:vehicle.ITHETA + 1] = rng.uniform(-1.0, 1.0, (n, 2))
    states[:, vehicle.BODY_RATES] = rng.normal(scale=2.0, size=(n, 3))
    states[:, vehicle.ROTOR_SPEEDS] += rng.normal(scale=20.0, size=(n, 4))
    commands = prm.hover_rotor_speed_rad_s + rng.normal(scale=100.0, size=(n, 4))
    commands[0] = [2000.0, -5.0, 0.0, 1000.0]  # beyond the limits: clipped
    blk, rows = _lane_block(states, commands, vp)
    dyn.rk4_lanes(blk, n, vp, DT_S, 4)
    assert np.all(rows[dyn.BK_DELTA, :n] <= dyn.DELTA_MAX_RAD)  # no fallback in this test
    for j in range(n):
        want = dyn.rk4_steps(states[j], commands[j], vp, DT_S, 4)
        np.testing.assert_allclose(rows[:vehicle.STATE_SIZE, j], want, rtol=LANE_RTOL, atol=1e-300)
    assert np.all(rows[:, n:] == 0.0)  # lanes beyond n untouched


def test_rk4_lanes_falls_back_to_rk4_steps_for_a_fast_turn():
    """A lane that turns by more than DELTA_MAX_RAD in one call is integrated with
    ``rk4_steps``'s own arithmetic: exactly its result; the other lanes are unaffected."""
    states = np.array([_state(IP=0.5), _state(IP=40.0), _state(IQ=-0.3)])
    commands = np.full((3, 4), HOVER)
    blk, rows = _lane_block(states, commands, VP)
    dyn.rk4_lanes(blk, 3, VP, DT_S, 4)
    assert rows[dyn.BK_DELTA, 1] > dyn.DELTA_MAX_RAD >= max(rows[dyn.BK_DELTA, 0],
                                                            rows[dyn.BK_DELTA, 2])
    np.testing.assert_array_equal(rows[:vehicle.STATE_SIZE, 1],
                                  dyn.rk4_steps(states[1], commands[1], VP, DT_S, 4))
    for j in (0, 2):
        np.testing.assert_allclose(rows[:vehicle.STATE_SIZE, j],
                                   dyn.rk4_steps(states[j], commands[j], VP, DT_S, 4),
                                   rtol=LANE_RTOL)


def test_sincos_shifted_is_sin_and_cos_to_rounding():
    rng = np.random.default_rng(4)
    for a0 in rng.uniform(-math.pi, math.pi, 200):
        for d in (0.0, 1e-9, -3e-4, 0.01, -dyn.DELTA_MAX_RAD, dyn.DELTA_MAX_RAD):
            s, c = dyn._sincos_shifted(math.sin(a0), math.cos(a0), d)
            assert s == pytest.approx(math.sin(a0 + d), rel=0.0, abs=4e-16)
            assert c == pytest.approx(math.cos(a0 + d), rel=0.0, abs=4e-16)

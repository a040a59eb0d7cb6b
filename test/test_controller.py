"""Velocity controller: layout contracts, a numpy oracle, and closed-loop flights.

Closed loop: controller at 250 Hz (zero-order hold), RK4 dynamics at 1 kHz.
"""

import dataclasses
import math

import numpy as np
import pytest

from apf_msgs_py.core import vehicle as vparams
from apf_msgs_py.core.vehicle import QuadrotorParams, vehicle_array
from quad_controller.core import controller as ctl
from quad_controller.core import params as cparams
from quad_controller.core.mixer import allocation_matrix
from quad_controller.core.params import ControllerParams
from quad_sim.core import dynamics as dyn

PRM = QuadrotorParams()
VP = PRM.as_array()
CTRL = ControllerParams()
CP = CTRL.as_array()
PHYSICS_DT_S = 1e-3
CONTROL_DT_S = 4e-3
MAX_TILT_RAD = np.deg2rad(30.0)
SETTLING_BAND = 0.05       # 5 % of the step
SETTLING_TIME_S = 1.6      # measured 1.17 s horizontal, 1.49 s vertical (K_v = 2 1/s)
YAW_TOLERANCE_RAD = np.deg2rad(0.5)


def _fly(state, t_end_s, v_sp=None, yaw_rate_sp=0.0, hold=None, cp=CP):
    """Closed loop; returns time (n,), states (n, 16), rotor commands (n, 4)."""
    yaw_ref = state[vparams.IPSI]
    n = round(t_end_s / CONTROL_DT_S)
    steps = round(CONTROL_DT_S / PHYSICS_DT_S)
    states = np.empty((n, vparams.STATE_SIZE))
    cmds = np.empty((n, 4))
    s = state
    for i in range(n):
        sp = ctl.hold_position_setpoint(cp, s, hold) if hold is not None else v_sp
        w, yaw_ref = ctl.control(cp, VP, s, sp, yaw_rate_sp, yaw_ref, CONTROL_DT_S)
        s = dyn.rk4_steps(s, w, VP, PHYSICS_DT_S, steps)
        states[i] = s
        cmds[i] = w
    return (np.arange(1, n + 1) * CONTROL_DT_S), states, cmds


def _settling_time(t, error, band):
    outside = np.nonzero(error > band)[0]
    return 0.0 if outside.size == 0 else t[outside[-1] + 1]


def _tilt(states):
    return np.arccos(np.cos(states[:, vparams.IPHI]) * np.cos(states[:, vparams.ITHETA]))


def test_controller_vehicle_estimate_defaults_to_the_simulated_vehicle():
    # One layout (apf_msgs_py.core.vehicle): the estimate packs every field it models at the
    # simulated vehicle's index, and the fields it leaves out (rotor radius, motor lag, drag) as 0.
    estimate = cparams.VehicleModel().as_array()
    truth = QuadrotorParams().as_array()
    modelled = [vparams.V_MASS, vparams.V_JXX, vparams.V_JYY, vparams.V_JZZ, vparams.V_ARM,
                vparams.V_THRUST_COEFF, vparams.V_DRAG_TORQUE_COEFF, vparams.V_MAX_ROTOR_SPEED,
                vparams.V_MIN_ROTOR_SPEED, vparams.V_GRAVITY]
    np.testing.assert_array_equal(estimate[modelled], truth[modelled])
    rest = np.setdiff1d(np.arange(vparams.VEHICLE_SIZE), modelled)
    np.testing.assert_array_equal(estimate[rest], 0.0)
    # An estimate set apart from the truth packs what it was given.
    heavier = cparams.VehicleModel(mass_kg=5.0).as_array()
    assert heavier[vparams.V_MASS] == 5.0


def test_controller_params_array_and_validation():
    arr = CTRL.as_array()
    assert arr.shape == (cparams.CONTROLLER_SIZE,)
    assert arr[cparams.C_MAX_TILT] == pytest.approx(MAX_TILT_RAD)
    for field in dataclasses.fields(ControllerParams):
        for bad in (0.0, -1.0, float('nan'), float('inf')):
            with pytest.raises(ValueError, match=field.name):
                ControllerParams(**{field.name: bad})
    with pytest.raises(ValueError, match='max_tilt_rad'):
        ControllerParams(max_tilt_rad=np.deg2rad(90.0))


def test_vehicle_array_validates():
    np.testing.assert_array_equal(vehicle_array(PRM), VP)
    with pytest.raises(ValueError, match='vehicle'):
        vehicle_array(np.zeros(5))
    bad = VP.copy()
    bad[vparams.V_MASS] = np.nan
    with pytest.raises(ValueError, match='vehicle'):
        vehicle_array(bad)


def _control_oracle(state, v_sp, yaw_rate_sp, yaw_ref, dt_s):
    """Plain numpy restatement of the cascade, valid where nothing saturates."""
    g, m = PRM.gravity_m_s2, PRM.mass_kg
    J = np.array([PRM.inertia_xx_kg_m2, PRM.inertia_yy_kg_m2, PRM.inertia_zz_kg_m2])
    a = CTRL.velocity_gain_1_s * (v_sp - state[vparams.VELOCITY])
    phi, theta, psi = state[vparams.EULER]
    omega = state[vparams.BODY_RATES]
    Rz = dyn.rotation_matrix(0.0, 0.0, psi)
    f = Rz.T @ (a + [0.0, 0.0, g])
    theta_d = math.atan2(f[0], f[2])
    phi_d = math.atan2(-f[1], math.hypot(f[0], f[2]))
    wn, zeta = CTRL.attitude_natural_freq_rad_s, CTRL.attitude_damping
    alpha = np.array([wn ** 2 * (phi_d - phi) - 2 * zeta * wn * omega[0],
                      wn ** 2 * (theta_d - theta) - 2 * zeta * wn * omega[1], 0.0])
    ref = yaw_ref + yaw_rate_sp * dt_s
    psi_dot = (math.sin(phi) * omega[1] + math.cos(phi) * omega[2]) / math.cos(theta)
    wy, zy = CTRL.yaw_natural_freq_rad_s, CTRL.yaw_damping
    alpha[2] = wy ** 2 * (ref - psi) + 2 * zy * wy * (yaw_rate_sp - psi_dot)
    tau = J * alpha + np.cross(omega, J * omega)
    T = m * f[2] / (math.cos(phi) * math.cos(theta))
    squared = np.linalg.solve(allocation_matrix(VP), np.concatenate([[T], tau]))
    saturated = (np.max(np.abs(alpha[:2])) > CTRL.max_angular_accel_rad_s2
                 or np.max(squared) > PRM.max_rotor_speed_rad_s ** 2 or np.min(squared) < 0.0)
    return np.sqrt(np.maximum(squared, 0.0)), ref, saturated


def test_control_matches_a_numpy_oracle_where_nothing_saturates():
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(200):
        s = dyn.initial_state([0.0, 0.0, 5.0], yaw_rad=rng.uniform(-3.0, 3.0))
        s[vparams.VELOCITY] = rng.normal(scale=0.3, size=3)
        s[vparams.EULER][:2] = rng.normal(scale=0.02, size=2)
        s[vparams.BODY_RATES] = rng.normal(scale=0.02, size=3)
        v_sp = s[vparams.VELOCITY] + rng.normal(scale=0.1, size=3)
        yaw_ref = s[vparams.IPSI] + rng.normal(scale=0.002)
        w, ref = ctl.control(CP, VP, s, v_sp, 0.02, yaw_ref, CONTROL_DT_S)
        w_oracle, ref_oracle, saturated = _control_oracle(s, v_sp, 0.02, yaw_ref, CONTROL_DT_S)
        assert ref == pytest.approx(ctl.wrap_angle(ref_oracle))
        if not saturated:
            np.testing.assert_allclose(w, w_oracle, rtol=1e-9)
            compared += 1
    assert compared > 100


def test_atan_of_ratio_is_atan2_to_a_few_ulp():
    """The controller's vectorisable atan2 (x > 0) against the library's."""
    rng = np.random.default_rng(6)
    ys = np.concatenate([rng.normal(scale=s, size=2000) for s in (1e-6, 0.1, 1.0, 10.0, 1e4)])
    xs = np.abs(rng.normal(scale=3.0, size=len(ys))) + 1e-3
    for y, x in zip(ys, xs, strict=True):
        want = math.atan2(y, x)
        assert ctl.atan_of_ratio(y, x) == pytest.approx(want, rel=4e-16, abs=1e-300)
    assert ctl.atan_of_ratio(0.0, 1.0) == 0.0
    assert ctl.atan_of_ratio(1.0, 1.0) == pytest.approx(math.pi / 4, rel=2e-16)
    assert ctl.atan_of_ratio(-math.inf, 1.0) == -math.pi / 2
    assert math.isnan(ctl.atan_of_ratio(math.nan, 1.0))


def test_wrap_angle_is_the_modulo():
    """Exactly ``(a + pi) % 2 pi - pi`` inside [-pi, pi), to rounding outside."""
    rng = np.random.default_rng(8)
    for a in rng.uniform(-math.pi, math.pi, 1000):
        assert ctl.wrap_angle(a) == (a + math.pi) % (2.0 * math.pi) - math.pi
    for a in rng.uniform(-50.0, 50.0, 1000):
        want = (a + math.pi) % (2.0 * math.pi) - math.pi
        assert ctl.wrap_angle(a) == pytest.approx(want, abs=1e-13)
        assert -math.pi <= ctl.wrap_angle(a) < math.pi


def test_hover_command_at_rest():
    s = dyn.initial_state([0.0, 0.0, 5.0], yaw_rad=2.0)
    w, ref = ctl.control(CP, VP, s, np.zeros(3), 0.0, 2.0, CONTROL_DT_S)
    np.testing.assert_allclose(w, PRM.hover_rotor_speed_rad_s, rtol=1e-12)
    assert ref == pytest.approx(2.0)


@pytest.mark.parametrize(('v_sp', 'yaw_rad'), [
    ((1.0, 0.0, 0.0), 0.0),
    ((0.0, 1.0, 0.0), 0.0),
    ((0.0, 0.0, 1.0), 0.0),
    ((0.0, 0.0, -1.0), 0.0),
    ((0.6, -0.8, 0.0), 0.0),
    ((1.0, 0.0, 0.0), np.deg2rad(60.0)),
    ((-0.6, 0.8, 0.0), np.deg2rad(-150.0)),
])
def test_unit_velocity_step_is_tracked(v_sp, yaw_rad):
    v_sp = np.array(v_sp)
    start = dyn.initial_state([0.0, 0.0, 5.0], yaw_rad=yaw_rad)
    t, states, cmds = _fly(start, 5.0, v_sp=v_sp)
    error = np.linalg.norm(states[:, vparams.VELOCITY] - v_sp, axis=1) / np.linalg.norm(v_sp)
    assert _settling_time(t, error, SETTLING_BAND) < SETTLING_TIME_S
    assert error[-1] < 1e-3
    # no overshoot beyond the band, no rotor at a limit, tilt well under the limit
    assert np.max(states[:, vparams.VELOCITY] @ v_sp) < 1.0 + SETTLING_BAND
    assert np.all(cmds < 0.99 * PRM.max_rotor_speed_rad_s)
    assert np.all(cmds > PRM.min_rotor_speed_rad_s)
    assert np.max(_tilt(states)) < MAX_TILT_RAD
    yaw_error = [ctl.wrap_angle(a - yaw_rad) for a in states[:, vparams.IPSI]]
    assert np.max(np.abs(yaw_error)) < YAW_TOLERANCE_RAD
    if v_sp[2] == 0.0:
        assert np.max(np.abs(states[:, vparams.IZ] - 5.0)) < 1e-3


def test_large_step_respects_the_tilt_limit():
    v_sp = np.array([20.0, 0.0, 0.0])
    cp = dataclasses.replace(CTRL, max_accel_m_s2=15.0, max_tilt_rad=np.deg2rad(25.0)).as_array()
    _, states, cmds = _fly(dyn.initial_state([0.0, 0.0, 5.0]), 3.0, v_sp=v_sp, cp=cp)
    assert np.max(_tilt(states)) < np.deg2rad(25.0) + np.deg2rad(1.0)
    assert np.all(np.isfinite(states))
    assert np.all(cmds <= PRM.max_rotor_speed_rad_s)


def test_yaw_rate_setpoint_is_tracked_through_the_wrap():
    yaw_rate = 0.5
    t_end_s = 8.0  # 4 rad: the reference wraps through +-pi
    _, states, _ = _fly(dyn.initial_state([0.0, 0.0, 5.0]), t_end_s, v_sp=np.zeros(3),
                        yaw_rate_sp=yaw_rate)
    assert ctl.wrap_angle(states[-1, vparams.IPSI] - yaw_rate * t_end_s) == pytest.approx(0.0,
                                                                                     abs=0.02)
    assert states[-1, vparams.IR] == pytest.approx(yaw_rate, abs=1e-3)
    np.testing.assert_allclose(states[:, vparams.POSITION], [[0.0, 0.0, 5.0]] * len(states),
                               atol=1e-3)


def test_hold_position_setpoint_is_a_speed_limited_p_loop():
    s = dyn.initial_state([1.0, 2.0, 3.0])
    near = ctl.hold_position_setpoint(CP, s, np.array([1.1, 2.0, 2.8]))
    np.testing.assert_allclose(near, CTRL.position_gain_1_s * np.array([0.1, 0.0, -0.2]))
    far = ctl.hold_position_setpoint(CP, s, np.array([11.0, 2.0, 3.0]))
    np.testing.assert_allclose(far, [CTRL.hold_max_speed_m_s, 0.0, 0.0])


def test_hold_position_keeps_the_vehicle_within_a_few_cm():
    hold = np.array([2.0, -1.0, 5.0])
    start = dyn.initial_state(hold)
    start[vparams.VELOCITY] = [0.05, -0.05, 0.02]  # a gust
    _, states, cmds = _fly(start, 10.0, hold=hold)
    deviation = np.linalg.norm(states[:, vparams.POSITION] - hold, axis=1)
    assert np.max(deviation) < 0.05
    assert deviation[-1] < 1e-3
    assert np.all(cmds < PRM.max_rotor_speed_rad_s)


def test_hold_position_returns_from_afar_at_the_hold_speed():
    hold = np.array([0.0, 0.0, 5.0])
    start = dyn.initial_state([3.0, 4.0, 5.0])
    _, states, _ = _fly(start, 15.0, hold=hold)
    speed = np.linalg.norm(states[:, vparams.VELOCITY], axis=1)
    assert np.max(speed) < CTRL.hold_max_speed_m_s * (1.0 + SETTLING_BAND)
    assert np.linalg.norm(states[-1, vparams.POSITION] - hold) < 0.01

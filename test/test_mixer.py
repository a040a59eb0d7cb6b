"""Mixer: allocation identities, torque signs against the rotor layout, saturation."""

import numpy as np
import pytest

from apf_msgs_py.core.vehicle import (
    IP,
    IQ,
    IR,
    IVZ,
    QuadrotorParams,
)
from quad_controller.core.mixer import (
    allocation_matrix,
    allocation_matrix_inverse,
    mix,
    rotor_speeds_to_wrench,
    unmix,
    wrench_to_rotor_speeds,
)
from quad_sim.core.dynamics import (
    derivative,
    initial_state,
    rk4_steps,
    rotation_matrix,
)

PRM = QuadrotorParams()
VP = PRM.as_array()
HOVER = PRM.hover_rotor_speed_rad_s
DELTA_RAD_S = 20.0


def test_allocation_matrix_times_inverse_is_identity():
    A = allocation_matrix(VP)
    G = allocation_matrix_inverse(VP)
    np.testing.assert_allclose(A @ G, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(G @ A, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(G, np.linalg.inv(A), rtol=1e-10, atol=1e-6)


def test_allocation_matrix_entries_match_the_stated_layout():
    b, d, k = PRM.thrust_coeff_n_s2, PRM.arm_length_m, PRM.drag_torque_coeff_n_m_s2
    expected = np.array([[b, b, b, b],
                         [0.0, d * b, 0.0, -d * b],
                         [-d * b, 0.0, d * b, 0.0],
                         [k, -k, k, -k]])
    np.testing.assert_allclose(allocation_matrix(VP), expected, rtol=1e-15)


def test_round_trip_inside_the_limits_against_a_linear_solve_oracle():
    # Only the inversion: this holds for any invertible A; the signs of A are checked against
    # the layout by hand in the tests below.
    rng = np.random.default_rng(7)
    A = allocation_matrix(VP)
    for _ in range(200):
        w = rng.uniform(600.0, 950.0, size=4)
        wrench = A @ (w ** 2)
        np.testing.assert_allclose(wrench_to_rotor_speeds(VP, wrench), w, rtol=1e-10)
        np.testing.assert_allclose(rotor_speeds_to_wrench(VP, w), wrench, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.sqrt(np.linalg.solve(A, wrench)), w, rtol=1e-9)


# --- the allocation against the '+' layout, written out by hand ------------------------------

# Rotor i's position in FLU (1 front, 2 left, 3 rear, 4 right) and its spin seen from above.
ROTOR_XY_M = {1: (PRM.arm_length_m, 0.0), 2: (0.0, PRM.arm_length_m),
              3: (-PRM.arm_length_m, 0.0), 4: (0.0, -PRM.arm_length_m)}
CLOCKWISE = {1: True, 2: False, 3: True, 4: False}


def _hand_wrench(rotor_speeds):
    """[T, tau_x, tau_y, tau_z] from first principles: each rotor pushes b w^2 along body +z at
    its arm (torque r x F), and its drag torque k w^2 turns the body against its spin (a
    clockwise rotor turns the body counter-clockwise, +z)."""
    wrench = np.zeros(4)
    for i, w in enumerate(rotor_speeds, start=1):
        f = PRM.thrust_coeff_n_s2 * w * w
        r = np.array([*ROTOR_XY_M[i], 0.0])
        wrench[0] += f
        wrench[1:3] += np.cross(r, [0.0, 0.0, f])[:2]
        wrench[3] += (1.0 if CLOCKWISE[i] else -1.0) * PRM.drag_torque_coeff_n_m_s2 * w * w
    return wrench


@pytest.mark.parametrize(('rotor', 'expected_signs'), [
    (1, (1.0, 0.0, -1.0, 1.0)),   # front: nose up (-pitch), clockwise: +yaw
    (2, (1.0, 1.0, 0.0, -1.0)),   # left: +roll, counter-clockwise: -yaw
    (3, (1.0, 0.0, 1.0, 1.0)),    # rear: nose down (+pitch), clockwise: +yaw
    (4, (1.0, -1.0, 0.0, -1.0)),  # right: -roll, counter-clockwise: -yaw
])
def test_each_rotor_alone_makes_the_wrench_of_its_place_and_spin(rotor, expected_signs):
    w_rad_s = 700.0
    speeds = np.zeros(4)
    speeds[rotor - 1] = w_rad_s
    f = PRM.thrust_coeff_n_s2 * w_rad_s ** 2
    magnitudes = np.array([f, PRM.arm_length_m * f, PRM.arm_length_m * f,
                           PRM.drag_torque_coeff_n_m_s2 * w_rad_s ** 2])
    expected = np.array(expected_signs) * magnitudes
    np.testing.assert_allclose(_hand_wrench(speeds), expected, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(unmix(PRM, speeds), expected, rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(rotor_speeds_to_wrench(VP, speeds), expected, rtol=1e-14,
                               atol=1e-18)


@pytest.mark.parametrize('wrench', [
    (PRM.mass_kg * PRM.gravity_m_s2, 0.0, 0.0, 0.0),
    (45.0, 0.8, 0.0, 0.0),
    (35.0, 0.0, -0.6, 0.0),
    (40.0, 0.0, 0.0, 0.08),
    (42.0, -0.5, 0.4, -0.05),
])
def test_mixer_speeds_give_the_wrench_through_the_hand_forward_map(wrench):
    speeds = wrench_to_rotor_speeds(VP, np.array(wrench))
    assert np.all((speeds > PRM.min_rotor_speed_rad_s) & (speeds < PRM.max_rotor_speed_rad_s))
    np.testing.assert_allclose(_hand_wrench(speeds), wrench, rtol=1e-10, atol=1e-12)


def test_hand_forward_map_agrees_with_the_mixer_on_random_speeds():
    rng = np.random.default_rng(8)
    for _ in range(100):
        w = rng.uniform(0.0, PRM.max_rotor_speed_rad_s, size=4)
        np.testing.assert_allclose(rotor_speeds_to_wrench(VP, w), _hand_wrench(w), rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(allocation_matrix(VP) @ w ** 2, _hand_wrench(w), rtol=1e-12,
                                   atol=1e-12)


def _rates_derivative(rotor_speeds):
    return derivative(initial_state([0.0, 0.0, 0.0]), np.asarray(rotor_speeds), VP)


def test_rotor_2_faster_rolls_left_side_up():
    # rotor 2 sits at +y: more thrust there is a positive torque about +x (FLU), which lifts
    # the left side (+y body axis gains +z in the world).
    w = np.array([HOVER, HOVER + DELTA_RAD_S, HOVER, HOVER])
    assert unmix(PRM, w)[1] > 0.0
    ds = _rates_derivative(w)
    assert ds[IP] > 0.0 and abs(ds[IQ]) < 1e-12 and abs(ds[IR]) > 0.0
    s = rk4_steps(initial_state([0.0, 0.0, 0.0]), w, VP, 1e-3, 200)
    R = rotation_matrix(s[6], s[7], s[8])
    assert R[2, 1] > 0.0  # body +y axis points up


def test_rotor_3_faster_than_rotor_1_pitches_nose_down():
    # rotor 3 at -x: torque (-d, 0, 0) x (0, 0, F) = (0, d F, 0), positive pitch about +y,
    # which in FLU turns the nose (+x) down.
    w = np.array([HOVER - DELTA_RAD_S, HOVER, HOVER + DELTA_RAD_S, HOVER])
    assert unmix(PRM, w)[2] > 0.0
    ds = _rates_derivative(w)
    assert ds[IQ] > 0.0 and abs(ds[IP]) < 1e-12
    s = rk4_steps(initial_state([0.0, 0.0, 0.0]), w, VP, 1e-3, 200)
    R = rotation_matrix(s[6], s[7], s[8])
    assert R[2, 0] < 0.0  # body +x axis points down


def test_clockwise_rotors_1_and_3_yaw_the_body_counter_clockwise():
    # rotors 1 and 3 spin clockwise seen from above; their reaction torque on the body is +z.
    w = np.array([HOVER + DELTA_RAD_S, HOVER - DELTA_RAD_S, HOVER + DELTA_RAD_S,
                  HOVER - DELTA_RAD_S])
    wrench = unmix(PRM, w)
    assert wrench[3] > 0.0 and abs(wrench[1]) < 1e-12 and abs(wrench[2]) < 1e-12
    assert _rates_derivative(w)[IR] > 0.0


def test_mixer_and_dynamics_agree_on_every_wrench_component():
    wrench = np.array([PRM.mass_kg * PRM.gravity_m_s2 * 1.1, 0.3, -0.2, 0.05])
    ds = _rates_derivative(wrench_to_rotor_speeds(VP, wrench))
    assert ds[IVZ] == pytest.approx(wrench[0] / PRM.mass_kg - PRM.gravity_m_s2, rel=1e-9)
    assert ds[IP] == pytest.approx(wrench[1] / PRM.inertia_xx_kg_m2, rel=1e-9)
    assert ds[IQ] == pytest.approx(wrench[2] / PRM.inertia_yy_kg_m2, rel=1e-9)
    assert ds[IR] == pytest.approx(wrench[3] / PRM.inertia_zz_kg_m2, rel=1e-9)


def test_hover_rotor_speed_gives_zero_acceleration():
    assert HOVER == pytest.approx(861.1, abs=0.1)
    ds = _rates_derivative(np.full(4, HOVER))
    np.testing.assert_allclose(ds, 0.0, atol=1e-12)
    hover_wrench = np.array([PRM.mass_kg * PRM.gravity_m_s2, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(wrench_to_rotor_speeds(VP, hover_wrench), HOVER, rtol=1e-12)


def test_output_is_clipped_to_the_rotor_limits():
    prm = QuadrotorParams(min_rotor_speed_rad_s=100.0)
    vp = prm.as_array()
    rng = np.random.default_rng(3)
    for _ in range(500):
        wrench = rng.normal(size=4) * np.array([200.0, 50.0, 50.0, 10.0])
        w = wrench_to_rotor_speeds(vp, wrench)
        assert np.all(w >= prm.min_rotor_speed_rad_s)
        assert np.all(w <= prm.max_rotor_speed_rad_s)


def test_yaw_gives_way_before_thrust_and_roll():
    T = 0.8 * PRM.max_thrust_n
    wrench = np.array([T, 1.0, 0.0, 5.0])  # 5 N m of yaw is far beyond the headroom
    got = rotor_speeds_to_wrench(VP, wrench_to_rotor_speeds(VP, wrench))
    assert got[0] == pytest.approx(T, rel=1e-9)
    assert got[1] == pytest.approx(1.0, rel=1e-9)
    assert got[2] == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < got[3] < 5.0


def test_roll_is_kept_and_thrust_gives_way_beyond_full_thrust():
    wrench = np.array([1.2 * PRM.max_thrust_n, 2.0, 0.0, 0.0])
    got = rotor_speeds_to_wrench(VP, wrench_to_rotor_speeds(VP, wrench))
    assert got[1] == pytest.approx(2.0, rel=1e-9)
    assert got[0] < PRM.max_thrust_n


def test_wrappers_validate_and_name_the_field():
    with pytest.raises(ValueError, match='wrench'):
        mix(PRM, [1.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='wrench'):
        mix(PRM, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='rotor_speeds'):
        unmix(PRM, [1.0, 0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match='vehicle'):
        mix(np.zeros(3), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(mix(VP, [PRM.mass_kg * PRM.gravity_m_s2, 0, 0, 0]), HOVER)

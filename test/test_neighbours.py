"""Neighbour terms of the planner core: other vehicles as moving obstacles, shared responsibility
in the safety filter, the right-hand rule that breaks the symmetric swap, determinism."""

from dataclasses import replace
import math

import numpy as np
import pytest

from apf_msgs_py.core.obstacles import ObstacleSet, sphere
from apf_planner.core.fields import (
    NB_COLS,
    Method,
    as_neighbours,
    command,
    command_with_neighbours,
    evaluate_command,
    with_neighbours,
)
from apf_planner.core.params import ApfParams
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    RobustPlanner,
    _closing_limit,
    neighbour_limit,
    robust_command,
    robust_command_swarm,
    safety_filter,
    swarm_safety_filter,
)

PRM = ApfParams()
A = PRM.as_array()
RADIUS = 0.48
NO_ROWS = np.zeros((0, 16))
NO_VERTS = np.zeros((0, 2))


def nb(x, y, z=2.0, vx=0.0, vy=0.0, vz=0.0, radius=RADIUS):
    return np.array([[x, y, z, vx, vy, vz, radius]])


def fresh():
    return np.full(R_SIZE, np.nan), np.zeros((MAX_PATH, PATH_COLS))


def share(h):
    """One vehicle's share of the room h: w tau + w^2 / (2 a) = h / 2."""
    a, tau = PRM.robust_brake_accel_m_s2, PRM.robust_response_s
    return a * (math.sqrt(tau * tau + h / a) - tau)


# --- neighbours as obstacles -------------------------------------------------------------------

def test_neighbours_are_moving_spheres_of_their_radius():
    rows = with_neighbours(NO_ROWS, nb(1.0, 2.0, 3.0, vx=0.5))
    expected = sphere((1.0, 2.0, 3.0), RADIUS, velocity=(0.5, 0.0, 0.0)).row
    assert np.array_equal(rows[0], expected)


@pytest.mark.parametrize('method', list(Method))
def test_every_method_accepts_neighbours(method):
    p, goal = np.array([0.0, 0.0, 2.0]), np.array([1.5, 0.0, 2.0])
    obstacle = ObstacleSet.of([sphere((1.2, 0.8, 2.0), RADIUS)])
    with_nb = evaluate_command(method, PRM, p, goal, ObstacleSet.of([]), nb(1.2, 0.8))
    assert np.array_equal(with_nb, evaluate_command(method, PRM, p, goal, obstacle))
    assert with_nb[1] < evaluate_command(method, PRM, p, goal, ObstacleSet.of([]))[1] == 0.0


def test_as_neighbours_validates():
    with pytest.raises(ValueError, match='shape'):
        as_neighbours(np.zeros((2, 6)))
    with pytest.raises(ValueError, match='finite'):
        as_neighbours(nb(math.nan, 0.0))
    with pytest.raises(ValueError, match='radii'):
        as_neighbours(nb(0.0, 0.0, radius=-1.0))
    assert as_neighbours(np.zeros((0, NB_COLS))).shape == (0, NB_COLS)


def test_no_neighbours_is_the_single_vehicle_command_bit_for_bit():
    p, goal = np.array([0.0, 0.3, 2.0]), np.array([6.0, 0.0, 2.0])
    rows = ObstacleSet.of([sphere((3.0, 0.0, 2.0), 0.5)]).rows
    s1, path1 = fresh()
    s2, path2 = fresh()
    for k in range(20):
        v1 = robust_command(A, s1, path1, 0.02 * k, p, goal, rows, NO_VERTS)
        v2 = robust_command_swarm(A, s2, path2, 0.02 * k, p, goal, rows, NO_VERTS,
                                  np.zeros((0, NB_COLS)))
        assert np.array_equal(v1, v2)
    assert np.array_equal(command_with_neighbours(3, A, p, goal, rows, NO_VERTS,
                                                  np.zeros((0, NB_COLS))),
                          command(3, A, p, goal, rows, NO_VERTS))


# --- shared responsibility ---------------------------------------------------------------------

@pytest.mark.parametrize('h', [0.5, 2.0, 4.0])
def test_each_vehicle_of_a_pair_answers_for_half_the_room(h):
    d = h + RADIUS + PRM.robust_safety_radius_m
    w = share(h)
    # The neighbour, straight ahead, closes at its own share; this vehicle asks for full speed.
    v = np.array([PRM.max_speed_m_s, 0.0, 0.0])
    swarm_safety_filter(A, np.array([0.0, 0.0, 2.0]), np.array([20.0, 0.0, 2.0]), v, NO_ROWS,
                        NO_VERTS, nb(d, 0.0, vx=-w))
    assert v[0] == pytest.approx(w, rel=1e-9)
    # Together the two stop within the room: each one's stopping distance is half of it.
    tau, a = PRM.robust_response_s, PRM.robust_brake_accel_m_s2
    assert 2.0 * (w * tau + w * w / (2.0 * a)) == pytest.approx(h, rel=1e-9)
    # Treating the neighbour as an obstacle moving at its velocity would take the whole room
    # on each side: this vehicle alone would close at less than its share.
    u = np.array([PRM.max_speed_m_s, 0.0, 0.0])
    obstacle = ObstacleSet.of([sphere((d, 0.0, 2.0), RADIUS, velocity=(-w, 0.0, 0.0))])
    safety_filter(A, np.array([0.0, 0.0, 2.0]), np.array([20.0, 0.0, 2.0]), u, obstacle.rows,
                  obstacle.vertices)
    full = _closing_limit(h, PRM.robust_brake_accel_m_s2, PRM.robust_response_s)
    assert u[0] == pytest.approx(full - w, rel=1e-9) and u[0] < v[0]


def test_a_neighbour_faster_than_its_share_leaves_the_rest_to_this_vehicle():
    h = 2.0
    w = share(h)
    assert neighbour_limit(A, h, 0.0) == pytest.approx(-w)  # one that holds still: own share
    assert neighbour_limit(A, h, w) == pytest.approx(-w)     # one that shares: own share
    assert neighbour_limit(A, h, 3.0 * w) == pytest.approx(w)  # must move away at w
    assert neighbour_limit(A, h, -1.0) == pytest.approx(-w)   # one moving away: own share
    # Inside the margin both move apart, each at half the single-vehicle rate; from a neighbour
    # that does not move this vehicle moves away at the whole rate.
    rate = -_closing_limit(-0.2, PRM.robust_brake_accel_m_s2, PRM.robust_response_s)
    assert neighbour_limit(A, -0.2, -0.5 * rate) == pytest.approx(0.5 * rate)
    assert neighbour_limit(A, -0.2, 0.0) == pytest.approx(rate)


# --- symmetry breaking -------------------------------------------------------------------------

def test_head_on_pair_both_keep_right_mirror_exactly():
    pa, ga = np.array([-2.0, 0.0, 2.0]), np.array([6.0, 0.0, 2.0])
    pb, gb = np.array([2.0, 0.0, 2.0]), np.array([-6.0, 0.0, 2.0])
    va = robust_command_swarm(A, *fresh(), 0.0, pa, ga, NO_ROWS, NO_VERTS, nb(2.0, 0.0))
    vb = robust_command_swarm(A, *fresh(), 0.0, pb, gb, NO_ROWS, NO_VERTS, nb(-2.0, 0.0))
    assert va[1] < -0.1  # heading +x, its right is -y
    assert vb[1] > 0.1   # heading -x, its right is +y
    assert va[0] == -vb[0] and va[1] == -vb[1]
    off = replace(PRM, robust_right_hand_m_s=0.0).as_array()
    v0 = robust_command_swarm(off, *fresh(), 0.0, pa, ga, NO_ROWS, NO_VERTS, nb(2.0, 0.0))
    assert v0[1] == 0.0  # without the rule the symmetric pair has nothing to turn by


def test_no_turn_for_a_neighbour_behind_or_out_of_range():
    p, goal = np.array([0.0, 0.0, 2.0]), np.array([6.0, 0.0, 2.0])
    behind = robust_command_swarm(A, *fresh(), 0.0, p, goal, NO_ROWS, NO_VERTS, nb(-2.0, 0.0))
    far = robust_command_swarm(A, *fresh(), 0.0, p, goal, NO_ROWS, NO_VERTS, nb(12.0, 0.0))
    assert behind[1] == 0.0 and far[1] == 0.0


def _pair_flight(apf, steps=600, dt=0.02, tau=0.5, speed=2.0, gap=6.0):
    """Two vehicles head on, each with its own planner hearing the other's last state; a
    first-order velocity lag of ``tau`` with the controller's 4 m/s^2 limit stands in for the
    vehicle. Starts already closing at ``2 speed``. Returns (positions (steps, 2, 3),
    velocities)."""
    p = np.array([[-gap / 2, 0.0, 2.0], [gap / 2, 0.0, 2.0]])
    v = np.array([[speed, 0.0, 0.0], [-speed, 0.0, 0.0]])
    goals = np.array([[8.0, 0.0, 2.0], [-8.0, 0.0, 2.0]])
    planners = [RobustPlanner(), RobustPlanner()]
    ps = np.empty((steps, 2, 3))
    for k in range(steps):
        heard = [np.array([[*p[1 - i], *v[1 - i], RADIUS]]) for i in range(2)]
        sp = [planners[i].command(apf, k * dt, p[i], goals[i], ObstacleSet.of([]), heard[i])
              for i in range(2)]
        for i in range(2):
            acc = (sp[i] - v[i]) / tau
            n = np.linalg.norm(acc)
            if n > 4.0:
                acc *= 4.0 / n
            v[i] = v[i] + acc * dt
            p[i] = p[i] + v[i] * dt
        ps[k] = p
    return ps


def test_head_on_pair_at_closing_speed_keeps_its_separation_and_passes():
    ps = _pair_flight(PRM)
    sep = np.linalg.norm(ps[:, 0] - ps[:, 1], axis=1)
    assert sep.min() > 2.0 * RADIUS
    assert np.linalg.norm(ps[-1, 0] - [8.0, 0.0, 2.0]) < 0.2
    assert np.linalg.norm(ps[-1, 1] - [-8.0, 0.0, 2.0]) < 0.2


def test_without_the_rule_the_pair_keeps_apart_but_deadlocks():
    ps = _pair_flight(replace(PRM, robust_right_hand_m_s=0.0), steps=300)
    sep = np.linalg.norm(ps[:, 0] - ps[:, 1], axis=1)
    assert sep.min() > 2.0 * RADIUS
    assert ps[-1, 0, 0] < 0.0 < ps[-1, 1, 0]  # neither has got past the other


def test_pair_flight_repeats_exactly():
    assert np.array_equal(_pair_flight(PRM, steps=200), _pair_flight(PRM, steps=200))

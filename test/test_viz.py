"""apf_planner.viz without DDS: the path buffer, the influence rings and the planner markers.

The rings are checked against the planner's own geometry: every ring point must lie at the
influence radius from the obstacle's surface, as :func:`obstacle_distance` measures it.
"""

import math

from geometry_msgs.msg import Quaternion
import numpy as np
import pytest
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.core import obstacles as geo
from apf_planner import viz
from apf_planner.core import fields, rings
from apf_planner.core.params import ApfParams

STAMP = conv.s_to_stamp(3.25)
IDENTITY = Quaternion(w=1.0)
R_O_M = 4.0
GOAL_TOLERANCE_M = 0.1
RING_TOL_M = 1e-9
# Polyline chords of an arc of radius r and step ARC_STEP_RAD sag by r (1 - cos(step / 2)); the
# largest ring radius of the scene is 5 m.
RING_SAG_M = 5.0 * (1.0 - math.cos(0.5 * rings.ARC_STEP_RAD))
# Where the ring of the narrow notch bridges a fold with one segment, the segment may pass up to
# about one arc step (r_O times the step angle) outside the true ring.
RING_BRIDGE_M = R_O_M * rings.ARC_STEP_RAD
NARROW_NOTCH = 4
VEHICLE = np.array([0.5, 3.0, 2.0])
GOAL = np.array([2.0, -2.0, 2.0])


def scene() -> geo.ObstacleSet:
    """One obstacle of each kind, within reach of the vehicle's altitude."""
    return geo.ObstacleSet.of([
        geo.cylinder((-0.8, 0.8), 0.0),                                  # the paper's point
        geo.cylinder((6.0, 0.0), 0.5, 0.0, 1.0),                         # bounded, below
        geo.sphere((0.0, 8.0, 3.0), 1.0),
        geo.box((-6.0, 2.0, 1.0), (1.0, 2.0, 2.0), np.deg2rad(30.0)),
        geo.prism([(0.0, -8.0), (2.0, -8.0), (2.0, -6.0), (1.0, -7.0), (0.0, -6.0)],
                  0.0, 4.0),                                             # narrow notch
        geo.prism(L_SHAPE, 0.0, 4.0),                                    # wide reflex corner
    ])


# An L whose reflex corner (10, -10) is far from its other corners, so the ring has its exact
# miter point there.
L_SHAPE = [(0.0, -20.0), (20.0, -20.0), (20.0, -10.0), (10.0, -10.0), (10.0, 0.0), (0.0, 0.0)]
N_SCENE = 6


def ring_distances(obstacles: geo.ObstacleSet, i: int, ring: np.ndarray, z_m: float
                   ) -> np.ndarray:
    return np.array([geo.obstacle_distance(obstacles.rows, obstacles.vertices, i, x, y, z_m)[0]
                     for x, y in ring])


# --- rings -----------------------------------------------------------------------------------

@pytest.mark.parametrize('index', range(N_SCENE))
@pytest.mark.parametrize('z_m', [2.0, 3.5])
def test_ring_points_lie_at_the_influence_radius(index, z_m):
    obstacles = scene()
    ring = viz.influence_ring(obstacles, index, z_m, R_O_M)
    assert len(ring) >= 8
    d = ring_distances(obstacles, index, ring, z_m)
    np.testing.assert_allclose(d, R_O_M, atol=RING_TOL_M)


def test_reflex_corner_gets_its_miter_point():
    ring = viz.influence_ring(scene(), 5, 2.0, R_O_M)
    miter = np.array([10.0 + R_O_M, -10.0 + R_O_M])
    assert np.min(np.linalg.norm(ring - miter, axis=1)) < RING_TOL_M


@pytest.mark.parametrize('index', range(N_SCENE))
def test_ring_is_closed_around_the_obstacle_without_gaps(index):
    """Chord midpoints stay between the arc sag and r_O: the polyline follows the level set."""
    obstacles, z_m = scene(), 2.0
    ring = viz.influence_ring(obstacles, index, z_m, R_O_M)
    mid = 0.5 * (ring + np.roll(ring, -1, axis=0))
    d = ring_distances(obstacles, index, mid, z_m)
    assert np.all(d <= R_O_M + (RING_BRIDGE_M if index == NARROW_NOTCH else RING_TOL_M))
    assert np.all(d >= R_O_M - RING_SAG_M)


def test_ring_shrinks_above_a_bounded_obstacle_and_vanishes_out_of_reach():
    obstacles = geo.ObstacleSet.of([geo.cylinder((0.0, 0.0), 0.5, 0.0, 1.0)])
    beside = viz.influence_ring(obstacles, 0, 0.5, R_O_M)
    above = viz.influence_ring(obstacles, 0, 1.0 + 3.0, R_O_M)
    np.testing.assert_allclose(np.linalg.norm(beside, axis=1), 0.5 + R_O_M)
    np.testing.assert_allclose(np.linalg.norm(above, axis=1), 0.5 + math.sqrt(R_O_M**2 - 9.0))
    assert viz.influence_ring(obstacles, 0, 1.0 + R_O_M + 0.01, R_O_M).shape == (0, 2)
    sphere = geo.ObstacleSet.of([geo.sphere((0.0, 0.0, 0.0), 1.0)])
    assert viz.influence_ring(sphere, 0, 1.0 + R_O_M + 0.01, R_O_M).shape == (0, 2)


def test_zero_offset_ring_is_the_footprint():
    obstacles = scene()
    np.testing.assert_allclose(viz.influence_ring(obstacles, 4, 2.0, 0.0),
                               obstacles.vertices[:5])
    box = viz.influence_ring(obstacles, 3, 1.0, 0.0)
    assert box.shape == (4, 2)
    np.testing.assert_allclose(ring_distances(obstacles, 3, box, 1.0), 0.0, atol=1e-12)


# --- markers ---------------------------------------------------------------------------------

def terms_at(p: np.ndarray, obstacles: geo.ObstacleSet) -> viz.VelocityTerms:
    prm = ApfParams()
    att, rep = fields.evaluate_velocity_terms('new', prm, p, GOAL, obstacles)
    return viz.VelocityTerms(att, rep, fields.evaluate_command('new', prm, p, GOAL, obstacles))


def markers_for(goal, terms, obstacles=None):  # noqa: ANN001, ANN201
    obstacles = scene() if obstacles is None else obstacles
    return viz.planner_markers(STAMP, VEHICLE, goal, obstacles, R_O_M, GOAL_TOLERANCE_M, terms,
                               viz.state_text('TRACKING', 'new', 5.2, 1.25))


def by_ns(array) -> dict[str, list[Marker]]:  # noqa: ANN001
    out: dict[str, list[Marker]] = {}
    for m in array.markers[1:]:
        out.setdefault(m.ns, []).append(m)
    return out


def test_markers_frames_stamps_and_count():
    obstacles = scene()
    array = markers_for(GOAL, terms_at(VEHICLE, obstacles), obstacles)
    # DELETEALL, goal, one ring per obstacle, three arrows, the text.
    assert len(array.markers) == 1 + 1 + len(obstacles) + 3 + 1
    assert array.markers[0].action == Marker.DELETEALL
    for m in array.markers:
        assert m.header.frame_id == names.WORLD_FRAME
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (STAMP.sec, STAMP.nanosec)
    groups = by_ns(array)
    assert sorted(groups) == sorted([viz.NS_GOAL, viz.NS_INFLUENCE, viz.NS_ATTRACTIVE,
                                     viz.NS_REPULSIVE, viz.NS_COMMAND, viz.NS_STATE])
    assert [m.id for m in groups[viz.NS_INFLUENCE]] == list(range(len(obstacles)))
    keys = [(m.ns, m.id) for m in array.markers[1:]]
    assert len(keys) == len(set(keys))
    assert all(m.action == Marker.ADD for m in array.markers[1:])


def test_arrows_end_at_p_plus_each_term():
    obstacles = scene()
    terms = terms_at(VEHICLE, obstacles)
    assert np.linalg.norm(terms.repulsive) > 0.01   # the vehicle is inside an influence ring
    groups = by_ns(markers_for(GOAL, terms, obstacles))
    for ns, vector in ((viz.NS_ATTRACTIVE, terms.attractive), (viz.NS_REPULSIVE, terms.repulsive),
                       (viz.NS_COMMAND, terms.command)):
        (arrow,) = groups[ns]
        assert arrow.type == Marker.ARROW
        start, end = ([q.x, q.y, q.z] for q in arrow.points)
        np.testing.assert_allclose(start, VEHICLE)
        np.testing.assert_allclose(end, VEHICLE + vector)
    # The command is the saturated sum of the other two.
    total = terms.attractive + terms.repulsive
    np.testing.assert_allclose(terms.command,
                               total * min(1.0, ApfParams().max_speed_m_s / np.linalg.norm(total)))


def test_goal_sphere_rings_and_text():
    obstacles = scene()
    groups = by_ns(markers_for(GOAL, terms_at(VEHICLE, obstacles), obstacles))
    (goal,) = groups[viz.NS_GOAL]
    assert goal.type == Marker.SPHERE
    np.testing.assert_allclose([goal.pose.position.x, goal.pose.position.y,
                                goal.pose.position.z], GOAL)
    assert goal.scale.x == goal.scale.y == goal.scale.z == 2.0 * GOAL_TOLERANCE_M
    for ring in groups[viz.NS_INFLUENCE]:
        assert ring.type == Marker.LINE_STRIP
        pts = np.array([[q.x, q.y, q.z] for q in ring.points])
        np.testing.assert_array_equal(pts[0], pts[-1])           # closed
        np.testing.assert_allclose(pts[:, 2], VEHICLE[2])        # at the vehicle's altitude
    (text,) = groups[viz.NS_STATE]
    assert text.type == Marker.TEXT_VIEW_FACING
    assert 'TRACKING (new)' in text.text and '5.20 m to goal' in text.text
    assert 'clearance 1.25 m' in text.text
    assert text.pose.position.z > VEHICLE[2]


def test_without_goal_no_goal_and_no_arrows():
    array = markers_for(None, None)
    groups = by_ns(array)
    assert viz.NS_GOAL not in groups and viz.NS_COMMAND not in groups
    assert array.markers[0].action == Marker.DELETEALL
    assert len(groups[viz.NS_INFLUENCE]) == len(scene())


def test_zero_term_gets_no_arrow():
    far = geo.ObstacleSet.of([geo.cylinder((50.0, 50.0), 0.0)])
    terms = terms_at(VEHICLE, far)
    np.testing.assert_array_equal(terms.repulsive, 0.0)
    groups = by_ns(markers_for(GOAL, terms, far))
    assert viz.NS_REPULSIVE not in groups
    assert viz.NS_ATTRACTIVE in groups and viz.NS_COMMAND in groups
    # The ring is drawn however far the obstacle is (every obstacle gets its ring): the pole's
    # footprint, a point, grown by the influence radius.
    (ring,) = groups[viz.NS_INFLUENCE]
    assert ring.id == 0
    pts = np.array([[q.x, q.y, q.z] for q in ring.points])
    np.testing.assert_allclose(np.hypot(pts[:, 0] - 50.0, pts[:, 1] - 50.0), R_O_M, rtol=1e-12)


def test_escape_path_is_drawn_while_followed():
    escape = np.array([[0.0, 0.0, 2.0], [1.0, 0.5, 2.0], [2.0, 2.0, 2.0]])
    obstacles = scene()
    terms = terms_at(VEHICLE, obstacles)
    with_path = by_ns(viz.planner_markers(STAMP, VEHICLE, GOAL, obstacles, R_O_M,
                                          GOAL_TOLERANCE_M, terms, '', escape))
    (line,) = with_path[viz.NS_ESCAPE]
    assert line.type == Marker.LINE_STRIP and line.header.frame_id == names.WORLD_FRAME
    np.testing.assert_allclose([[q.x, q.y, q.z] for q in line.points], escape)
    assert viz.NS_ESCAPE not in by_ns(markers_for(GOAL, terms, obstacles))
    single = viz.planner_markers(STAMP, VEHICLE, GOAL, obstacles, R_O_M, GOAL_TOLERANCE_M,
                                 terms, '', escape[:1])
    assert viz.NS_ESCAPE not in by_ns(single)


def test_state_text_leaves_out_unknown_numbers():
    assert viz.state_text('IDLE', 'khatib', math.nan, math.inf) == 'IDLE (khatib)'


# --- path ------------------------------------------------------------------------------------

def test_path_is_decimated_by_distance():
    step_m = 0.125                            # samples 1/64 m apart: exact in binary
    path = viz.DecimatedPath(min_step_m=step_m, max_poses=100)
    kept = [path.add(STAMP, np.array([k / 64.0, 0.0, 2.0]), IDENTITY) for k in range(81)]
    assert sum(kept) == 11                    # every eighth sample, the first included
    np.testing.assert_array_equal(path.positions()[:, 0], step_m * np.arange(11))
    assert not path.add(STAMP, np.array([1.25, 0.1, 2.0]), IDENTITY)   # hovering adds nothing


def test_path_is_bounded_and_keeps_the_newest():
    max_poses = 50
    path = viz.DecimatedPath(min_step_m=0.0, max_poses=max_poses)
    for k in range(3 * max_poses):
        path.add(conv.s_to_stamp(0.02 * k), np.array([float(k), 0.0, 2.0]), IDENTITY)
    assert len(path) == max_poses
    msg = path.message(STAMP)
    assert len(msg.poses) == max_poses
    assert msg.header.frame_id == names.WORLD_FRAME
    assert all(p.header.frame_id == names.WORLD_FRAME for p in msg.poses)
    assert msg.poses[0].pose.position.x == 2 * max_poses
    assert msg.poses[-1].pose.position.x == 3 * max_poses - 1
    assert msg.poses[-1].pose.orientation.w == 1.0


# --- parameters ------------------------------------------------------------------------------

def test_viz_params_refuse_out_of_range():
    for bad in ({'rate_hz': 0.0}, {'rate_hz': math.nan}, {'path_rate_hz': 200.0},
                {'path_min_step_m': -0.1},
                {'path_max_poses': 1}):
        with pytest.raises(ValueError, match='viz'):
            viz.VizParams(**bad)


def test_update_viz_params():
    current = viz.VizParams()
    same, reason = viz.update_viz_params(current, [Parameter('apf.max_speed_m_s', value=1.0)])
    assert same is current and reason == ''
    new, reason = viz.update_viz_params(current, [Parameter('viz.enabled', value=False),
                                                  Parameter('viz.rate_hz', value=5.0)])
    assert reason == '' and new == viz.VizParams(enabled=False, rate_hz=5.0)
    assert viz.update_viz_params(current, [Parameter('viz.path_rate_hz', value=0.0)])[0] is None
    refused, reason = viz.update_viz_params(current, [Parameter('viz.path_max_poses', value=1)])
    assert refused is None and 'path_max_poses' in reason


def test_a_vehicles_markers_carry_its_namespace() -> None:
    obstacles = scene()
    plain = viz.planner_markers(STAMP, VEHICLE, GOAL, obstacles, R_O_M, GOAL_TOLERANCE_M, None,
                                'TRACKING')
    named = viz.planner_markers(STAMP, VEHICLE, GOAL, obstacles, R_O_M, GOAL_TOLERANCE_M, None,
                                'TRACKING', vehicle='uav2')
    assert named.markers[0].action == Marker.DELETEALL and named.markers[0].ns == ''
    assert [m.ns for m in named.markers[1:]] == [f'uav2/{m.ns}' for m in plain.markers[1:]]
    assert named.markers[-1].text == 'uav2 TRACKING'

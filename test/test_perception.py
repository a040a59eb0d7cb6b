"""apf_experiments.sim.perception (the runner on the LiDAR) and apf_planner.perception (the
planner node's cloud input), without DDS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_experiments.sim.perception import Perception, fly_lidar, scan_every
from apf_experiments.sim.runner import FlightSetup
from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.point_clouds import cloud_from_points
from apf_planner.core.fields import Method
from apf_planner.core.local_map import LocalMap, MapParams, cloud_image, image_of_ranges
from apf_planner.perception import CloudInput, ObstacleSourceParams
from quad_sim.core.dynamics import rotation_matrix
from quad_sim.core.lidar import Lidar
from quad_sim.core.scenario import paper_suite

SCENE = geo.ObstacleSet.of([geo.sphere([4.0, 1.0, 2.5], 1.0), geo.cylinder([-3.0, 2.0], 0.5),
                            geo.box([0.0, -5.0, 1.0], [2.0, 1.0, 2.0], 0.4)])


def test_the_organized_image_is_the_image_of_the_binned_cloud() -> None:
    spec = LidarSpec()
    rot = rotation_matrix(0.2, -0.1, 0.7)
    origin = np.array([0.5, 0.5, 2.0])
    lidar = Lidar(spec)
    ranges = lidar.ranges(SCENE, 0.0, origin, rot, 5)
    cloud = lidar.points(SCENE, 0.0, origin, rot, 5) @ rot.T + origin
    mp = MapParams().as_array()
    binned = cloud_image(mp, spec.as_array(), cloud, origin, rot)
    direct = image_of_ranges(mp, spec.as_array(), ranges)
    np.testing.assert_allclose(binned, direct, rtol=0.0, atol=1e-9)


def test_a_paper_flight_on_the_lidar_reaches_its_goal_and_repeats_exactly() -> None:
    sc = next(s for s in paper_suite() if s.name == 'table_viii')
    test = sc.tests[0]
    setup = FlightSetup(method=Method.ROBUST, time_limit_s=sc.time_limit_s, record_every_s=0.0)
    a = fly_lidar(test.start, test.goal, sc.obstacles, setup)
    b = fly_lidar(test.start, test.goal, sc.obstacles, setup)
    assert a.outcome is Outcome.REACHED and a.min_clearance_m > 0.68
    assert a.time_to_goal_s == b.time_to_goal_s and a.min_clearance_m == b.min_clearance_m


def test_perception_and_scan_rate_are_checked() -> None:
    with pytest.raises(ValueError, match='perception must be one of'):
        Perception('radar')
    assert scan_every(LidarSpec(), FlightSetup()) == 25
    with pytest.raises(ValueError, match='must divide'):
        scan_every(LidarSpec(rate_hz=7.0), FlightSetup())


def _input(source: str = 'points') -> tuple[CloudInput, list[str]]:
    refused: list[str] = []
    clouds = CloudInput(ObstacleSourceParams(source=source), LocalMap(),
                        lambda key, text: refused.append(text))
    return clouds, refused


def test_a_body_cloud_is_placed_with_the_odometry_of_its_stamp() -> None:
    clouds, refused = _input()
    euler = np.array([0.0, 0.0, math.pi / 2])
    p = np.array([1.0, 2.0, 2.0])
    rot = conv.rotation_body_to_world(*euler)
    body = Lidar().points(SCENE, 0.0, p, rot, 0)
    clouds.on_cloud(cloud_from_points(body, conv.ns_to_stamp(100_000_000)))
    assert clouds.map.cells == 0                       # held: its odometry has not come
    assert clouds.wants(100_000_000)
    clouds.on_pose(100_000_000, p, euler, 0.0)
    assert clouds.map.cells > 50 and not refused
    truth = np.min(geo.surface_distances(SCENE.rows, SCENE.vertices, p)[0])
    field, hard = clouds.obstacle_sets(geo.ObstacleSet.empty(), p, 10.0)
    seen = min(np.linalg.norm(field.rows[:, 1:4] - p, axis=1))
    assert seen == pytest.approx(truth, abs=0.1)       # placed where the obstacles are
    assert clouds.map_state(0.1) == ('ok', pytest.approx(0.0))
    assert clouds.map_state(0.7)[0] == 'stale'


def test_stale_clouds_and_bad_frames_are_refused_and_the_map_kept() -> None:
    clouds, refused = _input()
    clouds.on_pose(2_000_000_000, np.array([0.0, 0.0, 2.0]), np.zeros(3), 0.0)
    clouds.on_cloud(cloud_from_points(np.ones((5, 3)), conv.ns_to_stamp(1_000_000_000)))
    clouds.on_pose(2_020_000_000, np.array([0.0, 0.0, 2.0]), np.zeros(3), 0.0)
    assert any('older than the newest odometry' in r for r in refused)
    bad = cloud_from_points(np.ones((5, 3)), conv.ns_to_stamp(2_020_000_000), 'map')
    clouds.on_cloud(bad)
    assert any('frame' in r for r in refused)
    assert clouds.map.cells == 0 and clouds.map_state(2.02)[0] == 'empty'


def test_markers_only_is_today_and_both_is_the_union() -> None:
    markers = geo.ObstacleSet.of([geo.sphere([9.0, 9.0, 2.0], 0.5)])
    off, _ = _input('markers')
    assert off.obstacle_sets(markers, np.zeros(3), 4.0) == (markers, markers)
    assert off.map_state(0.0)[0] == 'off'
    both, _ = _input('both')
    p = np.array([0.0, 0.0, 2.0])
    cloud = cloud_from_points(Lidar().points(SCENE, 0.0, p, np.eye(3), 0), conv.ns_to_stamp(0),
                              names.BODY_FRAME)
    both.on_cloud(cloud)
    both.on_pose(0, p, np.zeros(3), 0.0)
    field, hard = both.obstacle_sets(markers, p, 100.0)
    assert len(field) == 1 + both.map.clusters and len(hard) > len(markers)
    np.testing.assert_array_equal(field.rows[0], markers.rows[0])


def test_points_only_reads_no_marker() -> None:
    # A marker on the vehicle's path: ``obstacles.source: points`` must not avoid it. Before
    # any cloud the planner sees nothing; after one, exactly the map's clusters and cells.
    markers = geo.ObstacleSet.of([geo.sphere([1.0, 0.0, 2.0], 0.5)])
    p = np.array([0.0, 0.0, 2.0])
    clouds, _ = _input('points')
    field, hard = clouds.obstacle_sets(markers, p, 100.0)
    assert len(field) == 0 and len(hard) == 0
    cloud = cloud_from_points(Lidar().points(SCENE, 0.0, p, np.eye(3), 0), conv.ns_to_stamp(0),
                              names.BODY_FRAME)
    clouds.on_cloud(cloud)
    clouds.on_pose(0, p, np.zeros(3), 0.0)
    field, hard = clouds.obstacle_sets(markers, p, 100.0)
    assert len(field) == clouds.map.clusters > 0
    assert len(hard) == len(clouds.map.hard_set())
    assert not any(np.array_equal(row, markers.rows[0]) for row in (*field.rows, *hard.rows))

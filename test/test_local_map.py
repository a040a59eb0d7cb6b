"""apf_planner.core.local_map: clearing along beams, decay, bounds, clusters, and the repulsion
of a dense cloud of one cylinder against the cylinder given as a shape."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_planner.core.fields import Method, evaluate_velocity_terms
from apf_planner.core.local_map import LocalMap, MapParams, validate_cloud
from apf_planner.core.params import ApfParams
from quad_sim.core.lidar import Lidar

SPEC = LidarSpec()
EYE = np.eye(3)


def scan_world(lidar: Lidar, obstacles: geo.ObstacleSet, origin: object, k: int = 0
               ) -> np.ndarray:
    o = np.asarray(origin, dtype=np.float64)
    out: np.ndarray = lidar.points(obstacles, 0.0, o, EYE, k) + o
    return out


def _cylinder_map(noise_m: float) -> tuple[geo.ObstacleSet, LocalMap]:
    cyl = geo.ObstacleSet.of([geo.cylinder([0.0, 0.0], 0.5, 0.0, 5.0)])
    lidar = Lidar(LidarSpec(range_noise_m=noise_m))
    local = LocalMap(sensor=SPEC)
    for k, a in enumerate(np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)):
        o = np.array([3.0 * math.cos(a), 3.0 * math.sin(a), 2.0 + 0.5 * math.sin(3 * a)])
        local.integrate(scan_world(lidar, cyl, o, k), o, EYE, 0.1 * k, 0.0)
    return cyl, local


def _probes() -> list[tuple[float, np.ndarray]]:
    """(surface distance, point) around the cylinder, within the band every view saw (z 1.7-2.3:
    the views are 1.5-2.5 m up, 3 m away, and a VLP-16's +-15 deg reach 0.8 m up and down)."""
    out = []
    for a in np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False):
        for d in (0.4, 0.8, 1.5, 3.0):
            for z in (1.7, 2.0, 2.3):
                out.append((d, np.array([(0.5 + d) * math.cos(a), (0.5 + d) * math.sin(a), z])))
    return out


def test_a_dense_cloud_of_one_cylinder_repels_like_the_cylinder() -> None:
    """Stated tolerance (noise-free cloud, 0.2 m voxels): the field set's point lies within
    0.02 m of the cylinder's surface distance and 8 deg of its normal, and the repulsive
    velocity term of every method is within 13 % of the shape's (vector error over its norm)
    at 0.4 m from the surface, within 10 % from 0.8 m on; the terms scale as up to 1/rho^3,
    so the 1-2 cm by which the chord between two columns lies inside the surface is what
    remains near it (on the VLP-16's 0.2 deg columns, 8 % from 0.8 m; the default OS0-32's
    0.35 deg leave a longer chord: 9.1 %)."""
    cyl, local = _cylinder_map(0.0)
    assert local.clusters == 1
    assert local.cells > 200  # thousands of returns, a few hundred cells: one obstacle
    prm = ApfParams()
    goal = np.array([6.0, 1.0, 2.0])
    for d, p in _probes():
        field = local.field_set(p, 10.0)
        assert len(field) == 1
        q = field.rows[0, 1:4]
        assert np.linalg.norm(p - q) == pytest.approx(d, abs=0.02)
        radial = np.array([p[0], p[1], 0.0]) / math.hypot(p[0], p[1])
        cos = float((p - q) @ radial / np.linalg.norm(p - q))
        assert cos >= math.cos(math.radians(8.0))
        for method in (Method.KHATIB, Method.VIRTUAL, Method.NEW):
            _, want = evaluate_velocity_terms(method, prm, p, goal, cyl)
            _, got = evaluate_velocity_terms(method, prm, p, goal, field)
            err = float(np.linalg.norm(got - want) / np.linalg.norm(want))
            assert err < (0.13 if d < 0.8 else 0.10), (d, p, method, err)


def test_with_the_sensor_noise_the_distance_stays_within_three_sigma() -> None:
    """With the sensor's 0.03 m range noise the nearest point of a few noisy cells is biased
    toward the vehicle: the field set's distance is within 0.09 m (3 sigma) of the surface
    distance."""
    _, local = _cylinder_map(SPEC.range_noise_m)
    assert local.clusters == 1
    for d, p in _probes():
        q = local.field_set(p, 10.0).rows[0, 1:4]
        assert np.linalg.norm(p - q) == pytest.approx(d, abs=0.09)


def test_an_obstacle_that_goes_is_cleared_by_the_beams_that_now_pass() -> None:
    lidar = Lidar(SPEC)
    local = LocalMap(sensor=SPEC)
    there = geo.ObstacleSet.of([geo.sphere([4.0, 0.0, 2.0], 0.6)])
    wall = geo.ObstacleSet.of([geo.box([12.0, 0.0, 2.0], [0.5, 20.0, 6.0])])
    both = geo.ObstacleSet.of([geo.sphere([4.0, 0.0, 2.0], 0.6),
                               geo.box([12.0, 0.0, 2.0], [0.5, 20.0, 6.0])])
    o = np.array([0.0, 0.0, 2.0])
    for k in range(3):
        local.integrate(scan_world(lidar, both, o, k), o, EYE, 0.1 * k, 0.0)
    near = lambda: int(np.count_nonzero(np.linalg.norm(local.points() - [4, 0, 2], axis=1) < 1.0))  # noqa: E731
    assert near() > 20
    # The sphere is gone: the beams now reach the wall behind; hit_max (3) scans clear it.
    for k in range(3, 3 + MapParams().hit_max):
        local.integrate(scan_world(lidar, wall, o, k), o, EYE, 0.1 * k, 0.0)
    assert near() == 0 and local.cells > 100   # the wall stays
    # Into open sky (no return at all): the no-return beams clear too.
    local2 = LocalMap(sensor=SPEC)
    for k in range(3):
        local2.integrate(scan_world(lidar, there, o, k), o, EYE, 0.1 * k, 0.0)
    assert local2.cells > 20
    for k in range(3, 6):
        local2.integrate(scan_world(lidar, geo.ObstacleSet.empty(), o, k), o, EYE, 0.1 * k, 0.0)
    assert local2.cells == 0


def test_what_is_no_longer_seen_decays() -> None:
    # Without no-return clearing an empty cloud sees nothing through: only decay acts.
    params = MapParams(decay_s=2.0, clear_no_return=False)
    lidar = Lidar(SPEC)
    local = LocalMap(params, SPEC)
    sphere = geo.ObstacleSet.of([geo.sphere([4.0, 0.0, 2.0], 0.6)])
    o = np.array([0.0, 0.0, 2.0])
    local.integrate(scan_world(lidar, sphere, o), o, EYE, 0.0, 0.0)
    n = local.cells
    assert n > 20
    local.integrate(np.zeros((0, 3)), o, EYE, 1.0, 0.0)
    assert local.cells == n        # no return for 1 s < decay_s: kept
    local.integrate(np.zeros((0, 3)), o, EYE, 2.5, 0.0)
    assert local.cells == 0        # no return for 2.5 s > decay_s: dropped


def test_memory_is_bounded_by_capacity_and_radius_and_the_ground_is_no_obstacle() -> None:
    lidar = Lidar(SPEC)
    local = LocalMap(MapParams(capacity=200, radius_m=15.0), SPEC)
    poles = geo.ObstacleSet.of([geo.cylinder([x, y], 0.3, 0.0, 6.0)
                                for x in (-8, -4, 4, 8) for y in (-8, -4, 4, 8)])
    for k, x in enumerate(np.linspace(-20.0, 20.0, 9)):
        o = np.array([x, 0.0, 2.0])
        local.integrate(scan_world(lidar, poles, o, k), o, EYE, 0.1 * k, 0.0)
        assert local.cells <= 200
        pts = local.points()
        if len(pts):
            assert np.all(np.linalg.norm(pts - o, axis=1) <= 15.0)
            assert np.all(pts[:, 2] > 0.15)   # no ground return became a cell
    assert local.dropped > 0


def test_clouds_are_validated() -> None:
    assert validate_cloud(np.zeros((4, 3), dtype=np.float32)).dtype == np.float64
    with pytest.raises(ValueError, match='shape'):
        validate_cloud(np.zeros((4, 2)))
    with pytest.raises(ValueError, match='non-finite'):
        validate_cloud(np.array([[0.0, 0.0, math.nan]]))
    with pytest.raises(ValueError, match='map.voxel_m'):
        MapParams(voxel_m=0.0)

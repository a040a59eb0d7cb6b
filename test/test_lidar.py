"""quad_sim.core.lidar: every shape against an exact oracle, occlusion, the ground, limits, noise.

The oracle is independent of the kernel's intersection formulas: sphere tracing along each beam
on the exact signed distance of :func:`apf_msgs_py.core.obstacles.obstacle_distance` (step by the
distance to the nearest surface, which never overshoots the first hit) converges to the first
surface the beam meets, for every shape alike. Beams that graze a surface (the distance along
them dips under 1e-6 m without a hit) are left out of the comparison.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.lidar_spec import L_SIZE, TWO_PI, LidarSpec, beam_angles, wrap_two_pi
from quad_sim.core.dynamics import rotation_matrix
from quad_sim.core.lidar import Lidar, gaussian, ray_hit

SMALL = LidarSpec(channels=9, vertical_min_deg=-40.0, vertical_max_deg=40.0, columns=180,
                  range_noise_m=0.0, max_range_m=60.0, min_range_m=0.3)


def trace(obstacles: geo.ObstacleSet, ground_z: float, o: np.ndarray, d: np.ndarray,
          r_max: float) -> float:
    """First hit along o + t d by sphere tracing (the ground as the plane z = ground_z); inf if
    none within r_max; nan if the beam grazes a surface (ambiguous)."""
    t = 0.0
    closest = math.inf
    for _ in range(20000):
        p = o + t * d
        dist, _ = geo.surface_distances(obstacles.rows, obstacles.vertices, p)
        step = float(dist.min()) if len(dist) else math.inf
        if d[2] < 0.0:
            step = min(step, (p[2] - ground_z))
        if step < 1e-10:
            return t
        closest = min(closest, step)
        t += step
        if t > r_max:
            break
    return math.nan if closest < 1e-6 else math.inf


def world_dirs(spec: LidarSpec, rot: np.ndarray) -> np.ndarray:
    el, az = beam_angles(spec.as_array())
    e, a = np.meshgrid(el, az, indexing='ij')
    body = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
    out: np.ndarray = body @ rot.T
    return out


SHAPES = {
    'sphere': geo.sphere([4.0, 1.0, 2.5], 1.2),
    'capped_cylinder': geo.cylinder([-3.0, 3.0], 0.8, 0.5, 3.0),
    'pole': geo.cylinder([2.0, -4.0], 0.4),
    'box': geo.box([-4.0, -2.0, 1.5], [1.5, 3.0, 2.0], 0.6),
    'convex_prism': geo.prism([[1.0, 4.0], [3.0, 4.5], [2.0, 6.0]], 0.0, 4.0),
    'l_prism': geo.prism([[-1, -7], [3, -7], [3, -6], [0, -6], [0, -3], [-1, -3]], 1.0, 3.5),
}


@pytest.mark.parametrize('name', sorted(SHAPES))
@pytest.mark.parametrize('tilt', [(0.0, 0.0, 0.0), (0.35, -0.25, 1.1)])
def test_each_shape_matches_the_sphere_tracing_oracle(name: str, tilt: tuple) -> None:
    obstacles = geo.ObstacleSet.of([SHAPES[name]])
    origin = np.array([0.2, -0.3, 2.0])
    rot = rotation_matrix(*tilt)
    ranges = Lidar(SMALL).ranges(obstacles, -50.0, origin, rot)
    dirs = world_dirs(SMALL, rot)
    hits = 0
    for k in range(SMALL.channels):
        for j in range(SMALL.columns):
            want = trace(obstacles, -50.0, origin, dirs[k, j], SMALL.max_range_m)
            if math.isnan(want):
                continue
            if want < SMALL.min_range_m or want > SMALL.max_range_m:
                want = math.inf
            if math.isinf(want):
                assert math.isinf(ranges[k, j]), (k, j, ranges[k, j])
            else:
                hits += 1
                assert ranges[k, j] == pytest.approx(want, abs=1e-7), (k, j)
    assert hits > 20  # the shape is seen by many beams


def test_every_shape_at_once_nearest_hit_and_ground() -> None:
    obstacles = geo.ObstacleSet.of(list(SHAPES.values()))
    origin = np.array([0.0, 0.0, 2.0])
    rot = rotation_matrix(0.1, 0.2, -0.4)
    ranges = Lidar(SMALL).ranges(obstacles, 0.0, origin, rot)
    dirs = world_dirs(SMALL, rot)
    ground = 0
    for k in range(SMALL.channels):
        for j in range(0, SMALL.columns, 3):
            want = trace(obstacles, 0.0, origin, dirs[k, j], SMALL.max_range_m)
            if math.isnan(want):
                continue
            if want > SMALL.max_range_m:
                want = math.inf
            if math.isinf(want):
                assert math.isinf(ranges[k, j])
            else:
                assert ranges[k, j] == pytest.approx(want, abs=1e-7)
                if abs(origin[2] + want * dirs[k, j, 2]) < 1e-9:
                    ground += 1
    assert ground > 50


def test_occlusion_hides_what_lies_behind() -> None:
    near = geo.sphere([3.0, 0.0, 2.0], 0.5)
    far = geo.sphere([8.0, 0.0, 2.0], 2.0)       # wider than near: its rim is still seen
    spec = LidarSpec(channels=1, vertical_min_deg=0.0, vertical_max_deg=0.0, columns=3600,
                     range_noise_m=0.0)
    lidar = Lidar(spec)
    both = lidar.ranges(geo.ObstacleSet.of([near, far]), 0.0, [0, 0, 2], np.eye(3))[0]
    only_far = lidar.ranges(geo.ObstacleSet.of([far]), 0.0, [0, 0, 2], np.eye(3))[0]
    # The nearest hit whatever the obstacles' order (the far one scanned first, then the near).
    np.testing.assert_array_equal(
        lidar.ranges(geo.ObstacleSet.of([far, near]), 0.0, [0, 0, 2], np.eye(3))[0], both)
    j0 = 1800  # azimuth 0: straight at both centres
    assert both[j0] == pytest.approx(2.5)
    assert only_far[j0] == pytest.approx(6.0)
    # Beams within near's silhouette see near; beams just outside it see far.
    el, az = beam_angles(spec.as_array())
    silhouette = np.abs(az) < math.asin(0.5 / 3.0) - 1e-3
    assert np.all(both[silhouette] < 3.0)
    rim = (np.abs(az) > math.asin(0.5 / 3.0) + 1e-3) & (np.abs(az) < math.asin(2.0 / 8.0) - 1e-3)
    assert np.allclose(both[rim], only_far[rim])
    # Overlapping in depth: a wide sphere whose footprint begins nearer (3.62 m) but whose hit
    # on the azimuth-0 beam (4.92 m) lies behind a small sphere's (4.2 m). Every beam sees the
    # nearer of the two hits.
    wide, small = geo.sphere([6.0, 2.8, 2.0], 3.0), geo.sphere([4.5, 0.0, 2.0], 0.3)
    pair = lidar.ranges(geo.ObstacleSet.of([wide, small]), 0.0, [0, 0, 2], np.eye(3))[0]
    alone = [lidar.ranges(geo.ObstacleSet.of([o]), 0.0, [0, 0, 2], np.eye(3))[0]
             for o in (wide, small)]
    assert pair[j0] == pytest.approx(4.2) and alone[0][j0] == pytest.approx(4.92, abs=0.01)
    np.testing.assert_array_equal(pair, np.minimum(*alone))


def test_ground_range_is_height_over_sine_of_depression() -> None:
    spec = LidarSpec(range_noise_m=0.0)
    ranges = Lidar(spec).ranges(geo.ObstacleSet.empty(), 0.5, [1.0, 2.0, 3.0], np.eye(3))
    el, _ = beam_angles(spec.as_array())
    for k, e in enumerate(el):
        if e < 0 and 2.5 / math.sin(-e) <= spec.max_range_m:
            assert np.allclose(ranges[k], 2.5 / math.sin(-e))
        else:   # sky, or ground beyond the 100 m range (the -1 deg channel): no return
            assert np.all(np.isinf(ranges[k]))   # sky: no return


def test_range_limits_and_point_obstacle_radius() -> None:
    spec = LidarSpec(channels=1, vertical_min_deg=0.0, vertical_max_deg=0.0, columns=4,
                     range_noise_m=0.0, min_range_m=1.0, max_range_m=10.0,
                     point_obstacle_radius_m=0.2)
    lidar = Lidar(spec)
    # Columns at -180, -90, 0, 90 deg. A paper point obstacle (radius 0) 5 m ahead at azimuth
    # 0 is seen as a pole of 0.2 m; one 0.5 m away (min range) and one 20 m away are not; nor
    # is a wide pole whose near side lies within the range (8.95 m) but whose hit on the -90
    # deg beam lies beyond it (10.83 m).
    obs = geo.ObstacleSet.of([geo.cylinder([5.0, 0.0], 0.0), geo.cylinder([0.0, 0.5], 0.0),
                              geo.cylinder([0.0, -20.0], 0.0), geo.cylinder([3.3, -12.0], 3.5)])
    r = lidar.ranges(obs, -100.0, [0, 0, 0], np.eye(3))[0]
    assert r[2] == pytest.approx(4.8)
    assert math.isinf(r[3]) and math.isinf(r[1]) and math.isinf(r[0])


def test_noise_is_seeded_gaussian_of_the_stated_sigma() -> None:
    spec = LidarSpec(range_noise_m=0.03, seed=7)
    obs = geo.ObstacleSet.empty()
    a = Lidar(spec).ranges(obs, 0.0, [0, 0, 2], np.eye(3), scan_index=3)
    b = Lidar(spec).ranges(obs, 0.0, [0, 0, 2], np.eye(3), scan_index=3)
    c = Lidar(spec).ranges(obs, 0.0, [0, 0, 2], np.eye(3), scan_index=4)
    exact = Lidar(LidarSpec(range_noise_m=0.0)).ranges(obs, 0.0, [0, 0, 2], np.eye(3))
    assert np.array_equal(a, b) and not np.array_equal(a[np.isfinite(a)], c[np.isfinite(c)])
    both = np.isfinite(a) & np.isfinite(exact)
    err = a[both] - exact[both]
    assert abs(err.mean()) < 0.002 and err.std() == pytest.approx(0.03, rel=0.05)
    g = np.array([gaussian(1, 2, i) for i in range(20000)])
    assert abs(g.mean()) < 0.03 and g.std() == pytest.approx(1.0, rel=0.03)


def test_points_are_in_base_link() -> None:
    spec = LidarSpec(range_noise_m=0.0)
    lidar = Lidar(spec)
    rot = rotation_matrix(0.0, 0.0, math.pi / 2)
    origin = np.array([1.0, 1.0, 2.0])
    pts = lidar.points(geo.ObstacleSet.empty(), 0.0, origin, rot)
    world = pts @ rot.T + origin
    assert np.allclose(world[:, 2], 0.0, atol=1e-9)   # every return is on the ground
    # Channels below the horizon whose ground point lies within range (2 m up: 2 / sin(-el)).
    # The OS0-32 has 15 (-45 .. -4.4 deg; -1.45 deg meets the ground at 79 m, beyond 50 m).
    el, _ = beam_angles(spec.as_array())
    reach = [e < 0.0 and 2.0 / math.sin(-e) <= spec.max_range_m for e in el]
    assert sum(reach) == 15
    assert len(pts) == spec.columns * sum(reach)


def test_origin_inside_an_obstacle_sees_no_return_from_it() -> None:
    rows = geo.ObstacleSet.of([geo.sphere([0, 0, 0], 1.0)]).rows
    assert math.isinf(ray_hit(rows, np.zeros((0, 2)), 0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.1))
    assert L_SIZE == len(LidarSpec().as_array())


def test_spec_is_validated() -> None:
    with pytest.raises(ValueError, match='lidar.channels'):
        LidarSpec(channels=0)
    with pytest.raises(ValueError, match='vertical_min_deg'):
        LidarSpec(vertical_min_deg=10.0, vertical_max_deg=-10.0)


def test_the_azimuth_wrap_is_pythons_modulo_bit_for_bit() -> None:
    """``wrap_two_pi`` (the sensor's culling and the map's binning) skips the floating modulo
    for |x| < 4 pi: it must give Python's ``x % (2 pi)`` exactly, at the boundaries too."""
    rng = np.random.default_rng(7)
    edges = [0.0, -0.0, TWO_PI, -TWO_PI, 2 * TWO_PI, -2 * TWO_PI, math.pi, -math.pi, 1e-300,
             -1e-300, -1e-17, 1e300, -1e300]
    near = [np.nextafter(e, s) for e in (TWO_PI, -TWO_PI, 2 * TWO_PI, -2 * TWO_PI)
            for s in (-math.inf, math.inf)]
    steps = np.arange(-20, 20) * 1e-15
    xs = np.concatenate([rng.uniform(-30.0, 30.0, 20000), edges, near, TWO_PI + steps,
                         -TWO_PI + steps])
    for x in xs:
        assert wrap_two_pi(float(x)) == float(x) % TWO_PI, x

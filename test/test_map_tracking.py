"""apf_planner.core.local_map.map_track: the clusters' velocity from successive LiDAR scans of
a simulated VLP-16 (range noise 0.03 m): moving obstacles get theirs, static ones exactly 0,
also while the sensor flies past them, and the tracker's memory is fixed."""

from __future__ import annotations

import numpy as np
import pytest

from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.lidar_spec import VELODYNE_VLP16
from apf_planner.core.local_map import (
    MT_HARD,
    MT_SIZE,
    TK_SIZE,
    TN_SIZE,
    TR_SIZE,
    TRACK_RETURNS,
    TV_SIZE,
    LocalMap,
    MapParams,
    image_of_ranges,
    map_integrate,
    map_track,
    table_size,
    track_state,
)
from quad_sim.core.lidar import Lidar

# The tracker's stated tolerances hold on the layout it was calibrated on, the VLP-16. On the
# default OS0-32 they do not yet (three of the five moving flybys still have rows at zero after
# 0.5 s, a static box flown past reads 0.15 m/s): docs/design.md, section 9.
SPEC = VELODYNE_VLP16
EYE = np.eye(3)
SCAN_S = 1.0 / SPEC.rate_hz
VEL = slice(geo.COL_VX, geo.COL_VZ + 1)


def _fly(obstacles: geo.ObstacleSet, o0: object, sensor_v: object, scans: int,
         params: MapParams | None = None) -> tuple[LocalMap, list[np.ndarray]]:
    """Scan ``obstacles`` (moving at their velocities) every 0.1 s from a sensor at ``o0``
    moving at ``sensor_v``; the hard set's rows after each scan."""
    lidar = Lidar(SPEC)
    local = LocalMap(params, SPEC)
    rows = []
    for k in range(scans):
        t = k * SCAN_S
        o = np.asarray(o0, dtype=np.float64) + np.asarray(sensor_v, dtype=np.float64) * t
        cloud = lidar.points(obstacles.moved(t), 0.0, o, EYE, k) + o
        local.integrate(cloud, o, EYE, t, 0.0)
        rows.append(local.hard_set().rows.copy())
    return local, rows


MOVING = [
    # (obstacle, sensor start, sensor velocity)
    (geo.cylinder([5.0, 0.0], 0.5, 0.0, 5.0, velocity=[0.0, 0.5, 0.0]), [0, -3, 2], [0, 0, 0]),
    (geo.cylinder([5.0, 0.0], 1.0, 0.0, 5.0, velocity=[-0.6, 0.0, 0.0]), [0, -3, 2], [0, 0, 0]),
    (geo.cylinder([8.0, 0.0], 0.5, 0.0, 5.0, velocity=[-0.6, 0.3, 0.0]), [-4, 0, 2], [1, 0, 0]),
    (geo.sphere([6.0, 0.5, 2.0], 0.8, velocity=[-0.7, 0.0, 0.0]), [-2, 0, 2], [1, 0, 0]),
    (geo.box([5.0, 0.0, 1.5], [1.0, 1.2, 1.5], 0.3, velocity=[0.4, 0.4, 0.0]), [0, -3, 2],
     [0, 0, 0]),
]


@pytest.mark.parametrize(('obstacle', 'o0', 'sensor_v'), MOVING)
def test_a_moving_obstacle_gets_its_velocity(obstacle: geo.ObstacleSpec, o0: list[float],
                                             sensor_v: list[float]) -> None:
    """Stated tolerance: from the sixth scan on (0.5 s), every hard row of the obstacle
    carries a velocity within 0.12 m/s (vector error) of the true one, vertical exactly 0
    (the horizontal velocity is estimated). The sensor holds still or flies toward it."""
    obstacles = geo.ObstacleSet.of([obstacle])
    truth = obstacles.rows[0, VEL]
    _, rows = _fly(obstacles, o0, sensor_v, 30)
    for k, r in enumerate(rows):
        assert len(r)
        if k < MapParams().track_min_scans:
            assert not r[:, VEL].any()   # not yet measured on enough scans
        if k >= 5:
            err = np.linalg.norm(r[:, VEL] - truth, axis=1)
            assert err.max() < 0.12, (k, r[np.argmax(err), VEL], truth)
            assert not r[:, geo.COL_VZ].any()


def _returns_per_matched_column(obstacles: geo.ObstacleSet, o: list[float]) -> float:
    """Returns above the ground band of one scan from ``o``, per matched column (the count the
    tracker's thinning compares with ``TRACK_RETURNS``)."""
    cloud = Lidar(SPEC).points(obstacles, 0.0, np.asarray(o, dtype=np.float64), EYE, 0)
    above = cloud[:, 2] + o[2] > MapParams().ground_band_m
    return float(above.sum()) / MapParams().track_stride


@pytest.mark.parametrize('sensor_v', [[0, 0, 0], [0.5, 0, 0]])
def test_a_cluster_thinned_for_its_many_returns_keeps_the_stated_tolerance(
        sensor_v: list[float]) -> None:
    """A wide cylinder 2.5 m from the sensor gives several times 2 x TRACK_RETURNS returns on
    the matched columns, so the tracker matches only every n-th of them: every row still
    carries the true velocity within 0.12 m/s from 0.5 s on, held still or flown toward."""
    obstacles = geo.ObstacleSet.of([geo.cylinder([3.5, 0.0], 1.0, 0.0, 5.0,
                                                 velocity=[0.0, 0.6, 0.0])])
    o0 = [0.0, 0.0, 2.0]
    assert _returns_per_matched_column(obstacles, o0) >= 4 * TRACK_RETURNS  # thinned, n >= 4
    truth = obstacles.rows[0, VEL]
    _, rows = _fly(obstacles, o0, sensor_v, 15)
    for k, r in enumerate(rows[5:], start=5):
        err = np.linalg.norm(r[:, VEL] - truth, axis=1)
        assert err.max() < 0.12, (k, r[np.argmax(err), VEL], truth)


def test_a_thinned_static_wall_stays_exactly_static_while_the_sensor_flies_along_it() -> None:
    """A 6 m wall 2 m away is thinned too (its returns are many times 2 x TRACK_RETURNS): flown
    along at 1.5 m/s, its velocity stays exactly 0."""
    obstacles = geo.ObstacleSet.of([geo.box([0.0, 2.25, 1.5], [6.0, 0.5, 3.0], 0.0)])
    o0 = [-3.0, 0.0, 2.0]
    assert _returns_per_matched_column(obstacles, o0) >= 4 * TRACK_RETURNS
    _, rows = _fly(obstacles, o0, [1.5, 0, 0], 40)
    assert all(len(r) for r in rows)
    for r in rows:
        assert not r[:, VEL].any()


STATIC = [
    # Flown past at 1.5-2 m/s, the visible side turning by up to 150 deg: a centroid of the
    # cells (or the nearest point) would move by a good part of the obstacle's size.
    (geo.cylinder([0.0, 0.0], 0.5, 0.0, 5.0), [-4, -2, 2], [1.5, 0, 0]),
    (geo.cylinder([0.0, 0.0], 1.0, 0.0, 5.0), [-6, -1.8, 1], [2.0, 0.3, 0.3]),
    (geo.box([0.0, 0.0, 1.5], [1.0, 1.2, 1.5], 0.3), [-6, -1.8, 1], [2.0, 0.3, 0.3]),
    (geo.box([0.0, 0.0, 1.5], [0.3, 0.36, 1.5], 0.3), [-4, -8, 2], [1.0, 0, 0]),
    (geo.sphere([0.0, 0.0, 2.0], 0.8), [-4, -2, 1], [1.5, 0, 0.3]),
]


@pytest.mark.parametrize(('obstacle', 'o0', 'sensor_v'), STATIC)
def test_a_static_obstacle_stays_exactly_static_while_the_sensor_flies_past(
        obstacle: geo.ObstacleSpec, o0: list[float], sensor_v: list[float]) -> None:
    local, rows = _fly(geo.ObstacleSet.of([obstacle]), o0, sensor_v, 55)
    assert all(len(r) for r in rows[5:])
    for r in rows:
        assert not r[:, VEL].any()
    # The field set's row of a cluster carries the cluster's velocity: here none.
    assert not local.field_set(np.asarray(o0, dtype=np.float64), 30.0).rows[:, VEL].any()


def test_the_field_set_carries_the_clusters_velocity_and_tracking_can_be_off() -> None:
    obstacle, o0, sensor_v = MOVING[0]
    obstacles = geo.ObstacleSet.of([obstacle])
    local, rows = _fly(obstacles, o0, sensor_v, 10)
    field = local.field_set(np.asarray(o0, dtype=np.float64), 30.0)
    np.testing.assert_array_equal(field.rows[0, VEL], rows[-1][0, VEL])
    assert np.linalg.norm(field.rows[0, VEL] - obstacles.rows[0, VEL]) < 0.12
    off, rows_off = _fly(obstacles, o0, sensor_v, 10, MapParams(track_velocity=False))
    assert not any(r[:, VEL].any() for r in rows_off)
    assert not off.field_set(np.asarray(o0, dtype=np.float64), 30.0).rows[:, VEL].any()


def test_the_kernel_path_and_the_node_path_give_the_same_velocities() -> None:
    """The in-process flight integrates the sensor's range image (``image_of_ranges``) and
    calls the kernels; the node's LocalMap bins the cloud (``cloud_image``): same
    velocities."""
    obstacles = geo.ObstacleSet.of([
        geo.cylinder([6.0, 0.0], 0.6, 0.0, 5.0, velocity=[-0.5, 0.3, 0.0]),
        geo.box([3.0, 4.0, 1.0], [1.0, 0.5, 1.0], 0.2)])
    lidar = Lidar(SPEC)
    local = LocalMap(sensor=SPEC)
    mp = MapParams().as_array()
    spec = SPEC.as_array()
    cap = MapParams().capacity
    keys = np.zeros(cap, dtype=np.int64)
    pts = np.zeros((cap, 3))
    score = np.zeros(cap)
    t_hit = np.zeros(cap)
    table = np.full(table_size(cap), -1, dtype=np.int64)
    meta = np.zeros(MT_SIZE, dtype=np.int64)
    hard = np.zeros((cap, geo.OBSTACLE_COLS))
    label = np.zeros(cap, dtype=np.int64)
    tk, tk_image, tk_rows, tk_vel, tk_norm = track_state(SPEC.channels, SPEC.columns, cap)
    moved_any = False
    for k in range(12):
        t = k * SCAN_S
        o = np.array([0.2 * k, 0.0, 2.0])
        now = obstacles.moved(t)
        ranges = lidar.ranges(now, 0.0, o, EYE, k)
        cloud = lidar.points(now, 0.0, o, EYE, k) + o
        local.integrate(cloud, o, EYE, t, 0.0)
        image = image_of_ranges(mp, spec, ranges)
        map_integrate(mp, spec, keys, pts, score, t_hit, table, meta, hard, label, image,
                      cloud, o, EYE, t, 0.0)
        map_track(mp, spec, meta, hard, label, image, o, EYE, t, 0.0, tk, tk_image, tk_rows,
                  tk_vel, tk_norm)
        node = local.hard_set().rows
        np.testing.assert_allclose(node, hard[:meta[MT_HARD]], rtol=0.0, atol=1e-9)
        moved_any |= bool(node[:, VEL].any())
    assert moved_any


def test_the_trackers_memory_is_fixed_and_bounded_by_the_capacity() -> None:
    """Many clusters, a map at its capacity, the sensor flying through: the tracker's arrays
    keep their shapes (capacity rows, one range image), and no velocity exceeds the bound
    (that every cluster gets its velocity: the test after this one)."""
    params = MapParams(capacity=300, radius_m=15.0)
    poles = geo.ObstacleSet.of(
        [geo.cylinder([x, y], 0.3, 0.0, 6.0, velocity=[0.0, 0.4 if x > 0 else 0.0, 0.0])
         for x in (-8, -4, 4, 8) for y in (-8, -4, 4, 8)])
    lidar = Lidar(SPEC)
    local = LocalMap(params, SPEC)
    shapes = [a.shape for a in (local.track, local.track_image, local.track_rows,
                                local.track_vel, local.track_norm)]
    assert shapes == [(TK_SIZE,), (SPEC.channels, SPEC.columns), (300, TR_SIZE),
                      (300, TV_SIZE), (2, SPEC.channels, SPEC.columns, TN_SIZE)]
    for k, x in enumerate(np.linspace(-12.0, 12.0, 25)):
        o = np.array([x, 0.0, 2.0])
        t = k * SCAN_S
        local.integrate(lidar.points(poles.moved(t), 0.0, o, EYE, k) + o, o, EYE, t, 0.0)
        assert local.cells <= 300 and local.clusters <= 300
        assert [a.shape for a in (local.track, local.track_image, local.track_rows,
                                  local.track_vel, local.track_norm)] == shapes
        assert np.all(np.linalg.norm(local.hard_set().rows[:, VEL], axis=1)
                      <= params.track_max_speed_m_s)
    assert local.dropped > 0
    local.clear()
    assert local.cells == 0 and not local.track.any()


def test_every_cluster_is_tracked_not_only_the_first_ones() -> None:
    """Six poles 5 m around a still sensor, each moving its own way at 0.5 m/s: six clusters,
    and from the sixth scan on every hard row of every pole carries its pole's velocity within
    the stated 0.12 m/s (a tracker that measured only some clusters leaves the others at 0)."""
    angles = np.arange(6) * np.pi / 3
    poles = geo.ObstacleSet.of([
        geo.cylinder([5.0 * np.cos(a), 5.0 * np.sin(a)], 0.5, 0.0, 5.0,
                     velocity=[0.5 * np.cos(a + 1.0), 0.5 * np.sin(a + 1.0), 0.0])
        for a in angles])
    lidar = Lidar(SPEC)
    local = LocalMap(None, SPEC)
    o = np.array([0.0, 0.0, 2.0])
    for k in range(12):
        t = k * SCAN_S
        local.integrate(lidar.points(poles.moved(t), 0.0, o, EYE, k) + o, o, EYE, t, 0.0)
        if k < 5:
            continue
        assert local.clusters == len(poles)
        rows = local.hard_set().rows
        for i, pole in enumerate(poles.moved(t).rows):
            near = rows[np.hypot(rows[:, geo.COL_CX] - pole[geo.COL_CX],
                                 rows[:, geo.COL_CY] - pole[geo.COL_CY]) < 1.0]
            assert len(near), (k, i)
            err = np.linalg.norm(near[:, VEL] - pole[VEL], axis=1)
            assert err.max() < 0.12, (k, i, near[np.argmax(err), VEL], pole[VEL])


def test_the_cached_normals_change_no_velocity_and_clear_forgets_them() -> None:
    """The tracker reuses the normal a scan computed at a return as the next scan's reference
    normal in the same beam (``track_norm``): against a map whose cache is emptied before
    every scan the velocities are the same bit for bit, and they are read (a map whose cached
    normals are reversed before each scan gets other velocities). After ``clear`` a map gives
    what a new map gives on the same scans (no stamp of the scans before is taken for this
    one's)."""
    # The thinned cylinder (most of its returns' normals are not computed), the sensor creeping
    # toward it.
    obstacles = geo.ObstacleSet.of([geo.cylinder([3.5, 0.0], 1.0, 0.0, 5.0,
                                                 velocity=[0.0, 0.6, 0.0])])
    lidar = Lidar(SPEC)
    scans = []
    for k in range(15):
        t = k * SCAN_S
        o = np.array([0.05 * k, 0.0, 2.0])
        scans.append((lidar.points(obstacles.moved(t), 0.0, o, EYE, k) + o, o, t))
    cached, emptied, reversed_ = (LocalMap(None, SPEC) for _ in range(3))
    differs = 0
    for k, (cloud, o, t) in enumerate(scans):
        emptied.track_norm[:] = 0.0
        # Scan k + 1 reads the normals of stamp k (scan k's), in buffer k % 2.
        readable = reversed_.track_norm[k % 2]
        valid = readable[..., 3] == k
        readable[valid, :3] *= -1.0
        for local in (cached, emptied, reversed_):
            local.integrate(cloud, o, EYE, t, 0.0)
        assert np.array_equal(cached.hard_set().rows, emptied.hard_set().rows)
        differs += not np.array_equal(cached.hard_set().rows, reversed_.hard_set().rows)
    assert differs > 0
    assert np.abs(cached.hard_set().rows[:, VEL]).max() > 0.3  # it did track
    # Three scans of a box in the cylinder's place leave stamps 1-3 behind, then clear.
    other = LocalMap(None, SPEC)
    box = geo.ObstacleSet.of([geo.box([3.3, 0.0, 2.5], [1.0, 1.2, 2.5], 0.5,
                                      velocity=[-0.3, 0.2, 0.0])])
    for k, (_, o, t) in enumerate(scans[:3]):
        other.integrate(lidar.points(box.moved(t), 0.0, o, EYE, k) + o, o, EYE, t, 0.0)
    other.clear()
    fresh = LocalMap(None, SPEC)
    for cloud, o, t in scans[:8]:
        other.integrate(cloud, o, EYE, t, 0.0)
        fresh.integrate(cloud, o, EYE, t, 0.0)
        assert np.array_equal(other.hard_set().rows, fresh.hard_set().rows)

"""Obstacle geometry: packing, validation, and the surface-distance kernel against an oracle."""

import math

import numpy as np
import pytest

from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CZ,
    COL_HX,
    COL_HZ,
    COL_KIND,
    COL_RADIUS,
    COL_VCOUNT,
    COL_VSTART,
    COL_VX,
    COL_VZ,
    COL_YAW,
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_PRISM,
    KIND_SPHERE,
    OBSTACLE_COLS,
    ObstacleSet,
    box,
    containing_obstacle,
    contains,
    cylinder,
    min_clearance,
    prism,
    sphere,
    surface_distances,
)

SEED = 20240611
SAMPLES_PER_SHAPE = 400
SAMPLE_HALF_WIDTH_M = 4.0
DIST_ATOL_M = 1e-12
NORMAL_ATOL = 1e-9

# A non-convex "U" (notch from the top) and a convex pentagon, both counter-clockwise.
U_SHAPE_XY = [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (2.0, 3.0), (2.0, 1.0), (1.0, 1.0), (1.0, 3.0),
              (0.0, 3.0)]
PENTAGON_XY = [(0.0, 0.0), (2.0, -0.5), (3.0, 1.0), (1.5, 2.5), (-0.5, 1.5)]
BOX_YAW_RAD = np.deg2rad(30.0)


def shape_zoo() -> dict[str, object]:
    """One obstacle of every shape the kernel handles."""
    return {
        "point": cylinder((0.5, -0.5), 0.0),
        "cylinder_unbounded": cylinder((0.5, -0.5), 0.8),
        "cylinder_capped": cylinder((0.5, -0.5), 0.8, z_min_m=-1.0, z_max_m=1.5),
        "cylinder_half_bounded": cylinder((0.5, -0.5), 0.8, z_max_m=1.0),
        "point_segment": cylinder((0.5, -0.5), 0.0, z_min_m=-1.0, z_max_m=1.0),
        "sphere": sphere((0.2, 0.3, -0.4), 1.1),
        "box_yaw": box((0.3, -0.2, 0.1), (2.0, 1.0, 1.5), yaw_rad=BOX_YAW_RAD),
        "prism_convex": prism(PENTAGON_XY, -1.0, 1.0),
        "prism_nonconvex": prism(U_SHAPE_XY, -0.5, 2.0),
        "prism_unbounded": prism(U_SHAPE_XY, -math.inf, math.inf),
    }


# --------------------------------------------------------------------------------------------
# Plain-Python oracle (independent formulation: closest point of the solid / depth to each face)
# --------------------------------------------------------------------------------------------


def _closest_on_polygon_boundary(poly: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest boundary point of a polygon to q and the outward normal of that edge."""
    best, best_point, best_edge_normal = math.inf, None, None
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        e = b - a
        t = min(1.0, max(0.0, float(np.dot(q - a, e) / np.dot(e, e))))
        c = a + t * e
        d = float(np.linalg.norm(q - c))
        if d < best:
            best, best_point = d, c
            best_edge_normal = np.array([e[1], -e[0]]) / np.linalg.norm(e)
    assert best_point is not None and best_edge_normal is not None
    return best_point, best_edge_normal


def _inside_polygon_winding(poly: np.ndarray, q: np.ndarray) -> bool:
    """Inside test by the winding number (sum of subtended angles), unlike the kernel."""
    total = 0.0
    for k in range(len(poly)):
        a, b = poly[k] - q, poly[(k + 1) % len(poly)] - q
        total += math.atan2(a[0] * b[1] - a[1] * b[0], float(np.dot(a, b)))
    return abs(total) > math.pi


def _extrusion_reference(
    inside_2d: bool, closest_2d: np.ndarray, edge_normal: np.ndarray, p: np.ndarray,
    z_min: float, z_max: float,
) -> tuple[float, np.ndarray]:
    footprint_gap = float(np.linalg.norm(p[:2] - closest_2d))
    inside_z = z_min <= p[2] <= z_max
    if inside_2d and inside_z:
        depths = [footprint_gap, p[2] - z_min, z_max - p[2]]
        k = int(np.argmin(depths))
        if k == 0:
            if footprint_gap > 0:
                radial = (closest_2d - p[:2]) / footprint_gap
            else:
                radial = edge_normal
            return -depths[0], np.array([radial[0], radial[1], 0.0])
        return -depths[k], np.array([0.0, 0.0, -1.0 if k == 1 else 1.0])
    solid_xy = p[:2] if inside_2d else closest_2d
    closest = np.array([solid_xy[0], solid_xy[1], min(max(p[2], z_min), z_max)])
    gap = p - closest
    d = float(np.linalg.norm(gap))
    if d == 0.0:
        return 0.0, np.array([edge_normal[0], edge_normal[1], 0.0])
    return d, gap / d


def surface_distances_reference(
    rows: np.ndarray, vertices: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Plain-loop oracle of :func:`surface_distances`."""
    dist = np.empty(len(rows))
    normal = np.empty((len(rows), 3))
    for i, row in enumerate(rows):
        kind = int(row[COL_KIND])
        centre = row[COL_CX : COL_CZ + 1]
        if kind == KIND_SPHERE:
            gap = p - centre
            r = float(np.linalg.norm(gap))
            dist[i] = r - row[COL_RADIUS]
            normal[i] = gap / r if r > 0 else (1.0, 0.0, 0.0)
        elif kind == KIND_BOX:
            c, s = math.cos(row[COL_YAW]), math.sin(row[COL_YAW])
            to_world = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            q = to_world.T @ (p - centre)
            half = row[COL_HX : COL_HZ + 1]
            clipped = np.clip(q, -half, half)
            if np.any(np.abs(q) > half):
                gap = q - clipped
                dist[i] = np.linalg.norm(gap)
                normal[i] = to_world @ (gap / dist[i])
            else:
                depths = half - np.abs(q)
                k = int(np.argmin(depths))
                local = np.zeros(3)
                local[k] = 1.0 if q[k] >= 0 else -1.0
                dist[i] = -depths[k]
                normal[i] = to_world @ local
        elif kind == KIND_CYLINDER:
            gap_xy = p[:2] - centre[:2]
            r = float(np.linalg.norm(gap_xy))
            radial = gap_xy / r if r > 0 else np.array([1.0, 0.0])
            closest_2d = centre[:2] + row[COL_RADIUS] * radial
            dist[i], normal[i] = _extrusion_reference(
                r <= row[COL_RADIUS], closest_2d, radial, p, row[COL_ZMIN], row[COL_ZMAX]
            )
        else:
            start, count = int(row[COL_VSTART]), int(row[COL_VCOUNT])
            poly = vertices[start : start + count]
            closest_2d, edge_normal = _closest_on_polygon_boundary(poly, p[:2])
            dist[i], normal[i] = _extrusion_reference(
                _inside_polygon_winding(poly, p[:2]), closest_2d, edge_normal, p,
                row[COL_ZMIN], row[COL_ZMAX],
            )
    return dist, normal


# --------------------------------------------------------------------------------------------
# Kernel against the oracle
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(shape_zoo()))
def test_surface_distances_match_the_plain_oracle(name: str) -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of([shape_zoo()[name]])
    centre = obstacles.rows[0, COL_CX : COL_CZ + 1]
    inside_count = 0
    for _ in range(SAMPLES_PER_SHAPE):
        p = centre + rng.uniform(-SAMPLE_HALF_WIDTH_M, SAMPLE_HALF_WIDTH_M, 3)
        dist, normal = surface_distances(obstacles.rows, obstacles.vertices, p)
        ref_dist, ref_normal = surface_distances_reference(obstacles.rows, obstacles.vertices, p)
        np.testing.assert_allclose(dist, ref_dist, atol=DIST_ATOL_M, rtol=1e-12)
        np.testing.assert_allclose(normal, ref_normal, atol=NORMAL_ATOL)
        np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-12)
        inside_count += int(dist[0] < 0)
    if name not in ("point", "point_segment"):
        assert inside_count > 0, "the samples should also cover the inside"


def test_a_mixed_set_is_evaluated_obstacle_by_obstacle() -> None:
    rng = np.random.default_rng(SEED)
    obstacles = ObstacleSet.of(shape_zoo().values())
    assert len(obstacles) == len(shape_zoo())
    for _ in range(50):
        p = rng.uniform(-5.0, 5.0, 3)
        dist, normal = surface_distances(obstacles.rows, obstacles.vertices, p)
        ref_dist, ref_normal = surface_distances_reference(obstacles.rows, obstacles.vertices, p)
        np.testing.assert_allclose(dist, ref_dist, atol=DIST_ATOL_M)
        np.testing.assert_allclose(normal, ref_normal, atol=NORMAL_ATOL)
        assert min_clearance(obstacles.rows, obstacles.vertices, p) == pytest.approx(dist.min())


# --------------------------------------------------------------------------------------------
# Analytic cases
# --------------------------------------------------------------------------------------------


def _one(spec: object, p: tuple[float, float, float]) -> tuple[float, np.ndarray]:
    obstacles = ObstacleSet.of([spec])
    dist, normal = surface_distances(obstacles.rows, obstacles.vertices, np.array(p, dtype=float))
    return float(dist[0]), normal[0]


def test_sphere_outside_inside_and_centre() -> None:
    radius_m = 1.5
    s = sphere((1.0, 2.0, 3.0), radius_m)
    d, n = _one(s, (1.0, 2.0, 3.0 + 4.0))
    assert d == pytest.approx(4.0 - radius_m)
    np.testing.assert_allclose(n, (0.0, 0.0, 1.0))
    d, n = _one(s, (1.0 - 0.5, 2.0, 3.0))
    assert d == pytest.approx(-(radius_m - 0.5))
    np.testing.assert_allclose(n, (-1.0, 0.0, 0.0))
    d, n = _one(s, (1.0, 2.0, 3.0))
    assert d == -radius_m
    np.testing.assert_array_equal(n, (1.0, 0.0, 0.0))


def test_box_face_edge_and_corner_with_yaw() -> None:
    yaw = np.deg2rad(90.0)
    # Full size (4, 2, 6) yawed by 90 deg: world half extents are (1, 2, 3).
    b = box((10.0, 0.0, 0.0), (4.0, 2.0, 6.0), yaw_rad=yaw)
    d, n = _one(b, (10.0 + 1.0 + 0.5, 0.0, 0.0))  # face
    assert d == pytest.approx(0.5)
    np.testing.assert_allclose(n, (1.0, 0.0, 0.0), atol=1e-12)
    d, n = _one(b, (10.0 + 1.0 + 3.0, 2.0 + 4.0, 0.0))  # vertical edge
    assert d == pytest.approx(5.0)
    np.testing.assert_allclose(n, (0.6, 0.8, 0.0), atol=1e-12)
    d, n = _one(b, (10.0 - 1.0 - 1.0, -2.0 - 2.0, 3.0 + 2.0))  # corner
    assert d == pytest.approx(3.0)
    np.testing.assert_allclose(n, np.array((-1.0, -2.0, 2.0)) / 3.0, atol=1e-12)
    d, n = _one(b, (10.0, 0.0, 2.5))  # inside, nearest the top face
    assert d == pytest.approx(-0.5)
    np.testing.assert_allclose(n, (0.0, 0.0, 1.0), atol=1e-12)
    d, n = _one(b, (10.0, 0.0, 0.0))  # centre: finite, deterministic
    assert d == pytest.approx(-1.0)
    np.testing.assert_allclose(np.abs(n), (1.0, 0.0, 0.0), atol=1e-12)


def test_unbounded_cylinder_measures_horizontally_only() -> None:
    c = cylinder((0.0, 0.0), 1.0)
    for z in (-1e3, 0.0, 1e3):
        d, n = _one(c, (3.0, 4.0, z))
        assert d == pytest.approx(4.0)
        np.testing.assert_allclose(n, (0.6, 0.8, 0.0))


def test_capped_cylinder_is_a_solid() -> None:
    c = cylinder((0.0, 0.0), 1.0, z_min_m=0.0, z_max_m=2.0)
    d, n = _one(c, (0.5, 0.0, 3.0))  # above the cap
    assert d == pytest.approx(1.0)
    np.testing.assert_allclose(n, (0.0, 0.0, 1.0))
    d, n = _one(c, (4.0, 0.0, 6.0))  # beyond the rim
    assert d == pytest.approx(5.0)
    np.testing.assert_allclose(n, (0.6, 0.0, 0.8))
    d, n = _one(c, (0.0, 0.8, 1.0))  # inside, nearest the side
    assert d == pytest.approx(-0.2)
    np.testing.assert_allclose(n, (0.0, 1.0, 0.0))
    d, n = _one(c, (0.0, 0.0, 1.9))  # inside, nearest the top
    assert d == pytest.approx(-0.1)
    np.testing.assert_allclose(n, (0.0, 0.0, 1.0))


def test_point_obstacle_on_its_axis_is_finite_and_deterministic() -> None:
    d, n = _one(cylinder((2.0, 3.0), 0.0), (2.0, 3.0, 7.0))
    assert d == 0.0
    np.testing.assert_array_equal(n, (1.0, 0.0, 0.0))


def test_nonconvex_prism_inside_the_notch_is_outside() -> None:
    u = prism(U_SHAPE_XY, 0.0, 1.0)
    d, n = _one(u, (1.5, 2.0, 0.5))  # in the notch: 0.5 m from both arms
    assert d == pytest.approx(0.5)
    d, n = _one(u, (1.5, 1.2, 0.5))  # in the notch, nearest its floor
    assert d == pytest.approx(0.2)
    np.testing.assert_allclose(n, (0.0, 1.0, 0.0))
    d, n = _one(u, (0.5, 2.0, 0.5))  # inside the left arm
    assert d == pytest.approx(-0.5)
    assert contains(ObstacleSet.of([u]), (0.5, 2.0, 0.5))
    assert not contains(ObstacleSet.of([u]), (1.5, 2.0, 0.5))


def test_clockwise_polygon_is_stored_counter_clockwise() -> None:
    spec = prism(PENTAGON_XY[::-1], 0.0, 1.0)
    poly = spec.vertices
    nxt = np.roll(poly, -1, axis=0)
    doubled_area = np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1])
    assert doubled_area > 0
    assert spec.row[COL_VCOUNT] == len(PENTAGON_XY)


def test_closing_vertex_of_a_closed_line_strip_is_dropped() -> None:
    spec = prism([*PENTAGON_XY, PENTAGON_XY[0]], 0.0, 1.0)
    assert len(spec.vertices) == len(PENTAGON_XY)


# --------------------------------------------------------------------------------------------
# Packing
# --------------------------------------------------------------------------------------------


def test_packing_layout_and_vertex_slices() -> None:
    specs = [prism(PENTAGON_XY, 0.0, 1.0), sphere((1.0, 2.0, 3.0), 0.5), prism(U_SHAPE_XY, 0, 2)]
    obstacles = ObstacleSet.of(specs)
    assert obstacles.rows.shape == (3, OBSTACLE_COLS)
    assert obstacles.rows.dtype == np.float64 and obstacles.vertices.dtype == np.float64
    assert obstacles.vertices.shape == (len(PENTAGON_XY) + len(U_SHAPE_XY), 2)
    assert list(obstacles.rows[:, COL_KIND]) == [KIND_PRISM, KIND_SPHERE, KIND_PRISM]
    assert obstacles.rows[2, COL_VSTART] == len(PENTAGON_XY)
    start, count = int(obstacles.rows[2, COL_VSTART]), int(obstacles.rows[2, COL_VCOUNT])
    np.testing.assert_array_equal(obstacles.vertices[start : start + count], specs[2].vertices)
    assert not obstacles.rows.flags.writeable
    assert len(ObstacleSet.empty()) == 0
    assert cylinder((0, 0), 1).row[COL_KIND] == KIND_CYLINDER
    assert box((0, 0, 0), (1, 1, 1)).row[COL_KIND] == KIND_BOX


def test_min_clearance_of_no_obstacles_is_infinite() -> None:
    empty = ObstacleSet.empty()
    assert min_clearance(empty.rows, empty.vertices, np.zeros(3)) == math.inf
    assert not contains(empty, (0.0, 0.0, 0.0))


def test_moved_advances_by_velocity_times_dt() -> None:
    dt_s = 0.5
    v = np.array([1.0, -2.0, 0.5])
    obstacles = ObstacleSet.of([
        sphere((0.0, 0.0, 0.0), 1.0, velocity=v),
        prism(PENTAGON_XY, 0.0, 1.0, velocity=v),
        cylinder((1.0, 1.0), 0.5),
        cylinder((1.0, 1.0), 0.5, velocity=v),
    ])
    later = obstacles.moved(dt_s)
    np.testing.assert_allclose(later.rows[0, COL_CX : COL_CZ + 1], v * dt_s)
    np.testing.assert_allclose(later.vertices, np.array(PENTAGON_XY) + v[:2] * dt_s)
    assert later.rows[1, COL_ZMIN] == pytest.approx(v[2] * dt_s)
    assert later.rows[1, COL_ZMAX] == pytest.approx(1.0 + v[2] * dt_s)
    np.testing.assert_array_equal(later.rows[2], obstacles.rows[2])
    assert later.rows[3, COL_ZMAX] == math.inf
    np.testing.assert_array_equal(later.rows[:, COL_VX : COL_VZ + 1],
                                  obstacles.rows[:, COL_VX : COL_VZ + 1])
    # The geometry moved as a whole: the distance from a point moved along is unchanged.
    p = np.array([0.3, 4.0, 0.7])
    before, _ = surface_distances(obstacles.rows, obstacles.vertices, p)
    after, _ = surface_distances(later.rows, later.vertices, p + v * dt_s)
    np.testing.assert_allclose(after[[0, 1, 3]], before[[0, 1, 3]], atol=1e-12)


def test_containing_obstacle_reports_the_index() -> None:
    obstacles = ObstacleSet.of([sphere((5.0, 5.0, 5.0), 1.0), box((0, 0, 0), (2, 2, 2))])
    assert containing_obstacle(obstacles, (0.5, 0.5, 0.5)) == 1
    assert containing_obstacle(obstacles, (3.0, 0.0, 0.0)) == -1


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: cylinder((math.nan, 0.0), 1.0), "cylinder center_xy"),
        (lambda: cylinder((0.0, math.inf), 1.0), "cylinder center_xy"),
        (lambda: cylinder((0.0, 0.0, 0.0), 1.0), "cylinder center_xy"),
        (lambda: cylinder((0.0, 0.0), -1.0), "cylinder radius_m"),
        (lambda: cylinder((0.0, 0.0), math.nan), "cylinder radius_m"),
        (lambda: cylinder((0.0, 0.0), 1.0, z_min_m=2.0, z_max_m=1.0), "cylinder z_min_m"),
        (lambda: cylinder((0.0, 0.0), 1.0, z_min_m=math.nan), "cylinder z_min_m"),
        (lambda: cylinder((0.0, 0.0), 1.0, velocity=(0, math.nan, 0)), "cylinder velocity"),
        (lambda: sphere((0.0, 0.0, math.inf), 1.0), "sphere center"),
        (lambda: sphere((0.0, 0.0, 0.0), -0.1), "sphere radius_m"),
        (lambda: box((0.0, 0.0, 0.0), (1.0, 0.0, 1.0)), "box size"),
        (lambda: box((0.0, 0.0, 0.0), (1.0, -1.0, 1.0)), "box size"),
        (lambda: box((0.0, 0.0, 0.0), (1.0, 1.0)), "box size"),
        (lambda: box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), yaw_rad=math.inf), "box yaw_rad"),
        (lambda: prism([(0, 0), (1, 0)], 0.0, 1.0), "prism vertices_xy"),
        (lambda: prism([(0, 0), (1, 1), (1, 0), (0, 1)], 0.0, 1.0), "self-intersecting"),
        (lambda: prism([(0, 0), (1, 0), (2, 0)], 0.0, 1.0), "prism vertices_xy"),
        (lambda: prism([(0, 0), (2, 0), (1, 0), (1, 1)], 0.0, 1.0), "self-intersecting"),
        (lambda: prism([(0, 0), (1, 0), (1, 0), (1, 1)], 0.0, 1.0), "zero-length"),
        (lambda: prism([(0, 0), (1, math.nan), (1, 1)], 0.0, 1.0), "prism vertices_xy"),
        (lambda: prism([(0, 0, 0), (1, 0, 0), (1, 1, 0)], 0.0, 1.0), "prism vertices_xy"),
        (lambda: prism(PENTAGON_XY, 1.0, 1.0), "prism z_min_m"),
        (lambda: ObstacleSet.of([sphere((0, 0, 0), 1.0)]).moved(math.nan), "dt_s"),
    ],
)
def test_bad_input_raises_naming_the_field(make: object, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        make()  # type: ignore[operator]


def test_zero_area_polygon_is_refused() -> None:
    with pytest.raises(ValueError, match="zero area"):
        prism([(0.0, 0.0), (1.0, 1e-14), (2.0, 0.0)], 0.0, 1.0)


def test_negative_radius_message_names_field_and_value() -> None:
    with pytest.raises(ValueError, match=r"cylinder radius_m must be finite and >= 0, got -1.0"):
        cylinder((0.0, 0.0), -1.0)

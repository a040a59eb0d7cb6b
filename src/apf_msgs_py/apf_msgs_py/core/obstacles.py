"""Obstacle geometry: packed float64 arrays and the surface-distance kernel.

An obstacle set is two float64 arrays (docs/architecture.md): ``rows`` of shape
``(N, OBSTACLE_COLS)``, one row per obstacle with the columns ``COL_*``, and ``vertices`` of shape
``(M, 2)``, the counter-clockwise polygons of all prisms concatenated. Positions are in the world
frame (ENU ``odom``), metres; velocities m/s.

The constructors :func:`cylinder`, :func:`sphere`, :func:`box` and :func:`prism` validate their
input and return one :class:`ObstacleSpec`; :meth:`ObstacleSet.of` packs specs. The kernels
(:func:`surface_distances`, :func:`min_clearance`) assume validated input.

Why one module of about 640 lines (over the project's 600): it is the one definition of the
packed layout (``COL_*``, ``KIND_*``) and of everything that writes or reads it, the validating
constructors and the distance kernels, which the planner's field, the robust method, the grid
and the runner's kernels inline (``solid_distance`` is ``inline='always'``); splitting the
constructors from the kernels would put the layout in a third module that both halves and every
caller import, for no gain in what any one file has to be read with.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math

import numba
import numpy as np

COL_KIND = 0
COL_CX = 1
COL_CY = 2
COL_CZ = 3
COL_RADIUS = 4
COL_HX = 5
COL_HY = 6
COL_HZ = 7
COL_YAW = 8
COL_ZMIN = 9
COL_ZMAX = 10
COL_VSTART = 11
COL_VCOUNT = 12
COL_VX = 13
COL_VY = 14
COL_VZ = 15
OBSTACLE_COLS = 16

KIND_CYLINDER = 0
KIND_SPHERE = 1
KIND_BOX = 2
KIND_PRISM = 3
KIND_NAMES = {
    KIND_CYLINDER: "cylinder",
    KIND_SPHERE: "sphere",
    KIND_BOX: "box",
    KIND_PRISM: "prism",
}


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def as_finite_vector(value: object, name: str, size: int = 3) -> np.ndarray:
    """``value`` as a new float64 array of shape ``(size,)``; ValueError naming ``name`` if not
    that shape or not finite."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from exc
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _finite_scalar(value: object, name: str) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {number!r}")
    return number


def _z_bounds(z_min_m: object, z_max_m: object, kind: str) -> tuple[float, float]:
    """Validated z bounds: not NaN, z_min < z_max, -inf / +inf allowed for an unbounded side."""
    bounds = []
    for name, value in (("z_min_m", z_min_m), ("z_max_m", z_max_m)):
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{kind} {name} must be a number, got {value!r}") from exc
        if math.isnan(number):
            raise ValueError(f"{kind} {name} must not be NaN")
        bounds.append(number)
    z_min, z_max = bounds
    if z_min == math.inf or z_max == -math.inf or not z_min < z_max:
        raise ValueError(f"{kind} z_min_m must be < z_max_m, got z_min_m={z_min}, z_max_m={z_max}")
    return z_min, z_max


def _segments_intersect(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    """Whether the closed segments ab and cd share a point (touching counts)."""

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> bool:
        # r collinear with pq: is it within the bounding box of pq?
        return bool(
            min(p[0], q[0]) <= r[0] <= max(p[0], q[0])
            and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])
        )

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if ((o1 > 0 and o2 < 0) or (o1 < 0 and o2 > 0)) and (
        (o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0)
    ):
        return True
    return bool(
        (o1 == 0 and on_segment(a, b, c))
        or (o2 == 0 and on_segment(a, b, d))
        or (o3 == 0 and on_segment(c, d, a))
        or (o4 == 0 and on_segment(c, d, b))
    )


def _validated_polygon(vertices_xy: object) -> np.ndarray:
    """A simple polygon of shape (K, 2), K >= 3, counter-clockwise (reordered if clockwise).

    A closing vertex equal to the first (a closed LINE_STRIP) is dropped.
    """
    try:
        poly = np.array(vertices_xy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"prism vertices_xy must be (K, 2) numbers, got {vertices_xy!r}") from exc
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise ValueError(f"prism vertices_xy must have shape (K, 2), got shape {poly.shape}")
    if not np.all(np.isfinite(poly)):
        raise ValueError("prism vertices_xy must be finite")
    if len(poly) >= 2 and np.array_equal(poly[0], poly[-1]):
        poly = poly[:-1]
    count = len(poly)
    if count < 3:
        raise ValueError(f"prism vertices_xy needs at least 3 distinct vertices, got {count}")
    nxt = np.roll(poly, -1, axis=0)
    if np.any(np.all(poly == nxt, axis=1)):
        raise ValueError("prism vertices_xy has repeated consecutive vertices (zero-length edge)")
    for i in range(count):
        a, b = poly[i], poly[(i + 1) % count]
        for j in range(i + 1, count):
            c, d = poly[j], poly[(j + 1) % count]
            if j == i + 1 or (i == 0 and j == count - 1):
                # Adjacent edges share one vertex; they must not fold back onto each other.
                shared = b if j == i + 1 else a
                far_1 = a if j == i + 1 else b
                far_2 = d if j == i + 1 else c
                u, v = far_1 - shared, far_2 - shared
                cross = u[0] * v[1] - u[1] * v[0]
                if cross == 0 and float(np.dot(u, v)) > 0:
                    raise ValueError(
                        f"prism vertices_xy is self-intersecting (edges {i} and {j} overlap)"
                    )
                continue
            if _segments_intersect(a, b, c, d):
                raise ValueError(
                    f"prism vertices_xy is self-intersecting (edges {i} and {j} cross)"
                )
    doubled_area = float(np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1]))
    scale = float(np.max(np.abs(poly - poly.mean(axis=0)))) or 1.0
    if abs(doubled_area) <= 1e-12 * scale * scale:
        raise ValueError("prism vertices_xy encloses zero area")
    if doubled_area < 0:
        poly = poly[::-1].copy()
    return poly


# --------------------------------------------------------------------------------------------
# Specs and the packed set
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ObstacleSpec:
    """One validated obstacle: its kind, its packed row (vertex slice start 0) and its polygon."""

    kind: int
    row: np.ndarray
    """float64 (OBSTACLE_COLS,), read-only; COL_VSTART is relative to ``vertices``."""
    vertices: np.ndarray
    """float64 (K, 2), read-only, counter-clockwise (empty (0, 2) except for a prism)."""


def _new_row(kind: int, velocity: object, kind_name: str) -> np.ndarray:
    row = np.zeros(OBSTACLE_COLS, dtype=np.float64)
    row[COL_KIND] = kind
    row[COL_ZMIN] = -math.inf
    row[COL_ZMAX] = math.inf
    row[COL_VX : COL_VZ + 1] = as_finite_vector(velocity, f"{kind_name} velocity")
    return row


def _spec(kind: int, row: np.ndarray, vertices: np.ndarray | None = None) -> ObstacleSpec:
    verts = np.zeros((0, 2), dtype=np.float64) if vertices is None else vertices
    row.setflags(write=False)
    verts.setflags(write=False)
    return ObstacleSpec(kind=kind, row=row, vertices=verts)


def cylinder(
    center_xy: Sequence[float] | np.ndarray,
    radius_m: float,
    z_min_m: float = -math.inf,
    z_max_m: float = math.inf,
    velocity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> ObstacleSpec:
    """A vertical cylinder of axis ``center_xy`` (m), capped at ``z_min_m``/``z_max_m`` (m;
    infinite = unbounded). ``radius_m`` 0 is the paper's point obstacle (a vertical line)."""
    row = _new_row(KIND_CYLINDER, velocity, "cylinder")
    row[COL_CX : COL_CY + 1] = as_finite_vector(center_xy, "cylinder center_xy", 2)
    radius = _finite_scalar(radius_m, "cylinder radius_m")
    if radius < 0.0:
        raise ValueError(f"cylinder radius_m must be finite and >= 0, got {radius!r}")
    row[COL_RADIUS] = radius
    row[COL_ZMIN], row[COL_ZMAX] = _z_bounds(z_min_m, z_max_m, "cylinder")
    return _spec(KIND_CYLINDER, row)


def sphere(
    center: Sequence[float] | np.ndarray,
    radius_m: float,
    velocity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> ObstacleSpec:
    """A sphere of centre ``center`` (m) and radius ``radius_m`` (m, >= 0)."""
    row = _new_row(KIND_SPHERE, velocity, "sphere")
    row[COL_CX : COL_CZ + 1] = as_finite_vector(center, "sphere center")
    radius = _finite_scalar(radius_m, "sphere radius_m")
    if radius < 0.0:
        raise ValueError(f"sphere radius_m must be finite and >= 0, got {radius!r}")
    row[COL_RADIUS] = radius
    return _spec(KIND_SPHERE, row)


def box(
    center: Sequence[float] | np.ndarray,
    size: Sequence[float] | np.ndarray,
    yaw_rad: float = 0.0,
    velocity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> ObstacleSpec:
    """A box of centre ``center`` (m), full edge lengths ``size`` (m, > 0), rotated by
    ``yaw_rad`` about the world z axis."""
    row = _new_row(KIND_BOX, velocity, "box")
    row[COL_CX : COL_CZ + 1] = as_finite_vector(center, "box center")
    edges = as_finite_vector(size, "box size")
    if np.any(edges <= 0.0):
        raise ValueError(f"box size must be > 0 in every axis, got {edges.tolist()}")
    row[COL_HX : COL_HZ + 1] = 0.5 * edges
    row[COL_YAW] = _finite_scalar(yaw_rad, "box yaw_rad")
    return _spec(KIND_BOX, row)


def prism(
    vertices_xy: Sequence[Sequence[float]] | np.ndarray,
    z_min_m: float,
    z_max_m: float,
    velocity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> ObstacleSpec:
    """A simple polygon ``vertices_xy`` (K, 2) m, convex or not, extruded from ``z_min_m`` to
    ``z_max_m`` (m; infinite = unbounded). Stored counter-clockwise."""
    row = _new_row(KIND_PRISM, velocity, "prism")
    poly = _validated_polygon(vertices_xy)
    row[COL_ZMIN], row[COL_ZMAX] = _z_bounds(z_min_m, z_max_m, "prism")
    # Centre: the polygon's vertex mean and the middle of the z range when bounded (informative
    # only: the kernel reads the vertices).
    row[COL_CX : COL_CY + 1] = poly.mean(axis=0)
    if math.isfinite(row[COL_ZMIN]) and math.isfinite(row[COL_ZMAX]):
        row[COL_CZ] = 0.5 * (row[COL_ZMIN] + row[COL_ZMAX])
    row[COL_VSTART] = 0
    row[COL_VCOUNT] = len(poly)
    return _spec(KIND_PRISM, row, poly)


def _z_shift(a: np.ndarray, b: np.ndarray) -> float | None:
    """How far b's z range lies above a's (m): 0 for an unbounded range; None if the ranges
    are not the same range shifted."""
    lo_a, hi_a, lo_b, hi_b = a[COL_ZMIN], a[COL_ZMAX], b[COL_ZMIN], b[COL_ZMAX]
    if math.isfinite(lo_a) != math.isfinite(lo_b) or math.isfinite(hi_a) != math.isfinite(hi_b):
        return None
    if math.isfinite(lo_a) and math.isfinite(hi_a):
        if not math.isclose(hi_a - lo_a, hi_b - lo_b, rel_tol=1e-9, abs_tol=1e-9):
            return None
        return float(lo_b - lo_a)
    if math.isfinite(lo_a):
        return float(lo_b - lo_a)
    if math.isfinite(hi_a):
        return float(hi_b - hi_a)
    return 0.0


def displacement(a: ObstacleSpec, b: ObstacleSpec) -> np.ndarray | None:
    """How far obstacle ``b`` lies from ``a`` (3,) m if ``b`` is ``a`` translated (same kind,
    size, yaw and polygon); ``None`` if it is another shape. Used to estimate the velocity of an
    obstacle from two successive updates of the same marker."""
    if a.kind != b.kind:
        return None
    ra, rb = a.row, b.row
    if a.kind == KIND_SPHERE:
        if ra[COL_RADIUS] != rb[COL_RADIUS]:
            return None
        return rb[COL_CX : COL_CZ + 1] - ra[COL_CX : COL_CZ + 1]
    if a.kind == KIND_BOX:
        if not (np.array_equal(ra[COL_HX : COL_HZ + 1], rb[COL_HX : COL_HZ + 1])
                and ra[COL_YAW] == rb[COL_YAW]):
            return None
        return rb[COL_CX : COL_CZ + 1] - ra[COL_CX : COL_CZ + 1]
    dz = _z_shift(ra, rb)
    if dz is None:
        return None
    if a.kind == KIND_CYLINDER:
        if ra[COL_RADIUS] != rb[COL_RADIUS]:
            return None
        return np.array([rb[COL_CX] - ra[COL_CX], rb[COL_CY] - ra[COL_CY], dz])
    if a.vertices.shape != b.vertices.shape:
        return None
    shift = b.vertices.mean(axis=0) - a.vertices.mean(axis=0)
    if not np.allclose(b.vertices - shift, a.vertices, rtol=0.0, atol=1e-9):
        return None
    return np.array([shift[0], shift[1], dz])


def with_velocity(spec: ObstacleSpec, velocity: Sequence[float] | np.ndarray) -> ObstacleSpec:
    """``spec`` with its velocity (3,) m/s replaced."""
    row = spec.row.copy()
    row[COL_VX : COL_VZ + 1] = as_finite_vector(velocity, "velocity")
    return _spec(spec.kind, row, spec.vertices.copy())


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Packed obstacles: ``rows`` float64 (N, OBSTACLE_COLS), ``vertices`` float64 (M, 2).

    Both arrays are C-contiguous and read-only; pass them straight to the kernels.
    """

    rows: np.ndarray
    vertices: np.ndarray

    @classmethod
    def of(cls, specs: Iterable[ObstacleSpec]) -> ObstacleSet:
        """Pack validated specs (from :func:`cylinder`, :func:`sphere`, :func:`box`,
        :func:`prism`) in order; obstacle k of the set is the k-th spec."""
        rows = []
        polygons = []
        start = 0
        for spec in specs:
            if not isinstance(spec, ObstacleSpec):
                raise ValueError(f"ObstacleSet.of needs ObstacleSpec items, got {spec!r}")
            row = spec.row.copy()
            if spec.kind == KIND_PRISM:
                row[COL_VSTART] = start
                start += len(spec.vertices)
                polygons.append(spec.vertices)
            rows.append(row)
        packed_rows = (
            np.array(rows, dtype=np.float64)
            if rows
            else np.zeros((0, OBSTACLE_COLS), dtype=np.float64)
        )
        packed_vertices = (
            np.ascontiguousarray(np.concatenate(polygons), dtype=np.float64)
            if polygons
            else np.zeros((0, 2), dtype=np.float64)
        )
        return cls(_readonly(packed_rows), _readonly(packed_vertices))

    @classmethod
    def empty(cls) -> ObstacleSet:
        """A set with no obstacles."""
        return cls.of([])

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def moved(self, dt_s: float | Sequence[float] | np.ndarray) -> ObstacleSet:
        """The set ``dt_s`` seconds later (one time for all, or one per obstacle): centres,
        prism vertices and finite z bounds advanced by each obstacle's velocity times its
        ``dt_s``."""
        if np.ndim(dt_s) == 0:
            dt = np.full(len(self), _finite_scalar(dt_s, "dt_s"))
        else:
            dt = np.asarray(dt_s, dtype=np.float64)
            if dt.shape != (len(self),) or not np.isfinite(dt).all():
                raise ValueError(
                    f"dt_s must be finite, one per obstacle ({len(self)}), got {dt_s!r}"
                )
        rows = self.rows.copy()
        vertices = self.vertices.copy()
        step = rows[:, COL_VX : COL_VZ + 1] * dt[:, None]
        rows[:, COL_CX : COL_CZ + 1] += step
        # +-inf stays +-inf (the velocity is finite).
        rows[:, COL_ZMIN] += step[:, 2]
        rows[:, COL_ZMAX] += step[:, 2]
        for k in np.flatnonzero(rows[:, COL_KIND] == KIND_PRISM):
            start, count = int(rows[k, COL_VSTART]), int(rows[k, COL_VCOUNT])
            vertices[start : start + count] += step[k, 0:2]
        return ObstacleSet(_readonly(rows), _readonly(vertices))

    @property
    def moving(self) -> bool:
        """Whether any obstacle has a non-zero velocity."""
        return bool(np.any(self.rows[:, COL_VX : COL_VZ + 1] != 0.0))


# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def extruded_distance(dr, ux, uy, pz, z_min, z_max):
    """Signed distance and outward normal of a vertical extrusion over [z_min, z_max], given the
    signed horizontal distance ``dr`` to its footprint and the unit horizontal normal (ux, uy)."""
    above = pz - z_max
    below = z_min - pz
    if above >= below:
        dz = above
        sz = 1.0
    else:
        dz = below
        sz = -1.0
    if dr > 0.0 and dz > 0.0:
        d = math.sqrt(dr * dr + dz * dz)
        return d, dr * ux / d, dr * uy / d, dz * sz / d
    if dz > 0.0:
        return dz, 0.0, 0.0, sz
    if dr > 0.0 or dr >= dz:
        return dr, ux, uy, 0.0
    return dz, 0.0, 0.0, sz


@numba.njit(cache=True)
def _polygon_signed_distance(vertices, start, count, x, y):
    """Signed distance from (x, y) to a CCW simple polygon's boundary (negative inside) and the
    outward unit normal. Inside test by crossing number."""
    best = math.inf
    bdx = 0.0
    bdy = 0.0
    enx = 1.0
    eny = 0.0
    inside = False
    for k in range(count):
        ax = vertices[start + k, 0]
        ay = vertices[start + k, 1]
        j = start + k + 1 if k + 1 < count else start
        bx = vertices[j, 0]
        by = vertices[j, 1]
        ex = bx - ax
        ey = by - ay
        length2 = ex * ex + ey * ey
        t = ((x - ax) * ex + (y - ay) * ey) / length2
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        dx = x - (ax + t * ex)
        dy = y - (ay + t * ey)
        d2 = dx * dx + dy * dy
        if d2 < best:
            best = d2
            bdx = dx
            bdy = dy
            length = math.sqrt(length2)
            enx = ey / length  # outward normal of a CCW edge
            eny = -ex / length
        if (ay > y) != (by > y):
            if x < ax + (y - ay) * ex / ey:
                inside = not inside
    d = math.sqrt(best)
    if d == 0.0:
        return 0.0, enx, eny
    if inside:
        return -d, -bdx / d, -bdy / d
    return d, bdx / d, bdy / d


@numba.njit(cache=True, inline='always')
def solid_distance(kind, cx, cy, cz, radius, hx, hy, hz, yaw, z_min, z_max, px, py,
                   pz):
    """:func:`obstacle_distance` of a sphere, cylinder or box given its row's values (``COL_*``)
    rather than the arrays: ``(d, nx, ny, nz)``. For hot loops: a kernel called with arrays
    counts references to them on every call."""
    if kind == KIND_SPHERE:
        dx = px - cx
        dy = py - cy
        dz = pz - cz
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        if r == 0.0:
            return -radius, 1.0, 0.0, 0.0
        return r - radius, dx / r, dy / r, dz / r
    if kind == KIND_CYLINDER:
        dx = px - cx
        dy = py - cy
        r = math.sqrt(dx * dx + dy * dy)
        if r == 0.0:
            ux = 1.0
            uy = 0.0
        else:
            ux = dx / r
            uy = dy / r
        return extruded_distance(r - radius, ux, uy, pz, z_min, z_max)
    if kind == KIND_BOX:
        c = math.cos(yaw)
        s = math.sin(yaw)
        dx = px - cx
        dy = py - cy
        q0 = c * dx + s * dy
        q1 = -s * dx + c * dy
        q2 = pz - cz
        s0 = 1.0 if q0 >= 0.0 else -1.0
        s1 = 1.0 if q1 >= 0.0 else -1.0
        s2 = 1.0 if q2 >= 0.0 else -1.0
        a0 = abs(q0) - hx
        a1 = abs(q1) - hy
        a2 = abs(q2) - hz
        if a0 > 0.0 or a1 > 0.0 or a2 > 0.0:
            o0 = s0 * max(a0, 0.0)
            o1 = s1 * max(a1, 0.0)
            o2 = s2 * max(a2, 0.0)
            d = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
            n0 = o0 / d
            n1 = o1 / d
            n2 = o2 / d
        elif a0 >= a1 and a0 >= a2:
            d = a0
            n0, n1, n2 = s0, 0.0, 0.0
        elif a1 >= a2:
            d = a1
            n0, n1, n2 = 0.0, s1, 0.0
        else:
            d = a2
            n0, n1, n2 = 0.0, 0.0, s2
        return d, c * n0 - s * n1, s * n0 + c * n1, n2
    return math.nan, 1.0, 0.0, 0.0  # not reached: a prism (see obstacle_distance)


@numba.njit(cache=True)
def obstacle_distance(rows, vertices, i, px, py, pz):
    """Signed surface distance (m) from (px, py, pz) to obstacle ``i`` and the outward unit
    normal (nx, ny, nz): ``(d, nx, ny, nz)``. Negative inside (minus the depth); degenerate
    directions (on an axis, at a centre) resolve to +x."""
    kind = int(rows[i, COL_KIND])
    if kind != KIND_PRISM:
        return solid_distance(kind, rows[i, COL_CX], rows[i, COL_CY], rows[i, COL_CZ],
                              rows[i, COL_RADIUS], rows[i, COL_HX], rows[i, COL_HY],
                              rows[i, COL_HZ], rows[i, COL_YAW], rows[i, COL_ZMIN],
                              rows[i, COL_ZMAX], px, py, pz)
    # KIND_PRISM
    dr, ux, uy = _polygon_signed_distance(
        vertices, int(rows[i, COL_VSTART]), int(rows[i, COL_VCOUNT]), px, py
    )
    return extruded_distance(dr, ux, uy, pz, rows[i, COL_ZMIN], rows[i, COL_ZMAX])


@numba.njit(cache=True)
def moved_into(rows, vertices, dt_s, rows_out, vertices_out):
    """Write the set ``dt_s`` seconds later into ``rows_out``/``vertices_out`` (same shapes):
    centres, prism vertices and finite z bounds advanced by each velocity times ``dt_s``
    (the kernel form of :meth:`ObstacleSet.moved`). Returns whether anything moves."""
    moving = False
    rows_out[:] = rows
    vertices_out[:] = vertices
    for i in range(rows.shape[0]):
        vx = rows[i, COL_VX]
        vy = rows[i, COL_VY]
        vz = rows[i, COL_VZ]
        if vx == 0.0 and vy == 0.0 and vz == 0.0:
            continue
        moving = True
        rows_out[i, COL_CX] += vx * dt_s
        rows_out[i, COL_CY] += vy * dt_s
        rows_out[i, COL_CZ] += vz * dt_s
        rows_out[i, COL_ZMIN] += vz * dt_s  # +-inf stays +-inf
        rows_out[i, COL_ZMAX] += vz * dt_s
        if int(rows[i, COL_KIND]) == KIND_PRISM:
            start = int(rows[i, COL_VSTART])
            for k in range(start, start + int(rows[i, COL_VCOUNT])):
                vertices_out[k, 0] += vx * dt_s
                vertices_out[k, 1] += vy * dt_s
    return moving


@numba.njit(cache=True)
def surface_distances(rows, vertices, p):
    """Distances (m) from ``p`` (3,) to each obstacle surface, float64 (N,), and the unit
    normals from the closest surface point toward ``p``, float64 (N, 3).

    Inside an obstacle the distance is minus the depth (finite) and the normal points out
    through the nearest face.
    """
    n = rows.shape[0]
    dist = np.empty(n)
    normal = np.empty((n, 3))
    for i in range(n):
        d, nx, ny, nz = obstacle_distance(rows, vertices, i, p[0], p[1], p[2])
        dist[i] = d
        normal[i, 0] = nx
        normal[i, 1] = ny
        normal[i, 2] = nz
    return dist, normal


@numba.njit(cache=True)
def min_clearance(rows, vertices, p):
    """The smallest signed surface distance (m) from ``p`` to any obstacle; +inf if none."""
    best = math.inf
    for i in range(rows.shape[0]):
        d, _, _, _ = obstacle_distance(rows, vertices, i, p[0], p[1], p[2])
        if d < best:
            best = d
    return best


def containing_obstacle(obstacles: ObstacleSet, p: object) -> int:
    """Index of the first obstacle that ``p`` (3,) m lies inside or on the surface of; -1 if
    none."""
    point = as_finite_vector(p, "p")
    dist, _ = surface_distances(obstacles.rows, obstacles.vertices, point)
    hits = np.flatnonzero(dist <= 0.0)
    return int(hits[0]) if len(hits) else -1


def contains(obstacles: ObstacleSet, p: object) -> bool:
    """Whether ``p`` (3,) m lies inside or on the surface of any obstacle."""
    return containing_obstacle(obstacles, p) >= 0

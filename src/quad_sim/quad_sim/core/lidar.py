"""A simulated multi-channel spinning LiDAR: exact ray casting against the scene (numba, no ROS).

Every beam of the layout (:class:`apf_msgs_py.core.lidar_spec.LidarSpec`, defaults an Ouster
OS0-32 at 10 Hz: 32 x 1024 beams) is cast from the vehicle's centre along its direction in
``base_link`` rotated into ``odom`` by the vehicle's attitude, against every obstacle shape of the
packed set (:mod:`apf_msgs_py.core.obstacles`: spheres, capped or unbounded vertical cylinders,
yawed boxes, extruded polygons) and the ground plane ``z = ground_z``. A beam returns its
**nearest** hit, so whatever lies behind a nearer surface is hidden (occlusion). A hit nearer
than ``min_range_m`` or farther than ``max_range_m`` (after noise) is no return; a beam that hits
nothing is no return. Range noise is near-Gaussian (``range_noise_m``; :func:`gaussian`),
drawn from a counter-based hash of (seed, scan index, beam), so a scan is the same on every run
and in every thread.

The paper's radius-0 obstacles are cast with ``point_obstacle_radius_m``.

Culling (exact, only to save time): a beam is tested against an obstacle only if its column's
azimuth band in ``odom`` (from three of its beams, widened by a margin) overlaps the wedge the
obstacle's horizontal bounding circle (or, for a box or a prism, its corners) subtends, and
the obstacle is within range; the columns
tried are one index range around the wedge (the bands' largest offset from even spacing, which
tilt causes, widens it), and the channels tried those whose elevations, widened by the tilt,
meet the elevation interval of the obstacle's bounding cylinder. The tests pin
every shape against an oracle with the culling in place.

Kernels: :func:`scan_ranges` (the range image, channels x columns, ``inf`` = no return),
:func:`ranges_to_points` (the cloud in ``base_link``); :class:`Lidar` wraps them for Python.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import (
    L_CHANNELS,
    L_COLUMNS,
    L_POINT_R,
    L_RMAX,
    L_RMIN,
    L_SEED,
    L_SIGMA,
    LidarSpec,
    beam_trig,
    channel_elevation,
    column_step,
    full_circle,
    wrap_pi,
)
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HX,
    COL_HY,
    COL_HZ,
    COL_KIND,
    COL_RADIUS,
    COL_VCOUNT,
    COL_VSTART,
    COL_YAW,
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_SPHERE,
    ObstacleSet,
    as_finite_vector,
)

AZIMUTH_MARGIN_RAD = 0.01
"""Extra width (rad) of a column's azimuth band in the culling (its three sampled beams bound
the band up to the curvature of the beam arc, far below this)."""
_EPS = 1e-12

# The kernels compile with error_model='numpy' (no zero-divisor checks, as the planner's map):
# every division here is by a direction component or a denominator checked against _EPS, by the
# y extent of a polygon edge that crosses the point's y, by a horizontal distance beyond a
# footprint's radius, or by the column step.


@numba.njit(cache=True, error_model='numpy')
def _splitmix(x):
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@numba.njit(cache=True, error_model='numpy')
def gaussian(seed, scan, ray):
    """A number of mean 0 and variance 1 that depends only on (seed, scan, ray): the sum of the
    four 16-bit uniforms of one splitmix64 hash, standardised (Irwin-Hall of order 4: within
    1 % of the normal's quantiles up to 2.5 sigma, bounded at 3.46 sigma; a fifth of the cost
    of Box-Muller, and a range error has no heavier tails to miss)."""
    h = _splitmix(np.uint64(seed) * np.uint64(0x100000001B3)
                  ^ _splitmix(np.uint64(scan) * np.uint64(0x9E3779B1) ^ np.uint64(ray)))
    m = np.uint64(0xFFFF)
    total = (float(h & m) + float((h >> np.uint64(16)) & m) + float((h >> np.uint64(32)) & m)
             + float(h >> np.uint64(48)) + 2.0) * (1.0 / 65536.0)
    # Four uniforms on (0, 1): mean 2, variance 4/12.
    return (total - 2.0) * 1.7320508075688772


@numba.njit(cache=True, error_model='numpy')
def _slab(o, d, lo, hi):
    """Parameter interval of the line ``o + t d`` within ``lo <= x <= hi`` (infinite bounds
    allowed); ``(1, -1)`` if empty."""
    if abs(d) < _EPS:
        if o < lo or o > hi:
            return 1.0, -1.0
        return -math.inf, math.inf
    ta = (lo - o) / d
    tb = (hi - o) / d
    if math.isnan(ta):
        ta = -math.inf
    if math.isnan(tb):
        tb = math.inf
    return min(ta, tb), max(ta, tb)


@numba.njit(cache=True, error_model='numpy')
def _enter(t0, t1):
    """The entry parameter of the interval [t0, t1] seen from outside (t0 >= 0), else inf (no
    hit ahead, or the origin inside the solid)."""
    if t0 <= t1 and t0 >= 0.0:
        return t0
    return math.inf


@numba.njit(cache=True, error_model='numpy')
def _circle_interval(cx, cy, r, ox, oy, dx, dy):
    """Parameter interval of the line within the vertical cylinder of axis (cx, cy), radius r."""
    a = dx * dx + dy * dy
    qx = ox - cx
    qy = oy - cy
    c = qx * qx + qy * qy - r * r
    if a < _EPS:
        if c <= 0.0:
            return -math.inf, math.inf
        return 1.0, -1.0
    b = dx * qx + dy * qy
    disc = b * b - a * c
    if disc < 0.0:
        return 1.0, -1.0
    s = math.sqrt(disc)
    return (-b - s) / a, (-b + s) / a


@numba.njit(cache=True, error_model='numpy')
def _inside_polygon(vertices, start, count, x, y):
    inside = False
    for k in range(count):
        ax = vertices[start + k, 0]
        ay = vertices[start + k, 1]
        j = start + k + 1 if k + 1 < count else start
        bx = vertices[j, 0]
        by = vertices[j, 1]
        if (ay > y) != (by > y):
            if x < ax + (y - ay) * (bx - ax) / (by - ay):
                inside = not inside
    return inside


@numba.njit(cache=True, error_model='numpy', inline='always')
def ray_hit(rows, vertices, i, ox, oy, oz, dx, dy, dz, point_r):
    """Distance (m) along the unit ray ``o + t d`` to where it enters obstacle ``i``; ``inf``
    if it misses it, or if ``o`` lies inside it. Radius-0 spheres and cylinders are cast with
    ``point_r``."""
    kind = int(rows[i, COL_KIND])
    if kind == KIND_SPHERE:
        r = rows[i, COL_RADIUS]
        if r <= 0.0:
            r = point_r
        qx = ox - rows[i, COL_CX]
        qy = oy - rows[i, COL_CY]
        qz = oz - rows[i, COL_CZ]
        b = dx * qx + dy * qy + dz * qz
        c = qx * qx + qy * qy + qz * qz - r * r
        disc = b * b - c
        if disc < 0.0 or c < 0.0:
            return math.inf
        t = -b - math.sqrt(disc)
        return t if t >= 0.0 else math.inf
    if kind == KIND_CYLINDER:
        r = rows[i, COL_RADIUS]
        if r <= 0.0:
            r = point_r
        t0, t1 = _circle_interval(rows[i, COL_CX], rows[i, COL_CY], r, ox, oy, dx, dy)
        if t0 > t1:
            return math.inf
        z0, z1 = _slab(oz, dz, rows[i, COL_ZMIN], rows[i, COL_ZMAX])
        return _enter(max(t0, z0), min(t1, z1))
    if kind == KIND_BOX:
        c = math.cos(rows[i, COL_YAW])
        s = math.sin(rows[i, COL_YAW])
        px = ox - rows[i, COL_CX]
        py = oy - rows[i, COL_CY]
        lx = c * px + s * py
        ly = -s * px + c * py
        ux = c * dx + s * dy
        uy = -s * dx + c * dy
        hx = rows[i, COL_HX]
        hy = rows[i, COL_HY]
        hz = rows[i, COL_HZ]
        a0, a1 = _slab(lx, ux, -hx, hx)
        b0, b1 = _slab(ly, uy, -hy, hy)
        cz = rows[i, COL_CZ]
        c0, c1 = _slab(oz, dz, cz - hz, cz + hz)
        return _enter(max(a0, max(b0, c0)), min(a1, min(b1, c1)))
    # KIND_PRISM: the walls (edges extruded over [z_min, z_max]) and the two caps.
    start = int(rows[i, COL_VSTART])
    count = int(rows[i, COL_VCOUNT])
    z_min = rows[i, COL_ZMIN]
    z_max = rows[i, COL_ZMAX]
    if oz >= z_min and oz <= z_max and _inside_polygon(vertices, start, count, ox, oy):
        return math.inf
    best = math.inf
    for k in range(count):
        ax = vertices[start + k, 0]
        ay = vertices[start + k, 1]
        j = start + k + 1 if k + 1 < count else start
        ex = vertices[j, 0] - ax
        ey = vertices[j, 1] - ay
        denom = dx * ey - dy * ex
        if abs(denom) < _EPS:
            continue
        wx = ax - ox
        wy = ay - oy
        t = (wx * ey - wy * ex) / denom
        u = (wx * dy - wy * dx) / denom
        if t < 0.0 or u < 0.0 or u > 1.0 or t >= best:
            continue
        z = oz + t * dz
        if z >= z_min and z <= z_max:
            best = t
    if abs(dz) > _EPS:
        for zc in (z_min, z_max):
            if not math.isfinite(zc):
                continue
            t = (zc - oz) / dz
            if t < 0.0 or t >= best:
                continue
            if _inside_polygon(vertices, start, count, ox + t * dx, oy + t * dy):
                best = t
    return best


@numba.njit(cache=True, error_model='numpy')
def _footprint(rows, vertices, i, point_r):
    """Horizontal bounding circle (cx, cy, r) and z bounds (z_lo, z_hi) of obstacle ``i``."""
    kind = int(rows[i, COL_KIND])
    cx = rows[i, COL_CX]
    cy = rows[i, COL_CY]
    if kind == KIND_SPHERE:
        r = max(rows[i, COL_RADIUS], point_r)
        return cx, cy, r, rows[i, COL_CZ] - r, rows[i, COL_CZ] + r
    if kind == KIND_CYLINDER:
        return cx, cy, max(rows[i, COL_RADIUS], point_r), rows[i, COL_ZMIN], rows[i, COL_ZMAX]
    if kind == KIND_BOX:
        hx = rows[i, COL_HX]
        hy = rows[i, COL_HY]
        return (cx, cy, math.sqrt(hx * hx + hy * hy), rows[i, COL_CZ] - rows[i, COL_HZ],
                rows[i, COL_CZ] + rows[i, COL_HZ])
    start = int(rows[i, COL_VSTART])
    count = int(rows[i, COL_VCOUNT])
    r2 = 0.0
    for k in range(start, start + count):
        ddx = vertices[k, 0] - cx
        ddy = vertices[k, 1] - cy
        r2 = max(r2, ddx * ddx + ddy * ddy)
    return cx, cy, math.sqrt(r2), rows[i, COL_ZMIN], rows[i, COL_ZMAX]


@numba.njit(cache=True, error_model='numpy')
def _polygon_wedge(xs, ys, count, ox, oy):
    """``(centre, half width)`` (rad) of the azimuths the closed polygon ``xs, ys`` (``count``
    vertices) spans seen from (ox, oy); half width pi when it winds around the origin. Along a
    straight edge the azimuth is monotone, so the vertices' unwrapped azimuths bound it."""
    a0 = math.atan2(ys[0] - oy, xs[0] - ox)
    prev = 0.0
    lo = 0.0
    hi = 0.0
    for k in range(1, count + 1):
        kk = k % count
        a = math.atan2(ys[kk] - oy, xs[kk] - ox) - a0
        d = wrap_pi(a - prev)
        prev += d
        lo = min(lo, prev)
        hi = max(hi, prev)
    if abs(prev) > math.pi or hi - lo >= 2.0 * math.pi:
        return 0.0, math.pi
    return a0 + 0.5 * (lo + hi), 0.5 * (hi - lo)


@numba.njit(cache=True, error_model='numpy')
def beam_directions(spec, rot):
    """Unit beam directions in ``odom`` (channels, columns, 3) for the body->world rotation
    ``rot`` (3, 3)."""
    nch = int(spec[L_CHANNELS])
    ncol = int(spec[L_COLUMNS])
    ces, ses, ca, sa, _ = beam_trig(spec)
    dirs = np.empty((nch, ncol, 3))
    for k in range(nch):
        ce = ces[k]
        se = ses[k]
        # world = rot @ (ce ca, ce sa, se)
        r0 = rot[0, 0] * ce
        r1 = rot[0, 1] * ce
        r2 = rot[0, 2] * se
        s0 = rot[1, 0] * ce
        s1 = rot[1, 1] * ce
        s2 = rot[1, 2] * se
        u0 = rot[2, 0] * ce
        u1 = rot[2, 1] * ce
        u2 = rot[2, 2] * se
        for j in range(ncol):
            dirs[k, j, 0] = r0 * ca[j] + r1 * sa[j] + r2
            dirs[k, j, 1] = s0 * ca[j] + s1 * sa[j] + s2
            dirs[k, j, 2] = u0 * ca[j] + u1 * sa[j] + u2
    return dirs


@numba.njit(cache=True, error_model='numpy')
def scan_ranges(spec, rows, vertices, ground_z, origin, rot, scan_index,
                ranges):
    """One scan from ``origin`` (3,) with the body->world rotation ``rot`` (3, 3) into
    ``ranges`` (channels, columns): the measured range of each beam (m, noise included) or
    ``inf`` for no return."""
    nch = int(spec[L_CHANNELS])
    ncol = int(spec[L_COLUMNS])
    r_min = spec[L_RMIN]
    r_max = spec[L_RMAX]
    point_r = spec[L_POINT_R]
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    dirs = beam_directions(spec, rot)
    # Ground plane first; obstacles then keep the nearest hit per beam.
    for k in range(nch):
        for j in range(ncol):
            dz = dirs[k, j, 2]
            t = math.inf
            if dz < -_EPS and oz >= ground_z:
                t = (ground_z - oz) / dz
            ranges[k, j] = t
    # Each column's azimuth band in odom (centre, half width), for the culling.
    band_c = np.empty(ncol)
    band_w = np.empty(ncol)
    mid = nch // 2
    angles = np.empty(3)
    for j in range(ncol):
        full = False
        for m in range(3):
            k = 0 if m == 0 else (mid if m == 1 else nch - 1)
            hx = dirs[k, j, 0]
            hy = dirs[k, j, 1]
            if hx * hx + hy * hy < 1e-6:
                full = True
            angles[m] = math.atan2(hy, hx)
        c = angles[1]
        w = max(abs(wrap_pi(angles[0] - c)), abs(wrap_pi(angles[2] - c)))
        band_c[j] = c
        band_w[j] = math.inf if full else w + AZIMUTH_MARGIN_RAD
    # Column j's band centre lies within ``dev`` of ``band_c[0] + j * step``: an obstacle's
    # candidate columns are then one index range around its wedge, not every column.
    full_fov = full_circle(spec)
    step = column_step(spec)
    dev = 0.0
    for j in range(ncol):
        dev = max(dev, abs(wrap_pi(band_c[j] - (band_c[0] + j * step))) + band_w[j])
    # Channel k's beams lie within ``tilt`` of its elevation in odom (tilt: the angle between
    # the body's z axis and odom's); channels are culled by an obstacle's elevation interval.
    tilt = math.acos(max(-1.0, min(1.0, rot[2, 2]))) + 1e-6
    poly_x = np.empty(16)
    poly_y = np.empty(16)
    el_lo_k = np.empty(nch)
    el_hi_k = np.empty(nch)
    for k in range(nch):
        el = channel_elevation(spec, k)
        el_lo_k[k] = el - tilt
        el_hi_k[k] = el + tilt
    # Nearest footprint first: a beam whose nearest hit so far (the ground's, or a nearer
    # obstacle's) lies before an obstacle's footprint cannot hit it nearer, so the obstacles it
    # hides are never cast against (the nearest hit is a minimum: the order changes no bit).
    nearest = np.empty(rows.shape[0])
    for i in range(rows.shape[0]):
        fx, fy, fr, _, _ = _footprint(rows, vertices, i, point_r)
        nearest[i] = math.sqrt((fx - ox) ** 2 + (fy - oy) ** 2) - fr
    order = np.argsort(nearest)
    for ii in range(rows.shape[0]):
        i = order[ii]
        fx, fy, fr, z_lo, z_hi = _footprint(rows, vertices, i, point_r)
        hdx = fx - ox
        hdy = fy - oy
        dh = math.sqrt(hdx * hdx + hdy * hdy)
        if dh - fr > r_max or z_lo > oz + r_max or z_hi < oz - r_max:
            continue
        everywhere = dh <= fr + 1e-9
        phi = math.atan2(hdy, hdx)
        beta = math.pi if everywhere else math.asin(min(fr / dh, 1.0))
        kind = int(rows[i, COL_KIND])
        if kind == KIND_BOX or (kind != KIND_SPHERE and kind != KIND_CYLINDER):
            # Polygonal footprints: the wedge of their corners (tighter than the circle's, and
            # finite from inside the circle, e.g. in the mouth of a U).
            if kind == KIND_BOX:
                c = math.cos(rows[i, COL_YAW])
                sn = math.sin(rows[i, COL_YAW])
                hx = rows[i, COL_HX]
                hy = rows[i, COL_HY]
                for q in range(4):
                    lx = hx if (q == 0 or q == 3) else -hx
                    ly = hy if q < 2 else -hy
                    poly_x[q] = fx + c * lx - sn * ly
                    poly_y[q] = fy + sn * lx + c * ly
                count = 4
            else:
                start = int(rows[i, COL_VSTART])
                count = int(rows[i, COL_VCOUNT])
                if count > poly_x.shape[0]:
                    poly_x = np.empty(count)
                    poly_y = np.empty(count)
                for q in range(count):
                    poly_x[q] = vertices[start + q, 0]
                    poly_y[q] = vertices[start + q, 1]
            phi, beta = _polygon_wedge(poly_x, poly_y, count, ox, oy)
            everywhere = beta >= math.pi
        if everywhere or beta + dev >= math.pi or ncol == 1:
            j_lo = 0
            j_hi = ncol - 1
        else:
            rel = wrap_pi(phi - band_c[0])
            if full_fov and rel < 0.0:
                rel += 2.0 * math.pi
            j_lo = int(math.floor((rel - beta - dev) / step))
            j_hi = int(math.ceil((rel + beta + dev) / step))
            if not full_fov:
                j_lo = max(j_lo, 0)
                j_hi = min(j_hi, ncol - 1)
        # The obstacle's elevation interval seen from the origin (bounding cylinder).
        near = max(dh - fr, 0.0)
        far = dh + fr
        up = z_hi - oz
        down = z_lo - oz
        if everywhere:
            e_lo = -0.5 * math.pi if down < 0.0 else math.atan2(down, far)
            e_hi = 0.5 * math.pi if up > 0.0 else math.atan2(up, far)
        else:
            e_lo = math.atan2(down, near if down < 0.0 else far)
            e_hi = math.atan2(up, far if up < 0.0 else near)
        k_lo = nch
        k_hi = -1
        for k in range(nch):
            if el_hi_k[k] >= e_lo and el_lo_k[k] <= e_hi:
                k_lo = min(k_lo, k)
                k_hi = max(k_hi, k)
        if k_hi < 0:
            continue
        for jj in range(j_lo, j_hi + 1):
            j = jj if 0 <= jj < ncol else jj % ncol
            if not everywhere and abs(wrap_pi(band_c[j] - phi)) > band_w[j] + beta:
                continue
            for k in range(k_lo, k_hi + 1):
                if ranges[k, j] <= near:
                    continue  # hit before this footprint begins (a hit's range >= near)
                t = ray_hit(rows, vertices, i, ox, oy, oz, dirs[k, j, 0], dirs[k, j, 1],
                            dirs[k, j, 2], point_r)
                if t < ranges[k, j]:
                    ranges[k, j] = t
    sigma = spec[L_SIGMA]
    seed = int(spec[L_SEED])
    for k in range(nch):
        for j in range(ncol):
            t = ranges[k, j]
            if not math.isfinite(t):
                continue
            if sigma > 0.0:
                t += sigma * gaussian(seed, scan_index, k * ncol + j)
            ranges[k, j] = t if (t >= r_min and t <= r_max) else math.inf


@numba.njit(cache=True, error_model='numpy')
def ranges_to_points(spec, ranges, out):
    """The returns of a range image as points in ``base_link`` (m) into ``out`` (>= rays, 3), in
    channel-major beam order; returns how many."""
    ident = np.eye(3)
    dirs = beam_directions(spec, ident)
    n = 0
    for k in range(ranges.shape[0]):
        for j in range(ranges.shape[1]):
            t = ranges[k, j]
            if math.isfinite(t):
                for a in range(3):
                    out[n, a] = t * dirs[k, j, a]
                n += 1
    return n


class Lidar:
    """The simulated sensor for Python callers (the simulator node, tests, benchmarks)."""

    def __init__(self, spec: LidarSpec | None = None) -> None:
        self.spec = spec or LidarSpec()
        self._spec = self.spec.as_array()
        self._ranges = np.empty((self.spec.channels, self.spec.columns))
        self._points = np.empty((self.spec.rays, 3))

    def ranges(self, obstacles: ObstacleSet, ground_z_m: float, position: object,
               rotation: np.ndarray, scan_index: int = 0) -> np.ndarray:
        """The range image (channels, columns) m, ``inf`` = no return (a new array)."""
        p = as_finite_vector(position, 'position')
        rot = np.ascontiguousarray(rotation, dtype=np.float64)
        if rot.shape != (3, 3) or not np.isfinite(rot).all():
            raise ValueError(f'rotation must be a finite (3, 3) matrix, got shape {rot.shape}')
        scan_ranges(self._spec, obstacles.rows, obstacles.vertices, float(ground_z_m), p, rot,
                    int(scan_index), self._ranges)
        return self._ranges.copy()

    def points(self, obstacles: ObstacleSet, ground_z_m: float, position: object,
               rotation: np.ndarray, scan_index: int = 0) -> np.ndarray:
        """One scan's cloud in ``base_link`` (K, 3) m, float64."""
        ranges = self.ranges(obstacles, ground_z_m, position, rotation, scan_index)
        n = ranges_to_points(self._spec, ranges, self._points)
        return self._points[:n].copy()

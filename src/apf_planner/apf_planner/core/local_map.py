"""The planner's local map of sensed obstacles: a bounded voxel hash map built from point clouds,
and the obstacle sets every APF method reads from it (numba, no ROS).

**Cells.** Space is cut into cubes of ``voxel_m``; the map stores only occupied cells, in a
fixed-capacity hash map (``capacity`` cells, open addressing), each with a representative point
(the running mean of the returns that fell in it, so it lies on the sensed surface), an evidence
score and the time of its last return. One integration of a cloud (:func:`map_integrate`), with
the sensor's position and attitude at the scan:

1. **Clearing along beams.** The cloud is binned (:func:`cloud_image`; a sensor's organized
   range image is the same image, :func:`image_of_ranges`) into the sensor's beams (the layout of
   :class:`apf_msgs_py.core.lidar_spec.LidarSpec`: channel by elevation, column by azimuth, in
   the sensor frame), keeping the nearest return per beam; a beam without a return counts as
   free up to ``max_range_m`` when ``clear_no_return`` (a spinning LiDAR returns nothing only
   where nothing lies within range). A stored cell that a beam passes through (the beam's axis
   within half a voxel of the cell's point) and that the beam's return lies beyond by more than
   ``clear_margin_m`` was seen through: its score drops by one, and at zero the cell is free.
   This is ray clearing done per cell rather than per beam step (the cost grows with the cells
   stored, not with the beams times their length).
2. **Decay and bounds.** A cell without a return for ``decay_s``, or farther than ``radius_m``
   from the sensor, is dropped; so is any return beyond ``radius_m``. The memory is the fixed
   capacity: when it is full, new cells are refused (counted in ``dropped``) until others go.
3. **Returns.** Each return above the ground band (``ground_z + ground_band_m``: the ground is
   the planner's own half-space, :func:`apf_planner.core.robust.ground_filter`, not an obstacle)
   raises its cell's score by one, up to ``hit_max``, and moves its point.
4. **Clusters.** Occupied cells are grouped into connected components (26-neighbourhood) by
   union-find, run on the column segments of the hard set below (a segment is a run of cells,
   connected by construction): a cylinder seen as a dense cloud is one cluster.

**What the planner reads.** Two packed obstacle sets of :mod:`apf_msgs_py.core.obstacles`, so
every kernel of the methods runs on them unchanged:

- the **field set** (:func:`map_field_rows`, each planning step): one radius-0 sphere per
  cluster, at the cluster's surface point nearest the vehicle (nearest over the cluster's boxes
  of the hard set below). The repulsion of a cluster is then the
  repulsion of one obstacle at its nearest surface point, which is what the shape gives (the
  field of a shape is the term of its nearest surface point): thousands of points never become
  thousands of obstacles, and the gains mean what they mean for shapes;
- the **hard set** (built at each integration): the occupied cells as vertical segments (boxes
  of zero width), one per run of adjacent cells stacked in a column, at the mean x, y of the
  cells' points and over their z range +- half a voxel, for what needs the whole geometry: the
  robust method's braking-aware safety filter, its escape grid and line-of-sight checks.

Moving obstacles are seen where they are now: the cells they leave are seen through and cleared
within ``hit_max`` scans. Their velocity is not estimated (the hard set has zero velocity).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import (
    L_CHANNELS,
    L_COLUMNS,
    L_HFOV,
    L_HMIN,
    L_RMAX,
    L_RMIN,
    L_VMAX,
    L_VMIN,
    LidarSpec,
)
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HZ,
    COL_KIND,
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    KIND_SPHERE,
    OBSTACLE_COLS,
    ObstacleSet,
)
from apf_msgs_py.core.parameters import check_declared, param

# Packed map parameters (MP_*).
MP_VOXEL = 0
MP_RADIUS = 1
MP_DECAY = 2
MP_HIT_MAX = 3
MP_GROUND_BAND = 4
MP_CLEAR_MARGIN = 5
MP_CLEAR_NO_RETURN = 6
MP_BLIND_SPEED = 7
MP_SIZE = 8

# Counters of the map (meta, int64).
MT_COUNT = 0      # cells stored
MT_CLUSTERS = 1   # clusters of the last integration
MT_DROPPED = 2    # returns refused since the start (capacity full)
MT_HARD = 3       # rows of the hard set
MT_CLEARED = 4    # cells freed by clearing, last integration
MT_SIZE = 5

_OFF = 1 << 20
_BITS = 21
_MASK = (1 << _BITS) - 1
_EMPTY = -1


@dataclass(frozen=True)
class MapParams:
    """The local map (every field also the planner's ``map.*`` parameter)."""

    voxel_m: float = param(0.2, 0.05, 2.0, 'cell size of the local map, m', runtime=False)
    capacity: int = param(40000, 100, 2_000_000, 'most cells the map holds (its memory bound)',
                          runtime=False)
    radius_m: float = param(25.0, 1.0, 500.0,
                            'cells and returns farther than this from the sensor are dropped, m',
                            runtime=False)
    decay_s: float = param(60.0, 0.1, 3600.0,
                           'a cell without a return for this long is dropped, s', runtime=False)
    """Long, because the VLP-16's +-15 deg fan sees only a thin band of a wall the vehicle is
    close to, and nothing right under or over it: what was seen from farther away must stay
    known (at 10 s the vehicle forgot the rest of a wall it stood at and searched for holes in
    it). Moving obstacles do not leave trails for that long: the beams that now pass where they
    were (returns beyond them, or no return at all) clear those cells."""
    hit_max: int = param(3, 1, 100, 'evidence cap: see-throughs that free a well-seen cell',
                         runtime=False)
    ground_band_m: float = param(0.15, 0.0, 5.0, 'returns this close above the ground are the '
                                 'ground, not obstacles, m', runtime=False)
    clear_margin_m: float = param(0.3, 0.0, 10.0, 'a beam clears a cell only if its return lies '
                                  'this much beyond it, m', runtime=False)
    clear_no_return: bool = param(True, description='a beam of the sensor layout with no '
                                  'return clears up to the sensor\'s max range', runtime=False)
    blind_speed_m_s: float = param(
        0.3, 0.0, 20.0, 'vertical speed allowed beyond the sensor fan\'s slope (see '
        'fov_filter), m/s', runtime=False)

    def __post_init__(self) -> None:
        check_declared(self, 'map')

    def as_array(self) -> np.ndarray:
        out = np.empty(MP_SIZE)
        out[MP_VOXEL] = self.voxel_m
        out[MP_RADIUS] = self.radius_m
        out[MP_DECAY] = self.decay_s
        out[MP_HIT_MAX] = self.hit_max
        out[MP_GROUND_BAND] = self.ground_band_m
        out[MP_CLEAR_MARGIN] = self.clear_margin_m
        out[MP_CLEAR_NO_RETURN] = 1.0 if self.clear_no_return else 0.0
        out[MP_BLIND_SPEED] = self.blind_speed_m_s
        return out


@numba.njit(cache=True)
def table_size(capacity):  # type: ignore[no-untyped-def]
    """Slots of the hash table for ``capacity`` cells: a power of two, at least twice it."""
    size = 1
    while size < 2 * capacity:
        size *= 2
    return size


# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def fov_filter(mp, spec, v):  # type: ignore[no-untyped-def]
    """Limit ``v`` (3,) in place so the vehicle climbs or descends no steeper than the
    sensor's fan reaches (``vertical_min_deg`` / ``vertical_max_deg``), plus
    ``blind_speed_m_s``; returns 1 if it bound.

    Why: a spinning LiDAR sees nothing right under or over it. Moving no steeper than its lowest
    (highest) beam, every point ahead on the way was inside the fan from farther back, so it was
    seen (within range and unless occluded); a steeper descent goes into space never seen, where
    an obstacle's top is unknown to the map (the random worlds' boxes and spheres under the
    vehicle). The blind speed lets a vehicle over its goal go down (or up) all the same, slowly.
    The fan is taken level (the body's tilt moves it by up to the tilt limit)."""
    h = math.sqrt(v[0] * v[0] + v[1] * v[1])
    blind = mp[MP_BLIND_SPEED]
    lo = spec[L_VMIN]
    hi = spec[L_VMAX]
    down = (math.tan(-lo) * h if lo < 0.0 else 0.0) + blind
    up = (math.tan(hi) * h if hi > 0.0 else 0.0) + blind
    if -v[2] > down:
        v[2] = -down
        return 1
    if v[2] > up:
        v[2] = up
        return 1
    return 0


@numba.njit(cache=True)
def cell_key(x, y, z, voxel):  # type: ignore[no-untyped-def]
    """The int64 key of the cell holding (x, y, z)."""
    ix = int(math.floor(x / voxel)) + _OFF
    iy = int(math.floor(y / voxel)) + _OFF
    iz = int(math.floor(z / voxel)) + _OFF
    return (ix << (2 * _BITS)) | (iy << _BITS) | iz


@numba.njit(cache=True)
def _slot(key, mask):  # type: ignore[no-untyped-def]
    """Home slot of ``key``: a murmur3-style finaliser, so that every bit of the packed
    (ix, iy, iz) reaches the low bits the mask keeps."""
    h = key ^ (key >> 33)
    h = h * np.int64(-49064778989728563)
    h = h ^ (h >> 29)
    h = h * np.int64(-4265267296055464877)
    h = h ^ (h >> 32)
    return h & mask


@numba.njit(cache=True)
def _find(table, keys, key):  # type: ignore[no-untyped-def]
    mask = table.shape[0] - 1
    s = _slot(key, mask)
    while True:
        idx = table[s]
        if idx == _EMPTY:
            return -1
        if keys[idx] == key:
            return idx
        s = (s + 1) & mask


@numba.njit(cache=True)
def _insert_slot(table, keys, key, idx):  # type: ignore[no-untyped-def]
    mask = table.shape[0] - 1
    s = _slot(key, mask)
    while table[s] != _EMPTY:
        s = (s + 1) & mask
    table[s] = idx


@numba.njit(cache=True)
def _root(parent, i):  # type: ignore[no-untyped-def]
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True)
def _channel_of(spec, vz, r):  # type: ignore[no-untyped-def]
    """``(channel, elevation offset rad, elevation)`` of the channel nearest the sensor-frame
    direction whose z component is ``vz`` over its length ``r``; channel -1 when outside the
    layout."""
    nch = int(spec[L_CHANNELS])
    el = math.asin(max(-1.0, min(1.0, vz / r)))
    if nch == 1:
        return 0, el - 0.5 * (spec[L_VMIN] + spec[L_VMAX]), el
    dv = (spec[L_VMAX] - spec[L_VMIN]) / (nch - 1)
    k = int(math.floor((el - spec[L_VMIN]) / dv + 0.5))
    if k < 0 or k >= nch:
        return -1, 0.0, el
    return k, el - (spec[L_VMIN] + k * dv), el


@numba.njit(cache=True)
def _column_of(spec, vx, vy):  # type: ignore[no-untyped-def]
    """``(column, azimuth offset rad)`` of the column nearest the sensor-frame direction
    (vx, vy, .); column -1 when outside the layout."""
    ncol = int(spec[L_COLUMNS])
    fov = spec[L_HFOV]
    full = fov >= 2.0 * math.pi - 1e-12
    step = fov / ncol if (full or ncol == 1) else fov / (ncol - 1)
    rel = math.atan2(vy, vx) - spec[L_HMIN]
    rel = rel % (2.0 * math.pi)
    j = int(math.floor(rel / step + 0.5))
    if full:
        j = j % ncol
    elif rel > 2.0 * math.pi - 0.5 * step:
        j = 0
        rel -= 2.0 * math.pi
    elif j > ncol - 1:
        if rel > (ncol - 0.5) * step:
            return -1, 0.0
        j = ncol - 1
    d_az = rel - j * step
    d_az = (d_az + math.pi) % (2.0 * math.pi) - math.pi
    return j, d_az


@numba.njit(cache=True)
def _beam_of(spec, vx, vy, vz, r):  # type: ignore[no-untyped-def]
    """``(channel, column, elevation offset rad, azimuth offset rad, elevation)`` of the beam
    nearest the sensor-frame direction (vx, vy, vz)/r; channel -1 when outside the layout."""
    k, d_el, el = _channel_of(spec, vz, r)
    if k < 0:
        return -1, 0, 0.0, 0.0, el
    j, d_az = _column_of(spec, vx, vy)
    if j < 0:
        return -1, 0, 0.0, 0.0, el
    return k, j, d_el, d_az, el


@numba.njit(cache=True)
def cloud_image(mp, spec, points, origin, rot):  # type: ignore[no-untyped-def]
    """Step 1 of an integration: the nearest return (m) per beam of the sensor layout, for a
    cloud (N, 3) in ``odom`` taken from ``origin`` with the body->odom ``rot``; ``max_range_m``
    for a beam without a return when ``clear_no_return``, else -1 (unknown)."""
    nch = int(spec[L_CHANNELS])
    ncol = int(spec[L_COLUMNS])
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    image = np.full((nch, ncol), spec[L_RMAX] if mp[MP_CLEAR_NO_RETURN] > 0.5 else -1.0)
    for n in range(points.shape[0]):
        wx = points[n, 0] - ox
        wy = points[n, 1] - oy
        wz = points[n, 2] - oz
        vx = rot[0, 0] * wx + rot[1, 0] * wy + rot[2, 0] * wz
        vy = rot[0, 1] * wx + rot[1, 1] * wy + rot[2, 1] * wz
        vz = rot[0, 2] * wx + rot[1, 2] * wy + rot[2, 2] * wz
        r = math.sqrt(vx * vx + vy * vy + vz * vz)
        if r <= 0.0:
            continue
        k, j, _, _, _ = _beam_of(spec, vx, vy, vz, r)
        if k < 0:
            continue
        if image[k, j] < 0.0 or r < image[k, j]:
            image[k, j] = r
    return image


@numba.njit(cache=True)
def image_of_ranges(mp, spec, ranges):  # type: ignore[no-untyped-def]
    """:func:`cloud_image` of a sensor's own range image (channels, columns; ``inf`` = no
    return): the same image without binning the points (an organized cloud)."""
    image = ranges.copy()
    empty = spec[L_RMAX] if mp[MP_CLEAR_NO_RETURN] > 0.5 else -1.0
    for k in range(image.shape[0]):
        for j in range(image.shape[1]):
            if not math.isfinite(image[k, j]):
                image[k, j] = empty
    return image


@numba.njit(cache=True)
def _key_order(keys, sorted_upto, count):  # type: ignore[no-untyped-def]
    """The indices of ``keys[:count]`` in key order, when ``keys[:sorted_upto]`` is already in
    key order (checked; a full sort otherwise): the new cells are sorted and merged in."""
    for i in range(1, sorted_upto):
        if keys[i - 1] >= keys[i]:
            return np.argsort(keys[:count])
    tail = np.argsort(keys[sorted_upto:count]) + sorted_upto
    order = np.empty(count, dtype=np.int64)
    a = 0
    b = 0
    nb = tail.shape[0]
    for m in range(count):
        if b >= nb or (a < sorted_upto and keys[a] < keys[tail[b]]):
            order[m] = a
            a += 1
        else:
            order[m] = tail[b]
            b += 1
    return order


@numba.njit(cache=True)
def _permute(keys, pts, score, t_hit, order):  # type: ignore[no-untyped-def]
    """Reorder the first ``len(order)`` cells so that cell ``m`` is the old ``order[m]``."""
    n = order.shape[0]
    k2 = keys[:n][order]
    p2 = pts[:n][order]
    s2 = score[:n][order]
    t2 = t_hit[:n][order]
    keys[:n] = k2
    pts[:n] = p2
    score[:n] = s2
    t_hit[:n] = t2


@numba.njit(cache=True)
def map_integrate(mp, spec, keys, pts, score, t_hit, table, meta, hard, hard_label, image,
                  points, origin, rot, t, ground_z):  # type: ignore[no-untyped-def]
    """Integrate one cloud ``points`` (N, 3) in ``odom``, taken at time ``t`` (s) from
    ``origin`` (3,) with the sensor's body->odom rotation ``rot`` (3, 3), over the ground
    ``ground_z``, given its beam image (:func:`cloud_image`; see the module docstring).
    Updates the cells and the hard set (``hard`` rows ``0 .. meta[MT_HARD]-1``, their clusters
    in ``hard_label``)."""
    voxel = mp[MP_VOXEL]
    half = 0.5 * voxel
    radius = mp[MP_RADIUS]
    r_min = spec[L_RMIN]
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    # 2. Clearing, decay and bounds over the stored cells; compact the survivors.
    count = meta[MT_COUNT]
    keep = 0
    cleared = 0
    for i in range(count):
        qx = pts[i, 0] - ox
        qy = pts[i, 1] - oy
        qz = pts[i, 2] - oz
        r = math.sqrt(qx * qx + qy * qy + qz * qz)
        alive = t - t_hit[i] <= mp[MP_DECAY] and r <= radius
        if alive and r >= r_min and r > 0.0:
            vx = rot[0, 0] * qx + rot[1, 0] * qy + rot[2, 0] * qz
            vy = rot[0, 1] * qx + rot[1, 1] * qy + rot[2, 1] * qz
            vz = rot[0, 2] * qx + rot[1, 2] * qy + rot[2, 2] * qz
            # The channel first: most cells far off lie between two channels' beams, and
            # their azimuth is then never needed.
            k, d_el, el = _channel_of(spec, vz, r)
            if k >= 0 and abs(d_el) * r <= half:
                j, d_az = _column_of(spec, vx, vy)
                if (j >= 0 and abs(d_az) * r * math.cos(el) <= half and image[k, j] >= 0.0
                        and image[k, j] > r + mp[MP_CLEAR_MARGIN]):
                    score[i] -= 1.0
                    if score[i] <= 0.0:
                        alive = False
                        cleared += 1
        if alive:
            if keep != i:
                keys[keep] = keys[i]
                pts[keep, 0] = pts[i, 0]
                pts[keep, 1] = pts[i, 1]
                pts[keep, 2] = pts[i, 2]
                score[keep] = score[i]
                t_hit[keep] = t_hit[i]
            keep += 1
    count = keep
    sorted_upto = keep  # the survivors keep the key order the last integration left
    table[:] = _EMPTY
    for i in range(count):
        _insert_slot(table, keys, keys[i], i)
    # 3. The returns.
    capacity = keys.shape[0]
    hit_max = mp[MP_HIT_MAX]
    floor_z = ground_z + mp[MP_GROUND_BAND]
    for n in range(points.shape[0]):
        px = points[n, 0]
        py = points[n, 1]
        pz = points[n, 2]
        if pz <= floor_z:
            continue
        dx = px - ox
        dy = py - oy
        dz = pz - oz
        if dx * dx + dy * dy + dz * dz > radius * radius:
            continue
        key = cell_key(px, py, pz, voxel)
        idx = _find(table, keys, key)
        if idx < 0:
            if count >= capacity:
                meta[MT_DROPPED] += 1
                continue
            idx = count
            count += 1
            keys[idx] = key
            pts[idx, 0] = px
            pts[idx, 1] = py
            pts[idx, 2] = pz
            score[idx] = 1.0
            _insert_slot(table, keys, key, idx)
        else:
            # Running mean over the last few returns (weight 1/hit_max at least): the point
            # stays on the surface and follows a moving one.
            w = 1.0 / min(score[idx] + 1.0, hit_max + 1.0)
            pts[idx, 0] += w * (px - pts[idx, 0])
            pts[idx, 1] += w * (py - pts[idx, 1])
            pts[idx, 2] += w * (pz - pts[idx, 2])
            score[idx] = min(score[idx] + 1.0, hit_max)
        t_hit[idx] = t
    meta[MT_COUNT] = count
    meta[MT_CLEARED] = cleared
    # 4. The hard set: runs of adjacent cells stacked in a column, each a vertical segment at
    # the mean x, y of its cells' points (averaging the range noise).
    order = _key_order(keys, sorted_upto, count)
    seg_lo = np.empty(count, dtype=np.int64)   # the run's lowest and highest iz
    seg_hi = np.empty(count, dtype=np.int64)
    seg_col = np.empty(count, dtype=np.int64)  # the run's column key (ix, iy)
    m = 0
    i = 0
    while i < count:
        a = order[i]
        col = keys[a] >> _BITS
        first_iz = keys[a] & _MASK
        last_iz = first_iz
        sx = pts[a, 0]
        sy = pts[a, 1]
        cnt = 1
        zlo = pts[a, 2]
        zhi = zlo
        i += 1
        while i < count:
            b = order[i]
            if keys[b] >> _BITS != col or (keys[b] & _MASK) - last_iz > 1:
                break
            last_iz = keys[b] & _MASK
            sx += pts[b, 0]
            sy += pts[b, 1]
            cnt += 1
            zlo = min(zlo, pts[b, 2])
            zhi = max(zhi, pts[b, 2])
            i += 1
        for c in range(OBSTACLE_COLS):
            hard[m, c] = 0.0
        hard[m, COL_KIND] = KIND_BOX
        hard[m, COL_CX] = sx / cnt
        hard[m, COL_CY] = sy / cnt
        hard[m, COL_CZ] = 0.5 * (zlo + zhi)
        hard[m, COL_HZ] = 0.5 * (zhi - zlo) + half
        hard[m, COL_ZMIN] = -math.inf
        hard[m, COL_ZMAX] = math.inf
        seg_lo[m] = first_iz
        seg_hi[m] = last_iz
        seg_col[m] = col
        m += 1
    meta[MT_HARD] = m
    # 5. Clusters: union-find of the segments whose cells touch (26-neighbourhood: a column
    # beside and a z range that meets within one cell). The segments are in key order, so the
    # segments of one column are consecutive; a small hash finds a column's first one.
    parent = np.arange(m)
    ctab = np.full(table_size(m), _EMPTY, dtype=np.int64)
    cmask = ctab.shape[0] - 1
    for g in range(m):
        if g == 0 or seg_col[g] != seg_col[g - 1]:
            s0 = _slot(seg_col[g], cmask)
            while ctab[s0] != _EMPTY:
                s0 = (s0 + 1) & cmask
            ctab[s0] = g
    for g in range(m):
        cx = (seg_col[g] >> _BITS) & _MASK
        cy = seg_col[g] & _MASK
        for a in range(-1, 2):
            for b in range(-1, 2):
                # Each pair of neighbouring columns once; the runs of one column never touch
                # (a run ends where the next cell up is empty).
                if a < 0 or (a == 0 and b <= 0):
                    continue
                ncol_key = ((cx + a) << _BITS) | (cy + b)
                s0 = _slot(ncol_key, cmask)
                h = -1
                while ctab[s0] != _EMPTY:
                    if seg_col[ctab[s0]] == ncol_key:
                        h = ctab[s0]
                        break
                    s0 = (s0 + 1) & cmask
                if h < 0:
                    continue
                while h < m and seg_col[h] == ncol_key:
                    if seg_lo[h] <= seg_hi[g] + 1 and seg_hi[h] + 1 >= seg_lo[g]:
                        ra = _root(parent, g)
                        rb = _root(parent, h)
                        if ra != rb:
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
                    h += 1
    clusters = 0
    remap = np.full(m, -1)
    for g in range(m):
        r0 = _root(parent, g)
        if remap[r0] < 0:
            remap[r0] = clusters
            clusters += 1
        hard_label[g] = remap[r0]
    meta[MT_CLUSTERS] = clusters
    # Store the cells in key order, so that the next integration sorts only its new cells (the
    # hash table is rebuilt at its start).
    _permute(keys, pts, score, t_hit, order)


@numba.njit(cache=True)
def _segment_point(hard, i, p):  # type: ignore[no-untyped-def]
    """The point of hard segment ``i`` nearest ``p`` and its distance."""
    x = hard[i, COL_CX]
    y = hard[i, COL_CY]
    z = min(max(p[2], hard[i, COL_CZ] - hard[i, COL_HZ]), hard[i, COL_CZ] + hard[i, COL_HZ])
    d = math.sqrt((p[0] - x) ** 2 + (p[1] - y) ** 2 + (p[2] - z) ** 2)
    return x, y, z, d


@numba.njit(cache=True)
def map_field_rows(hard, hard_label, meta, p, reach, voxel, out):  # type: ignore[no-untyped-def]
    """The field set at ``p`` (3,): one radius-0 sphere per cluster, at the cluster's surface
    point nearest ``p``, for the clusters within ``reach`` (m), into ``out`` (>= clusters,
    OBSTACLE_COLS); returns how many.

    The surface point: the nearest point of the cluster's segments (hard set), moved onto the
    chord to the second-nearest segment when that one is a neighbour (within 1.5 voxel
    diagonals) and the chord's point at ``p``'s height is nearer: between two columns the
    surface is the chord, not the nearer column (without it the point, and so the repulsion's
    direction, would jump by up to half a voxel along a wall)."""
    clusters = meta[MT_CLUSTERS]
    best = np.full(clusters, math.inf)
    second = np.full(clusters, math.inf)
    i1 = np.full(clusters, -1)
    i2 = np.full(clusters, -1)
    for i in range(meta[MT_HARD]):
        _, _, _, d = _segment_point(hard, i, p)
        c = hard_label[i]
        if d < best[c]:
            second[c] = best[c]
            i2[c] = i1[c]
            best[c] = d
            i1[c] = i
        elif d < second[c]:
            second[c] = d
            i2[c] = i
    link2 = (1.5 * math.sqrt(2.0) * voxel) ** 2
    m = 0
    for c in range(clusters):
        if not best[c] <= reach:
            continue
        a = i1[c]
        x, y, z, d = _segment_point(hard, a, p)
        b = i2[c]
        if b >= 0:
            ex = hard[b, COL_CX] - hard[a, COL_CX]
            ey = hard[b, COL_CY] - hard[a, COL_CY]
            e2 = ex * ex + ey * ey
            if 0.0 < e2 <= link2:
                u = ((p[0] - hard[a, COL_CX]) * ex + (p[1] - hard[a, COL_CY]) * ey) / e2
                if 0.0 < u < 1.0:
                    cx = hard[a, COL_CX] + u * ex
                    cy = hard[a, COL_CY] + u * ey
                    dc = math.sqrt((p[0] - cx) ** 2 + (p[1] - cy) ** 2 + (p[2] - z) ** 2)
                    if dc < d:
                        x = cx
                        y = cy
        for k in range(OBSTACLE_COLS):
            out[m, k] = 0.0
        out[m, COL_KIND] = KIND_SPHERE
        out[m, COL_CX] = x
        out[m, COL_CY] = y
        out[m, COL_CZ] = z
        out[m, COL_ZMIN] = -math.inf
        out[m, COL_ZMAX] = math.inf
        m += 1
    return m


# --------------------------------------------------------------------------------------------
# Python side
# --------------------------------------------------------------------------------------------


class LocalMap:
    """The map's arrays and the validated calls on them (one instance per vehicle)."""

    def __init__(self, params: MapParams | None = None, sensor: LidarSpec | None = None) -> None:
        self.params = params or MapParams()
        self.sensor = sensor or LidarSpec()
        self._mp = self.params.as_array()
        self._spec = self.sensor.as_array()
        cap = self.params.capacity
        self.keys = np.zeros(cap, dtype=np.int64)
        self.pts = np.zeros((cap, 3))
        self.score = np.zeros(cap)
        self.t_hit = np.zeros(cap)
        self.table = np.full(table_size(cap), _EMPTY, dtype=np.int64)
        self.meta = np.zeros(MT_SIZE, dtype=np.int64)
        self.hard = np.zeros((cap, OBSTACLE_COLS))
        self.hard_label = np.zeros(cap, dtype=np.int64)
        self._field = np.zeros((cap, OBSTACLE_COLS))
        self.stamp_s: float | None = None
        """Time of the last cloud integrated (None: none yet)."""

    def integrate(self, points: np.ndarray, origin: np.ndarray, rotation: np.ndarray, t_s: float,
                  ground_z_m: float) -> None:
        """Integrate a cloud (N, 3) in ``odom`` taken at ``t_s`` from ``origin`` (3,) with the
        sensor's body->odom ``rotation`` (3, 3). Inputs are validated by the caller
        (:func:`validate_cloud`)."""
        cloud = np.ascontiguousarray(points, dtype=np.float64)
        o = np.asarray(origin, dtype=np.float64)
        rot = np.ascontiguousarray(rotation, dtype=np.float64)
        image = cloud_image(self._mp, self._spec, cloud, o, rot)
        map_integrate(self._mp, self._spec, self.keys, self.pts, self.score, self.t_hit,
                      self.table, self.meta, self.hard, self.hard_label, image, cloud, o, rot,
                      float(t_s), float(ground_z_m))
        self.stamp_s = float(t_s)

    def clear(self) -> None:
        """Forget every cell."""
        self.meta[:] = 0
        self.table[:] = _EMPTY
        self.stamp_s = None

    @property
    def cells(self) -> int:
        return int(self.meta[MT_COUNT])

    @property
    def clusters(self) -> int:
        return int(self.meta[MT_CLUSTERS])

    @property
    def dropped(self) -> int:
        """Returns refused since the start because the map was full."""
        return int(self.meta[MT_DROPPED])

    def points(self) -> np.ndarray:
        """The cells' points (K, 3) m in ``odom`` (a copy)."""
        return self.pts[:self.cells].copy()

    def field_set(self, p: np.ndarray, reach_m: float) -> ObstacleSet:
        """The field set at ``p`` (see the module docstring) as an ObstacleSet."""
        n = map_field_rows(self.hard, self.hard_label, self.meta,
                           np.asarray(p, dtype=np.float64), float(reach_m),
                           self.params.voxel_m, self._field)
        return _readonly_set(self._field[:n].copy())

    def hard_set(self) -> ObstacleSet:
        """The hard set (the occupied cells as column boxes) as an ObstacleSet."""
        return _readonly_set(self.hard[:int(self.meta[MT_HARD])].copy())


def _readonly_set(rows: np.ndarray) -> ObstacleSet:
    rows.setflags(write=False)
    vertices = np.zeros((0, 2))
    vertices.setflags(write=False)
    return ObstacleSet(rows, vertices)


MAX_CLOUD_POINTS = 2_000_000
"""Largest cloud a map integrates (a VLP-16 scan is under 30,000 points)."""


def validate_cloud(points: object) -> np.ndarray:
    """``points`` as a C-contiguous float64 (N, 3) array; ValueError naming the problem for
    another shape, more than ``MAX_CLOUD_POINTS`` points or a non-finite coordinate."""
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f'a cloud must have shape (N, 3), got {array.shape}')
    if array.shape[0] > MAX_CLOUD_POINTS:
        raise ValueError(f'a cloud of {array.shape[0]} points is more than the '
                         f'{MAX_CLOUD_POINTS} a map integrates')
    out = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(out).all():
        bad = int(np.count_nonzero(~np.isfinite(out).all(axis=1)))
        raise ValueError(f'a cloud has {bad} non-finite point(s)')
    return out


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
within ``hit_max`` scans (those hidden behind the obstacle's own front stay until seen through).

**Velocity** (:func:`map_track`, called right after each :func:`map_integrate` with the same
scan; ``track_velocity``). Each cluster's horizontal velocity is estimated from this scan against
the previous one and written into its hard rows (``COL_VX..COL_VZ``; the field set's row of a
cluster copies it), which is what the robust method's braking limits read (``n . v_obs``).

1. *Measurement: where the surface moved along its normal.* Each return of this scan on a
   cluster is projected into the previous scan's beam image (its pose kept): the beam it falls
   in returned a point ``q`` of the surface as it was then, and the neighbouring beams of that
   image give the surface's normal ``n`` at ``q`` (tangents over about half a voxel along the
   channel and to the next channels). The return's offset from ``q`` along ``n`` is ``n . v
   dt`` for a surface moving at ``v`` and zero for a still one, *whatever the vehicle's own
   motion*: a partially seen obstacle whose visible side changes as the vehicle flies past still
   returns points on the surface it had, so a static cluster gets no phantom velocity (where the
   cells' centroid, or the nearest point, would drift with the visible side by up to ``2 R /
   pi`` of a round obstacle). Pairs are kept when ``q`` lies on the same cluster, both are
   within the distance a surface at ``track_max_speed_m_s`` moves plus a voxel, the beam meets
   the surface at less than 72.5 deg from its normal (at grazing incidence the normal's error
   dominates), the surface's normal at the return (from this scan's image) is within 25 deg of
   the one at ``q`` (a surface moves without turning: a return on another face, past an edge
   or a corner the previous view saw at grazing incidence or not at all, is not the same
   surface; without this check a box flown past closely got phantom speeds of 0.2 m/s) and the
   offset is under that speed's travel plus three sigma of the range noise. The returns matched
   are those of every ``track_stride``-th column; a cluster with at least twice
   ``TRACK_RETURNS`` (300) of them (a near wall has thousands) is matched on every n-th, spread
   over it, and each of its pairs counts n times in the thresholds below.
2. *Per cluster: least squares.* ``v`` minimises ``sum (n . v dt - offset)^2`` over the
   cluster's pairs (at least ``track_min_points``), with a small ridge (1 % of the evidence):
   a direction no surface faces (along a flat wall) reads zero rather than noise. It is solved
   twice, the second time without the pairs the first leaves more than three sigma of noise off
   (the few matched across an edge). Only the horizontal velocity is estimated: the obstacles'
   walls are vertical, and a fan of a few tens of degrees has little evidence of vertical
   motion on them (the tracker was calibrated on a +-15 deg VLP-16): its noise would give
   static clusters phantom vertical speeds; the estimate is capped at ``track_max_speed_m_s``.
3. *Association and filter.* A cluster's state (filtered velocity, scans measured) is that of
   the previous integration's cluster most of its columns belonged to (clusters are labelled
   anew at each integration; an obstacle moves less than a cell per scan). A measurement enters
   it as a running mean over the first ``1 / track_gain`` scans, exponentially (weight
   ``track_gain``) after; one of fewer than 200 pairs counts as that fraction of a scan (a
   cluster seen by a few dozen beams, from very close, far away or half out of the fan, is
   a poor measurement); a scan without a measurement of it (out of view, too few pairs) keeps
   the state.
4. *Output.* A cluster's velocity is exactly zero until it was measured on
   ``track_min_scans`` scans' worth, and while its filtered speed is under ``track_min_speed_m_s``
   (static obstacles stay exactly static: their estimate is noise of a few cm/s).

Bounded memory: the previous range image, its pose, the normals computed at its returns and
this scan's (two images of them: a normal this scan computes at a return is the next scan's
reference normal when its return projects into the same beam, computed once), and per row / per
cluster a few numbers (``capacity`` of each); deterministic (no randomness, fixed order). Left
as it is: a moving obstacle that touches a static one is one cluster with one velocity (a
mixture of both); a cluster's trail of cells hidden behind its front (an approaching obstacle)
moves with it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import (
    L_CHANNELS,
    L_COLUMNS,
    L_HMIN,
    L_RMAX,
    L_RMIN,
    L_SIGMA,
    L_VMAX,
    L_VMIN,
    LidarSpec,
    beam_trig,
    channel_spacing,
    column_step,
    full_circle,
    wrap_pi,
    wrap_two_pi,
)
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_CZ,
    COL_HZ,
    COL_KIND,
    COL_VX,
    COL_VY,
    COL_VZ,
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
MP_TRACK = 8
MP_TRACK_MAX = 9
MP_TRACK_MIN = 10
MP_TRACK_GAIN = 11
MP_TRACK_SCANS = 12
MP_TRACK_POINTS = 13
MP_TRACK_STRIDE = 14
MP_SIZE = 15

# Counters of the map (meta, int64).
MT_COUNT = 0      # cells stored
MT_CLUSTERS = 1   # clusters of the last integration
MT_DROPPED = 2    # returns refused since the start (capacity full)
MT_HARD = 3       # rows of the hard set
MT_CLEARED = 4    # cells freed by clearing, last integration
MT_SIZE = 5

# Every kernel here compiles with error_model='numpy': numba's default checks each floating
# division for a zero divisor (to raise ZeroDivisionError), and those checks were most of the
# tracker's cost. Every divisor here is a positive voxel, range, step, count or determinant, or
# is guarded, so no result changes (the quad_sim sensor's kernels do the same).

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
    """Long, because a spinning LiDAR's fan sees only a band of a wall the vehicle is close to
    (+-15 deg on a VLP-16, +-45 deg on the default OS0-32), and nothing right under or over it:
    what was seen from farther away must stay known (at 10 s the vehicle forgot the rest of a
    wall it stood at and searched for holes in it). Moving obstacles do not leave trails for
    that long: the beams that now pass where they were (returns beyond them, or no return at
    all) clear those cells."""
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
    track_velocity: bool = param(True, description='estimate each cluster\'s velocity from '
                                 'successive scans (else the hard set holds still)',
                                 runtime=False)
    track_max_speed_m_s: float = param(
        3.0, 0.1, 50.0, 'a cluster\'s velocity is capped at this speed, and a surface that '
        'moved farther than this between two scans is not the same surface, m/s',
        runtime=False)
    track_min_speed_m_s: float = param(
        0.15, 0.0, 10.0, 'a cluster slower than this holds still (velocity exactly 0), m/s',
        runtime=False)
    track_gain: float = param(0.3, 0.01, 1.0, 'weight of a new measurement in a cluster\'s '
                              'filtered velocity (after a running mean of the first 1 / gain)',
                              runtime=False)
    track_min_scans: int = param(3, 1, 100, 'scans with a measurement before a cluster\'s '
                                 'velocity is used', runtime=False)
    track_min_points: int = param(20, 1, 100000, 'returns matched to the previous scan that '
                                  'make a measurement of a cluster', runtime=False)
    track_stride: int = param(2, 1, 64, 'the tracker matches the returns of every this many '
                              'columns (1: all)', runtime=False)
    """2: on the VLP-16 the association and the two normals per return cost about 7.5 ms of
    CPU a scan over every column, three times the integration; every second column still gives
    each cluster in reach enough pairs (on the moving seed-1 worlds 0-299 strides 1 and 2 gave
    the same outcomes, 44 of 46), while stride 4 missed test_map_tracking's tolerance on a box
    and on a far small cylinder. ``TRACK_RETURNS`` bounds the rest of the cost."""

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
        out[MP_TRACK] = 1.0 if self.track_velocity else 0.0
        out[MP_TRACK_MAX] = self.track_max_speed_m_s
        out[MP_TRACK_MIN] = self.track_min_speed_m_s
        out[MP_TRACK_GAIN] = self.track_gain
        out[MP_TRACK_SCANS] = self.track_min_scans
        out[MP_TRACK_POINTS] = self.track_min_points
        out[MP_TRACK_STRIDE] = self.track_stride
        return out


@numba.njit(cache=True, error_model='numpy')
def table_size(capacity):
    """Slots of the hash table for ``capacity`` cells: a power of two, at least twice it."""
    size = 1
    while size < 2 * capacity:
        size *= 2
    return size


# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model='numpy')
def fov_filter(mp, spec, v):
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


@numba.njit(cache=True, error_model='numpy')
def cell_key(x, y, z, voxel):
    """The int64 key of the cell holding (x, y, z)."""
    ix = int(math.floor(x / voxel)) + _OFF
    iy = int(math.floor(y / voxel)) + _OFF
    iz = int(math.floor(z / voxel)) + _OFF
    return (ix << (2 * _BITS)) | (iy << _BITS) | iz


@numba.njit(cache=True, error_model='numpy')
def _slot(key, mask):
    """Home slot of ``key``: a murmur3-style finaliser, so that every bit of the packed
    (ix, iy, iz) reaches the low bits the mask keeps."""
    h = key ^ (key >> 33)
    h = h * np.int64(-49064778989728563)
    h = h ^ (h >> 29)
    h = h * np.int64(-4265267296055464877)
    h = h ^ (h >> 32)
    return h & mask


@numba.njit(cache=True, error_model='numpy')
def _find(table, keys, key):
    mask = table.shape[0] - 1
    s = _slot(key, mask)
    while True:
        idx = table[s]
        if idx == _EMPTY:
            return -1
        if keys[idx] == key:
            return idx
        s = (s + 1) & mask


@numba.njit(cache=True, error_model='numpy')
def _insert_slot(table, keys, key, idx):
    mask = table.shape[0] - 1
    s = _slot(key, mask)
    while table[s] != _EMPTY:
        s = (s + 1) & mask
    table[s] = idx


@numba.njit(cache=True, error_model='numpy')
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, error_model='numpy')
def _channel_of(spec, vz, r):
    """``(channel, elevation offset rad, elevation)`` of the channel nearest the sensor-frame
    direction whose z component is ``vz`` over its length ``r``; channel -1 when outside the
    layout."""
    nch = int(spec[L_CHANNELS])
    el = math.asin(max(-1.0, min(1.0, vz / r)))
    if nch == 1:
        return 0, el - 0.5 * (spec[L_VMIN] + spec[L_VMAX]), el
    dv = channel_spacing(spec)
    k = int(math.floor((el - spec[L_VMIN]) / dv + 0.5))
    if k < 0 or k >= nch:
        return -1, 0.0, el
    return k, el - (spec[L_VMIN] + k * dv), el


@numba.njit(cache=True, error_model='numpy')
def _column_of(spec, vx, vy):
    """``(column, azimuth offset rad)`` of the column nearest the sensor-frame direction
    (vx, vy, .); column -1 when outside the layout."""
    ncol = int(spec[L_COLUMNS])
    full = full_circle(spec)
    step = column_step(spec)
    rel = wrap_two_pi(math.atan2(vy, vx) - spec[L_HMIN])
    j = int(math.floor(rel / step + 0.5))
    if full:
        if j >= ncol:  # j <= ncol, since rel < 2 pi
            j -= ncol
    elif rel > 2.0 * math.pi - 0.5 * step:
        j = 0
        rel -= 2.0 * math.pi
    elif j > ncol - 1:
        if rel > (ncol - 0.5) * step:
            return -1, 0.0
        j = ncol - 1
    d_az = rel - j * step
    d_az = wrap_pi(d_az)
    return j, d_az


@numba.njit(cache=True, error_model='numpy')
def _beam_of(spec, vx, vy, vz, r):
    """``(channel, column, elevation offset rad, azimuth offset rad, elevation)`` of the beam
    nearest the sensor-frame direction (vx, vy, vz)/r; channel -1 when outside the layout."""
    k, d_el, el = _channel_of(spec, vz, r)
    if k < 0:
        return -1, 0, 0.0, 0.0, el
    j, d_az = _column_of(spec, vx, vy)
    if j < 0:
        return -1, 0, 0.0, 0.0, el
    return k, j, d_el, d_az, el


@numba.njit(cache=True, error_model='numpy')
def cloud_image(mp, spec, points, origin, rot):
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


@numba.njit(cache=True, error_model='numpy')
def image_of_ranges(mp, spec, ranges):
    """:func:`cloud_image` of a sensor's own range image (channels, columns; ``inf`` = no
    return): the same image without binning the points (an organized cloud)."""
    image = ranges.copy()
    empty = spec[L_RMAX] if mp[MP_CLEAR_NO_RETURN] > 0.5 else -1.0
    for k in range(image.shape[0]):
        for j in range(image.shape[1]):
            if not math.isfinite(image[k, j]):
                image[k, j] = empty
    return image


@numba.njit(cache=True, error_model='numpy')
def _key_order(keys, sorted_upto, count):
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


@numba.njit(cache=True, error_model='numpy')
def _permute(keys, pts, score, t_hit, order):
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


@numba.njit(cache=True, error_model='numpy')
def map_integrate(mp, spec, keys, pts, score, t_hit, table, meta, hard, hard_label, image,
                  points, origin, rot, t, ground_z):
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


@numba.njit(cache=True, error_model='numpy')
def _segment_point(hard, i, p):
    """The point of hard segment ``i`` nearest ``p`` and its distance."""
    x = hard[i, COL_CX]
    y = hard[i, COL_CY]
    z = min(max(p[2], hard[i, COL_CZ] - hard[i, COL_HZ]), hard[i, COL_CZ] + hard[i, COL_HZ])
    d = math.sqrt((p[0] - x) ** 2 + (p[1] - y) ** 2 + (p[2] - z) ** 2)
    return x, y, z, d


@numba.njit(cache=True, error_model='numpy')
def map_field_rows(hard, hard_label, meta, p, reach, voxel, out):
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
        out[m, COL_VX] = hard[a, COL_VX]   # the cluster's (map_track; 0 without it)
        out[m, COL_VY] = hard[a, COL_VY]
        out[m, COL_VZ] = hard[a, COL_VZ]
        m += 1
    return m


# --------------------------------------------------------------------------------------------
# Tracking: the clusters' velocity
# --------------------------------------------------------------------------------------------

# The tracker's scalar state (tk, float64 (TK_SIZE,)): the previous scan's pose and time.
TK_VALID = 0      # 1.0 once a scan was tracked
TK_T = 1          # its time, s
TK_O = 2          # its sensor origin (3), m
TK_ROT = 5        # its body->odom rotation (3, 3) row-major
TK_ROWS = 14      # its hard rows
TK_CLUSTERS = 15  # its clusters
TK_SCAN = 16      # calls so far (the stamp of the normals this scan computes)
TK_SIZE = 17

# The previous integration's hard rows (tk_rows, int64 (capacity, TR_SIZE)).
TR_COLUMN = 0     # column key (ix, iy) of the row
TR_LABEL = 1      # its cluster
TR_SIZE = 2

# The clusters' filtered state (tk_vel, float64 (capacity, TV_SIZE)), by the previous
# integration's cluster label.
TV_VX = 0         # filtered velocity (3), m/s
TV_SCANS = 3      # scans with a measurement
TV_SIZE = 4

# The surface normals the tracker computed at this scan's and the previous scan's returns
# (tk_norm, float64 (2, channels, columns, TN_SIZE)), buffer ``scan % 2`` for scan ``scan``:
# a normal of this scan's image at a return is the reference normal the next scan needs when
# its return projects into the same beam (a third of them in the seed-1 flights, all when
# hovering), so it is computed once. Stamp ``scan`` when there is one, ``-scan`` when
# ``_reference_normal`` found none, anything else: not computed.
TN_N = 0          # the unit normal (3)
TN_STAMP = 3
TN_SIZE = 4

TRACK_MAX_DT_S = 1.0
"""Scans farther apart than this give no measurement (the tracker only carries its state)."""
TRACK_MIN_INCIDENCE = 0.3
"""Least cosine between a reference surface's normal and its beam (72.5 deg): at grazing
incidence a point's offset along the normal is dominated by the normal's error."""
TRACK_RIDGE = 0.01
"""Ridge of the cluster's least squares, as a fraction of its evidence (the trace of its
normal matrix): a direction no surface faces reads zero, a weakly seen one is shrunk."""
TRACK_SAME_SURFACE = 0.9
"""Least cosine between the surface's normal at a return and at its reference point (25 deg):
a surface moves without turning, so a pair across an edge or corner (a face the previous view
saw at grazing incidence or not at all) is not one surface."""
TRACK_FULL_PAIRS = 200.0
"""Pairs that make a full measurement of a cluster in the filter: one of fewer weighs that
fraction of one (a cluster seen by a few dozen beams, e.g. from very close or far away, or
half out of the fan, moves its estimate little)."""

TRACK_RETURNS = 300
"""A cluster with at least twice this many returns in a scan (of the matched columns) is matched
on every n-th of them, n = returns // TRACK_RETURNS, spread over it (300 to 599 remain), and
each of its pairs counts n times; a smaller one on all of its returns. The association and the
two normals per return are the tracker's cost: on the OS0-32 a scan of the seed-1 worlds has
about 5,300 returns on clusters (every second column; a near wall has thousands), and the rule
leaves about 1,800. Over the scans of 30 seed-1 flights the tracker took 1.8 ms a scan instead
of 5.4 (0.82 ms since, with the same output: no zero-division checks, reused normals). Thinning
further costs precision that test_map_tracking sees: at 150 a wide cylinder 2.5 m away,
approached at 0.5 m/s, read 0.124 m/s off (tolerance 0.12), and a static wall flown along read
0.19 m/s along itself (a direction only the wall's ends measure). On the moving worlds of seeds
1-6 (859 flights) robust collided in 13, against 11 with no thinning (seed 1: 4 against 1; the
seeds alone range from 1 to 4: not a difference these worlds can show)."""


@numba.njit(cache=True, error_model='numpy')
def _column_key(x, y, voxel):
    """The column key (ix, iy) of the cells holding (x, y): ``cell_key >> _BITS``."""
    return (((int(math.floor(x / voxel)) + _OFF) << _BITS)
            | (int(math.floor(y / voxel)) + _OFF))


@numba.njit(cache=True, error_model='numpy')
def _column_table(cols, m):
    """A hash of the first row of each column of ``cols[:m]`` (rows of a column consecutive,
    as the hard set has them)."""
    ctab = np.full(table_size(max(m, 1)), _EMPTY, dtype=np.int64)
    mask = ctab.shape[0] - 1
    for g in range(m):
        if g == 0 or cols[g] != cols[g - 1]:
            s = _slot(cols[g], mask)
            while ctab[s] != _EMPTY:
                s = (s + 1) & mask
            ctab[s] = g
    return ctab


@numba.njit(cache=True, error_model='numpy')
def _column_first(ctab, cols, key):
    """The first row of column ``key`` (-1: none)."""
    mask = ctab.shape[0] - 1
    s = _slot(key, mask)
    while ctab[s] != _EMPTY:
        if cols[ctab[s]] == key:
            return ctab[s]
        s = (s + 1) & mask
    return -1


@numba.njit(cache=True, error_model='numpy')
def _segment_of(hard, cols, ctab, m, x, y, z, voxel):
    """The hard row whose segment holds (x, y, z) within half a voxel (-1: none)."""
    key = _column_key(x, y, voxel)
    return _segment_in(hard, cols, m, _column_first(ctab, cols, key), key, z, voxel)


@numba.njit(cache=True, error_model='numpy')
def _segment_in(hard, cols, m, h, key, z, voxel):
    """The row of column ``key`` (its first row ``h``, -1: none) whose segment holds height
    ``z`` within half a voxel (-1: none)."""
    if h < 0:
        return -1
    best = -1
    gap = 0.5 * voxel
    while h < m and cols[h] == key:
        d = max(hard[h, COL_CZ] - hard[h, COL_HZ] - z, z - hard[h, COL_CZ] - hard[h, COL_HZ],
                0.0)
        if d <= gap:
            best = h
            gap = d
        h += 1
    return best


@numba.njit(cache=True, error_model='numpy')
def _beam_point(r, o, rot, ce, se, ca, sa, k, j, out):
    """The return at range ``r`` of beam (k, j) from ``o`` with ``rot``, in ``odom``."""
    bx = ce[k] * ca[j]
    by = ce[k] * sa[j]
    bz = se[k]
    for a in range(3):
        out[a] = o[a] + r * (rot[a, 0] * bx + rot[a, 1] * by + rot[a, 2] * bz)


@numba.njit(cache=True, error_model='numpy', inline='always')
def _tangent(img, o, rot, ce, se, ca, sa, k, j, dk, dj, full, lim, r_min, r_max, qx, qy,
             qz):
    """``(tx, ty, tz, got)``: the sum of the differences to ``q`` of the returns of beams
    (k -+ dk, j -+ dj), signed by side, that lie within ``lim`` of it (the columns wrap round
    when ``full``), and how many did."""
    nch = img.shape[0]
    ncol = img.shape[1]
    got = 0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for h in range(2):
        side = 2 * h - 1
        kk = k + side * dk
        jj = j + side * dj
        if full:
            jj = jj % ncol
        elif jj < 0 or jj >= ncol:
            continue
        if kk < 0 or kk >= nch:
            continue
        rr = img[kk, jj]
        if not (rr >= r_min and rr < r_max):
            continue
        bx = ce[kk] * ca[jj]
        by = ce[kk] * sa[jj]
        bz = se[kk]
        ax = o[0] + rr * (rot[0, 0] * bx + rot[0, 1] * by + rot[0, 2] * bz)
        ay = o[1] + rr * (rot[1, 0] * bx + rot[1, 1] * by + rot[1, 2] * bz)
        az = o[2] + rr * (rot[2, 0] * bx + rot[2, 1] * by + rot[2, 2] * bz)
        dd = math.sqrt((ax - qx) ** 2 + (ay - qy) ** 2 + (az - qz) ** 2)
        if dd > lim:
            continue
        tx += side * (ax - qx)
        ty += side * (ay - qy)
        tz += side * (az - qz)
        got += 1
    return tx, ty, tz, got


@numba.njit(cache=True, error_model='numpy', inline='always')
def _reference_normal(img, o, rot, ce, se, ca, sa, step, dv, k, j, q, voxel, r_min, r_max,
                      noise, full, n):
    """The unit normal, toward the sensor, of the surface that beam (k, j) of image ``img``
    (taken from ``o`` with ``rot``) returned ``q`` from, into ``n``; False when its
    neighbours do not give one or the beam grazes it (``TRACK_MIN_INCIDENCE``). Tangents:
    along the channel over about half a voxel either side (one side will do), across the
    channels to the next ones (a vertical tangent when there is no neighbouring channel: a
    single-channel sensor, a depth jump at the band's edge); a neighbour farther than four
    times its nominal spacing (incidence beyond 75 deg) is across a depth jump and not used."""
    r0 = img[k, j]
    w = max(1, min(64, int(0.5 * voxel / (r0 * step) + 0.5)))
    qx = q[0]
    qy = q[1]
    qz = q[2]
    lim = 4.0 * w * r0 * step + 3.0 * noise
    t1x, t1y, t1z, got = _tangent(img, o, rot, ce, se, ca, sa, k, j, 0, w, full, lim, r_min,
                                  r_max, qx, qy, qz)
    if got == 0:
        return False
    lim = 4.0 * r0 * dv + 3.0 * noise
    t2x, t2y, t2z, got = _tangent(img, o, rot, ce, se, ca, sa, k, j, 1, 0, full, lim, r_min,
                                  r_max, qx, qy, qz)
    if got == 0:
        t2z = 1.0
    nx = t1y * t2z - t1z * t2y
    ny = t1z * t2x - t1x * t2z
    nz = t1x * t2y - t1y * t2x
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not norm > 0.0:
        return False
    ux = o[0] - qx
    uy = o[1] - qy
    uz = o[2] - qz
    ru = math.sqrt(ux * ux + uy * uy + uz * uz)
    cos = (nx * ux + ny * uy + nz * uz) / (norm * ru)
    if abs(cos) < TRACK_MIN_INCIDENCE:
        return False
    s = 1.0 / norm if cos > 0.0 else -1.0 / norm
    n[0] = nx * s
    n[1] = ny * s
    n[2] = nz * s
    return True


@numba.njit(cache=True, error_model='numpy')
def _ridge_solve(acc, c, dt, out):
    """Solve (A + ridge I) v dt = b for cluster ``c`` of ``acc`` (A's six entries xx yy zz xy
    xz yz, then b (3)) into ``out``."""
    lam = TRACK_RIDGE * (acc[c, 0] + acc[c, 1] + acc[c, 2]) + 1e-12
    a00 = acc[c, 0] + lam
    a11 = acc[c, 1] + lam
    a22 = acc[c, 2] + lam
    a01 = acc[c, 3]
    a02 = acc[c, 4]
    a12 = acc[c, 5]
    # The inverse of the symmetric A by its cofactors.
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    b0 = acc[c, 6]
    b1 = acc[c, 7]
    b2 = acc[c, 8]
    out[0] = (c00 * b0 + c01 * b1 + c02 * b2) / (det * dt)
    out[1] = (c01 * b0 + c11 * b1 + c12 * b2) / (det * dt)
    out[2] = (c02 * b0 + c12 * b1 + c22 * b2) / (det * dt)


@numba.njit(cache=True, error_model='numpy')
def _predecessors(hard_label, cols, m, clusters, tk, tk_rows):
    """Each cluster's cluster in the previous integration (-1: new): the one most of its rows'
    columns belonged to (ties to the lowest label)."""
    pred = np.full(clusters, -1, dtype=np.int64)
    prev_m = int(tk[TK_ROWS])
    prev_c = int(tk[TK_CLUSTERS])
    if tk[TK_VALID] < 0.5 or prev_m == 0 or clusters == 0:
        return pred
    pcols = tk_rows[:prev_m, TR_COLUMN].copy()
    ptab = _column_table(pcols, prev_m)
    pairs = np.empty(m, dtype=np.int64)
    n = 0
    for g in range(m):
        h = _column_first(ptab, pcols, cols[g])
        if h >= 0:
            pairs[n] = hard_label[g] * prev_c + tk_rows[h, TR_LABEL]
            n += 1
    pairs = np.sort(pairs[:n])
    best = np.zeros(clusters, dtype=np.int64)
    i = 0
    while i < n:
        i0 = i
        while i < n and pairs[i] == pairs[i0]:
            i += 1
        c = pairs[i0] // prev_c
        if i - i0 > best[c]:
            best[c] = i - i0
            pred[c] = pairs[i0] % prev_c
    return pred


@numba.njit(cache=True, error_model='numpy')
def map_track(mp, spec, meta, hard, hard_label, image, origin, rot, t, ground_z, tk,
              tk_image, tk_rows, tk_vel, tk_norm):
    """Estimate each cluster's velocity from this scan against the previous one and write it
    into the hard set's velocity columns (``COL_VX..COL_VZ`` of rows ``0 ..
    meta[MT_HARD]-1``): called right after :func:`map_integrate` with the same ``image``,
    ``origin``, ``rot``, ``t`` and ``ground_z``. The tracker's state is :func:`track_state`'s
    arrays, zeros at the start; see the module docstring."""
    if mp[MP_TRACK] < 0.5:
        return  # the hard set keeps map_integrate's zero velocities
    scan = tk[TK_SCAN] + 1.0
    now = int(scan) % 2
    voxel = mp[MP_VOXEL]
    m = meta[MT_HARD]
    clusters = meta[MT_CLUSTERS]
    cols = np.empty(m, dtype=np.int64)
    for g in range(m):
        cols[g] = _column_key(hard[g, COL_CX], hard[g, COL_CY], voxel)
    pred = _predecessors(hard_label, cols, m, clusters, tk, tk_rows)
    state = np.zeros((clusters, TV_SIZE))
    for c in range(clusters):
        if pred[c] >= 0:
            for a in range(TV_SIZE):
                state[c, a] = tk_vel[pred[c], a]
    # The measurement: each return of this scan on a cluster, against the surface the
    # previous scan saw along the same line of sight (projective association).
    dt = t - tk[TK_T]
    if tk[TK_VALID] > 0.5 and 0.0 < dt <= TRACK_MAX_DT_S and clusters > 0:
        ce, se, ca, sa, step = beam_trig(spec)
        nch = int(spec[L_CHANNELS])
        ncol = int(spec[L_COLUMNS])
        dv = channel_spacing(spec)
        full = full_circle(spec)
        noise = spec[L_SIGMA]
        v_max = mp[MP_TRACK_MAX]
        r_min = spec[L_RMIN]
        r_top = min(spec[L_RMAX], mp[MP_RADIUS])
        floor_z = ground_z + mp[MP_GROUND_BAND]
        d_gate = v_max * dt + voxel
        r_gate = v_max * dt + 3.0 * noise + 0.02
        ctab = _column_table(cols, m)
        po = tk[TK_O:TK_O + 3].copy()
        prot = tk[TK_ROT:TK_ROT + 9].copy().reshape(3, 3)
        cap = nch * ncol
        pair_c = np.empty(cap, dtype=np.int64)
        pair = np.empty((cap, 4))  # normal (3), offset along it (m)
        npair = 0
        p = np.empty(3)
        q = np.empty(3)
        nrm = np.empty(3)
        nrp = np.empty(3)
        stride = max(int(mp[MP_TRACK_STRIDE]), 1)
        # The returns on a cluster (of every stride-th column), and how many each cluster has.
        cand = np.empty((cap, 2), dtype=np.int64)  # beam (k * ncol + j), its hard row
        per = np.zeros(clusters, dtype=np.int64)
        ncand = 0
        last_key = -1  # neighbouring returns mostly share a column: its lookup is reused
        last_h = -1
        for k in range(nch):
            for j in range(0, ncol, stride):
                r = image[k, j]
                if not (r >= r_min and r <= r_top and r < spec[L_RMAX]):
                    continue
                _beam_point(r, origin, rot, ce, se, ca, sa, k, j, p)
                if p[2] <= floor_z:
                    continue
                key = _column_key(p[0], p[1], voxel)
                if key != last_key:
                    last_key = key
                    last_h = _column_first(ctab, cols, key)
                g = _segment_in(hard, cols, m, last_h, key, p[2], voxel)
                if g < 0:
                    continue
                cand[ncand, 0] = k * ncol + j
                cand[ncand, 1] = g
                ncand += 1
                per[hard_label[g]] += 1
        # A cluster is matched on every sub-th of its returns (TRACK_RETURNS to twice that).
        sub = np.empty(clusters, dtype=np.int64)
        for c in range(clusters):
            sub[c] = max(1, per[c] // TRACK_RETURNS)
        per[:] = 0
        for i in range(ncand):
            g = cand[i, 1]
            c = hard_label[g]
            per[c] += 1
            if (per[c] - 1) % sub[c] != 0:
                continue
            k = cand[i, 0] // ncol
            j = cand[i, 0] % ncol
            r = image[k, j]
            _beam_point(r, origin, rot, ce, se, ca, sa, k, j, p)
            wx = p[0] - po[0]
            wy = p[1] - po[1]
            wz = p[2] - po[2]
            vx = prot[0, 0] * wx + prot[1, 0] * wy + prot[2, 0] * wz
            vy = prot[0, 1] * wx + prot[1, 1] * wy + prot[2, 1] * wz
            vz = prot[0, 2] * wx + prot[1, 2] * wy + prot[2, 2] * wz
            rr = math.sqrt(vx * vx + vy * vy + vz * vz)
            if rr <= 0.0:
                continue
            kk, jj, _, _, _ = _beam_of(spec, vx, vy, vz, rr)
            if kk < 0:
                continue
            r0 = tk_image[kk, jj]
            if not (r0 >= r_min and r0 < spec[L_RMAX]):
                continue
            _beam_point(r0, po, prot, ce, se, ca, sa, kk, jj, q)
            dx = p[0] - q[0]
            dy = p[1] - q[1]
            dz = p[2] - q[2]
            if dx * dx + dy * dy + dz * dz > d_gate * d_gate:
                continue
            stamp = tk_norm[1 - now, kk, jj, TN_STAMP]
            if stamp == scan - 1.0:
                for a in range(3):
                    nrm[a] = tk_norm[1 - now, kk, jj, TN_N + a]
            elif stamp == 1.0 - scan or not _reference_normal(
                    tk_image, po, prot, ce, se, ca, sa, step, dv, kk, jj, q, voxel, r_min,
                    spec[L_RMAX], noise, full, nrm):
                continue
            # The same surface now: its normal at p (a surface moves without turning; a
            # return on another face than q's, past an edge or a corner, is not it).
            got = _reference_normal(image, origin, rot, ce, se, ca, sa, step, dv, k, j, p,
                                    voxel, r_min, spec[L_RMAX], noise, full, nrp)
            tk_norm[now, k, j, TN_STAMP] = scan if got else -scan
            if not got:
                continue
            for a in range(3):
                tk_norm[now, k, j, TN_N + a] = nrp[a]
            same = nrm[0] * nrp[0] + nrm[1] * nrp[1] + nrm[2] * nrp[2]
            if same < TRACK_SAME_SURFACE:
                continue
            off = dx * nrm[0] + dy * nrm[1] + dz * nrm[2]
            if abs(off) > r_gate:
                continue
            gq = _segment_of(hard, cols, ctab, m, q[0], q[1], q[2], voxel)
            if gq < 0 or hard_label[gq] != c:
                continue
            pair_c[npair] = c
            pair[npair, 0] = nrm[0]
            pair[npair, 1] = nrm[1]
            pair[npair, 2] = nrm[2]
            pair[npair, 3] = off
            npair += 1
        # Least squares per cluster, twice: the second without the pairs the first explains
        # worse than the noise (the few associated across an edge).
        est = np.zeros((clusters, 3))
        keep_tol = 3.0 * math.sqrt(2.0) * noise + 0.02
        v = np.empty(3)
        for sweep in range(2):
            acc = np.zeros((clusters, 9))
            cnt = np.zeros(clusters, dtype=np.int64)
            for i in range(npair):
                c = pair_c[i]
                nx = pair[i, 0]
                ny = pair[i, 1]
                nz = 0.0  # horizontal velocity only (see the module docstring)
                off = pair[i, 3]
                if sweep == 1 and abs(off - (nx * est[c, 0] + ny * est[c, 1]
                                             + nz * est[c, 2]) * dt) > keep_tol:
                    continue
                acc[c, 0] += nx * nx
                acc[c, 1] += ny * ny
                acc[c, 2] += nz * nz
                acc[c, 3] += nx * ny
                acc[c, 4] += nx * nz
                acc[c, 5] += ny * nz
                acc[c, 6] += nx * off
                acc[c, 7] += ny * off
                acc[c, 8] += nz * off
                cnt[c] += 1
            for c in range(clusters):
                if cnt[c] * stride * sub[c] < mp[MP_TRACK_POINTS]:  # pairs of the returns kept
                    est[c, 0] = math.nan
                    continue
                if sweep == 1 and math.isnan(est[c, 0]):
                    continue
                _ridge_solve(acc, c, dt, v)
                s = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                f = v_max / s if s > v_max else 1.0
                for a in range(3):
                    est[c, a] = v[a] * f
        # The filter: a running mean over the first 1 / gain measurements, then exponential.
        # A measurement of fewer than TRACK_FULL_PAIRS pairs counts as that fraction of one.
        gain = mp[MP_TRACK_GAIN]
        for c in range(clusters):
            if math.isnan(est[c, 0]):
                continue
            e = min(1.0, cnt[c] * stride * sub[c] / TRACK_FULL_PAIRS)
            w = e * max(gain, 1.0 / (state[c, TV_SCANS] + e))
            for a in range(3):
                state[c, TV_VX + a] += w * (est[c, a] - state[c, TV_VX + a])
            state[c, TV_SCANS] += e
    # Write the velocities: zero until the cluster was measured on track_min_scans scans and
    # under track_min_speed_m_s; at most track_max_speed_m_s.
    v_min = mp[MP_TRACK_MIN]
    for g in range(m):
        c = hard_label[g]
        vx = state[c, TV_VX]
        vy = state[c, TV_VX + 1]
        vz = state[c, TV_VX + 2]
        s = math.sqrt(vx * vx + vy * vy + vz * vz)
        if state[c, TV_SCANS] < mp[MP_TRACK_SCANS] or s < v_min:
            vx = 0.0
            vy = 0.0
            vz = 0.0
        hard[g, COL_VX] = vx
        hard[g, COL_VY] = vy
        hard[g, COL_VZ] = vz
    # Keep this scan for the next one.
    for g in range(m):
        tk_rows[g, TR_COLUMN] = cols[g]
        tk_rows[g, TR_LABEL] = hard_label[g]
    for c in range(clusters):
        for a in range(TV_SIZE):
            tk_vel[c, a] = state[c, a]
    tk_image[:, :] = image
    tk[TK_VALID] = 1.0
    tk[TK_T] = t
    for a in range(3):
        tk[TK_O + a] = origin[a]
        for b in range(3):
            tk[TK_ROT + 3 * a + b] = rot[a, b]
    tk[TK_ROWS] = m
    tk[TK_CLUSTERS] = clusters
    tk[TK_SCAN] = scan


@numba.njit(cache=True)
def track_state(channels, columns, capacity):
    """The tracker's state for :func:`map_track`, zeros: ``(tk (TK_SIZE,), tk_image (channels,
    columns), tk_rows (capacity, TR_SIZE), tk_vel (capacity, TV_SIZE), tk_norm (2, channels,
    columns, TN_SIZE))`` (one lane of :func:`map_arrays`)."""
    arrays = map_arrays(1, capacity, channels, columns)
    return arrays[9][0], arrays[10][0], arrays[11][0], arrays[12][0], arrays[13][0]


@numba.njit(cache=True)
def map_arrays(lanes, capacity, channels, columns):
    """Empty maps of ``capacity`` cells for ``lanes`` vehicles of a sensor of ``channels`` x
    ``columns`` beams, each array with a leading lane axis: ``(keys, pts, score, t_hit, table,
    meta, hard, hard_label, field_rows, tk, tk_image, tk_rows, tk_vel, tk_norm)``, the
    arguments of :func:`map_integrate`, :func:`map_track` and :func:`map_field_rows` (the
    tracker's part as :func:`track_state` makes it). The one allocator of a map's memory."""
    tk = np.zeros((lanes, TK_SIZE))
    tk_image = np.zeros((lanes, channels, columns))
    tk_rows = np.zeros((lanes, capacity, TR_SIZE), dtype=np.int64)
    tk_vel = np.zeros((lanes, capacity, TV_SIZE))
    tk_norm = np.zeros((lanes, 2, channels, columns, TN_SIZE))
    return (np.zeros((lanes, capacity), dtype=np.int64), np.zeros((lanes, capacity, 3)),
            np.zeros((lanes, capacity)), np.zeros((lanes, capacity)),
            np.full((lanes, table_size(capacity)), _EMPTY, dtype=np.int64),
            np.zeros((lanes, MT_SIZE), dtype=np.int64),
            np.zeros((lanes, capacity, OBSTACLE_COLS)),
            np.zeros((lanes, capacity), dtype=np.int64),
            np.zeros((lanes, capacity, OBSTACLE_COLS)), tk, tk_image, tk_rows, tk_vel, tk_norm)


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
        (keys, pts, score, t_hit, table, meta, hard, hard_label, field, track, track_image,
         track_rows, track_vel, track_norm) = map_arrays(1, self.params.capacity,
                                                         self.sensor.channels,
                                                         self.sensor.columns)
        self.keys = keys[0]
        self.pts = pts[0]
        self.score = score[0]
        self.t_hit = t_hit[0]
        self.table = table[0]
        self.meta = meta[0]
        self.hard = hard[0]
        self.hard_label = hard_label[0]
        self._field = field[0]
        self.track = track[0]
        self.track_image = track_image[0]
        self.track_rows = track_rows[0]
        self.track_vel = track_vel[0]
        self.track_norm = track_norm[0]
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
        map_track(self._mp, self._spec, self.meta, self.hard, self.hard_label, image, o, rot,
                  float(t_s), float(ground_z_m), self.track, self.track_image, self.track_rows,
                  self.track_vel, self.track_norm)
        self.stamp_s = float(t_s)

    def clear(self) -> None:
        """Forget every cell."""
        self.meta[:] = 0
        self.table[:] = _EMPTY
        self.track[:] = 0.0
        self.track_norm[:] = 0.0  # its stamps restart with the scan count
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
"""Largest cloud a map integrates (a scan of the default OS0-32 is under 33,000 points)."""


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


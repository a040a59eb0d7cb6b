"""The beam image of a scan and the integration of a cloud into the local map (numba, no ROS).

The beams are the layout of :class:`apf_msgs_py.core.lidar_spec.LidarSpec` (channel by
elevation, column by azimuth, in the sensor frame): :func:`channel_of`, :func:`column_of` and
:func:`beam_of` give the beam nearest a sensor-frame direction. The beam image (channels,
columns) holds the nearest return per beam in m, the sensor's maximum range for a beam without a
return when ``clear_no_return`` (free to that range), else -1 (unknown): :func:`cloud_image`
bins a cloud into it, :func:`image_of_ranges` takes it from a sensor's organized range image.

:func:`map_integrate` integrates one cloud with its image (docs/design.md, section 9): it clears
the stored cells the beams saw through, drops those decayed or out of radius, adds the returns
above the ground band (new cells are refused, and counted in ``MT_DROPPED``, while the table is
full), then rebuilds the hard set and its clusters. Afterwards the cells are stored in key
order, the table indexes exactly the stored cells and ``meta`` holds the counts; every velocity
of the hard set is zero (:mod:`apf_planner.core.local_map.tracker` writes them).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import (
    L_CHANNELS,
    L_COLUMNS,
    L_HMIN,
    L_RMAX,
    L_RMIN,
    L_VMAX,
    L_VMIN,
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
    COL_ZMAX,
    COL_ZMIN,
    KIND_BOX,
    OBSTACLE_COLS,
)
from apf_planner.core.local_map.clusters import find_root
from apf_planner.core.local_map.voxels import (
    EMPTY,
    KEY_BITS,
    KEY_MASK,
    MP_CLEAR_MARGIN,
    MP_CLEAR_NO_RETURN,
    MP_DECAY,
    MP_GROUND_BAND,
    MP_HIT_MAX,
    MP_RADIUS,
    MP_VOXEL,
    MT_CLEARED,
    MT_CLUSTERS,
    MT_COUNT,
    MT_DROPPED,
    MT_HARD,
    cell_key,
    find_cell,
    home_slot,
    insert_cell,
    table_size,
)


@numba.njit(cache=True, error_model='numpy')
def channel_of(spec, vz, r):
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
def column_of(spec, vx, vy):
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
def beam_of(spec, vx, vy, vz, r):
    """``(channel, column, elevation offset rad, azimuth offset rad, elevation)`` of the beam
    nearest the sensor-frame direction (vx, vy, vz)/r; channel -1 when outside the layout."""
    k, d_el, el = channel_of(spec, vz, r)
    if k < 0:
        return -1, 0, 0.0, 0.0, el
    j, d_az = column_of(spec, vx, vy)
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
        k, j, _, _, _ = beam_of(spec, vx, vy, vz, r)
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
    ``ground_z``, given its beam image (:func:`cloud_image`; see the module docstring and
    docs/design.md, section 9). Updates the cells and the hard set (``hard`` rows ``0 ..
    meta[MT_HARD]-1``, their clusters in ``hard_label``)."""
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
            k, d_el, el = channel_of(spec, vz, r)
            if k >= 0 and abs(d_el) * r <= half:
                j, d_az = column_of(spec, vx, vy)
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
    table[:] = EMPTY
    for i in range(count):
        insert_cell(table, keys, keys[i], i)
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
        idx = find_cell(table, keys, key)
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
            insert_cell(table, keys, key, idx)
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
        col = keys[a] >> KEY_BITS
        first_iz = keys[a] & KEY_MASK
        last_iz = first_iz
        sx = pts[a, 0]
        sy = pts[a, 1]
        cnt = 1
        zlo = pts[a, 2]
        zhi = zlo
        i += 1
        while i < count:
            b = order[i]
            if keys[b] >> KEY_BITS != col or (keys[b] & KEY_MASK) - last_iz > 1:
                break
            last_iz = keys[b] & KEY_MASK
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
    ctab = np.full(table_size(m), EMPTY, dtype=np.int64)
    cmask = ctab.shape[0] - 1
    for g in range(m):
        if g == 0 or seg_col[g] != seg_col[g - 1]:
            s0 = home_slot(seg_col[g], cmask)
            while ctab[s0] != EMPTY:
                s0 = (s0 + 1) & cmask
            ctab[s0] = g
    for g in range(m):
        cx = (seg_col[g] >> KEY_BITS) & KEY_MASK
        cy = seg_col[g] & KEY_MASK
        for a in range(-1, 2):
            for b in range(-1, 2):
                # Each pair of neighbouring columns once; the runs of one column never touch
                # (a run ends where the next cell up is empty).
                if a < 0 or (a == 0 and b <= 0):
                    continue
                ncol_key = ((cx + a) << KEY_BITS) | (cy + b)
                s0 = home_slot(ncol_key, cmask)
                h = -1
                while ctab[s0] != EMPTY:
                    if seg_col[ctab[s0]] == ncol_key:
                        h = ctab[s0]
                        break
                    s0 = (s0 + 1) & cmask
                if h < 0:
                    continue
                while h < m and seg_col[h] == ncol_key:
                    if seg_lo[h] <= seg_hi[g] + 1 and seg_hi[h] + 1 >= seg_lo[g]:
                        ra = find_root(parent, g)
                        rb = find_root(parent, h)
                        if ra != rb:
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
                    h += 1
    clusters = 0
    remap = np.full(m, -1)
    for g in range(m):
        r0 = find_root(parent, g)
        if remap[r0] < 0:
            remap[r0] = clusters
            clusters += 1
        hard_label[g] = remap[r0]
    meta[MT_CLUSTERS] = clusters
    # Store the cells in key order, so that the next integration sorts only its new cells (the
    # hash table is rebuilt at its start).
    _permute(keys, pts, score, t_hit, order)

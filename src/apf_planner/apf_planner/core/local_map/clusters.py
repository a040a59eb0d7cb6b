"""The clusters and the obstacle sets of the local map: the union-find, the lookups of hard rows
by column, the field set built from the hard set, and the limit of a command to the sensor's fan
(numba, no ROS).

The hard set (rows ``0 .. meta[MT_HARD]-1`` of ``hard``, built by
:func:`apf_planner.core.local_map.beams.map_integrate`) holds the occupied cells as vertical
segments: boxes of zero width, one per run of adjacent cells stacked in a column, at the mean
x, y of the cells' points and over their z range +- half a voxel; ``hard_label`` gives each
row's cluster (``0 .. meta[MT_CLUSTERS]-1``, the connected components of the cells in the
26-neighbourhood). The field set (:func:`map_field_rows`) has one radius-0 sphere per cluster,
at the cluster's surface point nearest the vehicle, carrying the cluster's velocity (its hard
rows' ``COL_VX..COL_VZ``): one term of the field per cluster, as a shape gives one at its
nearest surface point. Both are packed obstacle rows of :mod:`apf_msgs_py.core.obstacles`.
The rows of one column are consecutive in the hard set (it is built in key order), which the
column lookups (:func:`column_table`, :func:`column_first`, :func:`segment_in`,
:func:`segment_of`) rely on.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import L_VMAX, L_VMIN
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
    KIND_SPHERE,
    OBSTACLE_COLS,
)
from apf_planner.core.local_map.voxels import (
    EMPTY,
    KEY_BITS,
    KEY_OFF,
    MP_BLIND_SPEED,
    MT_CLUSTERS,
    MT_HARD,
    home_slot,
    table_size,
)


@numba.njit(cache=True, error_model='numpy')
def find_root(parent, i):
    """The root of ``i``'s tree in the union-find forest ``parent``, halving the path."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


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


@numba.njit(cache=True, error_model='numpy')
def column_key(x, y, voxel):
    """The column key (ix, iy) of the cells holding (x, y): ``cell_key >> KEY_BITS``."""
    return (((int(math.floor(x / voxel)) + KEY_OFF) << KEY_BITS)
            | (int(math.floor(y / voxel)) + KEY_OFF))


@numba.njit(cache=True, error_model='numpy')
def column_table(cols, m):
    """A hash of the first row of each column of ``cols[:m]`` (rows of a column consecutive,
    as the hard set has them)."""
    ctab = np.full(table_size(max(m, 1)), EMPTY, dtype=np.int64)
    mask = ctab.shape[0] - 1
    for g in range(m):
        if g == 0 or cols[g] != cols[g - 1]:
            s = home_slot(cols[g], mask)
            while ctab[s] != EMPTY:
                s = (s + 1) & mask
            ctab[s] = g
    return ctab


@numba.njit(cache=True, error_model='numpy')
def column_first(ctab, cols, key):
    """The first row of column ``key`` (-1: none)."""
    mask = ctab.shape[0] - 1
    s = home_slot(key, mask)
    while ctab[s] != EMPTY:
        if cols[ctab[s]] == key:
            return ctab[s]
        s = (s + 1) & mask
    return -1


@numba.njit(cache=True, error_model='numpy')
def segment_of(hard, cols, ctab, m, x, y, z, voxel):
    """The hard row whose segment holds (x, y, z) within half a voxel (-1: none)."""
    key = column_key(x, y, voxel)
    return segment_in(hard, cols, m, column_first(ctab, cols, key), key, z, voxel)


@numba.njit(cache=True, error_model='numpy')
def segment_in(hard, cols, m, h, key, z, voxel):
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

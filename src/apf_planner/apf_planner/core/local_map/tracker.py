"""The clusters' velocity tracker of the local map (numba, no ROS).

:func:`map_track`, called right after
:func:`apf_planner.core.local_map.beams.map_integrate` with the same scan, estimates each
cluster's horizontal velocity from this scan against the previous one and writes it into the
cluster's hard rows (``COL_VX..COL_VZ``; ``COL_VZ`` is 0), which the robust method's braking
limits read. The measurement is where the surface moved along its normal: each return on a
cluster is projected into the previous scan's beam image, whose beam there gives the surface
point and, from its neighbours, the normal; a ridge least squares per cluster, an association
of clusters by their columns and a running-mean-then-exponential filter follow
(docs/design.md, section 9, has the algorithm and its thresholds).

What holds: a cluster's velocity is exactly zero until it was measured on ``track_min_scans``
scans' worth and while its filtered speed is under ``track_min_speed_m_s``, and at most
``track_max_speed_m_s``; with ``track_velocity`` off the hard set keeps ``map_integrate``'s
zeros. The state is fixed memory, :func:`apf_planner.core.local_map.track_state`'s arrays
(the layouts ``TK_`` scalar state, ``TR_`` previous rows, ``TV_`` filtered state per cluster,
``TN_`` normals, below), zeros at the start; the output is deterministic (no randomness, a
fixed order).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import (
    L_CHANNELS,
    L_COLUMNS,
    L_RMAX,
    L_RMIN,
    L_SIGMA,
    beam_trig,
    channel_spacing,
    full_circle,
)
from apf_msgs_py.core.obstacles import COL_CX, COL_CY, COL_VX, COL_VY, COL_VZ
from apf_planner.core.local_map.beams import beam_of
from apf_planner.core.local_map.clusters import (
    column_first,
    column_key,
    column_table,
    segment_in,
    segment_of,
)
from apf_planner.core.local_map.voxels import (
    MP_GROUND_BAND,
    MP_RADIUS,
    MP_TRACK,
    MP_TRACK_GAIN,
    MP_TRACK_MAX,
    MP_TRACK_MIN,
    MP_TRACK_POINTS,
    MP_TRACK_SCANS,
    MP_TRACK_STRIDE,
    MP_VOXEL,
    MT_CLUSTERS,
    MT_HARD,
)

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
# its return projects into the same beam (every one of them while hovering), so it is computed
# once. Stamp ``scan`` when there is one, ``-scan`` when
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
on every n-th of them, n = returns // TRACK_RETURNS, spread over it (``TRACK_RETURNS`` to twice
that remain), and each of its pairs counts n times; a smaller one on all of its returns. It
bounds the tracker's cost (the association and the two normals per return), at a precision
docs/design.md, section 9, states."""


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
    ptab = column_table(pcols, prev_m)
    pairs = np.empty(m, dtype=np.int64)
    n = 0
    for g in range(m):
        h = column_first(ptab, pcols, cols[g])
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
        cols[g] = column_key(hard[g, COL_CX], hard[g, COL_CY], voxel)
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
        ctab = column_table(cols, m)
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
                key = column_key(p[0], p[1], voxel)
                if key != last_key:
                    last_key = key
                    last_h = column_first(ctab, cols, key)
                g = segment_in(hard, cols, m, last_h, key, p[2], voxel)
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
            kk, jj, _, _, _ = beam_of(spec, vx, vy, vz, rr)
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
            gq = segment_of(hard, cols, ctab, m, q[0], q[1], q[2], voxel)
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

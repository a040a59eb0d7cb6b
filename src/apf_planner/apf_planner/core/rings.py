"""Where the plane at a flight altitude meets an obstacle, or its influence radius (numpy, no ROS).

:func:`influence_ring` is the level set of the surface distance at a height: with distance 0 the
obstacle's cut at that height (what a top view draws), with the influence radius ``r_O`` the ring
outside which the obstacle does not act (what the planner's RViz markers and the top views draw).
"""

from __future__ import annotations

import math

import numpy as np

from apf_msgs_py.core import obstacles as geo

# Largest angle (rad) between two points of a ring's arc: 36 points on a full circle.
ARC_STEP_RAD = math.radians(10.0)
# Relative error of its distance beyond which a point of a grown polygon is dropped as folded
# (rounding of the arcs' trigonometry stays far below).
FOLD_TOLERANCE = 1e-9


def circle(center_xy: np.ndarray, radius_m: float, step_rad: float = ARC_STEP_RAD) -> np.ndarray:
    """Points (K, 2) m of a circle, counter-clockwise, not closed (the first is not repeated)."""
    count = max(8, math.ceil(2.0 * math.pi / step_rad))
    a = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    return np.asarray(center_xy, dtype=np.float64) + radius_m * np.column_stack(
        (np.cos(a), np.sin(a)))


def polygon_distance(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Unsigned distance (K,) m from each of ``points`` (K, 2) to the boundary of the polygon
    ``vertices`` (N, 2)."""
    a = np.asarray(vertices, dtype=np.float64)
    e = np.roll(a, -1, axis=0) - a
    q = np.asarray(points, dtype=np.float64)[:, None, :] - a[None, :, :]       # (K, N, 2)
    t = np.clip(np.einsum('knj,nj->kn', q, e) / np.einsum('nj,nj->n', e, e), 0.0, 1.0)
    d = q - t[:, :, None] * e[None, :, :]
    out: np.ndarray = np.sqrt(np.min(np.einsum('knj,knj->kn', d, d), axis=1))
    return out


def offset_polygon(vertices: np.ndarray, offset_m: float,
                   step_rad: float = ARC_STEP_RAD) -> np.ndarray:
    """The outline (K, 2) m at distance ``offset_m`` >= 0 outside a counter-clockwise simple
    polygon (N, 2), not closed.

    Each edge moves out along its normal; a convex corner gets a circular arc about the vertex,
    a reflex corner the intersection of its two moved edges. Where the offset is wider than a
    notch of a non-convex polygon, arcs fold over each other and the corner's intersection point
    lies beyond the others' reach: points whose distance to the polygon is not ``offset_m`` are
    dropped, so every point returned lies on the grown polygon's boundary, and a dropped fold is
    bridged by one straight segment.
    """
    poly = np.asarray(vertices, dtype=np.float64)
    if offset_m <= 0.0:
        return poly.copy()
    edges = np.roll(poly, -1, axis=0) - poly                     # edge k: vertex k -> k+1
    normals = np.column_stack((edges[:, 1], -edges[:, 0]))       # outward for CCW
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    out: list[np.ndarray] = []
    convex = True
    for k in range(len(poly)):
        n_in, n_out = normals[k - 1], normals[k]                 # edges before and after vertex k
        e_in, e_out = edges[k - 1], edges[k]
        turn = e_in[0] * e_out[1] - e_in[1] * e_out[0]
        if turn > 0.0:                                           # convex: arc from n_in to n_out
            a0 = math.atan2(n_in[1], n_in[0])
            sweep = (math.atan2(n_out[1], n_out[0]) - a0) % (2.0 * math.pi)
            steps = max(1, math.ceil(sweep / step_rad))
            a = a0 + sweep * np.arange(steps + 1) / steps
            out.append(poly[k] + offset_m * np.column_stack((np.cos(a), np.sin(a))))
        else:                                                    # reflex or straight: miter
            convex = convex and turn == 0.0
            out.append((poly[k] + offset_m * (n_in + n_out) / (1.0 + float(n_in @ n_out)))[None])
    ring = np.concatenate(out)
    if convex:
        return ring
    keep = np.abs(polygon_distance(poly, ring) - offset_m) <= FOLD_TOLERANCE * offset_m
    return ring[keep]


def _box_footprint(row: np.ndarray) -> np.ndarray:
    hx, hy, yaw = float(row[geo.COL_HX]), float(row[geo.COL_HY]), float(row[geo.COL_YAW])
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])   # counter-clockwise
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + row[geo.COL_CX:geo.COL_CY + 1]


def influence_ring(obstacles: geo.ObstacleSet, index: int, z_m: float,
                   distance_m: float) -> np.ndarray:
    """Where the horizontal plane at height ``z_m`` (m) is ``distance_m`` (m, >= 0) from the
    surface of obstacle ``index``: points (K, 2) m in ``odom``, not closed; (0, 2) when the
    plane lies farther than that from the obstacle.

    Every obstacle is a vertical extrusion of a footprint (circle, rectangle, polygon) except
    the sphere, so at a height ``dz`` outside its z range the level set is its footprint grown by
    ``sqrt(distance^2 - dz^2)``. With ``distance_m = 0`` this is the footprint's outline at that
    height.
    """
    row = obstacles.rows[index]
    kind = int(row[geo.COL_KIND])
    if kind == geo.KIND_SPHERE:
        reach = float(row[geo.COL_RADIUS]) + distance_m
        dz = abs(z_m - float(row[geo.COL_CZ]))
        if dz > reach:
            return np.zeros((0, 2))
        return circle(row[geo.COL_CX:geo.COL_CY + 1], math.sqrt(reach * reach - dz * dz))
    if kind == geo.KIND_BOX:
        z_lo = float(row[geo.COL_CZ] - row[geo.COL_HZ])
        z_hi = float(row[geo.COL_CZ] + row[geo.COL_HZ])
    else:
        z_lo, z_hi = float(row[geo.COL_ZMIN]), float(row[geo.COL_ZMAX])
    dz = max(0.0, z_lo - z_m, z_m - z_hi)
    if dz > distance_m:
        return np.zeros((0, 2))
    grow = math.sqrt(distance_m * distance_m - dz * dz)
    if kind == geo.KIND_CYLINDER:
        return circle(row[geo.COL_CX:geo.COL_CY + 1], float(row[geo.COL_RADIUS]) + grow)
    if kind == geo.KIND_BOX:
        return offset_polygon(_box_footprint(row), grow)
    start, count = int(row[geo.COL_VSTART]), int(row[geo.COL_VCOUNT])
    return offset_polygon(obstacles.vertices[start:start + count], grow)

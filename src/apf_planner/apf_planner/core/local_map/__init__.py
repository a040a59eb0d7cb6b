"""The planner's local map of sensed obstacles: a bounded voxel hash map built from point clouds,
and the obstacle sets every APF method reads from it (numba, no ROS).

One map is the arrays of :func:`map_arrays` (one lane per vehicle; :class:`LocalMap` wraps one
lane with validated calls) and the packed parameters of :class:`MapParams`. Each scan is
integrated by :func:`cloud_image` (or :func:`image_of_ranges`), then
:func:`map_integrate`, then :func:`map_track` on the same image, pose, time and ground height;
the planner then reads two packed obstacle sets of :mod:`apf_msgs_py.core.obstacles`, so every
kernel of the methods runs on them unchanged:

- the **field set** (:func:`map_field_rows`, each planning step): one radius-0 sphere per
  cluster within reach, at the cluster's surface point nearest the vehicle, with the cluster's
  velocity;
- the **hard set** (built at each integration): the occupied cells as vertical segments, for
  what needs the whole geometry (the robust method's safety filter, escape grid and lines of
  sight).

What holds: the memory is fixed (``capacity`` cells, and the tracker's arrays); a full map
refuses new cells (``dropped``) until others go; cells beyond ``radius_m`` or without a return
for ``decay_s`` are dropped; everything is deterministic. The modules: ``voxels`` (the packed
parameters and counters, the voxel hash), ``beams`` (the beam image, clearing and integration),
``clusters`` (union-find, the field set, :func:`fov_filter`), ``tracker`` (the velocities).
The algorithm, step by step, is in docs/design.md, section 9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import OBSTACLE_COLS, ObstacleSet
from apf_msgs_py.core.parameters import check_declared, param
from apf_planner.core.local_map.beams import cloud_image, image_of_ranges, map_integrate
from apf_planner.core.local_map.clusters import fov_filter, map_field_rows
from apf_planner.core.local_map.tracker import (
    TK_SIZE,
    TN_SIZE,
    TR_SIZE,
    TRACK_RETURNS,
    TV_SIZE,
    map_track,
)
from apf_planner.core.local_map.voxels import (
    EMPTY,
    MP_BLIND_SPEED,
    MP_CLEAR_MARGIN,
    MP_CLEAR_NO_RETURN,
    MP_DECAY,
    MP_GROUND_BAND,
    MP_HIT_MAX,
    MP_RADIUS,
    MP_SIZE,
    MP_TRACK,
    MP_TRACK_GAIN,
    MP_TRACK_MAX,
    MP_TRACK_MIN,
    MP_TRACK_POINTS,
    MP_TRACK_SCANS,
    MP_TRACK_STRIDE,
    MP_VOXEL,
    MT_CLUSTERS,
    MT_COUNT,
    MT_DROPPED,
    MT_HARD,
    MT_SIZE,
    table_size,
)

__all__ = [
    'MAX_CLOUD_POINTS', 'MP_VOXEL', 'MT_HARD', 'MT_SIZE', 'TK_SIZE', 'TN_SIZE', 'TR_SIZE',
    'TRACK_RETURNS', 'TV_SIZE', 'LocalMap', 'MapParams', 'cloud_image', 'fov_filter',
    'image_of_ranges', 'map_arrays', 'map_field_rows', 'map_integrate', 'map_track',
    'table_size', 'track_state', 'validate_cloud',
]
"""The names the project imports from the package (the rest from its modules)."""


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
    what was seen from farther away must stay known. Moving obstacles do not leave trails for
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
    """The association and the two normals per return are the tracker's cost; every second
    column still gives each cluster in reach enough pairs, and ``TRACK_RETURNS`` bounds the rest
    of the cost (docs/design.md, section 10.3, has the measurements)."""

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
            np.full((lanes, table_size(capacity)), EMPTY, dtype=np.int64),
            np.zeros((lanes, MT_SIZE), dtype=np.int64),
            np.zeros((lanes, capacity, OBSTACLE_COLS)),
            np.zeros((lanes, capacity), dtype=np.int64),
            np.zeros((lanes, capacity, OBSTACLE_COLS)), tk, tk_image, tk_rows, tk_vel, tk_norm)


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
        self.table[:] = EMPTY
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


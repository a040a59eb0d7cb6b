"""The planner's obstacles: the ``obstacles`` topic applied marker by marker, with the velocity of
moving obstacles estimated from successive updates.

How a marker is read as an obstacle (and refused) is the interface contract
(:mod:`apf_msgs_py.obstacle_markers`); estimating a moving obstacle's velocity and extrapolating
it to the planning instant is the planner's own business, so it lives here.
"""

from __future__ import annotations

import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py.conversions import stamp_to_s
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.obstacle_markers import Key, Rejection, check_marker_count, spec_from_marker

# Longest time (s) the registry extrapolates a moving obstacle past its last update: if updates
# stop, the obstacle is not pushed on forever.
MAX_EXTRAPOLATION_S = 1.0


def _same_specs(a: dict[Key, geo.ObstacleSpec], b: dict[Key, geo.ObstacleSpec]) -> bool:
    """Whether two registries hold the same obstacles in the same order."""
    return list(a) == list(b) and all(
        a[k].kind == b[k].kind and np.array_equal(a[k].row, b[k].row)
        and np.array_equal(a[k].vertices, b[k].vertices) for k in a)


class ObstacleRegistry:
    """The planner's current obstacles, keyed by marker ``ns`` and ``id``.

    ``apply`` takes one MarkerArray in order (ADD/MODIFY insert or replace, DELETE removes one,
    DELETEALL clears all, as RViz does) and returns the markers it refused. The packed
    :class:`ObstacleSet` is rebuilt only when something changed.

    Moving obstacles: when a marker comes again under the same key with a later header stamp
    and the same shape translated, the obstacle's velocity is estimated as the displacement over
    the stamp difference (exact for an obstacle at constant velocity; the simulator republishes
    moving obstacles at ``obstacle_rate_hz``). A marker whose stamp does not advance (a hand-made
    marker with a zero stamp) keeps the velocity it had; a changed shape resets it to zero.
    :meth:`obstacle_set_at` extrapolates moving obstacles to the planner's time.
    """

    def __init__(self) -> None:
        self._specs: dict[Key, geo.ObstacleSpec] = {}
        self._stamps: dict[Key, float] = {}
        self._packed: geo.ObstacleSet | None = geo.ObstacleSet.empty()
        self._packed_moving = False  # whether _packed has a moving obstacle (checked once)
        self.version = 0

    def __len__(self) -> int:
        return len(self._specs)

    def keys(self) -> list[Key]:
        """The keys of the current obstacles, in the order of :meth:`obstacle_set`."""
        return list(self._specs)

    def _tracked(self, key: Key, spec: geo.ObstacleSpec, t_s: float,
                 before: dict[Key, geo.ObstacleSpec]) -> geo.ObstacleSpec:
        """``spec`` with the velocity estimated from the previous update of ``key``."""
        old = before.get(key)
        t_old = self._stamps.get(key)
        if old is None or t_old is None:
            return spec
        if t_s > t_old:
            shift = geo.displacement(old, spec)
            if shift is None:
                return spec
            return geo.with_velocity(spec, shift / (t_s - t_old))
        if geo.displacement(old, spec) is not None:
            return geo.with_velocity(spec, old.row[geo.COL_VX:geo.COL_VZ + 1])
        return spec

    def apply(self, array: MarkerArray) -> list[Rejection]:
        """Apply the markers of ``array`` in order; return the refused ones. An array of more
        than ``MAX_MARKERS_PER_ARRAY`` markers is refused whole (one rejection, nothing
        applied)."""
        try:
            check_marker_count(len(array.markers))
        except ValueError as exc:
            return [Rejection('', -1, str(exc), whole_array=True)]
        rejected: list[Rejection] = []
        before = dict(self._specs)
        for marker in array.markers:
            key = (marker.ns, int(marker.id))
            if marker.action == Marker.DELETEALL:
                self._specs.clear()
            elif marker.action == Marker.DELETE:
                self._specs.pop(key, None)
            elif marker.action == Marker.ADD:  # ADD and MODIFY share the value 0
                try:
                    spec = spec_from_marker(marker)
                    t_s = stamp_to_s(marker.header.stamp)
                except ValueError as exc:
                    rejected.append(Rejection(marker.ns, int(marker.id), str(exc)))
                    continue
                self._specs[key] = self._tracked(key, spec, t_s, before)
                self._stamps[key] = t_s
            else:
                rejected.append(Rejection(marker.ns, int(marker.id),
                                          f'unknown marker action {marker.action}'))
        for key in list(self._stamps):
            if key not in self._specs:
                del self._stamps[key]
        # A repeat of what the registry already has (the same array through both durabilities,
        # or DELETEALL + the same obstacles) is no change.
        if not _same_specs(before, self._specs):
            self._packed = None
            self.version += 1
        return rejected

    def obstacle_set(self) -> geo.ObstacleSet:
        """The packed obstacles as last updated (cached until the next change)."""
        if self._packed is None:
            self._packed = geo.ObstacleSet.of(self._specs.values())
            self._packed_moving = self._packed.moving
        return self._packed

    def obstacle_set_at(self, t_s: float) -> geo.ObstacleSet:
        """The obstacles at time ``t_s``: moving ones advanced from their last update by their
        estimated velocity, by at most ``MAX_EXTRAPOLATION_S``."""
        packed = self.obstacle_set()
        if not self._packed_moving:
            return packed
        stamps = np.array([self._stamps[k] for k in self._specs], dtype=np.float64)
        return packed.moved(np.clip(t_s - stamps, 0.0, MAX_EXTRAPOLATION_S))

"""What the view serves besides the scene: the time series a user plots and the point-cloud
layout (no ROS, no Foxglove).

:func:`telemetry` is one JSON object per vehicle and instant. Its keys (the layout's plot paths,
``docs/foxglove/layout.json``):

- ``t_s`` simulated time, s; ``position_m`` [x, y, z] in ``odom``;
- ``speed_m_s`` the norm of the world velocity;
- ``distance_to_goal_m`` from the odometry to the planner's goal (None without a goal);
- ``clearance_m`` the planner's distance to the nearest obstacle surface (None before its
  first status, or when it has none);
- ``rotor_speeds_rad_s`` [w1..w4], the controller's last rotor command (None before it);
- ``state`` the planner's state (IDLE, TRACKING, REACHED, STUCK, STALE, CONFLICT; '' before its
  first status), ``method``, and ``robust_mode`` for the robust method.

A number that is not finite is None (JSON has no NaN).
"""

from __future__ import annotations

from collections.abc import Mapping
import math

import numpy as np

from apf_msgs_py.core.vehicle import IX, IZ
from apf_view.core.scene import speed_m_s

POINT_FIELD_TYPES = {1: 2, 2: 1, 3: 4, 4: 3, 5: 6, 6: 5, 7: 7, 8: 8}
"""sensor_msgs/PointField datatype (INT8 1, UINT8 2, INT16 3, UINT16 4, INT32 5, UINT32 6,
FLOAT32 7, FLOAT64 8) -> Foxglove's PackedElementField numeric type (UINT8 1, INT8 2, UINT16 3,
INT16 4, UINT32 5, INT32 6, FLOAT32 7, FLOAT64 8)."""
POINT_FIELD_SIZES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}
"""Bytes of each PointField datatype."""


def finite_or_none(value: float) -> float | None:
    """``value`` as a float, or None when it is not finite."""
    v = float(value)
    return v if math.isfinite(v) else None


def status_number(values: Mapping[str, str], key: str) -> float | None:
    """A number of the planner's status (its values are strings), None if absent or not one."""
    text = values.get(key, '')
    try:
        return finite_or_none(float(text))
    except ValueError:
        return None


def status_goal(values: Mapping[str, str]) -> np.ndarray | None:
    """The planner's goal from its status (``goal``: 'x y z'), None when it has none."""
    parts = values.get('goal', '').split()
    if len(parts) != 3:
        return None
    try:
        goal = np.array([float(p) for p in parts])
    except ValueError:
        return None
    return goal if np.all(np.isfinite(goal)) else None


def telemetry(t_ns: int, state: np.ndarray, status: Mapping[str, str],
              rotor_speeds: np.ndarray | None) -> dict[str, object]:
    """One instant of one vehicle's time series (the keys of the module docstring) from its
    core state, the planner's last status values and the last rotor command."""
    position = state[IX:IZ + 1]
    goal = status_goal(status)
    out: dict[str, object] = {
        't_s': t_ns * 1e-9,
        'position_m': [finite_or_none(v) for v in position],
        'speed_m_s': finite_or_none(speed_m_s(state)),
        'distance_to_goal_m': None if goal is None else
        finite_or_none(float(np.linalg.norm(position - goal))),
        'clearance_m': status_number(status, 'clearance_m'),
        'rotor_speeds_rad_s': None if rotor_speeds is None else
        [finite_or_none(v) for v in rotor_speeds],
        'state': status.get('state', ''),
        'method': status.get('method', ''),
    }
    if 'robust_mode' in status:
        out['robust_mode'] = status['robust_mode']
    return out


def packed_fields(fields: list[tuple[str, int, int, int]], point_step: int
                  ) -> list[tuple[str, int, int]]:
    """A PointCloud2's fields ``(name, offset, datatype, count)`` as Foxglove's packed fields
    ``(name, offset, numeric type)``; a field of ``count`` > 1 becomes ``name0``, ``name1``...

    Raises:
        ValueError: an unknown datatype, or a field beyond ``point_step``.
    """
    out = []
    for name, offset, datatype, count in fields:
        if datatype not in POINT_FIELD_TYPES:
            raise ValueError(f'point field {name!r}: unknown datatype {datatype}')
        size = POINT_FIELD_SIZES[datatype]
        if offset < 0 or count < 1 or offset + size * count > point_step:
            raise ValueError(f'point field {name!r} (offset {offset}, {count} x {size} bytes) '
                             f'does not fit a point of {point_step} bytes')
        for k in range(count):
            out.append((name if count == 1 else f'{name}{k}', offset + k * size,
                        POINT_FIELD_TYPES[datatype]))
    return out

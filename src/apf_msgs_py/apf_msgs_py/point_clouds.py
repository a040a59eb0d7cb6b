"""sensor_msgs/PointCloud2 of the contract: x, y, z float32, and its validated conversions.

The simulator publishes each LiDAR scan on ``points`` in ``base_link`` (the sensor sits at the
vehicle's centre with the body's axes), unorganized (``height`` 1), little-endian, fields ``x``,
``y``, ``z`` float32 at offsets 0, 4, 8, ``point_step`` 12, stamped with the simulated time of the
scan. A consumer places it in ``odom`` with the odometry of the same stamp:
``p_odom = position + R(orientation) p_base_link`` (there is no TF tree in this graph).

:func:`points_from_cloud` reads any cloud whose fields include ``x``, ``y``, ``z`` as float32
(other fields, padding and organized clouds are fine) and refuses, with a message naming the
problem, a cloud in another frame, of more than ``max_points`` points, with a missing or
non-float32 coordinate field, a big-endian or truncated buffer, or a non-finite point.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from apf_msgs_py import names

XYZ_FIELDS = ('x', 'y', 'z')
POINT_STEP = 12


def cloud_from_points(points: np.ndarray, stamp: Time,
                      frame_id: str = names.BODY_FRAME) -> PointCloud2:
    """An unorganized x, y, z float32 cloud of ``points`` (N, 3) m."""
    xyz = np.ascontiguousarray(points, dtype='<f4')
    n = int(xyz.shape[0])
    return PointCloud2(
        header=Header(stamp=stamp, frame_id=frame_id), height=1, width=n,
        fields=[PointField(name=name, offset=4 * k, datatype=PointField.FLOAT32, count=1)
                for k, name in enumerate(XYZ_FIELDS)],
        is_bigendian=False, point_step=POINT_STEP, row_step=POINT_STEP * n,
        data=xyz.tobytes(), is_dense=True)


def points_from_cloud(msg: PointCloud2, max_points: int) -> np.ndarray:
    """The cloud's points (N, 3) float64 m in ``msg.header.frame_id``; ValueError naming the
    problem (see the module docstring)."""
    frame = msg.header.frame_id
    if frame not in names.ACCEPTED_CLOUD_FRAMES:
        raise ValueError(f'cloud frame {frame!r} is not one of '
                         f'{sorted(names.ACCEPTED_CLOUD_FRAMES)}')
    n = int(msg.height) * int(msg.width)
    if n > max_points:
        raise ValueError(f'cloud of {n} points is more than the {max_points} accepted')
    if msg.is_bigendian:
        raise ValueError('cloud is big-endian; only little-endian clouds are read')
    offsets = {}
    for f in msg.fields:
        if f.name in XYZ_FIELDS:
            if f.datatype != PointField.FLOAT32 or f.count != 1:
                raise ValueError(f'cloud field {f.name!r} must be one float32')
            offsets[f.name] = int(f.offset)
    missing = [name for name in XYZ_FIELDS if name not in offsets]
    if missing:
        raise ValueError(f'cloud has no field {", ".join(missing)}')
    step = int(msg.point_step)
    if step < 12 or max(offsets.values()) + 4 > step:
        raise ValueError(f'cloud point_step {step} does not hold its x, y, z fields')
    row = int(msg.row_step)
    if msg.height > 1 and row < step * msg.width:
        raise ValueError(f'cloud row_step {row} is shorter than its width')
    row = row if msg.height > 1 else step * int(msg.width)
    data = bytes(msg.data)
    if len(data) < row * (int(msg.height) - 1) + step * int(msg.width):
        raise ValueError(f'cloud data of {len(data)} bytes is shorter than its {n} points')
    if n == 0:
        return np.zeros((0, 3))
    buf = np.frombuffer(data, dtype=np.uint8)
    out = np.empty((n, 3))
    for k, name in enumerate(XYZ_FIELDS):
        view = np.lib.stride_tricks.as_strided(
            buf[offsets[name]:].view(np.uint8), shape=(int(msg.height), int(msg.width), 4),
            strides=(row, step, 1))
        out[:, k] = np.ascontiguousarray(view).view('<f4').reshape(n)
    if not np.isfinite(out).all():
        bad = int(np.count_nonzero(~np.isfinite(out).all(axis=1)))
        raise ValueError(f'cloud has {bad} non-finite point(s)')
    return out

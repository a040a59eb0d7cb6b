"""apf_msgs_py.point_clouds: the x, y, z float32 cloud round trip and its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py.point_clouds import cloud_from_points, points_from_cloud


def test_round_trip_in_float32() -> None:
    pts = np.array([[1.0, 2.0, 3.0], [-0.5, 0.25, 7.125]])
    msg = cloud_from_points(pts, conv.s_to_stamp(1.5))
    assert msg.header.frame_id == names.BODY_FRAME and msg.point_step == 12
    assert msg.width == 2 and msg.height == 1
    assert np.array_equal(points_from_cloud(msg, 10), pts)
    assert points_from_cloud(cloud_from_points(np.zeros((0, 3)), conv.s_to_stamp(0)),
                             10).shape == (0, 3)


def test_other_fields_and_padding_are_read_around() -> None:
    # x y z intensity + 4 bytes padding: point_step 20, organized 2 x 2.
    raw = np.zeros((4, 5), dtype='<f4')
    raw[:, 0:3] = np.arange(12).reshape(4, 3)
    raw[:, 3] = 99.0
    msg = PointCloud2(height=2, width=2, is_bigendian=False, point_step=20, row_step=40,
                      data=raw.tobytes(), is_dense=True,
                      fields=[PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32,
                                         count=1)
                              for k, n in enumerate(('x', 'y', 'z', 'intensity'))])
    msg.header.frame_id = names.WORLD_FRAME
    assert np.array_equal(points_from_cloud(msg, 10), np.arange(12).reshape(4, 3))


@pytest.mark.parametrize('change, match', [
    (lambda m: setattr(m.header, 'frame_id', 'map'), 'frame'),
    (lambda m: setattr(m, 'width', 11), 'more than'),
    (lambda m: setattr(m, 'is_bigendian', True), 'big-endian'),
    (lambda m: m.fields.pop(), 'no field z'),
    (lambda m: setattr(m.fields[0], 'datatype', PointField.FLOAT64), 'float32'),
    (lambda m: setattr(m, 'data', bytes(m.data)[:-1]), 'shorter'),
])
def test_refusals_name_the_problem(change, match) -> None:  # noqa: ANN001
    msg = cloud_from_points(np.ones((10, 3)), conv.s_to_stamp(0.0))
    change(msg)
    with pytest.raises(ValueError, match=match):
        points_from_cloud(msg, 10)


def test_non_finite_points_are_refused() -> None:
    msg = cloud_from_points(np.array([[0.0, 0.0, math.nan], [1, 1, 1]]), conv.s_to_stamp(0.0))
    with pytest.raises(ValueError, match='1 non-finite'):
        points_from_cloud(msg, 10)

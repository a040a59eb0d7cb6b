"""A valid obstacle marker to start tests from (the marker and registry tests share it)."""

from visualization_msgs.msg import Marker

from apf_msgs_py import names

NS = 'test'


def valid_marker(marker_type: int = Marker.CYLINDER) -> Marker:
    """A unit ``marker_type`` marker (ns ``NS``, id 5) at the origin of the world frame."""
    m = Marker()
    m.header.frame_id = names.WORLD_FRAME
    m.ns, m.id = NS, 5
    m.type = marker_type
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    return m

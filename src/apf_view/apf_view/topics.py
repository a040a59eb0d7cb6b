"""The view's channels and frames as Foxglove sees them (no ROS, no Foxglove).

A graph of one vehicle (``vehicles`` 0) is served under the root: ``/vehicle``, ``/scan``,
``/local_map``, ``/telemetry``, its body frame ``base_link`` (the odometry's child frame). In a
multi-vehicle graph vehicle K (1-based) is served under ``/uavK`` (``/uavK/vehicle``, ...) with
the body frame ``uavK/base_link``, so that every vehicle has a frame of its own in one transform
tree. The world (obstacles and ground) is ``/world`` and every transform ``odom`` ->
body frame is on ``/tf``, once for all vehicles.
"""

from __future__ import annotations

from apf_msgs_py import names

WORLD_TOPIC = '/world'
"""SceneUpdate: the obstacles (entities ``obstacle/<i>``) and the ground (``ground``)."""
TF_TOPIC = '/tf'
"""FrameTransforms: ``odom`` -> each vehicle's body frame."""
VEHICLE = 'vehicle'
"""SceneUpdate per vehicle: body, heading, safety sphere, flown path, goal, arrows, plan."""
SCAN = 'scan'
"""PointCloud per vehicle: the LiDAR scan in the body frame, as the simulator sent it."""
LOCAL_MAP = 'local_map'
"""PointCloud per vehicle: the planner's occupied cells (their centres) in ``odom``."""
TELEMETRY = 'telemetry'
"""JSON per vehicle: :func:`apf_view.core.series.telemetry`."""
VEHICLE_CHANNELS = (VEHICLE, SCAN, LOCAL_MAP, TELEMETRY)


def vehicle_labels(vehicles: int) -> list[str]:
    """The label of each vehicle served: ``['']`` for one vehicle in the root namespace
    (``vehicles`` 0), ``['uav1', ..., 'uavN']`` for N >= 2."""
    if vehicles == 0:
        return ['']
    if vehicles < 2:
        raise ValueError(f'vehicles must be 0 (one vehicle) or at least 2, got {vehicles}')
    return [names.vehicle_namespace(k).lstrip('/') for k in range(vehicles)]


def vehicle_topic(label: str, channel: str) -> str:
    """The Foxglove topic of ``channel`` for the vehicle ``label``."""
    return f'/{label}/{channel}' if label else f'/{channel}'


def ros_topic(label: str, topic: str) -> str:
    """The graph's topic ``topic`` (a relative name of :mod:`apf_msgs_py.names`) of the vehicle
    ``label``, as the view (in the root namespace) subscribes to it."""
    return f'/{label}/{topic}' if label else topic


def body_frame(label: str) -> str:
    """The body frame of the vehicle ``label`` (``base_link``, ``uav1/base_link``)."""
    return f'{label}/{names.BODY_FRAME}' if label else names.BODY_FRAME

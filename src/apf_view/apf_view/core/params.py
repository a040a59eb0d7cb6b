"""The view node's parameters, declared once (:func:`apf_msgs_py.core.parameters.param`).

The view reads all of them at start-up (the server, the vehicles it serves and the rates make
what it is), so a run-time set of any is refused with that reason. Rates count simulated time
(odometry stamps), so that a fast flight and its MCAP hold as many scenes per simulated second as
a real-time one.
"""

from __future__ import annotations

from dataclasses import dataclass

from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.core.vehicle import QuadrotorParams

DEFAULT_PORT = 8765
"""Foxglove's own default port (foxglove_bridge's)."""
DEFAULT_HOST = '127.0.0.1'
"""Loopback only: the view serves whoever can reach the port, so it stays on this machine
unless told otherwise."""


@dataclass(frozen=True)
class ViewParams:
    """What the view serves and how (every field a start-up-only parameter)."""

    host: str = param(DEFAULT_HOST, description='address the WebSocket server binds to '
                      '(127.0.0.1: this machine only; 0.0.0.0: every interface)', runtime=False)
    port: int = param(DEFAULT_PORT, 0, 65535, 'TCP port of the WebSocket server (0: a free one, '
                      'said in the log)', runtime=False)
    vehicles: int = param(0, 0, 64, 'vehicles served: 0 for a graph of one vehicle in the root '
                          'namespace, N >= 2 for /uav1../uavN', runtime=False)
    mcap_path: str = param('', description='MCAP file to write the same channels to, replaced '
                           'if it exists ("": none)', runtime=False)
    backlog_messages: int = param(
        64, 1, 10_000, 'messages queued per client before the oldest is dropped (the '
        'server\'s per-client backlog)', runtime=False)
    scene_rate_hz: float = param(10.0, 0.1, 100.0, 'vehicle scenes (body, path, arrows, goal) '
                                 'per simulated second', runtime=False)
    transform_rate_hz: float = param(
        50.0, 0.1, 500.0, 'odom -> base_link transforms, time series and server time per '
        'simulated second', runtime=False)
    world_period_s: float = param(
        1.0, 0.1, 60.0, 'simulated s between repeats of the unchanged world (obstacles, '
        'ground), so that a replay shows it from any instant', runtime=False)
    ceiling_m: float = param(10.0, 0.1, 1000.0, 'unbounded obstacles are drawn up to this '
                             'height above the ground, m', runtime=False)
    vehicle_radius_m: float = param(
        QuadrotorParams().vehicle_radius_m, 0.01, 10.0, 'radius of the sphere drawn around '
        'each vehicle, m (a clearance below it is a collision)', runtime=False)
    arm_length_m: float = param(QuadrotorParams().arm_length_m, 0.01, 10.0,
                                'arm length of the drawn body, m', runtime=False)
    max_cloud_points: int = param(500_000, 1, 10_000_000, 'scans with more points are not '
                                  'served (said once)', runtime=False)

    def __post_init__(self) -> None:
        check_declared(self, '')

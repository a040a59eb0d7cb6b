"""The ready Foxglove layout of the live view (``docs/foxglove/layout.json``), built from the
view's own channel names so that the two cannot drift apart.

:func:`layout` is a layout in the form Foxglove's "Import from file..." reads (and "Export to
file..." writes): ``configById`` (one entry per panel, ``<Panel>!<id>``), ``globalVariables``,
``userNodes``, ``playbackConfig`` and the panel tree ``layout``. Its panels, for the vehicle
``label`` ('' for a graph of one vehicle, ``uav1``... for several):

- a 3-D panel in ``odom`` following the vehicle's body frame (position only): the world, the
  vehicle's scene, its scan (coloured by height) and its local map;
- a plot of speed, distance to goal and clearance; a plot of the four rotor speeds;
- the planner's state (and the robust method's mode) as state transitions;
- the raw time series.

``python -m apf_view.layout [LABEL] > docs/foxglove/layout.json`` writes it.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from apf_msgs_py import names
from apf_view import topics


def _series(topic: str, fields: list[tuple[str, str]]) -> list[dict[str, Any]]:
    return [{'value': f'{topic}.{path}', 'enabled': True, 'timestampMethod': 'receiveTime',
             'label': label} for path, label in fields]


def layout(label: str = '') -> dict[str, Any]:
    """The layout for the vehicle ``label`` (see the module docstring)."""
    telemetry = topics.vehicle_topic(label, topics.TELEMETRY)
    scene_3d = {
        'cameraState': {'perspective': True, 'distance': 22.0, 'phi': 55.0, 'thetaOffset': 45.0,
                        'target': [0, 0, 0], 'targetOffset': [0, 0, 0],
                        'targetOrientation': [0, 0, 0, 1], 'fovy': 45, 'near': 0.05,
                        'far': 5000},
        'followMode': 'follow-position',
        'followTf': topics.body_frame(label),
        'scene': {'enableStats': False},
        'transforms': {},
        'topics': {
            topics.WORLD_TOPIC: {'visible': True},
            topics.vehicle_topic(label, topics.VEHICLE): {'visible': True},
            topics.vehicle_topic(label, topics.SCAN): {
                'visible': True, 'pointSize': 2, 'colorMode': 'colormap', 'colorMap': 'turbo',
                'colorField': 'z'},
            topics.vehicle_topic(label, topics.LOCAL_MAP): {
                'visible': True, 'pointShape': 'square', 'pointSize': 6, 'colorMode': 'flat',
                'flatColor': '#e6661acc'},
        },
        'layers': {'grid': {'layerId': 'foxglove.Grid', 'visible': True,
                            'frameId': names.WORLD_FRAME, 'size': 40, 'divisions': 40,
                            'lineWidth': 1, 'color': '#ffffff30', 'position': [0, 0, 0],
                            'rotation': [0, 0, 0], 'order': 1}},
        'publish': {'type': 'point', 'poseTopic': '', 'pointTopic': '', 'poseEstimateTopic': ''},
        'imageMode': {},
    }
    plot = {'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
            'legendDisplay': 'floating', 'isSynced': True, 'xAxisVal': 'timestamp',
            'sidebarDimension': 240}
    return {
        'configById': {
            '3D!apf_scene': scene_3d,
            'Plot!apf_motion': {**plot, 'paths': _series(telemetry, [
                ('speed_m_s', 'speed m/s'), ('distance_to_goal_m', 'to goal m'),
                ('clearance_m', 'clearance m')])},
            'Plot!apf_rotors': {**plot, 'paths': _series(telemetry, [
                (f'rotor_speeds_rad_s[{k}]', f'rotor {k + 1} rad/s') for k in range(4)])},
            'StateTransitions!apf_state': {'isSynced': True, 'paths': _series(telemetry, [
                ('state', 'planner state'), ('robust_mode', 'robust mode')])},
            'RawMessages!apf_telemetry': {'topicPath': telemetry, 'diffEnabled': False,
                                          'diffMethod': 'custom', 'diffTopicPath': '',
                                          'showFullMessageForDiff': False},
        },
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1.0},
        'layout': {
            'direction': 'row', 'splitPercentage': 62, 'first': '3D!apf_scene',
            'second': {
                'direction': 'column', 'splitPercentage': 36, 'first': 'Plot!apf_motion',
                'second': {
                    'direction': 'column', 'splitPercentage': 45, 'first': 'Plot!apf_rotors',
                    'second': {'direction': 'column', 'splitPercentage': 40,
                               'first': 'StateTransitions!apf_state',
                               'second': 'RawMessages!apf_telemetry'}}}},
    }


def layout_json(label: str = '') -> str:
    """:func:`layout` as the text of ``docs/foxglove/layout.json``."""
    return json.dumps(layout(label), indent=2) + '\n'


if __name__ == '__main__':
    sys.stdout.write(layout_json(sys.argv[1] if len(sys.argv) > 1 else ''))

"""Flying on points over real DDS (lockstep): the simulator's LiDAR on ``points``, the planner on
``obstacles.source: points`` alone (issue 13, item 5).

1. The demo scene flown on the clouds alone reaches its goal without a collision.
2. A goal behind an obstacle that lies beyond the sensor's range at the start (a 6 m range
   here, for both the simulator's sensor and the planner's clearing layout) is reached without a
   collision: the planner knows nothing of it when it sets off and must see it on the way.
3. An obstacle that exists only as a marker (published by the probe, not in the simulator's
   world, so never in a scan) on the straight path: a points-only planner flies through it, a
   markers planner (the control: the marker is heard) goes round it.

The probe measures the clearance against the simulator's ``obstacles`` markers (the truth, which
the planner does not read on ``points``). Each test waits on what the probe hears, never on
fixed sleeps; the wall-clock limit only catches a hung graph.
"""

from __future__ import annotations

import numpy as np
import pytest
from visualization_msgs.msg import MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.progress import FlightState
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_msgs_py.obstacle_markers import marker_from_spec
from quad_sim.core.scenario import builtin_scenario

WALL_LIMIT_S = 900.0
RADIUS_M = QuadrotorParams().vehicle_radius_m
SENSOR_RANGE_M = 6.0
BEHIND = """name: behind_pole
description: a pole between start and goal, beyond a 6 m sensor range at the start
altitude_m: 2.0
method: robust
time_limit_s: 40
obstacles:
  - {type: cylinder, center: [7.5, 0.3], radius: 1.0, z_min: 0.0, z_max: 5.0}
tests:
  - {id: 1, start: [0.0, 0.0, 2.0], goal: [10.0, 0.0, 2.0]}
"""


def _fly(h, goal: np.ndarray, limit_s: float) -> None:  # noqa: ANN001
    h.probe.send_goal(goal)
    h.wait_for(lambda: h.probe.state is FlightState.REACHED or h.probe.t_s > limit_s,
               WALL_LIMIT_S, 'the goal')


def test_a_points_only_flight_reaches_the_goal_in_the_demo_scene(harnesses):
    sc = builtin_scenario('demo')
    test = sc.tests[0]
    h = harnesses(sim={'scenario': 'demo', 'lidar_enabled': True},
                  planner={'method': sc.method, 'obstacles.source': 'points'})
    _fly(h, test.goal, sc.time_limit_s)
    assert h.probe.state is FlightState.REACHED, f'not reached within {sc.time_limit_s} s'
    assert h.probe.min_clearance_m >= RADIUS_M, h.probe.min_clearance_m
    log = h.log('apf_planner')
    assert 'on points' in log


def test_a_goal_behind_an_obstacle_out_of_sensor_range_is_reached_without_collision(
        harnesses, tmp_path):
    path = tmp_path / 'behind_pole.yaml'
    path.write_text(BEHIND, encoding='utf-8')
    pole = geo.ObstacleSet.of([geo.cylinder([7.5, 0.3], 1.0, 0.0, 5.0)])
    start, goal = np.array([0.0, 0.0, 2.0]), np.array([10.0, 0.0, 2.0])
    assert geo.min_clearance(pole.rows, pole.vertices, start) > SENSOR_RANGE_M  # unseen at start
    h = harnesses(sim={'scenario': str(path), 'lidar_enabled': True,
                       'lidar.max_range_m': SENSOR_RANGE_M},
                  planner={'method': 'robust', 'obstacles.source': 'points',
                           'lidar.max_range_m': SENSOR_RANGE_M})
    _fly(h, goal, 40.0)
    assert h.probe.state is FlightState.REACHED, 'not reached within 40 s'
    assert h.probe.min_clearance_m >= RADIUS_M, h.probe.min_clearance_m


OPEN = """name: open_line
description: no obstacle between start and goal
altitude_m: 2.0
method: robust
time_limit_s: 40
obstacles: []
tests:
  - {id: 1, start: [0.0, 0.0, 2.0], goal: [8.0, 0.0, 2.0]}
"""
GHOST = geo.sphere([4.0, 0.0, 2.0], 0.5)


@pytest.mark.parametrize('source', ['points', 'markers'])
def test_an_obstacle_only_on_the_markers_is_flown_through_on_points_alone(
        harnesses, tmp_path, source):
    path = tmp_path / 'open_line.yaml'
    path.write_text(OPEN, encoding='utf-8')
    h = harnesses(sim={'scenario': str(path), 'lidar_enabled': True},
                  planner={'method': 'robust', 'obstacles.source': source})
    pub = h.probe.create_publisher(MarkerArray, names.OBSTACLES, qos.LATCHED)
    pub.publish(MarkerArray(markers=[marker_from_spec(GHOST, 'ghost', 0, conv.s_to_stamp(0.0))]))
    _fly(h, np.array([8.0, 0.0, 2.0]), 40.0)
    assert h.probe.state is FlightState.REACHED, 'not reached within 40 s'
    ghost = geo.ObstacleSet.of([GHOST])
    clearance = min(geo.min_clearance(ghost.rows, ghost.vertices, p)
                    for p in h.probe.trajectory()[:, 1:4])
    if source == 'points':
        assert clearance < RADIUS_M, clearance   # through it: it was never avoided
    else:
        assert clearance >= RADIUS_M, clearance  # the control: the marker was heard

"""The validity rules of the random worlds (``apf_experiments.worlds.rules``): the free-path
check over the robust method's escape search box and the clearance rules. (Every generated world
obeying them is checked in test_worlds.py.)"""

import numpy as np
import pytest

from apf_experiments.worlds.rules import (
    WorldParams,
    escape_search_box,
    free_path,
    world_problem,
)
from apf_msgs_py.core.obstacles import ObstacleSet, box
from apf_planner.core.params import ApfParams

APF = ApfParams()


def test_free_path_check_rejects_a_goal_shut_in_a_box():
    goal = np.array([5.0, 0.0, 2.0])
    start = np.array([-5.0, 0.0, 2.0])
    half, wall = 1.5, 0.2  # inner half size and wall thickness, m
    walls = []
    for axis in range(3):
        for side in (-1.0, 1.0):
            centre = goal.copy()
            centre[axis] += side * (half + 0.5 * wall)
            size = np.full(3, 2.0 * (half + wall))
            size[axis] = wall
            walls.append({'type': 'box', 'center': centre.tolist(), 'size': size.tolist(),
                          'yaw': 0.0})
    problem = world_problem(walls, start, goal)
    assert problem is not None and 'no collision-free path' in problem
    # Take the wall facing the start away: the same check finds the way in.
    assert world_problem(walls[1:], start, goal) is None
    closed = ObstacleSet.of([box(w['center'], w['size']) for w in walls])
    assert len(free_path(closed, start, goal)) == 0


@pytest.mark.parametrize('half_length_m, top_m', [
    (4.0, 10.0),   # a wall across the line: the way round its end lies inside the search box
    (4.5, 10.0),   # ... outside it
    (20.0, 3.5),   # a long low wall: the way over it lies inside the box (top 2 + 2.5 m)
    (20.0, 4.0),   # ... outside it
])
def test_free_path_searches_the_escape_planners_box(half_length_m, top_m):
    start, goal = np.array([-5.0, 0.0, 2.0]), np.array([5.0, 0.0, 2.0])
    lo, hi = escape_search_box(APF, start, goal)
    np.testing.assert_array_equal(lo, [-10.0, -5.0, 0.3])
    np.testing.assert_array_equal(hi, [10.0, 5.0, 4.5])
    wall = ObstacleSet.of([box([0.0, 0.0, 0.5 * (top_m - 2.0)], [0.4, 2.0 * half_length_m,
                                                                top_m + 2.0])])
    found = len(free_path(wall, start, goal, APF, WorldParams(path_slack_m=0.0))) >= 2
    assert found == (half_length_m == 4.0 or top_m == 3.5)


def test_clearance_rules_are_enforced():
    start, goal = np.array([-5.0, 0.0, 2.0]), np.array([5.0, 0.0, 2.0])
    pole = {'type': 'cylinder', 'radius': 0.5}
    near_start = [dict(pole, center=[-5.0, 1.4])]   # 0.9 m from the start
    near_goal = [dict(pole, center=[5.0, 1.25])]    # 0.75 m from the goal
    assert 'start clearance' in world_problem(near_start, start, goal)
    assert 'goal clearance' in world_problem(near_goal, start, goal)
    assert 'start-goal distance' in world_problem([], start, start + [7.0, 0.0, 0.0])
    runs_over_goal = [dict(pole, center=[5.0, 5.0], velocity=[0.0, -0.5, 0.0])]
    assert 'moving obstacle' in world_problem(runs_over_goal, start, goal)

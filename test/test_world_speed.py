"""The world generator's fast free-path check (world_rules.path_exists) says what the grid search
of the robust planner (world_rules.free_path) says, on drafts that pass and drafts that fail, so
the generated worlds are those of the A* check, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from apf_experiments.worlds.categories import RedrawError, draw_world
from apf_experiments.worlds.generator import CATEGORIES, world_rng
from apf_experiments.worlds.rules import (
    WorldParams,
    free_path,
    geometry,
    is_moving,
    path_exists,
)
from apf_msgs_py.core.obstacles import ObstacleSet, box, cylinder
from apf_planner.core.params import ApfParams


def _static(specs: list) -> ObstacleSet:
    return ObstacleSet.of([geometry(s) for s in specs if not is_moving(s)])


def test_drafts_of_every_category_agree() -> None:
    params = WorldParams()
    checked = 0
    for index in range(24):
        rng = world_rng(5, index)
        for attempt in range(3):
            category = CATEGORIES[(index + attempt) % len(CATEGORIES)]
            try:
                draft = draw_world(rng, category, params, attempt)
            except RedrawError:
                continue
            obstacles = _static(draft.specs)
            expected = len(free_path(obstacles, draft.start, draft.goal)) >= 2
            assert path_exists(obstacles, draft.start, draft.goal) == expected
            checked += 1
    assert checked >= 60


@pytest.mark.parametrize('gap', [0.5, 1.2, 1.7, 2.4, 4.0])
def test_a_walled_goal_with_a_door_agrees(gap: float) -> None:
    """A goal in a walled yard: no path through a narrow door, a path through a wide one (the
    door widths straddle the limit of 2 x 0.83 m)."""
    start, goal = np.array([-6.0, 0.0, 2.0]), np.array([3.0, 0.0, 2.0])
    half = 3.0
    walls = [box((3.0, half, 5.0), (2 * half, 0.3, 14.0)),
             box((3.0, -half, 5.0), (2 * half, 0.3, 14.0)),
             box((3.0 + half, 0.0, 5.0), (0.3, 2 * half, 14.0)),
             box((3.0 - half, (half + gap / 2) / 2 + 0.0, 5.0), (0.3, half - gap / 2, 14.0)),
             box((3.0 - half, -(half + gap / 2) / 2, 5.0), (0.3, half - gap / 2, 14.0))]
    obstacles = ObstacleSet.of(walls)
    found = len(free_path(obstacles, start, goal)) >= 2
    assert path_exists(obstacles, start, goal) == found
    if gap <= 0.5:
        assert not found
    if gap >= 4.0:
        assert found


@pytest.mark.parametrize('radius', [0.9, 1.0, 1.05])
def test_start_and_goal_near_a_surface_agree(radius: float) -> None:
    """The relaxed limits near start and goal: a start or goal closer than the limit."""
    start, goal = np.array([0.0, 0.0, 2.0]), np.array([9.0, 0.5, 2.0])
    apf = ApfParams()
    obstacles = ObstacleSet.of([cylinder((0.0, radius + 0.3), 0.3),
                                cylinder((9.0, 0.5 - radius - 0.2), 0.2)])
    for a, b in ((start, goal), (goal, start)):
        assert path_exists(obstacles, a, b, apf) == (len(free_path(obstacles, a, b, apf)) >= 2)

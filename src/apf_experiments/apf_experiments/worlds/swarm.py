"""Seeded random multi-vehicle worlds: 3 to 8 vehicles crossing the random worlds' clutter.

World ``index`` of seed ``S`` (:func:`random_swarm_world`) draws from its own stream,
``np.random.SeedSequence(S, spawn_key=(index, SWARM_STREAM))``, apart from the single-vehicle
worlds of :mod:`.worlds` (whose world ``index`` has ``spawn_key=(index,)``), and is the same
whatever the count. It is a world of the ``clutter`` category (the same volume, shapes and
density range, :class:`.world_rules.WorldParams`) with ``VEHICLES`` (inclusive range) vehicles,
each with a start-goal line drawn like a single world's (10-18 m long through the middle of
the square, any heading), so their paths cross near the centre. It is kept only if:

- every vehicle's start and goal make a valid single world with the obstacles
  (:func:`.world_rules.world_problem`: distance, start and goal clearance, and a collision-free
  path around the obstacles found by the robust planner's own grid search: every start and
  goal grid-checked);
- starts lie more than ``SPACING_M`` apart, and so do goals (two vehicles holding neighbouring
  goals keep room between their safety radii).

Otherwise it is drawn again from the same stream (at most ``max_attempts`` times, the target
density lowered a little each time, as for clutter). numpy and numba only, no rclpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from apf_experiments.worlds.categories import as_floats, draw_start_goal, fill_clutter
from apf_experiments.worlds.generator import WORLD_METHOD
from apf_experiments.worlds.rules import (
    WorldParams,
    geometry,
    occupancy,
    world_problem,
)
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario, parse_scenario

SWARM_STREAM = 1
"""Second spawn key of the multi-vehicle worlds' streams (the single worlds have none)."""
VEHICLES = (3, 8)
"""Fewest and most vehicles of a world (inclusive)."""
SPACING_M = 2.0
"""m: starts (and goals) of one world lie more than this apart."""
CATEGORY = 'clutter'
"""The category of every multi-vehicle world (its tags say so)."""


def swarm_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of multi-vehicle world ``index`` of ``seed`` (both >= 0)."""
    for name, value in (('seed', seed), ('index', index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{name} must be an integer >= 0, got {value!r}')
    return np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(int(index), SWARM_STREAM)))


def swarm_world_name(seed: int, index: int) -> str:
    """``swarm_<seed>_<index>``."""
    return f'swarm_{seed}_{index:04d}'


def _spaced(points: list[np.ndarray], p: np.ndarray) -> bool:
    return all(float(np.linalg.norm(p - q)) > SPACING_M for q in points)


def random_swarm_world(seed: int, index: int, params: WorldParams | None = None,
                       apf: ApfParams | None = None) -> Scenario:
    """Multi-vehicle world ``index`` of ``seed``: a valid scenario with one test (id 1) whose
    ``vehicles`` hold 3 to 8 start-goal pairs (module docstring).

    Raises:
        ValueError: a negative or non-integer seed or index.
        RuntimeError: no valid world in ``params.max_attempts`` draws.
    """
    params = params or WorldParams()
    apf = apf or ApfParams()
    rng = swarm_rng(seed, index)
    count = int(rng.integers(VEHICLES[0], VEHICLES[1] + 1))
    reason = ''
    for attempt in range(params.max_attempts):
        starts: list[np.ndarray] = []
        goals: list[np.ndarray] = []
        for _ in range(200):  # lines until every vehicle has one
            if len(starts) == count:
                break
            line = draw_start_goal(rng, params)
            if _spaced(starts, line.start) and _spaced(goals, line.goal):
                starts.append(line.start)
                goals.append(line.goal)
        if len(starts) < count:
            reason = 'vehicles could not be spaced'
            continue
        draft = draw_start_goal(rng, params)  # the clutter's draft: vehicle 0's line
        draft.start, draft.goal = starts[0], goals[0]
        keep_out = [(p, params.start_clearance_m) for p in starts[1:]]
        keep_out += [(p, params.goal_clearance_m) for p in goals[1:]]
        target = rng.uniform(*params.clutter_density) * 0.97 ** attempt
        fill_clutter(rng, draft, target, params, keep_out=keep_out)
        problem = None
        for k, (s, g) in enumerate(zip(starts, goals, strict=True)):
            problem = world_problem(draft.specs, s, g, apf, params)
            if problem is not None:
                problem = f'vehicle {k}: {problem}'
                break
        if problem is None:
            return _scenario(seed, index, draft.specs, starts, goals, params, attempt)
        reason = problem
    raise RuntimeError(f'random multi-vehicle world {index} of seed {seed}: no valid world in '
                       f'{params.max_attempts} draws (last: {reason})')


def random_swarm_suite(seed: int, count: int, params: WorldParams | None = None,
                       apf: ApfParams | None = None) -> list[Scenario]:
    """Multi-vehicle worlds ``0 .. count - 1`` of ``seed``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f'count must be an integer >= 0, got {count!r}')
    return [random_swarm_world(seed, k, params, apf) for k in range(int(count))]


def _scenario(seed: int, index: int, specs: list[dict[str, Any]], starts: list[np.ndarray],
              goals: list[np.ndarray], params: WorldParams, attempt: int) -> Scenario:
    obstacles = ObstacleSet.of([geometry(s) for s in specs])
    density = occupancy(obstacles, params)
    tags: dict[str, Any] = {'generator': 'random', 'seed': int(seed), 'index': int(index),
                            'category': CATEGORY, 'density': round(density, 5),
                            'moving': False}
    doc = {
        'name': swarm_world_name(seed, index),
        'description': (f'random multi-vehicle world {index} of seed {seed}: {len(starts)} '
                        f'vehicles, {len(specs)} obstacles, density {100.0 * density:.1f} %, '
                        f'draw {attempt + 1}'),
        'altitude_m': float(starts[0][2]),
        'method': WORLD_METHOD,
        'time_limit_s': params.time_limit_s,
        'obstacles': specs,
        'tests': [{'id': 1, 'vehicles': [{'start': as_floats(s), 'goal': as_floats(g)}
                                         for s, g in zip(starts, goals, strict=True)]}],
        'tags': tags,
    }
    return parse_scenario(doc, source=f'random multi-vehicle world {index} of seed {seed}')

"""Seeded random worlds for the benchmark: cluttered 3-D scenes of mixed shapes with traps.

:func:`random_world` builds world ``index`` of generator ``seed`` as a :class:`Scenario` with one
test (start, goal); :func:`random_suite` builds worlds ``0 .. count - 1``. World ``index`` draws
from its own stream, ``np.random.SeedSequence(seed, spawn_key=(index,))`` (the ``index``-th child
of ``SeedSequence(seed).spawn``), so it is the same whatever the count and on every machine.

The world is a ``2 half_width_m`` x ``2 half_width_m`` x ``height_m`` volume (ENU m, ground at z
= 0; by default 20 m x 20 m x 6 m) holding cylinders (unbounded poles and capped ones), spheres,
yawed boxes and prisms (convex polygons and L-shapes). Obstacles that stand on the ground reach
``BURIED_M`` below it, since the simulator has no ground a vehicle could otherwise slip under.
Start and goal fly at z in ``z_range_m``. Each world has one category (``CATEGORIES``):

- ``clutter``: random mixed obstacles up to a density drawn per world (the density sweep);
- ``symmetric``: start, one obstacle and goal collinear, the rest of the world mirrored across the
  vertical plane through start and goal (the saddle trap of the paper's Tables II, IV, VI);
- ``gap``: two obstacles with a gap on the start-goal line, passable or not (``gap_m`` tag: twice
  the gap centre's clearance);
- ``u_wall``: a U of three boxes or one U-shaped prism open toward the start, the goal behind it;
- ``goal_near``: the goal 0.85-1.2 m from an obstacle surface (GNRON);
- ``crossing``: one to three obstacles moving at constant velocity (0.3-0.8 m/s) across the
  start-goal line, timed to cross it near where the vehicle could be at 3-8 s.

Every category but ``clutter`` adds a little background clutter kept away from its trap.

A world is kept only if it is valid (:func:`world_problem`), else it is drawn again from the same
stream (rejection sampling, at most ``max_attempts`` times): start and goal far enough apart and
clear of every obstacle at t = 0 (the goal also during the whole time limit, so a moving obstacle
never sits on it), and a collision-free path for the vehicle around the static obstacles
(:func:`free_path`): the grid search of the robust method's escape planner
(:func:`apf_planner.core.grid.grid_path`) over the same search box, keeping
``robust_safety_radius_m + path_slack_m`` of clearance. A failure on a generated world is
therefore the planner's. The worlds are not tuned to any planner beyond that.

``Scenario.tags`` carries ``seed``, ``index``, ``category``, ``density`` (the fraction of the world
volume inside obstacles at t = 0, :func:`occupancy`) and ``moving``.

The module is split by concern: :mod:`.world_rules` (the parameters, the validity rules, the
density, the obstacle entries' geometry), :mod:`.world_categories` (the shapes and the
categories' builders) and this one (the seeded generator); the public names of the first are
importable from here too. numpy and numba only, no rclpy.
"""


from __future__ import annotations

from typing import Any

import numpy as np

from apf_experiments.worlds.categories import (
    BURIED_M,
    Draft,
    RedrawError,
    as_floats,
    draw_world,
)
from apf_experiments.worlds.rules import (
    WorldParams,
    clearance,
    escape_search_box,
    free_path,
    geometry,
    is_moving,
    occupancy,
    world_problem,
)
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario, parse_scenario

__all__ = [
    'BURIED_M', 'CATEGORIES', 'CATEGORY_WEIGHTS', 'WORLD_METHOD', 'WorldParams', 'clearance',
    'escape_search_box', 'free_path', 'geometry', 'occupancy', 'random_suite', 'random_world',
    'world_name', 'world_problem', 'world_rng',
]

CATEGORIES: tuple[str, ...] = ('clutter', 'symmetric', 'gap', 'u_wall', 'goal_near', 'crossing')
CATEGORY_WEIGHTS: tuple[float, ...] = (0.30, 0.14, 0.14, 0.14, 0.14, 0.14)
"""Probability of each category, in the order of ``CATEGORIES``."""
WORLD_METHOD = 'robust'
"""The method a generated scenario names (the runner's ``--method`` overrides it)."""


def world_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of world ``index`` of ``seed`` (both >= 0)."""
    for name, value in (('seed', seed), ('index', index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{name} must be an integer >= 0, got {value!r}')
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def random_world(seed: int, index: int, params: WorldParams | None = None,
                 apf: ApfParams | None = None) -> Scenario:
    """World ``index`` of generator ``seed``: a valid scenario with one test (id 1).

    Raises:
        ValueError: a negative or non-integer seed or index.
        RuntimeError: no valid world in ``params.max_attempts`` draws (does not happen with the
            default parameters; the message names the world and the last reason).
    """
    params = params or WorldParams()
    apf = apf or ApfParams()
    rng = world_rng(seed, index)
    category = CATEGORIES[int(rng.choice(len(CATEGORIES), p=CATEGORY_WEIGHTS))]
    reason = ''
    for attempt in range(params.max_attempts):
        try:
            draft = draw_world(rng, category, params, attempt)
        except RedrawError:
            reason = 'an obstacle could not be placed'
            continue
        problem = world_problem(draft.specs, draft.start, draft.goal, apf, params)
        if problem is None:
            return _scenario(seed, index, category, draft, params, attempt)
        reason = problem
    raise RuntimeError(f'random world {index} of seed {seed} ({category}): no valid world in '
                       f'{params.max_attempts} draws (last: {reason})')


def random_suite(seed: int, count: int, params: WorldParams | None = None,
                 apf: ApfParams | None = None) -> list[Scenario]:
    """Worlds ``0 .. count - 1`` of generator ``seed``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f'count must be an integer >= 0, got {count!r}')
    return [random_world(seed, k, params, apf) for k in range(int(count))]


def world_name(seed: int, index: int) -> str:
    """The scenario name of world ``index`` of ``seed``: ``random_<seed>_<index>``."""
    return f'random_{seed}_{index:04d}'


def _scenario(seed: int, index: int, category: str, draft: Draft, params: WorldParams,
              attempt: int) -> Scenario:
    obstacles = ObstacleSet.of([geometry(s) for s in draft.specs])
    density = occupancy(obstacles, params)
    moving = sum(is_moving(s) for s in draft.specs)
    tags: dict[str, Any] = {'generator': 'random', 'seed': int(seed), 'index': int(index),
                            'category': category, 'density': round(density, 5),
                            'moving': moving > 0}
    tags.update(draft.tags)
    kinds = ', '.join(f'{sum(s["type"] == k for s in draft.specs)} {k}'
                      for k in ('cylinder', 'sphere', 'box', 'prism')
                      if any(s['type'] == k for s in draft.specs))
    doc = {
        'name': world_name(seed, index),
        'description': (f'random world {index} of seed {seed}: {category}, '
                        f'{len(draft.specs)} obstacles ({kinds or "none"}; {moving} moving), '
                        f'density {100.0 * density:.1f} %, draw {attempt + 1}'),
        'altitude_m': float(draft.start[2]),
        'method': WORLD_METHOD,
        'time_limit_s': params.time_limit_s,
        'obstacles': draft.specs,
        'tests': [{'id': 1, 'start': as_floats(draft.start), 'goal': as_floats(draft.goal)}],
        'tags': tags,
    }
    return parse_scenario(doc, source=f'random world {index} of seed {seed}')

"""The random world generator: determinism, the validity rules, the categories and their traps."""

import math

import numpy as np
import pytest
import yaml

from apf_experiments.worlds.generator import (
    CATEGORIES,
    WorldParams,
    free_path,
    occupancy,
    random_suite,
    random_world,
    world_rng,
)
from apf_msgs_py.core.obstacles import (
    COL_CX,
    COL_CY,
    COL_KIND,
    COL_VCOUNT,
    COL_VX,
    COL_VZ,
    KIND_BOX,
    KIND_CYLINDER,
    KIND_NAMES,
    KIND_PRISM,
    KIND_SPHERE,
    ObstacleSet,
    min_clearance,
    surface_distances,
)
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import parse_scenario, scenario_to_yaml

SEED = 1
BATCH = 60
PARAMS = WorldParams()
APF = ApfParams()
VEHICLE_RADIUS_M = QuadrotorParams().vehicle_radius_m
PATH_SAMPLE_M = 0.05
SPEED_RANGE_M_S = (0.3, 0.8)
CROSS_WINDOW_S = (3.0, 8.0)
GOAL_NEAR_M = (0.85, 1.2)
# The validity rules of the issue (not read from WorldParams, so a changed default fails here).
START_CLEARANCE_M = 1.0
GOAL_CLEARANCE_M = 0.8
MIN_START_GOAL_M = 8.0
Z_RANGE_M = (1.0, 4.0)
HALF_WIDTH_M = 10.0


@pytest.fixture(scope='module')
def batch():
    """Worlds 0..BATCH-1 of SEED (generated once for the module)."""
    return random_suite(SEED, BATCH)


def _by_category(worlds, category):
    return [w for w in worlds if w.tags['category'] == category]


def _clearance(obstacles, p):
    return float(min_clearance(obstacles.rows, obstacles.vertices, np.asarray(p, float)))


def _segment(test, samples=401):
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return test.start[None, :] * (1.0 - s) + test.goal[None, :] * s


def _static(obstacles):
    keep = ~np.any(obstacles.rows[:, COL_VX:COL_VZ + 1] != 0.0, axis=1)
    return ObstacleSet(obstacles.rows[keep].copy(), obstacles.vertices.copy())


# --- determinism ------------------------------------------------------------------------------

def test_same_seed_same_worlds_and_world_k_independent_of_count(batch):
    longer = [scenario_to_yaml(w) for w in batch]
    assert [scenario_to_yaml(w) for w in random_suite(SEED, 3)] == longer[:3]
    assert scenario_to_yaml(random_world(SEED, 7)) == longer[7]
    assert scenario_to_yaml(random_world(SEED + 1, 0)) != longer[0]


def test_world_stream_is_the_spawned_child_of_the_seed():
    children = np.random.SeedSequence(SEED).spawn(7)
    expected = np.random.default_rng(children[6]).random(4)
    np.testing.assert_array_equal(world_rng(SEED, 6).random(4), expected)


@pytest.mark.parametrize('seed, index', [(-1, 0), (1, -2), (1.5, 0), (True, 0)])
def test_bad_seed_or_index_is_refused(seed, index):
    with pytest.raises(ValueError):
        random_world(seed, index)


def test_yaml_round_trip_keeps_obstacles_and_tags(batch):
    for world in batch[:12]:
        again = parse_scenario(yaml.safe_load(scenario_to_yaml(world)))
        np.testing.assert_array_equal(again.obstacles.rows, world.obstacles.rows)
        np.testing.assert_array_equal(again.obstacles.vertices, world.obstacles.vertices)
        np.testing.assert_array_equal(again.tests[0].start, world.tests[0].start)
        np.testing.assert_array_equal(again.tests[0].goal, world.tests[0].goal)
        assert dict(again.tags) == dict(world.tags)


@pytest.mark.parametrize('tags, reason', [
    ([1, 2], 'must be a mapping'),
    ({'category': [1]}, 'tags.category: must be a string, number or boolean'),
    ({'bad name': 1}, 'tag names must be words'),
    ({'density': math.nan}, 'tags.density: must be finite'),
])
def test_bad_tags_are_refused(tags, reason):
    doc = yaml.safe_load(scenario_to_yaml(random_world(SEED, 0)))
    doc['tags'] = tags
    with pytest.raises(ValueError, match=reason):
        parse_scenario(doc, source='w.yaml')


# --- validity ---------------------------------------------------------------------------------

def test_every_world_satisfies_the_rules(batch):
    for world in batch:
        (test,) = world.tests
        where = world.name
        assert test.id == 1, where
        assert np.linalg.norm(test.goal - test.start) >= MIN_START_GOAL_M, where
        for p in (test.start, test.goal):
            assert np.all(np.abs(p[:2]) <= HALF_WIDTH_M), where
            assert Z_RANGE_M[0] <= p[2] <= Z_RANGE_M[1], where
        assert _clearance(world.obstacles, test.start) >= START_CLEARANCE_M, where
        assert _clearance(world.obstacles, test.goal) >= GOAL_CLEARANCE_M, where
        assert world.time_limit_s == PARAMS.time_limit_s


def test_every_world_has_a_free_path_that_really_keeps_clear(batch):
    for world in batch:
        (test,) = world.tests
        static = _static(world.obstacles)
        path = free_path(static, test.start, test.goal)
        assert len(path) >= 2, world.name
        np.testing.assert_array_equal(path[0], test.start)
        np.testing.assert_array_equal(path[-1], test.goal)
        # Independently of the grid: sample the polyline, exact distances.
        for a, b in zip(path[:-1], path[1:], strict=True):
            steps = max(1, int(np.linalg.norm(b - a) / PATH_SAMPLE_M))
            for s in np.linspace(0.0, 1.0, steps + 1):
                p = a + s * (b - a)
                assert _clearance(static, p) > VEHICLE_RADIUS_M, (world.name, p)


# --- categories -------------------------------------------------------------------------------

def test_every_category_appears_and_tags_are_consistent(batch):
    assert {w.tags['category'] for w in batch} == set(CATEGORIES)
    for world in batch:
        tags = world.tags
        assert (tags['generator'], tags['seed']) == ('random', SEED)
        assert world.name.endswith(f'{tags["index"]:04d}')
        moving = bool(np.any(world.obstacles.rows[:, COL_VX:COL_VZ + 1] != 0.0))
        assert tags['moving'] == moving == (tags['category'] == 'crossing'), world.name
        assert tags['density'] == pytest.approx(occupancy(world.obstacles), abs=1e-5)


def test_clutter_densities_sweep_a_range(batch):
    densities = [w.tags['density'] for w in _by_category(batch, 'clutter')]
    assert min(densities) < 0.04 and max(densities) > 0.08


def test_crossing_obstacles_move_across_the_line_and_never_start_on_start_or_goal(batch):
    crossing = _by_category(batch, 'crossing')
    assert crossing
    for world in crossing:
        (test,) = world.tests
        rows = world.obstacles.rows
        velocity = rows[:, COL_VX:COL_VZ + 1]
        movers = np.flatnonzero(np.any(velocity != 0.0, axis=1))
        assert len(movers) >= 1
        speed = np.linalg.norm(velocity[movers], axis=1)
        assert np.all((speed >= SPEED_RANGE_M_S[0]) & (speed <= SPEED_RANGE_M_S[1]))
        assert np.all(velocity[movers, 2] == 0.0)
        segment = _segment(test)
        for t in np.arange(0.0, world.time_limit_s, 0.5):
            moved = world.obstacles.moved(t)
            assert _clearance(moved, test.goal) >= GOAL_CLEARANCE_M, (world.name, t)
        assert _clearance(world.obstacles, test.start) >= START_CLEARANCE_M
        # Each mover sits on the start-goal segment at some time of the crossing window.
        for i in movers:
            only = ObstacleSet(rows[[i]].copy(), world.obstacles.vertices.copy())
            hit = False
            for t in np.arange(CROSS_WINDOW_S[0] - 0.5, CROSS_WINDOW_S[1] + 0.5, 0.1):
                moved = only.moved(t)
                dist = [surface_distances(moved.rows, moved.vertices, p)[0][0] for p in segment]
                if min(dist) < 0.0:
                    hit = True
                    break
            assert hit, (world.name, i)


def _mirror(test, p):
    u = (test.goal[:2] - test.start[:2]) / np.linalg.norm(test.goal[:2] - test.start[:2])
    reflect = 2.0 * np.outer(u, u) - np.eye(2)
    q = p.copy()
    q[:2] = test.start[:2] + reflect @ (p[:2] - test.start[:2])
    return q


def test_symmetric_worlds_are_mirror_symmetric_and_block_the_line(batch):
    symmetric = _by_category(batch, 'symmetric')
    assert symmetric
    rng = np.random.default_rng(0)
    for world in symmetric:
        (test,) = world.tests
        obs = world.obstacles
        for p in rng.uniform([-10.0, -10.0, 0.0], [10.0, 10.0, 6.0], (40, 3)):
            assert _clearance(obs, p) == pytest.approx(_clearance(obs, _mirror(test, p)),
                                                       abs=1e-9)
        assert min(_clearance(obs, p) for p in _segment(test)) < 0.0, world.name


def test_u_walls_block_the_line_and_goal_near_worlds_have_a_close_obstacle(batch):
    for world in _by_category(batch, 'u_wall'):
        (test,) = world.tests
        assert min(_clearance(world.obstacles, p) for p in _segment(test)) < 0.0, world.name
    goal_near = _by_category(batch, 'goal_near')
    assert goal_near
    for world in goal_near:
        c = _clearance(world.obstacles, world.tests[0].goal)
        assert GOAL_NEAR_M[0] - 1e-3 <= c <= GOAL_NEAR_M[1] + 1e-3, world.name


def test_gap_worlds_record_the_gap_width(batch):
    gaps = _by_category(batch, 'gap')
    assert gaps
    widths = [w.tags['gap_m'] for w in gaps]
    assert all(0.6 <= g <= 3.2 for g in widths)


# --- tags measured against the geometry -------------------------------------------------------

GAP_TOL_M = 3e-4  # the placement bisection stops within PLACE_TOLERANCE_M = 1e-4 m
ROUND = (KIND_CYLINDER, KIND_SPHERE)


def _closest_point(obstacles, i, p):
    """The point of obstacle ``i``'s surface closest to ``p`` (outside it)."""
    d, n = surface_distances(obstacles.rows, obstacles.vertices, p)
    return p - d[i] * n[i]


def _surface_gap(obstacles, i, j, p0):
    """The distance between the surfaces of convex obstacles ``i`` and ``j`` and a closest pair
    of points, by alternating projections from ``p0`` (they converge to a closest pair of two
    convex sets)."""
    a = _closest_point(obstacles, i, p0)
    for _ in range(400):
        b = _closest_point(obstacles, j, a)
        a_next = _closest_point(obstacles, i, b)
        if np.linalg.norm(a_next - a) < 1e-12:
            break
        a = a_next
    return float(np.linalg.norm(a - b)), a, b


def test_gap_tag_is_the_measured_gap_between_the_two_obstacles(batch):
    """The two first obstacles of a ``gap`` world are the gap's sides: the distance between
    their surfaces is the ``gap_m`` tag when both are round (the tag is twice the gap centre's
    clearance, and for round sides the centre sits on their closest pair), and at most the tag
    for boxes and prisms (their faces may lean toward each other beside the centre)."""
    worlds = _by_category([*batch, *random_suite(SEED + 2, BATCH)], 'gap')
    assert len(worlds) >= 10
    round_pairs = 0
    for world in worlds:
        obs = world.obstacles
        (test,) = world.tests
        tag = world.tags['gap_m']
        gap, a, b = _surface_gap(obs, 0, 1, 0.5 * (test.start + test.goal))
        kinds = obs.rows[:2, COL_KIND]
        if np.all(np.isin(kinds, ROUND)):
            round_pairs += 1
            assert gap == pytest.approx(tag, abs=GAP_TOL_M), world.name
        else:
            assert gap <= tag + GAP_TOL_M, world.name
        assert gap > 0.5 * tag, world.name  # a gap, not two touching obstacles
        # No other obstacle comes nearer the gap than its sides do.
        d = surface_distances(obs.rows, obs.vertices, 0.5 * (a + b))[0]
        assert np.all(d[2:] > 0.5 * gap + 1.0), world.name
    assert round_pairs >= 3


TRAP_KINDS = {'cylinder': KIND_CYLINDER, 'sphere': KIND_SPHERE, 'box': KIND_BOX,
              'prism': KIND_PRISM, 'chevron': KIND_PRISM}


def test_trap_tags_name_the_trap_obstacles(batch):
    seen = set()
    for world in batch:
        rows = world.obstacles.rows
        (test,) = world.tests
        category, trap = world.tags['category'], world.tags.get('trap')
        if category == 'symmetric':
            seen.add(trap)
            assert rows[0, COL_KIND] == TRAP_KINDS[trap], (world.name, KIND_NAMES[rows[0, 0]])
            if trap == 'chevron':
                assert rows[0, COL_VCOUNT] == 6, world.name
            elif trap == 'prism':
                assert 3 <= rows[0, COL_VCOUNT] <= 6, world.name
            else:  # centred on the start-goal line
                u = test.goal[:2] - test.start[:2]
                rel = rows[0, COL_CX:COL_CY + 1] - test.start[:2]
                assert abs(u[0] * rel[1] - u[1] * rel[0]) / np.linalg.norm(u) < 1e-9
        elif category == 'u_wall':
            seen.add(trap)
            if trap == 'boxes':
                np.testing.assert_array_equal(rows[:3, COL_KIND], KIND_BOX)
            else:
                assert trap == 'prism', world.name
                assert rows[0, COL_KIND] == KIND_PRISM and rows[0, COL_VCOUNT] == 8, world.name
        else:
            assert trap is None, world.name
    assert seen >= {'boxes', 'prism', 'cylinder', 'sphere', 'box'}


DENSITY_SAMPLES = 40_000


def test_density_tag_is_the_volume_fraction_inside_obstacles():
    """Against a Monte Carlo estimate (uniform points in the world volume, inside = a negative
    surface distance): 4 standard errors plus the grid's discretisation."""
    rng = np.random.default_rng(5)
    worlds = random_suite(SEED, 12)
    lo = np.array([-PARAMS.half_width_m, -PARAMS.half_width_m, 0.0])
    hi = np.array([PARAMS.half_width_m, PARAMS.half_width_m, PARAMS.height_m])
    points = rng.uniform(lo, hi, (DENSITY_SAMPLES, 3))
    for world in worlds:
        obs = world.obstacles
        inside = np.array([_clearance(obs, p) < 0.0 for p in points])
        fraction = float(inside.mean())
        tolerance = 4.0 * math.sqrt(max(fraction, 1e-3) / DENSITY_SAMPLES) + 0.005
        assert world.tags['density'] == pytest.approx(fraction, abs=tolerance), world.name
    assert max(w.tags['density'] for w in worlds) > 0.02

"""The closed loop written once (apf_experiments.sim.loop): each stage (sim.stages) against its
plain form, the whole loop against the reference loop (test/reference_loop.py), and the inputs
it takes instead of copies of itself (the LiDAR, several vehicles, both together)."""

import math

import numpy as np
import pytest
from reference_loop import fly_kernel, fly_reference

from apf_experiments.sim.bundles import BK_LOOP_ROWS, BK_VSP, BK_YAW_REF, Loop, Sensing, World
from apf_experiments.sim.perception import Perception, fly_batch_lidar, fly_lidar, sensing_of
from apf_experiments.sim.results import flight_result
from apf_experiments.sim.runner import (
    TRUTH,
    FlightSetup,
    Model,
    fly,
    fly_lanes_of,
    loop_of,
    start_state,
    validated_goal,
    world_of,
)
from apf_experiments.sim.stages import (
    control_lanes,
    crash_check,
    integrate_lanes,
    lane_clearance,
    min_separation,
    new_maps,
    others_as_neighbours,
    scan_lane,
    world_now,
)
from apf_experiments.sim.swarm_runner import fly_swarm
from apf_msgs_py.core.obstacles import (
    ObstacleSet,
    box,
    cylinder,
    min_clearance,
    moved_into,
    prism,
    sphere,
)
from apf_msgs_py.core.progress import Outcome
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IVZ, IZ, STATE_SIZE, QuadrotorParams
from apf_planner.core.fields import NB_COLS, NB_RADIUS, NB_X, Method
from apf_planner.core.local_map import MT_HARD
from quad_controller.core.controller import control
from quad_controller.core.params import C_MAX_TILT, ControllerParams
from quad_sim.core.dynamics import (
    BK_CMD,
    BK_GROUND,
    BK_IMPACT,
    BK_TRIG,
    FAULT_NONE,
    LANES,
    initial_state,
    rk4_steps_ground,
)
from quad_sim.core.scenario import builtin_scenario

SEED = 11
VEHICLE = QuadrotorParams()
RADIUS_M = VEHICLE.vehicle_radius_m
WORLD = ObstacleSet.of([
    cylinder((2.0, 0.4), 0.3),
    sphere((4.0, -1.0, 2.0), 0.5, velocity=(0.0, 0.2, 0.0)),
    box((6.0, 1.0, 1.5), (1.0, 0.6, 3.0), yaw_rad=0.4),
    prism([(8.0, -1.0), (9.0, -1.0), (8.5, 0.2)], 0.0, 4.0, velocity=(-0.1, 0.0, 0.0)),
])


def _block(states: np.ndarray) -> np.ndarray:
    blk = np.zeros(BK_LOOP_ROWS * LANES)
    for j, s in enumerate(states):
        for i in range(STATE_SIZE):
            blk[i * LANES + j] = s[i]
    return blk


def _fill_trig(blk: np.ndarray, n: int) -> None:
    for j in range(n):
        for k, row in enumerate((IPHI, ITHETA, IPSI)):
            a = blk[row * LANES + j]
            blk[(BK_TRIG + 2 * k) * LANES + j] = math.sin(a)
            blk[(BK_TRIG + 2 * k + 1) * LANES + j] = math.cos(a)


def _random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    states = np.stack([initial_state(rng.uniform(-3, 3, 3) + (0, 0, 4)) for _ in range(n)])
    states[:, 3:6] = rng.normal(0.0, 1.0, (n, 3))
    states[:, 6:9] = rng.normal(0.0, 0.2, (n, 3))
    states[:, 9:12] = rng.normal(0.0, 0.5, (n, 3))
    return states


@pytest.mark.parametrize(('start', 'goal', 'method'), [
    ((0.0, 0.0, 2.0), (10.0, 0.0, 2.0), Method.ROBUST),
    ((0.0, 0.5, 2.0), (10.0, -0.5, 2.5), Method.NEW),
    ((0.0, 0.0, 0.0), (3.0, 2.0, 2.0), Method.KHATIB),  # from the ground
])
def test_exact_physics_flies_the_reference_loop_bit_for_bit(start, goal, method) -> None:
    setup = FlightSetup(method=method, time_limit_s=20.0, record_every_s=0.1)
    want = fly_reference(start, goal, WORLD, setup)
    res, traj, _ = fly_lanes_of(setup, start_state(start, setup)[None, :],
                                validated_goal(goal, WORLD, setup)[None, :], world_of([WORLD]),
                                TRUTH, exact=True)
    got = flight_result(res[0], traj[0])
    assert got.outcome is want.outcome
    for name in ('time_to_goal_s', 'final_distance_m', 'path_length_m', 'min_clearance_m',
                 'sim_time_s', 'escape_plans', 'ground_impact_m_s'):
        assert getattr(got, name) == getattr(want, name), name
    assert np.array_equal(got.final_position, want.final_position)
    assert np.array_equal(got.trajectory, want.trajectory)


def test_a_crash_ends_the_flight_as_the_reference_loop_does() -> None:
    # Diving at 6 m/s from 1 m: no controller brakes that in time, the touchdown is a crash.
    setup = FlightSetup(time_limit_s=5.0, record_every_s=0.0)
    state0 = start_state((0.0, 0.0, 1.0), setup)
    state0[IVZ] = -6.0
    goal = np.array([1.0, 0.0, 2.0])
    empty = ObstacleSet.of([])
    vec = fly_kernel(state0, goal, int(setup.method), False, setup.apf.as_array(),
                     setup.controller.as_array(), setup.vehicle.as_array(), empty.rows,
                     empty.vertices, setup.rule.as_array(), setup.rates.physics_dt_s,
                     setup.rates.physics_per_control, setup.rates.control_per_plan,
                     setup.time_limit_s, RADIUS_M, 0, np.zeros((0, 7)), setup.ground_z_m)
    want = flight_result(vec, np.zeros((0, 7)))
    res, traj, _ = fly_lanes_of(setup, state0[None, :], goal[None, :], world_of([empty]),
                                TRUTH, exact=True)
    got = flight_result(res[0], traj[0])
    assert want.outcome is Outcome.CRASHED and got.outcome is Outcome.CRASHED
    assert got.ground_impact_m_s == want.ground_impact_m_s > 1.0
    assert got.sim_time_s == want.sim_time_s
    assert got.path_length_m == want.path_length_m


def test_lane_clearance_is_min_clearance_of_the_moved_set() -> None:
    rng = np.random.default_rng(SEED)
    world = world_of([WORLD, WORLD])
    now = world_now(world, 2)
    for _ in range(200):
        t = float(rng.uniform(0.0, 10.0))
        p = rng.uniform((-1.0, -3.0, -1.0), (11.0, 3.0, 5.0))
        rows, verts = WORLD.rows.copy(), WORLD.vertices.copy()
        moved_into(WORLD.rows, WORLD.vertices, t, rows, verts)
        assert lane_clearance(now, 1, t, p) == min_clearance(rows, verts, p)
    static = ObstacleSet.of([cylinder((0.0, 0.0), 0.5), box((3.0, 0.0, 1.0), (1, 1, 1))])
    now = world_now(world_of([static]), 1)
    p = np.array([1.5, 0.2, 1.0])
    assert lane_clearance(now, 0, 3.0, p) == min_clearance(static.rows, static.vertices, p)


def test_control_lanes_is_the_scalar_controller() -> None:
    rng = np.random.default_rng(SEED)
    n = 7
    states = _random_states(rng, n)
    setpoints = rng.normal(0.0, 1.5, (n, 3))
    ctrl = ControllerParams().as_array()
    veh = QuadrotorParams().as_array()
    blk = _block(states)
    _fill_trig(blk, n)
    for j in range(n):
        for i in range(3):
            blk[(BK_VSP + i) * LANES + j] = setpoints[j, i]
        blk[BK_YAW_REF * LANES + j] = states[j, IPSI] + 0.1
    dt = 0.004
    control_lanes(blk, n, ctrl, veh, dt, math.tan(ctrl[C_MAX_TILT]), math.cos(ctrl[C_MAX_TILT]))
    for j in range(n):
        rotor, ref = control(ctrl, veh, states[j], setpoints[j], 0.0, states[j, IPSI] + 0.1, dt)
        got = [blk[(BK_CMD + i) * LANES + j] for i in range(4)]
        assert got == list(np.clip(rotor, VEHICLE.min_rotor_speed_rad_s,
                                   VEHICLE.max_rotor_speed_rad_s))
        assert blk[BK_YAW_REF * LANES + j] == ref


def test_exact_integration_is_rk4_steps_ground_lane_by_lane() -> None:
    rng = np.random.default_rng(SEED)
    n = 6
    states = _random_states(rng, n)
    states[0, IZ] = 0.004  # touches the ground within the period, at 3 m/s
    states[0, IVZ] = -3.0
    veh = QuadrotorParams().as_array()
    commands = rng.uniform(500.0, 1000.0, (n, 4))
    blk = _block(states)
    for j in range(n):
        blk[BK_GROUND * LANES + j] = 0.0
        for i in range(4):
            blk[(BK_CMD + i) * LANES + j] = commands[j, i]
    setup = FlightSetup()
    loop = loop_of(setup, exact=True)
    integrate_lanes(loop, blk, n, np.arange(n), np.zeros(n, dtype=np.bool_))
    for j in range(n):
        want, impact = rk4_steps_ground(states[j], commands[j], veh, loop.dt_s,
                                        loop.physics_per_control, 0.0)
        assert [blk[i * LANES + j] for i in range(STATE_SIZE)] == list(want)
        got = blk[BK_IMPACT * LANES + j]
        assert (math.isnan(got) and math.isnan(impact)) or got == impact
    assert not math.isnan(blk[BK_IMPACT * LANES + 0])  # lane 0 crashed


def test_a_groups_crashed_vehicle_gets_idle_rotors_and_a_faulted_one_rests() -> None:
    rng = np.random.default_rng(SEED)
    states = _random_states(rng, 3)
    blk = _block(states)
    _fill_trig(blk, 3)  # rk4_lanes starts from the attitude's sines and cosines
    for j in range(3):
        blk[BK_GROUND * LANES + j] = 0.0
        for i in range(4):
            blk[(BK_CMD + i) * LANES + j] = 900.0
    group = loop_of(FlightSetup(), group=True)
    crashed = np.array([False, True, False])
    integrate_lanes(group, blk, 3, np.arange(3), crashed)
    assert [blk[(BK_CMD + i) * LANES + 1] for i in range(4)] == [0.0] * 4
    assert blk[BK_CMD * LANES + 0] == 900.0
    blk[IZ * LANES + 2] = math.nan  # lane 2 left the physical states
    blk[BK_IMPACT * LANES + 0] = math.nan
    blk[BK_IMPACT * LANES + 2] = math.nan
    impact = np.full(3, math.nan)
    fault = np.full(3, FAULT_NONE)
    t_crash = np.zeros(3)
    prev = states[:, :3].copy()
    crash_check(group, blk, 3, np.arange(3), crashed, impact, fault, t_crash, prev, 1.5,
                np.empty(STATE_SIZE))
    assert list(crashed) == [False, True, True] and fault[2] != FAULT_NONE
    assert t_crash[2] == 1.5 and t_crash[0] == 0.0
    assert [blk[i * LANES + 2] for i in range(3)] == [prev[2, 0], prev[2, 1], 0.0]


def test_min_separation_is_the_closest_pair() -> None:
    rng = np.random.default_rng(SEED)
    states = _random_states(rng, 5)
    blk = _block(states)
    want = min(np.linalg.norm(states[a, :3] - states[b, :3])
               for a in range(5) for b in range(a + 1, 5))
    assert min_separation(blk, 5, math.inf) == pytest.approx(want, rel=1e-15)
    assert min_separation(blk, 5, 0.1) == 0.1
    assert math.isinf(min_separation(blk, 1, math.inf))


def test_others_as_neighbours_leaves_out_the_lane_itself() -> None:
    rng = np.random.default_rng(SEED)
    states = _random_states(rng, 4)
    blk = _block(states)
    nbrs = others_as_neighbours(blk, 4, 2, RADIUS_M, blk, np.empty((3, NB_COLS)))
    assert nbrs.shape == (3, NB_COLS)
    assert np.array_equal(nbrs[:, NB_X:NB_X + 3], states[[0, 1, 3], :3])
    assert np.all(nbrs[:, NB_RADIUS] == RADIUS_M)


def _two_lanes_facing(gap_m: float):
    states = np.stack([initial_state((0.0, 0.0, 5.0)), initial_state((gap_m, 0.0, 5.0))])
    return _block(states), states


@pytest.mark.parametrize('group', [True, False])
def test_in_a_group_the_lidar_sees_the_other_vehicle(group: bool) -> None:
    setup = FlightSetup()
    perception = Perception('lidar')
    sensing = sensing_of(perception, setup)
    empty = ObstacleSet.of([])
    world = world_of([empty, empty])
    now = world_now(world, 2)
    maps = new_maps(sensing, 2)
    blk, states = _two_lanes_facing(4.0)
    loop = loop_of(setup, group=group)
    scan_lane(loop, sensing, maps, now, blk, 2, 0, 0, 0.0, -100.0)
    cells = int(maps.meta[0, MT_HARD])
    if not group:
        assert cells == 0
        return
    assert cells > 0
    near = np.linalg.norm(maps.pts[0, :int(maps.meta[0, 0])] - states[1, :3], axis=1)
    assert near.size and near.max() < RADIUS_M + 2 * perception.map.voxel_m


def test_a_lidar_batch_is_its_flights_flown_one_by_one() -> None:
    scene = builtin_scenario('table_viii')
    setup = FlightSetup(method=Method.ROBUST, time_limit_s=8.0, record_every_s=0.0)
    tests = scene.tests[:2]
    batch = fly_batch_lidar(np.array([t.start for t in tests]), np.array([t.goal for t in tests]),
                            [scene.obstacles] * 2, setup)
    for t, got in zip(tests, batch, strict=True):
        one = fly_lidar(t.start, t.goal, scene.obstacles, setup)
        assert got.outcome is one.outcome and got.path_length_m == one.path_length_m
        assert np.array_equal(got.final_position, one.final_position)


def test_several_vehicles_fly_on_their_own_lidars() -> None:
    scene = builtin_scenario('swap_2')
    tasks = scene.tests[0].tasks
    setup = FlightSetup(method=Method.ROBUST, model=Model.SIX_DOF,
                        time_limit_s=scene.time_limit_s, record_every_s=0.0,
                        ground_z_m=scene.ground_z_m)
    truth = fly_swarm([t.start for t in tasks], [t.goal for t in tasks], scene.obstacles, setup)
    lidar = fly_swarm([t.start for t in tasks], [t.goal for t in tasks], scene.obstacles, setup,
                      Perception('lidar'))
    assert lidar.outcome is Outcome.REACHED, [v.outcome for v in lidar.vehicles]
    assert lidar.min_separation_m > 2.0 * RADIUS_M and not lidar.agent_collided
    assert lidar.vehicles[0].path_length_m != truth.vehicles[0].path_length_m


def test_a_group_of_one_is_the_single_flight_bit_for_bit() -> None:
    setup = FlightSetup(method=Method.ROBUST, time_limit_s=30.0, record_every_s=0.0)
    start, goal = (0.0, 0.0, 2.0), (10.0, 0.0, 2.0)
    one = fly(start, goal, WORLD, setup)
    (v,) = fly_swarm([start], [goal], WORLD, setup).vehicles
    assert one.outcome is Outcome.REACHED
    assert (v.outcome, v.time_to_goal_s, v.path_length_m, v.min_clearance_m) == \
        (one.outcome, one.time_to_goal_s, one.path_length_m, one.min_clearance_m)
    assert np.array_equal(v.final_position, one.final_position)


def test_the_bundles_are_what_the_kernels_read() -> None:
    loop = loop_of(FlightSetup(model=Model.POINT), record_every=5, group=True)
    assert isinstance(loop, Loop) and loop.point_model and loop.group and not loop.exact
    assert loop.record_every == 5 and loop.radius_m == RADIUS_M
    assert isinstance(TRUTH, Sensing) and not TRUTH.lidar
    assert isinstance(world_of([WORLD]), World)
    with pytest.raises(ValueError, match='time_limit_s'):
        loop_of(FlightSetup(time_limit_s=math.inf))

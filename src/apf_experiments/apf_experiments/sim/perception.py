"""In-process flights on what the LiDAR sees: the runner's closed loop with the sensor and the
local map in it (numba, no ROS).

Perception ``truth`` is :mod:`apf_experiments.sim.runner` as it is: the planner is handed every
obstacle as an exact shape from the first instant. Perception ``lidar`` flies the same loop
(:func:`fly_lidar_kernel` is :func:`apf_experiments.sim.runner.fly_kernel` tick for tick) but
the planner never sees the shapes: every ``1 / rate_hz`` of simulated time (10 Hz, the scan
period of the default Ouster OS0-32) the simulated sensor (:mod:`quad_sim.core.lidar`) casts
its beams from the vehicle's position and attitude at that instant against the obstacles where
they are then and the ground; its cloud, placed in ``odom`` with that pose, is integrated into
the local map and the clusters' velocities are tracked (:mod:`apf_planner.core.local_map`,
``map_integrate`` then ``map_track``, the same kernels as the planner node's; the beam image
comes straight from the sensor's organized range image rather than from binning the points,
which gives the same image, as test_perception checks), and at each planner tick the
method's command comes from the map's field set (one nearest point per cluster) and, for
``robust``, its hard set (escape grid and safety filter), and keeps within the sensor fan's
slope (:func:`apf_planner.core.local_map.fov_filter`). Clearance and collisions are measured
against the true shapes, as in ``truth``.

Each flight is a single-lane kernel; :func:`fly_batch_lidar` spreads them over the cores.
Noise: scan ``k`` of a flight draws its range noise from (seed, k), so a flight repeats exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numba
import numpy as np

from apf_experiments.sim.runner import (
    RES_SIZE,
    TRAJ_COLS,
    TRAJ_T,
    TRAJ_VX,
    TRAJ_X,
    FlightResult,
    FlightSetup,
    any_moving,
    block_result,
    flight_result,
    kernel_inputs,
    record_every_ticks,
    start_state,
    validated_goal,
)
from apf_msgs_py.core.lidar_spec import L_CHANNELS, L_COLUMNS, LidarSpec
from apf_msgs_py.core.obstacles import (
    OBSTACLE_COLS,
    ObstacleSet,
    min_clearance,
    moved_into,
)
from apf_msgs_py.core.progress import M_SIZE, REACHED, TRACKING, progress_reset, progress_update
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IVX, IVZ, IX, IZ
from apf_planner.core.fields import ROBUST, Method, command
from apf_planner.core.local_map import (
    MP_VOXEL,
    MT_HARD,
    MT_SIZE,
    MapParams,
    fov_filter,
    image_of_ranges,
    map_field_rows,
    map_integrate,
    map_track,
    table_size,
    track_state,
)
from apf_planner.core.params import P_RO
from apf_planner.core.robust import (
    MAX_PATH,
    PATH_COLS,
    R_SIZE,
    ground_filter,
    robust_command_sets,
    robust_reset,
)
from quad_controller.core.controller import control
from quad_sim.core.dynamics import FAULT_NONE, rk4_steps_ground, rotation_matrix, state_fault
from quad_sim.core.lidar import ranges_to_points, scan_ranges

PERCEPTIONS = ('truth', 'lidar')


@dataclass(frozen=True)
class Perception:
    """What the planner flies on in process: ``truth`` (the shapes) or ``lidar`` (the default
    sensor and map unless given)."""

    mode: str = 'truth'
    sensor: LidarSpec = field(default_factory=LidarSpec)
    map: MapParams = field(default_factory=MapParams)

    def __post_init__(self) -> None:
        if self.mode not in PERCEPTIONS:
            raise ValueError(f'perception must be one of {", ".join(PERCEPTIONS)}, got '
                             f'{self.mode!r}')


def scan_every(sensor: LidarSpec, setup: FlightSetup) -> int:
    """Controller ticks between two scans; ValueError unless the scan period is a whole number
    of controller periods (as the simulator node requires of its timers)."""
    ticks = setup.rates.control_rate_hz / sensor.rate_hz
    if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
        raise ValueError(f'lidar.rate_hz {sensor.rate_hz:g} must divide the controller rate '
                         f'{setup.rates.control_rate_hz:g} Hz')
    return int(round(ticks))


@numba.njit(cache=True)
def fly_lidar_kernel(state0, goal, method, point_model, apf_prm, ctrl_prm, veh_prm, rows,
                     vertices, rule, dt_s, physics_per_control, control_per_plan, time_limit_s,
                     radius_m, record_every, traj, ground_z, spec, mp, capacity,
                     scan_ticks):  # type: ignore[no-untyped-def]
    """One closed-loop flight on the LiDAR and the local map; returns the result vector
    (RES_SIZE,) of :mod:`apf_experiments.sim.runner` and fills ``traj``. The loop of
    :func:`apf_experiments.sim.runner.fly_kernel` with a scan every ``scan_ticks`` controller
    ticks (integrated before the planner tick at that instant)."""
    state = state0.copy()
    robust = method == ROBUST
    rstate = np.empty(R_SIZE)
    rpath = np.empty((MAX_PATH if robust else 1, PATH_COLS))
    robust_reset(rstate, 0.0, goal, state0[IX:IZ + 1])
    moving = any_moving(rows)
    rows_t = rows.copy()
    vertices_t = vertices.copy()
    # The local map.
    keys = np.zeros(capacity, dtype=np.int64)
    pts = np.zeros((capacity, 3))
    score = np.zeros(capacity)
    t_hit = np.zeros(capacity)
    table = np.full(table_size(capacity), -1, dtype=np.int64)
    meta = np.zeros(MT_SIZE, dtype=np.int64)
    hard = np.zeros((capacity, OBSTACLE_COLS))
    hard_label = np.zeros(capacity, dtype=np.int64)
    field_rows = np.zeros((capacity, OBSTACLE_COLS))
    no_vertices = np.zeros((0, 2))
    nch = int(spec[L_CHANNELS])
    ncol = int(spec[L_COLUMNS])
    tk, tk_image, tk_rows, tk_vel, tk_norm = track_state(nch, ncol, capacity)
    ranges = np.empty((nch, ncol))
    body = np.empty((nch * ncol, 3))
    world = np.empty((nch * ncol, 3))
    scans = 0
    mstate = np.empty(M_SIZE)
    progress_reset(mstate, 0.0)
    control_dt = dt_s * physics_per_control
    plan_dt = control_dt * control_per_plan
    n_ticks = int(math.floor(time_limit_s / control_dt + 0.5))
    v_sp = np.zeros(3)
    yaw_ref = state[IPSI]
    path = 0.0
    min_clear = np.inf
    collided = False
    flight = TRACKING
    records = 0
    t = 0.0
    impact = math.nan
    fault = FAULT_NONE
    prev = state[IX:IZ + 1].copy()
    reach = apf_prm[P_RO]
    voxel = mp[MP_VOXEL]
    for tick in range(n_ticks + 1):
        t = tick * control_dt
        p = state[IX:IZ + 1]
        if moving:
            moved_into(rows, vertices, t, rows_t, vertices_t)
        clear = min_clearance(rows_t, vertices_t, p)
        if clear < min_clear:
            min_clear = clear
        if clear < radius_m:
            collided = True
        if record_every > 0 and tick % record_every == 0 and records < traj.shape[0]:
            traj[records, TRAJ_T] = t
            traj[records, TRAJ_X:TRAJ_X + 3] = p
            traj[records, TRAJ_VX:TRAJ_VX + 3] = state[IVX:IVZ + 1]
            records += 1
        if tick % scan_ticks == 0:
            if point_model:
                rot = np.eye(3)
            else:
                rot = rotation_matrix(state[IPHI], state[ITHETA], state[IPSI])
            scan_ranges(spec, rows_t, vertices_t, ground_z, p, rot, scans, ranges)
            n = ranges_to_points(spec, ranges, body)
            for i in range(n):
                for a in range(3):
                    world[i, a] = (rot[a, 0] * body[i, 0] + rot[a, 1] * body[i, 1]
                                   + rot[a, 2] * body[i, 2] + p[a])
            image = image_of_ranges(mp, spec, ranges)
            origin = p.copy()
            map_integrate(mp, spec, keys, pts, score, t_hit, table, meta, hard, hard_label,
                          image, world[:n], origin, rot, t, ground_z)
            map_track(mp, spec, meta, hard, hard_label, image, origin, rot, t, ground_z, tk,
                      tk_image, tk_rows, tk_vel, tk_norm)
            scans += 1
        if tick % control_per_plan == 0:
            dist = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2
                             + (p[2] - goal[2]) ** 2)
            speed = math.sqrt(state[IVX] ** 2 + state[IVX + 1] ** 2 + state[IVZ] ** 2)
            flight = progress_update(mstate, rule, t, dist, speed)
            if flight == REACHED or tick == n_ticks:
                break
            nf = map_field_rows(hard, hard_label, meta, p, reach, voxel, field_rows)
            if robust:
                v_sp = robust_command_sets(apf_prm, rstate, rpath, t, p, goal, field_rows[:nf],
                                           no_vertices, hard[:meta[MT_HARD]], no_vertices)
            else:
                v_sp = command(method, apf_prm, p, goal, field_rows[:nf], no_vertices)
            fov_filter(mp, spec, v_sp)
            ground_filter(apf_prm, ground_z, p, v_sp)
            if point_model:
                state[IX:IZ + 1] = p + v_sp * plan_dt
                state[IVX:IVZ + 1] = v_sp
        if not point_model:
            rotor, yaw_ref = control(ctrl_prm, veh_prm, state, v_sp, 0.0, yaw_ref, control_dt)
            state, impact = rk4_steps_ground(state, rotor, veh_prm, dt_s, physics_per_control,
                                             ground_z)
            if math.isnan(impact):
                fault = state_fault(state)
        cur = state[IX:IZ + 1]
        path += math.sqrt((cur[0] - prev[0]) ** 2 + (cur[1] - prev[1]) ** 2
                          + (cur[2] - prev[2]) ** 2)
        prev[:] = cur
        if not math.isnan(impact) or fault != FAULT_NONE:
            t = (tick + 1) * control_dt
            break
    out = np.empty(RES_SIZE)
    block_result(out, state, goal, flight, collided, mstate, path, min_clear, records, t,
                  rstate, robust, impact, fault)
    return out


@numba.njit(cache=True, parallel=True)
def _fly_many_lidar(states0, goals, methods, point_model, apf_prm, ctrl_prm, veh_prm, rows,
                    row_offsets, vertices, vertex_offsets, rule, dt_s, physics_per_control,
                    control_per_plan, time_limits, radius_m, grounds, spec, mp, capacity,
                    scan_ticks):  # type: ignore[no-untyped-def]
    n = states0.shape[0]
    out = np.empty((n, RES_SIZE))
    for b in numba.prange(n):
        traj = np.empty((0, TRAJ_COLS))
        r0 = row_offsets[b]
        r1 = row_offsets[b + 1]
        v0 = vertex_offsets[b]
        v1 = vertex_offsets[b + 1]
        out[b] = fly_lidar_kernel(states0[b], goals[b], methods[b], point_model, apf_prm,
                                  ctrl_prm, veh_prm, rows[r0:r1].copy(),
                                  vertices[v0:v1].copy(), rule, dt_s, physics_per_control,
                                  control_per_plan, time_limits[b], radius_m, 0, traj,
                                  grounds[b], spec, mp, capacity, scan_ticks)
    return out


def fly_lidar(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
              obstacles: ObstacleSet, setup: FlightSetup | None = None,
              perception: Perception | None = None) -> FlightResult:
    """:func:`apf_experiments.sim.runner.fly` on the LiDAR and the local map (trajectory
    recorded as ``setup`` says)."""
    setup = setup or FlightSetup()
    perception = perception or Perception('lidar')
    state0 = start_state(start, setup)
    goal3 = validated_goal(goal, obstacles, setup)
    every = record_every_ticks(setup)
    n = int(setup.time_limit_s * setup.rates.control_rate_hz) // every + 2 if every else 0
    traj = np.zeros((n, TRAJ_COLS))
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    vec = fly_lidar_kernel(state0, goal3, method, point, apf, ctrl, veh,
                           np.ascontiguousarray(obstacles.rows),
                           np.ascontiguousarray(obstacles.vertices), setup.rule.as_array(),
                           setup.rates.physics_dt_s, setup.rates.physics_per_control,
                           setup.rates.control_per_plan, setup.time_limit_s,
                           setup.vehicle.vehicle_radius_m, every, traj, setup.ground_z_m,
                           perception.sensor.as_array(), perception.map.as_array(),
                           perception.map.capacity, scan_every(perception.sensor, setup))
    return flight_result(vec, traj)


def fly_batch_lidar(starts: np.ndarray, goals: np.ndarray,
                    obstacle_sets: Sequence[ObstacleSet], setup: FlightSetup | None = None,
                    methods: Sequence[Method] | None = None,
                    time_limits_s: Sequence[float] | None = None,
                    grounds_z_m: Sequence[float] | None = None,
                    perception: Perception | None = None) -> list[FlightResult]:
    """:func:`apf_experiments.sim.runner.fly_batch` on the LiDAR and the local map (same
    arguments; no trajectories)."""
    from dataclasses import replace

    from apf_experiments.sim.runner import pack_obstacle_sets

    setup = setup or FlightSetup()
    perception = perception or Perception('lidar')
    starts = np.asarray(starts, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    b = len(obstacle_sets)
    if starts.shape != (b, 3) or goals.shape != (b, 3):
        raise ValueError(f'starts and goals must have shape ({b}, 3), got {starts.shape} and '
                         f'{goals.shape}')
    grounds = np.full(b, float(setup.ground_z_m)) if grounds_z_m is None else \
        np.asarray(grounds_z_m, dtype=np.float64)
    if grounds.shape != (b,) or not np.all(np.isfinite(grounds)):
        raise ValueError(f'grounds_z_m must be {b} finite heights, got {grounds_z_m!r}')
    states0 = np.stack([start_state(s, replace(setup, ground_z_m=float(z)))
                        for s, z in zip(starts, grounds, strict=True)]) if b else \
        np.zeros((0, 16))
    for g, obs, z in zip(goals, obstacle_sets, grounds, strict=True):
        validated_goal(g, obs, setup, float(z))
    method, point, apf, ctrl, veh = kernel_inputs(setup)
    meth = np.full(b, method, dtype=np.int64) if methods is None else \
        np.array([int(m) for m in methods], dtype=np.int64)
    limits = np.full(b, setup.time_limit_s) if time_limits_s is None else \
        np.asarray(time_limits_s, dtype=np.float64)
    rows, row_offsets, vertices, vertex_offsets = pack_obstacle_sets(obstacle_sets)
    with numba.parallel_chunksize(1):
        out = _fly_many_lidar(states0, goals, meth, point, apf, ctrl, veh, rows, row_offsets,
                              vertices, vertex_offsets, setup.rule.as_array(),
                              setup.rates.physics_dt_s, setup.rates.physics_per_control,
                              setup.rates.control_per_plan, limits,
                              setup.vehicle.vehicle_radius_m, grounds,
                              perception.sensor.as_array(), perception.map.as_array(),
                              perception.map.capacity, scan_every(perception.sensor, setup))
    empty = np.zeros((0, TRAJ_COLS))
    return [flight_result(v, empty) for v in out]

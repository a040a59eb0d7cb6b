"""In-process flights: planner core -> controller core -> simulator core, no ROS.

The loop (:mod:`apf_experiments.sim.loop`) runs at the graph's default rates (each a parameter
of :class:`LoopRates`): physics at 1 kHz, the controller once per odometry period (250 Hz), the
planner at 50 Hz, exactly as the three nodes do in lockstep mode, so the graph and this runner
agree on outcomes. A kinematic point model (``p' = v_cmd``, integrated at the planner rate)
stands beside the 6-DOF model for comparison.

How a flight ends (:class:`Outcome`, the rule of :mod:`apf_msgs_py.core.progress`):

- ``REACHED``: within 0.1 m of the goal at under 0.1 m/s, held 1 s, within the time limit, and
  no collision on the way.
- ``COLLIDED``: the vehicle's centre came closer to an obstacle surface than the vehicle radius.
  The flight is not stopped there (the paper's obstacles are points with no body).
- ``STUCK``: not reached at the time limit and no progress over the last stuck window.
- ``TIMEOUT``: not reached at the time limit, still making progress.
- ``CRASHED``: a touchdown faster than ``quad_sim.core.params.CRASH_SPEED_M_S`` or a state no
  quadrotor can be in (:func:`quad_sim.core.dynamics.state_fault`); it ends the flight and
  outranks the other outcomes.

The ground (``FlightSetup.ground_z_m``) is the simulator's contact plane and, for the planner, a
half-space every method's command keeps its braking distance from
(:func:`apf_planner.core.robust.ground_filter`). A start on the ground starts landed, rotors
idle; a start below it, or a goal below the ground plus ``robust_safety_radius_m``, is refused.
Obstacles that carry a velocity move at it. The ``robust`` method keeps its state across the
planner ticks of a flight and gets each obstacle's true velocity.

:func:`fly` is a block of one lane; :func:`fly_batch` spreads blocks of ``LANES`` flights over
all cores, and a flight's result does not depend on the flights beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum
import math

import numba
import numpy as np

from apf_experiments.sim.bundles import Lanes, Loop, Output, Sensing, World
from apf_experiments.sim.loop import fly_blocks, fly_lanes
from apf_experiments.sim.results import (
    RES_SIZE,
    SW_SIZE,
    TRAJ_COLS,
    FlightResult,
    flight_result,
)
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import OBSTACLE_COLS, ObstacleSet
from apf_msgs_py.core.progress import ProgressRule
from apf_msgs_py.core.rates import LoopRates
from apf_msgs_py.core.vehicle import IZ, STATE_SIZE, QuadrotorParams
from apf_planner.core.fields import Method, validate_goal
from apf_planner.core.local_map import MapParams
from apf_planner.core.params import ApfParams
from quad_controller.core.params import ControllerParams
from quad_sim.core.dynamics import LANES, initial_state
from quad_sim.core.scenario import DEFAULT_GROUND_Z_M


class Model(Enum):
    """Vehicle model of an in-process flight."""

    SIX_DOF = '6dof'
    POINT = 'point'


@dataclass(frozen=True)
class FlightSetup:
    """Everything that defines one flight besides start, goal and obstacles."""

    method: Method = Method.NEW
    model: Model = Model.SIX_DOF
    apf: ApfParams = ApfParams()
    controller: ControllerParams = ControllerParams()
    vehicle: QuadrotorParams = QuadrotorParams()
    rates: LoopRates = LoopRates()
    rule: ProgressRule = ProgressRule()
    time_limit_s: float = 60.0
    record_every_s: float = 0.02
    """Trajectory sampling period, s (0: no trajectory)."""
    ground_z_m: float = DEFAULT_GROUND_Z_M
    """Height of the ground plane, m (the scenario's ``ground_z_m``)."""


TRUTH = Sensing(False, LidarSpec().as_array(), MapParams().as_array(), 1, 1)
"""The planner flies on the true shapes."""


def loop_of(setup: FlightSetup, record_every: int = 0, group: bool = False,
            exact: bool = False) -> Loop:
    """The :class:`~apf_experiments.sim.loop.Loop` bundle of ``setup``; ValueError for a time
    limit that is not finite and positive."""
    if not (math.isfinite(setup.time_limit_s) and setup.time_limit_s > 0.0):
        raise ValueError(f'time_limit_s must be finite and > 0, got {setup.time_limit_s!r}')
    return Loop(setup.apf.as_array(), setup.controller.as_array(), setup.vehicle.as_array(),
                setup.rule.as_array(), float(setup.rates.physics_dt_s),
                int(setup.rates.physics_per_control), int(setup.rates.control_per_plan),
                float(setup.vehicle.vehicle_radius_m), int(record_every),
                setup.model is Model.POINT, group, exact)


def lanes_of(states0: np.ndarray, goals: np.ndarray, methods: np.ndarray,
             time_limits: np.ndarray, grounds: np.ndarray) -> Lanes:
    """The :class:`~apf_experiments.sim.loop.Lanes` bundle, in the kernels' dtypes."""
    return Lanes(np.ascontiguousarray(states0, dtype=np.float64).reshape(-1, STATE_SIZE),
                 np.ascontiguousarray(goals, dtype=np.float64).reshape(-1, 3),
                 np.ascontiguousarray(methods, dtype=np.int64),
                 np.ascontiguousarray(time_limits, dtype=np.float64),
                 np.ascontiguousarray(grounds, dtype=np.float64))


def pack_obstacle_sets(sets: Sequence[ObstacleSet]) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """Concatenate obstacle sets: ``(rows, row_offsets, vertices, vertex_offsets)``; set k is
    ``rows[row_offsets[k]:row_offsets[k + 1]]`` with its prisms' vertex slices relative to
    ``vertices[vertex_offsets[k]:vertex_offsets[k + 1]]`` (the offsets have ``len(sets) + 1``
    entries)."""
    rows = [s.rows for s in sets]
    verts = [s.vertices for s in sets]
    row_offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    vertex_offsets = np.concatenate([[0], np.cumsum([len(v) for v in verts])]).astype(np.int64)
    return (np.ascontiguousarray(np.concatenate(rows)) if rows else
            np.zeros((0, OBSTACLE_COLS)),
            row_offsets,
            np.ascontiguousarray(np.concatenate(verts)) if verts else np.zeros((0, 2)),
            vertex_offsets)


def world_of(sets: Sequence[ObstacleSet]) -> World:
    """The :class:`~apf_experiments.sim.loop.World` of one obstacle set per lane."""
    rows, row_offsets, vertices, vertex_offsets = pack_obstacle_sets(sets)
    return World(rows, vertices, row_offsets[:-1].copy(), row_offsets[1:].copy(),
                 vertex_offsets[:-1].copy(), vertex_offsets[1:].copy())


def shared_world(obstacles: ObstacleSet, lanes: int) -> World:
    """The :class:`~apf_experiments.sim.loop.World` of ``lanes`` lanes that share one set."""
    return World(np.ascontiguousarray(obstacles.rows), np.ascontiguousarray(obstacles.vertices),
                 np.zeros(lanes, dtype=np.int64), np.full(lanes, len(obstacles), dtype=np.int64),
                 np.zeros(lanes, dtype=np.int64),
                 np.full(lanes, len(obstacles.vertices), dtype=np.int64))


def start_state(start: Sequence[float] | np.ndarray, setup: FlightSetup) -> np.ndarray:
    """The initial state at ``start``: landed (rotors idle) on the ground, hovering above it;
    ValueError for a start below the ground."""
    state = initial_state(start, 0.0, setup.vehicle)
    ground = setup.ground_z_m
    if not state[IZ] >= ground:
        raise ValueError(f'start z {state[IZ]:g} m lies below the ground at ground_z_m='
                         f'{ground:g} m')
    return initial_state(start, 0.0, setup.vehicle, landed=True) if state[IZ] == ground \
        else state


def validated_goal(goal: Sequence[float] | np.ndarray, obstacles: ObstacleSet,
                   setup: FlightSetup, ground_z_m: float | None = None) -> np.ndarray:
    """``validate_goal`` with the ground (``setup``'s unless given) and the safety radius."""
    return validate_goal(goal, obstacles, setup.ground_z_m if ground_z_m is None else ground_z_m,
                         setup.apf.robust_safety_radius_m)


def record_every_ticks(setup: FlightSetup) -> int:
    """The trajectory's sampling period in controller ticks (0: no trajectory)."""
    if setup.record_every_s <= 0.0:
        return 0
    return max(1, round(setup.record_every_s * setup.rates.control_rate_hz))


def trajectory_buffer(setup: FlightSetup, lanes: int = 1) -> tuple[int, np.ndarray]:
    """The sampling period (controller ticks) and an empty trajectory buffer
    (lanes, K, TRAJ_COLS) for a flight of ``setup``."""
    every = record_every_ticks(setup)
    k = int(setup.time_limit_s * setup.rates.control_rate_hz) // every + 2 if every else 0
    return every, np.zeros((lanes, k, TRAJ_COLS))


def fly_lanes_of(setup: FlightSetup, states0: np.ndarray, goals: np.ndarray,
                 world: World, sensing: Sensing, group: bool = False,
                 exact: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One block of lanes of ``setup`` (its method and time limit for all, trajectories as it
    says): ``(res (B, RES_SIZE), traj (B, K, TRAJ_COLS), swarm (SW_SIZE,))``."""
    b = len(states0)
    every, traj = trajectory_buffer(setup, b)
    loop = loop_of(setup, every, group, exact)
    out = Output(np.empty((b, RES_SIZE)), traj, np.empty(SW_SIZE))
    fly_lanes(loop, lanes_of(states0, goals, np.full(b, int(setup.method)),
                             np.full(b, setup.time_limit_s), np.full(b, setup.ground_z_m)),
              world, sensing, out)
    return out.res, out.traj, out.swarm


def fly(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
        obstacles: ObstacleSet, setup: FlightSetup | None = None) -> FlightResult:
    """Fly from ``start`` (3,) to ``goal`` (3,) (ENU m) among ``obstacles``.

    Raises:
        ValueError: a non-finite start or goal, or a goal inside an obstacle.
    """
    setup = setup or FlightSetup()
    state0 = start_state(start, setup)
    goal3 = validated_goal(goal, obstacles, setup)
    res, traj, _ = fly_lanes_of(setup, state0[None, :], goal3[None, :], world_of([obstacles]),
                                TRUTH)
    return flight_result(res[0], traj[0])


def batch_lanes(starts: np.ndarray, goals: np.ndarray, obstacle_sets: Sequence[ObstacleSet],
                setup: FlightSetup, methods: Sequence[Method] | None,
                time_limits_s: Sequence[float] | None,
                grounds_z_m: Sequence[float] | None) -> Lanes:
    """The validated :class:`~apf_experiments.sim.loop.Lanes` of a batch (the arguments of
    :func:`fly_batch`); ValueError naming what is wrong."""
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
        np.zeros((0, STATE_SIZE))
    for g, obs, z in zip(goals, obstacle_sets, grounds, strict=True):
        validated_goal(g, obs, setup, float(z))
    meth = np.full(b, int(setup.method), dtype=np.int64) if methods is None else \
        np.array([int(m) for m in methods], dtype=np.int64)
    limits = np.full(b, setup.time_limit_s) if time_limits_s is None else \
        np.asarray(time_limits_s, dtype=np.float64)
    return lanes_of(states0, goals, meth, limits, grounds)


def fly_batch_on(starts: np.ndarray, goals: np.ndarray, obstacle_sets: Sequence[ObstacleSet],
                 setup: FlightSetup | None, methods: Sequence[Method] | None,
                 time_limits_s: Sequence[float] | None, grounds_z_m: Sequence[float] | None,
                 sensing: Sensing, block: int, exact: bool) -> list[FlightResult]:
    """:func:`fly_batch` on ``sensing``, in blocks of ``block`` lanes."""
    setup = setup or FlightSetup()
    lanes = batch_lanes(starts, goals, obstacle_sets, setup, methods, time_limits_s,
                        grounds_z_m)
    loop = loop_of(setup, 0, False, exact)
    res = np.empty((len(obstacle_sets), RES_SIZE))
    # Blocks take unequal times (a block lasts as long as its longest flight): the cores take
    # them one at a time rather than in two fixed halves.
    with numba.parallel_chunksize(1):
        fly_blocks(loop, lanes, world_of(obstacle_sets), sensing, res, block)
    empty = np.zeros((0, TRAJ_COLS))
    return [flight_result(v, empty) for v in res]


def fly_batch(starts: np.ndarray, goals: np.ndarray, obstacle_sets: Sequence[ObstacleSet],
              setup: FlightSetup | None = None,
              methods: Sequence[Method] | None = None,
              time_limits_s: Sequence[float] | None = None,
              grounds_z_m: Sequence[float] | None = None) -> list[FlightResult]:
    """Many flights at once on all cores (no trajectories recorded).

    Args:
        starts, goals: (B, 3) ENU m.
        obstacle_sets: B obstacle sets.
        setup: shared gains and rates (its method and time limit are the defaults).
        methods: per-flight method (default: ``setup.method`` for all).
        time_limits_s: per-flight time limit, s (default: ``setup.time_limit_s``).
        grounds_z_m: per-flight ground height, m (default: ``setup.ground_z_m``).
    """
    return fly_batch_on(starts, goals, obstacle_sets, setup, methods, time_limits_s,
                        grounds_z_m, TRUTH, LANES, False)

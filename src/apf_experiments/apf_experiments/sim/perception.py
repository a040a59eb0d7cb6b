"""In-process flights on what the LiDAR sees (numba, no ROS).

Perception ``truth`` is :mod:`apf_experiments.sim.runner` as it is: the planner is handed every
obstacle as an exact shape from the first instant. Perception ``lidar`` flies the same loop
(:mod:`apf_experiments.sim.loop` with ``Sensing.lidar``), but the planner never sees the
shapes: every ``1 / rate_hz`` of simulated time the simulated sensor
(:mod:`quad_sim.core.lidar`) casts its beams from the vehicle's pose against the obstacles where
they are then and the ground; its cloud is integrated into the lane's local map and the
clusters' velocities tracked (:mod:`apf_planner.core.local_map`, the planner node's kernels),
and at each planner tick the method's command comes from the map's field set (one nearest
point per cluster) and, for ``robust``, its hard set, within the sensor fan's slope
(:func:`apf_planner.core.local_map.fov_filter`). Clearance and collisions are measured against
the true shapes. A single LiDAR flight integrates its physics with ``rk4_lanes_exact``.

Noise: scan ``k`` of a flight draws its range noise from (seed, k), so a flight repeats exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from apf_experiments.sim.bundles import Sensing
from apf_experiments.sim.results import FlightResult, flight_result
from apf_experiments.sim.runner import (
    FlightSetup,
    fly_batch_on,
    fly_lanes_of,
    start_state,
    validated_goal,
    world_of,
)
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_planner.core.fields import Method
from apf_planner.core.local_map import MapParams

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

    @property
    def lidar(self) -> bool:
        """The planner flies on the LiDAR and the map."""
        return self.mode == 'lidar'


def scan_every(sensor: LidarSpec, setup: FlightSetup) -> int:
    """Controller ticks between two scans; ValueError unless the scan period is a whole number
    of controller periods (as the simulator node requires of its timers)."""
    ticks = setup.rates.control_rate_hz / sensor.rate_hz
    if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
        raise ValueError(f'lidar.rate_hz {sensor.rate_hz:g} must divide the controller rate '
                         f'{setup.rates.control_rate_hz:g} Hz')
    return int(round(ticks))


def sensing_of(perception: Perception, setup: FlightSetup) -> Sensing:
    """The :class:`~apf_experiments.sim.loop.Sensing` bundle of ``perception``."""
    return Sensing(perception.lidar, perception.sensor.as_array(), perception.map.as_array(),
                   int(perception.map.capacity), scan_every(perception.sensor, setup))


def fly_lidar(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
              obstacles: ObstacleSet, setup: FlightSetup | None = None,
              perception: Perception | None = None) -> FlightResult:
    """:func:`apf_experiments.sim.runner.fly` on the LiDAR and the local map (trajectory
    recorded as ``setup`` says)."""
    setup = setup or FlightSetup()
    perception = perception or Perception('lidar')
    state0 = start_state(start, setup)
    goal3 = validated_goal(goal, obstacles, setup)
    res, traj, _ = fly_lanes_of(setup, state0[None, :], goal3[None, :], world_of([obstacles]),
                                sensing_of(perception, setup), exact=True)
    return flight_result(res[0], traj[0])


def fly_batch_lidar(starts: np.ndarray, goals: np.ndarray,
                    obstacle_sets: Sequence[ObstacleSet], setup: FlightSetup | None = None,
                    methods: Sequence[Method] | None = None,
                    time_limits_s: Sequence[float] | None = None,
                    grounds_z_m: Sequence[float] | None = None,
                    perception: Perception | None = None) -> list[FlightResult]:
    """:func:`apf_experiments.sim.runner.fly_batch` on the LiDAR and the local map (same
    arguments; no trajectories; one flight a block, each with its own map)."""
    setup = setup or FlightSetup()
    perception = perception or Perception('lidar')
    return fly_batch_on(starts, goals, obstacle_sets, setup, methods, time_limits_s,
                        grounds_z_m, sensing_of(perception, setup), 1, True)

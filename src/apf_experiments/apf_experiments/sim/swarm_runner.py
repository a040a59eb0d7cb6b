"""In-process flights of several vehicles at once: every vehicle of a test in one closed loop.

Each vehicle has its own planner (its own robust state), controller and 6-DOF body, as in the
graph, where each vehicle's planner and controller run under its namespace. Decentralised: a
vehicle's planner reads its own state, its own goal, the obstacles and its neighbours' odometry,
nothing else. The neighbours' odometry is delayed as it is over topics: the planner of a tick
sees the other vehicles as they were one odometry period before (the simulator publishes every
vehicle's odometry at the controller rate, and a planner hears a neighbour's sample after its
own), their position and velocity; the neighbour's radius is the vehicle radius.

The vehicles of one test are one block of :func:`apf_experiments.sim.loop.fly_lanes` with
``Loop.group`` set, which differs from a block of independent flights in this:

- the vehicles of one test share the block's lanes and all stay in it until the flight as a
  whole ends: a vehicle that has reached its goal keeps holding it under its planner (it is
  still an obstacle the others fly around), the way the nodes keep flying;
- the flight ends when every vehicle has reached its goal (each by the progress rule of
  :mod:`apf_msgs_py.core.progress`), or at the time limit; a vehicle that crashes lies on the
  ground, rotors idle, and the others fly on;
- every controller tick also takes the distance between the centres of every pair
  (``min_separation_m``); a pair closer than twice the vehicle radius is an agent collision.

Per vehicle the result is the single-vehicle result (:class:`FlightResult`, its own outcome,
obstacle collisions only); the flight as a whole (:class:`SwarmResult`) is REACHED only when
every vehicle reached with no collision of either kind; CRASHED if one crashed, COLLIDED if one
came within its radius of an obstacle or two came within twice the radius of each other, else
STUCK if one is stuck, else TIMEOUT.

Methods: ``robust`` uses :func:`apf_planner.core.robust.robust_command_swarm_sets` (shared
responsibility, right-hand rule); the paper's methods see neighbours as moving point obstacles
with the vehicle's radius (:func:`apf_planner.core.fields.command_with_neighbours`). On the
LiDAR each vehicle also sees the others in its scans, as spheres of the vehicle radius.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from apf_experiments.sim.perception import Perception, sensing_of
from apf_experiments.sim.results import SW_MIN_SEP, SW_T_END, FlightResult, flight_result
from apf_experiments.sim.runner import (
    TRUTH,
    FlightSetup,
    fly_lanes_of,
    shared_world,
    start_state,
    validated_goal,
)
from apf_msgs_py.core.obstacles import ObstacleSet
from apf_msgs_py.core.progress import Outcome
from quad_sim.core.dynamics import LANES

MAX_VEHICLES = LANES
"""Most vehicles of one test (the lanes of one block)."""


@dataclass(frozen=True)
class SwarmResult:
    """The result of one multi-vehicle flight: each vehicle's and the flight's as a whole."""

    vehicles: tuple[FlightResult, ...]
    """Each vehicle's own result (outcome, obstacle collisions, time to goal, ...)."""
    outcome: Outcome
    """The flight as a whole (module docstring)."""
    min_separation_m: float
    """Closest centre-to-centre distance of any pair at any tick, m (inf for one vehicle)."""
    agent_collided: bool
    """``min_separation_m`` below twice the vehicle radius."""
    sim_time_s: float

    @property
    def reached(self) -> bool:
        """Every vehicle reached its goal."""
        return all(v.reached for v in self.vehicles)

    @property
    def collided(self) -> bool:
        """Some vehicle came within its radius of an obstacle."""
        return any(v.collided for v in self.vehicles)

    @property
    def time_to_goal_s(self) -> float | None:
        """The last arrival, s (None unless every vehicle reached)."""
        if not self.reached:
            return None
        return max(v.time_to_goal_s for v in self.vehicles if v.time_to_goal_s is not None)

    @property
    def min_clearance_m(self) -> float:
        """The lowest clearance to an obstacle over the vehicles, m."""
        return min(v.min_clearance_m for v in self.vehicles)

    @property
    def final_distance_m(self) -> float:
        """The farthest any vehicle ended from its goal, m."""
        return max(v.final_distance_m for v in self.vehicles)

    @property
    def path_length_m(self) -> float:
        """The vehicles' paths together, m."""
        return sum(v.path_length_m for v in self.vehicles)

    @property
    def escape_plans(self) -> int:
        """The robust method's grid searches over all vehicles."""
        return sum(v.escape_plans for v in self.vehicles)


def swarm_outcome(vehicles: Sequence[FlightResult], agent_collided: bool) -> Outcome:
    """The outcome of the flight as a whole (see the module docstring)."""
    return swarm_outcome_of([v.outcome for v in vehicles], agent_collided)


def swarm_outcome_of(outcomes: Sequence[Outcome], agent_collided: bool) -> Outcome:
    """The outcome of the flight as a whole from each vehicle's (the graph's launcher judges
    with this rule too)."""
    if Outcome.CRASHED in outcomes:
        return Outcome.CRASHED
    if agent_collided or Outcome.COLLIDED in outcomes:
        return Outcome.COLLIDED
    if all(o is Outcome.REACHED for o in outcomes):
        return Outcome.REACHED
    return Outcome.STUCK if Outcome.STUCK in outcomes else Outcome.TIMEOUT


def fly_swarm(starts: Sequence[Sequence[float]] | np.ndarray,
              goals: Sequence[Sequence[float]] | np.ndarray, obstacles: ObstacleSet,
              setup: FlightSetup | None = None,
              perception: Perception | None = None) -> SwarmResult:
    """Fly vehicle ``k`` from ``starts[k]`` to ``goals[k]`` (N, 3) ENU m, all at once, among
    ``obstacles``; ``setup`` as for :func:`apf_experiments.sim.runner.fly` (one method, model,
    time limit and ground for every vehicle; trajectories per vehicle when it records);
    ``perception`` lidar: each vehicle on its own LiDAR and map, which see the others as
    bodies.

    Raises:
        ValueError: shapes, more than ``MAX_VEHICLES`` vehicles, a start below the ground, a
            non-finite point or a goal inside an obstacle.
    """
    setup = setup or FlightSetup()
    s = np.asarray(starts, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 3 or g.shape != s.shape or not 1 <= len(s) <= MAX_VEHICLES:
        raise ValueError(f'starts and goals must have the same shape (N, 3), 1 <= N <= '
                         f'{MAX_VEHICLES}; got {s.shape} and {g.shape}')
    states0 = np.stack([start_state(p, setup) for p in s])
    goals3 = np.stack([validated_goal(p, obstacles, setup) for p in g])
    sensing = TRUTH if perception is None or not perception.lidar else \
        sensing_of(perception, setup)
    out, traj, res = fly_lanes_of(setup, states0, goals3, shared_world(obstacles, len(s)),
                                  sensing, group=True)
    vehicles = tuple(flight_result(out[j], traj[j]) for j in range(len(s)))
    min_sep = float(res[SW_MIN_SEP])
    agent = min_sep < 2.0 * setup.vehicle.vehicle_radius_m
    return SwarmResult(vehicles=vehicles, outcome=swarm_outcome(vehicles, agent),
                       min_separation_m=min_sep, agent_collided=agent,
                       sim_time_s=float(res[SW_T_END]))

"""What one flight session of the launcher shares, for one vehicle or many: its timeouts and
periods, the graph's node names, its exit codes and its trajectory figures.

:mod:`apf_experiments.graph.launcher` (one vehicle) and :mod:`apf_experiments.graph.launch_swarm`
(several) both import this module; neither imports the other at run time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from apf_experiments.reports.topview import plot_top_view
from apf_msgs_py import names
from apf_msgs_py.core.progress import FlightState
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario

STARTUP_TIMEOUT_S = 180.0
"""Wall time the graph gets to connect. The nodes compile their Numba kernels before they join
(the planner's escape search among them): seconds from a warm cache, but on a fresh clone the
first run compiles from scratch, 30-60 s on a 2-core machine."""
SLOW_STARTUP_NOTE_S = 10.0
TAKE_RACE = 'Unable to convert call argument'
"""What rclpy's take_message says when a signal shuts the context down under it."""
DISCOVERY_CHECK_S = 1.0
"""Wall time the launcher listens for the graph's nodes already on its domain before it starts
its own: discovery on this machine takes well under a second with the project's Fast DDS profile
(its initial announcements every 0.1 s)."""
GRAPH_NODES = (names.SIM_NODE, names.PLANNER_NODE, names.CONTROLLER_NODE, names.RECORDER_NODE)
MANAGED_NODES = (names.PLANNER_NODE, names.CONTROLLER_NODE, names.SIM_NODE)
"""The managed nodes in their order of activation (the simulator last: its time starts then)."""
PROGRESS_PERIOD_S = 1.0
SPIN_PERIOD_S = 0.05

EXIT_REACHED = 0
"""Exit code: the goal was reached (or, with no goal, the launcher was stopped)."""
EXIT_NOT_REACHED = 1
EXIT_GRAPH_FAILED = 2
"""Exit code: the graph could not start, or a node died."""
EXIT_INTERRUPTED = 130
"""Exit code: Ctrl-C (or SIGTERM) during a flight toward a goal."""


def reached_code(state: FlightState) -> int:
    """The exit code of a flight that ended in ``state``: reached or not."""
    return EXIT_REACHED if state is FlightState.REACHED else EXIT_NOT_REACHED


def plot_trajectory(traj: np.ndarray, scenario: Scenario, goal: np.ndarray | None, path: Path,
                    title: str) -> None:
    """Top view of the flight (``traj`` rows: t s, position m, ...): the obstacles cut at the
    goal's altitude (the scenario's without a goal), their influence radius, start, goal, path."""
    z_m = float(goal[2]) if goal is not None else scenario.altitude_m
    plot_top_view(path, scenario.obstacles, z_m, path_xy=traj[:, 1:3],
                  start_xy=traj[0, 1:3] if len(traj) else None,
                  goals_xy=[] if goal is None else [goal[:2]], title=title,
                  influence_m=ApfParams().influence_radius_m, figsize_in=(6.0, 6.0))


def plot_trajectories(trajs: list[np.ndarray], scenario: Scenario, goals: list[np.ndarray],
                      path: Path, title: str) -> None:
    """Top view of a multi-vehicle flight: every vehicle's path (first start marked), every
    goal."""
    z_m = float(goals[0][2]) if goals else scenario.altitude_m
    gap = np.full((1, 2), np.nan)
    xy = np.vstack([part for t in trajs for part in (t[:, 1:3], gap)]) if trajs else \
        np.zeros((0, 2))
    plot_top_view(path, scenario.obstacles, z_m, path_xy=xy,
                  start_xy=trajs[0][0, 1:3] if trajs and len(trajs[0]) else None,
                  goals_xy=[g[:2] for g in goals], title=title,
                  influence_m=ApfParams().influence_radius_m, figsize_in=(6.0, 6.0))

"""Small hand-made scenarios, rows and flight results for the experiments library's tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from apf_experiments.runs.suites import Row
from apf_experiments.sim.runner import FlightResult
from apf_msgs_py.core.progress import Outcome
from quad_sim.core.scenario import Scenario, load_scenario

POLE_SCENARIO = """\
name: table_ii
description: one pole on the diagonal, a test on the symmetry line and one beside it
altitude_m: 2.0
method: new
time_limit_s: 20
obstacles:
  - {type: cylinder, center: [0, 0], radius: 0.0}
tests:
  - {id: 1, start: [-3, -3], goal: [3, 3], paper_reached: true}
  - {id: 2, start: [-6, 5], goal: [6, 5], paper_reached: false}
"""


def pole_scenario(tmp_path: Path) -> Scenario:
    path = tmp_path / 'table_ii.yaml'
    path.write_text(POLE_SCENARIO)
    return load_scenario(path)


def flight(outcome: Outcome, traj: np.ndarray, goal: np.ndarray, *, escape_plans: int = 0,
           min_clearance_m: float = 1.0) -> FlightResult:
    """A FlightResult ending at the trajectory's last sample."""
    final = traj[-1, 1:4].copy()
    reached = outcome is Outcome.REACHED
    return FlightResult(outcome=outcome, reached=reached, collided=outcome is Outcome.COLLIDED,
                        time_to_goal_s=float(traj[-1, 0]) if reached else None,
                        final_distance_m=float(np.linalg.norm(final - goal)),
                        path_length_m=float(np.sum(np.linalg.norm(np.diff(traj[:, 1:4], axis=0),
                                                                  axis=1))),
                        min_clearance_m=min_clearance_m, final_position=final, trajectory=traj,
                        sim_time_s=float(traj[-1, 0]), escape_plans=escape_plans)


def straight(start: np.ndarray, end: np.ndarray, seconds: float, n: int = 51) -> np.ndarray:
    """(n, 7) samples at constant velocity from ``start`` to ``end``."""
    t = np.linspace(0.0, seconds, n)
    s = (t / seconds)[:, None]
    pos = start[None, :] * (1.0 - s) + end[None, :] * s
    vel = np.repeat(((end - start) / seconds)[None, :], n, axis=0)
    return np.column_stack([t, pos, vel])


def rows_of_pole(tmp_path: Path, method: str = 'new') -> list[Row]:
    scenario = pole_scenario(tmp_path)
    return [Row(scenario, t, method) for t in scenario.tests]

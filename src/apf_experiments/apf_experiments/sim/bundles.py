"""The named bundles of arrays that the closed loop's kernels take, and the rows a lane of a
block carries beyond the physics' (:mod:`quad_sim.core.dynamics`'s ``BK_*`` layout).

Numba passes a NamedTuple of arrays and scalars as one argument: the kernels of
:mod:`apf_experiments.sim.stages` and :mod:`apf_experiments.sim.loop` take these instead of
long lists of arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from apf_msgs_py.core.vehicle import STATE_SIZE
from quad_sim.core.dynamics import BK_GROUND, BK_ROWS


class Loop(NamedTuple):
    """What every lane of a block shares: gains, vehicle, rules, rates and the loop's modes."""

    apf: np.ndarray
    """``ApfParams.as_array()``."""
    ctrl: np.ndarray
    """``ControllerParams.as_array()``."""
    veh: np.ndarray
    """``QuadrotorParams.as_array()``."""
    rule: np.ndarray
    """``ProgressRule.as_array()``."""
    dt_s: float
    """Physics step, s."""
    physics_per_control: int
    control_per_plan: int
    radius_m: float
    """Vehicle radius: a collision is a centre closer than it to an obstacle, m."""
    record_every: int
    """Trajectory sampling period in controller ticks (0: none)."""
    point_model: bool
    """Kinematic point model (``p' = v_cmd`` at the planner rate) instead of the 6-DOF body."""
    group: bool
    """The lanes are the vehicles of one multi-vehicle test (module docstring)."""
    exact: bool
    """Physics by ``rk4_lanes_exact`` rather than ``rk4_lanes``."""


class Lanes(NamedTuple):
    """One row per lane (flight or vehicle)."""

    states0: np.ndarray
    """(B, STATE_SIZE) start states."""
    goals: np.ndarray
    """(B, 3) validated goals, ENU m."""
    methods: np.ndarray
    """(B,) int64 ``Method`` codes."""
    time_limits: np.ndarray
    """(B,) s."""
    grounds: np.ndarray
    """(B,) ground heights, m."""


class World(NamedTuple):
    """The obstacles: lane ``b`` flies among ``rows[row_lo[b]:row_hi[b]]``, its prisms' vertex
    slices relative to ``vertices[vertex_lo[b]:vertex_hi[b]]``."""

    rows: np.ndarray
    vertices: np.ndarray
    row_lo: np.ndarray
    row_hi: np.ndarray
    vertex_lo: np.ndarray
    vertex_hi: np.ndarray


class Sensing(NamedTuple):
    """What the planner flies on."""

    lidar: bool
    """True: its simulated LiDAR and local map; False: the true shapes."""
    spec: np.ndarray
    """``LidarSpec.as_array()``."""
    mp: np.ndarray
    """``MapParams.as_array()``."""
    capacity: int
    """Cells of each lane's map."""
    scan_ticks: int
    """Controller ticks between two scans."""


class Output(NamedTuple):
    """Where :func:`fly_lanes` writes."""

    res: np.ndarray
    """(B, RES_SIZE) each lane's result vector."""
    traj: np.ndarray
    """(T, K, TRAJ_COLS): lanes ``b < T`` record up to K trajectory samples."""
    swarm: np.ndarray
    """(SW_SIZE,) the multi-vehicle figures (written with ``Loop.group``)."""


class Maps(NamedTuple):
    """Each lane's local map and tracker (leading axis: lane), from ``map_arrays``, and the
    scratch of a scan."""

    keys: np.ndarray
    pts: np.ndarray
    score: np.ndarray
    t_hit: np.ndarray
    table: np.ndarray
    meta: np.ndarray
    hard: np.ndarray
    hard_label: np.ndarray
    field_rows: np.ndarray
    tk: np.ndarray
    tk_image: np.ndarray
    tk_rows: np.ndarray
    tk_vel: np.ndarray
    tk_norm: np.ndarray
    scans: np.ndarray
    """(B,) int64 scans taken."""
    ranges: np.ndarray
    body: np.ndarray
    world: np.ndarray


class Now(NamedTuple):
    """The obstacles where they are now (moving ones moved), per lane's slice of a copy of
    ``World`` local to the block, and whether each lane's obstacles move."""

    rows: np.ndarray
    vertices: np.ndarray
    rows_now: np.ndarray
    vertices_now: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    v0: np.ndarray
    v1: np.ndarray
    moving: np.ndarray
    speed: np.ndarray
    """(B,) the fastest obstacle's speed, m/s."""


CLEARANCE_SLACK_M = 1e-9
"""Margin of the clearance skip of :func:`fly_lanes`, m: far above the rounding error of a
computed clearance (about 1e-15 of the coordinates), far below anything the figures show."""

# Rows of a block after those of rk4_lanes: what else a lane carries from tick to tick.
BK_VSP = BK_ROWS
"""3 rows: the velocity setpoint, m/s (from the planner, held between its ticks)."""
BK_YAW_REF = BK_ROWS + 3
"""1 row: the controller's yaw reference, rad."""
BK_LOOP_ROWS = BK_ROWS + 4
CARRIED = (*range(STATE_SIZE), BK_VSP, BK_VSP + 1, BK_VSP + 2, BK_YAW_REF, BK_GROUND)
"""Rows that move with a lane when the block is compacted (the others are refilled each tick)."""


class Planners(NamedTuple):
    """Each lane's planner state: the robust method's (``R_*``) and escape path, the progress
    monitor's (``M_*``), and in a group what each heard of the others (rows ``0 .. 5`` of a
    block: position and velocity one odometry period old)."""

    rstate: np.ndarray
    rpath: np.ndarray
    mstate: np.ndarray
    heard: np.ndarray
    nbrs: np.ndarray

#!/usr/bin/env python3
"""Plot a recorded flight (a rosbag2 folder from ``launch.py --record``) to PNG files.

Usage::

    scripts/ros_env.sh python scripts/plot_bag.py out/demo/bag            # -> out/demo/plots/
    scripts/ros_env.sh python scripts/plot_bag.py out/demo/bag --out figs

Writes ``trajectory.png`` (top view: obstacles, their influence rings at the flight altitude,
start, goal, the flown path), ``speed.png`` (speed and commanded speed), ``clearance.png``
(distance from the vehicle centre to the nearest obstacle surface, with the vehicle's 0.48 m
radius) and ``rotor_speeds.png`` (the four commanded rotor speeds, hover and limit), all against
the bag's time (simulated seconds, from the odometry stamps).

The bag is read with the ``rosbags`` library and its ROS 2 Jazzy types; clearance is the planner's
own geometry (:func:`apf_msgs_py.core.obstacles.min_clearance`) over the obstacles in force when
each odometry sample was recorded, read from ``obstacles`` as the planner reads them
(:class:`apf_msgs_py.obstacle_markers.ObstacleRegistry`). The influence rings are the planner's
own (its last ``planner_markers``); without them, the default ``r_O`` is used.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
from pathlib import Path
import sys

import numpy as np

ODOM = '/odom'
CMD_VEL = '/cmd_vel'
ROTORS = '/cmd_rotor_speeds'
OBSTACLES = '/obstacles'
GOAL = '/goal_pose'
MARKERS = '/planner_markers'
PLOTS = ('trajectory.png', 'speed.png', 'clearance.png', 'rotor_speeds.png')
DPI = 110


@dataclass
class Flight:
    """What the plots need from a bag; times in simulated s, lengths in m."""

    t_s: list[float] = field(default_factory=list)
    position: list[tuple[float, float, float]] = field(default_factory=list)
    speed_m_s: list[float] = field(default_factory=list)
    clearance_m: list[float] = field(default_factory=list)
    cmd_t_s: list[float] = field(default_factory=list)
    cmd_speed_m_s: list[float] = field(default_factory=list)
    rotor_t_s: list[float] = field(default_factory=list)
    rotor_rad_s: list[list[float]] = field(default_factory=list)
    goals: list[tuple[float, np.ndarray]] = field(default_factory=list)
    obstacles: object = None
    """The last :class:`ObstacleSet` in force."""
    rings: list[np.ndarray] = field(default_factory=list)
    """The planner's last influence rings, (K, 2) each."""


def stamp_s(stamp) -> float:  # noqa: ANN001 (a rosbags Time)
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def read_flight(bag: Path) -> Flight:
    """Read the topics the plots need, in recording order."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from apf_msgs_py import names
    from apf_msgs_py.core.obstacles import min_clearance
    from apf_planner.obstacle_registry import ObstacleRegistry
    from apf_planner.viz import NS_INFLUENCE

    typestore = get_typestore(Stores.ROS2_JAZZY)
    registry = ObstacleRegistry()
    flight = Flight()
    wanted = {ODOM, CMD_VEL, ROTORS, OBSTACLES, GOAL, MARKERS}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        if not any(c.topic == ODOM for c in connections):
            raise SystemExit(f'{bag}: no {ODOM} in this recording; topics: '
                             f'{sorted(reader.topics)}')
        for conn, _, raw in reader.messages(connections):
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == ODOM:
                p = msg.pose.pose.position
                lin = msg.twist.twist.linear
                obs = registry.obstacle_set()
                flight.t_s.append(stamp_s(msg.header.stamp))
                flight.position.append((p.x, p.y, p.z))
                flight.speed_m_s.append(math.sqrt(lin.x**2 + lin.y**2 + lin.z**2))  # |v| any frame
                flight.clearance_m.append(float(min_clearance(obs.rows, obs.vertices,
                                                              np.array([p.x, p.y, p.z]))))
            elif conn.topic == CMD_VEL:
                lin = msg.twist.linear
                flight.cmd_t_s.append(stamp_s(msg.header.stamp))
                flight.cmd_speed_m_s.append(math.sqrt(lin.x**2 + lin.y**2 + lin.z**2))
            elif conn.topic == ROTORS:
                by_name = dict(zip(msg.name, msg.velocity, strict=False))
                if all(n in by_name for n in names.ROTOR_NAMES):
                    flight.rotor_t_s.append(stamp_s(msg.header.stamp))
                    flight.rotor_rad_s.append([float(by_name[n]) for n in names.ROTOR_NAMES])
            elif conn.topic == OBSTACLES:
                # rosbags messages carry the same fields as rclpy's, which is all the registry
                # reads; a marker it refuses here was refused by the planner too.
                registry.apply(msg)
            elif conn.topic == GOAL:
                g = msg.pose.position
                flight.goals.append((stamp_s(msg.header.stamp), np.array([g.x, g.y, g.z])))
            elif conn.topic == MARKERS:
                rings = [np.array([(q.x, q.y) for q in m.points]) for m in msg.markers
                         if m.ns == NS_INFLUENCE and len(m.points)]
                if rings:
                    flight.rings = rings
    flight.obstacles = registry.obstacle_set()
    return flight


def _time_axes(title: str, ylabel: str, flight: Flight):  # noqa: ANN202
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for k, (t, _) in enumerate(flight.goals):
        ax.axvline(t, color='tab:green', ls=':', lw=1, label='goal sent' if k == 0 else None)
    ax.set_xlabel('time (simulated s)')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _save(fig, path: Path) -> None:  # noqa: ANN001
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def plot_trajectory(flight: Flight, path: Path, title: str) -> None:
    """Top view: obstacle footprints at the flight altitude, influence rings, path, start, goal."""
    import matplotlib.pyplot as plt

    from apf_planner.core.params import ApfParams
    from apf_planner.viz import influence_ring

    pos = np.asarray(flight.position)
    z = float(np.median(pos[:, 2]))
    obs = flight.obstacles
    fig, ax = plt.subplots(figsize=(7, 7))
    rings = flight.rings
    ring_label = 'influence radius (planner)'
    if not rings:
        r_o = ApfParams().influence_radius_m
        rings = [influence_ring(obs, i, z, r_o) for i in range(len(obs))]
        ring_label = f'influence radius (default {r_o:g} m)'
    for k, ring in enumerate(r for r in rings if len(r)):
        closed = np.vstack([ring, ring[:1]])
        ax.plot(closed[:, 0], closed[:, 1], '--', color='0.6', lw=1,
                label=ring_label if k == 0 else None)
    for i in range(len(obs)):
        outline = influence_ring(obs, i, z, 0.0)
        label = 'obstacle' if i == 0 else None
        if len(outline) and np.ptp(outline, axis=0).max() > 1e-9:
            ax.fill(outline[:, 0], outline[:, 1], color='k', alpha=0.8, label=label)
        elif len(outline):
            ax.plot(outline[0, 0], outline[0, 1], 'ko', ms=5, label=label)   # a point obstacle
    ax.plot(pos[:, 0], pos[:, 1], '-', color='tab:blue', lw=1.5, label='flown path')
    ax.plot(pos[0, 0], pos[0, 1], 'o', color='tab:green', ms=8, label='start')
    for k, (_, g) in enumerate(flight.goals):
        ax.plot(g[0], g[1], '*', color='tab:red', ms=14, label='goal' if k == 0 else None)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    ax.set_title(f'{title}: top view at z = {z:.2f} m')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    _save(fig, path)


def plot_speed(flight: Flight, path: Path, title: str) -> None:
    fig, ax = _time_axes(f'{title}: speed', 'speed (m/s)', flight)
    ax.plot(flight.t_s, flight.speed_m_s, color='tab:blue', label='speed |v| (odom)')
    if flight.cmd_t_s:
        ax.step(flight.cmd_t_s, flight.cmd_speed_m_s, where='post', color='tab:orange', lw=1,
                label='commanded |v| (cmd_vel)')
    ax.legend(loc='best', fontsize='small')
    _save(fig, path)


def plot_clearance(flight: Flight, path: Path, title: str) -> None:
    from apf_msgs_py.core.vehicle import QuadrotorParams

    radius = QuadrotorParams().vehicle_radius_m
    clearance = np.asarray(flight.clearance_m)
    fig, ax = _time_axes(f'{title}: clearance', 'clearance (m)', flight)
    if np.all(np.isinf(clearance)):
        ax.text(0.5, 0.5, 'no obstacles in the recording', transform=ax.transAxes, ha='center')
    else:
        ax.plot(flight.t_s, clearance, color='tab:blue', label='nearest obstacle surface')
        k = int(np.argmin(clearance))
        ax.plot(flight.t_s[k], clearance[k], 'v', color='tab:red',
                label=f'minimum {clearance[k]:.3f} m at {flight.t_s[k]:.2f} s')
    ax.axhline(radius, color='tab:red', ls='--', lw=1, label=f'vehicle radius {radius:.2f} m')
    ax.set_ylim(bottom=0.0)
    ax.legend(loc='best', fontsize='small')
    _save(fig, path)


def plot_rotor_speeds(flight: Flight, path: Path, title: str) -> None:
    from apf_msgs_py import names
    from apf_msgs_py.core.vehicle import QuadrotorParams

    vehicle = QuadrotorParams()
    fig, ax = _time_axes(f'{title}: rotor speeds', 'rotor speed (rad/s)', flight)
    speeds = np.asarray(flight.rotor_rad_s).reshape(-1, len(names.ROTOR_NAMES))
    for k, name in enumerate(names.ROTOR_NAMES):
        ax.plot(flight.rotor_t_s, speeds[:, k], lw=1, label=name)
    ax.axhline(vehicle.hover_rotor_speed_rad_s, color='0.4', ls=':', lw=1,
               label=f'hover {vehicle.hover_rotor_speed_rad_s:.0f} rad/s')
    ax.axhline(vehicle.max_rotor_speed_rad_s, color='tab:red', ls='--', lw=1,
               label=f'limit {vehicle.max_rotor_speed_rad_s:.0f} rad/s')
    ax.legend(loc='best', fontsize='small', ncol=2)
    _save(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', type=Path, help='rosbag2 folder (with metadata.yaml)')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the PNG files (default: plots/ beside the bag)')
    parser.add_argument('--title', default=None,
                        help='title of the plots (default: the bag folder and its parent)')
    args = parser.parse_args(argv)
    if not (args.bag / 'metadata.yaml').is_file():
        parser.error(f'{args.bag} is not a rosbag2 folder (no metadata.yaml); was the recording '
                     f'closed?')
    import matplotlib

    matplotlib.use('Agg')
    flight = read_flight(args.bag)
    out = args.out or args.bag.resolve().parent / 'plots'
    out.mkdir(parents=True, exist_ok=True)
    bag = args.bag.resolve()
    title = args.title or f'{bag.parent.name}/{bag.name}'
    for name, plot in zip(PLOTS, (plot_trajectory, plot_speed, plot_clearance,
                                  plot_rotor_speeds), strict=True):
        plot(flight, out / name, title)
    print(f'{len(flight.t_s)} odometry samples over {flight.t_s[-1] - flight.t_s[0]:.2f} '
          f'simulated s; wrote {", ".join(str(out / n) for n in PLOTS)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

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
(:class:`apf_planner.obstacle_registry.ObstacleRegistry`). The influence rings are the planner's
own (its last ``planner_markers``); without them, the default ``r_O`` is used.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

from apf_experiments.graph.bag_flight import BagError, Flight, read_flight
from apf_experiments.reports.topview import plot_top_view
from apf_planner.core.params import ApfParams

PLOTS = ('trajectory.png', 'speed.png', 'clearance.png', 'rotor_speeds.png')
DPI = 110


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
    """Top view: obstacle cuts at the flight altitude, influence rings, path, start, goal."""
    pos = np.asarray(flight.position)
    z = float(np.median(pos[:, 2]))
    rings, ring_label, influence_m = flight.rings, 'influence radius (planner)', None
    if not rings:
        rings, influence_m = None, ApfParams().influence_radius_m
        ring_label = f'influence radius (default {influence_m:g} m)'
    plot_top_view(path, flight.obstacles, z, path_xy=pos[:, :2], start_xy=pos[0, :2],
                  goals_xy=[g[:2] for _, g in flight.goals],
                  title=f'{title}: top view at z = {z:.2f} m', influence_m=influence_m,
                  rings=rings, ring_label=ring_label, dpi=DPI)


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
    try:
        flight = read_flight(args.bag)
    except BagError as exc:
        raise SystemExit(str(exc)) from None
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

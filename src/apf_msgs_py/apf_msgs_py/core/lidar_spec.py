"""The simulated LiDAR's beam layout, declared once (numpy, no ROS).

The simulator casts these beams (:mod:`quad_sim.core.lidar`) and the planner's local map
(:mod:`apf_planner.core.local_map`) bins a cloud into the same beams to clear the free space it
saw through, so the layout is part of the contract.

The defaults are an **Ouster OS0-32** (the OS0 is Ouster's ultra-wide spinning LiDAR, built
for close-range robots and drones): 32 channels spread uniformly over a vertical field of view
of +-45 deg (2.9 deg apart), 360 deg horizontally in 1024 columns (0.35 deg; its modes are 512,
1024 or 2048 columns at 10 or 20 Hz) at 10 Hz, range up to 50 m (this project's reading of the
OS0's range: it gives less for dark targets), range noise sigma 0.03 m (its precision is a few
cm). Minimum range: 0.5 m, this project's choice, just outside the vehicle's own 0.48 m
radius (a real driver masks self-returns of the airframe the same way).

Why not the classic Velodyne VLP-16 (16 channels over +-15 deg, 1800 columns at 10 Hz, 100 m:
:data:`VELODYNE_VLP16`, its datasheet's figures)? Its thin fan sees nothing steeper than 15 deg
over or under the vehicle, and a quadrotor climbs and descends: on the 847 static seed-1 worlds
robust on the VLP-16 reached 98.1 % with 5 collisions, every one a climb or a descent into a
surface that fan never saw (docs/design.md, section 9), and on the OS0-32, 100 % with none, for
about the same number of beams (32,768 against 28,800 a scan).

Mounting: at the vehicle's centre, axes those of ``base_link`` (FLU); channel ``k`` has the
elevation ``vertical_min_deg + k * spacing`` and column ``j`` the azimuth
``horizontal_min_deg + j * 360/columns`` (counter-clockwise from the body's x axis). A whole
scan is taken at one instant (no motion distortion over the spin).

The paper's point obstacles (radius 0: vertical lines and points) have no surface for a beam to
hit; the sensor sees each as a cylinder or sphere of ``point_obstacle_radius_m`` (0.1 m, a thin
pole). Clearances and collisions are still measured to the paper's radius-0 geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from apf_msgs_py.core.parameters import check_declared, param

# Indices of LidarSpec.as_array() (one prefix, L_).
L_RATE = 0
L_CHANNELS = 1
L_VMIN = 2       # rad
L_VMAX = 3       # rad
L_COLUMNS = 4
L_HMIN = 5       # rad
L_HFOV = 6       # rad
L_RMIN = 7
L_RMAX = 8
L_SIGMA = 9
L_POINT_R = 10
L_SEED = 11
L_SIZE = 12


@dataclass(frozen=True)
class LidarSpec:
    """A multi-channel spinning LiDAR (defaults: Ouster OS0-32 at 10 Hz, see the module
    docstring). Each field is also the simulator's ``lidar.*`` parameter."""

    rate_hz: float = param(10.0, 0.5, 50.0, 'scan rate, Hz of simulated time (OS0: 10 or 20)',
                           runtime=False)
    channels: int = param(32, 1, 256, 'number of channels (beams stacked vertically)',
                          runtime=False)
    vertical_min_deg: float = param(-45.0, -90.0, 90.0, 'elevation of the lowest channel, deg',
                                    runtime=False)
    vertical_max_deg: float = param(45.0, -90.0, 90.0, 'elevation of the highest channel, deg',
                                    runtime=False)
    columns: int = param(1024, 1, 8192, 'azimuth steps per scan (1024: 0.35 deg)',
                         runtime=False)
    horizontal_min_deg: float = param(-180.0, -360.0, 360.0,
                                      'azimuth of the first column, deg', runtime=False)
    horizontal_fov_deg: float = param(360.0, 0.1, 360.0, 'horizontal field of view, deg',
                                      runtime=False)
    min_range_m: float = param(0.5, 0.0, 10.0, 'returns nearer than this are dropped, m',
                               runtime=False)
    max_range_m: float = param(50.0, 0.1, 1000.0, 'no return beyond this range, m',
                               runtime=False)
    range_noise_m: float = param(0.03, 0.0, 1.0, 'range noise, one standard deviation, m',
                                 runtime=False)
    point_obstacle_radius_m: float = param(
        0.1, 0.001, 1.0, 'radius the sensor gives the paper\'s radius-0 point obstacles, m',
        runtime=False)
    seed: int = param(0, 0, 2**31 - 1, 'seed of the range noise', runtime=False)

    def __post_init__(self) -> None:
        check_declared(self, 'lidar')
        if not self.vertical_min_deg <= self.vertical_max_deg:
            raise ValueError('lidar.vertical_min_deg must be <= lidar.vertical_max_deg, got '
                             f'{self.vertical_min_deg} > {self.vertical_max_deg}')
        if not self.min_range_m < self.max_range_m:
            raise ValueError('lidar.min_range_m must be < lidar.max_range_m')

    @property
    def period_s(self) -> float:
        """Simulated time between two scans, s."""
        return 1.0 / self.rate_hz

    @property
    def rays(self) -> int:
        """Beams per scan (channels x columns)."""
        return self.channels * self.columns

    def as_array(self) -> np.ndarray:
        """Packed for the kernels (``L_*``; angles in rad)."""
        out = np.empty(L_SIZE)
        out[L_RATE] = self.rate_hz
        out[L_CHANNELS] = self.channels
        out[L_VMIN] = math.radians(self.vertical_min_deg)
        out[L_VMAX] = math.radians(self.vertical_max_deg)
        out[L_COLUMNS] = self.columns
        out[L_HMIN] = math.radians(self.horizontal_min_deg)
        out[L_HFOV] = math.radians(self.horizontal_fov_deg)
        out[L_RMIN] = self.min_range_m
        out[L_RMAX] = self.max_range_m
        out[L_SIGMA] = self.range_noise_m
        out[L_POINT_R] = self.point_obstacle_radius_m
        out[L_SEED] = self.seed
        return out


def beam_angles(spec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(elevations (channels,), azimuths (columns,))`` of the beams, rad."""
    k = int(spec[L_CHANNELS])
    c = int(spec[L_COLUMNS])
    el = np.array([channel_elevation(spec, i) for i in range(k)])
    az = spec[L_HMIN] + np.arange(c) * column_step(spec)
    return el, az


@numba.njit(cache=True)
def channel_elevation(spec: np.ndarray, k: int) -> float:
    """Elevation of channel ``k``, rad."""
    n = int(spec[L_CHANNELS])
    if n == 1:
        return float(0.5 * (spec[L_VMIN] + spec[L_VMAX]))
    return float(spec[L_VMIN] + k * (spec[L_VMAX] - spec[L_VMIN]) / (n - 1))


@numba.njit(cache=True)
def channel_spacing(spec: np.ndarray) -> float:
    """Elevation between two channels, rad (0 for a single channel)."""
    n = int(spec[L_CHANNELS])
    return (spec[L_VMAX] - spec[L_VMIN]) / (n - 1) if n > 1 else 0.0


@numba.njit(cache=True)
def full_circle(spec: np.ndarray) -> bool:
    """Whether the columns go all the way round (360 deg: the last is next to the first)."""
    return bool(spec[L_HFOV] >= 2.0 * math.pi - 1e-12)


@numba.njit(cache=True)
def column_step(spec: np.ndarray) -> float:
    """Azimuth between two columns, rad: the field of view over the columns (360 deg wraps, so
    the last column is not the first again)."""
    fov = float(spec[L_HFOV])
    c = int(spec[L_COLUMNS])
    if full_circle(spec) or c == 1:
        return fov / c
    return fov / (c - 1)


TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, error_model='numpy')
def wrap_two_pi(x):
    """``x % (2 pi)`` bit for bit, without the floating modulo (a library call, the larger part
    of binning a point into its column) for |x| < 4 pi, the azimuths of the sensor and the
    map's binning: one subtraction or addition there, exact as fmod's is (Sterbenz's lemma),
    and rounded as Python's sign fix-up rounds it."""
    if x >= 0.0:
        if x < TWO_PI:
            return x
        if x < 2.0 * TWO_PI:
            return x - TWO_PI
    elif x > -TWO_PI:
        return x + TWO_PI
    return x % TWO_PI


@numba.njit(cache=True, error_model='numpy')
def wrap_pi(x):
    """``x`` wrapped into [-pi, pi): ``(x + pi) % (2 pi) - pi``, bit for bit (see
    :func:`wrap_two_pi`)."""
    return wrap_two_pi(x + math.pi) - math.pi


@numba.njit(cache=True)
def beam_trig(spec):
    """``(cos, sin of the channels' elevations (channels,), cos, sin of the columns' azimuths
    (columns,), column step rad)``: what the sensor's ray casting and the map's beam geometry
    both take."""
    nch = int(spec[L_CHANNELS])
    ncol = int(spec[L_COLUMNS])
    step = column_step(spec)
    ce = np.empty(nch)
    se = np.empty(nch)
    for k in range(nch):
        el = channel_elevation(spec, k)
        ce[k] = math.cos(el)
        se[k] = math.sin(el)
    ca = np.empty(ncol)
    sa = np.empty(ncol)
    for j in range(ncol):
        ca[j] = math.cos(spec[L_HMIN] + j * step)
        sa[j] = math.sin(spec[L_HMIN] + j * step)
    return ce, se, ca, sa, step


VELODYNE_VLP16 = LidarSpec(channels=16, vertical_min_deg=-15.0, vertical_max_deg=15.0,
                           columns=1800, max_range_m=100.0)
"""A Velodyne VLP-16 ("Puck") as its datasheet gives it: 16 channels 2 deg apart over +-15 deg,
0.2 deg azimuth steps at 10 Hz (5-20 Hz), range up to 100 m, "up to +-3 cm (typical)" (the
same 0.03 m sigma). The default before the OS0-32; the map's velocity tracker was calibrated on
it (test_map_tracking flies it)."""

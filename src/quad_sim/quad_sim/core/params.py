"""The simulator node's parameters, declared once (:func:`apf_msgs_py.core.parameters.param`).

The simulator reads all of them at start-up: the world, the start, the rates and the stepping
mode make the simulation it runs, so a run-time set of any of them is refused (with that reason)
rather than accepted and ignored. The rate defaults are the loop's
(:data:`apf_msgs_py.core.rates.DEFAULT_RATES`, :data:`~apf_msgs_py.core.rates.CLOCK_RATE_HZ`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.core.rates import CLOCK_RATE_HZ, DEFAULT_RATES

DEFAULT_SCENARIO = 'demo'

# --- What ends a flight as CRASHED (stated bounds; quad_sim.core.dynamics applies them) -------

CRASH_SPEED_M_S = 1.0
"""Vertical speed, m/s, above which touching the ground is a crash rather than a landing (a
skid landing gear takes about this much; the issue's figure)."""
MAX_PHYSICAL_SPEED_M_S = 100.0
"""Speed, m/s, that no small quadrotor reaches (Corke's vehicle tops out near 20 m/s): above it
the state is not physical and the flight ends as CRASHED."""
MAX_PHYSICAL_BODY_RATE_RAD_S = 50.0
"""Body rate, rad/s (about 8 turns per second), above which the state is not physical."""


@dataclass(frozen=True)
class SimParams:
    """What the simulator node runs (every field a start-up-only parameter)."""

    scenario: str = param(
        DEFAULT_SCENARIO, description='built-in scenario name (demo, table_i..table_viii) or a '
        'scenario YAML path', runtime=False)
    test_id: int = param(
        0, 0, 2**31 - 1, 'id of the scenario test that gives the start (0: the first test)',
        runtime=False)
    start_position: tuple[float, ...] = param(
        (0.0,), description='[x, y, z] start in odom, m, overriding the test\'s start; any other '
        'length (the default [0.0]) keeps the test\'s', runtime=False)
    start_yaw_rad: float = param(0.0, -2.0 * math.pi, 2.0 * math.pi, 'start yaw, rad',
                                 runtime=False)
    physics_dt_s: float = param(
        DEFAULT_RATES.physics_dt_s, 1e-5, 0.1, 'physics (RK4) step, s; must divide the '
        'odometry period', runtime=False)
    odom_rate_hz: float = param(
        DEFAULT_RATES.control_rate_hz, 1.0, 2000.0, 'odometry rate (= controller rate), Hz',
        runtime=False)
    real_time_factor: float = param(
        1.0, 0.01, 100.0, 'real-time mode: simulated s per wall s', runtime=False)
    lockstep: bool = param(
        False, description='fast mode: advance when the controller has answered each odometry',
        runtime=False)
    lockstep_resend_s: float = param(
        0.05, 0.001, 10.0, 'lockstep: wall s without an answer before the odometry is sent '
        'again, s', runtime=False)
    lockstep_min_subscribers: int = param(
        1, 1, 100, 'lockstep: simulated time starts when this many subscribers listen to '
        'odometry', runtime=False)
    obstacle_rate_hz: float = param(
        10.0, 0.1, 1000.0, 'republish rate of the obstacles while they move, Hz of simulated '
        'time', runtime=False)
    clock_rate_hz: float = param(
        CLOCK_RATE_HZ, 1.0, 2000.0, 'rate of /clock, Hz of simulated time; at most '
        'odom_rate_hz', runtime=False)
    esc_timeout_s: float = param(
        0.1, 0.001, 10.0, 'real time: simulated s without a rotor command after which the '
        'rotors are commanded to 0 rad/s, as a real ESC stops a motor whose signal is lost '
        '(armed by the first command)', runtime=False)
    real_time_answer_wait_s: float = param(
        0.5, 0.001, 10.0, 'real time: wall s a tick waits for the controller\'s answer to the '
        'last odometry before the simulation goes on without it (the controller is then taken '
        'for gone, and esc_timeout_s applies)', runtime=False)
    lidar_enabled: bool = param(
        False, description='simulate the LiDAR (lidar.* parameters) and publish each scan on '
        'points (sensor_msgs/PointCloud2, base_link)', runtime=False)
    motor_time_constant_s: float = param(
        0.0, 0.0, 10.0, 'first-order motor lag of the simulated vehicle, s (0: none)',
        runtime=False)

    def __post_init__(self) -> None:
        check_declared(self)
        if not self.clock_rate_hz <= self.odom_rate_hz:
            raise ValueError(f'clock_rate_hz must lie in [1, odom_rate_hz={self.odom_rate_hz:g}], '
                             f'got {self.clock_rate_hz!r}')
        if abs(self.substeps * self.physics_dt_s - self.odom_period_s) > 1e-9:
            raise ValueError(f'physics_dt_s {self.physics_dt_s} must divide the odometry period '
                             f'{self.odom_period_s} s')

    @property
    def odom_period_s(self) -> float:
        """Simulated time between two odometry messages, s."""
        return 1.0 / self.odom_rate_hz

    @property
    def substeps(self) -> int:
        """Physics steps per odometry period."""
        return max(1, round(self.odom_period_s / self.physics_dt_s))

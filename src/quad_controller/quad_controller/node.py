"""The controller node: velocity setpoint + odometry in, rotor speeds out.

Subscribes ``cmd_vel`` (geometry_msgs/TwistStamped, world ``odom`` frame) and ``odom``; answers
every odometry message with one ``cmd_rotor_speeds`` (sensor_msgs/JointState) stamped with that
odometry's stamp, so the controller runs at the odometry rate and the simulator can run in
lockstep with it.

Lockstep with the planner (``lockstep_setpoint_period_s`` > 0, set by the launcher in fast mode
to the planner's period): after a setpoint stamped ``t``, the odometry stamped ``t + period`` is
answered only once the setpoint stamped with it has come, so the controller acts at each
planning instant on the planner's answer to that very state, as the in-process runner does,
whatever the processes' speeds. Without it (real time), the controller uses the latest setpoint
and a slow planner acts a step or more late, as on a vehicle. The wait lasts as long as the
planner is alive (a publisher on ``cmd_vel`` matched), however slow the machine, so a fast flight
is the in-process flight under any load. A planner that is gone (no publisher left: it exited,
or DDS dropped a killed process at the end of its lease, 5 s in this project's Fast DDS profile)
is a fault: the odometry is answered without it, the controller says so and counts it
(:attr:`QuadControllerNode.lockstep_fallbacks`, logged as ``lockstep fallback N``), then holds
after ``setpoint_timeout_s``.

Setpoint watchdog: time is odometry time (the simulator's clock, whatever its real-time factor).
If no valid setpoint has arrived for ``setpoint_timeout_s``, the controller holds position and
says so once; it resumes when setpoints come back. The point it holds is where the vehicle
comes to rest braking at its acceleration limit (:func:`braking_point`), so a vehicle that loses
its planner at 2 m/s stops without overshooting and coming back. Before the first setpoint it
holds where it starts.

Stale odometry: when no odometry has come for ``odom_timeout_s`` wall seconds (simulated time
stops with the simulator, so this watchdog runs on the steady clock), the controller says so once
and, having no state, sends nothing; when odometry returns it says so once and starts afresh
(no setpoint, no hold point and no yaw reference from before: a restarted simulator starts its
time again), holding where it is until the planner's next setpoint.

One driver per input: ``odom`` and ``cmd_vel`` may each have one publisher
(:class:`~apf_msgs_py.hot_path.HotPath`, ``exclusive``). With two on ``odom`` (two simulators),
no odometry is acted on (a state cannot be attributed; no rotor command is sent, and the
simulator's ESC timeout spins the rotors down). With two on ``cmd_vel``, it says so at once and
acts only on setpoints it can attribute (:class:`~apf_msgs_py.hot_path.CommandAttribution`):
valid, stamped later than the last setpoint it took (a planner stamps each setpoint with the
odometry of its planning instant, one setpoint per instant) and in its publisher's sequence.
Invalid setpoints (a hostile flood) are refused as always and change nothing; two valid
setpoints with one stamp, or out of sequence, prove two planners, and the controller holds
position (braking point) until one publisher is left.

Rotors off: ``rotors_enabled`` (std_msgs/Bool, latched, from the vehicle's planner) False
answers every odometry with 0 rad/s on every rotor from the next odometry on (an emergency
stop: the vehicle falls; a landing's touchdown: the rotors idle), said once; True flies again,
from the planner's setpoints (the yaw reference taken afresh). The controller starts with its
rotors on, so a graph that never sends it flies as before.

Parameters (:data:`PARAMETERS`, each declared once in its dataclass): ``gains.*`` and
``vehicle.*`` change at run time; ``setpoint_timeout_s``, ``lockstep_setpoint_period_s`` and
``odom_timeout_s`` are read at start-up only.
"""

from __future__ import annotations

from collections import deque
import sys
import time
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from apf_msgs_py import conversions as conv
from apf_msgs_py import names, qos, serialized
from apf_msgs_py.core.rates import DEFAULT_RATES
from apf_msgs_py.core.vehicle import IPSI, ROTOR_SPEEDS
from apf_msgs_py.diagnostics import Diagnostics, refused_values
from apf_msgs_py.hot_path import CommandAttribution, HotPath, spin_hot_path
from apf_msgs_py.lifecycle import LifecycleParams, ManagedNode
from apf_msgs_py.runtime import dataclass_update, run_node, set_result
from apf_msgs_py.throttled_log import ThrottledLog, reason_key
from quad_controller.core.controller import braking_point, control, hold_position_setpoint
from quad_controller.core.params import ControllerNodeParams, ControllerParams, VehicleModel

GAINS_PREFIX = 'gains'
VEHICLE_PREFIX = 'vehicle'
PARAMETERS = ((GAINS_PREFIX, ControllerParams), (VEHICLE_PREFIX, VehicleModel),
              ('', ControllerNodeParams), ('', LifecycleParams))
"""The node's parameters: (prefix, the dataclass that declares them)."""
# Wall seconds between two looks of the stale-odometry watchdog.
WATCHDOG_PERIOD_S = 0.02
# Setpoint arrivals kept for the timeliness report (the most recent ones).
SETPOINT_SAMPLES = 100_000
ROTORS_STOPPED = np.zeros(4)


class QuadControllerNode(ManagedNode):
    """Thin ROS wrapper of :mod:`quad_controller.core.controller`."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(names.CONTROLLER_NODE, **node_kwargs)
        self._gains = self.declare_params(ControllerParams, GAINS_PREFIX)
        self._vehicle = self.declare_params(VehicleModel, VEHICLE_PREFIX)
        self._gains_array = self._gains.as_array()
        self._vehicle_array = self._vehicle.as_array()
        own = self.declare_params(ControllerNodeParams)
        self._timeout_s = own.setpoint_timeout_s
        self._sync_ns = round(1e9 * own.lockstep_setpoint_period_s)
        self._odom_timeout_ns = round(1e9 * own.odom_timeout_s)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._expect_ns: int | None = None   # lockstep: stamp of the setpoint awaited next
        # lockstep: the odometry held back for its setpoint (stamp, wall ns it came, bytes)
        self._waiting: tuple[int, int, bytes] | None = None
        self.lockstep_fallbacks = 0            # lockstep: odometry answered without the planner
        self._last_odom_wall_ns: int | None = None
        self._odom_stale = False
        self._setpoint_publishers_conflict = False  # several publishers on cmd_vel: attribute
        self._setpoint_conflict = False        # two planners proven: hold
        self._rotors_off = False               # rotors_enabled False: 0 rad/s on every rotor

        # (velocity (3,) m/s, yaw rate rad/s)
        self._command: tuple[np.ndarray, float] = (np.zeros(3), 0.0)
        self._setpoint_t_s: float | None = None   # odometry time of the last valid setpoint
        self._setpoint_fresh = False              # a setpoint arrived since the last odometry
        self._hold: np.ndarray | None = None      # position being held, None while tracking
        self._yaw_ref: float | None = None
        self._last_t_s: float | None = None
        self._last_error = ''
        # Refused setpoints and odometry: a line a second per reason at most, counted.
        self._refusals = ThrottledLog(self.get_logger().error)
        # Each valid setpoint's (stamp ns, stamp of the odometry last answered when it came)
        self._arrivals: deque[tuple[int, int]] = deque(maxlen=SETPOINT_SAMPLES)
        self._last_answered_ns: int | None = None

        # /diagnostics (apf_msgs_py.diagnostics): rates in odometry time.
        self._diagnostics = Diagnostics(
            self, now_s=lambda: self._last_t_s or 0.0, state=self._diagnostic_state,
            values=self._diagnostic_values)
        setpoint_hz = 1.0 / own.lockstep_setpoint_period_s if own.lockstep_setpoint_period_s \
            else DEFAULT_RATES.plan_rate_hz
        self._odom_stream = self._diagnostics.stream('odometry', DEFAULT_RATES.control_rate_hz)
        self._setpoint_stream = self._diagnostics.stream('setpoints', setpoint_hz,
                                                         from_start=False)
        self._rotor_stream = self._diagnostics.stream('rotor commands',
                                                      DEFAULT_RATES.control_rate_hz)
        self._rotor_writer = serialized.JointStateWriter()
        self._rotor_pub = self.create_publisher(JointState, names.CMD_ROTOR_SPEEDS, qos.COMMAND)
        # The control loop (odometry in, rotor speeds out) and the setpoints it follows are
        # served on one thread, apart from rclpy's executor (see apf_msgs_py.hot_path).
        self.hot_path = HotPath(self, period_s=WATCHDOG_PERIOD_S, on_period=self._watch_odom)
        self._cmd_vel_sub = self.hot_path.subscribe(
            TwistStamped, names.CMD_VEL, self._on_cmd_vel, qos.COMMAND, exclusive=True,
            attributed=True, on_conflict=self._on_setpoint_conflict)
        self._attribution = CommandAttribution(self.hot_path, self._cmd_vel_sub.topic_name)
        # Odometry and rotor commands travel as serialized bytes (apf_msgs_py.serialized): the
        # message objects cost most of a lockstep period.
        self.hot_path.subscribe(Odometry, names.ODOM, self._on_odom, qos.STATE, raw=True,
                                exclusive=True)
        self.hot_path.subscribe(Bool, names.ROTORS_ENABLED, self._on_rotors_enabled,
                                qos.LATCHED)
        self.start_lifecycle()
        self.get_logger().info(f'setpoint timeout {self._timeout_s:g} s, odometry timeout '
                               f'{own.odom_timeout_s:g} s wall')

    # --- lifecycle (apf_msgs_py.lifecycle) ---------------------------------------------------

    def configure(self) -> None:
        self._warm_up()

    def deactivate(self) -> None:
        """No rotor command goes out (in lockstep the simulator waits; in real time its ESC
        timeout stops the rotors); the odometry held back for a setpoint is dropped."""
        self._waiting = None

    def _warm_up(self) -> None:
        """Compile (or load from Numba's cache) the kernels before the first odometry, so the
        first rotor command in real time is not seconds late."""
        state = np.zeros(16)
        state[ROTOR_SPEEDS] = 1.0
        braking_point(self._gains_array, state)
        hold_position_setpoint(self._gains_array, state, np.zeros(3))
        control(self._gains_array, self._vehicle_array, state, np.zeros(3), 0.0, 0.0, 0.004)

    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        try:
            command = conv.velocity_from_twist(msg, conv.MAX_SETPOINT_SPEED_M_S,
                                               conv.MAX_SETPOINT_YAW_RATE_RAD_S)
        except ValueError as exc:
            kept = np.round(self._command[0], 3).tolist()
            self._refusals.refuse(names.CMD_VEL, reason_key(str(exc)),
                                  f'setpoint refused: {exc}; keeping {kept} m/s')
            return
        stamp_ns = conv.stamp_to_ns(msg.header.stamp)
        if self._setpoint_publishers_conflict and not self._setpoint_attributed(stamp_ns):
            return
        self._attribution.acted(stamp_ns)
        self._setpoint_stream.tick()
        self._command = command
        self._setpoint_fresh = True
        self._arrivals.append((stamp_ns, -1 if self._last_answered_ns is None
                               else self._last_answered_ns))
        if self._sync_ns:
            self._expect_ns = stamp_ns + self._sync_ns
            waiting = self._waiting
            if waiting is not None and waiting[0] <= stamp_ns:
                self._waiting = None
                self._answer(waiting[2])  # the setpoint it waited for

    def _on_rotors_enabled(self, msg: Bool) -> None:
        off = not msg.data
        if off == self._rotors_off:
            return
        self._rotors_off = off
        if off:
            self.get_logger().error('ROTORS OFF (rotors_enabled false): 0 rad/s on every '
                                    'rotor until they are enabled again')
        else:
            self._yaw_ref = None  # the yaw the vehicle has now
            self.get_logger().warning('rotors enabled again: following the setpoints')

    def _on_setpoint_conflict(self, conflict: bool) -> None:
        """Several publishers on cmd_vel (True: setpoints are attributed from now on), or one
        again (False: the hold for two planners, if any, ends)."""
        self._setpoint_publishers_conflict = conflict
        if not conflict:
            self._setpoint_conflict = False
            self._attribution.reset()

    def _setpoint_attributed(self, stamp_ns: int) -> bool:
        """Several publishers on cmd_vel: whether a valid setpoint stamped ``stamp_ns`` is this
        controller's planner's; two planners proven, it holds from then on."""
        ok, proof = self._attribution.attribute(stamp_ns)
        if proof:
            self._setpoint_conflict = True
            self.get_logger().error(
                f'two planners drive this vehicle ({proof}); holding until one publisher is '
                f'left on {self._attribution.topic}')
            self._expect_ns = None
            waiting, self._waiting = self._waiting, None
            if waiting is not None:
                self._answer(waiting[2])
        return ok

    def _watch_odom(self) -> None:
        """Steady clock: say once that odometry is stale (no rotor command goes out without
        it). Not while an odometry waits for the planner in lockstep: then the planner is late,
        and the simulator waits for this controller."""
        last = self._last_odom_wall_ns
        if last is None or self._odom_stale or self._waiting is not None or not self.active:
            return
        if time.monotonic_ns() - last >= self._odom_timeout_ns:
            self._odom_stale = True
            t = 'none yet' if self._last_t_s is None else f'the last at t={self._last_t_s:.3f} s'
            self.get_logger().error(
                f'odometry stale: none for {self._odom_timeout_ns * 1e-9:g} s wall ({t}); no '
                'rotor command until it returns')

    def _diagnostic_state(self) -> str:
        return 'STALE' if self._odom_stale else 'ROTORS_OFF' if self._rotors_off else \
            'HOLDING' if self._hold is not None else 'TRACKING'

    def _diagnostic_values(self) -> list[tuple[str, str]]:
        """The controller's status on /diagnostics: lockstep answers without the planner's
        setpoint (deadline misses), refused messages by input."""
        out = [('deadline_misses', str(self.lockstep_fallbacks)),
               ('rotors', 'off' if self._rotors_off else 'on')]
        out += refused_values(self._refusals.counts)
        return out

    def _on_odom(self, data: bytes) -> None:
        self._odom_stream.tick()
        if not self.active:
            return  # inactive (lifecycle): no rotor command
        # The watchdog is armed once simulated time runs (a stamp after 0): the simulator's
        # first odometry goes out before its loop starts, seconds earlier on a loaded machine.
        if self._last_odom_wall_ns is not None or serialized.stamp_ns(data):
            self._last_odom_wall_ns = time.monotonic_ns()
        if self._odom_stale:
            self._odom_returned(data)
        if self._expect_ns is not None and self._held_back(data):
            return
        self._answer(data)

    def _odom_returned(self, data: bytes) -> None:
        """Odometry after a stale spell: say so once. A simulator that started again (its
        time went back) is answered afresh, forgetting what came before; one that only paused
        (a loaded machine) is answered as if nothing happened, so a fast flight stays the
        in-process flight whatever the load."""
        self._odom_stale = False
        t_ns = serialized.stamp_ns(data)
        restarted = t_ns is not None and self._last_t_s is not None and \
            t_ns * 1e-9 < self._last_t_s
        at = '' if t_ns is None else f' at t={t_ns * 1e-9:.3f} s'
        if not restarted:
            self.get_logger().warning(f'odometry back{at}')
            return
        self.get_logger().warning(f'odometry back{at}, its time started again: starting '
                                  'afresh, holding until the next setpoint')
        self._expect_ns = self._waiting = None
        self._setpoint_t_s = self._hold = self._yaw_ref = self._last_t_s = None
        self._attribution.forget()
        self._setpoint_fresh = False

    def _held_back(self, data: bytes) -> bool:
        """Lockstep: whether this odometry waits for the setpoint of its planning instant (the
        simulator sends it again while nobody answers, which brings it back here)."""
        assert self._expect_ns is not None
        t_ns = serialized.stamp_ns(data)
        if t_ns is None or t_ns < self._expect_ns:
            return False
        if self._setpoint_conflict:
            return False  # holding: no setpoint can be attributed
        if self._cmd_vel_sub.get_publisher_count() >= 1:
            self._waiting = (t_ns, time.monotonic_ns(), data)
            return True  # the planner is alive: its setpoint will come, however late
        self.lockstep_fallbacks += 1
        self.get_logger().error(
            f'lockstep fallback {self.lockstep_fallbacks}: the planner is gone (no publisher on '
            f'{self._cmd_vel_sub.topic_name}); t={t_ns * 1e-9:.3f} s answered without its '
            f'setpoint, holding after {self._timeout_s:g} s')
        self._expect_ns = self._waiting = None
        return False

    def _answer(self, data: bytes) -> None:
        try:
            t_ns, state = serialized.state_from_serialized_odometry(data)
        except ValueError as exc:
            self._refusals.refuse(names.ODOM, reason_key(str(exc)),
                                  f'odometry refused, no rotor command sent: {exc}')
            return
        self._last_answered_ns = t_ns
        t_s = t_ns * 1e-9
        dt_s = 0.0 if self._last_t_s is None else max(0.0, t_s - self._last_t_s)
        self._last_t_s = t_s
        if self._yaw_ref is None:
            self._yaw_ref = float(state[IPSI])
        if self._setpoint_fresh:
            self._setpoint_fresh = False
            self._setpoint_t_s = t_s
            if self._hold is not None:
                self._hold = None
                self.get_logger().info(f'setpoints resumed at t={t_s:.2f} s')
        if self._rotors_off:
            self._rotor_pub.publish(self._rotor_writer.write(ROTORS_STOPPED, t_ns))
            self._rotor_stream.tick()
            return
        stale = self._setpoint_t_s is None or t_s - self._setpoint_t_s > self._timeout_s
        if (stale or self._setpoint_conflict) and self._hold is None:
            self._hold = braking_point(self._gains_array, state)
            why = 'no setpoint yet' if self._setpoint_t_s is None else \
                f'no setpoint for {self._timeout_s:g} s' if stale else \
                f'two planners publish on {self._cmd_vel_sub.topic_name}'
            self.get_logger().warning(
                f'{why}: holding position {np.round(self._hold, 3).tolist()} at t={t_s:.2f} s')
        if self._hold is not None:
            v_sp = hold_position_setpoint(self._gains_array, state, self._hold)
            yaw_rate_sp = 0.0
        else:
            v_sp, yaw_rate_sp = self._command
        speeds, self._yaw_ref = control(self._gains_array, self._vehicle_array, state, v_sp,
                                        yaw_rate_sp, self._yaw_ref, dt_s)
        if not np.all(np.isfinite(speeds)):
            self._log_error_once(f'non-finite rotor speeds {speeds.tolist()} not sent')
            return
        self._rotor_pub.publish(self._rotor_writer.write(speeds, t_ns))
        self._rotor_stream.tick()

    def _log_error_once(self, text: str) -> None:
        if text != self._last_error:
            self.get_logger().error(text)
            self._last_error = text

    def setpoint_report(self) -> str:
        """How many setpoints came in time: the share of planning instants (from the first
        setpoint to the last, at the planner's period, the most common step between setpoint
        stamps) whose setpoint arrived before the controller answered the odometry of the next
        instant, i.e. within one planner period of odometry time. Refusals are counted too."""
        refused = ', '.join(f'{k} {v}' for k, v in sorted(self._refusals.counts.items()))
        refused = f'refused: {refused or "none"}'
        stamps = sorted({s for s, _ in self._arrivals})
        if len(stamps) < 2:
            return f'setpoints: too few to judge; {refused}'
        steps, counts = np.unique(np.diff(stamps), return_counts=True)
        period_ns = int(steps[np.argmax(counts)])
        instants = (stamps[-1] - stamps[0]) // period_ns + 1
        first: dict[int, int] = {}
        for stamp, answered in self._arrivals:
            first.setdefault(stamp, answered)
        on_time = sum(1 for stamp, answered in first.items() if answered < stamp + period_ns)
        return (f'setpoints: instants={instants} on_time={on_time} '
                f'on_time_pct={100.0 * on_time / instants:.2f} period={period_ns * 1e-6:.1f} ms; '
                f'{refused}')

    def destroy_node(self) -> None:
        """Report the setpoints' timeliness before going (to stderr: ``/rosout`` may already be
        gone)."""
        print(f'[quad_controller] {self.setpoint_report()}', file=sys.stderr, flush=True)
        super().destroy_node()

    def _on_set_parameters(self, params: list[Parameter]):  # noqa: ANN202 (rclpy result type)
        gains, reason = dataclass_update(self._gains, GAINS_PREFIX, params)
        if gains is None:
            return set_result(reason)
        vehicle, reason = dataclass_update(self._vehicle, VEHICLE_PREFIX, params)
        if vehicle is None:
            return set_result(reason)
        self._gains, self._gains_array = gains, gains.as_array()
        self._vehicle, self._vehicle_array = vehicle, vehicle.as_array()
        return set_result('')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``quad_controller_node``."""
    run_node(QuadControllerNode, args, spin=spin_hot_path)


if __name__ == '__main__':
    main()

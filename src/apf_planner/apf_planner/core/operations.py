"""The vehicle's state machine: what the planner flies toward, and the operator's commands.

One :class:`Operations` per vehicle, in its planner (the node that owns the goal and the field;
docs/reference/services.md says why not a node of its own). It holds the mode and the targets;
the node plans toward :attr:`Operations.target` with the same field as a goal, feeds it the
vehicle's state and answers the ``std_srvs/Trigger`` services with what the commands return.

Modes (:class:`Mode`) and what the planner flies in each:

- ``LANDED``: on the ground, no target (at start the controller holds the start as before; after
  a landing or an emergency stop the rotors are off);
- ``TAKING_OFF``: toward the take-off point (``takeoff.height_m`` above the ground), then
  ``HOVERING`` there;
- ``FLYING``: toward the goal, or the mission's waypoint; each waypoint reached by the progress
  rule (:mod:`apf_msgs_py.core.progress`) moves on to the next, the last is held (``HOVERING``);
- ``HOVERING``: toward the hover point (the reached goal, the take-off point, or where the
  vehicle brakes to after ``cancel``); none before the first command (the controller holds);
- ``HOLDING``: toward the braking point of the ``hold``, keeping what was flown, which
  ``resume`` continues;
- ``LANDING``: down at no more than ``land.speed_m_s`` over the point where it brakes to, then
  ``LANDED`` (rotors off) at touchdown;
- ``EMERGENCY``: rotors off at once (the vehicle falls); only ``takeoff`` from the ground leaves
  it;
- ``CRASHED``: the simulator says so; nothing leaves it.

Every command answers at once: ``(success, message)``, the message saying what happens or why
not; a refused command changes nothing. Invariants: a target exists in ``TAKING_OFF``,
``FLYING`` and ``HOLDING``; ``waypoints`` is empty outside ``FLYING`` and ``HOLDING`` (held
flight); the rotors are off exactly in ``EMERGENCY``, ``CRASHED`` and ``LANDED`` after a landing.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.core.vehicle import POSITION, VELOCITY

TAKEOFF_PREFIX = 'takeoff'
LAND_PREFIX = 'land'
TOUCHDOWN_SPEED_M_S = 0.1
"""Below this speed within ``TOUCHDOWN_HEIGHT_M`` of the ground, a landing has touched down
(when no simulator says LANDED first)."""
TOUCHDOWN_HEIGHT_M = 0.02
MAX_WAYPOINTS = 1000
"""Longest mission accepted (waypoints)."""


class Mode(Enum):
    """The vehicle's state (``vehicle_state`` on ``planner_status``, with the planner's own
    STUCK, STALE and CONFLICT on top)."""

    LANDED = 'LANDED'
    TAKING_OFF = 'TAKING_OFF'
    HOVERING = 'HOVERING'
    FLYING = 'FLYING'
    HOLDING = 'HOLDING'
    LANDING = 'LANDING'
    EMERGENCY = 'EMERGENCY'
    CRASHED = 'CRASHED'


AIRBORNE = frozenset({Mode.TAKING_OFF, Mode.HOVERING, Mode.FLYING, Mode.HOLDING, Mode.LANDING})


@dataclass(frozen=True)
class TakeoffParams:
    """``takeoff.*``: where ``takeoff`` climbs to."""

    height_m: float = param(1.0, 0.1, 100.0, 'takeoff climbs to this height above the ground, '
                            'm (at least the safety radius robust_safety_radius_m)')
    """m above ``workspace.ground_z_m``."""

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class LandParams:
    """``land.*``: how ``land`` descends."""

    speed_m_s: float = param(0.5, 0.05, 0.9, 'land descends at most this fast, m/s (under '
                             'the simulator\'s 1 m/s crash speed)')
    """m/s, below the crash speed (``quad_sim.core.params.CRASH_SPEED_M_S``)."""

    def __post_init__(self) -> None:
        check_declared(self)


def braking_point(state: np.ndarray, decel_m_s2: float) -> np.ndarray:
    """Where the vehicle at ``state`` (the ``I*`` layout) comes to rest braking at
    ``decel_m_s2`` on each axis group (horizontal, vertical), ENU m (3,)."""
    p, v = state[POSITION], state[VELOCITY]
    out = p.copy()
    vh = float(np.hypot(v[0], v[1]))
    out[:2] += v[:2] * vh / (2.0 * decel_m_s2)
    out[2] += v[2] * abs(v[2]) / (2.0 * decel_m_s2)
    return out


def _fmt(p: np.ndarray) -> str:
    return '[' + ', '.join(f'{x:.2f}' for x in p) + ']'


class Operations:
    """The mode, the targets and the commands of one vehicle (see the module docstring).

    ``landed``: the vehicle starts on the ground (the simulator's first ``sim_status``).
    """

    def __init__(self, landed: bool = False) -> None:
        self.mode = Mode.LANDED if landed else Mode.HOVERING
        self.waypoints: list[np.ndarray] = []
        """The goal (one waypoint) or the mission being flown, in order."""
        self.index = 0
        """The waypoint flown toward (0-based)."""
        self.point: np.ndarray | None = None
        """The take-off, hover or hold point, or the landing point (its x, y)."""
        self.rotors_off = False
        self._held: Mode | None = None
        self._held_point: np.ndarray | None = None
        self.on_ground = landed
        """The simulator's last word: on the ground (LANDED)."""

    # --- what to fly -------------------------------------------------------------------------

    @property
    def target(self) -> np.ndarray | None:
        """What the field flies toward now (None: nothing; LANDING has its own descent)."""
        if self.mode is Mode.FLYING:
            return self.waypoints[self.index]
        if self.mode in (Mode.TAKING_OFF, Mode.HOVERING, Mode.HOLDING):
            return self.point
        return None

    @property
    def goal(self) -> np.ndarray | None:
        """The waypoint being flown or held (the goal of ``planner_status``), else None."""
        if self.waypoints and self.mode in (Mode.FLYING, Mode.HOLDING, Mode.HOVERING):
            return self.waypoints[self.index]
        return None

    @property
    def judged(self) -> bool:
        """Whether the progress rule judges the target now (a goal or waypoint being flown, a
        take-off, or a reached goal hovered over)."""
        return self.mode in (Mode.FLYING, Mode.TAKING_OFF) or (
            self.mode is Mode.HOVERING and self.goal is not None)

    # --- inputs ------------------------------------------------------------------------------

    def fly(self, waypoints: list[np.ndarray]) -> str:
        """A goal (one waypoint) or a mission: '' when taken (it replaces what was flown), else
        why not."""
        if self.mode is Mode.CRASHED:
            return 'the vehicle has crashed'
        if self.mode is Mode.EMERGENCY:
            return 'emergency stop: rotors off until takeoff from the ground'
        if not waypoints or len(waypoints) > MAX_WAYPOINTS:
            return f'a mission has 1 to {MAX_WAYPOINTS} waypoints, got {len(waypoints)}'
        self.waypoints = [np.asarray(w, dtype=np.float64) for w in waypoints]
        self.index = 0
        self.mode = Mode.FLYING
        self._held = self._held_point = None
        self.rotors_off = False
        return ''

    def reached(self) -> bool:
        """The progress rule says the target is reached; True when a next waypoint follows
        (then :attr:`target` is it)."""
        if self.mode is Mode.TAKING_OFF:
            self.mode = Mode.HOVERING
        elif self.mode is Mode.FLYING:
            if self.index + 1 < len(self.waypoints):
                self.index += 1
                return True
            self.point = self.waypoints[self.index]
            self.mode = Mode.HOVERING
        return False

    def sim_state(self, state: str) -> str:
        """The simulator's ``sim_status`` state (FLYING, LANDED, CRASHED); a line to log when
        it changes the mode ('' otherwise)."""
        self.on_ground = state == 'LANDED'
        if state == 'CRASHED' and self.mode is not Mode.CRASHED:
            self._drop()
            self.mode, self.rotors_off = Mode.CRASHED, True
            return 'CRASHED (sim_status): every command refused but emergency_stop'
        if self.on_ground and self.mode is Mode.LANDING:
            return self.touchdown()
        if self.on_ground and self.mode is Mode.HOVERING and self.point is None \
                and not self.waypoints:
            self.mode = Mode.LANDED  # the start on the ground, before any command
        return ''

    def state(self, state: np.ndarray, ground_z_m: float) -> str:
        """Each odometry state planned on: a landing touches down at rest on the ground even
        where no simulator says so; a line to log when the mode changes ('' otherwise)."""
        if self.mode is Mode.LANDING and state[POSITION][2] <= ground_z_m + TOUCHDOWN_HEIGHT_M \
                and float(np.linalg.norm(state[VELOCITY])) < TOUCHDOWN_SPEED_M_S:
            return self.touchdown()
        return ''

    def touchdown(self) -> str:
        self.mode, self.rotors_off, self.point = Mode.LANDED, True, None
        return 'LANDED: touchdown, rotors off'

    # --- commands: (success, message) --------------------------------------------------------

    def takeoff(self, state: np.ndarray | None, ground_z_m: float,
                height_m: float) -> tuple[bool, str]:
        if state is None:
            return False, 'no odometry yet: nothing to take off'
        if self.mode is Mode.CRASHED:
            return False, 'the vehicle has crashed: it cannot take off'
        if self.mode is Mode.EMERGENCY and not self.on_ground:
            return False, ('emergency stop: the vehicle is still falling; take off once it '
                           'is on the ground')
        if self.mode in AIRBORNE:
            return False, f'already airborne ({self.mode.value}): takeoff is from the ground'
        p = state[POSITION]
        self._drop()
        self.point = np.array([p[0], p[1], ground_z_m + height_m])
        self.mode, self.rotors_off = Mode.TAKING_OFF, False
        return True, f'taking off to {_fmt(self.point)} ({height_m:g} m above the ground)'

    def land(self, state: np.ndarray | None, decel_m_s2: float,
             speed_m_s: float) -> tuple[bool, str]:
        if self.mode is Mode.LANDING:
            return True, 'already landing'
        if self.mode is not Mode.HOVERING and self.mode not in AIRBORNE:
            return False, {Mode.LANDED: 'already landed',
                           Mode.EMERGENCY: 'emergency stop: rotors off, nothing to land',
                           Mode.CRASHED: 'the vehicle has crashed'}[self.mode]
        if state is None:
            return False, 'no odometry yet'
        dropped = self._drop()
        self.point = braking_point(state, decel_m_s2)
        self.mode = Mode.LANDING
        return True, (f'landing at [{self.point[0]:.2f}, {self.point[1]:.2f}] at most '
                      f'{speed_m_s:g} m/s{dropped}')

    def hold(self, state: np.ndarray | None, decel_m_s2: float) -> tuple[bool, str]:
        if self.mode is Mode.HOVERING:
            where = '' if self.point is None else f' at {_fmt(self.point)}'
            return True, f'already hovering{where}'
        if self.mode is Mode.HOLDING and self.point is not None:
            return True, f'already holding at {_fmt(self.point)}'
        if self.mode not in AIRBORNE:
            return False, f'{self.mode.value}: nothing to hold'
        if state is None:
            return False, 'no odometry yet'
        self._held, self._held_point = self.mode, self.point
        self.point = braking_point(state, decel_m_s2)
        self.mode = Mode.HOLDING
        after = f'the flight to {_fmt(self.waypoints[self.index])}' if self.waypoints else \
            {Mode.TAKING_OFF: 'the take-off', Mode.LANDING: 'the landing'}.get(self._held, '')
        return True, f'holding at {_fmt(self.point)}; resume continues {after}'

    def resume(self) -> tuple[bool, str]:
        if self.mode is not Mode.HOLDING or self._held is None:
            return False, f'nothing to resume ({self.mode.value}, nothing held)'
        self.mode, self.point = self._held, self._held_point
        self._held = self._held_point = None
        what = {Mode.FLYING: f'to {_fmt(self.waypoints[self.index])}' if self.waypoints else '',
                Mode.TAKING_OFF: 'the take-off', Mode.LANDING: 'the landing'}[self.mode]
        return True, f'resuming {what}'.rstrip()

    def cancel(self, state: np.ndarray | None, decel_m_s2: float) -> tuple[bool, str]:
        busy = self.mode in (Mode.FLYING, Mode.TAKING_OFF, Mode.HOLDING, Mode.LANDING) or (
            self.mode is Mode.HOVERING and self.waypoints)
        if not busy:
            return False, f'nothing to cancel ({self.mode.value})'
        if state is None:
            return False, 'no odometry yet'
        dropped = self._drop() or f' ({self.mode.value.lower()} cancelled)'
        self.point = braking_point(state, decel_m_s2)
        self.mode = Mode.HOVERING
        return True, f'hovering at {_fmt(self.point)}{dropped}'

    def emergency_stop(self) -> tuple[bool, str]:
        if self.mode is Mode.CRASHED:
            return True, 'the vehicle has crashed; rotors stay off'
        self._drop()
        self.mode, self.rotors_off, self.point = Mode.EMERGENCY, True, None
        return True, ('EMERGENCY STOP: rotors to 0 rad/s now, the vehicle falls; only takeoff '
                      'from the ground leaves it')

    def _drop(self) -> str:
        """Forget the goal or mission and what a hold kept; what was dropped, for a message."""
        dropped = ''
        if self.waypoints:
            n = len(self.waypoints)
            dropped = (f'; goal {_fmt(self.waypoints[0])} dropped' if n == 1 else
                       f'; mission of {n} waypoints dropped at {self.index + 1}')
        self.waypoints, self.index = [], 0
        self._held = self._held_point = None
        return dropped

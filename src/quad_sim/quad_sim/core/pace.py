"""Real-time pacing of the simulator: never ahead of the controller, and saying so.

In real time the simulator ticks every ``odometry period / real_time_factor`` wall seconds. At a
factor the machine cannot sustain, a free-running simulator integrates on with rotor commands
that answer odometry several periods old (``launch.py --rtf 8`` answered 1,081 of about 15,000
odometry messages and flew the vehicle 3 km away). :class:`RealTimePace` decides, at each tick,
whether the physics may advance:

- once the controller has answered an odometry message (before that, at start-up, the simulator
  runs as it always did, so that a graph still discovering itself is not stopped), a tick whose
  odometry is not answered yet waits for the answer (the node advances as soon as it comes), so
  the achieved factor drops to what the graph sustains, as Gazebo's real-time factor drops under
  load;
- a tick waits at most ``answer_wait_s`` wall seconds since the last answer: a controller that is
  gone (killed, hung) does not stop physics, the simulation goes on at the target factor and the
  ESC timeout (``esc_timeout_s``) spins the rotors down.

It measures the achieved factor (simulated over wall time) over windows of ``window_s`` wall
seconds and reports when it falls below ``tolerance`` of the target, when it changes by more than
a fifth while below, and when the target is sustained again.

Pure Python on integer nanoseconds (no rclpy, no clock of its own): the node passes the steady
clock's time, and tests pass any.
"""

from __future__ import annotations

from dataclasses import dataclass

WINDOW_S = 2.0
"""Wall seconds over which the achieved factor is measured and reported."""
TOLERANCE = 0.9
"""An achieved factor below this share of the target is reported as not sustained."""
REPORT_CHANGE = 0.2
"""While not sustained, a new report when the achieved factor changed by this share."""


@dataclass
class PaceReport:
    """A change worth saying: the achieved factor over the last window."""

    target_rtf: float
    achieved_rtf: float
    sustained: bool

    def text(self) -> str:
        """One log line."""
        if self.sustained:
            return (f'real time x{self.target_rtf:g} sustained again (x{self.achieved_rtf:.2f} '
                    f'over the last {WINDOW_S:g} s)')
        return (f'real time x{self.target_rtf:g} not sustained: x{self.achieved_rtf:.2f} '
                f'achieved over the last {WINDOW_S:g} s wall; the simulator waits for the '
                'controller\'s answer to each odometry instead of flying on stale commands')


class RealTimePace:
    """See the module docstring. Times are integer nanoseconds (wall: steady clock)."""

    def __init__(self, target_rtf: float, answer_wait_s: float, window_s: float = WINDOW_S,
                 tolerance: float = TOLERANCE) -> None:
        if not target_rtf > 0.0:
            raise ValueError(f'target_rtf must be > 0, got {target_rtf!r}')
        if not answer_wait_s > 0.0:
            raise ValueError(f'answer_wait_s must be > 0, got {answer_wait_s!r}')
        self.target_rtf = target_rtf
        self._wait_ns = round(answer_wait_s * 1e9)
        self._window_ns = round(window_s * 1e9)
        self._tolerance = tolerance
        self._last_answer_ns: int | None = None
        self._window: tuple[int, int] | None = None  # (wall ns, sim ns) at the window's start
        self._reported: float | None = None          # achieved factor last reported as low
        self.waits = 0
        """Ticks that waited for an answer."""
        self.gave_up = 0
        """Ticks that advanced without the answer (no answer for answer_wait_s)."""
        self._first: tuple[int, int] | None = None
        self._last: tuple[int, int] | None = None

    def answered(self, wall_ns: int) -> None:
        """The controller answered the current odometry at ``wall_ns``."""
        self._last_answer_ns = wall_ns

    def may_advance(self, wall_ns: int, answered: bool) -> bool:
        """Whether a tick at ``wall_ns`` may advance the physics (``answered``: the current
        odometry has its rotor command). False: wait for the answer."""
        if answered or self._last_answer_ns is None:
            return True
        if wall_ns - self._last_answer_ns >= self._wait_ns:
            self.gave_up += 1
            return True
        self.waits += 1
        return False

    def advanced(self, wall_ns: int, sim_ns: int) -> PaceReport | None:
        """The physics reached ``sim_ns`` at ``wall_ns``; a report when one is due."""
        if self._first is None:
            self._first = (wall_ns, sim_ns)
        self._last = (wall_ns, sim_ns)
        if self._window is None:
            self._window = (wall_ns, sim_ns)
            return None
        wall0, sim0 = self._window
        if wall_ns - wall0 < self._window_ns:
            return None
        self._window = (wall_ns, sim_ns)
        achieved = (sim_ns - sim0) / (wall_ns - wall0)
        low = achieved < self._tolerance * self.target_rtf
        if low:
            if self._reported is None or \
                    abs(achieved - self._reported) > REPORT_CHANGE * self._reported:
                self._reported = achieved
                return PaceReport(self.target_rtf, achieved, sustained=False)
            return None
        if self._reported is not None:
            self._reported = None
            return PaceReport(self.target_rtf, achieved, sustained=True)
        return None

    @property
    def achieved_rtf(self) -> float:
        """Simulated over wall time since the first advance (nan before two)."""
        if self._first is None or self._last is None or self._last[0] == self._first[0]:
            return float('nan')
        return (self._last[1] - self._first[1]) / (self._last[0] - self._first[0])

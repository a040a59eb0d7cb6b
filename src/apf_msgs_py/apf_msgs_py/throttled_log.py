"""Refusal logs that a flood of bad input cannot turn into a flood of log lines.

A node that refuses an input (a goal, an obstacle marker, a setpoint, a rotor command, an
odometry message) says why, naming the field, the value and the bound. Under a flood (a hostile
or broken publisher at hundreds of messages per second) one line per refusal costs the node more
than its control loop, and the log stops being readable. :class:`ThrottledLog` writes the first
refusal of each ``(source, reason)`` at once, then at most one line per ``period_s`` (1 s, wall
time) for that pair, with how many like it were suppressed in between; every refusal is counted
(:attr:`ThrottledLog.counts`), so nothing is dropped silently.

``source`` is the input (``'goal_pose'``, ``'obstacles'``...) and ``reason`` a short, stable name
of the check that refused it (``'workspace'``, ``'frame'``...), not the full message: the message
carries values, and a flood of distinct values is still one reason. The number of pairs tracked
is bounded (:data:`MAX_KEYS`): beyond it, new pairs share one key per source.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import re
import time

PERIOD_S = 1.0
"""Shortest wall time between two lines of the same source and reason, s."""
MAX_KEYS = 256
"""Most (source, reason) pairs tracked; beyond it a source's new reasons share one key."""
OVERFLOW_REASON = 'other'
# What varies within one reason: quoted names, bracketed vectors, numbers (nan and inf too).
_VARYING = re.compile(r"'[^']*'|\"[^\"]*\"|\[[^\]]*\]|[-+]?(?:nan|inf|\d[\d.]*(?:e[-+]?\d+)?)",
                      re.IGNORECASE)


def reason_key(text: str) -> str:
    """A refusal message with its values taken out: the same check refusing different values
    gives the same key (``'goal x 1e12 outside [-500, 500]'`` -> ``'goal x # outside #'``)."""
    return _VARYING.sub('#', text)


@dataclass
class _Entry:
    next_s: float
    """Wall time (monotonic s) from which the next line may be written."""
    suppressed: int = 0
    """Refusals of this key since its last line."""


class ThrottledLog:
    """Rate-limited refusal lines (see the module docstring).

    Args:
        write: writes one line (for a node: ``node.get_logger().error``).
        period_s: shortest wall time between two lines of one (source, reason).
        clock: monotonic wall clock in seconds (tests pass their own).
    """

    def __init__(self, write: Callable[[str], object], period_s: float = PERIOD_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not period_s > 0.0:
            raise ValueError(f'ThrottledLog period_s must be > 0, got {period_s!r}')
        self._write = write
        self._period_s = period_s
        self._clock = clock
        self._entries: dict[tuple[str, str], _Entry] = {}
        self.counts: dict[str, int] = {}
        """Refusals per source since the start (written and suppressed)."""

    @property
    def total(self) -> int:
        """Refusals of every source since the start."""
        return sum(self.counts.values())

    def refuse(self, source: str, reason: str, text: str) -> bool:
        """Count one refusal of ``source`` for ``reason``; write ``text`` unless a line of the
        same pair was written less than ``period_s`` ago. Returns whether it was written."""
        self.counts[source] = self.counts.get(source, 0) + 1
        key = (source, reason)
        entry = self._entries.get(key)
        if entry is None and len(self._entries) >= MAX_KEYS:
            key = (source, OVERFLOW_REASON)
            entry = self._entries.get(key)
        now = self._clock()
        if entry is not None and now < entry.next_s:
            entry.suppressed += 1
            return False
        suppressed = 0 if entry is None else entry.suppressed
        if suppressed:
            text += f' ({suppressed} more like it suppressed since the last such line)'
        self._entries[key] = _Entry(now + self._period_s)
        self._write(text)
        return True

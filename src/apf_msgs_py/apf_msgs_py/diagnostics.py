"""``/diagnostics`` for every node of the graph, written once (as ROS's ``diagnostic_updater``).

:class:`Diagnostics` publishes a ``diagnostic_msgs/DiagnosticArray`` on the absolute topic
``/diagnostics`` once a second of wall time (a steady timer on the node's executor, apart from
the hot path), ``hardware_id`` the node's namespace (the vehicle's: ``/uav2``; ``/`` for the only
vehicle), with:

- one status for the node, ``<node>: state``: its state and the values it adds
  (:meth:`Diagnostics.values`: refused messages by input, deadline misses, ...), level from
  :meth:`Diagnostics.level`;
- one status per stream it consumes or produces (:meth:`Diagnostics.stream`), ``<node>: <stream>
  frequency``, judged as ``diagnostic_updater``'s FrequencyStatus does, with its words: the rate
  of events over the window since the last publication, in the node's time base (``now_s``:
  simulated time for the graph's nodes, so a lockstep graph faster than real time is judged at
  its own pace), against ``expected_hz`` within ``FREQUENCY_TOLERANCE``: OK "Desired frequency
  met", WARN "Frequency too low" / "Frequency too high", ERROR "No events recorded". A stream that
  is only expected once it has begun (``from_start=False``: setpoints before any goal) is OK
  "Not started" until its first event. A window in which the time base did not move is not
  judged (the last verdict is kept).

Counting is one integer increment per event (:meth:`Stream.tick`), on the hot path's thread;
publishing reads the counters from the executor's thread (the GIL makes each read atomic).
"""

from __future__ import annotations

from collections.abc import Callable
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from apf_msgs_py import names, qos

DIAGNOSTICS_TOPIC = names.DIAGNOSTICS
PERIOD_S = 1.0
"""Wall seconds between two publications."""
FREQUENCY_TOLERANCE = 0.1
"""A rate within this share of the expected one is the desired frequency."""
OK = 'Desired frequency met'
TOO_LOW = 'Frequency too low'
TOO_HIGH = 'Frequency too high'
NO_EVENTS = 'No events recorded'
NOT_STARTED = 'Not started'


def refused_values(counts: dict[str, int]) -> list[tuple[str, str]]:
    """``refused <input>``: the messages refused so far on each input
    (:attr:`apf_msgs_py.throttled_log.ThrottledLog.counts`), sorted by input."""
    return [(f'refused {source}', str(n)) for source, n in sorted(counts.items())]


class Stream:
    """Events of one stream, counted (:meth:`tick`) and judged once per window (:meth:`judge`)."""

    def __init__(self, name: str, expected_hz: float, from_start: bool) -> None:
        if not (math.isfinite(expected_hz) and expected_hz > 0.0):
            raise ValueError(f'stream {name}: expected_hz must be finite and > 0, '
                             f'got {expected_hz!r}')
        self.name = name
        self.expected_hz = float(expected_hz)
        self.from_start = from_start
        self.count = 0
        """Events so far."""
        self._last_count = 0
        self._last_t_s: float | None = None
        self._verdict: tuple[bytes, str, float] = (
            DiagnosticStatus.ERROR if from_start else DiagnosticStatus.OK,
            NO_EVENTS if from_start else NOT_STARTED, math.nan)

    def tick(self) -> None:
        """One event."""
        self.count += 1

    def judge(self, t_s: float) -> tuple[bytes, str, float]:
        """(level, message, rate Hz) of the window ending at ``t_s`` (the node's time base)."""
        count = self.count
        if self._last_t_s is None or not t_s > self._last_t_s:
            if self._last_t_s is None:
                self._last_t_s, self._last_count = t_s, count
            return self._verdict
        rate = (count - self._last_count) / (t_s - self._last_t_s)
        events = count - self._last_count
        self._last_t_s, self._last_count = t_s, count
        if events == 0:
            self._verdict = (DiagnosticStatus.ERROR, NO_EVENTS, 0.0) if (
                self.from_start or count) else (DiagnosticStatus.OK, NOT_STARTED, 0.0)
        elif rate < self.expected_hz * (1.0 - FREQUENCY_TOLERANCE):
            self._verdict = (DiagnosticStatus.WARN, TOO_LOW, rate)
        elif rate > self.expected_hz * (1.0 + FREQUENCY_TOLERANCE):
            self._verdict = (DiagnosticStatus.WARN, TOO_HIGH, rate)
        else:
            self._verdict = (DiagnosticStatus.OK, OK, rate)
        return self._verdict


class Diagnostics:
    """The ``/diagnostics`` publisher of one node (see the module docstring).

    ``now_s``: the node's time base for the rates (default: its clock); ``state``: the node's
    state, as a word; ``values``: extra key-values of the node's status; ``level``: its level
    (default OK).
    """

    def __init__(self, node: Node, *, now_s: Callable[[], float] | None = None,
                 state: Callable[[], str] = lambda: 'RUNNING',
                 values: Callable[[], list[tuple[str, str]]] = list,
                 level: Callable[[], bytes] = lambda: DiagnosticStatus.OK) -> None:
        self._node = node
        self._now_s = now_s or (lambda: node.get_clock().now().nanoseconds * 1e-9)
        self._state, self._values, self._level = state, values, level
        self.streams: list[Stream] = []
        self.hardware_id = node.get_namespace()
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos.STATUS)
        self._timer = node.create_timer(PERIOD_S, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def stream(self, name: str, expected_hz: float, from_start: bool = True) -> Stream:
        """A stream to judge (see :class:`Stream`); call its ``tick`` at each event."""
        s = Stream(name, expected_hz, from_start)
        self.streams.append(s)
        return s

    def statuses(self) -> list[DiagnosticStatus]:
        """The node's status, then one per stream, judged now."""
        name = self._node.get_fully_qualified_name()
        t_s = self._now_s()
        out = [DiagnosticStatus(
            level=self._level(), name=f'{name}: state', message=self._state(),
            hardware_id=self.hardware_id,
            values=[KeyValue(key='state', value=self._state())] +
            [KeyValue(key=k, value=v) for k, v in self._values()])]
        for s in self.streams:
            level, message, rate = s.judge(t_s)
            out.append(DiagnosticStatus(
                level=level, name=f'{name}: {s.name} frequency', message=message,
                hardware_id=self.hardware_id, values=[
                    KeyValue(key='events', value=str(s.count)),
                    KeyValue(key='frequency_hz', value=f'{rate:.2f}'),
                    KeyValue(key='expected_hz', value=f'{s.expected_hz:g}'),
                    KeyValue(key='tolerance', value=f'{FREQUENCY_TOLERANCE:g}')]))
        return out

    def publish(self) -> None:
        """One ``/diagnostics`` message (the timer's callback)."""
        msg = DiagnosticArray(status=self.statuses())
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)

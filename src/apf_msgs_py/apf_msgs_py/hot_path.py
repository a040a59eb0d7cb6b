"""A node's high-rate subscriptions, served by a loop of their own instead of the executor.

Why: rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python at every wake-up, over
every entity of the node (each subscription and publisher brings QoS event handlers, each node
its parameter services), and hands each message to a coroutine task. In lockstep at 250 Hz that
machinery was half of every node's CPU time, on a two-core machine where four processes wake for
every odometry message. A wait set over a few subscriptions, built once and waited on in a
plain loop, costs a fraction of an executor's wake-up (docs/design.md §10).

How: the subscriptions are created in a callback group that never lets the executor run them
(:class:`_Detached`), so the executor does not even wait on them. :func:`spin_hot_path` spins the
executor on a background thread for everything else (timers, parameter services, ``/clock`` for
``use_sim_time``) and runs :meth:`HotPath.run` on the main thread: wait on the subscriptions
(and an optional period, on the steady clock), take every message that is there, call each
callback, subscription by subscription in the order they were added, each in arrival order.
:meth:`HotPath.spin_once` does one round, for a caller with a loop of its own (the launcher's
flight monitor). Several nodes in one process (ROS 2 composition, :mod:`apf_msgs_py.container`):
:func:`spin_hot_paths` serves all their hot paths in one loop (:class:`HotPathGroup`: one wait
set over all of them) and the rest in one executor; the single-node loop is untouched.

Threads: the hot callbacks all run on one thread, the executor's on another. A node whose
parameter callbacks change what the hot callbacks read holds a lock in both (the planner); the
GIL makes each attribute assignment atomic, nothing more.

Failure and shutdown: an exception in a hot callback ends :meth:`HotPath.run` and reaches
``run_node`` as before; one in the executor thread is re-raised on the main thread. A signal
(rclpy's handlers shut the context down) wakes the loop through a signal guard condition, and a
bounded wait re-checks the context in any case.

One driver per input: a subscription made with ``exclusive=True`` is an input that only one
node may drive (the simulator's rotor commands, the controller's odometry and setpoints, the
planner's odometry). Before its messages are handed on, in every round that took any, the loop
asks the subscription how many publishers it has matched (0.3 us); with more than one, it says
so at once (naming the publishing nodes) and, until one publisher is left (said once too), either

- hands none of them on and counts them in :attr:`HotPath.unattributed` (the default: a state
  such as odometry cannot be told from whom it came, since rmw's message info carries no
  publisher id here), or
- with ``attributed=True``, hands them on all the same: the node attributes each message itself,
  from its content (a command answers the stamp of a state this node sent or saw, and only one
  command answers each) and from :attr:`HotPath.message_info` (the sample's
  ``publication_sequence_number``, which rises by one per sample of one publisher, so samples of
  two publishers interleave out of order), acts only on those it can attribute and counts the
  rest with :meth:`HotPath.count_unattributed`. A publisher of invalid messages (refused anyway)
  then costs the vehicle nothing, while two real drivers are found out.

``on_conflict`` tells the node, so that it can react (hold, spin down, attribute).

The wait set is rclpy's own binding (``rclpy.impl.implementation_singleton``), the one its
executors use; it is not a public API, so it is used here and nowhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
import threading
import time
from typing import Any

import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

# Longest single wait, s: the loop re-checks the context at least this often.
MAX_WAIT_S = 0.2
# Messages taken from one subscription in one round of the loop.
MAX_TAKES_PER_ROUND = 50


class _Detached(CallbackGroup):
    """A callback group the executor never runs (nor waits on): :class:`HotPath` serves it."""

    def can_execute(self, entity: object) -> bool:
        return False

    def beginning_execution(self, entity: object) -> bool:
        return False

    def ending_execution(self, entity: object) -> None:
        pass


class HotPath:
    """Subscriptions of ``node`` served by :meth:`run` (see the module docstring).

    Args:
        node: the node that owns the subscriptions (:meth:`subscribe` adds them).
        period_s: if set, ``on_period`` is called every ``period_s`` steady-clock seconds, on
            the same thread as the subscription callbacks (missed periods are skipped, as rcl
            timers do).
        on_period: the periodic callback.
    """

    def __init__(self, node: Node, *, period_s: float | None = None,
                 on_period: Callable[[], None] | None = None) -> None:
        if (period_s is None) != (on_period is None):
            raise ValueError('HotPath: period_s and on_period go together')
        if period_s is not None and not period_s > 0.0:
            raise ValueError(f'HotPath: period_s must be > 0, got {period_s!r}')
        self._node = node
        self._period_ns = None if period_s is None else round(period_s * 1e9)
        self._on_period = on_period
        self._group = _Detached()
        self._subscriptions: list[tuple[Subscription, Callable[[Any], None]]] = []
        self._wake = GuardCondition(None, None, context=node.context)
        self._sigint: SignalHandlerGuardCondition | None = None
        self._handles = ExitStack()
        self._wait_set: Any = None
        self._served: list[tuple[Any, Any, bool, Callable[[Any], None]]] = []
        # Exclusive inputs: subscription handle -> (topic, on_conflict, attributed); the topics
        # in conflict.
        self._exclusive: dict[Any, tuple[str, Callable[[bool], None] | None, bool]] = {}
        self._exclusive_subs: list[tuple[Subscription, Callable[[bool], None] | None, bool]] = []
        self._conflicted: set[str] = set()
        self.unattributed: dict[str, int] = {}
        """Messages not acted on, per exclusive topic, because it had several publishers."""
        self.message_info: dict[str, Any] = {}
        """rmw's message info of the message being handed on (``source_timestamp``,
        ``publication_sequence_number``, ...), valid during its callback."""
        self._guards: list[Any] = []
        self._next_ns = 0
        self._destroyed = False

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                  qos_profile: QoSProfile, *, raw: bool = False, exclusive: bool = False,
                  attributed: bool = False,
                  on_conflict: Callable[[bool], None] | None = None) -> Subscription:
        """Create a subscription served by this loop, as ``Node.create_subscription`` would.

        With ``raw`` the callback gets the serialized message (``bytes``): a callback that needs
        only some messages, or only their stamp, deserializes those itself
        (``rclpy.serialization.deserialize_message``). Messages are handled in the order of
        the subscriptions, each subscription's in arrival order.

        With ``exclusive`` only one node may publish on it (see the module docstring):
        ``on_conflict(True)`` is called when a second publisher appears (its messages are then
        not handed on, unless ``attributed``: then the callback still gets them and attributes
        them), ``on_conflict(False)`` when one is left again.
        """
        if self._destroyed:
            raise RuntimeError('HotPath: used after destroy()')
        sub = self._node.create_subscription(msg_type, topic, callback, qos_profile,
                                             callback_group=self._group, raw=raw)
        self._subscriptions.append((sub, callback))
        if exclusive:
            self._exclusive_subs.append((sub, on_conflict, attributed))
        elif attributed:
            raise ValueError('HotPath.subscribe: attributed applies to an exclusive input only')
        self._wait_set = None  # rebuilt with the new subscription before the next wait
        return sub

    def wake(self) -> None:
        """Make :meth:`run` look at its stop condition now (from any thread)."""
        self._wake.trigger()

    def run(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Serve the subscriptions until the context shuts down or ``stop()`` is true."""
        context = self._node.context
        max_wait_ns = round(MAX_WAIT_S * 1e9)
        while context.ok() and not stop():
            self._spin_once(max_wait_ns)

    def spin_once(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` (and no later than the next period) for messages, then
        serve every message there is and the period if it is due."""
        self._spin_once(round(timeout_s * 1e9))

    def _spin_once(self, timeout_ns: int) -> None:
        wait_set = self._ready()
        timeout_ns = self._timeout(timeout_ns)
        wait_set.clear_entities()
        self._fill(wait_set)
        wait_set.wait(timeout_ns)
        self._serve()

    def _ready(self) -> Any:
        """The wait set, built (again) if a subscription was added since."""
        if self._wait_set is None:
            if self._destroyed:
                raise RuntimeError('HotPath: used after destroy()')
            self._prepare()
        return self._wait_set

    def _timeout(self, timeout_ns: int) -> int:
        """``timeout_ns``, or less: no later than the next period."""
        if self._period_ns is not None:
            return max(0, min(timeout_ns, self._next_ns - time.monotonic_ns()))
        return timeout_ns

    def _fill(self, wait_set: Any) -> None:
        """Add the subscriptions and the guard conditions to ``wait_set``."""
        for handle, _, _, _ in self._served:
            wait_set.add_subscription(handle)
        for guard in self._guards:
            wait_set.add_guard_condition(guard)

    def _serve(self) -> None:
        """Take and hand on every message there is (a burst per subscription at most), then
        the period if it is due."""
        exclusive = self._exclusive
        for handle, msg_type, raw, callback in self._served:
            # At most a burst per round, so that a subscription whose messages come faster than
            # they are handled cannot keep the loop from its stop condition and the others.
            checked, acting = handle not in exclusive, True
            for _ in range(MAX_TAKES_PER_ROUND):
                taken = handle.take_message(msg_type, raw)
                if taken is None:
                    break
                if not checked:  # once per round that took a message
                    checked, acting = True, self._check_publishers(handle)
                if not acting:
                    self.count_unattributed(exclusive[handle][0])
                    continue
                self.message_info = taken[1]
                callback(taken[0])
        period = self._period_ns
        if period is not None:
            now = time.monotonic_ns()
            if now >= self._next_ns:
                self._next_ns += period * ((now - self._next_ns) // period + 1)
                assert self._on_period is not None
                self._on_period()

    def count_unattributed(self, topic: str) -> None:
        """Count one message of an exclusive input that was not acted on."""
        self.unattributed[topic] = self.unattributed.get(topic, 0) + 1

    def in_conflict(self, topic: str) -> bool:
        """Whether the exclusive input ``topic`` had several publishers at its last message."""
        return topic in self._conflicted

    def _check_publishers(self, handle: Any) -> bool:
        """Exclusive input: whether its messages are handed on (one publisher at most, or
        ``attributed``); say so when the number of publishers crosses one."""
        topic, on_conflict, attributed = self._exclusive[handle]
        count = handle.get_publisher_count()
        conflicted = topic in self._conflicted
        if (count > 1) == conflicted:
            return attributed or not conflicted
        nodes = ', '.join(sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                 for i in self._node.get_publishers_info_by_topic(topic)))
        if count > 1:
            self._conflicted.add(topic)
            then = ('acting only on the messages it can attribute to its own loop until one is '
                    'left' if attributed else 'a message cannot be told from whom it came; not '
                    'acting on any until one is left')
            self._node.get_logger().error(
                f'{count} publishers on {topic} ({nodes}): only one node may drive it; {then}')
        else:
            self._conflicted.discard(topic)
            self._node.get_logger().warning(
                f'one publisher on {topic} again ({nodes}): acting on it again '
                f'({self.unattributed.get(topic, 0)} messages were not acted on)')
        if on_conflict is not None:
            on_conflict(count > 1)
        return attributed or count <= 1

    def _prepare(self) -> None:
        """Build the wait set (again after :meth:`subscribe`); hold every handle in it until
        :meth:`destroy`."""
        context = self._node.context
        if self._sigint is None:
            self._sigint = SignalHandlerGuardCondition(context)
            for handle in (self._wake.handle, self._sigint.handle, context.handle):
                self._handles.enter_context(handle)
            self._guards = [self._wake.handle, self._sigint.handle]
            if self._period_ns is not None:
                self._next_ns = time.monotonic_ns() + self._period_ns
        for sub, _ in self._subscriptions[len(self._served):]:
            self._handles.enter_context(sub.handle)
        self._served = [(sub.handle, sub.msg_type, sub.raw, callback)
                        for sub, callback in self._subscriptions]
        self._exclusive = {sub.handle: (sub.topic_name, on_conflict, attributed)
                           for sub, on_conflict, attributed in self._exclusive_subs}
        self._wait_set = _rclpy.WaitSet(len(self._subscriptions), len(self._guards), 0, 0, 0, 0,
                                        context.handle)

    def destroy(self) -> None:
        """Release the handles and the guard conditions (the subscriptions go with the node).
        Call it before ``Node.destroy_node``; the loop cannot be used afterwards."""
        if self._destroyed:
            return
        self._destroyed = True
        self._wait_set = None
        self._handles.close()
        if self._sigint is not None:
            self._sigint.destroy()
            self._sigint = None
        self._wake.destroy()


class HotPathGroup:
    """The hot paths of several nodes (one process, ROS 2 composition) served by one loop on
    one thread: one wait set over every node's subscriptions and guard conditions, the
    shortest wait any of their periods allows, then each node's messages and period in the
    order the nodes were given (:meth:`HotPath._serve`, the same as a node's own loop). The
    nodes share one context. A single node is served by its own :meth:`HotPath.run`."""

    def __init__(self, paths: list[HotPath]) -> None:
        if not paths:
            raise ValueError('HotPathGroup needs at least one HotPath')
        contexts = {id(p._node.context) for p in paths}
        if len(contexts) != 1:
            raise ValueError('HotPathGroup: the nodes must share one context')
        self._paths = list(paths)
        self._wait_set: Any = None
        self._sizes: tuple[int, ...] = ()

    def wake(self) -> None:
        """Make :meth:`run` look at its stop condition now (from any thread)."""
        self._paths[0].wake()

    def run(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Serve every node's subscriptions until the context shuts down or ``stop()``."""
        context = self._paths[0]._node.context
        max_wait_ns = round(MAX_WAIT_S * 1e9)
        while context.ok() and not stop():
            self.spin_once_ns(max_wait_ns)

    def spin_once_ns(self, timeout_ns: int) -> None:
        """One round: wait up to ``timeout_ns`` (no later than any node's next period), then
        serve every node."""
        paths = self._paths
        for p in paths:
            p._ready()
        sizes = tuple(len(p._served) for p in paths)
        if self._wait_set is None or sizes != self._sizes:
            self._sizes = sizes
            self._wait_set = _rclpy.WaitSet(
                sum(sizes), sum(len(p._guards) for p in paths), 0, 0, 0, 0,
                paths[0]._node.context.handle)
        wait_set = self._wait_set
        for p in paths:
            timeout_ns = p._timeout(timeout_ns)
        wait_set.clear_entities()
        for p in paths:
            p._fill(wait_set)
        wait_set.wait(timeout_ns)
        for p in paths:
            p._serve()

    def destroy(self) -> None:
        """Release every node's loop (before the nodes are destroyed)."""
        self._wait_set = None
        for p in self._paths:
            p.destroy()


class CommandAttribution:
    """Which commands on an exclusive, ``attributed`` input are this node's own driver's, while
    the input has several publishers (:meth:`HotPath.subscribe`).

    A command carries the stamp of the state it answers (a rotor command: its odometry; a
    setpoint: its planning instant), and one driver answers each state once, in order, with
    ``publication_sequence_number`` rising by one per sample. So a valid command is attributed
    when its stamp is newer than the last command acted on (at most ``newest_ns``, the newest
    state there is) and its sequence number higher. Two drivers are *proven* by one stamp
    answered twice or a sequence number out of order (two publishers' samples interleaved):
    then nothing is attributed until :meth:`reset` (one publisher left). An older stamp alone
    proves nothing (a late answer, or a second answer to a state sent twice), it is only not
    acted on.

    :meth:`acted` records every command acted on, with one publisher too, so that the rule
    starts from the current driver's last command when a second publisher appears.
    """

    def __init__(self, hot_path: HotPath, topic: str) -> None:
        self._hot_path = hot_path
        self.topic = topic
        self.proven = False
        """Two drivers found out: no command is attributed until :meth:`reset`."""
        self._stamp_ns: int | None = None
        self._sequence: int | None = None

    def acted(self, stamp_ns: int) -> None:
        """The command being handed on (stamped ``stamp_ns``) is acted on."""
        self._stamp_ns = stamp_ns
        self._sequence = self._hot_path.message_info.get('publication_sequence_number')

    def reset(self) -> None:
        """One publisher again: forget the proof."""
        self.proven = False

    def forget(self) -> None:
        """Start afresh (the states' time started again: a restarted simulator)."""
        self._stamp_ns = self._sequence = None

    def attribute(self, stamp_ns: int, *, newest_ns: int | None = None,
                  repeated_ok: bool = False) -> tuple[bool, str]:
        """Whether the valid command being handed on, stamped ``stamp_ns``, is the driver's
        (counted with :meth:`HotPath.count_unattributed` when not), and the proof when this
        very command proves two drivers (else ''). ``repeated_ok``: its state was sent more
        than once, so one driver may answer it twice."""
        sequence = self._hot_path.message_info.get('publication_sequence_number')
        proof = ''
        if not self.proven:
            if (sequence is not None and self._sequence is not None
                    and sequence <= self._sequence):
                proof = (f'publication sequence number {sequence} after {self._sequence}: '
                         'samples of two publishers')
            elif stamp_ns == self._stamp_ns and not repeated_ok:
                proof = f'two answers to the state of t={stamp_ns * 1e-9:.3f} s'
            self.proven = bool(proof)
        if self.proven or (self._stamp_ns is not None and stamp_ns <= self._stamp_ns) or \
                (newest_ns is not None and stamp_ns > newest_ns):
            self._hot_path.count_unattributed(self.topic)
            return False, proof
        return True, proof


def spin_hot_path(node: Node) -> None:
    """Spin ``node``: its :class:`HotPath` (attribute ``hot_path``) on this thread, the rest
    with a ``SingleThreadedExecutor`` on a background thread. Returns or raises as
    ``rclpy.spin`` would (``ExternalShutdownException`` when the context shuts down)."""
    hot: HotPath = node.hot_path  # type: ignore[attr-defined]
    _spin(hot, [node])


def spin_hot_paths(nodes: list[Node]) -> None:
    """Spin several nodes of one process (composition): their hot paths in one loop on this
    thread (:class:`HotPathGroup`), everything else in one ``SingleThreadedExecutor`` on a
    background thread. One node: exactly :func:`spin_hot_path`."""
    if len(nodes) == 1:
        spin_hot_path(nodes[0])
        return
    _spin(HotPathGroup([n.hot_path for n in nodes]), nodes)  # type: ignore[attr-defined]


def _spin(hot: HotPath | HotPathGroup, nodes: list[Node]) -> None:
    context = nodes[0].context
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    failures: list[BaseException] = []

    def serve() -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except BaseException as exc:  # noqa: BLE001 (re-raised on the main thread)
            failures.append(exc)
            hot.wake()

    thread = threading.Thread(target=serve, name=f'{nodes[0].get_name()}_executor', daemon=True)
    thread.start()
    try:
        hot.run(stop=lambda: bool(failures))
    finally:
        executor.shutdown(timeout_sec=1.0)
        thread.join(timeout=2.0)
        hot.destroy()
    if failures:
        raise failures[0]
    if not rclpy.ok(context=context):
        raise ExternalShutdownException()

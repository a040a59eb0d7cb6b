"""apf_msgs_py.hot_path: subscriptions served by a loop of their own, apart from the executor.

In one process on a leased domain: a publisher node and a node whose subscriptions are on a
HotPath. Waits end when their condition holds (or fail after a wall-clock budget); nothing here
asserts a duration.
"""

from __future__ import annotations

from collections.abc import Callable
import threading
import time

import pytest
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from apf_msgs_py import qos
from apf_msgs_py.hot_path import CommandAttribution, HotPath, spin_hot_path

WAIT_S = 10.0
PERIOD_S = 0.01


def until(predicate: Callable[[], bool], step: Callable[[], None], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        step()


class Pair:
    """A publisher node on topics ``a`` and ``b`` and a listener with a HotPath on both."""

    def __init__(self, ctx: Context, *, raw_b: bool = False,
                 on_a: Callable[[String], None] | None = None, **hot_kwargs: object) -> None:
        self.talker = Node('talker', context=ctx)
        self.listener = Node('listener', context=ctx)
        self.pub_a = self.talker.create_publisher(String, 'a', qos.STATE)
        self.pub_b = self.talker.create_publisher(String, 'b', qos.STATE)
        self.heard: list[object] = []
        self.hot = HotPath(self.listener, **hot_kwargs)  # type: ignore[arg-type]
        self.hot.subscribe(String, 'a', on_a or (lambda m: self.heard.append(('a', m.data))),
                           qos.STATE)
        self.hot.subscribe(String, 'b', lambda m: self.heard.append(('b', m)), qos.STATE,
                           raw=raw_b)
        until(lambda: self.pub_a.get_subscription_count() and self.pub_b.get_subscription_count(),
              lambda: time.sleep(0.01), 'the listener to match')

    def close(self) -> None:
        self.hot.destroy()
        self.listener.destroy_node()
        self.talker.destroy_node()


def test_messages_reach_the_loop_in_order_and_raw_ones_as_bytes(context):
    pair = Pair(context, raw_b=True)
    try:
        for text in ('one', 'two', 'three'):
            pair.pub_a.publish(String(data=text))
        pair.pub_b.publish(String(data='serialized'))
        until(lambda: len(pair.heard) == 4, lambda: pair.hot.spin_once(0.05), 'four messages')
        assert pair.heard[:3] == [('a', 'one'), ('a', 'two'), ('a', 'three')]
        topic, data = pair.heard[3]
        assert topic == 'b' and isinstance(data, bytes) and b'serialized' in data
    finally:
        pair.close()


def test_the_executor_does_not_serve_hot_subscriptions(context):
    pair = Pair(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(pair.listener)
    try:
        pair.pub_a.publish(String(data='for the loop'))
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        assert pair.heard == []
        until(lambda: pair.heard == [('a', 'for the loop')], lambda: pair.hot.spin_once(0.05),
              'the loop to take the message the executor left')
    finally:
        executor.shutdown()
        pair.close()


def test_period_callback_runs_on_the_loop(context):
    ticks: list[int] = []
    pair = Pair(context, period_s=PERIOD_S, on_period=lambda: ticks.append(
        threading.get_ident()))
    try:
        until(lambda: len(ticks) >= 3, lambda: pair.hot.spin_once(1.0), 'three periods')
        assert set(ticks) == {threading.get_ident()}
    finally:
        pair.close()


@pytest.mark.parametrize('kwargs', [{'period_s': 0.1}, {'on_period': print},
                                    {'period_s': 0.0, 'on_period': print}])
def test_period_arguments_are_checked(context, kwargs):
    node = Node('lonely', context=context)
    try:
        with pytest.raises(ValueError, match='period'):
            HotPath(node, **kwargs)
    finally:
        node.destroy_node()


def test_spin_hot_path_raises_what_a_hot_callback_raises(context):
    def fail(_msg: String) -> None:
        raise RuntimeError('hot callback failed')

    pair = Pair(context, on_a=fail)
    pair.listener.hot_path = pair.hot  # type: ignore[attr-defined]
    pair.pub_a.publish(String(data='boom'))
    try:
        with pytest.raises(RuntimeError, match='hot callback failed'):
            spin_hot_path(pair.listener)
    finally:
        pair.listener.destroy_node()
        pair.talker.destroy_node()


def test_spin_hot_path_raises_what_the_executor_thread_raises(context):
    pair = Pair(context)
    pair.listener.hot_path = pair.hot  # type: ignore[attr-defined]

    def fail() -> None:
        raise ValueError('timer callback failed')

    pair.listener.create_timer(0.01, fail)
    try:
        with pytest.raises(ValueError, match='timer callback failed'):
            spin_hot_path(pair.listener)
    finally:
        pair.listener.destroy_node()
        pair.talker.destroy_node()


def test_spin_hot_path_ends_when_the_context_shuts_down(context):
    pair = Pair(context)
    pair.listener.hot_path = pair.hot  # type: ignore[attr-defined]
    pair.listener.create_timer(0.05, context.shutdown)
    try:
        with pytest.raises(ExternalShutdownException):
            spin_hot_path(pair.listener)
    finally:
        pair.listener.destroy_node()
        pair.talker.destroy_node()


def test_a_destroyed_loop_refuses_to_run(context):
    pair = Pair(context)
    pair.hot.destroy()
    try:
        with pytest.raises(RuntimeError, match='after destroy'):
            pair.hot.spin_once(0.0)
    finally:
        pair.listener.destroy_node()
        pair.talker.destroy_node()


def test_a_subscription_added_while_running_is_served(context):
    pair = Pair(context)
    try:
        pair.hot.spin_once(0.0)  # the loop runs
        pub_c = pair.talker.create_publisher(String, 'c', qos.STATE)
        pair.hot.subscribe(String, 'c', lambda m: pair.heard.append(('c', m.data)), qos.STATE)
        until(lambda: pub_c.get_subscription_count() > 0, lambda: time.sleep(0.01),
              'the new subscription to match')
        pub_c.publish(String(data='late'))
        until(lambda: pair.heard == [('c', 'late')], lambda: pair.hot.spin_once(0.05),
              'the message on the new subscription')
    finally:
        pair.close()


@pytest.mark.parametrize('attributed', [False, True])
def test_an_exclusive_input_with_two_publishers(context, attributed):
    # One publisher: messages are handed on. A second one: said, and then either none is handed
    # on (counted) or, attributed, all are handed on for the node to attribute. One again: said,
    # and handed on again.
    talker = Node('talker', context=context)
    intruder = Node('intruder', context=context)
    listener = Node('listener', context=context)
    heard: list[str] = []
    conflicts: list[bool] = []
    hot = HotPath(listener)
    hot.subscribe(String, 'x', lambda m: heard.append(m.data), qos.STATE, exclusive=True,
                  attributed=attributed, on_conflict=conflicts.append)
    pub = talker.create_publisher(String, 'x', qos.STATE)
    try:
        until(lambda: pub.get_subscription_count() == 1, lambda: time.sleep(0.01), 'a match')
        pub.publish(String(data='alone'))
        until(lambda: heard == ['alone'], lambda: hot.spin_once(0.05), 'the first message')
        second = intruder.create_publisher(String, 'x', qos.STATE)
        until(lambda: second.get_subscription_count() == 1, lambda: time.sleep(0.01), 'a match')
        pub.publish(String(data='contested'))
        until(lambda: conflicts == [True], lambda: hot.spin_once(0.05), 'the conflict')
        hot.spin_once(0.2)
        if attributed:
            assert heard == ['alone', 'contested'] and hot.unattributed == {}
            hot.count_unattributed('/x')
            assert hot.unattributed == {'/x': 1}
        else:
            assert heard == ['alone'] and hot.unattributed == {'/x': 1}
        intruder.destroy_publisher(second)
        until(lambda: pub.get_subscription_count() == 1 and
              listener.count_publishers('x') == 1, lambda: time.sleep(0.01), 'one publisher')
        pub.publish(String(data='alone again'))
        until(lambda: heard[-1] == 'alone again', lambda: hot.spin_once(0.05), 'handed on again')
        assert conflicts == [True, False]
    finally:
        hot.destroy()
        for node in (listener, intruder, talker):
            node.destroy_node()


def test_attributed_is_for_an_exclusive_input_only(context):
    node = Node('listener', context=context)
    hot = HotPath(node)
    try:
        with pytest.raises(ValueError, match='exclusive'):
            hot.subscribe(String, 'x', lambda m: None, qos.STATE, attributed=True)
    finally:
        hot.destroy()
        node.destroy_node()


class _Info:
    """A stand-in for a HotPath's message info, for CommandAttribution's rule alone."""

    def __init__(self) -> None:
        self.message_info: dict[str, object] = {}
        self.unattributed: dict[str, int] = {}

    def count_unattributed(self, topic: str) -> None:
        self.unattributed[topic] = self.unattributed.get(topic, 0) + 1


def _command(attribution, info, stamp_ns, sequence, **kwargs):
    info.message_info = {'publication_sequence_number': sequence}
    ok, proof = attribution.attribute(stamp_ns, **kwargs)
    if ok:
        attribution.acted(stamp_ns)
    return ok, proof


def test_command_attribution_follows_one_driver_and_finds_a_second_out():
    info = _Info()
    a = CommandAttribution(info, '/cmd')  # type: ignore[arg-type]
    assert _command(a, info, 100, 7) == (True, '')
    assert _command(a, info, 120, 8) == (True, '')
    # A late answer (older stamp) proves nothing and is not acted on; nor is a future stamp.
    assert _command(a, info, 110, 9) == (False, '')
    assert _command(a, info, 200, 10, newest_ns=150) == (False, '')
    # A second answer to a state sent twice is not acted on and proves nothing.
    assert _command(a, info, 120, 11, repeated_ok=True) == (False, '')
    assert not a.proven and info.unattributed == {'/cmd': 3}
    assert _command(a, info, 140, 12) == (True, '')
    # Out of sequence: the samples of a second publisher, however plausible their stamps.
    ok, proof = _command(a, info, 160, 3)
    assert not ok and 'sequence number 3 after 12' in proof and a.proven
    # Proven: nothing is attributed (and the proof is said once) until reset.
    assert _command(a, info, 180, 13) == (False, '')
    a.reset()
    assert _command(a, info, 180, 14) == (True, '')
    # One stamp answered twice, in sequence: two drivers too.
    ok, proof = _command(a, info, 180, 15)
    assert not ok and 'two answers to the state of t=0.000 s' in proof

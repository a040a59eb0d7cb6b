"""Bring managed nodes up in order, as nav2's lifecycle manager does: configure every node, then
activate them one by one in the order given; the graph is ready once every node is active.

:class:`LifecycleManager` lives in a node the caller spins (the launcher's flight monitor): it
calls each node's ``<node>/change_state`` (lifecycle_msgs/srv/ChangeState) and reads
``/rosout`` for the reason a node gives when a transition fails (``configure failed: ...``, see
:mod:`apf_msgs_py.lifecycle`). Every wait is bounded and ends early when the caller says a node
has died.
"""

from __future__ import annotations

from collections.abc import Callable
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

ROSOUT = '/rosout'
REASON_WAIT_S = 2.0
"""Wall seconds a failed transition's reason gets to arrive on /rosout."""
ROSOUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class LifecycleManager:
    """Configure, then activate, the managed nodes ``targets`` (fully qualified names, e.g.
    ``/apf_planner``), from ``node``; the caller spins ``node`` through ``spin``."""

    def __init__(self, node: Node, targets: list[str], spin: Callable[[], None]) -> None:
        self._node, self.targets, self._spin = node, list(targets), spin
        self._change = {t: node.create_client(ChangeState, f'{t}/change_state')
                        for t in self.targets}
        self._get = {t: node.create_client(GetState, f'{t}/get_state') for t in self.targets}
        self.errors: dict[str, list[str]] = {t: [] for t in self.targets}
        """Each target's error lines heard on /rosout."""
        self._loggers = {t.strip('/').replace('/', '.'): t for t in self.targets}
        node.create_subscription(Log, ROSOUT, self._on_log, ROSOUT_QOS)

    def _on_log(self, msg: Log) -> None:
        target = self._loggers.get(msg.name)
        if target is not None and msg.level >= Log.ERROR:
            self.errors[target].append(msg.msg)

    def _wait(self, done: Callable[[], bool], deadline: float,
              dead: Callable[[], bool]) -> bool:
        while not done():
            if dead() or time.monotonic() > deadline:
                return False
            self._spin()
        return True

    def bring_up(self, timeout_s: float, dead: Callable[[], bool] = lambda: False) -> str:
        """Configure every target, then activate each in order; '' when every one is active,
        else what failed (the node, the transition and its reason)."""
        deadline = time.monotonic() + timeout_s
        pending = [t for t in self.targets if not self._change[t].service_is_ready()]
        if not self._wait(lambda: all(self._change[t].service_is_ready() for t in pending),
                          deadline, dead):
            missing = [t for t in pending if not self._change[t].service_is_ready()]
            return f'no lifecycle service from {", ".join(missing)} within {timeout_s:g} s'
        futures = {t: self._change[t].call_async(ChangeState.Request(
            transition=Transition(id=Transition.TRANSITION_CONFIGURE))) for t in self.targets}
        if not self._wait(lambda: all(f.done() for f in futures.values()), deadline, dead):
            return 'no answer to configure within the start-up time'
        failed = [t for t, f in futures.items() if not f.result().success]
        if failed:
            return '; '.join(f'{t} failed to configure: {self._reason(t, deadline, dead)}'
                             for t in failed)
        for t in self.targets:
            future = self._change[t].call_async(ChangeState.Request(
                transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
            if not self._wait(future.done, deadline, dead):
                return f'{t}: no answer to activate within the start-up time'
            if not future.result().success:
                return f'{t} failed to activate: {self._reason(t, deadline, dead)}'
        return ''

    def _reason(self, target: str, deadline: float, dead: Callable[[], bool]) -> str:
        """The node's last error line on /rosout (waited for a little), else a default."""
        end = min(deadline, time.monotonic() + REASON_WAIT_S)
        self._wait(lambda: bool(self.errors[target]), end, dead)
        return self.errors[target][-1] if self.errors[target] else 'no reason given'

    def states(self, timeout_s: float = 5.0) -> dict[str, str]:
        """Each target's lifecycle state label (``active``, ``inactive``, ...; '' if it did not
        answer)."""
        deadline = time.monotonic() + timeout_s
        futures = {t: self._get[t].call_async(GetState.Request()) for t in self.targets
                   if self._get[t].service_is_ready()}
        self._wait(lambda: all(f.done() for f in futures.values()), deadline, lambda: False)
        return {t: futures[t].result().current_state.label
                if t in futures and futures[t].done() else '' for t in self.targets}



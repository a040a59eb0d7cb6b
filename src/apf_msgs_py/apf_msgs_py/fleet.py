"""``/all/<command>``: one vehicle command for every vehicle of a multi-vehicle graph.

The ``fleet_commander`` node serves ``/all/takeoff``, ``/all/land``, ``/all/hold``,
``/all/resume``, ``/all/cancel`` and ``/all/emergency_stop`` (std_srvs/srv/Trigger, as
crazyswarm2's ``all/`` services). Each call is passed on to ``/uavK/<command>`` of every
vehicle K = 1..``vehicles`` at once (the vehicles' planners answer at once), and answers when
every vehicle has: ``success`` when every vehicle's answer is a success, ``message`` every
vehicle's message in turn (``uav1: ...; uav2: ...``). A vehicle whose service is not there, or
that does not answer within :data:`ANSWER_TIMEOUT_S`, counts as a failure and says so; the others
still get the command.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
import threading
from typing import Any

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.task import Future
from std_srvs.srv import Trigger

from apf_msgs_py import names
from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.runtime import ParameterNode, run_node

ANSWER_TIMEOUT_S = 5.0
"""Wall seconds a vehicle's service gets to answer (a planner answers at once)."""
THREADS = 4


@dataclass(frozen=True)
class FleetParams:
    """The fleet commander's parameters."""

    vehicles: int = param(2, 1, 1000, 'vehicles of the graph: /uav1 ... /uavN', runtime=False)
    """How many vehicles (namespaces ``/uav1`` ... ``/uavN``), start-up only."""

    def __post_init__(self) -> None:
        check_declared(self)


PARAMETERS = (('', FleetParams),)
"""The node's parameters: ``(prefix, dataclass)`` (the reference is generated from it)."""


class FleetCommanderNode(ParameterNode):
    """Serves ``/all/<command>`` for every command of :data:`apf_msgs_py.names.COMMANDS`."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(names.FLEET_NODE, **node_kwargs)
        own = self.declare_params(FleetParams)
        self._spaces = [names.vehicle_namespace(k) for k in range(own.vehicles)]
        group = ReentrantCallbackGroup()
        self._vehicle_clients = {
            verb: [self.create_client(Trigger, f'{ns}/{verb}', callback_group=group)
                   for ns in self._spaces] for verb in names.COMMANDS}
        for verb in names.COMMANDS:
            self.create_service(Trigger, f'{names.ALL_NAMESPACE}/{verb}',
                                partial(self._on_command, verb), callback_group=group)
        self.get_logger().info(f'serving {names.ALL_NAMESPACE}/<command> for '
                               f'{len(self._spaces)} vehicles')

    def _on_command(self, verb: str, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        calls: list[Future | None] = [
            c.call_async(Trigger.Request()) if c.service_is_ready() else None
            for c in self._vehicle_clients[verb]]
        # The answers come on the executor's other threads (a reentrant group).
        for future in calls:
            if future is not None:
                answered = threading.Event()
                future.add_done_callback(lambda _, e=answered: e.set())
                answered.wait(ANSWER_TIMEOUT_S)
        parts, ok = [], True
        for ns, future in zip(self._spaces, calls, strict=True):
            label = ns.lstrip('/')
            result = future.result() if future is not None and future.done() else None
            if result is None:
                ok = False
                parts.append(f'{label}: no {verb} service' if future is None else
                             f'{label}: no answer within {ANSWER_TIMEOUT_S:g} s')
                continue
            ok = ok and result.success
            parts.append(f'{label}: {result.message}' if result.success else
                         f'{label}: refused: {result.message}')
        response.success, response.message = ok, '; '.join(parts)
        if ok:  # (rclpy's logger wants one severity per call site)
            self.get_logger().info(f'{names.ALL_NAMESPACE}/{verb}: {response.message}')
        else:
            self.get_logger().warning(f'{names.ALL_NAMESPACE}/{verb}: {response.message}')
        return response


def spin_threads(node: ParameterNode) -> None:
    """Spin ``node`` on a few threads: a service callback waits for the vehicles' answers while
    another thread takes them."""
    executor = MultiThreadedExecutor(num_threads=THREADS)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.shutdown()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``fleet_commander``."""
    run_node(FleetCommanderNode, args, spin=spin_threads)


if __name__ == '__main__':
    main()

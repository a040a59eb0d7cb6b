"""Managed nodes (``rclpy.lifecycle``) for the graph's simulator, planner and controller.

:class:`ManagedNode` is a :class:`~apf_msgs_py.runtime.ParameterNode` with ROS 2's node
lifecycle (``ros2 lifecycle get /apf_planner``, ``ros2 lifecycle set /apf_planner deactivate``;
the ``<node>/change_state``, ``get_state``, ... services). The nodes create their entities when
constructed, as before; the lifecycle says when they act:

- configure: :meth:`ManagedNode.configure` (the node warms its kernels); a ``ValueError`` it
  raises fails the transition, logged as ``configure failed: <reason>``;
- activate: the streams start (:attr:`ManagedNode.active`; :meth:`ManagedNode.activate`);
- deactivate: publishing stops, state is kept (:meth:`ManagedNode.deactivate`);
- cleanup, shutdown: inactive, back to unconfigured / finalized.

``autostart`` (default true, start-up only) configures and activates the node at once when it is
constructed, so a node started alone, or by a graph that does not manage it, runs as it always
has. The launcher starts its nodes with ``autostart`` false and brings the graph up in order
(:mod:`apf_msgs_py.lifecycle_manager`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from apf_msgs_py.core.parameters import check_declared, param
from apf_msgs_py.runtime import ParameterNode


@dataclass(frozen=True)
class LifecycleParams:
    """The lifecycle parameter every managed node declares."""

    autostart: bool = param(True, description='configure and activate at start-up (false: wait '
                            'for a lifecycle manager, the launcher)', runtime=False)
    """Configure and activate when constructed (start-up only)."""

    def __post_init__(self) -> None:
        check_declared(self)


class ManagedNode(LifecycleNodeMixin, ParameterNode):
    """A parameter node with the ROS 2 lifecycle (see the module docstring).

    Subclasses call :meth:`start_lifecycle` at the end of their constructor and gate their
    streams on :attr:`active`.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        ParameterNode.__init__(self, node_name, **kwargs)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        self.active = False
        """Whether the node is in the active state: its streams run."""
        self._lifecycle = self.declare_params(LifecycleParams)

    def start_lifecycle(self) -> None:
        """With ``autostart``: configure and activate now."""
        if not self._lifecycle.autostart:
            self.get_logger().info('unconfigured: waiting for a lifecycle manager')
            return
        self.trigger_configure()
        self.trigger_activate()

    # --- hooks for the subclasses ------------------------------------------------------------

    def configure(self) -> None:
        """Get ready to run (warm the kernels); raise ``ValueError`` with the reason if not."""

    def activate(self) -> None:
        """The streams start (called just before :attr:`active` turns true)."""

    def deactivate(self) -> None:
        """The streams stop (called with :attr:`active` already false); state is kept."""

    # --- rclpy.lifecycle transitions ---------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.configure()
        except ValueError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('configured')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.activate()
        self.active = True
        self.get_logger().info('active')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate()
        self.get_logger().info('inactive')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.active = False
            self.deactivate()
        return TransitionCallbackReturn.SUCCESS

"""Shared node plumbing: the Jazzy ``main()`` shape and dataclass-backed parameters.

Every gain and limit of a core is a field of a frozen dataclass; a node declares one ROS parameter
per field (with a descriptor naming the units and a floating-point range), reads them once into
the dataclass, and rebuilds it on a parameter set. The dataclass's own validation is the truth: a
value it refuses is refused by the parameter callback with its reason.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import dataclasses
import math
import signal
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

T = TypeVar('T')


@dataclasses.dataclass(frozen=True)
class FloatRange:
    """Closed range announced in a parameter descriptor (what ``ros2 param describe`` shows)."""

    low: float
    high: float
    description: str = ''


def declare_dataclass(
    node: Node,
    cls: type[T],
    prefix: str,
    ranges: Mapping[str, FloatRange],
    defaults: T | None = None,
) -> T:
    """Declare one parameter per float field of ``cls`` and return the dataclass they make.

    Args:
        node: the node that owns the parameters.
        cls: a frozen dataclass whose float fields are the parameters.
        prefix: parameter namespace, e.g. ``'apf'`` gives ``apf.influence_radius_m``.
        ranges: descriptor range and description per field name; every float field needs one.
        defaults: the values to declare with (default: the dataclass defaults).

    Raises:
        ValueError: the declared values (from a params file or the command line) are refused by
            the dataclass, with its reason.
    """
    base = defaults if defaults is not None else cls()
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        default = getattr(base, f.name)
        if not isinstance(default, float) or f.name not in ranges:
            continue
        rng = ranges[f.name]
        descriptor = ParameterDescriptor(
            description=rng.description or f.name,
            floating_point_range=[
                FloatingPointRange(from_value=rng.low, to_value=rng.high, step=0.0)
            ],
        )
        param = node.declare_parameter(f'{prefix}.{f.name}', default, descriptor)
        values[f.name] = float(param.value)
    return dataclasses.replace(base, **values)  # type: ignore[type-var]


def dataclass_update(
    current: T, prefix: str, params: Iterable[Parameter]
) -> tuple[T | None, str]:
    """Apply the parameters of one set request under ``prefix`` to ``current``.

    Returns:
        ``(new_value, '')`` when the set is valid (``new_value`` is ``current`` when no parameter
        of ``prefix`` is in it), or ``(None, reason)`` when the dataclass refuses it.
    """
    changes: dict[str, float] = {}
    names = {f.name for f in dataclasses.fields(current)}  # type: ignore[arg-type]
    for p in params:
        if not p.name.startswith(prefix + '.'):
            continue
        field_name = p.name[len(prefix) + 1:]
        if field_name not in names:
            continue
        value = p.value
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return None, f'{p.name} must be a number, got {value!r}'
        if not math.isfinite(float(value)):
            return None, f'{p.name} must be finite, got {value!r}'
        changes[field_name] = float(value)
    if not changes:
        return current, ''
    try:
        return dataclasses.replace(current, **changes), ''  # type: ignore[type-var]
    except ValueError as exc:
        return None, str(exc)


def set_result(reason: str) -> SetParametersResult:
    """A ``SetParametersResult`` that succeeds when ``reason`` is empty."""
    return SetParametersResult(successful=not reason, reason=reason)


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             spin: Callable[[Node], None] = rclpy.spin) -> None:
    """Spin one node the Jazzy way: clean exit on Ctrl-C (SIGINT) and on SIGTERM.

    ``rclpy.init`` installs handlers for both signals; they shut the context down, which ends
    ``spin`` with ``ExternalShutdownException`` (SIGTERM) or ``KeyboardInterrupt`` (SIGINT). A
    message being taken at that instant can fail inside rclpy with a ``RuntimeError``; once the
    context is shut down that is the shutdown, not a fault. Further signals are ignored while the
    node cleans up, so a second Ctrl-C cannot leave it half destroyed. ``spin`` runs the node
    until shutdown (default ``rclpy.spin``).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

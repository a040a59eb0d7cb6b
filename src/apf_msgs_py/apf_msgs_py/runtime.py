"""Shared node plumbing: the Jazzy ``main()`` shape and parameters declared by dataclass fields.

Every parameter of a node is a field of a frozen dataclass made by
:func:`apf_msgs_py.core.parameters.param` (default, range, description with units, whether it may
change at run time). :class:`ParameterNode` declares one ROS parameter per field, with a full
``ParameterDescriptor`` derived from that declaration (description, range, ``read_only`` for a
start-up-only parameter), reads them once into the dataclass, and :func:`dataclass_update` applies
a set request to it. The declaration and the dataclass's own validation are the truth:

- a whole number for a floating-point parameter is that number (at start-up and at run time);
- a run-time set of a start-up-only parameter is refused with ``"<name> is read at start-up
  only"`` (before rclpy's own read-only check, so every node answers the same way);
- a value of the wrong type, out of range or refused by the dataclass is refused with its reason;
  at start-up that stops the node with one line naming the parameter, the value and the bound
  (:func:`run_node`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
import dataclasses
import math
import os
import signal
import sys
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter

from apf_msgs_py.core.parameters import (
    STARTUP_ONLY_REASON,
    Declaration,
    Kind,
    ParameterValueError,
    coerce,
    declarations,
)

T = TypeVar('T')


def descriptor_of(decl: Declaration) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one declared field (what ``ros2 param describe`` shows).

    Every parameter is declared with ``dynamic_typing``: rclpy would otherwise refuse an
    integer for a floating-point parameter before the node sees it; the type check is
    :func:`apf_msgs_py.core.parameters.coerce`.
    """
    spec = decl.spec
    descriptor = ParameterDescriptor(description=spec.description, read_only=not spec.runtime,
                                     dynamic_typing=True)
    if decl.kind is Kind.FLOAT:
        assert spec.low is not None and spec.high is not None
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif decl.kind is Kind.INT:
        assert spec.low is not None and spec.high is not None
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return descriptor


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


class ParameterNode(Node):
    """A ``Node`` whose parameters are declared from dataclass fields (see the module
    docstring)."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._declared: dict[str, Declaration] = {}
        self.add_pre_set_parameters_callback(self._numbers_as_floats)

    def declare_params(self, cls: type[T], prefix: str = '', defaults: T | None = None) -> T:
        """Declare one parameter per declared field of ``cls`` and return the dataclass they
        make.

        Args:
            cls: a frozen dataclass whose fields are made by ``param``.
            prefix: parameter namespace, e.g. ``'apf'`` gives ``apf.influence_radius_m``; ``''``
                declares the fields by their own names.
            defaults: the values to declare with (default: the dataclass defaults).

        Raises:
            ParameterValueError: a declared value (from a params file or the command line) is of
                the wrong type, out of range or refused by the dataclass, with the reason.
        """
        base = defaults if defaults is not None else cls()
        values: dict[str, Any] = {}
        for decl in declarations(cls):
            name = decl.full_name(prefix)
            default = _ros_value(getattr(base, decl.field))
            try:
                declared = self.declare_parameter(name, default, descriptor_of(decl))
            except InvalidParameterValueException:
                # rclpy refused the value by the range: declare it once more without the range,
                # only to read it and refuse it in the words of every other refusal.
                unchecked = descriptor_of(decl)
                unchecked.floating_point_range, unchecked.integer_range = [], []
                declared = self.declare_parameter(name, default, unchecked)
            values[decl.field] = coerce(name, decl.kind, decl.spec, declared.value)
            self._declared[name] = decl
        try:
            return dataclasses.replace(base, **values)  # type: ignore[type-var]
        except ParameterValueError:
            raise
        except ValueError as exc:
            raise ParameterValueError(str(exc)) from None

    def startup_only_refusal(self, params: Iterable[Parameter]) -> str:
        """The refusal of a set request that names a start-up-only parameter ('' if none)."""
        for p in params:
            decl = self._declared.get(p.name)
            if decl is not None and not decl.spec.runtime:
                return STARTUP_ONLY_REASON.format(name=p.name)
        return ''

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """rclpy's, after refusing a start-up-only parameter with the reason (the parameter
        services call this)."""
        reason = self.startup_only_refusal(parameter_list)
        if reason:
            return set_result(reason)
        return super().set_parameters_atomically(parameter_list)

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """One :meth:`set_parameters_atomically` per parameter, as rclpy's does."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    def _numbers_as_floats(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set: an integer (array) for a floating-point parameter (list) becomes the double
        (array) it says, so rclpy checks its range and stores it as a double."""
        out = []
        for p in params:
            decl = self._declared.get(p.name)
            if decl is not None and decl.kind is Kind.FLOAT and \
                    p.type_ is Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif decl is not None and decl.kind is Kind.FLOAT_LIST and \
                    p.type_ is Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out


def dataclass_update(
    current: T, prefix: str, params: Iterable[Parameter]
) -> tuple[T | None, str]:
    """Apply the parameters of one set request under ``prefix`` to ``current``.

    A declared field (``param``) is checked by its declaration: a start-up-only one is refused
    with ``"<name> is read at start-up only"``, a value by
    :func:`apf_msgs_py.core.parameters.coerce`. A field without a declaration takes a finite
    number (as a float). The dataclass then validates the whole.

    Returns:
        ``(new_value, '')`` when the set is valid (``new_value`` is ``current`` when no parameter
        of ``prefix`` is in it), or ``(None, reason)`` when it is refused.
    """
    declared = {d.field: d for d in declarations(type(current))}
    names = {f.name for f in dataclasses.fields(current)}  # type: ignore[arg-type]
    changes: dict[str, Any] = {}
    head = prefix + '.' if prefix else ''
    for p in params:
        if not p.name.startswith(head):
            continue
        field_name = p.name[len(head):]
        if field_name not in names:
            continue
        decl = declared.get(field_name)
        try:
            if decl is None:
                changes[field_name] = _number(p.name, p.value)
            elif not decl.spec.runtime:
                return None, STARTUP_ONLY_REASON.format(name=p.name)
            else:
                changes[field_name] = coerce(p.name, decl.kind, decl.spec, p.value)
        except ParameterValueError as exc:
            return None, str(exc)
    if not changes:
        return current, ''
    try:
        return dataclasses.replace(current, **changes), ''  # type: ignore[type-var]
    except ValueError as exc:
        return None, str(exc)


def _number(name: str, value: object) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ParameterValueError(f'{name} must be a number, got {value!r}')
    if not math.isfinite(float(value)):
        raise ParameterValueError(f'{name} must be finite, got {value!r}')
    return float(value)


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

    A parameter value the node refuses at start-up (:class:`ParameterValueError`) stops it with one
    error line naming the parameter, the value and the bound, and exit status 1 (no traceback:
    it is the user's input, not a fault).
    """
    rclpy.init(args=args)
    node = None
    refused = False
    try:
        node = factory()
        spin(node)
    except ParameterValueError as exc:
        refused = True
        program = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'node'
        get_logger(program).fatal(f'parameter refused: {exc}')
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
    if refused:
        raise SystemExit(1)

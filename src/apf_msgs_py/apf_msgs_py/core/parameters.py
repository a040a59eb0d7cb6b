"""Node parameters declared once, as fields of the cores' frozen dataclasses (no ROS here).

A parameter is a dataclass field made by :func:`param`: its default, its closed range (for a
number), its description with units, and whether a node takes a change of it at run time. The
node side (:mod:`apf_msgs_py.runtime`) turns these declarations into ``declare_parameter`` calls
with a full ``ParameterDescriptor`` and into the validation of set requests; nothing restates
them.

The type of a parameter is the type of its default: ``float``, ``int``, ``bool``, ``str`` or a
tuple of floats (a ROS double array). :func:`coerce` is the one type and range check: a whole
number given for a floating-point parameter is that number as a float; a bool is not a number;
anything else of the wrong type, a non-finite number or a value outside the range is refused
with :class:`ParameterValueError`, whose message names the parameter, the value and the bound.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass
from enum import Enum
import math
from typing import Any

METADATA_KEY = 'apf_parameter'
"""Key of the :class:`ParameterSpec` in a dataclass field's metadata."""

STARTUP_ONLY_REASON = '{name} is read at start-up only'
"""The refusal of a run-time set of a start-up-only parameter (``name`` is the full name)."""


class ParameterValueError(ValueError):
    """A parameter value is refused; the message names the parameter, the value and why."""


class Kind(Enum):
    """The type of a declared parameter (the type of its default)."""

    FLOAT = 'float'
    INT = 'int'
    BOOL = 'bool'
    STR = 'str'
    FLOAT_LIST = 'float list'


@dataclass(frozen=True)
class ParameterSpec:
    """What a node declares about one parameter besides its default."""

    description: str
    """What it is, with its units (shown by ``ros2 param describe``)."""
    low: float | None = None
    """Lowest allowed value (numbers only; the range is closed)."""
    high: float | None = None
    """Highest allowed value (numbers only)."""
    runtime: bool = True
    """Whether the node takes a change at run time; if not, it reads it at start-up only."""


@dataclass(frozen=True)
class Declaration:
    """One declared field of a parameter dataclass."""

    field: str
    """The dataclass field name (the parameter name under its prefix)."""
    default: Any
    kind: Kind
    spec: ParameterSpec

    def full_name(self, prefix: str) -> str:
        """The ROS parameter name: ``prefix.field``, or ``field`` without a prefix."""
        return f'{prefix}.{self.field}' if prefix else self.field


def kind_of(value: object) -> Kind:
    """The :class:`Kind` of a default value (``ValueError`` for any other type)."""
    if isinstance(value, bool):
        return Kind.BOOL
    if isinstance(value, int):
        return Kind.INT
    if isinstance(value, float):
        return Kind.FLOAT
    if isinstance(value, str):
        return Kind.STR
    if isinstance(value, tuple) and value and all(isinstance(v, float) for v in value):
        return Kind.FLOAT_LIST
    raise ValueError(f'a parameter default must be a float, int, bool, str or a tuple of '
                     f'floats, got {value!r}')


def param(default: Any, low: float | None = None, high: float | None = None,
          description: str = '', runtime: bool = True) -> Any:
    """A dataclass field that is a node parameter (see the module docstring).

    Args:
        default: the default value; its type is the parameter's type.
        low, high: the closed range of a number (both, or neither for bool, str and lists).
        description: what it is, with units.
        runtime: ``False`` for a parameter the node reads at start-up only.

    Raises:
        ValueError: the declaration itself is inconsistent (no description, a range on a
            non-number, a number without a range, a default outside its range).
    """
    kind = kind_of(default)
    if not description:
        raise ValueError(f'parameter with default {default!r} needs a description')
    numeric = kind in (Kind.FLOAT, Kind.INT)
    if numeric != (low is not None and high is not None) or (low is None) != (high is None):
        raise ValueError(f'parameter {description!r}: a number needs a range (low and high), '
                         'and only a number has one')
    spec = ParameterSpec(description=description, low=low, high=high, runtime=runtime)
    if numeric:
        coerce(description, kind, spec, default)  # the default lies in its own range
    return dataclasses.field(default=default, metadata={METADATA_KEY: spec})


def declarations(cls: type) -> tuple[Declaration, ...]:
    """The declared fields of a parameter dataclass (the fields made by :func:`param`)."""
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(METADATA_KEY)
        if spec is not None:
            out.append(Declaration(field=f.name, default=f.default, kind=kind_of(f.default),
                                   spec=spec))
    return tuple(out)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_range(name: str, spec: ParameterSpec, value: float) -> None:
    assert spec.low is not None and spec.high is not None
    if not spec.low <= value <= spec.high:
        raise ParameterValueError(f'{name} must lie in [{spec.low:g}, {spec.high:g}], '
                               f'got {value!r}')


def coerce(name: str, kind: Kind, spec: ParameterSpec, value: object) -> Any:
    """``value`` as the parameter ``name`` of ``kind`` takes it, or :class:`ParameterValueError`.

    A whole number for a float parameter becomes that float; a bool is not a number; a list of
    numbers for a float list becomes a tuple of floats.
    """
    if kind is Kind.FLOAT:
        if not _is_number(value):
            raise ParameterValueError(f'{name} must be a number, got {value!r}')
        number = float(value)  # type: ignore[arg-type]
        if not math.isfinite(number):
            raise ParameterValueError(f'{name} must be finite, got {value!r}')
        _check_range(name, spec, number)
        return number
    if kind is Kind.INT:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ParameterValueError(f'{name} must be a whole number, got {value!r}')
        _check_range(name, spec, value)
        return value
    if kind is Kind.BOOL:
        if not isinstance(value, bool):
            raise ParameterValueError(f'{name} must be true or false, got {value!r}')
        return value
    if kind is Kind.STR:
        if not isinstance(value, str):
            raise ParameterValueError(f'{name} must be a string, got {value!r}')
        return value
    if not isinstance(value, Sequence) or isinstance(value, str) or not value or not all(
            _is_number(v) and math.isfinite(v) for v in value):
        raise ParameterValueError(f'{name} must be a list of finite numbers, got {value!r}')
    return tuple(float(v) for v in value)


def check_declared(instance: object, prefix: str = '') -> None:
    """Check every declared field of a parameter dataclass against its declaration (type and
    range), naming a field refused by its full name (``prefix.field``).

    For a dataclass whose declared ranges are its whole validation: its ``__post_init__`` calls
    this, so the core refuses what the node refuses, from the one declaration.

    Raises:
        ParameterValueError: with the reason of :func:`coerce`.
    """
    for decl in declarations(type(instance)):
        coerce(decl.full_name(prefix), decl.kind, decl.spec, getattr(instance, decl.field))

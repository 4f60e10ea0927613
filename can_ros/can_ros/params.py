"""
Parameters -> one frozen dataclass: the way every node of the CAN stack is configured.

Each field of the dataclass becomes a ROS parameter of the same name, declared with the field's
default and its docstring as the description, so `ros2 param describe` explains it and a YAML
parameter file sets it. Values are checked against the field's type here, with a message that
names the parameter, instead of rclpy's bare type error; an int given for a float field is
accepted (YAML writes 50 for 50.0).

Every field is fixed at start: its descriptor is ``read_only``, so rclpy itself refuses a later
``ros2 param set`` with a reason. A field declared with :func:`param` ``(runtime=True)`` may be
set while the node runs (the node's on-set callback acts on it), and ``low``/``high`` put an
IntegerRange or FloatingPointRange in the descriptor, which rclpy checks at start and on every
set. ``topic=True`` marks a topic name: it is checked with the node's own name resolution, so
``'bad topic!'`` is refused naming the parameter instead of ending the process with a traceback
(issue 14). A runtime change goes through :func:`check_change` in the node's on-set callback:
the same type, range and topic checks, and the reason of a refusal; the node keeps running.
"""

import dataclasses
import typing
from typing import Any, Optional, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException, NameValidationException
from rclpy.node import Node

RUNTIME = 'can_ros.runtime'
"""Field metadata key: the parameter may be set while the node runs."""
RANGE = 'can_ros.range'
"""Field metadata key: (low, high) of a numeric parameter, both included."""
TOPIC = 'can_ros.topic'
"""Field metadata key: the parameter is a topic name ('' allowed where it is the default)."""

C = TypeVar('C')


def param(default: Any, *, runtime: bool = False, low: Optional[float] = None,
          high: Optional[float] = None, topic: bool = False) -> Any:
    """
    Return a dataclass field for a parameter: settable at runtime, ranged, a topic name.

    ``low`` and ``high`` bound an int or float field (both included; give both).
    """
    metadata: dict[str, Any] = {}
    if runtime:
        metadata[RUNTIME] = True
    if topic:
        metadata[TOPIC] = True
    if low is not None or high is not None:
        if low is None or high is None:
            raise ValueError('a parameter range needs both low and high')
        metadata[RANGE] = (low, high)
    return dataclasses.field(default=default, metadata=metadata)


def runtime_parameters(cls: type) -> frozenset[str]:
    """Return the names of the fields of ``cls`` that may be set while the node runs."""
    return frozenset(f.name for f in dataclasses.fields(cls) if f.metadata.get(RUNTIME))


def descriptor_for(field: dataclasses.Field, kind: Any, description: str) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a config field: read-only unless runtime, ranged."""
    descriptor = ParameterDescriptor(description=description, dynamic_typing=True,
                                     read_only=not field.metadata.get(RUNTIME, False))
    bounds = field.metadata.get(RANGE)
    if bounds is not None:
        low, high = bounds
        if kind is int:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                     step=1)]
        elif kind is float:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
        else:
            raise TypeError(f'field {field.name!r}: a range needs an int or float field')
        descriptor.additional_constraints = f'in [{low}, {high}]'
    return descriptor


class ParameterError(ValueError):
    """A parameter has the wrong type or value; the text names it."""


def _field_docs(cls: type) -> dict[str, str]:
    """Docstrings written under the fields of ``cls`` (attribute docstrings), by field name."""
    import ast
    import inspect
    import textwrap
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    docs = {}
    body = tree.body[0].body
    for node, following in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) \
                and isinstance(following, ast.Expr) \
                and isinstance(following.value, ast.Constant):
            docs[node.target.id] = ' '.join(str(following.value.value).split())
    return docs


def _coerce(name: str, value: Any, kind: Any) -> Any:
    origin = typing.get_origin(kind)
    if kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ParameterError(f'parameter {name!r} must be a number, got {value!r}')
    if kind in (int, str, bool):
        if type(value) is kind:
            return value
        raise ParameterError(f'parameter {name!r} must be {kind.__name__}, got {value!r}')
    if origin in (tuple, list):
        inner = typing.get_args(kind)[0]
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f'parameter {name!r} must be a list, got {value!r}')
        return tuple(_coerce(name, v, inner) for v in value)
    return value


def _check_range(field: dataclasses.Field, value: Any) -> Any:
    # rclpy checks the range of a value of the field's own type; with dynamic typing an int
    # given for a float field (YAML's 50 for 50.0) reaches here unchecked.
    bounds = field.metadata.get(RANGE)
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise ParameterError(f'parameter {field.name!r} must be in [{bounds[0]}, {bounds[1]}], '
                             f'got {value!r}')
    return value


def _check_topic(node: Node, field: dataclasses.Field, value: Any) -> Any:
    """Raise ParameterError unless a topic field's value is a valid topic name for ``node``."""
    if not field.metadata.get(TOPIC) or (value == '' and field.default == ''):
        return value
    try:
        node.resolve_topic_name(value)
    except (NameValidationException, RuntimeError, ValueError) as exc:
        why = str(exc).splitlines()[0].split(', at /')[0]
        why = why.replace('failed to resolve name: ', '')
        raise ParameterError(
            f'parameter {field.name!r} is {value!r}, not a valid topic name ({why})') from None
    return value


def check_change(node: Node, cls: type, name: str, value: Any) -> tuple[Any, str]:
    """
    Check a runtime change of parameter ``name`` of config ``cls``.

    Return (the coerced value, '') when it may be applied, else (None, the reason naming the
    parameter). A name that is not a field of ``cls`` (``use_sim_time``) passes unchanged.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        return value, ''
    field = fields[name]
    try:
        coerced = _coerce(name, value, typing.get_type_hints(cls)[name])
        _check_topic(node, field, _check_range(field, coerced))
    except ParameterError as exc:
        return None, str(exc)
    if not field.metadata.get(RUNTIME):
        return None, f'parameter {name!r} is fixed at start'
    return coerced, ''


def check_changes(node: Node, cls: type, params: list) -> tuple[list[tuple[str, Any]], str]:
    """
    Check a set-parameters request against config ``cls`` (:func:`check_change` for each).

    Return ([(name, coerced value), ...], '') when every change may be applied, else
    ([], the first refusal's reason), logged as a warning: a node applies all or nothing.
    """
    changes = []
    for item in params:
        value, reason = check_change(node, cls, item.name, item.value)
        if reason:
            node.get_logger().warning(f'refused: {reason}')
            return [], reason
        changes.append((item.name, value))
    return changes, ''


def declare_config(node: Node, cls: type[C], overrides: dict[str, Any] | None = None) -> C:
    """
    Declare one parameter per field of ``cls`` on ``node`` and return the built dataclass.

    Raises ParameterError naming the parameter when a value has the wrong type, is out of its
    range, or the dataclass refuses it.
    """
    docs = _field_docs(cls)
    hints = typing.get_type_hints(cls)
    values = {}
    for field in dataclasses.fields(cls):  # type: ignore[arg-type]
        default = field.default if field.default is not dataclasses.MISSING \
            else field.default_factory()  # type: ignore[misc]
        if isinstance(default, tuple):
            default = list(default)
        descriptor = descriptor_for(field, hints[field.name], docs.get(field.name, ''))
        if overrides and field.name in overrides:
            default = overrides[field.name]
        try:
            values[field.name] = node.declare_parameter(field.name, default, descriptor).value
        except InvalidParameterValueException as exc:
            # rclpy checked the descriptor's range: one line, as for every refused parameter.
            raise ParameterError(f'parameter {field.name!r}: {exc}') from None
    return _build(node, cls, values)


def read_config(node: Node, cls: type[C]) -> C:
    """
    Build ``cls`` again from the current values of the parameters declare_config declared.

    A lifecycle node reads its parameters on ``configure``, so a value set while it was
    unconfigured takes effect then.
    """
    return _build(node, cls, {field.name: node.get_parameter(field.name).value
                              for field in dataclasses.fields(cls)})  # type: ignore[arg-type]


def _build(node: Node, cls: type[C], raw: dict[str, Any]) -> C:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values = {}
    for name, value in raw.items():
        if value is None:
            raise ParameterError(f'parameter {name!r} has no value')
        values[name] = _check_topic(node, fields[name], _check_range(
            fields[name], _coerce(name, value, hints[name])))
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterError(str(exc)) from exc  # run_node prints it after the node's name

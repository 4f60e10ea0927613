"""
Parameters -> one frozen dataclass: the way every node of the CAN stack is configured.

Each field of the dataclass becomes a ROS parameter of the same name, declared with the field's
default and its docstring as the description, so `ros2 param describe` explains it and a YAML
parameter file sets it. Values are checked against the field's type here, with a message that
names the parameter, instead of rclpy's bare type error; an int given for a float field is
accepted (YAML writes 50 for 50.0).
"""

import dataclasses
import typing
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node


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


def declare_config(node: Node, cls: type, overrides: dict[str, Any] | None = None) -> Any:
    """Declare one parameter per field of ``cls`` on ``node`` and return the built dataclass."""
    docs = _field_docs(cls)
    hints = typing.get_type_hints(cls)
    values = {}
    for field in dataclasses.fields(cls):
        default = field.default if field.default is not dataclasses.MISSING \
            else field.default_factory()
        if isinstance(default, tuple):
            default = list(default)
        descriptor = ParameterDescriptor(description=docs.get(field.name, ''),
                                         dynamic_typing=True)
        if overrides and field.name in overrides:
            default = overrides[field.name]
        value = node.declare_parameter(field.name, default, descriptor).value
        if value is None:
            raise ParameterError(f'parameter {field.name!r} has no value')
        values[field.name] = _coerce(field.name, value, hints[field.name])
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{node.get_name()}: {exc}') from exc

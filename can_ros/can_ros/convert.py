"""
Convert ROS 2 messages to and from plain Python values and records, without rosidl_runtime_py.

ros2cli (and with it rosidl_runtime_py) is not installable from the PyPI wheels, so this module
does the little that the project needs: resolve a type name such as ``can_msgs/msg/RobotState``
to its class, turn a message into nested dicts and lists (and back) through the fields that
rosidl generates (``get_fields_and_field_types``), and turn a message into a simulator record
and back (:func:`record_from_message`, :func:`message_from_record`). It imports no rclpy: the
cores use it on messages decoded from bags.
"""

import array
import importlib
from typing import Any, Protocol, TypeVar

import numpy as np


class MessageTypeError(ValueError):
    """A type name does not name an importable ROS 2 message or service."""


def get_interface_class(type_name: str) -> type:
    """Return the class of ``pkg/msg/Name`` (or ``pkg/srv/Name``); raise MessageTypeError."""
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] not in ('msg', 'srv') or not all(parts):
        raise MessageTypeError(
            f'type {type_name!r} is not of the form package/msg/Name or package/srv/Name')
    package, kind, name = parts
    try:
        module = importlib.import_module(f'{package}.{kind}')
    except ImportError as exc:
        raise MessageTypeError(f'type {type_name!r}: package {package!r} not found ({exc})')
    try:
        return getattr(module, name)
    except AttributeError:
        raise MessageTypeError(f'type {type_name!r}: {package}.{kind} has no {name!r}') from None


def _is_message(value: Any) -> bool:
    return hasattr(type(value), 'get_fields_and_field_types')


def message_to_dict(msg: Any) -> dict[str, Any]:
    """Return the message's fields as nested dicts, lists and Python scalars."""
    out: dict[str, Any] = {}
    for field in msg.get_fields_and_field_types():
        out[field] = _to_plain(getattr(msg, field))
    return out


def _to_plain(value: Any) -> Any:
    if _is_message(value):
        return message_to_dict(value)
    if isinstance(value, bytes):  # a ``byte`` field (DiagnosticStatus.level): its number
        return value[0] if len(value) == 1 else list(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if hasattr(value, 'tolist'):  # array.array of a sequence<float64>, numpy scalars
        return value.tolist()
    return value


def dict_to_message(cls: type, values: dict[str, Any]) -> Any:
    """Build a ``cls`` message from a dict; unknown field names raise KeyError naming them."""
    msg = cls()
    fields = msg.get_fields_and_field_types()
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise KeyError(f'{cls.__name__} has no field(s) {unknown}; fields: {sorted(fields)}')
    for field, value in values.items():
        current = getattr(msg, field)
        if isinstance(current, bytes) and isinstance(value, int):
            value = bytes([value])
        elif _is_message(current) and isinstance(value, dict):
            value = dict_to_message(type(current), value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            slot_type = fields[field]
            inner = slot_type[len('sequence<'):-1] if slot_type.startswith('sequence<') \
                else slot_type.split('[')[0]
            inner_cls = get_interface_class(inner.replace('/', '/msg/', 1))
            value = [dict_to_message(inner_cls, v) for v in value]
        setattr(msg, field, value)
    return msg


class Record(Protocol):
    """A simulator record (``can_sim.records``): a dataclass with the conversions of one env."""

    def to_single(self, i: int = 0) -> dict[str, Any]:
        """Fields of env ``i`` as plain Python values."""

    @classmethod
    def from_single(cls, **fields: Any) -> Any:
        """Build an N = 1 record from one message's fields."""

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the record's fields (the message fields it is built from)."""


R = TypeVar('R', bound=Record)


def record_from_message(record_type: type[R], msg: Any) -> R:
    """
    Build an N = 1 record of ``record_type`` from a message's fields of the same names.

    ``msg`` is an rclpy message or one decoded from a bag (any object with those attributes);
    float64 values are kept bit for bit.
    """
    values = {}
    for name in record_type.field_names():
        value = getattr(msg, name)
        # Arrays and scalars go to from_single as they are (it copies arrays); the rest
        # (lists of strings, nested values of a bag's decoder) through _to_plain.
        values[name] = value if isinstance(value, _AS_THEY_ARE) else _to_plain(value)
    return record_type.from_single(**values)


_AS_THEY_ARE = (array.array, np.ndarray, float, int, str)


def message_from_record(cls: type, record: Record, i: int = 0, **extra: Any) -> Any:
    """Build a ``cls`` message from env ``i`` of ``record``, plus ``extra`` fields (stamps)."""
    return cls(**extra, **record.to_single(i))

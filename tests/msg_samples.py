"""Fully populated sample messages of every can_msgs interface, for round-trip tests."""

import importlib
import pathlib
from typing import Any

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
MSG_NAMES = sorted(p.stem for p in (ROOT / 'can_msgs' / 'msg').glob('*.msg'))
SRV_NAMES = sorted(p.stem for p in (ROOT / 'can_msgs' / 'srv').glob('*.srv'))

_INTS = {'uint8': (0, 255), 'uint16': (0, 65535), 'uint32': (0, 2**32 - 1),
         'uint64': (0, 2**63), 'int8': (-128, 127), 'int32': (-2**31, 2**31 - 1),
         'int64': (-2**62, 2**62)}


def _value(type_name: str, rng: np.random.Generator) -> Any:
    if type_name in ('double', 'float'):
        return float(np.float32(rng.normal())) if type_name == 'float' else float(rng.normal())
    if type_name == 'string':
        return 'name_' + ''.join(rng.choice(list('abcxyz_0123'), size=int(rng.integers(1, 12))))
    if type_name == 'boolean':
        return bool(rng.integers(0, 2))
    if type_name in _INTS:
        low, high = _INTS[type_name]
        return int(rng.integers(low, high))
    raise NotImplementedError(type_name)


def sample_message(cls: type, seed: int = 0) -> Any:
    """Return a ``cls`` message whose every field holds a non-default value."""
    rng = np.random.default_rng(seed)
    msg = cls()
    for field, type_name in msg.get_fields_and_field_types().items():
        if type_name.startswith('sequence<'):
            inner = type_name[len('sequence<'):-1]
            value = [_value(inner, rng) for _ in range(int(rng.integers(1, 6)))]
        elif type_name.endswith(']'):
            inner, size = type_name[:-1].split('[')
            value = [_value(inner, rng) for _ in range(int(size))]
        elif '/' in type_name:  # a nested message (std_msgs/Header)
            value = sample_message(type(getattr(msg, field)), int(rng.integers(0, 2**31)))
        else:
            value = _value(type_name, rng)
        setattr(msg, field, value)
    return msg


def msg_class(name: str) -> type:
    """Return can_msgs.msg.<name>."""
    return getattr(importlib.import_module('can_msgs.msg'), name)


def srv_class(name: str) -> type:
    """Return can_msgs.srv.<name>."""
    return getattr(importlib.import_module('can_msgs.srv'), name)


def to_plain(msg: Any) -> dict:
    """Return the message's fields as plain Python values (lists for arrays)."""
    out = {}
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if hasattr(type(value), 'get_fields_and_field_types'):
            out[field] = to_plain(value)
            continue
        out[field] = value.tolist() if hasattr(value, 'tolist') else (
            list(value) if isinstance(value, (list, tuple)) else value)
    return out

"""
Decode a bag's messages with the definition the bag stores, and carry them to a newer one.

A bag holds each type's complete ``ros2msg`` definition, so a message recorded under an older
definition of a type still decodes, field by field (``mcap_ros2``'s dynamic decoder, no
rclpy). :func:`upgrade_values` then maps the decoded fields onto the fields of the definition
installed now: fields both have are kept, fields only the bag has are dropped, fields only the
installed type has keep their defaults, with one rule for the change of issue 15: a
``std_msgs/Header header`` that the old definition lacked is filled from its ``stamp_ns``
(wall-clock ns), with frame ``world`` for the spatial types.

The player uses this for every topic whose recorded type hash differs from the installed one,
so bags recorded before a message change still play on a graph built after it.
"""

import types
from typing import Any, Callable, Mapping

from can_bag.errors import BagError
from can_bag.records import MessageDefinition, SCHEMA_ENCODING_MSG
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

LEGACY_FRAMES = {
    'can_msgs/msg/RobotState': 'world',
    'can_msgs/msg/ObstacleState': 'world',
    'can_msgs/msg/DoorState': 'world',
}
"""frame_id given to an upgraded header, by type ('' for the others)."""

NS_PER_S = 1_000_000_000


class DefinitionError(BagError):
    """A topic's recorded definition cannot decode its messages."""


def decoder_for(definition: MessageDefinition) -> Callable[[bytes], Any]:
    """Return a function that decodes CDR bytes with ``definition`` (raise DefinitionError)."""
    if definition.encoding != SCHEMA_ENCODING_MSG or not definition.text:
        raise DefinitionError(f'{definition.type_name}: the bag holds no ros2msg definition '
                              f'(encoding {definition.encoding!r})')
    schema = Schema(id=1, name=definition.type_name, encoding=definition.encoding,
                    data=definition.text.encode())
    decoder = DecoderFactory().decoder_for('cdr', schema)
    if decoder is None:
        raise DefinitionError(f'{definition.type_name}: no decoder for its definition')
    return decoder


def to_plain(decoded: Any) -> Any:
    """Turn a decoded message (nested SimpleNamespace objects) into dicts, lists and scalars."""
    if isinstance(decoded, types.SimpleNamespace):
        # mcap_ros2's classes keep their fields in __slots__, not in __dict__.
        names = getattr(decoded, '__slots__', None) or list(vars(decoded))
        return {k: to_plain(getattr(decoded, k)) for k in names}
    if isinstance(decoded, (list, tuple)):
        return [to_plain(v) for v in decoded]
    if hasattr(decoded, 'tolist'):
        return decoded.tolist()
    return decoded


def upgrade_values(type_name: str, values: Mapping[str, Any],
                   installed_fields: Mapping[str, str]) -> tuple[dict[str, Any], set[str]]:
    """
    Map decoded ``values`` onto ``installed_fields`` (field name -> type, as rosidl lists them).

    Return (the values to build the installed message from, the installed fields that the
    recorded message did not have and that no rule filled: they keep their defaults).
    """
    out = {k: v for k, v in values.items() if k in installed_fields}
    missing = set(installed_fields) - set(out)
    if 'header' in missing and installed_fields['header'] == 'std_msgs/Header' \
            and isinstance(values.get('stamp_ns'), int):
        ns = values['stamp_ns']
        out['header'] = {'stamp': {'sec': ns // NS_PER_S, 'nanosec': ns % NS_PER_S},
                         'frame_id': LEGACY_FRAMES.get(type_name, '')}
        missing.discard('header')
    return out, missing

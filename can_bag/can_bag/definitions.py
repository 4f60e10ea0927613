"""
Complete message definitions and type hashes, found through the ament index (no rclpy).

This is what rosbag2 writes into a bag's MCAP schema records, computed the way rosbag2's
``LocalMessageDefinitionSource`` computes it (rosbag2_cpp, Jazzy):

* The type's ``share/<pkg>/msg/<Type>.msg`` file, unchanged (comments included).
* Its field types that are not primitive, found by the same regular expression rosbag2 uses,
  in sorted order, each written once (the first time it is met, depth first) as a newline, a
  line of 80 ``=``, a line ``MSG: <name>`` with the name as the field spells it
  (``builtin_interfaces/Time``; a bare ``Type`` becomes ``<pkg>/Type``), then its own text and
  dependencies.
* Where a .msg file is missing, the same with the .idl files (``#include`` lines, ``IDL:``).
* Where that fails too, encoding 'unknown' and empty text.

The type hash is REP 2016's RIHS01 hash, read from the ``share/<pkg>/msg/<Type>.json`` file
that rosidl generates beside the .msg file.
"""

import functools
import json
import os
import re
from typing import Callable

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from can_bag.errors import MessageDefinitionError
from can_bag.records import (
    MessageDefinition, SCHEMA_ENCODING_IDL, SCHEMA_ENCODING_MSG, SCHEMA_ENCODING_UNKNOWN)

DELIMITER = '=' * 80 + '\n'
"""The line before each dependency's header line (``MSG: ...`` or ``IDL: ...``)."""

# rosbag2's regular expressions (local_message_definition_source.cpp): the type of a field
# ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"), and the type an .idl file includes.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
# rosbag2's list, plus wstring (rosbag2 would look for a message named wstring and fall back to
# IDL; a wstring field needs no definition).
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
_NAME = '[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(f'^({_NAME})/(?:({_NAME})/)?({_NAME})$')
_MAX_DEPTH = 50


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Return (package, namespace, name) of ``pkg/Type`` (namespace 'msg') or ``pkg/ns/Type``."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise MessageDefinitionError(f'type name {type_name!r} is not pkg/Type or pkg/msg/Type')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


@functools.lru_cache(maxsize=512)
def _read_interface_file(type_name: str, extension: str) -> str:
    package, namespace, name = split_type_name(type_name)
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, ValueError):
        raise MessageDefinitionError(f'package {package!r} of {type_name!r} is not in the '
                                     'ament index (AMENT_PREFIX_PATH)') from None
    path = os.path.join(share, namespace, name + extension)
    try:
        with open(path, encoding='utf-8') as stream:
            return stream.read()
    except OSError:
        raise MessageDefinitionError(f'no {path} for {type_name!r}') from None


def _msg_dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in PRIMITIVE_TYPES:
            continue
        found.add(name if '/' in name else f'{package}/{name}')
    return sorted(found)


def _idl_dependencies(text: str, package: str) -> list[str]:
    return sorted({m.group(1) for m in _IDL_INCLUDE.finditer(text)})


def _full_text(root: str, extension: str, header: str,
               dependencies: Callable[[str, str], list[str]]) -> str:
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(f'nesting too deep resolving the definition of {root}')
        text = _read_interface_file(type_name, extension)
        result = text
        for dependency in dependencies(text, split_type_name(type_name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                result += '\n' + DELIMITER + f'{header}: {dependency}\n'
                result += append(dependency, depth - 1)
        return result

    return append(root, _MAX_DEPTH)


def type_hash(type_name: str) -> str:
    """Return the RIHS01 hash of ``pkg/msg/Type`` from its generated .json file, or ''."""
    try:
        text = _read_interface_file(type_name, '.json')
        package, namespace, name = split_type_name(type_name)
        full_name = f'{package}/{namespace}/{name}'
        for entry in json.loads(text).get('type_hashes', ()):
            if entry.get('type_name') == full_name:
                return str(entry.get('hash_string', ''))
    except (MessageDefinitionError, ValueError, AttributeError):
        pass
    return ''


@functools.lru_cache(maxsize=256)
def message_definition(type_name: str) -> MessageDefinition:
    """
    Return the complete definition of ``type_name`` as rosbag2 stores it in a schema record.

    Never raises for a type that cannot be found: like rosbag2, the definition is then empty
    with encoding 'unknown' (the bag still records and plays; only schema-driven readers,
    such as ``rosbags`` or Foxglove, cannot decode that topic).
    """
    hash_string = type_hash(type_name)
    try:
        text = _full_text(type_name, '.msg', 'MSG', _msg_dependencies)
        return MessageDefinition(type_name, SCHEMA_ENCODING_MSG, text, hash_string)
    except MessageDefinitionError:
        pass
    try:
        text = DELIMITER + f'IDL: {type_name}\n'
        text += _full_text(type_name, '.idl', 'IDL', _idl_dependencies)
        return MessageDefinition(type_name, SCHEMA_ENCODING_IDL, text, hash_string)
    except MessageDefinitionError:
        return MessageDefinition(type_name, SCHEMA_ENCODING_UNKNOWN, '', hash_string)

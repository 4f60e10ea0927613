"""
metadata.yaml and the YAML inside MCAP files: to and from :class:`BagInfo`, as rosbag2 writes it.

Writing follows Jazzy's rosbag2 (metadata version 9): the keys in rosbag2's order, QoS policies
as names, ``offered_qos_profiles`` a YAML list in metadata.yaml and a YAML *string* in the MCAP
channel metadata. Reading accepts every version rosbag2 can still read (4 to 9): QoS as enum
integers or names, as a string or a list, and the pre-Galactic "infinite" durations of each
DDS vendor, which become :data:`INFINITE_NS`.
"""

import dataclasses
from typing import Any, Iterable, Optional

from can_bag.errors import CorruptBagError
from can_bag.records import (
    BagInfo, FileInformation, INFINITE_NS, METADATA_ROOT_KEY, QosProfile, TopicInformation,
    TopicMetadata, UNSET_TIME_NS)
import yaml

# rmw enum values (rmw/types.h) by name; the names are rmw's qos_string_conversions.
HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
               4: 'best_available'}
DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
              4: 'best_available'}
LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
              4: 'unknown', 5: 'best_available'}

# What Foxy-era rmw implementations reported as infinite (rosbag2_storage qos.cpp): Cyclone
# DDS's int64 max ns, Fast DDS's {INT32_MAX s, UINT32_MAX ns}, Connext's {INT32_MAX, INT32_MAX}.
_FOXY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}


class _Dumper(yaml.SafeDumper):
    """Block-style YAML with indented sequences and ``~`` for null, as yaml-cpp writes."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        return super().increase_indent(flow, False)


_Dumper.add_representer(type(None), lambda dumper, _: dumper.represent_scalar(
    'tag:yaml.org,2002:null', '~'))


def _dump(value: Any) -> str:
    return yaml.dump(value, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     width=1 << 20, allow_unicode=True)


def _duration(ns: int) -> dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _duration_ns(node: Any) -> int:
    if not isinstance(node, dict):
        return 0
    sec, nsec = int(node.get('sec', 0)), int(node.get('nsec', 0))
    if (sec, nsec) in _FOXY_INFINITE:
        return INFINITE_NS
    return min(sec * 1_000_000_000 + nsec, INFINITE_NS)


def _policy(value: Any, names: dict[int, str]) -> str:
    if isinstance(value, bool):  # a bool is an int in Python; no policy is a bool
        return 'unknown'
    if isinstance(value, int):
        return names.get(value, 'unknown')
    text = str(value).lower()
    return text if text in names.values() else 'unknown'


def qos_to_dicts(profiles: Iterable[QosProfile]) -> list[dict[str, Any]]:
    """Return the profiles as the dicts of metadata version 9 (names, ``sec``/``nsec``)."""
    return [{
        'history': p.history,
        'depth': p.depth,
        'reliability': p.reliability,
        'durability': p.durability,
        'deadline': _duration(p.deadline_ns),
        'lifespan': _duration(p.lifespan_ns),
        'liveliness': p.liveliness,
        'liveliness_lease_duration': _duration(p.liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': p.avoid_ros_namespace_conventions,
    } for p in profiles]


def qos_to_string(profiles: Iterable[QosProfile]) -> str:
    """Return the profiles as the YAML string of the MCAP channel metadata ('' for none)."""
    dicts = qos_to_dicts(profiles)
    return _dump(dicts).rstrip('\n') if dicts else ''


def parse_qos_profiles(value: Any) -> tuple[QosProfile, ...]:
    """Parse ``offered_qos_profiles`` of any version: a YAML string or list, ints or names."""
    if isinstance(value, str):
        if not value.strip():
            return ()
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise CorruptBagError(f'offered_qos_profiles is not YAML: {exc}') from None
    if not value:
        return ()
    if not isinstance(value, list):
        raise CorruptBagError(f'offered_qos_profiles is not a list: {value!r}')
    profiles = []
    for item in value:
        if not isinstance(item, dict):
            raise CorruptBagError(f'an offered QoS profile is not a mapping: {item!r}')
        profiles.append(QosProfile(
            history=_policy(item.get('history', 3), HISTORY),
            depth=int(item.get('depth', 0)),
            reliability=_policy(item.get('reliability', 3), RELIABILITY),
            durability=_policy(item.get('durability', 3), DURABILITY),
            deadline_ns=_duration_ns(item.get('deadline')),
            lifespan_ns=_duration_ns(item.get('lifespan')),
            liveliness=_policy(item.get('liveliness', 4), LIVELINESS),
            liveliness_lease_duration_ns=_duration_ns(item.get('liveliness_lease_duration')),
            avoid_ros_namespace_conventions=bool(
                item.get('avoid_ros_namespace_conventions', False)),
        ))
    return tuple(profiles)


def info_to_dict(info: BagInfo) -> dict[str, Any]:
    """Return ``info`` as the mapping under ``rosbag2_bagfile_information`` (version 9)."""
    return {
        'version': info.version,
        'storage_identifier': info.storage_identifier,
        'duration': {'nanoseconds': info.duration_ns},
        'starting_time': {'nanoseconds_since_epoch': info.starting_time_ns},
        'message_count': info.message_count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.topic_metadata.name,
                'type': t.topic_metadata.type_name,
                'serialization_format': t.topic_metadata.serialization_format,
                'offered_qos_profiles': qos_to_dicts(t.topic_metadata.offered_qos_profiles),
                'type_description_hash': t.topic_metadata.type_description_hash,
            },
            'message_count': t.message_count,
        } for t in info.topics_with_message_count],
        'compression_format': info.compression_format,
        'compression_mode': info.compression_mode,
        'relative_file_paths': list(info.relative_file_paths),
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.starting_time_ns},
            'duration': {'nanoseconds': f.duration_ns},
            'message_count': f.message_count,
        } for f in info.files],
        'custom_data': dict(info.custom_data) if info.custom_data else None,
        'ros_distro': info.ros_distro,
    }


def info_to_yaml(info: BagInfo, root_key: bool = True) -> str:
    """
    Return the YAML text of ``info``.

    With ``root_key`` (metadata.yaml) the mapping sits under ``rosbag2_bagfile_information``;
    without it, it is the ``serialized_metadata`` of the MCAP ``rosbag2`` metadata record.
    """
    mapping = info_to_dict(info)
    return _dump({METADATA_ROOT_KEY: mapping} if root_key else mapping)


def _get(node: dict[str, Any], *keys: str, default: Any = None) -> Any:
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def info_from_dict(node: dict[str, Any]) -> BagInfo:
    """Parse the mapping under ``rosbag2_bagfile_information`` (metadata versions 4 to 9)."""
    if not isinstance(node, dict) or 'version' not in node:
        raise CorruptBagError('bag metadata has no version')
    try:
        topics = []
        for entry in node.get('topics_with_message_count') or ():
            meta = entry['topic_metadata']
            topics.append(TopicInformation(TopicMetadata(
                name=str(meta['name']),
                type_name=str(meta['type']),
                serialization_format=str(meta.get('serialization_format') or 'cdr'),
                offered_qos_profiles=parse_qos_profiles(meta.get('offered_qos_profiles')),
                type_description_hash=str(meta.get('type_description_hash') or ''),
            ), int(entry.get('message_count', 0))))
        files = tuple(FileInformation(
            path=str(f['path']),
            starting_time_ns=int(_get(f, 'starting_time', 'nanoseconds_since_epoch',
                                      default=UNSET_TIME_NS)),
            duration_ns=int(_get(f, 'duration', 'nanoseconds', default=0)),
            message_count=int(f.get('message_count', 0)),
        ) for f in node.get('files') or ())
        custom = node.get('custom_data')
        return BagInfo(
            version=int(node['version']),
            storage_identifier=str(node.get('storage_identifier', '')),
            duration_ns=int(_get(node, 'duration', 'nanoseconds', default=0)),
            starting_time_ns=int(_get(node, 'starting_time', 'nanoseconds_since_epoch',
                                      default=UNSET_TIME_NS)),
            message_count=int(node.get('message_count', 0)),
            topics_with_message_count=tuple(topics),
            compression_format=str(node.get('compression_format') or ''),
            compression_mode=str(node.get('compression_mode') or ''),
            relative_file_paths=tuple(str(p) for p in node.get('relative_file_paths') or ()),
            files=files,
            custom_data={str(k): str(v) for k, v in custom.items()} if custom else None,
            ros_distro=str(node.get('ros_distro') or ''),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CorruptBagError(f'bag metadata does not parse: {exc!r}') from None


def info_from_yaml(text: str) -> BagInfo:
    """Parse metadata.yaml text, or a ``serialized_metadata`` text (no top-level key)."""
    try:
        node = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CorruptBagError(f'bag metadata is not YAML: {exc}') from None
    if isinstance(node, dict) and METADATA_ROOT_KEY in node:
        node = node[METADATA_ROOT_KEY]
    return info_from_dict(node)


def summarize(topics: Iterable[tuple[TopicMetadata, int]], files: Iterable[FileInformation],
              base: Optional[BagInfo] = None, **changes: Any) -> BagInfo:
    """
    Return a BagInfo whose counts and times are computed from ``topics`` and ``files``.

    ``base`` gives the other fields (default: a fresh version-9 record); ``changes`` overrides
    any field.
    """
    files = tuple(files)
    counted = [f for f in files if f.message_count]
    start = min((f.starting_time_ns for f in counted), default=UNSET_TIME_NS)
    end = max((f.starting_time_ns + f.duration_ns for f in counted), default=start)
    fields: dict[str, Any] = {
        'duration_ns': end - start if counted else 0,
        'starting_time_ns': start,
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': tuple(TopicInformation(t, n) for t, n in topics),
        'relative_file_paths': tuple(f.path for f in files),
        'files': files,
    }
    fields.update(changes)
    return dataclasses.replace(base or BagInfo(), **fields)

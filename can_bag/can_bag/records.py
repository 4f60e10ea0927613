"""
The records of the bag I/O core: frozen dataclasses, and the encodings as named constants.

The records mirror rosbag2's own structs (``rosbag2_storage::BagMetadata``, ``TopicMetadata``,
``Rosbag2QoS``, ``SerializedBagMessage``), with one change: every time is an ``int`` of
nanoseconds, and every field holding one says so in its name (``_ns``).
"""

import dataclasses
from typing import Optional

PROFILE = 'ros2'
"""MCAP profile of a rosbag2 file (MCAP registry, well-known profiles)."""
SCHEMA_ENCODING_MSG = 'ros2msg'
"""Schema encoding: .msg text, each dependency after an 80-'=' line and ``MSG: pkg/Type``."""
SCHEMA_ENCODING_IDL = 'ros2idl'
"""Schema encoding: .idl text, each definition after an 80-'=' line and ``IDL: pkg/msg/Type``."""
SCHEMA_ENCODING_UNKNOWN = 'unknown'
"""What rosbag2 writes when it finds no definition of a type: the schema data is empty."""
MESSAGE_ENCODING = 'cdr'
"""Message encoding (and rosbag2 ``serialization_format``) of every message: ROS 2 CDR."""
STORAGE_IDENTIFIER = 'mcap'
"""``storage_identifier`` in metadata.yaml."""
METADATA_VERSION = 9
"""Version of metadata.yaml that Jazzy's rosbag2 writes (QoS enums as names, QoS as a list)."""
METADATA_FILE = 'metadata.yaml'
"""Name of the bag directory's metadata file."""
METADATA_ROOT_KEY = 'rosbag2_bagfile_information'
"""The one top-level key of metadata.yaml."""
MCAP_METADATA_NAME = 'rosbag2'
"""Name of the MCAP metadata record that repeats metadata.yaml inside the file."""
MCAP_METADATA_KEY = 'serialized_metadata'
"""Key of that record that holds the YAML text (without the top-level key)."""
CHANNEL_QOS_KEY = 'offered_qos_profiles'
"""Channel metadata key: the offered QoS profiles as one YAML string."""
CHANNEL_TYPE_HASH_KEY = 'topic_type_hash'
"""Channel metadata key: the type's RIHS01 hash (REP 2016), or ''."""
ROS_DISTRO = 'jazzy'
"""``ros_distro`` written to metadata.yaml."""

INFINITE_NS = 2**63 - 1
"""RMW_DURATION_INFINITE in ns; written as ``sec: 9223372036, nsec: 854775807``."""
UNSET_TIME_NS = 2**63 - 1
"""``starting_time`` rosbag2 writes for a bag without messages (the largest int64)."""


@dataclasses.dataclass(frozen=True)
class QosProfile:
    """
    One QoS profile a publisher offered on a recorded topic, as rosbag2 keeps it.

    Policies are the names of rmw's ``qos_string_conversions`` (metadata version 9); older
    bags store the rmw enum values, which :func:`can_bag.metadata.parse_qos_profiles`
    turns into these names. Durations are ns; 0 is rmw's "unspecified" (the default), and
    :data:`INFINITE_NS` is infinite.
    """

    history: str = 'unknown'
    """'keep_last', 'keep_all', 'system_default' or 'unknown' (what the graph reports)."""
    depth: int = 0
    """History depth; the graph reports 0 for a remote publisher."""
    reliability: str = 'reliable'
    """'reliable', 'best_effort', 'system_default', 'best_available' or 'unknown'."""
    durability: str = 'volatile'
    """'volatile', 'transient_local', 'system_default', 'best_available' or 'unknown'."""
    deadline_ns: int = INFINITE_NS
    """Deadline, ns."""
    lifespan_ns: int = INFINITE_NS
    """Lifespan, ns."""
    liveliness: str = 'automatic'
    """'automatic', 'manual_by_topic', 'system_default', 'best_available' or 'unknown'."""
    liveliness_lease_duration_ns: int = INFINITE_NS
    """Liveliness lease duration, ns."""
    avoid_ros_namespace_conventions: bool = False
    """Whether the topic name skips the ROS namespace conventions (``rt/`` prefix)."""


@dataclasses.dataclass(frozen=True)
class MessageDefinition:
    """The complete definition of a message type, as stored in an MCAP schema record."""

    type_name: str
    """Full type name, ``pkg/msg/Type``."""
    encoding: str
    """'ros2msg', 'ros2idl' or 'unknown' (the ``SCHEMA_ENCODING_*`` constants)."""
    text: str
    """The type's text followed by every nested type's text, each after its delimiter."""
    type_hash: str = ''
    """The type's RIHS01 hash (``RIHS01_`` and 64 hex digits), '' where unknown."""


@dataclasses.dataclass(frozen=True)
class TopicMetadata:
    """A recorded topic: rosbag2's ``TopicMetadata``."""

    name: str
    """Fully qualified topic name, e.g. ``/can/action``."""
    type_name: str
    """Message type, ``pkg/msg/Type`` (metadata.yaml ``type``)."""
    serialization_format: str = MESSAGE_ENCODING
    """Always ``cdr`` here."""
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    """The QoS profiles the topic's publishers offered when the recording started."""
    type_description_hash: str = ''
    """RIHS01 hash of the type, '' where unknown (bags older than Iron)."""


@dataclasses.dataclass(frozen=True)
class TopicInformation:
    """A topic and how many messages of it a bag (or file) holds."""

    topic_metadata: TopicMetadata
    message_count: int


@dataclasses.dataclass(frozen=True)
class FileInformation:
    """One storage file of a bag (metadata.yaml ``files``)."""

    path: str
    """File name relative to the bag directory."""
    starting_time_ns: int
    """Log time of the file's first message, ns since the Unix epoch."""
    duration_ns: int
    """Last minus first log time, ns."""
    message_count: int


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """The content of metadata.yaml: rosbag2's ``BagMetadata``."""

    version: int = METADATA_VERSION
    storage_identifier: str = STORAGE_IDENTIFIER
    duration_ns: int = 0
    """Last minus first log time over all files, ns."""
    starting_time_ns: int = UNSET_TIME_NS
    """Earliest log time, ns since the Unix epoch; :data:`UNSET_TIME_NS` when empty."""
    message_count: int = 0
    topics_with_message_count: tuple[TopicInformation, ...] = ()
    compression_format: str = ''
    """File-level compression ('' or 'zstd'); chunk compression is not shown here."""
    compression_mode: str = ''
    """'' , 'FILE' or 'MESSAGE'."""
    relative_file_paths: tuple[str, ...] = ()
    files: tuple[FileInformation, ...] = ()
    custom_data: Optional[dict[str, str]] = None
    """Free key/value strings; the recorder puts its counts here."""
    ros_distro: str = ''

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        """Return the topics by name."""
        return {t.topic_metadata.name: t.topic_metadata for t in self.topics_with_message_count}

    @property
    def message_counts(self) -> dict[str, int]:
        """Return the message count of each topic, by name."""
        return {t.topic_metadata.name: t.message_count for t in self.topics_with_message_count}


@dataclasses.dataclass(frozen=True)
class BagMessage:
    """One recorded message: rosbag2's ``SerializedBagMessage`` plus its topic's type."""

    topic: str
    """Topic name as recorded (before any remapping)."""
    type_name: str
    """Message type, ``pkg/msg/Type``."""
    data: bytes
    """The CDR-serialized message, with its 4-byte encapsulation header."""
    log_time_ns: int
    """When the recorder received it (rosbag2 ``recv_timestamp``), ns since the Unix epoch."""
    publish_time_ns: int
    """When the publisher sent it (rosbag2 ``send_timestamp``), ns; the log time if unknown."""
    sequence: int = 0
    """The publisher's sequence number where known, else 0."""

"""
BagWriter: write a rosbag2 bag directory (one MCAP file and metadata.yaml) as Jazzy does.

The MCAP file has profile ``ros2``; a schema per type (encoding ``ros2msg``, the complete
definition from :func:`can_bag.definitions.message_definition`); a channel per topic
(message encoding ``cdr``, metadata ``offered_qos_profiles`` and ``topic_type_hash``); messages
with log time = receive time and publish time = send time (ns); and, when closed, the
``rosbag2`` metadata record and the summary section. The bag directory ``<dir>`` gets
``<dir>_0.mcap`` and, when closed, ``metadata.yaml`` (version 9).

Crash safety: messages are grouped into chunks of ``chunk_size`` bytes; a full chunk is written
and flushed to the operating system at once, and :meth:`BagWriter.flush` (or a write after
``flush_interval_s``) closes the open chunk early. A process killed with SIGKILL therefore
loses at most the messages of its open chunk: the file lacks its summary and footer, and
:class:`can_bag.reader.BagReader` reads every complete chunk of it (with a
:class:`~can_bag.errors.TruncatedBagWarning`); :func:`can_bag.reader.reindex`
then writes its metadata.yaml. Data reaches the OS page cache, not the disk: a power cut can
lose more (no fsync, as rosbag2).
"""

import dataclasses
import io
import os
import pathlib
import time
from typing import Any, Optional, Union

from can_bag.definitions import message_definition
from can_bag.errors import BagError, BagExistsError, TopicError
from can_bag.metadata import info_to_yaml, qos_to_string, summarize
from can_bag.records import (
    BagInfo, CHANNEL_QOS_KEY, CHANNEL_TYPE_HASH_KEY, FileInformation, MCAP_METADATA_KEY,
    MCAP_METADATA_NAME, MESSAGE_ENCODING, MessageDefinition, METADATA_FILE, PROFILE, ROS_DISTRO,
    TopicMetadata, UNSET_TIME_NS)
from mcap.writer import CompressionType, Writer

COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}
"""Chunk compressions by name (the MCAP file stays readable chunk by chunk with any of them)."""

LIBRARY = 'can_bag (mcap-python)'
"""The MCAP header's ``library`` field."""


@dataclasses.dataclass(frozen=True)
class WriterOptions:
    """How a :class:`BagWriter` lays out its MCAP file."""

    chunk_size: int = 64 * 1024
    """Uncompressed bytes after which a chunk is written (rosbag2: 768 KiB). A SIGKILL loses at
    most one chunk, so this bounds the loss; smaller chunks cost index space and compression."""
    compression: str = 'zstd'
    """Chunk compression: 'zstd' (rosbag2's default), 'lz4' or 'none'."""
    flush_interval_s: float = 1.0
    """A write more than this many seconds after the last flush closes the chunk early and
    flushes; 0 turns this off (chunks are then written only when full or by ``flush()``)."""
    max_bag_size: int = 0
    """Split: start a new file once the current one holds this many bytes (0: never); as
    rosbag2's ``max_bag_size``, the check runs before each message."""
    max_bag_duration_ns: int = 0
    """Split: start a new file once a message is this long after the file's first one, ns
    (0: never); rosbag2's ``max_bag_duration``."""

    def __post_init__(self) -> None:
        """Check the values."""
        if self.compression not in COMPRESSIONS:
            raise ValueError(f'compression {self.compression!r} is not one of '
                             f'{sorted(COMPRESSIONS)}')
        if self.chunk_size <= 0:
            raise ValueError(f'chunk_size must be positive, got {self.chunk_size}')
        if self.flush_interval_s < 0:
            raise ValueError(f'flush_interval_s must be >= 0, got {self.flush_interval_s}')
        if self.max_bag_size < 0 or self.max_bag_duration_ns < 0:
            raise ValueError('max_bag_size and max_bag_duration must be >= 0')


@dataclasses.dataclass
class _Topic:
    metadata: TopicMetadata
    definition: MessageDefinition
    channel_id: int
    count: int = 0


@dataclasses.dataclass
class _File:
    """The file being written: its name and what it holds."""

    name: str
    start_ns: int = UNSET_TIME_NS
    end_ns: int = 0
    count: int = 0

    def information(self) -> FileInformation:
        return FileInformation(self.name, self.start_ns,
                               self.end_ns - self.start_ns if self.count else 0, self.count)


class BagWriter:
    """
    Write one bag directory; use as a context manager, or call :meth:`close`.

    ``path`` is the bag directory: it must not exist or be empty (rosbag2 refuses to overwrite).
    Topics are added with :meth:`add_topic` before their first message.
    """

    def __init__(self, path: Union[str, os.PathLike],
                 options: WriterOptions = WriterOptions()) -> None:
        self.path = pathlib.Path(path)
        self.options = options
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagExistsError(f'{self.path} exists and is not an empty directory')
        self.path.mkdir(parents=True, exist_ok=True)
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._files: list[_File] = []
        self._stream: Optional[io.BufferedWriter] = None
        self._start_ns = UNSET_TIME_NS
        self._end_ns = 0
        self._count = 0
        self._last_flush = time.monotonic()
        self._info: Optional[BagInfo] = None
        self._open_file()

    @property
    def file_name(self) -> str:
        """Name of the file being written (``<dir>_<n>.mcap``, n from 0, as rosbag2)."""
        return self._files[-1].name

    @property
    def file_names(self) -> list[str]:
        """Names of every file written so far, in order."""
        return [f.name for f in self._files]

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the files so far (closed files and the current one)."""
        done = sum((self.path / f.name).stat().st_size for f in self._files[:-1]
                   if (self.path / f.name).exists())
        return done + (self._stream.tell() if self._stream is not None else 0)

    def _open_file(self) -> None:
        entry = _File(f'{self.path.name}_{len(self._files)}.mcap')
        self._stream = open(self.path / entry.name, 'wb')
        self._files.append(entry)
        self._mcap = Writer(self._stream, chunk_size=self.options.chunk_size,
                            compression=COMPRESSIONS[self.options.compression])
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._stream.flush()
        self._open_chunk = 0
        self._schemas = {}
        for topic in self._topics.values():
            topic.channel_id = self._register(topic.metadata, topic.definition)

    def _finish_file(self, custom_data: Optional[dict[str, str]] = None) -> BagInfo:
        info = self.info(custom_data)
        self._mcap.flush()
        self._mcap.add_metadata(MCAP_METADATA_NAME,
                                {MCAP_METADATA_KEY: info_to_yaml(info, root_key=False)})
        self._mcap.finish()
        assert self._stream is not None
        self._stream.close()
        self._stream = None
        return info

    def split(self) -> None:
        """Close the current file (summary, footer) and go on in the next one."""
        self._check_open()
        self._finish_file()
        write_metadata(self.path, self.info())
        self._open_file()

    def _register(self, topic: TopicMetadata, definition: MessageDefinition) -> int:
        schema_id = self._schemas.get(topic.type_name)
        if schema_id is None:
            schema_id = self._mcap.register_schema(
                name=topic.type_name, encoding=definition.encoding,
                data=definition.text.encode('utf-8'))
            self._schemas[topic.type_name] = schema_id
        return self._mcap.register_channel(
            topic=topic.name, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata={CHANNEL_QOS_KEY: qos_to_string(topic.offered_qos_profiles),
                      CHANNEL_TYPE_HASH_KEY: topic.type_description_hash})

    @property
    def closed(self) -> bool:
        """Return True once :meth:`close` ran."""
        return self._stream is None

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        """Return the added topics by name."""
        return {name: t.metadata for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._count

    def add_topic(self, topic: TopicMetadata,
                  definition: Optional[MessageDefinition] = None) -> TopicMetadata:
        """
        Add a topic (an MCAP channel, and a schema for a new type); return its stored metadata.

        ``definition`` defaults to the one found through the ament index; an empty
        ``type_description_hash`` is filled from it. Adding a topic again with the same type
        does nothing; with another type it raises :class:`TopicError` (rosbag2 keeps one type
        per topic, too).
        """
        self._check_open()
        if topic.name in self._topics:
            known = self._topics[topic.name].metadata
            if known.type_name != topic.type_name:
                raise TopicError(f'topic {topic.name} is recorded as {known.type_name}, not '
                                 f'{topic.type_name}')
            return known
        if topic.serialization_format != MESSAGE_ENCODING:
            raise TopicError(f'topic {topic.name}: serialization format '
                             f'{topic.serialization_format!r} is not {MESSAGE_ENCODING!r}')
        if definition is None:
            definition = message_definition(topic.type_name)
        if not topic.type_description_hash and definition.type_hash:
            topic = dataclasses.replace(topic, type_description_hash=definition.type_hash)
        self._topics[topic.name] = _Topic(topic, definition, self._register(topic, definition))
        return topic

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """
        Write one CDR-serialized message of an added topic.

        ``log_time_ns`` is the receive time and ``publish_time_ns`` the send time (default: the
        receive time), both ns since the Unix epoch; ``sequence`` is the publisher's sequence
        number where known.
        """
        self._check_open()
        assert self._stream is not None
        entry = self._topics.get(topic)
        if entry is None:
            raise TopicError(f'topic {topic} was not added to the bag')
        current = self._files[-1]
        # The size counts the open chunk too (uncompressed): it is on disk at the next flush.
        if current.count and (
                (self.options.max_bag_size
                 and self._stream.tell() + self._open_chunk >= self.options.max_bag_size)
                or (self.options.max_bag_duration_ns and int(log_time_ns) - current.start_ns
                    >= self.options.max_bag_duration_ns)):
            self.split()
            current = self._files[-1]
            entry = self._topics[topic]
        written = self._stream.tell()
        self._mcap.add_message(
            channel_id=entry.channel_id, log_time=int(log_time_ns), data=bytes(data),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=int(sequence) & 0xFFFFFFFF)
        if self._stream.tell() != written:  # a full chunk went out: hand it to the OS now
            self._stream.flush()
            self._open_chunk = 0
        else:
            self._open_chunk += len(data) + 31
        entry.count += 1
        self._count += 1
        self._start_ns = min(self._start_ns, int(log_time_ns))
        self._end_ns = max(self._end_ns, int(log_time_ns))
        current.count += 1
        current.start_ns = min(current.start_ns, int(log_time_ns))
        current.end_ns = max(current.end_ns, int(log_time_ns))
        interval = self.options.flush_interval_s
        if interval > 0 and time.monotonic() - self._last_flush >= interval:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk (if it holds messages) and flush the file to the OS."""
        self._check_open()
        self._mcap.flush()
        self._open_chunk = 0
        self._last_flush = time.monotonic()

    def info(self, custom_data: Optional[dict[str, str]] = None) -> BagInfo:
        """Return the metadata of what was written so far (what :meth:`close` writes)."""
        if self._info is not None:
            return self._info
        return summarize(((t.metadata, t.count) for t in self._topics.values()),
                         [f.information() for f in self._files],
                         custom_data=dict(custom_data) if custom_data else None,
                         ros_distro=ROS_DISTRO)

    def close(self, custom_data: Optional[dict[str, str]] = None) -> BagInfo:
        """
        Finish the MCAP file and write metadata.yaml; return the bag's metadata.

        ``custom_data`` goes to metadata.yaml's ``custom_data`` (strings only). Closing twice
        returns the first result.
        """
        if self._stream is None:
            assert self._info is not None
            return self._info
        if custom_data and not all(isinstance(v, str) for v in custom_data.values()):
            raise BagError(f'custom_data values must be strings: {custom_data!r}')
        info = self._finish_file(custom_data)
        write_metadata(self.path, info)
        self._info = info
        return info

    def abandon(self) -> None:
        """
        Stop writing without finishing the file (its disk is full, say): close what is open.

        The file keeps every chunk written so far and no footer: readers read it as cut off,
        and :func:`can_bag.reader.reindex` finishes it.
        """
        if self._stream is None:
            return
        stream, self._stream = self._stream, None
        try:
            stream.close()
        except OSError:
            pass  # the buffered tail cannot be written either

    def _check_open(self) -> None:
        if self._stream is None:
            raise BagError(f'the writer of {self.path} is closed')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def write_metadata(path: Union[str, os.PathLike], info: BagInfo) -> pathlib.Path:
    """Write ``info`` to ``path/metadata.yaml`` atomically (a new file renamed over the old)."""
    target = pathlib.Path(path) / METADATA_FILE
    partial = target.with_name(METADATA_FILE + '.partial')
    partial.write_text(info_to_yaml(info), encoding='utf-8')
    os.replace(partial, target)
    return target

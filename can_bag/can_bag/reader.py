"""
BagReader: read rosbag2 MCAP bags, complete or cut short, without rclpy.

:func:`open_bag` takes a bag directory (with or without metadata.yaml) or one ``.mcap`` file.
It reads the bags this package writes, the bags rosbag2 writes (any metadata version from 4,
QoS as integers or names, chunked or not, zstd/lz4/uncompressed chunks), and files whose tail
is missing (a recorder killed with SIGKILL, a copy cut short): for those it yields the
messages of every record that is complete on disk and issues one
:class:`~can_bag.errors.TruncatedBagWarning` per file, listed in
:attr:`BagReader.warnings` too.

A complete file is read through its summary and chunk indexes (``mcap``'s seeking reader); a
file without a footer is read record by record from its start, each record only once its
declared length is on disk, so a torn last record is never decoded. Messages come in log-time
order either way (a truncated file is sorted in memory).
"""

import dataclasses
import heapq
import os
import pathlib
import struct
from typing import Callable, Iterable, Iterator, Optional, Union
import warnings

from can_bag.chunks import Damage, FileState, read_chunks
from can_bag.errors import (
    BagError, BagNotFoundError, CorruptBagError, DamagedBagWarning, TruncatedBagWarning,
    UnsupportedBagError)
from can_bag.metadata import info_from_yaml, parse_qos_profiles, summarize
from can_bag.records import (
    BagInfo, BagMessage, CHANNEL_QOS_KEY, CHANNEL_TYPE_HASH_KEY, FileInformation,
    MCAP_METADATA_KEY, MCAP_METADATA_NAME, MESSAGE_ENCODING, MessageDefinition, METADATA_FILE,
    METADATA_VERSION, PROFILE, STORAGE_IDENTIFIER, TopicMetadata, UNSET_TIME_NS)
from can_bag.writer import LIBRARY, write_metadata
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Metadata, Schema
from mcap.writer import CompressionType, Writer

_SCHEMA_FREE = ('', 'unknown')


@dataclasses.dataclass
class _Scan:
    """What one file holds, found when the reader opens it."""

    complete: bool = True
    topics: dict[str, TopicMetadata] = dataclasses.field(default_factory=dict)
    counts: dict[str, int] = dataclasses.field(default_factory=dict)
    definitions: dict[str, MessageDefinition] = dataclasses.field(default_factory=dict)
    start_ns: int = UNSET_TIME_NS
    end_ns: int = 0
    embedded: Optional[BagInfo] = None
    skipped: set[str] = dataclasses.field(default_factory=set)


def _topic_of(channel: Channel, schema: Optional[Schema]) -> TopicMetadata:
    return TopicMetadata(
        name=channel.topic,
        type_name=schema.name if schema is not None else '',
        serialization_format=channel.message_encoding,
        offered_qos_profiles=parse_qos_profiles(channel.metadata.get(CHANNEL_QOS_KEY, '')),
        type_description_hash=channel.metadata.get(CHANNEL_TYPE_HASH_KEY, ''))


def _definition_of(schema: Schema, type_hash: str) -> MessageDefinition:
    return MessageDefinition(schema.name, schema.encoding or 'unknown',
                             schema.data.decode('utf-8', errors='replace'), type_hash)


class _McapFile:
    """One MCAP file of a bag: scanned once when opened, then read on demand."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path
        self.scan = _Scan()
        self.note = ''
        self.damage: list[str] = []
        """One line per damaged part found so far (scan or read)."""
        self.on_damage: Optional[Callable[[str], None]] = None
        self._seekable_summary = False
        self._scan()

    # --- scanning ---------------------------------------------------------------------------
    def _scan(self) -> None:
        try:
            with open(self.path, 'rb') as stream:
                reader = SeekingReader(stream)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    raise McapError('no summary')
                self._scan_summary(reader, summary)
                self._seekable_summary = True
                return
        except (McapError, struct.error, OSError, ValueError, EOFError):
            pass  # no footer, or no summary: read it record by record
        self._scan_stream()

    def _note_topic(self, channel: Channel, schema: Optional[Schema]) -> None:
        scan = self.scan
        if channel.message_encoding != MESSAGE_ENCODING:
            scan.skipped.add(channel.topic)
            return
        topic = _topic_of(channel, schema)
        scan.topics.setdefault(topic.name, topic)
        scan.counts.setdefault(topic.name, 0)
        if schema is not None and schema.encoding not in _SCHEMA_FREE:
            scan.definitions.setdefault(schema.name,
                                        _definition_of(schema, topic.type_description_hash))

    def _scan_summary(self, reader: SeekingReader, summary) -> None:
        for channel in summary.channels.values():
            self._note_topic(channel, summary.schemas.get(channel.schema_id))
        stats = summary.statistics
        for channel_id, count in stats.channel_message_counts.items():
            channel = summary.channels.get(channel_id)
            if channel is not None and channel.topic in self.scan.counts:
                self.scan.counts[channel.topic] += count
        if stats.message_count:
            self.scan.start_ns = stats.message_start_time
            self.scan.end_ns = stats.message_end_time
        self.scan.embedded = self._embedded(reader.iter_metadata())

    def _embedded(self, records: Iterable[Metadata]) -> Optional[BagInfo]:
        info = None
        for record in records:  # rosbag2 may write several; the last one is the final one
            if record.name == MCAP_METADATA_NAME and MCAP_METADATA_KEY in record.metadata:
                try:
                    info = info_from_yaml(record.metadata[MCAP_METADATA_KEY])
                except CorruptBagError:
                    pass
        return info

    def _scan_stream(self) -> None:
        state = FileState()
        for chunk in read_chunks(self.path, state, self._damaged):
            for channel_id, (_, _, times, _, _) in chunk.messages.items():
                channel = state.channels.get(channel_id)
                if channel is None:
                    raise CorruptBagError(f'{self.path}: a message names channel '
                                          f'{channel_id}, never defined before it')
                self._note_topic(channel, state.schemas.get(channel.schema_id))
                if channel.topic in self.scan.counts and len(times):
                    self.scan.counts[channel.topic] += len(times)
                    self.scan.start_ns = min(self.scan.start_ns, int(min(times)))
                    self.scan.end_ns = max(self.scan.end_ns, int(max(times)))
        for channel in state.channels.values():
            self._note_topic(channel, state.schemas.get(channel.schema_id))
        self.scan.embedded = self._embedded(state.metadata)
        self.scan.complete = state.complete
        if not state.complete:
            count = sum(self.scan.counts.values())
            self.note = (f'{self.path}: truncated ({state.stop_reason}); reading the {count} '
                         'messages of its complete records')

    def _damaged(self, damage: Damage) -> None:
        text = str(damage)
        if text not in self.damage:
            self.damage.append(text)
            if self.on_damage is not None:
                self.on_damage(text)

    # --- reading ----------------------------------------------------------------------------
    def file_information(self) -> FileInformation:
        """Return this file's entry of metadata.yaml ``files``."""
        count = sum(self.scan.counts.values())
        return FileInformation(self.path.name, self.scan.start_ns if count else UNSET_TIME_NS,
                               self.scan.end_ns - self.scan.start_ns if count else 0, count)

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int],
                 end_ns: Optional[int]) -> Iterator[BagMessage]:
        """
        Yield the file's messages in log-time order, filtered; damaged chunks are skipped.

        Chunks are read in file order, each CRC checked (:func:`can_bag.chunks.read_chunks`);
        a message is yielded once no chunk still to come can hold an earlier one (from the
        summary's chunk start times; a file without a summary is sorted in memory).
        """
        wanted = set(self.scan.topics) if topics is None else topics & set(self.scan.topics)
        if not wanted:
            return
        later = self._later_chunk_starts()
        state = FileState()
        heap: list = []
        order = 0
        for chunk in read_chunks(self.path, state, self._damaged):
            data = chunk.buffer
            for channel_id, (starts, sizes, times, pub, seqs) in chunk.messages.items():
                channel = state.channels.get(channel_id)
                if channel is None or channel.topic not in wanted:
                    continue
                type_name = self.scan.topics[channel.topic].type_name
                for start, size, log_time, publish_time, seq in zip(
                        starts, sizes, times, pub, seqs):
                    log_time = int(log_time)
                    if start_ns is not None and log_time < start_ns:
                        continue
                    if end_ns is not None and log_time >= end_ns:
                        continue
                    order += 1
                    heapq.heappush(heap, (log_time, order, BagMessage(
                        channel.topic, type_name, bytes(data[start:start + size]), log_time,
                        int(publish_time), int(seq))))
            bound = later.get(chunk.offset, -1) if later is not None else -1
            while heap and heap[0][0] < bound:
                yield heapq.heappop(heap)[2]
        while heap:
            yield heapq.heappop(heap)[2]

    def _later_chunk_starts(self) -> Optional[dict[int, int]]:
        """Chunk offset -> earliest start time of the chunks after it (None: no summary)."""
        if not self._seekable_summary:
            return None
        try:
            with open(self.path, 'rb') as stream:
                summary = SeekingReader(stream).get_summary()
        except (McapError, struct.error, OSError, ValueError, EOFError):
            return None
        if summary is None or not summary.chunk_indexes:
            return None
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        out: dict[int, int] = {}
        running = 2**63
        for index in reversed(indexes):
            out[index.chunk_start_offset] = running
            running = min(running, index.message_start_time)
        return out


class BagReader:
    """
    A bag opened for reading: its topics, counts and definitions, and its messages.

    Nothing stays open between calls: each :meth:`messages` call reads the files anew.
    """

    def __init__(self, path: Union[str, os.PathLike]) -> None:
        self.path = pathlib.Path(path)
        self.warnings: list[str] = []
        """What was found wrong and read around (truncated files, missing files, skipped
        topics), one line each; every line was also issued as a warning."""
        self.metadata: Optional[BagInfo] = None
        """metadata.yaml as found in the bag directory, None where there is none."""
        self.on_warning: Optional[Callable[[str], None]] = None
        """Called with each line as it is found (else it is issued as a warning)."""
        self._files = [_McapFile(p) for p in self._file_paths()]
        for mcap_file in self._files:
            for line in mcap_file.damage:
                self._warn(line, DamagedBagWarning)
            mcap_file.on_damage = lambda line: self._warn(line, DamagedBagWarning)
            if mcap_file.note:
                self._warn(mcap_file.note, TruncatedBagWarning)
            for topic in sorted(mcap_file.scan.skipped):
                self._warn(f'{mcap_file.path}: topic {topic} is not CDR-encoded; skipped')

    def _warn(self, text: str, category: type = UserWarning) -> None:
        self.warnings.append(text)
        if self.on_warning is not None:
            self.on_warning(text)
        else:
            warnings.warn(text, category, stacklevel=4)

    def _file_paths(self) -> list[pathlib.Path]:
        paths, notes, self.metadata = _bag_layout(self.path)
        for note in notes:
            self._warn(note)
        return paths

    @property
    def truncated(self) -> bool:
        """Return True when some file of the bag lacks its footer."""
        return any(not f.scan.complete for f in self._files)

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        """Return the bag's topics by name, in the order the files define them."""
        topics: dict[str, TopicMetadata] = {}
        for mcap_file in self._files:
            for name, topic in mcap_file.scan.topics.items():
                topics.setdefault(name, topic)
        return topics

    @property
    def message_counts(self) -> dict[str, int]:
        """Return how many readable messages each topic has."""
        counts = dict.fromkeys(self.topics, 0)
        for mcap_file in self._files:
            for name, count in mcap_file.scan.counts.items():
                counts[name] += count
        return counts

    @property
    def definitions(self) -> dict[str, MessageDefinition]:
        """Return the message definitions stored in the bag, by type name."""
        found: dict[str, MessageDefinition] = {}
        for mcap_file in self._files:
            for name, definition in mcap_file.scan.definitions.items():
                found.setdefault(name, definition)
        return found

    @property
    def info(self) -> BagInfo:
        """
        Return the metadata of what is readable, computed from the files themselves.

        Counts and times come from the files (so they are right for a truncated bag that has
        no or a stale metadata.yaml); ``custom_data`` and ``ros_distro`` come from
        metadata.yaml or the metadata record embedded in the file, where there is one.
        """
        base = self.metadata or next(
            (f.scan.embedded for f in self._files if f.scan.embedded is not None), None)
        counts = self.message_counts
        return summarize(((t, counts[name]) for name, t in self.topics.items()),
                         [f.file_information() for f in self._files], base=base,
                         version=METADATA_VERSION, storage_identifier=STORAGE_IDENTIFIER,
                         compression_format='', compression_mode='')

    def messages(self, topics: Optional[Iterable[str]] = None, start_ns: Optional[int] = None,
                 end_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """
        Yield the messages in log-time order.

        ``topics`` selects topics (default: all); ``start_ns`` (inclusive) and ``end_ns``
        (exclusive) bound the log time, ns since the Unix epoch.
        """
        wanted = None if topics is None else set(topics)
        streams = [f.messages(wanted, start_ns, end_ns) for f in self._files]
        if len(streams) == 1:
            yield from streams[0]
        else:
            yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def __iter__(self) -> Iterator[BagMessage]:
        return self.messages()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def _bag_layout(path: pathlib.Path) -> tuple[list[pathlib.Path], list[str], Optional[BagInfo]]:
    """Return a bag's MCAP files (metadata.yaml order), what is wrong with it, its metadata."""
    if path.is_file():
        return [path], [], None
    if not path.is_dir():
        raise BagNotFoundError(f'{path}: no such bag directory or file')
    meta_path = path / METADATA_FILE
    paths: list[pathlib.Path] = []
    notes: list[str] = []
    metadata = None
    if meta_path.is_file():
        try:
            metadata = info_from_yaml(meta_path.read_text(encoding='utf-8', errors='replace'))
        except CorruptBagError as exc:
            notes.append(f'{meta_path}: {exc}; reading the .mcap files without it')
        if metadata is not None:
            if metadata.storage_identifier not in ('', STORAGE_IDENTIFIER):
                raise UnsupportedBagError(f'{path}: storage {metadata.storage_identifier!r} '
                                          'is not mcap (bag convert turns sqlite3 into mcap)')
            if metadata.compression_mode.upper() not in ('', 'NONE'):
                raise UnsupportedBagError(f'{path}: compression mode '
                                          f'{metadata.compression_mode!r} is not read')
            names = metadata.relative_file_paths or tuple(f.path for f in metadata.files)
            for name in names:
                candidate = path / pathlib.PurePath(name).name
                if candidate.is_file():
                    paths.append(candidate)
                else:
                    notes.append(f'{path}: {name}, listed in {METADATA_FILE}, is missing')
    if not paths:
        paths = sorted(path.glob('*.mcap'), key=_split_index)
    if not paths:
        raise BagNotFoundError(f'{path}: no .mcap file in the bag directory')
    return paths, notes, metadata


def _split_index(path: pathlib.Path) -> tuple:
    """Sort key of split files: ``name_10.mcap`` after ``name_9.mcap``, as rosbag2 numbers."""
    stem, _, number = path.stem.rpartition('_')
    return (stem, int(number)) if number.isdigit() else (path.stem, -1)


def bag_files(path: pathlib.Path) -> tuple[list[pathlib.Path], list[str]]:
    """Return a bag's MCAP files in order and one line per problem found with its layout."""
    paths, notes, _ = _bag_layout(pathlib.Path(path))
    return paths, notes


def open_bag(path: Union[str, os.PathLike]) -> BagReader:
    """Open a bag directory (metadata.yaml optional) or a single MCAP file for reading."""
    return BagReader(path)


def _rewrite_complete(path: pathlib.Path) -> pathlib.Path:
    """
    Copy the complete records of a cut MCAP file into a complete one at ``path``.

    The copy is written beside it as ``<file>.partial``; only once it is complete is the
    original renamed ``<file>.truncated`` and the copy put in its place. A failure (a full
    disk) removes the copy and leaves the original as it was.
    """
    partial = path.with_name(path.name + '.partial')
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    state = FileState()
    try:
        with open(partial, 'wb') as target:
            writer = Writer(target, compression=CompressionType.ZSTD)
            writer.start(profile=PROFILE, library=LIBRARY)
            for chunk in read_chunks(path, state):
                for schema in state.schemas.values():
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                for channel in state.channels.values():
                    if channel.id not in channel_ids:
                        channel_ids[channel.id] = writer.register_channel(
                            channel.topic, channel.message_encoding,
                            schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
                rows: list[tuple[int, int, int, int, int, int]] = []
                for channel_id, columns in chunk.messages.items():
                    if channel_id in channel_ids:
                        rows.extend((int(t), channel_id, int(s), int(n), int(p), int(q))
                                    for s, n, t, p, q in zip(*columns))
                for log_time, channel_id, start, size, publish_time, seq in sorted(rows):
                    writer.add_message(channel_ids[channel_id], log_time,
                                       chunk.buffer[start:start + size], publish_time, seq)
            for record in state.metadata:
                writer.add_metadata(record.name, dict(record.metadata))
            writer.finish()
            target.flush()
            os.fsync(target.fileno())
    except BaseException as exc:
        partial.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise BagError(f'{path}: cannot write the repaired copy ({exc.strerror or exc}); '
                           'the original is unchanged') from None
        raise
    kept = path.with_name(path.name + '.truncated')
    os.replace(path, kept)
    os.replace(partial, path)
    return kept


def reindex(path: Union[str, os.PathLike], repair: bool = True) -> BagInfo:
    """
    Write a bag directory's metadata.yaml from its files' content (as ``ros2 bag reindex``).

    For a bag whose recorder was killed. With ``repair``, each truncated file is first
    rewritten as a complete MCAP file holding its complete records (the original is kept
    beside it as ``<file>.truncated``), so that readers which need the summary and footer,
    such as ``rosbags``, open it too. Nothing is replaced before its replacement is complete
    on disk: where the disk is full, BagError says so and every file is as it was. Returns
    the metadata written.
    """
    path = pathlib.Path(path)
    if not path.is_dir():
        raise BagNotFoundError(f'{path}: reindex needs a bag directory')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', TruncatedBagWarning)
        warnings.simplefilter('ignore', DamagedBagWarning)
        reader = BagReader(path)
        if repair and reader.truncated:
            for mcap_file in reader._files:
                if not mcap_file.scan.complete:
                    _rewrite_complete(mcap_file.path)
            reader = BagReader(path)
    info = reader.info
    try:
        write_metadata(path, info)
    except OSError as exc:
        (path / (METADATA_FILE + '.partial')).unlink(missing_ok=True)
        raise BagError(f'{path}: cannot write {METADATA_FILE} ({exc.strerror or exc}); the '
                       'bag is unchanged') from None
    return info

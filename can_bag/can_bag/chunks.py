"""
Read an MCAP file chunk by chunk, every CRC checked, damaged parts skipped and named.

The one low-level read path of the bag core: :class:`~can_bag.reader.BagReader` (messages in
log-time order) and :mod:`can_bag.columns` (messages as numpy columns) both stand on
:func:`read_chunks`. A file is read from its start, record by record, each record only once
its declared length is on disk, so a file cut anywhere yields what is complete before the cut.

Checks (MCAP specification, "Chunk" and "Data End"): each chunk's ``uncompressed_crc`` (CRC-32
of the decompressed records) when it is not 0, and the ``data_section_crc`` of the Data End
record (CRC-32 of every byte before it) when it is not 0. A chunk that does not decompress or
whose CRC differs is skipped; a :class:`Damage` names the file, the chunk's byte offset, the
reason and the topics whose messages it held (from the Message Index records that follow it).
A record whose opcode is not MCAP's, or whose declared length runs past the end of the file,
ends the read of that file: the framing cannot be trusted past it.
"""

import dataclasses
import io
import os
import pathlib
import struct
from typing import Callable, Iterator, Optional, Union
import zlib

from can_bag.errors import CorruptBagError
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Metadata, Schema
import numpy as np

MAGIC = b'\x89MCAP0\r\n'
"""The 8 bytes at both ends of an MCAP file."""
_HEAD = struct.Struct('<BQ')  # opcode (uint8), record length (uint64)
_CHUNK_HEAD = struct.Struct('<QQQI')  # start time, end time, uncompressed size, crc (ns, B)
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_KNOWN = {int(op) for op in Opcode}


@dataclasses.dataclass(frozen=True)
class Damage:
    """A part of a file that was skipped."""

    path: pathlib.Path
    offset: int
    """Byte offset of the damaged record in the file."""
    reason: str
    topics: tuple[str, ...] = ()
    """Topics whose messages the skipped part held (empty when unknown)."""
    channel_ids: tuple[int, ...] = ()
    """Channels of the skipped messages, from the Message Index records after the chunk."""

    skipped: bool = True
    """The part's messages were left out (False: a CRC outside the chunks, nothing skipped)."""

    def __str__(self) -> str:
        """Return the one-line warning: file, offset, reason, topics."""
        if not self.skipped:
            return f'{self.path}: byte {self.offset}: {self.reason}'
        topics = ', '.join(self.topics) if self.topics else 'unknown topics'
        return (f'{self.path}: damaged record at byte {self.offset} skipped ({self.reason}); '
                f'its messages on {topics} are lost')


@dataclasses.dataclass
class FileState:
    """What a read of one file found; filled while :func:`read_chunks` runs."""

    schemas: dict[int, Schema] = dataclasses.field(default_factory=dict)
    channels: dict[int, Channel] = dataclasses.field(default_factory=dict)
    metadata: list[Metadata] = dataclasses.field(default_factory=list)
    damage: list[Damage] = dataclasses.field(default_factory=list)
    complete: bool = False
    """The footer and the closing magic were read."""
    stop_reason: str = ''
    """Why the read ended before the footer ('' when complete)."""
    data_crc_ok: Optional[bool] = None
    """The data section CRC matched (None: not stored or not reached)."""


@dataclasses.dataclass
class RawChunk:
    """The messages of one chunk (or of loose message records), undecoded, by channel."""

    buffer: bytes
    """The decompressed records; each message's data is ``buffer[start:start + size]``."""
    offset: int
    """Byte offset of the chunk record in the file (of the first loose message)."""
    start_ns: int
    """Earliest log time the chunk declares, ns."""
    messages: dict[int, tuple]
    """channel id -> (data starts, data sizes, log times, publish times, sequences): lists or
    int64 arrays."""


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f'unknown chunk compression {compression!r}')


def _split(buffer: bytes, chunk: RawChunk, state: FileState) -> None:
    """Index the message records of a decompressed chunk; schemas and channels go to state."""
    pos, end = 0, len(buffer)
    head, msg_head = _HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    messages = chunk.messages
    while pos < end:
        if end - pos < 9:
            raise ValueError(f'{end - pos} stray bytes at the end of the records')
        opcode, length = head(buffer, pos)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ValueError(f'a record of {length} bytes runs past the chunk end')
        if opcode == 0x05:  # MESSAGE
            channel, seq, log_time, pub_time = msg_head(buffer, body)
            entry = messages.get(channel)
            if entry is None:
                entry = messages[channel] = ([], [], [], [], [])
            entry[0].append(body + 22)
            entry[1].append(length - 22)
            entry[2].append(log_time)
            entry[3].append(pub_time)
            entry[4].append(seq)
        elif opcode == 0x03:
            schema = Schema.read(ReadDataStream(io.BytesIO(buffer[body:pos])))
            state.schemas.setdefault(schema.id, schema)
        elif opcode == 0x04:
            channel_record = Channel.read(ReadDataStream(io.BytesIO(buffer[body:pos])))
            state.channels.setdefault(channel_record.id, channel_record)
    chunk.buffer = buffer


def _split_indexed(buffer: bytes, chunk: RawChunk, state: FileState,
                   offsets: np.ndarray) -> None:
    """
    Index a chunk's messages from its Message Index records (offsets into the records).

    Every message is located with numpy at once; only the bytes between messages (schema and
    channel records) are walked record by record. Raises ValueError where the index does not
    fit the records (the caller then walks the whole chunk).
    """
    data = np.frombuffer(buffer, np.uint8)
    offsets = np.unique(offsets.astype(np.int64))
    if len(offsets) and (offsets[0] < 0 or offsets[-1] + 31 > len(data)):
        raise ValueError('a message index points outside the chunk')
    if (data[offsets] != 0x05).any():
        raise ValueError('a message index points at a record that is no message')
    head = data[offsets[:, None] + np.arange(1, 31)]
    length = np.ascontiguousarray(head[:, 0:8]).view('<u8')[:, 0].astype(np.int64)
    ends = offsets + 9 + length
    if (ends > len(data)).any() or (ends[:-1] > offsets[1:]).any() or (length < 22).any():
        raise ValueError('message records overlap or run past the chunk')
    channel = np.ascontiguousarray(head[:, 8:10]).view('<u2')[:, 0]
    seq = np.ascontiguousarray(head[:, 10:14]).view('<u4')[:, 0].astype(np.int64)
    log_time = np.ascontiguousarray(head[:, 14:22]).view('<u8')[:, 0].astype(np.int64)
    pub_time = np.ascontiguousarray(head[:, 22:30]).view('<u8')[:, 0].astype(np.int64)
    gap_starts = np.concatenate([[0], ends])
    gap_ends = np.concatenate([offsets, [len(data)]])
    for start, end in zip(gap_starts[gap_starts < gap_ends], gap_ends[gap_starts < gap_ends]):
        gap = RawChunk(b'', 0, 0, {})
        _split(buffer[start:end], gap, state)
        if gap.messages:
            raise ValueError('the message index misses messages')
    for ch in np.unique(channel):
        rows = channel == ch
        chunk.messages[int(ch)] = (offsets[rows] + 31, length[rows] - 22, log_time[rows],
                                   pub_time[rows], seq[rows])
    chunk.buffer = buffer


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f'opcode 0x{opcode:02x}'


def read_chunks(path: Union[str, os.PathLike], state: FileState,
                on_damage: Optional[Callable[[Damage], None]] = None) -> Iterator[RawChunk]:
    """
    Yield the chunks of an MCAP file in file order, each checked; fill ``state`` as it goes.

    Loose message records (a file written unchunked) come as chunks of their own. Raises
    CorruptBagError only for a file that is not MCAP at all; every other fault is a
    :class:`Damage` (skipped chunk) or ``state.stop_reason`` (the read ended early).
    """
    path = pathlib.Path(path)
    with open(path, 'rb') as stream:
        magic = stream.read(len(MAGIC))
        if magic != MAGIC:
            if not magic:
                state.stop_reason = 'the file is empty (0 bytes)'
                return
            if len(magic) < len(MAGIC) and MAGIC.startswith(magic):
                state.stop_reason = f'file ends inside the magic ({len(magic)} bytes)'
                return
            raise CorruptBagError(f'{path}: not an MCAP file (starts with {magic[:8]!r})')
        crc = zlib.crc32(magic)
        offset = len(MAGIC)
        pending_damage: Optional[Damage] = None
        damaged: list[Damage] = []
        held: Optional[RawChunk] = None  # a checked chunk, until its message indexes are read
        index_offsets: list = []
        loose: Optional[RawChunk] = None
        loose_parts: list[bytes] = []
        loose_size = 0
        while True:
            head = stream.read(_HEAD.size)
            if len(head) < _HEAD.size:
                state.stop_reason = f'file ends at byte {offset + len(head)}, before its footer'
                break
            opcode, length = _HEAD.unpack(head)
            if opcode not in _KNOWN:
                state.stop_reason = (f'record at byte {offset} has an unknown opcode '
                                     f'0x{opcode:02x}: the rest of the file is not read')
                break
            body = stream.read(length)
            if len(body) < length:
                state.stop_reason = (f'{_name(opcode)} record at byte {offset} needs {length} '
                                     f'bytes, {len(body)} are on disk')
                break
            record_offset = offset
            offset += _HEAD.size + length
            if opcode != Opcode.MESSAGE_INDEX:
                if pending_damage is not None:
                    damaged.append(pending_damage)
                    pending_damage = None
                if held is not None:
                    chunk = _finish_chunk(path, held, index_offsets, state)
                    held, index_offsets = None, []
                    if isinstance(chunk, Damage):
                        damaged.append(chunk)
                    elif chunk.messages:
                        yield chunk
            if opcode == Opcode.DATA_END:
                stored = _U32.unpack_from(body, 0)[0] if length >= 4 else 0
                if stored:
                    state.data_crc_ok = stored == crc
                    if not state.data_crc_ok:
                        damaged.append(Damage(path, record_offset, 'the data section CRC '
                                              'differs: some record was changed',
                                              skipped=False))
            crc = zlib.crc32(body, zlib.crc32(head, crc))
            if opcode == Opcode.FOOTER:
                state.complete = stream.read(len(MAGIC)) == MAGIC
                if not state.complete:
                    state.stop_reason = 'file ends after its footer without the closing magic'
                break
            try:
                if opcode == Opcode.CHUNK:
                    held, damage = _chunk(path, record_offset, body)
                    if damage is not None:
                        pending_damage = damage
                elif opcode == Opcode.MESSAGE_INDEX and pending_damage is not None:
                    channel = struct.unpack_from('<H', body, 0)[0]
                    pending_damage = dataclasses.replace(
                        pending_damage, channel_ids=pending_damage.channel_ids + (channel,))
                elif opcode == Opcode.MESSAGE_INDEX and held is not None:
                    count = _U32.unpack_from(body, 2)[0] // 16
                    pairs = np.frombuffer(body, '<u8', count * 2, 6)
                    index_offsets.append(pairs[1::2])
                elif opcode == Opcode.MESSAGE:
                    if loose is None:
                        loose = RawChunk(b'', record_offset, 0, {})
                    loose_parts.append(_HEAD.pack(opcode, length) + body)
                    loose_size += len(loose_parts[-1])
                    if loose_size >= 1 << 20:
                        _split(b''.join(loose_parts), loose, state)
                        yield loose
                        loose, loose_parts, loose_size = None, [], 0
                elif opcode == Opcode.SCHEMA:
                    schema = Schema.read(ReadDataStream(io.BytesIO(body)))
                    state.schemas.setdefault(schema.id, schema)
                elif opcode == Opcode.CHANNEL:
                    channel_record = Channel.read(ReadDataStream(io.BytesIO(body)))
                    state.channels.setdefault(channel_record.id, channel_record)
                elif opcode == Opcode.METADATA:
                    state.metadata.append(Metadata.read(ReadDataStream(io.BytesIO(body))))
            except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                damaged.append(Damage(path, record_offset, f'{_name(opcode)} record does not '
                                      f'decode: {exc}'))
        if pending_damage is not None:
            damaged.append(pending_damage)
        if held is not None:
            chunk = _finish_chunk(path, held, index_offsets, state)
            if isinstance(chunk, Damage):
                damaged.append(chunk)
            elif chunk.messages:
                yield chunk
        if loose is not None:
            _split(b''.join(loose_parts), loose, state)
            yield loose
    # Reported at the end, when the summary has defined every channel a damaged chunk held.
    for damage in damaged:
        topics = tuple(dict.fromkeys(
            state.channels[c].topic if c in state.channels else f'channel {c}'
            for c in damage.channel_ids))
        _report(dataclasses.replace(damage, topics=topics), state, on_damage)


def _chunk(path: pathlib.Path, offset: int,
           body: bytes) -> tuple[Optional[RawChunk], Optional[Damage]]:
    """Decompress and check one chunk record; return it, or the damage that skips it."""
    try:
        start_ns, _end_ns, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
        pos = _CHUNK_HEAD.size
        name_len = _U32.unpack_from(body, pos)[0]
        compression = body[pos + 4:pos + 4 + name_len].decode()
        pos += 4 + name_len
        data_len = _U64.unpack_from(body, pos)[0]
        data = body[pos + 8:pos + 8 + data_len]
        if len(data) != data_len:
            raise ValueError('its records are shorter than declared')
    except (struct.error, UnicodeDecodeError, ValueError) as exc:
        return None, Damage(path, offset, f'chunk header does not decode: {exc}')
    try:
        buffer = _decompress(compression, data, size)
    except Exception as exc:  # noqa: B902 (zstandard and lz4 raise their own error classes)
        return None, Damage(path, offset, f'{compression} data does not decompress: {exc}')
    if len(buffer) != size:
        return None, Damage(path, offset, f'decompressed to {len(buffer)} bytes, '
                            f'the chunk says {size}')
    if crc and zlib.crc32(buffer) != crc:
        return None, Damage(path, offset, 'CRC of the decompressed records differs')
    return RawChunk(buffer, offset, start_ns, {}), None


def _finish_chunk(path: pathlib.Path, chunk: RawChunk, index_offsets: list,
                  state: FileState):
    """Index the messages of a checked chunk: by its message indexes, else record by record."""
    buffer = chunk.buffer
    if index_offsets:
        try:
            _split_indexed(buffer, chunk, state, np.concatenate(index_offsets))
            return chunk
        except (McapError, struct.error, UnicodeDecodeError, ValueError):
            chunk.messages = {}
    try:
        _split(buffer, chunk, state)
    except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
        return Damage(path, chunk.offset, f'records inside do not decode: {exc}')
    return chunk


def _report(damage: Damage, state: FileState,
            on_damage: Optional[Callable[[Damage], None]]) -> None:
    state.damage.append(damage)
    if on_damage is not None:
        on_damage(damage)

"""
Messages of a bag as numpy columns, decoded a chunk at a time: the fast path of offline training.

Decoding each message into a Python object costs about 10 us (``rosbags``, the fastest decoder
measured here; ``mcap_ros2`` is three times slower), more than everything else together. Yet
the messages of one topic almost always share one layout: the same string and sequence lengths
put every field at the same byte offset. So :class:`ColumnDecoder` walks the first message of
each group of equal size once (field offsets from the bag's own ``ros2msg`` schema, parsed by
``rosbags.typesys``), checks in one numpy comparison that every length prefix of the group
matches, and then cuts each field out of the whole group as a strided view: (N,) per scalar,
(N, k) per array or sequence, one ``str`` per distinct string. Messages whose layout differs
from their group's, or that are big-endian, are decoded by ``rosbags`` one by one, so the
result never depends on the shortcut (the tests compare both on every field).

CDR here is XCDR1 as ROS 2 writes it: a 4-byte encapsulation header, then each primitive
aligned to its size (at most 8) from the end of that header; strings and sequences carry a
uint32 count, and a sequence's elements are aligned only when there is at least one.

    for batch in iter_columns(['bags/run1'], topics={'/can/reward'}):
        batch.columns['step'], batch.columns['rewards']   # (N,), (N, k)
"""

import dataclasses
import os
import pathlib
from typing import Any, Callable, Iterable, Iterator, Optional, Union
import warnings

from can_bag.chunks import FileState, RawChunk, read_chunks
from can_bag.errors import BagError, CorruptBagError, TruncatedBagWarning
import numpy as np

_PRIMITIVES = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'uint8': 'u1', 'int8': 'i1', 'uint16': '<u2',
    'int16': '<i2', 'uint32': '<u4', 'int32': '<i4', 'float32': '<f4', 'uint64': '<u8',
    'int64': '<i8', 'float64': '<f8',
}


class LayoutError(BagError):
    """A message does not fit its schema (too short, or a type this decoder does not cut)."""


@dataclasses.dataclass(frozen=True)
class ColumnBatch:
    """The messages of one topic from one stretch of a bag, as columns of N rows."""

    topic: str
    type_name: str
    log_time_ns: np.ndarray
    """(N,) int64 receive times, ns since the Unix epoch."""
    columns: dict
    """Field path ('episode', 'header.stamp.sec', ...) -> (N,) or (N, k) array; strings and
    ragged sequences as object arrays."""

    def __len__(self) -> int:
        """Return N."""
        return len(self.log_time_ns)


def _fields_of(type_name: str, text: str) -> dict:
    from rosbags.typesys import get_types_from_msg
    try:
        return get_types_from_msg(text, type_name)
    except Exception as exc:  # noqa: B902 (rosbags raises its own parse errors)
        raise CorruptBagError(f'the schema of {type_name} does not parse: {exc}') from None


class ColumnDecoder:
    """Decode the CDR messages of one type into columns (see the module docstring)."""

    def __init__(self, type_name: str, definition_text: str) -> None:
        self.type_name = type_name
        self.types = _fields_of(type_name, definition_text)
        if type_name not in self.types:
            raise CorruptBagError(f'the schema of {type_name} does not define it')
        self._store: Any = None

    # --- one message: the layout --------------------------------------------------------------
    def layout(self, buf: np.ndarray) -> tuple[list, list]:
        """
        Walk one message; return (slots, prefixes).

        A slot is (path, kind, dtype, offset, count) with kind 'scalar', 'array', 'string'
        (count = bytes) or 'strings' (offset = list of (offset, bytes)); prefixes are the
        offsets of every uint32 length, whose values fix the layout.
        """
        slots: list = []
        prefixes: list = []
        end = self._walk(self.type_name, buf, 4, '', slots, prefixes)
        if end > len(buf):
            raise LayoutError(f'{self.type_name}: message of {len(buf)} bytes needs {end}')
        return slots, prefixes

    def _u32(self, buf: np.ndarray, pos: int) -> int:
        if pos + 4 > len(buf):
            raise LayoutError(f'{self.type_name}: message ends inside a length')
        return int(buf[pos:pos + 4].view('<u4')[0])

    def _walk(self, type_name: str, buf, pos: int, prefix: str, slots: list,
              prefixes: list) -> int:
        try:
            fields = self.types[type_name][1]
        except KeyError:
            raise LayoutError(f'{type_name} is not defined in the schema') from None
        for name, (node, detail) in fields:
            path = prefix + name
            if node == 1:  # BASE
                pos = self._base(detail[0], buf, pos, path, slots, prefixes, None)
            elif node == 2:  # NAME: a nested message
                pos = self._walk(detail, buf, pos, path + '.', slots, prefixes)
            elif node in (3, 4):  # ARRAY (fixed count) or SEQUENCE
                sub, count = detail
                if node == 4:
                    pos += -(pos - 4) % 4
                    prefixes.append(pos)
                    count = self._u32(buf, pos)
                    pos += 4
                if sub[0] == 1:
                    pos = self._base(sub[1][0], buf, pos, path, slots, prefixes, count)
                else:
                    for k in range(count):
                        pos = self._walk(sub[1], buf, pos, f'{path}.{k}.', slots, prefixes)
            else:
                raise LayoutError(f'{path}: field kind {node} is not decoded')
        return pos

    def _base(self, type_name: str, buf, pos: int, path: str, slots: list, prefixes: list,
              count: Optional[int]) -> int:
        if type_name == 'string':
            if count is None:
                return self._string(buf, pos, path, slots, prefixes, None)
            parts: list = []
            for _ in range(count):
                pos = self._string(buf, pos, path, slots, prefixes, parts)
            slots.append((path, 'strings', None, parts, count))
            return pos
        dtype = _PRIMITIVES.get(type_name)
        if dtype is None:
            raise LayoutError(f'{path}: type {type_name} is not decoded here')
        size = np.dtype(dtype).itemsize
        if count is None:
            pos += -(pos - 4) % size
            slots.append((path, 'scalar', dtype, pos, 1))
            return pos + size
        if count:
            pos += -(pos - 4) % size
        slots.append((path, 'array', dtype, pos, count))
        return pos + size * count

    def _string(self, buf, pos: int, path: str, slots: list, prefixes: list,
                parts: Optional[list]) -> int:
        pos += -(pos - 4) % 4
        prefixes.append(pos)
        length = self._u32(buf, pos)
        pos += 4
        if parts is None:
            slots.append((path, 'string', None, pos, max(0, length - 1)))
        else:
            parts.append((pos, max(0, length - 1)))
        return pos + length

    # --- many messages --------------------------------------------------------------------------
    def decode(self, rows: np.ndarray) -> dict:
        """Decode messages of one size, rows (N, L) uint8; return the columns (path -> array)."""
        n = len(rows)
        little = rows[:, 1] == 1
        first = int(np.argmax(little)) if little.any() else -1
        same = np.zeros(n, bool)
        columns: dict = {}
        if first >= 0:
            try:
                slots, prefixes = self.layout(rows[first])
            except LayoutError:
                slots = None
            if slots is not None:
                same = little.copy()
                for p in prefixes:
                    value = rows[first, p:p + 4]
                    same &= (rows[:, p:p + 4] == value).all(axis=1)
                columns = self._cut(rows[same], slots)
        if same.all():
            return columns
        return self._merge(n, same, columns, self._decode_rest(rows[~same]))

    def _decode_rest(self, rows: np.ndarray) -> dict:
        """Decode the rows whose layout differs from their group's, grouped again by layout."""
        groups: dict = {}
        for i, row in enumerate(rows):
            key = None
            if row[1] == 1:
                try:
                    slots, prefixes = self.layout(row)
                    key = tuple(int(row[p:p + 4].view('<u4')[0]) for p in prefixes)
                except LayoutError:
                    key = None
            groups.setdefault(key, []).append(i)
        parts = []
        for key, index in groups.items():
            index = np.asarray(index)
            if key is None:
                parts.append((index, self._rosbags(rows[index])))
            else:
                slots, _ = self.layout(rows[index[0]])
                parts.append((index, self._cut(rows[index], slots)))
        return _stack(len(rows), parts)

    def _merge(self, n: int, same: np.ndarray, columns: dict, rest: dict) -> dict:
        index_same = np.flatnonzero(same)
        index_rest = np.flatnonzero(~same)
        parts = [(index_rest, rest)]
        if len(index_same):
            parts.insert(0, (index_same, columns))
        return _stack(n, parts)

    @staticmethod
    def _cut(rows: np.ndarray, slots: list) -> dict:
        columns: dict = {}
        n = len(rows)
        for path, kind, dtype, offset, count in slots:
            if kind == 'scalar':
                size = np.dtype(dtype).itemsize
                columns[path] = np.ascontiguousarray(rows[:, offset:offset + size]).view(
                    dtype)[:, 0]
            elif kind == 'array':
                size = np.dtype(dtype).itemsize
                block = np.ascontiguousarray(rows[:, offset:offset + size * count])
                columns[path] = block.view(dtype).reshape(n, count)
            elif kind == 'string':
                columns[path] = _strings(rows[:, offset:offset + count])
            else:  # strings
                out = np.empty((n, count), object)
                for k, (start, size) in enumerate(offset):
                    out[:, k] = _strings(rows[:, start:start + size])
                columns[path] = out
        return columns

    def _rosbags(self, rows: np.ndarray) -> dict:
        """Decode rows one by one with rosbags (big-endian or irregular messages)."""
        from rosbags.typesys import get_typestore, Stores
        if self._store is None:
            self._store = get_typestore(Stores.EMPTY)
            self._store.register(self.types)
        records = []
        msgdef = self._store.get_msgdef(self.type_name)
        for row in rows:
            raw = row.tobytes()
            # rosbags' own deserializer, without Typestore.deserialize_cdr's check that at most
            # 3 bytes follow the message: Fast CDR pads some messages to 8 bytes.
            func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
            try:
                message, _ = func(raw[4:], 0, msgdef.cls, self._store)
            except Exception as exc:  # noqa: B902 (rosbags raises assorted errors)
                raise LayoutError(f'a {self.type_name} message does not decode: {exc}') from None
            flat: dict = {}
            _flatten(message, '', flat)
            records.append(flat)
        columns: dict = {}
        for path in records[0] if records else ():
            values = [r.get(path) for r in records]
            columns[path] = _column(values)
        return columns


def _flatten(message, prefix: str, out: dict) -> None:
    for field in dataclasses.fields(message):
        if field.name.startswith('__'):  # rosbags' __msgtype__
            continue
        value = getattr(message, field.name)
        path = prefix + field.name
        if dataclasses.is_dataclass(value):
            _flatten(value, path + '.', out)
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            for k, item in enumerate(value):
                _flatten(item, f'{path}.{k}.', out)
        else:
            out[path] = value


def _column(values: list) -> np.ndarray:
    first = values[0]
    if isinstance(first, str):
        out = np.empty(len(values), object)
        out[:] = values
        return out
    if isinstance(first, (list, np.ndarray)):
        if isinstance(first, list) and first and isinstance(first[0], str):
            if len({len(v) for v in values}) == 1:
                out = np.empty((len(values), len(first)), object)
                for i, v in enumerate(values):
                    out[i, :] = v
                return out
        lengths = {len(v) for v in values}
        if len(lengths) == 1:
            return np.array([np.asarray(v) for v in values]).reshape(len(values), -1)
        out = np.empty(len(values), object)
        for i, v in enumerate(values):
            out[i] = np.asarray(v)
        return out
    return np.asarray(values)


def _strings(block: np.ndarray) -> np.ndarray:
    """Rows of equal-length UTF-8 bytes -> object array of str, each distinct row decoded once."""
    n, width = block.shape
    out = np.empty(n, object)
    if width == 0:
        out[:] = ''
        return out
    if (block == block[0]).all():
        out[:] = block[0].tobytes().decode('utf-8', errors='replace')
        return out
    view = np.ascontiguousarray(block).view(f'V{width}')[:, 0]
    unique, inverse = np.unique(view, return_inverse=True)
    texts = np.array([u.tobytes().decode('utf-8', errors='replace') for u in unique], object)
    out[:] = texts[inverse.reshape(-1)]
    return out


def _stack(n: int, parts: list) -> dict:
    """Put the columns of row subsets (index, columns) back into one set of N rows."""
    paths = list(dict.fromkeys(p for _, columns in parts for p in columns))
    out: dict = {}
    for path in paths:
        pieces = [(index, columns.get(path)) for index, columns in parts]
        shapes = {None if c is None else c.shape[1:] for _, c in pieces}
        dtypes = {None if c is None else c.dtype for _, c in pieces}
        if len(shapes) == 1 and len(dtypes) == 1 and None not in shapes:
            shape: tuple = next(iter(shapes))  # type: ignore[arg-type]
            column = np.empty((n,) + shape, next(iter(dtypes)))
            for index, c in pieces:
                column[index] = c
        else:  # ragged across layouts: one array per row
            column = np.empty(n, object)
            for index, c in pieces:
                for i, j in enumerate(index):
                    column[j] = None if c is None else c[i]
        out[path] = column
    return out


def decode_chunk(chunk: RawChunk, state: FileState, decoders: dict,
                 topics: Optional[set]) -> Iterator[ColumnBatch]:
    """Decode the messages of one chunk into one ColumnBatch per topic."""
    buffer = np.frombuffer(chunk.buffer, np.uint8)
    for channel_id, (starts, sizes, log_times, _pub, _seq) in chunk.messages.items():
        channel = state.channels.get(channel_id)
        if channel is None:
            raise CorruptBagError(f'a message names channel {channel_id}, never defined')
        if topics is not None and channel.topic not in topics:
            continue
        if channel.message_encoding != 'cdr':
            continue
        schema = state.schemas.get(channel.schema_id)
        if schema is None or schema.encoding != 'ros2msg':
            raise CorruptBagError(f'topic {channel.topic} has no ros2msg schema to decode')
        decoder = decoders.get(schema.name)
        if decoder is None:
            decoder = decoders[schema.name] = ColumnDecoder(
                schema.name, schema.data.decode('utf-8', errors='replace'))
        starts_a = np.asarray(starts, np.int64)
        sizes_a = np.asarray(sizes, np.int64)
        times = np.asarray(log_times, np.int64)
        parts = []
        for size in np.unique(sizes_a):
            index = np.flatnonzero(sizes_a == size)
            rows = buffer[starts_a[index, None] + np.arange(size)]
            if size < 4:
                raise LayoutError(f'a {schema.name} message on {channel.topic} has {size} bytes')
            parts.append((index, decoder.decode(rows)))
        yield ColumnBatch(channel.topic, schema.name, times, _stack(len(times), parts))


def iter_columns(paths: Iterable[Union[str, os.PathLike]], topics: Optional[Iterable[str]] = None,
                 on_warning: Optional[Callable[[str], None]] = None
                 ) -> Iterator[tuple[int, ColumnBatch]]:
    """
    Yield (bag index, ColumnBatch) for every chunk of every bag, in file order.

    A bag is a directory or one .mcap file (the files of a directory in metadata.yaml order).
    Damaged chunks are skipped and a truncated file read to its cut, each with one line to
    ``on_warning`` (default: a warning). A message that does not fit its schema raises
    :class:`LayoutError`; a path that is no bag, :class:`~can_bag.errors.BagNotFoundError`.
    """
    from can_bag.reader import bag_files
    wanted = None if topics is None else set(topics)
    report = on_warning or (lambda text: warnings.warn(text, TruncatedBagWarning, stacklevel=3))
    for index, path in enumerate(paths):
        files, notes = bag_files(pathlib.Path(path))
        for note in notes:
            report(note)
        for mcap_path in files:
            state = FileState()
            decoders: dict = {}
            for chunk in read_chunks(mcap_path, state, lambda d: report(str(d))):
                for batch in decode_chunk(chunk, state, decoders, wanted):
                    yield index, batch
            if not state.complete:
                report(f'{mcap_path}: truncated ({state.stop_reason}); read what is complete')

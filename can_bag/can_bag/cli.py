"""
bag: the ``ros2 bag`` verbs users reach for, over the bag core (ros2bag is not installable).

    ros2 run can_bag bag info bags/run1 [--json]       # ros2 bag info
    ros2 run can_bag bag check bags/run1               # every chunk CRC, every message decodes
    ros2 run can_bag bag reindex bags/run1             # ros2 bag reindex
    ros2 run can_bag bag convert -i bags/a -i bags/b -o bags/ab [--storage sqlite3] \
        [--topics /can/action ...] [--exclude REGEX] [--max-bag-size BYTES]   # ros2 bag convert

Every verb prints one clear line per problem and never a traceback: exit 0 when done, 1 when
``check`` found damage (or a verb could do only part of its work), 2 for input it cannot use.
``convert`` reads sqlite3 and writes sqlite3 through ``rosbags``; MCAP is read and written by
the bag core (which reads cut and damaged files and splits as rosbag2 does).
"""

import argparse
import datetime
import heapq
import json
import pathlib
import re
import sys
from typing import Iterator, Optional, Sequence

from can_bag.chunks import FileState, read_chunks
from can_bag.columns import decode_chunk, LayoutError
from can_bag.errors import BagError
from can_bag.reader import bag_files, BagReader, reindex
from can_bag.records import BagMessage, MessageDefinition, TopicMetadata, UNSET_TIME_NS
from can_bag.writer import BagWriter, WriterOptions

PROG = 'bag'


def _size(nbytes: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if nbytes < 1024 or unit == 'GiB':
            return f'{nbytes:.1f} {unit}' if unit != 'B' else f'{int(nbytes)} B'
        nbytes /= 1024
    return f'{nbytes:.1f} GiB'


def _stamp(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns // 10**9)
    return (f'{moment.strftime("%b %d %Y %H:%M:%S")}.{ns % 10**9:09d} '
            f'({ns // 10**9}.{ns % 10**9:09d})')


def _quiet_reader(path: str, lines: list) -> BagReader:
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        reader = BagReader(path)
    lines.extend(reader.warnings)
    reader.on_warning = lines.append
    return reader


def _chunk_compressions(paths: Sequence[pathlib.Path]) -> list[str]:
    from mcap.reader import SeekingReader
    found: list[str] = []
    for path in paths:
        try:
            with open(path, 'rb') as stream:
                summary = SeekingReader(stream).get_summary()
            names = {c.compression or 'none' for c in summary.chunk_indexes} if summary else set()
        except Exception:  # noqa: B902 (a cut file has no summary: nothing to say)
            names = set()
        found.extend(n for n in sorted(names) if n not in found)
    return found


def info(args: argparse.Namespace) -> int:
    """``bag info``: what ``ros2 bag info`` prints, or the same as JSON."""
    lines: list[str] = []
    reader = _quiet_reader(args.bag, lines)
    meta = reader.info
    files = [f.path for f in reader._files]
    size = sum(f.stat().st_size for f in files)
    end_ns = meta.starting_time_ns + meta.duration_ns
    compressions = _chunk_compressions(files)
    counts = reader.message_counts
    if args.json:
        print(json.dumps({
            'path': str(args.bag), 'files': [
                {'path': f.path, 'message_count': f.message_count,
                 'starting_time_ns': f.starting_time_ns, 'duration_ns': f.duration_ns}
                for f in meta.files],
            'size_bytes': size, 'storage_identifier': meta.storage_identifier,
            'ros_distro': meta.ros_distro, 'duration_ns': meta.duration_ns,
            'starting_time_ns': meta.starting_time_ns if meta.message_count else None,
            'ending_time_ns': end_ns if meta.message_count else None,
            'message_count': meta.message_count,
            'compression': {'chunks': compressions, 'format': meta.compression_format,
                            'mode': meta.compression_mode},
            'topics': [{'name': name, 'type': t.type_name, 'count': counts[name],
                        'serialization_format': t.serialization_format}
                       for name, t in reader.topics.items()],
            'truncated': reader.truncated, 'warnings': lines}, indent=2))
        return 0
    label = 18
    print()
    print(f'{"Files:":<{label}} ' + f'\n{"":<{label}} '.join(p.name for p in files))
    print(f'{"Bag size:":<{label}} {_size(size)}')
    print(f'{"Storage id:":<{label}} {meta.storage_identifier}')
    print(f'{"ROS Distro:":<{label}} {meta.ros_distro or "unknown"}')
    print(f'{"Duration:":<{label}} {meta.duration_ns / 1e9:.9f}s')
    if meta.message_count and meta.starting_time_ns != UNSET_TIME_NS:
        print(f'{"Start:":<{label}} {_stamp(meta.starting_time_ns)}')
        print(f'{"End:":<{label}} {_stamp(end_ns)}')
    print(f'{"Messages:":<{label}} {meta.message_count}')
    print(f'{"Compression:":<{label}} {", ".join(compressions) or "unknown"} (chunks); '
          f'file: {meta.compression_format or "none"}')
    rows = [f'Topic: {name} | Type: {t.type_name} | Count: {counts[name]} | '
            f'Serialization Format: {t.serialization_format}'
            for name, t in reader.topics.items()]
    print(f'{"Topic information:":<{label}} ' + f'\n{"":<{label}} '.join(rows))
    print(f'{"Service:":<{label}} 0')
    print('Service information: ')
    for line in lines:
        print(f'{PROG} info: warning: {line}', file=sys.stderr)
    return 0


def check(args: argparse.Namespace) -> int:
    """``bag check``: read every chunk (CRCs) and decode every message; 1 on any damage."""
    problems: list[str] = []
    files, notes = bag_files(pathlib.Path(args.bag))
    problems.extend(notes)
    messages = 0
    topics: set[str] = set()
    for path in files:
        state = FileState()
        decoders: dict = {}
        for chunk in read_chunks(path, state, lambda d: problems.append(str(d))):
            try:
                for batch in decode_chunk(chunk, state, decoders, None):
                    messages += len(batch)
                    topics.add(batch.topic)
            except (LayoutError, BagError) as exc:
                problems.append(f'{path}: chunk at byte {chunk.offset}: {exc}')
        if not state.complete:
            problems.append(f'{path}: truncated ({state.stop_reason})')
    reader = _quiet_reader(args.bag, [])
    if reader.metadata is not None:
        for name, count in reader.metadata.message_counts.items():
            found = reader.message_counts.get(name, 0)
            if found != count:
                problems.append(f'{args.bag}: metadata.yaml says {count} messages on {name}, '
                                f'the files hold {found} (run bag reindex)')
    for line in problems:
        print(f'{PROG} check: {line}')
    if problems:
        print(f'{PROG} check: {args.bag}: {len(problems)} problem(s); {messages} messages '
              'decode')
        return 1
    print(f'{PROG} check: {args.bag}: OK: {messages} messages on {len(topics)} topics in '
          f'{len(files)} file(s); every chunk CRC matches and every message decodes')
    return 0


def reindex_verb(args: argparse.Namespace) -> int:
    """``bag reindex``: rebuild metadata.yaml (and complete cut files) from the files."""
    result = reindex(args.bag, repair=not args.no_repair)
    print(f'{PROG} reindex: wrote {pathlib.Path(args.bag) / "metadata.yaml"}: '
          f'{result.message_count} messages on {len(result.topics_with_message_count)} topics '
          f'in {len(result.files)} file(s)')
    return 0


# --- convert ------------------------------------------------------------------------------
def _is_sqlite(path: pathlib.Path) -> bool:
    if path.is_file():
        return path.suffix == '.db3'
    meta = path / 'metadata.yaml'
    if meta.is_file() and 'sqlite3' in meta.read_text(errors='replace'):
        return True
    return path.is_dir() and any(path.glob('*.db3')) and not any(path.glob('*.mcap'))


def _rosbags_source(path: pathlib.Path):
    """(topics with definitions, message iterator) of a bag read by rosbags (sqlite3)."""
    from rosbags.rosbag2 import Reader
    reader = Reader(path)
    reader.open()
    topics = {}
    for c in reader.connections:
        text = c.msgdef.data if c.msgdef else ''
        topics[c.topic] = (TopicMetadata(c.topic, c.msgtype,
                                         type_description_hash=c.digest or ''),
                           MessageDefinition(c.msgtype, 'ros2msg', text))

    def messages() -> Iterator[BagMessage]:
        try:
            for c, stamp, raw in reader.messages():
                yield BagMessage(c.topic, c.msgtype, bytes(raw), stamp, stamp)
        finally:
            reader.close()
    return topics, messages()


def _mcap_source(path: pathlib.Path, warn):
    reader = _quiet_reader(str(path), [])
    for line in reader.warnings:
        warn(line)
    reader.on_warning = warn
    definitions = reader.definitions
    topics = {}
    for name, topic in reader.topics.items():
        definition = definitions.get(topic.type_name)
        topics[name] = (topic, definition or MessageDefinition(topic.type_name, 'unknown', ''))
    return topics, reader.messages()


def convert(args: argparse.Namespace) -> int:
    """``bag convert``: merge, filter, split and change storage (mcap <-> sqlite3)."""
    warnings_seen: list[str] = []

    def warn(line: str) -> None:
        warnings_seen.append(line)
        print(f'{PROG} convert: warning: {line}', file=sys.stderr)

    include = re.compile(args.regex) if args.regex else None
    exclude = re.compile(args.exclude) if args.exclude else None
    wanted = set(args.topics or ())

    def selected(name: str) -> bool:
        if wanted and name not in wanted:
            return False
        if include is not None and not include.search(name):
            return False
        return exclude is None or not exclude.search(name)

    sources = []
    for source in args.input:
        path = pathlib.Path(source)
        if not path.exists():
            raise BagError(f'{path}: no such bag directory or file')
        sources.append(_rosbags_source(path) if _is_sqlite(path) else _mcap_source(path, warn))
    topics: dict = {}
    for source_topics, _ in sources:
        for name, (topic, definition) in source_topics.items():
            if not selected(name):
                continue
            known = topics.get(name)
            if known is not None and known[0].type_name != topic.type_name:
                raise BagError(f'topic {name} is {known[0].type_name} in one input and '
                               f'{topic.type_name} in another: cannot merge them')
            topics.setdefault(name, (topic, definition))
    if not topics:
        raise BagError('no topic of the inputs is selected: nothing to convert')
    stream = heapq.merge(*(m for _, m in sources), key=lambda m: m.log_time_ns)
    if args.storage == 'sqlite3':
        if args.max_bag_size or args.max_bag_duration:
            raise BagError('splitting is written for mcap output only (--storage mcap)')
        count = _write_sqlite(args.output, topics, stream, selected)
        files = 1
    else:
        options = WriterOptions(compression=args.compression, flush_interval_s=0,
                                chunk_size=768 * 1024, max_bag_size=args.max_bag_size,
                                max_bag_duration_ns=int(args.max_bag_duration * 1e9))
        with BagWriter(args.output, options) as writer:
            for topic, definition in topics.values():
                writer.add_topic(topic, definition)
            count = 0
            for message in stream:
                if message.topic in topics:
                    writer.write(message.topic, message.data, message.log_time_ns,
                                 message.publish_time_ns, message.sequence)
                    count += 1
            files = len(writer.file_names)
    print(f'{PROG} convert: wrote {count} messages on {len(topics)} topics to {args.output} '
          f'({args.storage}, {files} file(s))')
    return 1 if warnings_seen else 0


def _write_sqlite(output: str, topics: dict, stream, selected) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.errors import WriterError
    try:
        writer = Writer(output, version=9, storage_plugin=StoragePlugin.SQLITE3)
        writer.open()
    except WriterError as exc:
        raise BagError(str(exc)) from None
    connections = {}
    count = 0
    try:
        for name, (topic, definition) in topics.items():
            connections[name] = writer.add_connection(
                name, topic.type_name, msgdef=definition.text,
                rihs01=topic.type_description_hash or 'RIHS01_' + '0' * 64)
        for message in stream:
            if message.topic in connections:
                writer.write(connections[message.topic], message.log_time_ns, message.data)
                count += 1
    finally:
        writer.close()
    return count


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``bag``."""
    parser = argparse.ArgumentParser(prog=PROG, description='rosbag2 bag tools (ros2 bag).')
    verbs = parser.add_subparsers(dest='verb', required=True)
    p = verbs.add_parser('info', help='files, duration, topics and counts (ros2 bag info)')
    p.add_argument('bag')
    p.add_argument('--json', action='store_true', help='one JSON object, for scripts')
    p.set_defaults(func=info)
    p = verbs.add_parser('check', help='every chunk CRC and every message decodes')
    p.add_argument('bag')
    p.set_defaults(func=check)
    p = verbs.add_parser('reindex', help='rebuild metadata.yaml (ros2 bag reindex)')
    p.add_argument('bag')
    p.add_argument('--no-repair', action='store_true',
                   help='only metadata.yaml: leave cut files as they are')
    p.set_defaults(func=reindex_verb)
    p = verbs.add_parser('convert', help='merge, filter, split, mcap <-> sqlite3')
    p.add_argument('-i', '--input', action='append', required=True, help='input bag (repeat)')
    p.add_argument('-o', '--output', required=True, help='output bag directory (new)')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--topics', nargs='*', help='only these topics')
    p.add_argument('--regex', default='', help='only topics matching this regex')
    p.add_argument('--exclude', default='', help='leave out topics matching this regex')
    p.add_argument('--max-bag-size', type=int, default=0, help='split at this many bytes')
    p.add_argument('--max-bag-duration', type=float, default=0.0,
                   help='split after this many seconds')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                   help='chunk compression of mcap output')
    p.set_defaults(func=convert)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # bag info | head: the reader left, nothing to say
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (BagError, OSError, re.error, ValueError) as exc:
        print(f'{PROG} {args.verb}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG} {args.verb}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())

"""The bag I/O core: round trips, rosbag2 fixtures, truncated files, rosbags compatibility."""

import dataclasses
import pathlib
import shutil

from can_bag import (
    BagExistsError, BagNotFoundError, BagWriter, CorruptBagError, INFINITE_NS,
    message_definition, open_bag, parse_remaps, QosProfile, reindex, schedule, TopicError,
    TopicMetadata, TruncatedBagWarning, type_hash, WriterOptions)
from can_bag.definitions import DELIMITER
from can_bag.metadata import (
    info_from_yaml, parse_qos_profiles, qos_to_string)
from mcap.reader import make_reader
from msg_samples import msg_class, MSG_NAMES, sample_message, to_plain
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

# Real rosbag2 bags, vendored with their licence (fixtures/rosbag2/README.md).
FIXTURES = pathlib.Path(__file__).resolve().parent / 'fixtures' / 'rosbag2'
T0 = 1_700_000_000_000_000_000  # ns since the Unix epoch
QOS = (QosProfile(history='keep_last', depth=10),)


def _write_bag(path: pathlib.Path, per_type: int = 3, chunk_size: int = 1024,
               compression: str = 'zstd') -> list:
    """
    Write ``per_type`` sample messages of every can_msgs type.

    Returns (topic, type name, message, log time, CDR bytes) for each, in order. The bytes are
    kept because CDR padding bytes differ between two serializations of one message.
    """
    written = []
    with BagWriter(path, WriterOptions(chunk_size, compression)) as writer:
        for name in MSG_NAMES:
            writer.add_topic(TopicMetadata(f'/bag_test/{name.lower()}', f'can_msgs/msg/{name}',
                                           offered_qos_profiles=QOS))
        for i in range(per_type):
            for j, name in enumerate(MSG_NAMES):
                msg = sample_message(msg_class(name), seed=100 * i + j)
                log_ns = T0 + (i * len(MSG_NAMES) + j) * 10_000_000
                data = serialize_message(msg)
                writer.write(f'/bag_test/{name.lower()}', data, log_ns, log_ns - 1000,
                             sequence=i + 1)
                written.append((f'/bag_test/{name.lower()}', name, msg, log_ns, data))
    return written


def test_round_trip_keeps_every_message_and_time(tmp_path):
    bag = tmp_path / 'run'
    written = _write_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    reader = open_bag(bag)
    assert not reader.truncated and reader.warnings == []
    got = list(reader.messages())
    assert len(got) == len(written)
    for message, (topic, name, msg, log_ns, data) in zip(got, written):
        assert (message.topic, message.type_name) == (topic, f'can_msgs/msg/{name}')
        assert (message.log_time_ns, message.publish_time_ns) == (log_ns, log_ns - 1000)
        assert message.data == data
        assert to_plain(deserialize_message(message.data, msg_class(name))) == to_plain(msg)
    only = list(reader.messages(topics=['/bag_test/action'], start_ns=T0 + 1))
    assert [m.topic for m in only] == ['/bag_test/action'] * 2
    assert reader.topics['/bag_test/action'].offered_qos_profiles == QOS
    assert reader.info.message_count == len(written)


def test_written_file_is_what_rosbag2_writes(tmp_path):
    bag = tmp_path / 'run'
    written = _write_bag(bag, per_type=4, chunk_size=512)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['run_0.mcap'] and meta['ros_distro'] == 'jazzy'
    assert meta['message_count'] == len(written) == meta['files'][0]['message_count']
    assert meta['starting_time']['nanoseconds_since_epoch'] == T0
    assert meta['duration']['nanoseconds'] == written[-1][3] - T0
    topic = meta['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['offered_qos_profiles'][0]['deadline'] == {'sec': 9223372036,
                                                            'nsec': 854775807}
    with open(bag / 'run_0.mcap', 'rb') as stream:
        mcap = make_reader(stream)
        assert mcap.get_header().profile == 'ros2'
        summary = mcap.get_summary()
        assert len(summary.chunk_indexes) > 1
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {s.encoding for s in schemas.values()} == {'ros2msg'}
        for channel in summary.channels.values():
            type_name = summary.schemas[channel.schema_id].name
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'] == type_hash(type_name)
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert parse_qos_profiles(channel.metadata['offered_qos_profiles']) == QOS
            assert schemas[type_name].data.decode() == message_definition(type_name).text
        records = [m for m in mcap.iter_metadata() if m.name == 'rosbag2']
    assert len(records) == 1
    assert info_from_yaml(records[0].metadata['serialized_metadata']) == \
        info_from_yaml((bag / 'metadata.yaml').read_text())


@pytest.mark.parametrize('name', ['talker', 'cdr_test'])
def test_fixture_counts_match_their_metadata(name):
    reader = open_bag(FIXTURES / name)
    expected = reader.metadata.message_counts
    assert sum(expected.values()) == {'talker': 20, 'cdr_test': 7}[name]
    assert reader.message_counts == expected and not reader.truncated
    messages = list(reader.messages())
    assert len(messages) == reader.metadata.message_count
    assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
    assert messages[0].log_time_ns == reader.metadata.starting_time_ns
    assert reader.info.duration_ns == reader.metadata.duration_ns


def test_fixture_without_metadata_yaml_and_old_qos():
    reader = open_bag(FIXTURES / 'only_topics.mcap')
    assert reader.message_counts == {'/rosout': 0, '/parameter_events': 7,
                                     '/events/write_split': 0}
    assert reader.info.ros_distro == 'rolling'  # from the embedded rosbag2 record
    talker = open_bag(FIXTURES / 'talker').topics['/rosout']
    # Version-4 QoS: enum integers and Fast DDS's Foxy "infinite" (INT32_MAX s).
    assert talker.offered_qos_profiles[0].durability == 'transient_local'
    assert talker.offered_qos_profiles[0].deadline_ns == INFINITE_NS
    assert talker.offered_qos_profiles[0].lifespan_ns == 10 * 10**9


def _sections(text: str) -> list[tuple[str, str]]:
    parts = text.split('\n' + DELIMITER)
    return [('', parts[0])] + [tuple(p.split('\n', 1)) for p in parts[1:]]


def test_definitions_are_built_as_rosbag2_builds_them():
    with open(FIXTURES / 'only_topics.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if schema.name.startswith('rosbag2_interfaces'):
            continue  # not installed here
        ours = message_definition(schema.name)
        assert ours.type_hash == channel.metadata['topic_type_hash']
        theirs = _sections(schema.data.decode())
        mine = _sections(ours.text)
        # Same dependencies in the same order with the same root text (builtin_interfaces'
        # comments changed between the fixture's rolling and Jazzy).
        assert [h for h, _ in mine] == [h for h, _ in theirs]
        assert mine[0] == theirs[0]
    header = message_definition('std_msgs/msg/Header')
    assert f'\n{DELIMITER}MSG: builtin_interfaces/Time\n' in header.text
    missing = message_definition('no_such_pkg/msg/Nothing')
    assert (missing.encoding, missing.text) == ('unknown', '')


def _cut(source: pathlib.Path, target: pathlib.Path, fraction: float) -> pathlib.Path:
    data = source.read_bytes()
    target.write_bytes(data[:int(len(data) * fraction)])
    return target


def test_truncated_bag_reads_its_complete_part_and_warns(tmp_path):
    written = _write_bag(tmp_path / 'run', per_type=20, chunk_size=2048, compression='none')
    full = list(open_bag(tmp_path / 'run').messages())
    counts = []
    for fraction in (0.0, 0.002, 0.3, 0.6, 0.95, 0.9999):
        cut = _cut(tmp_path / 'run' / 'run_0.mcap', tmp_path / f'cut_{fraction}.mcap', fraction)
        with pytest.warns(TruncatedBagWarning, match='truncated'):
            reader = open_bag(cut)
        got = list(reader.messages())
        assert reader.truncated and len(reader.warnings) == 1
        assert got == full[:len(got)]
        assert sum(reader.message_counts.values()) == len(got)
        counts.append(len(got))
    assert counts == sorted(counts) and counts[0] == 0 and 0 < counts[3] < len(written)
    assert counts[-1] == len(written)  # only the summary section is missing
    # A file of the mcap tooling with one zstd chunk, cut in the middle of that chunk.
    source = FIXTURES / 'talker' / 'talker.mcap'
    with open(source, 'rb') as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    cut = tmp_path / 'talker.mcap'
    cut.write_bytes(source.read_bytes()[:chunk.chunk_start_offset + chunk.chunk_length // 2])
    with pytest.warns(TruncatedBagWarning, match='CHUNK record'):
        reader = open_bag(cut)
    assert list(reader.messages()) == [] and set(reader.topics) <= {'/rosout', '/topic'}


def test_reindex_repairs_a_truncated_bag_for_rosbags(tmp_path):
    _write_bag(tmp_path / 'run', per_type=20, chunk_size=2048, compression='none')
    (tmp_path / 'cut').mkdir()
    _cut(tmp_path / 'run' / 'run_0.mcap', tmp_path / 'cut' / 'cut_0.mcap', 0.5)
    with pytest.warns(TruncatedBagWarning):
        part = list(open_bag(tmp_path / 'cut').messages())
    info = reindex(tmp_path / 'cut')
    assert info.message_count == len(part) > 0
    assert (tmp_path / 'cut' / 'cut_0.mcap.truncated').is_file()
    assert list(open_bag(tmp_path / 'cut').messages()) == part
    with RosbagsReader(tmp_path / 'cut') as reader:
        assert [raw for _, _, raw in reader.messages()] == [m.data for m in part]


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):  # a nested rosbags message (std_msgs/Header)
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.name != '__msgtype__'}
    return value


def test_rosbags_reads_our_bag_field_by_field(tmp_path):
    written = _write_bag(tmp_path / 'run')
    typestore = get_typestore(Stores.EMPTY)
    with RosbagsReader(tmp_path / 'run') as reader:
        assert reader.message_count == len(written)
        for connection in reader.connections:
            assert connection.msgdef.format.name == 'MSG'
            assert connection.digest == type_hash(connection.msgtype)
            # Types come from the bag's own ros2msg schema text, nothing else.
            typestore.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        got = [(c.topic, t, typestore.deserialize_cdr(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    assert len(got) == len(written)
    for (topic, stamp, decoded), (w_topic, name, msg, log_ns, _) in zip(got, written):
        assert (topic, stamp) == (w_topic, log_ns)
        expected = to_plain(msg)
        assert {f: _plain(getattr(decoded, f)) for f in expected} == expected, name


def test_errors_are_typed(tmp_path):
    with pytest.raises(BagNotFoundError):
        open_bag(tmp_path / 'nothing')
    (tmp_path / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(CorruptBagError, match='not an MCAP'):
        open_bag(tmp_path / 'junk.mcap')
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path)
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic(TopicMetadata('/a', 'can_msgs/msg/Action'))
        with pytest.raises(TopicError):
            writer.add_topic(TopicMetadata('/a', 'can_msgs/msg/StepReward'))
        with pytest.raises(TopicError):
            writer.write('/b', b'', T0)
    empty = open_bag(tmp_path / 'bag')
    assert empty.message_counts == {'/a': 0} and empty.info.message_count == 0


def test_qos_yaml_round_trip():
    profiles = (QosProfile(), QosProfile('keep_last', 7, 'best_effort', 'transient_local',
                                         deadline_ns=1_500_000_000))
    text = qos_to_string(profiles)
    assert text.startswith('- history: unknown\n  depth: 0\n  reliability: reliable')
    assert parse_qos_profiles(text) == profiles
    assert parse_qos_profiles('') == ()


def test_schedule_scales_time_and_skips_the_offset(tmp_path):
    _write_bag(tmp_path / 'run', per_type=2)  # messages 10 ms apart
    reader = open_bag(tmp_path / 'run')
    plan = list(schedule(reader, rate=2.0))
    assert [round(due, 6) for due, _ in plan] == [i * 0.005 for i in range(len(plan))]
    later = list(schedule(reader, topics=['/bag_test/action'], start_offset_s=0.015))
    assert [(round(due, 6), m.log_time_ns - T0) for due, m in later] == [(0.055, 70_000_000)]
    assert parse_remaps(['/a:=/b', 'c:=d']) == {'/a': '/b', '/c': '/d'}
    with pytest.raises(ValueError):
        parse_remaps(['/a=/b'])
    shutil.rmtree(tmp_path / 'run')

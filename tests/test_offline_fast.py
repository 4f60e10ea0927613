"""The columnar bag path: decoding equals rosbags, transitions equal the per-message build."""

import dataclasses
import importlib.util
import pathlib

from can_bag import BagWriter, open_bag, TopicMetadata, WriterOptions
from can_bag.columns import ColumnDecoder, iter_columns
from can_msgs.msg import Action, StepReward
from can_policy.offline.bag_transitions import (
    bag_paths, iter_transitions, load_transitions, TransitionError)
from can_sim.observations import observation_from_records
from can_sim.records import ObstacleRecord, RobotRecord
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

ROOT = pathlib.Path(__file__).resolve().parents[1]
TASK = 'point_mass:reach+obstacle'


def _bench_bag():
    spec = importlib.util.spec_from_file_location(
        'bench_bag', ROOT / 'can_policy' / 'benchmarks' / 'bench_bag.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def cascade_bag(tmp_path_factory):
    """Write a bag of point_mass:reach+obstacle as the graph records it, obstacle sampling."""
    path = tmp_path_factory.mktemp('bags') / 'run'
    _bench_bag().write_bench_bag(str(path), 1200, num_envs=8,
                                 options=WriterOptions(chunk_size=32 * 1024, flush_interval_s=0))
    return path


def _rosbags_messages(bag):
    store = get_typestore(Stores.EMPTY)
    with RosbagsReader(bag) as reader:
        types = {}
        for connection in reader.connections:
            types.update(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        store.register(types)
        for connection, time_ns, raw in reader.messages():
            # Typestore.deserialize_cdr refuses more than 3 bytes after a message; Fast CDR
            # pads some to 8, so its deserializer is called as it calls it, without that check.
            msgdef = store.get_msgdef(connection.msgtype)
            func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
            yield connection.topic, time_ns, func(raw[4:], 0, msgdef.cls, store)[0]


def _value(message, path):
    for name in path.split('.'):
        message = message[int(name)] if name.isdigit() else getattr(message, name)
    return message


def _same(column_value, reference) -> bool:
    if isinstance(reference, np.ndarray) or isinstance(reference, list):
        return list(np.asarray(column_value).tolist()) == list(np.asarray(reference).tolist())
    return column_value == reference


def test_columns_equal_rosbags_on_every_field_of_every_message(cascade_bag):
    columns = {}
    for _, batch in iter_columns([cascade_bag]):
        for path, column in batch.columns.items():
            columns.setdefault((batch.topic, path), []).extend(list(column))
    reference = {}
    for topic, _, message in _rosbags_messages(cascade_bag):
        reference.setdefault(topic, []).append(message)
    assert {t for t, _ in columns} == set(reference)
    for (topic, path), values in columns.items():
        expected = [_value(m, path) for m in reference[topic]]
        assert len(values) == len(expected)
        assert all(_same(v, e) for v, e in zip(values, expected)), (topic, path)


def test_irregular_and_big_endian_messages_decode_like_rosbags(tmp_path):
    """Lengths that vary inside one size group, and big-endian CDR, fall back to rosbags."""
    bag = tmp_path / 'mixed'
    store = get_typestore(Stores.EMPTY)
    with BagWriter(bag) as writer:
        writer.add_topic(TopicMetadata('/a', 'can_msgs/msg/Action'))
        writer.add_topic(TopicMetadata('/r', 'can_msgs/msg/StepReward'))
        definition = writer._topics['/a'].definition.text
        store.register(get_types_from_msg(definition, 'can_msgs/msg/Action'))
        for i in range(60):
            # module 'ab' with 3 values and 'abcdefghij' with 2 have the same byte size.
            name, action = (('ab', [1.0, 2.0, float(i)]) if i % 3 else
                            ('abcdefghij', [float(i), 0.5]))
            msg = Action(episode=1, step=i, module=name, action=action, log_prob=-i / 7)
            writer.write('/a', serialize_message(msg), 1000 + i)
            writer.write('/r', serialize_message(StepReward(
                step=i, terms=['reach'] * (i % 4), rewards=[0.5] * (i % 4),
                fallback_reason='x' * (i % 5))), 1000 + i)
        header = store.types['std_msgs/msg/Header'](
            stamp=store.types['builtin_interfaces/msg/Time'](sec=3, nanosec=7), frame_id='')
        plain = store.types['can_msgs/msg/Action'](
            header=header, episode=1, step=99, stamp_ns=0, state_stamp_ns=0, module='be',
            instance='', depth=0,
            action=np.array([0.25]), compensation=np.array([]), weight=1.0, sampled=False,
            log_prob=0.0)
        big_endian = store.serialize_cdr(plain, 'can_msgs/msg/Action', little_endian=False)
        writer.write('/a', big_endian, 2000)
    got = {}
    for _, batch in iter_columns([bag]):
        for path, column in batch.columns.items():
            got.setdefault((batch.topic, path), []).extend(list(column))
    reference = {}
    for topic, _, message in _rosbags_messages(bag):
        reference.setdefault(topic, []).append(message)
    for (topic, path), values in got.items():
        expected = [_value(m, path) for m in reference[topic]]
        assert all(_same(v, e) for v, e in zip(values, expected)), (topic, path)
    assert got[('/a', 'step')][-1] == 99 and got[('/a', 'module')][-1] == 'be'


def _reference_transitions(bag, instance):
    """Build the transitions per message: each decoded by rosbags, joined with dicts."""
    robots, obstacles, acted, upstream, rewards = {}, {}, {}, {}, {}
    for _, _, m in _rosbags_messages(bag):
        name = type(m).__name__.split('__')[-1]
        key = (m.episode, m.step)
        if name == 'RobotState':
            robots[key] = m
        elif name == 'ObstacleState':
            obstacles[key] = m
        elif name == 'Action':
            (acted if m.depth == 1 else upstream)[key] = m
        elif name == 'StepReward':
            rewards[key] = m
    rows = []
    skipped = 0
    for episode in sorted({e for e, _ in acted}):
        steps = sorted(k for e, k in rewards if e == episode)
        ends = [k for k in steps if rewards[(episode, k)].terminated
                or rewards[(episode, k)].truncated]
        if not ends or steps != list(range(ends[0] + 1)) or (episode, ends[0] + 1) not in robots \
                or (episode, ends[0] + 1) not in obstacles:
            skipped += 1
            continue
        for k in steps:
            rows.append((episode, k))

    def record(cls, msgs):
        fields = {}
        for f in dataclasses.fields(cls):
            values = [getattr(m, f.name) for m in msgs]
            fields[f.name] = values[0] if f.metadata.get('shared') else np.array(values)
        fields = {k: tuple(v) if isinstance(v, (list, np.ndarray)) and dataclasses.fields(
            cls)[[f.name for f in dataclasses.fields(cls)].index(k)].metadata.get('shared')
            else v for k, v in fields.items()}
        return cls(**fields)

    robot_now = record(RobotRecord, [robots[r] for r in rows])
    obstacle_now = record(ObstacleRecord, [obstacles[r] for r in rows])
    obs = observation_from_records('obstacle', robot_now, obstacle_now)
    reward = np.array([rewards[r].rewards[0] + rewards[r].rewards[1] for r in rows])
    output = np.array([acted[r].compensation for r in rows])
    up = np.array([upstream[r].action for r in rows])
    return rows, obs, reward, output, up, skipped


def test_transitions_equal_the_per_message_build(cascade_bag):
    got = load_transitions([cascade_bag], TASK, 'obstacle_0')
    rows, obs, reward, output, up, skipped = _reference_transitions(cascade_bag, 'obstacle_0')
    assert got.num_steps == len(rows) > 500
    np.testing.assert_array_equal(got.episode, [e for e, _ in rows])
    np.testing.assert_array_equal(got.obs['obstacle_0'], obs)
    np.testing.assert_array_equal(got.reward, reward)
    np.testing.assert_array_equal(got.output, output)
    np.testing.assert_array_equal(got.upstream_action, up)
    assert got.module == 'point_mass_obstacle'
    # Episodes still running when the bag ends are counted, not used.
    assert got.skipped_episodes == {'incomplete': skipped} and skipped > 0


def test_streamed_batches_hold_the_same_transitions(cascade_bag, monkeypatch):
    import can_policy.offline.bag_transitions as bt
    whole = load_transitions([cascade_bag], TASK, 'obstacle_0')
    monkeypatch.setattr(bt, 'WINDOW_MESSAGES', 500)  # assemble after every few chunks
    batches = list(iter_transitions([cascade_bag], TASK, 'obstacle_0', batch_steps=200))
    assert len(batches) > 2
    assert all(b.num_steps >= 200 for b in batches[:-1])
    key = np.concatenate([b.episode * 10**6 for b in batches])
    obs = np.concatenate([b.obs['obstacle_0'] for b in batches])
    order = np.lexsort((obs[:, 0], key))
    whole_order = np.lexsort((whole.obs['obstacle_0'][:, 0], whole.episode * 10**6))
    np.testing.assert_array_equal(obs[order], whole.obs['obstacle_0'][whole_order])
    for b in batches:  # whole episodes only: each batch's episodes end in a done flag
        ends = np.flatnonzero(np.diff(b.episode) != 0)
        assert (b.terminated | b.truncated)[np.append(ends, b.num_steps - 1)].all()


def test_a_directory_of_bags_is_every_bag_in_it(cascade_bag, tmp_path):
    loop = tmp_path / 'loop'
    loop.mkdir()
    for name in ('iter_0', 'iter_1'):
        (loop / name).symlink_to(cascade_bag, target_is_directory=True)
    assert bag_paths([loop]) == [str(loop / 'iter_0'), str(loop / 'iter_1')]
    both = load_transitions([loop], TASK, 'obstacle_0')
    one = load_transitions([cascade_bag], TASK, 'obstacle_0')
    assert both.num_steps == 2 * one.num_steps
    (tmp_path / 'empty').mkdir()
    with pytest.raises(TransitionError, match='no bag in this directory'):
        load_transitions([tmp_path / 'empty'], TASK, 'obstacle_0')


def test_split_bag_is_read_by_rosbags_and_the_mcap_reader(tmp_path):
    bag = tmp_path / 'split'
    options = WriterOptions(chunk_size=4096, compression='none', max_bag_size=20_000)
    with BagWriter(bag, options) as writer:
        writer.add_topic(TopicMetadata('/a', 'can_msgs/msg/Action'))
        for i in range(600):
            writer.write('/a', serialize_message(Action(step=i, action=[0.1 * i])), 10**9 + i)
    names = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(names) >= 3 and f'split_{len(names) - 1}.mcap' in names
    info = open_bag(bag).metadata
    assert list(info.relative_file_paths) == [f'split_{i}.mcap' for i in range(len(names))]
    assert sum(f.message_count for f in info.files) == 600 == info.message_count
    with RosbagsReader(bag) as reader:
        assert [c.topic for c in reader.connections][:1] == ['/a']
        assert sum(1 for _ in reader.messages()) == 600
    seen = 0
    for name in names:
        with open(bag / name, 'rb') as stream:
            seen += sum(1 for _ in make_reader(stream).iter_messages())
    assert seen == 600
    assert [m.log_time_ns for m in open_bag(bag).messages()] == [10**9 + i for i in range(600)]


def test_column_decoder_refuses_a_message_shorter_than_its_layout():
    from can_bag import message_definition
    from can_bag.columns import LayoutError
    definition = message_definition('can_msgs/msg/Action')
    decoder = ColumnDecoder('can_msgs/msg/Action', definition.text)
    raw = np.frombuffer(serialize_message(Action(module='abc')), np.uint8)
    with pytest.raises(LayoutError):
        decoder.layout(raw[:20])

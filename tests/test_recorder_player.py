"""The recorder and player executables, in real processes, against topic_pub and topic_echo."""

import json
import pathlib
import signal
import threading
import time
import warnings

from can_bag import (
    BagWriter, open_bag, reindex, TopicMetadata, TruncatedBagWarning, WriterOptions)
from can_msgs.msg import Action
from can_ros.convert import dict_to_message, message_to_dict
import pytest
import rclpy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
import rosproc
from scripted import PrivateGraph, QOS

# Real rosbag2 bags, vendored with their licence (fixtures/rosbag2/README.md).
FIXTURES = pathlib.Path(__file__).resolve().parent / 'fixtures' / 'rosbag2'
VALUES = {'step': 3, 'module': 'base', 'action': [0.1, -0.2]}
ACTION = 'type:=can_msgs/msg/Action'


def _pub(topic: str, count: int, rate: float) -> object:
    return rosproc.start('can_ros', 'topic_pub', '-p', ACTION, '-p', f'count:={count}',
                         '-p', f'rate:={rate}', '-p', 'wait_timeout:=30.0',
                         '-p', f"values:='{json.dumps(VALUES)}'", '-r', f'topic:={topic}')


def _readable(bag: pathlib.Path) -> int:
    """Count the messages of a bag being written (0 while its file is not there)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            return sum(open_bag(bag).message_counts.values())
    except Exception:  # noqa: B902 (the directory may not exist yet)
        return 0


@pytest.mark.ros
@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_records_every_message_and_finishes_on_signal(tmp_path, stop):
    topic = f'/rec_test/{stop.name.lower()}/action'
    # SIGINT: the default topic selection (every can_msgs topic); SIGTERM: an explicit list.
    select = () if stop == signal.SIGINT else ('-p', f'topics:=[{topic}]')
    recorder = rosproc.start('can_bag', 'recorder', '-p', f'output:={tmp_path / "bag"}',
                             '-p', 'discovery_interval:=0.1', *select)
    pub = _pub(topic, count=20, rate=50.0)
    code, _, err = rosproc.finish(pub, timeout=60)
    assert code == 0, err
    recorder.send_signal(stop)
    code, out, err = rosproc.finish(recorder, timeout=30)
    assert code == 0, err
    assert 'wrote 20 messages' in out and 'published 20, lost 0' in out, out + err
    reader = open_bag(tmp_path / 'bag')
    assert not reader.truncated
    assert reader.metadata.message_counts == {topic: 20} == reader.message_counts
    assert reader.metadata.custom_data['recorder.lost'] == '0'
    expected = message_to_dict(dict_to_message(Action, VALUES))
    messages = list(reader.messages())
    for message in messages:
        assert message_to_dict(deserialize_message(message.data, Action)) == expected
        # Receive time after send time, both real clock readings (ns since the epoch).
        assert 0 < message.log_time_ns - message.publish_time_ns < 5 * 10**9
    assert [m.sequence for m in messages] == list(range(1, 21))
    assert reader.topics[topic].offered_qos_profiles[0].reliability == 'reliable'


@pytest.mark.ros
def test_sigkilled_recorder_leaves_its_complete_chunks_readable(tmp_path):
    topic = '/rec_test/kill/action'
    bag = tmp_path / 'bag'
    recorder = rosproc.start('can_bag', 'recorder', '-p', f'output:={bag}',
                             '-p', 'discovery_interval:=0.1', '-p', 'chunk_size:=1024',
                             '-p', 'flush_interval:=0.2', '-p', 'compression:=none')
    pub = _pub(topic, count=150, rate=50.0)  # 3 s of messages
    try:
        assert rosproc.wait_until(lambda: _readable(bag) >= 20, timeout=30)
        assert pub.poll() is None, 'the publisher finished before the kill: not mid-run'
        recorder.send_signal(signal.SIGKILL)
        code, _, _ = rosproc.finish(recorder, timeout=10)
        assert code == -signal.SIGKILL
    finally:
        rosproc.finish(pub, timeout=30)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(TruncatedBagWarning):
        reader = open_bag(bag)
    messages = list(reader.messages())
    assert 20 <= len(messages) < 150
    expected = message_to_dict(dict_to_message(Action, VALUES))
    for message in messages:
        assert message_to_dict(deserialize_message(message.data, Action)) == expected
    assert [m.sequence for m in messages] == list(range(1, len(messages) + 1))
    info = reindex(bag)
    assert info.message_count == len(messages)
    with RosbagsReader(bag) as rosbags_reader:
        assert rosbags_reader.message_count == len(messages)


def _write_actions(bag: pathlib.Path, topic: str, count: int, spacing_s: float) -> None:
    t0 = time.time_ns() - 10**12  # recorded long ago: only the spacing matters
    with BagWriter(bag, WriterOptions(chunk_size=256)) as writer:
        writer.add_topic(TopicMetadata(topic, 'can_msgs/msg/Action'))
        for step in range(count):
            msg = dict_to_message(Action, {**VALUES, 'step': step})
            stamp = t0 + int(step * spacing_s * 1e9)
            writer.write(topic, serialize_message(msg), stamp, stamp)


class _LineClock:
    """Read a process's stdout lines in a thread, noting when each arrived."""

    def __init__(self, proc) -> None:
        self.lines: list[tuple[float, str]] = []
        self.thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self.thread.start()

    def _read(self, proc) -> None:
        for line in proc.stdout:
            self.lines.append((time.monotonic(), line))


def _echo(type_arg: str, topic: str, count: int):
    return rosproc.start('can_ros', 'topic_echo', '-p', type_arg, '-p', f'count:={count}',
                         '-p', 'timeout:=60.0', '-r', f'topic:={topic}')


def _timed_replay(tmp_path, rate: float, count: int, spacing: float, run: int) -> list[float]:
    """Replay a fresh bag of ``count`` actions at ``rate``; the player's publish times, s."""
    bag = tmp_path / f'bag_{run}'
    _write_actions(bag, '/recorded/action', count, spacing)
    target = f'/play_test/rate_{int(rate)}_{run}/action'
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('play_probe', context=graph.context))
        got = []
        # The writer's source timestamp is when the player published: this measures the
        # player's timing, not how fast this loaded test process happens to read.
        node.create_subscription(Action, target,
                                 lambda msg, info: got.append((info['source_timestamp'], msg)),
                                 QOS)
        player = rosproc.start('can_bag', 'player', '-p', f'bag:={bag}',
                               '-p', f'rate:={rate}', '-p', 'wait_subscribers:=1',
                               '-p', 'wait_timeout:=30.0', '-p', 'delay:=0.3',
                               '-p', f"remap:=['/recorded/action:={target}']")
        assert graph.spin_until(lambda: len(got) == count or player.poll() is not None,
                                timeout=60)
        code, _, err = rosproc.finish(player, timeout=60)
        graph.spin_until(lambda: len(got) == count, timeout=5)
    finally:
        graph.close()
    assert code == 0, err
    assert [msg.step for _, msg in got] == list(range(count))
    return [stamp * 1e-9 for stamp, _ in got]


@pytest.mark.ros
@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_player_replays_with_the_original_timing(tmp_path, rate):
    count, spacing = 13, 0.1  # 1.2 s of bag
    period = spacing / rate
    # A player stalled by the machine publishes the messages that fell due meanwhile at once,
    # on the bag's schedule, as rosbag2's player does (a full-suite run here, quiet: 6 gaps
    # under 25 ms, a stall of about 0.3 s). A run with more than 2 such gaps is run again,
    # 3 runs at most.
    for run in range(3):
        times = _timed_replay(tmp_path, rate, count, spacing, run)
        gaps = sorted(b - a for a, b in zip(times, times[1:]))
        if sum(g < 0.5 * period for g in gaps) <= 2:
            break
    assert sum(g < 0.5 * period for g in gaps) <= 2, f'a burst in every run: {gaps}'
    span = times[-1] - times[0]
    expected = (count - 1) * period
    # Never early; late by at most one stall of a loaded machine (CI saw 68 ms), far from the
    # other rate's span (1.2 s against 0.6 s).
    assert 0.9 * expected < span < 1.1 * expected + 0.1, (span, expected)
    # Paced, not sent in one burst: the median gap is the bag's spacing at that rate.
    assert abs(gaps[len(gaps) // 2] - period) < 0.25 * period, gaps


@pytest.mark.ros
def test_player_plays_a_rosbag2_fixture_and_a_truncated_bag(tmp_path):
    # The talker fixture's /topic (std_msgs/String, 10 messages over 4.5 s), ten times as
    # fast, moved by standard ROS remapping.
    echo = _echo('type:=std_msgs/msg/String', '/fixture/topic', 10)
    player = rosproc.start('can_bag', 'player', '-p', f'bag:={FIXTURES / "talker"}',
                           '-p', 'rate:=10.0', '-p', 'topics:=[/topic]',
                           '-p', 'wait_subscribers:=1', '-p', 'wait_timeout:=30.0',
                           '-p', 'delay:=1.0', '-r', '/topic:=/fixture/topic')
    code, _, err = rosproc.finish(player, timeout=60)
    assert code == 0, err
    code, out, _ = rosproc.finish(echo, timeout=30)
    assert code == 0 and len(out.splitlines()) == 10
    assert json.loads(out.splitlines()[0])['data'] == 'Hello, world! 0'
    # A bag cut in the middle plays its complete chunks and says so.
    _write_actions(tmp_path / 'bag', '/cut/action', 40, 0.01)
    mcap = tmp_path / 'bag' / 'bag_0.mcap'
    (tmp_path / 'cut').mkdir()
    # A third: the summary (schemas, chunk indexes) fills the second half of so small a file.
    (tmp_path / 'cut' / 'cut_0.mcap').write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 3])
    with pytest.warns(TruncatedBagWarning):
        complete = len(list(open_bag(tmp_path / 'cut').messages()))
    assert 0 < complete < 40
    echo = _echo(ACTION, '/cut/action', complete)
    # delay: the echo's side of discovery completes a little after the player sees it (the
    # first messages of a 10 ms-spaced bag were lost once on a loaded machine without it).
    player = rosproc.start('can_bag', 'player', '-p', f'bag:={tmp_path / "cut"}',
                           '-p', 'wait_subscribers:=1', '-p', 'wait_timeout:=30.0',
                           '-p', 'delay:=1.0')
    code, _, err = rosproc.finish(player, timeout=60)
    assert code == 0 and 'truncated' in err, err
    code, out, _ = rosproc.finish(echo, timeout=30)
    assert code == 0
    assert [json.loads(line)['step'] for line in out.splitlines()] == list(range(complete))

"""Recorder options users know from ros2 bag record, and a write failure, on real processes."""

import resource
import signal
import warnings

from can_bag import open_bag, reindex
from can_msgs.msg import Action, StepReward
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock
import rosproc
from scripted import call_once, PrivateGraph
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _call(graph, node, name: str) -> str:
    response = call_once(graph, node.create_client(Trigger, name), Trigger.Request(), timeout=30)
    assert response is not None, f'{name}: no answer in 30 s'
    return response.message


def test_recorder_selects_pauses_splits_stamps_sim_time_and_reports(tmp_path):
    bag = tmp_path / 'bag'
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text('/par/keep/action: {reliability: best_effort, depth: 50}\n')
    recorder = rosproc.start(
        'can_bag', 'recorder', '-p', f'output:={bag}', '-p', 'discovery_interval:=0.1',
        '-p', 'all:=true', '-p', 'regex:=^/par/', '-p', 'exclude:=skip',
        '-p', 'start_paused:=true', '-p', 'max_bag_size:=40000', '-p', 'compression:=none',
        '-p', 'chunk_size:=4096', '-p', 'progress_interval:=0.5', '-p', 'use_sim_time:=true',
        '-p', f'qos_profile_overrides_path:={overrides}', log=str(tmp_path / 'recorder.log'))
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('par_pub', context=graph.context))
        keep = node.create_publisher(Action, '/par/keep/action', QOS)
        skip = node.create_publisher(Action, '/par/skip/action', QOS)
        reward = node.create_publisher(StepReward, '/par/reward', QOS)
        other = node.create_publisher(Action, '/elsewhere/action', QOS)
        clock = node.create_publisher(Clock, '/clock', QOS)
        assert graph.spin_until(lambda: keep.get_subscription_count() and
                                reward.get_subscription_count(), 30)
        assert skip.get_subscription_count() == 0 == other.get_subscription_count()

        def publish(first: int, count: int) -> None:
            for step in range(first, first + count):
                clock.publish(Clock(clock=rclpy.time.Time(seconds=1000 + step).to_msg()))
                graph.spin_until(lambda: False, 0.01)
                for pub in (keep, skip, other):
                    pub.publish(Action(step=step, action=[0.5] * 64))
                reward.publish(StepReward(step=step))
        publish(0, 20)  # paused: none of these is written
        graph.spin_until(lambda: False, 0.5)
        assert _call(graph, node, '/recorder/is_paused') == 'paused'
        assert _call(graph, node, '/recorder/resume') == 'recording'
        publish(100, 120)
        graph.spin_until(lambda: False, 1.5)
        assert _call(graph, node, '/recorder/toggle_paused') == 'paused'
        publish(500, 10)
        graph.spin_until(lambda: False, 0.5)
    finally:
        graph.close()
        recorder.send_signal(signal.SIGINT)
        code, _, log = rosproc.finish(recorder, timeout=30)
    assert code == 0, log
    assert 'recording (paused): 0 messages' in log and ' msg/s, ' in log, log
    reader = open_bag(bag)
    counts = reader.message_counts
    assert set(counts) == {'/par/keep/action', '/par/reward'}
    assert 100 <= counts['/par/keep/action'] <= 120 and counts['/par/reward'] <= 120
    steps = {m.log_time_ns for m in reader.messages()}
    # use_sim_time: receive times are on the published clock (1000 s + step), not the wall.
    assert all(1100 * 10**9 <= t <= 1220 * 10**9 for t in steps)
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 2 and files[0] == 'bag_0.mcap'
    assert list(reader.metadata.relative_file_paths) == [f'bag_{i}.mcap'
                                                         for i in range(len(files))]
    assert reader.topics['/par/keep/action'].offered_qos_profiles
    with RosbagsReader(bag) as other_reader:
        assert sum(1 for _ in other_reader.messages()) == sum(counts.values())


def _limit_file_size() -> None:
    # A file-size limit makes write() fail as a full disk does (EFBIG instead of ENOSPC).
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))


def test_recorder_stops_cleanly_when_the_disk_is_full(tmp_path):
    bag = tmp_path / 'bag'
    recorder = rosproc.start('can_bag', 'recorder', '-p', f'output:={bag}',
                             '-p', 'discovery_interval:=0.1', '-p', 'compression:=none',
                             '-p', 'chunk_size:=4096', '-p', 'topics:=[/full/action]',
                             preexec_fn=_limit_file_size)
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('full_pub', context=graph.context))
        pub = node.create_publisher(Action, '/full/action', QOS)
        assert graph.spin_until(lambda: pub.get_subscription_count() > 0, 30)
        for step in range(400):
            pub.publish(Action(step=step, action=[0.25] * 32))
            if recorder.poll() is not None:
                break
            graph.spin_until(lambda: False, 0.005)
    finally:
        graph.close()
    code, out, err = rosproc.finish(recorder, timeout=30)
    assert code == 1, (out, err)
    assert 'Traceback' not in out + err
    lines = [line for line in err.splitlines() if line.startswith('recorder: ')]
    assert len(lines) == 1 and 'disk full or write error' in lines[0], err
    assert 'bag reindex' in lines[0]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        kept = sum(open_bag(bag).message_counts.values())
    assert kept > 0
    assert reindex(bag).message_count == kept

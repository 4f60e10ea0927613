"""Bags recorded before the std_msgs/Header change still play (converted) and still train."""

import pathlib

from can_bag import open_bag
from can_bag.upgrade import decoder_for, to_plain, upgrade_values
from can_bringup.demo import read_episodes
from can_msgs.msg import Action, RobotState
from can_policy.model.shipped import resolve_module
from can_policy.offline.bag_train import train_from_bags
from can_policy.rl.config import TrainConfig
from can_ros.stamps import stamp_ns
import pytest
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

LEGACY = pathlib.Path(__file__).resolve().parent / 'fixtures' / 'pre_header'
DEMO = LEGACY / 'obstacle_demo'
EXPLORE = LEGACY / 'explore_base'


def test_legacy_bags_have_no_header_in_their_definitions():
    for bag in (DEMO, EXPLORE):
        definition = open_bag(bag).definitions['can_msgs/msg/RobotState']
        assert 'int64 stamp_ns' in definition.text
        assert 'MSG: std_msgs/Header' not in definition.text


def test_upgrade_fills_the_header_from_stamp_ns():
    reader = open_bag(DEMO)
    decode = decoder_for(reader.definitions['can_msgs/msg/RobotState'])
    message = next(reader.messages(topics=['/can_demo/obstacle/state/robot']))
    old = to_plain(decode(message.data))
    values, missing = upgrade_values('can_msgs/msg/RobotState', old,
                                     RobotState.get_fields_and_field_types())
    assert missing == set()
    assert values['header']['frame_id'] == 'world'
    stamp = values['header']['stamp']
    assert stamp['sec'] * 10**9 + stamp['nanosec'] == old['stamp_ns']


def test_legacy_demo_bag_is_still_read_as_a_successful_episode():
    episodes = read_episodes(DEMO)
    assert len(episodes) == 1
    episode = next(iter(episodes.values()))
    assert episode['success'] and episode['fallbacks'] == 0


def test_legacy_explore_bag_still_trains(tmp_path):
    result = train_from_bags([EXPLORE], str(resolve_module('point_mass_base')),
                             str(tmp_path / 'trained'),
                             TrainConfig(task='point_mass:reach', instance='reach'))
    assert result.steps == 50 and result.episodes == 2 and not result.skipped_episodes
    assert result.log_prob_error < 1e-3  # the bag's log-probabilities are the module's
    assert (tmp_path / 'trained.safetensors').exists()


@pytest.mark.ros
def test_player_converts_a_legacy_bag_to_the_installed_definitions():
    reader = open_bag(DEMO)
    robot_topic, action_topic = '/can_demo/obstacle/state/robot', '/can_demo/obstacle/action'
    counts = reader.message_counts
    graph = PrivateGraph()
    got = {robot_topic: [], action_topic: []}
    try:
        node = graph.add(rclpy.create_node('legacy_probe', context=graph.context))
        node.create_subscription(RobotState, '/legacy' + robot_topic,
                                 got[robot_topic].append, QOS)
        node.create_subscription(Action, '/legacy' + action_topic, got[action_topic].append,
                                 QOS)
        player = rosproc.start(
            'can_bag', 'player', '-p', f'bag:={DEMO}', '-p', 'rate:=5.0',
            '-p', f'topics:=[{robot_topic}, {action_topic}]', '-p', 'wait_subscribers:=1',
            # delay: the probe's side of discovery completes after the player's (loaded CI).
            '-p', 'wait_timeout:=30.0', '-p', 'delay:=3.0',
            '-p', f"remap:=['{robot_topic}:=/legacy{robot_topic}', "
                  f"'{action_topic}:=/legacy{action_topic}']")
        graph.spin_until(lambda: player.poll() is not None, timeout=60)
        code, _, err = rosproc.finish(player, timeout=30)
        graph.spin_until(lambda: all(len(got[t]) == counts[t] for t in got), timeout=5)
    finally:
        graph.close()
    assert code == 0, err
    assert 'recorded with an older definition' in err, err
    for topic in got:
        assert len(got[topic]) == counts[topic], (topic, len(got[topic]), err)
    decode = decoder_for(reader.definitions['can_msgs/msg/RobotState'])
    recorded = [decode(m.data) for m in reader.messages(topics=[robot_topic])]
    for old, new in zip(recorded, got[robot_topic]):
        assert (new.episode, new.step) == (old.episode, old.step)
        assert list(new.end_effector) == list(old.end_effector)
        assert stamp_ns(new.header.stamp) == old.stamp_ns and new.header.frame_id == 'world'
    assert [a.step for a in got[action_topic]] == list(range(counts[action_topic]))

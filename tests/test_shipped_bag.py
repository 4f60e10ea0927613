"""The bag shipped in bags/: recorded by the demo, readable by us and by rosbags, a success."""

import pathlib

from can_bringup.demo import read_episodes
from rosbags.rosbag2 import Reader

BAG = pathlib.Path(__file__).resolve().parents[1] / 'bags' / 'point_mass_obstacle_demo' / \
    'obstacle'
ZERO_SHOT = BAG.parent / 'zero_shot_two_obstacles'


def test_shipped_bag_holds_one_successful_episode_without_contact():
    episodes = read_episodes(BAG)
    assert list(episodes) == [0] or len(episodes) == 1
    episode = next(iter(episodes.values()))
    assert episode['success'] and episode['fallbacks'] == 0
    assert episode['contact_steps'] == {'obstacle_0': 0}


def test_shipped_zero_shot_bag_passes_two_obstacles_without_contact():
    episodes = read_episodes(ZERO_SHOT)
    assert len(episodes) == 1
    episode = next(iter(episodes.values()))
    assert episode['success'] and episode['fallbacks'] == 0
    assert episode['contact_steps'] == {'obstacle_0': 0, 'obstacle_1': 0}


def test_shipped_bag_opens_with_rosbags():
    with Reader(BAG) as reader:
        topics = {c.topic for c in reader.connections}
        assert '/can_demo/obstacle/state/robot' in topics
        assert reader.message_count > 100

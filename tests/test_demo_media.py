"""The demo's pictures: every episode in one labelled video, a titled PNG with a full legend."""

import json
import pathlib

from can_bag import BagWriter, open_bag
from can_bringup.demo import (gap_line, HOLD_FRAMES, missing_parts, read_episodes,
                              render_episodes)
from can_msgs.msg import StepReward
import imageio.v2 as imageio
from rclpy.serialization import deserialize_message

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'point_mass_obstacle_demo' / 'obstacle'


def test_shipped_episode_renders_labelled_and_exact(tmp_path):
    episodes = read_episodes(BAG)
    # The seed and level the bag was recorded with (./demo.sh writes them in its report).
    phase = json.loads((BAG.parent / 'report.json').read_text())[0]
    assert phase['bag'].endswith('obstacle') and phase['phase'] == 'obstacle'
    media = render_episodes('point_mass:reach+obstacle', 'point_mass_base + point_mass_obstacle',
                            episodes, phase['seed'], phase['random_level'],
                            tmp_path / 'obstacle')
    assert media['rendered_episodes'] == len(episodes) == 1
    assert media['replay_max_deviation_m'] == 0.0  # lockstep: the replay is the recorded run
    frames = imageio.get_reader(media['video']).count_frames()
    assert frames == sum(ep['steps'] + 1 + HOLD_FRAMES for ep in episodes.values())
    assert pathlib.Path(media['plot']).stat().st_size > 10_000


def _bag_without_rewards(source: pathlib.Path, target: pathlib.Path, steps: range) -> None:
    """Copy ``source`` without the StepReward messages of ``steps``, as a lossy recorder would."""
    with open_bag(source) as reader:
        writer = BagWriter(target)
        for name, topic in reader.topics.items():
            writer.add_topic(topic, reader.definitions.get(name))
        for message in reader.messages():
            if message.type_name == 'can_msgs/msg/StepReward' and \
                    deserialize_message(message.data, StepReward).step in steps:
                continue
            writer.write(message.topic, message.data, message.log_time_ns,
                         message.publish_time_ns, message.sequence)
        writer.close({'recorder.lost': str(len(steps)), 'recorder.published': '999'})


def test_a_bag_with_lost_steps_is_reported_in_one_line_not_replayed(tmp_path):
    assert missing_parts(read_episodes(BAG)) == {}
    _bag_without_rewards(BAG, tmp_path / 'gapped', range(40, 46))
    gaps = missing_parts(read_episodes(tmp_path / 'gapped'))
    assert gaps == {0: 'steps 40-45'}
    assert gap_line('obstacle', tmp_path / 'gapped', gaps) == (
        f'demo: obstacle: the bag {tmp_path / "gapped"} misses steps 40-45 of episode 0 (the '
        'recorder lost 6 of 999 messages): not replayed')
    last = read_episodes(BAG)[0]['steps'] - 1
    _bag_without_rewards(BAG, tmp_path / 'no_end', range(last, last + 1))
    assert missing_parts(read_episodes(tmp_path / 'no_end')) == {0: 'its end'}

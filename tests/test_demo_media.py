"""The demo's pictures: every episode in one labelled video, a titled PNG with a full legend."""

import json
import pathlib

from can_bringup.demo import HOLD_FRAMES, read_episodes, render_episodes
import imageio.v2 as imageio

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

"""The single-env convenience and the renderers."""

import os

import can_sim
from can_sim import render
import numpy as np
import pytest


def test_single_env_matches_the_batched_env():
    single = can_sim.SingleEnv('point_mass:reach+obstacle+speed_limit')
    batched = can_sim.make_env('point_mass:reach+obstacle+speed_limit', 1)
    obs = single.reset(seed=11, random_level=0.7)
    batched.reset(seed=11, random_level=0.7)
    assert set(obs) == set(single.instances)
    assert obs['reach'].shape == (len(batched.state_fields('reach')),)
    for k in range(20):
        a = np.array([0.5, -0.5 + 0.05 * k])
        s = single.step(a)
        b = batched.step(a[None])
        assert s.reward == b.reward[0]
        assert list(s.terms) == list(single.term_names)
        assert sum(s.terms.values()) == pytest.approx(s.reward)
        assert isinstance(s.terminated, bool) and isinstance(s.truncated, bool)
        np.testing.assert_array_equal(single.observe('obstacle_0'),
                                      batched.observe('obstacle_0')[0])
    assert single.step_count == 20 and single.episode == 0
    with pytest.raises(ValueError, match='shape'):
        single.step(np.zeros((1, 2)))


def test_matplotlib_frames_trajectory_plot_and_gif(tmp_path):
    env = can_sim.make_env('articulated:reach+obstacle+door', 1)
    renderer = render.FrameRenderer(env, 160, 120, backend='matplotlib')
    assert renderer.backend == 'matplotlib'
    trajectory, frames = render.run_episode(env, seed=0, random_level=0.0, renderer=renderer,
                                            frame_every=10)
    assert frames and frames[0].shape == (120, 160, 3) and frames[0].dtype == np.uint8
    assert frames[0].std() > 0
    assert trajectory['end_effector'].shape == (len(trajectory['reward']) + 1, 2)
    gif = render.save_video(frames, str(tmp_path / 'episode.gif'), fps=10)
    png = render.save_trajectory_plot(env, trajectory, str(tmp_path / 'episode.png'))
    assert os.path.getsize(gif) > 0
    with open(png, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_mujoco_frames_when_gl_is_available(tmp_path):
    env = can_sim.make_env('point_mass:reach+obstacle+door', 1)
    renderer = render.FrameRenderer(env, 96, 96, backend='auto')
    if renderer.backend != 'mujoco':
        pytest.skip('no OpenGL backend for MuJoCo here (MUJOCO_GL)')
    _, frames = render.run_episode(env, seed=0, random_level=0.0, renderer=renderer,
                                   frame_every=5)
    renderer.close()
    assert frames[0].shape == (96, 96, 3) and frames[0].std() > 0
    mp4 = render.save_video(frames, str(tmp_path / 'episode.mp4'), fps=10)
    assert os.path.getsize(mp4) > 0

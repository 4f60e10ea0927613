"""The Gymnasium views: registered ids, check_env without a warning, the MDP they expose."""

import warnings

from can_sim.env import make_env
from can_sim.gym_env import CanEnv, CanReachEnv, GYM_IDS
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest


def _warnings_of(check) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check()
    return [str(w.message) for w in caught]


@pytest.mark.parametrize('env_id', sorted(GYM_IDS))
def test_every_registered_task_passes_check_env_without_a_warning(env_id):
    env = gym.make(env_id)
    try:
        assert env.unwrapped.task == GYM_IDS[env_id]
        assert _warnings_of(lambda: check_env(env.unwrapped)) == []
    finally:
        env.close()


def test_the_ids_cover_both_robots_and_every_attribute_kind():
    tasks = set(GYM_IDS.values())
    for robot in ('point_mass', 'articulated'):
        assert f'{robot}:reach' in tasks
        for kind in ('obstacle', 'door', 'speed_limit', 'force'):
            assert f'{robot}:reach+{kind}' in tasks


def test_reach_env_on_the_point_mass_passes_check_env_without_a_warning():
    # Not registered, so it has no spec to remake it with other render modes (it has none).
    env = CanReachEnv('point_mass:reach')
    assert _warnings_of(lambda: check_env(env, skip_render_check=True)) == []


@pytest.mark.parametrize('task', ['point_mass:reach+obstacle', 'articulated:reach+door'])
def test_the_whole_task_env_is_the_simulator_with_normalised_actions(task):
    env = CanEnv(task)
    reference = make_env(task, 1)
    obs, _ = env.reset(seed=3)
    reference.reset(seed=3, random_level=1.0)
    low, high = np.asarray(reference.action_low), np.asarray(reference.action_high)
    np.testing.assert_array_equal(env.actuator_action(-np.ones_like(low)), low)
    np.testing.assert_array_equal(env.actuator_action(np.ones_like(low)), high)
    rng = np.random.default_rng(0)
    for _ in range(20):
        expected = np.concatenate([reference.observe(i)[0] for i in reference.instances])
        np.testing.assert_array_equal(obs, expected)
        assert obs in env.observation_space
        action = rng.uniform(-1.0, 1.0, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        result = reference.step(env.actuator_action(action)[None, :])
        assert reward == float(result.reward[0]) == pytest.approx(sum(info['terms'].values()))
        assert list(info['terms']) == list(reference.term_names)
        assert (terminated, truncated) == (bool(result.terminated[0]),
                                           bool(result.truncated[0]))
        if terminated or truncated:
            break


def test_the_views_step_the_float_fast_path():
    # Their speed (issue 17: >= 0.3x the raw physics, can_sim/benchmarks/bench_gym.py) depends
    # on it: a batched env of one runs at 0.05x to 0.2x.
    from can_sim.fast import FastEnv
    assert type(CanEnv('articulated:reach+obstacle').sim) is FastEnv
    assert type(CanReachEnv('point_mass:reach').sim) is FastEnv

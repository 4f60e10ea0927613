"""can_sim.fast.FastEnv steps the batched env's MDP: same episodes, observations and terms."""

import can_sim
from can_sim.fast import FastEnv
import numpy as np
import pytest

TASKS = ['{}:reach', '{}:reach+obstacle', '{}:reach+door', '{}:reach+speed_limit',
         '{}:reach+force', '{}:reach+obstacle+obstacle+door+speed_limit+force']


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
@pytest.mark.parametrize('pattern', TASKS)
def test_fast_env_steps_what_the_batched_env_steps(robot, pattern):
    task = pattern.format(robot)
    fast, ref = FastEnv(task), can_sim.make_env(task, 1)
    fast.reset(seed=5, random_level=1.0)
    ref.reset(seed=5, random_level=1.0)
    rng = np.random.default_rng(0)
    negative = np.zeros(len(ref.term_names), np.int64)
    episodes = 1
    hold = rng.uniform(ref.action_low * 1.3, ref.action_high * 1.3)
    for k in range(1500):
        if k % 15 == 0:  # held actions reach walls and obstacles more often than white noise
            hold = rng.uniform(ref.action_low * 1.3, ref.action_high * 1.3)
        terms, terminated, truncated, success = fast.step(hold)
        result = ref.step(hold[None])
        np.testing.assert_allclose(terms, result.terms[0], rtol=0.0, atol=1e-9)
        assert (terminated, truncated, success) == (
            bool(result.terminated[0]), bool(result.truncated[0]), bool(result.success[0]))
        np.testing.assert_array_equal(fast.applied_action, result.applied_action[0])
        for instance in ref.instances:
            np.testing.assert_allclose(fast.observe(instance), ref.observe(instance)[0],
                                       rtol=0.0, atol=1e-9, err_msg=f'{instance} step {k}')
        negative += result.terms[0] < 0.0
        if terminated or truncated:
            fast.reset(random_level=1.0)
            ref.reset_envs(np.ones(1, bool), 1.0)
            episodes += 1
    assert episodes >= 3
    # The comparison covered the attributes' penalties, not only their quiet steps.
    for name, count in zip(ref.term_names, negative):
        if not name.startswith(('reach', 'force')):
            assert count > 0, f'{task}: no step with a negative {name} term'


def test_fast_env_refuses_what_the_batched_env_refuses():
    env = FastEnv('point_mass:reach+obstacle')
    with pytest.raises(RuntimeError, match='reset'):
        env.step([0.0, 0.0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match='expected 2'):
        env.step([0.0])
    with pytest.raises(ValueError, match='non-finite'):
        env.step([float('nan'), 0.0])
    assert env.state_fields('obstacle_0') == can_sim.state_fields('obstacle', 'point_mass')
    assert len(env.observe('obstacle_0')) == len(env.state_fields('obstacle_0'))

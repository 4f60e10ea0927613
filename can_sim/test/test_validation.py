"""Bad inputs raise ValueError naming the problem, and nothing is integrated."""

import can_sim
import numpy as np
import pytest


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_env_and_integrates_nothing(bad):
    env = can_sim.make_env('point_mass:reach+obstacle', 3)
    env.reset(seed=0)
    before = env.observe_all()
    action = np.zeros((3, 2))
    action[1, 0] = bad
    with pytest.raises(ValueError, match=r'env index \[1\]'):
        env.step(action)
    after = env.observe_all()
    for instance in before:
        np.testing.assert_array_equal(before[instance], after[instance])
    assert (env.step_count == 0).all()


@pytest.mark.parametrize('shape', [(3, 3), (2, 2), (2,), (3, 2, 1)])
def test_wrong_action_shape_raises(shape):
    env = can_sim.make_env('point_mass:reach', 3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r'shape .* expected \(3, 2\)'):
        env.step(np.zeros(shape))


def test_actions_are_clipped_to_the_actuator_limits():
    env = can_sim.make_env('articulated:reach', 1)
    env.reset(seed=0)
    r = env.step(np.array([[5.0, -5.0, 0.1, 1.0, -9.0]]))
    np.testing.assert_array_equal(r.applied_action, [[1.0, -0.6, 0.1, 0.15, -1.5]])


@pytest.mark.parametrize('level', [-0.1, 1.5, np.nan])
def test_random_level_outside_0_1_raises(level):
    env = can_sim.make_env('point_mass:reach', 2)
    with pytest.raises(ValueError, match='random_level'):
        env.reset(seed=0, random_level=level)


def test_mask_and_call_order_are_checked():
    env = can_sim.make_env('point_mass:reach', 2)
    with pytest.raises(RuntimeError, match='reset'):
        env.step(np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match='reset'):
        env.reset_envs(np.array([True, False]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match='mask'):
        env.reset_envs(np.array([1, 0]))
    with pytest.raises(ValueError, match='mask'):
        env.reset_envs(np.array([True]))


def test_bad_config_and_task_raise():
    with pytest.raises(ValueError, match='qpos_nominal'):
        can_sim.make_env('articulated:reach', 1, can_sim.POINT_MASS_CONFIG)
    with pytest.raises(ValueError, match='num_envs'):
        can_sim.make_env('point_mass:reach', 0)
    with pytest.raises(ValueError, match='kind'):
        can_sim.make_env('point_mass:reach+lava', 1)
    with pytest.raises(KeyError):
        can_sim.make_env('point_mass:reach', 1).state_fields('obstacle_0')

"""The random level: 0 is the fixed nominal episode, spread grows with the level."""

import can_sim
import numpy as np
import pytest

TASK = '{}:reach+obstacle+door+speed_limit+force'


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_level_0_is_the_fixed_nominal_start_for_any_seed(robot):
    cfg = can_sim.default_config(robot)
    first = None
    for seed in range(4):
        env = can_sim.make_env(TASK.format(robot), 3)
        env.reset(seed=seed, random_level=0.0)
        rec = env.robot_record()
        qpos = np.concatenate([rec.joint_positions, rec.base_position[:, None]], axis=1)
        nj = len(cfg.qpos_nominal)
        np.testing.assert_array_equal(qpos[:, :nj], np.tile(cfg.qpos_nominal, (3, 1)))
        np.testing.assert_array_equal(rec.joint_velocities, 0.0)
        np.testing.assert_array_equal(rec.target, np.tile(cfg.target_nominal, (3, 1)))
        obs = env.observe_all()
        if first is None:
            first = obs
        for instance in obs:
            np.testing.assert_array_equal(obs[instance], first[instance])
            np.testing.assert_array_equal(obs[instance], obs[instance][:1].repeat(3, 0))
        d = np.hypot(*(rec.end_effector - rec.target).T)
        assert (d >= cfg.min_start_distance).all()
        assert (d < 0.4 + 1e-9).all(), 'the nominal start is near the target'


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_spread_grows_with_the_level_and_level_1_fills_the_box(robot):
    cfg = can_sim.default_config(robot)
    env = can_sim.make_env(TASK.format(robot), 256)
    spread = []
    for level in (0.0, 0.25, 0.5, 1.0):
        env.reset(seed=1, random_level=level)
        rec = env.robot_record()
        qpos = np.concatenate([rec.joint_positions, rec.base_position[:, None]], axis=1)
        qpos = qpos[:, :len(cfg.qpos_nominal)]
        spread.append(np.abs(qpos - cfg.qpos_nominal).mean()
                      + np.abs(rec.target - cfg.target_nominal).mean())
        d = np.hypot(*(rec.end_effector - rec.target).T)
        assert (d >= cfg.min_start_distance - 1e-12).all()
    assert spread[0] == 0.0
    assert spread[1] < spread[2] < spread[3]
    low, high = np.asarray(cfg.qpos_low), np.asarray(cfg.qpos_high)
    assert (qpos >= low).all() and (qpos <= high).all()
    span = high - low
    assert (qpos.min(0) < low + 0.1 * span).all() and (qpos.max(0) > high - 0.1 * span).all()


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_attributes_start_clear_of_the_robot(robot):
    env = can_sim.make_env(f'{robot}:reach+door+door', 256)
    env.reset(seed=3, random_level=1.0)
    for instance in ('door_0', 'door_1'):
        rec = env.attribute_record(instance)
        assert not rec.in_contact.any()
        assert (rec.opening_low < rec.opening_high).all()


def test_obstacles_are_put_across_the_path():
    env = can_sim.make_env('point_mass:reach+obstacle+obstacle', 128)
    env.reset(seed=0, random_level=1.0)
    rec = env.robot_record()
    for instance in ('obstacle_0', 'obstacle_1'):
        att = next(a for a in env.attributes if a.instance == instance)
        path = rec.target - rec.end_effector
        s = ((att.c0 - rec.end_effector) * path).sum(1) / (path * path).sum(1)
        assert (s >= 0.25 - 1e-9).all() and (s <= 0.75 + 1e-9).all()
        np.testing.assert_allclose((att.normal * path).sum(1), 0.0, atol=1e-12)


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_same_episode_gives_every_env_one_episode_and_steps_them_alike(robot):
    env = can_sim.make_env(TASK.format(robot), 4)
    env.reset(seed=11, random_level=1.0, same_episode=True)
    obs = env.observe_all()
    for instance in obs:
        np.testing.assert_array_equal(obs[instance], obs[instance][:1].repeat(4, 0))
    # One episode, not four: equal actions keep the copies equal; another seed, another one.
    action = np.tile((env.action_low + env.action_high) / 2 + 0.3 * env.action_high, (4, 1))
    for _ in range(5):
        result = env.step(action)
    np.testing.assert_array_equal(result.reward, result.reward[:1].repeat(4))
    other = can_sim.make_env(TASK.format(robot), 4)
    other.reset(seed=12, random_level=1.0, same_episode=True)
    assert not np.array_equal(other.robot_record().target, env.robot_record().target)
    with pytest.raises(ValueError, match='same_episode needs a seed'):
        env.reset(same_episode=True)

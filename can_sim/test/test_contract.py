"""Environment contract for every robot x attribute (shapes, dtypes, determinism, sums)."""

import dataclasses
import os
import re

import can_sim
from can_sim import records
import numpy as np
import pytest

N = 4
STEPS = 30
TASKS = (
    'point_mass:reach', 'point_mass:reach+obstacle', 'point_mass:reach+door',
    'point_mass:reach+speed_limit', 'point_mass:reach+force',
    'point_mass:reach+obstacle+obstacle+door+speed_limit+force',
    'articulated:reach', 'articulated:reach+obstacle', 'articulated:reach+door',
    'articulated:reach+speed_limit', 'articulated:reach+force',
    'articulated:reach+obstacle+obstacle+door+speed_limit+force',
)
"""Every robot x attribute kind, plus one task with all of them."""


def random_actions(env, steps, seed=0):
    """Draw (steps, N, action_dim) uniform actions slightly beyond the actuator limits."""
    rng = np.random.default_rng(seed)
    return rng.uniform(1.2 * env.action_low, 1.2 * env.action_high,
                       (steps, env.num_envs, env.action_dim))


def run(task, seed, steps=STEPS, level=1.0):
    env = can_sim.make_env(task, N)
    env.reset(seed=seed, random_level=level)
    actions = random_actions(env, steps, seed=seed)
    obs, out = [env.observe_all()], []
    for a in actions:
        out.append(env.step(a))
        obs.append(env.observe_all())
        done = out[-1].terminated | out[-1].truncated
        if done.any():
            env.reset_envs(done, level)
    return env, obs, out


@pytest.mark.parametrize('task', TASKS)
def test_shapes_dtypes_finiteness_and_sums(task):
    env, obs, out = run(task, seed=0)
    assert env.term_names == env.instances == env.spec.instances
    assert env.action_dim == (2 if env.spec.robot == 'point_mass' else 5)
    for snapshot in obs:
        assert set(snapshot) == set(env.instances)
        for instance, s in snapshot.items():
            assert s.dtype == np.float64
            assert s.shape == (N, len(env.state_fields(instance)))
            assert np.isfinite(s).all()
    for r in out:
        assert r.reward.shape == (N,) and r.reward.dtype == np.float64
        assert r.terms.shape == (N, len(env.term_names))
        for flag in (r.terminated, r.truncated, r.success):
            assert flag.shape == (N,) and flag.dtype == bool
        assert not (r.terminated & r.truncated).any()
        assert r.applied_action.shape == (N, env.action_dim)
        assert (r.applied_action >= env.action_low).all()
        assert (r.applied_action <= env.action_high).all()
        np.testing.assert_array_equal(r.reward, r.terms.sum(axis=1))
        assert np.isfinite(r.terms).all()


@pytest.mark.parametrize('task', TASKS)
def test_same_seed_is_bit_identical_and_seeds_differ(task):
    _, obs_a, out_a = run(task, seed=7)
    _, obs_b, out_b = run(task, seed=7)
    for x, y in zip(obs_a, obs_b):
        for instance in x:
            np.testing.assert_array_equal(x[instance], y[instance])
    for x, y in zip(out_a, out_b):
        for field in x._fields:
            np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
    _, obs_c, _ = run(task, seed=8, steps=1)
    assert not np.array_equal(obs_a[0]['reach'], obs_c[0]['reach'])


@pytest.mark.parametrize('task', TASKS)
def test_resets_differ_and_count_episodes(task):
    env = can_sim.make_env(task, N)
    env.reset(seed=3)
    first = env.observe_all()
    assert (env.episode == 0).all() and (env.step_count == 0).all()
    env.reset()
    second = env.observe_all()
    assert (env.episode == 1).all()
    for instance in env.instances:
        assert not np.array_equal(first[instance], second[instance]), instance
    mask = np.array([True, False, True, False])
    env.step(np.zeros((N, env.action_dim)))
    before = env.observe('reach')
    env.reset_envs(mask, random_level=0.5)
    after = env.observe('reach')
    np.testing.assert_array_equal(after[~mask], before[~mask])
    assert not np.array_equal(after[mask], before[mask])
    np.testing.assert_array_equal(env.episode, [2, 1, 2, 1])
    np.testing.assert_array_equal(env.step_count, [0, 1, 0, 1])
    np.testing.assert_array_equal(env.random_level, [0.5, 1.0, 0.5, 1.0])


@pytest.mark.parametrize('task', TASKS)
def test_observation_rebuilds_bit_identically_from_single_records(task):
    env, _, _ = run(task, seed=1, steps=10)
    robot = env.robot_record()
    for instance in env.instances:
        kind = env.spec.kind_of(instance)
        batched = env.observe(instance)
        attr = env.attribute_record(instance)
        for i in range(N):
            robot_i = records.RobotRecord.from_single(**robot.to_single(i), stamp_ns=0)
            attr_i = None if attr is None else type(attr).from_single(**attr.to_single(i))
            single = can_sim.observation_from_records(kind, robot_i, attr_i)
            np.testing.assert_array_equal(single[0], batched[i])


MSG_DIR = os.path.join(os.path.dirname(__file__), '..', '..', 'can_msgs', 'msg')
MSG_OF = {
    records.RobotRecord: 'RobotState', records.ObstacleRecord: 'ObstacleState',
    records.DoorRecord: 'DoorState', records.SpeedLimitRecord: 'SpeedLimitState',
    records.ForceDisturbanceRecord: 'ForceDisturbanceState',
}


@pytest.mark.skipif(not os.path.isdir(MSG_DIR), reason='can_msgs sources not beside can_sim')
@pytest.mark.parametrize('record_type', list(MSG_OF))
def test_record_fields_are_the_message_fields(record_type):
    with open(os.path.join(MSG_DIR, MSG_OF[record_type] + '.msg')) as f:
        fields = set()
        for line in f:
            m = re.match(r'^\s*[\w/\[\]0-9]+\s+([a-z_0-9]+)\s*(#.*)?$', line)
            if m:
                fields.add(m.group(1))
    mine = {f.name for f in dataclasses.fields(record_type)}
    # header, stamp_ns and final are the node's: the step's stamp, the wall-clock stamp, and
    # the end-of-episode state.
    assert mine == fields - {'header', 'stamp_ns', 'final'}

"""CAN modules and cascades: composition, sampling, and numpy/torch agreement."""

from can_policy.modules import (
    AttributeModule, BaseModule, Cascade, RunningNormalizer, weight_schedule)
import numpy as np
import pytest
import torch

BASE_FIELDS = ('x', 'y', 'vx', 'vy', 'tx', 'ty')
OBST_FIELDS = ('x', 'y', 'vx', 'vy', 'ox', 'oy', 'r')


def _cascade(shared=True):
    torch.manual_seed(0)
    base = BaseModule('point_mass', BASE_FIELDS, 2)
    obstacle = AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2)
    # Non-trivial weights and statistics, so the test exercises every term.
    with torch.no_grad():
        for module in (base, obstacle):
            for p in module.parameters():
                p.add_(0.3 * torch.randn_like(p))
            module.normalizer.update(np.random.default_rng(1).normal(
                size=(50, module.spec.input_dim)) * 2.0 + 0.5)
    obstacle.set_weight(0.4)
    other = obstacle if shared else AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2)
    return Cascade([(base, 'reach'), (obstacle, 'obstacle_0'), (other, 'obstacle_1')])


def _obs(n, seed=0):
    rng = np.random.default_rng(seed)
    return {'reach': rng.normal(size=(n, 6)), 'obstacle_0': rng.normal(size=(n, 7)),
            'obstacle_1': rng.normal(size=(n, 7))}


def test_weight_schedule_linear_ramp():
    assert weight_schedule(0, 0.1, 1.0, 10) == pytest.approx(0.1)
    assert weight_schedule(5, 0.1, 1.0, 10) == pytest.approx(0.55)
    assert weight_schedule(10, 0.1, 1.0, 10) == 1.0
    assert weight_schedule(99, 0.1, 1.0, 10) == 1.0
    assert weight_schedule(0, 0.1, 1.0, 0) == 1.0


def test_normalizer_matches_numpy_moments():
    data = np.random.default_rng(0).normal(size=(300, 3)) * [1.0, 2.0, 3.0] + [1.0, -1.0, 0.0]
    norm = RunningNormalizer(3)
    for chunk in np.split(data, [50, 170]):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), data.var(0), rtol=1e-10)
    assert float(norm.count) == 300


def test_cascade_composes_actions_and_shares_module():
    cascade = _cascade()
    assert len(list(cascade.distinct)) == 2
    out = cascade.act(_obs(5), deterministic=True)
    base, obs0, obs1 = out.stages
    assert base.compensation.shape == (5, 0) and base.weight == 1.0
    assert (obs0.depth, obs1.depth) == (1, 2)
    np.testing.assert_allclose(obs0.action, base.action + 0.4 * obs0.compensation, rtol=1e-15)
    np.testing.assert_allclose(obs1.action, obs0.action + 0.4 * obs1.compensation, rtol=1e-15)
    np.testing.assert_array_equal(out.action, obs1.action)
    assert all(not s.sampled and np.all(s.log_prob == 0.0) for s in out.stages)


def test_sampled_log_prob_is_gaussian_density():
    cascade = _cascade()
    obs = _obs(4)
    mean = cascade.act(obs, deterministic=True)
    out = cascade.act(obs, deterministic=False, generator=torch.Generator().manual_seed(3))
    base = cascade.stages[0][0]
    std = base.spec.action_scale * base.log_std.detach().double().exp()
    ref = torch.distributions.Normal(torch.from_numpy(mean.stages[0].action), std)
    expected = ref.log_prob(torch.from_numpy(out.stages[0].action)).sum(-1).numpy()
    np.testing.assert_allclose(out.stages[0].log_prob, expected, rtol=1e-12)
    assert out.stages[0].sampled


def test_numpy_single_step_matches_batched_torch_cascade():
    cascade = _cascade(shared=False)
    twin = cascade.to_numpy()
    obs = _obs(16, seed=5)
    batched = cascade.act(obs, deterministic=True)
    for i in range(16):
        single = twin.act({k: v[i] for k, v in obs.items()}, deterministic=True)
        for s_np, s_torch in zip(single.stages, batched.stages):
            # float64 throughout; the documented tolerance is 1e-12.
            np.testing.assert_allclose(s_np.action, s_torch.action[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(s_np.compensation, s_torch.compensation[i], rtol=0,
                                       atol=1e-12)
            assert s_np.weight == s_torch.weight
    batched_np = twin.act(obs)
    np.testing.assert_allclose(batched_np.action, batched.action, rtol=0, atol=1e-12)


def test_numpy_sampling_log_prob():
    twin = _cascade().to_numpy()
    obs = {k: v[0] for k, v in _obs(1).items()}
    out = twin.act(obs, deterministic=False, rng=np.random.default_rng(0))
    module = twin.stages[1][0]
    # The mean of stage 1 given the upstream action that stage 0 sampled.
    _, mean, _, _ = module.act(obs['obstacle_0'], out.stages[0].action, deterministic=True)
    std = module.spec.action_scale * np.exp(module.log_std)
    z = (out.stages[1].compensation - mean) / std
    expected = np.sum(-0.5 * z * z - np.log(std) - 0.5 * np.log(2 * np.pi))
    assert out.stages[1].log_prob == pytest.approx(expected, rel=1e-12)


def test_cascade_rejects_bad_order_and_wrong_kind():
    base = BaseModule('point_mass', BASE_FIELDS, 2)
    obstacle = AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2)
    with pytest.raises(ValueError, match='base module must come first'):
        Cascade([(obstacle, 'obstacle_0'), (base, 'reach')])
    with pytest.raises(ValueError, match='cannot serve'):
        Cascade([(base, 'reach'), (obstacle, 'door_0')])
    other_robot = AttributeModule('articulated', 'obstacle', OBST_FIELDS, 5)
    with pytest.raises(ValueError, match='robot'):
        Cascade([(base, 'reach'), (other_robot, 'obstacle_0')])

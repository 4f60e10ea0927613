"""CAN modules and cascades: composition, sampling, and numpy/torch agreement."""

from can_policy.model.modules import (
    AttributeModule, BaseModule, Cascade, MonolithicPolicy, RunningNormalizer, weight_schedule)
from can_policy.model.spec import ModuleSpec
from can_policy.rl.numpy_update import NumpyPolicy, upstream_mean_action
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


def _clipping_cascade(limits=True):
    torch.manual_seed(2)
    base = BaseModule('point_mass', BASE_FIELDS, 2, action_scale=4.0)
    bounds = {'action_low': (-1.0, -0.5), 'action_high': (1.0, 0.5)} if limits else {}
    obstacle = AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2, **bounds)
    with torch.no_grad():
        for module in (base, obstacle):
            for p in module.parameters():
                p.add_(0.5 * torch.randn_like(p))
    obstacle.set_weight(0.7)
    return Cascade([(base, 'reach'), (obstacle, 'obstacle_0')])


def test_attribute_module_reads_and_adds_to_the_clipped_upstream_action():
    cascade = _clipping_cascade()
    obs = _obs(64, seed=3)
    out = cascade.act(obs)
    base, comp = out.stages
    low, high = np.array([-1.0, -0.5]), np.array([1.0, 0.5])
    assert (np.abs(base.action) > high).any(), 'the test needs a base beyond the limits'
    clipped = np.clip(base.action, low, high)
    np.testing.assert_allclose(comp.action, clipped + 0.7 * comp.compensation, atol=1e-12)
    # The compensation is computed from the clipped a_0: a module without limits fed the
    # clipped a_0 gives the same a^c.
    module = cascade.stages[1][0]
    x = torch.from_numpy(np.concatenate([obs['obstacle_0'], clipped], axis=1))
    h = module.normalizer(x)
    linears = [m for m in module.net if isinstance(m, torch.nn.Linear)]
    for k, layer in enumerate(linears):
        h = h @ layer.weight.double().T + layer.bias.double()
        h = torch.tanh(h) if k < len(linears) - 1 else h
    np.testing.assert_allclose(comp.compensation, h.detach().numpy(), atol=1e-12)
    # The numpy twin (the ROS path), the float32 training path and the rollout's numpy
    # upstream all clip the same way.
    np.testing.assert_allclose(cascade.to_numpy().act(obs).action, out.action, atol=1e-12)
    obs32 = {k: torch.from_numpy(v).float() for k, v in obs.items()}
    np.testing.assert_allclose(cascade.mean_action(obs32).numpy(), out.action, atol=1e-5)
    policies = [(NumpyPolicy(m), inst) for m, inst in cascade.stages]
    np.testing.assert_allclose(upstream_mean_action(policies, obs), out.action, atol=1e-5)
    unclipped = _clipping_cascade(limits=False).act(obs)
    assert np.abs(unclipped.action - out.action).max() > 0.1


def test_spec_limits_round_trip_and_old_specs_do_not_clip():
    spec = _clipping_cascade().stages[1][0].spec
    assert spec.clips_upstream
    assert ModuleSpec.from_json(spec.to_json()) == spec
    old = {k: v for k, v in spec.to_json().items() if k not in ('action_low', 'action_high')}
    assert not ModuleSpec.from_json(old).clips_upstream
    with pytest.raises(ValueError, match='action_low and action_high need 2'):
        ModuleSpec(**{**spec.to_json(), 'state_fields': spec.state_fields,
                      'hidden_sizes': spec.hidden_sizes, 'action_low': (-1.0,),
                      'action_high': (1.0,)})


def test_monolithic_policy_reads_every_instance_and_runs_alone():
    fields = [f'reach/{f}' for f in BASE_FIELDS] + [f'obstacle_0/{f}' for f in OBST_FIELDS]
    torch.manual_seed(0)
    policy = MonolithicPolicy('point_mass', fields, 2)
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(0.3 * torch.randn_like(p))
    assert policy.spec.source_instances == ('reach', 'obstacle_0')
    cascade = Cascade([(policy, 'task')])
    assert cascade.observed_instances == ('reach', 'obstacle_0')
    obs = _obs(8)
    out = cascade.act(obs)
    whole = torch.from_numpy(np.concatenate([obs['reach'], obs['obstacle_0']], axis=1))
    expected, _, _, _ = policy.act64(whole, None, True)
    np.testing.assert_allclose(out.action, expected.numpy(), atol=1e-12)
    np.testing.assert_allclose(cascade.to_numpy().act(obs).action, out.action, atol=1e-12)
    obstacle = AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2)
    with pytest.raises(ValueError, match='runs alone'):
        Cascade([(policy, 'task'), (obstacle, 'obstacle_0')])
    with pytest.raises(ValueError, match='serves instance'):
        Cascade([(policy, 'reach')])
    with pytest.raises(ValueError, match='INSTANCE/FIELD'):
        MonolithicPolicy('point_mass', BASE_FIELDS, 2)

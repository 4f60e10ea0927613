"""The numpy PPO update against torch autograd: gradients, clipping, Adam, whole updates."""

import dataclasses

from can_policy.model.modules import AttributeModule, BaseModule, Cascade, ValueNetwork
from can_policy.rl.config import derive_sizes, TrainConfig
from can_policy.rl.numpy_update import (
    FlatAdam, make_fast_update, normalization, numpy_ppo_update, NumpyPolicy, NumpyValue,
    upstream_mean_action)
from can_policy.rl.ppo import (
    clipped_surrogate, compensation_penalty, normalize, ppo_update, RolloutBatch, value_loss)
from can_policy.rl.trainer import train
import numpy as np
import pytest
import torch
from torch import nn

BASE_FIELDS = ('x', 'y', 'vx', 'vy', 'tx', 'ty')
OBST_FIELDS = ('x', 'y', 'vx', 'vy', 'ox', 'oy', 'r')
CRITIC_FIELDS = BASE_FIELDS + OBST_FIELDS


def _modules(attribute: bool, dtype=torch.float64, seed: int = 0):
    """Return (policy, critic) with non-trivial weights, log-std and normalizer statistics."""
    torch.manual_seed(seed)
    if attribute:
        policy = AttributeModule('point_mass', 'obstacle', OBST_FIELDS, 2, action_scale=1.5)
    else:
        policy = BaseModule('point_mass', BASE_FIELDS, 2, action_scale=1.5)
    critic = ValueNetwork(CRITIC_FIELDS)
    rng = np.random.default_rng(seed)
    with torch.no_grad():
        for module in (policy, critic):
            for param in module.parameters():
                param.add_(0.2 * torch.randn_like(param))
            dim = module.normalizer.mean.shape[0]
            module.normalizer.update(rng.normal(size=(64, dim)) * 2.0 + 0.5)
    return policy.to(dtype), critic.to(dtype)


def _batch(policy, critic, size: int, dtype=torch.float64, seed: int = 1) -> RolloutBatch:
    """Return a rollout batch whose ratios spread well past the clip range."""
    gen = torch.Generator().manual_seed(seed)

    def randn(*shape):
        return torch.randn(shape, generator=gen, dtype=dtype)

    with torch.no_grad():
        x = randn(size, policy.spec.input_dim)
        mean = policy.mean_from_normalized(x)
        y = mean + policy.std() * randn(size, policy.spec.action_dim)
        _, log_prob = policy.log_prob_from_normalized(x, y)
        critic_x = randn(size, len(critic.fields))
        values = critic(critic_x)
    return RolloutBatch(actor_inputs=x, outputs=y, log_probs=log_prob + 0.3 * randn(size),
                        critic_inputs=critic_x, values=values + 0.5 * randn(size),
                        advantages=2.0 * randn(size) + 0.3, returns=values + randn(size))


def _torch_loss(policy, critic, batch: RolloutBatch, config: TrainConfig) -> torch.Tensor:
    """Return the minibatch loss of :func:`can_policy.rl.ppo.ppo_update`, term for term."""
    mean, log_prob = policy.log_prob_from_normalized(batch.actor_inputs, batch.outputs)
    log_ratio = log_prob - batch.log_probs
    advantages = batch.advantages
    if config.normalize_advantages:
        advantages = normalize(advantages)
    loss = clipped_surrogate(log_ratio, advantages, config.clip_coef)
    new_values = critic(batch.critic_inputs)
    old = batch.values if config.clip_value_loss else None
    loss = loss + config.vf_coef * value_loss(new_values, batch.returns, old, config.clip_coef)
    loss = loss - config.ent_coef * policy.entropy()
    if policy.spec.is_attribute:
        loss = loss + config.compensation_penalty * compensation_penalty(mean)
    return loss


def _numpy_args(batch: RolloutBatch):
    return [t.detach().numpy() for t in (
        batch.actor_inputs, batch.outputs, batch.log_probs, batch.advantages,
        batch.critic_inputs, batch.values, batch.returns)]


def _params(policy, critic):
    return list(policy.parameters()) + list(critic.parameters())


CASES = [
    pytest.param(False, {}, id='base'),
    pytest.param(True, {}, id='attribute'),
    pytest.param(False, {'clip_value_loss': True}, id='base-clip-value'),
    pytest.param(True, {'clip_value_loss': True, 'ent_coef': 0.01}, id='attribute-clip-ent'),
    pytest.param(False, {'normalize_advantages': False, 'ent_coef': 0.05}, id='base-raw-adv'),
    pytest.param(True, {'compensation_penalty': 0.5, 'clip_coef': 0.1}, id='attribute-penalty'),
]


@pytest.mark.parametrize('attribute,overrides', CASES)
def test_gradients_match_autograd(attribute, overrides):
    config = TrainConfig(**overrides)
    policy, critic = _modules(attribute)
    batch = _batch(policy, critic, 256)
    kernel, _ = make_fast_update(policy, critic, config)
    kernel.flat.pull()
    terms = kernel.loss_and_grad(*_numpy_args(batch))

    loss = _torch_loss(policy, critic, batch, config)
    loss.backward()
    params = _params(policy, critic)
    for param, grad in zip(params, kernel.flat.grad_views):
        assert grad.dtype == np.float64
        np.testing.assert_allclose(grad, param.grad.numpy(), rtol=1e-6, atol=1e-12)
    assert 0.1 < terms.clip_fraction < 0.9  # the batch exercises both sides of the clip
    with torch.no_grad():
        _, log_prob = policy.log_prob_from_normalized(batch.actor_inputs, batch.outputs)
        log_ratio = log_prob - batch.log_probs
        kl = float(((log_ratio.exp() - 1.0) - log_ratio).mean())
        entropy = float(policy.entropy())
    assert terms.approx_kl == pytest.approx(kl, rel=1e-10)
    assert terms.entropy == pytest.approx(entropy, rel=1e-12)
    total = (terms.policy_loss + config.vf_coef * terms.value_loss
             - config.ent_coef * terms.entropy)
    if attribute:
        total += config.compensation_penalty * terms.penalty
    assert total == pytest.approx(float(loss.detach()), rel=1e-10)


@pytest.mark.parametrize('max_grad_norm', [0.05, 1e3])
@pytest.mark.parametrize('attribute', [False, True])
def test_grad_clipping_matches_torch(attribute, max_grad_norm):
    config = TrainConfig(max_grad_norm=max_grad_norm, clip_value_loss=True)
    policy, critic = _modules(attribute)
    batch = _batch(policy, critic, 256)
    kernel, _ = make_fast_update(policy, critic, config)
    kernel.flat.pull()
    kernel.loss_and_grad(*_numpy_args(batch))
    norm = kernel.clip_grad_norm(max_grad_norm)

    _torch_loss(policy, critic, batch, config).backward()
    params = _params(policy, critic)
    torch_norm = float(nn.utils.clip_grad_norm_(params, max_grad_norm))
    assert norm == pytest.approx(torch_norm, rel=1e-10)
    assert (norm > max_grad_norm) == (max_grad_norm < 1.0)
    for param, grad in zip(params, kernel.flat.grad_views):
        np.testing.assert_allclose(grad, param.grad.numpy(), rtol=1e-6, atol=1e-12)


def _run_both(attribute, config, dtype, batch_size=512, seed=0, actor=True):
    """Run one whole update with each backend from the same state; return both results."""
    sizes = derive_sizes(dataclasses.replace(config, num_envs=1, num_steps=batch_size))
    results = []
    for backend in ('torch', 'numpy'):
        policy, critic = _modules(attribute, dtype, seed)
        batch = _batch(policy, critic, batch_size, dtype)
        generator = torch.Generator().manual_seed(7)
        if backend == 'torch':
            optimizer = torch.optim.Adam(_params(policy, critic), lr=config.learning_rate,
                                         eps=config.adam_eps)
            stats = ppo_update(policy, critic, optimizer, batch, config, sizes, generator,
                               actor)
        else:
            kernel, optimizer = make_fast_update(policy, critic, config)
            stats = numpy_ppo_update(kernel, optimizer, batch, config, sizes, generator, actor)
        results.append((policy, critic, optimizer, stats))
    return results


@pytest.mark.parametrize('attribute,overrides', CASES)
def test_update_matches_torch_path(attribute, overrides):
    config = TrainConfig(num_epochs=3, minibatch_size=128, learning_rate=3e-3, **overrides)
    (p_ref, c_ref, opt_ref, stats_ref), (p_np, c_np, opt_np, stats_np) = _run_both(
        attribute, config, torch.float64)
    for ref, ours in zip(_params(p_ref, c_ref), _params(p_np, c_np)):
        torch.testing.assert_close(ours, ref, rtol=1e-9, atol=1e-11)
    assert stats_np.epochs == stats_ref.epochs == 3
    for name in ('policy_loss', 'value_loss', 'entropy', 'penalty', 'approx_kl',
                 'clip_fraction', 'explained_variance'):
        # The torch path sums the minibatch terms in float32.
        assert getattr(stats_np, name) == pytest.approx(getattr(stats_ref, name), rel=1e-5,
                                                        abs=1e-7), name
    ref_state, our_state = opt_ref.state_dict(), opt_np.state_dict()
    assert ref_state['state'].keys() == our_state['state'].keys()
    for index, entry in ref_state['state'].items():
        assert float(our_state['state'][index]['step']) == float(entry['step']) == 12
        for key in ('exp_avg', 'exp_avg_sq'):
            torch.testing.assert_close(our_state['state'][index][key], entry[key],
                                       rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize('attribute', [False, True])
def test_float32_update_matches_torch_path(attribute):
    config = TrainConfig(num_epochs=2, minibatch_size=128, clip_value_loss=attribute)
    (p_ref, c_ref, _, _), (p_np, c_np, _, _) = _run_both(attribute, config, torch.float32)
    for ref, ours in zip(_params(p_ref, c_ref), _params(p_np, c_np)):
        assert ours.dtype == torch.float32
        torch.testing.assert_close(ours, ref, rtol=1e-4, atol=2e-6)


def test_target_kl_stops_both_backends_alike():
    config = TrainConfig(num_epochs=6, minibatch_size=128, learning_rate=3e-2, target_kl=0.05)
    (p_ref, _, _, stats_ref), (p_np, _, _, stats_np) = _run_both(False, config, torch.float64)
    assert 1 <= stats_np.epochs == stats_ref.epochs < 6
    for ref, ours in zip(p_ref.parameters(), p_np.parameters()):
        torch.testing.assert_close(ours, ref, rtol=1e-8, atol=1e-10)


def test_log_std_floor_holds_in_both_backends_alike():
    config = TrainConfig(num_epochs=3, minibatch_size=128, learning_rate=3e-2,
                         ent_coef=-1.0)  # a negative bonus drives the log-std down
    (p_free, _, _, _), _ = _run_both(False, config, torch.float64)
    free = p_free.log_std.detach()
    floor = float(free.max()) + 0.01
    assert (free < floor).all() and (_modules(False)[0].log_std.detach() > floor).any()
    floored = dataclasses.replace(config, log_std_min=floor)
    (p_ref, _, _, _), (p_np, _, _, _) = _run_both(False, floored, torch.float64)
    for policy in (p_ref, p_np):
        # Every dimension went below the floor without it: with it, each ends on it.
        torch.testing.assert_close(policy.log_std.detach(),
                                   torch.full_like(policy.log_std, floor), rtol=0, atol=1e-12)
    for ref, ours in zip(p_ref.parameters(), p_np.parameters()):
        torch.testing.assert_close(ours, ref, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize('attribute', [False, True])
def test_a_critic_only_update_leaves_the_policy_in_both_backends(attribute):
    config = TrainConfig(num_epochs=3, minibatch_size=128, learning_rate=3e-3)
    start_policy, start_critic = _modules(attribute, torch.float64)
    (p_ref, c_ref, _, _), (p_np, c_np, _, _) = _run_both(attribute, config, torch.float64,
                                                         actor=False)
    for policy in (p_ref, p_np):
        for before, after in zip(start_policy.parameters(), policy.parameters()):
            torch.testing.assert_close(after, before, rtol=0, atol=0)
    for critic in (c_ref, c_np):  # the critic learnt, alike in both
        assert any(not torch.equal(a, b)
                   for a, b in zip(start_critic.parameters(), critic.parameters()))
    for ref, ours in zip(c_ref.parameters(), c_np.parameters()):
        torch.testing.assert_close(ours, ref, rtol=1e-9, atol=1e-11)


def test_config_refuses_a_log_std_floor_above_the_start():
    with pytest.raises(ValueError, match='below log_std_min'):
        TrainConfig(log_std_init=-1.1, log_std_min=-1.0)
    with pytest.raises(ValueError, match='log_std_min must be a finite'):
        TrainConfig(log_std_min=float('nan'))


def test_flat_adam_state_loads_into_torch_adam_and_back():
    config = TrainConfig(num_epochs=1, minibatch_size=128, learning_rate=1e-3)
    (_, _, opt_ref, _), (policy, critic, opt_np, _) = _run_both(False, config, torch.float64)
    torch_adam = torch.optim.Adam(_params(policy, critic), lr=1.0)
    torch_adam.load_state_dict(opt_np.state_dict())
    assert torch_adam.param_groups[0]['lr'] == config.learning_rate
    again = FlatAdam(opt_np.flat, lr=1.0)
    again.load_state_dict(opt_ref.state_dict())
    assert again.steps == opt_np.steps == 4
    np.testing.assert_allclose(again.exp_avg, opt_np.exp_avg, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(again.exp_avg_sq, opt_np.exp_avg_sq, rtol=1e-8, atol=1e-14)
    assert again.param_groups[0]['lr'] == config.learning_rate


def test_numpy_rollout_views_match_torch_modules():
    base, critic = _modules(False, torch.float32)
    attr, _ = _modules(True, torch.float32, seed=3)
    attr.set_weight(0.4)
    rng = np.random.default_rng(5)
    obs = {'reach': rng.normal(size=(9, 6)) * 3.0, 'obstacle_0': rng.normal(size=(9, 7)) * 3.0}
    with torch.no_grad():
        x_norm = base.normalizer(torch.from_numpy(obs['reach']).float())
        mean = base.mean_from_normalized(x_norm)
        cascade = Cascade([(base, 'reach'), (attr, 'obstacle_0')])
        cascade_mean = cascade.mean_action(
            {k: torch.from_numpy(v).float() for k, v in obs.items()})
        critic_in = critic.normalizer(torch.from_numpy(rng.normal(size=(9, 13))).float())
        values = critic(critic_in)
    view = NumpyPolicy(base)
    ours = view.normalize(obs['reach'])
    np.testing.assert_allclose(ours, x_norm.numpy(), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(view.mean(ours), mean.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(view.std, base.std().detach().numpy(), rtol=1e-6)
    stages = [(NumpyPolicy(base), 'reach'), (NumpyPolicy(attr), 'obstacle_0')]
    np.testing.assert_allclose(upstream_mean_action(stages, obs), cascade_mean.numpy(),
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(NumpyValue(critic)(critic_in.numpy()), values.numpy(),
                               rtol=1e-5, atol=1e-6)
    assert normalization(critic.normalizer).mean.dtype == np.float32


TINY = {'num_envs': 4, 'num_steps': 32, 'minibatch_size': 64, 'num_epochs': 2,
        'total_env_steps': 256, 'progress': False, 'plot': False, 'tensorboard': False,
        'checkpoint_every': 1}


def test_backends_train_to_the_same_weights(tmp_path, fake_env_factory):
    weights = {}
    for backend in ('torch', 'numpy'):
        config = TrainConfig(out_dir=str(tmp_path), run_name=backend, seed=2,
                             update_backend=backend, **TINY)
        result = train(config, env_factory=fake_env_factory)
        weights[backend] = result
    ref = weights['torch'].history
    ours = weights['numpy'].history
    assert [h.episodes for h in ours] == [h.episodes for h in ref]
    for a, b in zip(ours, ref):
        assert a.policy_loss == pytest.approx(b.policy_loss, rel=1e-3, abs=1e-5)
        assert a.value_loss == pytest.approx(b.value_loss, rel=1e-3)
    from can_policy.model.modules import load_module
    ref_module = load_module(weights['torch'].module_path)
    our_module = load_module(weights['numpy'].module_path)
    for (name, ref_value), our_value in zip(ref_module.state_dict().items(),
                                            our_module.state_dict().values()):
        torch.testing.assert_close(our_value, ref_value, rtol=1e-3, atol=1e-5, msg=name)


def test_numpy_run_resumes_from_torch_state(tmp_path, fake_env_factory):
    first = TrainConfig(out_dir=str(tmp_path), run_name='r', update_backend='torch', **TINY)
    train(first, env_factory=fake_env_factory)
    longer = TrainConfig(out_dir=str(tmp_path), run_name='r', update_backend='numpy',
                         **{**TINY, 'total_env_steps': 512})
    result = train(longer, resume=True, env_factory=fake_env_factory)
    assert [h.iteration for h in result.history] == [0, 1, 2, 3]


def test_config_rejects_unknown_backend():
    with pytest.raises(ValueError, match='update_backend'):
        TrainConfig(update_backend='jax')

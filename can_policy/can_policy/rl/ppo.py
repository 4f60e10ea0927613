"""
PPO with GAE for one CAN module, in the order of Schulman et al. (2017) and CleanRL.

Terminated and truncated stay separate into :func:`compute_gae`: a terminal state has value 0,
while a time limit bootstraps from V(final observation). The update (:func:`ppo_update`)
minimizes, per minibatch,

    L = L_clip + vf_coef * L_V - ent_coef * H + compensation_penalty * mean ||mu^c||^2

where the last term (attribute modules only) keeps the compensation near zero where the
attribute is inactive. This autograd version is the reference; the trainer's default runs the
same update with hand-derived gradients (:mod:`can_policy.rl.numpy_update`).
"""

from typing import NamedTuple, Optional

from can_policy.model.modules import GaussianModule, ValueNetwork
from can_policy.rl.config import Sizes, TrainConfig
import numpy as np
import torch
from torch import nn


class GAEResult(NamedTuple):
    """Advantages and value targets of a rollout, both (T, N)."""

    advantages: np.ndarray
    """A_t (GAE)."""
    returns: np.ndarray
    """A_t + V(s_t): the value-function targets."""


def compute_gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray,
                terminated: np.ndarray, truncated: np.ndarray, gamma: float,
                gae_lambda: float) -> GAEResult:
    """
    Generalized advantage estimation over a (T, N) rollout of N envs.

    All arrays are (T, N): ``rewards`` r_t of the transition at step t; ``values`` V(s_t) of
    the state the action of step t was taken in; ``next_values`` V(s'_t) of the state step t
    reached, *before* any reset (for an episode that ended at t, the value of its final
    observation; where no episode ended ``next_values[t] == values[t + 1]``, and the last row
    bootstraps the rollout); ``terminated`` (the episode ended in a terminal state at t, so
    V(s'_t) counts as 0) and ``truncated`` (the time limit hit at t: bootstrap from V(s'_t)).

    Computes delta_t = r_t + gamma (1 - terminated_t) V(s'_t) - V(s_t) and
    A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}, with done = terminated | truncated and
    A_T = 0; returns A and A + V (the value targets).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    not_terminal = 1.0 - np.asarray(terminated, dtype=np.float64)
    not_done = 1.0 - (np.asarray(terminated, bool) | np.asarray(truncated, bool))
    deltas = rewards + gamma * not_terminal * np.asarray(next_values, np.float64) - values
    advantages = np.zeros_like(deltas)
    last = np.zeros(deltas.shape[1:])
    for t in range(deltas.shape[0] - 1, -1, -1):
        last = deltas[t] + gamma * gae_lambda * not_done[t] * last
        advantages[t] = last
    return GAEResult(advantages, advantages + values)


def clipped_surrogate(log_ratio: torch.Tensor, advantages: torch.Tensor,
                      clip_coef: float) -> torch.Tensor:
    """Return the PPO clipped surrogate: mean of max(-A r, -A clip(r, 1 - eps, 1 + eps))."""
    ratio = log_ratio.exp()
    unclipped = -advantages * ratio
    clipped = -advantages * ratio.clamp(1.0 - clip_coef, 1.0 + clip_coef)
    return torch.max(unclipped, clipped).mean()


def value_loss(values: torch.Tensor, returns: torch.Tensor,
               old_values: Optional[torch.Tensor] = None,
               clip_coef: Optional[float] = None) -> torch.Tensor:
    """0.5 * mean (V - R)^2; with ``old_values`` and ``clip_coef`` the PPO2 clipped form."""
    unclipped = (values - returns) ** 2
    if old_values is None or clip_coef is None:
        return 0.5 * unclipped.mean()
    clipped = old_values + (values - old_values).clamp(-clip_coef, clip_coef)
    return 0.5 * torch.max(unclipped, (clipped - returns) ** 2).mean()


def compensation_penalty(compensation_mean: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of ||mu^c||^2, the squared norm of the compensation mean."""
    return (compensation_mean ** 2).sum(-1).mean()


def normalize(advantages: torch.Tensor) -> torch.Tensor:
    """Zero-mean, unit-std advantages (std with Bessel's correction, eps 1e-8)."""
    return (advantages - advantages.mean()) / (advantages.std() + 1e-8)


class RolloutBatch(NamedTuple):
    """One iteration's samples, flattened to B = T * N rows (float32 tensors)."""

    actor_inputs: torch.Tensor
    """Normalized network inputs x of the trained module, (B, d)."""
    outputs: torch.Tensor
    """Sampled outputs y (a_0 for the base, a^c_i for an attribute module), (B, A)."""
    log_probs: torch.Tensor
    """log pi_old(y | x), (B,)."""
    critic_inputs: torch.Tensor
    """Normalized critic inputs, (B, d_c)."""
    values: torch.Tensor
    """V_old(s_t), (B,)."""
    advantages: torch.Tensor
    """GAE advantages, (B,)."""
    returns: torch.Tensor
    """Value targets, (B,)."""


class UpdateStats(NamedTuple):
    """Diagnostics of one PPO update, averaged over its minibatches."""

    policy_loss: float
    value_loss: float
    entropy: float
    penalty: float
    approx_kl: float
    clip_fraction: float
    explained_variance: float
    epochs: int
    """Epochs actually run (fewer than num_epochs when target_kl stopped them)."""


def ppo_update(policy: GaussianModule, critic: ValueNetwork, optimizer: torch.optim.Optimizer,
               batch: RolloutBatch, config: TrainConfig, sizes: Sizes,
               generator: torch.Generator, actor: bool = True) -> UpdateStats:
    """
    Run ``config.num_epochs`` epochs of minibatch PPO on ``batch``.

    Without ``actor`` only the critic learns: the policy's gradient is zeroed before each
    step (Adam's moments stay zero, so the policy does not move).

    ``policy`` is a :class:`~can_policy.model.modules.GaussianModule`; its output is penalized with
    ``config.compensation_penalty`` when it is an attribute module.
    """
    penalty_coef = config.compensation_penalty if policy.spec.is_attribute else 0.0
    params = [p for group in optimizer.param_groups for p in group['params']]
    totals = torch.zeros(6)
    steps = 0
    epochs = 0
    m = config.minibatch_size
    for _ in range(config.num_epochs):
        epochs += 1
        order = torch.randperm(sizes.batch_size, generator=generator)
        epoch_kl = torch.zeros(())
        for k in range(sizes.num_minibatches):
            idx = order[k * m:(k + 1) * m]
            mean, new_log_prob = policy.log_prob_from_normalized(
                batch.actor_inputs[idx], batch.outputs[idx])
            log_ratio = new_log_prob - batch.log_probs[idx]
            advantages = batch.advantages[idx]
            if config.normalize_advantages:
                advantages = normalize(advantages)
            pg_loss = clipped_surrogate(log_ratio, advantages, config.clip_coef)
            new_values = critic(batch.critic_inputs[idx])
            v_loss = value_loss(new_values, batch.returns[idx],
                                batch.values[idx] if config.clip_value_loss else None,
                                config.clip_coef)
            entropy = policy.entropy()
            loss = pg_loss + config.vf_coef * v_loss - config.ent_coef * entropy
            if penalty_coef:
                penalty = compensation_penalty(mean)
                loss = loss + penalty_coef * penalty
            else:
                penalty = torch.zeros(())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if not actor:
                for param in policy.parameters():
                    if param.grad is not None:
                        param.grad.zero_()
            nn.utils.clip_grad_norm_(params, config.max_grad_norm)
            optimizer.step()
            with torch.no_grad():
                if config.log_std_min is not None:
                    policy.log_std.clamp_(min=config.log_std_min)
                # Schulman's low-variance KL estimator: E[(r - 1) - log r].
                approx_kl = ((log_ratio.exp() - 1.0) - log_ratio).mean()
                clip_frac = ((log_ratio.exp() - 1.0).abs() > config.clip_coef).float().mean()
                totals += torch.stack([pg_loss.detach(), v_loss.detach(), entropy.detach(),
                                       penalty.detach(), approx_kl, clip_frac])
                epoch_kl = approx_kl
            steps += 1
        if config.target_kl is not None and float(epoch_kl) > config.target_kl:
            break
    means = (totals / max(steps, 1)).tolist()
    returns = batch.returns
    var = float(returns.var())
    explained = float('nan') if var == 0.0 else 1.0 - float((returns - batch.values).var()) / var
    return UpdateStats(*means, explained_variance=explained,  # type: ignore[misc]
                       epochs=epochs)

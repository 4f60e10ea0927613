"""
Steps 1 and 2 of a PPO iteration: roll out the module, then build the batch (values, GAE).

:func:`collect_rollout` steps ``num_envs`` batched envs for ``num_steps`` steps: every step one
batched policy forward, a_i = clip(a_{i-1}) + w_i a^c_i for an attribute module (the frozen
upstream cascade acting with its mean), and one env step; episodes that end are reset at a
level the curriculum draws. :func:`rollout_batch` then evaluates the critic on s and s' and
the old log-probabilities in one batch each and computes GAE (terminated and truncated kept
apart), giving the :class:`~can_policy.rl.ppo.RolloutBatch` that the update (step 3) reads.

The policy evaluations come from :class:`TorchRolloutPolicy` (the autograd modules, the
reference) or :class:`NumpyRolloutPolicy` (float32 numpy, the fast default); both compute the
same expressions and draw the same noise from the torch generator.
"""

import dataclasses
from typing import Any, NamedTuple, Optional, Protocol, Sequence

from can_policy.model.gate import gate_values, near_miss, progress_potential, shaping_potential
from can_policy.model.inference import clip_to_limits, gaussian_log_prob
from can_policy.model.modules import Cascade, GaussianModule, ValueNetwork
from can_policy.model.spec import BASE_KIND, ROLE_MONOLITHIC
from can_policy.rl.config import TrainConfig
from can_policy.rl.numpy_update import NumpyPolicy, NumpyValue, upstream_mean_action
from can_policy.rl.ppo import compute_gae, RolloutBatch
import numpy as np
import torch


class Learner(NamedTuple):
    """What one training run trains and what it trains on top of (built by the trainer)."""

    upstream: Optional[Cascade]
    """The frozen upstream modules a_{i-1} comes from (None for the base and from scratch)."""
    instance: str
    """The instance the trained module serves ('reach', 'obstacle_0', ..., or 'task')."""
    module: GaussianModule
    """The module being trained (pi_i)."""
    critic: ValueNetwork
    """Its value function, on the whole state (every instance's S_i)."""
    critic_instances: tuple[str, ...]
    """The instances whose S_i the critic reads, in task order."""
    reward_terms: tuple[int, ...]
    """Indices of the env's reward terms the module is trained on (R_0, or R_0 + R_i)."""


class RolloutPolicy(Protocol):
    """The evaluations a rollout needs; see :class:`TorchRolloutPolicy`."""

    def upstream_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Return a_{i-1} of the frozen upstream cascade (its mean), (N, A)."""

    def sample(self, x_raw: np.ndarray,
               generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Return the normalized input and a sampled output for a raw input batch."""

    def critic_inputs(self, raw: np.ndarray) -> np.ndarray:
        """Return the critic's normalized input for a raw batch."""

    def values(self, x_norm: np.ndarray) -> np.ndarray:
        """Return V for a normalized critic batch, (B,)."""

    def log_probs(self, x_norm: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Return log pi(y | x) for a normalized actor batch, (B,)."""


class TorchRolloutPolicy:
    """The rollout's policy and critic evaluations with the torch modules (reference path)."""

    def __init__(self, learner: Learner):
        """Take the learner; the exploration std is frozen for the iteration."""
        self.learner = learner
        self.std = learner.module.std().detach()

    @torch.no_grad()
    def upstream_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Return the upstream cascade's mean action."""
        upstream = self.learner.upstream
        assert upstream is not None
        return upstream.mean_action(
            {inst: torch.from_numpy(obs[inst]).float() for inst in upstream.instances}).numpy()

    @torch.no_grad()
    def sample(self, x_raw: np.ndarray,
               generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Return (x_norm, mean + std * noise)."""
        module = self.learner.module
        x_norm = module.normalizer(torch.from_numpy(x_raw).float())
        mean = module.mean_from_normalized(x_norm)
        y = mean + self.std * torch.randn(mean.shape, generator=generator)
        return x_norm.numpy(), y.numpy()

    @torch.no_grad()
    def critic_inputs(self, raw: np.ndarray) -> np.ndarray:
        """Return the critic's normalized input."""
        return self.learner.critic.normalizer(torch.from_numpy(raw).float()).numpy()

    @torch.no_grad()
    def values(self, x_norm: np.ndarray) -> np.ndarray:
        """Return V(x)."""
        return self.learner.critic(torch.from_numpy(x_norm)).numpy()

    @torch.no_grad()
    def log_probs(self, x_norm: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Return log pi(y | x)."""
        _, log_prob = self.learner.module.log_prob_from_normalized(
            torch.from_numpy(x_norm), torch.from_numpy(y))
        return log_prob.numpy()


class NumpyRolloutPolicy:
    """The same evaluations in float32 numpy (the fast backend; same expressions and noise)."""

    def __init__(self, learner: Learner, upstream: Sequence[tuple[NumpyPolicy, str]]):
        """Snapshot the module and critic for this iteration; ``upstream`` is built once."""
        self.actor = NumpyPolicy(learner.module)
        self.critic = NumpyValue(learner.critic)
        self.upstream = upstream
        self.log_std = learner.module.log_std.detach().numpy()
        self.scale = learner.module.spec.action_scale

    def upstream_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Return the upstream cascade's mean action."""
        return upstream_mean_action(self.upstream, obs)

    def sample(self, x_raw: np.ndarray,
               generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Return (x_norm, mean + std * noise), the noise drawn from the torch generator."""
        x_norm = self.actor.normalize(x_raw)
        mean = self.actor.mean(x_norm)
        noise = torch.randn(mean.shape, generator=generator).numpy()
        return x_norm, mean + self.actor.std * noise

    def critic_inputs(self, raw: np.ndarray) -> np.ndarray:
        """Return the critic's normalized input."""
        return self.critic.normalize(raw)

    def values(self, x_norm: np.ndarray) -> np.ndarray:
        """Return V(x)."""
        return self.critic(x_norm)

    def log_probs(self, x_norm: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Return log pi(y | x)."""
        return gaussian_log_prob(y, self.actor.mean(x_norm), self.log_std, self.scale)


class RolloutBuffers(NamedTuple):
    """The arrays one rollout fills, (T, N, ...): allocated once, overwritten each iteration."""

    actor_raw: np.ndarray
    """The module's raw input (S_i, then clip(a_{i-1}) for an attribute module), float64."""
    actor_norm: np.ndarray
    """The same, normalized, float32."""
    outputs: np.ndarray
    """The sampled outputs (a^c_i, or a_0 for the base), float32."""
    critic_raw: np.ndarray
    """The critic's raw input at s_t."""
    next_critic_raw: np.ndarray
    """The critic's raw input at s'_t (before any reset)."""
    rewards: np.ndarray
    """The training reward of each step (R_0, or R_0 + R_i)."""
    terminated: np.ndarray
    truncated: np.ndarray

    @classmethod
    def zeros(cls, steps: int, envs: int, actor_dim: int, action_dim: int,
              critic_dim: int) -> 'RolloutBuffers':
        """Allocate the buffers of a (steps, envs) rollout."""
        return cls(
            actor_raw=np.zeros((steps, envs, actor_dim)),
            actor_norm=np.zeros((steps, envs, actor_dim), np.float32),
            outputs=np.zeros((steps, envs, action_dim), np.float32),
            critic_raw=np.zeros((steps, envs, critic_dim)),
            next_critic_raw=np.zeros((steps, envs, critic_dim)),
            rewards=np.zeros((steps, envs)),
            terminated=np.zeros((steps, envs), bool),
            truncated=np.zeros((steps, envs), bool))


@dataclasses.dataclass
class EpisodeState:
    """What a rollout carries over to the next: the envs' episodes in progress."""

    obs: dict[str, np.ndarray]
    """S_j of every instance the critic reads, (N, d_j)."""
    start_levels: np.ndarray
    """The random level each env's episode started at, (N,)."""
    episode_reward: np.ndarray
    """Training reward of each episode so far, (N,)."""
    episode_return: np.ndarray
    """Total env reward (all terms) of each episode so far, (N,)."""
    push: Optional[np.ndarray] = None
    """The upstream push of each env (TrainConfig.upstream_push), (N, A); None: none yet."""
    push_left: Optional[np.ndarray] = None
    """Steps each env's push has still to run, (N,)."""


def step_pushes(episodes: EpisodeState, push: Sequence[float], low: np.ndarray,
                high: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """
    Advance the upstream pushes one step and return this step's (N, A) (TrainConfig).

    An env with no push running starts one with probability ``rate``: 1 to ``max_steps``
    steps, a uniform random direction scaled by U(0, magnitude) times the half-ranges of
    [low, high]. Draws come from ``rng`` (the trainer's, so a seed gives the same pushes).
    """
    magnitude, rate, max_steps = push
    n, a_dim = episodes.episode_reward.shape[0], low.shape[0]
    if episodes.push is None or episodes.push_left is None:
        episodes.push, episodes.push_left = np.zeros((n, a_dim)), np.zeros(n, np.int64)
    start = (episodes.push_left == 0) & (rng.random(n) < rate)
    count = int(start.sum())
    if count:
        direction = rng.standard_normal((count, a_dim))
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
        size = magnitude * rng.random((count, 1))
        episodes.push[start] = direction * size * (high - low) / 2.0
        episodes.push_left[start] = rng.integers(1, int(max_steps) + 1, count)
    running = episodes.push_left > 0
    out = np.where(running[:, None], episodes.push, 0.0)
    episodes.push_left[running] -= 1
    return out


class FinishedEpisodes(NamedTuple):
    """The episodes that ended during one rollout."""

    reward: list[float]
    """Training reward of each."""
    total: list[float]
    """Total env reward of each."""
    success: list[bool]


def training_step_reward(terms: np.ndarray, reward_terms: Sequence[int],
                         terminated: np.ndarray, truncated: np.ndarray,
                         timeout_penalty: float = 0.0,
                         violation_penalty: float = 0.0
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (reward, terminated, truncated) of one step as the trainer learns from them.

    The reward is the sum of the module's terms (R_0, or R_0 + R_i). ``violation_penalty``
    (TrainConfig.violation_penalty) is added at every step where one of the attribute terms
    (``reward_terms[1:]``) is negative. With a non-zero ``timeout_penalty``
    (TrainConfig.timeout_penalty) an episode that hits its time limit gets that penalty added
    and ends as terminated (not bootstrapped): the timeout is a failure the return must see,
    not a cut of an endless task.
    """
    return with_timeout(curriculum_reward(terms, reward_terms, violation_penalty), terminated,
                        truncated, timeout_penalty)


def curriculum_reward(terms: np.ndarray, reward_terms: Sequence[int],
                      violation_penalty: float = 0.0) -> np.ndarray:
    """Return the module's terms plus the violation penalty: what the curriculum reads."""
    reward = terms[:, list(reward_terms)].sum(1)
    if violation_penalty and len(reward_terms) > 1:
        reward = reward + violation_penalty * (terms[:, list(reward_terms[1:])] < 0.0).any(1)
    return reward


def near_miss_penalty(spec: Any, next_state: np.ndarray, terms: np.ndarray,
                      reward_terms: Sequence[int], violation_penalty: float,
                      margin: float) -> np.ndarray:
    """
    Return the violation penalty where a step ended within ``margin`` of a violation (N,).

    ``next_state`` is the module's S_i after the step (can_policy.model.gate.near_miss); a
    step whose attribute term is already negative has the penalty in
    :func:`curriculum_reward` and gets nothing more here (TrainConfig.violation_margin).
    """
    near = near_miss(spec, next_state, margin)
    violating = (terms[:, list(reward_terms[1:])] < 0.0).any(1)
    return violation_penalty * (near & ~violating)


def with_timeout(reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                 timeout_penalty: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (reward, terminated, truncated) with a timeout made a penalized terminal step."""
    if not timeout_penalty:
        return reward, terminated.copy(), truncated.copy()
    return (reward + timeout_penalty * truncated, terminated | truncated,
            np.zeros_like(truncated))


def potential_term(kappa: float, gamma: float, phi: np.ndarray, phi_next: np.ndarray,
                   ended: np.ndarray) -> np.ndarray:
    """
    Return kappa (gamma Phi(s') - Phi(s)), Phi(s') = 0 where the env ``ended`` the episode.

    ``ended`` is the env's own termination (the target reached), not a timeout the trainer
    made terminal: a timeout keeps Phi(s'), so ending an episode far from the target earns
    nothing (zeroing a potential <= 0 there would pay -kappa Phi(s) for giving up).
    """
    return kappa * (gamma * np.where(ended, 0.0, phi_next) - phi)


def observe(env: Any, instances: Sequence[str]) -> dict[str, np.ndarray]:
    """Return S_j of ``instances``."""
    return {inst: env.observe(inst) for inst in instances}


def concat_obs(obs: dict[str, np.ndarray], instances: Sequence[str]) -> np.ndarray:
    """Return the S_j of ``instances`` side by side, (N, sum d_j): the critic's input."""
    return np.concatenate([obs[inst] for inst in instances], axis=1)


def collect_rollout(env: Any, learner: Learner, policy: RolloutPolicy, weight: float,
                    buffers: RolloutBuffers, episodes: EpisodeState,
                    generator: torch.Generator, curriculum: Any,
                    rng: np.random.Generator, config: TrainConfig) -> FinishedEpisodes:
    """
    Step 1: fill ``buffers`` with ``T`` steps of the N envs, ``episodes`` carried on.

    An episode that ends is recorded with the curriculum and its env reset at a level the
    curriculum draws (from ``rng``). The training reward adds ``config``'s violation and
    timeout penalties and shaping (:func:`training_step_reward`).
    """
    module = learner.module
    needed = learner.critic_instances
    reward_terms = list(learner.reward_terms)
    is_attr = module.spec.is_attribute
    timeout_penalty = float(config.timeout_penalty)
    violation_penalty = float(config.violation_penalty)
    shaping = float(config.shaping) if is_attr else 0.0
    progress = float(config.progress_shaping) if is_attr else 0.0
    margin = float(config.violation_margin) if is_attr else 0.0
    if progress and BASE_KIND not in needed:
        raise ValueError("progress_shaping needs the base instance in the critic's state")
    reach_fields = env.state_fields(BASE_KIND) if progress else ()

    def progress_phi(o: dict[str, np.ndarray]) -> np.ndarray:
        return progress_potential(module.spec, o[learner.instance], reach_fields, o[BASE_KIND])
    # A monolithic policy reads the whole state, which is the critic's input.
    whole_state = module.spec.role == ROLE_MONOLITHIC
    finished = FinishedEpisodes([], [], [])
    push = tuple(config.upstream_push) if is_attr else ()
    if push and not module.spec.action_low:
        raise ValueError('upstream_push needs the actuator limits in the module spec')
    push_low = np.asarray(module.spec.action_low, np.float64)
    push_high = np.asarray(module.spec.action_high, np.float64)
    obs = episodes.obs
    for t in range(buffers.rewards.shape[0]):
        buffers.critic_raw[t] = concat_obs(obs, needed)
        state = buffers.critic_raw[t] if whole_state else obs[learner.instance]
        if is_attr:
            a_prev = clip_to_limits(module.spec, policy.upstream_action(obs))
            pushed = step_pushes(episodes, push, push_low, push_high, rng) if push else None
            if push and not config.upstream_push_hidden:
                a_prev = np.minimum(np.maximum(a_prev + pushed, push_low), push_high)
            buffers.actor_raw[t, :, :state.shape[1]] = state
            buffers.actor_raw[t, :, state.shape[1]:] = a_prev
        else:
            buffers.actor_raw[t] = state
        buffers.actor_norm[t], buffers.outputs[t] = policy.sample(buffers.actor_raw[t],
                                                                  generator)
        if is_attr:
            # a_i = clip(a_{i-1}) + w_i g_i(s_i) a^c_i (can_policy.model.gate).
            gate = gate_values(module.spec, state)[:, None]
            action = a_prev + weight * gate * buffers.outputs[t]
            if push and config.upstream_push_hidden:
                action = action + pushed
        else:
            action = buffers.outputs[t]
        if progress:
            phi_now = progress_phi(obs)
        result = env.step(action.astype(np.float64))
        # The curriculum reads R_0 (+ R_i) and the violation penalty, not the timeout
        # penalty and the shaping (training_step_reward, computed once).
        step_reward = curriculum_reward(result.terms, reward_terms, violation_penalty)
        buffers.rewards[t], buffers.terminated[t], buffers.truncated[t] = with_timeout(
            step_reward, result.terminated, result.truncated, timeout_penalty)
        obs = observe(env, needed)
        if margin:
            buffers.rewards[t] += near_miss_penalty(module.spec, obs[learner.instance],
                                                    result.terms, reward_terms,
                                                    violation_penalty, margin)
        if shaping:
            # Potential-based shaping; the potential of a terminal state is 0.
            phi_next = np.where(buffers.terminated[t], 0.0,
                                shaping_potential(module.spec, obs[learner.instance]))
            buffers.rewards[t] += shaping * (config.gamma * phi_next
                                             - shaping_potential(module.spec, state))
        if progress:
            buffers.rewards[t] += potential_term(progress, config.gamma, phi_now,
                                                 progress_phi(obs), result.terminated)
        buffers.next_critic_raw[t] = concat_obs(obs, needed)
        episodes.episode_reward += step_reward
        episodes.episode_return += result.reward
        done = result.terminated | result.truncated
        if done.any():
            finished.reward.extend(episodes.episode_reward[done])
            finished.total.extend(episodes.episode_return[done])
            finished.success.extend(result.success[done])
            curriculum.record(episodes.episode_reward[done], result.success[done],
                              episodes.start_levels[done])
            episodes.episode_reward[done] = 0.0
            episodes.episode_return[done] = 0.0
            if episodes.push_left is not None:
                episodes.push_left[done] = 0
            episodes.start_levels[done] = curriculum.levels(int(done.sum()), rng)
            env.reset_envs(done, episodes.start_levels)
            obs = observe(env, needed)
    episodes.obs = obs
    return finished


def rollout_batch(policy: RolloutPolicy, buffers: RolloutBuffers,
                  config: TrainConfig) -> RolloutBatch:
    """
    Step 2: V(s_t), V(s'_t) and log pi_old in one batch each, then GAE; the update's batch.

    Terminated and truncated stay apart into GAE: a time limit bootstraps from V(s'_t).
    """
    t_len, n, d_c = buffers.critic_raw.shape
    d_in = buffers.actor_norm.shape[-1]
    a_dim = buffers.outputs.shape[-1]
    both = policy.critic_inputs(
        np.concatenate([buffers.critic_raw, buffers.next_critic_raw]).reshape(-1, d_c))
    all_values = policy.values(both).reshape(2 * t_len, n).astype(np.float64)
    values, next_values = all_values[:t_len], all_values[t_len:]
    flat_x = buffers.actor_norm.reshape(-1, d_in)
    flat_y = buffers.outputs.reshape(-1, a_dim)
    old_log_probs = policy.log_probs(flat_x, flat_y)
    gae = compute_gae(buffers.rewards, values, next_values, buffers.terminated,
                      buffers.truncated, config.gamma, config.gae_lambda)
    return RolloutBatch(
        actor_inputs=torch.from_numpy(flat_x), outputs=torch.from_numpy(flat_y),
        log_probs=torch.from_numpy(old_log_probs),
        critic_inputs=torch.from_numpy(both[:t_len * n]),
        values=torch.from_numpy(values.reshape(-1)).float(),
        advantages=torch.from_numpy(gae.advantages.reshape(-1)).float(),
        returns=torch.from_numpy(gae.returns.reshape(-1)).float())

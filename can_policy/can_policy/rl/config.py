"""
The one configuration record of a CAN training run, and the sizes derived from it.

Every setting of the trainer, PPO and the curriculum is a field of :class:`TrainConfig`, with a
docstring under it. Defaults follow the CAN paper where it gives a value (Adam, learning rate
1e-4, minibatch 256, 20 updates per iteration); the others are the usual PPO values. Sizes that
follow from the fields (batch size, minibatches, iterations) are computed once, by
:func:`derive_sizes`.
"""

import dataclasses
import importlib.util
import math
from typing import Any, Mapping, NamedTuple, Optional

CURRICULUM_MODES = ('random_level', 'reverse', 'none')
"""Curriculum modes: the paper's Algorithm 1, the reverse-curriculum baseline, none."""

UPDATE_BACKENDS = ('numpy', 'torch')
"""PPO update backends: hand-derived numpy gradients (default), torch autograd (reference)."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Configuration of one training run of one CAN module (base or attribute)."""

    # --- task and cascade -----------------------------------------------------------------
    task: str = 'point_mass:reach'
    """Task string ``ROBOT:reach[+KIND]*`` (docs/core_api.md), passed to ``can_sim.make_env``."""
    instance: str = ''
    """Attribute instance the trained module serves ('reach' for the base module). Empty: the
    first instance of the task that no upstream module serves."""
    upstream: tuple[str, ...] = ()
    """Frozen upstream modules, each ``INSTANCE=CHECKPOINT`` or a bare ``CHECKPOINT`` (then it
    serves the next instance of the task, in task order). Checkpoint paths without suffix."""
    extra_reward: tuple[str, ...] = ()
    """Upstream instances whose reward terms join the training reward (R_0 + R_i + theirs, and
    their violations in ``violation_penalty``): a module trained behind the modules that serve
    them keeps their attributes in view (the door module behind the obstacle module; the mixed
    cascade's obstacle and door modules, each trained alone, time out behind the wall
    together). Empty: R_0 + R_i, the paper's."""
    init_module: str = ''
    """Start the trained attribute module from this checkpoint (weights, log-std, normalizer
    and spec: gate, action scale) instead of a fresh network: a trained module fine-tuned in a
    new context, e.g. behind more upstream modules. It must fit the instance's slot; the
    critic starts fresh (it reads the new task's whole state). With a module already at its
    final weight, ``--weight-initial 1.0`` keeps w_i there. Empty: a fresh module."""
    critic_warmup_iterations: int = 0
    """Iterations at the start of a run in which only the critic learns (the module's
    gradient is zeroed, so Adam leaves it where it is): a module started from a checkpoint
    (``init_module``) is not moved by the advantages of a fresh critic. 0: none."""
    module_name: str = ''
    """Name of the trained module (Action.msg ``module``). Empty: ``<robot>_<kind>``."""
    scratch: bool = False
    """Train a monolithic policy from scratch on the whole task instead of a CAN module (the
    paper's PPO baselines): no upstream, input every instance's S_i, reward all terms."""

    # --- budget and rollout -----------------------------------------------------------------
    seed: int = 0
    """Seed of the environments, the torch generator (init, sampling, minibatches) and numpy."""
    total_env_steps: int = 2_000_000
    """Environment steps (summed over the vectorized envs) to train for, at most."""
    num_envs: int = 32
    """Number of environments stepped together in one batched ``can_sim`` env."""
    num_steps: int = 64
    """Steps per environment in each iteration's rollout."""
    stop_after_terminal: int = -1
    """Iterations to keep training once the curriculum reached its terminal level; then stop.
    -1: never stop early (train for ``total_env_steps``)."""

    # --- PPO --------------------------------------------------------------------------------
    learning_rate: float = 1e-4
    """Adam learning rate (paper: 1e-4)."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over the run."""
    adam_eps: float = 1e-5
    """Adam epsilon."""
    num_epochs: int = 20
    """Passes over each iteration's batch (paper: 20 updates per iteration)."""
    minibatch_size: int = 256
    """Samples per gradient step (paper: 256). A remainder of the batch that does not fill a
    minibatch is left out of that epoch (a fresh permutation each epoch)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_coef: float = 0.2
    """PPO probability-ratio clip epsilon."""
    clip_value_loss: bool = False
    """Clip the value update to ``clip_coef`` around the rollout's values (PPO2 style)."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip over policy and critic parameters."""
    normalize_advantages: bool = True
    """Normalize advantages to zero mean, unit std within each minibatch."""
    target_kl: Optional[float] = None
    """Stop the epochs of an iteration early once the approximate KL exceeds this. None: off."""
    update_backend: str = 'numpy'
    """'numpy': the PPO update with hand-derived gradients and Adam on flat numpy arrays, and
    the rollout's policy forward in numpy (:mod:`can_policy.rl.numpy_update`; several times faster
    on these small networks). 'torch': the autograd reference
    (:func:`can_policy.rl.ppo.ppo_update`).
    Both compute the same losses, gradients and Adam steps (to float32 rounding) and draw the
    same random numbers; checkpoints and training states are interchangeable."""

    # --- networks ---------------------------------------------------------------------------
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the policy and critic MLPs (two hidden layers: three linear layers)."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian, in units of ``action_scale`` (0: std =
    the point mass's actuator limit; the sparse reach reward needs that much exploration)."""
    log_std_min: Optional[float] = None
    """A floor on the log-std (units of ``action_scale``): after every Adam step it is raised
    to this where it fell below. None: off. Without it the articulated and point-mass obstacle
    modules end with log-std near -5 (std 0.007 of the scale): the policy stops exploring
    long before its compensation is good (tools/train_modules.sh, the trials that tried it)."""
    log_std_per_limit: bool = False
    """Start each action dimension's log-std at log_std_init + log(limit_j / largest limit),
    so that the exploration noise is the same fraction of every actuator's range (the
    articulated robot's limits span 0.15 to 1.5)."""
    action_scale: float = 1.0
    """Scale of the policy output: mean = action_scale * net(x), std = action_scale *
    exp(log_std). Set it to the order of magnitude of the actuator limits."""
    obs_clip: float = 10.0
    """Normalized observations are clipped to [-obs_clip, obs_clip]."""
    norm_max_count: float = 100_000.0
    """Running normalization: the old statistics weigh at most this many samples in an update,
    so they follow the state distribution as the curriculum widens it."""
    norm_min_var: float = 1e-2
    """Running normalization: floor of the stored variance (std >= 0.1 in state units)."""

    # --- attribute module -------------------------------------------------------------------
    weight_initial: float = 0.1
    """Weight w_i of the compensation at iteration 0 (a_i = a_{i-1} + w_i a^c_i)."""
    weight_final: float = 1.0
    """Weight w_i once the ramp is over; it stays there."""
    weight_ramp_iterations: int = 50
    """Iterations over which w_i grows linearly from ``weight_initial`` to ``weight_final``."""
    clip_upstream: bool = True
    """Clip a_{i-1} to the actuator limits before the module reads it and adds its
    compensation (stored in the module's spec; --no-clip-upstream gives the 0.1 behaviour)."""
    compensation_penalty: float = 0.01
    """Coefficient of the penalty mean ||mu^c||^2 on the compensation mean, added to the loss
    (keeps a^c near 0 where the attribute is inactive). Unused for the base module."""
    gate: bool = True
    """Gate the compensation by g_i(s_i) (:mod:`can_policy.model.gate`, the kind's default (off,
    on), stored in the module's spec): a_i = clip(a_{i-1}) + w_i g_i a^c_i. --no-gate gives
    the 0.2 behaviour (g_i = 1). Force modules have no gate."""
    gate_range: tuple[float, ...] = ()
    """(off, on) of the gate instead of the kind's default (can_policy.model.gate.DEFAULT_GATES);
    an obstacle gate may add a horizon: (off, on, horizon s) gates on the least clearance
    predicted over the next horizon at constant velocities (point mass)."""
    shaping: float = 0.0
    """Coefficient kappa of the potential-based shaping term kappa (gamma Phi(s') - Phi(s))
    added to an attribute module's training reward (Phi: can_policy.model.gate.shaping_potential,
    0 far from the attribute, -1 at contact): a dense warning before a violation that leaves
    the optimal policy unchanged. 0: the paper's reward."""
    progress_shaping: float = 0.0
    """Coefficient kappa_p of a second potential-based term kappa_p (gamma Phi_p(s') -
    Phi_p(s)), Phi_p = minus the end effector's route length to the target (through the
    doorway while a door's wall is in the way; can_policy.model.gate.progress_potential), for
    attribute modules: progress pays at every step, so holding the robot before a wall costs
    what it delays. Phi_p is not zeroed at a timeout (only where the env terminates), so
    giving up earns nothing. 0: the paper's reward."""
    violation_penalty: float = 0.0
    """Training reward added at every step where one of the module's attribute terms is
    negative (e.g. -0.3). The paper's door term (-0.01 a step) makes pushing on the closed
    panel nearly free and a small speed excess costs -0.3 * excess: neither pays for the clean
    success the task asks (reach with the attribute satisfied). 0: the paper's reward."""
    violation_margin: float = 0.0
    """Clearance, m: the violation penalty also applies at a step after which an obstacle
    module's ``obstacle_clearance`` (a door module's ``door_clearance`` while the panel is closed
    or closing) is below this, though nothing is touched; for a speed-limit module a fraction
    of L(t): v_max above (1 - margin) L(t) (can_policy.model.gate.near_miss).
    The paper's terms pay only at contact (or excess), so modules learned to pass within
    millimetres of a moving obstacle or just under the limit, and a deterministic policy then
    crosses it now and then. Training reward only: the curriculum, the env's terms and the
    evaluation are unchanged. 0: off."""
    upstream_push: tuple[float, ...] = ()
    """(magnitude, rate, max_steps): train an attribute module against pushes of a_{i-1}, as
    another module upstream of it in a cascade gives. Each env starts a push with probability
    ``rate`` per step while none runs; it lasts 1 to ``max_steps`` steps (uniform) and is a
    random direction in action space scaled by U(0, ``magnitude``) times the actuator
    half-ranges. Its sum with a_{i-1} is clipped to the limits and is what the module reads
    and compensates (``upstream_push_hidden`` adds it after the compensation instead, as a
    module downstream in a cascade changes the action). The one-module training sees only
    the base's a_{i-1}; a module cascaded zero-shot meets other modules' compensations there.
    Empty: off (the paper's training)."""
    upstream_push_hidden: bool = False
    """Add the upstream push to the applied action after the compensation (the module sees its
    effect one step later) instead of to the a_{i-1} it reads."""
    timeout_penalty: float = 0.0
    """Training reward added when an episode hits its time limit (e.g. -1.0: timing out costs
    what reaching earns), and that step is then treated as terminal, not bootstrapped. 0 (the
    paper's reward) keeps truncation a bootstrapped time limit. Not part of the env's terms:
    evaluation reports the paper's rewards either way."""

    # --- curriculum (paper Algorithm 1) -----------------------------------------------------
    curriculum: str = 'random_level'
    """'random_level' (Algorithm 1), 'reverse' (reverse-curriculum baseline), or 'none'
    (always the terminal level)."""
    initial_random_level: float = 0.05
    """Random level of the first iteration (> 0, since the level grows multiplicatively)."""
    level_increase_rate: float = 0.2
    """On each increase the random level becomes level * (1 + rate), capped at the terminal."""
    reward_threshold: float = 0.8
    """The level increases when the mean of the reward queue exceeds this (can_sim's reach
    reward is +1 on reaching the target, so for the base module this is a success rate)."""
    reward_queue_size: int = 64
    """Length of the queue of episode rewards; it must be full before the threshold is
    checked, and it is cleared on each increase."""
    terminal_random_level: float = 1.0
    """Highest random level (1.0 = the whole state space)."""
    reverse_bins: int = 20
    """Reverse curriculum: number of level bins over [0, terminal level]."""
    reverse_success_low: float = 0.1
    """Reverse curriculum: a bin is a 'good start' when its success rate is at least this."""
    reverse_success_high: float = 0.9
    """Reverse curriculum: ... and at most this."""
    reverse_step: float = 0.05
    """Reverse curriculum: std of the Brownian step that proposes new levels from good ones."""
    reverse_replay: float = 0.3
    """Reverse curriculum: fraction of starts replayed from levels visited before."""

    # --- output -----------------------------------------------------------------------------
    out_dir: str = 'runs'
    """Directory under which the run directory is created."""
    run_name: str = ''
    """Run directory name. Empty: derived from the task, the trained instance and the seed."""
    checkpoint_every: int = 10
    """Write the resumable training state every this many iterations (and at the end)."""
    torch_threads: int = 1
    """Intra-op threads of torch and of numpy's OpenBLAS (1 is fastest for these small
    networks)."""
    progress: bool = True
    """Show a tqdm progress bar."""
    tensorboard: bool = False
    """Also write every progress.csv column (return, success rate, random level, losses, KL,
    entropy, env-steps/s, ...) as TensorBoard scalars under ``<run>/tb``. Off by default: the
    ``tensorboard`` package is not in requirements.txt; asking for it without the package
    installed is refused with a message (never a silent no-op)."""
    plot: bool = True
    """Write PNG plots of episode reward and random level against env steps at the end."""

    def __post_init__(self):
        """Check the fields that would fail late or silently."""
        if self.update_backend not in UPDATE_BACKENDS:
            raise ValueError(
                f'update_backend must be one of {UPDATE_BACKENDS}, got {self.update_backend!r}')
        if self.curriculum not in CURRICULUM_MODES:
            raise ValueError(
                f'curriculum must be one of {CURRICULUM_MODES}, got {self.curriculum!r}')
        positive = ('num_envs', 'num_steps', 'num_epochs', 'minibatch_size', 'total_env_steps',
                    'reward_queue_size', 'reverse_bins', 'checkpoint_every', 'torch_threads')
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')
        if self.minibatch_size > self.num_envs * self.num_steps:
            raise ValueError(
                f'minibatch_size {self.minibatch_size} exceeds the batch '
                f'num_envs * num_steps = {self.num_envs * self.num_steps}')
        if not 0.0 < self.initial_random_level <= self.terminal_random_level <= 1.0:
            raise ValueError('need 0 < initial_random_level <= terminal_random_level <= 1')
        if self.level_increase_rate <= 0.0:
            raise ValueError('level_increase_rate must be positive')
        if self.critic_warmup_iterations < 0:
            raise ValueError('critic_warmup_iterations must be >= 0')
        if self.weight_ramp_iterations < 0:
            raise ValueError('weight_ramp_iterations must be >= 0')
        if self.log_std_min is not None and not math.isfinite(self.log_std_min):
            raise ValueError(f'log_std_min must be a finite number or None, got '
                             f'{self.log_std_min}')
        if self.log_std_min is not None and self.log_std_init < self.log_std_min:
            raise ValueError(f'log_std_init {self.log_std_init} is below log_std_min '
                             f'{self.log_std_min}')
        if self.violation_margin < 0.0:
            raise ValueError(f'violation_margin must be >= 0 (m), got {self.violation_margin}')
        if self.violation_margin and not self.violation_penalty:
            raise ValueError('violation_margin needs a violation_penalty (a near miss pays it)')
        if self.upstream_push:
            if len(self.upstream_push) != 3:
                raise ValueError(f'upstream_push takes magnitude, rate, max_steps, got '
                                 f'{list(self.upstream_push)}')
            magnitude, rate, steps = self.upstream_push
            if not (math.isfinite(magnitude) and magnitude > 0.0 and 0.0 < rate <= 1.0
                    and steps >= 1 and float(steps).is_integer()):
                raise ValueError(f'upstream_push needs magnitude > 0, 0 < rate <= 1 and a whole '
                                 f'max_steps >= 1, got {list(self.upstream_push)}')
            if self.scratch:
                raise ValueError('upstream_push pushes a_{i-1}: a policy trained from scratch '
                                 'has none')
        if self.tensorboard and importlib.util.find_spec('tensorboard') is None:
            raise ValueError('tensorboard: the tensorboard package is not installed '
                             '(pip install tensorboard, then --tensorboard); it is off by '
                             'default')
        if self.init_module and self.scratch:
            raise ValueError('init_module starts an attribute module from a checkpoint; a '
                             'policy trained from scratch (scratch) starts fresh')
        if len(set(self.extra_reward)) != len(self.extra_reward):
            raise ValueError(f'extra_reward names an instance twice: {list(self.extra_reward)}')
        if self.scratch and (self.upstream or self.extra_reward
                             or self.instance not in ('', 'task')):
            raise ValueError('a policy trained from scratch (scratch) takes no upstream '
                             'modules and serves the whole task (no instance, every reward '
                             'term)')


class Sizes(NamedTuple):
    """Sizes derived once from a :class:`TrainConfig`."""

    batch_size: int
    """Samples per iteration: num_envs * num_steps."""
    num_minibatches: int
    """Gradient steps per epoch: batch_size // minibatch_size."""
    num_iterations: int
    """Iterations of the run: total_env_steps // batch_size (at least 1)."""


def derive_sizes(config: TrainConfig) -> Sizes:
    """Compute the batch size, minibatches per epoch and number of iterations."""
    batch_size = config.num_envs * config.num_steps
    return Sizes(
        batch_size=batch_size,
        num_minibatches=batch_size // config.minibatch_size,
        num_iterations=max(1, config.total_env_steps // batch_size),
    )


def config_to_dict(config: TrainConfig) -> dict:
    """Return the config as a JSON-ready dict (tuples become lists)."""
    return {
        key: list(value) if isinstance(value, tuple) else value
        for key, value in dataclasses.asdict(config).items()
    }


def config_from_dict(data: Mapping[str, Any]) -> TrainConfig:
    """Rebuild a config from :func:`config_to_dict` output; unknown keys are an error."""
    fields = {field.name for field in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ValueError(f'unknown TrainConfig fields: {unknown}')
    kwargs: dict[str, Any] = {
        key: tuple(value) if isinstance(value, list) else value for key, value in data.items()
    }
    return TrainConfig(**kwargs)

"""
Training of one CAN module with PPO on a batched ``can_sim`` environment.

The order follows the paper: the base module pi_0 is trained on R_0 alone; attribute module i
is trained on R_0 + R_i on top of frozen upstream modules (which act with their mean), its
compensation weighted by w_i (:func:`~can_policy.model.modules.weight_schedule`) and penalized by
||mu^c||^2; it reads, and adds its compensation to, a_{i-1} clipped to the actuator limits
(``clip_upstream``). Initial states follow the curriculum (:mod:`can_policy.rl.curriculum`).
With ``scratch`` the trainer trains the paper's baseline instead: one monolithic policy, no
upstream, whose input is every instance's S_i (the critic's input) and whose reward is the sum
of all terms.

One iteration:

1. roll out ``num_steps`` steps of ``num_envs`` envs (one batched env step, one policy forward
   per step; values and old log-probs are computed afterwards in one batch each);
2. GAE with separate terminated / truncated (truncation bootstraps from V(final obs));
3. ``num_epochs`` epochs of minibatch PPO: by default (``update_backend='numpy'``) with the
   hand-derived gradients and Adam of :mod:`can_policy.rl.numpy_update`, which also runs the
   rollout's policy and critic forward in numpy; ``'torch'`` is the autograd reference
   (:func:`~can_policy.rl.ppo.ppo_update`). Both draw the same random numbers and agree to float32
   rounding;
4. update the observation normalizers with the rollout (so the rollout and the update saw the
   same normalization), step the curriculum, log a CSV row, checkpoint periodically.

Outputs in the run directory: ``progress.csv``, ``module.safetensors`` + ``module.json`` (the
trained module and its critic), ``state.*`` (the resumable training state), ``training.png``.
A resumed run (``resume=True``) restores weights, optimizer, normalizers, curriculum and random
generators from ``state.*``; episodes in flight at the crash are lost (the envs are reset with
a seed derived from the iteration), so it is not bit-identical to an uninterrupted run.
"""

import csv
import math
from pathlib import Path
import time
from typing import Callable, List, NamedTuple, Optional, Tuple

from can_policy import __version__
from can_policy.model import checkpoint as ckpt
from can_policy.model.gate import default_gate, gate_values, shaping_potential
from can_policy.model.inference import clip_to_limits, gaussian_log_prob
from can_policy.model.modules import (
    AttributeModule, BaseModule, Cascade, GaussianModule, load_module, MonolithicPolicy,
    save_module, ValueNetwork, weight_schedule)
from can_policy.model.spec import BASE_KIND, instance_kind, MONOLITHIC_KIND
from can_policy.rl.config import config_to_dict, derive_sizes, Sizes, TrainConfig
from can_policy.rl.curriculum import make_curriculum
from can_policy.rl.numpy_update import (
    limit_blas_threads, make_fast_update, numpy_ppo_update, NumpyPolicy, NumpyValue,
    upstream_mean_action)
from can_policy.rl.ppo import compute_gae, ppo_update, RolloutBatch, UpdateStats
import numpy as np
import torch

CSV_NAME = 'progress.csv'
MODULE_NAME = 'module'
STATE_NAME = 'state'
PLOT_NAME = 'training.png'


class IterationLog(NamedTuple):
    """One row of ``progress.csv``: what one iteration did."""

    iteration: int
    env_steps: int
    """Environment steps so far, summed over envs."""
    random_level: float
    """Curriculum random level after this iteration."""
    level_increased: bool
    episodes: int
    """Episodes that finished in this iteration."""
    episode_reward: float
    """Mean training reward (R_0, or R_0 + R_i, plus TrainConfig.violation_penalty at each
    violating step) of those episodes, as the curriculum reads it; NaN if none finished."""
    episode_return: float
    """Mean total env reward (all terms) of those episodes."""
    success_rate: float
    queue_mean: float
    """Curriculum queue mean (reverse curriculum: this iteration's success rate)."""
    weight: float
    """w_i of the trained module (1.0 for the base)."""
    learning_rate: float
    policy_loss: float
    value_loss: float
    entropy: float
    penalty: float
    approx_kl: float
    clip_fraction: float
    explained_variance: float
    steps_per_second: float
    """Env steps per wall-clock second of this iteration (rollout and update)."""
    wall_time: float
    """Seconds since the run started (resumed runs continue the count)."""


class TrainResult(NamedTuple):
    """What :func:`train` returns."""

    run_dir: Path
    module_path: Path
    """Stem of the trained module's checkpoint."""
    iterations: int
    env_steps: int
    final_random_level: float
    reached_terminal_level: bool
    final_episode_reward: float
    """Mean training reward of the episodes finished in the last iteration with any."""
    steps_per_second: float
    """Env steps per second over this call's wall time."""
    history: Tuple[IterationLog, ...]


class _Setup(NamedTuple):
    upstream: Optional[Cascade]
    instance: str
    module: GaussianModule
    critic: ValueNetwork
    critic_instances: Tuple[str, ...]
    reward_terms: Tuple[int, ...]


def parse_upstream(entries, instances) -> List[Tuple[str, str]]:
    """
    Turn ``INSTANCE=PATH`` / bare ``PATH`` entries into (instance, path) pairs.

    A bare path serves the next instance of the task (in task order) that no earlier entry
    named.
    """
    pairs = []
    for entry in entries:
        instance, sep, path = entry.partition('=')
        if sep and instance in instances:
            pairs.append((instance, path))
            continue
        used = {inst for inst, _ in pairs}
        free = [inst for inst in instances if inst not in used]
        if not free:
            raise ValueError(f'upstream {entry!r}: every instance of the task is served')
        pairs.append((free[0], entry))
    return pairs


def training_step_reward(terms: np.ndarray, reward_terms, terminated: np.ndarray,
                         truncated: np.ndarray, timeout_penalty: float = 0.0,
                         violation_penalty: float = 0.0):
    """
    Return (reward, terminated, truncated) of one step as the trainer learns from them.

    The reward is the sum of the module's terms (R_0, or R_0 + R_i). ``violation_penalty``
    (TrainConfig.violation_penalty) is added at every step where one of the attribute terms
    (``reward_terms[1:]``) is negative. With a non-zero ``timeout_penalty``
    (TrainConfig.timeout_penalty) an episode that hits its time limit gets that penalty added
    and ends as terminated (not bootstrapped): the timeout is a failure the return must see,
    not a cut of an endless task.
    """
    reward = terms[:, list(reward_terms)].sum(1)
    if violation_penalty and len(reward_terms) > 1:
        reward = reward + violation_penalty * (terms[:, list(reward_terms[1:])] < 0.0).any(1)
    if not timeout_penalty:
        return reward, terminated.copy(), truncated.copy()
    return (reward + timeout_penalty * truncated, terminated | truncated,
            np.zeros_like(truncated))


def _log_std_init(config: TrainConfig, env):
    """Return the initial log-std: a float, or per dimension with ``log_std_per_limit``."""
    if not config.log_std_per_limit:
        return config.log_std_init
    high = np.abs(np.asarray(env.action_high, dtype=np.float64))
    return config.log_std_init + np.log(high / high.max())


def _build_scratch(config: TrainConfig, env) -> _Setup:
    """Build a monolithic policy over every instance's S_i, rewarded with all terms."""
    instances = tuple(env.instances)
    fields = ckpt.whole_state_fields(env)
    module = MonolithicPolicy(
        robot=env.spec.robot, state_fields=fields, action_dim=int(env.action_dim),
        hidden_sizes=config.hidden_sizes, action_scale=config.action_scale,
        log_std_init=_log_std_init(config, env), obs_clip=config.obs_clip,
        name=config.module_name)
    critic = ValueNetwork(fields, config.hidden_sizes, config.obs_clip)
    return _Setup(None, MONOLITHIC_KIND, module, critic, instances,
                  tuple(range(len(env.term_names))))


def _build(config: TrainConfig, env) -> _Setup:
    if config.scratch:
        return _build_scratch(config, env)
    instances = tuple(env.instances)
    pairs = parse_upstream(config.upstream, instances)
    served = [inst for inst, _ in pairs]
    instance = config.instance or next((i for i in instances if i not in served), '')
    if not instance or instance not in instances:
        raise ValueError(f'no instance to train: task {instances}, upstream serves {served}')
    if instance in served:
        raise ValueError(f'instance {instance!r} is served by an upstream module')
    missing = [i for i in instances if i not in served and i != instance]
    if missing:
        raise ValueError(f'instances {missing} of task {env.spec} are served by no module; '
                         'add upstream checkpoints for them')
    if (instance == BASE_KIND) != (not pairs):
        raise ValueError('the base module (reach) is trained without upstream modules; an '
                         'attribute module needs the base upstream')
    upstream = None
    if pairs:
        modules = {}
        stages = []
        for inst, path in pairs:
            key = str(ckpt.checkpoint_stem(path).resolve())
            slot = ckpt.slot_from_env(env, inst)
            if key not in modules:
                modules[key] = load_module(path, slot)
            else:
                ckpt.check_fits(modules[key].spec, slot, path)
            stages.append((modules[key], inst))
        upstream = Cascade(stages).eval()
        for param in upstream.parameters():
            param.requires_grad_(False)
    robot = env.spec.robot
    kind = instance_kind(instance)
    common = {'robot': robot, 'state_fields': tuple(env.state_fields(instance)),
              'action_dim': int(env.action_dim), 'hidden_sizes': config.hidden_sizes,
              'action_scale': config.action_scale, 'log_std_init': _log_std_init(config, env),
              'obs_clip': config.obs_clip, 'name': config.module_name}
    if instance == BASE_KIND:
        module = BaseModule(**common)
    else:
        limits = {}
        if config.clip_upstream:
            limits = {'action_low': tuple(float(v) for v in env.action_low),
                      'action_high': tuple(float(v) for v in env.action_high)}
        gate = (default_gate(kind, common['state_fields'], config.gate_range) if config.gate
                else ())
        module = AttributeModule(kind=kind, **common, **limits, gate=gate)
    # The critic sees the whole state (every instance's S_i): it only serves training.
    critic = ValueNetwork(ckpt.whole_state_fields(env), config.hidden_sizes, config.obs_clip)
    terms = list(env.term_names)
    reward_terms = (terms.index(BASE_KIND),) + (
        (terms.index(instance),) if instance != BASE_KIND else ())
    return _Setup(upstream, instance, module, critic, instances, reward_terms)


class _TorchRollout:
    """The rollout's policy and critic evaluations with the torch modules (reference path)."""

    def __init__(self, setup: _Setup):
        self.setup = setup
        self.std = setup.module.std().detach()

    @torch.no_grad()
    def upstream_action(self, obs) -> np.ndarray:
        return self.setup.upstream.mean_action(
            {inst: torch.from_numpy(obs[inst]).float()
             for inst in self.setup.upstream.instances}).numpy()

    @torch.no_grad()
    def sample(self, x_raw: np.ndarray, generator: torch.Generator):
        module = self.setup.module
        x_norm = module.normalizer(torch.from_numpy(x_raw).float())
        mean = module.mean_from_normalized(x_norm)
        y = mean + self.std * torch.randn(mean.shape, generator=generator)
        return x_norm.numpy(), y.numpy()

    @torch.no_grad()
    def critic_inputs(self, raw: np.ndarray) -> np.ndarray:
        return self.setup.critic.normalizer(torch.from_numpy(raw).float()).numpy()

    @torch.no_grad()
    def values(self, x_norm: np.ndarray) -> np.ndarray:
        return self.setup.critic(torch.from_numpy(x_norm)).numpy()

    @torch.no_grad()
    def log_probs(self, x_norm: np.ndarray, y: np.ndarray) -> np.ndarray:
        _, log_prob = self.setup.module.log_prob_from_normalized(
            torch.from_numpy(x_norm), torch.from_numpy(y))
        return log_prob.numpy()


class _NumpyRollout:
    """The same evaluations in float32 numpy (the fast backend; same expressions and noise)."""

    def __init__(self, setup: _Setup, upstream):
        self.actor = NumpyPolicy(setup.module)
        self.critic = NumpyValue(setup.critic)
        self.upstream = upstream
        self.log_std = setup.module.log_std.detach().numpy()
        self.scale = setup.module.spec.action_scale

    def upstream_action(self, obs) -> np.ndarray:
        return upstream_mean_action(self.upstream, obs)

    def sample(self, x_raw: np.ndarray, generator: torch.Generator):
        x_norm = self.actor.normalize(x_raw)
        mean = self.actor.mean(x_norm)
        noise = torch.randn(mean.shape, generator=generator).numpy()
        return x_norm, mean + self.actor.std * noise

    def critic_inputs(self, raw: np.ndarray) -> np.ndarray:
        return self.critic.normalize(raw)

    def values(self, x_norm: np.ndarray) -> np.ndarray:
        return self.critic(x_norm)

    def log_probs(self, x_norm: np.ndarray, y: np.ndarray) -> np.ndarray:
        return gaussian_log_prob(y, self.actor.mean(x_norm), self.log_std, self.scale)


def _make_optimizer(params, config: TrainConfig) -> torch.optim.Optimizer:
    try:
        return torch.optim.Adam(params, lr=config.learning_rate, eps=config.adam_eps,
                                fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=config.learning_rate, eps=config.adam_eps)


def _env_seed(seed: int, iteration: int) -> int:
    return int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0])


def run_dir_for(config: TrainConfig) -> Path:
    """Return the run directory of ``config``."""
    name = config.run_name
    if not name:
        instance = config.instance or ('scratch' if config.scratch else
                                       'reach' if not config.upstream else 'attr')
        name = f'{config.task.replace(":", "_").replace("+", "-")}_{instance}_s{config.seed}'
    return Path(config.out_dir) / name


def _save_state(path: Path, setup: _Setup, optimizer, generator, rng, curriculum,
                iteration: int, env_steps: int, wall_time: float, config: TrainConfig,
                last_reward: float) -> None:
    tensors = {f'policy.{k}': v.detach().numpy().copy()
               for k, v in setup.module.state_dict().items()}
    tensors.update({f'critic.{k}': v.detach().numpy().copy()
                    for k, v in setup.critic.state_dict().items()})
    opt = optimizer.state_dict()
    for index, state in opt['state'].items():
        for key, value in state.items():
            tensors[f'optim.{index}.{key}'] = value.detach().numpy().copy()
    tensors['rng.torch'] = generator.get_state().numpy().copy()
    groups = [{k: (list(v) if isinstance(v, tuple) else v) for k, v in group.items()}
              for group in opt['param_groups']]
    metadata = {
        'format': ckpt.TRAINING_STATE_FORMAT, 'version': __version__,
        'iteration': iteration, 'env_steps': env_steps, 'wall_time': wall_time,
        'last_reward': None if math.isnan(last_reward) else last_reward,
        'config': config_to_dict(config), 'module': setup.module.spec.to_json(),
        'curriculum': curriculum.state_dict(), 'numpy_rng': rng.bit_generator.state,
        'optimizer_groups': groups,
    }
    ckpt.write_checkpoint(path, tensors, metadata)


def _load_state(path: Path, setup: _Setup, optimizer, generator, rng, curriculum):
    data = ckpt.read_checkpoint(path, ckpt.TRAINING_STATE_FORMAT)
    meta, tensors = data.metadata, data.tensors
    if meta['module'] != setup.module.spec.to_json():
        raise ckpt.CheckpointMismatch(
            f'{path}: the saved module {meta["module"]} is not the one this config builds '
            f'{setup.module.spec.to_json()}', ())

    def state_of(prefix, module):
        return {k: torch.from_numpy(np.array(tensors[prefix + k])).to(v.dtype)
                for k, v in module.state_dict().items()}

    setup.module.load_state_dict(state_of('policy.', setup.module))
    setup.critic.load_state_dict(state_of('critic.', setup.critic))
    opt_state = {}
    for name, value in tensors.items():
        if name.startswith('optim.'):
            _, index, key = name.split('.', 2)
            opt_state.setdefault(int(index), {})[key] = torch.from_numpy(np.array(value))
    optimizer.load_state_dict({'state': opt_state, 'param_groups': meta['optimizer_groups']})
    generator.set_state(torch.from_numpy(np.array(tensors['rng.torch'])))
    rng.bit_generator.state = meta['numpy_rng']
    curriculum.load_state_dict(meta['curriculum'])
    last = meta.get('last_reward')
    return (int(meta['iteration']), int(meta['env_steps']), float(meta['wall_time']),
            float('nan') if last is None else float(last))


def _read_history(csv_path: Path, upto_iteration: int) -> List[IterationLog]:
    if not csv_path.is_file():
        return []
    rows = []
    with open(csv_path, newline='') as stream:
        for row in csv.DictReader(stream):
            values = []
            for name, kind in IterationLog.__annotations__.items():
                text = row[name]
                values.append(text == 'True' if kind is bool else kind(float(text)))
            log = IterationLog(*values)
            if log.iteration < upto_iteration:
                rows.append(log)
    return rows


def _write_history(csv_path: Path, rows: List[IterationLog]) -> None:
    with open(csv_path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(IterationLog._fields)
        writer.writerows(rows)


def plot_history(rows, path: Path) -> None:
    """Plot episode reward and random level against env steps (the paper's Fig. 4)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    steps = [r.env_steps for r in rows]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    top.plot(steps, [r.episode_reward for r in rows])
    top.set_ylabel('episode reward')
    bottom.plot(steps, [r.random_level for r in rows], color='tab:orange')
    bottom.set_ylabel('random level')
    bottom.set_xlabel('env steps')
    bottom.set_ylim(0.0, 1.05)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _open_tensorboard(config: TrainConfig, run_dir: Path):
    if not config.tensorboard:
        return None
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir / 'tb'))


def _concat_obs(obs, instances):
    return np.concatenate([obs[inst] for inst in instances], axis=1)


def train(config: TrainConfig, resume: bool = False,
          env_factory: Optional[Callable[[str, int], object]] = None) -> TrainResult:
    """
    Train the module that ``config`` describes; return a :class:`TrainResult`.

    ``env_factory(task, num_envs)`` builds the batched env (default ``can_sim.make_env``).
    With ``resume`` the run continues from ``state.*`` in the run directory when it exists.
    """
    torch.set_num_threads(config.torch_threads)
    limit_blas_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    if env_factory is None:
        import can_sim
        env_factory = can_sim.make_env
    env = env_factory(config.task, config.num_envs)
    sizes: Sizes = derive_sizes(config)
    setup = _build(config, env)
    module, critic = setup.module, setup.critic
    generator = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    curriculum = make_curriculum(config)
    fast = config.update_backend == 'numpy'
    if fast:
        kernel, optimizer = make_fast_update(module, critic, config)
        upstream_numpy = [(NumpyPolicy(m), inst) for m, inst in setup.upstream.stages
                          ] if setup.upstream is not None else []
    else:
        optimizer = _make_optimizer(list(module.parameters()) + list(critic.parameters()),
                                    config)

    run_dir = run_dir_for(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    csv_path = run_dir / CSV_NAME
    start_iteration, env_steps, wall_offset = 0, 0, 0.0
    last_reward = float('nan')
    state_path = run_dir / STATE_NAME
    if resume and (run_dir / (STATE_NAME + ckpt.METADATA_SUFFIX)).is_file():
        start_iteration, env_steps, wall_offset, last_reward = _load_state(
            state_path, setup, optimizer, generator, rng, curriculum)
    history = _read_history(csv_path, start_iteration) if start_iteration else []
    _write_history(csv_path, history)
    tb = _open_tensorboard(config, run_dir)

    n, t_len = config.num_envs, config.num_steps
    a_dim = int(env.action_dim)
    d_in = module.spec.input_dim
    d_c = len(critic.fields)
    needed = setup.critic_instances
    actor_raw = np.zeros((t_len, n, d_in))
    actor_norm = np.zeros((t_len, n, d_in), np.float32)
    outputs = np.zeros((t_len, n, a_dim), np.float32)
    critic_raw = np.zeros((t_len, n, d_c))
    next_critic_raw = np.zeros((t_len, n, d_c))
    rewards = np.zeros((t_len, n))
    terminated = np.zeros((t_len, n), bool)
    truncated = np.zeros((t_len, n), bool)

    start_levels = curriculum.levels(n, rng)
    env.reset(seed=_env_seed(config.seed, start_iteration),
              random_level=float(start_levels[0]) if np.ptp(start_levels) == 0 else 0.0)
    if np.ptp(start_levels) != 0:
        env.reset_envs(np.ones(n, bool), start_levels)
    obs = {inst: env.observe(inst) for inst in needed}
    ep_reward = np.zeros(n)
    ep_return = np.zeros(n)
    reward_terms = list(setup.reward_terms)
    is_attr = module.spec.is_attribute
    scratch = config.scratch
    timeout_penalty = float(config.timeout_penalty)
    violation_penalty = float(config.violation_penalty)
    shaping = float(config.shaping) if is_attr else 0.0
    terminal_iterations = 0
    bar = None
    if config.progress:
        from tqdm import tqdm
        bar = tqdm(total=sizes.num_iterations * sizes.batch_size, initial=env_steps,
                   unit='step', unit_scale=True, dynamic_ncols=True)
    run_start = time.perf_counter()
    steps_this_call = 0
    iteration = start_iteration
    for iteration in range(start_iteration, sizes.num_iterations):
        iter_start = time.perf_counter()
        weight = weight_schedule(iteration, config.weight_initial, config.weight_final,
                                 config.weight_ramp_iterations) if is_attr else 1.0
        if is_attr:
            module.set_weight(weight)
        lr = config.learning_rate
        if config.anneal_lr:
            lr *= 1.0 - iteration / sizes.num_iterations
            for group in optimizer.param_groups:
                group['lr'] = lr
        finished_reward, finished_return, finished_success = [], [], []
        policy = (_NumpyRollout(setup, upstream_numpy) if fast else _TorchRollout(setup))

        # 1. Rollout.
        for t in range(t_len):
            critic_raw[t] = _concat_obs(obs, needed)
            # A monolithic policy reads the whole state, which is the critic's input.
            state = critic_raw[t] if scratch else obs[setup.instance]
            if is_attr:
                a_prev = clip_to_limits(module.spec, policy.upstream_action(obs))
                actor_raw[t, :, :state.shape[1]] = state
                actor_raw[t, :, state.shape[1]:] = a_prev
            else:
                actor_raw[t] = state
            actor_norm[t], outputs[t] = policy.sample(actor_raw[t], generator)
            if is_attr:
                # a_i = clip(a_{i-1}) + w_i g_i(s_i) a^c_i (can_policy.model.gate).
                gate = gate_values(module.spec, state)[:, None]
                action = a_prev + weight * gate * outputs[t]
            else:
                action = outputs[t]
            result = env.step(action.astype(np.float64))
            # What the curriculum reads: R_0 (+ R_i) and the violation penalty, without the
            # timeout penalty and the shaping (which sum to 0 over an episode).
            step_reward = training_step_reward(result.terms, reward_terms, result.terminated,
                                               result.truncated, 0.0, violation_penalty)[0]
            rewards[t], terminated[t], truncated[t] = training_step_reward(
                result.terms, reward_terms, result.terminated, result.truncated,
                timeout_penalty, violation_penalty)
            obs = {inst: env.observe(inst) for inst in needed}
            if shaping:
                # Potential-based shaping; the potential of a terminal state is 0.
                phi_next = np.where(terminated[t], 0.0,
                                    shaping_potential(module.spec, obs[setup.instance]))
                rewards[t] += shaping * (config.gamma * phi_next
                                         - shaping_potential(module.spec, state))
            next_critic_raw[t] = _concat_obs(obs, needed)
            ep_reward += step_reward
            ep_return += result.reward
            done = result.terminated | result.truncated
            if done.any():
                finished_reward.extend(ep_reward[done])
                finished_return.extend(ep_return[done])
                finished_success.extend(result.success[done])
                curriculum.record(ep_reward[done], result.success[done], start_levels[done])
                ep_reward[done] = 0.0
                ep_return[done] = 0.0
                start_levels[done] = curriculum.levels(int(done.sum()), rng)
                env.reset_envs(done, start_levels)
                obs = {inst: env.observe(inst) for inst in needed}

        # 2. Values, old log-probs, GAE.
        both = policy.critic_inputs(
            np.concatenate([critic_raw, next_critic_raw]).reshape(-1, d_c))
        all_values = policy.values(both).reshape(2 * t_len, n).astype(np.float64)
        values, next_values = all_values[:t_len], all_values[t_len:]
        flat_x = actor_norm.reshape(-1, d_in)
        flat_y = outputs.reshape(-1, a_dim)
        old_log_probs = policy.log_probs(flat_x, flat_y)
        gae = compute_gae(rewards, values, next_values, terminated, truncated,
                          config.gamma, config.gae_lambda)
        batch = RolloutBatch(
            actor_inputs=torch.from_numpy(flat_x), outputs=torch.from_numpy(flat_y),
            log_probs=torch.from_numpy(old_log_probs),
            critic_inputs=torch.from_numpy(both[:t_len * n]),
            values=torch.from_numpy(values.reshape(-1)).float(),
            advantages=torch.from_numpy(gae.advantages.reshape(-1)).float(),
            returns=torch.from_numpy(gae.returns.reshape(-1)).float())

        # 3. PPO update.
        if fast:
            stats: UpdateStats = numpy_ppo_update(kernel, optimizer, batch, config, sizes,
                                                  generator)
        else:
            stats = ppo_update(module, critic, optimizer, batch, config, sizes, generator)

        # 4. Normalizers, curriculum, logs, checkpoints.
        module.normalizer.update(actor_raw.reshape(-1, d_in), config.norm_max_count,
                                 config.norm_min_var)
        critic.normalizer.update(critic_raw.reshape(-1, d_c), config.norm_max_count,
                                 config.norm_min_var)
        cur = curriculum.step()
        env_steps += sizes.batch_size
        steps_this_call += sizes.batch_size
        now = time.perf_counter()
        episodes = len(finished_reward)
        if episodes:
            last_reward = float(np.mean(finished_reward))
        log = IterationLog(
            iteration=iteration, env_steps=env_steps, random_level=cur.random_level,
            level_increased=cur.increased, episodes=episodes,
            episode_reward=float(np.mean(finished_reward)) if episodes else float('nan'),
            episode_return=float(np.mean(finished_return)) if episodes else float('nan'),
            success_rate=float(np.mean(finished_success)) if episodes else float('nan'),
            queue_mean=cur.queue_mean, weight=weight, learning_rate=lr,
            policy_loss=stats.policy_loss, value_loss=stats.value_loss, entropy=stats.entropy,
            penalty=stats.penalty, approx_kl=stats.approx_kl,
            clip_fraction=stats.clip_fraction, explained_variance=stats.explained_variance,
            steps_per_second=sizes.batch_size / (now - iter_start),
            wall_time=wall_offset + now - run_start)
        history.append(log)
        with open(csv_path, 'a', newline='') as stream:
            csv.writer(stream).writerow(log)
        if tb is not None:
            for name, value in log._asdict().items():
                if name not in ('iteration', 'env_steps'):
                    tb.add_scalar(f'train/{name}', float(value), env_steps)
        if bar is not None:
            bar.update(sizes.batch_size)
            bar.set_postfix(level=f'{cur.random_level:.3f}', reward=f'{last_reward:.2f}',
                            sps=f'{log.steps_per_second:.0f}', refresh=False)
        if cur.at_terminal:
            terminal_iterations += 1
        stop = 0 <= config.stop_after_terminal < terminal_iterations
        if (iteration + 1) % config.checkpoint_every == 0 or stop:
            _save_state(state_path, setup, optimizer, generator, rng, curriculum,
                        iteration + 1, env_steps, log.wall_time, config, last_reward)
        if stop:
            break
    if bar is not None:
        bar.close()
    if tb is not None:
        tb.close()
    final_iteration = history[-1].iteration + 1 if history else start_iteration
    _save_state(state_path, setup, optimizer, generator, rng, curriculum, final_iteration,
                env_steps, history[-1].wall_time if history else wall_offset, config,
                last_reward)
    final_level = history[-1].random_level if history else float('nan')
    reached = terminal_iterations > 0
    summary = {
        'task': config.task, 'instance': setup.instance, 'iterations': final_iteration,
        'env_steps': env_steps, 'final_random_level': final_level,
        'reached_terminal_level': reached,
        'final_episode_reward': None if math.isnan(last_reward) else last_reward,
        'upstream': [list(p) for p in parse_upstream(config.upstream, setup.critic_instances)],
    }
    module_path = save_module(module, run_dir / MODULE_NAME, config=config_to_dict(config),
                              training=summary, critic=critic)
    if config.plot and history:
        plot_history(history, run_dir / PLOT_NAME)
    elapsed = time.perf_counter() - run_start
    return TrainResult(run_dir, module_path, final_iteration, env_steps, final_level, reached,
                       last_reward, steps_this_call / max(elapsed, 1e-9), tuple(history))

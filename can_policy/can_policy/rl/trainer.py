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

One iteration (:func:`train`), in the paper's order:

1. roll out ``num_steps`` steps of ``num_envs`` envs
   (:func:`~can_policy.rl.rollout.collect_rollout`: one batched env step, one policy forward
   per step);
2. the batch (:func:`~can_policy.rl.rollout.rollout_batch`): values and old log-probs in one
   batch each, GAE with separate terminated / truncated (truncation bootstraps from V(final
   obs));
3. ``num_epochs`` epochs of minibatch PPO (:class:`PPOUpdate`): by default
   (``update_backend='numpy'``) with the hand-derived gradients and Adam of
   :mod:`can_policy.rl.numpy_update`, which also runs the rollout's policy and critic forward
   in numpy; ``'torch'`` is the autograd reference (:func:`~can_policy.rl.ppo.ppo_update`).
   Both draw the same random numbers and agree to float32 rounding;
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
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Optional

from can_policy import __version__
from can_policy.model import checkpoint as ckpt
from can_policy.model.gate import default_gate
from can_policy.model.modules import (
    AttributeModule, BaseModule, Cascade, GaussianModule, load_module, MonolithicPolicy,
    save_module, ValueNetwork, weight_schedule)
from can_policy.model.spec import BASE_KIND, instance_kind, MONOLITHIC_KIND
from can_policy.rl.config import config_to_dict, derive_sizes, Sizes, TrainConfig
from can_policy.rl.curriculum import make_curriculum
from can_policy.rl.numpy_update import (
    limit_blas_threads, make_fast_update, numpy_ppo_update, NumpyPolicy)
from can_policy.rl.ppo import ppo_update, RolloutBatch, UpdateStats
from can_policy.rl.rollout import (
    collect_rollout, EpisodeState, Learner, NumpyRolloutPolicy, observe, rollout_batch,
    RolloutBuffers, RolloutPolicy, TorchRolloutPolicy)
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
    history: tuple[IterationLog, ...]


class TrainingInterrupted(KeyboardInterrupt):
    """
    Ctrl-C stopped :func:`train` at an iteration boundary, after it wrote everything.

    The resumable state, the module, the log and the plot are those of the last finished
    iteration; ``result`` is what :func:`train` would have returned.
    """

    def __init__(self, result: TrainResult) -> None:
        super().__init__(f'interrupted after iteration {result.iterations}')
        self.result = result


class _StopRequest:
    """Set by the first Ctrl-C during :func:`train`; a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False

    def on_sigint(self, signum, frame) -> None:
        """Ask the loop to stop after the iteration in progress (KeyboardInterrupt if asked)."""
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print('can_train: Ctrl-C: stopping after this iteration, then writing the state, '
              'the module and the plot (Ctrl-C again to abort at once)', file=sys.stderr,
              flush=True)


def _until_interrupted(iterations: Iterable[int], stop: _StopRequest) -> Iterator[int]:
    """
    Yield ``iterations`` until Ctrl-C asks to stop; SIGINT is caught only meanwhile.

    A KeyboardInterrupt in the middle of an iteration used to leave a half-updated module
    and only the last periodic state (issue 14); now the loop ends between two iterations.
    Only the main thread can take signals, so elsewhere Ctrl-C behaves as before.
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, stop.on_sigint)
    try:
        for iteration in iterations:
            if stop.requested:
                return
            yield iteration
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def parse_upstream(entries, instances) -> list[tuple[str, str]]:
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


def _log_std_init(config: TrainConfig, env):
    """Return the initial log-std: a float, or per dimension with ``log_std_per_limit``."""
    if not config.log_std_per_limit:
        return config.log_std_init
    high = np.abs(np.asarray(env.action_high, dtype=np.float64))
    return config.log_std_init + np.log(high / high.max())


def _build_scratch(config: TrainConfig, env) -> Learner:
    """Build a monolithic policy over every instance's S_i, rewarded with all terms."""
    instances = tuple(env.instances)
    fields = ckpt.whole_state_fields(env)
    module = MonolithicPolicy(
        robot=env.spec.robot, state_fields=fields, action_dim=int(env.action_dim),
        hidden_sizes=config.hidden_sizes, action_scale=config.action_scale,
        log_std_init=_log_std_init(config, env), obs_clip=config.obs_clip,
        name=config.module_name)
    critic = ValueNetwork(fields, config.hidden_sizes, config.obs_clip)
    return Learner(None, MONOLITHIC_KIND, module, critic, instances,
                   tuple(range(len(env.term_names))))


def build_learner(config: TrainConfig, env) -> Learner:
    """
    Build what ``config`` trains on ``env``: the module, its critic and the frozen upstream.

    The upstream checkpoints are loaded and checked against the task's slots; raises
    ValueError or CheckpointError naming what does not fit.
    """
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
    unserved = [i for i in config.extra_reward if i not in served or i == BASE_KIND]
    if unserved:
        raise ValueError(f'extra_reward {unserved}: not attribute instances served by an '
                         f'upstream module (upstream serves {served})')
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
    common: dict[str, Any] = {
        'robot': robot, 'state_fields': tuple(env.state_fields(instance)),
        'action_dim': int(env.action_dim), 'hidden_sizes': config.hidden_sizes,
        'action_scale': config.action_scale, 'log_std_init': _log_std_init(config, env),
        'obs_clip': config.obs_clip, 'name': config.module_name}
    module: GaussianModule
    if instance == BASE_KIND:
        if config.init_module:
            raise ValueError('init_module starts an attribute module; the base trains fresh')
        module = BaseModule(**common)
    else:
        limits: dict[str, Any] = {}
        if config.clip_upstream:
            limits = {'action_low': tuple(float(v) for v in env.action_low),
                      'action_high': tuple(float(v) for v in env.action_high)}
        gate = (default_gate(kind, common['state_fields'], config.gate_range) if config.gate
                else ())
        module = AttributeModule(kind=kind, **common, **limits, gate=gate)
        if config.init_module:
            module = load_module(config.init_module, ckpt.slot_from_env(env, instance))
            if not module.spec.is_attribute or module.spec.kind != kind:
                raise ValueError(f'init_module {config.init_module}: a {module.spec.kind} '
                                 f'module, not a {kind} attribute module')
    # The critic sees the whole state (every instance's S_i): it only serves training.
    critic = ValueNetwork(ckpt.whole_state_fields(env), config.hidden_sizes, config.obs_clip)
    terms = list(env.term_names)
    reward_terms = (terms.index(BASE_KIND),) + (
        (terms.index(instance),) if instance != BASE_KIND else ()) + tuple(
        terms.index(i) for i in config.extra_reward)
    return Learner(upstream, instance, module, critic, instances, reward_terms)


def make_optimizer(params, config: TrainConfig) -> torch.optim.Optimizer:
    """Return the torch Adam of the reference backend (fused where this torch has it)."""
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


def _save_state(path: Path, setup: Learner, optimizer, generator, rng, curriculum,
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


def _load_state(path: Path, setup: Learner, optimizer, generator, rng, curriculum):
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
    opt_state: dict[int, dict[str, torch.Tensor]] = {}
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


def _read_history(csv_path: Path, upto_iteration: int) -> list[IterationLog]:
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


def _write_history(csv_path: Path, rows: list[IterationLog]) -> None:
    with open(csv_path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(IterationLog._fields)
        writer.writerows(rows)


def plot_history(rows, path: Path, config: Optional[TrainConfig] = None) -> None:
    """
    Plot episode reward and random level against env steps (the paper's Fig. 4).

    With ``config``: a title (module, task, instance, when the terminal level was reached) and
    the curriculum's reward threshold and terminal level as dashed lines.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    steps = [r.env_steps for r in rows]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.4))
    top.plot(steps, [r.episode_reward for r in rows], label='episode reward')
    top.set_ylabel('episode reward')
    bottom.plot(steps, [r.random_level for r in rows], color='tab:orange', label='random level')
    bottom.set_ylabel('random level')
    bottom.set_xlabel('env steps')
    bottom.set_ylim(0.0, 1.05)
    if config is not None:
        top.axhline(config.reward_threshold, ls='--', color='0.4',
                    label=f'curriculum threshold {config.reward_threshold:g}')
        bottom.axhline(config.terminal_random_level, ls='--', color='0.4',
                       label=f'terminal level {config.terminal_random_level:g}')
        top.legend(loc='lower right', fontsize=8)
        bottom.legend(loc='lower right', fontsize=8)
        reached = next((r.env_steps for r in rows
                        if r.random_level >= config.terminal_random_level - 1e-9), None)
        when = f'terminal level at {reached:,} env steps' if reached is not None \
            else 'terminal level not reached'
        name = config.module_name or config.run_name or 'module'
        instance = config.instance or ('reach' if not config.upstream else 'first unserved')
        fig.suptitle(f'{name}: {config.task} (instance {instance})\n'
                     f'{config.curriculum} curriculum; {when}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _open_tensorboard(config: TrainConfig, run_dir: Path):
    if not config.tensorboard:
        return None
    # TrainConfig refused tensorboard=True without the package: this import succeeds.
    from torch.utils.tensorboard import SummaryWriter
    print(f'TensorBoard scalars in {run_dir / "tb"} (tensorboard --logdir {run_dir.parent})',
          flush=True)
    return SummaryWriter(str(run_dir / 'tb'))


class PPOUpdate:
    """
    Step 3 of an iteration: ``num_epochs`` epochs of minibatch PPO on the config's backend.

    ``update_backend='numpy'`` (the default) runs the hand-derived gradients and flat Adam of
    :mod:`can_policy.rl.numpy_update`; ``'torch'`` the autograd reference
    (:func:`~can_policy.rl.ppo.ppo_update`). Both draw the same permutations from the
    generator and agree to float32 rounding. The trainer and training from bags both update
    through this.
    """

    def __init__(self, module: GaussianModule, critic: ValueNetwork, config: TrainConfig):
        """Build the optimizer (and the numpy kernel) over ``module`` and ``critic``."""
        self.module = module
        self.critic = critic
        self.config = config
        self.numpy = config.update_backend == 'numpy'
        self.optimizer: Any  # FlatAdam (numpy) or torch.optim.Adam (torch): the same interface
        if self.numpy:
            self.kernel, self.optimizer = make_fast_update(module, critic, config)
        else:
            self.optimizer = make_optimizer(
                list(module.parameters()) + list(critic.parameters()), config)

    def set_learning_rate(self, lr: float) -> None:
        """Set the learning rate of the next update."""
        for group in self.optimizer.param_groups:
            group['lr'] = lr

    def __call__(self, batch: RolloutBatch, sizes: Sizes, generator: torch.Generator,
                 actor: bool = True) -> UpdateStats:
        """Update the module (unless not ``actor``) and the critic on ``batch``; the losses."""
        if self.numpy:
            return numpy_ppo_update(self.kernel, self.optimizer, batch, self.config, sizes,
                                    generator, actor)
        return ppo_update(self.module, self.critic, self.optimizer, batch, self.config, sizes,
                          generator, actor)


class _RunLog:
    """The run directory's logs: progress.csv, the history, TensorBoard and the progress bar."""

    def __init__(self, config: TrainConfig, run_dir: Path, history: list[IterationLog],
                 env_steps: int, sizes: Sizes):
        self.csv_path = run_dir / CSV_NAME
        self.history = history
        _write_history(self.csv_path, history)
        self.tb = _open_tensorboard(config, run_dir)
        self.bar = None
        if config.progress:
            from tqdm import tqdm
            self.bar = tqdm(total=sizes.num_iterations * sizes.batch_size, initial=env_steps,
                            unit='step', unit_scale=True, dynamic_ncols=True)

    def record(self, log: IterationLog, steps: int, last_reward: float) -> None:
        self.history.append(log)
        with open(self.csv_path, 'a', newline='') as stream:
            csv.writer(stream).writerow(log)
        if self.tb is not None:
            for name, value in log._asdict().items():
                if name not in ('iteration', 'env_steps'):
                    self.tb.add_scalar(f'train/{name}', float(value), log.env_steps)
        if self.bar is not None:
            self.bar.update(steps)
            self.bar.set_postfix(level=f'{log.random_level:.3f}', reward=f'{last_reward:.2f}',
                                 sps=f'{log.steps_per_second:.0f}', refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.tb is not None:
            self.tb.close()


def _start_episodes(env, learner: Learner, config: TrainConfig, curriculum,
                    rng: np.random.Generator, iteration: int) -> EpisodeState:
    """Reset every env at the curriculum's levels (seeded by the iteration, for resumes)."""
    start_levels = curriculum.levels(config.num_envs, rng)
    env.reset(seed=_env_seed(config.seed, iteration),
              random_level=float(start_levels[0]) if np.ptp(start_levels) == 0 else 0.0)
    if np.ptp(start_levels) != 0:
        env.reset_envs(np.ones(config.num_envs, bool), start_levels)
    return EpisodeState(observe(env, learner.critic_instances), start_levels,
                        np.zeros(config.num_envs), np.zeros(config.num_envs))


def _compensation_weight(module: GaussianModule, iteration: int, config: TrainConfig) -> float:
    """Set and return w_i of this iteration (1.0 for a module without compensation)."""
    if not module.spec.is_attribute:
        return 1.0
    weight = weight_schedule(iteration, config.weight_initial, config.weight_final,
                             config.weight_ramp_iterations)
    module.set_weight(weight)
    return weight


def _learning_rate(update: PPOUpdate, iteration: int, config: TrainConfig,
                   sizes: Sizes) -> float:
    """Set and return this iteration's learning rate (linearly annealed with anneal_lr)."""
    lr = config.learning_rate
    if config.anneal_lr:
        lr *= 1.0 - iteration / sizes.num_iterations
        update.set_learning_rate(lr)
    return lr


def _update_normalizers(learner: Learner, buffers: RolloutBuffers, config: TrainConfig,
                        actor: bool = True) -> None:
    """Fold the rollout into the running normalizers (the module's if ``actor``)."""
    module, critic = learner.module, learner.critic
    if actor:
        module.normalizer.update(buffers.actor_raw.reshape(-1, module.spec.input_dim),
                                 config.norm_max_count, config.norm_min_var)
    critic.normalizer.update(buffers.critic_raw.reshape(-1, len(critic.fields)),
                             config.norm_max_count, config.norm_min_var)


def _mean(values: list) -> float:
    return float(np.mean(values)) if values else float('nan')


def train(config: TrainConfig, resume: bool = False,
          env_factory: Optional[Callable[[str, int], Any]] = None) -> TrainResult:
    """
    Train the module that ``config`` describes; return a :class:`TrainResult`.

    ``env_factory(task, num_envs)`` builds the batched env (default ``can_sim.make_env``).
    With ``resume`` the run continues from ``state.*`` in the run directory when it exists.
    Each iteration reads as the paper's: the weight w_i and learning rate, 1. the rollout,
    2. the batch (values, GAE), 3. the PPO update, 4. normalizers, curriculum, logs.
    """
    torch.set_num_threads(config.torch_threads)
    limit_blas_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    if env_factory is None:
        import can_sim
        env_factory = can_sim.make_env
    env = env_factory(config.task, config.num_envs)
    sizes: Sizes = derive_sizes(config)
    learner = build_learner(config, env)
    module, critic = learner.module, learner.critic
    generator = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    curriculum = make_curriculum(config)
    update = PPOUpdate(module, critic, config)
    # The frozen upstream's numpy view is built once: its weights and normalizers never change.
    upstream_numpy = [(NumpyPolicy(m), inst) for m, inst in learner.upstream.stages
                      ] if update.numpy and learner.upstream is not None else []

    run_dir = run_dir_for(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    start_iteration, env_steps, wall_offset = 0, 0, 0.0
    last_reward = float('nan')
    state_path = run_dir / STATE_NAME
    if resume and (run_dir / (STATE_NAME + ckpt.METADATA_SUFFIX)).is_file():
        start_iteration, env_steps, wall_offset, last_reward = _load_state(
            state_path, learner, update.optimizer, generator, rng, curriculum)
    history = _read_history(run_dir / CSV_NAME, start_iteration) if start_iteration else []
    logs = _RunLog(config, run_dir, history, env_steps, sizes)

    buffers = RolloutBuffers.zeros(config.num_steps, config.num_envs, module.spec.input_dim,
                                   int(env.action_dim), len(critic.fields))
    episodes = _start_episodes(env, learner, config, curriculum, rng, start_iteration)
    terminal_iterations = 0
    run_start = time.perf_counter()
    steps_this_call = 0
    stop_request = _StopRequest()
    for iteration in _until_interrupted(range(start_iteration, sizes.num_iterations),
                                        stop_request):
        iter_start = time.perf_counter()
        weight = _compensation_weight(module, iteration, config)
        lr = _learning_rate(update, iteration, config, sizes)
        policy: RolloutPolicy = (NumpyRolloutPolicy(learner, upstream_numpy) if update.numpy
                                 else TorchRolloutPolicy(learner))

        # 1. Rollout.
        finished = collect_rollout(env, learner, policy, weight, buffers, episodes, generator,
                                   curriculum, rng, config)
        # 2. Values, old log-probs, GAE.
        batch = rollout_batch(policy, buffers, config)
        # 3. PPO update (of the critic alone in the first critic_warmup_iterations).
        actor = iteration >= config.critic_warmup_iterations
        stats = update(batch, sizes, generator, actor)
        # 4. Normalizers, curriculum, logs, checkpoints.
        _update_normalizers(learner, buffers, config, actor)
        cur = curriculum.step()
        env_steps += sizes.batch_size
        steps_this_call += sizes.batch_size
        now = time.perf_counter()
        if finished.reward:
            last_reward = _mean(finished.reward)
        log = IterationLog(
            iteration=iteration, env_steps=env_steps, random_level=cur.random_level,
            level_increased=cur.increased, episodes=len(finished.reward),
            episode_reward=_mean(finished.reward), episode_return=_mean(finished.total),
            success_rate=_mean(finished.success), queue_mean=cur.queue_mean, weight=weight,
            learning_rate=lr, policy_loss=stats.policy_loss, value_loss=stats.value_loss,
            entropy=stats.entropy, penalty=stats.penalty, approx_kl=stats.approx_kl,
            clip_fraction=stats.clip_fraction, explained_variance=stats.explained_variance,
            steps_per_second=sizes.batch_size / (now - iter_start),
            wall_time=wall_offset + now - run_start)
        logs.record(log, sizes.batch_size, last_reward)
        if cur.at_terminal:
            terminal_iterations += 1
        stop = 0 <= config.stop_after_terminal < terminal_iterations
        if (iteration + 1) % config.checkpoint_every == 0 or stop:
            _save_state(state_path, learner, update.optimizer, generator, rng, curriculum,
                        iteration + 1, env_steps, log.wall_time, config, last_reward)
        if stop:
            break
    logs.close()
    result = _finish(config, learner, update, logs.history, run_dir, state_path, generator, rng,
                     curriculum, start_iteration, env_steps, wall_offset, last_reward,
                     terminal_iterations > 0, steps_this_call / max(
                         time.perf_counter() - run_start, 1e-9), stop_request.requested)
    if stop_request.requested:
        raise TrainingInterrupted(result)
    return result


def _finish(config: TrainConfig, learner: Learner, update: PPOUpdate,
            history: list[IterationLog], run_dir: Path, state_path: Path, generator, rng,
            curriculum, start_iteration: int, env_steps: int, wall_offset: float,
            last_reward: float, reached: bool, steps_per_second: float,
            interrupted: bool = False) -> TrainResult:
    """Save the final training state, the module with its critic, and the plot."""
    final_iteration = history[-1].iteration + 1 if history else start_iteration
    _save_state(state_path, learner, update.optimizer, generator, rng, curriculum,
                final_iteration, env_steps, history[-1].wall_time if history else wall_offset,
                config, last_reward)
    final_level = history[-1].random_level if history else float('nan')
    summary = {
        'task': config.task, 'instance': learner.instance, 'iterations': final_iteration,
        'env_steps': env_steps, 'final_random_level': final_level,
        'reached_terminal_level': reached,
        'final_episode_reward': None if math.isnan(last_reward) else last_reward,
        'upstream': [list(p) for p in parse_upstream(config.upstream,
                                                     learner.critic_instances)],
    }
    if interrupted:
        summary['interrupted'] = True
    module_path = save_module(learner.module, run_dir / MODULE_NAME,
                              config=config_to_dict(config), training=summary,
                              critic=learner.critic)
    if config.plot and history:
        plot_history(history, run_dir / PLOT_NAME, config)
    return TrainResult(run_dir, module_path, final_iteration, env_steps, final_level, reached,
                       last_reward, steps_per_second, tuple(history))

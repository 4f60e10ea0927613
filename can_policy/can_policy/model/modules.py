"""
CAN modules in torch: the base policy, attribute (compensation) modules, critics, cascades.

Paper notation: the base module is a Gaussian policy pi_0(a_0 | s_0). Attribute module i is a
Gaussian policy over a compensation a^c_i given (s_i, a_{i-1}); the cascade applies
``a_i = a_{i-1} + w_i a^c_i`` (:func:`weight_schedule` gives w_i during training). Every
network is three fully connected layers (two tanh hidden layers) on a running-normalized input
(:class:`RunningNormalizer`, whose statistics are buffers, so they travel with the module's
state dict and checkpoint).

Design choices (documented in the module contract, ``can_policy.model.spec``):

- log-std is a state-independent parameter per action dimension (the usual PPO choice for
  continuous control; it keeps the entropy term simple and exploration independent of the
  attribute's activity);
- the last policy layer starts near zero (orthogonal init, gain 0.01), so an untrained
  attribute module outputs a^c_i ~ 0 and the cascade starts as its upstream;
- training runs in float32; :meth:`Cascade.act` (evaluation, the in-process reference of the
  ROS path) runs in float64 with the same expressions as :mod:`can_policy.model.inference`.
"""

import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from can_policy.model import checkpoint as ckpt
from can_policy.model.gate import gate_values
from can_policy.model.inference import (
    _check_stages, CascadeOutput, gaussian_log_prob, mlp_output, NumpyCascade, NumpyModule,
    observed_instances, stage_state, StageOutput)
from can_policy.model.shipped import resolve_module
from can_policy.model.spec import (
    LOG_2PI, ModuleSpec, MONOLITHIC_KIND, NORM_EPS, ROLE_ATTRIBUTE, ROLE_BASE, ROLE_MONOLITHIC)
import numpy as np
import torch
from torch import nn


def weight_schedule(iteration: int, initial: float = 0.1, final: float = 1.0,
                    ramp_iterations: int = 50) -> float:
    """
    Return w_i at ``iteration``.

    A linear ramp from ``initial`` (iteration 0) to ``final`` (iteration ``ramp_iterations``
    and after); ``ramp_iterations == 0`` gives ``final`` throughout.
    """
    if ramp_iterations <= 0 or iteration >= ramp_iterations:
        return float(final)
    return float(initial + (final - initial) * iteration / ramp_iterations)


class RunningNormalizer(nn.Module):
    """Running mean and variance of the inputs (float64 buffers) and the normalization."""

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, dim: int, clip: float = 10.0):
        """Start at mean 0, variance 1, count 0."""
        super().__init__()
        self.clip = float(clip)
        self.register_buffer('mean', torch.zeros(dim, dtype=torch.float64))
        self.register_buffer('var', torch.ones(dim, dtype=torch.float64))
        self.register_buffer('count', torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, batch: np.ndarray, max_count: Optional[float] = None,
               min_var: float = 0.0) -> None:
        """
        Merge a batch (B, dim) into the statistics (Chan et al.'s parallel update).

        ``max_count`` caps the count the old statistics weigh, so they keep tracking a
        distribution that the curriculum widens (beyond the cap the update is an exponential
        moving average). ``min_var`` floors the stored variance, so a feature that is constant
        at a low random level is not amplified without bound once it starts to vary.
        """
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, self.mean.shape[0])
        n = batch.shape[0]
        if n == 0:
            return
        b_mean = batch.mean(0)
        b_var = batch.var(0)
        count = float(self.count)
        if max_count is not None:
            count = min(count, float(max_count))
        mean = self.mean.numpy()
        var = self.var.numpy()
        total = count + n
        delta = b_mean - mean
        new_mean = mean + delta * (n / total)
        m2 = var * count + b_var * n + delta ** 2 * (count * n / total)
        self.mean.copy_(torch.from_numpy(new_mean))
        self.var.copy_(torch.from_numpy(np.maximum(m2 / total, min_var)))
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalize x (any float dtype) and clip to [-clip, clip]."""
        mean = self.mean.to(x.dtype)
        std = torch.sqrt(self.var + NORM_EPS).to(x.dtype)
        return ((x - mean) / std).clamp(-self.clip, self.clip)


def mlp(sizes: Sequence[int], output_gain: float) -> nn.Sequential:
    """Return Linear-Tanh-...-Linear over ``sizes`` with orthogonal init (CleanRL's)."""
    layers: list[nn.Module] = []
    for k, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        last = k == len(sizes) - 2
        layer = nn.Linear(fan_in, fan_out)
        nn.init.orthogonal_(layer.weight, output_gain if last else math.sqrt(2.0))
        nn.init.zeros_(layer.bias)
        layers.append(layer)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class GaussianModule(nn.Module):
    """A CAN module: a Gaussian policy over y (a_0 or a^c_i) given the network input x."""

    spec: ModuleSpec
    normalizer: RunningNormalizer
    net: nn.Sequential
    log_std: nn.Parameter
    weight: torch.Tensor
    """w_i, a float64 buffer (attribute modules only)."""

    def __init__(self, spec: ModuleSpec, log_std_init: float = 0.0):
        """Build the networks of ``spec`` (random init from torch's global generator)."""
        super().__init__()
        self.spec = spec
        self.normalizer = RunningNormalizer(spec.input_dim, spec.obs_clip)
        self.net = mlp((spec.input_dim,) + tuple(spec.hidden_sizes) + (spec.action_dim,), 0.01)
        # A float, or one value per action dimension (TrainConfig.log_std_per_limit).
        init = torch.as_tensor(np.broadcast_to(np.asarray(log_std_init, dtype=np.float32),
                                               (spec.action_dim,)).copy())
        self.log_std = nn.Parameter(init)
        if spec.is_attribute:
            self.register_buffer('weight', torch.tensor(1.0, dtype=torch.float64))

    @property
    def current_weight(self) -> float:
        """w_i (1.0 for the base module)."""
        return float(self.weight) if self.spec.is_attribute else 1.0

    def set_weight(self, value: float) -> None:
        """Set w_i of an attribute module."""
        if not self.spec.is_attribute:
            raise ValueError('the base module has no compensation weight')
        self.weight.fill_(float(value))

    def clip_upstream(self, upstream_action: torch.Tensor) -> torch.Tensor:
        """Return a_{i-1} as this module reads it: clipped to the limits when it has them."""
        if not self.spec.clips_upstream:
            return upstream_action
        low = torch.tensor(self.spec.action_low, dtype=upstream_action.dtype)
        high = torch.tensor(self.spec.action_high, dtype=upstream_action.dtype)
        return torch.minimum(torch.maximum(upstream_action, low), high)

    def network_input(self, state, upstream_action=None):
        """Return x: S_i for the base, concat(S_i, a_{i-1}) for an attribute module."""
        if self.spec.is_attribute:
            if upstream_action is None:
                raise ValueError(f'attribute module {self.spec.name!r} needs a_(i-1)')
            return torch.cat([state, upstream_action], dim=-1)
        return state

    def mean_from_normalized(self, x_norm: torch.Tensor) -> torch.Tensor:
        """Return the Gaussian mean for an already-normalized input (float32 training path)."""
        return self.spec.action_scale * self.net(x_norm)

    def log_prob_from_normalized(self, x_norm: torch.Tensor, y: torch.Tensor
                                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (mean, log pi(y | x)) for a batch; log-prob summed over action dims."""
        mean = self.mean_from_normalized(x_norm)
        return mean, gaussian_log_prob(y, mean, self.log_std, self.spec.action_scale)

    def entropy(self) -> torch.Tensor:
        """Entropy of the Gaussian (state-independent), summed over action dims."""
        return (self.log_std + (0.5 * (1.0 + LOG_2PI) + math.log(self.spec.action_scale))).sum()

    def std(self) -> torch.Tensor:
        """Return the standard deviation per action dim, in action units."""
        return self.spec.action_scale * self.log_std.exp()

    @torch.no_grad()
    def act64(self, state: torch.Tensor, upstream_action: Optional[torch.Tensor],
              deterministic: bool, generator: Optional[torch.Generator] = None):
        """
        Float64 evaluation: return (a_i, a^c_i or empty, w_i, log_prob) as tensors.

        Mirrors :meth:`can_policy.model.inference.NumpyModule.act` operation for operation.
        """
        if self.spec.is_attribute and upstream_action is not None:
            upstream_action = self.clip_upstream(upstream_action)
        x = self.network_input(state, upstream_action)
        layers = [(m.weight.double(), m.bias.double()) for m in self.net
                  if isinstance(m, nn.Linear)]
        mean = self.spec.action_scale * mlp_output(self.normalizer(x), layers)
        log_std = self.log_std.double()
        if deterministic:
            out = mean
            log_prob = torch.zeros(mean.shape[:-1], dtype=torch.float64)
        else:
            noise = torch.randn(mean.shape, generator=generator, dtype=torch.float64)
            out = mean + self.spec.action_scale * torch.exp(log_std) * noise
            log_prob = gaussian_log_prob(out, mean, log_std, self.spec.action_scale)
        if self.spec.is_attribute:
            w = float(self.weight)
            gate = torch.from_numpy(gate_values(self.spec, state.numpy()))[..., None]
            return upstream_action + w * gate * out, out, w, log_prob
        return out, torch.zeros(out.shape[:-1] + (0,), dtype=torch.float64), 1.0, log_prob

    def tensors(self) -> dict[str, np.ndarray]:
        """Return the state dict as numpy arrays (float32 weights, float64 statistics)."""
        return {name: value.detach().cpu().numpy().copy()
                for name, value in self.state_dict().items()}

    def to_numpy(self) -> NumpyModule:
        """Return the float64 numpy inference twin of this module."""
        return NumpyModule(self.spec, self.tensors())


class BaseModule(GaussianModule):
    """Base module pi_0(a_0 | s_0) of the reach attribute."""

    def __init__(self, robot: str, state_fields: Sequence[str], action_dim: int,
                 hidden_sizes: Sequence[int] = (64, 64), action_scale: float = 1.0,
                 log_std_init: float = 0.0, obs_clip: float = 10.0, name: str = ''):
        """Build a base module for ``robot`` reading S_0 columns ``state_fields``."""
        spec = ModuleSpec(name=name or f'{robot}_reach', role=ROLE_BASE, robot=robot,
                          kind='reach', state_fields=tuple(state_fields),
                          action_dim=int(action_dim), hidden_sizes=tuple(hidden_sizes),
                          action_scale=float(action_scale), obs_clip=float(obs_clip))
        super().__init__(spec, log_std_init)


class AttributeModule(GaussianModule):
    """Attribute module i: a compensation policy over a^c_i given concat(s_i, a_{i-1})."""

    def __init__(self, robot: str, kind: str, state_fields: Sequence[str], action_dim: int,
                 hidden_sizes: Sequence[int] = (64, 64), action_scale: float = 1.0,
                 log_std_init: float = 0.0, obs_clip: float = 10.0, name: str = '',
                 action_low: Sequence[float] = (), action_high: Sequence[float] = (),
                 gate: Sequence[float] = ()):
        """
        Build an attribute module of ``kind`` reading S_i columns ``state_fields``.

        With the actuator limits ``action_low``/``action_high`` the module clips a_{i-1} to them
        before reading it and adding its compensation; with ``gate`` (off, on) the compensation
        is multiplied by g_i(s_i) (:mod:`can_policy.model.gate`).
        """
        spec = ModuleSpec(name=name or f'{robot}_{kind}', role=ROLE_ATTRIBUTE, robot=robot,
                          kind=kind, state_fields=tuple(state_fields),
                          action_dim=int(action_dim), hidden_sizes=tuple(hidden_sizes),
                          action_scale=float(action_scale), obs_clip=float(obs_clip),
                          action_low=tuple(float(v) for v in action_low),
                          action_high=tuple(float(v) for v in action_high),
                          gate=tuple(float(v) for v in gate))
        super().__init__(spec, log_std_init)


class MonolithicPolicy(GaussianModule):
    """A policy trained from scratch on a whole task: reads every instance's S_i (baseline)."""

    def __init__(self, robot: str, state_fields: Sequence[str], action_dim: int,
                 hidden_sizes: Sequence[int] = (64, 64), action_scale: float = 1.0,
                 log_std_init: float = 0.0, obs_clip: float = 10.0, name: str = ''):
        """Build a monolithic policy over the ``INSTANCE/FIELD`` columns ``state_fields``."""
        spec = ModuleSpec(name=name or f'{robot}_scratch', role=ROLE_MONOLITHIC, robot=robot,
                          kind=MONOLITHIC_KIND, state_fields=tuple(state_fields),
                          action_dim=int(action_dim), hidden_sizes=tuple(hidden_sizes),
                          action_scale=float(action_scale), obs_clip=float(obs_clip))
        super().__init__(spec, log_std_init)


def module_from_spec(spec: ModuleSpec, log_std_init: float = 0.0) -> GaussianModule:
    """Build the (untrained) BaseModule or AttributeModule described by ``spec``."""
    cls: type[GaussianModule] = {
        ROLE_MONOLITHIC: MonolithicPolicy, ROLE_ATTRIBUTE: AttributeModule}.get(
        spec.role, BaseModule)
    module = cls.__new__(cls)
    GaussianModule.__init__(module, spec, log_std_init)
    return module


class ValueNetwork(nn.Module):
    """
    Critic V(x) of one module: a three-layer MLP on a running-normalized input.

    The trainer feeds it the full simulator state (all instances' S_i concatenated): the critic
    is used only in training, so it may see more than the actor (which sees S_i, a_{i-1}).
    """

    def __init__(self, fields: Sequence[str], hidden_sizes: Sequence[int] = (64, 64),
                 obs_clip: float = 10.0):
        """Build a critic over the named input columns ``fields``."""
        super().__init__()
        self.fields = tuple(fields)
        self.hidden_sizes = tuple(hidden_sizes)
        self.normalizer = RunningNormalizer(len(self.fields), obs_clip)
        self.net = mlp((len(self.fields),) + self.hidden_sizes + (1,), 1.0)

    def forward(self, x_norm: torch.Tensor) -> torch.Tensor:
        """Return V for an already-normalized batch (B, d) as (B,)."""
        return self.net(x_norm).squeeze(-1)

    def description(self) -> dict[str, Any]:
        """Return the critic's JSON description for checkpoints."""
        return {'fields': list(self.fields), 'hidden_sizes': list(self.hidden_sizes),
                'obs_clip': self.normalizer.clip}


class Cascade(nn.Module):
    """An ordered list of (module, instance) stages; a module may serve several instances."""

    def __init__(self, stages: Sequence[tuple[GaussianModule, str]]):
        """Take the stages in cascade order (base module first)."""
        super().__init__()
        stages = [(module, str(instance)) for module, instance in stages]
        _check_stages([(module.spec, instance) for module, instance in stages])
        # A ModuleList of the distinct modules keeps .parameters() free of duplicates.
        distinct: list[GaussianModule] = []
        for module, _ in stages:
            if not any(module is other for other in distinct):
                distinct.append(module)
        self.distinct = nn.ModuleList(distinct)
        self._stages = tuple(stages)

    @property
    def stages(self) -> tuple[tuple[GaussianModule, str], ...]:
        """Return the (module, instance) pairs in cascade order."""
        return self._stages

    @property
    def instances(self) -> tuple[str, ...]:
        """Instances served, in cascade order."""
        return tuple(instance for _, instance in self._stages)

    @property
    def observed_instances(self) -> tuple[str, ...]:
        """Instances whose S_i :meth:`act` reads (a monolithic policy's sources)."""
        return observed_instances([m.spec for m, _ in self._stages], self.instances)

    @property
    def action_dim(self) -> int:
        """Size of the action vector."""
        return self._stages[0][0].spec.action_dim

    @torch.no_grad()
    def act(self, obs_by_instance: Mapping[str, np.ndarray], deterministic: bool = True,
            generator: Optional[torch.Generator] = None) -> CascadeOutput:
        """
        Run the cascade in float64 on numpy S_i arrays (N, d_i) and return every stage.

        With ``deterministic=False`` each stage samples its output with ``generator``.
        """
        records = []
        action = None
        for depth, (module, instance) in enumerate(self._stages):
            state = torch.as_tensor(np.asarray(
                stage_state(module.spec, instance, obs_by_instance), dtype=np.float64))
            action, comp, weight, log_prob = module.act64(state, action, deterministic,
                                                          generator)
            records.append(StageOutput(instance, module.spec.name, depth, action.numpy(),
                                       comp.numpy(), weight, log_prob.numpy(),
                                       not deterministic))
        return CascadeOutput(records[-1].action, tuple(records))

    @torch.no_grad()
    def mean_action(self, obs_by_instance: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Return the final mean action in float32 (the trainer's fast upstream path)."""
        action: Any = None  # set by the base module, the first stage
        for module, instance in self._stages:
            state = obs_by_instance[instance]
            if module.spec.is_attribute:
                action = module.clip_upstream(action)
            x = module.network_input(state, action)
            out = module.mean_from_normalized(module.normalizer(x))
            if module.spec.is_attribute:
                gate = torch.from_numpy(gate_values(module.spec, state.numpy()))[..., None]
                action = action + module.current_weight * gate * out
            else:
                action = out
        return action

    def to_numpy(self) -> NumpyCascade:
        """Return the float64 numpy twin of this cascade (modules shared as here)."""
        twins = {}
        stages = []
        for module, instance in self._stages:
            if id(module) not in twins:
                twins[id(module)] = module.to_numpy()
            stages.append((twins[id(module)], instance))
        return NumpyCascade(stages)


# --- checkpoints (format in can_policy.model.checkpoint) -------------------------------------

def save_module(module: GaussianModule, path, config: Optional[Mapping] = None,
                training: Optional[Mapping] = None,
                critic: Optional[ValueNetwork] = None) -> Path:
    """Write ``module`` (and optionally its critic) as ``path.safetensors`` + ``path.json``."""
    tensors = module.tensors()
    if critic is not None:
        tensors.update({f'critic.{name}': value.detach().cpu().numpy().copy()
                        for name, value in critic.state_dict().items()})
    metadata = ckpt.module_metadata(module.spec, tensors, config=config, training=training,
                                    critic=critic.description() if critic else None)
    return ckpt.write_checkpoint(path, tensors, metadata)


def _load_state(module: nn.Module, tensors: Mapping[str, np.ndarray], prefix: str, path):
    state = {}
    for name, ref in module.state_dict().items():
        key = prefix + name
        if key not in tensors:
            raise ckpt.CheckpointFormatError(f'{path}: tensor {key!r} is missing')
        if not ckpt.shape_fits(tensors[key].shape, ref.shape):
            raise ckpt.CheckpointFormatError(
                f'{path}: tensor {key!r} has shape {tuple(tensors[key].shape)}, the metadata '
                f'implies {tuple(ref.shape)}')
        state[name] = torch.from_numpy(np.array(tensors[key])).to(ref.dtype).reshape(ref.shape)
    module.load_state_dict(state, strict=True)


def load_module(path, expect: Optional[ckpt.TaskSlot] = None) -> GaussianModule:
    """
    Load a module checkpoint; with ``expect``, check it fits that task slot first.

    Raises :class:`~can_policy.model.checkpoint.CheckpointMismatch` (what differs),
    :class:`~can_policy.model.checkpoint.CheckpointFormatError` (bad or unsafe file) or
    :class:`~can_policy.model.checkpoint.CheckpointNotFound`.
    """
    checkpoint = ckpt.read_checkpoint(path)
    spec = ckpt.spec_from_metadata(checkpoint.metadata, checkpoint.path)
    if expect is not None:
        ckpt.check_fits(spec, expect, checkpoint.path)
    module = module_from_spec(spec)
    _load_state(module, checkpoint.tensors, '', checkpoint.path)
    return module


def load_critic(path) -> Optional[ValueNetwork]:
    """Load the critic saved beside a module, or None when the checkpoint has none."""
    checkpoint = ckpt.read_checkpoint(path)
    desc = checkpoint.metadata.get('critic')
    if not desc:
        return None
    critic = ValueNetwork(desc['fields'], desc['hidden_sizes'], desc.get('obs_clip', 10.0))
    _load_state(critic, checkpoint.tensors, 'critic.', checkpoint.path)
    return critic


def load_cascade(pairs: Sequence[tuple[str, str]], env=None) -> Cascade:
    """
    Build a cascade from (instance, checkpoint path or shipped name) pairs, in cascade order.

    A path named more than once is loaded once and shared (one obstacle module serving
    obstacle_0 and obstacle_1). With a ``can_sim`` env each module is checked against the
    slot of its instance. A monolithic (from-scratch) policy serves instance 'task', whatever
    instance it was paired with, and must be the only stage.
    """
    loaded = {}
    stages = []
    for instance, path in pairs:
        path = str(resolve_module(path))  # a shipped name ('point_mass_base') or a path
        key = str(ckpt.checkpoint_stem(path).resolve())
        if key not in loaded:
            loaded[key] = load_module(path)
        module = loaded[key]
        if module.spec.role == ROLE_MONOLITHIC:
            instance = MONOLITHIC_KIND  # a from-scratch policy serves the whole task
        if env is not None:
            ckpt.check_fits(module.spec, ckpt.slot_from_env(env, instance), path)
        stages.append((module, instance))
    return Cascade(stages)

"""
Numpy-only inference of a CAN cascade, in float64: the path a ROS node calls per message.

:class:`NumpyModule` runs one module and :class:`NumpyCascade` chains them
(a_i = a_{i-1} + w_i a^c_i, a_{i-1} clipped to the actuator limits first when the module's
spec carries them; a monolithic policy reads every instance's S_i). Both accept a single
state (``(d,)``) or a batch (``(N, d)``).
They import neither torch nor rclpy; a module is built from a checkpoint with
:func:`load_numpy_module` or from a torch module with ``module.to_numpy()``.

The torch cascade (``can_policy.model.modules.Cascade.act``) evaluates the same float64 expressions
in the same order; the two agree to 1e-12 (the unit tests check this). They are not promised
bit-identical, because BLAS may pick a different kernel for a different batch size.
"""

import math
from typing import Any, Mapping, NamedTuple, Optional, Sequence

from can_policy.model import checkpoint as ckpt
from can_policy.model.gate import gate_values
from can_policy.model.spec import (
    instance_kind, LOG_2PI, ModuleSpec, MONOLITHIC_KIND, NORM_EPS, ROLE_BASE, ROLE_MONOLITHIC)
import numpy as np


class StageOutput(NamedTuple):
    """What one stage of a cascade produced for a batch of N states."""

    instance: str
    """Attribute instance the stage serves ('reach' for the base)."""
    module: str
    """Name of the module."""
    depth: int
    """Position in the cascade: 0 for the base."""
    action: np.ndarray
    """a_i, (N, A) (or (A,) for a single state)."""
    compensation: np.ndarray
    """a^c_i, (N, A); (N, 0) for the base module."""
    weight: float
    """w_i (1.0 for the base)."""
    log_prob: np.ndarray
    """(N,) log-density of the sampled output (a_0 or a^c_i); 0.0 where not sampled."""
    sampled: bool
    """True when the output was sampled, False when it is the Gaussian's mean."""


class CascadeOutput(NamedTuple):
    """The output of a whole cascade: the applied action and every stage's record."""

    action: np.ndarray
    """a_n of the last stage, (N, A)."""
    stages: tuple[StageOutput, ...]
    """One record per stage, in cascade order."""


def gaussian_log_prob(sample, mean, log_std, scale):
    """
    Return log N(sample; mean, (scale * exp(log_std))^2), summed over the last axis.

    Works on numpy arrays and torch tensors alike.
    """
    z = (sample - mean) / (scale * _exp(log_std))
    return (-0.5 * z * z - log_std - (math.log(scale) + 0.5 * LOG_2PI)).sum(-1)


def _exp(x):
    return x.exp() if hasattr(x, 'exp') else np.exp(x)


def mlp_forward(x, layers):
    """
    Run the module MLP Linear-Tanh-...-Linear on x (..., d); return every activation.

    ``layers`` holds (W (out, in), b (out,)) per linear layer, numpy arrays or torch tensors
    (the float64 path of a node, the float32 numpy rollout and update, and ``act64``: the one
    forward all of them run). ``acts[k]`` is the input of layer k (the tanh output of layer
    k - 1); ``acts[-1]`` is the output of the last (linear) layer.
    """
    acts = [x]
    h = x
    last = len(layers) - 1
    for k, (w, b) in enumerate(layers):
        h = h @ w.T
        h += b
        if k < last:
            h = _tanh_(h)
        acts.append(h)
    return acts


def mlp_output(x, layers):
    """Return the output of :func:`mlp_forward` alone."""
    return mlp_forward(x, layers)[-1]


def _tanh_(h):
    """Tanh in place, on a numpy array or a torch tensor."""
    return h.tanh_() if hasattr(h, 'tanh_') else np.tanh(h, out=h)


def clip_to_limits(spec: ModuleSpec, action) -> np.ndarray:
    """
    Return a_{i-1} as the module of ``spec`` reads it: clipped to its actuator limits.

    Unchanged when the spec has no limits; the result keeps the dtype of ``action``.
    """
    action = np.asarray(action)
    if not spec.clips_upstream:
        return action
    low = np.asarray(spec.action_low, dtype=action.dtype)
    high = np.asarray(spec.action_high, dtype=action.dtype)
    return np.minimum(np.maximum(action, low), high)


class NumpyModule:
    """One CAN module evaluated in float64 numpy."""

    def __init__(self, spec: ModuleSpec, tensors: Mapping[str, np.ndarray]):
        """Take the module's spec and its state-dict tensors (checked against the spec)."""
        shapes = spec.tensor_shapes()
        for name, shape in shapes.items():
            if name not in tensors:
                raise ckpt.CheckpointFormatError(f'tensor {name!r} is missing')
            if not ckpt.shape_fits(tensors[name].shape, shape):
                raise ckpt.CheckpointFormatError(
                    f'tensor {name!r} has shape {tuple(tensors[name].shape)}, '
                    f'the spec implies {shape}')
        self.spec = spec
        t = {name: np.asarray(tensors[name], dtype=np.float64).reshape(shape)
             for name, shape in shapes.items()}
        n_layers = len(spec.hidden_sizes) + 1
        # W held as the transpose of a C-contiguous W^T copy: h @ W.T in mlp_forward is then
        # a product with W^T in memory order, the BLAS call this node has always made.
        self.layers = [
            (t[f'net.{2 * k}.weight'].T.copy().T, t[f'net.{2 * k}.bias'])
            for k in range(n_layers)
        ]
        self.log_std = t['log_std']
        self.mean = t['normalizer.mean']
        self.std = np.sqrt(t['normalizer.var'] + NORM_EPS)
        self.weight = float(t['weight']) if spec.is_attribute else 1.0

    def distribution(self, x: np.ndarray) -> np.ndarray:
        """Return the Gaussian's mean for the raw network input x, (..., input_dim)."""
        h = np.clip((x - self.mean) / self.std, -self.spec.obs_clip, self.spec.obs_clip)
        return self.spec.action_scale * mlp_output(h, self.layers)

    def act(self, state: np.ndarray, upstream_action: Optional[np.ndarray] = None,
            deterministic: bool = True, rng: Optional[np.random.Generator] = None):
        """
        Return (a_i, a^c_i, w_i, log_prob) for S_i ``state`` and the upstream a_{i-1}.

        For the base module ``upstream_action`` is None and a^c_i is an empty array; a module
        whose spec has actuator limits clips ``upstream_action`` to them first, and a_i is the
        clipped a_{i-1} plus w_i g_i(s_i) a^c_i (:mod:`can_policy.model.gate`). With
        ``deterministic=False`` the output is sampled using ``rng``.
        """
        state = np.asarray(state, dtype=np.float64)
        if self.spec.is_attribute:
            if upstream_action is None:
                raise ValueError(f'attribute module {self.spec.name!r} needs a_(i-1)')
            upstream_action = clip_to_limits(self.spec,
                                             np.asarray(upstream_action, dtype=np.float64))
            x = np.concatenate([state, upstream_action], axis=-1)
        else:
            x = state
        if x.shape[-1] != self.spec.input_dim:
            raise ValueError(
                f'module {self.spec.name!r} expects {self.spec.input_dim} inputs '
                f'({len(self.spec.state_fields)} state fields), got {x.shape[-1]}')
        mean = self.distribution(x)
        if deterministic:
            out = mean
            log_prob = np.zeros(mean.shape[:-1])
        else:
            if rng is None:
                raise ValueError('sampling needs an np.random.Generator')
            noise = rng.standard_normal(mean.shape)
            out = mean + self.spec.action_scale * np.exp(self.log_std) * noise
            log_prob = gaussian_log_prob(out, mean, self.log_std, self.spec.action_scale)
        if self.spec.is_attribute:
            assert upstream_action is not None
            gate = gate_values(self.spec, state)[..., None]
            return upstream_action + self.weight * gate * out, out, self.weight, log_prob
        return out, np.zeros(out.shape[:-1] + (0,)), 1.0, log_prob


class NumpyCascade:
    """An ordered list of (module, instance) stages, evaluated in float64 numpy."""

    def __init__(self, stages: Sequence[tuple[NumpyModule, str]]):
        """Take the stages in cascade order; the first must be a base module."""
        self.stages = tuple(stages)
        _check_stages([(m.spec, inst) for m, inst in self.stages])

    @property
    def instances(self) -> tuple[str, ...]:
        """Instances served, in cascade order."""
        return tuple(instance for _, instance in self.stages)

    @property
    def observed_instances(self) -> tuple[str, ...]:
        """Instances whose S_i :meth:`act` reads (a monolithic policy's sources)."""
        return observed_instances([m.spec for m, _ in self.stages], self.instances)

    def act(self, obs_by_instance: Mapping[str, np.ndarray], deterministic: bool = True,
            rng: Optional[np.random.Generator] = None) -> CascadeOutput:
        """Run every stage on its S_i (``obs_by_instance[instance]``) and chain the actions."""
        records = []
        action: Any = None  # the base module's a_0 first
        for depth, (module, instance) in enumerate(self.stages):
            action, comp, weight, log_prob = module.act(
                stage_state(module.spec, instance, obs_by_instance), action, deterministic, rng)
            records.append(StageOutput(instance, module.spec.name, depth, action, comp, weight,
                                       log_prob, not deterministic))
        return CascadeOutput(action, tuple(records))


def stage_state(spec: ModuleSpec, instance: str, obs_by_instance: Mapping[str, np.ndarray]):
    """Return the S_i a stage reads: its instance's, or every source's for a monolithic one."""
    if spec.role == ROLE_MONOLITHIC:
        return np.concatenate([np.asarray(obs_by_instance[source], dtype=np.float64)
                               for source in spec.source_instances], axis=-1)
    return obs_by_instance[instance]


def observed_instances(specs, instances) -> tuple[str, ...]:
    """Return the instances a cascade of ``specs`` serving ``instances`` observes."""
    seen = []
    for spec, instance in zip(specs, instances):
        for source in spec.source_instances or (instance,):
            if source not in seen:
                seen.append(source)
    return tuple(seen)


def _check_stages(specs_and_instances):
    """Check that a list of (ModuleSpec, instance) forms a valid cascade."""
    if not specs_and_instances:
        raise ValueError('a cascade needs at least the base module')
    first, _ = specs_and_instances[0]
    if first.role == ROLE_MONOLITHIC:
        if len(specs_and_instances) > 1:
            raise ValueError(f'monolithic policy {first.name!r} runs alone: it cannot be '
                             'cascaded with other modules')
        if specs_and_instances[0][1] != MONOLITHIC_KIND:
            raise ValueError(f'monolithic policy {first.name!r} serves instance '
                             f'{MONOLITHIC_KIND!r}, not {specs_and_instances[0][1]!r}')
        return
    seen = set()
    for depth, (spec, instance) in enumerate(specs_and_instances):
        if spec.role == ROLE_MONOLITHIC:
            raise ValueError(f'stage {depth}: monolithic policy {spec.name!r} runs alone')
        if (spec.role == ROLE_BASE) != (depth == 0):
            raise ValueError(f'stage {depth} ({spec.name!r}): the base module must come first '
                             'and only there')
        if instance_kind(instance) != spec.kind:
            raise ValueError(f'stage {depth}: module {spec.name!r} of kind {spec.kind!r} '
                             f'cannot serve instance {instance!r}')
        if spec.robot != first.robot or spec.action_dim != first.action_dim:
            raise ValueError(f'stage {depth}: module {spec.name!r} is for robot {spec.robot!r} '
                             f'with {spec.action_dim} actions, the base for {first.robot!r} '
                             f'with {first.action_dim}')
        if instance in seen:
            raise ValueError(f'instance {instance!r} is served twice')
        seen.add(instance)


def load_numpy_module(path: str, expect: Optional[ckpt.TaskSlot] = None) -> NumpyModule:
    """
    Load a module checkpoint (``<path>.safetensors`` + ``<path>.json``) without torch.

    With ``expect`` the checkpoint must fit that task slot, else
    :class:`~can_policy.model.checkpoint.CheckpointMismatch` says what differs.
    """
    checkpoint = ckpt.read_checkpoint(path)
    spec = ckpt.spec_from_metadata(checkpoint.metadata, checkpoint.path)
    if expect is not None:
        ckpt.check_fits(spec, expect, checkpoint.path)
    return NumpyModule(spec, checkpoint.tensors)

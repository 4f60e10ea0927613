"""
The PPO update and the rollout's policy forward without autograd: hand-derived numpy kernels.

Torch's per-op and autograd overhead dominates on the CAN networks (three layers of width 64,
minibatches of 256): about 1.5 ms per gradient step, 160 steps per iteration with the paper's
settings. This module computes the same losses as :func:`can_policy.rl.ppo.ppo_update` and their
gradients by hand, on flat numpy arrays, and applies global-norm clipping and Adam (torch's
formulas) to them: about a hundred numpy calls per gradient step, a few times faster than
autograd here (the benchmark is ``can_policy/benchmarks/bench_vs_sb3.py``).

The torch modules stay the source of truth for the weights: :class:`PPOKernel` copies them
into its flat array at the start of an update and back at its end (``pull`` / ``push``), so
checkpoints and the module API are unchanged. :class:`FlatAdam` keeps the Adam moments and
reads and writes them in the layout of ``torch.optim.Adam.state_dict()``, so a training state
saved by either backend resumes on the other.

The gradients, for a minibatch of B samples (``config`` names; sigma = action_scale *
exp(log_std), z = (y - mu) / sigma, r = exp(log pi(y|x) - log pi_old(y|x))):

- clipped surrogate mean max(-A r, -A clip(r, 1 - eps, 1 + eps)): dL/dr = -A / B where the
  unclipped term is the larger or the two tie (inside the clip range), else 0; then
  d log pi / d mu = z / sigma and d log pi / d log_std = z^2 - 1;
- entropy sum(log_std) + const: d/d log_std = 1 (times -ent_coef);
- penalty mean ||mu^c||^2: d/d mu = 2 mu / B (times compensation_penalty);
- value loss 0.5 mean (V - R)^2: d/dV = (V - R) / B; clipped form 0.5 mean max((V - R)^2,
  (V_clip - R)^2): the same where the unclipped term is the larger or they tie, else 0;
- the MLPs: dW = g^T h_prev, db = sum g, g_prev = (g W) * (1 - h_prev^2) through tanh.

Ties of torch.max split the gradient in halves; inside the clip range both halves carry the
same gradient, so the sum is the full one. Outside it a tie needs A = 0 (policy) or R exactly
midway between V and V_clip (value), which this kernel treats as 'unclipped is larger'.
"""

import ctypes
import math
from typing import Any, NamedTuple, Sequence

from can_policy.model.gate import gate_values
from can_policy.model.inference import clip_to_limits, mlp_forward, mlp_output
from can_policy.model.modules import GaussianModule, RunningNormalizer, ValueNetwork
from can_policy.model.spec import LOG_2PI, NORM_EPS
from can_policy.rl.config import Sizes, TrainConfig
from can_policy.rl.ppo import RolloutBatch, UpdateStats
import numpy as np
import torch
from torch import nn

Layers = list[tuple[np.ndarray, np.ndarray]]
"""(weight (out, in), bias (out,)) per linear layer, as torch's ``nn.Linear`` stores them."""


def limit_blas_threads(threads: int) -> bool:
    """
    Set the thread count of the OpenBLAS libraries loaded in this process; return success.

    numpy's OpenBLAS splits matrices as small as 256 x 64 x 64 over threads, which only costs
    time at these sizes (the threads wait for each other, worse on a busy machine). This is
    what ``threadpoolctl.threadpool_limits`` does, without the dependency: find the libraries
    in /proc/self/maps and call their ``*set_num_threads*``. Elsewhere it does nothing.
    """
    try:
        with open('/proc/self/maps') as stream:
            paths = {line.split()[-1] for line in stream if 'openblas' in line.lower()}
    except OSError:
        return False
    done = False
    for path in sorted(paths):
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ('scipy_openblas_set_num_threads64_', 'scipy_openblas_set_num_threads',
                     'openblas_set_num_threads64_', 'openblas_set_num_threads'):
            setter = getattr(library, name, None)
            if setter is not None:
                setter(int(threads))
                done = True
                break
    return done


def linear_layers(net: nn.Sequential) -> list[nn.Linear]:
    """Return the linear layers of an :func:`~can_policy.model.modules.mlp`, in order."""
    return [layer for layer in net if isinstance(layer, nn.Linear)]


def numpy_layers(net: nn.Sequential) -> Layers:
    """Return numpy views (shared memory, no copy) of the weights and biases of ``net``."""
    return [(layer.weight.detach().numpy(), layer.bias.detach().numpy())
            for layer in linear_layers(net)]


def mlp_backward(grad_out: np.ndarray, acts: Sequence[np.ndarray], layers: Layers,
                 grads: Layers) -> None:
    """
    Backpropagate dL/d(output) (B, out) through the MLP; write dL/dW, dL/db into ``grads``.

    ``acts`` is what :func:`mlp_forward` returned; ``grads`` holds arrays shaped like
    ``layers`` (views into a flat gradient), overwritten.
    """
    g = grad_out
    ones = _ones(g.shape[0], g.dtype)
    for k in range(len(layers) - 1, -1, -1):
        grad_w, grad_b = grads[k]
        np.matmul(g.T, acts[k], out=grad_w)
        np.matmul(ones, g, out=grad_b)  # the batch sum, as a BLAS call (faster than reduce)
        if k:
            weight = layers[k][0]
            # A single output (the critic's): an outer product, which BLAS does slowly.
            g = g * weight if weight.shape[0] == 1 else g @ weight
            through_tanh = acts[k] * acts[k]
            through_tanh *= g
            g -= through_tanh  # g * (1 - h^2)


_CONSTANTS: dict[tuple[int, float, np.dtype], np.ndarray] = {}


def _full(size: int, value: float, dtype) -> np.ndarray:
    key = (size, value, np.dtype(dtype))
    if key not in _CONSTANTS:
        _CONSTANTS[key] = np.full(size, value, dtype)
    return _CONSTANTS[key]


def _ones(size: int, dtype) -> np.ndarray:
    return _full(size, 1.0, dtype)


def _minus_halves(size: int, dtype) -> np.ndarray:
    return _full(size, -0.5, dtype)


class Normalization(NamedTuple):
    """Frozen running-normalizer statistics, cast once to the training dtype."""

    mean: np.ndarray
    std: np.ndarray
    clip: float

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Return clip((x - mean) / std, -clip, clip) in the dtype of ``mean``."""
        h = np.asarray(x, dtype=self.mean.dtype) - self.mean
        h /= self.std
        return np.clip(h, -self.clip, self.clip, out=h)


def normalization(normalizer: RunningNormalizer, dtype=np.float32) -> Normalization:
    """
    Snapshot a :class:`~can_policy.model.modules.RunningNormalizer` for numpy use.

    The same expressions as the module's ``forward`` (statistics in float64, then cast to the
    training dtype); the results agree to rounding.
    """
    mean = normalizer.mean.numpy().astype(dtype)
    std = np.sqrt(normalizer.var.numpy() + NORM_EPS).astype(dtype)
    return Normalization(mean, std, float(normalizer.clip))


class NumpyPolicy:
    """
    The rollout's numpy view of a torch module: normalization and Gaussian mean, batched.

    Build one per iteration (the normalizer statistics are frozen within an iteration); the
    weights are shared with the torch module, so it always sees the current parameters.
    """

    def __init__(self, module: GaussianModule, dtype=np.float32):
        """Snapshot the normalizer of ``module`` (a GaussianModule) and view its weights."""
        self.spec = module.spec
        self.normalize = normalization(module.normalizer, dtype)
        self.layers = numpy_layers(module.net)
        self.scale = dtype(module.spec.action_scale)
        self.std = (module.spec.action_scale * np.exp(module.log_std.detach().numpy())
                    ).astype(dtype)
        self.weight = module.current_weight

    def mean(self, x_norm: np.ndarray) -> np.ndarray:
        """Return the Gaussian mean for a normalized input batch."""
        out = mlp_output(x_norm, self.layers)
        out *= self.scale
        return out


class NumpyValue:
    """The numpy view of a :class:`~can_policy.model.modules.ValueNetwork` (as NumpyPolicy)."""

    def __init__(self, critic: ValueNetwork, dtype=np.float32):
        """Snapshot the critic's normalizer and view its weights."""
        self.normalize = normalization(critic.normalizer, dtype)
        self.layers = numpy_layers(critic.net)

    def __call__(self, x_norm: np.ndarray) -> np.ndarray:
        """Return V for a normalized batch (B, d) as (B,)."""
        return mlp_output(x_norm, self.layers)[:, 0]


def upstream_mean_action(stages: Sequence[tuple[NumpyPolicy, str]],
                         obs_by_instance) -> np.ndarray:
    """Return a frozen cascade's mean action in float32, as ``Cascade.mean_action`` does."""
    action: Any = None  # set by the base module, the first stage
    for policy, instance in stages:
        state = np.asarray(obs_by_instance[instance], dtype=np.float32)
        if policy.spec.is_attribute:
            action = clip_to_limits(policy.spec, action)
            x = np.concatenate([state, action], axis=-1)
            gate = gate_values(policy.spec, state)[..., None]
            action = action + policy.weight * gate * policy.mean(policy.normalize(x))
        else:
            action = policy.mean(policy.normalize(state))
    return action


class FlatParameters:
    """The parameters of several torch modules copied into one flat array, with its gradient."""

    def __init__(self, params: Sequence[torch.Tensor], dtype=None):
        """Lay out ``params`` in order; dtype defaults to that of the first parameter."""
        self.params = list(params)
        if dtype is None:
            dtype = self.params[0].detach().numpy().dtype
        self.shapes = [tuple(p.shape) for p in self.params]
        sizes = [int(np.prod(shape)) for shape in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.data = np.zeros(int(self.offsets[-1]), dtype)
        self.grad = np.zeros_like(self.data)
        self.views = self.split(self.data)
        self.grad_views = self.split(self.grad)
        self._index = {id(p): k for k, p in enumerate(self.params)}

    def split(self, flat: np.ndarray) -> list[np.ndarray]:
        """Return per-parameter views of a flat array laid out like this one."""
        return [flat[start:stop].reshape(shape) for start, stop, shape in
                zip(self.offsets[:-1], self.offsets[1:], self.shapes)]

    def index(self, param: torch.Tensor) -> int:
        """Return the position of ``param`` in the layout."""
        return self._index[id(param)]

    def pull(self) -> None:
        """Copy the torch parameters into the flat array."""
        for view, param in zip(self.views, self.params):
            view[...] = param.detach().numpy()

    def push(self) -> None:
        """Copy the flat array back into the torch parameters (in place)."""
        with torch.no_grad():
            for view, param in zip(self.views, self.params):
                param.copy_(torch.from_numpy(view))


class FlatAdam:
    """
    Adam on a :class:`FlatParameters`, with torch's formulas and state-dict layout.

    ``param_groups`` (one group) and ``state_dict`` / ``load_state_dict`` follow
    ``torch.optim.Adam``, so the trainer anneals the learning rate and checkpoints the
    optimizer the same way for either backend.
    """

    def __init__(self, flat: FlatParameters, lr: float, eps: float = 1e-8,
                 betas: tuple[float, float] = (0.9, 0.999)):
        """Start with zero moments at step 0."""
        self.flat = flat
        self.exp_avg = np.zeros_like(flat.data)
        self.exp_avg_sq = np.zeros_like(flat.data)
        self.steps = 0
        self.param_groups: list[dict[str, Any]] = [{
            'lr': float(lr), 'betas': tuple(betas), 'eps': float(eps), 'weight_decay': 0,
            'amsgrad': False, 'maximize': False, 'foreach': None, 'capturable': False,
            'differentiable': False, 'fused': None, 'decoupled_weight_decay': False,
            'params': list(range(len(flat.params)))}]
        self._scratch = np.zeros_like(flat.data)

    def step(self) -> None:
        """Apply one Adam step with the gradient in ``flat.grad``."""
        group = self.param_groups[0]
        beta1, beta2 = group['betas']
        self.steps += 1
        grad, m, v, tmp = self.flat.grad, self.exp_avg, self.exp_avg_sq, self._scratch
        # m <- m + (1 - beta1) (g - m)  (torch's lerp), v <- beta2 v + (1 - beta2) g^2
        np.subtract(grad, m, out=tmp)
        tmp *= 1.0 - beta1
        m += tmp
        v *= beta2
        np.multiply(grad, grad, out=tmp)
        tmp *= 1.0 - beta2
        v += tmp
        bias1 = 1.0 - beta1 ** self.steps
        bias2_sqrt = math.sqrt(1.0 - beta2 ** self.steps)
        # theta <- theta - lr / bias1 * m / (sqrt(v) / sqrt(bias2) + eps)
        np.sqrt(v, out=tmp)
        tmp /= bias2_sqrt
        tmp += group['eps']
        np.divide(m, tmp, out=tmp)
        tmp *= group['lr'] / bias1
        self.flat.data -= tmp

    def state_dict(self) -> dict[str, Any]:
        """Return the state in the layout of torch Adam's state dict (tensors are copies)."""
        state: dict[int, dict[str, torch.Tensor]] = {}
        if self.steps:
            moments = zip(self.flat.split(self.exp_avg), self.flat.split(self.exp_avg_sq))
            for index, (m, v) in enumerate(moments):
                state[index] = {'step': torch.tensor(float(self.steps)),
                                'exp_avg': torch.from_numpy(m.copy()),
                                'exp_avg_sq': torch.from_numpy(v.copy())}
        groups = [{key: (list(value) if key == 'params' else value)
                   for key, value in group.items()} for group in self.param_groups]
        return {'state': state, 'param_groups': groups}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Load a state written by :meth:`state_dict` or by ``torch.optim.Adam``."""
        groups = state_dict['param_groups']
        if len(groups) != 1 or len(groups[0]['params']) != len(self.flat.params):
            raise ValueError('optimizer state does not match the parameters')
        saved = dict(groups[0])
        saved['betas'] = tuple(saved['betas'])
        saved['params'] = list(range(len(self.flat.params)))
        self.param_groups = [{**self.param_groups[0], **saved}]
        self.exp_avg[...] = 0.0
        self.exp_avg_sq[...] = 0.0
        self.steps = 0
        moments = zip(self.flat.split(self.exp_avg), self.flat.split(self.exp_avg_sq))
        for index, (m, v) in enumerate(moments):
            entry = state_dict['state'].get(index)
            if entry is None:
                continue
            m[...] = np.asarray(entry['exp_avg']).reshape(m.shape)
            v[...] = np.asarray(entry['exp_avg_sq']).reshape(v.shape)
            self.steps = int(float(entry['step']))


class LossTerms(NamedTuple):
    """The loss terms of one minibatch (floats), as :class:`~can_policy.rl.ppo.UpdateStats`."""

    policy_loss: float
    value_loss: float
    entropy: float
    penalty: float
    approx_kl: float
    clip_fraction: float


class SampleTerms(NamedTuple):
    """
    Per-sample loss terms of minibatches, (K, m) rows (K minibatches of m samples).

    The kernel writes them while it computes the gradient; the means over a row are the
    minibatch's :class:`LossTerms` (reduced once per epoch, not once per gradient step).
    """

    surrogate: np.ndarray
    """min(A r, A clip(r)) per sample (the surrogate loss is minus its mean)."""
    value: np.ndarray
    """(V - R)^2 (or its clipped form) per sample (the value loss is half its mean)."""
    penalty: np.ndarray
    """||mu^c||^2 per sample (zeros for the base module)."""
    log_ratio: np.ndarray
    """log r per sample (approximate KL and clip fraction follow from it)."""
    log_std: np.ndarray
    """(K, A): log_std at each minibatch's gradient step (the entropy follows from it)."""

    @classmethod
    def zeros(cls, rows: int, size: int, action_dim: int, dtype) -> 'SampleTerms':
        """Allocate ``rows`` minibatches of ``size`` samples."""
        return cls(*(np.zeros((rows, size), dtype) for _ in range(4)),  # type: ignore[misc]
                   log_std=np.zeros((rows, action_dim), dtype))

    def loss_terms(self, clip_coef: float, entropy_const: float) -> np.ndarray:
        """Return (K, 6): the :class:`LossTerms` of each minibatch, in float64."""
        log_ratio = self.log_ratio.astype(np.float64)
        ratio = np.exp(log_ratio)
        return np.stack([
            -self.surrogate.mean(1, dtype=np.float64),
            0.5 * self.value.mean(1, dtype=np.float64),
            (self.log_std.astype(np.float64) + entropy_const).sum(1),
            self.penalty.mean(1, dtype=np.float64),
            ((ratio - 1.0) - log_ratio).mean(1),
            (np.abs(ratio - 1.0) > clip_coef).mean(1),
        ], axis=1)


def normalize_advantages(advantages: np.ndarray) -> np.ndarray:
    """
    Normalize each row of (K, m) advantages to zero mean, unit std (Bessel, eps 1e-8).

    Row k is minibatch k, so this is :func:`~can_policy.rl.ppo.normalize` per minibatch, for all
    minibatches of an epoch at once.
    """
    mean = advantages.mean(-1, keepdims=True)
    centered = advantages - mean
    std = np.sqrt((centered * centered).sum(-1, keepdims=True) / (advantages.shape[-1] - 1))
    return centered / (std + 1e-8)


class PPOKernel:
    """
    Losses, hand-derived gradients and gradient clipping of one module and its critic.

    The flat layout is ``list(policy.parameters()) + list(critic.parameters())``, the order in
    which the trainer hands them to the optimizer, so the optimizer state's indices agree.
    """

    def __init__(self, policy: GaussianModule, critic: ValueNetwork, config: TrainConfig,
                 dtype=None):
        """Lay out the parameters of ``policy`` (a GaussianModule) and ``critic``."""
        self.policy = policy
        self.critic = critic
        self.config = config
        self.flat = FlatParameters(list(policy.parameters()) + list(critic.parameters()), dtype)
        self.actor_size = int(self.flat.offsets[len(list(policy.parameters()))])
        """Length of the policy's part (the first) of the flat layout."""
        self.dtype = self.flat.data.dtype

        def views(net, arrays):
            return [(arrays[self.flat.index(layer.weight)], arrays[self.flat.index(layer.bias)])
                    for layer in linear_layers(net)]

        self.actor = views(policy.net, self.flat.views)
        self.actor_grads = views(policy.net, self.flat.grad_views)
        self.critic_layers = views(critic.net, self.flat.views)
        self.critic_grads = views(critic.net, self.flat.grad_views)
        self.log_std = self.flat.views[self.flat.index(policy.log_std)]
        self.log_std_grad = self.flat.grad_views[self.flat.index(policy.log_std)]
        self.action_dim = int(policy.spec.action_dim)
        self.scale = float(policy.spec.action_scale)
        self.penalty_coef = config.compensation_penalty if policy.spec.is_attribute else 0.0
        self.entropy_const = 0.5 * (1.0 + LOG_2PI) + math.log(self.scale)
        self.log_prob_const = math.log(self.scale) + 0.5 * LOG_2PI

    def gradient(self, x: np.ndarray, y: np.ndarray, old_log_prob: np.ndarray,
                 advantages: np.ndarray, critic_x: np.ndarray, old_values: np.ndarray,
                 returns: np.ndarray, terms: SampleTerms, row: int) -> None:
        """
        Write the gradient of one minibatch's loss into ``flat.grad``.

        The loss is ``L_clip + vf_coef L_V - ent_coef H + compensation_penalty mean||mu||^2``,
        as :func:`~can_policy.rl.ppo.ppo_update` builds it. The arguments are the minibatch's rows
        of the :class:`~can_policy.rl.ppo.RolloutBatch` fields, in order, except that
        ``advantages`` are already normalized when the config asks for it. The per-sample loss
        terms go to row ``row`` of ``terms``.
        """
        cfg = self.config
        n = x.shape[0]
        eps = cfg.clip_coef
        log_std = self.log_std
        terms.log_std[row] = log_std

        # Actor: mu = scale net(x); z = (y - mu) / sigma; log pi = -z.z / 2 - sum log_std - c.
        acts = mlp_forward(x, self.actor)
        mean = acts[-1] if self.scale == 1.0 else self.scale * acts[-1]
        inv_sigma = np.exp(-log_std) / self.scale
        z = y - mean
        z *= inv_sigma
        z_sq = z * z
        log_ratio = terms.log_ratio[row]
        np.subtract(z_sq @ _minus_halves(self.action_dim, z.dtype), old_log_prob, out=log_ratio)
        log_ratio -= float(log_std.sum()) + self.action_dim * self.log_prob_const
        ratio = np.exp(log_ratio)

        # Clipped surrogate -mean min(A r, A clip(r)); d/d log pi = -A r / n where the
        # unclipped term is the smaller (the max of the negatives) or they tie.
        unclipped = advantages * ratio
        clipped = np.minimum(np.maximum(ratio, 1.0 - eps), 1.0 + eps)
        clipped *= advantages
        np.minimum(unclipped, clipped, out=terms.surrogate[row])
        grad_log_prob = np.where(unclipped <= clipped, unclipped, 0.0)
        # d log pi / d log_std = z^2 - 1; d log pi / d mu = z / sigma (the -1/n goes last).
        self.log_std_grad[...] = (grad_log_prob @ z_sq - grad_log_prob.sum()) * (-1.0 / n)
        self.log_std_grad -= cfg.ent_coef
        grad_out = grad_log_prob[:, None] * z
        grad_out *= inv_sigma * (-self.scale / n)
        if self.penalty_coef:
            np.einsum('ij,ij->i', mean, mean, out=terms.penalty[row])
            grad_out += (2.0 * self.penalty_coef * self.scale / n) * mean
        mlp_backward(grad_out, acts, self.actor, self.actor_grads)

        # Critic: value loss, optionally clipped around the rollout's values.
        critic_acts = mlp_forward(critic_x, self.critic_layers)
        values = critic_acts[-1][:, 0]
        diff = values - returns
        if cfg.clip_value_loss:
            sq = diff * diff
            clipped_diff = np.minimum(np.maximum(values - old_values, -eps), eps)
            clipped_diff += old_values
            clipped_diff -= returns
            clipped_diff *= clipped_diff
            np.maximum(sq, clipped_diff, out=terms.value[row])
            diff *= sq >= clipped_diff
        else:
            np.multiply(diff, diff, out=terms.value[row])
        diff *= cfg.vf_coef / n
        mlp_backward(diff[:, None], critic_acts, self.critic_layers, self.critic_grads)

    def loss_and_grad(self, x: np.ndarray, y: np.ndarray, old_log_prob: np.ndarray,
                      advantages: np.ndarray, critic_x: np.ndarray, old_values: np.ndarray,
                      returns: np.ndarray) -> LossTerms:
        """
        Compute one minibatch's loss terms and write the gradient of the total into flat.

        As :meth:`gradient`, with the raw advantages (normalized here when the config asks).
        """
        if self.config.normalize_advantages:
            advantages = normalize_advantages(advantages)
        terms = SampleTerms.zeros(1, x.shape[0], self.action_dim, self.dtype)
        self.gradient(x, y, old_log_prob, advantages, critic_x, old_values, returns, terms, 0)
        values = terms.loss_terms(self.config.clip_coef, self.entropy_const)[0]
        return LossTerms(*(float(value) for value in values))

    def clip_grad_norm(self, max_norm: float) -> float:
        """Scale the gradient to global norm at most ``max_norm`` (torch's rule); return it."""
        grad = self.flat.grad
        total = math.sqrt(float(np.dot(grad, grad)))
        coef = max_norm / (total + 1e-6)
        if coef < 1.0:  # torch multiplies by min(coef, 1): a no-op at 1
            grad *= coef
        return total


def numpy_ppo_update(kernel: PPOKernel, optimizer: FlatAdam, batch: RolloutBatch,
                     config: TrainConfig, sizes: Sizes,
                     generator: torch.Generator, actor: bool = True) -> UpdateStats:
    """
    Run ``config.num_epochs`` epochs of minibatch PPO on ``batch`` with the numpy kernel.

    The same algorithm as :func:`~can_policy.rl.ppo.ppo_update`, step for step: the same
    permutations (drawn from ``generator``), minibatches, losses, clipping and Adam; the
    module and critic weights are read at the start and written back at the end. Without
    ``actor`` only the critic learns (the policy's part of the gradient is zeroed).
    """
    kernel.flat.pull()
    fields = [t.detach().numpy() for t in batch]
    # All fields side by side in one (B, columns) array: one gather per epoch shuffles them
    # all, and the minibatches are then row slices (views) of it.
    packed = np.concatenate([f.reshape(len(f), -1) for f in fields], axis=1).astype(
        kernel.dtype, copy=False)
    widths = np.cumsum([0] + [f.reshape(len(f), -1).shape[1] for f in fields])
    vector = [f.ndim == 1 for f in fields]
    m, k_count = config.minibatch_size, sizes.num_minibatches
    used = k_count * m
    terms = SampleTerms.zeros(config.num_epochs * k_count, m, kernel.action_dim, kernel.dtype)
    adv_column = RolloutBatch._fields.index('advantages')
    order_of_args = [RolloutBatch._fields.index(name) for name in (
        'actor_inputs', 'outputs', 'log_probs', 'advantages', 'critic_inputs', 'values',
        'returns')]
    steps = 0
    epochs = 0
    for _ in range(config.num_epochs):
        epochs += 1
        order = torch.randperm(sizes.batch_size, generator=generator).numpy()[:used]
        shuffled = packed.take(order, axis=0)
        columns = [shuffled[:, a] if one else shuffled[:, a:b]
                   for a, b, one in zip(widths[:-1], widths[1:], vector)]
        if config.normalize_advantages:
            columns[adv_column] = normalize_advantages(
                columns[adv_column].reshape(k_count, m)).reshape(-1)
        args = [columns[index] for index in order_of_args]
        for k in range(k_count):
            rows = slice(k * m, (k + 1) * m)
            minibatch = [arg[rows] for arg in args]
            kernel.gradient(*minibatch, terms=terms, row=steps)  # type: ignore[misc, arg-type]
            if not actor:
                kernel.flat.grad[:kernel.actor_size] = 0.0
            kernel.clip_grad_norm(config.max_grad_norm)
            optimizer.step()
            if config.log_std_min is not None:
                np.maximum(kernel.log_std, config.log_std_min, out=kernel.log_std)
            steps += 1
        if config.target_kl is not None:
            last = terms.log_ratio[steps - 1].astype(np.float64)
            if float(((np.exp(last) - 1.0) - last).mean()) > config.target_kl:
                break
    kernel.flat.push()
    used_terms = SampleTerms(*(field[:steps] for field in terms))
    means = used_terms.loss_terms(config.clip_coef, kernel.entropy_const).mean(0).tolist()
    returns = fields[RolloutBatch._fields.index('returns')].astype(np.float64)
    values = fields[RolloutBatch._fields.index('values')].astype(np.float64)
    var = float(returns.var(ddof=1))
    explained = float('nan') if var == 0.0 else 1.0 - float((returns - values).var(ddof=1)) / var
    return UpdateStats(*means, explained_variance=explained,  # type: ignore[misc]
                       epochs=epochs)


def make_fast_update(policy: GaussianModule, critic: ValueNetwork, config: TrainConfig,
                     dtype=None) -> tuple[PPOKernel, FlatAdam]:
    """Return the kernel and its Adam for ``policy`` and ``critic`` (config's lr and eps)."""
    kernel = PPOKernel(policy, critic, config, dtype)
    return kernel, FlatAdam(kernel.flat, config.learning_rate, config.adam_eps)

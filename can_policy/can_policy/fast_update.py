"""
The PPO update and the rollout's policy forward without autograd: hand-derived numpy kernels.

Torch's per-op and autograd overhead dominates on the CAN networks (three layers of width 64,
minibatches of 256): about 1.5 ms per gradient step, 160 steps per iteration with the paper's
settings. This module computes the same losses as :func:`can_policy.ppo.ppo_update` and their
gradients by hand, on flat numpy arrays, and applies global-norm clipping and Adam (torch's
formulas) to them: about ten times fewer interpreter round trips per gradient step.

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

import math
from typing import Dict, List, NamedTuple, Sequence, Tuple

from can_policy.config import Sizes, TrainConfig
from can_policy.ppo import RolloutBatch, UpdateStats
from can_policy.spec import LOG_2PI, NORM_EPS
import numpy as np
import torch
from torch import nn

Layers = List[Tuple[np.ndarray, np.ndarray]]
"""(weight (out, in), bias (out,)) per linear layer, as torch's ``nn.Linear`` stores them."""


def linear_layers(net: nn.Sequential) -> List[nn.Linear]:
    """Return the linear layers of an :func:`~can_policy.modules.mlp`, in order."""
    return [layer for layer in net if isinstance(layer, nn.Linear)]


def numpy_layers(net: nn.Sequential) -> Layers:
    """Return numpy views (shared memory, no copy) of the weights and biases of ``net``."""
    return [(layer.weight.detach().numpy(), layer.bias.detach().numpy())
            for layer in linear_layers(net)]


def mlp_forward(x: np.ndarray, layers: Layers) -> List[np.ndarray]:
    """
    Run Linear-Tanh-...-Linear on x (B, d); return every activation, input first.

    ``acts[k]`` is the input of layer k (the tanh output of layer k - 1); ``acts[-1]`` is the
    output of the last (linear) layer.
    """
    acts = [x]
    h = x
    last = len(layers) - 1
    for k, (w, b) in enumerate(layers):
        h = h @ w.T
        h += b
        if k < last:
            np.tanh(h, out=h)
        acts.append(h)
    return acts


def mlp_output(x: np.ndarray, layers: Layers) -> np.ndarray:
    """Return the output of Linear-Tanh-...-Linear on x (B, d)."""
    return mlp_forward(x, layers)[-1]


def mlp_backward(grad_out: np.ndarray, acts: Sequence[np.ndarray], layers: Layers,
                 grads: Layers) -> None:
    """
    Backpropagate dL/d(output) (B, out) through the MLP; write dL/dW, dL/db into ``grads``.

    ``acts`` is what :func:`mlp_forward` returned; ``grads`` holds arrays shaped like
    ``layers`` (views into a flat gradient), overwritten.
    """
    g = grad_out
    for k in range(len(layers) - 1, -1, -1):
        grad_w, grad_b = grads[k]
        np.matmul(g.T, acts[k], out=grad_w)
        np.sum(g, axis=0, out=grad_b)
        if k:
            g = g @ layers[k][0]
            h = acts[k]
            g -= g * h * h  # through tanh: g * (1 - h^2)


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


def normalization(normalizer: nn.Module, dtype=np.float32) -> Normalization:
    """
    Snapshot a :class:`~can_policy.modules.RunningNormalizer` for numpy use.

    The same float32 expressions as the module's ``forward`` (statistics in float64, then cast),
    so the result is bit-identical to it.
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

    def __init__(self, module: nn.Module, dtype=np.float32):
        """Snapshot the normalizer of ``module`` (a GaussianModule) and view its weights."""
        self.module = module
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
    """The numpy view of a :class:`~can_policy.modules.ValueNetwork` (as :class:`NumpyPolicy`)."""

    def __init__(self, critic: nn.Module, dtype=np.float32):
        """Snapshot the critic's normalizer and view its weights."""
        self.normalize = normalization(critic.normalizer, dtype)
        self.layers = numpy_layers(critic.net)

    def __call__(self, x_norm: np.ndarray) -> np.ndarray:
        """Return V for a normalized batch (B, d) as (B,)."""
        return mlp_output(x_norm, self.layers)[:, 0]


def upstream_mean_action(stages: Sequence[Tuple[NumpyPolicy, str]],
                         obs_by_instance) -> np.ndarray:
    """Return a frozen cascade's mean action in float32, as ``Cascade.mean_action`` does."""
    action = None
    for policy, instance in stages:
        state = np.asarray(obs_by_instance[instance], dtype=np.float32)
        if policy.spec.is_attribute:
            x = np.concatenate([state, action], axis=-1)
            action = action + policy.weight * policy.mean(policy.normalize(x))
        else:
            action = policy.mean(policy.normalize(state))
    return action


def gaussian_log_prob(y: np.ndarray, mean: np.ndarray, log_std: np.ndarray,
                      scale: float) -> np.ndarray:
    """Return log N(y; mean, (scale exp(log_std))^2) summed over the last axis (numpy)."""
    z = (y - mean) / (scale * np.exp(log_std))
    return (-0.5 * z * z - log_std - (math.log(scale) + 0.5 * LOG_2PI)).sum(-1)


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

    def split(self, flat: np.ndarray) -> List[np.ndarray]:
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
                 betas: Tuple[float, float] = (0.9, 0.999)):
        """Start with zero moments at step 0."""
        self.flat = flat
        self.exp_avg = np.zeros_like(flat.data)
        self.exp_avg_sq = np.zeros_like(flat.data)
        self.steps = 0
        self.param_groups = [{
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

    def state_dict(self) -> Dict:
        """Return the state in the layout of torch Adam's state dict (tensors are copies)."""
        state = {}
        if self.steps:
            moments = zip(self.flat.split(self.exp_avg), self.flat.split(self.exp_avg_sq))
            for index, (m, v) in enumerate(moments):
                state[index] = {'step': torch.tensor(float(self.steps)),
                                'exp_avg': torch.from_numpy(m.copy()),
                                'exp_avg_sq': torch.from_numpy(v.copy())}
        groups = [{key: (list(value) if key == 'params' else value)
                   for key, value in group.items()} for group in self.param_groups]
        return {'state': state, 'param_groups': groups}

    def load_state_dict(self, state_dict: Dict) -> None:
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
    """The loss terms of one minibatch (floats), as :class:`~can_policy.ppo.UpdateStats`."""

    policy_loss: float
    value_loss: float
    entropy: float
    penalty: float
    approx_kl: float
    clip_fraction: float


class PPOKernel:
    """
    Losses, hand-derived gradients and gradient clipping of one module and its critic.

    The flat layout is ``list(policy.parameters()) + list(critic.parameters())``, the order in
    which the trainer hands them to the optimizer, so the optimizer state's indices agree.
    """

    def __init__(self, policy: nn.Module, critic: nn.Module, config: TrainConfig, dtype=None):
        """Lay out the parameters of ``policy`` (a GaussianModule) and ``critic``."""
        self.policy = policy
        self.critic = critic
        self.config = config
        self.flat = FlatParameters(list(policy.parameters()) + list(critic.parameters()), dtype)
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
        self.scale = float(policy.spec.action_scale)
        self.penalty_coef = config.compensation_penalty if policy.spec.is_attribute else 0.0
        self.entropy_const = 0.5 * (1.0 + LOG_2PI) + math.log(self.scale)

    def loss_and_grad(self, x: np.ndarray, y: np.ndarray, old_log_prob: np.ndarray,
                      advantages: np.ndarray, critic_x: np.ndarray, old_values: np.ndarray,
                      returns: np.ndarray) -> LossTerms:
        """
        Compute the loss terms of one minibatch and write the gradient of the total into flat.

        The total is ``L_clip + vf_coef L_V - ent_coef H + compensation_penalty mean||mu||^2``,
        exactly as :func:`~can_policy.ppo.ppo_update` builds it; the arguments are the
        minibatch's rows of the :class:`~can_policy.ppo.RolloutBatch` fields, in order.
        """
        cfg = self.config
        n = x.shape[0]
        eps = cfg.clip_coef
        log_std = self.log_std

        # Actor forward: mu, log pi, ratio.
        acts = mlp_forward(x, self.actor)
        mean = self.scale * acts[-1]
        sigma = self.scale * np.exp(log_std)
        z = (y - mean) / sigma
        log_prob = (-0.5 * z * z - log_std - (math.log(self.scale) + 0.5 * LOG_2PI)).sum(-1)
        log_ratio = log_prob - old_log_prob
        ratio = np.exp(log_ratio)
        if cfg.normalize_advantages:
            advantages = (advantages - advantages.mean()) / (advantages.std(ddof=1) + 1e-8)

        # Clipped surrogate and its gradient with respect to log pi.
        unclipped = -advantages * ratio
        clipped = -advantages * np.clip(ratio, 1.0 - eps, 1.0 + eps)
        policy_loss = float(np.maximum(unclipped, clipped).mean())
        grad_log_prob = np.where(unclipped >= clipped, advantages, 0.0) * ratio
        grad_log_prob *= -1.0 / n
        # d log pi / d mu = z / sigma; d log pi / d log_std = z^2 - 1.
        z_over_sigma = z / sigma
        grad_mean = grad_log_prob[:, None] * z_over_sigma
        self.log_std_grad[...] = grad_log_prob @ (z * z - 1.0) - cfg.ent_coef
        if self.penalty_coef:
            penalty = float((mean * mean).sum(-1).mean())
            grad_mean += (2.0 * self.penalty_coef / n) * mean
        else:
            penalty = 0.0
        grad_mean *= self.scale
        mlp_backward(grad_mean, acts, self.actor, self.actor_grads)

        # Critic: value loss, optionally clipped around the rollout's values.
        critic_acts = mlp_forward(critic_x, self.critic_layers)
        diff = critic_acts[-1][:, 0] - returns
        if cfg.clip_value_loss:
            clipped_diff = old_values + np.clip(critic_acts[-1][:, 0] - old_values, -eps, eps)
            clipped_diff -= returns
            sq = diff * diff
            sq_clipped = clipped_diff * clipped_diff
            value_loss = 0.5 * float(np.maximum(sq, sq_clipped).mean())
            grad_v = np.where(sq >= sq_clipped, diff, 0.0)
        else:
            value_loss = 0.5 * float((diff * diff).mean())
            grad_v = diff.copy()
        grad_v *= cfg.vf_coef / n
        mlp_backward(grad_v[:, None], critic_acts, self.critic_layers, self.critic_grads)

        entropy = float((log_std + self.entropy_const).sum())
        approx_kl = float(((ratio - 1.0) - log_ratio).mean())
        clip_fraction = float((np.abs(ratio - 1.0) > eps).mean())
        return LossTerms(policy_loss, value_loss, entropy, penalty, approx_kl, clip_fraction)

    def clip_grad_norm(self, max_norm: float) -> float:
        """Scale the gradient to global norm at most ``max_norm`` (torch's rule); return it."""
        grad = self.flat.grad
        total = math.sqrt(float(np.dot(grad, grad)))
        grad *= min(max_norm / (total + 1e-6), 1.0)
        return total


def numpy_ppo_update(kernel: PPOKernel, optimizer: FlatAdam, batch: RolloutBatch,
                     config: TrainConfig, sizes: Sizes,
                     generator: torch.Generator) -> UpdateStats:
    """
    Run ``config.num_epochs`` epochs of minibatch PPO on ``batch`` with the numpy kernel.

    The same algorithm as :func:`~can_policy.ppo.ppo_update`, step for step: the same
    permutations (drawn from ``generator``), minibatches, losses, clipping and Adam; the
    module and critic weights are read at the start and written back at the end.
    """
    kernel.flat.pull()
    dtype = kernel.dtype
    columns = [np.asarray(t.detach().numpy(), dtype=dtype) for t in (
        batch.actor_inputs, batch.outputs, batch.log_probs, batch.advantages,
        batch.critic_inputs, batch.values, batch.returns)]
    totals = np.zeros(6)
    steps = 0
    epochs = 0
    m = config.minibatch_size
    for _ in range(config.num_epochs):
        epochs += 1
        order = torch.randperm(sizes.batch_size, generator=generator).numpy()
        # One gather per epoch; the minibatches are then contiguous slices.
        shuffled = [column[order[:sizes.num_minibatches * m]] for column in columns]
        epoch_kl = 0.0
        for k in range(sizes.num_minibatches):
            rows = slice(k * m, (k + 1) * m)
            terms = kernel.loss_and_grad(*(column[rows] for column in shuffled))
            kernel.clip_grad_norm(config.max_grad_norm)
            optimizer.step()
            totals += terms
            epoch_kl = terms.approx_kl
            steps += 1
        if config.target_kl is not None and epoch_kl > config.target_kl:
            break
    kernel.flat.push()
    means = (totals / max(steps, 1)).tolist()
    returns = columns[6].astype(np.float64)
    values = columns[5].astype(np.float64)
    var = float(returns.var(ddof=1))
    explained = float('nan') if var == 0.0 else 1.0 - float((returns - values).var(ddof=1)) / var
    return UpdateStats(*means, explained_variance=explained, epochs=epochs)


def make_fast_update(policy: nn.Module, critic: nn.Module, config: TrainConfig,
                     dtype=None) -> Tuple[PPOKernel, FlatAdam]:
    """Return the kernel and its Adam for ``policy`` and ``critic`` (config's lr and eps)."""
    kernel = PPOKernel(policy, critic, config, dtype)
    return kernel, FlatAdam(kernel.flat, config.learning_rate, config.adam_eps)

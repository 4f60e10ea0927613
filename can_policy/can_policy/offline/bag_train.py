"""
PPO from bags: update a module with transitions recorded through the ROS graph.

The module ran as an attribute_node with ``explore:=true``, so every Action it published holds a
sampled output and its log-probability. :func:`train_from_bags` rebuilds the module's
transitions from the bags (:mod:`can_policy.offline.bag_transitions`), checks that they were
produced by the checkpoint being trained (the log-probabilities it computes for the logged
outputs must equal the logged ones), computes GAE with the module's critic (terminated and
truncated kept apart; a time limit bootstraps from V of the final state, which sim_node
publishes), and runs the same PPO update as the in-process trainer, on the same backend
switch (:class:`can_policy.rl.trainer.PPOUpdate`, ``update_backend``). The result is
a new checkpoint, critic included, ready to be swapped into the running graph.

Bags are read a chunk at a time and turned into transitions with numpy
(:func:`can_policy.offline.bag_transitions.iter_transitions`); a bag larger than memory is
trained in batches of ``batch_steps`` transitions (whole episodes), one PPO update per batch,
each batch's old log-probabilities those of the checkpoint that recorded the bags (the
importance ratio stays pi_new / pi_behaviour). A directory of bags (``bags/loop`` holding
``iter_0``, ``iter_1``, ...) trains in one command.

Console use (``ros2 run can_policy train_from_bags``)::

    train_from_bags --task point_mass:reach --instance reach --init runs/loop/iter_0 \
        --bags bags/loop/iter_0 --out runs/loop/iter_1
    train_from_bags --task point_mass:reach --init runs/loop/iter_0 --bags bags/loop \
        --out runs/loop/all --batch-steps 100000
"""

import argparse
import copy
import dataclasses
import json
from pathlib import Path
import sys
from typing import NamedTuple, Optional, Sequence

from can_bag import BagError
from can_policy.model import checkpoint as ckpt
from can_policy.model.inference import clip_to_limits
from can_policy.model.modules import load_critic, load_module, save_module, weight_schedule
from can_policy.offline.bag_transitions import iter_transitions, TransitionError, Transitions
from can_policy.rl.config import Sizes, TrainConfig
from can_policy.rl.ppo import compute_gae, RolloutBatch
from can_policy.rl.trainer import build_learner, PPOUpdate
from can_sim.env import make_env
import numpy as np
import torch

LOG_PROB_TOLERANCE = 1e-3
"""Largest |recomputed - logged| log-probability accepted (the node computes in float64)."""
BATCH_STEPS = 262_144
"""Default transitions per PPO update: a bag of the ppo_loop is one batch, memory stays bounded."""


class BagUpdateResult(NamedTuple):
    """What one update from bags did."""

    checkpoint: Path
    """Stem of the written checkpoint."""
    steps: int
    """Transitions used."""
    episodes: int
    """Complete episodes used."""
    mean_return: float
    """Mean undiscounted return (R_0 + R_i) of those episodes."""
    skipped_episodes: dict
    """Episodes left out, by reason."""
    log_prob_error: float
    """Largest |recomputed - logged| log-probability."""
    policy_loss: float
    value_loss: float
    approx_kl: float
    updates: int = 1
    """PPO updates run (one per batch of ``batch_steps`` transitions)."""


def _inputs(transitions: Transitions, instances: Sequence[str], instance: str, module):
    """Actor inputs (T, d_in) and critic inputs of s and s' (T, d_c) from the transitions."""
    state = transitions.obs[instance]
    if transitions.upstream_action is None:
        actor = state
    else:
        # The logged a_{i-1} as the module read it (clipped when its spec has the limits).
        upstream = clip_to_limits(module.spec, transitions.upstream_action)
        actor = np.concatenate([state, upstream], axis=1)
    critic = np.concatenate([transitions.obs[i] for i in instances], axis=1)
    next_critic = np.concatenate([transitions.next_obs[i] for i in instances], axis=1)
    return actor, critic, next_critic


def train_from_bags(bags: Sequence[str], init: str, out: str, config: TrainConfig,
                    iteration: int = 0, seed: int = 0, batch_steps: int = BATCH_STEPS,
                    on_warning=None) -> BagUpdateResult:
    """
    Run PPO updates of the module ``init`` on the transitions in ``bags``; write ``out``.

    ``config`` gives the task, the instance (and for an attribute module the upstream, which
    only fixes the task's slots here: the upstream actions come from the bags) and the PPO
    settings (epochs, minibatch size, learning rate, clipping, GAE). ``iteration`` sets the
    compensation weight w_i by the trainer's schedule. One update per ``batch_steps``
    transitions (0: one update on everything). Damaged or cut bags are read around, one line
    each to ``on_warning``. Raises TransitionError or CheckpointError naming what does not fit.
    """
    env = make_env(config.task, num_envs=1)
    setup = build_learner(config, env)
    slot = ckpt.slot_from_env(env, setup.instance)
    # The checkpoint's own spec (its name, scale and limits) is kept: it sampled the bags.
    module = load_module(init, slot)
    critic = load_critic(init) or setup.critic
    if module.spec.is_attribute:
        module.set_weight(weight_schedule(iteration, config.weight_initial, config.weight_final,
                                          config.weight_ramp_iterations))
    behaviour = copy.deepcopy(module)  # the policy that sampled the bags, never updated
    generator = torch.Generator().manual_seed(seed)
    steps, updates, error = 0, 0, 0.0
    returns_all = []
    stats = None
    skipped: dict = {}
    for transitions in iter_transitions(bags, config.task, setup.instance, None, batch_steps,
                                        on_warning):
        stats, batch_error = _update(module, behaviour, critic, transitions, setup, config,
                                     generator, init)
        error = max(error, batch_error)
        steps += transitions.num_steps
        updates += 1
        returns_all.append(transitions.episode_returns())
        skipped = transitions.skipped_episodes
    returns = np.concatenate(returns_all)
    summary = {'source': 'bags', 'bags': [str(b) for b in bags], 'init': str(init),
               'iteration': iteration, 'steps': steps, 'episodes': int(len(returns)),
               'mean_return': float(returns.mean()), 'updates': updates}
    stem = save_module(module, out, config=dataclasses.asdict(config), training=summary,
                       critic=critic)
    assert stats is not None  # iter_transitions yields a batch or raises
    return BagUpdateResult(stem, steps, len(returns), float(returns.mean()), skipped, error,
                           stats.policy_loss, stats.value_loss, stats.approx_kl, updates)


def _update(module, behaviour, critic, transitions: Transitions, setup, config, generator,
            init):
    """One PPO update on one batch of transitions; return its stats and log-prob error."""
    actor_raw, critic_raw, next_critic_raw = _inputs(transitions, setup.critic_instances,
                                                     setup.instance, module)
    with torch.no_grad():
        actor = torch.from_numpy(actor_raw).float()
        y = torch.from_numpy(transitions.output).float()
        _, old_log_probs = behaviour.log_prob_from_normalized(behaviour.normalizer(actor), y)
        x_norm = module.normalizer(actor)
        c_norm = critic.normalizer(torch.from_numpy(critic_raw).float())
        values = critic(c_norm).double().numpy()
        next_values = critic(critic.normalizer(
            torch.from_numpy(next_critic_raw).float())).double().numpy()
    error = float(np.abs(old_log_probs.double().numpy() - transitions.log_prob).max())
    if error > LOG_PROB_TOLERANCE:
        raise TransitionError(
            f'the logged actions were not sampled by {init}: log-probabilities differ by up to '
            f'{error:.3g} (record the bags with this checkpoint and explore:=true)')
    gae = compute_gae(transitions.reward[:, None], values[:, None], next_values[:, None],
                      transitions.terminated[:, None], transitions.truncated[:, None],
                      config.gamma, config.gae_lambda)
    steps = transitions.num_steps
    minibatch = min(config.minibatch_size, steps)
    sizes = Sizes(batch_size=steps, num_minibatches=max(1, steps // minibatch),
                  num_iterations=1)
    config = dataclasses.replace(config, minibatch_size=minibatch)
    batch = RolloutBatch(
        actor_inputs=x_norm, outputs=y, log_probs=old_log_probs,
        critic_inputs=c_norm, values=torch.from_numpy(values).float(),
        advantages=torch.from_numpy(gae.advantages[:, 0]).float(),
        returns=torch.from_numpy(gae.returns[:, 0]).float())
    # The trainer's update, on the backend config.update_backend names (its optimizer is made
    # for this batch's minibatch size, so each batch's update starts a fresh Adam).
    stats = PPOUpdate(module, critic, config)(batch, sizes, generator)
    module.normalizer.update(actor_raw, config.norm_max_count, config.norm_min_var)
    critic.normalizer.update(critic_raw, config.norm_max_count, config.norm_min_var)
    return stats, error


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``train_from_bags``."""
    parser = argparse.ArgumentParser(description='One PPO update of a CAN module from bags.')
    parser.add_argument('--task', required=True, help='task the bags were recorded on')
    parser.add_argument('--instance', default='', help="instance trained ('reach': base)")
    parser.add_argument('--upstream', nargs='*', default=[],
                        help='INSTANCE=CHECKPOINT of the frozen upstream modules')
    parser.add_argument('--init', required=True, help='checkpoint that recorded the bags')
    parser.add_argument('--bags', nargs='+', required=True,
                        help='bag directories or .mcap files, or directories of bags')
    parser.add_argument('--out', required=True, help='checkpoint to write')
    parser.add_argument('--iteration', type=int, default=0)
    parser.add_argument('--learning-rate', type=float, default=TrainConfig.learning_rate)
    parser.add_argument('--num-epochs', type=int, default=TrainConfig.num_epochs)
    parser.add_argument('--minibatch-size', type=int, default=TrainConfig.minibatch_size)
    parser.add_argument('--update-backend', default=TrainConfig.update_backend,
                        help="'numpy' (default) or 'torch', as train's")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--batch-steps', type=int, default=BATCH_STEPS,
                        help='transitions per PPO update (0: one update on everything)')
    args = parser.parse_args(argv)
    config = TrainConfig(task=args.task, instance=args.instance, upstream=tuple(args.upstream),
                         learning_rate=args.learning_rate, num_epochs=args.num_epochs,
                         minibatch_size=args.minibatch_size,
                         update_backend=args.update_backend, progress=False,
                         tensorboard=False, plot=False)

    def warn(text: str) -> None:
        print(f'train_from_bags: warning: {text}', file=sys.stderr, flush=True)

    try:
        result = train_from_bags(args.bags, args.init, args.out, config, args.iteration,
                                 args.seed, args.batch_steps, warn)
    except (TransitionError, ckpt.CheckpointError, BagError, ValueError, OSError) as exc:
        print(f'train_from_bags: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('train_from_bags: interrupted; nothing written', file=sys.stderr)
        return 130
    print(json.dumps(result._asdict(), default=str))
    return 0


if __name__ == '__main__':
    sys.exit(main())

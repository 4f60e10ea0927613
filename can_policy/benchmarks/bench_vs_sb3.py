"""
Throughput of the CAN trainer against Stable-Baselines3 PPO on the point-mass base task.

Both train the base module (reach) for the same number of env steps with matched PPO settings
(rollout num_envs x num_steps, minibatch 256, 20 epochs, Adam lr 1e-4 eps 1e-5, gamma, lambda,
clip, no value clipping, advantage normalization, value and entropy coefficients, gradient clip,
separate actor and critic MLPs with two tanh hidden layers of 64, log-std init, CPU, one torch
and one BLAS thread, pinned to one core) on the same simulator core at a fixed random level:
the CAN trainer (default ``update_backend='numpy'``; ``--backend torch`` for the autograd
reference) on one batched ``can_sim`` env, SB3 on a DummyVecEnv of the same number of Gymnasium
wrappers (``can_sim.gym_env.CanReachEnv``) around single ``can_sim`` envs. Prints
env-steps/s and wall time of both and the ratio. The CAN time includes its setup (env, modules,
final checkpoint); the SB3 time is ``learn()`` alone. Usage::

    python can_policy/benchmarks/bench_vs_sb3.py --steps 204800
"""

import argparse
import os
import tempfile
import time

from can_policy.rl.config import TrainConfig
from can_policy.rl.numpy_update import limit_blas_threads
from can_policy.rl.trainer import train
import torch


def main():
    """Run both trainers and print their throughput."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--steps', type=int, default=204_800, help='env steps for each')
    parser.add_argument('--num-envs', type=int, default=32)
    parser.add_argument('--num-steps', type=int, default=64)
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--backend', choices=('numpy', 'torch'), default='numpy',
                        help='update backend of the CAN trainer')
    parser.add_argument('--cpu', type=int, default=None,
                        help='core to pin to (default: the first one this process may use)')
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        cpu = min(os.sched_getaffinity(0)) if args.cpu is None else args.cpu
        os.sched_setaffinity(0, {cpu})
    torch.set_num_threads(1)
    limit_blas_threads(1)

    config = TrainConfig(task='point_mass:reach', total_env_steps=args.steps,
                         num_envs=args.num_envs, num_steps=args.num_steps, curriculum='none',
                         terminal_random_level=args.random_level, seed=args.seed,
                         update_backend=args.backend,
                         out_dir=tempfile.mkdtemp(prefix='can_bench_'), progress=False,
                         plot=False, tensorboard=False, checkpoint_every=10**9)
    start = time.perf_counter()
    result = train(config)
    ours_wall = time.perf_counter() - start
    ours = result.env_steps / ours_wall

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from can_sim.gym_env import CanReachEnv
    vec = make_vec_env(CanReachEnv, n_envs=args.num_envs, seed=args.seed,
                       env_kwargs={'random_level': args.random_level})
    model = PPO('MlpPolicy', vec, learning_rate=config.learning_rate, n_steps=args.num_steps,
                batch_size=config.minibatch_size, n_epochs=config.num_epochs,
                gamma=config.gamma, gae_lambda=config.gae_lambda, clip_range=config.clip_coef,
                clip_range_vf=config.clip_coef if config.clip_value_loss else None,
                normalize_advantage=config.normalize_advantages, target_kl=config.target_kl,
                ent_coef=config.ent_coef, vf_coef=config.vf_coef,
                max_grad_norm=config.max_grad_norm, seed=args.seed, device='cpu', verbose=0,
                policy_kwargs={'net_arch': {'pi': list(config.hidden_sizes),
                                            'vf': list(config.hidden_sizes)},
                               'activation_fn': torch.nn.Tanh,
                               'log_std_init': config.log_std_init,
                               'optimizer_kwargs': {'eps': config.adam_eps}})
    assert model.n_steps * model.n_envs == config.num_envs * config.num_steps
    start = time.perf_counter()
    model.learn(total_timesteps=result.env_steps)
    sb3_wall = time.perf_counter() - start
    sb3 = model.num_timesteps / sb3_wall

    print(f'env steps: CAN {result.env_steps}, SB3 {model.num_timesteps} '
          f'({config.num_envs} envs x {config.num_steps} steps, minibatch '
          f'{config.minibatch_size}, {config.num_epochs} epochs; CAN backend {args.backend})')
    print(f'CAN trainer: {ours:9.0f} env-steps/s, wall {ours_wall:7.1f} s (incl. setup; '
          f'{result.steps_per_second:.0f}/s in the training loop)')
    print(f'SB3 PPO:     {sb3:9.0f} env-steps/s, wall {sb3_wall:7.1f} s (learn() only)')
    print(f'ratio CAN / SB3: {ours / sb3:.2f}x')


if __name__ == '__main__':
    main()

"""
Throughput of can_sim.BatchedEnv next to a plain mujoco.mj_step loop, on one core.

Run: ``PYTHONPATH=can_sim python can_sim/benchmarks/bench_batched.py [--envs 64] [--steps 3000]``

One env-step is one control step of one env (``substeps`` physics steps). The batched figure
includes everything a training loop pays: action checks and clipping, the MuJoCo rollout, every
attribute's update and reward, and resets of the envs whose episode ended. The baseline steps one
MjData of the same compiled model (attribute bodies included) with mujoco.mj_step in a Python
loop and is reported both as physics steps/s and as env-steps/s (divided by ``substeps``).
Each figure is the best of ``--repeat`` runs, taken in turn, since the machine may be shared.
"""

import argparse
import os
import time

import can_sim
import mujoco
import numpy as np


def bench_env(task: str, num_envs: int, steps: int, observe: bool) -> float:
    """Env-steps per second of ``task`` with random actions and resets of ended envs."""
    env = can_sim.make_env(task, num_envs)
    env.reset(seed=0, random_level=1.0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, (64, num_envs, env.action_dim))
    for k in range(50):
        env.step(actions[k % 64])
    t0 = time.perf_counter()
    for k in range(steps):
        r = env.step(actions[k % 64])
        done = r.terminated | r.truncated
        if done.any():
            env.reset_envs(done, 1.0)
        if observe:
            env.observe('reach')
    return steps * num_envs / (time.perf_counter() - t0)


def bench_mj_step(task: str, steps: int) -> float:
    """Physics steps per second of a plain mj_step loop on the task's model."""
    env = can_sim.make_env(task, 1)
    model = env.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1.0, 1.0, (64, model.nu))
    for k in range(100):
        data.ctrl[:] = ctrl[k % 64]
        mujoco.mj_step(model, data)
    t0 = time.perf_counter()
    for k in range(steps):
        data.ctrl[:] = ctrl[k % 64]
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--envs', type=int, default=64)
    parser.add_argument('--steps', type=int, default=3000, help='batched control steps')
    parser.add_argument('--core', type=int, default=None, help='CPU to pin to (default: first)')
    parser.add_argument('--repeat', type=int, default=3, help='runs per figure (best kept)')
    args = parser.parse_args()
    core = args.core if args.core is not None else min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    print(f'pinned to CPU {core}; mujoco {mujoco.__version__}; {args.envs} envs; '
          f'best of {args.repeat}')
    tasks = ('point_mass:reach',
             'point_mass:reach+obstacle+door+speed_limit+force',
             'articulated:reach',
             'articulated:reach+obstacle+door+speed_limit+force')
    for task in tasks:
        env = can_sim.make_env(task, 1)
        sub = env.config.substeps
        phys = batched = with_obs = 0.0
        for _ in range(args.repeat):
            phys = max(phys, bench_mj_step(task, 20 * args.steps))
            batched = max(batched, bench_env(task, args.envs, args.steps, observe=False))
            with_obs = max(with_obs, bench_env(task, args.envs, args.steps // 2, observe=True))
        print(f'{task}\n'
              f'  mj_step loop : {phys:10.0f} physics steps/s = {phys / sub:9.0f} env-steps/s '
              f'({sub} substeps)\n'
              f'  BatchedEnv   : {batched:10.0f} env-steps/s  (x{batched / (phys / sub):.2f} '
              f'the mj_step loop)\n'
              f'  + observe()  : {with_obs:10.0f} env-steps/s')


if __name__ == '__main__':
    main()

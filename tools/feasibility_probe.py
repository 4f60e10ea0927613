#!/usr/bin/env python3
r"""
How many episodes of a task can be done cleanly at all: a lower bound by random shooting (#12).

For each episode, ``--samples`` copies of it are stepped together (``BatchedEnv.reset(...,
same_episode=True)``): copy 0 runs the cascade alone (deterministic); the other copies perturb
it with a piecewise-constant random draw u (a fresh normal draw every 5, 10 or 20 steps), half
of them additively all episode long (a + s u, s up to ``--sigma`` times the actuator
half-range), half as a detour (the action blended toward a random one, (1 - w) a + w h u with
w drawn in [0, 1], for the first T steps, T drawn up to half the episode, the cascade alone
after it), clipped to the actuator limits. An episode *has a clean solution* where some copy
reaches the target
with no step violating an attribute. That is an existence proof per episode, so the share is a
lower bound on the feasible share (a better search can only find more), beside the cascade's
own clean share on the same episodes.

    ./can-env python tools/feasibility_probe.py --task articulated:reach+obstacle \\
        --modules reach=can_policy/models/articulated_base --episodes 100 --seed 1

Episodes are drawn from ``--seed`` (use a tuning seed: this measures the task, not a module).
It prints one line per task and, with ``--json``, writes the per-episode outcome.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

HOLDS = (5, 10, 20)


def probe_episode(env, cascade, seed: int, sigma: float, random_level: float,
                  rng: np.random.Generator) -> dict:
    """Step every copy of one episode to its end; return what the copies achieved."""
    import torch
    n = env.num_envs
    env.reset(seed=seed, random_level=random_level, same_episode=True)
    half = (env.action_high - env.action_low) / 2.0
    centre = (env.action_high + env.action_low) / 2.0
    copy = np.arange(n)
    additive = copy % 2 == 1
    scale = np.where(additive, sigma * copy / max(n - 1, 1), 0.0)
    blend = np.where(additive | (copy == 0), 0.0, rng.uniform(0.0, 1.0, n))
    detour_steps = rng.integers(1, env.config.episode_steps // 2 + 1, n)
    hold = np.array([HOLDS[k % len(HOLDS)] for k in range(n)])
    offset = np.zeros((n, env.action_dim))
    active = np.ones(n, bool)
    violated = np.zeros(n, bool)
    success = np.zeros(n, bool)
    generator = torch.Generator().manual_seed(seed)
    step = 0
    while active.any():
        renew = step % hold == 0
        offset[renew] = rng.standard_normal((int(renew.sum()), env.action_dim))
        obs = {inst: env.observe(inst) for inst in cascade.observed_instances}
        action = cascade.act(obs, deterministic=True, generator=generator).action
        action = np.asarray(action, dtype=np.float64) + scale[:, None] * half * offset
        w = np.where(step < detour_steps, blend, 0.0)[:, None]
        action = (1.0 - w) * action + w * (centre + half * np.clip(offset, -1.0, 1.0))
        result = env.step(np.clip(action, env.action_low, env.action_high))
        violated[active] |= (result.terms[active][:, 1:] < 0.0).any(axis=1)
        done = (result.terminated | result.truncated) & active
        success[done] = result.success[done]
        active &= ~done
        step += 1
    clean = success & ~violated
    return {'seed': seed, 'cascade_clean': bool(clean[0]), 'cascade_success': bool(success[0]),
            'clean_copies': int(clean.sum()), 'any_clean': bool(clean.any()),
            'any_success': bool(success.any())}


def main(argv=None) -> int:
    """Probe one task; print the shares; exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1].strip())
    parser.add_argument('--task', required=True)
    parser.add_argument('--modules', nargs='+', required=True,
                        help='INSTANCE=CHECKPOINT, as can_evaluate takes them')
    parser.add_argument('--episodes', type=int, default=100)
    parser.add_argument('--samples', type=int, default=256, help='copies of each episode')
    parser.add_argument('--sigma', type=float, default=1.0,
                        help='largest offset scale, in actuator half-ranges')
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--json', default='')
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.samples < 2 or not args.sigma > 0.0:
        parser.error('--episodes >= 1, --samples >= 2, --sigma > 0')
    import can_sim
    from can_policy.cli.train import check_task
    import torch
    torch.set_num_threads(1)  # batches of 1024 rows: threads only contend with the physics
    from can_policy.model.checkpoint import CheckpointError
    from can_policy.model.modules import load_cascade
    from can_policy.rl.trainer import parse_upstream
    try:
        check_task(args.task)
        env = can_sim.make_env(args.task, args.samples)
        pairs = parse_upstream(args.modules, tuple(env.instances))
        order = {inst: k for k, inst in enumerate(env.instances)}
        pairs.sort(key=lambda pair: order[pair[0]])
        cascade = load_cascade(pairs, env)
    except (CheckpointError, ValueError, OSError) as error:
        print(f'feasibility_probe: {error}', file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    seeds = np.random.SeedSequence([args.seed, 7]).generate_state(args.episodes)
    start = time.perf_counter()
    episodes = [probe_episode(env, cascade, int(s), args.sigma, args.random_level, rng)
                for s in seeds]
    share = {key: float(np.mean([e[key] for e in episodes]))
             for key in ('cascade_clean', 'cascade_success', 'any_clean', 'any_success')}
    print(f'{args.task} ({" ".join(args.modules)}): {args.episodes} episodes at level '
          f'{args.random_level}, seed {args.seed}: a clean solution found in '
          f'{100 * share["any_clean"]:.1f} % (lower bound on the feasible share; '
          f'{args.samples} copies, sigma {args.sigma}); the cascade alone clean in '
          f'{100 * share["cascade_clean"]:.1f} %, reached in '
          f'{100 * share["cascade_success"]:.1f} % '
          f'[{time.perf_counter() - start:.0f} s, load {os.getloadavg()[0]:.2f}]', flush=True)
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump({'args': vars(args), 'share': share, 'episodes': episodes}, stream,
                      indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())

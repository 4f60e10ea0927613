"""
One Gymnasium env stepped one call at a time (SB3, CleanRL), against the raw physics (issue 17).

For each task it measures env-steps/s of

- the raw physics: the env's own model stepped by a persistent ``mujoco.rollout.Rollout`` of
  one env, ``substeps`` physics steps a call, one call per env step (what the env pays for
  MuJoCo, nothing else);
- ``CanEnv.step`` (can_sim.gym_env, on the float fast path can_sim.fast.FastEnv), resetting
  at the end of each episode, random actions;
- the same through ``gymnasium.make`` (its checker and order wrappers).

It prints the ratio to the raw physics beside the target (>= 0.3x), each figure with the load
average, best of ``--repeat`` runs:

    ./can-env python can_sim/benchmarks/bench_gym.py --steps 20000 --repeat 3
"""

import argparse
import os
import sys
import time

from can_sim.env import CONTROL_SPEC, make_env
from can_sim.gym_env import CanEnv, GYM_IDS
import gymnasium as gym
import mujoco
from mujoco import rollout as mj_rollout
import numpy as np

TARGET = 0.3
TASKS = tuple(GYM_IDS.values())
"""Every registered task: each robot's reach and its four single-attribute tasks."""


def load() -> str:
    """Return the 1-minute load average as text."""
    return f'load {os.getloadavg()[0]:.2f}'


def raw_physics(task: str, steps: int) -> float:
    """Env-steps/s of the task's model under a one-env rollout of ``substeps`` a call."""
    env = make_env(task, 1)
    env.reset(seed=0)
    model = env.model
    data = mujoco.MjData(model)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ncontrol = mujoco.mj_stateSize(model, CONTROL_SPEC)
    substeps = env.config.substeps
    state = np.zeros((1, nstate))
    mujoco.mj_getState(model, data, state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.zeros((1, substeps, ncontrol))
    out = np.zeros((1, substeps, nstate))
    rollout = mj_rollout.Rollout(nthread=0)
    start = time.perf_counter()
    for _ in range(steps):
        rollout.rollout([model], [data], state, control, control_spec=CONTROL_SPEC,
                        skip_checks=True, nstep=substeps, state=out, initial_warmstart=None,
                        sensordata=None)
        state[:] = out[:, -1]
    return steps / (time.perf_counter() - start)


def gym_steps(env: gym.Env, steps: int) -> float:
    """Env-steps/s of ``env.step`` with random actions, resetting at each episode's end."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (steps,) + env.action_space.shape)
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> int:
    """Measure every task and print the ratios beside the target."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--steps', type=int, default=20000)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--tasks', nargs='+', default=list(TASKS))
    args = parser.parse_args()
    if args.steps < 100 or args.repeat < 1:
        parser.error('--steps >= 100, --repeat >= 1')
    ids = {task: env_id for env_id, task in GYM_IDS.items()}
    for task in args.tasks:
        try:
            CanEnv(task)
        except (ValueError, KeyError) as exc:
            parser.error(f'--tasks {task}: {exc}')
        raw = max(raw_physics(task, args.steps) for _ in range(args.repeat))
        single = max(gym_steps(CanEnv(task), args.steps) for _ in range(args.repeat))
        line = (f'{task}: raw physics {raw:,.0f} env-steps/s; CanEnv {single:,.0f} '
                f'({single / raw:.2f}x)')
        if task in ids:
            made = max(gym_steps(gym.make(ids[task]), args.steps) for _ in range(args.repeat))
            line += f'; gymnasium.make({ids[task]!r}) {made:,.0f} ({made / raw:.2f}x)'
        verdict = 'met' if single / raw >= TARGET else 'NOT met'
        print(f'{line}; target >= {TARGET}x: {verdict} [{load()}]', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

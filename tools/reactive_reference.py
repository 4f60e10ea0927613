#!/usr/bin/env python3
r"""
A hand-written obstacle compensation on a module's own S_i: what a learned one could reach (#12).

The reference adds, to the clipped upstream action, a push away from the obstacle that grows
from 0 at ``--off`` m of clearance to ``--gain`` at contact, and is 0 farther out (as sparse
as a gated module):

- point mass: the push points from the obstacle's centre to the robot at their closest
  approach within ``--horizon`` s at constant velocities, and the clearance is the one
  predicted there (both from S_i: obstacle_dx/dy, obstacle_vx/vy, root_x/y_vel, radius);
- articulated: for every capsule, the joint-space gradient of its clearance (the closest
  point's motion under each joint and the base slide, along the obstacle-to-link normal),
  weighted by that capsule's ramp and summed, then scaled to ``--gain`` times the actuator
  limits (the obstacle ``--horizon`` s ahead at its velocity).

It reads only the obstacle module's S_i and a_{i-1}, the inputs of a learned module, so a
reference that is cleaner than the shipped module *and* earns more of the module's training
reward shows a policy the reward prefers that PPO did not find (a learning limit, not the
task or the inputs). Each policy is run on the same episodes (``--seed``: use a tuning
seed), deterministic, and reported with its clean and reached share and its mean discounted
return under the training reward (R_0 + R_1, ``--violation-penalty`` per contact step,
``--timeout-penalty`` at a timeout, ``--gamma``)::

    ./can-env python tools/reactive_reference.py --robot point_mass --seed 1
"""

import argparse
import sys
from typing import Callable, NamedTuple

import numpy as np

TASKS = {'point_mass': 'point_mass:reach+obstacle', 'articulated': 'articulated:reach+obstacle'}
BASES = {robot: f'can_policy/models/{robot}_base' for robot in TASKS}
MODULES = {robot: f'can_policy/models/{robot}_obstacle' for robot in TASKS}
DEFAULTS = {'point_mass': {'gain': 2.0, 'off': 0.1, 'horizon': 0.3},
            'articulated': {'gain': 2.0, 'off': 0.2, 'horizon': 0.1}}
"""Reference settings per robot (picked on tuning seed 1, docs in tools/train_modules.sh)."""
REWARDS = {'point_mass': {'violation_penalty': -0.3, 'timeout_penalty': -3.0},
           'articulated': {'violation_penalty': 0.0, 'timeout_penalty': -1.0}}
"""The training reward of each shipped obstacle module (tools/train_modules.sh)."""


class Outcome(NamedTuple):
    """What one policy did on the episodes."""

    clean: float
    """Share reached with no contact step."""
    reached: float
    """Share reached at all."""
    discounted_return: float
    """Mean over episodes of sum_t gamma^t r_t under the training reward."""


def _col(fields, state, name):
    return state[:, fields.index(name)]


def point_mass_push(fields, state, gain: float, off: float, horizon: float) -> np.ndarray:
    """Return the reference compensation (N, 2) for point-mass obstacle S_i rows ``state``."""
    from can_policy.model.gate import closest_approach
    offset, contact = closest_approach(fields, state, horizon)  # obstacle - robot there
    dist = np.linalg.norm(offset, axis=1)
    ramp = np.clip((off - (dist - contact)) / off, 0.0, 1.0)
    return -gain * ramp[:, None] * offset / np.maximum(dist, 1e-9)[:, None]


def articulated_push(fields, state, gain: float, off: float, horizon: float,
                     high: np.ndarray) -> np.ndarray:
    """Return the reference compensation (N, 5) for articulated obstacle S_i rows ``state``."""
    from can_sim.robots import capsules, robot_geometry
    geom = robot_geometry('articulated')
    q = np.stack([_col(fields, state, f'joint_{i}') for i in range(1, 5)], 1)
    ee = np.stack([_col(fields, state, 'ee_x'), _col(fields, state, 'ee_y')], 1)
    centre = ee + np.stack([_col(fields, state, 'obstacle_dx') + horizon
                            * _col(fields, state, 'obstacle_vx'),
                            _col(fields, state, 'obstacle_dy') + horizon
                            * _col(fields, state, 'obstacle_vy')], 1)
    a, b = capsules(geom, q, _col(fields, state, 'base_x'))
    ab = b - a
    t = np.clip(((centre[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12),
                0.0, 1.0)
    closest = a + t[..., None] * ab
    away = closest - centre[:, None]
    dist = np.linalg.norm(away, axis=-1)
    normal = away / np.maximum(dist, 1e-9)[..., None]
    clearance = dist - np.asarray(geom.capsule_radii) - _col(fields, state,
                                                             'obstacle_radius')[:, None]
    n, caps = clearance.shape
    grad = np.zeros((n, caps, 5))
    grad[:, :, 4] = normal[:, :, 0]  # the base slide moves every capsule along x
    for k in range(1, caps):
        for j in range(1, k + 1):  # link k turns with joints 1..k, about joint j = a[:, j]
            rel = closest[:, k] - a[:, j]
            grad[:, k, j - 1] = normal[:, k, 0] * -rel[:, 1] + normal[:, k, 1] * rel[:, 0]
    ramp = np.clip((off - clearance) / off, 0.0, 1.0)
    push = (ramp[..., None] * grad).sum(1) / high
    size = np.linalg.norm(push, axis=1, keepdims=True)
    return gain * ramp.max(1, keepdims=True) * high * push / np.maximum(size, 1e-9)


def run(env_factory: Callable, task: str, policy: Callable, episodes: int, seed: int,
        gamma: float, violation_penalty: float, timeout_penalty: float) -> Outcome:
    """Run ``policy(obs) -> action`` on ``episodes`` episodes at random level 1.0."""
    env = env_factory(task, episodes)
    from can_policy.cli.evaluate import chunk_seed
    env.reset(seed=chunk_seed(seed, 0), random_level=1.0)
    active = np.ones(episodes, bool)
    success = np.zeros(episodes, bool)
    violated = np.zeros(episodes, bool)
    ret = np.zeros(episodes)
    discount = 1.0
    while active.any():
        result = env.step(policy({i: env.observe(i) for i in env.instances}))
        contact = (result.terms[:, 1:] < 0.0).any(1)
        reward = (result.terms.sum(1) + violation_penalty * contact
                  + timeout_penalty * result.truncated)
        ret[active] += discount * reward[active]
        discount *= gamma
        violated[active] |= contact[active]
        done = (result.terminated | result.truncated) & active
        success[done] = result.success[done]
        active &= ~done
        if done.any():
            env.reset_envs(done, 1.0)  # finished envs run on; their steps are ignored
    return Outcome(float(np.mean(success & ~violated)), float(success.mean()),
                   float(ret.mean()))


def main(argv=None) -> int:
    """Print the base alone, the shipped cascade and the reference on the same episodes."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--robot', choices=tuple(TASKS), default='point_mass')
    parser.add_argument('--module', default='', help='obstacle module (default: the shipped)')
    parser.add_argument('--episodes', type=int, default=400)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--gain', type=float, help='push at contact, in actuator limits')
    parser.add_argument('--off', type=float, help='clearance where the push starts, m')
    parser.add_argument('--horizon', type=float, help='look-ahead, s')
    parser.add_argument('--gamma', type=float, default=0.99)
    parser.add_argument('--violation-penalty', type=float,
                        help="per contact step (default: the shipped module's)")
    parser.add_argument('--timeout-penalty', type=float,
                        help="at a timeout (default: the shipped module's)")
    args = parser.parse_args(argv)
    settings = dict(DEFAULTS[args.robot])
    for key in settings:
        if getattr(args, key) is not None:
            settings[key] = getattr(args, key)
    for key, value in REWARDS[args.robot].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.episodes <= 0 or settings['off'] <= 0 or settings['horizon'] < 0:
        print('reactive_reference: need --episodes > 0, --off > 0 and --horizon >= 0',
              file=sys.stderr)
        return 2
    import can_sim
    from can_policy.model.checkpoint import CheckpointError
    from can_policy.model.modules import load_cascade
    task = TASKS[args.robot]
    probe = can_sim.make_env(task, 1)
    try:
        base = load_cascade([('reach', BASES[args.robot])], probe)
        module = load_cascade([('reach', BASES[args.robot]),
                               ('obstacle_0', args.module or MODULES[args.robot])], probe)
    except (CheckpointError, ValueError) as error:
        print(f'reactive_reference: {error}', file=sys.stderr)
        return 2
    fields = list(probe.state_fields('obstacle_0'))
    low, high = probe.action_low, probe.action_high

    def reference(obs):
        upstream = np.clip(base.act(obs).action, low, high)
        state = obs['obstacle_0']
        if args.robot == 'point_mass':
            push = point_mass_push(fields, state, **settings)
        else:
            push = articulated_push(fields, state, high=high, **settings)
        return np.clip(upstream + push, low, high)

    shown = ', '.join(f'{k} {v:g}' for k, v in settings.items())
    print(f'{task}: {args.episodes} episodes at random level 1.0, seed {args.seed}, '
          f'deterministic; training reward gamma {args.gamma:g}, violation '
          f'{args.violation_penalty:g}, timeout {args.timeout_penalty:g}')
    for name, policy in (('base alone', lambda obs: base.act(obs).action),
                         ('shipped module', lambda obs: module.act(obs).action),
                         (f'reference ({shown})', reference)):
        out = run(can_sim.make_env, task, policy, args.episodes, args.seed, args.gamma,
                  args.violation_penalty, args.timeout_penalty)
        print(f'  {name}: clean {100 * out.clean:.1f} %, reached {100 * out.reached:.1f} %, '
              f'discounted return {out.discounted_return:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

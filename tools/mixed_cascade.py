#!/usr/bin/env python3
r"""
Why the mixed zero-shot cascade falls short: which attributes interfere, and how (#12).

The mixed task cascades one shipped module per add-on (obstacle, door, speed limit, force) on
the shipped base, none trained beside another. If the attributes did not interfere, its clean
success would be about the product of each module's clean success on its own task. This tool
evaluates every subset of the add-ons (each cascaded in task order, the episodes of
``can_evaluate`` with the same ``--seed``) and prints its clean success beside that product,
so the pair that loses the most stands out. For the subsets with a door it also dissects the
episodes that did not reach the target: how many ended on the start side of the wall, how far
off the doorway they ended (along the wall), and how many of them touched the obstacle::

    ./can-env python tools/mixed_cascade.py --robot point_mass --seed 1

Use a tuning seed (1, 2): this explains a shortfall, it selects nothing.
"""

import argparse
import itertools
import sys

import numpy as np

ADDONS = ('obstacle', 'door', 'speed_limit', 'force')
"""The add-on attributes, in the mixed task's order."""
MODELS = 'can_policy/models'
NEAR = 0.3
"""Obstacle clearance (m) under which the obstacle counts as active (results.md section 5)."""


def subsets() -> list[tuple[str, ...]]:
    """Every non-empty subset of :data:`ADDONS`, smallest first, each in task order."""
    return [combo for size in range(1, len(ADDONS) + 1)
            for combo in itertools.combinations(ADDONS, size)]


def build_cascade(task: str, modules: list[str]):
    """Return the cascade of ``modules`` (``INSTANCE=CHECKPOINT``, can_evaluate's --modules)."""
    import can_sim
    from can_policy.model.modules import load_cascade
    from can_policy.rl.trainer import parse_upstream
    probe = can_sim.make_env(task, 1)
    return load_cascade(parse_upstream(modules, tuple(probe.instances)), probe)


def cascade_of(robot: str, addons: tuple[str, ...], models: str = MODELS):
    """Return (task, cascade): the shipped base and one shipped module per add-on."""
    task = f'{robot}:reach' + ''.join(f'+{a}' for a in addons)
    return task, build_cascade(task, [f'reach={models}/{robot}_base']
                               + [f'{a}_0={models}/{robot}_{a}' for a in addons])


def rollout(robot: str, addons: tuple[str, ...], episodes: int, seed: int,
            batch: int = 256, models: str = MODELS) -> dict[str, np.ndarray]:
    """
    Run the cascade on ``can_evaluate``'s episodes; return per-episode arrays.

    ``clean``, ``reached``; ``obstacle_contact`` (some step touched obstacle_0) and
    ``obstacle_near`` (the share of the episode's steps with obstacle_0 within
    :data:`NEAR` m: where its module is active); with a door,
    at the episode's last step: ``start_side`` (the end effector on the start side of the
    wall, not the target's) and ``off_doorway`` (m along y outside the doorway, 0 in front).
    """
    import can_sim
    from can_policy.cli.evaluate import episode_batches
    task, cascade = cascade_of(robot, addons, models)
    keys = ('clean', 'reached', 'obstacle_contact', 'obstacle_near', 'start_side',
            'off_doorway')
    out: dict[str, list] = {key: [] for key in keys}
    # can_evaluate's episodes of --seed
    for episode_batch in episode_batches(cascade, can_sim.make_env, task, episodes, 1.0, seed,
                                         batch=batch):
        env, n = episode_batch.env, episode_batch.n
        names = list(env.term_names)
        obstacle = names.index('obstacle_0') if 'obstacle' in addons else None
        if obstacle is not None:
            column = list(env.state_fields('obstacle_0')).index('obstacle_clearance')
        violated = np.zeros(n, bool)
        contact = np.zeros(n, bool)
        near = np.zeros(n)
        steps = np.zeros(n)
        success = np.zeros(n, bool)
        start_side = np.zeros(n, bool)
        off = np.zeros(n)
        for obs, _, result, active, done in episode_batch.steps():
            violated |= (result.terms[:, 1:] < 0.0).any(axis=1) & active
            steps += active
            if obstacle is not None:
                contact |= (result.terms[:, obstacle] < 0.0) & active
                near += (obs['obstacle_0'][:, column] < NEAR) & active
            if 'door' in addons and done.any():
                robot_rec, door = env.robot_record(), env.attribute_record('door_0')
                ee, target = robot_rec.end_effector, robot_rec.target
                side = np.sign(ee[:, 0] - door.wall_x) != np.sign(target[:, 0] - door.wall_x)
                start_side[done] = side[done]
                y = ee[:, 1]
                gap = np.maximum(np.maximum(door.opening_low - y, y - door.opening_high), 0.0)
                off[done] = gap[done]
            success[done] = result.success[done]
        out['clean'].append(success & ~violated)
        out['reached'].append(success)
        out['obstacle_contact'].append(contact)
        out['obstacle_near'].append(near / np.maximum(steps, 1))
        out['start_side'].append(start_side)
        out['off_doorway'].append(off)
    return {key: np.concatenate(value) for key, value in out.items()}


def _pct(value: float) -> str:
    return f'{100 * value:.1f} %'


def report(robot: str, episodes: int, seed: int, models: str = MODELS) -> list[str]:
    """Return the subset table and the door dissection as printed lines."""
    runs = {combo: rollout(robot, combo, episodes, seed, models=models) for combo in subsets()}
    single = {combo[0]: run['clean'].mean() for combo, run in runs.items() if len(combo) == 1}
    lines = [f'{robot}: shipped modules cascaded in task order, {episodes} episodes at random '
             f'level 1.0, seed {seed}', '',
             "| add-ons | clean | reached | product of the singles' clean | clean / product |",
             '|---|---|---|---|---|']
    for combo, run in runs.items():
        product = float(np.prod([single[a] for a in combo]))
        ratio = f'{run["clean"].mean() / product:.2f}' if product > 0 else '-'
        lines.append(f'| {" + ".join(combo)} | {_pct(run["clean"].mean())} | '
                     f'{_pct(run["reached"].mean())} | {_pct(product)} | {ratio} |')
    lines += ['', 'Episodes that did not reach the target, in the subsets with a door ("stuck": '
              'ended on the start side of the wall):', '',
              '| add-ons | not reached | stuck | stuck: off the doorway (median, m) | stuck: '
              f'touched the obstacle | obstacle within {NEAR:g} m, share of steps (mean): '
              'stuck / reached |', '|---|---|---|---|---|---|']
    for combo, run in runs.items():
        if 'door' not in combo:
            continue
        missed = ~run['reached']
        stuck = missed & run['start_side']
        off = f'{np.median(run["off_doorway"][stuck]):.2f}' if stuck.any() else '-'
        touched = near = '-'
        if 'obstacle' in combo and stuck.any():
            touched = f'{int((stuck & run["obstacle_contact"]).sum())} of {int(stuck.sum())}'
            near = (f'{run["obstacle_near"][stuck].mean():.2f} / '
                    f'{run["obstacle_near"][run["reached"]].mean():.2f}')
        lines.append(f'| {" + ".join(combo)} | {int(missed.sum())} of {len(missed)} | '
                     f'{int(stuck.sum())} | {off} | {touched} | {near} |')
    return lines


def main(argv=None) -> int:
    """Print the subset table and the door dissection; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--robot', choices=('point_mass', 'articulated'), default='point_mass')
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1, help='use a tuning seed (1, 2)')
    parser.add_argument('--models', default=MODELS,
                        help='folder of ROBOT_base and ROBOT_ADDON modules')
    args = parser.parse_args(argv)
    if args.episodes < 1:
        print(f'mixed_cascade: --episodes must be >= 1, got {args.episodes}', file=sys.stderr)
        return 2
    import torch
    # Rows of a few hundred through small MLPs: a second intra-op thread gains nothing, and on
    # a loaded 2-core machine its spin-waits made a 10 s run take minutes.
    torch.set_num_threads(1)
    from can_policy.model.checkpoint import CheckpointError
    try:
        lines = report(args.robot, args.episodes, args.seed, args.models)
    except (CheckpointError, ValueError) as error:
        print(f'mixed_cascade: {error}', file=sys.stderr)
        return 2
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())

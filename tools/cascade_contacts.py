#!/usr/bin/env python3
r"""
Where a zero-shot obstacle cascade touches an obstacle: near the other one, or alone (#12).

One obstacle module serves every obstacle of ``point_mass:reach+obstacle+...`` (one stage per
instance, as the README's zero-shot cascades). Clean success falls short of the product of the
single-obstacle rate (two obstacles: docs/results.md, section 4); this tool tells whether the
failures come where the obstacles crowd the robot, each module
pushing away from its own obstacle only, or where one obstacle is alone and the module's
upstream action (already compensated by the other module) misleads it. For each episode's
first contact it records the clearance of the nearest *other* obstacle at that step (from that
obstacle's S_i, ``obstacle_clearance``), and prints the share of first contacts with another
obstacle within 0.1 / 0.3 m. The episodes are those of ``can_evaluate`` with the same
``--seed`` (deterministic policies)::

    ./can-env python tools/cascade_contacts.py --obstacles 2 --seed 1

``--order`` asks whether the order of the stages is what loses the crowded episodes (the last
stage has the last word): ``cascade`` (default) is the paper's fixed chain, obstacle_0 first;
``closest-last`` and ``closest-first`` re-order the obstacle stages at every step by each
one's clearance (the module of the nearest obstacle last, or first); ``sum`` runs every
obstacle module on the base's clipped a_0 and adds their changes, so no module reads another's
push. Only ``cascade`` is what the ROS graph deploys (a chain of topics in a fixed order).
"""

import argparse
import sys

from can_policy.model.inference import CascadeOutput, clip_to_limits
import numpy as np

BASE = 'can_policy/models/point_mass_base'
MODULE = 'can_policy/models/point_mass_obstacle'
NEAR = (0.1, 0.3)
"""Clearances (m) of the other obstacle that the summary counts first contacts within."""
CROWD = 0.1
"""An episode is crowded when two obstacles were within this clearance (m) at one step."""
ORDERS = ('cascade', 'closest-last', 'closest-first', 'sum')
"""How the obstacle stages are combined (the module docstring, ``--order``)."""


class ReorderedCascade:
    """
    The obstacle stages of ``cascade`` combined another way at every step (``ORDERS``).

    ``cascade``'s first stage is the base, every other an obstacle stage reading
    ``obstacle_clearance`` at ``column`` of its S_i. ``closest-last`` / ``closest-first`` run,
    for each env row, the fixed-order cascade of that row's stage permutation (every
    permutation is run on the whole batch and each row keeps its own); ``sum`` adds to the
    clipped a_0 the change each obstacle stage makes to it alone.
    """

    def __init__(self, cascade, order: str, column: int):
        import itertools
        from can_policy.model.modules import Cascade
        if order not in ORDERS[1:]:
            raise ValueError(f'order must be one of {ORDERS[1:]}, got {order!r}')
        self.order, self.column = order, column
        self.stages = cascade.stages
        self.observed_instances = cascade.observed_instances
        base, rest = self.stages[0], self.stages[1:]
        self._instances = [instance for _, instance in rest]
        self._spec = rest[0][0].spec
        if order == 'sum':
            self._base = Cascade([base])
            self._singles = [Cascade([base, stage]) for stage in rest]
        else:
            self._perms = list(itertools.permutations(range(len(rest))))
            self._chains = [Cascade([base] + [rest[k] for k in perm]) for perm in self._perms]

    def act(self, obs, deterministic: bool = True, generator=None):
        """Return the combined final action for the S_i ``obs`` (deterministic only)."""
        if not deterministic:
            raise ValueError('a re-ordered cascade is evaluated deterministically only')
        if self.order == 'sum':
            # a_0 as each module reads it (clipped to the actuator limits)
            a0 = clip_to_limits(self._spec, self._base.act(obs).action)
            return CascadeOutput(
                a0 + sum(single.act(obs).action - a0 for single in self._singles), ())
        clearance = np.stack([obs[i][:, self.column] for i in self._instances], axis=1)
        # stable sorts: equal clearances keep the cascade's order
        rank = np.argsort(-clearance if self.order == 'closest-last' else clearance,
                          axis=1, kind='stable')
        action = None
        for perm, chain in zip(self._perms, self._chains):
            rows = (rank == np.array(perm)).all(axis=1)
            if rows.any():
                out = chain.act(obs).action
                action = out.copy() if action is None else action
                action[rows] = out[rows]
        return CascadeOutput(action, ())


def obstacle_cascade(module: str, obstacles: int):
    """Return (task, cascade): the shipped base and ``module`` on each of ``obstacles``."""
    from mixed_cascade import build_cascade
    task = 'point_mass:reach' + '+obstacle' * obstacles
    return task, build_cascade(task, [f'reach={BASE}'] + [f'obstacle_{k}={module}'
                                                          for k in range(obstacles)])


def first_contacts(module: str, obstacles: int, episodes: int, seed: int, batch: int = 256,
                   order: str = 'cascade'):
    """
    Run the cascade; return (clean, reached, contacted, other, crowded).

    ``order`` (:data:`ORDERS`) says how its obstacle stages are combined.
    ``contacted`` (n, k): which obstacles an episode touched; ``other`` (n,): the clearance of
    the nearest other obstacle at the episode's first contact (NaN without contact);
    ``crowded`` (n,): whether two obstacles were within ``CROWD`` m of the robot at one step
    before the first contact (or the episode's end).
    """
    import can_sim
    from can_policy.cli.evaluate import episode_batches
    task, cascade = obstacle_cascade(module, obstacles)
    instances = [f'obstacle_{k}' for k in range(obstacles)]
    fields = list(cascade.stages[1][0].spec.state_fields)
    column = fields.index('obstacle_clearance')
    if order != 'cascade':
        cascade = ReorderedCascade(cascade, order, column)
    cleans, reaches, touched, others, crowds = [], [], [], [], []
    # can_evaluate's episodes of --seed
    for episode_batch in episode_batches(cascade, can_sim.make_env, task, episodes, 1.0, seed,
                                         batch=batch):
        env, n = episode_batch.env, episode_batch.n
        terms = [list(env.term_names).index(i) for i in instances]
        contact = np.zeros((n, obstacles), bool)
        other = np.full(n, np.nan)
        crowded = np.zeros(n, bool)
        success = np.zeros(n, bool)
        for obs, _, result, active, done in episode_batch.steps():
            hits = (result.terms[:, terms] < 0.0) & active[:, None]
            clearance = np.stack([obs[i][:, column] for i in instances], axis=1)
            crowded |= (active & ~contact.any(axis=1)
                        & ((clearance < CROWD).sum(axis=1) > 1))
            for e in np.flatnonzero(hits.any(axis=1) & ~contact.any(axis=1)):
                k = int(np.flatnonzero(hits[e])[0])
                other[e] = np.delete(clearance[e], k).min() if obstacles > 1 else np.inf
            contact |= hits
            success[done] = result.success[done]
        cleans.extend(success & ~contact.any(axis=1))
        reaches.extend(success)
        touched.append(contact)
        others.extend(other)
        crowds.extend(crowded)
    return (np.array(cleans), np.array(reaches), np.concatenate(touched), np.array(others),
            np.array(crowds))


def _share(flags: np.ndarray) -> str:
    return f'{flags.mean() * 100:.1f} %' if flags.size else '-'


def main(argv=None) -> int:
    """Run the cascade and print the contact summary; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--obstacles', type=int, default=2, help='obstacles (stages) 1 to 3')
    parser.add_argument('--module', default=MODULE, help='the obstacle module (every stage)')
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1, help='use a tuning seed (1, 2)')
    parser.add_argument('--order', choices=ORDERS, default='cascade',
                        help='how the obstacle stages are combined (see above)')
    args = parser.parse_args(argv)
    if not 1 <= args.obstacles <= 3:
        print(f'cascade_contacts: --obstacles must be 1 to 3, got {args.obstacles}',
              file=sys.stderr)
        return 2
    if args.episodes < 1:
        print(f'cascade_contacts: --episodes must be >= 1, got {args.episodes}', file=sys.stderr)
        return 2
    import torch
    # Rows of a few hundred through small MLPs: a second intra-op thread gains nothing, and on
    # a loaded 2-core machine its spin-waits made a 10 s run take minutes.
    torch.set_num_threads(1)
    from can_policy.model.checkpoint import CheckpointError
    try:
        clean, reached, contact, other, crowded = first_contacts(
            args.module, args.obstacles, args.episodes, args.seed, order=args.order)
    except (CheckpointError, ValueError) as error:
        print(f'cascade_contacts: {error}', file=sys.stderr)
        return 2
    n = len(clean)
    touched = contact.any(axis=1)
    print(f'point_mass, {args.obstacles} obstacle(s), one module per obstacle ({args.module}), '
          f'stages combined: {args.order}, {n} episodes, seed {args.seed}:')
    print(f'  clean {clean.mean():.3f}, reached {reached.mean():.3f}, episodes with a contact '
          f'{int(touched.sum())} (per obstacle: '
          + ', '.join(f'obstacle_{k} {int(c)}' for k, c in enumerate(contact.sum(axis=0)))
          + f'; more than one: {int((contact.sum(axis=1) > 1).sum())})')
    if args.obstacles > 1 and touched.any():
        firsts = other[touched]
        print('  first contacts with another obstacle within '
              + ', '.join(f'{d:g} m: {np.mean(firsts < d):.2f}' for d in NEAR)
              + f' (median clearance of the other: {np.median(firsts):.2f} m)')
        print(f'  episodes with two obstacles within {CROWD:g} m at once before any contact: '
              f'{int(crowded.sum())}, touched {_share(touched[crowded])}; the others: '
              f'{int((~crowded).sum())}, touched {_share(touched[~crowded])}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

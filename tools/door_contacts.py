#!/usr/bin/env python3
r"""
How a door cascade fails: on the closed panel, caught as it closes, or on the frame (#12).

Runs ``ROBOT:reach+door`` with the shipped base and a door module, the episodes of
``can_evaluate`` with the same ``--seed`` (deterministic policy), and sorts every step with a
door contact (a negative door term) by the door's S_i before and after it:

- ``closed``: the door was closed before the step and the end effector in front of the doorway
  (between the opening's edges): pressing on the closed panel, or waiting too close to it;
- ``caught``: the door was open before the step and closed after it, the end effector in front
  of the doorway: the panel closed on the robot in the doorway;
- ``frame``: the door open before and after, the end effector in front of the doorway: the
  robot clipped an edge of the opening on its way through;
- ``wall``: the end effector beside the doorway (for the arm: a link may touch while the end
  effector is in front, which counts as one of the three above).

It prints the steps and the episodes of each kind (an episode counts under the kind of its
first contact), for the closed-panel contacts the median time until the door opened, and the
failures: reached with a contact, or timed out with or without one::

    ./can-env python tools/door_contacts.py --robot point_mass --seed 1
"""

import sys

from module_tool import MODELS, run_module_tool
import numpy as np
KINDS = ('closed', 'caught', 'frame', 'wall')


def contact_kind(before: np.ndarray, after: np.ndarray, fields: tuple[str, ...]) -> np.ndarray:
    """
    Return the :data:`KINDS` index of each contact step from the door S_i before and after it.

    ``before`` and ``after`` are (N, d) rows of the door's S_i (``state_fields('door', robot)``
    columns, named by ``fields``).
    """
    low, high = fields.index('door_low_dy'), fields.index('door_high_dy')
    is_open = fields.index('door_open')
    # door_low_dy / door_high_dy: the opening's edges minus the end effector's y.
    in_front = (after[:, low] <= 0.0) & (after[:, high] >= 0.0)
    open_before = before[:, is_open] > 0.5
    open_after = after[:, is_open] > 0.5
    kind = np.full(len(before), KINDS.index('wall'))
    kind[in_front & ~open_before] = KINDS.index('closed')
    kind[in_front & open_before & ~open_after] = KINDS.index('caught')
    kind[in_front & open_before & open_after] = KINDS.index('frame')
    return kind


def door_run(robot: str, module: str, episodes: int, seed: int, batch: int = 256):
    """
    Run the cascade; return (steps, episodes) as dicts of arrays.

    ``steps``, one row per step with a door contact: ``kind`` (:data:`KINDS` index) and
    ``wait`` (the door's time to change before the step, s: for a closed door, until it opens).
    ``episodes``, one row per episode: ``clean``, ``reached``, ``first`` (the kind of its first
    contact, -1 without one).
    """
    import can_sim
    from can_policy.cli.evaluate import episode_batches
    from mixed_cascade import build_cascade
    task = f'{robot}:reach+door'
    cascade = build_cascade(task, [f'reach={MODELS}/{robot}_base', f'door_0={module}'])
    steps: dict[str, list] = {'kind': [], 'wait': []}
    runs: dict[str, list] = {'clean': [], 'reached': [], 'first': []}
    for episode_batch in episode_batches(cascade, can_sim.make_env, task, episodes, 1.0, seed,
                                         batch=batch):
        env, n = episode_batch.env, episode_batch.n
        fields = tuple(env.state_fields('door_0'))
        change = fields.index('door_time_to_change')
        term = list(env.term_names).index('door_0')
        first = np.full(n, -1)
        reached = np.zeros(n, bool)
        ended = np.zeros(n, bool)
        for obs, _, result, active, done in episode_batch.steps():
            live = active & ~ended
            touch = live & (result.terms[:, term] < 0.0)
            if touch.any():
                kind = contact_kind(obs['door_0'][touch], env.observe('door_0')[touch], fields)
                steps['kind'].extend(kind)
                steps['wait'].extend(obs['door_0'][touch, change])
                rows = np.flatnonzero(touch)
                fresh = first[rows] < 0
                first[rows[fresh]] = kind[fresh]
            reached[done & live] = result.success[done & live]
            ended |= done
        runs['clean'].extend(reached & (first < 0))
        runs['reached'].extend(reached)
        runs['first'].extend(first)
    return ({k: np.array(v) for k, v in steps.items()},
            {k: np.array(v) for k, v in runs.items()})


def summary(robot: str, module: str, seed: int, result: tuple) -> list[str]:
    """Return the printed lines for :func:`door_run`'s ``result``."""
    steps, runs = result
    first, reached = runs['first'], runs['reached']
    lines = [f'{robot}:reach+door with {module}, {len(first)} episodes, seed {seed}:',
             f'  clean {runs["clean"].mean():.3f}, reached {reached.mean():.3f}, '
             f'{int((first >= 0).sum())} episodes with a door contact '
             f'({len(steps["kind"])} steps)']
    for index, kind in enumerate(KINDS):
        mine = steps['kind'] == index
        line = (f'  {kind:6s} {int(mine.sum()):4d} steps, first contact of '
                f'{int((first == index).sum()):3d} episodes '
                f'({int((~reached & (first == index)).sum())} of them not reached)')
        if kind == 'closed' and mine.any():
            line += f', median {np.median(steps["wait"][mine]):.2f} s before it opened'
        lines.append(line)
    lines.append(f'  failures: {int((reached & (first >= 0)).sum())} reached with a contact, '
                 f'{int((~reached & (first >= 0)).sum())} timed out with one, '
                 f'{int((~reached & (first < 0)).sum())} without')
    return lines


def main(argv=None) -> int:
    """Run the cascade and print the summary; return the exit code."""
    return run_module_tool('door_contacts', __doc__, 'door', 'point_mass', door_run, summary,
                           argv)


if __name__ == '__main__':
    sys.exit(main())

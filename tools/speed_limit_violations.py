#!/usr/bin/env python3
r"""
How a speed-limit cascade fails: excesses that began with the gate shut, or timeouts (#12).

Runs ``ROBOT:reach+speed_limit`` with the shipped base and a speed-limit module, the episodes
of ``can_evaluate`` with the same ``--seed`` (deterministic policy), and prints, for the steps
where v_max ended above L(t): how many began with the module's gate shut (g_i = 0 on the S_i
before the step: the speed rose past the limit in one step before the module could act), the
median excess v_max / L(t) and the share where L(t) was falling; and for the episodes that do
not reach the target: their start and final distance to it and their mean v_max / L(t)::

    ./can-env python tools/speed_limit_violations.py --robot articulated --seed 1
"""

import sys

from module_tool import MODELS, run_module_tool
import numpy as np


def speed_limit_run(robot: str, module: str, episodes: int, seed: int, batch: int = 256):
    """
    Run the cascade; return (steps, episodes) as dicts of arrays.

    ``steps``, one row per step whose speed-limit term is negative: ``gate_shut`` (the module's
    gate was 0 before the step), ``excess`` (v_max / L after it), ``falling`` (L fell over it).
    ``episodes``, one row per episode: ``clean``, ``reached``, ``start`` and ``final`` (the end
    effector's distance to the target at the first and last step, m) and ``ratio`` (the mean of
    v_max / L over its steps).
    """
    import can_sim
    from can_policy.cli.evaluate import episode_batches
    from can_policy.model.gate import gate_values
    from mixed_cascade import build_cascade
    task = f'{robot}:reach+speed_limit'
    cascade = build_cascade(task, [f'reach={MODELS}/{robot}_base', f'speed_limit_0={module}'])
    spec = cascade.stages[1][0].spec
    limit, v_max = spec.state_fields.index('limit'), spec.state_fields.index('v_max')
    steps: dict[str, list] = {'gate_shut': [], 'excess': [], 'falling': []}
    runs: dict[str, list] = {key: [] for key in ('clean', 'reached', 'start', 'final', 'ratio')}
    for episode_batch in episode_batches(cascade, can_sim.make_env, task, episodes, 1.0, seed,
                                         batch=batch):
        env, n = episode_batch.env, episode_batch.n
        reach = env.state_fields('reach')
        dx, dy = reach.index('target_dx'), reach.index('target_dy')
        term = list(env.term_names).index('speed_limit_0')
        start = np.full(n, np.nan)
        final = np.zeros(n)
        ratio = np.zeros(n)
        count = np.zeros(n)
        violated = np.zeros(n, bool)
        reached = np.zeros(n, bool)
        ended = np.zeros(n, bool)
        for obs, _, result, active, done in episode_batch.steps():
            live = active & ~ended
            before = obs['speed_limit_0']
            after = env.observe('speed_limit_0')
            distance = np.hypot(obs['reach'][:, dx], obs['reach'][:, dy])
            start = np.where(np.isnan(start), distance, start)
            final[live] = distance[live]
            ratio[live] += before[live, v_max] / before[live, limit]
            count[live] += 1
            over = live & (result.terms[:, term] < 0.0)
            steps['gate_shut'].extend(gate_values(spec, before[over]) == 0.0)
            steps['excess'].extend(after[over, v_max] / after[over, limit])
            steps['falling'].extend(after[over, limit] < before[over, limit])
            violated |= over
            reached[done & live] = result.success[done & live]
            ended |= done
        runs['clean'].extend(reached & ~violated)
        runs['reached'].extend(reached)
        runs['start'].extend(start)
        runs['final'].extend(final)
        runs['ratio'].extend(ratio / np.maximum(count, 1))
    return ({k: np.array(v) for k, v in steps.items()},
            {k: np.array(v) for k, v in runs.items()})


def _median(values: np.ndarray, digits: int = 2) -> str:
    return f'{np.median(values):.{digits}f}' if values.size else '-'


def summary(robot: str, module: str, seed: int, result: tuple) -> list[str]:
    """Return the printed lines for :func:`speed_limit_run`'s ``result``."""
    steps, runs = result
    over = len(steps['excess'])
    missed = ~runs['reached']
    lines = [f'{robot}:reach+speed_limit with {module}, {len(missed)} episodes, seed {seed}:',
             f'  clean {runs["clean"].mean():.3f}, reached {runs["reached"].mean():.3f}']
    if over:
        lines.append(f'  {over} steps above the limit: {steps["gate_shut"].mean() * 100:.1f} % '
                     f'began with the gate shut, median v_max / L {_median(steps["excess"], 3)},'
                     f' L falling in {steps["falling"].mean() * 100:.1f} %')
    else:
        lines.append('  0 steps above the limit')
    lines.append(f'  {int(missed.sum())} not reached: start {_median(runs["start"][missed])} m '
                 f'from the target (reached: {_median(runs["start"][~missed])} m), final '
                 f'{_median(runs["final"][missed])} m, mean v_max / L '
                 f'{_median(runs["ratio"][missed])} (reached: {_median(runs["ratio"][~missed])})')
    return lines


def main(argv=None) -> int:
    """Run the cascade and print the summary; return the exit code."""
    return run_module_tool('speed_limit_violations', __doc__, 'speed_limit', 'articulated',
                           speed_limit_run, summary, argv)


if __name__ == '__main__':
    sys.exit(main())

r"""
Evaluate a cascade of trained modules on a task (``can_evaluate``; not a ROS node).

Runs exactly N episodes (one per env of a batched ``can_sim`` env, in batches of at most
``batch`` envs) at one random level and reports the clean success rate (the target reached
with no step at which an attribute term was negative: the task done while its attributes are
satisfied), the success rate (reached at all), the mean return (all reward terms), and per
reward term the violation count: the number of steps at which that term was
negative. Example::

    can_evaluate --task point_mass:reach+obstacle+obstacle --modules reach=runs/base/module \\
        obstacle_0=runs/obstacle/module obstacle_1=runs/obstacle/module --episodes 100

A policy trained from scratch (``can_train --scratch``) is evaluated alone:
``--modules task=runs/scratch/module``.
"""

import argparse
import contextlib
import io
import json
from pathlib import Path
import shlex
import sys
from typing import Any, Callable, Iterator, NamedTuple, Optional

from can_policy.model.checkpoint import CheckpointError
from can_policy.model.spec import MONOLITHIC_KIND
import numpy as np


class EvalResult(NamedTuple):
    """Statistics of N evaluation episodes."""

    task: str
    episodes: int
    random_level: float
    clean_success_rate: float
    """Fraction of episodes that reached the target with no step at which an attribute term
    was negative: the task done while its attributes are satisfied (the headline figure)."""
    success_rate: float
    """Fraction of episodes whose last step had ``success`` (reached, violations or not)."""
    mean_return: float
    """Mean over episodes of the summed total reward."""
    mean_length: float
    """Mean episode length in control steps."""
    term_returns: dict[str, float]
    """Mean over episodes of each term's summed reward."""
    violation_steps: dict[str, int]
    """Per term: steps (over all episodes) at which the term was negative."""
    violation_episodes: dict[str, int]
    """Per term: episodes with at least one such step."""
    inactive_change: dict[str, float]
    """Per attribute stage (instance) whose attribute can be inactive: the median over the
    steps where it is (can_policy.model.gate.INACTIVE) of the applied change
    ||a_i - clip(a_{i-1})|| / ||action_high - action_low|| (the sparsity of issue 12)."""
    active_change: dict[str, float]
    """The same median over the steps where the attribute is active."""
    inactive_steps: dict[str, int]
    """Per such stage: how many steps the medians above are taken over (inactive)."""


def chunk_seed(seed: int, chunk: int) -> int:
    """Return the reset seed of batch ``chunk`` of an evaluation with ``seed``: its episodes."""
    return int(np.random.SeedSequence([seed, chunk]).generate_state(1)[0])


class Step(NamedTuple):
    """One control step of a batch of evaluation episodes (:meth:`EpisodeBatch.steps`)."""

    obs: dict[str, np.ndarray]
    """S_i of every instance the cascade observes, before the step (copies)."""
    out: Any
    """The cascade's output for ``obs`` (``.action``, ``.stages``)."""
    result: Any
    """What ``env.step(out.action)`` returned."""
    active: np.ndarray
    """(n,) bool: the envs whose episode this step belongs to (a finished env runs on from a
    fresh start until the batch ends; its later steps count for nothing)."""
    done: np.ndarray
    """(n,) bool: the episodes this step ended (a subset of ``active``); the env's records
    still show their last state while the step is looked at."""


class EpisodeBatch:
    """``n`` evaluation episodes run side by side in one batched env (:func:`episode_batches`)."""

    def __init__(self, env, n: int, cascade, generator, deterministic: bool,
                 random_level: float) -> None:
        """Hold the batch's env, already reset to its episodes."""
        self.env, self.n = env, n
        self._cascade, self._generator = cascade, generator
        self._deterministic, self._random_level = deterministic, random_level

    def steps(self) -> Iterator[Step]:
        """Yield every step until each of the batch's ``n`` episodes has ended."""
        env, cascade = self.env, self._cascade
        active = np.ones(self.n, bool)
        while active.any():
            obs = {inst: env.observe(inst) for inst in cascade.observed_instances}
            out = cascade.act(obs, deterministic=self._deterministic, generator=self._generator)
            result = env.step(out.action)
            done = (result.terminated | result.truncated) & active
            yield Step(obs, out, result, active.copy(), done)
            active &= ~done
            if done.any():
                env.reset_envs(done, self._random_level)


def episode_batches(cascade, env_factory: Callable, task: str, episodes: int,
                    random_level: float = 1.0, seed: int = 0, deterministic: bool = True,
                    batch: int = 256) -> Iterator[EpisodeBatch]:
    """
    Yield the batches of ``episodes`` episodes of ``cascade``: those of can_evaluate's ``--seed``.

    Batch ``k`` holds at most ``batch`` episodes, in ``env_factory(task, n)`` reset with
    :func:`chunk_seed` (seed, k); one torch generator (seeded ``seed``) samples every batch's
    actions when not ``deterministic``. The one home of the episode loop: :func:`evaluate` and
    the tools that dissect its episodes (tools/mixed_cascade.py, tools/cascade_contacts.py)
    step through the same episodes.
    """
    import torch
    generator = torch.Generator().manual_seed(seed)
    first = k = 0
    while first < episodes:
        n = min(batch, episodes - first)
        env = env_factory(task, n)
        env.reset(seed=chunk_seed(seed, k), random_level=random_level)
        yield EpisodeBatch(env, n, cascade, generator, deterministic, random_level)
        first += n
        k += 1


def evaluate(cascade, env_factory: Callable, task: str, episodes: int = 100,
             random_level: float = 1.0, seed: int = 0, deterministic: bool = True,
             batch: int = 256) -> EvalResult:
    """Run ``episodes`` episodes of ``cascade`` (a modules.Cascade) and gather statistics."""
    from can_policy.model.gate import inactive_mask
    from can_policy.model.inference import clip_to_limits
    returns: list[float] = []
    lengths: list[int] = []
    successes: list[bool] = []
    cleans: list[bool] = []
    changes: dict[str, list[np.ndarray]] = {}
    active_changes: dict[str, list[np.ndarray]] = {}
    term_sums: Any = None
    viol_steps: Any = None
    viol_eps: Any = None
    names: Any = None
    for episode_batch in episode_batches(cascade, env_factory, task, episodes, random_level,
                                         seed, deterministic, batch):
        env, n = episode_batch.env, episode_batch.n
        names = tuple(env.term_names)
        if term_sums is None:
            term_sums = np.zeros(len(names))
            viol_steps = np.zeros(len(names), np.int64)
            viol_eps = np.zeros(len(names), np.int64)
        ep_return = np.zeros(n)
        ep_terms = np.zeros((n, len(names)))
        ep_viol = np.zeros((n, len(names)), bool)
        length = np.zeros(n, np.int64)
        success = np.zeros(n, bool)
        violated = np.zeros(n, bool)
        span = np.linalg.norm(env.action_high - env.action_low)
        for step in episode_batch.steps():
            obs, out, result, active, done = step
            for (module, instance), prev, stage in zip(cascade.stages[1:], out.stages,
                                                       out.stages[1:]):
                spec = module.spec
                if not spec.is_attribute or spec.kind == 'force':
                    continue
                change = np.linalg.norm(
                    stage.action - clip_to_limits(spec, prev.action), axis=-1) / span
                idle = inactive_mask(spec.kind, spec.state_fields, obs[instance])
                changes.setdefault(instance, []).append(change[active & idle])
                active_changes.setdefault(instance, []).append(change[active & ~idle])
            neg = result.terms < 0.0
            ep_return[active] += result.reward[active]
            ep_terms[active] += result.terms[active]
            ep_viol[active] |= neg[active]
            violated[active] |= neg[active][:, 1:].any(axis=1)
            viol_steps += neg[active].sum(0)
            length[active] += 1
            success[done] = result.success[done]
        returns.extend(ep_return)
        lengths.extend(length)
        successes.extend(success)
        cleans.extend(success & ~violated)
        term_sums += ep_terms.sum(0)
        viol_eps += ep_viol.sum(0)
    return EvalResult(
        task=task, episodes=episodes, random_level=float(random_level),
        clean_success_rate=float(np.mean(cleans)),
        success_rate=float(np.mean(successes)), mean_return=float(np.mean(returns)),
        mean_length=float(np.mean(lengths)),
        term_returns={k: float(v / episodes) for k, v in zip(names, term_sums)},
        violation_steps={k: int(v) for k, v in zip(names, viol_steps)},
        violation_episodes={k: int(v) for k, v in zip(names, viol_eps)},
        inactive_change={k: _median(v) for k, v in changes.items()},
        active_change={k: _median(v) for k, v in active_changes.items()},
        inactive_steps={k: int(sum(len(x) for x in v)) for k, v in changes.items()})


def _median(chunks) -> float:
    values = np.concatenate(chunks) if chunks else np.zeros(0)
    return float(np.median(values)) if values.size else float('nan')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    parser = argparse.ArgumentParser(prog='can_evaluate', description=__doc__.split('\n')[0])
    parser.add_argument('--task', required=True, help='task string, e.g. point_mass:reach')
    parser.add_argument('--modules', nargs='+', required=True,
                        help='INSTANCE=CHECKPOINT (or bare CHECKPOINT, for the next instance '
                             'in task order); one checkpoint may serve several instances')
    parser.add_argument('--episodes', type=int, default=100)
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--stochastic', action='store_true',
                        help='sample actions instead of using the mean')
    parser.add_argument('--batch', type=int, default=256, help='envs stepped together')
    parser.add_argument('--json', default='', help='also write the result to this file')
    return parser


def main(argv: Optional[list[str]] = None) -> int:
    """Evaluate and print the result; return the exit code."""
    args = build_parser().parse_args(argv)
    import can_sim
    from can_policy.model.modules import load_cascade
    from can_policy.cli.train import check_task
    from can_policy.rl.trainer import parse_upstream
    try:
        check_task(args.task)
    except ValueError as error:
        print(f'can_evaluate: {error}', file=sys.stderr)
        return 2
    probe = can_sim.make_env(args.task, 1)
    try:
        known = tuple(probe.instances) + (MONOLITHIC_KIND,)  # task=PATH: from scratch
        pairs = parse_upstream(args.modules, known)
        order = {inst: k for k, inst in enumerate(known)}
        pairs.sort(key=lambda pair: order[pair[0]])
        cascade = load_cascade(pairs, probe)
    except (CheckpointError, ValueError) as error:
        print(f'can_evaluate: {error}', file=sys.stderr)
        return 2
    result = evaluate(cascade, can_sim.make_env, args.task, args.episodes, args.random_level,
                      args.seed, not args.stochastic, args.batch)
    print(f'{result.task}: {result.episodes} episodes at random level {result.random_level}')
    print(f'  clean success rate {result.clean_success_rate:.3f} (reached with no attribute '
          f'violated), success rate {result.success_rate:.3f}')
    print(f'  mean return {result.mean_return:.3f}, mean length {result.mean_length:.1f}')
    for name in result.violation_steps:
        print(f'  {name}: return {result.term_returns[name]:.3f}, negative on '
              f'{result.violation_steps[name]} steps in {result.violation_episodes[name]} '
              'episodes')
    for name, value in result.inactive_change.items():
        print(f'  {name} sparsity: applied change / action range, median {value:.3f} on '
              f'{result.inactive_steps[name]} inactive steps ({result.active_change[name]:.3f} '
              'active)')
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump(result._asdict(), stream, indent=1)
    return 0


def run_quietly(argv: list[str]) -> None:
    """
    Run :func:`main` in this process with its printout discarded (tools that cache results).

    The parent folder of ``--json`` is created first. Raises RuntimeError naming the command
    when it exits non-zero (its one-line reason went to stderr).
    """
    if '--json' in argv:
        Path(argv[argv.index('--json') + 1]).parent.mkdir(parents=True, exist_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    if code != 0:
        raise RuntimeError(f'python -m can_policy.cli.evaluate {shlex.join(argv)} exited with '
                           f'{code}')


if __name__ == '__main__':
    sys.exit(main())

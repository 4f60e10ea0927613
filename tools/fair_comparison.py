"""
The paper's Fig. 8 measured fairly (issue 19): CAN against PPO from scratch, both curricula.

Usage (inside the environment)::

    ./can-env python tools/fair_comparison.py print tune [--task point_mass]
    ./can-env python tools/fair_comparison.py run tune [--task point_mass] [--ray]
    ./can-env python tools/fair_comparison.py print final [--task point_mass]
    ./can-env python tools/fair_comparison.py run final [--task point_mass] [--ray]
    ./can-env python tools/fair_comparison.py report [--ship]

Three arms on one task: **can** (an attribute module on the frozen shipped base, Algorithm 1),
**scratch** (one policy from scratch on the whole task, ``can_train --scratch``, Algorithm 1)
and **reverse** (the same with ``--curriculum reverse``). Every arm gets the same tuning:
one trial per cell of :data:`GRID` on :data:`TUNING_SEED` with the same env-step budget, the
same fixed settings (:data:`FIXED`), and the cell that reaches the terminal level in the
fewest env steps (:func:`best_cell`) trains :data:`SEEDS` with the task's final budget. The
final policies are evaluated at random level 1.0 on :data:`HELD_OUT_SEED`, which no run used.

``run`` trains the stage's runs one after the other (each resumable: ``--resume``; a finished
run has a ``done`` file and is skipped), or with ``--ray`` as Ray tasks through
``can_bringup.fanout`` (local Ray: one per core; ``--address HEAD:PORT``: that cluster).
``report`` trains nothing: it reads runs/comparison/, evaluates the final policies, and
writes the figure and the section (runs/results/comparison/, or with ``--ship``
docs/figures/ and section 6 of docs/results.md).
"""

import argparse
import dataclasses
import itertools
import math
import os
from pathlib import Path
import shlex
import subprocess
import sys
from typing import Optional, Sequence

from can_policy.rl import progress
import numpy as np

ROOT = Path(__file__).resolve().parents[1]

COMPARISON_DIR = Path('runs/comparison')
ARMS = ('can', 'scratch', 'reverse')
GRID = {'action_scale': (1.0, 3.0), 'log_std_init': (0.0, -1.1)}
"""The tuning grid, the same for every arm: one trial per cell."""
FIXED = {'reward_threshold': 0.5, 'learning_rate': 1e-4, 'timeout_penalty': -1.0,
         'violation_penalty': -0.3}
"""Settings every arm shares (the training reward of the shipped obstacle module; the
threshold is Algorithm 1's and the reverse curriculum does not read it)."""
TUNING_SEED = 100
"""Training seed of the tuning trials."""
SEEDS = (101, 102, 103, 104, 105)
"""Training seeds of each arm's final runs, at its best cell."""
HELD_OUT_SEED = 4242
"""Evaluation seed of the final policies: no training run, no trial, not results.md's
20261215."""
EPISODES = 200
"""Evaluation episodes of each final policy at random level 1.0."""
STOP_AFTER_TERMINAL = 100
"""Final runs keep training this many iterations at the terminal level (trials stop at once)."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One comparison task and its budgets."""

    task: str
    """Task string of can_train."""
    upstream: str
    """The CAN arm's frozen base (``INSTANCE=CHECKPOINT``)."""
    tune_steps: int
    """Env-step budget of every tuning trial, every arm."""
    final_steps: int
    """Env-step budget of every final run, every arm."""
    lower_level: float
    """A common level below 1.0 whose time is reported beside (1.0 may be censored for all)."""
    note: str = ''
    """What was cut for compute, printed under the task's heading."""


TASKS = {
    'point_mass': Task('point_mass:reach+obstacle', 'reach=can_policy/models/point_mass_base',
                       tune_steps=2_000_000, final_steps=20_000_000, lower_level=0.5,
                       note="Final budget 20M env steps (28 times the CAN arm's median time to "
                       'the terminal level); the CAN and reverse runs stop 100 iterations after '
                       'reaching it, so only runs that have not reached it use the whole budget.'),
    'articulated': Task('articulated:reach+obstacle',
                        'reach=can_policy/models/articulated_base',
                        tune_steps=1_000_000, final_steps=3_000_000, lower_level=0.5,
                        note='Cut for compute (two cores for one session, beside the checks): '
                        'budgets of 1M env steps per trial and 3M per final run, half and '
                        "15 % of the point mass's. The shipped CAN module's curriculum "
                        'stalls near level 0.64 in 5M steps, so the terminal level is censored '
                        'for every arm here: the measure is the time to level 0.5.'),
}


def cells() -> list[dict[str, float]]:
    """Every cell of :data:`GRID`, in a fixed order."""
    keys = list(GRID)
    return [dict(zip(keys, values)) for values in itertools.product(*GRID.values())]


def cell_name(cell: dict[str, float]) -> str:
    """Short name of a cell: ``a3_l-1.1``."""
    return f'a{cell["action_scale"]:g}_l{cell["log_std_init"]:g}'


def flags(settings: dict[str, float]) -> list[str]:
    """Trainer flags of a settings dict."""
    out = []
    for key, value in settings.items():
        out += [f'--{key.replace("_", "-")}', f'{value:g}']
    return out


def command(task_key: str, arm: str, cell: dict[str, float], seed: int, run_dir: Path,
            steps: int, stop_after: int) -> list[str]:
    """Return the trainer command of one run (paths relative to the repository root)."""
    task = TASKS[task_key]
    argv = ['python', '-m', 'can_policy.cli.train', '--task', task.task,
            '--out-dir', str(run_dir.parent), '--run-name', run_dir.name,
            '--no-progress', '--resume', '--seed', str(seed),
            '--total-env-steps', str(steps), '--stop-after-terminal', str(stop_after)]
    if arm == 'can':
        argv += ['--upstream', task.upstream]
    else:
        argv += ['--scratch', '--module-name', f'{task_key}_scratch',
                 '--curriculum', 'reverse' if arm == 'reverse' else 'random_level']
    return argv + flags({**FIXED, **cell})


def tune_dir(task_key: str) -> Path:
    """Folder of a task's tuning trials."""
    return COMPARISON_DIR / task_key / 'tune'


def final_dir(task_key: str) -> Path:
    """Folder of a task's final runs."""
    return COMPARISON_DIR / task_key / 'final'


def tune_runs(task_key: str) -> list[tuple[str, dict, Path, list[str]]]:
    """(arm, cell, run dir, command) of every tuning trial, cells outermost."""
    out = []
    for cell in cells():
        for arm in ARMS:
            run = tune_dir(task_key) / f'{arm}_{cell_name(cell)}_seed{TUNING_SEED}'
            out.append((arm, cell, run, command(task_key, arm, cell, TUNING_SEED, run,
                                                TASKS[task_key].tune_steps, 0)))
    return out


# --- reading runs ---------------------------------------------------------------------------

def read_log(run: Path) -> Optional[dict[str, np.ndarray]]:
    """Columns env_steps, random_level, episode_reward, wall_time of a run's log, or None."""
    return progress.read_columns(run / 'progress.csv')


def terminal_level(arm: str) -> float:
    """Level at which an arm's curriculum counts as terminal (reverse: its last bin's edge)."""
    return 1.0 - 1.0 / 20 if arm == 'reverse' else 1.0


def time_to(log: dict[str, np.ndarray], level: float) -> tuple[float, bool]:
    """(env steps, reached): first iteration at ``level``, or the run's steps, censored."""
    hit = np.nonzero(log['random_level'] >= level - 1e-9)[0]
    if hit.size:
        return float(log['env_steps'][hit[0]]), True
    return float(log['env_steps'][-1]), False


def is_done(run: Path) -> bool:
    """Whether a run finished (its trainer exited 0 under ``run``, or fanout says done)."""
    return (run / 'done').is_file()


def best_cell(trials: Sequence[tuple[dict, Optional[dict[str, np.ndarray]]]],
              terminal: float) -> dict:
    """
    Return the cell whose trial reached ``terminal`` in the fewest env steps.

    Trials that did not reach it rank after those that did, by their highest random level,
    then by the mean level over the trial (the area under the curriculum curve).
    """
    def key(item):
        _, log = item
        if log is None:
            return (math.inf, 0.0, 0.0)
        steps, reached = time_to(log, terminal)
        return (steps if reached else math.inf, -float(np.max(log['random_level'])),
                -float(np.mean(log['random_level'])))
    return min(trials, key=key)[0]


def chosen_cells(task_key: str) -> dict[str, dict]:
    """Each arm's best cell from the task's tuning trials (all must have finished)."""
    by_arm: dict[str, list] = {arm: [] for arm in ARMS}
    missing = []
    for arm, cell, run, _ in tune_runs(task_key):
        if not is_done(run):
            missing.append(run.name)
        by_arm[arm].append((cell, read_log(run)))
    if missing:
        raise SystemExit(f'fair_comparison: tuning trials not finished: {", ".join(missing)}'
                         f' (run: tools/fair_comparison.py run tune --task {task_key})')
    return {arm: best_cell(trials, terminal_level(arm)) for arm, trials in by_arm.items()}


def final_runs(task_key: str) -> list[tuple[str, dict, Path, list[str]]]:
    """(arm, cell, run dir, command) of every final run, seeds outermost."""
    chosen = chosen_cells(task_key)
    task = TASKS[task_key]
    out = []
    for seed in SEEDS:
        for arm in ARMS:
            run = final_dir(task_key) / f'{arm}_seed{seed}'
            out.append((arm, chosen[arm], run, command(task_key, arm, chosen[arm], seed, run,
                                                       task.final_steps, STOP_AFTER_TERMINAL)))
    return out


# --- running --------------------------------------------------------------------------------

def run_stage(runs, ray: bool, address: str) -> int:
    """Train the runs one after the other (skipping finished ones), or as Ray tasks."""
    todo = [(run, argv) for _, _, run, argv in runs if not is_done(run)]
    if ray:
        from can_bringup import fanout
        jobs = fanout.read_commands(shlex.join(argv) for _, argv in todo)
        outcomes = fanout.run_jobs(jobs, ROOT, address or None, resume=True,
                                   report=lambda line: print(line, flush=True))
        for (run, _), outcome in zip(todo, outcomes):
            if outcome.status != 'failed':
                (run / 'done').touch()
        return int(any(o.status == 'failed' for o in outcomes))
    for run, argv in todo:
        print(f'== {run}: {shlex.join(argv)}', flush=True)
        code = subprocess.call(argv, cwd=ROOT)
        if code != 0:
            print(f'fair_comparison: {run} exited {code}; run again to resume', flush=True)
            return code
        (run / 'done').touch()
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print, run or report the comparison; exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('action', choices=('print', 'run', 'report'))
    parser.add_argument('stage', nargs='?', choices=('tune', 'final'), default='tune')
    parser.add_argument('--task', choices=tuple(TASKS), default='point_mass')
    parser.add_argument('--ray', action='store_true', help='run as Ray tasks (fanout)')
    parser.add_argument('--address', default='', help='with --ray: the cluster HEAD:PORT')
    parser.add_argument('--ship', action='store_true',
                        help='report: write docs/results.md section 6 and docs/figures/')
    args = parser.parse_args(argv)
    os.chdir(ROOT)
    if args.action == 'report':
        import fair_report
        return fair_report.main(args.ship)
    runs = tune_runs(args.task) if args.stage == 'tune' else final_runs(args.task)
    if args.action == 'print':
        for _, _, _, line in runs:
            print(shlex.join(line))
        return 0
    return run_stage(runs, args.ray or bool(args.address), args.address)


if __name__ == '__main__':
    sys.exit(main())

"""
Regenerate docs/results.md and docs/figures/ (project issue #5) from shipped modules and logs.

Usage (inside the environment; nothing is trained)::

    ./can-env python tools/make_results.py [--episodes 100] [--skip-eval]

It evaluates the shipped modules with ``python -m can_policy.evaluate`` (called in-process
through ``can_policy.evaluate.main`` with the same argument list as the printed command; each
result is also written as JSON under runs/results/eval/), measures compensation sparsity from
rollouts of the shipped cascades, and reads the training logs:

- can_policy/models/logs/<module>/progress.csv, written by ``tools/train_modules.sh``;
- runs/comparison/<method>_seed<k>/progress.csv, written by ``tools/run_comparison.sh``.

``--skip-eval`` reuses the JSON files of an earlier run instead of evaluating again.
"""

import argparse
import contextlib
import csv
import datetime
import io
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from can_policy import evaluate as can_evaluate
from can_policy.modules import load_cascade
import can_sim
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = 'can_policy/models'
ROBOTS = ('point_mass', 'articulated')
KINDS = ('obstacle', 'door', 'speed_limit', 'force')
EVAL_DIR = Path('runs/results/eval')
COMPARISON_DIR = Path('runs/comparison')
STALLED_DIR = Path('runs/stalled')
DOC = Path('docs/results.md')
FIGURES = Path('docs/figures')

ZERO_SHOT = (
    ('obstacle', 'obstacle'),
    ('obstacle', 'obstacle', 'obstacle'),
    ('obstacle', 'door'),
    ('obstacle', 'speed_limit'),
    ('obstacle', 'door', 'speed_limit', 'force'),
)
"""Attribute lists of the zero-shot cascades (no module was trained on these tasks)."""

SPARSITY = (
    ('obstacle', 'obstacle_clearance', (0.0, 0.05, 0.1, 0.2, 0.4)),
    ('door', 'door_clearance', (0.0, 0.05, 0.1, 0.2, 0.4)),
    ('speed_limit', 'limit_margin', (0.0, 0.1, 0.2, 0.4)),
)
"""(kind, state field, bin edges): a^c_i against how far attribute i is from acting."""

COMPARISON_NOTES = [
    'Three arms, three seeds each (`./can-env tools/run_comparison.sh can|scratch|reverse`): '
    '**can**, the obstacle module trained on the frozen shipped point_mass_base with the '
    'settings of the shipped point_mass_obstacle (Algorithm 1, threshold 0.5 on R_0 + R_1, '
    'initial level 0.05, rate 0.2, queue 64); **scratch**, one policy trained from scratch on '
    "the whole task (`can_train --scratch`: input every instance's S_i, reward every term) "
    'with the same Algorithm 1 settings and the PPO defaults the base modules were trained '
    'with; **reverse**, the same policy with the reverse curriculum (`--curriculum reverse`; '
    'its level is the frontier of good starts, the highest start level whose success rate '
    'lies in [0.1, 0.9], and it counts as terminal once that reaches the last of its 20 level '
    "bins, 0.95 to 1.0). The baselines' budget is 10x the most env "
    'steps a CAN seed needed, and every run stops 100 iterations after its curriculum reaches '
    'the terminal level. The '
    'random level scales every initial quantity (robot, target, obstacle: at level 0 a still '
    'obstacle beside the path, at 1.0 the whole range, can_sim.config.ObstacleConfig).',
    '',
]
"""Text above the comparison table: what each arm is."""


def shipped(name: str) -> bool:
    """Return whether ``can_policy/models/<name>`` exists."""
    return (ROOT / MODELS / f'{name}.json').is_file()


def machine() -> Dict[str, str]:
    """Return nproc, the CPU model and the date of this run."""
    model = platform.processor() or 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    nproc = subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()
    return {'nproc': nproc or str(os.cpu_count()), 'cpu': model,
            'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
            'python': platform.python_version()}


# --- evaluation -----------------------------------------------------------------------------

def task_of(robot: str, kinds: Sequence[str]) -> str:
    """Return the task string ``ROBOT:reach+KIND...``."""
    return f'{robot}:reach' + ''.join(f'+{k}' for k in kinds)


def instances_of(kinds: Sequence[str]) -> List[str]:
    """Return the instance names of an attribute list, in task order."""
    counts: Dict[str, int] = {}
    names = []
    for kind in kinds:
        names.append(f'{kind}_{counts.get(kind, 0)}')
        counts[kind] = counts.get(kind, 0) + 1
    return names


def module_name(robot: str, kind: str, variant: str = '') -> str:
    """Return the shipped module of ``kind``: ROBOT_KIND, or ROBOT_KIND_VARIANT."""
    return f'{robot}_{kind}' + (f'_{variant}' if variant else '')


def module_args(robot: str, kinds: Sequence[str], base_only: bool,
                variant: str = '') -> List[str]:
    """Return the ``--modules`` entries: the base, then one attribute module per instance."""
    args = [f'reach={MODELS}/{robot}_base']
    if not base_only:
        args += [f'{inst}={MODELS}/{module_name(robot, kind, variant)}'
                 for inst, kind in zip(instances_of(kinds), kinds)]
    return args


def evaluate_cached(argv: List[str], out: Path, skip: bool) -> dict:
    """Run can_evaluate with ``argv`` (which writes ``out``) unless ``skip`` and out exists."""
    if not (skip and out.is_file()):
        out.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            code = can_evaluate.main(argv)
        if code != 0:
            raise RuntimeError(f'python -m can_policy.evaluate {" ".join(argv)} exited with '
                               f'{code}')
    with open(out) as stream:
        return json.load(stream)


def run_eval(robot: str, kinds: Sequence[str], base_only: bool, episodes: int,
             skip: bool, variant: str = '') -> Tuple[Optional[dict], str]:
    """Evaluate one cascade with can_evaluate; return (result dict or None, command)."""
    slug = robot + ''.join(f'_{k}' for k in kinds) + ('__base' if base_only else '__can')
    slug += f'_{variant}' if variant else ''
    out = EVAL_DIR / f'{slug}.json'
    argv = ['--task', task_of(robot, kinds), '--modules',
            *module_args(robot, kinds, base_only, variant),
            '--episodes', str(episodes), '--random-level', '1.0', '--seed', '0',
            '--json', str(out)]
    command = 'python -m can_policy.evaluate ' + ' '.join(argv)
    attributes = [] if base_only else [module_name(robot, k, variant) for k in kinds]
    needed = [f'{robot}_base'] + attributes
    if not all(shipped(name) for name in needed):
        return None, command
    return evaluate_cached(argv, out, skip), command


OLD_COMMIT = 'dfcbfb4'
"""The last commit of 0.1, whose attribute modules added a^c to the unclipped a_{i-1}."""
OLD_MODELS = Path('runs/models_0.1')


def old_module(robot: str, kind: str) -> Optional[str]:
    """Extract the 0.1 module ``ROBOT_KIND`` from git (once) and return its stem, or None."""
    stem = OLD_MODELS / f'{robot}_{kind}'
    for suffix in ('.json', '.safetensors'):
        path = stem.with_suffix(suffix)
        if path.is_file():
            continue
        blob = subprocess.run(['git', 'show', f'{OLD_COMMIT}:{MODELS}/{robot}_{kind}{suffix}'],
                              capture_output=True)
        if blob.returncode != 0:
            return None
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(blob.stdout)
    return str(stem)


def run_eval_old(robot: str, kind: str, episodes: int, skip: bool) -> Optional[dict]:
    """Evaluate the 0.1 attribute module of ``kind`` on its task, as :func:`run_eval`."""
    stem = old_module(robot, kind)
    if stem is None or not shipped(f'{robot}_base'):
        return None
    out = EVAL_DIR / f'{robot}_{kind}__can0.1.json'
    argv = ['--task', task_of(robot, [kind]), '--modules', f'reach={MODELS}/{robot}_base',
            f'{kind}_0={stem}', '--episodes', str(episodes), '--random-level', '1.0',
            '--seed', '0', '--json', str(out)]
    spec = json.loads(Path(f'{stem}.json').read_text())
    env = can_sim.make_env(task_of(robot, [kind]), 1)
    if tuple(spec['state_fields']) != tuple(env.state_fields(f'{kind}_0')):
        return None  # S_i changed since 0.1 (the articulated per-capsule clearances)
    return evaluate_cached(argv, out, skip)


def run_eval_scratch(run: Path, episodes: int, skip: bool) -> Tuple[Optional[dict], str]:
    """Evaluate a comparison run's final policy (CAN cascade or scratch) at level 1.0."""
    task = 'point_mass:reach+obstacle'
    if run.name.startswith('can_'):
        modules = [f'reach={MODELS}/point_mass_base', f'obstacle_0={run}/module']
    else:
        modules = [f'task={run}/module']
    out = EVAL_DIR / f'comparison__{run.name}.json'
    argv = ['--task', task, '--modules', *modules, '--episodes', str(episodes),
            '--random-level', '1.0', '--seed', '0', '--json', str(out)]
    command = 'python -m can_policy.evaluate ' + ' '.join(argv)
    if not (run / 'module.json').is_file():
        return None, command
    return evaluate_cached(argv, out, skip), command


def speed_limit_infeasible(episodes: int) -> Tuple[int, int]:
    """
    Count point-mass episodes that cannot end at the target without exceeding L(t).

    The limit bounds every joint speed, so each axis travels at most the integral of L(t) over
    the episode; with the target zone's radius r an episode needs max(|dx|, |dy|) - r of travel
    on one axis. Same episodes as the evaluation (level 1.0, seed 0); returns (count, episodes).
    """
    env = can_sim.make_env('point_mass:reach+speed_limit', episodes)
    env.reset(seed=int(np.random.SeedSequence([0, 0]).generate_state(1)[0]), random_level=1.0)
    robot = env.robot_record()
    gap = np.abs(robot.target - robot.end_effector).max(axis=1) - robot.target_radius
    travel = np.zeros(episodes)
    for _ in range(env.config.episode_steps):
        travel += env.attribute_record('speed_limit_0').limit * env.config.control_dt
        env.step(np.zeros((episodes, env.action_dim)))
    return int((gap > travel).sum()), episodes


def violation_cell(result: Optional[dict], instance: str) -> str:
    """Return 'steps / episodes' with a negative term, or '-' for a term without penalty."""
    if result is None:
        return 'n/a'
    if instance.startswith('force'):
        return '-'
    steps = result['violation_steps'].get(instance, 0)
    eps = result['violation_episodes'].get(instance, 0)
    return f'{steps} / {eps}'


def fmt(value: Optional[float], digits: int = 2) -> str:
    """Format a number or 'n/a'."""
    return 'n/a' if value is None else f'{value:.{digits}f}'


# --- sparsity -------------------------------------------------------------------------------

def sparsity(robot: str, kind: str, field: str, edges: Sequence[float], episodes: int,
             variant: str = ''):
    """
    Roll out base + the ``kind`` module; bin mean ||a^c|| by the value of ``field``.

    Returns rows (bin label, steps, mean ||a^c||, mean ||a_0||, mean ||clip(a_1) - clip(a_0)||:
    what the compensation changes in the applied action) over the live steps of ``episodes``
    deterministic episodes at random level 1.0, or None when a module is not shipped.
    """
    name = module_name(robot, kind, variant)
    if not (shipped(f'{robot}_base') and shipped(name)):
        return None
    task = task_of(robot, [kind])
    instance = f'{kind}_0'
    env = can_sim.make_env(task, episodes)
    cascade = load_cascade([('reach', f'{MODELS}/{robot}_base'),
                            (instance, f'{MODELS}/{name}')], env)
    column = env.state_fields(instance).index(field)
    env.reset(seed=0, random_level=1.0)
    active = np.ones(episodes, bool)
    values, comp, base, applied = [], [], [], []
    low, high = np.asarray(env.action_low), np.asarray(env.action_high)
    while active.any():
        obs = {inst: env.observe(inst) for inst in cascade.instances}
        out = cascade.act(obs, deterministic=True)
        values.append(obs[instance][active, column])
        a_0, a_1 = out.stages[0].action[active], out.stages[1].action[active]
        base.append(np.linalg.norm(a_0, axis=1))
        comp.append(np.linalg.norm(out.stages[1].compensation[active], axis=1))
        # What the compensation changes in the applied (clipped) action.
        applied.append(np.linalg.norm(np.clip(a_1, low, high) - np.clip(a_0, low, high),
                                      axis=1))
        result = env.step(out.action)
        active &= ~(result.terminated | result.truncated)
    values, comp, base, applied = map(np.concatenate, (values, comp, base, applied))
    bounds = [-np.inf, *edges, np.inf]
    rows = []
    for low, high in zip(bounds[:-1], bounds[1:]):
        mask = (values >= low) & (values < high)
        if low == -np.inf:
            label = f'< {high:g}'
        elif high == np.inf:
            label = f'>= {low:g}'
        else:
            label = f'[{low:g}, {high:g})'
        if mask.any():
            rows.append((label, int(mask.sum()), float(comp[mask].mean()),
                         float(base[mask].mean()), float(applied[mask].mean())))
        else:
            rows.append((label, 0, None, None, None))
    return rows, values, comp


def sparsity_table(name: str, field: str, rows) -> List[str]:
    """Return the markdown lines of one module's :func:`sparsity` rows."""
    lines = [f'{name}, binned by `{field}`:', '',
             f'| {field} | steps | mean ‖a^c‖ | mean ‖a_0‖ (raw) | '
             'mean ‖clip(a_1) − clip(a_0)‖ |', '|---|---|---|---|---|']
    for label, count, c_mean, b_mean, change in rows:
        lines.append(f'| {label} | {count} | {fmt(c_mean, 3)} | {fmt(b_mean, 3)} | '
                     f'{fmt(change, 3)} |')
    return lines + ['']


def saturation(robot: str, episodes: int):
    """
    Return (action limits, fraction of steps with |a_0| beyond the limit, median |a_0| / limit).

    Per action axis, over the live steps of the base module alone on ``ROBOT:reach`` (level
    1.0, deterministic, seed 0), or None when the base is not shipped.
    """
    if not shipped(f'{robot}_base'):
        return None
    env = can_sim.make_env(f'{robot}:reach', episodes)
    cascade = load_cascade([('reach', f'{MODELS}/{robot}_base')], env)
    env.reset(seed=0, random_level=1.0)
    active = np.ones(episodes, bool)
    actions = []
    while active.any():
        out = cascade.act({'reach': env.observe('reach')}, deterministic=True)
        actions.append(out.action[active])
        result = env.step(out.action)
        active &= ~(result.terminated | result.truncated)
    ratio = np.abs(np.concatenate(actions)) / np.asarray(env.action_high)
    return np.asarray(env.action_high), (ratio > 1.0).mean(0), np.median(ratio, 0)


# --- training logs --------------------------------------------------------------------------

def read_progress(path: Path) -> Optional[Dict[str, np.ndarray]]:
    """Read a progress.csv into float columns, or None when missing or empty."""
    if not path.is_file():
        return None
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    if not rows:
        return None
    columns = {}
    for key in ('env_steps', 'random_level', 'episode_reward', 'success_rate', 'wall_time'):
        columns[key] = np.array([float(r[key]) if r[key] not in ('', 'nan') else np.nan
                                 for r in rows])
    return columns


def read_runs(folder: Path) -> Dict[str, Dict[str, np.ndarray]]:
    """Read the progress.csv of every run directory under ``folder``, by run name."""
    runs = {}
    if folder.is_dir():
        for run in sorted(folder.iterdir()):
            log = read_progress(run / 'progress.csv')
            if log is not None:
                runs[run.name] = log
    return runs


def steps_to_terminal(log: Dict[str, np.ndarray], terminal: float = 1.0) -> Optional[int]:
    """Return the env steps of the first iteration at the terminal random level."""
    hit = np.nonzero(log['random_level'] >= terminal - 1e-9)[0]
    return int(log['env_steps'][hit[0]]) if hit.size else None


def terminal_of(run: Path) -> float:
    """
    Return the level at which a run's curriculum counts as terminal.

    1.0 for Algorithm 1; for the reverse curriculum, whose level is the frontier of good starts
    (bin centres), the lower edge of its last bin, as ReverseCurriculum.step counts it.
    """
    for name in ('module.json', 'state.json'):
        path = run / name
        if path.is_file():
            config = json.loads(path.read_text()).get('config') or {}
            if config.get('curriculum') == 'reverse':
                return 1.0 - 1.0 / float(config.get('reverse_bins', 20))
            return 1.0
    return 1.0


def plot_runs(runs: Dict[str, Dict[str, np.ndarray]], path: Path, title: str,
              group_colors: bool = False, log_steps: bool = False) -> None:
    """Plot random level and episode reward against env steps for several runs."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    colors: Dict[str, str] = {}
    for name, log in runs.items():
        group = name.rsplit('_seed', 1)[0] if group_colors else name
        label = None
        if group not in colors:
            colors[group] = f'C{len(colors) % 10}'
            label = group
        reward = log['episode_reward']
        # Trailing mean over the last 10 iterations (NaN: an iteration without a finished
        # episode).
        smooth = np.array([np.nanmean(reward[max(0, k - 9):k + 1])
                           if np.isfinite(reward[max(0, k - 9):k + 1]).any() else np.nan
                           for k in range(len(reward))])
        top.plot(log['env_steps'], smooth, color=colors[group], label=label, lw=1)
        bottom.plot(log['env_steps'], log['random_level'], color=colors[group], lw=1)
    top.set_ylabel('episode reward (10-iter mean)')
    top.set_title(title)
    top.legend(fontsize=7, loc='lower right')
    bottom.set_ylabel('random level')
    bottom.set_xlabel('env steps' + (' (log scale)' if log_steps else ''))
    if log_steps:
        bottom.set_xscale('log')
    bottom.set_ylim(0.0, 1.05)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_sparsity(data, path: Path) -> None:
    """Scatter ||a^c|| against the attribute's clearance for each (robot, kind)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    keys = list(data)
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.2), squeeze=False)
    for ax, key in zip(axes[0], keys):
        values, comp = data[key]
        ax.scatter(values, comp, s=2, alpha=0.3)
        ax.set_xlabel(key[2])
        ax.set_ylabel('||a^c||')
        ax.set_title(f'{key[0]}_{key[1]}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def train_command(name: str) -> str:
    """Return the trainer command tools/train_modules.sh runs for ``name``."""
    out = subprocess.run(['bash', 'tools/train_modules.sh', '--print', name],
                         capture_output=True, text=True)
    return out.stdout.strip() or f'(tools/train_modules.sh has no spec for {name})'


# --- the document ---------------------------------------------------------------------------

def main(argv: Optional[Sequence[str]] = None) -> int:
    """Write docs/results.md and docs/figures/*.png; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--episodes', type=int, default=100)
    parser.add_argument('--skip-eval', action='store_true',
                        help='reuse runs/results/eval/*.json from an earlier run')
    parser.add_argument('--out', default='',
                        help='write results.md, figures/ and eval/ under this directory '
                             'instead of docs/ and runs/results/ (a trial run)')
    args = parser.parse_args(argv)
    os.chdir(ROOT)
    global DOC, FIGURES, EVAL_DIR
    if args.out:
        out = Path(args.out).resolve()
        DOC, FIGURES, EVAL_DIR = out / 'results.md', out / 'figures', out / 'eval'
    FIGURES.mkdir(parents=True, exist_ok=True)
    info = machine()
    lines = [
        '# Results (issue #5): attribute modules, zero-shot cascades, sparsity, comparison',
        '',
        'Generated by `./can-env python tools/make_results.py` (do not edit by hand). It trains '
        'nothing: the modules come from `./can-env tools/train_modules.sh attributes` (the '
        'exact trainer command of each module is listed below) and the comparison runs from '
        '`./can-env tools/run_comparison.sh`.',
        '',
        f'Machine of this run: `nproc` = {info["nproc"]}, CPU {info["cpu"]}, Python '
        f'{info["python"]}, {info["date"]}. The training ran on the same machine, sharing its '
        'cores with other jobs, so wall times are indicative only.',
        '',
        f'All evaluations: {args.episodes} episodes (unless said otherwise), random level 1.0 '
        '(the terminal '
        'level), deterministic policy (the mean), seed 0. *Violations* are steps / episodes at '
        "which the attribute's reward term was negative (obstacle contact, door contact, speed "
        'above the limit); the force attribute has no reward term.',
        '',
    ]

    # 1. Training.
    lines += ['## 1. Attribute modules (each on its frozen shipped base, reward R_0 + R_i)', '',
              '| module | curriculum | reached level 1.0 | env steps to level 1.0 | '
              'env steps total | wall time (s) | last episode reward |',
              '|---|---|---|---|---|---|---|']
    commands = []
    for robot in ROBOTS:
        logs = {}
        for kind in ('base',) + KINDS:
            name = f'{robot}_{kind}'
            log = read_progress(ROOT / MODELS / 'logs' / name / 'progress.csv')
            if not shipped(name) or log is None:
                lines.append(f'| {name} | | not shipped | | | | |')
                continue
            logs[name] = log
            data = json.loads((ROOT / MODELS / f'{name}.json').read_text())
            meta, config = data['training'], data['config']
            curriculum = config['curriculum']
            if curriculum == 'random_level':
                curriculum += f' (threshold {config["reward_threshold"]})'
            reach = steps_to_terminal(log)
            lines.append(
                f'| {name} | {curriculum} | '
                f'{"yes" if meta["reached_terminal_level"] else "no"} | '
                f'{reach if reach is not None else "-"} | {meta["env_steps"]} | '
                f'{log["wall_time"][-1]:.0f} | {fmt(meta["final_episode_reward"])} |')
            commands.append(f'{name}: {train_command(name)}')
        if logs:
            plot_runs(logs, FIGURES / f'training_{robot}.png', f'{robot}: training curves')
    lines += ['', 'Training curves: ![point mass](figures/training_point_mass.png) '
              '![articulated](figures/training_articulated.png)', '']
    stalled = read_runs(STALLED_DIR)
    if stalled:
        plot_runs(stalled, FIGURES / 'abandoned_runs.png', 'abandoned runs (runs/stalled/)')
        lines += ['Abandoned runs (their settings are in the names and in the comments of '
                  'tools/train_modules.sh; logs in runs/stalled/, not tracked):', '',
                  '| run | env steps | last random level | mean episode reward, last 100 '
                  'iterations |', '|---|---|---|---|']
        for name, log in stalled.items():
            tail = log['episode_reward'][-100:]
            lines.append(f'| {name} | {int(log["env_steps"][-1])} | '
                         f'{log["random_level"][-1]:.3f} | {np.nanmean(tail):.2f} |')
        lines += ['', '![abandoned runs](figures/abandoned_runs.png)', '']
    lines += ['Trainer commands (`tools/train_modules.sh --print NAME` prints them):', '',
              '```', *commands, '```', '']

    # 2. Evaluation.
    lines += ['## 2. Evaluation at the terminal random level: CAN against the base alone', '',
              'The 0.1 columns are the modules shipped before the upstream clip (commit '
              f'{OLD_COMMIT}: a^c_i added to the unclipped a_(i-1); obstacle modules trained '
              'without a curriculum), on the same episodes; n/a where S_i changed since (the '
              "articulated obstacle and door modules read each capsule's clearance since 0.2).",
              '',
              '| task | CAN success | base success | CAN violations | base violations | '
              'attribute term return, CAN / base | CAN mean return | base mean return | '
              'CAN mean length | 0.1 success | 0.1 violations |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    eval_commands = []
    for robot in ROBOTS:
        for kind in KINDS:
            can, can_cmd = run_eval(robot, [kind], False, args.episodes, args.skip_eval)
            base, base_cmd = run_eval(robot, [kind], True, args.episodes, args.skip_eval)
            old = run_eval_old(robot, kind, args.episodes, args.skip_eval)
            eval_commands += [can_cmd, base_cmd]
            inst = f'{kind}_0'
            lines.append(
                f'| {task_of(robot, [kind])} | '
                f'{fmt(can and can["success_rate"])} | {fmt(base and base["success_rate"])} | '
                f'{violation_cell(can, inst)} | {violation_cell(base, inst)} | '
                f'{fmt(can and can["term_returns"].get(inst))} / '
                f'{fmt(base and base["term_returns"].get(inst))} | '
                f'{fmt(can and can["mean_return"])} | {fmt(base and base["mean_return"])} | '
                f'{fmt(can and can["mean_length"], 1)} | {fmt(old and old["success_rate"])} | '
                f'{violation_cell(old, inst)} |')
    blocked, total = speed_limit_infeasible(args.episodes)
    lines += ['', f'Speed limit, point mass: in {blocked} of these {total} episodes the target is '
              'farther than L(t) lets the robot travel in the episode (max(|dx|, |dy|) - r > '
              'the integral of L(t) over the 150 steps; `speed_limit_infeasible()`): ' + (
                  'there success needs some excess.' if blocked else
                  'by this bound none needs an excess, so the failures of the speed-limit '
                  'module are its own (it trades the +1 of success against 0.3 per unit of '
                  'excess and step, and ends some episodes short of the target).')]
    lines += ['', 'Commands (the 0.1 columns: the same with `runs/models_0.1/ROBOT_KIND`, '
              'extracted from git by `old_module()`):', '', '```', *eval_commands, '```', '']

    # 3. Zero-shot.
    lines += ['## 3. Zero-shot cascades (no module trained on these tasks)', '',
              'One shipped module per attribute instance (the same obstacle module serves '
              'obstacle_0, obstacle_1, ...), cascaded in task order on the shipped base.', '',
              '| task | CAN success | base success | CAN violations per instance | '
              'base violations per instance |', '|---|---|---|---|---|']
    zs_commands = []
    for robot in ROBOTS:
        for kinds in ZERO_SHOT:
            can, can_cmd = run_eval(robot, kinds, False, args.episodes, args.skip_eval)
            base, base_cmd = run_eval(robot, kinds, True, args.episodes, args.skip_eval)
            zs_commands += [can_cmd, base_cmd]
            names = instances_of(kinds)
            can_v = ', '.join(f'{i}: {violation_cell(can, i)}' for i in names
                              if not i.startswith('force'))
            base_v = ', '.join(f'{i}: {violation_cell(base, i)}' for i in names
                               if not i.startswith('force'))
            lines.append(f'| {task_of(robot, kinds)} | {fmt(can and can["success_rate"])} | '
                         f'{fmt(base and base["success_rate"])} | {can_v} | {base_v} |')
    lines += ['', 'Commands:', '', '```', *zs_commands, '```', '']

    # 4. Sparsity.
    lines += ['## 4. Compensation sparsity', '',
              f'Rollouts of base + one attribute module on its own task ({args.episodes} '
              'deterministic episodes at level 1.0, seed 0, every live step). Mean ||a^c_i|| '
              "(the module's raw output; its weight w_i is 1) binned by how far the attribute "
              'is from acting, '
              'beside the base action ||a_0|| (raw: the base outputs beyond the actuator limits, '
              'which the simulator clips) and the change the compensation makes to the applied '
              '(clipped) action. Code: `sparsity()` in tools/make_results.py.', '']
    scatter = {}
    for robot in ROBOTS:
        for kind, field, edges in SPARSITY:
            got = sparsity(robot, kind, field, edges, args.episodes)
            if got is None:
                continue
            rows, values, comp = got
            scatter[(robot, kind, field)] = (values, comp)
            lines += sparsity_table(f'{robot}_{kind}', field, rows)
    if scatter:
        plot_sparsity(scatter, FIGURES / 'sparsity.png')
        lines += ['![sparsity](figures/sparsity.png)', '']

    # 4b. The sparse variant of the point-mass obstacle module.
    variant = 'sparse'
    if shipped(module_name('point_mass', 'obstacle', variant)):
        lines += ['### A sparser obstacle module: point_mass_obstacle_sparse', '',
                  'The same training as point_mass_obstacle with a 10x penalty on '
                  '||mu^c||^2 (`--compensation-penalty 0.1`; `tools/train_modules.sh '
                  'point_mass_obstacle_sparse`), on the same episodes:', '',
                  '| task | module | success | contact steps / episodes per instance | mean '
                  'return |', '|---|---|---|---|---|']
        var_commands = []
        for kinds in (('obstacle',), ('obstacle', 'obstacle'),
                      ('obstacle', 'obstacle', 'obstacle')):
            for label, which in (('point_mass_obstacle', ''),
                                 ('point_mass_obstacle_sparse', variant)):
                result, command = run_eval('point_mass', kinds, False, args.episodes,
                                           args.skip_eval, which)
                if which:
                    var_commands.append(command)
                cells = ', '.join(violation_cell(result, i) for i in instances_of(kinds))
                lines.append(f'| {task_of("point_mass", kinds)} | {label} | '
                             f'{fmt(result and result["success_rate"])} | {cells} | '
                             f'{fmt(result and result["mean_return"])} |')
        lines += ['', '```', *var_commands, '```', '']
        got = sparsity('point_mass', 'obstacle', 'obstacle_clearance',
                       (0.0, 0.05, 0.1, 0.2, 0.4), args.episodes, variant)
        if got is not None:
            lines += sparsity_table('point_mass_obstacle_sparse', 'obstacle_clearance', got[0])

    lines += ['### Base actions beyond the actuator limits', '',
              'Why attribute modules clip a_(i-1) since 0.2: the 0.1 cascade added a^c_i to the '
              '*unclipped* upstream action (the simulator clipped only the final action), and '
              'where the frozen base already asks for more than the actuator gives, a '
              'compensation had no effect on the applied action until it cancelled the excess: '
              'a dead zone for learning and for sparsity. Now a_i = clip(a_(i-1)) + w_i a^c_i. '
              f'The shipped bases, alone on ROBOT:reach at level 1.0 ({args.episodes} '
              'episodes):',
              '', '| robot | action limits | steps beyond the limit, per axis | '
              'median of abs(a_0) / limit, per axis |', '|---|---|---|---|']
    for robot in ROBOTS:
        got = saturation(robot, args.episodes)
        if got is not None:
            limits, beyond, median = got
            lines.append(f'| {robot} | {np.round(limits, 2).tolist()} | '
                         f'{np.round(beyond, 2).tolist()} | {np.round(median, 2).tolist()} |')
    lines.append('')

    # 5. Comparison.
    lines += ['## 5. Comparison (paper Fig. 8): point_mass:reach+obstacle', '']
    lines += COMPARISON_NOTES
    runs = read_runs(COMPARISON_DIR)
    if runs:
        plot_runs(runs, FIGURES / 'comparison.png', 'point_mass:reach+obstacle',
                  group_colors=True, log_steps=True)
        lines += ['| run | env steps to the terminal level | env steps total | final random '
                  'level | '
                  'wall time (s) | final policy at level 1.0: success | contact steps / '
                  'episodes |', '|---|---|---|---|---|---|---|']
        by_method: Dict[str, List[Optional[int]]] = {}
        final_success: Dict[str, List[float]] = {}
        cmp_commands = []
        for name, log in runs.items():
            reach = steps_to_terminal(log, terminal_of(COMPARISON_DIR / name))
            by_method.setdefault(name.rsplit('_seed', 1)[0], []).append(reach)
            result, command = run_eval_scratch(COMPARISON_DIR / name, args.episodes,
                                               args.skip_eval)
            cmp_commands.append(command)
            if result is not None:
                final_success.setdefault(name.rsplit('_seed', 1)[0], []).append(
                    result['success_rate'])
            lines.append(f'| {name} | {reach if reach is not None else "not reached"} | '
                         f'{int(log["env_steps"][-1])} | {log["random_level"][-1]:.3f} | '
                         f'{log["wall_time"][-1]:.0f} | '
                         f'{fmt(result and result["success_rate"])} | '
                         f'{violation_cell(result, "obstacle_0")} |')
        lines += ['', '![comparison](figures/comparison.png)', '']
        can = [s for s in by_method.get('can', []) if s is not None]
        base_log = read_progress(ROOT / MODELS / 'logs' / 'point_mass_base' / 'progress.csv')
        base_steps = int(base_log['env_steps'][-1]) if base_log is not None else 0
        if can:
            lines.append(f'- can: env steps to level 1.0 per seed {sorted(can)}, median '
                         f'{int(np.median(can))} (the obstacle module only; with the whole '
                         f'{base_steps}-step run that trained the shipped base, '
                         f'{int(np.median(can)) + base_steps}).')
        for method, reached in by_method.items():
            if method == 'can' or not can:
                continue
            done = [s for s in reached if s is not None]
            most = max(int(runs[n]['env_steps'][-1]) for n in runs
                       if n.rsplit('_seed', 1)[0] == method)
            median_can = np.median(can)
            if len(done) == len(reached):
                lines.append(
                    f'- {method}: every seed reached the terminal level, median '
                    f'{int(np.median(done))} env steps: {np.median(done) / median_can:.1f}x CAN '
                    f'({np.median(done) / (median_can + base_steps):.1f}x counting the base).')
            else:
                # Seeds that never reached it count as at least their whole budget.
                bound = np.median([s if s is not None else most for s in reached])
                lines.append(
                    f'- {method}: {len(done)} of {len(reached)} seeds reached the terminal level '
                    'within '
                    f'{most} env steps (those: {sorted(done)}); median at least {int(bound)}: '
                    f'> {bound / median_can:.1f}x CAN (> {bound / (median_can + base_steps):.1f}x '
                    'counting the base).')
        if final_success:
            lines.append('- final policies at level 1.0 (100 episodes each), median success: ' +
                         ', '.join(f'{m} {np.median(v):.2f}' for m, v in final_success.items()) +
                         ". The reverse curriculum's terminal criterion (some success from "
                         "the last level bin) is weaker than Algorithm 1's (a mean reward above "
                         'the threshold at the level before 1.0): the final policies compare '
                         'the arms on the same footing.')
        lines += ['', 'Evaluation commands of the final policies:', '', '```', *cmp_commands,
                  '```', '', 'Trainer commands (`tools/run_comparison.sh --print ARM 0 1 2`):',
                  '', '```']
        for arm in ('can', 'scratch', 'reverse'):
            out = subprocess.run(['bash', 'tools/run_comparison.sh', '--print', arm, '0', '1',
                                  '2'], capture_output=True, text=True)
            lines += (out.stdout.strip() or out.stderr.strip()).splitlines()
        lines += ['```', '']
    else:
        lines += ['No comparison run yet.', '']
    DOC.write_text('\n'.join(lines).rstrip() + '\n')
    print(f'wrote {DOC} and {FIGURES}/', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())

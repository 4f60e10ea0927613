"""
Regenerate docs/results.md and docs/figures/ (issues #5, #12) from shipped modules and logs.

Usage (inside the environment; nothing is trained)::

    ./can-env python tools/make_results.py [--episodes 200] [--seed 20261215] [--skip-eval]
    ./can-env python tools/make_results.py --ship     # replace the tracked docs/results.md

By default it writes runs/results/results.md and runs/results/figures/ and prints a unified diff
of the tracked docs/results.md against the new text (issue 13: reproducing must not overwrite
what ships); ``--ship`` writes docs/results.md and docs/figures/ instead, ``--out DIR`` any
other place.

It evaluates the shipped modules with ``python -m can_policy.cli.evaluate`` (called in-process
through ``can_policy.cli.evaluate.main`` with the same argument list as the printed command; each
result is also written as JSON under runs/results/eval/), on a seed that no training or tuning
used (``EVAL_SEED``; the trials of tools/train_modules.sh were judged on ``TUNING_SEED``), and
reads the training logs:

- can_policy/models/logs/<module>/progress.csv, written by ``tools/train_modules.sh --ship``;
- runs/trial/<run>/ (attempts that were not shipped; their evaluations on the tuning seed);
- runs/comparison/<task>/{tune,final}/, written by ``tools/fair_comparison.py run`` (section 6,
  built by tools/fair_report.py; its final policies are evaluated on its held-out seed).

The 0.2 columns evaluate the modules shipped at commit ``OLD_COMMIT`` (extracted from git)
on the same episodes. ``--skip-eval`` reuses the JSON files of an earlier run.
``--ray`` runs the evaluations (independent of each other) as Ray tasks, at once: on a local Ray
instance (one per core), or with ``--address HEAD:PORT`` on that cluster (can_bringup.fanout;
README "More than one machine"). Each is the printed ``python -m can_policy.cli.evaluate``
command; the document is then built from their JSON files, as with ``--skip-eval``.
"""

import argparse
import contextlib
import datetime
import io
import json
import os
from pathlib import Path
import platform
import shlex
import subprocess
import sys
from typing import Optional, Sequence

from can_bringup import fanout
from can_policy.cli import evaluate as can_evaluate
from can_policy.model.modules import load_cascade
from can_policy.rl import progress
import can_sim
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / 'tools') not in sys.path:  # the tools import each other by module name, and
    sys.path.insert(0, str(ROOT / 'tools'))  # this file may be loaded from elsewhere (tests)
MODELS = 'can_policy/models'
ROBOTS = ('point_mass', 'articulated')
KINDS = ('obstacle', 'door', 'speed_limit', 'force')
EVAL_DIR = Path('runs/results/eval')
STALLED_DIR = Path('runs/stalled')
SHIPPED_DOC = Path('docs/results.md')
SHIPPED_FIGURES = Path('docs/figures')
DOC = Path('runs/results/results.md')
FIGURES = Path('runs/results/figures')

TRIAL_DIR = Path('runs/trial')
TRIAL_HEADING = '### Attempts that were not shipped'
EVAL_SEED = 20261215
"""Seed of every evaluation in the document: used by no training run and no tuning trial."""
TUNING_SEED = 1
"""Seed the trials (runs/trial/) were compared on while choosing the shipped settings."""

ZERO_SHOT = (
    (('obstacle', 'obstacle'), 0.90),
    (('obstacle', 'obstacle', 'obstacle'), 0.85),
    (('obstacle', 'door', 'speed_limit', 'force'), 0.80),
)
"""Attribute lists of the zero-shot cascades (no module was trained on these tasks) and the
clean-success target of each (issue 12)."""

CLEAN_TARGET = 0.95
"""Clean success each single-attribute task must reach (and beat the base alone)."""
SPARSITY_TARGET = 0.05
"""Largest median applied change / action range where the attribute is inactive."""


def shipped(name: str) -> bool:
    """Return whether ``can_policy/models/<name>`` exists."""
    return (ROOT / MODELS / f'{name}.json').is_file()


def shipped_meta(name: str) -> Optional[dict]:
    """Return the metadata (``module.json``) of ``can_policy/models/<name>``, or None."""
    return json.loads((ROOT / MODELS / f'{name}.json').read_text()) if shipped(name) else None


def machine() -> dict[str, str]:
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


def slug_of(robot: str, kinds: Sequence[str]) -> str:
    """Return ``ROBOT_KIND...``, the stem of a task's JSON files under EVAL_DIR."""
    return robot + ''.join(f'_{k}' for k in kinds)


def cascade_shipped(robot: str, kinds: Sequence[str], base_only: bool = False,
                    variant: str = '') -> bool:
    """Return whether every module of the cascade (the base, one module per kind) is shipped."""
    attributes = [] if base_only else [module_name(robot, k, variant) for k in kinds]
    return all(shipped(name) for name in [f'{robot}_base'] + attributes)


def instances_of(kinds: Sequence[str]) -> list[str]:
    """Return the instance names of an attribute list, in task order."""
    counts: dict[str, int] = {}
    names = []
    for kind in kinds:
        names.append(f'{kind}_{counts.get(kind, 0)}')
        counts[kind] = counts.get(kind, 0) + 1
    return names


def module_name(robot: str, kind: str, variant: str = '') -> str:
    """Return the shipped module of ``kind``: ROBOT_KIND, or ROBOT_KIND_VARIANT."""
    return f'{robot}_{kind}' + (f'_{variant}' if variant else '')


def module_args(robot: str, kinds: Sequence[str], base_only: bool,
                variant: str = '') -> list[str]:
    """Return the ``--modules`` entries: the base, then one attribute module per instance."""
    args = [f'reach={MODELS}/{robot}_base']
    if not base_only:
        args += [f'{inst}={MODELS}/{module_name(robot, kind, variant)}'
                 for inst, kind in zip(instances_of(kinds), kinds)]
    return args


PLAN: Optional[list[list[str]]] = None
"""While the evaluations are being planned for Ray (``--ray``): the argument lists of the
evaluations the document needs; they are collected, not run, and the other rollouts skipped."""


def evaluate_cached(argv: list[str], out: Path, skip: bool) -> Optional[dict]:
    """
    Run can_evaluate with ``argv`` (which writes ``out``) unless ``skip`` and out exists.

    While planning (:data:`PLAN` is a list), append ``argv`` to it instead and return None.
    """
    if not (skip and out.is_file()):
        if PLAN is not None:
            PLAN.append(argv)
            return None
        can_evaluate.run_quietly(argv)
    with open(out) as stream:
        return json.load(stream)


def run_eval(robot: str, kinds: Sequence[str], base_only: bool, episodes: int,
             skip: bool, variant: str = '') -> tuple[Optional[dict], str]:
    """Evaluate one cascade with can_evaluate; return (result dict or None, command)."""
    slug = slug_of(robot, kinds) + ('__base' if base_only else '__can')
    slug += f'_{variant}' if variant else ''
    out = EVAL_DIR / f'{slug}.json'
    argv = ['--task', task_of(robot, kinds), '--modules',
            *module_args(robot, kinds, base_only, variant),
            '--episodes', str(episodes), '--random-level', '1.0', '--seed', str(EVAL_SEED),
            '--json', str(out)]
    command = 'python -m can_policy.cli.evaluate ' + ' '.join(argv)
    if not cascade_shipped(robot, kinds, base_only, variant):
        return None, command
    return evaluate_cached(argv, out, skip), command


PROBE_SAMPLES = 1024
"""Copies of each episode the feasibility probe (tools/feasibility_probe.py) searches over
(``--probe-samples``)."""
PROBE_EPISODES = 100
"""Episodes of each task the probe runs (``--probe-episodes``)."""


def probe_argv(robot: str, kinds: Sequence[str], out: Path) -> list[str]:
    """Arguments of tools/feasibility_probe.py around the shipped cascade of one task."""
    return ['--task', task_of(robot, kinds), '--modules', *module_args(robot, kinds, False),
            '--episodes', str(PROBE_EPISODES), '--samples', str(PROBE_SAMPLES),
            '--seed', str(EVAL_SEED), '--json', str(out)]


def run_probe(robot: str, kinds: Sequence[str], skip: bool) -> tuple[Optional[dict], str]:
    """Run the feasibility probe of one task (cached like the evaluations); (JSON, command)."""
    out = EVAL_DIR / f'probe__{slug_of(robot, kinds)}.json'
    argv = probe_argv(robot, kinds, out)
    command = 'python tools/feasibility_probe.py ' + ' '.join(argv)
    if not cascade_shipped(robot, kinds):
        return None, command
    if not (skip and out.is_file()):
        if PLAN is not None:  # planning the Ray evaluations: the probes run afterwards
            return None, command
        import feasibility_probe
        out.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            code = feasibility_probe.main(argv)
        if code != 0:
            raise RuntimeError(f'{command} exited with {code}')
    with open(out) as stream:
        return json.load(stream), command


OLD_COMMIT = 'ed452a4'
"""The last commit of 0.2: ungated modules trained on the paper's reward, on the old tasks."""
OLD_MODELS = Path('runs/models_0.2')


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


def run_eval_old(robot: str, kinds: Sequence[str], episodes: int,
                 skip: bool) -> Optional[dict]:
    """Evaluate the 0.2 modules (one per instance) on a task, as :func:`run_eval`."""
    stems = [old_module(robot, kind) for kind in kinds]
    if None in stems or not shipped(f'{robot}_base'):
        return None
    out = EVAL_DIR / f'{slug_of(robot, kinds)}__can0.2.json'
    argv = ['--task', task_of(robot, kinds), '--modules', f'reach={MODELS}/{robot}_base',
            *(f'{inst}={stem}' for inst, stem in zip(instances_of(kinds), stems)),
            '--episodes', str(episodes), '--random-level', '1.0', '--seed', str(EVAL_SEED),
            '--json', str(out)]
    return evaluate_cached(argv, out, skip)


def trial_argv(run: Path, data: dict, kind: str, episodes: int, out: Path) -> list[str]:
    """
    Return can_evaluate's arguments for the trial in ``run`` (``data``: its module.json).

    A trial trained behind more than the base (tools/trials.sh pmd_behind_obstacle) is judged
    behind the same modules, on its own task; module.json records its upstream as
    (instance, checkpoint) pairs (the trainer has since it first recorded it, 7166bb8).
    """
    training = data['training']
    upstream = ['='.join(pair) for pair in training.get('upstream') or ()]
    if len(upstream) < 2:
        upstream = [f'reach={MODELS}/{data["robot"]}_base']
    instance = training.get('instance') or f'{kind}_0'
    return ['--task', training['task'], '--modules', *upstream, f'{instance}={run}/module',
            '--episodes', str(episodes), '--random-level', '1.0',
            '--seed', str(TUNING_SEED), '--json', str(out)]


def run_eval_trial(run: Path, kind: str, episodes: int, skip: bool) -> Optional[dict]:
    """Evaluate an attempt in runs/trial/ on the tuning seed (how it was judged)."""
    meta = run / 'module.json'
    if not meta.is_file():
        return None
    out = EVAL_DIR / f'trial__{run.name}.json'
    argv = trial_argv(run, json.loads(meta.read_text()), kind, episodes, out)
    try:
        return evaluate_cached(argv, out, skip)
    except RuntimeError as error:  # a module the current code cannot load: listed as n/a
        print(f'make_results: {run.name}: {error}', file=sys.stderr)
        return None


def speed_limit_infeasible(episodes: int) -> tuple[int, int]:
    """
    Count point-mass episodes that cannot end at the target without exceeding L(t).

    The limit bounds every joint speed, so each axis travels at most the integral of L(t) over
    the episode; with the target zone's radius r an episode needs max(|dx|, |dy|) - r of travel
    on one axis. Same episodes as the evaluation (level 1.0, seed 0); returns (count, episodes).
    """
    if PLAN is not None:
        return 0, episodes
    env = can_sim.make_env('point_mass:reach+speed_limit', episodes)
    from can_policy.cli.evaluate import chunk_seed
    env.reset(seed=chunk_seed(EVAL_SEED, 0), random_level=1.0)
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


# --- training logs --------------------------------------------------------------------------

def steps_to_terminal(log: dict[str, np.ndarray], terminal: float = 1.0) -> Optional[int]:
    """Return the env steps of the first iteration at the terminal random level."""
    hit = np.nonzero(log['random_level'] >= terminal - 1e-9)[0]
    return int(log['env_steps'][hit[0]]) if hit.size else None


def plot_runs(runs: dict[str, dict[str, np.ndarray]], path: Path, title: str,
              group_colors: bool = False, log_steps: bool = False) -> None:
    """Plot random level and episode reward against env steps for several runs."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    colors: dict[str, str] = {}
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


def train_command(name: str) -> str:
    """Return the trainer command tools/train_modules.sh runs for ``name``."""
    out = subprocess.run(['bash', 'tools/train_modules.sh', '--print', name],
                         capture_output=True, text=True)
    return out.stdout.strip() or f'(tools/train_modules.sh has no spec for {name})'


# --- the document ---------------------------------------------------------------------------

def rejection_rates(draws: int = 4000) -> dict[str, float]:
    """Return the share of level-1 draws each single-attribute task redraws as infeasible."""
    if PLAN is not None:
        return {}
    rates = {}
    for robot in ROBOTS:
        for kind in ('obstacle', 'door', 'speed_limit'):
            env = can_sim.make_env(task_of(robot, [kind]), draws)
            env.reset(seed=EVAL_SEED, random_level=1.0)
            instance = f'{kind}_0'
            rates[task_of(robot, [kind])] = (env.infeasible_draws[instance]
                                             / env.feasibility_checks[instance])
    return rates


FORCE_SCALES = {'point_mass': (1.0, 1.6, 2.0), 'articulated': (1.0, 3.0, 4.0)}
"""Multiples of ForceConfig.force_max tried for the force attribute (2.0 / 3.0: the actuator
limits)."""


def force_sweep_note(episodes: int = 200) -> str:
    """Return the base-alone success at each force scale (the issue-12 item-4 measurement)."""
    if PLAN is not None:
        return ''
    import dataclasses
    parts = []
    for robot, scales in FORCE_SCALES.items():
        cascade = load_cascade([('reach', f'{MODELS}/{robot}_base')])
        cells = []
        for scale in scales:
            cfg0 = can_sim.default_config(robot)
            force = dataclasses.replace(
                cfg0.force, force_max=tuple(scale * f for f in cfg0.force.force_max))
            cfg = dataclasses.replace(cfg0, force=force)
            result = can_evaluate.evaluate(
                cascade, lambda task, k, cfg=cfg: can_sim.make_env(task, k, cfg),
                f'{robot}:reach+force', episodes, 1.0, EVAL_SEED)
            cells.append(f'x{scale:g} {pct(result.success_rate)}')
        parts.append(f'{robot} ' + ', '.join(cells))
    return '; '.join(parts)


TRIAL_IGNORED = ('task', 'upstream', 'module_name', 'run_name', 'out_dir', 'progress', 'plot',
                 'tensorboard', 'instance')


def method_exceptions() -> str:
    """Return the sentence naming shipped attribute modules without a gate or with shaping."""
    ungated, shaped = [], []
    for robot in ROBOTS:
        for kind in KINDS:
            name = module_name(robot, kind)
            data = shipped_meta(name)
            if data is None:
                continue
            if not data.get('gate'):
                ungated.append(name)
            kappa = data.get('config', {}).get('progress_shaping') or 0.0
            if kappa:
                shaped.append(f'{name} ({kappa:g})')
    text = ''
    if ungated:
        text += f' Without a gate (g_i = 1): {", ".join(ungated)}.'
    if shaped:
        text += (' With potential-based progress shaping toward the target (kappa; '
                 f'tools/train_modules.sh says why): {", ".join(shaped)}.')
    return text


def trial_settings(data: dict) -> str:
    """Return the trainer settings of a run that differ from TrainConfig's defaults."""
    import dataclasses
    from can_policy.rl.config import TrainConfig
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    cells = []
    for key, value in data.get('config', {}).items():
        if key in TRIAL_IGNORED or key not in defaults:
            continue
        default = defaults[key]
        if isinstance(default, tuple):
            default = list(default)
        if value != default:
            cells.append(f'{key}={value}')
    return ', '.join(cells) or '(defaults)'


def clean(result: Optional[dict]) -> Optional[float]:
    """Return the clean success rate of an evaluation (None when not run)."""
    return None if result is None else result.get('clean_success_rate')


def pct(value: Optional[float]) -> str:
    """Format a rate as a percentage, or 'n/a'."""
    return 'n/a' if value is None else f'{100.0 * value:.1f} %'


def met(ok: Optional[bool]) -> str:
    """Return 'yes' / '**no**' / 'n/a' for a target check."""
    return 'n/a' if ok is None else ('yes' if ok else '**no**')


def summary(single, zero_shot, sparse) -> list[str]:
    """Return the opening paragraph: what each module achieves and where it fails."""
    good, bad = [], []
    for (robot, kind), (can, base) in single.items():
        c, b = clean(can), clean(base)
        if c is None:
            continue
        text = f'{robot} {kind} {pct(c)} (base alone {pct(b)})'
        (good if c >= CLEAN_TARGET and c > b else bad).append(text)
    lines = ['**Summary.** Clean success (the target reached with no step violating the '
             f'attribute) on {EVAL_SEED_NOTE}: ' +
             (f'the target of {100 * CLEAN_TARGET:.0f} % and better than the base alone is met '
              'by ' + '; '.join(good) + '. ' if good else 'no module meets the target of '
              f'{100 * CLEAN_TARGET:.0f} %. ') +
             ('Not met: ' + '; '.join(bad) + '. ' if bad else '')]
    zs = []
    for (robot, kinds, target), (can, base) in zero_shot.items():
        c = clean(can)
        if c is not None:
            zs.append(f'{robot} {"+".join(kinds)} {pct(c)} (target {100 * target:.0f} %, base '
                      f'{pct(clean(base))})')
    if zs:
        lines[0] += 'Zero-shot cascades: ' + '; '.join(zs) + '. '
    over = [name for name, value in sparse.items() if value is not None and
            not value <= SPARSITY_TARGET]
    lines[0] += ('Every gated module is sparse (median applied change where its attribute is '
                 f'inactive <= {SPARSITY_TARGET}). ' if not over else
                 f'Not sparse (median change > {SPARSITY_TARGET} where inactive): '
                 + ', '.join(over) + '. ')
    force = [(robot, single.get((robot, 'force'))) for robot in ROBOTS]
    lines[0] += ('The force modules add nothing over the base alone, which already reaches '
                 'every force episode: ' + ', '.join(
                     f'{robot} {pct(clean(c))} vs {pct(clean(b))}' for robot, (c, b) in force
                     if c is not None) + ' (why, and the force sweep: section 1). '
                 if all(p is not None for _, p in force) else '')
    lines[0] += 'Details, attempts and the commands of every figure follow.'
    return lines + ['']


EVAL_SEED_NOTE = ''


def compare_with_shipped(shipped: Path, new: Path) -> str:
    """Return a unified diff of the tracked document against the new one, and a count."""
    import difflib
    old_lines = shipped.read_text().splitlines() if shipped.exists() else []
    new_lines = new.read_text().splitlines()
    diff = list(difflib.unified_diff(old_lines, new_lines, str(shipped.relative_to(ROOT)),
                                     str(new), lineterm='', n=0))
    if not diff:
        return f'{new} is the same as {shipped.relative_to(ROOT)}'
    changed = sum(1 for line in diff if line[:1] in '+-' and line[:3] not in ('+++', '---'))
    summary_line = f'{changed} lines differ from the shipped document; `--ship` replaces it'
    return '\n'.join(diff + [summary_line])


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Write results.md and figures/*.png (runs/results/, or docs/ with --ship); exit code."""
    global DOC, FIGURES, EVAL_DIR, EVAL_SEED, EVAL_SEED_NOTE, PROBE_EPISODES, PROBE_SAMPLES
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=EVAL_SEED,
                        help='evaluation seed (default: the held-out EVAL_SEED)')
    parser.add_argument('--skip-eval', action='store_true',
                        help='reuse runs/results/eval/*.json from an earlier run')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--out', default='',
                       help='write results.md, figures/ and eval/ under this directory '
                            'instead of runs/results/')
    where.add_argument('--ship', action='store_true',
                       help='replace the tracked docs/results.md and docs/figures/')
    parser.add_argument('--probe-episodes', type=int, default=PROBE_EPISODES,
                        help='episodes of each task the feasibility probe runs')
    parser.add_argument('--probe-samples', type=int, default=PROBE_SAMPLES,
                        help='copies of each episode the feasibility probe searches over')
    parser.add_argument('--ray', action='store_true',
                        help='run the evaluations as Ray tasks (local Ray: one per core)')
    parser.add_argument('--address', default='',
                        help='with --ray: the Ray cluster to run them on (HEAD:PORT)')
    args = parser.parse_args(argv)
    os.chdir(ROOT)
    if args.probe_episodes < 1 or args.probe_samples < 2:
        parser.error('--probe-episodes >= 1, --probe-samples >= 2')
    PROBE_EPISODES, PROBE_SAMPLES = args.probe_episodes, args.probe_samples
    EVAL_SEED = args.seed
    EVAL_SEED_NOTE = (f'{args.episodes} episodes per task at random level 1.0, deterministic '
                      f'policy, evaluation seed {EVAL_SEED} (no training run or tuning trial '
                      'used it)')
    if args.out:
        out = Path(args.out).resolve()
        DOC, FIGURES, EVAL_DIR = out / 'results.md', out / 'figures', out / 'eval'
        if args.ray or args.address:
            if not out.is_relative_to(ROOT):
                print(f'make_results: --ray needs --out inside the repository (e.g. runs/trial),'
                      f' not {args.out}', file=sys.stderr)
                return 2
            EVAL_DIR = out.relative_to(ROOT) / 'eval'  # the jobs' --json, relative to ROOT
    elif args.ship:
        DOC, FIGURES = SHIPPED_DOC, SHIPPED_FIGURES
    FIGURES.mkdir(parents=True, exist_ok=True)
    skip = args.skip_eval
    if args.ray or args.address:
        code = evaluations_on_ray(args)
        if code:
            return code
        skip = True  # every evaluation is now in EVAL_DIR
    lines = build_document(args, skip)
    DOC.write_text('\n'.join(lines).rstrip() + '\n')
    print(f'wrote {DOC} and {FIGURES}/', file=sys.stderr)
    if DOC.resolve() != (ROOT / SHIPPED_DOC).resolve():
        print(compare_with_shipped(ROOT / SHIPPED_DOC, DOC))
    return 0


def evaluations_on_ray(args: argparse.Namespace) -> int:
    """
    Run every evaluation the document needs as a Ray task (can_bringup.fanout); 0 on success.

    The document is built once in planning mode (:data:`PLAN`) to list the evaluations; each
    becomes the job ``python -m can_policy.cli.evaluate ARGS --json OUT``, the command the
    document prints, and its JSON comes back under EVAL_DIR, where the second pass reads it.
    """
    global PLAN
    PLAN = []
    try:
        build_document(args, args.skip_eval)
        planned = PLAN
    finally:
        PLAN = None
    unique = {' '.join(argv): argv for argv in planned}  # a cascade may appear twice
    if not unique:
        return 0
    try:
        jobs = fanout.read_commands('python -m can_policy.cli.evaluate ' + shlex.join(argv)
                                    for argv in unique.values())
    except fanout.FanoutError as exc:
        print(f'make_results: {exc}', file=sys.stderr)
        return 2
    print(f'make_results: {len(jobs)} evaluations as Ray tasks', file=sys.stderr)
    outcomes = fanout.run_jobs(jobs, ROOT, args.address or None, resume=args.skip_eval,
                               report=lambda line: print(line, file=sys.stderr, flush=True))
    failed = [o.job.name for o in outcomes if o.status == 'failed']
    if failed:
        print(f'make_results: {len(failed)} evaluations failed ({", ".join(failed)}); the '
              'document is not written', file=sys.stderr)
        return 1
    return 0


def build_document(args: argparse.Namespace, skip: bool) -> list[str]:
    """Evaluate (or read the evaluations), plot the figures; return the document's lines."""
    info = machine()
    n = args.episodes

    # Evaluations first: the summary paragraph opens the document.
    single: dict[tuple[str, str], tuple[Optional[dict], Optional[dict]]] = {}
    old: dict[tuple[str, str], Optional[dict]] = {}
    eval_commands = []
    for robot in ROBOTS:
        for kind in KINDS:
            can, can_cmd = run_eval(robot, [kind], False, n, skip)
            base, base_cmd = run_eval(robot, [kind], True, n, skip)
            single[(robot, kind)] = (can, base)
            old[(robot, kind)] = run_eval_old(robot, [kind], n, skip)
            eval_commands += [can_cmd, base_cmd]
    zero_shot = {}
    zs_old = {}
    zs_commands = []
    for robot in ROBOTS:
        for kinds, target in ZERO_SHOT:
            can, can_cmd = run_eval(robot, kinds, False, n, skip)
            base, base_cmd = run_eval(robot, kinds, True, n, skip)
            zero_shot[(robot, kinds, target)] = (can, base)
            zs_old[(robot, kinds)] = run_eval_old(robot, kinds, n, skip)
            zs_commands += [can_cmd, base_cmd]
    sparse = {}
    for (robot, kind), (can, _) in single.items():
        if can is not None and kind != 'force':
            sparse[f'{robot}_{kind}'] = can['inactive_change'].get(f'{kind}_0')

    lines = [
        '# Results: attribute modules, zero-shot cascades, sparsity, comparison',
        '',
        *summary(single, zero_shot, sparse),
        'Generated by `./can-env python tools/make_results.py --ship` (do not edit by hand). It '
        'trains nothing: the modules come from `./can-env tools/train_modules.sh --ship NAME` '
        '(the '
        'exact trainer command of each module is listed below) and the comparison runs from '
        '`./can-env python tools/fair_comparison.py run` (section 6).',
        '',
        f'Machine of this run: `nproc` = {info["nproc"]}, CPU {info["cpu"]}, Python '
        f'{info["python"]}, {info["date"]}. The modules were trained on machines of this kind '
        '(2 cores shared with other jobs, load 4 to 10, so wall times are upper bounds), not '
        'all with this CPU model: kernels that round differently make a rerun differ in its '
        'digits (README, "What is reproducible"), and evaluations move by a few steps of '
        'violation counts between CPU models.',
        '',
        f'All evaluations: {EVAL_SEED_NOTE}. **Clean success**: the episode reached the target '
        'and no step had a negative attribute term (obstacle contact, door contact, speed above '
        'the limit); **success**: reached at all. *Violations* are steps / episodes with a '
        'negative attribute term; the force attribute has no reward term.',
        '',
    ]

    # 1. Tasks.
    lines += ['## 1. The tasks (since 0.3)', '',
              '- **Only feasible episodes.** Each attribute has a documented necessary condition '
              '(`Attribute.feasible` in can_sim/can_sim/attributes.py) and the env redraws an '
              'episode, robot and attributes, where one fails; level 0 is never redrawn. '
              'Obstacle: a robot that stands still is not touched during the first '
              f'{can_sim.config.POINT_MASS_CONFIG.obstacle.start_window} s (gap >= '
              f'{can_sim.config.POINT_MASS_CONFIG.obstacle.start_margin} m), and at some time a '
              'point of the target zone is free of the obstacle. Door: some open slot can be '
              'used at a speed bound (2 m/s point mass, 3 m/s articulated end effector: the '
              'end effector reaches the doorway before the slot closes and the target before the '
              'episode ends), and the arm, whose base cannot pass the wall, is long enough to '
              'reach the target through the doorway. Speed limit: v_max(0) <= 0.9 L(0).',
              '- **The door is closed at first** and opens in time slots, as in the paper (first '
              'opening 20 % to 100 % of the closed half-period).',
              ]
    rejected = rejection_rates()
    shares = ', '.join(f'{task} {100 * r:.1f} %' for task, r in rejected.items())
    lines += ['- Share of level-1 draws redrawn as infeasible (`rejection_rates()`, 4000 '
              f'draws each): {shares}.']
    lines += probe_lines(skip)
    lines += ['- **The force disturbance keeps its 0.2 strength.** The issue asked for a force '
              'the base alone fails on in half the episodes while a policy can still reach. '
              'Both bases drive their actuators to the limits toward the target (most steps '
              'saturated), so they already do what a policy can against a constant force: '
              f'scaling the force range (base alone, {n} episodes, level 1.0): ' +
              force_sweep_note(n) + '. A force beyond the actuator limit makes the point mass '
              'unable to move against it (infeasible), so no strength meets both conditions; '
              'the force modules are trained and shipped for the cascade, and this is reported '
              'as found.', '']

    # 2. Training.
    lines += ['## 2. Attribute modules (each on its frozen shipped base)', '',
              'Method (since 0.3, `can_policy/can_policy/model/gate.py`, TrainConfig): a_i = '
              "clip(a_(i-1)) + w_i g_i(s_i) a^c_i with a fixed gate g_i of the module's own "
              'S_i (0 where the attribute cannot matter); training reward R_0 + R_i, a timeout '
              'penalty of -1 (the step is terminal), for door and speed limit a violation '
              'penalty of -0.3 per violating step; the curriculum (Algorithm 1) reads R_0 + R_i '
              'plus the violation penalty.' + method_exceptions(), '',
              '| module | curriculum | reached level 1.0 | env steps to level 1.0 | '
              'env steps total | wall time (s) | <= 20 min | last episode reward |',
              '|---|---|---|---|---|---|---|---|']
    commands = []
    for robot in ROBOTS:
        logs = {}
        for kind in ('base',) + KINDS:
            name = f'{robot}_{kind}'
            log = progress.read_columns(ROOT / MODELS / 'logs' / name / 'progress.csv')
            data = shipped_meta(name)
            if data is None or log is None:
                lines.append(f'| {name} | | not shipped | | | | | |')
                continue
            logs[name] = log
            meta, config = data['training'], data['config']
            curriculum = config['curriculum']
            if curriculum == 'random_level':
                curriculum += f' (threshold {config["reward_threshold"]})'
            reach = steps_to_terminal(log)
            wall = log['wall_time'][-1]
            lines.append(
                f'| {name} | {curriculum} | '
                f'{"yes" if meta["reached_terminal_level"] else "**no**"} | '
                f'{reach if reach is not None else "-"} | {meta["env_steps"]} | '
                f'{wall:.0f} | {"yes" if wall <= 1200 else "**no**"} | '
                f'{fmt(meta["final_episode_reward"])} |')
            commands.append(f'{name}: {train_command(name)}')
        if logs:
            plot_runs(logs, FIGURES / f'training_{robot}.png', f'{robot}: training curves')
    lines += ['', 'The bases are the 0.2 ones (their task, reach, did not change). Training '
              'curves: ![point mass](figures/training_point_mass.png) '
              '![articulated](figures/training_articulated.png)', '',
              'Trainer commands (`tools/train_modules.sh --print NAME` prints them):', '',
              '```', *commands, '```', '']

    # 3. Evaluation.
    lines += ['## 3. Each task: CAN against the base alone', '',
              f'Target: clean success >= {100 * CLEAN_TARGET:.0f} % and above the base alone. '
              f"The 0.2 columns are the modules shipped at {OLD_COMMIT} (ungated, the paper's "
              'reward), on the same episodes of the corrected tasks.', '',
              '| task | **CAN clean** | base clean | target met | CAN success | base success | '
              'CAN violations | base violations | 0.2 clean | 0.2 success |',
              '|---|---|---|---|---|---|---|---|---|---|']
    for (robot, kind), (can, base) in single.items():
        inst = f'{kind}_0'
        c, b = clean(can), clean(base)
        ok = None if c is None or b is None else (c >= CLEAN_TARGET and c > b)
        o = old[(robot, kind)]
        lines.append(
            f'| {task_of(robot, [kind])} | **{pct(c)}** | {pct(b)} | {met(ok)} | '
            f'{pct(can and can["success_rate"])} | {pct(base and base["success_rate"])} | '
            f'{violation_cell(can, inst)} | {violation_cell(base, inst)} | {pct(clean(o))} | '
            f'{pct(o and o["success_rate"])} |')
    blocked, total = speed_limit_infeasible(n)
    lines += ['', f'Speed limit, point mass: in {blocked} of these {total} episodes the target '
              'is farther than L(t) lets the robot travel in the episode (max(|dx|, |dy|) - r > '
              'the integral of L(t); `speed_limit_infeasible()`).', '',
              'Commands (the 0.2 columns: the same with `runs/models_0.2/ROBOT_KIND`, extracted '
              'from git by `old_module()`):', '', '```', *eval_commands, '```', '']

    # 4. Zero-shot.
    lines += ['## 4. Zero-shot cascades (no module trained on these tasks)', '',
              'One shipped module per attribute instance (the same obstacle module serves '
              'obstacle_0, obstacle_1, ...), cascaded in task order on the shipped base.', '',
              '| task | **CAN clean** | target | met | base clean | CAN success | CAN violations '
              'per instance | 0.2 clean |', '|---|---|---|---|---|---|---|---|']
    for (robot, kinds, target), (can, base) in zero_shot.items():
        names = instances_of(kinds)
        c = clean(can)
        can_v = ', '.join(f'{i}: {violation_cell(can, i)}' for i in names
                          if not i.startswith('force'))
        lines.append(f'| {task_of(robot, kinds)} | **{pct(c)}** | {100 * target:.0f} % | '
                     f'{met(None if c is None else c >= target)} | {pct(clean(base))} | '
                     f'{pct(can and can["success_rate"])} | {can_v} | '
                     f'{pct(clean(zs_old[(robot, kinds)]))} |')
    lines += ['', 'Commands:', '', '```', *zs_commands, '```', '']

    # 5. Sparsity.
    lines += ['## 5. Compensation sparsity', '',
              'The applied change ||a_i - clip(a_(i-1))|| / ||action_high - action_low|| of each '
              'module on its own task (the evaluations of section 3), median over the steps '
              'where its attribute is inactive (obstacle clearance > 0.3 m, door open and not '
              'closing within 1 s, speed more than 20 % under the limit: '
              '`can_policy.model.gate.INACTIVE`) and over the steps where it is active; target '
              f'<= {SPARSITY_TARGET} where inactive. Force has no inactive state.', '',
              '| module | inactive steps | median change, inactive | met | median change, '
              'active | 0.2 module, inactive |', '|---|---|---|---|---|---|']
    for (robot, kind), (can, _) in single.items():
        if kind == 'force' or can is None:
            continue
        inst = f'{kind}_0'
        value = can['inactive_change'].get(inst)
        o = old[(robot, kind)]
        lines.append(f'| {robot}_{kind} | {can["inactive_steps"].get(inst, 0)} | '
                     f'{fmt(value, 3)} | '
                     f'{met(None if value is None else value <= SPARSITY_TARGET)} | '
                     f'{fmt(can["active_change"].get(inst), 3)} | '
                     f'{fmt(o and o["inactive_change"].get(inst), 3)} |')
    lines.append('')

    # Attempts: this machine's runs/trial/, and the rows of earlier ones kept (runs/ is not
    # tracked, so a fresh clone has none of them).
    previous = (ROOT / SHIPPED_DOC).read_text() if (ROOT / SHIPPED_DOC).is_file() else ''
    trials = sorted(TRIAL_DIR.glob('*/module.json')) if TRIAL_DIR.is_dir() else []
    rows = {}
    for meta in trials:
        run = meta.parent
        data = json.loads(meta.read_text())
        kind = data['kind']
        result = run_eval_trial(run, kind, n, skip)
        rows[run.name] = (
            f'| {run.name} | {data["training"]["task"]} | {trial_settings(data)} | '
            f'{"yes" if data["training"]["reached_terminal_level"] else "no"} | '
            f'{data["training"]["env_steps"]} | {pct(clean(result))} | '
            f'{pct(result and result["success_rate"])} | '
            f'{fmt(result and result["inactive_change"].get(f"{kind}_0"), 3)} |')
    kept = {name: row for name, row in trial_rows(previous).items() if name not in rows}
    if rows or kept:
        lines += [TRIAL_HEADING, '',
                  f'Every run in runs/trial/ (not tracked), judged on the tuning seed '
                  f'{TUNING_SEED} ({n} episodes, level 1.0): how each setting was chosen. The '
                  "settings are the trainer flags in each run's module.json."
                  + (f' {len(kept)} of the rows are kept from the previous docs/results.md '
                     '(their runs were not on the machine that regenerated it).' if kept
                     else ''), '',
                  "| run | task | settings beyond the paper's defaults | reached level 1.0 | "
                  'env steps | clean success | success | median change, inactive |',
                  '|---|---|---|---|---|---|---|---|']
        lines += [row for _, row in sorted({**kept, **rows}.items())]
        lines.append('')

    # 6. Comparison (issue 19): tools/fair_report.py builds it from runs/comparison/.
    import fair_report
    section, kept_section = fair_report.section_or_kept(
        previous, episodes=n, evaluate=lambda argv, out: evaluate_cached(argv, out, skip),
        eval_dir=EVAL_DIR, figures=FIGURES)
    if kept_section:
        print('make_results: runs/comparison/ holds no run here; section 6 is kept from '
              f'{SHIPPED_DOC}', file=sys.stderr)
    return lines + section


def probe_lines(skip: bool) -> list[str]:
    """Return the feasibility probe's lower bounds: one bullet, its table and commands."""
    rows, commands = [], []
    # Each task with a reward term of its own (force has none: every reached episode is clean),
    # then the point mass's zero-shot cascades.
    tasks = [(robot, (kind,)) for robot in ROBOTS for kind in KINDS if kind != 'force']
    tasks += [('point_mass', kinds) for kinds, _ in ZERO_SHOT]
    for robot, kinds in tasks:
        data, command = run_probe(robot, kinds, skip)
        commands.append(command)
        if data is None:
            continue
        share = data['share']
        rows.append(f'| {task_of(robot, kinds)} | **{pct(share["any_clean"])}** | '
                    f'{pct(share["cascade_clean"])} | {pct(share["cascade_success"])} |')
    if not rows:
        return []
    return ['- **How many episodes can be done cleanly at all** (a lower bound, '
            f'`tools/feasibility_probe.py`): each of {PROBE_EPISODES} level-1 episodes (seed '
            f'{EVAL_SEED}) is run as {PROBE_SAMPLES} copies, copy 0 the shipped cascade '
            '(the base and one module per attribute instance) alone, the others perturbed at '
            'random around it (additive offsets, or a detour toward a random action for a '
            'random first stretch). An '
            'episode where some copy reaches the target with no violation is solvable, so the '
            'share found is a lower bound on the solvable share; a target above it may be '
            'out of reach, a module far below it is a learning failure, not the task. The '
            "point mass's zero-shot cascades (section 4) are probed too; the arm's are not "
            '(an arm probe takes ~7 min of the two cores).', '',
            '  | task | a clean solution found | the cascade alone: clean | reached |',
            '  |---|---|---|---|', *('  ' + row for row in rows), '',
            '  ```', *('  ' + c for c in commands), '  ```', '']


def trial_rows(document: str) -> dict[str, str]:
    """{run name: table row} of the attempts table of ``document`` ({} where it has none)."""
    lines = document.split('\n')
    if TRIAL_HEADING not in lines:
        return {}
    rows = {}
    for line in lines[lines.index(TRIAL_HEADING) + 1:]:
        if line.startswith('#'):
            break
        cells = line.split(' | ')
        if line.startswith('| ') and len(cells) == 8 and not line.startswith('| run |'):
            rows[cells[0][2:]] = line
    return rows


if __name__ == '__main__':
    sys.exit(main())

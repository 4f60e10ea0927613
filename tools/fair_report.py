"""
Section 6 of docs/results.md (issue 19): the fair Fig. 8 comparison, from runs/comparison/.

Nothing is trained here. :func:`section_lines` reads the tuning trials and the final runs
that ``tools/fair_comparison.py run tune|final`` wrote, evaluates each final policy at random
level 1.0 on the held-out seed, plots the learning curves, and returns the section's lines;
``tools/fair_comparison.py report [--ship]`` splices them into results.md (``--ship``: the
tracked docs/results.md) and ``tools/make_results.py`` builds its section 6 with them.

Times to a level are censored where a run stopped at its budget below that level; each arm's
median is the Kaplan-Meier one (tools/survival.py) and the ratio's interval a percentile
bootstrap over seeds.
"""

import contextlib
import json
from pathlib import Path
import shlex
import sys
from typing import Callable, Optional, Sequence

import fair_comparison as fc
import numpy as np
from survival import bootstrap_ratio, kaplan_meier, km_median

ROOT = Path(__file__).resolve().parents[1]
BASE_LOGS = {'point_mass': Path('can_policy/models/logs/point_mass_base/progress.csv'),
             'articulated': Path('can_policy/models/logs/articulated_base/progress.csv')}
"""The training log of each shipped base: its whole run is what CAN's add-on builds on."""
SECTION = '## 6. Comparison (paper Fig. 8)'
"""Heading of the section (its first words: the splice looks for them)."""
REPORT_COMMAND = './can-env python tools/fair_comparison.py report --ship'
"""The one command that regenerates the section and its figures."""
Evaluate = Callable[[list[str], Path], Optional[dict]]


def base_steps(task_key: str) -> int:
    """Env steps of the whole run that trained the task's shipped base module."""
    log = fc.read_log(ROOT / BASE_LOGS[task_key].parent)
    return int(log['env_steps'][-1]) if log is not None else 0


def cached_evaluate(argv: list[str], out: Path) -> Optional[dict]:
    """Run can_evaluate with ``argv`` (it writes ``out``) unless ``out`` exists; its JSON."""
    if not out.is_file():
        from can_policy.cli import evaluate as can_evaluate
        can_evaluate.run_quietly(argv)
    return json.loads(out.read_text()) if out.is_file() else None


def eval_argv(task_key: str, arm: str, run: Path, episodes: int, out: Path) -> list[str]:
    """Arguments of can_evaluate for a final policy at level 1.0 on the held-out seed."""
    task = fc.TASKS[task_key]
    if arm == 'can':
        modules = [task.upstream, f'obstacle_0={run}/module']
    else:
        modules = [f'task={run}/module']
    return ['--task', task.task, '--modules', *modules, '--episodes', str(episodes),
            '--random-level', '1.0', '--seed', str(fc.HELD_OUT_SEED), '--json', str(out)]


def times(logs: list[dict], level_of: Callable[[], float], shift: float = 0.0
          ) -> tuple[list[float], list[bool]]:
    """Each run's env steps to the level (plus ``shift``) and whether it got there."""
    pairs = [fc.time_to(log, level_of()) for log in logs]
    return [t + shift for t, _ in pairs], [reached for _, reached in pairs]


def fmt_steps(value: Optional[float]) -> str:
    """Env steps in millions, e.g. 0.62M."""
    return 'n/a' if value is None else f'{value / 1e6:.2f}M'


def median_cell(t: list[float], reached: list[bool]) -> str:
    """Return the Kaplan-Meier median, or '> max' when it does not exist (S > 0.5 throughout)."""
    median = km_median(t, reached)
    return fmt_steps(median) if median is not None else f'> {fmt_steps(max(t))}'


def ratio_text(slow: tuple[list[float], list[bool]], fast: tuple[list[float], list[bool]],
               seed: int = 0) -> str:
    """Return '12.3x (95 % bootstrap 8.1x to 20.0x)', or '> 9.7x ...' where slow is censored."""
    point, (low, high) = bootstrap_ratio(slow, fast, draws=2000, seed=seed)
    fast_median = km_median(*fast)
    if fast_median is None:
        return 'n/a (CAN has no median)'
    if point is None:
        head = (f'> {max(slow[0]) / fast_median:.1f}x (no median: more than half the runs '
                'censored)')
    else:
        head = f'{point:.1f}x'
    if np.isinf(low):
        return f'{head} (95 % bootstrap over seeds: unbounded)'
    upper = 'unbounded' if np.isinf(high) else f'{high:.1f}x'
    return f'{head} (95 % bootstrap over seeds: {low:.1f}x to {upper})'


def band(logs: list[dict], key: str, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Median, 25th and 75th percentile over runs of a column on an env-step grid."""
    rows = []
    for log in logs:
        steps, values = log['env_steps'], log[key]
        if key == 'episode_reward':
            # Trailing mean over 10 iterations (NaN: an iteration without a finished episode).
            values = np.array([np.nanmean(values[max(0, k - 9):k + 1])
                               if np.isfinite(values[max(0, k - 9):k + 1]).any() else np.nan
                               for k in range(len(values))])
        index = np.searchsorted(steps, grid, side='right') - 1
        row = np.where(index >= 0, values[np.clip(index, 0, None)], np.nan)
        # A run that stopped (at its budget or after the terminal level) keeps its last value.
        rows.append(row)
    stack = np.array(rows)
    with np.errstate(all='ignore'), _quiet():
        return (np.nanmedian(stack, axis=0), np.nanpercentile(stack, 25, axis=0),
                np.nanpercentile(stack, 75, axis=0))


@contextlib.contextmanager
def _quiet():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        yield


def plot(task_key: str, finals: dict[str, list[dict]], path: Path) -> None:
    """Plot learning curves per arm (median, interquartile band; log steps) and KM curves."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, (level_ax, reward_ax, km_ax) = plt.subplots(3, 1, sharex=True, figsize=(8, 9))
    top = max(float(log['env_steps'][-1]) for logs in finals.values() for log in logs)
    grid = np.geomspace(2048, top, 300)
    shift = base_steps(task_key)
    for k, (arm, logs) in enumerate(finals.items()):
        if not logs:
            continue
        color = f'C{k}'
        label = f'{arm} ({len(logs)} seeds)'
        for ax, key in ((level_ax, 'random_level'), (reward_ax, 'episode_reward')):
            median, low, high = band(logs, key, grid)
            ax.plot(grid, median, color=color, label=label, lw=1.5)
            ax.fill_between(grid, low, high, color=color, alpha=0.2, lw=0)
            if arm == 'can' and key == 'random_level':
                ax.plot(grid + shift, median, color=color, ls='--', lw=1,
                        label=f'can, counting the base ({fmt_steps(shift)} steps)')
        t, reached = times(logs, lambda: fc.terminal_level(arm))
        curve = kaplan_meier(t, reached)
        xs = np.concatenate([[grid[0]], curve.times, [max(t)]])
        ys = np.concatenate([[0.0], 1.0 - curve.survival,
                             [1.0 - curve.survival[-1] if len(curve.survival) else 0.0]])
        km_ax.step(xs, ys, where='post', color=color, label=f'{arm}: {sum(reached)} of '
                   f'{len(reached)} reached')
        if arm == 'can':
            km_ax.step(xs + shift, ys, where='post', color=color, ls='--', lw=1,
                       label='can, counting the base')
    level_ax.set_ylabel('random level\n(median, 25-75 %)')
    level_ax.set_ylim(0.0, 1.05)
    level_ax.legend(fontsize=7, loc='upper left')
    level_ax.set_title(f'{fc.TASKS[task_key].task}: CAN vs PPO from scratch (issue 19)')
    reward_ax.set_ylabel('episode reward\n(10-iteration mean)')
    km_ax.set_ylabel('share at the terminal\nlevel (Kaplan-Meier)')
    km_ax.set_ylim(-0.02, 1.02)
    km_ax.legend(fontsize=7, loc='upper left')
    km_ax.set_xscale('log')
    km_ax.set_xlabel('env steps (log scale; the add-on module only, unless marked)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def design_lines() -> list[str]:
    """Return what the arms are and how they were tuned, from fair_comparison's constants."""
    grid = ' x '.join(f'{key} {{{", ".join(f"{v:g}" for v in values)}}}'
                      for key, values in fc.GRID.items())
    fixed = ', '.join(f'{key} {value:g}' for key, value in fc.FIXED.items())
    budgets = '; '.join(f'{key}: {fmt_steps(t.tune_steps)} per trial, {fmt_steps(t.final_steps)}'
                        ' per final run' for key, t in fc.TASKS.items())
    return [
        'Three arms on the obstacle task of each robot: **can**, an obstacle module on the '
        'frozen shipped base (Algorithm 1 on R_0 + R_1); **scratch**, one policy trained from '
        "scratch on the whole task (`can_train --scratch`: input every instance's S_i, reward "
        'every term) with Algorithm 1; **reverse**, the same policy with the reverse '
        'curriculum (`--curriculum reverse`: its level is the frontier of good starts, terminal '
        "once it reaches the last of 20 bins, 0.95; a weaker criterion than Algorithm 1's, so "
        'the final policies are also compared at level 1.0).',
        '',
        f'**Same tuning for every arm.** Grid {grid}: {len(fc.cells())} cells, one trial each '
        f'on training seed {fc.TUNING_SEED}, with the same budget per task; the trials stop at '
        'the terminal level. Fixed for every arm and cell: '
        f'{fixed} (the training reward of the shipped obstacle module) and the other PPO '
        'defaults. The best cell of an arm is the one that reached its terminal level in the '
        'fewest env steps (trials that did not: by highest level, then mean level). Each arm '
        f'then trains seeds {", ".join(map(str, fc.SEEDS))} at its best cell and keeps '
        f'training {fc.STOP_AFTER_TERMINAL} iterations once at the terminal level. Budgets, '
        f'every arm alike: {budgets}.',
        '',
        '**Time to a level** is the env steps of the first iteration at that level; a run that '
        "stopped at its budget below it is censored there, and each arm's median is the "
        'Kaplan-Meier estimate (`tools/survival.py`; "> x": more than half the runs are '
        'censored, the median lies beyond the largest observed time). Ratios are of those '
        'medians, with a 95 % percentile-bootstrap interval over seeds (2000 draws; "open": '
        'the upper end is censored). CAN counts its add-on module only, and, beside it, also '
        "the whole run that trained the shipped base. **Quality**: each final policy's clean "
        f'success (reached, no obstacle contact) on {fc.EPISODES} episodes at random level '
        f'1.0, deterministic, on held-out seed {fc.HELD_OUT_SEED} (no training run, no trial, '
        'not the 20261215 of the other sections).',
        '',
    ]


def tuning_lines(task_key: str) -> list[str]:
    """Return the tuning table of one task: every arm x cell, the chosen one marked."""
    rows = fc.tune_runs(task_key)
    logs = {run: fc.read_log(run) for _, _, run, _ in rows}
    if not any(log is not None for log in logs.values()):
        return []
    lines = [f'Tuning trials ({fmt_steps(fc.TASKS[task_key].tune_steps)} env steps each, seed '
             f'{fc.TUNING_SEED}):', '',
             '| arm | action_scale | log_std_init | env steps to terminal level | highest '
             'level | mean level | chosen |', '|---|---|---|---|---|---|---|']
    try:
        chosen = fc.chosen_cells(task_key)
    except SystemExit:
        chosen = {}
    for arm, cell, run, _ in sorted(rows, key=lambda r: fc.ARMS.index(r[0])):
        log = logs[run]
        if log is None:
            lines.append(f'| {arm} | {cell["action_scale"]:g} | {cell["log_std_init"]:g} | '
                         'not run | | | |')
            continue
        steps, reached = fc.time_to(log, fc.terminal_level(arm))
        lines.append(
            f'| {arm} | {cell["action_scale"]:g} | {cell["log_std_init"]:g} | '
            f'{fmt_steps(steps) if reached else "not reached"}'
            f'{"" if fc.is_done(run) else " (running)"} | '
            f'{np.max(log["random_level"]):.2f} | {np.mean(log["random_level"]):.2f} | '
            f'{"**yes**" if chosen.get(arm) == cell else ""} |')
    return lines + ['']


def final_lines(task_key: str, episodes: int, evaluate: Evaluate, eval_dir: Path,
                figures: Path, figure_ref: str) -> tuple[list[str], list[str]]:
    """Return the final runs' table, ratios and figure of one task, and its eval commands."""
    try:
        runs = fc.final_runs(task_key)
    except SystemExit:
        return [], []
    finals: dict[str, list[dict]] = {arm: [] for arm in fc.ARMS}
    quality: dict[str, list[tuple[float, float]]] = {arm: [] for arm in fc.ARMS}
    commands, running = [], []
    cells = {}
    for arm, cell, run, _ in runs:
        cells[arm] = cell
        log = fc.read_log(run)
        if log is None:
            continue
        finals[arm].append(log)
        if not fc.is_done(run):
            running.append(run.name)
        out = eval_dir / f'{task_key}__{run.name}__{int(log["env_steps"][-1])}.json'
        argv = eval_argv(task_key, arm, run, episodes, out)
        commands.append('python -m can_policy.cli.evaluate ' + shlex.join(argv))
        if (run / 'module.json').is_file():
            result = evaluate(argv, out)
            if result is not None:
                quality[arm].append((result['clean_success_rate'], result['success_rate']))
    if not finals['can']:
        return [], commands
    plot(task_key, finals, figures / f'fig8_{task_key}.png')
    lower = fc.TASKS[task_key].lower_level
    shift = base_steps(task_key)
    lines = [
        f'| arm | best cell (action_scale, log_std_init) | seeds at the terminal level | '
        f'median env steps to it (KM) | with the base ({fmt_steps(shift)}) | median to level '
        f'{lower:g} (KM) | clean success at 1.0: median (min to max) | success: median |',
        '|---|---|---|---|---|---|---|---|']
    arm_times = {}
    for arm, logs in finals.items():
        if not logs:
            continue
        t, reached = times(logs, lambda: fc.terminal_level(arm))
        t_low, r_low = times(logs, lambda: lower)
        arm_times[arm] = ((t, reached), (t_low, r_low))
        with_base = median_cell([v + shift for v in t], reached) if arm == 'can' else '-'
        q = quality[arm]
        clean = (f'{100 * np.median([c for c, _ in q]):.1f} % ({100 * min(c for c, _ in q):.1f}'
                 f' to {100 * max(c for c, _ in q):.1f} %)' if q else 'n/a')
        success = f'{100 * np.median([s for _, s in q]):.1f} %' if q else 'n/a'
        lines.append(f'| {arm} | {cells[arm]["action_scale"]:g}, {cells[arm]["log_std_init"]:g}'
                     f' | {sum(reached)} of {len(reached)} | {median_cell(t, reached)} | '
                     f'{with_base} | {median_cell(t_low, r_low)} '
                     f'({sum(r_low)} of {len(r_low)} there) | {clean} | {success} |')
    lines.append('')
    per_seed = []
    for arm, ((t, reached), _) in arm_times.items():
        per_seed.append(f'{arm} ' + ', '.join(fmt_steps(v) + ('' if r else '+')
                                              for v, r in zip(t, reached)))
    lines += ['Env steps to the terminal level per seed ("+": censored at that many): ' +
              '; '.join(per_seed) + '.', '']
    can_t, can_low = arm_times['can']
    can_base = ([v + shift for v in can_t[0]], can_t[1])
    for arm in ('scratch', 'reverse'):
        if arm not in arm_times:
            continue
        (t, reached), low = arm_times[arm]
        lines.append(
            f'- **{arm} / can**, env steps to the terminal level'
            f'{" (its own, weaker criterion)" if arm == "reverse" else ""}: '
            f'{ratio_text((t, reached), can_t)}; counting the base: '
            f'{ratio_text((t, reached), can_base)}; to level {lower:g}: '
            f'{ratio_text(low, can_low)}. Seeds at the terminal level: {arm} {sum(reached)} of '
            f'{len(reached)}, can {sum(can_t[1])} of {len(can_t[1])}.')
    if running:
        lines += ['', f'Still training when this was written (their times are censored where '
                  f'they stood): {", ".join(running)}.']
    lines += ['', f'![fig8 {task_key}]({figure_ref}/fig8_{task_key}.png)', '',
              f'Figure: `{REPORT_COMMAND}` (learning curves of the final runs: median and '
              "interquartile band over seeds; dashed: CAN shifted by the base's training; "
              'bottom: Kaplan-Meier share of runs at the terminal level).', '']
    return lines, commands


def task_heading(task_key: str) -> str:
    """Heading of a task's subsection of section 6."""
    return f'### {fc.TASKS[task_key].task}'


def subsection_of(section: Sequence[str], task_key: str) -> list[str]:
    """Return a task's subsection of ``section`` (heading to the next '### ' or the end) or []."""
    heading = task_heading(task_key)
    start = next((k for k, line in enumerate(section) if line == heading), None)
    if start is None:
        return []
    end = next((k for k in range(start + 1, len(section)) if section[k].startswith('### ')),
               len(section))
    out = list(section[start:end])
    while out and not out[-1]:
        out.pop()
    return out + ['']


def section_lines(episodes: int = fc.EPISODES, evaluate: Evaluate = cached_evaluate,
                  eval_dir: Path = Path('runs/comparison/eval'),
                  figures: Path = Path('runs/results/figures'),
                  figure_ref: str = 'figures', previous: Sequence[str] = ()) -> list[str]:
    """
    Return the lines of section 6 (the heading included).

    A task of which this machine holds no run keeps its subsection of ``previous`` (the
    section as it stood) unchanged: its runs were measured on another machine.
    """
    lines = [f'{SECTION}, measured fairly (issue 19)', '',
             f'Regenerate this section and its figures: `{REPORT_COMMAND}` (reads '
             'runs/comparison/, trains nothing; a task of which runs/comparison/ holds no run '
             'keeps its subsection as it stood). The runs: `./can-env python '
             'tools/fair_comparison.py run tune --task TASK`, then `... run final --task TASK`'
             ' (`print` instead of `run` lists the trainer commands; `--ray` runs them through '
             'can_bringup.fanout).', '']
    lines += design_lines()
    any_run = False
    for task_key in fc.TASKS:
        tuning = tuning_lines(task_key)
        if not tuning:
            kept = subsection_of(previous, task_key)
            any_run = any_run or bool(kept)
            lines += kept
            continue
        any_run = True
        lines += [task_heading(task_key), '']
        if fc.TASKS[task_key].note:
            lines += [fc.TASKS[task_key].note, '']
        lines += tuning
        final, commands = final_lines(task_key, episodes, evaluate, eval_dir, figures,
                                      figure_ref)
        lines += final or ['No final runs yet (the tuning trials must finish first).', '']
        if final:
            lines += ['Trainer commands of the final runs (`./can-env python '
                      f'tools/fair_comparison.py print final --task {task_key}`):', '', '```',
                      *(shlex.join(argv) for _, _, _, argv in fc.final_runs(task_key)),
                      '```', '']
        if commands:
            lines += ['Evaluation commands of its final policies:', '', '```', *commands,
                      '```', '']
    if not any_run:
        return lines + ['No comparison run yet.', '']
    return lines


def has_runs() -> bool:
    """Whether runs/comparison/ holds any tuning run of any task (this machine's runs)."""
    return any(tuning_lines(task_key) for task_key in fc.TASKS)


def _bounds(lines: list[str]) -> Optional[tuple[int, int]]:
    """(first, past-the-end) line of section 6 in ``lines``: to the next '## ' or the end."""
    start = next((k for k, line in enumerate(lines) if line.startswith(SECTION)), None)
    if start is None:
        return None
    end = next((k for k in range(start + 1, len(lines)) if lines[k].startswith('## ')),
               len(lines))
    return start, end


def section_of(document: str) -> list[str]:
    """Section 6 of ``document`` (its heading to the next '## ' heading), [] if it has none."""
    lines = document.rstrip('\n').split('\n')
    bounds = _bounds(lines)
    return lines[bounds[0]:bounds[1]] if bounds else []


def section_or_kept(previous: str, **kwargs) -> tuple[list[str], bool]:
    """
    Return section 6 and whether it was kept: built from runs/comparison/, or kept.

    Where this machine has none of the runs, the section of the ``previous`` document is
    returned unchanged (runs/ is not tracked: a fresh clone regenerating the other sections
    must not erase the measured comparison); where it has some tasks' runs, the others keep
    their subsections of it.
    """
    kept = section_of(previous)
    if not has_runs() and kept:
        return kept + [''], True
    return section_lines(previous=kept, **kwargs), False


def splice(document: str, section: list[str]) -> str:
    """Replace section 6 of ``document`` (to the next '## ' heading or the end) by ``section``."""
    lines = document.rstrip('\n').split('\n')
    bounds = _bounds(lines)
    if bounds is None:
        return '\n'.join(lines + [''] + section).rstrip() + '\n'
    return '\n'.join(lines[:bounds[0]] + section + lines[bounds[1]:]).rstrip() + '\n'


def main(ship: bool) -> int:
    """Write section 6 into runs/results/results.md, or with ``ship`` docs/results.md."""
    doc = Path('docs/results.md') if ship else Path('runs/results/results.md')
    figures = Path('docs/figures') if ship else Path('runs/results/figures')
    source = doc if doc.is_file() else Path('docs/results.md')
    section, kept = section_or_kept(source.read_text(), figures=figures)
    if kept:
        print(f'fair_report: runs/comparison/ holds no run here; section 6 of {source} kept '
              'as it is', file=sys.stderr)
        return 0
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(splice(source.read_text(), section))
    print(f'wrote section 6 of {doc} and {figures}/fig8_*.png')
    return 0

"""tools/fair_comparison.py and tools/fair_report.py (issue 19) on synthetic training logs."""

import importlib
import pathlib
import re
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tools'))  # the tools import each other by module name
fc = importlib.import_module('fair_comparison')
fair_report = importlib.import_module('fair_report')

STEP = 50_000


def write_log(run: pathlib.Path, reach_at, last: int, done: bool = True) -> None:
    """Write a progress.csv whose level grows linearly to 1.0 at ``reach_at`` (None: to 0.4)."""
    run.mkdir(parents=True)
    rows = ['iteration,env_steps,random_level,episode_reward,wall_time']
    for k, steps in enumerate(range(STEP, last + 1, STEP)):
        level = min(1.0, steps / reach_at) if reach_at else 0.4 * steps / last
        rows.append(f'{k},{steps},{level},0.5,{k}')
    (run / 'progress.csv').write_text('\n'.join(rows) + '\n')
    if done:
        (run / 'done').touch()


def test_every_arm_gets_the_same_grid_budget_and_fixed_settings():
    trials = fc.tune_runs('point_mass')
    assert len(trials) == 3 * len(fc.cells()) == 12
    for arm in fc.ARMS:
        mine = [argv for a, _, _, argv in trials if a == arm]
        assert len(mine) == len(fc.cells())
        for argv in mine:
            text = ' '.join(argv)
            assert f'--total-env-steps {fc.TASKS["point_mass"].tune_steps}' in text
            assert f'--seed {fc.TUNING_SEED}' in text
            assert '--reward-threshold 0.5 --learning-rate 0.0001' in text
            assert ('--upstream' in text) == (arm == 'can')
            assert ('--curriculum reverse' in text) == (arm == 'reverse')
    # The held-out evaluation seed is no training seed and not the other sections' seed.
    assert fc.HELD_OUT_SEED not in (fc.TUNING_SEED, *fc.SEEDS, 20261215)
    assert len(fc.SEEDS) >= 5


def test_best_cell_is_the_fastest_then_the_furthest():
    fast, slow, far, near = ({'c': k} for k in range(4))
    logs = {}
    for name, reach, last in (('fast', 300_000, 400_000), ('slow', 600_000, 700_000),
                              ('far', None, 1_000_000), ('near', None, 500_000)):
        rows = list(range(STEP, last + 1, STEP))
        level = [min(1.0, s / reach) if reach else 0.8 * s / last * (name == 'far') + 0.1
                 for s in rows]
        logs[name] = {'env_steps': fc.np.array(rows, float), 'random_level': fc.np.array(level)}
    assert fc.best_cell([(slow, logs['slow']), (fast, logs['fast']), (far, logs['far'])],
                        1.0) is fast
    assert fc.best_cell([(near, logs['near']), (far, logs['far']), (slow, None)], 1.0) is far


def test_final_runs_wait_for_the_tuning(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match='tuning trials not finished'):
        fc.final_runs('point_mass')


def test_report_gives_kaplan_meier_medians_and_ratios(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    budget = 6_000_000
    for arm, cell, run, _ in fc.tune_runs('point_mass'):
        best = cell == {'action_scale': 3.0, 'log_std_init': -1.1}
        write_log(tmp_path / run, 500_000 if best else None, 2_000_000)
    finals = {'can': [400_000, 500_000, 600_000, 700_000, 800_000],
              'scratch': [2_000_000, 3_000_000, 4_000_000, None, None],
              'reverse': [None] * 5}
    for arm, times in finals.items():
        for seed, reach in zip(fc.SEEDS, times):
            write_log(tmp_path / fc.final_dir('point_mass') / f'{arm}_seed{seed}', reach,
                      budget if reach is None else reach + 200_000)
    lines = fair_report.section_lines(evaluate=lambda argv, out: None,
                                      figures=tmp_path / 'figures')
    text = '\n'.join(lines)
    assert text.startswith('## 6. Comparison (paper Fig. 8)')
    assert re.search(r'^\| can \| 3, -1\.1 \| 5 of 5 \| 0\.60M \|', text, re.MULTILINE)
    # scratch: S = 0.8, 0.6, 0.4 after 2M, 3M, 4M (2 censored at 6M): median 4M, not 3M.
    assert re.search(r'^\| scratch \| 3, -1\.1 \| 3 of 5 \| 4\.00M \|', text, re.MULTILINE)
    assert re.search(r'^\| reverse \| 3, -1\.1 \| 0 of 5 \| > 6\.00M \|', text, re.MULTILINE)
    assert '**scratch / can**, env steps to the terminal level: 6.7x' in text
    assert ('**reverse / can**, env steps to the terminal level (its own, weaker criterion): '
            '> 10.0x (no median') in text
    assert '2.00M, 3.00M, 4.00M, 6.00M+, 6.00M+' in text
    assert (tmp_path / 'figures' / 'fig8_point_mass.png').stat().st_size > 0


def test_a_task_without_runs_here_keeps_its_subsection(tmp_path, monkeypatch):
    # Runs measured on another machine are not in runs/: rebuilding one task's subsection must
    # keep the other's as it stood, not drop it.
    monkeypatch.chdir(tmp_path)
    for arm, cell, run, _ in fc.tune_runs('articulated'):
        write_log(tmp_path / run, None, 1_000_000)
    old_point_mass = ['### point_mass:reach+obstacle', '', 'measured elsewhere: 28x', '',
                      'Evaluation commands of its final policies:', '', '```', 'cmd pm', '```']
    previous = ['## 6. Comparison (paper Fig. 8), measured fairly (issue 19)', '', 'old design',
                '', *old_point_mass, '', '### articulated:reach+obstacle', '', 'old articulated',
                '']
    lines = fair_report.section_lines(evaluate=lambda argv, out: None,
                                      figures=tmp_path / 'figures', previous=previous)
    start = lines.index('### point_mass:reach+obstacle')
    assert lines[start:start + len(old_point_mass)] == old_point_mass
    assert 'old articulated' not in lines and 'old design' not in lines
    assert lines.index('### articulated:reach+obstacle') > start
    assert any(line.startswith('| can | 1 | 0 | not reached | 0.40 |') for line in lines)
    # Neither task has a run here nor a subsection before: nothing to show.
    (tmp_path / 'empty').mkdir()
    monkeypatch.chdir(tmp_path / 'empty')
    empty = fair_report.section_lines(evaluate=lambda argv, out: None, previous=['## 6. x'])
    assert empty[-2] == 'No comparison run yet.'


def test_splice_replaces_only_section_6():
    doc = '# T\n\n## 5. Five\n\nfive\n\n## 6. Comparison (paper Fig. 8), old\n\nold\n\n## 7. X\n'
    new = fair_report.splice(doc, ['## 6. Comparison (paper Fig. 8), new', '', 'new', ''])
    assert new == ('# T\n\n## 5. Five\n\nfive\n\n## 6. Comparison (paper Fig. 8), new\n\nnew\n\n'
                   '## 7. X\n')


def test_the_commands_are_fanout_jobs_with_outputs_of_their_own():
    from can_bringup import fanout
    lines = [' '.join(argv) for key in fc.TASKS for _, _, _, argv in fc.tune_runs(key)]
    jobs = fanout.read_commands(lines)  # raises when two jobs would write one run
    assert len(jobs) == 24
    assert {job.outputs[0].split('/')[2] for job in jobs} == set(fc.TASKS)

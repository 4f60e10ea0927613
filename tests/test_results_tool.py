"""tools/make_results.py, the one command behind docs/results.md, on a few episodes."""

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_results_tool_writes_every_section_with_measured_numbers(tmp_path):
    out = tmp_path / 'results'
    proc = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_results.py'),
                           '--episodes', '3', '--probe-episodes', '2', '--probe-samples', '16',
                           '--out', str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    text = (out / 'results.md').read_text()
    assert text.startswith('# Results') and '**Summary.** Clean success' in text
    for heading in ('## 1. The tasks', '## 2. Attribute modules', '## 3. Each task',
                    '## 4. Zero-shot cascades', '## 5. Compensation sparsity',
                    '## 6. Comparison (paper Fig. 8)'):
        assert heading in text
    # Every shipped robot x attribute pair has an evaluated row: clean success of CAN and of
    # the base alone as percentages (not n/a), and a verdict against the target.
    for robot in ('point_mass', 'articulated'):
        for kind in ('obstacle', 'door', 'speed_limit', 'force'):
            row = re.search(rf'^\| {robot}:reach\+{kind} \| \*\*([0-9.]+) %\*\* \| '
                            r'([0-9.]+) % \| (yes|\*\*no\*\*) \|', text, re.MULTILINE)
            assert row, f'no evaluated row for {robot}:reach+{kind}'
            assert 0.0 <= float(row.group(1)) <= 100.0
        row = re.search(rf'^\| {robot}_obstacle \| [0-9]+ \| ([0-9.]+) \|', text, re.MULTILINE)
        assert row, f'no sparsity row for {robot}_obstacle'
    assert 'episodes per task at random level 1.0' in text
    # The feasibility probe's lower bound, for every task with a reward term of its own.
    for robot in ('point_mass', 'articulated'):
        for kind in ('obstacle', 'door', 'speed_limit'):
            assert re.search(rf'^  \| {robot}:reach\+{kind} \| \*\*[0-9.]+ %\*\* \| '
                             r'[0-9.]+ % \| [0-9.]+ % \|$', text, re.MULTILINE), (robot, kind)
    # ... and for the point mass's zero-shot cascades.
    for kinds in ('obstacle+obstacle', 'obstacle+obstacle+obstacle',
                  'obstacle+door+speed_limit+force'):
        assert re.search(rf'^  \| point_mass:reach\+{re.escape(kinds)} \| \*\*[0-9.]+ %\*\* \| ',
                         text, re.MULTILINE), kinds
    assert '--episodes 2 --samples 16' in text
    assert '3 episodes per task' in text
    assert (out / 'figures' / 'training_point_mass.png').stat().st_size > 0
    assert len(list((out / 'eval').glob('*.json'))) >= 16


def test_a_reproduction_is_compared_with_the_shipped_document_not_written_over_it(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location('make_results', ROOT / 'tools/make_results.py')
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.DOC == pathlib.Path('runs/results/results.md')  # the default: not docs/
    new = tmp_path / 'results.md'
    shipped = ROOT / 'docs' / 'results.md'
    lines = shipped.read_text().splitlines()
    new.write_text('\n'.join(lines[:2] + ['a changed line'] + lines[3:]) + '\n')
    text = tool.compare_with_shipped(shipped, new)
    assert text.startswith('--- docs/results.md\n+++ ')
    assert f'-{lines[2]}' in text and '+a changed line' in text
    assert text.endswith('2 lines differ from the shipped document; `--ship` replaces it')
    new.write_text(shipped.read_text())
    assert tool.compare_with_shipped(shipped, new).endswith('is the same as docs/results.md')


def _load(name):
    import importlib.util
    if str(ROOT / 'tools') not in sys.path:
        sys.path.insert(0, str(ROOT / 'tools'))
    spec = importlib.util.spec_from_file_location(name, ROOT / 'tools' / f'{name}.py')
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool


def test_sections_built_from_untracked_runs_are_kept_where_the_runs_are_absent(
        monkeypatch, tmp_path):
    # runs/ is not tracked: regenerating on a fresh clone must not erase the trial table or the
    # comparison measured elsewhere; it keeps them, and says so.
    tool = _load('make_results')
    report = _load('fair_report')
    document = '\n'.join([
        '# Results', '', '## 5. Compensation sparsity', '', tool.TRIAL_HEADING, '',
        'Every run in runs/trial/ ...', '',
        "| run | task | settings beyond the paper's defaults | reached level 1.0 | env steps | "
        'clean success | success | median change, inactive |',
        '|---|---|---|---|---|---|---|---|',
        '| trial_a | point_mass:reach+obstacle | action_scale=5.0 | yes | 10 | 90.5 % | 96.5 % '
        '| 0.009 |',
        '| trial_b | point_mass:reach+door | timeout_penalty=-3.0 | no | 20 | 57.0 % | 85.5 % '
        '| 0.060 |', '',
        '## 6. Comparison (paper Fig. 8), measured fairly (issue 19)', '', 'measured text', '',
        '## 7. Later', 'other'])
    rows = tool.trial_rows(document)
    assert list(rows) == ['trial_a', 'trial_b']
    assert rows['trial_b'].endswith('| 85.5 % | 0.060 |')
    assert tool.trial_rows('# no table\n') == {}
    monkeypatch.setattr(report, 'has_runs', lambda: False)
    lines, kept = report.section_or_kept(document)
    assert kept and lines[0].startswith(report.SECTION) and 'measured text' in lines
    assert 'other' not in lines
    # A document without section 6 gets the freshly built one (here: no run yet, whatever
    # this checkout's runs/ holds).
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    lines, kept = report.section_or_kept('# Results\n')
    assert not kept and lines[-2] == 'No comparison run yet.'


def test_a_trial_is_judged_behind_the_modules_it_trained_behind(tmp_path):
    tool = _load('make_results')
    run, out = tmp_path / 'pmd_x', tmp_path / 'x.json'

    def argv(upstream, instance=''):
        data = {'robot': 'point_mass', 'training': {
            'task': 'point_mass:reach+obstacle+door', 'upstream': upstream,
            'instance': instance}}
        args = tool.trial_argv(run, data, 'door', 200, out)
        return args[args.index('--modules') + 1:args.index('--episodes')]

    base = f'reach={tool.MODELS}/point_mass_base'
    # Behind the base alone (every trial before these): the shipped base, whatever was recorded.
    assert argv([['reach', 'runs/elsewhere']]) == [base, f'door_0={run}/module']
    # Behind the base and the obstacle module: both, as recorded.
    behind = [['reach', 'b'], ['obstacle_0', 'o']]
    assert argv(behind, 'door_0') == ['reach=b', 'obstacle_0=o', f'door_0={run}/module']

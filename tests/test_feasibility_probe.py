"""tools/feasibility_probe.py: a lower bound on the feasible share of a task's episodes."""

import json
import pathlib

from tool_run import run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'feasibility_probe.py'
BASE = 'reach=can_policy/models/point_mass_base'


def run(*args):
    return run_tool(TOOL, *args)


def test_the_search_finds_clean_solutions_the_base_alone_misses(tmp_path):
    out = tmp_path / 'probe.json'
    proc = run('--task', 'point_mass:reach+obstacle', '--modules', BASE, '--episodes', '12',
               '--samples', '128', '--json', str(out))
    assert proc.returncode == 0, proc.stderr
    assert 'a clean solution found in' in proc.stdout
    data = json.loads(out.read_text())
    episodes = data['episodes']
    assert len(episodes) == 12 and len({e['seed'] for e in episodes}) == 12
    for e in episodes:
        # Copy 0 is the cascade alone: where it is clean, a clean solution exists.
        assert e['any_clean'] >= e['cascade_clean']
        assert e['any_clean'] == (e['clean_copies'] > 0)
    # The base alone touches the obstacle in most point-mass episodes (docs/results.md), and
    # detours around it exist in nearly all of them: the search must beat the base.
    share = data['share']
    assert share['any_clean'] >= share['cascade_clean'] + 0.25, share
    assert share['cascade_success'] >= 0.9


def test_bad_arguments_get_one_line():
    proc = run('--task', 'point_mass:reach+obstacle', '--modules', 'reach=no/such/module')
    assert proc.returncode == 2
    assert proc.stderr.startswith('feasibility_probe: ') and proc.stderr.count('\n') == 1
    assert 'Traceback' not in proc.stderr
    proc = run('--task', 'point_mass:reach+nothing', '--modules', BASE)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr, proc.stderr
    proc = run('--task', 'point_mass:reach', '--modules', BASE, '--samples', '1')
    assert proc.returncode == 2 and '--samples >= 2' in proc.stderr

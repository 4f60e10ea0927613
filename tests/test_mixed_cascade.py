"""tools/mixed_cascade.py: which add-ons of the mixed zero-shot cascade interfere, and how."""

import pathlib
import sys

from tool_run import run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'mixed_cascade.py'
sys.path.insert(0, str(ROOT / 'tools'))

import mixed_cascade as mc  # noqa: E402, I100


def test_every_subset_once_in_task_order():
    combos = mc.subsets()
    assert len(combos) == 2 ** len(mc.ADDONS) - 1 == len(set(combos))
    for combo in combos:
        assert list(combo) == sorted(combo, key=mc.ADDONS.index)
    assert combos[-1] == mc.ADDONS


def test_the_episodes_and_rates_are_those_of_can_evaluate():
    import can_sim
    from can_policy.cli.evaluate import evaluate
    run = mc.rollout('point_mass', ('obstacle', 'door'), 60, seed=1)
    task, cascade = mc.cascade_of('point_mass', ('obstacle', 'door'))
    result = evaluate(cascade, can_sim.make_env, task, 60, seed=1)
    assert run['clean'].mean() == result.clean_success_rate
    assert run['reached'].mean() == result.success_rate
    assert run['obstacle_contact'].sum() == result.violation_episodes['obstacle_0']
    assert not (run['clean'] & run['obstacle_contact']).any()
    assert ((run['obstacle_near'] >= 0) & (run['obstacle_near'] <= 1)).all()
    assert run['obstacle_near'].max() > 0, 'the obstacle never came near: nothing measured'
    assert (run['off_doorway'] >= 0).all()
    assert (run['start_side'] & ~run['reached']).any(), 'no episode stuck behind the wall'


def test_without_a_door_or_an_obstacle_there_is_nothing_to_dissect():
    run = mc.rollout('point_mass', ('speed_limit',), 30, seed=2)
    assert not run['start_side'].any() and not run['off_doorway'].any()
    assert not run['obstacle_contact'].any() and not run['obstacle_near'].any()


def test_the_report_and_bad_arguments():
    done = run_tool(TOOL, '--episodes', '12', '--seed', '2')
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith('| ')]
    subset_rows = [row for row in rows[1:] if row.count('|') == 6]
    door_rows = [row for row in rows if row.count('|') == 7][1:]
    assert len(subset_rows) == 15 and len(door_rows) == 8, done.stdout
    # A single add-on's product is its own clean rate.
    for row in subset_rows[:4]:
        cells = [cell.strip() for cell in row.strip('|').split('|')]
        assert cells[1] == cells[3] and cells[4] in ('1.00', '-'), row
    assert '12 episodes at random level 1.0, seed 2' in done.stdout
    for args, needle in ((['--episodes', '0'], '--episodes must be >= 1'),
                         (['--models', 'no_such_folder'], 'no_such_folder')):
        done = run_tool(TOOL, *args)
        assert done.returncode == 2 and needle in done.stderr, (args, done.stderr)
        assert 'Traceback' not in done.stderr

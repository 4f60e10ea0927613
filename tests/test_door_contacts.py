"""tools/door_contacts.py: how a door cascade fails."""

import pathlib
import sys

import numpy as np
from tool_run import evaluate_as_can_evaluate, run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'door_contacts.py'
sys.path.insert(0, str(ROOT / 'tools'))

import door_contacts as dc  # noqa: E402, I100

MODULE = 'can_policy/models/point_mass_door'


def _rows(fields, low_dy, high_dy, is_open):
    rows = np.zeros((len(is_open), len(fields)))
    rows[:, fields.index('door_low_dy')] = low_dy
    rows[:, fields.index('door_high_dy')] = high_dy
    rows[:, fields.index('door_open')] = is_open
    return rows


def test_contact_kinds_follow_the_door_before_and_after_the_step():
    from can_sim.observations import state_fields
    fields = state_fields('door', 'point_mass')
    # In front of the doorway (low edge below, high edge above) in the first four rows, beside
    # it (both edges above the end effector) in the last.
    low = np.array([-0.1, -0.1, -0.1, -0.1, 0.05])
    high = np.array([0.2, 0.2, 0.2, 0.2, 0.35])
    before = _rows(fields, low, high, [0, 0, 1, 1, 1])
    after = _rows(fields, low, high, [0, 1, 0, 1, 1])
    kinds = [dc.KINDS[k] for k in dc.contact_kind(before, after, fields)]
    assert kinds == ['closed', 'closed', 'caught', 'frame', 'wall']


def test_the_episodes_and_counts_are_those_of_can_evaluate():
    steps, runs = dc.door_run('point_mass', MODULE, 100, seed=1)
    result = evaluate_as_can_evaluate(
        'point_mass:reach+door', ['reach=can_policy/models/point_mass_base', f'door_0={MODULE}'],
        100, 1, runs)
    assert len(steps['kind']) == result.violation_steps['door_0'] > 0
    assert int((runs['first'] >= 0).sum()) == result.violation_episodes['door_0']
    # Every contact has a kind; a clean episode has no first contact.
    assert set(steps['kind']) <= set(range(len(dc.KINDS)))
    assert (runs['first'][runs['clean']] == -1).all()
    assert (steps['wait'] >= 0.0).all()


def test_the_summary_and_bad_arguments():
    done = run_tool(TOOL, '--episodes', '20', '--seed', '2')
    assert done.returncode == 0, done.stderr
    assert '20 episodes, seed 2' in done.stdout, done.stdout
    assert 'failures:' in done.stdout and 'frame' in done.stdout, done.stdout
    for args, needle in ((['--episodes', '0'], '--episodes must be >= 1'),
                         (['--module', 'no_such_module'], "no module 'no_such_module'")):
        done = run_tool(TOOL, *args)
        assert done.returncode == 2 and needle in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1 and 'Traceback' not in done.stderr

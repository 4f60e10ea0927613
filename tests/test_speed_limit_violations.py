"""tools/speed_limit_violations.py: how a speed-limit cascade fails."""

import pathlib
import sys

import numpy as np
from tool_run import evaluate_as_can_evaluate, run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'speed_limit_violations.py'
sys.path.insert(0, str(ROOT / 'tools'))

import speed_limit_violations as slv  # noqa: E402, I100

MODULE = 'can_policy/models/articulated_speed_limit'


def test_the_episodes_and_counts_are_those_of_can_evaluate():
    steps, runs = slv.speed_limit_run('articulated', MODULE, 60, seed=1)
    result = evaluate_as_can_evaluate(
        'articulated:reach+speed_limit',
        ['reach=can_policy/models/articulated_base', f'speed_limit_0={MODULE}'], 60, 1, runs)
    assert len(steps['excess']) == result.violation_steps['speed_limit_0'] > 0
    # A step above the limit ends above it; the gate and the limit's fall are flags per step.
    assert (steps['excess'] > 1.0).all()
    assert steps['gate_shut'].dtype == bool and steps['falling'].dtype == bool
    assert np.isfinite(runs['start']).all() and (runs['start'] > 0.0).all()
    assert (runs['final'] >= 0.0).all() and (runs['ratio'] > 0.0).all()
    # An episode that reached its target ended inside the target zone, closer than it began.
    assert (runs['final'][runs['reached']] < runs['start'][runs['reached']]).all()


def test_the_summary_and_bad_arguments():
    done = run_tool(TOOL, '--episodes', '20', '--seed', '2')
    assert done.returncode == 0, done.stderr
    assert '20 episodes, seed 2' in done.stdout, done.stdout
    assert 'not reached: start' in done.stdout, done.stdout
    for args, needle in ((['--episodes', '0'], '--episodes must be >= 1'),
                         (['--module', 'no_such_module'], "no module 'no_such_module'")):
        done = run_tool(TOOL, *args)
        assert done.returncode == 2 and needle in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1 and 'Traceback' not in done.stderr

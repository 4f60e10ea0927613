"""tools/cascade_contacts.py: where a zero-shot obstacle cascade touches an obstacle."""

import pathlib
import sys

import numpy as np
from tool_run import run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'cascade_contacts.py'
sys.path.insert(0, str(ROOT / 'tools'))

import cascade_contacts as cc  # noqa: E402, I100


def _evaluated(obstacles, episodes, seed):
    import can_sim
    from can_policy.cli.evaluate import evaluate
    task, cascade = cc.obstacle_cascade(cc.MODULE, obstacles)
    return evaluate(cascade, can_sim.make_env, task, episodes, seed=seed)


def test_the_episodes_and_counts_are_those_of_can_evaluate():
    clean, reached, contact, other, crowded = cc.first_contacts(cc.MODULE, 2, 60, seed=1)
    result = _evaluated(2, 60, seed=1)
    assert clean.mean() == result.clean_success_rate
    assert reached.mean() == result.success_rate
    assert contact.sum(axis=0).tolist() == [result.violation_episodes['obstacle_0'],
                                            result.violation_episodes['obstacle_1']]
    touched = contact.any(axis=1)
    assert touched.any(), 'no contact in 60 two-obstacle episodes: nothing is measured'
    # The other obstacle's clearance is known exactly where an episode touched one.
    assert np.isfinite(other[touched]).all() and np.isnan(other[~touched]).all()
    assert (other[touched] > -0.5).all() and (other[touched] < 5.0).all()
    assert crowded.dtype == bool and crowded.shape == clean.shape


def test_one_obstacle_has_no_other_and_no_crowd():
    clean, reached, contact, other, crowded = cc.first_contacts(cc.MODULE, 1, 30, seed=2)
    assert contact.shape == (30, 1)
    assert np.isinf(other[contact[:, 0]]).all()
    assert not crowded.any()
    assert not (clean & contact[:, 0]).any()


def _run(*args):
    return run_tool(TOOL, *args)


def test_the_summary_and_bad_arguments():
    done = _run('--obstacles', '2', '--episodes', '20', '--seed', '1')
    assert done.returncode == 0, done.stderr
    assert '20 episodes, seed 1' in done.stdout, done.stdout
    assert ('first contacts with another' in done.stdout
            or 'episodes with a contact 0' in done.stdout), done.stdout
    for args, needle in ((['--obstacles', '4'], '--obstacles must be 1 to 3'),
                         (['--episodes', '0'], '--episodes must be >= 1'),
                         (['--module', 'no_such_module'], "no module 'no_such_module'")):
        done = _run(*args)
        assert done.returncode == 2 and needle in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1 and 'Traceback' not in done.stderr


def _states(obstacles, n=64, seed=3):
    import can_sim
    task, cascade = cc.obstacle_cascade(cc.MODULE, obstacles)
    env = can_sim.make_env(task, n)
    env.reset(seed=seed, random_level=1.0)
    column = list(cascade.stages[1][0].spec.state_fields).index('obstacle_clearance')
    return cascade, {i: env.observe(i) for i in cascade.observed_instances}, column


def test_the_orders_combine_the_stages_as_documented():
    from can_policy.model.modules import Cascade
    cascade, obs, column = _states(2)
    base, first, second = cascade.stages
    spec = first[0].spec
    a0 = np.clip(Cascade([base]).act(obs).action, spec.action_low, spec.action_high)
    alone = [Cascade([base, stage]).act(obs).action for stage in (first, second)]
    summed = cc.ReorderedCascade(cascade, 'sum', column).act(obs).action
    assert np.allclose(summed, a0 + (alone[0] - a0) + (alone[1] - a0))
    fixed = cascade.act(obs).action
    swapped = Cascade([base, second, first]).act(obs).action
    assert not np.allclose(fixed, swapped), 'the two orders agree: nothing is tested'
    near_first = obs['obstacle_0'][:, column] < obs['obstacle_1'][:, column]
    assert near_first.any() and (~near_first).any()
    last = cc.ReorderedCascade(cascade, 'closest-last', column).act(obs).action
    # closest last: obstacle_0 nearer, so its module goes last (the swapped chain)
    assert np.array_equal(last[near_first], swapped[near_first])
    assert np.array_equal(last[~near_first], fixed[~near_first])
    first_ = cc.ReorderedCascade(cascade, 'closest-first', column).act(obs).action
    assert np.array_equal(first_[near_first], fixed[near_first])
    assert np.array_equal(first_[~near_first], swapped[~near_first])


def test_with_one_obstacle_every_order_is_the_cascade():
    counts = {}
    for order in cc.ORDERS:
        found = cc.first_contacts(cc.MODULE, 1, 30, seed=2, order=order)
        counts[order] = [a.tolist() for a in found[:3]]
    assert all(c == counts['cascade'] for c in counts.values()), counts
    done = _run('--obstacles', '2', '--episodes', '10', '--order', 'sum')
    assert done.returncode == 0 and 'stages combined: sum' in done.stdout, done.stderr

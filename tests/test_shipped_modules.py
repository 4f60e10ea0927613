"""
Shipped modules still solve their tasks: a regression test of can_policy/models.

Each shipped module runs on its own task at the terminal random level (1.0): the base modules
alone on ``ROBOT:reach``, each attribute module on top of its robot's shipped base on
``ROBOT:reach+KIND``, judged by clean success (the target reached with the attribute
satisfied) and, for the gated modules, by the sparsity of their compensation. The episodes
are batched and deterministic (the policy mean, one fixed seed), so a run gives the same
numbers every time and a drop shows a changed module, simulator or cascade. A module that is
not shipped is skipped. The full 100-episode figures are in docs/results.md
(tools/make_results.py).
"""

import json

from can_policy.cli.evaluate import evaluate
from can_policy.model.modules import load_cascade
from can_policy.model.shipped import resolve_module, shipped_names
import can_sim
import pytest
import torch

ROBOTS = ('point_mass', 'articulated')
KINDS = ('obstacle', 'door', 'speed_limit', 'force')
EPISODES = 16
"""Episodes per module, one batch; at 1.0 the whole file takes about ten seconds."""
MIN_CLEAN = {'point_mass_obstacle': 13, 'point_mass_door': 13, 'articulated_obstacle': 3,
             'articulated_door': 2, 'articulated_speed_limit': 11}
"""
Least clean successes (reached, no attribute violated) of the 16, per module, where lower
than ``DEFAULT_MIN_CLEAN``: modules that do not meet the issue-12 target, whose floor only
catches a regression (docs/results.md has the 200-episode figures on the held-out seed).
"""
DEFAULT_MIN_CLEAN = 15
SPARSITY_LIMIT = 0.05
"""Largest median applied change / action range where the attribute is inactive (issue 12)."""
MAX_SPARSITY = {'point_mass_door': 0.37, 'articulated_speed_limit': 0.2, 'articulated_door': 0.45}
"""Per module, where above ``SPARSITY_LIMIT``: those modules miss the sparsity target (measured
when shipped, 16 episodes: 0.340, 0.160 and 0.338; the point-mass door module is ungated, the
articulated speed-limit module gates in from 0.3 of the limit), so the bound only catches a
regression."""

EXPECTED = tuple(f'{robot}_base' for robot in ROBOTS) + tuple(
    f'{robot}_{kind}' for robot in ROBOTS for kind in KINDS)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Run the small networks on one thread (several times faster on a busy machine)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _task_and_modules(name):
    robot = next(r for r in ROBOTS if name.startswith(r + '_'))
    kind = json.loads(resolve_module(name).with_suffix('.json').read_text())['kind']
    kind = 'base' if kind == 'reach' else kind
    base = str(resolve_module(f'{robot}_base'))
    if kind == 'base':
        return f'{robot}:reach', [('reach', base)]
    return f'{robot}:reach+{kind}', [('reach', base), (f'{kind}_0', str(resolve_module(name)))]


@pytest.mark.parametrize('name', EXPECTED)
def test_shipped_module_reaches_targets(name):
    if name not in shipped_names():
        pytest.skip(f'{name} is not shipped yet (tools/train_modules.sh {name})')
    task, pairs = _task_and_modules(name)
    cascade = load_cascade(pairs, can_sim.make_env(task, 1))
    result = evaluate(cascade, can_sim.make_env, task, episodes=EPISODES, random_level=1.0,
                      seed=0, deterministic=True, batch=EPISODES)
    assert result.episodes == EPISODES
    clean = round(result.clean_success_rate * EPISODES)
    least = MIN_CLEAN.get(name, DEFAULT_MIN_CLEAN)
    assert clean >= least, (
        f'{name} on {task}: {clean} of {EPISODES} episodes reached the target with no attribute '
        f'violated, expected at least {least} (violation steps {result.violation_steps})')
    limit = MAX_SPARSITY.get(name, SPARSITY_LIMIT)
    for instance, change in result.inactive_change.items():
        assert change <= limit, (
            f'{name}: median applied change {change:.3f} of the action range where '
            f'{instance} is inactive, expected at most {limit}')

"""PPO from bags: the closed loop on live nodes improves the module; bags are checked."""

import json

from can_bringup.ppo_loop import run_loop
from can_policy.model.modules import save_module
from can_policy.offline.bag_train import train_from_bags
from can_policy.offline.bag_transitions import load_transitions, TransitionError
from can_policy.rl.config import TrainConfig
from can_policy.rl.trainer import build_learner
from can_sim.env import make_env
import numpy as np
import pytest
import torch

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TASK = 'point_mass:reach'


def _fresh_base(path):
    """Write a freshly initialized base module (as the trainer makes it) with its critic."""
    torch.manual_seed(0)
    setup = build_learner(TrainConfig(task=TASK, module_name='loop_base'), make_env(TASK, 1))
    return save_module(setup.module, path, critic=setup.critic)


def test_record_train_swap_loop_improves_the_return(tmp_path):
    init = _fresh_base(tmp_path / 'init')
    lines = []
    results = run_loop(TASK, str(init), tmp_path / 'loop', iterations=4, episodes=16,
                       random_level=0.2, seed=0, config=TrainConfig(learning_rate=1e-3),
                       log=lines.append)
    assert [json.loads(line)['iteration'] for line in lines] == [0, 1, 2, 3]
    for r in results:
        # The recorded episodes are complete and usable, but the one the pause cut (and, where
        # DDS discovery of the new recorder lagged, the first one).
        assert r['episodes'] >= 15 and set(r['skipped_episodes']) <= {'incomplete'}, r
        # The reach reward is 1 on success: the return of the bag's episodes is their success
        # rate (the live count may hold one more episode than the bag).
        assert 0.0 <= r['mean_return'] <= 1.0
    first, last = results[0], results[-1]
    assert last['mean_return'] > first['mean_return'] + 0.1
    # Episodes end sooner: the target is reached. Per episode: a bag holds 15 to 19 of them
    # (CI: 2451 steps in the last bag against 2700 in the first, 0.91 of it, failed a bound on
    # the totals; a run here: 150, 129, 136, 131 steps per episode at returns 0, 0.25, 0.16,
    # 0.19).
    assert last['steps'] / last['episodes'] < 0.97 * first['steps'] / first['episodes']

    # The bags hold what the module did, step by step, with sampled outputs.
    bag = results[0]['bag']
    t = load_transitions([bag], TASK, 'reach')
    assert t.num_steps == first['steps']
    assert t.truncated.sum() + t.terminated.sum() == first['episodes']
    assert np.isfinite(t.log_prob).all() and (t.log_prob != 0).all()
    # A checkpoint that did not record the bag is refused: its log-probabilities differ.
    with pytest.raises(TransitionError, match='not sampled by'):
        train_from_bags([bag], results[2]['checkpoint'], str(tmp_path / 'x'),
                        TrainConfig(task=TASK, instance='reach'))
    with pytest.raises(TransitionError, match='no Action'):
        load_transitions([bag], 'point_mass:reach+obstacle', 'obstacle_0')

"""The curriculum rules on scripted reward sequences."""

import math

from can_policy.rl.curriculum import NoCurriculum, RandomLevelCurriculum, ReverseCurriculum
import numpy as np
import pytest


def test_algorithm_1_on_scripted_rewards():
    cur = RandomLevelCurriculum(initial_level=0.1, increase_rate=0.5, threshold=0.5,
                                queue_size=3, terminal_level=0.3)
    script = [
        ([1.0, 1.0], 0.1, False),        # queue not full yet: no check
        ([1.0], 0.15, True),             # full, mean 1 > 0.5: 0.1 * 1.5, queue cleared
        ([0.0, 0.0, 1.0], 0.15, False),  # mean 1/3 <= 0.5
        ([1.0, 1.0], 0.225, True),       # oldest two drop out: [1, 1, 1]
        ([1.0, 1.0, 1.0], 0.3, True),    # 0.3375 capped at the terminal level 0.3
        ([1.0, 1.0, 1.0], 0.3, False),   # at the terminal level: no more increases
    ]
    for rewards, level, increased in script:
        cur.record(rewards)
        log = cur.step()
        assert log.random_level == pytest.approx(level)
        assert log.increased == increased
        if increased:
            assert log.queue_length == 0 and len(cur.queue) == 0
    assert log.at_terminal
    np.testing.assert_array_equal(cur.levels(4, np.random.default_rng(0)), [0.3] * 4)


def test_threshold_is_strict_and_queue_mean_logged():
    cur = RandomLevelCurriculum(0.2, 0.1, threshold=0.5, queue_size=2)
    cur.record([0.5, 0.5])
    log = cur.step()
    assert not log.increased and log.queue_mean == pytest.approx(0.5)
    assert math.isnan(RandomLevelCurriculum(0.2, 0.1, 0.5, 2).step().queue_mean)


def test_state_round_trip():
    cur = RandomLevelCurriculum(0.1, 0.5, 0.5, 3)
    cur.record([0.2, 0.3])
    other = RandomLevelCurriculum(0.1, 0.5, 0.5, 3)
    other.load_state_dict(cur.state_dict())
    assert other.level == cur.level and list(other.queue) == list(cur.queue)


def test_reverse_curriculum_starts_at_target_and_expands():
    cur = ReverseCurriculum(terminal_level=1.0, bins=10, step=0.05, replay=0.0)
    rng = np.random.default_rng(0)
    first = cur.levels(100, rng)
    assert first.min() >= 0.0 and first.max() < 0.2  # next to the target
    # Everything near the start succeeds: the frontier moves out.
    cur.record(np.ones(100), np.ones(100, bool), first)
    log = cur.step()
    assert log.increased and log.random_level > 0.0
    # Mixed success in bin 3 makes it the good start.
    levels = np.full(10, 0.35)
    cur.record(np.zeros(10), np.arange(10) < 5, levels)
    log = cur.step()
    assert cur.starts == [pytest.approx(0.35)]
    assert log.queue_mean == pytest.approx(0.5)


def test_no_curriculum_is_terminal_level():
    cur = NoCurriculum(0.7)
    np.testing.assert_array_equal(cur.levels(3, np.random.default_rng(0)), [0.7] * 3)
    assert cur.step().at_terminal

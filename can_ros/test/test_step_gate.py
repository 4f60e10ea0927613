"""The rclpy-free core that decides which action of a step is used, and counts the rest."""

import math

from can_ros.step_gate import (DUPLICATE, NOT_FINITE, Rejections, StepGate, StepPairer,
                               WRONG_SIZE, WRONG_STEP)


class Clock:
    """A clock the test moves by hand."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_gate_first_valid_action_wins_and_everything_else_is_counted():
    rejections = Rejections(Clock())
    gate = StepGate(2, rejections)
    gate.await_step((0, 5))
    assert gate.offer(0, 5, [math.nan, 0.0]) == (False, 'action: not finite: [nan, 0.0]')
    assert not gate.offer(0, 5, [1.0, 2.0, 3.0])[0]
    assert not gate.offer(0, 1005, [0.1, 0.1])[0]  # far ahead: refused, slot untouched
    assert gate.offer(0, 5, [0.1, 0.2], 'module_a')[0]
    assert not gate.offer(0, 5, [0.9, 0.9], 'racer')[0]  # second valid one: a duplicate
    assert gate.take() == (0.1, 0.2)
    gate.await_step((0, 6))
    assert not gate.offer(0, 5, [0.3, 0.3], 'late')[0]  # late for an answered step
    assert 'late duplicate' in gate.last_reason
    assert gate.take() is None
    assert rejections.by_reason == {NOT_FINITE: 1, WRONG_SIZE: 1, WRONG_STEP: 1, DUPLICATE: 2}
    assert rejections.total == 5


def test_a_step_that_fell_back_is_not_called_answered():
    gate = StepGate(2, Rejections(Clock()))
    gate.await_step((0, 0))
    assert gate.take() is None
    gate.await_step((0, 1))
    gate.offer(0, 0, [0.0, 0.0])
    assert gate.rejections.by_reason == {WRONG_STEP: 1}
    assert 'current is episode 0 step 1' in gate.last_reason


def test_rejections_log_the_first_ten_then_one_summary_a_period():
    clock = Clock()
    rejections = Rejections(clock, log_first=10, period=1.0)
    lines = [rejections.add(WRONG_STEP, lambda: 'x') for _ in range(10)]
    assert all(line == 'x' for line in lines)
    texts = []
    lines = [rejections.add(WRONG_STEP, lambda: texts.append(1) or 'y') for _ in range(1000)]
    assert lines == [None] * 1000 and not texts  # nothing formatted while throttled
    clock.t = 1.5
    line = rejections.add(NOT_FINITE, lambda: 'z')
    assert line.startswith('1001 refused in the last 1.5 s') and 'latest: z' in line
    assert rejections.total == 1011


def _pairer(**kwargs):
    return StepPairer(2, True, True, Rejections(Clock()), window=8, ahead=2, **kwargs)


def test_pairer_pairs_in_any_order_and_first_upstream_wins():
    p = _pairer()
    assert p.add_upstream((0, 0), [0.1, 0.1], 'up')[0] is None  # before any state: kept
    assert p.add_attribute((0, 0), 'attr') is None
    slot = p.add_state((0, 0), 'state')
    assert (slot.state, slot.attribute, slot.upstream) == ('state', 'attr', 'up')
    assert p.add_upstream((0, 0), [0.2, 0.2], 'late')[0] is None
    p.add_state((0, 1), 'state1')
    p.add_attribute((0, 1), 'attr1')
    assert p.add_upstream((0, 1), [math.nan, 0.0], 'bad')[0] is None
    assert p.add_upstream((0, 1), [0.1, 0.2, 0.3], 'bad')[0] is None
    slot, line = p.add_upstream((0, 1), [0.3, 0.3], 'good')
    assert slot.upstream == 'good' and line is None
    assert p.rejections.by_reason == {DUPLICATE: 1, NOT_FINITE: 1, WRONG_SIZE: 1}


def test_far_ahead_and_flooded_steps_never_evict_the_step_in_progress():
    p = _pairer()
    p.add_state((3, 10), 'state')
    p.add_attribute((3, 10), 'attr')
    for step in range(13, 5000):  # a flood of steps beyond the window
        assert p.add_upstream((3, step), [0.1, 0.1], 'flood')[0] is None
    assert p.add_upstream((3, 10 ** 9), [0.1, 0.1], 'far')[0] is None
    assert p.add_upstream((9, 0), [0.1, 0.1], 'other episode')[0] is None
    assert set(p.slots) == {(3, 10)}
    slot, _ = p.add_upstream((3, 10), [0.5, 0.5], 'real')
    assert slot.upstream == 'real'
    assert p.rejections.by_reason == {WRONG_STEP: 5000 - 13 + 2}
    assert p.dropped == 0


def test_pairer_window_bounds_memory_and_a_new_sim_restarts_numbering():
    p = _pairer()
    for step in range(100):
        p.add_state((0, step), f's{step}')  # states with no partners
    assert len(p.slots) <= 8 + 2 + 1 and p.dropped == 100 - len(p.slots)
    p.add_upstream((1, 1), [0.1, 0.1], 'next episode, early')
    assert (1, 1) in p.slots  # the next episode's first steps may overtake its first state
    p.add_upstream((1, 3), [0.1, 0.1], 'next episode, too far')
    assert (1, 3) not in p.slots
    p.add_state((0, 0), 'restarted')  # earlier than the current step: the sim restarted
    assert p.current == (0, 0) and set(p.slots) == {(0, 0)}
    p.add_attribute((0, 0), 'attr')
    slot, _ = p.add_upstream((0, 0), [0.1, 0.1], 'up')
    assert slot.state == 'restarted'


def test_final_state_closes_its_step():
    p = _pairer()
    p.add_state((0, 4), 's')
    p.close((0, 5))
    assert p.add_attribute((0, 5), 'final attr') is None and (0, 5) not in p.slots
    p.add_state((1, 0), 's')
    assert p.dropped == 1  # (0, 4) had no partners; (0, 5) is not counted as dropped


def test_a_step_waits_for_upstream_only_once_its_states_are_there():
    pairer = _pairer()
    assert pairer.waiting_for_upstream((0, 0)) is None
    pairer.add_state((0, 0), 'state')
    assert pairer.waiting_for_upstream((0, 0)) is None  # the attribute state is missing
    pairer.add_attribute((0, 0), 'attribute')
    slot = pairer.waiting_for_upstream((0, 0))
    assert slot is not None and slot.prepared is None
    slot.prepared = 'S_i'
    done, _ = pairer.add_upstream((0, 0), [0.0, 0.0], 'upstream')
    assert done is slot and done.prepared == 'S_i'
    assert pairer.waiting_for_upstream((0, 0)) is None  # answered

"""
What the realtime loop's speed rests on (issue 17), with real sim_node processes.

- A step whose action comes late falls back once, and the steps after it are on time.
- A sim_node held up (SIGSTOP, as a stalled machine would) does not catch up with a burst of
  steps: the step after the hold-up gets a whole period.
- Ctrl-C while it steps at 200 Hz is a clean stop, without a traceback.
- ``CAN_SCHED_FIFO`` / ``CAN_CPUS`` put every thread of a node, the middleware's included,
  under SCHED_FIFO on the CPUs asked for; a bad value is one line and exit 2.
"""

import os
import re
import signal
import time

from can_msgs.msg import Action, RobotState
from can_ros import realtime
import pytest
import rosproc
from scripted import p_controller, PrivateGraph, ScriptedController

pytestmark = pytest.mark.ros

TASK = 'point_mass:reach'
RATE = 20.0
PERIOD = 1.0 / RATE
LATE_STEP = 10


def _hold_still(msg: RobotState) -> list[float]:
    return [0.0] * len(msg.joint_positions)


class LateController(ScriptedController):
    """Answers every state at once, but the action of ``late_step`` 1.5 periods late."""

    def __init__(self, context, late_step: int) -> None:
        super().__init__(context, _hold_still)
        self.late_step = late_step
        self.held: list[tuple[float, Action]] = []
        self.create_timer(0.005, self.on_release_timer)

    def on_state(self, msg: RobotState) -> None:
        """Answer, holding back the late step's action."""
        if msg.step != self.late_step or msg.final:
            super().on_state(msg)
            return
        self.states.append(msg)
        action = Action(episode=msg.episode, step=msg.step, state_stamp_ns=msg.stamp_ns,
                        module='scripted', action=_hold_still(msg), weight=1.0)
        self.held.append((time.monotonic() + 1.5 * PERIOD, action))

    def on_release_timer(self) -> None:
        """Publish the held action once it is due."""
        now = time.monotonic()
        for due, action in [h for h in self.held if h[0] <= now]:
            self.held.remove((due, action))
            action.stamp_ns = time.time_ns()
            self.pub.publish(action)


def _start_sim(*params: str, **kwargs):
    args = ['-r', '__ns:=/sim', '-p', f'task:={TASK}', '-p', 'mode:=realtime',
            '-p', f'rate_hz:={RATE}', *[x for p in params for x in ('-p', p)]]
    return rosproc.start('can_sim', 'sim_node', *args, **kwargs)


@pytest.fixture
def graph():
    g = PrivateGraph()
    yield g
    g.close()


def _late_answers(ctrl: ScriptedController) -> list[int]:
    """
    Return the steps from 2 on whose action was sent over half a period after their state.

    From 2, not 3: the tests assert on the steps from 3 on, and a step-2 answer held up in
    this process arrives when step 3 is awaited (refused: wrong step) and delays step 3's.
    """
    return [a.step for a in ctrl.sent
            if a.step >= 2 and a.stamp_ns - a.state_stamp_ns > 0.5 * PERIOD * 1e9]


def _late_step_run(graph) -> tuple:
    """One 30-step episode with the late controller; (rewards by step, stderr, stalled)."""
    sim = _start_sim('max_episodes:=1', 'episode_steps:=30')
    ctrl = graph.add(LateController(graph.context, LATE_STEP))  # zero force: never succeeds
    try:
        done = graph.spin_until(lambda: sim.poll() is not None, timeout=60)
    finally:
        code, _, err = rosproc.interrupt(sim)
        graph.remove(ctrl)
    assert done and code == 0, err
    steps = {r.step: r for r in ctrl.rewards}
    # The scenario holds only when nothing else was late from step 2 on (a hold-up there makes
    # step 3 late): the machine stalling sim_node (two steps more than 1.5 periods apart) or
    # this process (an answer sent more than half a period after its state).
    stamps = [steps[k].stamp_ns for k in sorted(steps) if k >= 2]
    held_up = [b - a for a, b in zip(stamps, stamps[1:]) if b - a > 1.5 * PERIOD * 1e9]
    return steps, err, bool(held_up or _late_answers(ctrl))


def test_a_late_step_falls_back_once_and_the_next_are_on_time(graph):
    # A loaded machine (CI: a 257 ms stall of sim_node; another time a 252 ms one that made
    # step 3 fall back too) moves the fallback to another step or adds one; such a run shows
    # the stall and is run again, at most three times in all.
    runs = []
    for _ in range(3):
        steps, err, stalled = _late_step_run(graph)
        runs.append(err.strip().splitlines()[-1] if err.strip() else '')
        if not stalled:
            break
    assert not stalled, f'the machine stalled every run: {runs}'
    assert sorted(steps) == list(range(30)), sorted(steps)
    # From step 3 on (the first steps can still wait on discovery of the controller's action
    # publisher), only the late step falls back.
    fell_back = [k for k, r in steps.items() if r.fallback and k >= 3]
    assert fell_back == [LATE_STEP], (fell_back, err)
    assert steps[LATE_STEP].fallback_reason == 'timeout'
    # The late action was refused, never applied to the next step (an action for a step that
    # fell back while discovery was settling is refused the same way).
    refused = [int(k) for k in
               re.findall(r'rejected action: action for episode 0 step (\d+) ', err)]
    assert [k for k in refused if k >= 3] == [LATE_STEP], (refused, err)
    assert re.search(r'rejected=%d \(wrong step: %d\)' % (len(refused), len(refused)), err), err
    # Every step after it got a whole period: no catch-up.
    stamps = [steps[k].stamp_ns * 1e-9 for k in range(LATE_STEP, 30)]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert min(gaps) > 0.5 * PERIOD, gaps


def _held_up_run(graph) -> tuple:
    """Hold sim_node up for six periods; (rewards, gaps, index of the hold-up, stderr, stalled)."""
    sim = _start_sim('episode_steps:=100000')
    ctrl = graph.add(ScriptedController(graph.context, p_controller))
    try:
        assert graph.spin_until(lambda: len(ctrl.rewards) >= 10, timeout=60)
        os.kill(sim.pid, signal.SIGSTOP)
        graph.spin_until(lambda: False, timeout=6 * PERIOD)
        os.kill(sim.pid, signal.SIGCONT)
        resumed = len(ctrl.rewards)
        assert graph.spin_until(lambda: len(ctrl.rewards) >= resumed + 10, timeout=30)
    finally:
        code, _, err = rosproc.interrupt(sim)
        graph.remove(ctrl)
    assert code == 0, err
    rewards = list(ctrl.rewards)
    stamps = [r.stamp_ns * 1e-9 for r in rewards]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    hold_up = max(range(len(gaps)), key=gaps.__getitem__)
    # The scenario holds only when nothing but the SIGSTOP held a process up from step 3 on:
    # a second gap of more than 1.5 periods (the machine stalled sim_node) or an answer sent
    # more than half a period after its state (it stalled this process; CI: a fallback 7 steps
    # after the hold-up, its action refused as late).
    others = [g for k, g in enumerate(gaps) if k >= 3 and k != hold_up and g > 1.5 * PERIOD]
    return rewards, gaps, hold_up, err, bool(others or _late_answers(ctrl))


def test_a_held_up_sim_node_does_not_catch_up_in_a_burst(graph):
    runs = []
    for _ in range(3):
        rewards, gaps, hold_up, err, stalled = _held_up_run(graph)
        runs.append(err.strip().splitlines()[-1] if err.strip() else '')
        if not stalled:
            break
    assert not stalled, f'the machine stalled every run: {runs}'
    assert gaps[hold_up] > 5 * PERIOD, gaps
    # An rcl timer keeps its grid: the tick after the hold-up is followed by one anywhere from
    # 0 to a period later. Re-phased, the step after the hold-up has a whole period.
    after = gaps[hold_up + 1:hold_up + 10]
    assert min(after) > 0.9 * PERIOD, (gaps[hold_up], after)
    assert 'late_ticks=' in err and 'late_ticks=0' not in err, err
    # At most the step awaited across the hold-up falls back; the steps after it do not.
    assert sum(r.fallback for r in rewards[hold_up + 2:]) == 0, err


def test_ctrl_c_while_stepping_at_200_hz_is_a_clean_stop(graph):
    # SIGINT shuts the context down under a running tick: its publish fails ("publisher's
    # context is invalid"), which the events executor printed as a FATAL with a traceback.
    for attempt in range(8):
        sim = _start_sim('episode_steps:=100000', 'rate_hz:=200.0')
        ctrl = graph.add(ScriptedController(graph.context, p_controller))
        try:
            assert graph.spin_until(lambda: len(ctrl.rewards) >= 20 + attempt, timeout=60)
        finally:
            code, _, err = rosproc.interrupt(sim)
            graph.remove(ctrl)
        assert code == 0, err
        assert 'Exception in' not in err and 'Error occurred' not in err, err
        assert err.strip().splitlines()[-1].startswith('sim_node: steps='), err


def _threads(pid: int) -> list[int]:
    return [int(tid) for tid in os.listdir(f'/proc/{pid}/task')]


@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduling calls')
def test_sched_fifo_and_cpus_reach_every_thread_of_a_node(graph):
    probe = os.fork()
    if probe == 0:  # a child that only asks: is SCHED_FIFO permitted here?
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            os._exit(0)
        except OSError:
            os._exit(1)
    _, status = os.waitpid(probe, 0)
    if status != 0:
        pytest.skip('SCHED_FIFO is not permitted here (needs root or CAP_SYS_NICE)')
    env = dict(os.environ, CAN_SCHED_FIFO='7', CAN_CPUS='0')
    sim = _start_sim('episode_steps:=100000', env=env)
    ctrl = graph.add(ScriptedController(graph.context, p_controller))
    try:
        assert graph.spin_until(lambda: len(ctrl.rewards) >= 5, timeout=60)
        tids = _threads(sim.pid)
        policies = {tid: realtime.describe(tid) for tid in tids}
    finally:
        code, _, err = rosproc.interrupt(sim)
    assert code == 0, err
    assert len(tids) > 3  # the executor's and Fast DDS's threads
    assert set(policies.values()) == {'SCHED_FIFO 7 on CPUs [0]'}, policies


@pytest.mark.parametrize('variable, value, says', [
    ('CAN_SCHED_FIFO', 'high', 'a SCHED_FIFO priority is 1 to 99'),
    ('CAN_SCHED_FIFO', '120', 'a SCHED_FIFO priority is 1 to 99'),
    ('CAN_CPUS', '1-x', 'not a CPU list'),
])
def test_a_bad_scheduling_variable_is_one_line_and_exit_2(variable, value, says):
    sim = _start_sim(env=dict(os.environ, **{variable: value}))
    code, out, err = rosproc.finish(sim, timeout=30)
    assert code == 2, err
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith(f'sim_node: {variable}=') and says in lines[0], lines

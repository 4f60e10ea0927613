"""Floods and races on the action topics of real nodes (issue 14, items 1 and 2)."""

import re
import signal

from can_msgs.msg import Action
import flood_scenario
import pytest
import rclpy
import rosproc
from scripted import PrivateGraph, QOS, ScriptedController

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_flood_on_both_action_topics_costs_no_steps_and_every_message_is_counted(
        tmp_path, mode):
    # 2 kHz of mixed bad actions (step + 1000.., NaN for the current step, three values) on
    # sim_node's action topic and on the obstacle module's upstream at once, for 4 s. Before
    # the fix, keep-last-10 queues lost 30 to 80 % of the realtime steps and most messages
    # went uncounted; the figures against the 1 % target are bench_flood.py's (README).
    r = flood_scenario.run(tmp_path, mode, ('sim', 'upstream'), 'mixed', rate=2000.0,
                           duration=4.0, baseline=1.0, far_ahead=3)
    print(r)
    logs = flood_scenario.logs(tmp_path)
    assert min(r.sent.values()) >= 0.8 * 2000 * 4, r
    # Every message is read and counted: the upstream module sees the flood's refusals and, in
    # realtime, the base's late action of a step it already gave up unpaired ('dropped');
    # sim_node may also refuse the real action of a step it already stepped without (late).
    given_up = flood_scenario.counter(r.summaries['upstream'], 'dropped')
    assert mode == 'realtime' or given_up == 0, (r, logs)
    assert r.sent['upstream'] <= r.counted['upstream'] <= r.sent['upstream'] + given_up, \
        (r, logs)
    late = flood_scenario.counter(r.summaries['sim'], 'fallbacks')
    assert r.sent['sim'] <= r.counted['sim'] <= r.sent['sim'] + late, (r, logs)
    assert r.far_ahead_lost == 0, r
    if mode == 'lockstep':
        # A lost lockstep step waits out its 1 s timeout: two of them would be a regression.
        assert r.steps >= 100 and r.fallbacks <= 1, (r, logs)
    else:
        assert r.steps >= 0.8 * 50 * 4, r
        assert r.lost_fraction <= 0.15, (r, logs)


def test_a_module_held_up_under_a_flood_loses_only_the_hold_up(tmp_path):
    # The obstacle module's process stopped 0.6 s while 2 kHz of bad actions flood its
    # upstream topic: the samples lost meanwhile (its receive queue full) are repaired at
    # the writers' next heartbeat, and a reliable reader delivers nothing after a gap until
    # then. With Fast DDS's default 3 s heartbeat it fell back ~80 steps at 50 Hz, the
    # hold-up's 30 and ~1 s after (78 to 86 in 4 runs; CI lost 68 % of a flood's steps so);
    # with the stack's profile (can_ros.dds_profile, 50 ms) 35 to 39. A run is repeated when
    # it loses more (3 runs at most): the machine can hold a process up a second time.
    runs = []
    for attempt in range(3):
        r = flood_scenario.run(tmp_path / str(attempt), 'realtime', ('upstream',), 'mixed',
                               rate=2000.0, duration=4.0, baseline=1.0,
                               hold_up=('obstacle', 0.6))
        print(r)
        runs.append(r)
        assert r.held_up >= 0.6, r
        if r.fallbacks <= r.held_up * 50 + 20:
            break
    assert runs[-1].fallbacks <= runs[-1].held_up * 50 + 20, (
        [(r.fallbacks, round(r.held_up, 2)) for r in runs],
        flood_scenario.logs(tmp_path / str(len(runs) - 1)))


class Racer(ScriptedController):
    """Answers each state with the controller's action, and a second node races it."""

    def __init__(self, context, racer, delay):
        super().__init__(context, lambda msg: [0.2, -0.2], namespace='/race')
        self.racer = racer
        self.racer_pub = racer.create_publisher(Action, '/race/action', QOS)
        self.delay = delay

    def on_state(self, msg):
        """Answer as the controller does, then publish the racer's action ``delay`` s later."""
        super().on_state(msg)
        if msg.final or not self.answering:
            return
        late = Action(episode=msg.episode, step=msg.step, module='racer', weight=1.0,
                      action=[-0.3, 0.3])
        timer = None

        def fire():
            timer.cancel()
            self.racer.destroy_timer(timer)
            self.racer_pub.publish(late)
        timer = self.racer.create_timer(self.delay, fire)


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_first_valid_action_wins_and_a_second_publisher_is_warned(tmp_path, mode):
    sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/race', '-p',
                        'task:=point_mass:reach', '-p', f'mode:={mode}', '-p',
                        'episode_steps:=10000', '-p', 'action_timeout:=1.0',
                        log=str(tmp_path / 'sim.log'))
    graph = PrivateGraph()
    try:
        racer = graph.add(rclpy.create_node('racer', namespace='/race', context=graph.context))
        ctrl = graph.add(Racer(graph.context, racer, delay=0.008))
        assert graph.spin_until(lambda: len(ctrl.rewards) >= 150, timeout=60)
        # sim_node's publisher watch looks once a second and waits until discovery names
        # both nodes; a lockstep run of 150 steps can end before that (a fresh-clone run
        # of the suite saw it so): the graph runs on until the warning is in the log.
        warned = '2 publishers on /race/action: /race/racer, /race/scripted_controller'
        graph.spin_until(lambda: warned in (tmp_path / 'sim.log').read_text(), timeout=15)
        # Let the racer's last actions land before counting.
        graph.spin_until(lambda: False, timeout=0.3)
    finally:
        graph.close()
        sim.send_signal(signal.SIGINT)
        code, _, log = rosproc.finish(sim, timeout=30)
    assert code == 0, log
    answered = [r for r in ctrl.rewards[5:] if not r.fallback]
    ours = [r for r in answered if r.applied_action.tolist() == [0.2, -0.2]]
    theirs = [r for r in answered if r.applied_action.tolist() == [-0.3, 0.3]]
    assert len(answered) >= 0.8 * len(ctrl.rewards[5:]), log[-3000:]
    assert len(ours) >= 0.95 * len(answered) and len(theirs) <= 0.05 * len(answered)
    summary = flood_scenario.summary_line(log, 'sim_node')
    duplicates = int(re.search(r'duplicate: (\d+)', summary).group(1))
    assert duplicates >= 0.8 * len(ours), summary
    assert warned in log, log

"""Floods and races on the action topics of real nodes (issue 14, items 1 and 2)."""

import pathlib
import re
import signal
import subprocess
import sys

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
    late = flood_scenario.counter(r.summaries['sim'], 'fallbacks')
    # In lockstep only a step sim_node stepped without (a fallback, at most one in the flood
    # below) leaves the module a step to give up: the next state came before its upstream.
    assert mode == 'realtime' or given_up <= late, (r, logs)
    assert r.sent['upstream'] <= r.counted['upstream'] <= r.sent['upstream'] + given_up, \
        (r, logs)
    assert r.sent['sim'] <= r.counted['sim'] <= r.sent['sim'] + late, (r, logs)
    assert r.far_ahead_lost == 0, r
    if mode == 'lockstep':
        # A lost lockstep step waits out its 1 s timeout: two of them would be a regression.
        assert r.steps >= 100 and r.fallbacks <= 1, (r, logs)
    else:
        assert r.steps >= 0.8 * 50 * 4, r
        assert r.lost_fraction <= 0.15, (r, logs)


def test_the_hold_up_benchmark_runs_both_heartbeat_arms():
    # bench_flood.py --hold-up measures what a module's process stopped under a flood costs,
    # with the stack's Fast DDS profile and with the default 3 s heartbeat (README "A process
    # held up under a flood"; a timing figure, so a benchmark's, not a test's). Here: that
    # it runs both arms, holds the module up as asked and prints every figure.
    bench = pathlib.Path(__file__).resolve().parents[1] / 'can_bringup' / 'benchmarks' / \
        'bench_flood.py'
    done = subprocess.run([sys.executable, str(bench), '--hold-up', '0.3', '--runs', '1',
                           '--rate', '1000', '--duration', '2'],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = re.findall(r'^(.+ heartbeat) \| 1 \| (\d+)/(\d+) \| ([\d.]+) \| (-?\d+) steps',
                      done.stdout, re.MULTILINE)
    assert [row[0] for row in rows] == ['stack profile, 50 ms heartbeat',
                                        'Fast DDS default, 3 s heartbeat'], done.stdout
    assert all(int(steps) >= 80 and float(held) >= 0.3 for _, _, steps, held, _ in rows), rows
    assert re.search(r'the default heartbeat loses -?\d+ steps more', done.stdout), done.stdout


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

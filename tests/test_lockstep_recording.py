"""
A recorder that is held up in a lockstep run still records every step (issue 17's demo defect).

Real processes: sim_node in lockstep, one attribute_node, the recorder. The recorder is stopped
(SIGSTOP: its middleware threads too, as when the machine does not schedule it) for 0.3 s
and until the graph has run on past the old depth. A lockstep graph takes hundreds of steps a
second; with the publishers' former keep-last 10 the recorder missed what was overwritten
meanwhile (the demo's bag lost 28 steps of every topic this way on a busy machine). The
control publishers now keep the last 1000 (can_ros.node_main.CONTROL_DEPTH) and the recorder
keeps all it is sent, so the bag must hold every step sim_node took.
"""

import re
import signal
import time

from can_bag.qos import adapt_request_to_offers
from can_bag.records import QosProfile
from can_policy.offline.bag_transitions import decoded_messages
from can_ros.node_main import CONTROL_DEPTH
from modules_fixture import random_module
import pytest
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

STEPS = 100
EPISODES = 8
"""800 steps, under CONTROL_DEPTH messages a topic: a lockstep graph can outrun a recorder on a
loaded machine, and with 1600 steps a fresh clone's recorder, behind before the stall and after
it, lost 243 of 4546 messages that the publishers no longer kept. The test is about the stall."""
STALL_S = 0.3
STALL_LIMIT_S = 20.0
"""The longest the recorder is held stopped while waiting for the graph to run on."""
OLD_DEPTH = 10
"""The publishers' depth before: a stall longer than this many steps lost messages."""
STALL_STEPS = OLD_DEPTH + 10
"""The recorder stays stopped until sim_node has published more steps than this since."""


def test_the_recorder_keeps_all_from_reliable_publishers():
    reliable = adapt_request_to_offers([QosProfile(reliability='reliable')] * 2)
    assert (reliable.history, reliable.reliability) == ('keep_all', 'reliable')
    mixed = adapt_request_to_offers([QosProfile(reliability='reliable'),
                                     QosProfile(reliability='best_effort')])
    assert (mixed.history, mixed.depth, mixed.reliability) == ('keep_last', 100, 'best_effort')


@pytest.mark.ros
def test_a_stalled_recorder_misses_no_step_of_a_lockstep_run(tmp_path):
    from can_msgs.msg import RobotState

    ns = '/stalled_recorder'
    base = random_module(tmp_path, 'point_mass', 'reach', 1)
    common = ['-r', f'__ns:={ns}']
    module = rosproc.start('can_policy', 'attribute_node', *common, '-r', '__node:=base',
                           '-p', f'module:={base}', '-r', f'action_out:={ns}/action',
                           log=str(tmp_path / 'base.log'))
    recorder = rosproc.start('can_bag', 'recorder', *common,
                             '-p', f'output:={tmp_path / "bag"}',
                             '-p', 'discovery_interval:=0.1', log=str(tmp_path / 'rec.log'))
    sim = rosproc.start('can_sim', 'sim_node', *common, '-p', 'task:=point_mass:reach',
                        '-p', f'episode_steps:={STEPS}', '-p', f'max_episodes:={EPISODES}',
                        '-p', 'min_subscribers:=3', '-p', 'scene_rate_hz:=0.0',
                        log=str(tmp_path / 'sim.log'))
    graph = PrivateGraph()
    states: list = []
    stalled = False
    try:
        node = graph.add(rclpy.create_node('stall_probe', context=graph.context))
        # sim_node starts once the module, the recorder and this probe take its state, so this
        # probe sees every step. (It counted rewards before, a reader sim_node does not wait
        # for: matched late on a loaded machine, it saw its 20 steps when sim_node had only a
        # few left, and the stall then found no steps to run through.)
        node.create_subscription(RobotState, f'{ns}/state/robot', states.append, QOS)
        assert graph.spin_until(lambda: len(states) >= 20, timeout=60), \
            (tmp_path / 'sim.log').read_text()
        recorder.send_signal(signal.SIGSTOP)
        stalled = True
        stopped_ns = time.time_ns()
        end = time.monotonic() + STALL_S
        # Held for STALL_S and until this probe has seen more steps published since the stop
        # than the old depth: on a loaded machine the graph (or this probe) can take the
        # whole 0.3 s for a few steps, and a stall the graph did not run through tests nothing.
        assert graph.spin_until(
            lambda: time.monotonic() > end and sum(
                msg.stamp_ns > stopped_ns for msg in states) > STALL_STEPS,
            timeout=STALL_LIMIT_S), \
            f'sim_node took no {STALL_STEPS} steps in {STALL_LIMIT_S} s with the recorder ' \
            f'stopped: {sum(msg.stamp_ns > stopped_ns for msg in states)} since the stop, ' \
            f'{len(states)} in all, sim_node ' \
            f'{"running" if sim.poll() is None else f"exited {sim.poll()}"}; ' \
            + (tmp_path / 'sim.log').read_text()[-2000:]
        continued_ns = time.time_ns()
        recorder.send_signal(signal.SIGCONT)
        stalled = False
        # Steps sim_node published while the recorder was stopped (its wall-clock stamps).
        during = sum(stopped_ns < msg.stamp_ns < continued_ns for msg in states)
        code, _, sim_log = rosproc.finish(sim, timeout=120)
        assert code == 0, sim_log
    finally:
        graph.close()
        if stalled:
            recorder.send_signal(signal.SIGCONT)
        for proc in (sim, module):
            rosproc.interrupt(proc)
        code, _, rec_log = rosproc.interrupt(recorder)
    # The stall must have outlasted the old depth, and stayed within the new one.
    assert OLD_DEPTH < during < CONTROL_DEPTH, (during, sim_log)
    assert code == 0, rec_log
    found = re.search(r'\(published (\d+), lost (\d+)\)', rec_log)
    assert found and int(found[2]) == 0, rec_log
    steps = int(re.search(r'steps=(\d+) ', sim_log)[1])
    recorded = [(msg.episode, msg.step) for _, type_name, _, msg in
                decoded_messages([tmp_path / 'bag']) if type_name == 'can_msgs/msg/StepReward']
    assert len(recorded) == steps == len(set(recorded)), (len(recorded), steps)

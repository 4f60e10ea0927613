"""
A lockstep graph whose recorder the caller stops (SIGSTOP) for a while.

The scenario of tests/test_lockstep_recording.py and can_bringup/benchmarks/bench_backlog.py.

Real processes: sim_node in lockstep on ``point_mass:reach`` (episodes of ``STEPS`` steps), one
attribute_node with a random base module, the recorder; a probe node in the caller's process
takes every state, so that the caller can count the steps published while the recorder was
stopped.
"""

import re
import signal
import time
from typing import Callable

from can_policy.offline.bag_transitions import decoded_messages
from modules_fixture import random_module
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

STEPS = 100
"""The episodes' time limit, control steps (an episode ends earlier at the target)."""
STALL_LIMIT_S = 20.0
"""The longest the recorder is held stopped while waiting for the stall's condition."""


def log_counts(sim_log: str, rec_log: str) -> dict:
    """Read sim_node's exit line (steps, holds, held s) and the recorder's (published, lost)."""
    steps = re.search(r'steps=(\d+) ', sim_log)
    holds = re.search(r'holds=(\d+) \(held ([\d.]+) s\)', sim_log)
    lost = re.search(r'\(published (\d+), lost (\d+)\)', rec_log)
    assert steps and holds and lost, (sim_log[-2000:], rec_log[-2000:])
    return {'steps': int(steps[1]), 'holds': int(holds[1]), 'held': float(holds[2]),
            'published': int(lost[1]), 'lost': int(lost[2])}


class StalledRun:
    """A lockstep graph (sim_node, a base module, the recorder) with a probe on the states."""

    def __init__(self, tmp_path, ns: str, episodes: int, *sim_params: str) -> None:
        self.tmp_path = tmp_path
        self.ns = ns
        base = random_module(tmp_path, 'point_mass', 'reach', 1)
        common = ['-r', f'__ns:={ns}']
        self.module = rosproc.start('can_policy', 'attribute_node', *common, '-r',
                                    '__node:=base', '-p', f'module:={base}', '-r',
                                    f'action_out:={ns}/action', log=str(tmp_path / 'base.log'))
        self.recorder = rosproc.start('can_bag', 'recorder', *common,
                                      '-p', f'output:={tmp_path / "bag"}',
                                      '-p', 'discovery_interval:=0.1',
                                      log=str(tmp_path / 'rec.log'))
        self.sim = rosproc.start('can_sim', 'sim_node', *common, '-p', 'task:=point_mass:reach',
                                 '-p', f'episode_steps:={STEPS}',
                                 '-p', f'max_episodes:={episodes}',
                                 '-p', 'min_subscribers:=3', '-p', 'scene_rate_hz:=0.0',
                                 *sim_params, log=str(tmp_path / 'sim.log'))
        self.graph = PrivateGraph()
        self.states: list = []
        self.stalled = False
        self.recorder_log: str | None = None

    def sim_log(self) -> str:
        return (self.tmp_path / 'sim.log').read_text()

    def since(self, stamp_ns: int, until_ns: int | None = None) -> int:
        """States sim_node published after ``stamp_ns`` (and before ``until_ns``)."""
        return sum(stamp_ns < msg.stamp_ns and (until_ns is None or msg.stamp_ns < until_ns)
                   for msg in self.states)

    def probe(self, steps: int) -> None:
        """Start the probe on the states (sim_node waits for it) and spin until ``steps`` came."""
        from can_msgs.msg import RobotState

        node = self.graph.add(rclpy.create_node('stall_probe', context=self.graph.context))
        # sim_node starts once the module, the recorder and this probe take its state, so this
        # probe sees every step. (It counted rewards before, a reader sim_node does not wait
        # for: matched late on a loaded machine, it saw its 20 steps when sim_node had only a
        # few left, and the stall then found no steps to run through.)
        node.create_subscription(RobotState, f'{self.ns}/state/robot', self.states.append, QOS)
        assert self.graph.spin_until(lambda: len(self.states) >= steps, timeout=60), \
            self.sim_log()

    def stall(self, until: Callable[[int], bool], what: str) -> int:
        """
        Stop the recorder once 20 steps ran, until ``until(stopped_ns)``; return its steps.

        Returns the steps sim_node published while the recorder was stopped (their wall-clock
        stamps), then runs the graph to its end.
        """
        self.probe(20)
        self.recorder.send_signal(signal.SIGSTOP)
        self.stalled = True
        stopped_ns = time.time_ns()
        assert self.graph.spin_until(lambda: until(stopped_ns), timeout=STALL_LIMIT_S), \
            f'{what} did not happen in {STALL_LIMIT_S} s with the recorder stopped: ' \
            f'{self.since(stopped_ns)} steps since the stop, {len(self.states)} in all, ' \
            f'sim_node {"running" if self.sim.poll() is None else f"exited {self.sim.poll()}"};' \
            ' ' + self.sim_log()[-2000:]
        continued_ns = time.time_ns()
        self.recorder.send_signal(signal.SIGCONT)
        self.stalled = False
        return self.since(stopped_ns, continued_ns)

    def finish(self) -> tuple[str, str]:
        """Let sim_node end, stop the rest; return sim_node's and the recorder's logs."""
        code, _, sim_log = rosproc.finish(self.sim, timeout=120)
        assert code == 0, sim_log
        return sim_log, self.close()

    def close(self) -> str:
        """Stop every process (the recorder resumed first), once; return the recorder's log."""
        if self.recorder_log is None:
            self.graph.close()
            if self.stalled:
                self.recorder.send_signal(signal.SIGCONT)
            for proc in (self.sim, self.module):
                rosproc.interrupt(proc)
            code, _, self.recorder_log = rosproc.interrupt(self.recorder)
            assert code == 0, self.recorder_log
        return self.recorder_log

    def recorded_rewards(self) -> list:
        """Return the StepReward messages in the bag, in the order recorded."""
        return [msg for _, type_name, _, msg in decoded_messages([self.tmp_path / 'bag'])
                if type_name == 'can_msgs/msg/StepReward']

    def assert_every_step_recorded(self, sim_log: str, rec_log: str) -> int:
        """Check that the recorder lost nothing and the bag holds each step once; return them."""
        counts = log_counts(sim_log, rec_log)
        assert counts['lost'] == 0, rec_log
        steps = counts['steps']
        recorded = [(msg.episode, msg.step) for msg in self.recorded_rewards()]
        assert len(recorded) == steps == len(set(recorded)), (len(recorded), steps)
        return steps

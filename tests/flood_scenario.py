"""
Flood an action topic of a healthy chain with bad messages and count the steps it costs.

Used by tests/test_flood.py (generous bounds) and can_bringup/benchmarks/bench_flood.py (the
figures in the README). The graph, each node its own process, in namespace ``/flood``: sim_node
(lockstep or realtime), the shipped ``point_mass_base`` and ``point_mass_obstacle`` modules
(base -> ``/flood/base/action`` -> obstacle_0 -> ``/flood/action`` -> sim_node). Once the chain
runs with no fallback, a separate flooder process (tests/flooder.py) publishes bad Actions on
each target topic: ``sim`` floods sim_node's action topic, ``upstream`` the obstacle module's
upstream (both at once when both are asked for). The report holds the steps and fallbacks
before and during the flood, what the flooder sent and what the flooded node counted as
rejected, and, with ``far_ahead``, how many single messages for a step 1000 ahead cost the step
in progress. With ``hold_up`` (node, seconds), that node's process is stopped (SIGSTOP) for
that long, one second into the flood, as a busy machine can hold a process up.
"""

import dataclasses
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

from can_msgs.msg import Action, RobotState, StepReward
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

NS = '/flood'
TASK = 'point_mass:reach+obstacle'
RATE_HZ = 50.0
"""sim_node's rate in realtime mode, Hz."""
TOPICS = {'sim': f'{NS}/action', 'upstream': f'{NS}/base/action'}
"""Flooded topic of each target."""
FLOODER = pathlib.Path(__file__).resolve().with_name('flooder.py')


@dataclasses.dataclass
class FloodReport:
    """What one flood cost."""

    mode: str
    targets: tuple
    kind: str
    rate: float
    """Flood rate asked for, messages/s."""
    baseline_steps: int = 0
    baseline_fallbacks: int = 0
    baseline_seconds: float = 0.0
    steps: int = 0
    """Steps that ran while the flood lasted."""
    fallbacks: int = 0
    """Of those, steps that fell back."""
    seconds: float = 0.0
    sent: dict = dataclasses.field(default_factory=dict)
    """Messages each target's flooder published."""
    counted: dict = dataclasses.field(default_factory=dict)
    """Messages each target's node counted as rejected (its exit summary)."""
    far_ahead: int = 0
    """Single far-ahead messages sent."""
    far_ahead_lost: int = 0
    """Of those, how many made the step in progress fall back."""
    held_up: float = 0.0
    """How long the ``hold_up`` node was stopped, s (0: none)."""
    summaries: dict = dataclasses.field(default_factory=dict)
    """Each flooded node's exit summary line, by target."""

    @property
    def sent_rate(self) -> float:
        """Flood rate reached per target, messages/s."""
        return min(self.sent.values()) / self.seconds if self.seconds else 0.0

    @property
    def lost_fraction(self) -> float:
        """Fraction of the steps during the flood that fell back."""
        return self.fallbacks / max(1, self.steps)


def _start_module(workdir, module, instance, name, action_in, action_out):
    remaps = ['-r', f'action_in:={action_in}'] if action_in else []
    return rosproc.start('can_policy', 'attribute_node', '-r', f'__ns:={NS}',
                         '-r', f'__node:={name}', '-p', f'module:={module}',
                         '-p', f'instance:={instance}', '-r', f'action_out:={action_out}',
                         *remaps, log=str(workdir / f'{name}.log'))


def _stop(proc: subprocess.Popen) -> str:
    """Stop a node with SIGINT; return its log (its output)."""
    code, out, err = rosproc.finish(_interrupt(proc), timeout=20)
    return out + err


def _interrupt(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return proc


def summary_line(log: str, name: str) -> str:
    """Return the ``name: k=v ...`` counters line a node prints when it stops ('' if none)."""
    lines = [line for line in log.splitlines() if line.startswith(f'{name}: ')]
    return lines[-1] if lines else ''


def counter(line: str, key: str) -> int:
    """Return counter ``key`` of a summary line (0 when absent)."""
    found = re.search(rf'\b{key}=(\d+)', line)
    return int(found.group(1)) if found else 0


def run(workdir: pathlib.Path, mode: str, targets: tuple, kind: str = 'wrong_step',
        rate: float = 2500.0, duration: float = 10.0, baseline: float = 3.0,
        far_ahead: int = 0, action_timeout: float = 1.0,
        hold_up: tuple[str, float] | None = None) -> FloodReport:
    """Run one flood; return the report (nodes' logs are left in ``workdir``, made if need be)."""
    workdir.mkdir(parents=True, exist_ok=True)
    report = FloodReport(mode, tuple(targets), kind, rate)
    procs: dict[str, subprocess.Popen] = {}
    graph = PrivateGraph()
    try:
        probe = graph.add(rclpy.create_node('flood_probe', context=graph.context))
        rewards: list[StepReward] = []
        states: list[RobotState] = []
        probe.create_subscription(StepReward, f'{NS}/reward', rewards.append, QOS)
        probe.create_subscription(RobotState, f'{NS}/state/robot',
                                  lambda m: None if m.final else states.append(m), QOS)
        upstream_pub = probe.create_publisher(Action, TOPICS['upstream'], QOS)
        procs['base'] = _start_module(workdir, 'point_mass_base', 'reach', 'base', '',
                                      TOPICS['upstream'])
        procs['obstacle'] = _start_module(workdir, 'point_mass_obstacle', 'obstacle_0',
                                          'obstacle_0', TOPICS['upstream'], TOPICS['sim'])
        procs['sim'] = rosproc.start(
            'can_sim', 'sim_node', '-r', f'__ns:={NS}', '-p', f'task:={TASK}',
            '-p', f'mode:={mode}', '-p', f'rate_hz:={RATE_HZ}', '-p', 'min_subscribers:=3',
            '-p', f'action_timeout:={action_timeout}', log=str(workdir / 'sim.log'))

        # Healthy first: 20 steps in a row answered.
        def healthy():
            return len(rewards) >= 20 and not any(r.fallback for r in rewards[-20:])
        assert graph.spin_until(healthy, timeout=90), logs(workdir)
        start = len(rewards)
        t0 = time.monotonic()
        graph.spin_until(lambda: False, timeout=baseline)
        report.baseline_seconds = time.monotonic() - t0
        report.baseline_steps = len(rewards) - start
        report.baseline_fallbacks = sum(r.fallback for r in rewards[start:])

        flooders = {}
        for target in targets:
            flooders[target] = procs[f'flooder_{target}'] = subprocess.Popen(
                [sys.executable, str(FLOODER), '--topic', TOPICS[target],
                 '--state', f'{NS}/state/robot', '--kind', kind, '--rate', str(rate),
                 '--duration', str(duration)],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ)
        for flooder in flooders.values():  # each waits for its match, then says 'ready'
            ready = flooder.stdout.readline()
            assert ready.strip() == 'ready', ready + flooder.stdout.read()
        start = len(rewards)
        if hold_up is not None:
            name, seconds = hold_up
            graph.spin_until(lambda: False, timeout=1.0)
            held = time.monotonic()
            procs[name].send_signal(signal.SIGSTOP)
            try:
                graph.spin_until(lambda: False, timeout=seconds)
            finally:
                procs[name].send_signal(signal.SIGCONT)
            report.held_up = time.monotonic() - held
        graph.spin_until(lambda: all(f.poll() is not None for f in flooders.values()),
                         timeout=duration + 60)
        # The flooders' tail: the last second they spin without sending.
        end = min(r.stamp_ns for r in rewards[start:]) + int(duration * 1e9) \
            if len(rewards) > start else 0
        window = [r for r in rewards[start:] if r.stamp_ns <= end]
        report.steps = len(window)
        report.fallbacks = sum(r.fallback for r in window)
        for target, flooder in flooders.items():
            out = flooder.stdout.read()
            found = re.search(r'sent=(\d+) failed=\d+ elapsed=([\d.]+)', out)
            assert found, out
            report.sent[target] = int(found.group(1))
            report.seconds = float(found.group(2))

        for _ in range(far_ahead):
            graph.spin_until(lambda: False, timeout=0.3)
            current = states[-1]
            upstream_pub.publish(Action(
                episode=current.episode, step=current.step + 1000, module='far_ahead',
                weight=1.0, action=[0.1, -0.1]))
            report.far_ahead += 1
            key = (current.episode, current.step)
            graph.spin_until(lambda: any((r.episode, r.step) == key for r in rewards[-50:]),
                             timeout=action_timeout + 10)
            answered = [r for r in rewards[-50:] if (r.episode, r.step) == key]
            report.far_ahead_lost += bool(answered and answered[-1].fallback)
        node_of = {'sim': 'sim', 'upstream': 'obstacle'}
        for name in ('sim', 'obstacle', 'base'):
            text = _stop(procs.pop(name))
            for target in targets:
                if node_of[target] == name:
                    report.summaries[target] = summary_line(
                        text, 'sim_node' if name == 'sim' else 'attribute_node')
                    report.counted[target] = counter(report.summaries[target], 'rejected')
        if 'upstream' in report.counted:  # the single far-ahead messages were refused too
            report.counted['upstream'] -= report.far_ahead
        return report
    finally:
        for proc in procs.values():
            _interrupt(proc)
            try:
                proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
        graph.close()


def logs(workdir: pathlib.Path) -> str:
    """Return the tail of every node's log, for an assertion message."""
    return '\n'.join(f'--- {p.name}\n' + p.read_text()[-1500:]
                     for p in sorted(workdir.glob('*.log')))

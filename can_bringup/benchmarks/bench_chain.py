"""
Latency and sustainable rate of the cascade as a chain of topics, next to a raw rclpy hop.

For a chain of 1 to 5 modules (the base, then up to four attribute modules, each an
attribute_node process; random weights: the network size is the shipped one's) it measures

- the end-to-end latency from sim_node publishing the state of step k to the final action of
  step k arriving (lockstep, so each step waits for the chain): median and p99, from the
  Action's ``state_stamp_ns`` and the receive time, on this machine's wall clock;
- a raw rclpy publish/subscribe hop between two processes, with the same message type, in the
  same run;
- the highest control rate (realtime mode) each depth sustains with no fallback for
  ``--duration`` s (the issue asks for 60 s), trying ``--rates`` in order;
- at 50 Hz with four attribute modules, the recorder's count of published against recorded
  messages.

Run it inside the environment, DDS on loopback:

    ./can-env --isolated python can_bringup/benchmarks/bench_chain.py --duration 60
"""

import argparse
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

from can_msgs.msg import Action, RobotState, StepReward  # noqa: E402
from modules_fixture import random_module  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
import rosproc  # noqa: E402
from scripted import PrivateGraph, QOS  # noqa: E402

TASK = 'point_mass:reach+obstacle+door+speed_limit+force'
KINDS = ('obstacle', 'door', 'speed_limit', 'force')
INSTANCES = ('reach', 'obstacle_0', 'door_0', 'speed_limit_0', 'force_0')

HOP_SUBSCRIBER = """
import sys, time, rclpy
from can_msgs.msg import RobotState
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('hop_sub')
n = int(sys.argv[1]); lat = []
node.create_subscription(RobotState, '/bench/hop',
                         lambda m: lat.append(time.time_ns() - m.stamp_ns),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 120
while len(lat) < n and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print(' '.join(str(x) for x in lat), flush=True)
"""


def _quantiles(ns: list) -> str:
    ms = np.asarray(ns, dtype=float) * 1e-6
    return f'median {np.median(ms):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms (n={len(ms)})'


def raw_hop(count: int) -> list:
    """Latencies of ``count`` RobotState messages from this process to a subscriber process."""
    sub = subprocess.Popen([sys.executable, '-c', HOP_SUBSCRIBER, str(count)],
                           stdout=subprocess.PIPE, text=True)
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('hop_pub', context=graph.context))
        pub = node.create_publisher(RobotState, '/bench/hop', QOS)
        assert graph.spin_until(lambda: pub.get_subscription_count() == 1, timeout=60)
        graph.spin_until(lambda: False, timeout=1.0)
        msg = RobotState(robot='point_mass', joint_names=['root_x', 'root_y'],
                         joint_positions=[0.1, 0.2], joint_velocities=[0.0, 0.0])
        for k in range(count):
            msg.step = k
            msg.stamp_ns = time.time_ns()
            pub.publish(msg)
            graph.spin_until(lambda: False, timeout=0.005)
        out, _ = sub.communicate(timeout=60)
    finally:
        graph.close()
    return [int(x) for x in out.split()]


class Chain:
    """sim_node and ``depth`` module processes (plus, optionally, a recorder)."""

    def __init__(self, workdir: pathlib.Path, depth: int, sim_params: list,
                 record: bool = False) -> None:
        self.procs = []
        self.graph = PrivateGraph()
        self.node = self.graph.add(rclpy.create_node('chain_probe', context=self.graph.context))
        self.finals: list = []
        self.rewards: list = []
        self.node.create_subscription(
            Action, '/bench/action', lambda m: self.finals.append((time.time_ns(), m)), QOS)
        self.node.create_subscription(StepReward, '/bench/reward', self.rewards.append, QOS)
        topics = [f'/bench/{inst}/action' for inst in INSTANCES[:depth]]
        topics[-1] = '/bench/action'
        for i in range(depth):
            kind = 'reach' if i == 0 else KINDS[i - 1]
            path = random_module(workdir, 'point_mass', kind, seed=i)
            args = ['-r', '__ns:=/bench', '-r', f'__node:=m{i}', '-p', f'module:={path}',
                    '-p', f'instance:={INSTANCES[i]}', '-r', f'action_out:={topics[i]}']
            if i:
                args += ['-r', f'action_in:={topics[i - 1]}']
            self.procs.append(rosproc.start('can_policy', 'attribute_node', *args,
                                            log=str(workdir / f'm{i}.log')))
        subscribers = depth  # state/robot subscribers: the modules (and the recorder)
        if record:
            self.recorder = rosproc.start(
                'can_bag', 'recorder', '-r', '__ns:=/bench', '-p',
                f'output:={workdir / "bag"}', log=str(workdir / 'recorder.log'))
            self.procs.append(self.recorder)
            subscribers += 1
        assert self.graph.spin_until(
            lambda: self.node.count_publishers('/bench/action') >= 1, timeout=60)
        self.sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/bench',
                                 '-p', f'task:={TASK}', '-p', f'min_subscribers:={subscribers}',
                                 '-p', 'start_delay:=1.0', *sim_params,
                                 log=str(workdir / 'sim.log'))
        self.procs.append(self.sim)

    def spin(self, seconds: float) -> None:
        """Spin the probe for ``seconds``."""
        self.graph.spin_until(lambda: self.sim.poll() is not None, timeout=seconds)

    def close(self) -> str:
        """Stop every process (SIGINT); return the sim's log."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        logs = ''
        for proc in self.procs:
            _, _, log = rosproc.finish(proc, timeout=20)
            if proc is self.sim:
                logs = log
        self.graph.close()
        return logs


def latency(workdir: pathlib.Path, depth: int, steps: int) -> list:
    """End-to-end latencies (ns) of ``steps`` lockstep steps with ``depth`` modules."""
    chain = Chain(workdir, depth, ['-p', 'mode:=lockstep', '-p', 'max_episodes:=1',
                                   '-p', f'episode_steps:={steps}'])
    try:
        chain.graph.spin_until(lambda: chain.sim.poll() is not None, timeout=600)
    finally:
        chain.close()
    return [recv - m.state_stamp_ns for recv, m in chain.finals[5:]]


def sustains(workdir: pathlib.Path, depth: int, rate: float, duration: float) -> tuple:
    """Run ``depth`` modules in realtime at ``rate`` Hz; return (steps, fallbacks)."""
    chain = Chain(workdir, depth, ['-p', 'mode:=realtime', '-p', f'rate_hz:={rate}',
                                   '-p', 'episode_steps:=100000'])
    try:
        assert chain.graph.spin_until(lambda: len(chain.rewards) > 0, timeout=60)
        chain.spin(2.0)  # let the chain warm up
        start = len(chain.rewards)
        chain.spin(duration)
        window = chain.rewards[start:]
    finally:
        chain.close()
    return len(window), sum(r.fallback for r in window)


def recording(workdir: pathlib.Path, seconds: float) -> str:
    """Four attribute modules at 50 Hz with the recorder; return its closing line."""
    chain = Chain(workdir, 5, ['-p', 'mode:=realtime', '-p', 'rate_hz:=50.0',
                               '-p', 'episode_steps:=100000'], record=True)
    try:
        assert chain.graph.spin_until(lambda: len(chain.rewards) > 0, timeout=60)
        chain.spin(seconds)
        fallbacks = sum(r.fallback for r in chain.rewards)
    finally:
        chain.close()
    closing = [line for line in (workdir / 'recorder.log').read_text().splitlines()
               if line.startswith('recorder:')]
    return f'{closing[-1] if closing else "(no closing line)"}; fallbacks {fallbacks}'


def main() -> int:
    """Run every measurement and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--steps', type=int, default=500, help='lockstep steps per depth')
    parser.add_argument('--duration', type=float, default=60.0, help='s per realtime rate')
    parser.add_argument('--rates', type=float, nargs='+', default=[50, 100, 200, 400])
    parser.add_argument('--max-depth', type=int, default=5)
    parser.add_argument('--skip-rates', action='store_true')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        print(f'raw rclpy hop (RobotState, 2 processes): {_quantiles(raw_hop(args.steps))}',
              flush=True)
        for depth in range(1, args.max_depth + 1):
            work = root / f'lat{depth}'
            work.mkdir()
            print(f'{depth} module(s), state -> final action: '
                  f'{_quantiles(latency(work, depth, args.steps))}', flush=True)
        if not args.skip_rates:
            for depth in range(1, args.max_depth + 1):
                best = None
                for rate in args.rates:
                    work = root / f'rate{depth}_{int(rate)}'
                    work.mkdir()
                    steps, fallbacks = sustains(work, depth, rate, args.duration)
                    print(f'  {depth} module(s) at {rate:g} Hz for {args.duration:g} s: '
                          f'{steps} steps, {fallbacks} fallbacks', flush=True)
                    if fallbacks:
                        break
                    best = rate
                print(f'{depth} module(s): highest rate with no fallback: {best} Hz', flush=True)
        work = root / 'record'
        work.mkdir()
        print(f'recorder, 4 attribute modules at 50 Hz for 20 s: {recording(work, 20.0)}',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Latency and realtime rate of the cascade as a chain of topics, beside a raw rclpy hop (issue 17).

For a chain of 1 to 5 modules (the base, then up to four attribute modules, each an
attribute_node process; random weights, the network size is the shipped one's) it measures,
``--runs`` times:

- a raw rclpy publish/subscribe hop between two processes (RobotState), the subscriber spun
  by the default executor (``rclpy.spin_once``, the issue's baseline) and by the
  EventsExecutor the nodes run;
- the end-to-end latency from sim_node publishing the state of step k to the final action of
  step k arriving at a probe (lockstep, so each step waits for the chain), from the Action's
  ``state_stamp_ns`` and the receive time on this machine's clock; the per-module hop is the
  least-squares slope of the median over the depths.

Then, realtime, the base, four attribute modules and the recorder:

- at ``--rate`` Hz (200) for ``--duration`` s on the machine as it is;
- at ``--loaded-rate`` Hz (100) for ``--duration`` s beside ``--hogs`` CPU-bound processes
  (``while True: pass`` at nice 0 under the default policy, one per core by default: harder
  than a training run at nice 19).

``--realtime-runs`` pairs of them (1). Each realtime run reports fallbacks, sim_node's late
(re-phased) ticks, the spacing of the steps (bursts: three steps within one period) and the
recorder's count. Every figure is printed beside the 1-minute load average, and the summary
sets them beside the issue's targets. ``--sched-fifo PRIO`` (and ``--cpus``) run every
process of the control path, the probe and the raw hop's processes alike, under SCHED_FIFO
through ``CAN_SCHED_FIFO`` / ``CAN_CPUS`` (:mod:`can_ros.realtime`): sim_node one above the
base, module i i below it (``--flat``: all at PRIO), the recorder ten below; the hogs stay
under the default policy.

With ``--composed`` both realtime runs are repeated with sim_node and the five modules in one
``composed`` process on one EventsExecutor (ROS composition, the documented option beside a
process per node; the recorder stays a process of its own), and the lockstep latency of the
deepest chain is measured composed too. ``--intra-process`` does the same once more with the
composed process handing messages between its nodes directly (``composed --intra-process``,
:mod:`can_ros.intra`; every topic still reaches the recorder and the probe through the
middleware; the composed latency's probe is a node of that process, handed what sim_node is).

    ./can-env --isolated python can_bringup/benchmarks/bench_chain.py --sched-fifo 50 --composed
    ./can-env --isolated python can_bringup/benchmarks/bench_chain.py --sched-fifo 50 \
        --composed --intra-process

``--realtime-only LAYOUT`` keeps the realtime runs of one layout (``--runs 0
--realtime-runs 3 --intra-process --realtime-only intra``: three of the in-process layout,
the issue's "medians over 3 runs", in 7 minutes).
"""

import argparse
import multiprocessing
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, NamedTuple

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

from can_bringup.graph import action_topic  # noqa: E402
from can_msgs.msg import Action, RobotState, StepReward  # noqa: E402
from can_ros import realtime  # noqa: E402
from modules_fixture import random_module  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
import rosproc  # noqa: E402
from scripted import QOS  # noqa: E402

TASK = 'point_mass:reach+obstacle+door+speed_limit+force'
KINDS = ('obstacle', 'door', 'speed_limit', 'force')
INSTANCES = ('reach', 'obstacle_0', 'door_0', 'speed_limit_0', 'force_0')
HOP_TARGET = 1.5
"""Per-module hop <= this times the raw hop."""
LATENCY_TARGET_MS = 3.0
"""5-module state -> final action median, ms."""
LOADED_TARGET = 0.005
RATE_HELD = 0.99
"""A realtime run holds its rate when it takes at least this share of rate x duration steps: a
late tick re-phases the timer (no catch-up), so an overloaded loop shows as a lower rate with
few fallbacks, which is not holding 200 Hz either."""
"""Fallback fraction allowed at the loaded rate."""
RECORDER_BELOW = 10
"""The recorder's SCHED_FIFO priority is this much below the chain's (0 at most: default)."""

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
if sys.argv[2] == 'events':
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)
    spin = lambda: executor.spin_once(timeout_sec=0.1)
else:
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.1)
deadline = time.monotonic() + 120
while len(lat) < n and time.monotonic() < deadline:
    spin()
print(' '.join(str(x) for x in lat), flush=True)
"""

HOG = 'while True:\n    pass\n'


def load() -> str:
    """Return the 1-minute load average as text."""
    return f'load {os.getloadavg()[0]:.2f}'


class Quantiles(NamedTuple):
    """Median and p99 of a latency sample, ms."""

    median: float
    p99: float
    n: int

    @classmethod
    def of(cls, ns: list) -> 'Quantiles':
        """Quantiles of latencies in ns."""
        ms = np.asarray(ns, dtype=float) * 1e-6
        return cls(float(np.median(ms)), float(np.percentile(ms, 99)), len(ms))

    def __str__(self) -> str:
        return f'median {self.median:.3f} ms, p99 {self.p99:.3f} ms (n={self.n})'


class Probe:
    """A private context whose nodes an EventsExecutor spins, as the CAN nodes are spun."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.node = rclpy.create_node('chain_probe', context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()`` holds or ``timeout`` s pass; return whether it held."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def raw_hop(count: int, executor: str) -> list:
    """Latencies of ``count`` RobotState messages from this process to a subscriber process."""
    sub = subprocess.Popen([sys.executable, '-c', HOP_SUBSCRIBER, str(count), executor],
                           stdout=subprocess.PIPE, text=True)
    probe = Probe()
    try:
        pub = probe.node.create_publisher(RobotState, '/bench/hop', QOS)
        assert probe.spin_until(lambda: pub.get_subscription_count() == 1, timeout=60)
        probe.spin_until(lambda: False, timeout=1.0)
        msg = RobotState(robot='point_mass', joint_names=['root_x', 'root_y'],
                         joint_positions=[0.1, 0.2], joint_velocities=[0.0, 0.0])
        for k in range(count):
            msg.step = k
            msg.stamp_ns = time.time_ns()
            pub.publish(msg)
            probe.spin_until(lambda: False, timeout=0.005)
        out, _ = sub.communicate(timeout=60)
    finally:
        probe.close()
    return [int(x) for x in out.split()]


LADDER = [1]
"""Priority step along the chain (``--flat``: 0): sim_node one above the base, module i
``i`` below it, so that the module whose upstream action just came runs before the later
modules' work on the states, which is not on the path yet."""


def priority_env(offset: int) -> dict:
    """Return the environment with ``CAN_SCHED_FIFO`` moved by ``offset`` (kept >= 1)."""
    priority = int(os.environ.get(realtime.PRIORITY_VARIABLE, '0') or 0)
    moved = max(1, priority + offset) if priority else 0
    return dict(os.environ, **{realtime.PRIORITY_VARIABLE: str(moved)})


class Chain:
    """sim_node and ``depth`` module processes (plus, optionally, a recorder)."""

    def __init__(self, workdir: pathlib.Path, depth: int, sim_params: list,
                 record: bool = False, composed: bool = False, intra: bool = False) -> None:
        self.workdir = workdir
        self.procs = []
        self.probe = Probe()
        self.finals: list = []
        self.rewards: list = []
        final = (action_topic('/bench', INSTANCES[depth - 1]) if composed else '/bench/action')
        self.probe.node.create_subscription(
            Action, final, lambda m: self.finals.append((time.time_ns(), m)), QOS)
        self.probe.node.create_subscription(StepReward, '/bench/reward', self.rewards.append,
                                            QOS)
        if composed:
            self._start_composed(depth, sim_params, record, intra)
            return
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
                                            log=str(workdir / f'm{i}.log'),
                                            env=priority_env(-i * LADDER[0]),
                                            preexec_fn=_default_policy))
        subscribers = depth + self._start_recorder(record)  # state/robot subscribers
        assert self.probe.spin_until(
            lambda: self.probe.node.count_publishers('/bench/action') >= 1, timeout=60)
        self.sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/bench',
                                 '-p', f'task:={TASK}', '-p', f'min_subscribers:={subscribers}',
                                 '-p', 'start_delay:=1.0', *sim_params,
                                 log=str(workdir / 'sim.log'), env=priority_env(LADDER[0]),
                                 preexec_fn=_default_policy)
        self.procs.append(self.sim)

    def _start_recorder(self, record: bool) -> int:
        """Start the recorder if ``record``; return how many state subscribers that adds."""
        if not record:
            return 0
        # The recorder is off the control path: below the chain, so that its ~2800
        # messages/s at 200 Hz never delay a module's answer.
        self.procs.append(rosproc.start(
            'can_bag', 'recorder', '-r', '__ns:=/bench', '-p',
            f'output:={self.workdir / "bag"}', log=str(self.workdir / 'recorder.log'),
            env=priority_env(-RECORDER_BELOW), preexec_fn=_default_policy))
        return 1

    def _start_composed(self, depth: int, sim_params: list, record: bool,
                        intra: bool) -> None:
        """
        Start sim_node and the modules in one ``composed`` process (EventsExecutor).

        The recorder stays a process of its own (its raw subscriptions need the
        SingleThreadedExecutor, which would spin the whole chain), below the chain's priority.
        """
        subscribers = depth + self._start_recorder(record)
        instances = INSTANCES[:depth]
        modules = [f'{inst}={random_module(self.workdir, "point_mass", kind, seed=i)}'
                   for i, (inst, kind) in enumerate(zip(instances, ('reach',) + KINDS))]
        params = [p for p in sim_params if p != '-p'] + [
            f'min_subscribers:={subscribers}', 'start_delay:=1.0']
        cmd = [rosproc.executable('can_bringup', 'composed'), '--namespace', '/bench',
               '--task', 'point_mass:' + '+'.join(('reach',) + KINDS[:depth - 1]),
               '--modules', *modules, *(arg for p in params for arg in ('--sim-param', p))]
        if intra:
            cmd.append('--intra-process')
        with open(self.workdir / 'sim.log', 'w') as log:
            self.sim = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True,
                                        env=priority_env(LADDER[0]),
                                        preexec_fn=_default_policy)
        self.procs.append(self.sim)

    def spin(self, seconds: float) -> None:
        """Spin the probe for ``seconds`` (less if sim_node ends)."""
        self.probe.spin_until(lambda: self.sim.poll() is not None, timeout=seconds)

    def close(self) -> dict:
        """Stop every process (SIGINT); return the closing lines of sim_node and the recorder."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs:
            rosproc.finish(proc, timeout=20)
        self.probe.close()
        lines = {}
        for name in ('sim', 'recorder'):
            log = self.workdir / f'{name}.log'
            if log.exists():
                found = [line for line in log.read_text().splitlines()
                         if line.startswith(('sim_node: steps=', 'composed: steps=',
                                             'recorder: wrote'))]
                lines[name] = found[-1] if found else '(no closing line)'
        return lines


def latency(workdir: pathlib.Path, depth: int, steps: int) -> list:
    """End-to-end latencies (ns) of ``steps`` lockstep steps with ``depth`` modules."""
    chain = Chain(workdir, depth, ['-p', 'mode:=lockstep', '-p', 'max_episodes:=1',
                                   '-p', f'episode_steps:={steps}'])
    try:
        chain.probe.spin_until(lambda: chain.sim.poll() is not None, timeout=600)
    finally:
        chain.close()
    return [recv - m.state_stamp_ns for recv, m in chain.finals[5:]]


def composed_latency(workdir: pathlib.Path, depth: int, steps: int,
                     intra_process: bool = False) -> list:
    """
    As :func:`latency`, with sim_node, the modules and the probe in one process.

    That process is a child of the bench (spawned; its scheduling inherited), which ends
    when the run is done: run here, the graph left threads behind after its close, and twice
    the bench then spun at 137 % CPU under SCHED_FIFO with no child process, for 20 minutes.
    """
    with multiprocessing.get_context('spawn').Pool(1) as pool:
        job = pool.apply_async(_composed_latency_here, (workdir, depth, steps, intra_process))
        try:
            return job.get(timeout=COMPOSED_TIMEOUT_S)
        except multiprocessing.TimeoutError:
            raise RuntimeError(f'the composed latency run ({depth} modules, {steps} steps) '
                               f'did not finish in {COMPOSED_TIMEOUT_S} s') from None


COMPOSED_TIMEOUT_S = 900


def _composed_latency_here(workdir: pathlib.Path, depth: int, steps: int,
                           intra_process: bool) -> list:
    """:func:`composed_latency`'s run, in the process that calls it."""
    from can_bringup.composed import ComposedGraph
    from can_bringup.graph import cascade
    instances = INSTANCES[:depth]
    modules = {inst: str(random_module(workdir, 'point_mass', kind, seed=i))
               for i, (inst, kind) in enumerate(zip(instances, ('reach',) + KINDS))}
    task = 'point_mass:' + '+'.join(('reach',) + KINDS[:depth - 1])
    graph = cascade(task, modules, '/composed', recorder=False,
                    sim={'mode': 'lockstep', 'max_episodes': 1, 'episode_steps': steps,
                         'start_delay': 0.5})
    composed = ComposedGraph(graph, intra_process=intra_process)
    finals = []
    try:
        probe = composed.add_probe('chain_probe')
        probe.create_subscription(Action, graph.action_topic(instances[-1]),
                                  lambda m: finals.append(time.time_ns() - m.state_stamp_ns),
                                  QOS)
        assert composed.run(timeout=600), composed.sim.summary()
    finally:
        composed.close()
    return finals[5:]


class Realtime(NamedTuple):
    """One realtime run: what sim_node stepped and how."""

    rate: float
    steps: int
    fallbacks: int
    spacing: Quantiles
    """Spacing of consecutive steps (their StepReward stamps), ms."""
    close: int
    """Consecutive steps closer than half a period (a hold-up between a tick and its
    publication shortens the gap to the next, on-time one)."""
    bursts: int
    """Three steps within one period: a timer catching up."""
    chain: Quantiles
    """State -> final action at the probe, ms."""
    worst: float
    """The slowest state -> final action, ms."""
    closing: dict
    load: str

    def __str__(self) -> str:
        share = self.fallbacks / max(self.steps, 1)
        return (f'{self.steps} steps, {self.fallbacks} fallbacks ({100 * share:.2f} %); step '
                f'spacing {self.spacing}, {self.close} closer than half a period, '
                f'{self.bursts} bursts (3 steps in one period); state -> '
                f'final action {self.chain}, slowest {self.worst:.3f} ms; '
                f'{self.closing.get("sim", "")}; {self.closing.get("recorder", "")} '
                f'[{self.load}]')


def run_realtime(workdir: pathlib.Path, rate: float, duration: float, hogs: int,
                 composed: bool = False, intra: bool = False) -> Realtime:
    """
    Run the base, 4 attribute modules and the recorder at ``rate`` Hz for ``duration`` s.

    ``composed``: sim_node and the modules in one process, the recorder in another;
    ``intra``: that process hands messages between its nodes directly (can_ros.intra).
    """
    chain = Chain(workdir, 5, ['-p', 'mode:=realtime', '-p', f'rate_hz:={rate}',
                               '-p', 'episode_steps:=1000000'], record=True,
                  composed=composed, intra=intra)
    hog_procs = []
    try:
        assert chain.probe.spin_until(lambda: len(chain.rewards) > 0, timeout=60)
        hog_procs = [subprocess.Popen([sys.executable, '-c', HOG], preexec_fn=_default_policy)
                     for _ in range(hogs)]
        chain.spin(3.0)  # warm up (and let the hogs take their share)
        start = len(chain.rewards)
        chain.spin(duration)
        window = chain.rewards[start:]
        first = window[0].step if window else 0
        lat = [recv - m.state_stamp_ns for recv, m in chain.finals if m.step >= first]
        figure_load = load()
    finally:
        for hog in hog_procs:
            hog.kill()
            hog.wait()
        closing = chain.close()
    stamps = np.asarray([r.stamp_ns for r in window], dtype=np.int64)
    gaps = np.diff(stamps)
    return Realtime(rate, len(window), sum(r.fallback for r in window), Quantiles.of(gaps),
                    int(np.sum(gaps < 0.5e9 / rate)),
                    int(np.sum(gaps[1:] + gaps[:-1] < 1e9 / rate)),
                    Quantiles.of(lat),
                    float(max(lat, default=0)) * 1e-6, closing, figure_load)


def _default_policy() -> None:
    """
    In a child: back to SCHED_OTHER on every CPU, whatever the bench runs under.

    A node process then takes what ``CAN_SCHED_FIFO`` / ``CAN_CPUS`` ask for itself, as it
    would started from a shell; a hog stays under the default policy.
    """
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.sched_setaffinity(0, range(os.cpu_count() or 1))


def slope(depths: list, medians: list) -> float:
    """Least-squares slope of the median latency over the depth: the per-module hop, ms."""
    return float(np.polyfit(np.asarray(depths, float), np.asarray(medians, float), 1)[0])


def verdict(ok: bool) -> str:
    """Return 'met' or 'NOT met'."""
    return 'met' if ok else 'NOT met'


def main() -> int:
    """Run every measurement and print the figures beside the targets."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--steps', type=int, default=300, help='lockstep steps per depth')
    parser.add_argument('--runs', type=int, default=3, help='latency runs')
    parser.add_argument('--duration', type=float, default=60.0, help='s per realtime run')
    parser.add_argument('--rate', type=float, default=200.0, help='realtime rate, Hz')
    parser.add_argument('--loaded-rate', type=float, default=100.0,
                        help='realtime rate beside the hogs, Hz')
    parser.add_argument('--hogs', type=int, default=os.cpu_count() or 1,
                        help='CPU-bound processes in the loaded run')
    parser.add_argument('--max-depth', type=int, default=5)
    parser.add_argument('--sched-fifo', type=int, default=0, metavar='PRIO',
                        help='SCHED_FIFO priority of the control path (0: default policy)')
    parser.add_argument('--cpus', default='', help='CPU list of the control path (taskset -c)')
    parser.add_argument('--realtime-runs', type=int, default=1,
                        help='realtime runs of each kind (0: none)')
    parser.add_argument('--flat', action='store_true',
                        help='one SCHED_FIFO priority for sim_node and every module')
    parser.add_argument('--composed', action='store_true',
                        help='also the deepest chain composed in one process (lockstep, and '
                             'the realtime runs)')
    parser.add_argument('--intra-process', action='store_true',
                        help='also the composed layout with in-process delivery '
                             '(composed --intra-process; lockstep, and the realtime runs)')
    parser.add_argument('--keep', default='', help='keep the logs in this (new) folder')
    parser.add_argument('--realtime-only', choices=('processes', 'composed', 'intra'),
                        help='realtime runs of this layout only (composed and intra need '
                             '--composed / --intra-process)')
    args = parser.parse_args()
    needs = {'composed': ('--composed', args.composed),
             'intra': ('--intra-process', args.intra_process)}.get(args.realtime_only)
    if needs and not needs[1]:
        parser.error(f'--realtime-only {args.realtime_only} needs {needs[0]}')
    if args.steps < 10 or min(args.runs, args.realtime_runs) < 0 or args.duration <= 0 \
            or not 1 <= args.max_depth <= 5:
        parser.error('--steps >= 10, --runs and --realtime-runs >= 0 (0: none), --duration > 0, '
                     '--max-depth 1 to 5')
    env = {realtime.PRIORITY_VARIABLE: str(args.sched_fifo), realtime.CPUS_VARIABLE: args.cpus}
    try:
        scheduling = realtime.from_environment(env)
    except ValueError as exc:
        parser.error(str(exc))
    os.environ.update(env)  # the node processes apply it themselves (can_ros.node_main)
    if args.flat:
        LADDER[0] = 0
    for line in realtime.apply(scheduling):  # the probe and the raw hop's processes
        print(f'bench_chain: warning: {line}', flush=True)
    print(f'control path: {realtime.describe()}; {os.cpu_count()} CPUs; {load()}', flush=True)

    hops, events_hops, per_module, deepest, composed, intra = [], [], [], [], [], []
    # The deepest chain in one process, lockstep: (words, in-process delivery, its runs).
    in_one_process = {name: layout for name, layout, wanted in (
        ('composed', ('composed in one process (EventsExecutor)', False, composed),
         args.composed),
        ('intra', ('composed, handed over in the process', True, intra), args.intra_process))
        if wanted}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(args.keep or tmp)
        root.mkdir(parents=True, exist_ok=True)
        for run in range(1, args.runs + 1):
            hop = Quantiles.of(raw_hop(args.steps, 'default'))
            print(f'run {run}: raw rclpy hop, default executor: {hop} [{load()}]', flush=True)
            events_hop = Quantiles.of(raw_hop(args.steps, 'events'))
            print(f'run {run}: raw rclpy hop, EventsExecutor: {events_hop} [{load()}]',
                  flush=True)
            medians = []
            for depth in range(1, args.max_depth + 1):
                work = root / f'lat{run}_{depth}'
                work.mkdir(exist_ok=True)
                q = Quantiles.of(latency(work, depth, args.steps))
                medians.append(q.median)
                print(f'run {run}: {depth} module(s), state -> final action: {q} [{load()}]',
                      flush=True)
            hops.append(hop)
            events_hops.append(events_hop)
            if args.max_depth > 1:
                per_module.append(slope(list(range(1, args.max_depth + 1)), medians))
                print(f'run {run}: per-module hop (slope) {per_module[-1]:.3f} ms', flush=True)
            deepest.append(q)
            for name, (words, in_process, found) in in_one_process.items():
                work = root / f'{name}{run}'
                work.mkdir(exist_ok=True)
                q = Quantiles.of(composed_latency(work, args.max_depth, args.steps, in_process))
                found.append(q)
                print(f'run {run}: {args.max_depth} module(s) {words}, state -> final action: '
                      f'{q} [{load()}]', flush=True)
        layouts = {'processes': ('a process per node', False, False)}
        if args.composed:
            layouts['composed'] = ('sim_node and the modules composed in one process', True,
                                   False)
        if args.intra_process:
            layouts['intra'] = ('composed, handed over in the process (--intra-process)', True,
                                True)
        if args.realtime_only:
            layouts = {args.realtime_only: layouts[args.realtime_only]}
        quiet_runs: dict = {layout: [] for layout in layouts}
        loaded_runs: dict = {layout: [] for layout in layouts}
        for run in range(1, args.realtime_runs + 1):
            for layout, (words, one_process, in_process) in layouts.items():
                work = root / f'quiet{run}_{layout}'
                work.mkdir(exist_ok=True)
                quiet_runs[layout].append(run_realtime(work, args.rate, args.duration, 0,
                                                       one_process, in_process))
                print(f'realtime run {run}, {words}: {args.rate:g} Hz, {args.duration:g} s, '
                      f'base + 4 modules + recorder: {quiet_runs[layout][-1]}', flush=True)
                work = root / f'loaded{run}_{layout}'
                work.mkdir(exist_ok=True)
                loaded_runs[layout].append(run_realtime(work, args.loaded_rate, args.duration,
                                                        args.hogs, one_process, in_process))
                print(f'realtime run {run}, {words}: {args.loaded_rate:g} Hz, '
                      f'{args.duration:g} s, base + 4 modules + recorder, {args.hogs} CPU '
                      f'hog(s): {loaded_runs[layout][-1]}', flush=True)

    print(f'\n== issue 17 targets ({realtime.describe()}; {args.runs} runs, medians of the '
          f'runs; {load()})')
    if per_module:
        hop_ms = float(np.median([h.median for h in hops]))
        events_ms = float(np.median([h.median for h in events_hops]))
        module_ms = float(np.median(per_module))
        print(f'per-module hop <= {HOP_TARGET}x raw hop: {module_ms:.3f} ms = '
              f'{module_ms / hop_ms:.2f}x the default-executor hop ({hop_ms:.3f} ms), '
              f'{module_ms / events_ms:.2f}x the EventsExecutor hop ({events_ms:.3f} ms): '
              f'{verdict(module_ms <= HOP_TARGET * min(hop_ms, events_ms))}')
    if args.max_depth == 5 and deepest:
        deep_ms = float(np.median([q.median for q in deepest]))
        p99 = float(np.median([q.p99 for q in deepest]))
        print(f'5-module state -> final action median <= {LATENCY_TARGET_MS:g} ms: '
              f'{deep_ms:.3f} ms (p99 {p99:.3f} ms): {verdict(deep_ms <= LATENCY_TARGET_MS)}')
    if composed:
        print(f'(composed, one process: {args.max_depth}-module median '
              f'{np.median([q.median for q in composed]):.3f} ms, p99 '
              f'{np.median([q.p99 for q in composed]):.3f} ms)')
    if intra and args.max_depth == 5:
        deep_ms = float(np.median([q.median for q in intra]))
        print(f'composed, handed over in the process: 5-module state -> final action median '
              f'<= {LATENCY_TARGET_MS:g} ms: {deep_ms:.3f} ms (p99 '
              f'{np.median([q.p99 for q in intra]):.3f} ms): '
              f'{verdict(deep_ms <= LATENCY_TARGET_MS)}')
    for layout, (words, _, _) in layouts.items() if args.realtime_runs else ():
        quiet, loaded = quiet_runs[layout], loaded_runs[layout]

        def held(run: Realtime) -> bool:
            return run.steps >= RATE_HELD * run.rate * args.duration

        def rate(run: Realtime) -> str:
            return f'{run.steps / args.duration:.1f} Hz held'
        counts = ', '.join(f'{r.fallbacks} of {r.steps}, {rate(r)} [{r.load}]' for r in quiet)
        print(f'{words}: {args.rate:g} Hz for {args.duration:g} s (>= {100 * RATE_HELD:g} % of '
              f'its steps), 0 fallbacks, quiet machine: {counts}: '
              f'{verdict(all(r.fallbacks == 0 and held(r) for r in quiet))}')
        shares = [r.fallbacks / max(r.steps, 1) for r in loaded]
        counts = ', '.join(f'{100 * share:.2f} % ({r.fallbacks} of {r.steps}), {rate(r)} '
                           f'[{r.load}]' for share, r in zip(shares, loaded))
        print(f'{words}: {args.loaded_rate:g} Hz for {args.duration:g} s beside {args.hogs} CPU '
              f'hog(s) (>= {100 * RATE_HELD:g} % of its steps), <= {100 * LOADED_TARGET:g} % '
              f'fallbacks: {counts}: '
              f'{verdict(all(s <= LOADED_TARGET and held(r) for s, r in zip(shares, loaded)))}')
        bursts = [r.bursts for r in quiet + loaded]
        print(f'{words}: no catch-up bursts (3 steps within one period), quiet then loaded '
              f'runs: {bursts}: {verdict(sum(bursts) == 0)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

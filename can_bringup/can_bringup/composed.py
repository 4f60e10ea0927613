r"""
The graph in one process: sim_node, the modules and the recorder on one executor.

The ros2/examples ``composed`` pattern: every node of a :class:`~can_bringup.graph.Graph` is
built in this process, with the same node name, namespace, parameters and remaps as
``ros2 run`` would give it (node-local ``--ros-args``), and added to one executor; topics
still go through the RMW, so nothing else changes. It serves tests and anyone who wants one
process instead of one per node (the EventsExecutor spins them, unless the graph records:
:func:`make_executor`)::

    ./can-env ros2 run can_bringup composed --task point_mass:reach+obstacle \
        --modules reach=point_mass_base obstacle_0=point_mass_obstacle --episodes 2

In lockstep mode a composed run gives the same actions as the processes of the same graph (and
as the in-process cascade). The run ends when sim_node has finished ``max_episodes`` (or at
Ctrl-C). ``--sim-param NAME:=VALUE`` sets any sim_node parameter, a realtime loop for
instance::

    ./can-env ros2 run can_bringup composed --task point_mass:reach+obstacle \
        --modules reach=point_mass_base obstacle_0=point_mass_obstacle \
        --sim-param mode:=realtime --sim-param rate_hz:=200.0

Like every node process, it takes ``CAN_SCHED_FIFO`` / ``CAN_CPUS`` (:mod:`can_ros.realtime`)
before init, for the one executor thread and the middleware's threads alike.
"""

import argparse
import signal
import sys
import time
from typing import Any, Callable, Optional, Sequence

from can_bag import BagError
from can_bag.ros.recorder_node import Recorder
from can_bringup.graph import cascade, Graph, NodeSpec
from can_policy.ros.attribute_node import AttributeNode
from can_ros import realtime
from can_ros.dds_profile import use_control_profile
from can_ros.intra import intra_process_class, IntraProcess
from can_ros.node_main import freeze_heap
from can_sim.ros.sim_node import SimNode
import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

NODE_CLASSES: dict[tuple[str, str], Callable[..., Node]] = {
    ('can_sim', 'sim_node'): SimNode,
    ('can_policy', 'attribute_node'): AttributeNode,
    ('can_bag', 'recorder'): Recorder,
}
"""The class behind each executable a graph can hold."""


def make_executor(graph: Graph, context: Context) -> Executor:
    """
    Return the executor of a composed ``graph``: the EventsExecutor, unless it records.

    With sim_node and five modules on one executor, the EventsExecutor took a lockstep step
    (state -> final action) in 1.7 ms median against 9.4 ms for the SingleThreadedExecutor,
    which rebuilds its wait set of every node's entities at each wake (issue 17,
    ``bench_chain.py --composed``). The recorder's raw subscriptions fail on the
    EventsExecutor in rclpy 7.1.6 ("SystemError: null argument to internal routine"), so a
    graph with a recorder keeps the SingleThreadedExecutor.
    """
    if any(spec.executable == 'recorder' for spec in graph.nodes):
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class ComposedGraph:
    """Every node of a graph on one executor, in a context of its own."""

    def __init__(self, graph: Graph, context: Optional[Context] = None,
                 ros_args: Sequence[str] = (), intra_process: bool = False):
        """
        Build the nodes (modules first, sim_node last, as the graph lists them).

        ``intra_process``: hand messages between the graph's nodes in the process
        (:mod:`can_ros.intra`; every topic still reaches subscribers outside it).

        ``ros_args`` (``--ros-args ...``, for the whole process: a log level, say) initialise
        the context it owns; never ``sys.argv``, whose ``NAME:=VALUE`` entries rcl would take
        for remap rules.
        """
        self.graph = graph
        self.owns_context = context is None
        self.context = context or Context()
        if self.owns_context:
            # No rclpy signal handlers: Ctrl-C is the caller's (main() below stops the spin
            # between callbacks; rclpy's handler would raise KeyboardInterrupt inside one).
            use_control_profile()  # before the process's first participant, as init_ros
            rclpy.init(args=['composed', *ros_args], context=self.context,
                       signal_handler_options=SignalHandlerOptions.NO)
        self.executor = make_executor(graph, self.context)
        self.nodes: dict[str, Node] = {}
        self.intra = IntraProcess() if intra_process else None
        try:
            for spec in graph.nodes:
                self.add(spec)
            if self.intra is not None:
                self.intra.start(self.sim)
        except BaseException:
            self.close()
            raise
        freeze_heap()

    def add(self, spec: NodeSpec) -> Node:
        """Build the node of ``spec`` and put it on the executor."""
        cls = NODE_CLASSES[(spec.package, spec.executable)]
        if self.intra is not None:
            cls = intra_process_class(cls, self.intra)
        node = cls(context=self.context,
                   cli_args=['--ros-args', *spec.ros_args(self.graph.namespace)])
        self.nodes[spec.name] = node
        self.executor.add_node(node)
        return node

    def add_probe(self, name: str) -> Node:
        """
        Add a plain node (a test's probe) to the executor; closed with the graph.

        With ``intra_process`` its subscriptions are linked as the graph's are: it is handed
        what sim_node is handed, at the same time.
        """
        cls = Node if self.intra is None else intra_process_class(Node, self.intra)
        node = cls(name, context=self.context)
        self.nodes[name] = node
        self.executor.add_node(node)
        return node

    @property
    def sim(self) -> Any:
        """Return the graph's sim_node."""
        return self.nodes['sim_node']

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()`` or ``timeout`` s; return whether it held."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline or not self.context.ok():
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def run(self, timeout: float = 3600.0, stop: Callable[[], bool] = lambda: False) -> bool:
        """Spin until sim_node has finished its episodes (or ``stop()``); return if it did."""
        self.spin_until(lambda: self.sim.finished or stop(), timeout)
        self.sim.flush_scenes()  # the last step's scene, built but not yet published
        if self.intra is not None:
            self.intra.flush()  # and what waits for the middleware (the recorder's share)
        return bool(self.sim.finished)

    def close(self) -> None:
        """Destroy the nodes (the recorder closes its bag) and shut the context down."""
        for node in reversed(list(self.nodes.values())):
            self.executor.remove_node(node)
            if isinstance(node, Recorder):
                node.close()
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        if self.owns_context:
            rclpy.try_shutdown(context=self.context)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``composed``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--task', default='point_mass:reach+obstacle')
    parser.add_argument('--modules', nargs='+', required=True,
                        help='INSTANCE=MODULE for every instance of the task')
    parser.add_argument('--namespace', default='/can')
    parser.add_argument('--episodes', type=int, default=1)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--record', default='', help='bag directory (default: no recorder)')
    parser.add_argument('--intra-process', action='store_true',
                        help='hand messages between the nodes in the process (can_ros.intra): '
                             'faster; a topic published in the process does not hear '
                             'publishers outside it')
    parser.add_argument('--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a sim_node parameter, as -p takes it (repeatable; after '
                             '--episodes and --seed, so it overrides them)')
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    args = parser.parse_args(argv[:len(argv) - len(ros_args)])
    bad = [entry for entry in args.modules if '=' not in entry]
    bad += [entry for entry in args.sim_param if ':=' not in entry]
    if bad:
        parser.error(f'expected INSTANCE=MODULE or NAME:=VALUE, got {" ".join(bad)}')
    modules = dict(entry.split('=', 1) for entry in args.modules)
    sim = {'mode': 'lockstep', 'seed': args.seed, 'max_episodes': args.episodes,
           **dict(entry.split(':=', 1) for entry in args.sim_param)}
    try:
        scheduling = realtime.from_environment()
    except ValueError as exc:
        print(f'composed: {exc}', file=sys.stderr)
        return 2
    for line in realtime.apply(scheduling):
        print(f'composed: warning: {line}', file=sys.stderr, flush=True)
    try:
        graph = cascade(args.task, modules, args.namespace, recorder=bool(args.record),
                        sim=sim,
                        recorder_parameters={'output': args.record} if args.record else {})
        composed = ComposedGraph(graph, ros_args=ros_args, intra_process=args.intra_process)
    except (ValueError, BagError) as exc:  # a bad task or module, an existing --record bag
        print(f'composed: {exc}', file=sys.stderr)
        return 2
    # Ctrl-C (or SIGTERM) ends the spin between two callbacks, never inside one.
    signals: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, _: signals.append(number))
    done = False
    try:
        done = composed.run(stop=lambda: bool(signals))
    except (KeyboardInterrupt, ExternalShutdownException):
        signals.append(signal.SIGINT)
    finally:
        # The counters, at the end of the episodes and at Ctrl-C alike (as sim_node prints them).
        print(f'composed: {composed.sim.summary()}', file=sys.stderr, flush=True)
        if composed.intra is not None:
            print(f'composed: {composed.intra.summary()}', file=sys.stderr, flush=True)
        composed.close()
    return 0 if done or signals else 1


if __name__ == '__main__':
    sys.exit(main())

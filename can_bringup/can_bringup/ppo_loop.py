"""
ppo_loop: record episodes through the live graph, train from the bags, swap, record again.

The closed loop of PPO from bags, on real nodes (each its own process)::

    ros2 run can_bringup ppo_loop --task point_mass:reach --init CKPT --workdir runs/loop \
        --iterations 6 --episodes 20 --random-level 0.2

It starts sim_node (lockstep), the frozen upstream modules (deterministic) and the trained
module (``explore:=true``), then for each iteration: starts a recorder into
``<workdir>/bags/iter_<k>``, resets the simulator with the iteration's seed and resumes it, lets
``--episodes`` episodes run, pauses the simulator (its ``paused`` parameter), stops the recorder,
runs one PPO update from that bag (:func:`can_policy.offline.bag_train.train_from_bags`), writes
``<workdir>/iter_<k+1>`` and swaps the new checkpoint in: a new attribute_node is started with
the same remappings and the old one is stopped. Each iteration prints one JSON line (episodes,
mean return and success of the exploring policy in that bag). Lockstep and the pause make a run
reproducible for a seed. Not a ROS node itself but a supervisor (argparse), with one small node
that watches rewards and sets sim_node's parameters.

Every checkpoint is loaded once before any node starts, so a bad one is one line at once. While
it waits, the loop watches its children: one that ends by itself (a node refusing its
parameters, a crash) ends the loop at once with that child's exit code and the last line of its
log. Ctrl-C or SIGTERM ends every child, the recorder included, before the loop exits.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import sys
import time
from typing import Optional, Sequence

from can_bringup.graph import cascade, module_node_name, NodeSpec
from can_bringup.supervise import failed_child, start_node, stop_all, stop_node
from can_msgs.msg import StepReward
from can_msgs.srv import Reset
from can_policy.model.checkpoint import CheckpointError
from can_policy.model.inference import load_numpy_module
from can_policy.offline.bag_train import train_from_bags
from can_policy.rl.config import TrainConfig
from can_policy.rl.trainer import parse_upstream
from can_sim.task import TaskSpec
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions


class LoopError(RuntimeError):
    """A step of the loop failed; the text says which and why."""


class Supervisor(Node):
    """Watches sim_node's rewards and calls its parameter and reset services."""

    def __init__(self, namespace: str) -> None:
        super().__init__('ppo_loop', namespace=namespace)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.rewards: list[StepReward] = []
        self.create_subscription(StepReward, 'reward', self.rewards.append, qos)
        self.params = self.create_client(SetParameters, 'sim_node/set_parameters')
        self.reset = self.create_client(Reset, 'reset')
        self.children: dict = {}
        """The node processes the loop runs, by name: a waiting spin checks them."""

    def spin_until(self, condition, timeout: float, what: str) -> None:
        """Spin until ``condition()``; raise LoopError naming ``what`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            failed = failed_child(self.children)
            if failed:
                raise LoopError(f'{failed}, while waiting for {what}')
            if time.monotonic() > deadline:
                raise LoopError(f'timed out after {timeout} s waiting for {what}')
            rclpy.spin_once(self, timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            failed = failed_child(self.children)
            if failed:
                raise LoopError(failed)
            rclpy.spin_once(self, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def call(self, client, request, what: str):
        """Call a service and wait for its answer."""
        self.spin_until(client.service_is_ready, 60, f'the {what} service')
        future = client.call_async(request)
        self.spin_until(future.done, 60, f'the answer of {what}')
        return future.result()

    def set_paused(self, paused: bool) -> None:
        """Pause or resume sim_node."""
        value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=paused)
        result = self.call(self.params, SetParameters.Request(
            parameters=[Parameter(name='paused', value=value)]), 'sim_node/set_parameters')
        if not result.results[0].successful:
            raise LoopError(f'sim_node refused paused={paused}: {result.results[0].reason}')

    def episodes_ended(self, since: int) -> int:
        """Episodes that ended among the rewards received from index ``since`` on."""
        return sum(r.terminated or r.truncated for r in self.rewards[since:])


def run_loop(task: str, init: str, workdir: Path, iterations: int, episodes: int,
             random_level: float, upstream: Sequence[str] = (), instance: str = '',
             seed: int = 0, config: Optional[TrainConfig] = None,
             namespace: str = '/ppo_loop', log=print) -> list[dict]:
    """Run the loop; return one summary dict per iteration (also passed to ``log``)."""
    spec = TaskSpec.parse(task)
    pairs = parse_upstream(upstream, spec.instances)
    served = {inst for inst, _ in pairs}
    instance = instance or next(i for i in spec.instances if i not in served)
    config = config or TrainConfig()
    config = TrainConfig(**{**config.__dict__, 'task': task, 'instance': instance,
                            'upstream': tuple(upstream), 'progress': False,
                            'tensorboard': False, 'plot': False})
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / 'logs').mkdir(exist_ok=True)
    paths = {**dict(pairs), instance: str(init)}
    # The recorders come and go with the iterations: sim_node waits for the modules alone.
    graph = cascade(task, paths, namespace, recorder=False,
                    sim={'mode': 'lockstep', 'seed': seed, 'random_level': random_level,
                         'paused': True, 'start_delay': 1.0},
                    module_parameters={inst: {'explore': False, 'seed': 0}
                                       for inst in spec.instances})
    topics = {inst: graph.action_topic(inst) for inst in spec.instances}

    def trained(k: int, checkpoint: str) -> NodeSpec:
        """Return the trained module's node of iteration ``k``: exploring, own seed."""
        return graph[module_node_name(instance)].renamed(f'trained_{k}').with_parameters(
            module=checkpoint, explore=True, seed=seed + k)

    def start(spec: NodeSpec):
        return start_node(spec.package, spec.executable, spec.ros_args(namespace),
                          workdir / 'logs' / f'{spec.name}.log')

    for label, path in [('--init', init), *((f'--upstream {i}', p) for i, p in pairs)]:
        try:
            load_numpy_module(str(path))
        except CheckpointError as exc:
            raise LoopError(f'{label}: {exc}') from None
    # Python's own handlers, not rclpy's: Ctrl-C and SIGTERM then raise where the loop waits,
    # and its finally stops the children (rclpy's would shut the context down under it).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Supervisor(namespace)
    procs = node.children
    results: list[dict] = []
    try:
        for spec_node in graph.modules:
            if spec_node.parameter('instance') != instance:
                procs[spec_node.name] = start(spec_node)
        current = str(init)
        procs['trained'] = start(trained(0, current))
        procs['sim'] = start(graph['sim_node'])
        for k in range(iterations):
            bag = workdir / 'bags' / f'iter_{k}'
            recorded = [f'{namespace}/state/robot', f'{namespace}/reward',
                        *(f'{namespace}/state/{inst}' for inst in spec.instances[1:]),
                        *topics.values()]
            name = f'recorder_{k}'
            procs['recorder'] = start(NodeSpec(name, 'can_bag', 'recorder', (
                ('output', str(bag)), ('topics', recorded), ('discovery_interval', 0.1))))
            node.spin_until(lambda: all(
                any(info.node_name == name for info in node.get_subscriptions_info_by_topic(t))
                for t in recorded), 60, 'the recorder to subscribe to every topic')
            # The graph shows the recorder's subscriptions before every publisher has matched
            # them (the new module's publisher discovers the recorder on its own): settle for
            # longer than Fast DDS's 3 s heartbeat period, which bounds the resend of a lost
            # discovery message (2 s lost 7 of 16 short episodes once on a loaded machine).
            node.spin_for(3.5)
            first_reward = len(node.rewards)
            answer = node.call(node.reset, Reset.Request(seed=seed * 1000 + k,
                                                         random_level=random_level), 'reset')
            if not answer.success:
                raise LoopError(f'reset refused: {answer.message}')
            node.set_paused(False)
            node.spin_until(lambda: node.episodes_ended(first_reward) >= episodes, 600,
                            f'{episodes} episodes')
            node.set_paused(True)
            node.spin_for(0.3)
            if stop_node(procs.pop('recorder')) != 0:
                raise LoopError(f'the recorder of iteration {k} failed: '
                                f'{workdir}/logs/recorder_{k}.log')
            ended = [r for r in node.rewards[first_reward:] if r.terminated or r.truncated]
            out = workdir / f'iter_{k + 1}'
            update = train_from_bags([str(bag)], current, str(out), config, iteration=k,
                                     seed=seed + k)
            summary = {'iteration': k, 'checkpoint': current, 'bag': str(bag),
                       'episodes': update.episodes, 'steps': update.steps,
                       'mean_return': update.mean_return,
                       'success_rate': sum(r.success for r in ended) / max(1, len(ended)),
                       'skipped_episodes': update.skipped_episodes,
                       'approx_kl': update.approx_kl, 'written': str(update.checkpoint)}
            results.append(summary)
            log(json.dumps(summary))
            # Swap: the new module up first (same remappings), then the old one stopped.
            new = start(trained(k + 1, str(update.checkpoint)))
            procs['trained_next'] = new
            node.spin_until(lambda: node.count_publishers(topics[instance]) >= 2, 60,
                            'the new module to come up')
            stop_node(procs.pop('trained'))
            node.spin_until(lambda: node.count_publishers(topics[instance]) == 1, 30,
                            'the old module to go')
            procs['trained'] = procs.pop('trained_next')
            current = str(update.checkpoint)
        return results
    finally:
        stop_all(procs)
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``ppo_loop``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--task', required=True)
    parser.add_argument('--init', required=True, help='checkpoint to start from')
    parser.add_argument('--workdir', required=True, type=Path)
    parser.add_argument('--upstream', nargs='*', default=[], help='INSTANCE=CHECKPOINT ...')
    parser.add_argument('--instance', default='')
    parser.add_argument('--iterations', type=int, default=5)
    parser.add_argument('--episodes', type=int, default=20, help='episodes per iteration')
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--learning-rate', type=float, default=TrainConfig.learning_rate)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        print('ppo_loop: set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (run it under ./can-env)',
              file=sys.stderr)
        return 2
    # SIGTERM (a container stop, kill) ends the loop as Ctrl-C does: through run_loop's
    # finally, which stops every child; by default it would end this process alone.
    signal.signal(signal.SIGTERM, _terminate)
    # Ctrl-C ends the loop even when it was started with SIGINT ignored (a job sent to the
    # background by a shell without job control: nohup ... &, a CI script), as it ends every
    # node (rclpy installs its handler either way); Python leaves an ignored SIGINT ignored,
    # and the loop then ran on through a Ctrl-C.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        run_loop(args.task, args.init, args.workdir, args.iterations, args.episodes,
                 args.random_level, args.upstream, args.instance, args.seed,
                 TrainConfig(learning_rate=args.learning_rate))
    except (LoopError, ValueError) as exc:
        print(f'ppo_loop: {exc}', file=sys.stderr)
        return 1
    except _Terminated:
        print('ppo_loop: terminated (SIGTERM); every node it started was stopped',
              file=sys.stderr)
        return 143
    except (KeyboardInterrupt, ExternalShutdownException):
        print('ppo_loop: interrupted; every node it started was stopped', file=sys.stderr)
        return 130
    return 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the loop is, so that its cleanup runs."""


def _terminate(signum, frame) -> None:
    raise _Terminated()


if __name__ == '__main__':
    sys.exit(main())

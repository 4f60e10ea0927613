"""In-process delivery (can_ros.intra): handed over, still published outside, keep-last depth."""

import threading
import time

from can_bringup.composed import ComposedGraph
from can_bringup.graph import cascade
from can_msgs.msg import Action, RobotState, StepReward
from can_ros.intra import intra_process_class, IntraProcess
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from scripted import PrivateGraph, QOS, shutdown_context
from std_msgs.msg import String

pytestmark = pytest.mark.ros

TASK = 'point_mass:reach+obstacle+obstacle'
MODULES = {'reach': 'point_mass_base', 'obstacle_0': 'point_mass_obstacle',
           'obstacle_1': 'point_mass_obstacle'}


def test_a_subscriber_outside_the_process_gets_every_message_once():
    steps = 40
    # min_subscribers: the three modules and the outside probe.
    graph = cascade(TASK, MODULES, '/intra', recorder=False,
                    sim={'mode': 'lockstep', 'seed': 2, 'max_episodes': 1, 'episode_steps': steps,
                         'start_delay': 2.0, 'min_subscribers': 4})
    outside = PrivateGraph()
    rewards: list = []
    finals: list = []
    probe = outside.add(rclpy.create_node('outside_probe', context=outside.context))
    # Deep queues: a lockstep run here is faster than this probe's thread, which shares the GIL.
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(StepReward, '/intra/reward', rewards.append, deep)
    probe.create_subscription(Action, graph.action_topic('obstacle_1'), finals.append, deep)
    probe.create_subscription(RobotState, '/intra/state/robot', lambda _: None, QOS)
    composed = ComposedGraph(graph, intra_process=True)
    # The outside probe spins in its own context and thread, as another process would.
    spinner = threading.Thread(target=outside.executor.spin, daemon=True)
    spinner.start()
    try:
        done = composed.run(timeout=120)
        deadline = time.monotonic() + 10
        while (len(rewards) < steps or len(finals) < steps) and time.monotonic() < deadline:
            time.sleep(0.05)
        summary = composed.sim.summary()
        modules = [composed.nodes[name].summary()
                   for name in ('base', 'obstacle_0', 'obstacle_1')]
        counters = dict(composed.intra.counters)
    finally:
        composed.close()
        outside.close()
        spinner.join(timeout=5)
    assert done and 'fallbacks=0 rejected=0' in summary, summary
    # No copy came back through the middleware: no module saw a step twice.
    assert all('rejected=0' in line for line in modules), modules
    assert [m.step for m in rewards] == list(range(steps))
    assert [m.step for m in finals] == list(range(steps))
    assert counters['handed'] > 0 and counters['published'] >= 2 * steps, counters


def test_a_linked_subscription_keeps_its_depth_and_counts_for_the_publisher():
    context = Context()
    rclpy.init(context=context)
    intra = IntraProcess()
    cls = intra_process_class(Node, intra)
    talker, listener = cls('talker', context=context), cls('listener', context=context)
    got: list = []
    try:
        publisher = talker.create_publisher(String, 'chatter', 10)
        subscription = listener.create_subscription(String, 'chatter',
                                                    lambda m: got.append(m.data), 3)
        executor = EventsExecutor(context=context)
        executor.add_node(talker)
        executor.add_node(listener)
        intra.start(talker)
        assert intra.is_linked(subscription)
        assert subscription.topic_name == '/chatter'  # kept, its middleware side is gone
        assert publisher.get_subscription_count() == 1
        for k in range(5):
            publisher.publish(String(data=str(k)))
        for _ in range(50):
            executor.spin_once(timeout_sec=0.01)
            if got:
                break
        # keep-last 3: the two oldest were pushed out before the executor drained the queue
        assert got == ['2', '3', '4']
        assert intra.counters == {'handed': 3, 'published': 0, 'dropped': 2}
        publisher.publish(String(data='queued'))  # not handed over yet when it goes
        assert listener.destroy_subscription(subscription)
        assert publisher.get_subscription_count() == 0 and not intra.is_linked(subscription)
        for _ in range(10):
            executor.spin_once(timeout_sec=0.01)
        assert got == ['2', '3', '4'] and intra.counters['handed'] == 3
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
        shutdown_context(context)

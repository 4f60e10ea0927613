"""attribute_node as a managed node, driven by lifecycle_set (function and executable)."""

import signal

from can_msgs.msg import Action, ObstacleState, RobotState
from can_policy.ros.attribute_node import AttributeNode
from can_ros.lifecycle_tools import lifecycle_get, lifecycle_set
from can_sim.env import make_env
from modules_fixture import random_module
import pytest
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

pytestmark = pytest.mark.ros

NS = '/lc'
NODE = f'{NS}/obs'
BAD = f'{NS}/bad'


def _state_messages():
    env = make_env('point_mass:reach+obstacle', num_envs=1)
    env.reset(seed=0, random_level=1.0)
    return (RobotState(**env.robot_record().to_single(0)),
            ObstacleState(**env.attribute_record('obstacle_0').to_single(0)))


def test_configure_activate_deactivate_cleanup_shutdown(tmp_path):
    good = random_module(tmp_path, 'point_mass', 'obstacle', 5)
    wrong_kind = random_module(tmp_path, 'point_mass', 'door', 6)
    common = ['-p', 'autostart:=false', '-p', 'instance:=obstacle_0', '-r', f'action_in:={NS}/up']
    bad = rosproc.start('can_policy', 'attribute_node', '-r', f'__ns:={NS}', '-r', '__node:=bad',
                        '-p', f'module:={wrong_kind}', *common, '-r', f'action_out:={NS}/bad')
    proc = rosproc.start('can_policy', 'attribute_node', '-r', f'__ns:={NS}', '-r', '__node:=obs',
                         '-p', f'module:={good}', *common, '-r', f'action_out:={NS}/out')
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('lc_probe', context=graph.context))
        outs = []
        node.create_subscription(Action, f'{NS}/out', outs.append, QOS)
        up = node.create_publisher(Action, f'{NS}/up', QOS)
        robot_pub = node.create_publisher(RobotState, f'{NS}/state/robot', QOS)
        obs_pub = node.create_publisher(ObstacleState, f'{NS}/state/obstacle_0', QOS)
        robot, obstacle = _state_messages()

        def call(transition, target=NODE):
            return lifecycle_set(node, target, transition, timeout=30, executor=graph.executor)

        def send(step):
            robot.step = obstacle.step = step
            robot_pub.publish(robot)
            obs_pub.publish(obstacle)
            up.publish(Action(step=step, action=[0.1, -0.1], module='up', weight=1.0))

        assert lifecycle_get(node, NODE, 30, graph.executor) == (True, 'unconfigured')
        # Unconfigured: no subscription, no publisher.
        assert robot_pub.get_subscription_count() == 0
        ok, text = call('activate')
        assert not ok and 'not available' in text and 'configure' in text, text
        # A checkpoint for another attribute kind fails configure, with the reason.
        ok, text = call('configure', BAD)
        assert not ok and 'unconfigured' in text and 'door' in text, text
        assert call('shutdown', BAD) == (True, 'finalized')
        assert call('configure') == (True, 'inactive')
        assert graph.spin_until(lambda: robot_pub.get_subscription_count() == 1
                                and up.get_subscription_count() == 1
                                and node.count_publishers(f'{NS}/out') == 1, timeout=30)
        send(0)
        graph.spin_until(lambda: False, timeout=0.5)
        assert outs == []  # inactive: pairs, does not publish
        assert call('activate') == (True, 'active')
        # Activation answers the step whose messages are already there.
        assert graph.spin_until(lambda: [m.step for m in outs] == [0], timeout=10), outs
        send(1)
        assert graph.spin_until(lambda: len(outs) == 2, timeout=10)
        assert call('deactivate') == (True, 'inactive')
        send(2)
        graph.spin_until(lambda: False, timeout=0.5)
        assert [m.step for m in outs] == [0, 1]
        # Warm: still subscribed while inactive.
        assert robot_pub.get_subscription_count() == 1 and up.get_subscription_count() == 1
        assert call('activate') == (True, 'active')
        send(3)
        assert graph.spin_until(lambda: [m.step for m in outs][-1:] == [3], timeout=10), outs
        assert call('deactivate') == (True, 'inactive')
        assert call('cleanup') == (True, 'unconfigured')
        assert graph.spin_until(lambda: robot_pub.get_subscription_count() == 0
                                and up.get_subscription_count() == 0
                                and node.count_publishers(f'{NS}/out') == 0, timeout=30)
        # The executable: a refused transition is exit code 1 with the reason.
        code, _, err = rosproc.finish(rosproc.start(
            'can_ros', 'lifecycle_set', '-p', f'node:={NODE}', '-p', 'transition:=deactivate'),
            timeout=60)
        assert code == 1 and 'not available' in err, err
        code, out, err = rosproc.finish(rosproc.start(
            'can_ros', 'lifecycle_set', '-p', f'node:={NODE}', '-p', 'transition:=shutdown'),
            timeout=60)
        assert code == 0 and 'finalized' in out, out + err
        code, _, err = rosproc.finish(rosproc.start('can_ros', 'lifecycle_set'), timeout=60)
        assert code == 2 and "'node' is required" in err
    finally:
        graph.close()
        for p in (bad, proc):
            p.send_signal(signal.SIGINT)
        (code, _, err), _ = rosproc.finish(proc, timeout=40), rosproc.finish(bad, timeout=40)
    assert code == 0, err


def test_a_destroyed_attribute_node_leaves_the_graph(tmp_path):
    # rclpy's lifecycle node left its state machine, and with it the rcl node, to the garbage
    # collector: a destroyed module stayed in the graph and kept its participant open.
    module = random_module(tmp_path, 'point_mass', 'obstacle', 7)
    observer = PrivateGraph()
    probe = observer.add(rclpy.create_node('destroy_probe', context=observer.context))
    graph = PrivateGraph()
    node = graph.add(AttributeNode(context=graph.context, cli_args=[
        '--ros-args', '-r', f'__ns:={NS}_gone', '-p', f'module:={module}',
        '-p', 'instance:=obstacle_0']))

    def in_graph() -> bool:
        return ('attribute_node', f'{NS}_gone') in probe.get_node_names_and_namespaces()

    try:
        assert observer.spin_until(in_graph, 20)
        assert node.lifecycle_state == 'active'
        graph.remove(node)
        assert node.lifecycle_state == 'active'  # read after the state machine is gone
        node.destroy_node()  # a second destroy does nothing
        assert observer.spin_until(lambda: not in_graph(), 10)
    finally:
        graph.close()
        observer.close()

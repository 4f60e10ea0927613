"""attribute_node alone: start-time parameter checks, malformed input dropped, re-subscribe."""

import math
import signal
import subprocess

from can_msgs.msg import Action, ObstacleState, RobotState
from can_policy.model import checkpoint as ckpt
from can_policy.model.inference import load_numpy_module
from can_sim.env import make_env
from modules_fixture import random_module
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

pytestmark = pytest.mark.ros


def _start(*args):
    return rosproc.start('can_policy', 'attribute_node', '-r', '__ns:=/an', *args)


@pytest.mark.parametrize('params, needle', [
    ([], "'module' is required"),
    (['module:=no_such_module'], 'no_such_module'),
    (['module:={articulated}', 'robot:=point_mass'], 'robot'),
    (['module:={obstacle}', 'instance:=door_0'], 'kind'),
    (['module:={obstacle}', 'instance:=obstacle'], 'instance'),
    (['module:={obstacle}', 'instance:=obstacle_0', 'explore:=maybe'], 'explore'),
    (['module:={scratch}', 'instance:=reach'], 'monolithic policy'),
    (['module:={nan_weights}', 'instance:=obstacle_0'], "tensor 'net.2.bias' has 1 non-finite"),
    (['module:={nan_scale}', 'instance:=obstacle_0'], 'action_scale must be a finite number'),
])
def test_wrong_parameters_stop_the_node(tmp_path, params, needle):
    paths = {'articulated': random_module(tmp_path, 'articulated', 'reach', 1),
             'obstacle': random_module(tmp_path, 'point_mass', 'obstacle', 2),
             'scratch': random_module(tmp_path, 'point_mass', 'task', 3),
             'nan_weights': _poisoned(tmp_path, 'net.2.bias', None),
             'nan_scale': _poisoned(tmp_path, None, 'action_scale')}
    args = [x for p in params for x in ('-p', p.format(**paths))]
    code, _, err = rosproc.finish(_start(*args), timeout=60)
    assert code == 2, err
    assert needle in err


def _poisoned(tmp_path, tensor, json_key):
    """Write a checkpoint with one NaN weight (``tensor``) or a NaN number in its JSON."""
    stem = random_module(tmp_path, 'point_mass', 'obstacle', 4, name=f'poisoned_{tensor}')
    data = ckpt.read_checkpoint(stem)
    tensors = dict(data.tensors)
    metadata = dict(data.metadata)
    if tensor:
        tensors[tensor] = tensors[tensor].copy()
        tensors[tensor][0] = math.nan
    if json_key:
        metadata[json_key] = 'NaN'
    ckpt.write_checkpoint(stem, tensors, metadata)
    return stem


def _state_messages(seed=0):
    env = make_env('point_mass:reach+obstacle', num_envs=1)
    env.reset(seed=seed, random_level=1.0)
    robot = RobotState(**env.robot_record().to_single(0))
    obstacle = ObstacleState(**env.attribute_record('obstacle_0').to_single(0))
    return env, robot, obstacle


def test_malformed_upstream_is_dropped_and_action_in_can_move(tmp_path):
    path = random_module(tmp_path, 'point_mass', 'obstacle', 5)
    proc = _start('-r', '__node:=obs', '-p', f'module:={path}', '-p', 'instance:=obstacle_0',
                  '-r', 'action_in:=/an/up_a', '-r', 'action_out:=/an/out')
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('probe', context=graph.context))
        outs = []
        node.create_subscription(Action, '/an/out', outs.append, QOS)
        pubs = {t: node.create_publisher(Action, t, QOS) for t in ('/an/up_a', '/an/up_b')}
        robot_pub = node.create_publisher(RobotState, '/an/state/robot', QOS)
        obs_pub = node.create_publisher(ObstacleState, '/an/state/obstacle_0', QOS)
        assert graph.spin_until(lambda: robot_pub.get_subscription_count() == 1
                                and pubs['/an/up_a'].get_subscription_count() == 1
                                and node.count_publishers('/an/out') == 1, timeout=60)
        _, robot, obstacle = _state_messages()

        def send(step, action, topic='/an/up_a'):
            robot.step = obstacle.step = step
            robot_pub.publish(robot)
            obs_pub.publish(obstacle)
            pubs[topic].publish(Action(step=step, action=action, module='up', weight=1.0))

        send(0, [math.nan, 0.0])
        send(1, [1.0, 2.0, 3.0])
        send(2, [0.5, -0.5])
        assert graph.spin_until(lambda: len(outs) >= 1, timeout=20)
        graph.spin_until(lambda: False, timeout=0.5)
        assert [m.step for m in outs] == [2]
        module = load_numpy_module(str(path))
        env, _, _ = _state_messages()
        expected, comp, weight, _ = module.act(env.observe('obstacle_0')[0],
                                               np.array([0.5, -0.5]))
        np.testing.assert_allclose(outs[0].action, expected, atol=1e-12)
        assert outs[0].depth == 1 and outs[0].instance == 'obstacle_0'

        # Move the upstream at runtime: set the parameter through the node's service.
        client = node.create_client(SetParameters, '/an/obs/set_parameters')
        assert graph.spin_until(client.service_is_ready, timeout=20)
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='/an/up_b')
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name='action_in', value=value)]))
        assert graph.spin_until(future.done, timeout=20)
        assert future.result().results[0].successful
        # Make before break: the new subscription is matched while the old one still is.
        assert graph.spin_until(lambda: pubs['/an/up_b'].get_subscription_count() == 1,
                                timeout=20)
        assert pubs['/an/up_a'].get_subscription_count() == 1
        send(3, [0.2, 0.2], topic='/an/up_b')
        assert graph.spin_until(lambda: len(outs) >= 2, timeout=20)
        # The first message on the new topic drops the old subscription.
        assert graph.spin_until(lambda: pubs['/an/up_a'].get_subscription_count() == 0,
                                timeout=20)
        send(4, [0.1, 0.1], topic='/an/up_a')
        graph.spin_until(lambda: False, timeout=0.5)
        assert [m.step for m in outs] == [2, 3]
    finally:
        graph.close()
        proc.send_signal(signal.SIGINT)
        # Once (of many runs, in CI) the node took over 20 s to exit here: a second Ctrl-C and
        # a longer wait before the test calls it a hang.
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
        code, _, err = rosproc.finish(proc, timeout=40)
    assert code == 0, err
    assert 'malformed upstream' in err and 'not finite' in err and '3 values' in err
    assert 'rejected=2 (not finite: 1, wrong size: 1)' in err


def test_a_module_subscribes_to_the_state_only_once_it_hears_upstream(tmp_path):
    # sim_node starts a lockstep run when min_subscribers nodes subscribe to state/robot: a
    # module counted there before it matched its upstream lost that upstream's step-0 action.
    path = random_module(tmp_path, 'point_mass', 'obstacle', 6)
    # use_sim_time as in compose: no /clock runs before sim_node starts, and the wait must not
    # depend on it.
    proc = _start('-r', '__node:=late', '-p', f'module:={path}', '-p', 'instance:=obstacle_0',
                  '-r', 'action_in:=/an/late_up', '-r', 'action_out:=/an/late_out',
                  '-p', 'use_sim_time:=true')
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy.create_node('probe', context=graph.context))
        robot_pub = node.create_publisher(RobotState, '/an/state/robot', QOS)
        obs_pub = node.create_publisher(ObstacleState, '/an/state/obstacle_0', QOS)
        # The node is up (its action publisher is in the graph) and waits well past its poll.
        assert graph.spin_until(lambda: node.count_publishers('/an/late_out') == 1, timeout=60)
        graph.spin_until(lambda: False, timeout=3.0)
        assert robot_pub.get_subscription_count() == 0
        assert obs_pub.get_subscription_count() == 0
        up = node.create_publisher(Action, '/an/late_up', QOS)
        assert graph.spin_until(lambda: robot_pub.get_subscription_count() == 1
                                and obs_pub.get_subscription_count() == 1
                                and up.get_subscription_count() == 1, timeout=30)
    finally:
        graph.close()
        code, _, err = rosproc.interrupt(proc, timeout=40)
    assert code == 0, err
    assert 'no publisher on /an/late_up yet' in err and '/an/late_up heard' in err, err

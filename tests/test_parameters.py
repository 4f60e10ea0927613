"""
Parameters fixed at start are read-only and ranges sit in the descriptors: rclpy refuses.

The sets go through each node's ``set_parameters`` service, as ``ros2 param set`` sends them,
with the nodes and the client on one executor in a private context.
"""

import time

from can_policy.ros.attribute_node import AttributeNode
from can_ros.params import ParameterError
from can_sim.ros.sim_node import SimNode
import pytest
from rcl_interfaces.srv import DescribeParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from scripted import shutdown_context

pytestmark = pytest.mark.ros


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    shutdown_context(ctx)


def _call(context, node, service_type, name: str, request, timeout: float = 10.0):
    """Call ``name`` from a client node on one executor with ``node``; return the response."""
    client_node = rclpy.create_node('param_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        client = client_node.create_client(service_type, name)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            assert time.monotonic() < deadline, f'no service {name}'
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(request)
        while not future.done():
            assert time.monotonic() < deadline, f'{name} did not answer'
            executor.spin_once(timeout_sec=0.05)
        return future.result()
    finally:
        executor.remove_node(node)
        client_node.destroy_node()
        executor.shutdown()


def _set(context, node, name: str, value):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    response = _call(context, node, SetParameters, f'{node.get_fully_qualified_name()}/'
                     'set_parameters', request)
    return response.results[0]


def _obstacle_node(context) -> AttributeNode:
    return AttributeNode(context=context, cli_args=['--ros-args', '-r', '__node:=obstacle_0'],
                         parameter_overrides=[
                             Parameter('module', value='point_mass_obstacle'),
                             Parameter('instance', value='obstacle_0')])


@pytest.mark.parametrize('name, value', [('seed', 5), ('state_topic', 'elsewhere'),
                                         ('attribute_topic', 'state/obstacle_1'),
                                         ('module', 'point_mass_door'), ('explore', True)])
def test_attribute_node_refuses_a_read_only_set_with_a_reason(context, name, value):
    node = _obstacle_node(context)
    try:
        before = node.get_parameter(name).value
        result = _set(context, node, name, value)
        assert not result.successful
        assert result.reason == f'Trying to set a read-only parameter: {name}.'
        assert node.get_parameter(name).value == before
    finally:
        node.destroy_node()


def test_attribute_node_moves_action_in_at_runtime(context):
    node = _obstacle_node(context)
    try:
        result = _set(context, node, 'action_in', '/elsewhere/action')
        assert result.successful, result.reason
        assert node.action_in_sub.topic_name == '/elsewhere/action'
        assert not _set(context, node, 'action_in', '').successful
    finally:
        node.destroy_node()


def test_descriptors_say_read_only_and_range(context):
    node = _obstacle_node(context)
    try:
        request = DescribeParameters.Request(names=['seed', 'action_in', 'module'])
        response = _call(context, node, DescribeParameters,
                         '/obstacle_0/describe_parameters', request)
        seed, action_in, module = response.descriptors
        assert seed.read_only and module.read_only and not action_in.read_only
        assert seed.integer_range[0].from_value == 0
        assert 'Seed of the sampling generator' in seed.description
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, words', [
    ('random_level', 1.5, 'out of range'),       # a double: rclpy checks the FloatingPointRange
    ('rate_hz', 0, "'rate_hz' must be in"),      # an int for a float field: checked here too
    ('min_subscribers', -1, 'out of range'),     # an int: rclpy checks the IntegerRange
])
def test_sim_node_refuses_an_out_of_range_value_at_start(context, name, value, words):
    with pytest.raises(ParameterError, match=words):
        SimNode(context=context, parameter_overrides=[Parameter(name, value=value)])


def test_sim_node_pauses_at_runtime_and_keeps_the_rest(context):
    node = SimNode(context=context, parameter_overrides=[Parameter('min_subscribers', value=5)])
    try:
        assert _set(context, node, 'paused', True).successful and node.paused
        refused = _set(context, node, 'random_level', 0.5)
        assert not refused.successful and 'read-only' in refused.reason
        assert node.random_level == 1.0
    finally:
        node.destroy_node()

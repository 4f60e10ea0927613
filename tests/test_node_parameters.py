"""Wrong parameters, at start and at runtime, on real nodes (issue 14, items 3, 6 and 9)."""

import signal

from can_msgs.msg import RobotState, StepReward
from modules_fixture import random_module
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
import rosproc
from scripted import call_until_answered, PrivateGraph, QOS

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('params, needle', [
    (['rate_hz:=1000000000.0'], "'rate_hz'"),
    (['rate_hz:=0.000000001'], "'rate_hz'"),
    (['seed:=-5'], "'seed'"),
    (['random_level:=1.5'], "'random_level'"),
    (['min_subscribers:=-1'], "'min_subscribers'"),
    (["action_topic:='bad topic!'"], "parameter 'action_topic' is 'bad topic!', not a valid"),
])
def test_sim_node_refuses_bad_parameters_at_start_naming_them(params, needle):
    args = [x for p in params for x in ('-p', p)]
    code, out, err = rosproc.finish(rosproc.start('can_sim', 'sim_node', *args), timeout=60)
    assert code == 2, err
    assert needle in err and 'Traceback' not in err + out, err


@pytest.mark.parametrize('params, needle', [
    (['seed:=-5'], "'seed'"),
    (["action_in:='bad topic!'"], "parameter 'action_in' is 'bad topic!'"),
    (["state_topic:='a//b'"], "parameter 'state_topic'"),
])
def test_attribute_node_refuses_bad_parameters_at_start_naming_them(tmp_path, params, needle):
    path = random_module(tmp_path, 'point_mass', 'obstacle', 2)
    args = ['-p', f'module:={path}', '-p', 'instance:=obstacle_0',
            *[x for p in params for x in ('-p', p)]]
    code, out, err = rosproc.finish(rosproc.start('can_policy', 'attribute_node', *args),
                                    timeout=60)
    assert code == 2, err
    assert needle in err and 'Traceback' not in err + out, err


def _set(graph, client, name, value):
    if isinstance(value, bool):
        pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    elif isinstance(value, float):
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    # Each setting here is refused, or sets a value twice to no harm: it may be sent again.
    response = call_until_answered(
        graph, client, SetParameters.Request(parameters=[Parameter(name=name, value=pv)]),
        timeout=30)
    assert response is not None, f'set_parameters {name}: no answer in 30 s'
    result = response.results[0]
    return result.successful, result.reason


def test_runtime_mistakes_are_refused_with_a_reason_and_the_nodes_keep_running(tmp_path):
    path = random_module(tmp_path, 'point_mass', 'obstacle', 2)
    module = rosproc.start('can_policy', 'attribute_node', '-r', '__ns:=/rt', '-r',
                           '__node:=obs', '-p', f'module:={path}', '-p', 'instance:=obstacle_0',
                           log=str(tmp_path / 'obs.log'))
    sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/rt', '-p', 'mode:=realtime',
                        '-p', 'min_subscribers:=0', log=str(tmp_path / 'sim.log'))
    graph = PrivateGraph()
    try:
        probe = graph.add(rclpy.create_node('probe', context=graph.context))
        rewards = []
        probe.create_subscription(StepReward, '/rt/reward', rewards.append, QOS)
        sim_params = probe.create_client(SetParameters, '/rt/sim_node/set_parameters')
        obs_params = probe.create_client(SetParameters, '/rt/obs/set_parameters')
        assert graph.spin_until(lambda: sim_params.service_is_ready()
                                and obs_params.service_is_ready(), timeout=60)
        checks = [
            (sim_params, 'action_topic', 'bad topic!', "parameter 'action_topic' is 'bad "),
            (sim_params, 'action_topic', 5.0, "parameter 'action_topic' must be str"),
            (sim_params, 'paused', 'yes', "parameter 'paused' must be bool"),
            (sim_params, 'rate_hz', 10.0, 'read-only parameter: rate_hz'),
            (obs_params, 'action_in', 'bad topic!', "parameter 'action_in' is 'bad topic!'"),
            # Fixed at start (configure reads it): rclpy refuses before the node's callback.
            (obs_params, 'seed', 3.0, 'read-only parameter: seed'),
        ]
        for client, name, value, needle in checks:
            ok, reason = _set(graph, client, name, value)
            assert not ok and needle in reason, (name, value, reason)
        # Both still run and still take a good value.
        assert _set(graph, sim_params, 'action_topic', '/rt/elsewhere') == (True, '')
        assert _set(graph, obs_params, 'action_in', '/rt/base/action') == (True, '')
        count = len(rewards)
        assert graph.spin_until(lambda: len(rewards) >= count + 20, timeout=30)
        assert sim.poll() is None and module.poll() is None
    finally:
        graph.close()
        for proc in (sim, module):
            proc.send_signal(signal.SIGINT)
        codes = [rosproc.finish(proc, timeout=30) for proc in (sim, module)]
    for code, _, log in codes:
        assert code == 0 and 'Traceback' not in log, log


def test_sim_node_says_what_it_waits_for(tmp_path):
    sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/wait', '-p', 'min_subscribers:=2',
                        log=str(tmp_path / 'sim.log'))
    graph = PrivateGraph()
    try:
        probe = graph.add(rclpy.create_node('probe', context=graph.context))
        probe.create_subscription(RobotState, '/wait/state/robot', lambda m: None, QOS)

        def said():
            return '1 of 2 subscribers on /wait/state/robot' in (tmp_path / 'sim.log').read_text()
        assert graph.spin_until(said, timeout=30), (tmp_path / 'sim.log').read_text()
    finally:
        graph.close()
        sim.send_signal(signal.SIGINT)
        code, _, log = rosproc.finish(sim, timeout=30)
    assert code == 0, log
    assert '0 of 1 publisher on /wait/action' in log

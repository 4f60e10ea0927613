"""sim_node in a real process, answering a scripted controller, in lockstep and realtime."""

import dataclasses
import math
import time

from can_msgs.msg import Action, ObstacleState
from can_msgs.srv import Reset
from can_sim.config import default_config
from can_sim.env import make_env
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
import rosproc
from scripted import (call_until_answered, p_controller, PrivateGraph, QOS, ScriptedController,
                      shutdown_context)

pytestmark = pytest.mark.ros

TASK = 'point_mass:reach+obstacle'


_STARTED = []


def _start_sim(*params: str):
    args = ['-r', '__ns:=/sim', '-p', f'task:={TASK}', '-p', 'seed:=7',
            '-p', 'random_level:=1.0', *[x for p in params for x in ('-p', p)]]
    proc = rosproc.start('can_sim', 'sim_node', *args)
    _STARTED.append(proc)
    return proc


@pytest.fixture
def graph():
    g = PrivateGraph()
    yield g
    g.close()
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_lockstep_episode_is_exact_and_reproducible(graph):
    sim = _start_sim('mode:=lockstep', 'max_episodes:=2', 'episode_steps:=40')
    ctrl = graph.add(ScriptedController(graph.context, p_controller))
    obstacles = []
    ctrl.create_subscription(ObstacleState, 'state/obstacle_0', obstacles.append, QOS)
    done = graph.spin_until(lambda: sim.poll() is not None, timeout=60)
    code, _, err = rosproc.interrupt(sim)
    assert done and code == 0, err
    assert 'fallbacks=0 rejected=0' in err
    episodes = sorted({r.episode for r in ctrl.rewards})
    assert episodes == [0, 1]
    # The same seed and the same scripted actions, in process: bit-identical states and rewards.
    # The same episode length too: which draws are feasible depends on it (the obstacle must
    # leave the target zone free at some time of the episode).
    env = make_env(TASK, num_envs=1,
                   config=dataclasses.replace(default_config('point_mass'), episode_steps=40))
    env.reset(seed=7, random_level=1.0)
    states = iter(ctrl.states)
    for reward in ctrl.rewards:
        state = next(states)
        rec = env.robot_record().to_single(0)
        assert (state.episode, state.step) == (reward.episode, reward.step)
        assert list(state.joint_positions) == rec['joint_positions']
        assert list(state.joint_velocities) == rec['joint_velocities']
        result = env.step(np.asarray([p_controller(state)]))
        assert reward.rewards.tolist() == result.terms[0].tolist()
        assert reward.total == pytest.approx(sum(reward.rewards), abs=1e-12)
        assert list(reward.terms) == ['reach', 'obstacle_0']
        assert not reward.fallback
        if result.terminated[0] or result.truncated[0]:
            assert reward.terminated == bool(result.terminated[0])
            assert reward.truncated == bool(result.truncated[0])
            env.reset_envs(np.ones(1, bool), 1.0)
    # Each episode's final state (after its last step) is published too, with its obstacle.
    assert [(m.episode, m.step) for m in ctrl.finals] == [
        (r.episode, r.step + 1) for r in ctrl.rewards if r.terminated or r.truncated]
    assert len(obstacles) == len(ctrl.states) + len(ctrl.finals)


def test_realtime_steps_at_its_rate_and_falls_back_when_the_controller_stops(graph):
    sim = _start_sim('mode:=realtime', 'rate_hz:=50.0', 'episode_steps:=1000')
    ctrl = graph.add(ScriptedController(graph.context, p_controller))
    assert graph.spin_until(lambda: len(ctrl.rewards) >= 60, timeout=30)
    window = ctrl.rewards[5:60]
    # The median period, not the mean: a machine that holds sim_node up once (seen: 38.8 Hz
    # over this window on a loaded machine) re-phases its timer and slips the mean, while
    # a timer at the wrong rate moves every period.
    periods = sorted((b.stamp_ns - a.stamp_ns) * 1e-9 for a, b in zip(window, window[1:]))
    assert periods[len(periods) // 2] == pytest.approx(1 / 50.0, rel=0.1), periods
    answered = [r for r in ctrl.rewards if not r.fallback]
    assert len(answered) >= 0.9 * len(ctrl.rewards)
    ctrl.answering = False
    count = len(ctrl.rewards)
    assert graph.spin_until(lambda: len(ctrl.rewards) >= count + 10, timeout=10)
    late = ctrl.rewards[count + 2:]
    assert late and all(r.fallback and r.fallback_reason == 'timeout' for r in late)
    assert all(r.applied_action.tolist() == [0.0, 0.0] for r in late)
    _, _, err = rosproc.interrupt(sim)
    assert 'fallbacks=' in err and 'fallbacks=0 ' not in err


@pytest.mark.parametrize('corruption, reason', [
    (lambda a: Action(**{**_fields(a), 'action': [1.0, 2.0, 3.0]}), '3 values'),
    (lambda a: Action(**{**_fields(a), 'action': [math.nan, 0.0]}), 'not finite'),
    (lambda a: Action(**{**_fields(a), 'action': [math.inf, 0.0]}), 'not finite'),
    (lambda a: Action(**{**_fields(a), 'step': a.step + 5}), 'current is episode'),
])
def test_bad_actions_are_rejected_counted_and_never_integrated(graph, corruption, reason):
    sim = _start_sim('mode:=lockstep', 'action_timeout:=0.3', 'episode_steps:=1000')
    ctrl = graph.add(ScriptedController(graph.context, p_controller, corrupt=corruption))
    assert graph.spin_until(lambda: len(ctrl.rewards) >= 4, timeout=30)
    code, _, err = rosproc.interrupt(sim)
    assert code == 0, err
    assert reason in err
    for r in ctrl.rewards:
        assert r.fallback and r.fallback_reason.startswith('rejected: ')
        assert reason in r.fallback_reason
        assert r.applied_action.tolist() == [0.0, 0.0]
        assert all(math.isfinite(x) for x in r.rewards)
    assert 'rejected=0' not in err


def test_reset_service_reseeds_and_checks_its_request(graph):
    sim = _start_sim('mode:=lockstep', 'episode_steps:=1000')
    ctrl = graph.add(ScriptedController(graph.context, p_controller))
    ctrl.answering = False
    client = ctrl.create_client(Reset, 'reset')
    assert graph.spin_until(client.service_is_ready, timeout=30)

    def call(**kwargs):
        future = client.call_async(Reset.Request(**kwargs))
        assert graph.spin_until(future.done, timeout=20)
        return future.result()

    # A ready client's first response can be lost while the server's response writer has not
    # matched this client's reader yet (Fast DDS; can_ros.service_call.SETTLE_S; a full-suite
    # run here lost one). A refused request changes nothing: sent again until one answer comes,
    # it shows the response path is there before the calls that reset.
    refused = call_until_answered(
        graph, client, Reset.Request(seed=-1, random_level=2.0, attributes=[]), timeout=30)
    assert refused is not None and not refused.success
    response = call(seed=123, random_level=0.5, attributes=[])
    assert response.success and response.episode == 1, response.message
    assert graph.spin_until(lambda: any(m.episode == 1 for m in ctrl.states), timeout=20)
    state = next(m for m in ctrl.states if m.episode == 1)
    env = make_env(TASK, num_envs=1)
    env.reset(seed=123, random_level=0.5)
    assert list(state.joint_positions) == env.robot_record().to_single(0)['joint_positions']
    assert list(state.target) == env.robot_record().to_single(0)['target']
    bad = call(seed=-1, random_level=2.0, attributes=[])
    assert not bad.success and 'random_level' in bad.message
    bad = call(seed=-1, random_level=-1.0, attributes=['door'])
    assert not bad.success and 'door' in bad.message
    plain = call(seed=-1, random_level=-1.0, attributes=['obstacle'])
    assert plain.success and plain.task == TASK and plain.episode == 2
    code, _, err = rosproc.interrupt(sim)
    assert code == 0, err


def test_bad_parameters_stop_the_node_with_a_clear_message():
    proc = _start_sim('mode:=bogus')
    code, _, err = rosproc.finish(proc, timeout=30)
    assert code == 2 and 'bogus' in err
    proc = _start_sim('rate_hz:=fast')
    code, _, err = rosproc.finish(proc, timeout=30)
    assert code == 2 and 'rate_hz' in err


def _fields(msg):
    return {f: getattr(msg, f) for f in msg.get_fields_and_field_types()}


def test_parameter_file_applies_in_a_namespace(tmp_path, repo_root):
    params = tmp_path / 'sim.yaml'
    text = (repo_root / 'can_sim' / 'config' / 'sim_node.yaml').read_text()
    text = text.replace('task: point_mass:reach+obstacle', 'task: point_mass:reach+door')
    params.write_text(text.replace('mode: lockstep', 'mode: realtime'))
    proc = rosproc.start('can_sim', 'sim_node', '--params-file', str(params),
                         '-r', '__ns:=/deep/ns', '-p', 'max_episodes:=1', '-p',
                         'start_timeout:=0.5', '-p', 'episode_steps:=5', '-p', 'rate_hz:=100.0')
    code, _, err = rosproc.finish(proc, timeout=60)
    assert code == 0, err
    assert 'point_mass:reach+door in realtime mode' in err


@pytest.mark.parametrize('rate_hz, period_s', [(50.0, 1.0 / 30), (200.0, 4.0 / 30)])
def test_the_realtime_scene_comes_30_times_a_wall_second(rate_hz, period_s):
    # Simulated time runs rate_hz * control_dt (0.02 s) times as fast as the wall: at 200 Hz
    # 30 Hz of simulated time was a scene on 60 % of the steps, each ~1 ms of marker building.
    from can_sim.ros.sim_node import SimNode
    context = Context()
    rclpy.init(context=context)
    try:
        node = SimNode(context=context, cli_args=[
            '--ros-args', '-p', 'mode:=realtime', '-p', f'rate_hz:={rate_hz}'])
        try:
            assert node.scene_period_ns == round(period_s * 1e9)
        finally:
            node.destroy_node()
    finally:
        shutdown_context(context)


def test_no_scene_is_built_while_no_one_subscribes_to_it():
    # A scene is ~1 ms of markers on the control thread (a quarter of a composed 5-module
    # lockstep step, profiled): with no rviz, recorder or other subscriber it is not built.
    from can_sim.ros.sim_node import SimNode
    from visualization_msgs.msg import MarkerArray
    context = Context()
    rclpy.init(context=context)
    try:
        node = SimNode(context=context, cli_args=['--ros-args', '-p', 'mode:=lockstep',
                                                  '-p', f'task:={TASK}'])
        viewer = rclpy.create_node('viewer', context=context)
        try:
            node.publish_state()
            assert not node.scene_wanted() and len(node.pending_scenes) == 0
            viewer.create_subscription(MarkerArray, 'scene/markers', lambda m: None, QOS)
            deadline = time.monotonic() + 10
            while not node.scene_wanted() and time.monotonic() < deadline:
                time.sleep(0.01)
            node.publish_state()
            assert len(node.pending_scenes) == 1
        finally:
            viewer.destroy_node()
            node.destroy_node()
    finally:
        shutdown_context(context)

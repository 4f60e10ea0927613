"""A live graph as ROS 2 tools see it: /clock, header stamps, the scene, diagnostics, control."""

import signal

from can_bag import open_bag
from can_msgs.msg import Action, RobotState, StepReward
from can_ros.stamps import stamp_ns
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TransformStamped
from modules_fixture import random_module
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
import rosproc
from scripted import call_once, PrivateGraph
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

pytestmark = pytest.mark.ros

NS = '/graph'
TASK = 'articulated:reach+obstacle'
DT_NS = 20_000_000  # articulated: 4 physics steps of 5 ms
LEVELS = {DiagnosticStatus.OK: 'OK', DiagnosticStatus.WARN: 'WARN',
          DiagnosticStatus.ERROR: 'ERROR'}

# The probe reads every topic of the graph in one loaded process: a queue of 10 lost a state
# message once in CI while its action and reward arrived.
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Probe:
    """Everything the test listens to, by topic."""

    def __init__(self, graph: PrivateGraph) -> None:
        self.node = graph.add(rclpy.create_node('graph_probe', context=graph.context))
        self.got: dict[str, list] = {}
        for topic, msg_type in (('/clock', Clock), (f'{NS}/state/robot', RobotState),
                                (f'{NS}/action', Action), (f'{NS}/reward', StepReward),
                                (f'{NS}/scene/markers', MarkerArray),
                                (f'{NS}/scene/joint_states', JointState),
                                (f'{NS}/scene/end_effector_pose', PoseStamped),
                                (f'{NS}/scene/end_effector_tf', TransformStamped),
                                ('/diagnostics', DiagnosticArray)):
            self.got[topic] = []
            self.node.create_subscription(msg_type, topic, self.got[topic].append, QOS)

    def statuses(self, name: str, since: int = 0) -> list[DiagnosticStatus]:
        """Every status named ``name`` received (from the ``since``-th array on)."""
        return [s for a in self.got['/diagnostics'][since:] for s in a.status if s.name == name]


def _stop(*procs):
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    return [rosproc.finish(proc, timeout=40) for proc in procs]


def test_sim_time_stamps_scene_diagnostics_and_single_stepping(tmp_path):
    base = random_module(tmp_path, 'articulated', 'reach', 1)
    obstacle = random_module(tmp_path, 'articulated', 'obstacle', 2)
    common = ['-r', f'__ns:={NS}', '-p', 'use_sim_time:=true']
    modules = [
        rosproc.start('can_policy', 'attribute_node', *common, '-r', '__node:=base',
                      '-p', f'module:={base}', '-r', f'action_out:={NS}/base/action',
                      log=str(tmp_path / 'base.log')),
        rosproc.start('can_policy', 'attribute_node', *common, '-r', '__node:=obstacle_0',
                      '-p', f'module:={obstacle}', '-p', 'instance:=obstacle_0',
                      '-r', f'action_in:={NS}/base/action', '-r', f'action_out:={NS}/action',
                      log=str(tmp_path / 'obstacle.log'))]
    recorder = rosproc.start(
        'can_bag', 'recorder', *common, '-p', f'output:={tmp_path / "bag"}',
        '-p', 'discovery_interval:=0.1',
        '-p', 'type_packages:=[can_msgs, visualization_msgs, sensor_msgs, geometry_msgs]',
        log=str(tmp_path / 'recorder.log'))
    sim = rosproc.start('can_sim', 'sim_node', *common, '-p', f'task:={TASK}',
                        '-p', 'mode:=lockstep', '-p', 'episode_steps:=30',
                        '-p', 'action_timeout:=2.0', '-p', 'min_subscribers:=4',
                        log=str(tmp_path / 'sim.log'))
    graph = PrivateGraph()
    try:
        probe = Probe(graph)
        got = probe.got
        assert graph.spin_until(lambda: len(got[f'{NS}/reward']) >= 40, timeout=60), \
            (tmp_path / 'sim.log').read_text()

        # A sample the probe lost (its process held up) comes again at the writer's next
        # heartbeat, while the next steps' messages on other topics arrive: wait until every
        # step's state and clock are in (a full-suite run read a step's action and reward
        # before its state).

        def paired():
            keys = {(m.episode, m.step) for m in got[f'{NS}/state/robot']}
            ticks = {stamp_ns(c.clock) for c in got['/clock']}
            return all((m.episode, m.step) in keys
                       for m in got[f'{NS}/action'] + got[f'{NS}/reward']) and all(
                stamp_ns(m.header.stamp) in ticks for m in got[f'{NS}/state/robot'])
        assert graph.spin_until(paired, timeout=10)

        # /clock: the simulated time, one control period per step (and per reset).
        clocks = [stamp_ns(c.clock) for c in got['/clock']]
        assert clocks == sorted(set(clocks))
        # (a reader stalled by a loaded machine may miss some: every gap is whole periods)
        assert all((b - a) % DT_NS == 0 for a, b in zip(clocks, clocks[1:]))
        # Every message of a step carries that step's simulated time in its header.
        states = {(m.episode, m.step): m for m in got[f'{NS}/state/robot']}
        for key, state in states.items():
            assert stamp_ns(state.header.stamp) in clocks and state.header.frame_id == 'world'
        for msg in got[f'{NS}/action'] + got[f'{NS}/reward']:
            state = states[(msg.episode, msg.step)]
            assert msg.header.stamp == state.header.stamp, (msg.episode, msg.step)
        final = [m for m in got[f'{NS}/state/robot'] if m.final][0]
        first = states[(final.episode + 1, 0)]
        assert stamp_ns(first.header.stamp) - stamp_ns(final.header.stamp) == DT_NS

        # The scene, every step in lockstep, in the frame 'world', stamped as the step.
        # (the arrays are the largest messages of a step and may arrive after the next steps'
        # states: a full-suite run had 39 of them for 42 states; wait for them as for paired)
        assert graph.spin_until(lambda: len(got[f'{NS}/scene/markers']) >= len(states) - 2,
                                timeout=10)
        arrays = got[f'{NS}/scene/markers']
        markers = arrays[-1].markers
        assert markers[0].action == Marker.DELETEALL
        by_ns = {(m.ns, m.id): m for m in markers[1:]}
        assert {'target', 'robot', 'obstacle_0'} == {ns for ns, _ in by_ns}
        assert by_ns[('robot', 1)].type == Marker.LINE_STRIP
        assert len(by_ns[('robot', 1)].points) == 5  # joint 1 .. tip
        assert all(m.header.frame_id == 'world' for m in markers)
        joints = got[f'{NS}/scene/joint_states'][-1]
        assert list(joints.name) == ['joint_1', 'joint_2', 'joint_3', 'joint_4', 'base_slide']
        # The graph runs on while the probe spins: pair the newest pose with the tf of its step.
        tfs = {stamp_ns(t.header.stamp): t for t in got[f'{NS}/scene/end_effector_tf']}
        pose = [p for p in got[f'{NS}/scene/end_effector_pose']
                if stamp_ns(p.header.stamp) in tfs][-1]
        tf = tfs[stamp_ns(pose.header.stamp)]
        assert pose.header.frame_id == tf.header.frame_id == 'world'
        assert tf.child_frame_id == 'end_effector'
        assert (pose.pose.position.x, pose.pose.position.y) == (
            tf.transform.translation.x, tf.transform.translation.y)
        by_stamp = {stamp_ns(s.header.stamp): s for s in states.values()}
        ee_state = by_stamp[stamp_ns(pose.header.stamp)]
        assert [pose.pose.position.x, pose.pose.position.y] == list(ee_state.end_effector)

        # Diagnostics from every node, 1 Hz, stamped with each node's (simulated) clock.
        assert graph.spin_until(lambda: all(probe.statuses(f'{NS}/{n}') for n in (
            'sim_node: simulation', 'base: module', 'obstacle_0: module',
            'recorder: recording')), timeout=10)

        def recording():
            return [{v.key: v.value for v in s.values}
                    for s in probe.statuses(f'{NS}/recorder: recording')]
        assert graph.spin_until(lambda: any(
            int(r.get(f'{NS}/scene/markers written', 0)) > 0 for r in recording()), timeout=10)
        assert recording()[-1][f'{NS}/state/robot lost'] == '0'

        def module_values():
            return [{v.key: v.value for v in s.values}
                    for s in probe.statuses(f'{NS}/obstacle_0: module')]
        assert graph.spin_until(lambda: any(v['latency p99 ms'] for v in module_values()),
                                timeout=10)
        values = [v for v in module_values() if v['latency p99 ms']][-1]
        assert values['lifecycle state'] == 'active' and float(values['latency p99 ms']) > 0
        sim_arrays = [a for a in got['/diagnostics']
                      if a.status and a.status[0].name == f'{NS}/sim_node: simulation']
        assert stamp_ns(sim_arrays[-1].header.stamp) < 10**12  # simulated, not wall, time

        # pause / step / unpause.
        clients = {n: probe.node.create_client(Trigger, f'{NS}/{n}')
                   for n in ('pause', 'step', 'unpause')}

        def call(name):
            response = call_once(graph, clients[name], Trigger.Request(), timeout=20)
            assert response is not None, f'{name}: no answer in 20 s'
            return response

        assert not call('step').success  # not paused
        assert call('pause').success
        graph.spin_until(lambda: False, timeout=0.5)
        count = len(got[f'{NS}/reward'])
        graph.spin_until(lambda: False, timeout=1.0)
        assert len(got[f'{NS}/reward']) == count
        since = len(got['/diagnostics'])
        assert graph.spin_until(lambda: probe.statuses(f'{NS}/sim_node: simulation', since),
                                timeout=5)
        paused = probe.statuses(f'{NS}/sim_node: simulation', since)[-1]
        assert paused.level == DiagnosticStatus.OK and paused.message == 'paused'
        for k in range(1, 4):
            result = call('step')
            assert result.success, result.message
            assert graph.spin_until(lambda: len(got[f'{NS}/reward']) == count + k, timeout=10)
            graph.spin_until(lambda: False, timeout=0.3)
            assert len(got[f'{NS}/reward']) == count + k  # exactly one step each
        assert call('unpause').success
        # The command-line stand-in for `ros2 service call ... std_srvs/srv/Trigger`.
        code, _, err = rosproc.finish(rosproc.start(
            'can_ros', 'trigger', '-p', f'service:={NS}/step'), timeout=60)
        assert code == 1 and 'not paused' in err, err
        assert graph.spin_until(lambda: len(got[f'{NS}/reward']) > count + 10, timeout=20)

        # A module that stops answering: the lockstep graph stands still (ERROR), then falls
        # back after action_timeout (WARN or ERROR).
        _stop(modules[1])
        since = len(got['/diagnostics'])
        assert graph.spin_until(lambda: any(
            s.level == DiagnosticStatus.ERROR and 'no step' in s.message
            for s in probe.statuses(f'{NS}/sim_node: simulation', since)), timeout=10)
        assert graph.spin_until(lambda: any(
            'fell back' in s.message or 'fallbacks' in s.message
            for s in probe.statuses(f'{NS}/sim_node: simulation', since)), timeout=15)
        levels = {LEVELS[s.level] for s in probe.statuses(f'{NS}/sim_node: simulation', since)}
        assert 'ERROR' in levels, levels
    finally:
        graph.close()
        results = _stop(sim, *modules, recorder)
    assert results[0][0] == 0, results[0][2]
    # The recorder honours use_sim_time: log times are the simulated clock (< 1000 s here).
    bag = open_bag(tmp_path / 'bag')
    log_times = [m.log_time_ns for m in bag.messages(topics=[f'{NS}/state/robot'])]
    assert log_times and max(log_times) < 10**12 and log_times == sorted(log_times)

"""
The cascade split across hosts (network namespaces, tests/hosts.py) over Fast DDS.

Discovery without multicast: the hosts sit on separate subnets behind a router, which does not
forward multicast, so nodes find each other only through the Fast DDS discovery server
(ROS_DISCOVERY_SERVER) or ROS_STATIC_PEERS. The lockstep chain across the hosts must equal the
in-process cascade to 1e-6; without either setting the hosts must not see each other.
"""

import os
from pathlib import Path
import re

from can_bringup.graph import cascade
from can_policy.offline.bag_transitions import decoded_messages
from cascade_reference import assert_chain_matches, chain_modules, replay_in_process
import hosts
import pytest

WHY = hosts.unavailable()
pytestmark = [pytest.mark.ros, pytest.mark.skipif(WHY is not None, reason=WHY or '')]

TASK = 'point_mass:reach+obstacle+door+speed_limit+force'
KINDS = ['obstacle', 'door', 'speed_limit', 'force']
STEPS = 25
LAYOUTS = {
    # sim | base + obstacle | door + speed limit + force + recorder: every hop of the chain
    # but one crosses hosts (state to the modules, obstacle to door, the final action back).
    'three_hosts': {'sim': ['sim_node'], 'front': ['base', 'obstacle_0'],
                    'back': ['door_0', 'speed_limit_0', 'force_0', 'recorder']},
    # The simulator (and the recorder) on the robot's computer, every module on another.
    'two_hosts': {'robot': ['sim_node', 'recorder'],
                  'modules': ['base', 'obstacle_0', 'door_0', 'speed_limit_0', 'force_0']},
}
"""Node names (those of can_bringup.graph.cascade) on each host."""


def actions_by_topic(bag: Path, topics) -> dict:
    """Return each topic's recorded Action messages in step order."""
    seen = {t: [] for t in topics}
    for topic, _, _, msg in decoded_messages([bag]):
        if topic in seen:
            seen[topic].append(msg)
    return {t: sorted(m, key=lambda a: a.step) for t, m in seen.items()}


@pytest.mark.parametrize('layout, mode', [('three_hosts', 'server'), ('two_hosts', 'peers')])
def test_lockstep_chain_across_hosts_equals_the_in_process_cascade(tmp_path, layout, mode):
    paths, instances = chain_modules(tmp_path, 'point_mass', KINDS)
    description = cascade(TASK, dict(zip(instances, map(str, paths))), '/split', sim={
        'mode': 'lockstep', 'seed': 3, 'max_episodes': 1, 'episode_steps': STEPS,
        'start_delay': 1.0})
    topics = [description.action_topic(inst) for inst in instances]
    with hosts.Hosts(list(LAYOUTS[layout])) as net:
        graph = hosts.SplitGraph(net, LAYOUTS[layout], mode, description, tmp_path)
        try:
            graph.start_cascade()
            # Every node runs in its host's namespace (the recorder has seen them all).
            assert net.running_in_place()
            sim = graph.start_sim()
            code = sim.wait(timeout=120)
        finally:
            graph.stop()
        own = os.stat('/proc/self/ns/net').st_ino  # and none of those is this test's
        assert own not in {os.stat(f'/run/netns/{net.netns(h)}').st_ino for h in net.names}
    log = Path(sim.log_path).read_text()
    assert code == 0, log
    assert 'fallbacks=0 rejected=0' in log, log
    seen = actions_by_topic(graph.bag, topics)
    assert all(len(seen[t]) == STEPS for t in topics), {t: len(m) for t, m in seen.items()}
    reference = replay_in_process(TASK, paths, instances, seed=3, n_steps=STEPS)
    assert_chain_matches(seen, topics, reference)


def test_unavailable_says_why(monkeypatch):
    monkeypatch.setattr(os, 'geteuid', lambda: 1000)
    assert hosts.unavailable() == 'creating network namespaces needs root'


def test_without_a_discovery_server_or_peers_the_hosts_do_not_see_each_other(tmp_path):
    import rosproc
    with hosts.Hosts(['a', 'b']) as net:
        env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
               'ROS_DISCOVERY_SERVER': '', 'ROS_STATIC_PEERS': ''}
        echo = [rosproc.executable('can_ros', 'topic_echo'), '--ros-args', '-p',
                'type:=std_msgs/msg/String', '-r', 'topic:=/probe', '-p', 'count:=1',
                '-p', 'timeout:=6.0']
        pub = [rosproc.executable('can_ros', 'topic_pub'), '--ros-args', '-p',
               'type:=std_msgs/msg/String', '-p', "values:='{data: hi}'", '-p', 'count:=80',
               '-r', 'topic:=/probe']
        # Two echoes: one beside the publisher (multicast discovery works within a host), one
        # on the other host (it cannot reach across the router).
        near = net.start('a', echo, tmp_path / 'near.log', env)
        far = net.start('b', echo, tmp_path / 'far.log', env)
        net.start('a', pub, tmp_path / 'pub.log', env)
        near_code, far_code = near.wait(timeout=60), far.wait(timeout=60)
    assert near_code == 0, (tmp_path / 'near.log').read_text()
    assert far_code != 0 and 'timeout: 0 of 1' in (tmp_path / 'far.log').read_text()


def test_the_compose_hosts_variant_runs_each_hosts_share_on_its_host(tmp_path):
    import rosproc
    from modules_fixture import random_module
    root = Path(__file__).resolve().parents[1]
    files = ['-f', str(root / 'compose.yaml'), '-f', str(root / 'compose.hosts.yaml')]
    launcher = rosproc.executable('can_bringup', 'compose_up')
    with hosts.Hosts(['robot', 'modules']) as net:
        server = f'{net.address("robot")}:{hosts.DISCOVERY_PORT}'
        # The shell's variables win over the env file's (as in compose): this test's hosts.
        env = {**os.environ, 'CAN_DISCOVERY_ADDRESS': net.address('robot'),
               'CAN_DISCOVERY_SERVER': server, 'CAN_BAGS': str(tmp_path / 'bags'),
               'CAN_MAX_EPISODES': '1', 'CAN_EPISODE_STEPS': '15',
               'CAN_BASE_MODULE': str(random_module(tmp_path, 'point_mass', 'reach', seed=1)),
               'CAN_OBSTACLE_MODULE': str(random_module(tmp_path, 'point_mass', 'obstacle',
                                                        seed=2))}
        net.start('modules', [launcher, *files, '--env-file',
                              str(root / 'deploy/hosts/modules.env'), '--allow-network-discovery'],
                  tmp_path / 'modules_host.log', env)
        robot = net.start('robot', [launcher, *files, '--env-file',
                                    str(root / 'deploy/hosts/robot.env'),
                                    '--allow-network-discovery', '--exit-code-from', 'sim'],
                          tmp_path / 'robot_host.log', env)
        try:
            code = robot.wait(timeout=180)
        finally:
            net.stop('modules')
    robot_log = (tmp_path / 'robot_host.log').read_text()
    modules_log = (tmp_path / 'modules_host.log').read_text()
    assert code == 0, robot_log[-3000:]
    # Each host ran its share: sim, recorder and the discovery server here, the modules there.
    assert 'discovery-1' in robot_log and 'base-1' not in robot_log
    assert 'base-1' in modules_log and 'obstacle_0-1' in modules_log and 'sim-1' not in modules_log
    assert re.search(r'sim-1 +\| sim_node: steps=15 episodes=1 fallbacks=0 rejected=0', robot_log)
    bags = list((tmp_path / 'bags').glob('rosbag2_*'))
    assert len(bags) == 1
    steps = {msg.step for topic, _, _, msg in decoded_messages(bags) if topic == '/can/reward'}
    assert steps == set(range(15))

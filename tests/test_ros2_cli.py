"""The `ros2` stand-in's verbs against real nodes in other processes: sim_node, lifecycle."""

import functools
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import pytest
import rosproc

pytestmark = pytest.mark.ros
HERE = pathlib.Path(__file__).resolve().parent
ROS2 = shutil.which('ros2')


def ros2(*args: str, timeout: float = 60) -> subprocess.Popen:
    """Start ``ros2 ARGS...`` with its output on pipes."""
    assert ROS2, 'no ros2 on PATH (run the tests with ./test.sh)'
    return subprocess.Popen([ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def run_all(*commands: tuple[str, ...], timeout: float = 60) -> list[tuple[int, str, str]]:
    """Run the commands at the same time (each discovers on its own); their results, in order."""
    procs = [ros2(*c) for c in commands]
    return [rosproc.finish(p, timeout) for p in procs]


def discovery_retried(test):
    """
    Rerun a test up to 3 times when an assertion fails.

    Each ros2 command discovers the graph on its own and answers from one look at it: on a
    loaded machine an endpoint may not be announced yet (a CI run missed /cli/reset once).
    """
    @functools.wraps(test)
    def run(*args, **kwargs):
        for attempt in range(3):
            try:
                return test(*args, **kwargs)
            except AssertionError:
                if attempt == 2:
                    raise
                time.sleep(2.0)
    return run


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """Start a waiting lockstep sim_node in /cli and an unconfigured lifecycle node."""
    logs = tmp_path_factory.mktemp('cli')
    sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/cli', '-p', 'min_subscribers:=5',
                        '-p', 'task:=point_mass:reach+obstacle', log=str(logs / 'sim.log'))
    talker = subprocess.Popen([sys.executable, str(HERE / 'lifecycle_talker.py')],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # Both log a line once their publishers and services exist (seconds on a loaded machine).
    assert talker.stdout.readline().strip() == 'ready'
    assert rosproc.wait_until(lambda: 'lockstep mode' in (logs / 'sim.log').read_text(), 60)
    yield
    for proc in (sim, talker):
        proc.send_signal(signal.SIGINT)
    assert rosproc.finish(sim, 20)[0] == 0
    rosproc.finish(talker, 20)


@discovery_retried
def test_introspection_verbs_print_what_ros2cli_prints(graph):
    nodes, topics, info, topic_info, services, params, get = run_all(
        ('node', 'list'), ('topic', 'list', '-t'), ('node', 'info', '/cli/sim_node'),
        ('topic', 'info', '/cli/state/robot'), ('service', 'list', '-t'),
        ('param', 'list', '/cli/sim_node'), ('param', 'get', '/cli/sim_node', 'mode'))
    for code, out, err in (nodes, topics, info, topic_info, services, params, get):
        assert code == 0, out + err
    assert {'/cli/sim_node', '/lc_talker'} <= set(nodes[1].split()), nodes
    assert not any(line.startswith('/_ros2cli') for line in nodes[1].splitlines())
    lines = topics[1].splitlines()
    assert '/cli/state/robot [can_msgs/msg/RobotState]' in lines
    assert '/cli/state/obstacle_0 [can_msgs/msg/ObstacleState]' in lines
    assert lines == sorted(lines)
    text = info[1]
    assert text.startswith('/cli/sim_node\n  Subscribers:\n    /cli/action: can_msgs/msg/Action')
    assert '  Publishers:\n' in text and '    /cli/reward: can_msgs/msg/StepReward' in text
    assert '  Service Servers:\n' in text and '    /cli/reset: can_msgs/srv/Reset' in text
    assert topic_info[1].splitlines()[:2] == [
        'Type: can_msgs/msg/RobotState', 'Publisher count: 1']
    assert '/cli/reset [can_msgs/srv/Reset]' in services[1].splitlines()
    assert '  mode' in params[1].splitlines() and '  action_topic' in params[1].splitlines()
    assert get[1] == 'String value is: lockstep\n'


@discovery_retried
def test_param_set_then_get_and_a_refusal(graph):
    code, out, err = rosproc.finish(ros2('param', 'set', '/cli/sim_node', 'paused', 'true'), 60)
    assert code == 0 and out == 'Set parameter successful\n', out + err
    code, out, err = rosproc.finish(ros2('param', 'get', '/cli/sim_node', 'paused'), 60)
    assert out == 'Boolean value is: True\n', out + err
    code, out, err = rosproc.finish(ros2('param', 'set', '/cli/sim_node', 'task', 'x'), 60)
    assert code == 1 and err.startswith('Setting parameter failed'), out + err
    code, out, err = rosproc.finish(ros2('param', 'get', '/cli/no_such_node', 'x',
                                         '--spin-time', '2'), 60)
    assert code == 1 and 'Node not found' in err and 'Traceback' not in err


def test_service_call_resets_the_simulation(graph):
    code, out, err = rosproc.finish(ros2('service', 'call', '/cli/reset', 'can_msgs/srv/Reset',
                                         '{seed: 3, random_level: 0.5}'), 60)
    assert code == 0, out + err
    assert 'requester: making request: can_msgs.srv.Reset_Request(seed=3' in out
    assert 'response:\ncan_msgs.srv.Reset_Response(success=True' in out


def test_pub_reaches_echo_and_hz_measures_the_rate():
    echo = ros2('topic', 'echo', '/cli_chat', 'std_msgs/msg/String', '--once')
    pub = ros2('topic', 'pub', '-r', '20', '/cli_chat', 'std_msgs/msg/String', '{data: hi}')
    hz = ros2('topic', 'hz', '/cli_chat')
    code, out, err = rosproc.finish(echo, 60)
    assert code == 0 and out == 'data: hi\n---\n', out + err
    assert rosproc.wait_until(lambda: False, 4.0) is False  # let hz see a few seconds
    hz.send_signal(signal.SIGINT)
    code, out, err = rosproc.finish(hz, 20)
    assert code == 0, err
    rates = [float(line.split()[-1]) for line in out.splitlines()
             if line.startswith('average rate:')]
    # The last line's window is the longest (as ros2cli's); a loaded reader may take the first
    # few messages in one batch, so an early short window can read high.
    assert rates and 10 < rates[-1] < 30, out
    pub.send_signal(signal.SIGINT)
    code, out, err = rosproc.finish(pub, 20)
    assert code == 0 and out.startswith('publisher: beginning loop\npublishing #1: '
                                        "std_msgs.msg.String(data='hi')"), out + err


def test_lifecycle_verbs_drive_a_standard_lifecycle_node(graph):
    for attempt in range(6):  # read-only queries: asked again when discovery was late
        nodes, get, transitions = run_all(('lifecycle', 'nodes'),
                                          ('lifecycle', 'get', '/lc_talker'),
                                          ('lifecycle', 'list', '/lc_talker'))
        if '/lc_talker' in nodes[1].split() and get[0] == 0 and transitions[0] == 0:
            break
    # Only managed nodes: sim_node is not one. (A lifecycle node of an earlier test that is
    # still being undiscovered may appear beside the talker on a loaded machine.)
    listed = nodes[1].split()
    assert nodes[0] == 0 and '/lc_talker' in listed and '/cli/sim_node' not in listed, nodes
    assert get[1] == 'unconfigured [1]\n', get
    assert transitions[1].startswith(
        '- configure [1]\n\tStart: unconfigured\n\tGoal: configuring'), transitions
    for transition in ('configure', 'activate'):
        code, out, err = rosproc.finish(ros2('lifecycle', 'set', '/lc_talker', transition), 60)
        assert code == 0 and out == 'Transitioning successful\n', out + err
    echo, get, bogus, not_managed = run_all(
        ('topic', 'echo', '/lifecycle_chatter', '--once', '--field', 'data'),
        ('lifecycle', 'get', '/lc_talker'), ('lifecycle', 'set', '/lc_talker', 'bogus'),
        ('lifecycle', 'get', '/cli/sim_node', '--spin-time', '6'))
    assert echo[0] == 0 and echo[1].startswith('lifecycle message '), echo
    assert get[1] == 'active [3]\n', get
    assert bogus[0] == 1 and 'Unknown transition requested' in bogus[2], bogus
    assert '- deactivate [4]' in bogus[2]
    assert not_managed[0] == 1 and 'not a lifecycle node' in not_managed[2], not_managed


ERRORS = [
    (('topic', 'pub', '/x', 'can_msgs/msg/NoSuch'), 2, "has no 'NoSuch'"),
    (('topic', 'pub', '/x', 'can_msgs/msg/Action', '{nope: 1}'), 2, "no field(s) ['nope']"),
    (('topic', 'pub', '/x', 'can_msgs/msg/Action', '[1, 2]'), 2, 'must be a YAML mapping'),
    (('topic', 'echo', '/nobody', '--once', '--timeout', '1'), 1, 'did not appear'),
    (('topic', 'info', '/nobody', '--spin-time', '1'), 1, "Unknown topic '/nobody'"),
    (('topic', 'lisst'), 2, "invalid choice: 'lisst'"),
]


def test_errors_are_one_line():
    for (args, code, words), (got, out, err) in zip(ERRORS, run_all(*[e[0] for e in ERRORS])):
        assert got == code, (args, out, err)
        assert words in err and 'Traceback' not in err, (args, err)

"""The packages' executables resolve as ros2run resolves them and exchange messages over DDS."""

import configparser
import json
import os
import signal
import time

from ament_index_python.packages import get_package_prefix
from can_msgs.msg import Action
from can_ros.cli.common import CliNode
from can_ros.cli.topic import publish_loop, wait_for_subscriptions
from can_ros.convert import message_to_dict
from can_ros.run import ExecutableNotFound, find_executable
from msg_samples import msg_class, MSG_NAMES, sample_message, to_plain
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
import rosproc
import yaml

PACKAGES = ('can_ros', 'can_sim', 'can_bag', 'can_policy', 'can_bringup')


def _console_scripts(package: str) -> list[str]:
    """Names of the package's console scripts, from its installed entry_points.txt."""
    prefix = get_package_prefix(package)
    build = os.path.join(os.path.dirname(os.path.dirname(prefix)), 'build', package)
    parser = configparser.ConfigParser()
    parser.read(os.path.join(build, f'{package}.egg-info', 'entry_points.txt'))
    return sorted(parser['console_scripts'])


@pytest.mark.parametrize('package', PACKAGES)
def test_console_scripts_install_where_ros2_run_looks(package):
    names = _console_scripts(package)
    assert names, f'{package} declares no console scripts'
    for name in names:
        path = find_executable(package, name)
        assert path == os.path.join(get_package_prefix(package), 'lib', package, name)
        assert os.access(path, os.X_OK)


def test_unknown_executable_is_named_in_the_error():
    with pytest.raises(ExecutableNotFound, match='no_such_node'):
        find_executable('can_sim', 'no_such_node')
    with pytest.raises(ExecutableNotFound, match='no_such_pkg'):
        find_executable('no_such_pkg', 'x')


@pytest.mark.ros
def test_two_processes_exchange_every_message_with_remapped_topics():
    """A topic_pub process and a topic_echo process per message type, on remapped topics."""
    pairs = []
    for index, name in enumerate(MSG_NAMES):
        msg = sample_message(msg_class(name), seed=index)
        topic = f'/remap_test/{name.lower()}'
        type_arg = f'type:=can_msgs/msg/{name}'
        echo = rosproc.start('can_ros', 'topic_echo', '-p', type_arg, '-p', 'count:=3',
                             '-p', 'timeout:=60.0', '-r', f'topic:={topic}')
        # The value is YAML inside the parameter: quote it so rcl reads it as a string.
        values = yaml.safe_dump(message_to_dict(msg), default_flow_style=True, width=10**6)
        pub = rosproc.start('can_ros', 'topic_pub', '-p', type_arg, '-p', 'count:=3',
                            '-p', 'rate:=20.0', '-p', 'wait_timeout:=60.0',
                            '-p', f"values:='{values.strip()}'", '-r', f'topic:={topic}')
        pairs.append((name, msg, echo, pub))
    for name, msg, echo, pub in pairs:
        code, _, err = rosproc.finish(pub, timeout=90)
        assert code == 0, f'topic_pub {name} exited {code}: {err}'
        assert 'acknowledged' not in err, err
        # Longer than the echo's own timeout: a miss is its line, "timeout: 2 of 3 messages".
        code, out, err = rosproc.finish(echo, timeout=90)
        assert code == 0, f'topic_echo {name} exited {code}: {err}'
        received = [json.loads(line) for line in out.splitlines()]
        assert len(received) == 3
        for got in received:
            assert got == to_plain(msg), name


@pytest.mark.ros
def test_echo_on_another_topic_receives_nothing():
    """The remapping is what connects the two: a different name gets no message."""
    type_arg = 'type:=can_msgs/msg/Action'
    echo = rosproc.start('can_ros', 'topic_echo', '-p', type_arg, '-p', 'count:=1',
                         '-p', 'timeout:=4.0', '-r', 'topic:=/remap_test/elsewhere')
    pub = rosproc.start('can_ros', 'topic_pub', '-p', type_arg, '-p', 'count:=20',
                        '-p', 'wait_subscribers:=0', '-r', 'topic:=/remap_test/here')
    code, out, _ = rosproc.finish(echo, timeout=30)
    rosproc.finish(pub, timeout=30)
    assert code == 1 and out == ''


@pytest.mark.ros
def test_publishing_waits_for_acknowledgement_and_says_when_none_came(capsys):
    """A stopped subscriber acknowledges nothing: the publisher waits ack_timeout, then says so."""
    topic = '/ack_test/action'
    echo = rosproc.start('can_ros', 'topic_echo', '-p', 'type:=can_msgs/msg/Action',
                         '-p', 'count:=3', '-p', 'timeout:=60.0', '-r', f'topic:={topic}')
    try:
        with CliNode() as cli:
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            publisher = cli.node.create_publisher(Action, topic, qos)
            assert wait_for_subscriptions(cli, publisher, 1, timeout=60)
            cli.spin_for(1.0)
            os.kill(echo.pid, signal.SIGSTOP)
            started = time.monotonic()
            sent = publish_loop(cli, publisher, Action(step=7), rate=0.0, times=3,
                                keep_alive=0.0, settle=0.0, ack_timeout=1.0)
            waited = time.monotonic() - started
    finally:
        os.kill(echo.pid, signal.SIGCONT)
        # What it had not acknowledged went with the publisher (here the resumed echo read
        # none of it): the reason to wait.
        rosproc.interrupt(echo)
    said = capsys.readouterr().err
    assert sent == 3 and waited >= 1.0, (sent, waited)
    assert f'not every subscription on {topic} acknowledged the messages within 1.0 s' in said


@pytest.mark.ros
def test_bad_parameters_exit_with_a_clear_message():
    proc = rosproc.start('can_ros', 'topic_pub', '-p', 'type:=can_msgs/msg/NoSuchMsg')
    code, _, err = rosproc.finish(proc, timeout=30)
    assert code == 2 and 'NoSuchMsg' in err
    proc = rosproc.start('can_ros', 'topic_pub', '-p', 'type:=can_msgs/msg/Action',
                         '-p', "values:='{no_field: 1}'")
    code, _, err = rosproc.finish(proc, timeout=30)
    assert code == 2 and 'no_field' in err

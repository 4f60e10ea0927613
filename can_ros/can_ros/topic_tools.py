"""
topic_pub and topic_echo: the ROS-parameter forms of ``ros2 topic pub`` and ``ros2 topic echo``.

Both are thin shells over the stand-in's verbs (:mod:`can_ros.cli.topic`), kept for scripts
and tests that configure a node with parameters and remap its ``topic``:

    ros2 run can_ros topic_pub --ros-args -p type:=can_msgs/msg/Action \
        -p "values:='{step: 3, action: [0.1, -0.2]}'" -p count:=5 -r topic:=/can/action
    ros2 run can_ros topic_echo --ros-args -p type:=can_msgs/msg/Action -p count:=5 \
        -r topic:=/can/action

Interactively, use ``ros2 topic pub`` / ``ros2 topic echo`` (``--json`` prints what
topic_echo prints: one JSON object per message, a line each, flushed). The ``values``
parameter is YAML text: quote it as above, so that rcl reads it as a string, not a mapping.
"""

import dataclasses
import sys
import time

from can_ros.cli.common import build_message, CliError, CliNode, interface_class
from can_ros.cli.topic import Echo, format_message, publish_loop, wait_for_subscriptions
from can_ros.params import declare_config, param
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy


@dataclasses.dataclass(frozen=True)
class TopicPubConfig:
    """Parameters of topic_pub."""

    type: str = ''  # noqa: A003 (the parameter's name, as ros2 topic's TYPE argument)
    """Message type, e.g. can_msgs/msg/Action."""
    values: str = '{}'
    """The message's fields as YAML text (a mapping); unset fields keep their defaults."""
    count: int = param(1, low=0, high=2**31 - 1)
    """Copies to publish."""
    rate: float = param(10.0, low=0.0, high=100000.0)
    """Publishing rate, Hz (0: as fast as possible)."""
    wait_subscribers: int = param(1, low=0, high=1000)
    """Matched subscriptions to wait for before publishing."""
    wait_timeout: float = param(10.0, low=0.0, high=3600.0)
    """How long to wait for them, s."""
    delay: float = param(0.5, low=0.0, high=3600.0)
    """Wait this long after they matched, s: DDS discovery completes on the subscriber's side
    a little after the publisher sees the match, and messages sent at once can be missed."""
    ack_timeout: float = param(10.0, low=0.0, high=3600.0)
    """Before exiting, wait up to this long for every subscription to acknowledge the
    messages, s (a warning line if one did not; a lost message is sent again only after the
    writer's next heartbeat)."""


@dataclasses.dataclass(frozen=True)
class TopicEchoConfig:
    """Parameters of topic_echo."""

    type: str = ''  # noqa: A003 (the parameter's name, as ros2 topic's TYPE argument)
    """Message type, e.g. can_msgs/msg/Action."""
    count: int = param(0, low=0, high=2**31 - 1)
    """Stop after this many messages (0: never)."""
    timeout: float = param(0.0, low=0.0, high=86400.0)
    """Fail after this many seconds without ``count`` messages (0: never)."""


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def _run(name: str, body, args: list[str] | None) -> int:
    """Run ``body(cli, config)`` on a node ``name``; one line and exit 2 on bad parameters."""
    cli = None
    try:
        cli = CliNode(name, sys.argv if args is None else args)
        return body(cli)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except CliError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        return exc.code
    except ValueError as exc:  # a parameter of the wrong type (can_ros.params)
        print(f'{name}: {exc}', file=sys.stderr)
        return 2
    finally:
        if cli is not None:
            cli.close()


def _publish(cli: CliNode) -> int:
    config = declare_config(cli.node, TopicPubConfig)
    if not config.type:
        raise CliError("parameter 'type' is required, e.g. -p type:=can_msgs/msg/Action", 2)
    msg_class = interface_class(config.type)
    message = build_message(msg_class, config.values)
    publisher = cli.node.create_publisher(msg_class, 'topic', _reliable(max(10, config.count)))
    if not wait_for_subscriptions(cli, publisher, config.wait_subscribers, config.wait_timeout):
        raise CliError(f'no subscriber on {publisher.topic_name} within '
                       f'{config.wait_timeout} s')
    publish_loop(cli, publisher, message, config.rate, config.count, keep_alive=0.5,
                 settle=config.delay, ack_timeout=config.ack_timeout)
    return 0


def _echo(cli: CliNode) -> int:
    config = declare_config(cli.node, TopicEchoConfig)
    if not config.type:
        raise CliError("parameter 'type' is required, e.g. -p type:=can_msgs/msg/Action", 2)
    echo = Echo(cli.node, interface_class(config.type), 'topic', _reliable(100), config.count,
                lambda msg: format_message(msg, 'json'))
    timeout = config.timeout if config.timeout > 0 else None
    start = time.monotonic()
    if not cli.spin_until(echo.done, timeout) and config.count:
        raise CliError(f'timeout: {echo.received} of {config.count} messages in '
                       f'{time.monotonic() - start:.1f} s')
    return 0


def pub_main(args: list[str] | None = None) -> int:
    """Entry point of ``topic_pub``."""
    return _run('topic_pub', _publish, args)


def echo_main(args: list[str] | None = None) -> int:
    """Entry point of ``topic_echo``."""
    return _run('topic_echo', _echo, args)

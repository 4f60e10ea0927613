"""
topic_pub and topic_echo: publish and print any message, as `ros2 topic pub/echo` would.

ros2cli is not installable from the PyPI wheels, so these two executables give the same
service to users and tests here, and work the same on a full Jazzy install:

    ros2 run can_ros topic_pub --ros-args -p type:=can_msgs/msg/Action \
        -p "values:='{step: 3, action: [0.1, -0.2]}'" -p count:=5 -r topic:=/can/action
    ros2 run can_ros topic_echo --ros-args -p type:=can_msgs/msg/Action -p count:=5 \
        -r topic:=/can/action

topic_echo prints one JSON object per received message on stdout (a line each, flushed), so
scripts can parse it. The topic name is ``topic``, changed by remapping. The ``values``
parameter is YAML text: quote it as above, so that rcl reads it as a string, not a mapping.
"""

import dataclasses
import json
import sys
import time
from typing import Any

from can_ros.convert import dict_to_message, get_interface_class, message_to_dict
from can_ros.params import declare_config, param
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
import yaml


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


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


@dataclasses.dataclass(frozen=True)
class TopicEchoConfig:
    """Parameters of topic_echo."""

    type: str = ''  # noqa: A003 (the parameter's name, as ros2 topic's TYPE argument)
    """Message type, e.g. can_msgs/msg/Action."""
    count: int = param(0, low=0, high=2**31 - 1)
    """Stop after this many messages (0: never)."""
    timeout: float = param(0.0, low=0.0, high=86400.0)
    """Fail after this many seconds without ``count`` messages (0: never)."""


class TopicPublisher(Node):
    """Publish ``count`` copies of one message, built from YAML, at ``rate`` Hz."""

    def __init__(self) -> None:
        super().__init__('topic_pub')
        config = declare_config(self, TopicPubConfig)
        self.type_name = config.type
        values_text = config.values
        self.count = config.count
        self.rate = config.rate
        self.wait_subscribers = config.wait_subscribers
        self.wait_timeout = config.wait_timeout
        self.delay = config.delay
        if not self.type_name:
            raise ValueError("parameter 'type' is required, e.g. -p type:=can_msgs/msg/Action")
        values = yaml.safe_load(values_text) or {}
        if not isinstance(values, dict):
            raise ValueError(f"parameter 'values' must be a YAML mapping, got {values_text!r}")
        self.msg_class = get_interface_class(self.type_name)
        self.message = dict_to_message(self.msg_class, values)
        self.publisher = self.create_publisher(
            self.msg_class, 'topic', _reliable(max(10, self.count)))

    def wait_for_subscribers(self) -> bool:
        """Spin until ``wait_subscribers`` subscriptions match, or the timeout passes."""
        deadline = time.monotonic() + self.wait_timeout
        while self.publisher.get_subscription_count() < self.wait_subscribers:
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(self, timeout_sec=0.05)
        return True


class TopicEcho(Node):
    """Print each message received on ``topic`` as one JSON line; stop after ``count``."""

    def __init__(self) -> None:
        super().__init__('topic_echo')
        config = declare_config(self, TopicEchoConfig)
        self.type_name = config.type
        self.count = config.count
        self.timeout = config.timeout
        if not self.type_name:
            raise ValueError("parameter 'type' is required, e.g. -p type:=can_msgs/msg/Action")
        msg_class = get_interface_class(self.type_name)
        self.received = 0
        self.subscription = self.create_subscription(
            msg_class, 'topic', self.on_message, _reliable(100))

    def on_message(self, msg: Any) -> None:
        """Print the message and count it."""
        sys.stdout.write(json.dumps(message_to_dict(msg)) + '\n')
        sys.stdout.flush()
        self.received += 1

    def done(self) -> bool:
        """Return True once ``count`` messages arrived (never, when count is 0)."""
        return 0 < self.count <= self.received


def pub_main(args: list[str] | None = None) -> int:
    """Entry point of ``topic_pub``."""
    rclpy.init(args=args)
    node = None
    try:
        node = TopicPublisher()
        if not node.wait_for_subscribers():
            node.get_logger().error(
                f'no subscriber on {node.publisher.topic_name} within {node.wait_timeout} s')
            return 1
        end = time.monotonic() + node.delay
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        period = 1.0 / node.rate if node.rate > 0 else 0.0
        for _ in range(node.count):
            node.publisher.publish(node.message)
            rclpy.spin_once(node, timeout_sec=period)
        # Give reliable delivery a moment to finish before the publisher goes away.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (ValueError, KeyError) as exc:
        print(f'topic_pub: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def echo_main(args: list[str] | None = None) -> int:
    """Entry point of ``topic_echo``."""
    rclpy.init(args=args)
    node = None
    try:
        node = TopicEcho()
        deadline = time.monotonic() + node.timeout if node.timeout > 0 else None
        while not node.done():
            if deadline is not None and time.monotonic() > deadline:
                node.get_logger().error(
                    f'timeout: {node.received} of {node.count} messages in {node.timeout} s')
                return 1
            rclpy.spin_once(node, timeout_sec=0.1)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (ValueError, KeyError) as exc:
        print(f'topic_echo: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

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

import json
import sys
import time
from typing import Any

from can_ros.convert import dict_to_message, get_interface_class, message_to_dict
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
import yaml


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class TopicPublisher(Node):
    """Publish ``count`` copies of one message, built from YAML, at ``rate`` Hz."""

    def __init__(self) -> None:
        super().__init__('topic_pub')
        self.type_name: str = self.declare_parameter('type', '').value
        values_text: str = self.declare_parameter('values', '{}').value
        self.count: int = self.declare_parameter('count', 1).value
        self.rate: float = self.declare_parameter('rate', 10.0).value
        self.wait_subscribers: int = self.declare_parameter('wait_subscribers', 1).value
        self.wait_timeout: float = self.declare_parameter('wait_timeout', 10.0).value
        # DDS discovery completes on the subscriber's side a little after the publisher sees
        # the match: messages sent at once can be missed, so wait ``delay`` s first.
        self.delay: float = float(self.declare_parameter('delay', 0.5).value)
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
        self.type_name: str = self.declare_parameter('type', '').value
        self.count: int = self.declare_parameter('count', 0).value
        self.timeout: float = self.declare_parameter('timeout', 0.0).value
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

"""
trigger: call a std_srvs/Trigger service, as `ros2 service call NAME std_srvs/srv/Trigger` does.

ros2cli is not installable from the PyPI wheels; sim_node's ``pause``, ``unpause`` and ``step``
are Trigger services::

    ros2 run can_ros trigger --ros-args -p service:=/can/step

Prints the response's message; exit code 0 when it says success, 1 when it does not or the
service does not answer within ``timeout`` s, 2 for a usage error. :func:`call_trigger` is the
function behind it, for a tool with a node of its own.
"""

import sys
import time

from can_ros.service_call import call_service
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from std_srvs.srv import Trigger


def call_trigger(node: Node, service: str, timeout: float = 10.0,
                 executor: Executor | None = None) -> tuple[bool, str]:
    """Call the Trigger ``service``; return (success, message or why there is none)."""
    try:
        response = call_service(node, Trigger, service, Trigger.Request(),
                                time.monotonic() + timeout, executor, idempotent=False)
    except TimeoutError as exc:
        return False, str(exc)
    return response.success, response.message


def main(args: list[str] | None = None) -> int:
    """Entry point of ``trigger``."""
    rclpy.init(args=args)
    node = None
    try:
        node = rclpy.create_node('trigger')
        service = node.declare_parameter('service', '').value
        timeout = float(node.declare_parameter('timeout', 10.0).value)
        if not service:
            print("trigger: parameter 'service' is required, e.g. -p service:=/can/step",
                  file=sys.stderr)
            return 2
        ok, message = call_trigger(node, service, timeout)
        print(f'{service}: {message}', file=sys.stdout if ok else sys.stderr)
        return 0 if ok else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

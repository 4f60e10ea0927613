"""
param_set: set a parameter of a running node, as `ros2 param set NODE NAME VALUE` does.

ros2cli is not installable from the PyPI wheels; this calls the node's
``<node>/set_parameters`` service directly::

    ros2 run can_ros param_set --ros-args -p node:=/can/obstacle_0 -p name:=action_in \
        -p value:=/can/door_0/action

The value is read as YAML, as ros2cli reads it (``0.5`` is a double, ``true`` a bool,
``[1, 2]`` an integer array, ``/a/topic`` a string); rcl has already parsed it so when it
arrives here. Exit code 0 when the node accepted it, 1 when it
refused (the reason is printed), 2 for a usage error.
"""

import dataclasses
import sys
import time
from typing import Any

from can_ros.params import declare_config, param
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter


def parameter_message(name: str, value) -> ParameterMsg:
    """Return the parameter message that sets ``name`` to ``value`` (its type kept)."""
    return Parameter(name, value='' if value is None else value).to_parameter_msg()


@dataclasses.dataclass(frozen=True)
class ParamSetConfig:
    """Parameters of param_set."""

    node: str = ''
    """Fully qualified name of the node whose parameter is set, e.g. /can/sim_node."""
    name: str = ''
    """The parameter to set."""
    value: Any = ''
    """Its new value, typed as YAML types it (true, 5, 2.5, text)."""
    timeout: float = param(10.0, low=0.0, high=3600.0)
    """How long to wait for the node's set_parameters service and answer, s."""


class ParamSetter(Node):
    """Calls ``<node>/set_parameters`` once."""

    def __init__(self) -> None:
        super().__init__('param_set')
        config = declare_config(self, ParamSetConfig)
        self.target = config.node
        self.name = config.name
        self.value = config.value
        self.timeout = config.timeout
        if not self.target or not self.name:
            raise ValueError("parameters 'node' and 'name' are required")
        self.client = self.create_client(SetParameters, f'{self.target}/set_parameters')

    def call(self) -> tuple[bool, str]:
        """Set the parameter; return (accepted, reason)."""
        deadline = time.monotonic() + self.timeout
        while not self.client.service_is_ready():
            if time.monotonic() > deadline:
                return False, f'node {self.target} offers no set_parameters service'
            rclpy.spin_once(self, timeout_sec=0.05)
        request = SetParameters.Request(
            parameters=[parameter_message(self.name, self.value)])
        future = self.client.call_async(request)
        while not future.done():
            if time.monotonic() > deadline:
                return False, f'node {self.target} did not answer within {self.timeout} s'
            rclpy.spin_once(self, timeout_sec=0.05)
        result = future.result().results[0]
        return result.successful, result.reason


def main(args: list[str] | None = None) -> int:
    """Entry point of ``param_set``."""
    rclpy.init(args=args)
    node = None
    try:
        node = ParamSetter()
        ok, reason = node.call()
        if ok:
            print(f'Set parameter {node.name} of {node.target} successful')
            return 0
        print(f'Setting parameter {node.name} of {node.target} failed: {reason}',
              file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    except (ValueError, TypeError) as exc:
        print(f'param_set: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

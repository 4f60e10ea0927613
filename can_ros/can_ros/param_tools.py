"""
param_set: the ROS-parameter form of ``ros2 param set NODE NAME VALUE``.

A thin shell over the stand-in's verb (:mod:`can_ros.cli.param`), kept for scripts::

    ros2 run can_ros param_set --ros-args -p node:=/can/obstacle_0 -p name:=action_in \
        -p value:=/can/door_0/action

Interactively, use ``ros2 param set /can/obstacle_0 action_in /can/door_0/action``. The value
is read as YAML by rcl, as ros2cli reads it (``0.5`` a double, ``true`` a bool, ``[1, 2]`` an
integer array, ``/a/topic`` a string). Exit code 0 when the node accepted it, 1 when it refused
or did not answer (the reason is printed), 2 for a usage error.
"""

import dataclasses
import sys
from typing import Any

from can_ros.cli.common import CliError
from can_ros.cli.param import parameter_message, set_parameter
from can_ros.params import declare_config, param
from can_ros.topic_tools import _run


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


def _set(cli) -> int:
    config = declare_config(cli.node, ParamSetConfig)
    if not config.node or not config.name:
        raise CliError("parameters 'node' and 'name' are required", 2)
    try:
        ok, reason = set_parameter(cli, config.node,
                                   parameter_message(config.name, config.value), config.timeout)
    except CliError as exc:
        raise CliError(f'node {config.node}: {exc}') from None
    if ok:
        print(f'Set parameter {config.name} of {config.node} successful')
        return 0
    print(f'Setting parameter {config.name} of {config.node} failed: {reason}', file=sys.stderr)
    return 1


def main(args: list[str] | None = None) -> int:
    """Entry point of ``param_set``."""
    return _run('param_set', _set, args)

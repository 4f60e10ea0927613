"""
``ros2 param list|get|set|describe`` (ros2param's verbs) through the nodes' parameter services.

A value on the command line is read as YAML, as ros2cli reads it: ``0.5`` is a double,
``true`` a bool, ``[1, 2]`` an integer array, ``/a/topic`` a string.
"""

import argparse
import sys
from typing import Any, Optional

from can_ros.cli.common import absolute_name, CliError, CliNode, DEFAULT_SPIN_TIME_S, UsageError
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter
import yaml

SERVICE_TIMEOUT_S = 10.0
"""How long a parameter service may take to appear and answer, s."""


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """Add the ``param`` command and its verbs to the ``ros2`` parser."""
    param = sub.add_parser('param', help='Various param related sub-commands')
    verbs = param.add_subparsers(dest='verb', metavar='Call `ros2 param <command> -h`')
    verbs.required = True
    p = verbs.add_parser('list', help='Output a list of available parameters')
    p.add_argument('node_name', nargs='?', default=None, help='Name of the ROS node')
    p.add_argument('--param-type', action='store_true', help='Print parameter types as well')
    p.add_argument('--filter', default=None, help='Only names starting with this prefix')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=list_main)
    p = verbs.add_parser('get', help='Get parameter')
    p.add_argument('node_name')
    p.add_argument('parameter_name')
    p.add_argument('--hide-type', action='store_true', help='Hide the type information')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=get_main)
    p = verbs.add_parser('set', help='Set parameter')
    p.add_argument('node_name')
    p.add_argument('parameter_name')
    p.add_argument('value', help='Value of the parameter (YAML)')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=set_main)
    p = verbs.add_parser('describe', help='Show descriptive information about parameters')
    p.add_argument('node_name')
    p.add_argument('parameter_names', nargs='+')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=describe_main)


def value_from_text(text: str) -> Any:
    """Return the Python value ros2cli reads from ``text`` (YAML; anything else a string)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list) and value and all(type(v) is type(value[0]) for v in value) \
            and isinstance(value[0], (bool, int, float, str)):
        return value
    if isinstance(value, list) and value:
        raise UsageError(f'an array parameter needs elements of one type, got {text!r}')
    return text


def parameter_message(name: str, value: Any) -> ParameterMsg:
    """Return the message that sets ``name`` to ``value`` (its type inferred)."""
    return Parameter(name, value='' if value is None else value).to_parameter_msg()


_LABELS = {
    ParameterType.PARAMETER_BOOL: ('Boolean value is', 'bool_value'),
    ParameterType.PARAMETER_INTEGER: ('Integer value is', 'integer_value'),
    ParameterType.PARAMETER_DOUBLE: ('Double value is', 'double_value'),
    ParameterType.PARAMETER_STRING: ('String value is', 'string_value'),
    ParameterType.PARAMETER_BYTE_ARRAY: ('Byte values are', 'byte_array_value'),
    ParameterType.PARAMETER_BOOL_ARRAY: ('Boolean values are', 'bool_array_value'),
    ParameterType.PARAMETER_INTEGER_ARRAY: ('Integer values are', 'integer_array_value'),
    ParameterType.PARAMETER_DOUBLE_ARRAY: ('Double values are', 'double_array_value'),
    ParameterType.PARAMETER_STRING_ARRAY: ('String values are', 'string_array_value'),
}
_TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: 'not set', ParameterType.PARAMETER_BOOL: 'boolean',
    ParameterType.PARAMETER_INTEGER: 'integer', ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string', ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}


def describe_value(value: ParameterValue, hide_type: bool = False) -> str:
    """Return ``Integer value is: 3`` and the like, as ``ros2 param get`` prints it."""
    if value.type not in _LABELS:
        return 'Parameter not set.'
    label, field = _LABELS[value.type]
    shown = getattr(value, field)
    return str(shown) if hide_type else f'{label}: {shown}'


def set_parameter(cli: CliNode, node_name: str, parameter: ParameterMsg,
                  timeout: float) -> tuple[bool, str]:
    """Call ``<node>/set_parameters`` with one parameter; return (successful, reason)."""
    response = cli.call(SetParameters, f'{node_name}/set_parameters',
                        SetParameters.Request(parameters=[parameter]), timeout)
    result = response.results[0]
    return result.successful, result.reason


def _list_names(cli: CliNode, node_name: str, prefix: Optional[str]) -> list[str]:
    response = cli.call(ListParameters, f'{node_name}/list_parameters',
                        ListParameters.Request(prefixes=[prefix] if prefix else []),
                        SERVICE_TIMEOUT_S)
    return sorted(response.result.names)


def list_main(args: argparse.Namespace) -> int:
    """``ros2 param list``: each node's parameter names (``--param-type``: with types)."""
    with CliNode() as cli:
        if args.node_name:
            nodes = [absolute_name(args.node_name)]
            cli.require_node(nodes[0], args.spin_time)
        else:
            cli.settle(args.spin_time)
            services = dict(cli.node.get_service_names_and_types())
            nodes = [n for n in cli.full_node_names()
                     if f'{n.rstrip("/")}/list_parameters' in services]
        for node_name in nodes:
            names = _list_names(cli, node_name, args.filter)
            types = {}
            if args.param_type and names:
                response = cli.call(DescribeParameters, f'{node_name}/describe_parameters',
                                    DescribeParameters.Request(names=names), SERVICE_TIMEOUT_S)
                types = {d.name: _TYPE_NAMES.get(d.type, str(d.type))
                         for d in response.descriptors}
            if not args.node_name:
                print(f'{node_name}:')
            for name in names:
                print(f'  {name}' + (f' (type: {types[name]})' if name in types else ''))
    return 0


def get_main(args: argparse.Namespace) -> int:
    """``ros2 param get``: ``<Type> value is: <value>``."""
    node_name = absolute_name(args.node_name)
    with CliNode() as cli:
        cli.require_node(node_name, args.spin_time)
        response = cli.call(GetParameters, f'{node_name}/get_parameters',
                            GetParameters.Request(names=[args.parameter_name]),
                            SERVICE_TIMEOUT_S)
    if not response.values:
        raise CliError(f'Parameter not set: {args.parameter_name}')
    line = describe_value(response.values[0], args.hide_type)
    print(line)
    return 1 if line == 'Parameter not set.' else 0


def set_main(args: argparse.Namespace) -> int:
    """``ros2 param set``: ``Set parameter successful``, or the node's reason (exit 1)."""
    node_name = absolute_name(args.node_name)
    parameter = parameter_message(args.parameter_name, value_from_text(args.value))
    with CliNode() as cli:
        cli.require_node(node_name, args.spin_time)
        ok, reason = set_parameter(cli, node_name, parameter, SERVICE_TIMEOUT_S)
    if ok:
        print('Set parameter successful')
        return 0
    print('Setting parameter failed' + (f': {reason}' if reason else ''), file=sys.stderr)
    return 1


def describe_main(args: argparse.Namespace) -> int:
    """``ros2 param describe``: name, type, description and constraints of each parameter."""
    node_name = absolute_name(args.node_name)
    with CliNode() as cli:
        cli.require_node(node_name, args.spin_time)
        response = cli.call(DescribeParameters, f'{node_name}/describe_parameters',
                            DescribeParameters.Request(names=args.parameter_names),
                            SERVICE_TIMEOUT_S)
    for descriptor in response.descriptors:
        print(f'Parameter name: {descriptor.name}')
        print(f'  Type: {_TYPE_NAMES.get(descriptor.type, descriptor.type)}')
        if descriptor.description:
            print(f'  Description: {descriptor.description}')
        print('  Constraints:')
        if descriptor.read_only:
            print('    Read only: true')
        if descriptor.dynamic_typing:
            print('    Dynamic typing: true')
    return 0

"""``ros2 service list|type|call`` (ros2service's verbs), with ros2cli's output."""

import argparse

from can_ros.cli.common import (absolute_name, build_message, CliError, CliNode,
                                DEFAULT_SPIN_TIME_S, interface_class, is_hidden, UsageError)
from can_ros.service_call import SETTLE_S


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """Add the ``service`` command and its verbs to the ``ros2`` parser."""
    service = sub.add_parser('service', help='Various service related sub-commands')
    verbs = service.add_subparsers(dest='verb', metavar='Call `ros2 service <command> -h`')
    verbs.required = True
    p = verbs.add_parser('list', help='Output a list of available services')
    p.add_argument('-t', '--show-types', action='store_true',
                   help='Additionally show the service type')
    p.add_argument('-c', '--count-services', action='store_true',
                   help='Only display the number of services discovered')
    p.add_argument('--include-hidden-services', action='store_true')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=list_main)
    p = verbs.add_parser('type', help="Output a service's type")
    p.add_argument('service_name')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=type_main)
    p = verbs.add_parser('call', help='Call a service')
    p.add_argument('service_name', help="Name of the ROS service to call (e.g. '/can/reset')")
    p.add_argument('service_type', help='Type of the ROS service (e.g. can_msgs/srv/Reset)')
    p.add_argument('values', nargs='?', default='{}',
                   help='Values to fill the request with in YAML format')
    p.add_argument('-r', '--rate', type=float, default=None,
                   help='Repeat the call at this rate in Hz (default: once)')
    p.set_defaults(main=call_main)


def list_main(args: argparse.Namespace) -> int:
    """``ros2 service list``: one name a line; ``-t``: ``/name [pkg/srv/Type]``."""
    with CliNode() as cli:
        cli.settle(args.spin_time)
        services = sorted((n, t) for n, t in cli.node.get_service_names_and_types()
                          if args.include_hidden_services or not is_hidden(n))
    if args.count_services:
        print(len(services))
        return 0
    for name, types in services:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def type_main(args: argparse.Namespace) -> int:
    """``ros2 service type``: the service's type."""
    name = absolute_name(args.service_name)
    with CliNode() as cli:
        cli.settle(args.spin_time,
                   until=lambda: name in dict(cli.node.get_service_names_and_types()))
        types = dict(cli.node.get_service_names_and_types()).get(name)
    if not types:
        raise CliError(f"Unknown service '{name}'")
    print('\n'.join(types))
    return 0


def call_main(args: argparse.Namespace) -> int:
    """``ros2 service call``: wait for the service, send the request, print the response."""
    name = absolute_name(args.service_name)
    srv_type = interface_class(args.service_type)
    if not hasattr(srv_type, 'Request'):
        raise UsageError(f'{args.service_type} is not a service type')
    request = build_message(srv_type.Request, args.values)
    with CliNode() as cli:
        client = cli.node.create_client(srv_type, name)
        if not client.service_is_ready():
            print('waiting for service to become available...', flush=True)
            cli.spin_until(client.service_is_ready, None)
        cli.spin_for(SETTLE_S)  # the response path matches a moment after the request path
        while cli.context.ok():
            print(f'requester: making request: {request!r}\n', flush=True)
            future = client.call_async(request)
            cli.spin_until(future.done, None)
            print(f'response:\n{future.result()!r}\n', flush=True)
            if args.rate is None:
                break
            cli.spin_for(1.0 / args.rate)
    return 0

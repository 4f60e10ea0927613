"""``ros2 node list|info`` (ros2node's verbs), with ros2cli's output."""

import argparse

from can_ros.cli.common import CliNode, DEFAULT_SPIN_TIME_S, is_hidden
from rclpy.action.graph import (get_action_client_names_and_types_by_node,
                                get_action_server_names_and_types_by_node)


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """Add the ``node`` command and its verbs to the ``ros2`` parser."""
    node = sub.add_parser('node', help='Various node related sub-commands')
    verbs = node.add_subparsers(dest='verb', metavar='Call `ros2 node <command> -h`')
    verbs.required = True
    p = verbs.add_parser('list', help='Output a list of available nodes')
    p.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    p.add_argument('-c', '--count-nodes', action='store_true',
                   help='Only display the number of nodes discovered')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=list_main)
    p = verbs.add_parser('info', help='Output information about a node')
    p.add_argument('node_name', help='Node name to request information')
    p.add_argument('--include-hidden', action='store_true',
                   help='Display hidden topics, services, and actions as well')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=info_main)


def list_main(args: argparse.Namespace) -> int:
    """``ros2 node list``: the fully qualified node names, sorted."""
    with CliNode() as cli:
        cli.settle(args.spin_time)
        names = cli.full_node_names(include_hidden=args.all)
    if args.count_nodes:
        print(len(names))
    else:
        for name in names:
            print(name)
    return 0


def _section(title: str, entries: list[tuple[str, list[str]]], include_hidden: bool) -> None:
    shown = [f'    {name}: {", ".join(types)}' for name, types in sorted(entries)
             if include_hidden or not is_hidden(name)]
    print(f'  {title}:')
    print(*shown, sep='\n')  # ros2cli prints an empty line for an empty section


def info_main(args: argparse.Namespace) -> int:
    """``ros2 node info``: the node's subscribers, publishers, services and actions."""
    with CliNode() as cli:
        name, namespace = cli.require_node(args.node_name, args.spin_time)
        cli.settle(args.spin_time)  # its endpoints are announced after the node itself
        node = cli.node
        sections = [
            ('Subscribers', node.get_subscriber_names_and_types_by_node(name, namespace)),
            ('Publishers', node.get_publisher_names_and_types_by_node(name, namespace)),
            ('Service Servers', node.get_service_names_and_types_by_node(name, namespace)),
            ('Service Clients', node.get_client_names_and_types_by_node(name, namespace)),
            ('Action Servers',
             get_action_server_names_and_types_by_node(node, name, namespace)),
            ('Action Clients',
             get_action_client_names_and_types_by_node(node, name, namespace)),
        ]
    print(namespace.rstrip('/') + '/' + name)
    for title, entries in sections:
        _section(title, entries, args.include_hidden)
    return 0

"""
``ros2 lifecycle nodes|get|set|list`` (ros2lifecycle's verbs) over lifecycle_msgs services.

Any managed node works (rclpy.lifecycle.LifecycleNode, rclcpp_lifecycle): it offers
``<node>/get_state``, ``<node>/change_state`` and ``<node>/get_available_transitions``.
"""

import argparse
import sys

from can_ros.cli.common import (absolute_name, CliError, CliNode, DEFAULT_SPIN_TIME_S,
                                NAMED_NODE_WAIT_S)
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState

GET_STATE_TYPE = 'lifecycle_msgs/srv/GetState'
SERVICE_TIMEOUT_S = 10.0
"""How long a lifecycle service may take to appear and answer, s."""


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """Add the ``lifecycle`` command and its verbs to the ``ros2`` parser."""
    lifecycle = sub.add_parser('lifecycle', help='Various lifecycle related sub-commands')
    verbs = lifecycle.add_subparsers(dest='verb',
                                     metavar='Call `ros2 lifecycle <command> -h`')
    verbs.required = True
    p = verbs.add_parser('nodes', help='Output a list of nodes with lifecycle')
    p.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    p.add_argument('-c', '--count-nodes', action='store_true',
                   help='Only display the number of nodes discovered')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=nodes_main)
    p = verbs.add_parser('get', help='Get lifecycle state')
    p.add_argument('node_name', nargs='?', default=None, help='Name of the ROS node')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=get_main)
    p = verbs.add_parser('set', help='Trigger lifecycle state transition')
    p.add_argument('node_name', help='Name of the ROS node')
    p.add_argument('transition', help='The lifecycle transition (label or id)')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=set_main)
    p = verbs.add_parser('list', help='Output a list of available transitions')
    p.add_argument('node_name', help='Name of the ROS node')
    p.add_argument('-a', '--all', action='store_true',
                   help='Display all existing transitions')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=list_main)


def lifecycle_nodes(cli: CliNode, include_hidden: bool = False) -> list[str]:
    """Return the nodes that offer ``<node>/get_state`` (lifecycle_msgs/srv/GetState)."""
    services = dict(cli.node.get_service_names_and_types())
    return [n for n in cli.full_node_names(include_hidden)
            if GET_STATE_TYPE in services.get(f'{n.rstrip("/")}/get_state', [])]


def _require_lifecycle_node(cli: CliNode, name: str, spin_time: float) -> str:
    name = absolute_name(name)
    # A named node is waited for as by CliNode.require_node (returns once it is known).
    cli.settle(max(spin_time, NAMED_NODE_WAIT_S),
               until=lambda: name in lifecycle_nodes(cli, True))
    if name not in lifecycle_nodes(cli, True):
        if name in cli.full_node_names(True):
            raise CliError(f'Node {name} is not a lifecycle node (no {name}/get_state service)')
        raise CliError(f'Node not found: {name}')
    return name


def nodes_main(args: argparse.Namespace) -> int:
    """``ros2 lifecycle nodes``: the managed nodes, one a line."""
    with CliNode() as cli:
        cli.settle(args.spin_time)
        names = lifecycle_nodes(cli, args.all)
    if args.count_nodes:
        print(len(names))
    elif names:
        print(*names, sep='\n')
    return 0


def get_main(args: argparse.Namespace) -> int:
    """``ros2 lifecycle get``: ``inactive [2]`` (every managed node, prefixed, without a name)."""
    with CliNode() as cli:
        if args.node_name:
            names = [_require_lifecycle_node(cli, args.node_name, args.spin_time)]
        else:
            cli.settle(args.spin_time)
            names = lifecycle_nodes(cli)
        for name in names:
            state = cli.call(GetState, f'{name}/get_state', GetState.Request(),
                             SERVICE_TIMEOUT_S).current_state
            prefix = '' if args.node_name else f'{name}: '
            print(f'{prefix}{state.label} [{state.id}]')
    return 0


def set_main(args: argparse.Namespace) -> int:
    """``ros2 lifecycle set``: ``Transitioning successful``, else ``failed`` (exit 1)."""
    with CliNode() as cli:
        name = _require_lifecycle_node(cli, args.node_name, args.spin_time)
        available = cli.call(GetAvailableTransitions, f'{name}/get_available_transitions',
                             GetAvailableTransitions.Request(), SERVICE_TIMEOUT_S)
        transitions = [t.transition for t in available.available_transitions]
        chosen = next((t for t in transitions if t.label == args.transition), None) \
            or next((t for t in transitions if str(t.id) == args.transition), None)
        if chosen is None:
            print('Unknown transition requested, available ones are:'
                  + ''.join(f'\n- {t.label} [{t.id}]' for t in transitions), file=sys.stderr)
            return 1
        response = cli.call(ChangeState, f'{name}/change_state',
                            ChangeState.Request(transition=Transition(id=chosen.id)),
                            SERVICE_TIMEOUT_S, idempotent=False)
    if response.success:
        print('Transitioning successful')
        return 0
    print('Transitioning failed', file=sys.stderr)
    return 1


def list_main(args: argparse.Namespace) -> int:
    """``ros2 lifecycle list``: the transitions available now (``-a``: all of them)."""
    with CliNode() as cli:
        name = _require_lifecycle_node(cli, args.node_name, args.spin_time)
        service = f'{name}/get_transition_graph' if args.all \
            else f'{name}/get_available_transitions'
        response = cli.call(GetAvailableTransitions, service,
                            GetAvailableTransitions.Request(), SERVICE_TIMEOUT_S)
    for t in response.available_transitions:
        print(f'- {t.transition.label} [{t.transition.id}]\n'
              f'\tStart: {t.start_state.label}\n\tGoal: {t.goal_state.label}')
    return 0

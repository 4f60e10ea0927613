"""
``ros2 topic list|info|type|echo|pub|hz``: the ros2topic verbs, with ros2cli's output.

    ros2 topic list -t                       # /can/action [can_msgs/msg/Action]
    ros2 topic info /can/action [-v]
    ros2 topic echo /can/state/robot [can_msgs/msg/RobotState] [--once] [--field step]
    ros2 topic pub --times 5 /can/action can_msgs/msg/Action '{step: 3, action: [0.1, -0.2]}'
    ros2 topic hz /can/state/robot

Extensions, marked (ext) in ``--help``: ``echo --times N``, ``echo --timeout S`` and
``echo --json`` (one JSON object per line, for scripts; what ``topic_echo`` prints).
"""

import argparse
import json
import math
import sys
import time
from typing import Any, Callable, Optional

from can_ros.cli.common import (absolute_name, add_qos_arguments, build_message, CliError,
                                CliNode, DEFAULT_SPIN_TIME_S, interface_class, is_hidden,
                                message_to_ordered, qos_from_arguments, to_yaml, UsageError)
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """Add the ``topic`` command and its verbs to the ``ros2`` parser."""
    topic = sub.add_parser('topic', help='Various topic related sub-commands')
    verbs = topic.add_subparsers(dest='verb', metavar='Call `ros2 topic <command> -h`')
    verbs.required = True

    p = verbs.add_parser('list', help='Output a list of available topics')
    p.add_argument('-t', '--show-types', action='store_true',
                   help='Additionally show the topic type')
    p.add_argument('-c', '--count-topics', action='store_true',
                   help='Only display the number of topics discovered')
    p.add_argument('--include-hidden-topics', action='store_true')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=list_main)

    p = verbs.add_parser('info', help='Print information about a topic')
    p.add_argument('topic_name')
    p.add_argument('-v', '--verbose', action='store_true',
                   help='Print the node name, type and QoS of each endpoint')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=info_main)

    p = verbs.add_parser('type', help="Print a topic's type")
    p.add_argument('topic_name')
    p.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME_S)
    p.set_defaults(main=type_main)

    p = verbs.add_parser('echo', help='Output messages from a topic')
    p.add_argument('topic_name')
    p.add_argument('message_type', nargs='?', default=None,
                   help='Type of the ROS message (e.g. can_msgs/msg/Action); default: the '
                        'type the graph reports, once the topic appears')
    p.add_argument('--once', action='store_true', help='Print the first message and exit')
    p.add_argument('--times', type=_nonnegative_int, default=0,
                   help='(ext) print this many messages, then exit')
    p.add_argument('--timeout', type=float, default=0.0,
                   help='(ext) exit 1 when --once/--times are not done after S seconds')
    p.add_argument('--field', default=None, help='Echo only this field, e.g. robot.pos')
    p.add_argument('--csv', action='store_true', help='Output all recursive fields, comma '
                   'separated (e.g. for plotting)')
    p.add_argument('--json', action='store_true', help='(ext) one JSON object per message')
    p.add_argument('--flow-style', action='store_true', help='YAML flow style')
    p.add_argument('--no-arr', action='store_true', help='Do not print array fields')
    p.add_argument('--no-str', action='store_true', help='Do not print string fields')
    add_qos_arguments(p, 'sensor_data')
    p.set_defaults(main=echo_main)

    p = verbs.add_parser('pub', help='Publish a message to a topic')
    p.add_argument('topic_name')
    p.add_argument('message_type', help='Type of the ROS message (e.g. can_msgs/msg/Action)')
    p.add_argument('values', nargs='?', default='{}',
                   help='Values to fill the message with in YAML format')
    p.add_argument('-r', '--rate', type=_positive_float, default=1.0,
                   help='Publishing rate in Hz (default: 1)')
    p.add_argument('-p', '--print', type=int, default=1, dest='print_nth',
                   help='Only print every N-th published message (default: 1)')
    once = p.add_mutually_exclusive_group()
    once.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    once.add_argument('-t', '--times', type=_nonnegative_int, default=0,
                      help='Publish this number of times and then exit')
    p.add_argument('-w', '--wait-matching-subscriptions', type=_nonnegative_int, default=None,
                   help='Wait until this many subscriptions match (default: 1 with --once or '
                        '--times, else 0)')
    p.add_argument('--max-wait-time-secs', type=float, default=None,
                   help='Give up waiting for subscriptions after this long (exit 1)')
    p.add_argument('--keep-alive', type=float, default=0.1,
                   help='Keep the publisher alive this long after the last message, s')
    p.add_argument('-n', '--node-name', default=None, help='Name of the publishing node')
    add_qos_arguments(p, 'system_default')
    p.set_defaults(main=pub_main)

    p = verbs.add_parser('hz', help='Print the average receiving rate to screen')
    p.add_argument('topic_name')
    p.add_argument('-w', '--window', type=_positive_int, default=10000,
                   help='Window size, in messages, for calculating the rate (default: 10000)')
    p.set_defaults(main=hz_main)


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError('must be >= 0')
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError('must be > 0')
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError('must be > 0')
    return value


# -- list, info, type -------------------------------------------------------------------------
def list_main(args: argparse.Namespace) -> int:
    """``ros2 topic list``: one name a line; ``-t``: ``/name [pkg/msg/Type]``."""
    with CliNode() as cli:
        cli.settle(args.spin_time)
        topics = sorted((name, types) for name, types in cli.node.get_topic_names_and_types()
                        if args.include_hidden_topics or not is_hidden(name))
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _topic_types(cli: CliNode, topic: str, spin_time: float) -> list[str]:
    def known() -> Optional[list[str]]:
        return dict(cli.node.get_topic_names_and_types()).get(topic)
    cli.settle(spin_time, until=lambda: known() is not None)
    types = known()
    if types is None:
        raise CliError(f"Unknown topic '{topic}'")
    return list(types)


def type_main(args: argparse.Namespace) -> int:
    """``ros2 topic type``: the topic's type, one a line."""
    topic = absolute_name(args.topic_name)
    with CliNode() as cli:
        types = _topic_types(cli, topic, args.spin_time)
    print('\n'.join(types))
    return 0


def info_main(args: argparse.Namespace) -> int:
    """``ros2 topic info``: type, publisher and subscription counts (``-v``: each endpoint)."""
    topic = absolute_name(args.topic_name)
    with CliNode() as cli:
        types = _topic_types(cli, topic, args.spin_time)
        cli.settle(args.spin_time)
        publishers = cli.node.get_publishers_info_by_topic(topic)
        subscriptions = cli.node.get_subscriptions_info_by_topic(topic)
    print(f'Type: {types[0] if len(types) == 1 else types}')
    for title, endpoints in (('Publisher count', publishers),
                             ('Subscription count', subscriptions)):
        if args.verbose:
            print()
        print(f'{title}: {len(endpoints)}')
        if args.verbose:
            print()
            for info in endpoints:
                print(info)
                print()
    return 0


# -- echo -------------------------------------------------------------------------------------
def _field(value: Any, path: Optional[str]) -> Any:
    """Return the field ``a.b.c`` of ``value`` (a message); UsageError when there is none."""
    if not path:
        return value
    for part in path.split('.'):
        if not hasattr(type(value), 'get_fields_and_field_types') \
                or part not in value.get_fields_and_field_types():
            raise UsageError(f"invalid field '{path}': {type(value).__name__} has no "
                             f"'{part}'")
        value = getattr(value, part)
    return value


def _flatten(value: Any) -> list[str]:
    """Return every leaf of ``value`` in field order, as ``--csv`` prints them."""
    if isinstance(value, dict):
        return [leaf for v in value.values() for leaf in _flatten(v)]
    if isinstance(value, list):
        return [leaf for v in value for leaf in _flatten(v)]
    return [str(value)]


def _drop_fields(value: Any, arrays: bool, strings: bool) -> Any:
    """Return ``value`` (plain data) without array and/or string fields."""
    if not isinstance(value, dict):
        return value
    out = type(value)()
    for key, v in value.items():
        if (arrays and isinstance(v, list)) or (strings and isinstance(v, str)):
            continue
        out[key] = _drop_fields(v, arrays, strings)
    return out


def _json_bytes(value: Any) -> Any:
    """
    Return a ``byte`` field's value for JSON: rclpy gives it as ``bytes`` of length 1.

    (diagnostic_msgs/DiagnosticStatus.level is one.) Anything else JSON cannot write is an
    error, as json.dumps makes it.
    """
    if isinstance(value, (bytes, bytearray)):
        return value[0] if len(value) == 1 else list(value)
    raise TypeError(f'Object of type {type(value).__name__} is not JSON serializable')


def format_message(msg: Any, style: str, field: Optional[str] = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """
    Return one received message as ``ros2 topic echo`` prints it, newline included.

    ``style``: ``yaml`` (then ``---``), ``flow`` (YAML flow style), ``csv`` or ``json``.
    """
    value = _field(msg, field)
    plain = message_to_ordered(value) if hasattr(type(value), 'get_fields_and_field_types') \
        else _plain_value(value)
    if no_arr or no_str:
        plain = _drop_fields(plain, no_arr, no_str)
    if style == 'json':
        return json.dumps(plain, default=_json_bytes) + '\n'
    if style == 'csv':
        return ','.join(_flatten(plain)) + '\n'
    text = to_yaml(plain, flow_style=style == 'flow')
    if text.endswith('...\n'):  # a bare scalar: PyYAML ends the document explicitly
        text = text[:-4]
    return text + '---\n'


def _plain_value(value: Any) -> Any:
    return value.tolist() if hasattr(value, 'tolist') else value


def adapted_qos(node: Node, topic: str, args: argparse.Namespace) -> QoSProfile:
    """
    Return the QoS to subscribe with: the flags, else what the publishers offer.

    As ros2cli does: reliable only when every publisher is reliable, transient-local only when
    every publisher is, so that the subscription matches all of them and gets latched data.
    """
    publishers = node.get_publishers_info_by_topic(topic)
    reliability = durability = None
    if publishers:
        profiles = [p.qos_profile for p in publishers]
        reliability = ReliabilityPolicy.RELIABLE if all(
            q.reliability == ReliabilityPolicy.RELIABLE for q in profiles) \
            else ReliabilityPolicy.BEST_EFFORT
        durability = DurabilityPolicy.TRANSIENT_LOCAL if all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles) \
            else DurabilityPolicy.VOLATILE
    profile = qos_from_arguments(args, 'sensor_data', reliability, durability)
    if args.qos_depth is None:
        profile.depth = max(profile.depth, 100)  # a burst (a replayed bag) must not drop
    return profile


class Echo:
    """Print each message of one subscription; count them toward ``times`` (0: no end)."""

    def __init__(self, node: Node, msg_class: type, topic: str, qos: QoSProfile, times: int,
                 formatter: Callable[[Any], str]) -> None:
        self.times = times
        self.received = 0
        self.formatter = formatter
        self.subscription = node.create_subscription(msg_class, topic, self.on_message, qos)

    def on_message(self, msg: Any) -> None:
        """Print the message, flushed, and count it."""
        if self.done():
            return
        sys.stdout.write(self.formatter(msg))
        sys.stdout.flush()
        self.received += 1

    def done(self) -> bool:
        """Return True once ``times`` messages arrived (never, when times is 0)."""
        return 0 < self.times <= self.received


def wait_for_topic_type(cli: CliNode, topic: str, deadline: Optional[float]) -> Optional[str]:
    """Wait for ``topic`` to appear in the graph; return its (first) type, None at deadline."""
    warned = False
    while True:
        types = dict(cli.node.get_topic_names_and_types()).get(topic)
        if types:
            return types[0]
        if not warned:
            print(f'WARNING: topic [{topic}] does not appear to be published yet',
                  file=sys.stderr, flush=True)
            warned = True
        if deadline is not None and time.monotonic() > deadline:
            return None
        cli.spin_for(0.1)


def echo_main(args: argparse.Namespace) -> int:
    """``ros2 topic echo``: print messages as YAML, ``---`` after each."""
    topic = absolute_name(args.topic_name)
    times = 1 if args.once else args.times
    style = 'json' if args.json else 'csv' if args.csv else 'flow' if args.flow_style \
        else 'yaml'
    deadline = time.monotonic() + args.timeout if args.timeout > 0 else None
    msg_class = interface_class(args.message_type) if args.message_type else None
    with CliNode() as cli:
        if msg_class is None:
            cli.settle(1.0, until=lambda: topic in dict(cli.node.get_topic_names_and_types()))
            type_name = wait_for_topic_type(cli, topic, deadline)
            if type_name is None:
                raise CliError(f'timeout: topic {topic} did not appear within {args.timeout} s')
            msg_class = interface_class(type_name)
        else:
            # Match what the publishers offer when there are some already.
            cli.settle(1.0, until=lambda: bool(cli.node.get_publishers_info_by_topic(topic)))
        _field(msg_class(), args.field)  # a bad --field fails now, not at the first message
        echo = Echo(cli.node, msg_class, topic, adapted_qos(cli.node, topic, args), times,
                    lambda m: format_message(m, style, args.field, args.no_arr, args.no_str))
        remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
        if not cli.spin_until(echo.done, remaining):
            if times and deadline is not None:
                raise CliError(f'timeout: {echo.received} of {times} messages on {topic} '
                               f'in {args.timeout} s')
    return 0


# -- pub --------------------------------------------------------------------------------------
def wait_for_subscriptions(cli: CliNode, publisher: Publisher, count: int,
                           timeout: Optional[float]) -> bool:
    """Spin until ``count`` subscriptions match ``publisher``; False after ``timeout`` s."""
    return cli.spin_until(lambda: publisher.get_subscription_count() >= count, timeout)


def publish_loop(cli: CliNode, publisher: Publisher, message: Any, rate: float, times: int,
                 on_publish: Optional[Callable[[int], None]] = None,
                 keep_alive: float = 0.1, settle: float = 0.5, ack_timeout: float = 10.0) -> int:
    """
    Publish ``message`` ``times`` times (0: until stopped) at ``rate`` Hz (0: at once).

    Return the count.

    DDS discovery completes on the subscriber's side a little after the publisher sees the
    match, and a message sent in between can be missed: the first one goes out ``settle`` s
    after the subscriptions matched (ros2cli sends at once and sometimes loses a ``--once``).
    Before it returns, a reliable publisher waits up to ``ack_timeout`` s for every matched
    subscription to acknowledge what was sent (a warning line if one did not): a sample the
    reader dropped is sent again only after the writer's next heartbeat, seconds later, and
    a process that exited after ``keep_alive`` lost it (seen in CI: of 7 topic_pub and
    topic_echo pairs started side by side, one echo never had its 3 messages).
    """
    cli.spin_for(settle)
    period = 1.0 / rate if rate > 0 else 0.0
    count = 0
    next_due = time.monotonic()
    while cli.context.ok() and (times == 0 or count < times):
        publisher.publish(message)
        count += 1
        if on_publish is not None:
            on_publish(count)
        next_due += period
        if times == 0 or count < times:
            cli.spin_for(max(0.0, next_due - time.monotonic()))
    cli.spin_for(keep_alive)
    if cli.context.ok() and not publisher.wait_for_all_acked(Duration(seconds=ack_timeout)):
        print(f'warning: not every subscription on {publisher.topic_name} acknowledged the '
              f'messages within {ack_timeout} s', file=sys.stderr, flush=True)
    return count


def pub_main(args: argparse.Namespace) -> int:
    """``ros2 topic pub``: publish a message built from YAML at a rate."""
    topic = absolute_name(args.topic_name)
    msg_class = interface_class(args.message_type)
    message = build_message(msg_class, args.values)
    times = 1 if args.once else args.times
    wait = args.wait_matching_subscriptions
    if wait is None:
        wait = 1 if times else 0
    with CliNode(args.node_name) as cli:
        publisher = cli.node.create_publisher(
            msg_class, topic, qos_from_arguments(args, 'system_default'))
        if wait and publisher.get_subscription_count() < wait:
            print(f'Waiting for at least {wait} matching subscription(s)...', flush=True)
            if not wait_for_subscriptions(cli, publisher, wait, args.max_wait_time_secs):
                raise CliError(f'timeout: {publisher.get_subscription_count()} of {wait} '
                               f'subscription(s) on {topic} within {args.max_wait_time_secs} s')
        print('publisher: beginning loop', flush=True)

        def report(count: int) -> None:
            if args.print_nth and count % args.print_nth == 0:
                print(f'publishing #{count}: {message!r}\n', flush=True)
        publish_loop(cli, publisher, message, args.rate, times, report, args.keep_alive)
    return 0


# -- hz ---------------------------------------------------------------------------------------
class RateMeter:
    """Arrival times of one topic's messages, and ros2cli's rate statistics over a window."""

    def __init__(self, window: int) -> None:
        self.window = window
        self.last_ns: Optional[int] = None
        self.deltas: list[int] = []

    def on_message(self, _msg: Any) -> None:
        """Record the arrival time of a message (wall clock, ns)."""
        now = time.monotonic_ns()
        if self.last_ns is not None:
            self.deltas.append(now - self.last_ns)
            if len(self.deltas) > self.window:
                self.deltas.pop(0)
        self.last_ns = now

    def line(self) -> Optional[str]:
        """Return ``average rate: ...`` with min, max, std dev and window; None before 2."""
        if not self.deltas:
            return None
        n = len(self.deltas)
        mean = sum(self.deltas) / n
        std = math.sqrt(sum((d - mean) ** 2 for d in self.deltas) / n)
        rate = 1e9 / mean if mean > 0 else 0.0
        return (f'average rate: {rate:.3f}\n\tmin: {min(self.deltas) * 1e-9:.3f}s '
                f'max: {max(self.deltas) * 1e-9:.3f}s std dev: {std * 1e-9:.5f}s window: {n}')


def hz_main(args: argparse.Namespace) -> int:
    """``ros2 topic hz``: once a second, the average rate of the topic, until Ctrl-C."""
    topic = absolute_name(args.topic_name)
    with CliNode() as cli:
        cli.settle(1.0, until=lambda: topic in dict(cli.node.get_topic_names_and_types()))
        msg_class = interface_class(wait_for_topic_type(cli, topic, None))
        meter = RateMeter(args.window)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        cli.node.create_subscription(msg_class, topic, meter.on_message, qos, raw=True)
        printed = None
        while cli.context.ok():
            cli.spin_for(1.0)
            if meter.last_ns is not None and meter.last_ns != printed:
                line = meter.line()
                if line:
                    print(line, flush=True)
                    printed = meter.last_ns
    return 0

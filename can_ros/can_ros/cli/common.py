"""
What every verb of the ``ros2`` stand-in shares: its node, discovery, QoS flags, YAML.

Each command runs one hidden node (``_ros2cli_<pid>``, as ros2cli's direct nodes are named, so
``ros2 node list`` does not show it) in a private rclpy context. There is no ros2cli daemon:
a command learns the graph by waiting for DDS discovery itself, until what it sees stops
changing (:meth:`CliNode.settle`), as ros2cli does with ``--no-daemon``.
"""

import argparse
import collections
import os
import time
from typing import Any, Callable, Optional

from can_ros.convert import dict_to_message, get_interface_class, MessageTypeError
from can_ros.publisher_watch import UNKNOWN_NODE_NAME
from can_ros.service_call import call_service
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSPresetProfiles, QoSProfile,
                       ReliabilityPolicy)
import yaml

DEFAULT_SPIN_TIME_S = 3.0
"""Longest a listing waits for discovery to settle, s (ros2cli's --spin-time)."""
NAMED_NODE_WAIT_S = 10.0
"""Least time a verb that names one node (``param get``, ``node info``) waits for it, s: it
returns as soon as the node is known, and on a loaded machine a node's name can come several
seconds after its endpoints."""
SETTLED_S = 1.0
"""A graph that has not changed for this long counts as discovered, s: node names arrive on
ros_discovery_info after the participants, and half a second missed one of three nodes on a
loaded machine."""


class CliError(Exception):
    """A verb cannot do what was asked; printed as one line, exit code ``code``."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


class UsageError(CliError):
    """Bad input on the command line (a type, a YAML value, a name); exit code 2."""

    def __init__(self, message: str) -> None:
        super().__init__(message, code=2)


def interface_class(type_name: str) -> type:
    """Return the class of ``pkg/msg/Name`` or ``pkg/srv/Name`` (``pkg/Name``: msg)."""
    if type_name.count('/') == 1:
        type_name = type_name.replace('/', '/msg/', 1)
    try:
        return get_interface_class(type_name)
    except MessageTypeError as exc:
        raise UsageError(str(exc)) from None


def build_message(cls: type, values_text: str) -> Any:
    """Return a ``cls`` message filled from YAML text (ros2cli's ``values`` argument)."""
    try:
        values = yaml.safe_load(values_text) if values_text else {}
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise UsageError(f'values are not valid YAML ({first}): {values_text!r}') from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise UsageError(f'the values must be a YAML mapping, e.g. "{{data: 1}}", got '
                         f'{values_text!r}')
    try:
        return dict_to_message(cls, values)
    except (KeyError, TypeError, ValueError, AssertionError, MessageTypeError) as exc:
        text = exc.args[0] if exc.args else exc
        raise UsageError(f'failed to populate field: {text}') from None


def absolute_name(name: str) -> str:
    """Return ``name`` with a leading ``/`` (the CLI's node lives in the root namespace)."""
    return name if name.startswith('/') else '/' + name


def is_hidden(name: str) -> bool:
    """Return whether a topic, service or node name is hidden (a token starts with ``_``)."""
    return any(token.startswith('_') for token in name.split('/') if token)


def message_to_ordered(msg: Any) -> 'collections.OrderedDict[str, Any]':
    """Return the message's fields in declaration order as plain values."""
    out = collections.OrderedDict()
    for field in msg.get_fields_and_field_types():
        out[field] = _plain(getattr(msg, field))
    return out


def _plain(value: Any) -> Any:
    if hasattr(type(value), 'get_fields_and_field_types'):
        return message_to_ordered(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, 'tolist'):  # numpy arrays and scalars, array.array
        return value.tolist()
    return value


class _OrderedDumper(yaml.SafeDumper):
    """A YAML dumper that keeps the fields' order (rosidl_runtime_py's message_to_yaml)."""


_OrderedDumper.add_representer(
    collections.OrderedDict,
    lambda dumper, data: dumper.represent_mapping('tag:yaml.org,2002:map', data.items()))


def to_yaml(value: Any, flow_style: bool = False) -> str:
    """Return ``value`` (a message or plain data) as the YAML text ``ros2 topic echo`` prints."""
    if hasattr(type(value), 'get_fields_and_field_types'):
        value = message_to_ordered(value)
    return yaml.dump(value, Dumper=_OrderedDumper, allow_unicode=True, width=1 << 30,
                     default_flow_style=flow_style)


def add_qos_arguments(parser: argparse.ArgumentParser, default_preset: str) -> None:
    """Add ros2cli's --qos-* flags (profile, depth, history, reliability, durability)."""
    parser.add_argument('--qos-profile', choices=['system_default', 'sensor_data',
                                                  'services_default', 'parameters',
                                                  'parameter_events', 'action_status_default'],
                        default=None, help=f'QoS preset (default: {default_preset})')
    parser.add_argument('--qos-depth', type=int, default=None, help='queue size')
    parser.add_argument('--qos-history', choices=['system_default', 'keep_last', 'keep_all'],
                        default=None)
    parser.add_argument('--qos-reliability', choices=['system_default', 'reliable',
                                                      'best_effort'], default=None)
    parser.add_argument('--qos-durability', choices=['system_default', 'transient_local',
                                                     'volatile'], default=None)


def qos_from_arguments(args: argparse.Namespace, default_preset: str,
                       reliability: Optional[ReliabilityPolicy] = None,
                       durability: Optional[DurabilityPolicy] = None) -> QoSProfile:
    """Return the QoS the flags ask for; ``reliability``/``durability`` fill in unset ones."""
    preset = QoSPresetProfiles.get_from_short_key(args.qos_profile or default_preset)
    profile = QoSProfile(history=preset.history, depth=preset.depth,
                         reliability=preset.reliability, durability=preset.durability)
    if args.qos_history is not None:
        profile.history = HistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_depth is not None:
        profile.depth = args.qos_depth
    if args.qos_reliability is not None:
        profile.reliability = ReliabilityPolicy.get_from_short_key(args.qos_reliability)
    elif reliability is not None:
        profile.reliability = reliability
    if args.qos_durability is not None:
        profile.durability = DurabilityPolicy.get_from_short_key(args.qos_durability)
    elif durability is not None:
        profile.durability = durability
    return profile


class CliNode:
    """The hidden node of one command, in its own context, with an executor to spin it."""

    def __init__(self, name: Optional[str] = None, args: Optional[list[str]] = None) -> None:
        """Start the node ``name`` (default: hidden); ``args``: ROS arguments (remaps, -p)."""
        from can_ros.node_main import missing_params_files
        for path in missing_params_files(args or []):
            raise UsageError(f'--params-file {path}: no such file (relative to {os.getcwd()})')
        self.context = Context()
        rclpy.init(args=args or [], context=self.context)
        self.node: Node = rclpy.create_node(
            name or f'_ros2cli_{os.getpid()}', context=self.context,
            start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> 'CliNode':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while self.context.ok() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, condition: Callable[[], bool], timeout: Optional[float]) -> bool:
        """Spin until ``condition()`` holds; False after ``timeout`` s first (None: never)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not condition():
            if not self.context.ok() or (deadline is not None and time.monotonic() > deadline):
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def graph_snapshot(self) -> tuple:
        """Return what discovery knows now: nodes, topics with types, services with types."""
        nodes = tuple(sorted(self.node.get_node_names_and_namespaces()))
        topics = tuple(sorted((n, tuple(t)) for n, t in self.node.get_topic_names_and_types()))
        services = tuple(sorted((n, tuple(t))
                                for n, t in self.node.get_service_names_and_types()))
        return nodes, topics, services

    def settle(self, spin_time: float = DEFAULT_SPIN_TIME_S,
               until: Optional[Callable[[], bool]] = None) -> None:
        """
        Wait for discovery: until ``until()`` holds, or the graph stays the same for SETTLED_S.

        Never longer than ``spin_time`` s. While no other node is known the wait goes on (to
        ``spin_time``): discovering the first participant can take a second on a loaded
        machine, and an empty graph that "settled" before that would be a wrong answer.
        """
        start = time.monotonic()
        last = self.graph_snapshot()
        changed = start
        while time.monotonic() - start < spin_time:
            self.executor.spin_once(timeout_sec=0.05)
            if until is not None and until():
                return
            now = self.graph_snapshot()
            if now != last:
                last, changed = now, time.monotonic()
            elif until is None and time.monotonic() - changed >= SETTLED_S \
                    and self.full_node_names(include_hidden=True) and self._endpoints_known():
                return

    def _endpoints_known(self) -> bool:
        """
        Return whether every other node has an endpoint known, and every endpoint its node.

        A node's name (from the ros_discovery_info topic) can arrive a second or more before
        its publishers and services on a loaded machine; every ROS node publishes /rosout. The
        other way round, a participant's endpoints can arrive before the ros_discovery_info
        message that names its nodes: rmw then reports them under an unknown node name.
        """
        own = self.node.get_fully_qualified_name()
        for name, namespace in self.node.get_node_names_and_namespaces():
            if namespace.rstrip('/') + '/' + name == own:
                continue
            if not (self.node.get_publisher_names_and_types_by_node(name, namespace)
                    or self.node.get_service_names_and_types_by_node(name, namespace)):
                return False
        for topic, _ in self.node.get_topic_names_and_types():
            for info in (self.node.get_publishers_info_by_topic(topic)
                         + self.node.get_subscriptions_info_by_topic(topic)):
                if info.node_name == UNKNOWN_NODE_NAME:
                    return False
        return True

    def full_node_names(self, include_hidden: bool = False) -> list[str]:
        """Return the fully qualified names of the other nodes, sorted."""
        own = self.node.get_fully_qualified_name()
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            full = namespace.rstrip('/') + '/' + name
            if full != own and (include_hidden or not is_hidden(full)):
                names.append(full)
        return sorted(set(names))

    def require_node(self, full_name: str, spin_time: float) -> tuple[str, str]:
        """Wait for node ``full_name`` to be discovered; return (name, namespace)."""
        full_name = absolute_name(full_name)
        self.settle(max(spin_time, NAMED_NODE_WAIT_S),
                    until=lambda: full_name in self.full_node_names(True))
        if full_name not in self.full_node_names(True):
            raise CliError(f'Node not found: {full_name}')
        namespace, _, name = full_name.rpartition('/')
        return name, namespace or '/'

    def call(self, srv_type: type, service: str, request: Any, timeout: Optional[float],
             idempotent: bool = True) -> Any:
        """
        Call ``service`` and return the response; CliError past ``timeout`` s (None: never).

        :func:`can_ros.service_call.call_service` makes the call: an ``idempotent`` request
        (a query, a parameter set) is sent again while unanswered.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            return call_service(self.node, srv_type, service, request, deadline, self.executor,
                                idempotent=idempotent)
        except TimeoutError as exc:
            raise CliError(str(exc) + ('' if timeout is None else f' within {timeout} s')) \
                from None

"""
lifecycle_set and lifecycle_get: drive a managed node, as `ros2 lifecycle set/get` do.

ros2cli is not installable from the PyPI wheels; these call the node's lifecycle services
(``<node>/get_state``, ``<node>/get_available_transitions``, ``<node>/change_state``,
lifecycle_msgs) directly::

    ros2 run can_ros lifecycle_set --ros-args -p node:=/can/obstacle_b -p transition:=configure
    ros2 run can_ros lifecycle_get --ros-args -p node:=/can/obstacle_b

``transition`` is a label (``configure``, ``activate``, ``deactivate``, ``cleanup``,
``shutdown``) resolved against the node's available transitions, as ros2lifecycle does, so a
transition the current state does not offer is refused with the list of those it does. A
transition the node refuses (e.g. configure with a bad checkpoint) is reported with the
warnings and errors the node logged meanwhile on /rosout, which say why.

:func:`lifecycle_set` and :func:`lifecycle_get` are the functions behind the executables, for
any tool with a node of its own (the ``ros2 lifecycle`` stand-in calls them). Exit codes: 0
done, 1 refused or no answer, 2 usage error.
"""

import sys
import time

from can_ros.service_call import call_service
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.msg import Log
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

LABELS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')
"""The labels of the primary transitions (design.ros2.org, "Managed nodes")."""

NOT_MANAGED = ' (is the node a lifecycle node?)'
"""Added to the error when a node has no lifecycle services."""


def lifecycle_get(node: Node, target: str, timeout: float = 10.0,
                  executor: Executor | None = None) -> tuple[bool, str]:
    """
    Return (answered, the state's label or why there is none) of the managed node ``target``.

    ``node`` makes the calls; it is spun on ``executor`` (the global one when None).
    """
    try:
        response = call_service(node, GetState, f'{target}/get_state', GetState.Request(),
                                time.monotonic() + timeout, executor, missing=NOT_MANAGED)
    except TimeoutError as exc:
        return False, f'{target}: {exc}'
    return True, response.current_state.label


def _logger_name(target: str) -> str:
    """Return the rosout name of a node: its full name, no leading slash, dots between."""
    return target.strip('/').replace('/', '.')


def lifecycle_set(node: Node, target: str, transition: str, timeout: float = 10.0,
                  executor: Executor | None = None) -> tuple[bool, str]:
    """
    Trigger ``transition`` (a label) on the managed node ``target``; return (done, text).

    ``text`` is the new state's label when done, else why not: the transition is not
    available from the current state, the node does not answer, or it refused (with what it
    logged on /rosout while it did). ``node`` makes the calls, spun on ``executor``.
    """
    if transition not in LABELS:
        return False, f'unknown transition {transition!r}; one of {", ".join(LABELS)}'
    deadline = time.monotonic() + timeout
    logged: list[tuple[int, str]] = []

    def on_log(msg: Log) -> None:
        if msg.name == _logger_name(target) and msg.level >= Log.WARN:
            logged.append((msg.stamp.sec * 10**9 + msg.stamp.nanosec, msg.msg))

    # Transient local, as rcl's /rosout publishers are: a line logged before this
    # subscription matched still arrives; the stamps tell which lines belong to the call.
    rosout = node.create_subscription(
        Log, '/rosout', on_log,
        QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        available = call_service(node, GetAvailableTransitions,
                                 f'{target}/get_available_transitions',
                                 GetAvailableTransitions.Request(), deadline,
                                 executor, missing=NOT_MANAGED).available_transitions
        matches = [t.transition for t in available if t.transition.label == transition]
        if not matches:
            _, state = lifecycle_get(node, target, max(0.1, deadline - time.monotonic()), executor)
            offered = ', '.join(sorted({t.transition.label for t in available})) or 'none'
            return False, (f'{target}: transition {transition!r} is not available in state '
                           f'{state!r} (available: {offered})')
        called_ns = time.time_ns()
        response = call_service(node, ChangeState, f'{target}/change_state', ChangeState.Request(
            transition=Transition(id=matches[0].id, label=transition)), deadline, executor,
            idempotent=False)
        _, state = lifecycle_get(node, target, max(0.1, deadline - time.monotonic()), executor)
        if response.success:
            return True, state
        # The node's log lines may arrive a moment after the service's answer.
        end = min(deadline, time.monotonic() + 0.5)
        while not [m for s, m in logged if s >= called_ns] and time.monotonic() < end:
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        reason = '; '.join(m for s, m in logged if s >= called_ns) or 'the node gave no reason'
        return False, f'{target}: {transition} failed, now {state!r}: {reason}'
    except TimeoutError as exc:
        return False, f'{target}: {exc}'
    finally:
        node.destroy_subscription(rosout)


class _Tool(Node):
    def __init__(self, name: str, with_transition: bool) -> None:
        super().__init__(name)
        self.target: str = self.declare_parameter('node', '').value
        self.transition: str = self.declare_parameter('transition', '').value \
            if with_transition else ''
        self.timeout = float(self.declare_parameter('timeout', 10.0).value)
        if not self.target or (with_transition and not self.transition):
            raise ValueError("parameter 'node' is required" + (
                " and so is 'transition' (configure, activate, deactivate, cleanup, shutdown)"
                if with_transition else ''))


def _main(name: str, with_transition: bool, args: list[str] | None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = _Tool(name, with_transition)
        if with_transition:
            ok, text = lifecycle_set(node, node.target, node.transition, node.timeout)
            print('Transitioning successful' + f' ({node.target} is {text})' if ok else text,
                  file=sys.stdout if ok else sys.stderr)
        else:
            ok, text = lifecycle_get(node, node.target, node.timeout)
            print(text, file=sys.stdout if ok else sys.stderr)
        return 0 if ok else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    except (ValueError, TypeError) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def set_main(args: list[str] | None = None) -> int:
    """Entry point of ``lifecycle_set``."""
    return _main('lifecycle_set', True, args)


def get_main(args: list[str] | None = None) -> int:
    """Entry point of ``lifecycle_get``."""
    return _main('lifecycle_get', False, args)

"""An in-test ROS node that answers sim_node with scripted actions, on a private context."""

import gc
import time
from typing import Callable

from can_msgs.msg import Action, RobotState, StepReward
from can_ros import service_call
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def shutdown_context(context: Context) -> None:
    """
    Shut a test's context down after freeing the garbage cycles of its graph.

    rclpy objects in cycles (EventHandlers among them) are freed only by a GC pass; one freed
    after the shutdown finalizes the last rcl node of the context, and Fast DDS then spins
    forever in DomainParticipant::set_listener while destroying the participant, holding the
    GIL (gdb: the test_parameters hang). Collected first, they go while the context is alive.
    """
    gc.collect()
    rclpy.try_shutdown(context=context)


def p_controller(msg: RobotState) -> list[float]:
    """Drive the point mass toward its target: a proportional-derivative force."""
    pos = np.asarray(msg.joint_positions)
    vel = np.asarray(msg.joint_velocities)
    return (4.0 * (np.asarray(msg.target) - pos) - 1.0 * vel).tolist()


class ScriptedController(Node):
    """Subscribes to ``state/robot`` and ``reward``; answers each state with ``policy(msg)``."""

    def __init__(self, context: Context, policy: Callable[[RobotState], list[float]],
                 namespace: str = '/sim', corrupt: Callable[[Action], Action] | None = None):
        super().__init__('scripted_controller', namespace=namespace, context=context)
        self.policy = policy
        self.corrupt = corrupt
        self.answering = True
        self.states: list[RobotState] = []
        self.finals: list[RobotState] = []
        self.rewards: list[StepReward] = []
        self.sent: list[Action] = []
        self.pub = self.create_publisher(Action, 'action', QOS)
        self.create_subscription(RobotState, 'state/robot', self.on_state, QOS)
        self.create_subscription(StepReward, 'reward', self.rewards.append, QOS)

    def on_state(self, msg: RobotState) -> None:
        """Record the state and publish the scripted action for its step."""
        if msg.final:
            self.finals.append(msg)  # the state after an episode's last step: no answer
            return
        self.states.append(msg)
        if not self.answering:
            return
        action = Action(episode=msg.episode, step=msg.step, state_stamp_ns=msg.stamp_ns,
                        module='scripted', action=self.policy(msg), weight=1.0)
        if self.corrupt is not None:
            action = self.corrupt(action)
        action.stamp_ns = time.time_ns()
        self.sent.append(action)
        self.pub.publish(action)


def call_once(graph: 'PrivateGraph', client, request, timeout: float):
    """
    Call ``client`` with ``request`` once; return the response (None: none in ``timeout`` s).

    For a request that must not arrive twice (a step, a split): the first call of a client
    waits ``can_ros.service_call.SETTLE_S`` after its service is ready, so that the response is
    not sent before the server's response writer matched this client's reader (the race that
    :func:`call_until_answered` resends through).
    """
    if not getattr(client, 'settled', False):
        if not graph.spin_until(client.service_is_ready, timeout):
            return None
        graph.spin_until(lambda: False, service_call.SETTLE_S)
        client.settled = True
    future = client.call_async(request)
    return future.result() if graph.spin_until(future.done, timeout) else None


def call_until_answered(graph: 'PrivateGraph', client, request, timeout: float,
                        resend: float = service_call.RESEND_S):
    """
    Call ``client`` with ``request`` until it answers; return the response (None: no answer).

    Only for a request that may arrive twice (a query, a refused or repeated setting): a ready
    client's first response can be lost while the server's response writer has not matched
    this client's reader yet (Fast DDS; ros2/ros2#1253; can_ros.service_call.SETTLE_S), so an
    unanswered request is sent again every ``resend`` s, within ``timeout`` s in all.
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        left = deadline - time.monotonic()
        if graph.spin_until(future.done, timeout=max(0.0, min(resend, left))):
            return future.result()
        if left <= resend:
            return None


class PrivateGraph:
    """A private rclpy context and executor; ``spin_until`` waits with a deadline."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)

    def add(self, node: Node) -> Node:
        """Add a node to the executor and return it."""
        self.executor.add_node(node)
        return node

    def remove(self, node: Node) -> None:
        """Take a node out of the executor and destroy it."""
        self.executor.remove_node(node)
        node.destroy_node()

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()`` holds or ``timeout`` s pass; return whether it held."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        for node in list(self.executor.get_nodes()):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        shutdown_context(self.context)

"""An in-test ROS node that answers sim_node with scripted actions, on a private context."""

import time
from typing import Callable

from can_msgs.msg import Action, RobotState, StepReward
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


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
        rclpy.try_shutdown(context=self.context)

"""
attribute_node: one CAN module (the base or an attribute module) as a ROS 2 node.

One executable serves every module::

    ros2 run can_policy attribute_node --ros-args -r __node:=obstacle_0 \
        -p module:=point_mass_obstacle -p instance:=obstacle_0 \
        -r action_in:=/can/base/action -r action_out:=/can/obstacle_0/action

It subscribes to the robot state (``state/robot``), to its attribute's state
(``state/<instance>``, none for the base) and to the upstream action (``action_in``, none for
the base), pairs the three by (episode, step), rebuilds S_i from the messages with the
simulator's own function (:func:`can_sim.observation_from_records`) and publishes

    a_i = a_{i-1} + w_i a^c_i

on ``action_out``. Deterministic (the Gaussian's mean) by default; ``explore:=true`` samples
and publishes the log-probability, so that logged runs can feed PPO.

ROS 2 has no live remapping: to move a running node to another upstream, set its ``action_in``
parameter (``ros2 param set /obstacle_0 action_in /can/door_0/action``); the node then
re-subscribes. A malformed upstream action (wrong size, NaN or inf) is not passed on: the node
logs why and counts it. Wrong parameters (an unknown module, a checkpoint that does not fit the
robot or the attribute) stop the node at start with a message and exit code 2.
"""

import dataclasses
import time
from typing import Any

from can_msgs.msg import Action, RobotState
from can_policy.model import checkpoint as ckpt
from can_policy.model.inference import load_numpy_module, NumpyModule
from can_policy.model.shipped import resolve_module
from can_policy.model.spec import instance_kind, ROLE_MONOLITHIC
from can_ros.convert import get_interface_class
from can_ros.node_main import control_qos, run_node
from can_ros.params import declare_config, param, ParameterError
from can_ros.switchable import SwitchableSubscription
from can_sim.interfaces import ATTRIBUTE_STATES, observation_from_messages
from can_sim.observations import state_fields
from can_sim.robots import robot_geometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.node import Node
from std_msgs.msg import Header

LOG_EVERY_FIRST = 10
"""The first this many malformed messages are each logged, later ones throttled."""

BUFFER_STEPS = 64
"""Unpaired messages older than this many steps behind the newest are dropped."""


@dataclasses.dataclass(frozen=True)
class AttributeNodeConfig:
    """Parameters of attribute_node (see can_policy/config/attribute_node.yaml)."""

    module: str = ''
    """Shipped module name (e.g. 'point_mass_obstacle') or a checkpoint path."""
    instance: str = 'reach'
    """Attribute instance served: 'reach' for the base, else '<kind>_<k>'."""
    robot: str = ''
    """Robot of the graph; '' takes the module's. A different robot stops the node."""
    state_topic: str = 'state/robot'
    """Topic of the robot state."""
    attribute_topic: str = ''
    """Topic of the attribute's state; '' means state/<instance>."""
    action_in: str = param('action_in', runtime=True)
    """Topic of the upstream action a_{i-1} (unused by the base); settable at runtime."""
    explore: bool = False
    """Sample from the Gaussian and publish the log-probability, instead of the mean."""
    seed: int = param(0, low=0, high=2**63 - 1)
    """Seed of the sampling generator (explore)."""


class AttributeNode(Node):
    """Runs one CAN module on paired (state, attribute state, upstream action) messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('attribute_node', **kwargs)
        self.config: AttributeNodeConfig = declare_config(self, AttributeNodeConfig)
        self.module: NumpyModule = load_for_instance(self.config)
        self.kind = instance_kind(self.config.instance)
        self.is_base = not self.module.spec.is_attribute
        self.robot = self.module.spec.robot
        self.rng = np.random.default_rng(self.config.seed)
        self.counters = {'published': 0, 'malformed_upstream': 0, 'dropped': 0}
        self.robot_msgs: dict[tuple[int, int], RobotState] = {}
        self.attr_msgs: dict[tuple[int, int], Any] = {}
        self.upstream: dict[tuple[int, int], Action] = {}
        self.newest = (-1, -1)

        qos = control_qos()
        self.action_pub = self.create_publisher(Action, 'action_out', qos)
        self.create_subscription(RobotState, self.config.state_topic, self.on_robot_state, qos)
        if not self.is_base:
            msg_type = get_interface_class(ATTRIBUTE_STATES[self.kind].message)
            topic = self.config.attribute_topic or f'state/{self.config.instance}'
            self.create_subscription(msg_type, topic, self.on_attribute_state, qos)
        self.action_in_sub = None
        self._subscribe_upstream(self.config.action_in)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        upstream = '' if self.is_base else f', upstream {self.action_in_sub.topic_name}'
        self.get_logger().info(
            f'module {self.module.spec.name!r} serving {self.config.instance!r} '
            f'({"explore" if self.config.explore else "deterministic"}){upstream}, '
            f'action on {self.action_pub.topic_name}')

    # -- subscriptions ---------------------------------------------------------------------
    def _subscribe_upstream(self, topic: str) -> None:
        if self.is_base:
            return
        if self.action_in_sub is None:
            self.action_in_sub = SwitchableSubscription(
                self, Action, topic, self.on_upstream_action, control_qos())
        else:
            self.action_in_sub.switch(topic)

    def on_set_parameters(self, params: list) -> SetParametersResult:
        """
        Re-subscribe when ``action_in`` changes.

        The other parameters are read-only (fixed at start): rclpy refuses them before this,
        with the reason 'Trying to set a read-only parameter'.
        """
        for parameter in params:
            if parameter.name == 'action_in':
                if not isinstance(parameter.value, str) or not parameter.value:
                    return SetParametersResult(successful=False,
                                               reason='action_in must be a topic name')
                self._subscribe_upstream(parameter.value)
                self.get_logger().info(f'upstream moves to {parameter.value}')
        return SetParametersResult(successful=True)

    def on_robot_state(self, msg: RobotState) -> None:
        """Keep the state of step (episode, step) until its partners arrive."""
        if msg.robot != self.robot:
            self.get_logger().error(f'robot state of {msg.robot!r}, module is for {self.robot!r}',
                                    throttle_duration_sec=5.0)
            return
        if msg.final:
            return  # the state after an episode's last step: nothing to answer
        key = (msg.episode, msg.step)
        self.robot_msgs[key] = msg
        self._try(key)

    def on_attribute_state(self, msg: Any) -> None:
        """Keep the attribute state of step (episode, step)."""
        key = (msg.episode, msg.step)
        self.attr_msgs[key] = msg
        self._try(key)

    def on_upstream_action(self, msg: Action) -> None:
        """Keep a well-formed upstream action; log and drop a malformed one."""
        action = np.asarray(msg.action, dtype=np.float64)
        reason = ''
        if action.shape != (self.module.spec.action_dim,):
            reason = f'{action.size} values, the robot takes {self.module.spec.action_dim}'
        elif not np.all(np.isfinite(action)):
            reason = f'not finite: {action.tolist()}'
        if reason:
            self.counters['malformed_upstream'] += 1
            text = (f'malformed upstream action for episode {msg.episode} step {msg.step} '
                    f'from {msg.module!r}: {reason}; not passed on')
            # The first few are all logged; after that at most one a second. rclpy fixes the
            # throttle of a call site at its first call, hence two call sites.
            if self.counters['malformed_upstream'] <= LOG_EVERY_FIRST:
                self.get_logger().warning(text)
            else:
                self.get_logger().warning(text, throttle_duration_sec=1.0)
            return
        key = (msg.episode, msg.step)
        self.upstream[key] = msg
        self._try(key)

    # -- compute ---------------------------------------------------------------------------
    def _try(self, key: tuple[int, int]) -> None:
        if key > self.newest:
            self.newest = key
            self._prune()
        state = self.robot_msgs.get(key)
        if state is None:
            return
        attr = None
        if not self.is_base:
            attr = self.attr_msgs.get(key)
            upstream = self.upstream.get(key)
            if attr is None or upstream is None:
                return
        s_i = observation_from_messages(self.kind, state, attr)
        upstream_action = None if self.is_base else np.asarray(upstream.action, np.float64)
        action, comp, weight, log_prob = self.module.act(
            s_i, upstream_action, deterministic=not self.config.explore, rng=self.rng)
        out = Action(
            header=Header(stamp=state.header.stamp), episode=state.episode, step=state.step,
            stamp_ns=time.time_ns(),
            state_stamp_ns=state.stamp_ns, module=self.module.spec.name,
            instance='' if self.is_base else self.config.instance,
            depth=0 if self.is_base else upstream.depth + 1,
            action=action.tolist(), compensation=comp.tolist(), weight=float(weight),
            sampled=bool(self.config.explore), log_prob=float(log_prob))
        self.action_pub.publish(out)
        self.counters['published'] += 1
        self.robot_msgs.pop(key, None)
        self.attr_msgs.pop(key, None)
        self.upstream.pop(key, None)

    def _prune(self) -> None:
        episode, step = self.newest
        for buffer in (self.robot_msgs, self.attr_msgs, self.upstream):
            for key in [k for k in buffer if k[0] < episode or k[1] < step - BUFFER_STEPS]:
                del buffer[key]
                self.counters['dropped'] += 1

    def summary(self) -> str:
        """One line of counters, printed when the node stops."""
        return ' '.join(f'{k}={v}' for k, v in self.counters.items())


def load_for_instance(config: AttributeNodeConfig) -> NumpyModule:
    """Load the module and check that it fits the instance and robot; raise ParameterError."""
    if not config.module:
        raise ParameterError("parameter 'module' is required: a shipped name or a checkpoint")
    try:
        kind = instance_kind(config.instance)
    except ValueError as exc:
        raise ParameterError(f"parameter 'instance': {exc}") from None
    try:
        path = resolve_module(config.module)
        module = load_numpy_module(str(path))
    except ckpt.CheckpointError as exc:
        raise ParameterError(f"parameter 'module': {exc}") from None
    spec = module.spec
    if spec.role == ROLE_MONOLITHIC:
        raise ParameterError(
            f"parameter 'module': {path} is a monolithic policy (trained from scratch on a "
            'whole task, a baseline); attribute_node runs base and attribute modules')
    robot = config.robot or spec.robot
    try:
        robot_geometry(robot)
        fields = state_fields(kind, robot)
    except (KeyError, ValueError) as exc:
        raise ParameterError(f"parameter 'robot' or 'instance': {exc}") from None
    slot = ckpt.TaskSlot(robot=robot, kind=kind, state_fields=fields,
                         action_dim=robot_geometry(robot).action_dim, instance=config.instance)
    try:
        ckpt.check_fits(spec, slot, path)
    except ckpt.CheckpointMismatch as exc:
        raise ParameterError(str(exc)) from None
    return module


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run can_policy attribute_node``."""
    return run_node(AttributeNode, 'attribute_node', rclpy.spin, args)

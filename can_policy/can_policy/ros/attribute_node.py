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
logs why and counts it. The pairing (:class:`can_ros.step_gate.StepPairer`) keeps a bounded
window of steps around the newest robot state: the first valid upstream action of a step is
used, a later one is a counted duplicate, and one for a step outside the window (a flood, a
step far ahead) is refused and counted without evicting the step in progress.

A managed (lifecycle) node, as ros2/demos ``lifecycle_py`` shows: ``configure`` reads the
parameters, loads the checkpoint and checks it against the instance and robot (a bad one fails
the transition; the reason is logged and reported on /diagnostics), and creates the
subscriptions and the publisher (a module subscribes to the state topics only once its upstream
subscription has a publisher, so that sim_node's ``min_subscribers`` count means a connected
cascade); ``activate`` starts publishing; ``deactivate`` stops publishing while the
subscriptions stay matched and keep pairing, so a later ``activate`` answers at once;
``cleanup`` and ``shutdown`` release the module, the publisher and the subscriptions. With
``autostart`` (the default) the node configures and activates itself at
start, one command as before: then wrong parameters (an unknown module, a checkpoint that
does not fit the robot or the attribute) stop it with a message and exit code 2.
``lifecycle_set`` (can_ros) drives the transitions of a node started with
``autostart:=false``; the README's swap procedure uses it for make-before-break swaps.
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
from can_ros.diagnostics import Diagnostics, ERROR, OK, Report, WARN, Window, worst
from can_ros.node_main import (ACTION_DRAIN_S, action_qos, control_qos, quiet_after_shutdown,
                               run_node, spin_events)
from can_ros.params import check_changes, declare_config, param, ParameterError, read_config
from can_ros.publisher_watch import PublisherWatch
from can_ros.stamps import steady_clock
from can_ros.step_gate import Rejections, StepPairer
from can_ros.switchable import SwitchableSubscription
from can_sim.interfaces import ATTRIBUTE_STATES, observation_from_messages
from can_sim.observations import state_fields
from can_sim.robots import robot_geometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleState, Node as LifecycleNode, TransitionCallbackReturn
from std_msgs.msg import Header

LATENCY_WARN_S = 0.02
"""Diagnostics WARN when the state -> action latency p99 exceeds this (one 50 Hz period), s."""

BUFFER_STEPS = 64
"""Unpaired messages older than this many steps behind the newest robot state are dropped."""
AHEAD_STEPS = 4
"""Partners this many steps ahead of the newest robot state are kept (they may overtake it)."""
UPSTREAM_POLL_S = 0.05
"""A module checks this often whether its upstream subscription has a publisher yet, s."""
UPSTREAM_LOG_S = 2.0
"""A module says once that it waits for its upstream after this long without one, s."""


@dataclasses.dataclass(frozen=True)
class AttributeNodeConfig:
    """Parameters of attribute_node (see can_policy/config/attribute_node.yaml)."""

    module: str = ''
    """Shipped module name (e.g. 'point_mass_obstacle') or a checkpoint path."""
    instance: str = 'reach'
    """Attribute instance served: 'reach' for the base, else '<kind>_<k>'."""
    robot: str = ''
    """Robot of the graph; '' takes the module's. A different robot stops the node."""
    state_topic: str = param('state/robot', topic=True)
    """Topic of the robot state."""
    attribute_topic: str = param('', topic=True)
    """Topic of the attribute's state; '' means state/<instance>."""
    action_in: str = param('action_in', topic=True, runtime=True)
    """Topic of the upstream action a_{i-1} (unused by the base); settable at runtime."""
    explore: bool = False
    """Sample from the Gaussian and publish the log-probability, instead of the mean."""
    seed: int = param(0, low=0, high=2**63 - 1)
    """Seed of the sampling generator (explore)."""
    autostart: bool = True
    """Configure and activate at start, as one command (a failed configure stops the node,
    exit code 2); false: stay unconfigured until ``lifecycle_set`` drives it."""


class AttributeNode(LifecycleNode):
    """Runs one CAN module on paired (state, attribute state, upstream action) messages."""

    def __init__(self, **kwargs: Any) -> None:
        self._final_state: str | None = None
        """The lifecycle state when the node was destroyed (its state machine is gone)."""
        super().__init__('attribute_node', **kwargs)
        self.config: AttributeNodeConfig = declare_config(self, AttributeNodeConfig)
        self.module: NumpyModule | None = None
        self.configure_error = ''
        self.counters = {'published': 0}
        self.rejections = Rejections(time.monotonic)
        self.dropped = 0
        """Steps given up unpaired while active (a standby module pairs and lets go)."""
        self._pairer_dropped = 0
        self.reported = self._counts()
        self.latency = Window()
        self._release()
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.diagnostics = Diagnostics(self)
        self.diagnostics.add('module', self.report)
        if self.config.autostart:
            # One command, as before the lifecycle: a failed configure stops the node (exit 2).
            # In the constructor, so that a node built by the one-process runner (composed) or
            # a test starts the same way as one built by main().
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(self.configure_error)
            self.trigger_activate()
        else:
            self.get_logger().info('unconfigured (autostart:=false): waiting for the configure '
                                   'transition')

    # -- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and check the checkpoint, create the publisher and subscriptions."""
        try:
            self.config = read_config(self, AttributeNodeConfig)
            module = load_for_instance(self.config)
        except ParameterError as exc:
            self.configure_error = str(exc)
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ''
        self.module = module
        self.kind = instance_kind(self.config.instance)
        self.is_base = not module.spec.is_attribute
        self.robot = module.spec.robot
        self.rng = np.random.default_rng(self.config.seed)
        self.pairer = StepPairer(module.spec.action_dim, not self.is_base, not self.is_base,
                                 self.rejections, BUFFER_STEPS, AHEAD_STEPS)
        self.standby = None
        self._pairer_dropped = 0
        self.action_pub = self.create_lifecycle_publisher(Action, 'action_out', control_qos())
        self._subscribe_upstream(self.config.action_in)
        if self.is_base:
            self._subscribe_state()
        else:
            self.publisher_watch = PublisherWatch(self, lambda: self.action_in_sub.topic_name)
            self.upstream_since = time.monotonic()
            # Steady: with use_sim_time, /clock only moves once sim_node started (waiting for
            # this very subscription).
            self.upstream_wait = self.create_timer(UPSTREAM_POLL_S, self._await_upstream,
                                                   clock=steady_clock())
        upstream = '' if self.is_base else f', upstream {self.action_in_sub.topic_name}'
        self.get_logger().info(
            f'module {module.spec.name!r} serving {self.config.instance!r} '
            f'({"explore" if self.config.explore else "deterministic"}){upstream}, '
            f'action on {self.action_pub.topic_name}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start publishing; answer the newest step at once if its messages are all here."""
        result = super().on_activate(state)
        self.active = True
        slot, self.standby = self.standby, None
        if slot is not None and (slot.state.episode, slot.state.step) == self.pairer.current:
            self._answer(slot)
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop publishing; the subscriptions stay matched and keep pairing (warm)."""
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the module, the publisher and the subscriptions."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything, from whichever state."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything and go back to unconfigured."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        self.active = False
        if getattr(self, 'upstream_wait', None) is not None:
            self.destroy_timer(self.upstream_wait)
        self.upstream_wait = None
        self.upstream_logged = False
        if getattr(self, 'publisher_watch', None) is not None:
            self.destroy_timer(self.publisher_watch.timer)
        self.publisher_watch = None
        for sub in getattr(self, 'subscriptions_held', []):
            self.destroy_subscription(sub)
        if getattr(self, 'action_in_sub', None) is not None:
            self.action_in_sub.destroy()
        if getattr(self, 'action_pub', None) is not None:
            self.destroy_lifecycle_publisher(self.action_pub)
        self.subscriptions_held = []
        self.action_in_sub = None
        self.action_pub = None
        self.module = None
        self.is_base = True
        self.pairer: StepPairer | None = None
        self.standby = None
        """The newest complete step while inactive: answered at once on activate."""

    def _counts(self) -> dict[str, int]:
        return {'published': self.counters['published'], 'dropped': self.dropped,
                'rejected': self.rejections.total}

    @property
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state ('unconfigured', 'inactive', 'active', ...)."""
        if self._final_state is not None:
            return self._final_state
        return self._state_machine.current_state[1]

    def destroy_node(self) -> None:
        """
        Destroy the node and its lifecycle state machine.

        rclpy's lifecycle node leaves the state machine, which holds the rcl node, to the
        garbage collector. Until it runs, the node stays in the graph and its context's DDS
        participant stays open: a process that builds and closes graphs (the one-process
        runner, a test) kept every one, and with the LOCALHOST discovery range rmw_fastrtps
        announces a participant to the first 32 participant ids only, so newer processes
        stopped finding each other (a CI run's ``ros2 node list`` never saw a node started
        after them). The state it was in stays readable (a destroyed state machine must not be
        touched: it segfaults).
        """
        if self._final_state is None:
            self._final_state = self.lifecycle_state
            super().destroy_node()
            self._state_machine.destroy_when_not_in_use()

    def report(self) -> Report:
        """
        Report the module's health: latency, drops, refused upstream actions, lifecycle state.

        WARN: a dropped message or a refused (malformed, duplicate, wrong step) upstream action
        in the last second, or a state -> action latency p99 above one 50 Hz period (20 ms);
        also when configure failed (the reason is the message). ERROR: more than half of the
        last second's steps were dropped.
        """
        counts = self._counts()
        delta = {k: v - self.reported[k] for k, v in counts.items()}
        self.reported = counts
        p50, p99 = self.latency.percentile(50), self.latency.percentile(99)
        values = {'lifecycle state': self.lifecycle_state,
                  'module': self.module.spec.name if self.module is not None else '',
                  'instance': self.config.instance,
                  'published': self.counters['published'],
                  'dropped': self.dropped,
                  'rejected': self.rejections.total,
                  'published last s': delta['published'],
                  'latency p50 ms': '' if p50 is None else round(p50 * 1e3, 3),
                  'latency p99 ms': '' if p99 is None else round(p99 * 1e3, 3)}
        values.update({f'rejected: {k}': v
                       for k, v in sorted(self.rejections.by_reason.items())})
        if self.publisher_watch is not None:
            values.update(self.publisher_watch.values)
            values['state subscribed'] = 'yes' if self.state_subscribed else 'no (no upstream)'
        checks = [(OK, 'ok')]
        if self.configure_error:
            checks.append((WARN, f'configure failed: {self.configure_error}'))
        if delta['dropped'] and delta['dropped'] > delta['published']:
            checks.append((ERROR, f"{delta['dropped']} messages dropped in the last second"))
        elif delta['dropped']:
            checks.append((WARN, f"{delta['dropped']} messages dropped in the last second"))
        if delta['rejected']:
            checks.append((WARN, f"{delta['rejected']} upstream actions refused in the last "
                                 'second (malformed, duplicate or wrong step)'))
        if p99 is not None and p99 > LATENCY_WARN_S:
            checks.append((WARN, f'state -> action latency p99 {p99 * 1e3:.1f} ms'))
        level, message = worst(*checks)
        if level == OK:
            message = self.lifecycle_state
        return Report(level, message, values)

    # -- subscriptions ---------------------------------------------------------------------
    def _subscribe_state(self) -> None:
        """Subscribe to the robot state and (a module) its attribute's state."""
        qos = control_qos()
        self.subscriptions_held = [self.create_subscription(
            RobotState, self.config.state_topic, self.on_robot_state, qos)]
        if not self.is_base:
            msg_type = get_interface_class(ATTRIBUTE_STATES[self.kind].message)
            topic = self.config.attribute_topic or f'state/{self.config.instance}'
            self.subscriptions_held.append(
                self.create_subscription(msg_type, topic, self.on_attribute_state, qos))

    @property
    def state_subscribed(self) -> bool:
        """Whether the node subscribes to its state topics (a module: once it hears upstream)."""
        return bool(self.subscriptions_held)

    def _await_upstream(self) -> None:
        """
        Subscribe to the state topics once the upstream subscription has a publisher (a module).

        sim_node starts a lockstep run when ``min_subscribers`` nodes subscribe to the robot
        state and the final stage publishes; a stage that already subscribed to the state but
        had not yet matched its upstream's publisher lost that upstream's step-0 action, and
        the run began with a fallback (seen in CI-like runs on a loaded machine). Subscribing
        to the state only after hearing upstream makes the count mean "every stage hears the
        stage before it" (the publisher's side of the match follows within sim_node's
        ``start_delay``).
        """
        if self.subscriptions_held or self.action_in_sub is None:
            if self.upstream_wait is not None:
                self.upstream_wait.cancel()
            return
        if self.action_in_sub.heard():
            self._subscribe_state()
            self.upstream_wait.cancel()
            if self.upstream_logged:
                self.get_logger().info(f'upstream {self.action_in_sub.topic_name} heard: '
                                       'subscribed to the state')
            return
        if not self.upstream_logged and time.monotonic() - self.upstream_since >= UPSTREAM_LOG_S:
            self.upstream_logged = True
            self.get_logger().info(
                f'no publisher on {self.action_in_sub.topic_name} yet: the state topics are '
                'subscribed once one is heard (so that sim_node starts with the whole cascade)')

    def _subscribe_upstream(self, topic: str) -> None:
        if self.is_base or self.module is None:
            return  # unconfigured: configure subscribes to the parameter's value
        if self.action_in_sub is None:
            self.action_in_sub = SwitchableSubscription(
                self, Action, topic, self.on_upstream_action, action_qos(),
                drain=ACTION_DRAIN_S)
        else:
            self.action_in_sub.switch(topic)

    def on_set_parameters(self, params: list) -> SetParametersResult:
        """
        Re-subscribe when ``action_in`` changes (configure subscribes to its value then).

        The other parameters are read-only (fixed at start): rclpy refuses them before this,
        with the reason 'Trying to set a read-only parameter'. A bad ``action_in`` (not a
        string, not a valid topic name) is refused with the reason and the node keeps its
        subscription.
        """
        changes, reason = check_changes(self, AttributeNodeConfig, params)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        for name, value in changes:
            if name == 'action_in':
                self._subscribe_upstream(value)
                self.get_logger().info(f'upstream moves to {value}')
        return SetParametersResult(successful=True)

    @quiet_after_shutdown
    def on_robot_state(self, msg: RobotState) -> None:
        """Keep the state of step (episode, step) until its partners arrive."""
        if msg.robot != self.robot:
            self.get_logger().error(f'robot state of {msg.robot!r}, module is for {self.robot!r}',
                                    throttle_duration_sec=5.0)
            return
        if msg.final:  # the state after an episode's last step: nothing to answer
            self.pairer.close((msg.episode, msg.step))
            return
        key = (msg.episode, msg.step)
        if not self._answer(self.pairer.add_state(key, msg)):
            self._prepare(key)

    @quiet_after_shutdown
    def on_attribute_state(self, msg: Any) -> None:
        """Keep the attribute state of step (episode, step)."""
        key = (msg.episode, msg.step)
        if not self._answer(self.pairer.add_attribute(key, msg)):
            self._prepare(key)

    def _prepare(self, key) -> None:
        """
        Build S_i of a step whose states are there while its upstream action is on its way.

        S_i needs only the states (37 to 74 us for an attribute module here, more than the
        module's forward pass), and they come straight from sim_node while the upstream
        action comes through every module before this one: built now, it is off the chain's
        critical path. The same function of the same messages: the same S_i, bit for bit.
        """
        slot = self.pairer.waiting_for_upstream(key) if self.active else None
        if slot is not None and slot.prepared is None:
            slot.prepared = observation_from_messages(self.kind, slot.state, slot.attribute)

    @quiet_after_shutdown
    def on_upstream_action(self, msg: Action) -> None:
        """Keep the first valid upstream action of a step; log and count any other."""
        slot, line = self.pairer.add_upstream((msg.episode, msg.step), msg.action, msg,
                                              msg.module)
        if line is not None:
            self.get_logger().warning(f'refused upstream action: {line}')
        self._answer(slot)

    # -- compute ---------------------------------------------------------------------------
    def _answer(self, slot) -> bool:
        """Publish the action of a step whose messages are all there; False if ``slot`` is None."""
        if self.pairer.dropped != self._pairer_dropped:
            if self.active:  # a standby (inactive) module pairs and lets go, by design
                self.dropped += self.pairer.dropped - self._pairer_dropped
            self._pairer_dropped = self.pairer.dropped
        if slot is None:
            return False
        if not self.active:
            self.standby = slot  # inactive: pair (warm) but neither compute nor publish
            return True
        state, attr, upstream = slot.state, slot.attribute, slot.upstream
        s_i = slot.prepared if slot.prepared is not None else observation_from_messages(
            self.kind, state, attr)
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
        self.latency.add((out.stamp_ns - state.stamp_ns) * 1e-9)
        return True

    def summary(self) -> str:
        """One line of counters, printed when the node stops."""
        reasons = self.rejections.describe()
        return (f"published={self.counters['published']} dropped={self.dropped} "
                f'rejected={self.rejections.total}' + (f' ({reasons})' if reasons else ''))


def _spin(node: AttributeNode) -> None:
    """Spin on the events executor (autostart already configured and activated the node)."""
    spin_events(node)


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
    return run_node(AttributeNode, 'attribute_node', _spin, args)

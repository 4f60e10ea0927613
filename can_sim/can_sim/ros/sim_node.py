"""
sim_node: one CAN environment as a ROS 2 node.

Each control step k it publishes the robot state (``state/robot``), one topic per attribute
instance (``state/<instance>``, e.g. ``state/obstacle_0``), and, once the action of step k was
applied, the reward terms and flags of that step (``reward``). It subscribes to the final action
of the cascade on ``action`` (remap it to the last module's ``action_out``) and offers the
``reset`` service. All names are node-relative, so a namespace or a remapping moves them.

Two modes:

- ``lockstep``: after publishing the state of step k it waits for an Action with that
  (episode, step), up to ``action_timeout`` s, and steps as soon as it arrives. Runs are exact
  and reproducible: the same seed and modules give the same trajectory.
- ``realtime``: a timer at ``rate_hz`` steps the physics. An action for step k must arrive before
  the tick that follows the state of step k.

A lockstep graph waits for slow subscribers too: every ``max_backlog_steps`` (800) steps
sim_node holds the next step until every reliable subscriber of its topics (a recorder)
acknowledged what it was sent, so that none falls further behind than the 1000 steps a
publisher keeps (``SimNode.held_back``). Realtime never holds.

Time: sim_node publishes ``/clock`` (rosgraph_msgs/Clock) with the simulated time of each step,
in both modes: the control period times the steps taken since the node started, plus one
control period per reset (so that the last state of an episode and the first of the next have
distinct stamps). In lockstep the clock advances only when the physics steps: a slow module
stops time instead of missing it. Every message of step k carries ``header.stamp`` = the time
of step k: that simulated time under ``use_sim_time:=true``, else the wall time at which the
state of step k was published. sim_node's own timers run on the steady clock, never on /clock
(which it drives itself).

When no valid action for the current step is there in time, sim_node applies the fallback
action (``fallback``: ``zero``, the default, applies no force; ``hold`` repeats the last applied
action), sets ``fallback`` and ``fallback_reason`` in that step's StepReward, and counts it.

The scene, for RViz and Foxglove (frame ``world``, stamped as the step's messages), at
``scene_rate_hz`` of simulated time (default: every step in lockstep, 30 a second of wall time in
realtime):
``scene/markers`` (visualization_msgs/MarkerArray: target zone, robot, obstacles with their
radii, the door and its state, the speed limit as text, the force as an arrow),
``scene/joint_states`` (sensor_msgs/JointState, joint names from the MJCF) and the end
effector as ``scene/end_effector_pose`` (geometry_msgs/PoseStamped) and
``scene/end_effector_tf`` (geometry_msgs/TransformStamped, ``world`` -> ``end_effector``).

Simulator control, as the MuJoCo and Gazebo bridges offer it: besides ``reset``, the
std_srvs/Trigger services ``pause``, ``unpause`` and ``step`` (one control step while paused,
in either mode; in lockstep it waits for that step's action, as ever up to ``action_timeout``).
``pause``/``unpause`` set the ``paused`` parameter, so both ways agree.

/diagnostics (1 Hz, component ``simulation``): step rate, fallbacks, rejections by reason,
episodes, the action topic. WARN: a fallback or a rejected action in the last second. ERROR:
more than half of the last second's steps fell back, or no step for a second while running
(started, not paused, not finished: a lockstep graph waiting on a module).

Bad input never reaches the physics: an action of the wrong length, with NaN or inf, or for a
step other than the current one is rejected with a logged reason and counted. The first valid
action of a step is applied, in both modes; a later one for the same step is a counted
duplicate (:class:`can_ros.step_gate.StepGate`). The action subscription keeps every message
and drains its queue at each delivery, so a flood of bad actions is read and counted in full
and does not push the valid one out (issue 14).
"""

import collections
import dataclasses
import math
import time
from typing import Any

from can_msgs.msg import Action, RobotState, StepReward
from can_msgs.srv import Reset
from can_ros.convert import get_interface_class
from can_ros.diagnostics import Diagnostics, ERROR, OK, Report, WARN, worst
from can_ros.node_main import (ACTION_DRAIN_S, action_qos, CONTROL_DEPTH, control_qos,
                               events_executor, quiet_after_shutdown, run_node)
from can_ros.params import check_changes, declare_config, param
from can_ros.publisher_watch import PublisherWatch
from can_ros.stamps import header, steady_clock, time_msg, uses_sim_time, WORLD_FRAME
from can_ros.step_gate import Rejections, StepGate
from can_ros.switchable import SwitchableSubscription
from can_sim.config import default_config
from can_sim.env import make_env
from can_sim.interfaces import ATTRIBUTE_STATES
from can_sim.scene import ARROW, CUBE, CYLINDER, LINE_STRIP, Scene, scene_of, SPHERE, TEXT
from can_sim.task import TaskSpec
from geometry_msgs.msg import Point, PoseStamped, TransformStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

STATE_MESSAGES = {kind: get_interface_class(state.message)
                  for kind, state in ATTRIBUTE_STATES.items()}
"""Message class of each add-on attribute kind's state topic (can_sim.interfaces)."""

WAIT_LOG_PERIOD = 3.0
"""While the first episode waits for the cascade, say what is missing this often, s."""
HOLD_POLL_S = 0.005
"""Lockstep: while a step is held for a subscriber's acknowledgements, look again this often, s."""
NO_WAIT = Duration(seconds=0)
LATE_TICK = 0.25
"""Realtime: a tick later than this fraction of the period re-phases the timer (see on_tick)."""

SPATIAL_KINDS = ('obstacle', 'door')
"""Attribute kinds whose state lies in the world frame (header.frame_id 'world')."""

MARKER_TYPES = {SPHERE: Marker.SPHERE, CYLINDER: Marker.CYLINDER, CUBE: Marker.CUBE,
                LINE_STRIP: Marker.LINE_STRIP, ARROW: Marker.ARROW,
                TEXT: Marker.TEXT_VIEW_FACING}
"""can_sim.scene shape kind -> visualization_msgs/Marker type."""

REALTIME_SCENE_HZ = 30.0
"""Default scene rate in realtime mode, per second of wall time (at rate_hz)."""

END_EFFECTOR_FRAME = 'end_effector'
"""child_frame_id of scene/end_effector_tf."""

CLOCK_TOPIC = '/clock'
"""The simulated clock (absolute, as every use_sim_time subscriber expects it)."""

MODES = ('lockstep', 'realtime')
FALLBACKS = ('zero', 'hold')


@dataclasses.dataclass(frozen=True)
class SimNodeConfig:
    """Parameters of sim_node (see can_sim/config/sim_node.yaml)."""

    task: str = 'point_mass:reach+obstacle'
    """Task string, ROBOT:reach[+KIND]* (docs/core_api.md)."""
    mode: str = 'lockstep'
    """'lockstep' (wait for each action) or 'realtime' (fixed-rate timer)."""
    rate_hz: float = param(50.0, low=0.1, high=10000.0)
    """Control rate in realtime mode, Hz."""
    action_timeout: float = param(5.0, low=0.001, high=3600.0)
    """Lockstep: how long to wait for the action of a step before the fallback, s."""
    fallback: str = 'zero'
    """Fallback action: 'zero' (no force) or 'hold' (repeat the last applied action)."""
    seed: int = param(0, low=0, high=2**63 - 1)
    """Seed of the environment's random generator."""
    random_level: float = param(1.0, low=0.0, high=1.0)
    """Curriculum random level of the episodes' initial states, until a reset request sets
    another."""
    max_episodes: int = param(0, low=0, high=2**31 - 1)
    """Stop after this many episodes (0: run until shut down)."""
    min_subscribers: int = param(1, low=0, high=1000)
    """Start the first episode once state/robot has this many subscribers and action a
    publisher (0: start at once)."""
    start_timeout: float = param(0.0, low=0.0, high=86400.0)
    """Give up waiting for subscribers after this long and start anyway, s (0: wait forever)."""
    start_delay: float = param(0.5, low=0.0, high=3600.0)
    """After the subscribers appeared, wait this long for discovery to settle, s."""
    episode_steps: int = param(0, low=0, high=2**31 - 1)
    """Time limit in control steps (0: the robot's default)."""
    action_topic: str = param('action', topic=True, runtime=True)
    """Topic of the cascade's final action; settable at runtime (the node re-subscribes)."""
    paused: bool = param(False, runtime=True)
    """Hold the simulation between two steps from the start; settable at runtime (e.g. while
    modules are swapped or retrained). An action that arrives while paused is applied on
    resume."""
    scene_rate_hz: float = param(-1.0, low=-1.0, high=1000.0)
    """Rate of the scene topics in simulated time, Hz: -1 for the default (every step in
    lockstep, 30 a second of wall time in realtime, whatever rate_hz), 0 for no scene."""
    max_backlog_steps: int = param(800, low=0, high=CONTROL_DEPTH - 1)
    """Lockstep: after this many steps, hold the next one until every reliable subscriber of
    sim_node's topics (a recorder) acknowledged them all, so that none falls further behind
    than the CONTROL_DEPTH (1000) steps a publisher keeps for it; 0: never hold (see
    ``SimNode.held_back``). Realtime never holds."""

    def __post_init__(self) -> None:
        TaskSpec.parse(self.task)
        if self.mode not in MODES:
            raise ValueError(f'mode {self.mode!r} is not one of {MODES}')
        if self.fallback not in FALLBACKS:
            raise ValueError(f'fallback {self.fallback!r} is not one of {FALLBACKS}')
        if -1.0 < self.scene_rate_hz < 0.0:
            raise ValueError(f'scene_rate_hz must be >= 0 or -1, got {self.scene_rate_hz}')


class SimNode(Node):
    """The simulator: publishes states and rewards, applies the cascade's final action."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sim_node', **kwargs)
        self.config: SimNodeConfig = declare_config(self, SimNodeConfig)
        # Runtime state: the parameters' start values, then what set requests and resets make.
        self.paused: bool = self.config.paused
        self.random_level: float = self.config.random_level
        self.env = self._make_env(self.config.task)
        self.action_dim: int = self.env.action_dim
        self.counters: dict[str, int] = {'steps': 0, 'fallbacks': 0, 'episodes': 0}
        self.rejections = Rejections(time.monotonic)
        self.gate = StepGate(self.action_dim, self.rejections)
        self.last_applied = np.zeros(self.action_dim)
        self.started = False
        self.finished = False
        self.deadline = 0.0
        self.connected_since: float | None = None
        self.wait_started = time.monotonic()
        self.wait_logged = self.wait_started
        self.episode_index = 0
        self.sim_time_stamps = uses_sim_time(self)
        self.dt_ns = int(round(self.env.control_dt * 1e9))
        self.clock_ns = 0
        """The simulated clock: ns since the node started (steps and resets)."""
        self.step_stamp_ns = 0
        """header.stamp of the current step's messages, ns."""
        self.backlog_steps = 0
        """Steps published since every reliable subscriber was last seen to have acknowledged
        all (looked at when it reaches max_backlog_steps): a bound on what one may not have."""
        self.holding_since: float | None = None
        """When the step being held for acknowledgements began to wait (None: not holding)."""
        self.hold_logged = 0.0
        self.holds = 0
        self.held_s = 0.0

        qos = control_qos()
        # rclpy's TimeSource subscribes best effort, keep last 1; a reliable offer matches it
        # and a reliable subscriber (a recorder) too, which the control depth keeps from
        # losing ticks.
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, qos)
        self.robot_pub = self.create_publisher(RobotState, 'state/robot', qos)
        self.attr_pubs: dict[str, Any] = {}
        self._make_attribute_publishers()
        self.reward_pub = self.create_publisher(StepReward, 'reward', qos)
        rate = self.config.scene_rate_hz
        if rate == -1.0 and self.config.mode == 'lockstep':
            self.scene_period_ns = 0
        elif rate == -1.0:
            # REALTIME_SCENE_HZ of wall time: simulated time runs rate_hz * control_dt times
            # as fast (4x at 200 Hz), and 30 Hz of it put a scene on 60 % of the steps.
            self.scene_period_ns = int(round(
                1e9 * self.config.rate_hz * self.env.control_dt / REALTIME_SCENE_HZ))
        else:
            self.scene_period_ns = int(round(1e9 / rate)) if rate else -1
        """Simulated ns between two scenes: 0 every step, -1 never."""
        self.next_scene_ns = 0
        self.pending_scenes: collections.deque = collections.deque()
        """(scene, stamp) built by publish_state, not yet published."""
        if self.scene_period_ns >= 0:
            self.scene_pubs = (self.create_publisher(MarkerArray, 'scene/markers', qos),
                               self.create_publisher(JointState, 'scene/joint_states', qos),
                               self.create_publisher(PoseStamped, 'scene/end_effector_pose',
                                                     qos),
                               self.create_publisher(TransformStamped, 'scene/end_effector_tf',
                                                     qos))
        self.action_sub = SwitchableSubscription(self, Action, self.config.action_topic,
                                                 self.on_action, action_qos(),
                                                 drain=ACTION_DRAIN_S)
        self.publisher_watch = PublisherWatch(self, lambda: self.action_sub.topic_name)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.reset_srv = self.create_service(Reset, 'reset', self.on_reset)
        self.single_step = False
        """A ``step`` call while paused: let exactly the awaited step through."""
        self.control_srvs = [self.create_service(Trigger, name, callback) for name, callback in (
            ('pause', self.on_pause), ('unpause', self.on_unpause), ('step', self.on_step))]
        self.reported = dict(self.counters)
        self.reported_rejections: dict[str, int] = {}
        self.reported_rejected = 0
        self.reported_at = time.monotonic()
        self.last_step_at = time.monotonic()
        self.diagnostics = Diagnostics(self)
        self.diagnostics.add('simulation', self.report)
        self.env.reset(seed=self.config.seed, random_level=self.random_level)
        # Steady-clock timers: under use_sim_time the node's clock follows /clock, which only
        # moves when these timers step the physics.
        steady = steady_clock()
        self.start_timer = self.create_timer(0.05, self.on_start_timer, clock=steady)
        self.scene_timer = self.create_timer(0.0, self.flush_scenes, clock=steady)
        self.scene_timer.cancel()
        self.hold_timer = self.create_timer(HOLD_POLL_S, self.on_hold_timer, clock=steady)
        self.hold_timer.cancel()
        self.period = 1.0 / self.config.rate_hz
        self.late_ticks = 0
        self.stale_ticks = 0
        self.latest_tick = 0.0
        """The latest a tick came, s (realtime)."""
        if self.config.mode == 'realtime':
            self.tick_timer = self.create_timer(self.period, self.on_tick, clock=steady)
            self.tick_due = time.monotonic() + self.period
        else:
            self.tick_timer = self.create_timer(
                min(0.01, self.config.action_timeout / 10), self.on_deadline_check,
                clock=steady)
        self.get_logger().info(
            f'{self.config.task} in {self.config.mode} mode; action on '
            f'{self.action_sub.topic_name}, state on {self.robot_pub.topic_name}')

    def on_set_parameters(self, params: list) -> SetParametersResult:
        """
        Apply ``paused`` and ``action_topic`` (re-subscribe); the rest is read-only.

        Every value is checked first (type, topic name) and a refusal names the parameter and
        the reason; the node keeps running with what it had.
        """
        changes, reason = check_changes(self, SimNodeConfig, params)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        for name, value in changes:
            if name == 'paused':
                self.paused = value
                if not value:
                    self._resume()
                self.get_logger().info('paused' if value else 'resumed')
            elif name == 'action_topic':
                self.action_sub.switch(value)
                self.config = dataclasses.replace(self.config, action_topic=value)
                self.get_logger().info(f'action subscription moves to {value}')
        return SetParametersResult(successful=True)

    # -- environment -------------------------------------------------------------------------
    def _make_env(self, task: str):
        config = None
        if self.config.episode_steps:
            spec = TaskSpec.parse(task)
            config = dataclasses.replace(default_config(spec.robot),
                                         episode_steps=self.config.episode_steps)
        return make_env(task, num_envs=1, config=config)

    def _make_attribute_publishers(self) -> None:
        for instance in self.env.instances[1:]:
            if instance not in self.attr_pubs:
                kind = self.env.spec.kind_of(instance)
                self.attr_pubs[instance] = self.create_publisher(
                    STATE_MESSAGES[kind], f'state/{instance}', control_qos())

    @property
    def episode(self) -> int:
        """Index of the current episode since the node started (sim_node numbers episodes)."""
        return self.episode_index

    @property
    def step_index(self) -> int:
        """Control step within the current episode."""
        return int(self.env.step_count[0])

    # -- start ---------------------------------------------------------------------------------
    def on_start_timer(self) -> None:
        """Begin the first episode once the cascade is connected (or the wait timed out)."""
        if self.started:
            return
        now = time.monotonic()
        subscribers = self.robot_pub.get_subscription_count()
        publishers = self.count_publishers(self.action_sub.topic_name)
        connected = (subscribers >= self.config.min_subscribers
                     and (self.config.min_subscribers == 0 or publishers >= 1))
        if not connected and now - self.wait_logged >= WAIT_LOG_PERIOD:
            self.wait_logged = now
            self.get_logger().info(
                f'waiting {now - self.wait_started:.0f} s for the cascade: '
                f'{subscribers} of {self.config.min_subscribers} subscribers on '
                f'{self.robot_pub.topic_name} (min_subscribers), {publishers} of 1 publisher '
                f'on {self.action_sub.topic_name}'
                + (f'; starting anyway after {self.config.start_timeout} s'
                   if self.config.start_timeout > 0 else ''))
        if connected:
            if self.connected_since is None:
                self.connected_since = now
            if now - self.connected_since < self.config.start_delay:
                return
        elif self.config.start_timeout > 0 and now - self.wait_started > self.config.start_timeout:
            self.get_logger().warning(
                f'no cascade connected after {self.config.start_timeout} s: starting anyway')
        else:
            self.connected_since = None
            return
        self.started = True
        self.last_step_at = now
        self.start_timer.cancel()
        self._restart_period()
        self.publish_state()

    # -- control loop --------------------------------------------------------------------------
    def publish_state(self, final: bool = False) -> None:
        """
        Publish the robot and attribute states of the current step and await its action.

        With ``final`` the states are those reached by the episode's last step: published for
        the logs (s' of the last transition), with no action awaited.
        """
        self.backlog_steps += 1
        self.clock_pub.publish(Clock(clock=time_msg(self.clock_ns)))
        stamp = time.time_ns()
        self.step_stamp_ns = self.clock_ns if self.sim_time_stamps else stamp
        fields = self.env.robot_record().to_single(0)
        fields['episode'] = self.episode
        self.robot_pub.publish(RobotState(
            header=header(self.step_stamp_ns, WORLD_FRAME), stamp_ns=stamp, final=final,
            **fields))
        for instance, pub in self.attr_pubs.items():
            if instance not in self.env.instances:
                continue
            rec = self.env.attribute_record(instance).to_single(0)
            rec['episode'] = self.episode
            frame = WORLD_FRAME if self.env.spec.kind_of(instance) in SPATIAL_KINDS else ''
            pub.publish(pub.msg_type(header=header(self.step_stamp_ns, frame), stamp_ns=stamp,
                                     **rec))
        if self.scene_period_ns >= 0 and self.clock_ns >= self.next_scene_ns \
                and self.scene_wanted():
            # Built now (the env moves on), published once the executor is free: the states
            # go out first, and in a composed process (can_ros.intra) the modules are handed
            # them before the ~1 ms of marker building.
            self.pending_scenes.append((scene_of(self.env, 0), self.step_stamp_ns))
            self.scene_timer.reset()
            self.next_scene_ns = max(self.next_scene_ns + self.scene_period_ns, self.clock_ns) \
                if self.scene_period_ns else 0
        if final:
            return
        self.gate.await_step((self.episode, self.step_index))
        self.deadline = time.monotonic() + self.config.action_timeout

    def scene_wanted(self) -> bool:
        """
        Whether a scene topic has a subscriber (rviz, a recorder, an in-process node).

        Building a scene costs ~1 ms of markers a step (profiled: a quarter of a composed
        5-module lockstep step), spent on the control thread; with no one listening it is not
        built (the first subscriber gets the next one due).
        """
        return any(pub.get_subscription_count() > 0 for pub in self.scene_pubs)

    def flush_scenes(self) -> None:
        """Publish the scenes built since the last flush, in order (the scene timer)."""
        self.scene_timer.cancel()
        while self.pending_scenes:
            self.publish_scene(*self.pending_scenes.popleft())

    def publish_scene(self, scene: Scene, stamp_ns: int) -> None:
        """Publish markers, joint state and end-effector pose of the step stamped ``stamp_ns``."""
        markers_pub, joints_pub, pose_pub, tf_pub = self.scene_pubs
        stamped = header(stamp_ns, WORLD_FRAME)
        # DELETEALL first: instances a reset removed disappear; the rest is drawn again.
        markers = [Marker(header=stamped, action=Marker.DELETEALL)]
        for shape in scene.shapes:
            marker = Marker(header=stamped, ns=shape.namespace, id=shape.index,
                            type=MARKER_TYPES[shape.kind], action=Marker.ADD, text=shape.text,
                            color=ColorRGBA(r=shape.rgba[0], g=shape.rgba[1], b=shape.rgba[2],
                                            a=shape.rgba[3]),
                            points=[Point(x=p[0], y=p[1], z=p[2]) for p in shape.points])
            marker.pose.position = Point(x=shape.position[0], y=shape.position[1],
                                         z=shape.position[2])
            marker.pose.orientation.w = 1.0
            marker.scale.x, marker.scale.y, marker.scale.z = shape.scale
            markers.append(marker)
        markers_pub.publish(MarkerArray(markers=markers))
        joints_pub.publish(JointState(
            header=header(stamp_ns), name=list(scene.joint_names),
            position=list(scene.joint_positions), velocity=list(scene.joint_velocities)))
        x, y, z = scene.end_effector
        qz, qw = math.sin(scene.end_effector_yaw / 2), math.cos(scene.end_effector_yaw / 2)
        pose = PoseStamped(header=stamped)
        pose.pose.position = Point(x=x, y=y, z=z)
        pose.pose.orientation.z, pose.pose.orientation.w = qz, qw
        pose_pub.publish(pose)
        tf = TransformStamped(header=stamped, child_frame_id=END_EFFECTOR_FRAME)
        tf.transform.translation.x, tf.transform.translation.y = x, y
        tf.transform.translation.z = z
        tf.transform.rotation.z, tf.transform.rotation.w = qz, qw
        tf_pub.publish(tf)

    @quiet_after_shutdown
    def on_action(self, msg: Action) -> None:
        """Judge an incoming action; in lockstep, step at once when it wins the awaited step."""
        if self.finished:
            return
        won, line = self.gate.offer(msg.episode, msg.step, msg.action, msg.module)
        if line is not None:
            self.get_logger().warning(f'rejected action: {line}')
        if won and self.config.mode == 'lockstep' and (not self.paused or self.single_step):
            self.advance()

    def on_deadline_check(self) -> None:
        """Lockstep: apply the fallback when the awaited action is late."""
        if self.paused and not self.single_step:
            return
        if self.gate.awaiting is not None and not self.finished \
                and time.monotonic() > self.deadline:
            self.advance()

    def _resume(self) -> None:
        """Leave the pause: the deadline restarts; a lockstep action already there is applied."""
        self.deadline = time.monotonic() + self.config.action_timeout
        self.last_step_at = time.monotonic()
        if self.config.mode == 'lockstep' and self.gate.winner is not None \
                and not self.finished:
            self.advance()

    def _restart_period(self) -> None:
        """Realtime: a state published off the grid (first, after a reset) gets a whole period."""
        if self.config.mode == 'realtime':
            self.tick_timer.reset()
            self.tick_due = time.monotonic() + self.period

    @quiet_after_shutdown
    def on_tick(self) -> None:
        """
        Realtime: step with the action that won this step, or the fallback.

        A late tick (the process was held up, by the machine or a long callback) re-phases the
        timer to now. An rcl timer keeps its grid: it drops the ticks it missed, but the next
        one comes early, here 4.5 ms after a tick that was 45 ms late at 100 Hz, and the step
        published at the late tick would get half a period for its chain, so that one late
        step made the next one late too. Re-phased, every state has a whole period for its
        action: a late step falls back once, and the steps after it are on time. The cost is
        a rate that slips by the lateness (counted: ``late_ticks`` in the summary).

        A tick that comes more than that fraction of a period *before* it is due is one the
        executor queued before the re-phasing (seen under load: a second tick 2.8 ms after
        the late one, at 20 Hz); it is dropped, not stepped, so a hold-up never gives two
        steps in a burst (counted: ``stale_ticks``).
        """
        now = time.monotonic()
        lateness = now - self.tick_due
        if lateness < -LATE_TICK * self.period:
            self.stale_ticks += 1
            return
        if lateness > LATE_TICK * self.period:
            self.tick_timer.reset()
            self.tick_due = now + self.period
            self.late_ticks += 1
            self.latest_tick = max(self.latest_tick, lateness)
        else:
            self.tick_due += self.period
        if self.gate.awaiting is None or self.finished or self.paused:
            return
        if self.gate.winner is None:
            # After a hold-up of this process (its own GC, the machine) the action of the
            # step can have arrived in time and still wait in the queue behind this overdue
            # tick: take it before falling back (14 of 14 fallbacks at 200 Hz came at late
            # ticks before this).
            self.action_sub.take_queued()
        self.advance()

    def advance(self) -> None:
        """Integrate the awaited step (its winning action or the fallback), publish, go on."""
        episode, step = self.gate.awaiting
        last = self.gate.last_reason
        action = self.gate.take()
        self.single_step = False
        self.last_step_at = time.monotonic()
        reason = ''
        if action is not None:
            action = np.asarray(action, dtype=np.float64)
        else:
            reason = f'rejected: {last}' if last else 'timeout'
            self.counters['fallbacks'] += 1
            action = np.zeros(self.action_dim) if self.config.fallback == 'zero' \
                else self.last_applied.copy()
            self.get_logger().warning(
                f'episode {episode} step {step}: fallback ({self.config.fallback}), {reason}',
                throttle_duration_sec=1.0)
        result = self.env.step(action[None, :])
        self.clock_ns += self.dt_ns
        self.last_applied = result.applied_action[0].copy()
        self.counters['steps'] += 1
        self.reward_pub.publish(StepReward(
            header=header(self.step_stamp_ns), episode=episode, step=step,
            stamp_ns=time.time_ns(),
            sim_time=float(self.env.sim_time[0]), terms=list(self.env.term_names),
            rewards=result.terms[0].tolist(), total=float(result.reward[0]),
            terminated=bool(result.terminated[0]), truncated=bool(result.truncated[0]),
            success=bool(result.success[0]), random_level=float(self.env.random_level[0]),
            applied_action=self.last_applied.tolist(), fallback=bool(reason),
            fallback_reason=reason))
        if result.terminated[0] or result.truncated[0]:
            self.publish_state(final=True)
            self.counters['episodes'] += 1
            outcome = 'success' if result.success[0] else (
                'truncated' if result.truncated[0] else 'terminated')
            self.get_logger().info(f'episode {episode} ended after {step + 1} steps: {outcome}')
            if self.config.max_episodes and self.counters['episodes'] >= self.config.max_episodes:
                self.finished = True
                return
            self.env.reset_envs(np.ones(1, bool), self.random_level)
            self.episode_index += 1
            self.clock_ns += self.dt_ns
        if self.held_back():
            self.holding_since = self.hold_logged = time.monotonic()
            self.holds += 1
            self.hold_timer.reset()
            return
        self.publish_state()

    # -- flow control to slow subscribers (lockstep) -------------------------------------------
    def acknowledging_publishers(self) -> list:
        """Return sim_node's reliable publishers of a step (the scene's when it has one)."""
        scene = list(self.scene_pubs) if self.scene_period_ns >= 0 else []
        return [self.robot_pub, self.reward_pub, *self.attr_pubs.values(), self.clock_pub,
                *scene]

    def held_back(self) -> bool:
        """
        Whether to hold the next step: ``max_backlog_steps`` went out unacknowledged.

        A reliable writer keeps the last CONTROL_DEPTH messages for a subscriber that has not
        acknowledged them; a subscriber stopped longer (a recorder held up by the machine or a
        debugger) lost the excess before. Holding the lockstep graph keeps it within the depth:
        once every reliable subscriber acknowledged all, or left the graph (its participant's
        lease expired), the step goes out and the count restarts. Only then is it asked: a
        ``Publisher.wait_for_all_acked`` with no wait takes ~0.1 ms of a writer that is not
        acknowledged (measured, Fast DDS), and a writer publishing every step is nearly never
        all acknowledged, since a reader acknowledges at the writer's heartbeat. So a running
        graph holds every ``max_backlog_steps`` steps until its writers' next heartbeats: up to
        50 ms under the stack's Fast DDS profile (can_ros.dds_profile; 3 s under Fast DDS's
        default, where 0 is the better setting). Never in realtime mode.
        """
        limit = self.config.max_backlog_steps
        if not limit or self.config.mode != 'lockstep' or self.backlog_steps < limit:
            return False
        if all(pub.wait_for_all_acked(NO_WAIT) for pub in self.acknowledging_publishers()):
            self.backlog_steps = 0
            return False
        return True

    def on_hold_timer(self) -> None:
        """Publish the held step once its subscribers have acknowledged (the hold timer)."""
        if self.holding_since is None or self.finished:
            self.hold_timer.cancel()
            return
        now = time.monotonic()
        if self.held_back():
            if now - self.hold_logged >= WAIT_LOG_PERIOD:
                self.hold_logged = now
                late = [pub.topic_name for pub in self.acknowledging_publishers()
                        if not pub.wait_for_all_acked(NO_WAIT)]
                self.get_logger().warning(
                    f'holding {self._where()} for {now - self.holding_since:.0f} s: a reliable '
                    f'subscriber has not acknowledged the last {self.backlog_steps} steps of '
                    f'{", ".join(late)} (max_backlog_steps {self.config.max_backlog_steps}; '
                    'a recorder held up?)')
            return
        self.end_hold(now)
        self.publish_state()

    def end_hold(self, now: float) -> None:
        """Leave a hold (acknowledged, or a reset publishes a new episode's state itself)."""
        if self.holding_since is None:
            return
        self.held_s += now - self.holding_since
        self.holding_since = None
        self.hold_timer.cancel()
        self.last_step_at = now

    # -- simulator control -------------------------------------------------------------------
    def on_pause(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Hold the simulation between two steps (sets the ``paused`` parameter)."""
        self.set_parameters([Parameter('paused', value=True)])
        response.success = True
        response.message = f'paused at {self._where()}'
        return response

    def on_unpause(self, request: Trigger.Request,
                   response: Trigger.Response) -> Trigger.Response:
        """Resume the simulation (clears the ``paused`` parameter)."""
        self.set_parameters([Parameter('paused', value=False)])
        response.success = True
        response.message = f'running from {self._where()}'
        return response

    def on_step(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """
        Take one control step while paused.

        Realtime: at once, with the action that arrived for the step or the fallback.
        Lockstep: at once when the step's action is already here, else as soon as it arrives
        (or the fallback after ``action_timeout``).
        """
        if not self.paused:
            response.success = False
            response.message = 'not paused: call pause first (step takes one step while paused)'
            return response
        if self.gate.awaiting is None or self.finished:
            response.success = False
            response.message = ('finished' if self.finished else
                                'holding: a subscriber has not acknowledged the last steps'
                                if self.holding_since is not None else
                                'not started: the cascade is not connected yet')
            return response
        where = self._where()
        if self.config.mode == 'realtime' or self.gate.winner is not None:
            self.advance()
            response.message = f'stepped {where}'
        else:
            self.single_step = True
            self.deadline = time.monotonic() + self.config.action_timeout
            response.message = f'{where} steps when its action arrives'
        response.success = True
        return response

    def _where(self) -> str:
        return f'episode {self.episode} step {self.step_index}'

    # -- diagnostics ---------------------------------------------------------------------------
    def report(self) -> Report:
        """Report the step rate, fallbacks, rejections by reason and episodes (see module doc)."""
        now = time.monotonic()
        elapsed = max(now - self.reported_at, 1e-9)
        delta = {k: v - self.reported[k] for k, v in self.counters.items()}
        delta['rejected'] = self.rejections.total - self.reported_rejected
        new_rejections = {k: v - self.reported_rejections.get(k, 0)
                          for k, v in self.rejections.by_reason.items()}
        self.reported, self.reported_at = dict(self.counters), now
        self.reported_rejections = dict(self.rejections.by_reason)
        self.reported_rejected = self.rejections.total
        values = {'mode': self.config.mode, 'paused': self.paused,
                  'episode': self.episode, 'step': self.step_index,
                  'episodes': self.counters['episodes'], 'steps': self.counters['steps'],
                  'step rate hz': round(delta['steps'] / elapsed, 2),
                  'fallbacks': self.counters['fallbacks'],
                  'fallbacks last s': delta['fallbacks'],
                  'rejected': self.rejections.total,
                  'late ticks': self.late_ticks,
                  'holds': self.holds, 'held s': round(self.held_s, 3),
                  'sim time s': self.clock_ns / 1e9,
                  'action topic': self.action_sub.topic_name,
                  'switching from': self.action_sub.previous_topic_name}
        values.update({f'rejected: {k}': v
                       for k, v in sorted(self.rejections.by_reason.items())})
        values.update(self.publisher_watch.values)
        checks = [(OK, 'ok')]
        running = self.started and not self.finished and not self.paused
        if delta['fallbacks'] * 2 > delta['steps'] > 0:
            checks.append((ERROR, f"{delta['fallbacks']} of {delta['steps']} steps fell back "
                                  'in the last second'))
        elif delta['fallbacks']:
            checks.append((WARN, f"{delta['fallbacks']} fallbacks in the last second"))
        if running and self.holding_since is not None and now - self.holding_since > 1.0:
            checks.append((ERROR, f'no step for {now - self.holding_since:.1f} s: holding '
                                  f'{self._where()} until a reliable subscriber acknowledges '
                                  f'the last {self.backlog_steps} steps (max_backlog_steps)'))
        elif running and now - self.last_step_at > 1.0:
            checks.append((ERROR, f'no step for {now - self.last_step_at:.1f} s: waiting for '
                                  f'the action of {self._where()}'))
        if delta['rejected']:
            reasons = ', '.join(f'{k}: {v}' for k, v in sorted(new_rejections.items()) if v)
            checks.append((WARN, f"{delta['rejected']} actions rejected in the last second "
                                 f'({reasons})'))
        level, message = worst(*checks)
        if level == OK:
            message = ('finished' if self.finished else 'paused' if self.paused
                       else 'running' if self.started else 'waiting for the cascade to connect')
        return Report(level, message, values)

    # -- reset service -------------------------------------------------------------------------
    def on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        """Start a new episode, optionally reseeded, at another level or with other attributes."""
        level = self.random_level if request.random_level < 0 else request.random_level
        if not 0.0 <= level <= 1.0 or not math.isfinite(level):
            response.success = False
            response.message = f'random_level must be in [0, 1], got {request.random_level}'
            return response
        task = self.config.task
        if request.attributes:
            configured = list(TaskSpec.parse(self.config.task).kinds)
            for kind in request.attributes:
                if kind not in configured:
                    response.success = False
                    response.message = (f'attribute {kind!r} is not in the configured task '
                                        f'{self.config.task} (or asked for too many times)')
                    return response
                configured.remove(kind)
            task = str(TaskSpec(TaskSpec.parse(task).robot, tuple(request.attributes)))
        if task != str(self.env.spec):
            self.env = self._make_env(task)
            self._make_attribute_publishers()
        if request.seed >= 0:
            self.env.reset(seed=int(request.seed), random_level=level)
        else:
            self.env.reset_envs(np.ones(1, bool), level)
        self.episode_index += 1
        self.clock_ns += self.dt_ns
        self.random_level = level
        response.success = True
        response.episode = self.episode
        response.task = str(self.env.spec)
        response.message = f'episode {self.episode} of {response.task} at level {level}'
        if self.started:
            self.end_hold(time.monotonic())
            self._restart_period()
            self.publish_state()
        return response

    def diagnostic_values(self) -> dict[str, str]:
        """Counters as key/value strings (for a DiagnosticStatus): steps, refusals, publishers."""
        values = {k: str(v) for k, v in self.counters.items()}
        values['rejected'] = str(self.rejections.total)
        if self.config.mode == 'realtime':
            values['late ticks'] = str(self.late_ticks)
        values.update({f'rejected {k}': str(v) for k, v in self.rejections.by_reason.items()})
        values.update(self.publisher_watch.values)
        return values

    def summary(self) -> str:
        """One line of counters, printed when the node stops."""
        reasons = self.rejections.describe()
        return (f"steps={self.counters['steps']} episodes={self.counters['episodes']} "
                f"fallbacks={self.counters['fallbacks']} rejected={self.rejections.total}"
                + (f' ({reasons})' if reasons else '')
                + (f' late_ticks={self.late_ticks} (latest {1e3 * self.latest_tick:.1f} ms)'
                   f' stale_ticks={self.stale_ticks}'
                   if self.config.mode == 'realtime' else
                   f' holds={self.holds} (held {self.held_s:.2f} s)'))


def _spin_until_finished(node: SimNode) -> None:
    executor = events_executor(node)
    while rclpy.ok() and not node.finished:
        executor.spin_once(timeout_sec=0.1)
    node.flush_scenes()
    # The last episode's final state and reward were just published: let every reliable
    # subscriber (a recorder) acknowledge them before the node goes away (else a loaded
    # machine loses them at exit).
    deadline = time.monotonic() + 2.0
    for publisher in node.acknowledging_publishers():
        left = deadline - time.monotonic()
        if not rclpy.ok() or left <= 0 or not publisher.wait_for_all_acked(Duration(seconds=left)):
            break


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run can_sim sim_node``."""
    return run_node(SimNode, 'sim_node', _spin_until_finished, args)

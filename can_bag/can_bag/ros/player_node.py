r"""
player: replay a bag on its topics with the recorded timing (a thin shell over BagReader).

    ros2 run can_bag player --ros-args -p bag:=bags/run1
    ros2 run can_bag player --ros-args -p bag:=bags/run1 -p rate:=2.0 -p start_offset:=1.5 \
        -p "topics:=[/can/action]" -p "remap:=['/can/action:=/replay/action']" -p loop:=true

ROS parameters:

* ``bag`` (string, required): a bag directory or one ``.mcap`` file. Our bags, rosbag2's, and
  truncated ones (what is complete is played, with a warning) all play.
* ``rate`` (default 1.0): speed factor; 2.0 plays twice as fast.
* ``start_offset`` (s, default 0): skip the first seconds of the bag.
* ``topics`` (string list, default all): the topics to play.
* ``remap`` (string list of ``from:=to``, default none): publish bag topic ``from`` on ``to``.
  Quote each rule inside the list, as above: rcl reads the value as YAML, where an unquoted
  ``:`` inside ``[...]`` does not parse.
  Standard ROS remapping works as well, since the player creates its publishers with the bag's
  (absolute) names: ``--ros-args -r /can/action:=/replay/action`` does the same. ``remap`` is
  applied first.
* ``loop`` (bool, default false): start again after the last message, until stopped.
* ``wait_subscribers`` (int, default 0) and ``wait_timeout`` (s, default 10): before playing,
  wait until every publisher has that many matched subscriptions (exit code 1 on timeout), so
  that a subscriber started together with the player misses nothing.

* ``exclude`` (regex): leave out topics whose name matches (``--exclude``).
* ``clock`` (Hz, default 0: off): publish the bag time as rosgraph_msgs/Clock on ``/clock`` at
  this rate and with every message (``ros2 bag play --clock``), so nodes with
  ``use_sim_time:=true`` run on the recorded time. A recorded ``/clock`` (sim_node's) is then
  not played, so that /clock has one publisher.
* ``start_paused`` (bool): wait for ``~/resume`` (or ``~/play_next``) before the first message.
* ``playback_duration`` (s, default 0: all): play only this long a stretch of the bag;
  ``playback_until`` (ns since the epoch, default 0: none): stop before this log time.
* Services (std_srvs/Trigger; rosbag2_interfaces is not in the installed wheels):
  ``~/pause``, ``~/resume``, ``~/toggle_paused``, ``~/play_next`` (publish the next message
  now, while paused), ``~/is_paused``. ``set_rate`` is the runtime parameter ``rate``
  (``param_set player rate 2.0``) and ``seek`` the runtime parameter ``seek`` (s from the
  bag's start): neither has a std_srvs type.
* ``progress_interval`` (s, default 5, 0: off): a line ``playing: bag time T s (P %), R msg/s``.

Messages are published as the bytes the bag holds (``Publisher.publish(bytes)``, rclpy's
``publish_raw``), never deserialized; the publisher still needs the type's Python class, so a
topic whose type is not installed (e.g. the fixtures' ``test_msgs``) is skipped with a warning.
Each publisher offers the reliability and durability its topic's publishers offered when
recorded, where they agreed (:func:`can_bag.qos.adapt_offer_to_recorded`). The send
time of a replayed message is the replay time: rclpy cannot set a source timestamp.

A topic recorded under another definition of its type than the one installed now (its type
hash differs, e.g. a bag recorded before the step messages gained a ``std_msgs/Header``) is
decoded with the definition the bag stores and published as the installed type, field by
field (:mod:`can_bag.upgrade`; a header the old messages lacked is filled from ``stamp_ns``).
"""

import dataclasses
import re
import sys
import time
from typing import Callable, Iterator, Optional
import warnings

from can_bag import BagError, BagMessage, BagReader, open_bag, parse_remaps
from can_bag.definitions import type_hash
from can_bag.qos import adapt_offer_to_recorded
from can_bag.ros.qos import to_rclpy
from can_bag.upgrade import decoder_for, DefinitionError, to_plain, upgrade_values
from can_ros.convert import dict_to_message, get_interface_class, MessageTypeError
from can_ros.node_main import init_ros
from can_ros.params import declare_config, param
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger


@dataclasses.dataclass(frozen=True)
class PlayerConfig:
    """The player's parameters, read once at start (``rate`` and ``seek`` also at runtime)."""

    bag: str = ''
    """Bag directory or MCAP file (required)."""
    rate: float = param(1.0, runtime=True, low=0.001, high=1000.0)
    """Speed factor; settable while playing (rosbag2's set_rate)."""
    start_offset: float = param(0.0, low=0.0, high=1e9)
    """Seconds of the bag to skip, from its first message."""
    topics: tuple[str, ...] = ()
    """Topics to play; empty: all."""
    remap: tuple[str, ...] = ()
    """'bag_topic:=published_topic' entries."""
    loop: bool = False
    """Play again and again until stopped."""
    wait_subscribers: int = param(0, low=0, high=1000)
    """Matched subscriptions each publisher waits for before playback."""
    wait_timeout: float = param(10.0, low=0.0, high=86400.0)
    """How long to wait for them, s."""
    delay: float = param(0.0, low=0.0, high=3600.0)
    """Wait this long after the subscribers matched before the first message, s (rosbag2's
    --delay): DDS discovery completes on the subscriber's side a little after the publisher's."""
    exclude: str = ''
    """Leave out topics whose name matches this regex."""
    clock: float = param(0.0, low=0.0, high=10000.0)
    """Publish /clock at this rate, Hz (and with each message); 0: no clock."""
    start_paused: bool = False
    """Wait for resume before the first message."""
    playback_duration: float = param(0.0, low=0.0, high=1e12)
    """Play this many seconds of the bag; 0: all."""
    playback_until: int = param(0, low=0, high=2**62)
    """Stop before this log time, ns since the epoch; 0: no limit."""
    progress_interval: float = param(5.0, low=0.0, high=3600.0)
    """Period of the progress line, s; 0: none."""
    seek: float = param(-1.0, runtime=True, low=-1.0, high=1e12)
    """Set at runtime: jump to this many s from the bag's start (rosbag2's seek)."""

    @property
    def remaps(self) -> dict[str, str]:
        """Bag topic -> published topic."""
        return parse_remaps(self.remap)


class Player(Node):
    """Publishers for the bag's topics, and the replay loop that feeds them."""

    def __init__(self) -> None:
        super().__init__('player')
        config = declare_config(self, PlayerConfig)
        self.config = dataclasses.replace(
            config, topics=tuple(t if t.startswith('/') else '/' + t for t in config.topics))
        try:
            re.compile(self.config.exclude)
        except re.error as exc:
            raise ValueError(f"parameter 'exclude': {self.config.exclude!r} is not a regex: "
                             f'{exc}') from None
        if not self.config.bag:
            raise ValueError("parameter 'bag' is required, e.g. -p bag:=bags/run1")
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # the reader's warnings go to the node's log
            self.reader: BagReader = open_bag(self.config.bag)
        for line in self.reader.warnings:
            self.get_logger().warning(line)
        # Damage found while playing (a chunk whose CRC differs) is logged as it is met.
        self.reader.on_warning = self.get_logger().warning
        self.publishers_by_topic: dict[str, Publisher] = {}
        self.converters: dict[str, Callable[[bytes], object]] = {}
        remaps = self.config.remaps
        counts = self.reader.message_counts
        for name, topic in self.reader.topics.items():
            if self.config.topics and name not in self.config.topics:
                continue
            if self.config.exclude and re.search(self.config.exclude, name):
                continue
            if self.config.clock > 0 and remaps.get(name, name) == '/clock':
                # The player publishes /clock itself: the recorded one would run it twice.
                self.get_logger().info(f'not playing {name}: clock > 0 publishes /clock')
                continue
            try:
                msg_class = get_interface_class(topic.type_name)
            except MessageTypeError as exc:
                self.get_logger().warning(f'skipping {name} ({counts[name]} messages): {exc}')
                continue
            recorded_hash = topic.type_description_hash
            installed_hash = type_hash(topic.type_name)
            if recorded_hash and installed_hash and recorded_hash != installed_hash:
                try:
                    self.converters[name] = self._converter(name, topic.type_name, msg_class)
                except DefinitionError as exc:
                    self.get_logger().warning(f'skipping {name} ({counts[name]} messages): '
                                              f'recorded with another definition and {exc}')
                    continue
            qos = to_rclpy(adapt_offer_to_recorded(topic.offered_qos_profiles))
            self.publishers_by_topic[name] = self.create_publisher(
                msg_class, remaps.get(name, name), qos)
        missing = set(self.config.topics) - set(self.reader.topics)
        if missing:
            self.get_logger().warning(f'not in the bag: {", ".join(sorted(missing))}')
        self.published = 0
        self.paused = self.config.start_paused
        self.rate = self.config.rate
        self.step_requests = 0
        self.seek_to: Optional[float] = None
        self.clock_pub = (self.create_publisher(Clock, '/clock', 10)
                          if self.config.clock > 0 else None)
        for name, callback in (('~/pause', self.on_pause), ('~/resume', self.on_resume),
                               ('~/toggle_paused', self.on_toggle_paused),
                               ('~/play_next', self.on_play_next),
                               ('~/is_paused', self.on_is_paused)):
            self.create_service(Trigger, name, callback)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        info = self.reader.info
        self.first_ns = info.starting_time_ns
        self.last_ns = info.starting_time_ns + info.duration_ns
        self.bag_ns = self.first_ns  # the bag time of the playback position

    # --- services and runtime parameters ------------------------------------------------------
    def _answer(self, response: Trigger.Response, text: str) -> Trigger.Response:
        response.success = True
        response.message = text
        return response

    def on_pause(self, request, response):
        """Pause the playback where it is."""
        self.paused = True
        return self._answer(response, 'paused')

    def on_resume(self, request, response):
        """Resume the playback."""
        self.paused = False
        return self._answer(response, 'playing')

    def on_toggle_paused(self, request, response):
        """Pause when playing, resume when paused."""
        return (self.on_resume if self.paused else self.on_pause)(request, response)

    def on_play_next(self, request, response):
        """While paused, publish the next message at once."""
        if not self.paused:
            response.success = False
            response.message = 'play_next works while paused'
            return response
        self.step_requests += 1
        return self._answer(response, 'next message')

    def on_is_paused(self, request, response):
        """Say whether the playback is paused ('paused' or 'playing')."""
        return self._answer(response, 'paused' if self.paused else 'playing')

    def on_set_parameters(self, params: list) -> SetParametersResult:
        """``rate`` (set_rate) and ``seek`` (s from the bag start) at runtime."""
        for parameter in params:
            if parameter.name == 'rate':
                if not isinstance(parameter.value, float) or not parameter.value > 0:
                    return SetParametersResult(successful=False, reason='rate must be > 0')
                self.rate = parameter.value
            elif parameter.name == 'seek':
                if not isinstance(parameter.value, float) or parameter.value < 0:
                    return SetParametersResult(successful=False,
                                               reason='seek is s from the bag start, >= 0')
                self.seek_to = parameter.value
        return SetParametersResult(successful=True)

    # --- playback ----------------------------------------------------------------------------

    def _converter(self, topic: str, type_name: str, msg_class: type) -> Callable:
        """Return bytes -> installed message, decoding with the bag's definition."""
        decode = decoder_for(self.reader.definitions[type_name])
        fields = msg_class.get_fields_and_field_types()
        logged = []

        def convert(data: bytes) -> object:
            values, missing = upgrade_values(type_name, to_plain(decode(data)), fields)
            if not logged:
                logged.append(True)
                self.get_logger().info(
                    f'{topic}: recorded with an older definition of {type_name}; converting'
                    + (f' (left at their defaults: {", ".join(sorted(missing))})'
                       if missing else ''))
            return dict_to_message(msg_class, values)

        return convert

    def wait_for_subscribers(self) -> bool:
        """Spin until each publisher has ``wait_subscribers`` matches, or the timeout passes."""
        deadline = time.monotonic() + self.config.wait_timeout
        while any(p.get_subscription_count() < self.config.wait_subscribers
                  for p in self.publishers_by_topic.values()):
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(self, timeout_sec=0.05)
        return True

    def publish(self, message: BagMessage) -> None:
        """Publish one recorded message's bytes on its (remapped) topic."""
        self.bag_ns = message.log_time_ns
        self._publish_clock()
        convert = self.converters.get(message.topic)
        self.publishers_by_topic[message.topic].publish(
            message.data if convert is None else convert(message.data))
        self.published += 1

    def _publish_clock(self) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=Time(nanoseconds=self.bag_ns).to_msg()))

    def _end_ns(self) -> Optional[int]:
        ends = []
        if self.config.playback_duration > 0:
            ends.append(self.first_ns + int((self.config.start_offset
                                             + self.config.playback_duration) * 1e9))
        if self.config.playback_until > 0:
            ends.append(self.config.playback_until)
        return min(ends) if ends else None

    def _messages(self, from_ns: int) -> Iterator[BagMessage]:
        return self.reader.messages(topics=tuple(self.publishers_by_topic), start_ns=from_ns,
                                    end_ns=self._end_ns())

    def play_once(self) -> None:
        """
        Play the bag once, each message at its original spacing scaled by the rate.

        The schedule is anchored at (wall time, bag time) and re-anchored whenever the rate
        changes, the playback pauses or resumes, or a seek moves the position.
        """
        start_ns = self.first_ns + int(round(self.config.start_offset * 1e9))
        stream = self._messages(start_ns)
        # The first read (index, first chunk) happens before the schedule starts: taken after
        # it, its time made the first messages late, and they went out in a burst.
        message = next(stream, None)
        anchor_wall, anchor_bag, anchor_rate = time.monotonic(), start_ns, self.rate
        self.bag_ns = start_ns
        clock_period = 1.0 / self.config.clock if self.config.clock > 0 else None
        next_clock = time.monotonic()
        progress_period = self.config.progress_interval
        next_progress = time.monotonic() + progress_period
        progress_count = 0
        while message is not None and rclpy.ok():
            now = time.monotonic()
            if self.seek_to is not None:
                target = self.first_ns + int(self.seek_to * 1e9)
                self.seek_to = None
                stream = self._messages(target)
                message = next(stream, None)
                anchor_wall, anchor_bag, self.bag_ns = now, target, target
                continue
            if anchor_rate != self.rate:
                anchor_bag = self._bag_time(now, anchor_wall, anchor_bag, anchor_rate)
                anchor_wall, anchor_rate = now, self.rate
            if clock_period is not None and now >= next_clock:
                if not self.paused:  # never past the next message: /clock only moves forward
                    self.bag_ns = min(self._bag_time(now, anchor_wall, anchor_bag, anchor_rate),
                                      message.log_time_ns)
                self._publish_clock()
                next_clock = now + clock_period
            if progress_period > 0 and now >= next_progress:
                span = max(self.last_ns - self.first_ns, 1)
                print(f'playing{" (paused)" if self.paused else ""}: bag time '
                      f'{(self.bag_ns - self.first_ns) / 1e9:.3f} s '
                      f'({100 * (self.bag_ns - self.first_ns) / span:.0f} %), '
                      f'{(self.published - progress_count) / progress_period:.0f} msg/s, '
                      f'rate {self.rate:g}', flush=True)
                progress_count = self.published
                next_progress = now + progress_period
            if self.paused:
                if self.step_requests:
                    self.step_requests -= 1
                    self.publish(message)
                    message = next(stream, None)
                    continue
                rclpy.spin_once(self, timeout_sec=0.02)
                anchor_wall, anchor_bag = time.monotonic(), self.bag_ns
                continue
            due = anchor_wall + (message.log_time_ns - anchor_bag) / 1e9 / anchor_rate
            remaining = due - now
            if remaining <= 0:
                self.publish(message)
                message = next(stream, None)
                continue
            # Spin while waiting (services, parameters, graph events); sleep the last
            # millisecond, where the wait set's timeout is too coarse.
            wait = remaining
            if clock_period is not None:
                wait = min(wait, max(0.0, next_clock - now))
            if wait > 0.002:
                rclpy.spin_once(self, timeout_sec=min(wait - 0.001, 0.05))
            else:
                time.sleep(max(wait, 0.0))

    @staticmethod
    def _bag_time(now: float, anchor_wall: float, anchor_bag: int, rate: float) -> int:
        return anchor_bag + int((now - anchor_wall) * rate * 1e9)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``player``."""
    init_ros('player', args)
    node = None
    try:
        node = Player()
        if not node.publishers_by_topic:
            node.get_logger().error(f'nothing to play in {node.config.bag}')
            return 1
        if not node.wait_for_subscribers():
            short = sorted(t for t, p in node.publishers_by_topic.items()
                           if p.get_subscription_count() < node.config.wait_subscribers)
            node.get_logger().error(
                f'not every topic had {node.config.wait_subscribers} subscriber(s) within '
                f'{node.config.wait_timeout} s; short: {", ".join(short)} (play only the '
                'topics you listen to with -p "topics:=[...]", or start a recorder)')
            return 1
        end = time.monotonic() + node.config.delay
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))
        node.play_once()
        while node.config.loop and rclpy.ok():
            node.play_once()
        # Give reliable delivery a moment to finish before the publishers go away.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        node.get_logger().info(f'played {node.published} messages from {node.config.bag}')
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (BagError, InvalidTopicNameException, ValueError, OSError) as exc:
        print(f'player: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

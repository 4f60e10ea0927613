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
import sys
import time
from typing import Callable, Optional
import warnings

from can_bag import BagError, BagMessage, BagReader, open_bag, parse_remaps, schedule
from can_bag.definitions import type_hash
from can_bag.qos import adapt_offer_to_recorded
from can_bag.ros.qos import to_rclpy
from can_bag.upgrade import decoder_for, DefinitionError, to_plain, upgrade_values
from can_ros.convert import dict_to_message, get_interface_class, MessageTypeError
from can_ros.params import declare_config, param
import rclpy
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher


@dataclasses.dataclass(frozen=True)
class PlayerConfig:
    """The player's parameters, read once at start."""

    bag: str = ''
    """Bag directory or MCAP file (required)."""
    rate: float = param(1.0, low=0.001, high=1000.0)
    """Speed factor."""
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
        if not self.config.bag:
            raise ValueError("parameter 'bag' is required, e.g. -p bag:=bags/run1")
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # the reader's warnings go to the node's log
            self.reader: BagReader = open_bag(self.config.bag)
        for line in self.reader.warnings:
            self.get_logger().warning(line)
        self.publishers_by_topic: dict[str, Publisher] = {}
        self.converters: dict[str, Callable[[bytes], object]] = {}
        remaps = self.config.remaps
        counts = self.reader.message_counts
        for name, topic in self.reader.topics.items():
            if self.config.topics and name not in self.config.topics:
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
        convert = self.converters.get(message.topic)
        self.publishers_by_topic[message.topic].publish(
            message.data if convert is None else convert(message.data))
        self.published += 1

    def play_once(self) -> None:
        """Play the bag once, each message at its scaled original time after the start."""
        start = time.monotonic()
        for due_s, message in schedule(self.reader, tuple(self.publishers_by_topic),
                                       self.config.start_offset, self.config.rate):
            while True:
                remaining = start + due_s - time.monotonic()
                if remaining <= 0:
                    break
                # Spin while waiting (parameter services, graph events); sleep the last
                # millisecond, where the wait set's timeout is too coarse.
                if remaining > 0.002:
                    rclpy.spin_once(self, timeout_sec=min(remaining - 0.001, 0.05))
                else:
                    time.sleep(remaining)
            self.publish(message)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``player``."""
    rclpy.init(args=args)
    node = None
    try:
        node = Player()
        if not node.publishers_by_topic:
            node.get_logger().error(f'nothing to play in {node.config.bag}')
            return 1
        if not node.wait_for_subscribers():
            node.get_logger().error(f'not every topic had {node.config.wait_subscribers} '
                                    f'subscriber(s) within {node.config.wait_timeout} s')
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
    except (BagError, InvalidTopicNameException, ValueError) as exc:
        print(f'player: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

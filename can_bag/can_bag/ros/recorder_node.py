r"""
recorder: record topics into a rosbag2-compatible MCAP bag (a thin shell over BagWriter).

    ros2 run can_bag recorder --ros-args -p output:=bags/run1
    ros2 run can_bag recorder --ros-args -p output:=bags/run1 \
        -p "topics:=[/can/action, /can/robot_state]" -p chunk_size:=16384

Parameters (all optional):

* ``output`` (string): the bag directory; must not exist or be empty. Default
  ``rosbag2_<YYYY_MM_DD-HH_MM_SS>`` in the working directory, as ``ros2 bag record``.
* ``topics`` (string list): topics to record (absolute names). Default: every topic whose type
  belongs to a package of ``type_packages``, i.e. the whole cascade.
* ``type_packages`` (string list, default ``[can_msgs]``): see ``topics``.
* ``discovery_interval`` (s, default 0.5): how often the graph is searched for new topics.
* ``chunk_size`` (bytes, default 65536), ``compression`` ('zstd', 'lz4', 'none'),
  ``flush_interval`` (s, default 0.5): see :class:`can_bag.WriterOptions`. A SIGKILL
  loses at most the last ``flush_interval`` seconds (or ``chunk_size`` bytes) of messages.
* ``max_duration`` (s, default 0: until stopped): stop by itself after that long.

Each message is stored with log time = the time rmw received it and publish time = the time
the publisher sent it (rmw's ``received_timestamp`` and ``source_timestamp`` from the
subscription's MessageInfo, ns since the Unix epoch). Under ``use_sim_time:=true`` the log time
is the node's (simulated) clock at reception instead, as ``ros2 bag record --use-sim-time``
does; the recorder's own timers run on the steady clock either way. Messages arrive serialized
(``raw=True``) and are stored as they came, never deserialized.

SIGINT or SIGTERM (rclpy's signal handlers) end the recording: the MCAP file gets its summary
and footer and the directory its metadata.yaml. SIGKILL leaves a file without a footer whose
complete chunks :func:`can_bag.open_bag` reads (and :func:`can_bag.reindex`
repairs).

/diagnostics (1 Hz, component ``recording``): messages written and lost, in all and per topic.
WARN: a message lost in the last second; ERROR: more than half of the last second's messages
lost.

Counts: the recorder counts the messages it recorded, and estimates how many were published
since it subscribed from the publishers' sequence numbers (``publication_sequence_number``;
a jump of k means k - 1 messages lost). The counts are logged when it stops and stored in
metadata.yaml ``custom_data`` (``recorder.recorded``, ``recorder.published``,
``recorder.lost``, and per topic in ``recorder.topics``, a JSON object). The estimate is exact
with one publisher per topic; with several, their interleaved sequence numbers are not
counted as losses.
"""

import dataclasses
import datetime
import functools
import json
import sys
import time
from typing import Any, Optional

from can_bag import (
    BagError, BagWriter, TopicMetadata, WriterOptions)
from can_bag.qos import adapt_request_to_offers
from can_bag.ros.qos import from_rclpy, to_rclpy
from can_ros.convert import get_interface_class, MessageTypeError
from can_ros.diagnostics import Diagnostics, ERROR, OK, Report, WARN, worst
from can_ros.params import declare_config, param
from can_ros.stamps import steady_clock, uses_sim_time
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.subscription import Subscription


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, read once at start."""

    output: str = ''
    """Bag directory; '': rosbag2_<date>-<time> in the working directory."""
    topics: tuple[str, ...] = ()
    """Topics to record; empty: every topic of a type in ``type_packages``."""
    type_packages: tuple[str, ...] = ('can_msgs',)
    """Packages whose message types are recorded when ``topics`` is empty."""
    discovery_interval: float = param(0.5, low=0.01, high=3600.0)
    """Period of the search for new topics, s."""
    chunk_size: int = param(64 * 1024, low=1, high=2**31 - 1)
    """Bytes of messages per MCAP chunk (a crash loses at most the open chunk)."""
    compression: str = 'zstd'
    """Chunk compression: 'zstd' (rosbag2's default), 'lz4' or 'none'."""
    flush_interval: float = param(0.5, low=0.0, high=3600.0)
    """Close the open chunk at least this often, s (0: only when full)."""
    max_duration: float = param(0.0, low=0.0, high=1e9)
    """Stop after this many seconds; 0: run until stopped."""

    @property
    def writer(self) -> WriterOptions:
        """Chunk size, compression and flush interval of the bag file."""
        return WriterOptions(chunk_size=self.chunk_size, compression=self.compression,
                             flush_interval_s=self.flush_interval)


@dataclasses.dataclass
class TopicCounts:
    """What the recorder counted on one topic."""

    recorded: int = 0
    """Messages written to the bag."""
    lost: int = 0
    """Messages missing between the sequence numbers of consecutive received ones."""
    last_sequence: int = 0

    @property
    def published(self) -> int:
        """Return the estimate of messages published since the subscription matched."""
        return self.recorded + self.lost


class Recorder(Node):
    """Subscribe to the selected topics as they appear and write every message to a bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        default_output = datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        config = declare_config(self, RecorderConfig)
        self.config = dataclasses.replace(
            config, output=config.output or default_output,
            topics=tuple(t if t.startswith('/') else '/' + t for t in config.topics))
        self.writer = BagWriter(self.config.output, self.config.writer)
        self.counts: dict[str, TopicCounts] = {}
        self.subscriptions_by_topic: dict[str, Subscription] = {}
        self._refused: set[str] = set()
        self._started = time.monotonic()
        self.sim_time = uses_sim_time(self)
        steady = steady_clock()
        self.discovery_timer = self.create_timer(self.config.discovery_interval,
                                                 self.on_discovery_timer, clock=steady)
        if self.config.flush_interval > 0:
            self.flush_timer = self.create_timer(self.config.flush_interval, self.on_flush_timer,
                                                 clock=steady)
        self.reported: dict[str, tuple[int, int]] = {}
        self.diagnostics = Diagnostics(self)
        self.diagnostics.add('recording', self.report)
        self.get_logger().info(
            f'recording to {self.writer.path / self.writer.file_name}: '
            + (', '.join(self.config.topics) if self.config.topics else
               f'every topic of {", ".join(self.config.type_packages)} types'))
        self.on_discovery_timer()

    def _selected(self, name: str, type_name: str) -> bool:
        if self.config.topics:
            return name in self.config.topics
        return type_name.split('/')[0] in self.config.type_packages

    def on_discovery_timer(self) -> None:
        """Subscribe to every selected topic that appeared since the last search."""
        for name, types in self.get_topic_names_and_types():
            if name in self.subscriptions_by_topic or name in self._refused or not types:
                continue
            if not any(self._selected(name, t) for t in types):
                continue
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f'{name} has several types {types}; recording '
                                          f'{type_name}')
            try:
                msg_class = get_interface_class(type_name)
            except MessageTypeError as exc:
                self.get_logger().warning(f'not recording {name}: {exc}')
                self._refused.add(name)
                continue
            offers = tuple(from_rclpy(info.qos_profile)
                           for info in self.get_publishers_info_by_topic(name))
            self.writer.add_topic(TopicMetadata(name, type_name, offered_qos_profiles=offers))
            self.counts[name] = TopicCounts()
            self.subscriptions_by_topic[name] = self.create_subscription(
                msg_class, name, functools.partial(self.on_message, name),
                to_rclpy(adapt_request_to_offers(offers)), raw=True)
            self.get_logger().info(f'recording {name} ({type_name})')

    def on_message(self, topic: str, data: bytes, info: dict[str, Any]) -> None:
        """Write one serialized message with its receive and send times."""
        log_time = self.get_clock().now().nanoseconds if self.sim_time \
            else info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or log_time
        sequence = info.get('publication_sequence_number') or 0
        self.writer.write(topic, data, log_time, publish_time, sequence)
        counts = self.counts[topic]
        counts.recorded += 1
        if sequence and counts.last_sequence and sequence > counts.last_sequence:
            counts.lost += sequence - counts.last_sequence - 1
        if sequence:
            counts.last_sequence = sequence

    def report(self) -> Report:
        """Report messages written and lost, per topic (see the module docstring)."""
        recorded = sum(c.recorded for c in self.counts.values())
        lost = sum(c.lost for c in self.counts.values())
        before = self.reported.get('', (0, 0))
        new_recorded, new_lost = recorded - before[0], lost - before[1]
        self.reported[''] = (recorded, lost)
        values: dict[str, Any] = {'bag': str(self.writer.path), 'written': recorded,
                                  'lost': lost, 'topics': len(self.counts)}
        for name, c in sorted(self.counts.items()):
            values[f'{name} written'] = c.recorded
            values[f'{name} lost'] = c.lost
        checks = [(OK, 'ok')]
        if new_lost * 2 > new_lost + new_recorded > 0:
            checks.append((ERROR, f'{new_lost} of {new_lost + new_recorded} messages lost in '
                                  'the last second'))
        elif new_lost:
            checks.append((WARN, f'{new_lost} messages lost in the last second'))
        level, message = worst(*checks)
        if level == OK:
            message = f'recording {len(self.counts)} topics'
        return Report(level, message, values)

    def on_flush_timer(self) -> None:
        """Hand the open chunk to the OS, so that a SIGKILL loses at most this period."""
        self.writer.flush()

    def done(self) -> bool:
        """Return True once ``max_duration`` passed (never when it is 0)."""
        limit = self.config.max_duration
        return limit > 0 and time.monotonic() - self._started >= limit

    def custom_data(self) -> dict[str, str]:
        """Return the counts as metadata.yaml ``custom_data`` strings."""
        return {
            'recorder.recorded': str(sum(c.recorded for c in self.counts.values())),
            'recorder.published': str(sum(c.published for c in self.counts.values())),
            'recorder.lost': str(sum(c.lost for c in self.counts.values())),
            'recorder.topics': json.dumps(
                {name: {'recorded': c.recorded, 'published': c.published, 'lost': c.lost}
                 for name, c in self.counts.items()}, sort_keys=True),
        }

    def close(self) -> None:
        """Finish the bag (summary, footer, metadata.yaml) and log the counts."""
        if self.writer.closed:
            return
        info = self.writer.close(self.custom_data())
        data = info.custom_data or {}
        print(f'recorder: wrote {info.message_count} messages on '
              f'{len(info.topics_with_message_count)} topics to {self.writer.path} '
              f'(published {data.get("recorder.published")}, lost {data.get("recorder.lost")})',
              flush=True)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``recorder``."""
    rclpy.init(args=args)
    node = None
    try:
        node = Recorder()
        while rclpy.ok() and not node.done():
            rclpy.spin_once(node, timeout_sec=0.1)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (BagError, ValueError) as exc:
        print(f'recorder: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()

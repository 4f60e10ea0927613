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
* ``all`` (bool, default false): every topic of any type (``ros2 bag record --all``), narrowed
  by ``regex`` (record only names matching it, ``-e``) and ``exclude`` (leave out names
  matching it, ``--exclude``); both also narrow the default selection.
* ``topic_types`` (string list): also record every topic of these types
  (``--topic-types``), e.g. ``[can_msgs/msg/StepReward]``.
* ``max_bag_size`` (bytes) and ``max_bag_duration`` (s), default 0: split into
  ``<dir>_0.mcap``, ``<dir>_1.mcap``, ... (rosbag2's numbering), metadata.yaml lists every file.
* ``start_paused`` (bool): subscribe but write nothing until the ``~/resume`` service;
  ``~/pause``, ``~/resume`` and ``~/toggle_paused`` (std_srvs/Trigger: rosbag2_interfaces is
  not in the installed wheels) pause and resume at any time; ``~/is_paused`` answers in its
  message.
* ``qos_profile_overrides_path`` (string): a YAML file ``{topic: {reliability, durability,
  history, depth}}``, the subscription QoS of those topics (``--qos-profile-overrides-path``).
* ``progress_interval`` (s, default 5, 0: off): a line ``recording: N messages, S MiB,
  R msg/s`` every so often.
* ``use_sim_time`` (ROS's own parameter): log times are then the node's clock, i.e. /clock
  (as rosbag2 with ``--use-sim-time``); publish times stay the publishers' (wall) stamps.

On a full disk (ENOSPC, or any other write error) the recorder stops writing at once, leaves
the file with every chunk written so far (``bag reindex`` finishes it), prints one line
``recorder: disk full ...`` and exits 1.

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
import re
import sys
import time
from typing import Any, Optional

from can_bag import (
    BagError, BagWriter, QosProfile, TopicMetadata, WriterOptions)
from can_bag.qos import adapt_request_to_offers
from can_bag.ros.qos import from_rclpy, to_rclpy
from can_ros.convert import get_interface_class, MessageTypeError
from can_ros.diagnostics import Diagnostics, ERROR, OK, Report, WARN, worst
from can_ros.node_main import freeze_heap, init_ros, shutting_down, teardown_watchdog
from can_ros.params import declare_config, param
from can_ros.stamps import steady_clock, uses_sim_time
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.subscription import Subscription
from std_srvs.srv import Trigger
import yaml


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
    all: bool = False  # noqa: A003 (the parameter is ros2 bag record's --all)
    """Every topic of any type."""
    regex: str = ''
    """Only topic names matching this (re.search); '' for all."""
    exclude: str = ''
    """Leave out topic names matching this; '' for none."""
    topic_types: tuple[str, ...] = ()
    """Also every topic of these types."""
    max_bag_size: int = param(0, low=0, high=2**62)
    """Split once the file holds this many bytes; 0: never."""
    max_bag_duration: float = param(0.0, low=0.0, high=1e9)
    """Split once a file spans this many seconds; 0: never."""
    start_paused: bool = False
    """Write nothing until resumed."""
    qos_profile_overrides_path: str = ''
    """YAML file of subscription QoS per topic."""
    progress_interval: float = param(5.0, low=0.0, high=3600.0)
    """Period of the progress line, s; 0: none."""

    @property
    def writer(self) -> WriterOptions:
        """Chunk size, compression, flush interval and splitting of the bag files."""
        return WriterOptions(chunk_size=self.chunk_size, compression=self.compression,
                             flush_interval_s=self.flush_interval,
                             max_bag_size=self.max_bag_size,
                             max_bag_duration_ns=int(self.max_bag_duration * 1e9))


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


class DiskFull(BagError):
    """Writing the bag failed (ENOSPC, EIO, file too large); the text says which and where."""


def load_qos_overrides(path: str) -> tuple[tuple[str, QosProfile], ...]:
    """Read a QoS override file: ``{topic: {reliability, durability, history, depth}}``."""
    if not path:
        return ()
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"parameter 'qos_profile_overrides_path': {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"parameter 'qos_profile_overrides_path': {path} is not a mapping "
                         'of topic names to QoS')
    out = []
    for topic, policy in data.items():
        if not isinstance(policy, dict):
            raise ValueError(f'{path}: QoS of {topic} is not a mapping')
        profile = QosProfile(history=str(policy.get('history', 'keep_last')),
                             depth=int(policy.get('depth', 100)),
                             reliability=str(policy.get('reliability', 'reliable')),
                             durability=str(policy.get('durability', 'volatile')))
        for name, value, allowed in (
                ('reliability', profile.reliability, ('reliable', 'best_effort')),
                ('durability', profile.durability, ('volatile', 'transient_local')),
                ('history', profile.history, ('keep_last', 'keep_all'))):
            if value not in allowed:
                raise ValueError(f'{path}: {topic}: {name} {value!r} is not one of {allowed}')
        name = topic if str(topic).startswith('/') else '/' + str(topic)
        out.append((name, profile))
    return tuple(out)


class Recorder(Node):
    """Subscribe to the selected topics as they appear and write every message to a bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        default_output = datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        config = declare_config(self, RecorderConfig)
        self.config = dataclasses.replace(
            config, output=config.output or default_output,
            topics=tuple(t if t.startswith('/') else '/' + t for t in config.topics))
        for name in ('regex', 'exclude'):
            pattern = getattr(self.config, name)
            try:
                re.compile(pattern)
            except re.error as exc:
                raise ValueError(f"parameter '{name}': {pattern!r} is not a regex: {exc}")
        self.qos_overrides = dict(load_qos_overrides(self.config.qos_profile_overrides_path))
        self.paused = self.config.start_paused
        # Timers run on the steady clock: with use_sim_time the ROS clock stands still until
        # /clock is published, and discovery must not wait for it.
        self.steady = steady_clock()
        self.sim_time = uses_sim_time(self)
        self.writer = BagWriter(self.config.output, self.config.writer)
        self.failure = ''
        self._progress_count = 0
        self._progress_time = time.monotonic()
        for name, callback in (('~/pause', self.on_pause), ('~/resume', self.on_resume),
                               ('~/toggle_paused', self.on_toggle_paused),
                               ('~/is_paused', self.on_is_paused)):
            self.create_service(Trigger, name, callback)
        if self.config.progress_interval > 0:
            self.progress_timer = self.create_timer(self.config.progress_interval,
                                                    self.on_progress_timer, clock=self.steady)
        self.counts: dict[str, TopicCounts] = {}
        self.subscriptions_by_topic: dict[str, Subscription] = {}
        self._refused: set[str] = set()
        self._started = time.monotonic()
        self.discovery_timer = self.create_timer(self.config.discovery_interval,
                                                 self.on_discovery_timer, clock=self.steady)
        if self.config.flush_interval > 0:
            self.flush_timer = self.create_timer(self.config.flush_interval, self.on_flush_timer,
                                                 clock=self.steady)
        self.reported: dict[str, tuple[int, int]] = {}
        self.diagnostics = Diagnostics(self)
        self.diagnostics.add('recording', self.report)
        self.get_logger().info(
            f'recording to {self.writer.path / self.writer.file_name}: '
            + (', '.join(self.config.topics) if self.config.topics else
               f'every topic of {", ".join(self.config.type_packages)} types'))
        self.on_discovery_timer()

    def _selected(self, name: str, type_name: str) -> bool:
        config = self.config
        if config.exclude and re.search(config.exclude, name):
            return False
        if config.regex and not re.search(config.regex, name):
            return False
        if type_name in config.topic_types or name in config.topics:
            return True
        if config.topics or config.topic_types:
            return False
        return config.all or type_name.split('/')[0] in config.type_packages

    # --- services -------------------------------------------------------------------------
    def _answer(self, response: Trigger.Response, text: str) -> Trigger.Response:
        response.success = True
        response.message = text
        return response

    def on_pause(self, request: Trigger.Request, response: Trigger.Response):
        """Stop writing (subscriptions stay, messages meanwhile are dropped)."""
        self.paused = True
        self.get_logger().info('paused')
        return self._answer(response, 'paused')

    def on_resume(self, request: Trigger.Request, response: Trigger.Response):
        """Write again."""
        self.paused = False
        self.get_logger().info('resumed')
        return self._answer(response, 'recording')

    def on_toggle_paused(self, request: Trigger.Request, response: Trigger.Response):
        """Pause when recording, resume when paused."""
        return (self.on_resume if self.paused else self.on_pause)(request, response)

    def on_is_paused(self, request: Trigger.Request, response: Trigger.Response):
        """Say whether the recorder is paused (in the message: 'paused' or 'recording')."""
        return self._answer(response, 'paused' if self.paused else 'recording')

    def on_progress_timer(self) -> None:
        """Print the progress line: messages, size, rate since the last line."""
        now = time.monotonic()
        count = self.writer.message_count if not self.writer.closed else self._progress_count
        rate = (count - self._progress_count) / max(now - self._progress_time, 1e-9)
        self._progress_count, self._progress_time = count, now
        size = self.writer.bytes_written / 2**20 if not self.writer.closed else 0.0
        state = ' (paused)' if self.paused else ''
        print(f'recording{state}: {count} messages, {size:.1f} MiB, {rate:.0f} msg/s, '
              f'{len(self.writer.file_names)} file(s)', flush=True)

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
            request = self.qos_overrides.get(name) or adapt_request_to_offers(offers)
            self.subscriptions_by_topic[name] = self.create_subscription(
                msg_class, name, functools.partial(self.on_message, name),
                to_rclpy(request), raw=True)
            self.get_logger().info(f'recording {name} ({type_name})')

    def on_message(self, topic: str, data: bytes, info: dict[str, Any]) -> None:
        """Write one serialized message with its receive and send times."""
        if self.paused or self.writer.closed or self.failure:
            return
        # use_sim_time: the receive time on the simulated clock (/clock), as rosbag2 does.
        log_time = self.get_clock().now().nanoseconds if self.sim_time \
            else info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or log_time
        sequence = info.get('publication_sequence_number') or 0
        try:
            self.writer.write(topic, data, log_time, publish_time, sequence)
        except OSError as exc:
            self._write_failed(exc)
            return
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
        if self.writer.closed or self.failure:
            return
        try:
            self.writer.flush()
        except OSError as exc:
            self._write_failed(exc)

    def _write_failed(self, exc: OSError) -> None:
        """Stop writing: keep what is on disk (reindexable), say so once, end the node."""
        self.failure = (f'disk full or write error ({exc.strerror or exc}) writing '
                        f'{self.writer.path / self.writer.file_name} after '
                        f'{self.writer.message_count} messages; the file keeps its complete '
                        f'chunks: run bag reindex {self.writer.path} once there is space')
        self.writer.abandon()

    def done(self) -> bool:
        """Return True once ``max_duration`` passed (never when it is 0), or writing failed."""
        if self.failure:
            return True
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
        try:
            info = self.writer.close(self.custom_data())
        except OSError as exc:
            self._write_failed(exc)
            return
        data = info.custom_data or {}
        print(f'recorder: wrote {info.message_count} messages on '
              f'{len(info.topics_with_message_count)} topics to {self.writer.path} '
              f'(published {data.get("recorder.published")}, lost {data.get("recorder.lost")})',
              flush=True)


def _close(node: Optional[Recorder]) -> int:
    """Close the bag; return the exit code (1 after a write failure, printed)."""
    if node is None:
        return 0
    node.close()
    if node.failure:
        print(f'recorder: {node.failure}', file=sys.stderr, flush=True)
        return 1
    return 0


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``recorder``."""
    init_ros('recorder', args)
    node = None
    code = 1  # what an exception raised out of here exits with
    try:
        node = Recorder()
        freeze_heap()
        # One executor for the whole run: rclpy.spin_once(node) adds and removes the node at
        # every call, for each of ~14 messages a step with four attribute modules (2800/s at
        # 200 Hz). Not the EventsExecutor: it fails on raw subscriptions in rclpy 7.1.6
        # ("SystemError: null argument to internal routine").
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        while rclpy.ok() and not node.done():
            executor.spin_once(timeout_sec=0.1)
        code = _close(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = _close(node)
    except (BagError, ValueError) as exc:
        print(f'recorder: {exc}', file=sys.stderr, flush=True)
        code = 2
    except OSError as exc:
        print(f'recorder: cannot write the bag: {exc}', file=sys.stderr, flush=True)
        code = 1
    except Exception:
        # Ctrl-C shuts the context down under a spin that is building its wait set: rclpy
        # then raises RCLError ("the given context is not valid"), seen under load. A stop,
        # not a failure: close the bag as on KeyboardInterrupt. An error while running
        # keeps the context up and is raised.
        if not shutting_down(timeout=1.0):
            raise
        code = _close(node)
    finally:
        if node is not None and not node.failure:
            try:
                node.close()
            except OSError:
                pass
        # The bag is closed (footer, metadata.yaml): a middleware teardown that hangs, as one
        # did under load (summary printed, then SIGKILLed by compose_up 10 s later, exit 137),
        # ends the process with its code and loses nothing.
        with teardown_watchdog('recorder', code):
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code

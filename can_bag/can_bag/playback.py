"""
The timing and naming of a replay, as plain functions (the player node only publishes).

A message recorded at log time ``t`` is due ``(t - t_first - start_offset) / rate`` seconds after
playback starts, where ``t_first`` is the bag's first log time: the original spacing, scaled.
"""

from typing import Iterable, Iterator, Optional

from can_bag.reader import BagReader
from can_bag.records import BagMessage


def parse_remaps(rules: Iterable[str]) -> dict[str, str]:
    """
    Parse ``from:=to`` rules into a mapping of topic names.

    Both sides are topic names as the bag stores them (absolute, e.g. ``/can/action``); a name
    without a leading '/' gets one. Raises ValueError for a rule without ``:=``.
    """
    remaps: dict[str, str] = {}
    for rule in rules:
        source, sep, target = rule.partition(':=')
        if not sep or not source.strip() or not target.strip():
            raise ValueError(f'remap rule {rule!r} is not of the form from:=to')
        remaps[_absolute(source.strip())] = _absolute(target.strip())
    return remaps


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def schedule(reader: BagReader, topics: Optional[Iterable[str]] = None,
             start_offset_s: float = 0.0, rate: float = 1.0
             ) -> Iterator[tuple[float, BagMessage]]:
    """
    Yield ``(due_s, message)``: each message and when to publish it, in s after the start.

    ``topics`` selects topics (default: all); ``start_offset_s`` skips the first seconds of
    the bag (measured from its first message on any topic); ``rate`` scales the speed (2.0:
    twice as fast).
    """
    if rate <= 0:
        raise ValueError(f'rate must be positive, got {rate}')
    if start_offset_s < 0:
        raise ValueError(f'start_offset must be >= 0, got {start_offset_s}')
    info = reader.info
    if not info.message_count:
        return
    wanted = None if topics is None else set(topics)
    # The origin is the bag's first message on any topic, as in ros2 bag play: a selected
    # topic that starts late in the bag starts late in the replay too.
    first_ns = info.starting_time_ns
    origin_ns = first_ns + int(round(start_offset_s * 1e9))
    for message in reader.messages(topics=wanted, start_ns=origin_ns):
        yield (message.log_time_ns - origin_ns) / 1e9 / rate, message

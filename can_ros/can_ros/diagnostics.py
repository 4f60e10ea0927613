"""
/diagnostics from every node: one DiagnosticArray a second, one DiagnosticStatus per component.

The format is the one diagnostic_aggregator and Foxglove's diagnostics panels read
(diagnostic_msgs/DiagnosticArray on the absolute topic ``/diagnostics``): each status is named
``<node's fully qualified name>: <component>``, has a level (OK, WARN, ERROR), a one-line
message and key/value pairs. Each node decides its levels from documented thresholds (the
README's section "Diagnostics" lists them all).

The report timer runs on the steady clock, so diagnostics keep coming while the simulated clock
stands still (a paused or stalled lockstep graph is exactly when they matter); the array's
``header.stamp`` is the node's clock, so it is simulated time under ``use_sim_time:=true``.
"""

import collections
import time
from typing import Any, Callable, NamedTuple

from can_ros.stamps import steady_clock
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR = 0, 1, 2
"""DiagnosticStatus levels (the message's byte constants, as ints)."""

TOPIC = '/diagnostics'
"""Where every node reports (absolute: one topic for the whole graph, as ROS tools expect)."""

PERIOD_S = 1.0
"""Report period, s."""


class Report(NamedTuple):
    """What one component says at one report."""

    level: int
    """OK, WARN or ERROR."""
    message: str
    """One line: the worst thing going on, or 'ok'."""
    values: dict[str, Any]
    """Key/value pairs, values printed with str()."""


class Window:
    """Samples of the last ``span`` seconds (monotonic clock), for rates and percentiles."""

    def __init__(self, span: float = PERIOD_S, maxlen: int = 10000) -> None:
        self.span = span
        self.samples: collections.deque = collections.deque(maxlen=maxlen)

    def add(self, value: float = 1.0, now: float | None = None) -> None:
        """Record one sample (an event, or a measured value)."""
        self.samples.append((time.monotonic() if now is None else now, value))

    def values(self, now: float | None = None) -> list[float]:
        """Return the samples of the last ``span`` s, oldest first."""
        now = time.monotonic() if now is None else now
        while self.samples and self.samples[0][0] < now - self.span:
            self.samples.popleft()
        return [v for _, v in self.samples]

    def count(self, now: float | None = None) -> int:
        """Return how many samples the last ``span`` s hold."""
        return len(self.values(now))

    def percentile(self, q: float, now: float | None = None) -> float | None:
        """Return the nearest-rank q-th of 0..100 of the last ``span`` s; None if empty."""
        values = sorted(self.values(now))
        if not values:
            return None
        rank = max(0, min(len(values) - 1, int(round(q / 100.0 * (len(values) - 1)))))
        return values[rank]


class Diagnostics:
    """Publishes the reports of a node's components on /diagnostics every ``period`` s."""

    def __init__(self, node: Node, period: float = PERIOD_S) -> None:
        self.node = node
        self.components: list[tuple[str, Callable[[], Report]]] = []
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.timer = node.create_timer(period, self.publish, clock=steady_clock())

    def add(self, component: str, report: Callable[[], Report]) -> None:
        """Report ``component`` with ``report()`` at every period."""
        self.components.append((component, report))

    def statuses(self) -> list[DiagnosticStatus]:
        """Return the statuses of every component, now."""
        name = self.node.get_fully_qualified_name()
        out = []
        for component, report in self.components:
            result = report()
            out.append(DiagnosticStatus(
                level=bytes([result.level]), name=f'{name}: {component}',
                message=result.message, hardware_id=name,
                values=[KeyValue(key=str(k), value=_text(v)) for k, v in result.values.items()]))
        return out

    def publish(self) -> None:
        """Publish one DiagnosticArray stamped with the node's clock."""
        msg = DiagnosticArray(status=self.statuses())
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(msg)

    def destroy(self) -> None:
        """Stop reporting (the node goes on)."""
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.publisher)


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def worst(*levels_and_messages: tuple[int, str]) -> tuple[int, str]:
    """Return the highest level of (level, message) pairs and its messages, joined."""
    top = max((level for level, _ in levels_and_messages), default=OK)
    if top == OK:
        return OK, 'ok'
    return top, '; '.join(m for level, m in levels_and_messages if level == top)

"""
A subscription whose topic can be changed while the node runs, without a gap.

ROS 2 has no live remapping, so a node that must move to another upstream topic destroys its
subscription and creates a new one. Discovery of the new one takes a while (tens of ms with
Fast DDS on loopback), and messages published meanwhile would be lost. ``switch`` therefore
makes before it breaks: it creates the new subscription first and keeps the old one until the
new one delivers its first message (or ``overlap_timeout`` passes), so at most a duplicate
arrives during the change, never a gap.

With ``drain`` (s), each delivery by the executor is followed by taking every further message
already queued on that subscription, for up to ``drain`` s, before control returns to the
executor. One executor round trip costs far more than one take (the wait set is rebuilt each
time: ~1 ms on a loaded 2-core machine), so a node flooded with bad messages on that topic
(issue 14) reads thousands a second instead of hundreds, and the valid one is not left queued
behind them.
"""

import time
from typing import Any, Callable

from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import QoSProfile


class SwitchableSubscription:
    """One logical subscription that ``switch(topic)`` moves to another topic."""

    def __init__(self, node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                 qos: QoSProfile, overlap_timeout: float = 2.0, drain: float = 0.0) -> None:
        self.node = node
        self.drain = drain
        self.msg_type = msg_type
        self.callback = callback
        self.qos = qos
        self.overlap_timeout = overlap_timeout
        self._handlers: dict[Any, Callable[[Any], None]] = {}
        self.current = self._subscribe(topic)
        self.previous = None
        self.switched_at = 0.0

    @property
    def previous_topic_name(self) -> str:
        """Topic still held while a switch waits for the new one's first message, else ''."""
        return '' if self.previous is None else self.previous.topic_name

    @property
    def topic_name(self) -> str:
        """Fully qualified name of the topic now subscribed to."""
        return self.current.topic_name

    def take_queued(self, limit: float = 0.005) -> None:
        """
        Handle what has arrived but the executor has not delivered yet, for up to ``limit`` s.

        For a node that is about to act on what it has (sim_node at a realtime tick): after a
        hold-up of the node's own thread, a message that arrived in time can still be queued
        behind the overdue timer.
        """
        intra = getattr(self.node, 'intra', None)
        if intra is not None:
            intra.drain()  # in a composed process: what is handed over in it, first
        for subscription, on_message in list(self._handlers.items()):
            self._take(subscription, on_message, time.monotonic() + limit)

    def _subscribe(self, topic: str):
        subscription = None

        def on_message(msg: Any) -> None:
            if subscription is self.current and self.previous is not None:
                self._drop_previous()
            elif subscription is self.previous and \
                    time.monotonic() - self.switched_at > self.overlap_timeout:
                self._drop_previous()
                return
            self.callback(msg)

        def on_delivery(msg: Any) -> None:
            on_message(msg)
            if self.drain > 0:
                self._drain(subscription, on_message)

        subscription = self.node.create_subscription(self.msg_type, topic, on_delivery,
                                                     self.qos)
        self._handlers[subscription] = on_message
        return subscription

    def _drain(self, subscription, on_message: Callable[[Any], None]) -> None:
        """Take and handle what is queued on ``subscription``, for up to ``drain`` s."""
        self._take(subscription, on_message, time.monotonic() + self.drain)

    def _take(self, subscription, on_message: Callable[[Any], None], deadline: float) -> None:
        intra = getattr(self.node, 'intra', None)
        if intra is not None and intra.is_linked(subscription):
            return  # handed its messages in the process; the middleware has only copies
        while time.monotonic() < deadline:
            try:
                # What the executor does for one message (rclpy.executors, _take_subscription).
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type,
                                                             subscription.raw)
            except InvalidHandle:
                return  # the callback dropped this subscription
            if taken is None:
                return
            on_message(taken[0])

    def _drop_previous(self) -> None:
        if self.previous is not None:
            self._handlers.pop(self.previous, None)
            self.node.destroy_subscription(self.previous)
            self.previous = None

    def switch(self, topic: str) -> None:
        """Subscribe to ``topic``; the old topic is dropped once the new one delivers."""
        self._drop_previous()
        self.previous = self.current
        self.switched_at = time.monotonic()
        self.current = self._subscribe(topic)

    def heard(self) -> bool:
        """Return whether the current subscription has a publisher (matched, or in the process)."""
        intra = getattr(self.node, 'intra', None)
        if intra is not None and intra.is_linked(self.current):
            return True
        try:
            return self.current.get_publisher_count() > 0
        except InvalidHandle:
            return False

    def destroy(self) -> None:
        """Destroy the subscription (and the one being replaced, if any)."""
        self._drop_previous()
        self.node.destroy_subscription(self.current)

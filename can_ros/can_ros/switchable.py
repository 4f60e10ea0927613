"""
A subscription whose topic can be changed while the node runs, without a gap.

ROS 2 has no live remapping, so a node that must move to another upstream topic destroys its
subscription and creates a new one. Discovery of the new one takes a while (tens of ms with
Fast DDS on loopback), and messages published meanwhile would be lost. ``switch`` therefore
makes before it breaks: it creates the new subscription first and keeps the old one until the
new one delivers its first message (or ``overlap_timeout`` passes), so at most a duplicate
arrives during the change, never a gap.
"""

import time
from typing import Any, Callable

from rclpy.node import Node
from rclpy.qos import QoSProfile


class SwitchableSubscription:
    """One logical subscription that ``switch(topic)`` moves to another topic."""

    def __init__(self, node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                 qos: QoSProfile, overlap_timeout: float = 2.0) -> None:
        self.node = node
        self.msg_type = msg_type
        self.callback = callback
        self.qos = qos
        self.overlap_timeout = overlap_timeout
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

        subscription = self.node.create_subscription(self.msg_type, topic, on_message, self.qos)
        return subscription

    def _drop_previous(self) -> None:
        if self.previous is not None:
            self.node.destroy_subscription(self.previous)
            self.previous = None

    def switch(self, topic: str) -> None:
        """Subscribe to ``topic``; the old topic is dropped once the new one delivers."""
        self._drop_previous()
        self.previous = self.current
        self.switched_at = time.monotonic()
        self.current = self._subscribe(topic)

    def destroy(self) -> None:
        """Destroy the subscription (and the one being replaced, if any)."""
        self._drop_previous()
        self.node.destroy_subscription(self.current)

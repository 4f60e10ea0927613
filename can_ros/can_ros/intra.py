"""
In-process delivery between the nodes of one process: the composed graph's fast path.

rclpy has no intra-process communication (rclcpp's ``use_intra_process_comms``): a message
between two nodes of one process is serialized, goes through Fast DDS's transport and one of
its threads, wakes the executor and is deserialized again, which costs about one raw rclpy hop
(0.7 to 0.9 ms on the project's slower machines). A composed chain of sim_node and five
modules on one thread pays it six times a step, and took 5.6 to 12.5 ms there (issue 17).

:class:`IntraProcess` hands each message published in the process to the callbacks of the
process's subscriptions on the same topic and type directly, through a queue that a zero-period
timer of the executor drains (so a callback never runs inside another, and a lockstep graph
still gives its timers and services their turn). What subscribers outside the process need is
unchanged: a message is also published through the middleware whenever the topic has a
subscriber there (a recorder, an observer, ``ros2 topic echo``), after the hand-overs that
are queued (the chain of a step is not kept waiting by its recording). A linked subscription's
middleware subscription is destroyed (it would only bring copies of what it was handed, each
taken and deserialized by the executor); the publishers of the process count linked
subscriptions in ``get_subscription_count()``, so ``min_subscribers`` and the like see the
graph as before. The price: **a linked subscription does not hear publishers outside the
process on that topic** (say, a second publisher of ``action`` in another process), and stays
linked while it lives; topics without a publisher in the process are not linked and work as
ever.

Each linked subscription keeps, as its middleware queue did, at most its QoS depth of messages
waiting (keep-last; keep-all: every one): an overloaded process drops the oldest instead of
working through a backlog of stale steps. Messages are handed over, not copied: the callbacks
of the CAN nodes read them and never change them. A node opts in by mixing
:class:`IntraProcessNode` in before its class (:func:`intra_process_class`);
``can_bringup.composed`` does that with ``--intra-process``.
"""

import collections
import time
from typing import Any, Callable, Optional

from can_ros.stamps import steady_clock
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import HistoryPolicy

DRAIN_S = 0.002
"""How long one drain hands messages before the executor gets a turn again, s."""


class IntraProcess:
    """The in-process links of one process: its publishers and subscriptions by topic."""

    def __init__(self) -> None:
        self.publishers: dict[str, list[Any]] = collections.defaultdict(list)
        self.subscriptions: dict[str, list[Any]] = collections.defaultdict(list)
        self.owners: dict[Any, Node] = {}
        """Typed subscription -> its node."""
        self.linked: dict[Any, _Receiver] = {}
        """Linked subscription -> its receiver (its callback, its queue)."""
        self.receivers: dict[str, list[_Receiver]] = {}
        """Topic -> the receivers of its linked subscriptions (what a publish walks)."""
        self.queue: collections.deque = collections.deque()
        self.outgoing: collections.deque = collections.deque()
        """Middleware publications waiting for the queue to empty."""
        self.wake: Optional[Any] = None
        self.draining = False
        self.counters = {'handed': 0, 'published': 0, 'dropped': 0}
        """Messages handed to linked callbacks, published through the middleware too, and
        dropped from a full keep-last queue."""

    # -- registration ---------------------------------------------------------------------------
    def add_publisher(self, publisher: Any) -> None:
        """Route ``publisher.publish`` through this process's links."""
        topic = publisher.topic_name
        self.publishers[topic].append(publisher)
        original, count = publisher.publish, publisher.get_subscription_count

        def publish(msg: Any) -> None:
            self._publish(publisher, topic, original, count, msg)

        def subscription_count() -> int:
            return count() + len(self.receivers.get(topic, ()))
        publisher.publish = publish
        publisher.get_subscription_count = subscription_count
        if self.wake is not None:
            self._relink(publisher.topic_name)

    def remove_publisher(self, publisher: Any) -> None:
        """Forget a destroyed publisher."""
        topic = publisher.topic_name
        if publisher in self.publishers.get(topic, []):
            self.publishers[topic].remove(publisher)
            self._relink(topic)

    def add_subscription(self, node: Node, subscription: Any) -> None:
        """Take note of a typed subscription; linked at :meth:`start` or at once after it."""
        self.subscriptions[subscription.topic_name].append(subscription)
        self.owners[subscription] = node
        if self.wake is not None:
            self._relink(subscription.topic_name)

    def remove_subscription(self, subscription: Any) -> None:
        """Forget a subscription that is being destroyed (or was, when linked)."""
        self.owners.pop(subscription, None)
        receiver = self.linked.pop(subscription, None)
        if receiver is not None:  # what is queued for it is no longer anyone's
            for entry in receiver.pending:
                entry[1] = _DROPPED
            receiver.pending.clear()
        for topic, subscriptions in self.subscriptions.items():
            if subscription in subscriptions:
                subscriptions.remove(subscription)
                self._relink(topic)
                return

    def is_linked(self, subscription: Any) -> bool:
        """Return whether ``subscription`` is handed its messages in the process."""
        return subscription in self.linked

    def start(self, node: Node) -> None:
        """Link every subscription to its topic's publishers; the drain timer lives on ``node``."""
        self.wake = node.create_timer(0.0, self.drain, clock=steady_clock())
        self.wake.cancel()
        for topic in set(self.subscriptions) | set(self.publishers):
            self._relink(topic)

    def _relink(self, topic: str) -> None:
        types = {p.msg_type for p in self.publishers.get(topic, [])}
        for subscription in self.subscriptions.get(topic, []):
            if subscription.msg_type in types and subscription not in self.linked:
                self.linked[subscription] = _Receiver(subscription)
                # Its middleware side would only bring copies: gone, with its name kept.
                subscription.__class__ = _linked_class(type(subscription), topic)
                Node.destroy_subscription(self.owners[subscription], subscription)
        receivers = [self.linked[s] for s in self.subscriptions.get(topic, [])
                     if s in self.linked]
        if receivers:
            self.receivers[topic] = receivers
        else:
            self.receivers.pop(topic, None)

    # -- delivery -------------------------------------------------------------------------------
    def _publish(self, publisher: Any, topic: str, original: Callable[[Any], None],
                 count: Callable[[], int], msg: Any) -> None:
        if self.wake is None or not getattr(publisher, 'is_activated', True):
            # Not started (no links yet), or an inactive lifecycle publisher (rclpy's own
            # no-op): the middleware as ever.
            original(msg)
            return
        for receiver in self.receivers.get(topic, ()):
            entry = [receiver, msg]
            receiver.pending.append(entry)
            if receiver.depth and len(receiver.pending) > receiver.depth:
                receiver.pending.popleft()[1] = _DROPPED  # keep-last: the oldest goes
                self.counters['dropped'] += 1
            self.queue.append(entry)
        # Middleware subscriptions are outside the process (or in it but not linked, a
        # recorder's raw ones): they get it the usual way, once the hand-overs are done.
        if count() > 0:
            self.outgoing.append((original, msg))
        if not self.draining and (self.queue or self.outgoing):
            self.wake.reset()

    def drain(self) -> None:
        """Hand queued messages to their callbacks (the timer's callback; also on demand)."""
        if self.wake is not None:
            self.wake.cancel()
        if self.draining:
            return
        self.draining = True
        deadline = time.monotonic() + DRAIN_S
        try:
            while self.queue or self.outgoing:
                if self.queue:
                    receiver, msg = self.queue.popleft()
                    if msg is _DROPPED:
                        continue
                    receiver.pending.popleft()
                    self.counters['handed'] += 1
                    receiver.callback(msg)
                else:
                    publish, msg = self.outgoing.popleft()
                    publish(msg)
                    self.counters['published'] += 1
                if time.monotonic() > deadline:
                    break
        finally:
            self.draining = False
            if (self.queue or self.outgoing) and self.wake is not None:
                self.wake.reset()

    def flush(self) -> None:
        """Hand over and publish everything queued (before the process stops)."""
        while self.queue or self.outgoing:
            self.drain()

    def summary(self) -> str:
        """One line of counters."""
        return (f"intra_process handed={self.counters['handed']} "
                f"published={self.counters['published']} dropped={self.counters['dropped']}")


_DROPPED = object()
"""Marks a queued message that its receiver's keep-last depth pushed out."""


class _Receiver:
    """A linked subscription's callback and its queue of messages not yet handed over."""

    def __init__(self, subscription: Any) -> None:
        self.callback = subscription.callback
        qos = subscription.qos_profile
        self.depth = qos.depth if qos.history == HistoryPolicy.KEEP_LAST else 0
        """At most this many waiting (0: keep all)."""
        self.pending: collections.deque = collections.deque()


class IntraProcessNode:
    """Mixin of a node class whose publishers and subscriptions go through ``intra``."""

    intra: IntraProcess

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        """Create the publisher (rclpy) and route it through the process's links."""
        publisher = super().create_publisher(*args, **kwargs)  # type: ignore[misc]
        self.intra.add_publisher(publisher)
        return publisher

    def create_lifecycle_publisher(self, *args: Any, **kwargs: Any) -> Any:
        """Create a lifecycle publisher and route it (rclpy calls Node's method directly)."""
        publisher = super().create_lifecycle_publisher(*args, **kwargs)  # type: ignore[misc]
        self.intra.add_publisher(publisher)
        return publisher

    def create_subscription(self, *args: Any, raw: bool = False, **kwargs: Any) -> Any:
        """Create the subscription (rclpy); a typed one is linked to in-process publishers."""
        subscription = super().create_subscription(  # type: ignore[misc]
            *args, raw=raw, **kwargs)
        if not raw:
            self.intra.add_subscription(self, subscription)  # type: ignore[arg-type]
        return subscription

    def destroy_subscription(self, subscription: Any) -> bool:
        """Unlink, then destroy (rclpy; a linked one is already: True)."""
        linked = self.intra.is_linked(subscription)
        self.intra.remove_subscription(subscription)
        return linked or super().destroy_subscription(subscription)  # type: ignore[misc]

    def destroy_publisher(self, publisher: Any) -> bool:
        """Unlink, then destroy (rclpy)."""
        try:
            self.intra.remove_publisher(publisher)
        except InvalidHandle:  # already destroyed: rclpy answers False below
            pass
        return super().destroy_publisher(publisher)  # type: ignore[misc]


def _linked_class(cls: type, topic: str) -> type:
    """Return a subclass of subscription class ``cls`` that keeps its topic's name."""
    return type(f'Linked{cls.__name__}', (cls,), {'topic_name': topic})


def intra_process_class(cls: type, intra: IntraProcess) -> type:
    """Return a subclass of node class ``cls`` whose entities go through ``intra``."""
    return type(f'IntraProcess{cls.__name__}', (IntraProcessNode, cls), {'intra': intra})

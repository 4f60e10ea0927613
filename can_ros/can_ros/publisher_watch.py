"""
Warn when more than one publisher is matched on a topic a node takes actions from.

In a healthy cascade each action topic has one publisher: the module upstream. A second one is
either a swap in progress (README "Swapping modules": both answer for a moment) or a process
that should not be there: with no DDS-Security, anything on the domain may publish. The nodes
use the first valid action of each step and count the rest (:mod:`can_ros.step_gate`); this
watch makes the situation visible: a warning naming the publishing nodes each time their number
rises above one, and counters (:attr:`PublisherWatch.values`) for the node's diagnostics.

Fast DDS announces a participant's endpoints before the message that names its nodes; until
then rmw reports them under ``_NODE_NAME_UNKNOWN_``. A check that sees such an endpoint waits
for the next one, so the warning names the real nodes.
"""

from typing import Callable

from rclpy.node import Node

UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
"""What rmw reports as the node of an endpoint whose node is not discovered yet."""


class PublisherWatch:
    """Checks the publishers of ``topic()`` every ``period`` s on ``node``'s executor."""

    def __init__(self, node: Node, topic: Callable[[], str], period: float = 1.0) -> None:
        self.node = node
        self.topic = topic
        self.publishers: tuple[str, ...] = ()
        """Fully qualified names of the nodes publishing on the topic at the last check."""
        self.warnings = 0
        """Times the number of publishers rose above one."""
        self.timer = node.create_timer(period, self.check)

    def check(self) -> None:
        """Look at the graph; warn when a publisher was added and there are now several."""
        topic = self.topic()
        infos = self.node.get_publishers_info_by_topic(topic)
        if any(info.node_name == UNKNOWN_NODE_NAME for info in infos):
            return  # discovery has not named every publisher yet: look again next period
        names = tuple(sorted(f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                             for info in infos))
        if len(names) > 1 and len(names) > len(self.publishers):
            self.warnings += 1
            self.node.get_logger().warning(
                f'{len(names)} publishers on {topic}: {", ".join(names)}. The first valid '
                'action of each step is used and later ones are refused and counted; unless a '
                'module swap is in progress, a process that is not part of the cascade is '
                'publishing there (README "Reliability")')
        self.publishers = names

    @property
    def values(self) -> dict[str, str]:
        """Key/value pairs for diagnostics: the topic, its publishers, the warnings so far."""
        return {'action_topic': self.topic(), 'action_publishers': str(len(self.publishers)),
                'action_publisher_nodes': ', '.join(self.publishers),
                'multiple_publisher_warnings': str(self.warnings)}

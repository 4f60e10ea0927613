"""
A standard rclpy lifecycle node (ros2/demos lifecycle_py's talker, reduced).

The test peer of `ros2 lifecycle`: it publishes on ``lifecycle_chatter`` only while active.
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleState, Node, TransitionCallbackReturn
from rclpy.timer import Timer
from std_msgs.msg import String


class LifecycleTalker(Node):
    """Configure creates the publisher and timer, activate starts publishing."""

    def __init__(self) -> None:
        super().__init__('lc_talker')
        self.timer: Timer | None = None
        self.count = 0

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the (lifecycle) publisher and a 10 Hz timer."""
        self.publisher = self.create_lifecycle_publisher(String, 'lifecycle_chatter', 10)
        self.timer = self.create_timer(0.1, self.on_timer)
        return TransitionCallbackReturn.SUCCESS

    def on_timer(self) -> None:
        """Publish a numbered message (the lifecycle publisher drops it unless active)."""
        self.count += 1
        self.publisher.publish(String(data=f'lifecycle message {self.count}'))

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        self.destroy_timer(self.timer)
        self.destroy_lifecycle_publisher(self.publisher)
        return TransitionCallbackReturn.SUCCESS


def main() -> int:
    """Spin the node until Ctrl-C."""
    rclpy.init(args=sys.argv)
    node = LifecycleTalker()
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""ROS 2 nodes of can_policy: thin shells over the pure-Python cores (these import rclpy)."""

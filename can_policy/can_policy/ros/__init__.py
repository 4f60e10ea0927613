"""ROS 2 shell of can_policy: attribute_node, the only module of the package that imports rclpy."""

"""ROS 2 shells of can_sim: the only modules of the package that import rclpy."""

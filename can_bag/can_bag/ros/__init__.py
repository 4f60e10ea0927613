"""ROS 2 shells of can_bag: the recorder and player nodes (the only modules that import rclpy)."""

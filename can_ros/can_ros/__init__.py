"""
Node plumbing shared by every node of the CAN stack.

``node_main`` (the Jazzy ``main``, the control QoS), ``params`` (parameters declared from one
frozen dataclass), ``switchable`` (make-before-break re-subscription), ``run`` (executables
resolved as ros2run resolves them), ``convert`` (messages to and from plain values and records;
it imports no rclpy) and the ``topic_pub``/``topic_echo``/``param_set`` tools.
"""

"""
Pure-Python learning core of the Cascade Attribute Network (CAN) stack.

Nothing in this package imports rclpy. ``can_policy.inference`` and ``can_policy.checkpoint``
import numpy and safetensors only, so a ROS node can run a trained cascade without torch; the
training modules (``modules``, ``ppo``, ``trainer``) use torch.
"""

__version__ = '0.2.0'

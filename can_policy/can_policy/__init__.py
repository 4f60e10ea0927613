"""
Pure-Python learning core of the Cascade Attribute Network (CAN) stack.

Nothing in this package imports rclpy but ``can_policy.ros`` (attribute_node). ``model/``: the
module specs, checkpoints, torch modules, numpy inference and the shipped modules
(``model.inference`` and ``model.checkpoint`` import numpy and safetensors only, so a ROS node
can run a trained cascade without torch); ``rl/``: the training config, PPO/GAE, the numpy
update, the curriculum and the trainer; ``offline/``: PPO from recorded bags; ``cli/``: the
``train`` and ``evaluate`` commands.
"""

__version__ = '0.2.0'

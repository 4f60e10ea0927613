"""
Which can_msgs message carries each simulator record, and S_i rebuilt from messages.

The one table of the state topics: sim_node publishes each record as its message,
attribute_node and the bag transitions rebuild the records from the messages and S_i from the
records (:func:`observation_from_messages`), with the simulator's own function, so every side
computes the same S_i bit for bit. Type names, not classes: this core imports no ROS package
(the nodes resolve the classes with ``can_ros.convert.get_interface_class``).
"""

from typing import Any, NamedTuple, Optional

from can_ros.convert import record_from_message
from can_sim.observations import observation_from_records
from can_sim.records import (DoorRecord, ForceDisturbanceRecord, ObstacleRecord, RobotRecord,
                             SpeedLimitRecord)
import numpy as np


class StateInterface(NamedTuple):
    """A state topic's message type and the record it carries."""

    message: str
    """The message type, ``can_msgs/msg/<Name>``."""
    record: type
    """The record class of ``can_sim.records``."""


ROBOT_STATE = StateInterface('can_msgs/msg/RobotState', RobotRecord)
"""The robot's state (``state/robot``)."""

ATTRIBUTE_STATES: dict[str, StateInterface] = {
    'obstacle': StateInterface('can_msgs/msg/ObstacleState', ObstacleRecord),
    'door': StateInterface('can_msgs/msg/DoorState', DoorRecord),
    'speed_limit': StateInterface('can_msgs/msg/SpeedLimitState', SpeedLimitRecord),
    'force': StateInterface('can_msgs/msg/ForceDisturbanceState', ForceDisturbanceRecord),
}
"""Add-on attribute kind -> its state topic's (``state/<instance>``) message and record."""

KIND_OF_MESSAGE: dict[str, str] = {state.message: kind for kind, state in ATTRIBUTE_STATES.items()}
"""Attribute state message type -> the attribute kind."""


def observation_from_messages(kind: str, robot_msg: Any,
                              attribute_msg: Optional[Any] = None) -> np.ndarray:
    """
    Return S_i (d_i,) of an instance of ``kind`` from its state messages of one step.

    ``robot_msg`` is a RobotState and ``attribute_msg`` the instance's state message (None for
    the base, kind 'reach'): rclpy messages or messages decoded from a bag.
    """
    robot = record_from_message(RobotRecord, robot_msg)
    attribute = None if attribute_msg is None else record_from_message(
        ATTRIBUTE_STATES[kind].record, attribute_msg)
    return observation_from_records(kind, robot, attribute)[0]

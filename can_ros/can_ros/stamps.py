"""
Stamps and frames of the step messages, and the standard ``use_sim_time`` parameter.

Every can_msgs message of control step k carries a ``std_msgs/Header`` whose stamp is the time
of step k, the same in all of them (the .msg files say so): sim_node sets it, the modules copy
it from the RobotState they answer. Under ``use_sim_time:=true`` that time is the simulated
clock sim_node publishes on ``/clock``; otherwise the wall time at which sim_node published the
step's state. Spatial messages use the frame ``world`` (MuJoCo's world frame: x, y the plane the
robot moves in, z up, metres).
"""

from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Header

WORLD_FRAME = 'world'
"""frame_id of every spatial message and of the scene (markers, poses, transforms)."""

NS_PER_S = 1_000_000_000


def time_msg(ns: int) -> Time:
    """Return the builtin_interfaces/Time of ``ns`` nanoseconds."""
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def stamp_ns(stamp: Time) -> int:
    """Return the nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header(ns: int, frame_id: str = '') -> Header:
    """Return a std_msgs/Header stamped ``ns`` ns, in ``frame_id``."""
    return Header(stamp=time_msg(ns), frame_id=frame_id)


def uses_sim_time(node: Node) -> bool:
    """Return whether the node runs with ``use_sim_time:=true`` (declared on every node)."""
    return bool(node.get_parameter('use_sim_time').value)


def steady_clock() -> Clock:
    """Return a clock that /clock never moves: for timers that must keep running."""
    return Clock(clock_type=ClockType.STEADY_TIME)

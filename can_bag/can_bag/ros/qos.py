"""Conversions between rclpy's QoSProfile and the bag core's :class:`QosProfile`."""

from can_bag.metadata import DURABILITY, HISTORY, LIVELINESS, RELIABILITY
from can_bag.records import INFINITE_NS, QosProfile
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _ns(duration: Duration) -> int:
    return min(int(duration.nanoseconds), INFINITE_NS)


def from_rclpy(qos: QoSProfile) -> QosProfile:
    """Return an rclpy profile (e.g. a publisher's, from the graph) as a bag QosProfile."""
    return QosProfile(
        history=HISTORY.get(int(qos.history), 'unknown'),
        depth=int(qos.depth),
        reliability=RELIABILITY.get(int(qos.reliability), 'unknown'),
        durability=DURABILITY.get(int(qos.durability), 'unknown'),
        deadline_ns=_ns(qos.deadline),
        lifespan_ns=_ns(qos.lifespan),
        liveliness=LIVELINESS.get(int(qos.liveliness), 'unknown'),
        liveliness_lease_duration_ns=_ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def to_rclpy(profile: QosProfile) -> QoSProfile:
    """Return the history, depth, reliability and durability of ``profile`` for rclpy."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if profile.history == 'keep_all'
        else HistoryPolicy.KEEP_LAST,
        depth=max(1, profile.depth),
        reliability=ReliabilityPolicy.BEST_EFFORT if profile.reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == 'transient_local'
        else DurabilityPolicy.VOLATILE)

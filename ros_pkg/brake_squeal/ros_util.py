"""Small rclpy helpers shared by the ROS-side modules (node, replay, recorder)."""

import importlib
import os

from .errors import ParameterError
from .recording import QosSpec

__all__ = ["message_class", "to_qos_profile", "from_qos_profile", "time_ns", "ensure_ros_home",
           "stamp_to_ns"]


def message_class(type_name):
    """Python class of a ROS message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Returns
    -------
    type

    Raises
    ------
    ParameterError
        Unknown type (package not installed or no such message).
    """
    try:
        pkg, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise ParameterError(f"unknown message type {type_name!r} (is its package installed?)") from None


def to_qos_profile(spec):
    """rclpy QoSProfile for a :class:`QosSpec`.

    Parameters
    ----------
    spec : QosSpec

    Returns
    -------
    rclpy.qos.QoSProfile
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        reliability=ReliabilityPolicy.BEST_EFFORT if spec.reliability == "best_effort" else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local" else DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_ALL if spec.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(spec.depth)))


def from_qos_profile(qos):
    """:class:`QosSpec` of an rclpy QoSProfile.

    Parameters
    ----------
    qos : rclpy.qos.QoSProfile

    Returns
    -------
    QosSpec
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    return QosSpec(
        reliability="best_effort" if qos.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
        durability="transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
        history="keep_all" if qos.history == HistoryPolicy.KEEP_ALL else "keep_last",
        depth=int(qos.depth or 1))


def time_ns(node):
    """Current time of the node's clock [ns] (wall, or /clock with use_sim_time)."""
    return node.get_clock().now().nanoseconds


def stamp_to_ns(stamp):
    """builtin_interfaces/Time to [ns]."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ensure_ros_home():
    """rclpy's logging needs a writable log directory: fall back to a temp dir without HOME."""
    if not any(os.environ.get(k) for k in ("ROS_LOG_DIR", "ROS_HOME", "HOME")):
        import tempfile
        os.environ["ROS_HOME"] = tempfile.mkdtemp(prefix="brake_squeal_ros_")

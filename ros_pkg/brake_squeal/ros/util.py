"""Small rclpy helpers shared by the ROS-side modules (node, replay, recorder).

Owns: message classes by name, QoS conversions, raw subscriptions and their take
loop, waiting for subscribers.
May import: rclpy, ``ros.rcl_adapter`` (rclpy's private subscriptions), ``sim.topics``,
``sim.inputs`` (stamps), the core ``errors``.
"""

import importlib
import os
import time

from brake_squeal.errors import ParameterError
from brake_squeal.sim.inputs import stamp_ns as stamp_to_ns  # builtin_interfaces/Time -> [ns]
from brake_squeal.sim.topics import QosSpec

__all__ = ["message_class", "to_qos_profile", "from_qos_profile", "time_ns", "ensure_ros_home",
           "stamp_to_ns", "raw_subscription", "take_all", "wait_for_subscribers"]


def message_class(type_name):
    """Python class of the ROS message type ``type_name`` (``pkg/msg/Type``).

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


def ensure_ros_home():
    """rclpy's logging needs a writable log directory: fall back to a temp dir without HOME."""
    if not any(os.environ.get(k) for k in ("ROS_LOG_DIR", "ROS_HOME", "HOME")):
        import tempfile
        os.environ["ROS_HOME"] = tempfile.mkdtemp(prefix="brake_squeal_ros_")


def raw_subscription(node, msg_type, topic, qos):
    """A subscription that is read by hand with :func:`take_all`, not by an executor.

    Waking an rclpy executor per message costs more than handling it; tools and
    the node's real-time thread take their messages in batches instead.

    Parameters
    ----------
    node : rclpy.node.Node
        Owner (uses it, is not it).
    msg_type : type
        Message class.
    topic : str
    qos : rclpy.qos.QoSProfile

    Returns
    -------
    rclpy subscription handle
        Destroy with ``destroy_when_not_in_use()``.
    """
    from brake_squeal.ros import rcl_adapter
    return rcl_adapter.subscription(node, msg_type, topic, qos)


def take_all(handle, msg_type, limit=None):
    """Take the messages waiting on a :func:`raw_subscription` (serialized, no copy made).

    Parameters
    ----------
    handle : rclpy subscription handle
    msg_type : type
    limit : int, optional
        Take at most this many.

    Yields
    ------
    (bytes, dict)
        CDR payload and message info (``source_timestamp``, ``received_timestamp`` [ns]).
    """
    k = 0
    while limit is None or k < limit:
        with handle:
            r = handle.take_message(msg_type, True)
        if r is None:
            return
        k += 1
        yield r


def wait_for_subscribers(publishers, minimum, timeout_s, should_stop=None, poll_s=0.02):
    """Wait until every publisher has at least ``minimum`` matched subscribers.

    Parameters
    ----------
    publishers : iterable of rclpy.publisher.Publisher
    minimum : int
        Subscribers each publisher needs (0: no wait).
    timeout_s : float
        Give up after this long [s] (0: check once).
    should_stop : callable, optional
        Polled while waiting; True gives up.
    poll_s : float
        Polling period [s].

    Returns
    -------
    bool
        True if every publisher has its subscribers.
    """
    publishers = list(publishers)
    t_end = time.monotonic() + timeout_s
    while any(p.get_subscription_count() < minimum for p in publishers):
        if time.monotonic() >= t_end or (should_stop is not None and should_stop()):
            return False
        time.sleep(poll_s)
    return True

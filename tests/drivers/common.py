"""What the test drivers in this folder share: rclpy set-up, subscriptions taken by hand,
message conversion to JSON-able values, waiting for the node, printing the result.

A driver is a program run by a test in its own interpreter (``python tests/drivers/X.py
ARGS``, see ``rostools.driver``) on the test's ROS_DOMAIN_ID; its result is the last line
of its stdout, one JSON object. Drivers import this module by name (their folder is
``sys.path[0]``); it imports rclpy, so it is for drivers only, never for the test process.
Times a driver records are ``time.monotonic()`` (CLOCK_MONOTONIC is system-wide: they
compare with the test's own and with ``rostools.LatenessProbe``'s).
"""

import json
import math
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from brake_squeal.ros.util import raw_subscription, stamp_to_ns, take_all

__all__ = ["VIB_FIELDS", "RISK_FIELDS", "LATCHED", "start", "depth", "Inbox", "finite",
           "stamp_ns", "diag_status", "wait_until", "finish"]

#: Float fields of VibrationState and SquealRisk that must never be non-finite.
VIB_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
              "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
RISK_FIELDS = ("max_real_part", "min_damping_ratio", "squeal_freq_hz", "hopf_margin",
               "speed_margin", "sliding_speed", "brake_force")

#: QoS of the node's latched squeal flag (transient local, reliable).
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def depth(n):
    """A reliable, volatile QoS that keeps the last ``n`` messages."""
    return QoSProfile(depth=n)


def start(name, ros_args=()):
    """rclpy initialised (``ros_args``: e.g. ``--ros-args -r __ns:=/rig1``) and a node ``name``."""
    rclpy.init(args=[name, *ros_args])
    return rclpy.create_node(name)


class Inbox:
    """Subscriptions read by hand (:func:`brake_squeal.ros.util.raw_subscription`).

    ``specs``: ``(key, message type, topic, qos)``; ``take()`` yields ``(key, message)``
    for everything waiting, deserialized, in the order of ``specs``.
    """

    def __init__(self, node, specs):
        self.node = node
        self.subs = [(key, typ, raw_subscription(node, typ, topic, qos))
                     for key, typ, topic, qos in specs]

    def take(self):
        for key, typ, handle in self.subs:
            for raw, _info in take_all(handle, typ):
                yield key, deserialize_message(raw, typ)


def finite(msg, fields):
    """True if every field of ``msg`` in ``fields`` is finite."""
    return all(math.isfinite(getattr(msg, f)) for f in fields)


def stamp_ns(msg):
    """Header stamp of ``msg`` [ns]."""
    return stamp_to_ns(msg.header.stamp)


def diag_status(arr):
    """A DiagnosticArray as ``{status name: {level, message, hw, values: {key: value}}}``."""
    out = {}
    for s in arr.status:
        lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
        out[s.name] = dict(level=lvl, message=s.message, hw=s.hardware_id,
                           values={kv.key: kv.value for kv in s.values})
    return out


def wait_until(cond, timeout_s, poll_s=0.01, between=None):
    """Wait until ``cond()`` (calling ``between()`` at every poll); True if it came true."""
    t_end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() >= t_end:
            return False
        if between is not None:
            between()
        time.sleep(poll_s)
    return True


def finish(node, out):
    """Print the result (one JSON line on stdout), destroy the node, shut rclpy down."""
    print(json.dumps(out))
    sys.stdout.flush()
    node.destroy_node()
    rclpy.try_shutdown()

"""Diagnostics reader of tests/test_node_recording.py: the first /diagnostics array it gets.

Command line::

    python tests/drivers/diag_once.py [TIMEOUT]

Waits up to TIMEOUT seconds (default 8) for a DiagnosticArray (spinning an executor, as an
ordinary rclpy subscriber would) and prints ``{status name: [level, message]}`` of the
last one received (``{}`` if none came).
"""

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray

import common


def main():
    timeout = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
    node = common.start("t")
    got = []
    node.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    st = {name: [s["level"], s["message"]] for name, s in common.diag_status(got[-1]).items()} \
        if got else {}
    common.finish(node, st)


if __name__ == "__main__":
    main()

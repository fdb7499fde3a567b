"""Shim for ``python -m brake_squeal.node``: re-exports :mod:`brake_squeal.ros.node`.

The node lives in the ROS layer (``brake_squeal/ros/node.py``). This module is the one
top-level module allowed to import ``brake_squeal.ros`` (the boundary test names it):
it only re-exports, so the entry point of earlier releases keeps working.

May import: :mod:`brake_squeal.ros.node` only.
"""

import sys

from brake_squeal.ros.node import NODE_NAME, BrakeSquealNode, main, run

__all__ = ["BrakeSquealNode", "main", "run", "NODE_NAME"]

if __name__ == "__main__":
    sys.exit(main())

"""Watcher of tests/test_replay.py: everything on a domain that a replay and its node produce.

Command line::

    python tests/drivers/watcher.py

Subscribes to the inputs, the squeal flag, the risk and vibration streams and /clock;
logs "ready" on stderr once the node's squeal publisher is matched (and 0.5 s more for the
matching to settle on both sides); stops on a line on stdin (or after 60 s). Prints
``{"t0": monotonic start [s], "wheel": [[t, omega or null, stamp, wall ns]],
"pressure": n, "squeal": [[t, flag]], "risk": [[t, squeal, level, stamp, speed]],
"vib_stamps": [ns], "clock": [ns]}`` (``t`` [s] since the start).
"""

import select
import sys
import time

from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

import common


def main():
    node = common.start("test_watcher")
    inbox = common.Inbox(node, [
        ("wheel", JointState, "/wheel/speed", qos_profile_sensor_data),
        ("pressure", FluidPressure, "/brake/pressure", qos_profile_sensor_data),
        ("squeal", Bool, "/brake_squeal/squeal", common.LATCHED),
        ("risk", SquealRisk, "/brake_squeal/risk", common.depth(500)),
        ("vib", VibrationState, "/brake_squeal/vibration", common.depth(2000)),
        ("clock", Clock, "/clock", common.depth(1000))])
    common.wait_until(lambda: node.count_publishers("/brake_squeal/squeal") > 0, 30.0, 0.02)
    time.sleep(0.5)                      # let the matching settle on both sides
    print("ready", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    out = dict(t0=t0, wheel=[], pressure=0, squeal=[], risk=[], vib_stamps=[], clock=[])

    def poll():
        now = time.monotonic() - t0
        for key, m in inbox.take():
            if key == "wheel":
                out["wheel"].append([now, float(m.velocity[0]) if len(m.velocity) else None,
                                     common.stamp_ns(m), time.time_ns()])
            elif key == "pressure":
                out["pressure"] += 1
            elif key == "squeal":
                out["squeal"].append([now, bool(m.data)])
            elif key == "risk":
                out["risk"].append([now, bool(m.squeal), int(m.level), common.stamp_ns(m),
                                    m.sliding_speed])
            elif key == "vib":
                out["vib_stamps"].append(common.stamp_ns(m))
            else:
                out["clock"].append(m.clock.sec * 1_000_000_000 + m.clock.nanosec)

    while time.monotonic() - t0 < 60:
        poll()
        if select.select([sys.stdin], [], [], 0.001)[0]:
            break
    poll()
    common.finish(node, out)


if __name__ == "__main__":
    main()

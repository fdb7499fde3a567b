"""Simulated clock of tests/test_faults.py: /clock, inputs and a listener in one process.

Command line::

    python tests/drivers/sim_clock.py CFG_JSON

CFG_JSON: ``{"start_s": clock at start [s], "rate": Hz of /clock and of each input,
"phases": [{"kind": "run" | "pause" | "jump", "dur": s, "by": s (jump back)}],
"speed": m/s, "pressure": Pa, "stamp": "sim" | "wall", "inputs_in_pause": bool}``.
Per tick it publishes /clock (advanced by one period while running, held while paused,
set back by ``by`` on a jump) and both inputs stamped with that clock (``sim``) or the
wall clock; it records the node's outputs with the clock at reception. Prints
``{"t0": monotonic start [s], "phases": [{kind, t, clock}], "vib": [[t, clock, stamp]], "risk": [{t, clock, stamp,
level, squeal}], "diag": [{t, clock, stamp, status}], "nonfinite": n}`` (``t`` [s] since
the start, clock and stamps [ns]).
"""

import json
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from brake_squeal.ros.util import wait_for_subscribers
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal_msgs.msg import SquealRisk, VibrationState

import common


def main():
    cfg = json.loads(sys.argv[1])
    node = common.start("sim_clock_driver")
    pc = node.create_publisher(Clock, "/clock",
                               QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    pp = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
    pw = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
    inbox = common.Inbox(node, [("risk", SquealRisk, "brake_squeal/risk", common.depth(500)),
                                ("vib", VibrationState, "brake_squeal/vibration", common.depth(4000)),
                                ("diag", DiagnosticArray, "/diagnostics", common.depth(50))])
    wait_for_subscribers((pc, pp), 1, 15.0)
    clock_ns = int(cfg["start_s"] * 1e9)
    t0 = time.monotonic()
    out = dict(t0=t0, vib=[], risk=[], diag=[], nonfinite=0, phases=[])

    def poll(now_clock):
        for key, m in inbox.take():
            t = time.monotonic() - t0
            stamp = common.stamp_ns(m)
            if key == "diag":
                out["diag"].append(dict(t=t, clock=now_clock, stamp=stamp,
                                        status=common.diag_status(m)))
            elif key == "vib":
                out["vib"].append([t, now_clock, stamp])
                out["nonfinite"] += not common.finite(m, common.VIB_FIELDS)
            else:
                out["risk"].append(dict(t=t, clock=now_clock, stamp=stamp, level=int(m.level),
                                        squeal=bool(m.squeal)))
                out["nonfinite"] += not common.finite(m, common.RISK_FIELDS)

    period = 1.0 / cfg["rate"]
    for ph in cfg["phases"]:
        out["phases"].append(dict(kind=ph["kind"], t=time.monotonic() - t0, clock=clock_ns))
        if ph["kind"] == "jump":
            clock_ns -= int(ph["by"] * 1e9)
            continue
        t_ph = time.monotonic()
        for i in range(int(ph["dur"] * cfg["rate"])):
            d = t_ph + (i + 1) * period - time.monotonic()
            if d > 0:
                time.sleep(d)
            if ph["kind"] == "run":
                clock_ns += int(period * 1e9)
            c = Clock()
            c.clock.sec, c.clock.nanosec = clock_ns // 1_000_000_000, clock_ns % 1_000_000_000
            pc.publish(c)
            st = clock_ns if cfg.get("stamp", "sim") == "sim" else time.time_ns()
            if ph["kind"] == "run" or cfg.get("inputs_in_pause", True):
                sec, nsec = st // 1_000_000_000, st % 1_000_000_000
                pp.publish(pack_fluid_pressure(sec, nsec, cfg["pressure"]))
                pw.publish(pack_joint_state(sec, nsec, "wheel", cfg["speed"] / 0.1))
            if i % 2 == 0:
                poll(clock_ns)
    out["phases"].append(dict(kind="end", t=time.monotonic() - t0, clock=clock_ns))
    common.wait_until(lambda: False, 0.3, 0.005, between=lambda: poll(clock_ns))
    common.finish(node, out)


if __name__ == "__main__":
    main()

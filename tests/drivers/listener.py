"""Listener of tests/test_faults.py: records what one or more nodes publish, with receive times.

Command line::

    python tests/drivers/listener.py CFG_JSON

CFG_JSON: ``{"duration": s, "ns": ["", "/fl", ...], "vib": bool, "diag": bool,
"inputs": bool, "stop_file": path}``: per namespace the risk stream (and the vibration
stream with ``vib``, default on), ``/diagnostics`` with ``diag`` (default on), the input
topics with ``inputs`` (default off). Logs "listening" on stderr once subscribed, and
"live" when a risk that assesses inputs (not STALE) has arrived and, with ``inputs``,
a sample on every input topic (discovery reaches the publishers unevenly); stops after
``duration`` or as soon as ``stop_file`` exists. Receive times ``t`` are
``time.monotonic()`` (system-wide, comparable with the test's). Prints
``{"t_start", "risk": [{t, ns, stamp, level, squeal, v, g, finite}], "vib": [[t, ns]],
"vib_nonfinite": n, "diag": [{t, stamp, status}], "inputs": {topic: [[t, stamp]]}}``.
"""

import json
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState

from brake_squeal_msgs.msg import SquealRisk, VibrationState

import common

STALE = 3


def main():
    cfg = json.loads(sys.argv[1])
    node = common.start("fault_listener")
    specs = []
    for ns in cfg.get("ns", [""]):
        specs.append((("risk", ns), SquealRisk, ns + "/brake_squeal/risk", common.depth(500)))
        if cfg.get("vib", True):
            specs.append((("vib", ns), VibrationState, ns + "/brake_squeal/vibration",
                          common.depth(4000)))
        if cfg.get("inputs", False):
            for typ, topic in ((FluidPressure, "/brake/pressure"), (JointState, "/wheel/speed")):
                specs.append((("input", ns + topic), typ, ns + topic, qos_profile_sensor_data))
    if cfg.get("diag", True):
        specs.append((("diag", ""), DiagnosticArray, "/diagnostics", common.depth(50)))
    inbox = common.Inbox(node, specs)
    out = dict(risk=[], vib=[], vib_nonfinite=0, diag=[], inputs={}, t_start=time.monotonic())
    t_end = time.monotonic() + cfg["duration"]
    stop_file = cfg.get("stop_file")
    print("listening", file=sys.stderr, flush=True)
    live = False
    assessed = False
    want_inputs = {spec[0][1] for spec in specs if spec[0][0] == "input"}
    while time.monotonic() < t_end and not (stop_file and os.path.exists(stop_file)):
        got = False
        for (key, ns), m in inbox.take():
            got = True
            now = time.monotonic()
            if key == "vib":
                out["vib"].append([now, ns])
                if not common.finite(m, common.VIB_FIELDS):
                    out["vib_nonfinite"] += 1
            elif key == "risk":
                out["risk"].append(dict(t=now, ns=ns, stamp=common.stamp_ns(m), level=int(m.level),
                                        squeal=bool(m.squeal), v=m.sliding_speed, g=m.max_real_part,
                                        finite=common.finite(m, common.RISK_FIELDS)))
                assessed |= m.level != STALE
            elif key == "input":
                out["inputs"].setdefault(ns, []).append([now, common.stamp_ns(m)])
            else:
                out["diag"].append(dict(t=now, stamp=common.stamp_ns(m),
                                        status=common.diag_status(m)))
        if not live and assessed and want_inputs <= set(out["inputs"]):
            live = True
            print("live", file=sys.stderr, flush=True)
        if not got:
            time.sleep(0.002)
    common.finish(node, out)


if __name__ == "__main__":
    main()

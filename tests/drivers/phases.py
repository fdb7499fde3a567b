"""Phase driver of tests/test_node.py: plays phases of inputs at 1 kHz and records what the node
publishes.

Command line::

    python tests/drivers/phases.py CFG_JSON [--ros-args ...]

CFG_JSON: ``{"phases": [{"dur": s, "speed": m/s, "pressure": Pa, "pressure_on": bool,
"wheel_on": bool, "bad": [kind, ...]}, ...], "joint": "wheel", "pad": 0.1, "tail": s,
"warmup": bool}``;
``bad`` kinds (sent as every other sample): nan_pressure, inf_pressure, neg_pressure,
empty_js, wrong_joint, nan_speed, back_stamp (5 s in the past). Input stamps are the wall
clock at the start plus 1 ms per sample. ROS arguments after CFG_JSON apply to this
driver's node (e.g. its namespace).

It waits for the node (both inputs matched, then the node's risk stream, which runs
without inputs too; with ``warmup``, also until the node assesses this driver's inputs,
sending the first phase's samples meanwhile: DDS may match the node to a new publisher
seconds after the publisher to the node), plays the phases, listens ``tail`` s more
(default 0.3) and prints
``{"t0": monotonic start [s], "phases": [start of each phase, end] [s since t0],
"phase_stamps": [input stamp at each phase start, at the end] [ns],
"risk": [{t, stamp, squeal, level, g, v, f, finite, reason, modes, mode_squeal, mode_g}],
"vib_t": [s], "vib_stamp": [ns], "vib_nonfinite": n, "vib_last": {y_dot, mode_y_dot,
mode_y_dot_peak, mode_freq}, "squeal": [[t, flag]], "diag": [{t, stamp, status}]}``
(``t``: receive time [s since t0]; ``status`` as ``common.diag_status``).
"""

import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal.ros.util import wait_for_subscribers
from brake_squeal_msgs.msg import SquealRisk, VibrationState

import common

BAD_PRESSURE = {"nan_pressure": math.nan, "inf_pressure": math.inf, "neg_pressure": -1.0e5}


class Recorder:
    def __init__(self, node):
        self.inbox = common.Inbox(node, [
            ("risk", SquealRisk, "brake_squeal/risk", common.depth(500)),
            ("vib", VibrationState, "brake_squeal/vibration", common.depth(2000)),
            ("squeal", Bool, "brake_squeal/squeal", common.LATCHED),
            ("diag", DiagnosticArray, "/diagnostics", common.depth(50))])
        self.squeal = []
        self.restart()

    def restart(self):
        """Forget what was received (but the latched flag) and restart the time base."""
        self.t0 = time.monotonic()
        self.out = dict(t0=self.t0, risk=[], vib_t=[], vib_stamp=[], vib_nonfinite=0,
                        squeal=self.squeal, diag=[], phases=[], phase_stamps=[])

    def poll(self):
        out = self.out
        now = time.monotonic() - self.t0
        for key, m in self.inbox.take():
            if key == "risk":
                out["risk"].append(dict(t=now, stamp=common.stamp_ns(m), squeal=m.squeal,
                                        level=m.level, g=m.max_real_part, v=m.sliding_speed,
                                        f=m.brake_force, finite=common.finite(m, common.RISK_FIELDS),
                                        reason=m.reason, modes=list(m.mode_names),
                                        mode_squeal=[bool(b) for b in m.mode_squeal],
                                        mode_g=list(m.mode_max_real_part)))
            elif key == "vib":
                out["vib_t"].append(now)
                out["vib_stamp"].append(common.stamp_ns(m))
                out["vib_last"] = dict(y_dot=m.y_dot, mode_y_dot=list(m.mode_y_dot),
                                       mode_y_dot_peak=list(m.mode_y_dot_peak),
                                       mode_freq=list(m.mode_dominant_freq_hz))
                if not common.finite(m, common.VIB_FIELDS):
                    out["vib_nonfinite"] += 1
            elif key == "squeal":
                self.squeal.append([now, m.data])
            else:
                out["diag"].append(dict(t=now, stamp=common.stamp_ns(m),
                                        status=common.diag_status(m)))


def samples(ph, joint, pad, stamp_ns):
    """The (pressure, joint state) messages of a phase, one per ms from ``stamp_ns`` on."""
    bad = ph.get("bad", [])
    for i in range(int(ph["dur"] * 1000)):
        stamp_ns += 1_000_000
        kind = bad[i % len(bad)] if bad and i % 2 == 1 else None
        st = stamp_ns - 5_000_000_000 if kind == "back_stamp" else stamp_ns
        fp = FluidPressure()
        fp.header.stamp.sec, fp.header.stamp.nanosec = st // 1_000_000_000, st % 1_000_000_000
        fp.fluid_pressure = BAD_PRESSURE.get(kind, ph["pressure"])
        js = JointState()
        js.header.stamp = fp.header.stamp
        js.name, js.velocity = [joint], [ph["speed"] / pad]
        if kind == "empty_js":
            js.name, js.velocity = [], []
        elif kind == "wrong_joint":
            js.name = ["spindle"]
        elif kind == "nan_speed":
            js.velocity = [math.nan]
        yield i, fp, js


def play(rec, pubs, ph, cfg, clock, until=None):
    """Send a phase's samples, one per ms of the schedule ``clock`` = [t0, k, stamp_ns]
    (advanced in place), polling the node's outputs every other sample; stop early once
    ``until()`` holds (checked at the polls)."""
    pp, pw = pubs
    for i, fp, js in samples(ph, cfg.get("joint", "wheel"), cfg.get("pad", 0.1), clock[2]):
        d = clock[0] + clock[1] * 1e-3 - time.monotonic()
        if d > 0:
            time.sleep(d)
        clock[1] += 1
        clock[2] += 1_000_000
        if ph.get("pressure_on", True):
            pp.publish(fp)
        if ph.get("wheel_on", True):
            pw.publish(js)
        if i % 2 == 0:
            rec.poll()
            if until is not None and until():
                return


def main():
    cfg = json.loads(sys.argv[1])
    node = common.start("test_driver", sys.argv[2:])
    pubs = (node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data),
            node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data))
    rec = Recorder(node)
    wait_for_subscribers(pubs, 1, 15.0)
    time.sleep(0.3)
    # both directions matched: wait for the node's risk stream (50 Hz, STALE without inputs) too
    common.wait_until(lambda: rec.out["risk"], 15.0, between=rec.poll)
    clock = [time.monotonic(), 0, time.time_ns()]
    if cfg.get("warmup", False):
        # the first phase's samples until the node assesses them (a risk that is not STALE)
        play(rec, pubs, dict(cfg["phases"][0], dur=15.0, bad=[]), cfg, clock,
             until=lambda: any(r["level"] != 3 for r in rec.out["risk"]))
    rec.restart()
    out = rec.out
    clock = [rec.t0, 0, max(clock[2], time.time_ns())]   # stamps: near the wall clock, never back
    for ph in cfg["phases"]:
        out["phases"].append(time.monotonic() - rec.t0)
        out["phase_stamps"].append(clock[2] + 1_000_000)
        play(rec, pubs, ph, cfg, clock)
    out["phases"].append(time.monotonic() - rec.t0)
    out["phase_stamps"].append(clock[2] + 1_000_000)
    common.wait_until(lambda: False, cfg.get("tail", 0.3), 0.005, between=rec.poll)
    rec.poll()
    common.finish(node, out)


if __name__ == "__main__":
    main()

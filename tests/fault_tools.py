"""Helpers for tests/test_faults.py: processes, driver scripts, readings from /proc.

Every ROS process gets its own interpreter (node, bench, listener, clock driver),
all on the test's ROS_DOMAIN_ID over loopback (see rostools.ros_env).
"""

import json
import os
import signal
import subprocess
import threading
import time

from rostools import PY, ros_env

__all__ = ["Proc", "node", "bench", "run_script", "start_script", "result", "rss_mb", "cpu_s",
           "final_counts", "clean_exit", "LISTENER", "SIM_CLOCK", "BUSY",
           "lag_series", "stop_proc", "pin_threads", "start_hog"]


class Proc:
    """A process started from ``cmd`` whose stderr is collected (``.log``).

    ``ready`` (a substring) makes the constructor wait until a stderr line holds it.
    """

    def __init__(self, cmd, env, ready=None, timeout=60.0, stdout=subprocess.DEVNULL):
        self.cmd = list(cmd)
        self.env = env
        self.proc = subprocess.Popen(self.cmd, env=env, stdout=stdout, stderr=subprocess.PIPE,
                                     text=True)
        self.pid = self.proc.pid
        self.log = []
        ev = threading.Event()

        def pump():
            for line in self.proc.stderr:
                self.log.append(line)
                if ready and ready in line:
                    ev.set()
            ev.set()
        self._pump = threading.Thread(target=pump, daemon=True)
        self._pump.start()
        if ready:
            if not ev.wait(timeout) or self.proc.poll() is not None:
                self.kill()
                raise RuntimeError(f"{cmd[:4]} did not start:\n" + "".join(self.log))

    def wait_for(self, text, timeout=30.0):
        """Wait until a stderr line holds ``text`` (False on timeout or exit)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if any(text in line for line in list(self.log)):
                return True
            if self.proc.poll() is not None:
                time.sleep(0.1)
                return any(text in line for line in list(self.log))
            time.sleep(0.02)
        return False

    def alive(self):
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout=15.0):
        """Signal (default SIGINT), wait; SIGKILL if it does not exit. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._pump.join(timeout=5)
        return self.proc.returncode

    def kill(self):
        """SIGKILL (only this process) and reap it."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        return self.proc.returncode

    def text(self):
        return "".join(self.log)


def stop_proc(p):
    """Best-effort clean-up of a Proc or None (for finally blocks)."""
    if p is not None and p.alive():
        p.stop()


def start_node_cmd(args):
    return [PY, "-m", "brake_squeal.node", *args]


def node(domain, args, prefix=(), timeout=60.0):
    """The node (``python -m brake_squeal.node ARGS``, optionally wrapped by ``prefix``)."""
    return Proc([*prefix, *start_node_cmd(args)], ros_env(domain), ready="running", timeout=timeout)


def bench(domain, *args, quiet=True, started=True):
    """``brake-squeal bench ARGS`` in the background (a Proc).

    With ``started`` (needs ``quiet=False``) it returns once the bench has found its
    subscribers (or waited for them) and starts publishing ("bench: profile ..." line).
    """
    p = Proc([PY, "-m", "brake_squeal.cli.ros", "bench", *(["--quiet"] if quiet else []), *args],
             ros_env(domain))
    if started and not quiet and not p.wait_for("bench: profile", 30.0):
        p.kill()
        raise RuntimeError("bench did not start:\n" + p.text())
    return p


def _script_path(tmp_path, text, name):
    f = tmp_path / name
    f.write_text(text)
    return str(f)


def start_script(tmp_path, domain, text, name, cfg, extra=(), ready=None):
    """A driver script in the background; its last stdout line is JSON (see ``result``).

    ``ready``: wait until the script logs this on stderr (LISTENER: "listening").
    """
    p = Proc([PY, _script_path(tmp_path, text, name), json.dumps(cfg), *extra], ros_env(domain),
             stdout=subprocess.PIPE)
    if ready and not p.wait_for(ready, 30.0):
        p.kill()
        raise RuntimeError(f"{name} did not start:\n" + p.text())
    return p


def result(p, timeout=120.0):
    """Wait for a start_script process and return its JSON result."""
    out, _ = p.proc.communicate(timeout=timeout)
    p._pump.join(timeout=5)
    assert p.proc.returncode == 0, p.text()[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def run_script(tmp_path, domain, text, name, cfg, extra=(), timeout=120.0):
    return result(start_script(tmp_path, domain, text, name, cfg, extra), timeout)


def rss_mb(pid):
    """Resident set size of ``pid`` [MB] (VmRSS of /proc/<pid>/status)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for {pid}")


def cpu_s(pid):
    """utime + stime of ``pid`` [s] (all threads)."""
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def clean_exit(p):
    """True if the node process ``p`` exited 0."""
    return p.proc.returncode == 0


def final_counts(log_lines):
    """The node's "final counts: {json}" shutdown line, parsed."""
    for line in reversed(log_lines):
        if "final counts: " in line:
            return json.loads(line.split("final counts: ", 1)[1])
    raise AssertionError("no 'final counts' line in the node log:\n" + "".join(log_lines[-20:]))


def lag_series(bag_path):
    """(log time [s since epoch], lag [ms], overruns, cpu [%]) of the recorded real-time status."""
    from brake_squeal.bag.reader import Bag
    bag = Bag(bag_path)
    dec = bag.decoder()
    out = []
    for m in bag.messages(["/diagnostics"]):
        arr = dec(m)
        for s in arr.status:
            if s.name.endswith("real-time"):
                v = {kv.key: kv.value for kv in s.values}
                out.append((m.log_time_ns * 1e-9, float(v["lag [ms]"]), int(v["overruns"]),
                            float(v["process_cpu [% of one core]"])))
    return out


# ------------------------------------------------------------------ driver scripts
#: Listener: cfg = {"duration": s, "ns": ["", "/fl", ...], "vib": bool, "diag": bool}.
#: Records receptions with time.monotonic() (system-wide, comparable with the test's).
LISTENER = r'''
import json, math, os, sys, time
import rclpy
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from diagnostic_msgs.msg import DiagnosticArray
from brake_squeal_msgs.msg import SquealRisk, VibrationState
from brake_squeal.ros.util import raw_subscription, take_all

cfg = json.loads(sys.argv[1])
rclpy.init(args=["listener"])
node = rclpy.create_node("fault_listener")
subs = []
VF = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
      "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
for ns in cfg.get("ns", [""]):
    specs = [("risk", SquealRisk, ns + "/brake_squeal/risk", 500)]
    if cfg.get("vib", True):
        specs.append(("vib", VibrationState, ns + "/brake_squeal/vibration", 4000))
    for key, typ, topic, depth in specs:
        subs.append((key, ns, typ, raw_subscription(node, typ, topic, QoSProfile(depth=depth))))
if cfg.get("diag", True):
    subs.append(("diag", "", DiagnosticArray,
                 raw_subscription(node, DiagnosticArray, "/diagnostics", QoSProfile(depth=50))))
out = dict(risk=[], vib=[], vib_nonfinite=0, diag=[], t_start=time.monotonic())
t_end = time.monotonic() + cfg["duration"]
stop_file = cfg.get("stop_file")
print("listening", file=sys.stderr, flush=True)
while time.monotonic() < t_end and not (stop_file and os.path.exists(stop_file)):
    got = False
    for key, ns, typ, h in subs:
        for r in take_all(h, typ):
            got = True
            now = time.monotonic()
            if key == "vib":
                m = deserialize_message(r[0], typ)
                out["vib"].append([now, ns])
                if not all(math.isfinite(getattr(m, f)) for f in VF):
                    out["vib_nonfinite"] += 1
            elif key == "risk":
                m = deserialize_message(r[0], typ)
                out["risk"].append(dict(t=now, ns=ns, level=int(m.level), squeal=bool(m.squeal),
                                        v=m.sliding_speed, g=m.max_real_part,
                                        finite=all(math.isfinite(x) for x in (
                                            m.max_real_part, m.min_damping_ratio, m.squeal_freq_hz,
                                            m.hopf_margin, m.speed_margin, m.sliding_speed,
                                            m.brake_force))))
            else:
                m = deserialize_message(r[0], typ)
                st = {}
                for s in m.status:
                    lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
                    st[s.name] = dict(level=lvl, message=s.message,
                                      values={kv.key: kv.value for kv in s.values})
                out["diag"].append(dict(t=now, status=st))
    if not got:
        time.sleep(0.002)
print(json.dumps(out))
node.destroy_node()
rclpy.try_shutdown()
'''

#: Simulated clock + inputs + listener in one process. cfg = {"start_s": clock at start [s],
#: "rate": Hz of /clock and of each input, "phases": [{"kind": "run"|"pause"|"jump", "dur": s,
#: "by": s (jump)}], "speed": m/s, "pressure": Pa, "stamp": "sim"|"wall"}.
SIM_CLOCK = r'''
import json, math, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from diagnostic_msgs.msg import DiagnosticArray
from brake_squeal_msgs.msg import SquealRisk, VibrationState
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.ros.util import raw_subscription, take_all, wait_for_subscribers

cfg = json.loads(sys.argv[1])
rclpy.init(args=["sim_clock"])
node = rclpy.create_node("sim_clock_driver")
pc = node.create_publisher(Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
pp = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
pw = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
subs = {key: (typ, raw_subscription(node, typ, topic, QoSProfile(depth=depth)))
        for key, typ, topic, depth in (("risk", SquealRisk, "brake_squeal/risk", 500),
                                       ("vib", VibrationState, "brake_squeal/vibration", 4000),
                                       ("diag", DiagnosticArray, "/diagnostics", 50))}
wait_for_subscribers((pc, pp), 1, 15.0)
VF = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
      "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
out = dict(vib=[], risk=[], diag=[], nonfinite=0, phases=[], clock=[])
clock_ns = int(cfg["start_s"] * 1e9)
t0 = time.monotonic()

def poll(now_clock):
    for key, (typ, h) in subs.items():
        for raw, _info in take_all(h, typ):
            m = deserialize_message(raw, typ)
            t = time.monotonic() - t0
            if key == "diag":
                st = {}
                for s in m.status:
                    lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
                    st[s.name] = dict(level=lvl, message=s.message,
                                      values={kv.key: kv.value for kv in s.values})
                out["diag"].append(dict(t=t, clock=now_clock, status=st))
                continue
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            if key == "vib":
                fin = all(math.isfinite(getattr(m, f)) for f in VF)
                out["vib"].append([t, now_clock, stamp])
            else:
                fin = all(math.isfinite(x) for x in (m.max_real_part, m.min_damping_ratio,
                                                     m.squeal_freq_hz, m.hopf_margin,
                                                     m.speed_margin, m.sliding_speed, m.brake_force))
                out["risk"].append(dict(t=t, clock=now_clock, stamp=stamp, level=int(m.level),
                                        squeal=bool(m.squeal)))
            if not fin:
                out["nonfinite"] += 1

period = 1.0 / cfg["rate"]
k = 0
for ph in cfg["phases"]:
    out["phases"].append(dict(kind=ph["kind"], t=time.monotonic() - t0, clock=clock_ns))
    if ph["kind"] == "jump":
        clock_ns -= int(ph["by"] * 1e9)
        continue
    t_ph = time.monotonic()
    n = int(ph["dur"] * cfg["rate"])
    for i in range(n):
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
            pp.publish(pack_fluid_pressure(st // 1_000_000_000, st % 1_000_000_000, cfg["pressure"]))
            pw.publish(pack_joint_state(st // 1_000_000_000, st % 1_000_000_000, "wheel",
                                        cfg["speed"] / 0.1))
        if i % 2 == 0:
            poll(clock_ns)
out["phases"].append(dict(kind="end", t=time.monotonic() - t0, clock=clock_ns))
t_w = time.monotonic() + 0.3
while time.monotonic() < t_w:
    poll(clock_ns)
    time.sleep(0.005)
print(json.dumps(out))
node.destroy_node()
rclpy.try_shutdown()
'''

#: A CPU hog (no ROS): spins until killed.
BUSY = "while True:\n    pass\n"


def pin_threads(pid, cpus):
    """Pin every thread of ``pid`` to ``cpus`` (sched_setaffinity(pid) alone moves only the
    main thread). Returns the number of threads pinned."""
    n = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
            n += 1
        except OSError:
            pass
    return n


def start_hog(cpus=None, nice=0):
    """A busy process, optionally pinned to ``cpus`` and at niceness ``nice`` (a negative
    value needs root; without it the hog runs at the default priority).

    Returns (Popen, niceness it actually got).
    """
    def prep():
        if cpus:
            os.sched_setaffinity(0, cpus)
        try:
            os.nice(nice)
        except OSError:
            pass
    p = subprocess.Popen([PY, "-c", BUSY], preexec_fn=prep)
    time.sleep(0.05)
    try:
        got = os.getpriority(os.PRIO_PROCESS, p.pid)
    except OSError:
        got = None
    return p, got

"""Load benchmark of the node: CPU share, real-time lag, input-to-risk latency.

:func:`bench_node` starts ``brake_squeal_node`` in a subprocess and a driver in a
second subprocess (real DDS over loopback, LOCALHOST discovery, UDPv4, a private
ROS_DOMAIN_ID). The driver publishes both inputs at 1 kHz each, playing the
steps 2.5 <-> 3.5 m/s every ``STEP_PERIOD_S`` (0.2 s) at 1 MPa, so the squeal flag
flips five times a second (300 latency samples per minute), and records

* latency: time from publishing the first input sample of a speed step
  (``time.time_ns()`` just before publish) to the DDS reception timestamp of
  the first SquealRisk that reflects it (squeal flag of the new speed);
* the node's real-time lag and overruns from its /diagnostics;
* the node's CPU from /proc/<pid>/stat (utime + stime, all threads) over the
  measurement window (start-up excluded).
"""

import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time

__all__ = ["bench_node", "DRIVER"]

#: Speed step period of the latency probe [s].
STEP_PERIOD_S = 0.2

#: Driver script (run with the venv's python): argv = duration [s], rate [Hz], step period [s].
DRIVER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, JointState
from diagnostic_msgs.msg import DiagnosticArray
from brake_squeal_msgs.msg import SquealRisk
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.ros.util import raw_subscription, take_all

duration, rate, step = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("bench_driver")
pp = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
pw = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
subs = {key: (typ, raw_subscription(node, typ, topic, QoSProfile(depth=500)))
        for key, typ, topic in (("risk", SquealRisk, "brake_squeal/risk"),
                                ("diag", DiagnosticArray, "/diagnostics"))}
t_end = time.monotonic() + 10
while (pp.get_subscription_count() == 0 or pw.get_subscription_count() == 0
       or subs and node.count_publishers("brake_squeal/risk") == 0) and time.monotonic() < t_end:
    time.sleep(0.05)
period = 1.0 / rate
t0 = time.monotonic()
k = 0
pending = None          # (publish time ns, expected squeal)
lat, diags, risks = [], [], 0
speed = None
def poll():
    global pending, risks
    for key, (typ, h) in subs.items():
        for r in take_all(h, typ):
            if key == "risk":
                risks += 1
                if pending is not None:
                    m = deserialize_message(r[0], typ)
                    if m.squeal == pending[1] and m.level != 3:
                        lat.append((r[1]["received_timestamp"] - pending[0]) * 1e-6)
                        pending = None
            else:
                m = deserialize_message(r[0], typ)
                for s in m.status:
                    if s.name.endswith("real-time"):
                        v = {kv.key: kv.value for kv in s.values}
                        diags.append(dict(t=time.monotonic() - t0, lag_ms=float(v["lag [ms]"]),
                                          overruns=int(v["overruns"]),
                                          cpu=float(v["process_cpu [% of one core]"])))
while True:
    t = k * period
    if t >= duration:
        break
    d = t0 + t - time.monotonic()
    if d > 0:
        time.sleep(d)
    new_speed = 2.5 if int(t / step) % 2 == 0 else 3.5
    ns = time.time_ns()
    if new_speed != speed and t > 1.0 and pending is None:
        pending = (ns, new_speed < 3.0)
    elif new_speed != speed and t > 1.0:
        pending = (ns, new_speed < 3.0)   # previous step never seen: count a new one
    speed = new_speed
    sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
    pp.publish(pack_fluid_pressure(sec, nsec, 1.0e6))
    pw.publish(pack_joint_state(sec, nsec, "wheel", speed / 0.1))
    k += 1
    poll()
time.sleep(0.2)
poll()
print(json.dumps(dict(latency_ms=lat, diagnostics=diags, risks=risks, samples=k,
                      wall_s=time.monotonic() - t0)))
node.destroy_node()
rclpy.try_shutdown()
'''


#: Scheduling-jitter probe (cyclictest-like, argv = duration [s]): lateness of 2 ms sleeps
#: on the node's CPU, i.e. what any process there sees from the machine, not from the node.
JITTER = r'''
import json, sys, time
end = time.monotonic() + float(sys.argv[1])
late = []
while True:
    t = time.monotonic()
    if t >= end:
        break
    time.sleep(0.002)
    late.append((time.monotonic() - t - 0.002) * 1e3)
late.sort()
q = lambda f: late[min(len(late) - 1, int(round(f * (len(late) - 1))))]
print(json.dumps(dict(p50=q(0.5), p99=q(0.99), max=late[-1], n=len(late),
                      over_10ms=sum(x > 10.0 for x in late))))
'''


def _cpu_ticks(pid):
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return int(parts[11]) + int(parts[12])


def _percentile(xs, q):
    if not xs:
        return None
    xs = sorted(xs)
    i = min(len(xs) - 1, max(0, int(round(q / 100.0 * (len(xs) - 1)))))
    return xs[i]


def _cpus(which):
    """preexec_fn giving the child its own CPU when there are >= 2 (scripts/bench pins
    itself to one CPU and children would inherit that, sharing a core with the driver)."""
    n = os.cpu_count() or 1
    if not hasattr(os, "sched_setaffinity") or n < 2:
        return None
    cpus = {0} if which == "node" else set(range(1, n))
    return lambda: os.sched_setaffinity(0, cpus)


def bench_node(duration=60.0, rate_hz=1000.0, domain_id=None, python=None):
    """Run the node under load and return its figures.

    Parameters
    ----------
    duration : float
        Measured load duration [s] (inputs at ``rate_hz`` each).
    rate_hz : float
        Rate of each input topic [Hz].
    domain_id : int, optional
        ROS_DOMAIN_ID (default: random in 140-160, clear of the test suite's domains).
    python : str, optional
        Interpreter (default: this one).

    Returns
    -------
    dict
        ``node_cpu_percent_one_core``, ``latency_ms`` {p50, p99, max, n},
        ``lag_ms`` {first, last, max}, ``overruns``, ``risk_rate_hz``,
        ``machine_wakeup_lateness_ms`` {p50, p99, max, n, over_10ms} (scheduling jitter
        of an idle process on the node's CPU), and how each was measured.
    """
    python = python or sys.executable
    env = dict(os.environ)
    env.setdefault("HOME", tempfile.gettempdir())
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", FASTDDS_BUILTIN_TRANSPORTS="UDPv4",
               ROS_DOMAIN_ID=str(domain_id if domain_id is not None else random.randint(140, 160)))
    node = subprocess.Popen([python, "-m", "brake_squeal.ros.node"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_cpus("node"))
    try:
        line = node.stderr.readline()          # the "running" log line: warm and spinning
        if "running" not in line:
            raise RuntimeError(f"node did not start: {line.strip()}")
        threading.Thread(target=node.stderr.read, daemon=True).start()   # keep the pipe drained
        with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
            f.write(DRIVER)
            driver_path = f.name
        drv = subprocess.Popen([python, driver_path, str(duration + 2.0), str(rate_hz),
                                str(STEP_PERIOD_S)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=_cpus("driver"))
        time.sleep(3.0)                          # discovery + the first second of the profile
        jit = subprocess.Popen([python, "-c", JITTER, str(max(1.0, duration - 1.0))],
                               stdout=subprocess.PIPE, text=True, preexec_fn=_cpus("node"))
        c0, w0 = _cpu_ticks(node.pid), time.monotonic()
        time.sleep(max(1.0, duration - 1.0))
        c1, w1 = _cpu_ticks(node.pid), time.monotonic()
        jitter = json.loads(jit.communicate(timeout=60)[0])
        out, err = drv.communicate(timeout=duration + 60)
        os.unlink(driver_path)
        if drv.returncode != 0:
            raise RuntimeError(f"driver failed: {err.strip().splitlines()[-1:]}")
        res = json.loads(out.strip().splitlines()[-1])
    finally:
        if node.poll() is None:
            node.send_signal(2)
            try:
                node.wait(timeout=10)
            except subprocess.TimeoutExpired:
                node.kill()
    hz = os.sysconf("SC_CLK_TCK")
    lat = res["latency_ms"]
    diags = res["diagnostics"]
    return {
        "node_cpu_percent_one_core": 100.0 * (c1 - c0) / hz / (w1 - w0),
        "cpu_target_percent": 30.0,
        "latency_ms": {"p50": _percentile(lat, 50), "p99": _percentile(lat, 99),
                       "max": max(lat) if lat else None, "n": len(lat)},
        "latency_target_p99_ms": 5.0,
        "machine_wakeup_lateness_ms": jitter,
        "lag_ms": {"first": diags[0]["lag_ms"] if diags else None,
                   "last": diags[-1]["lag_ms"] if diags else None,
                   "max": max(d["lag_ms"] for d in diags) if diags else None},
        "overruns": diags[-1]["overruns"] if diags else None,
        "risk_rate_hz": res["risks"] / res["wall_s"],
        "inputs_hz_each": rate_hz,
        "duration_s": duration,
        "placement": "node on CPU 0, driver on the other CPUs" if _cpus("node") else "shared",
        "method": "node and driver in separate processes over DDS (loopback, UDPv4); CPU = "
                  "utime+stime of the node process from /proc over the load window; latency = "
                  "publish of the first sample of a 2.5<->3.5 m/s step (every 0.2 s) to DDS reception of the "
                  "first SquealRisk with the new squeal flag; lag from the node's diagnostics; "
                  "machine wakeup lateness = how late a 2 ms sleep returns in a separate idle "
                  "process on the node's CPU during the load window (the machine's scheduling "
                  "jitter: a latency tail that size is the machine's, not the node's)",
    }


if __name__ == "__main__":
    print(json.dumps(bench_node(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0), indent=1))

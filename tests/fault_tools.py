"""Helpers for tests/test_faults.py: the bench, the listener and clock drivers, readings from /proc.

Every ROS process gets its own interpreter (node, bench, listener, clock driver),
all on the test's ROS_DOMAIN_ID over loopback (see rostools.ros_env). Processes are
:class:`rostools.Proc` (re-exported here with ``node``, ``stop_proc`` and ``result``); the
driver programs live in tests/drivers/ (listener.py, sim_clock.py, busy.py).
"""

import json
import os
import subprocess
import time

from rostools import DRIVERS, PY, Proc, driver, node, result, ros_env, run_driver, stop_proc

__all__ = ["Proc", "node", "bench", "listener", "sim_clock", "result", "rss_mb", "cpu_s",
           "final_counts", "clean_exit", "lag_series", "stop_proc", "pin_threads", "start_hog"]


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


def listener(domain, **cfg):
    """tests/drivers/listener.py with ``cfg`` (see its docstring), returned once it listens."""
    return driver("listener", domain, json.dumps(cfg), ready="listening")


def sim_clock(domain, timeout=90.0, **cfg):
    """tests/drivers/sim_clock.py with ``cfg`` run to its end: its result."""
    return run_driver("sim_clock", domain, json.dumps(cfg), timeout=timeout)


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
    p = subprocess.Popen([PY, str(DRIVERS / "busy.py")], preexec_fn=prep)
    time.sleep(0.05)
    try:
        got = os.getpriority(os.PRIO_PROCESS, p.pid)
    except OSError:
        got = None
    return p, got

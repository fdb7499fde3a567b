"""Load benchmark of the node: CPU share, real-time lag, input-to-risk latency.

:func:`bench_node` starts ``brake_squeal_node`` in a subprocess and a driver in a
second subprocess (real DDS over loopback, LOCALHOST discovery, UDPv4, a private
ROS_DOMAIN_ID). The driver publishes both inputs at 1 kHz each, playing the
steps 2.5 <-> 3.5 m/s every ``STEP_PERIOD_S`` (0.2 s) at 1 MPa, so the squeal flag
flips five times a second (300 latency samples per minute), and records

* latency: time from publishing the first wheel-speed sample of a speed step
  (``time.time_ns()`` just before publish) to the DDS reception timestamp of
  the first SquealRisk that reflects it (squeal flag of the new speed), and of the
  ``brake_squeal/squeal`` Bool flag;
* the node's real-time lag and overruns from its /diagnostics;
* the node's CPU from /proc/<pid>/stat (utime + stime, all threads) over the
  measurement window (start-up excluded).

The driver and the machine's wake-up lateness probe are the programs
:mod:`brake_squeal.ros.bench_programs.node_load` and :mod:`brake_squeal.ros.bench_programs.wakeup_probe`
(``python -m``). With ``floor=True`` the node's place is taken by
:mod:`brake_squeal.ros.bench_programs.echo_floor`, an rclpy echo that flips the flag and does
nothing else: the latency floor of DDS, the wake-ups and rclpy on this machine, measured
the same way.

Owns: the node load benchmark (processes, placement on CPUs, the figures).
May import: the standard library; rclpy only in the subprocesses it starts.
"""

import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time

__all__ = ["bench_node", "DRIVER_MODULE", "PROBE_MODULE", "FLOOR_MODULE"]

#: Speed step period of the latency probe [s].
STEP_PERIOD_S = 0.2

#: The driver (inputs, latency, diagnostics) and the scheduling-jitter probe, run as modules:
#: ``python -m MODULE ARGS`` (see their docstrings for the command lines).
DRIVER_MODULE = "brake_squeal.ros.bench_programs.node_load"
PROBE_MODULE = "brake_squeal.ros.bench_programs.wakeup_probe"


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


#: The echo that stands in for the node with ``floor=True``.
FLOOR_MODULE = "brake_squeal.ros.bench_programs.echo_floor"


def _summary(xs):
    return {"p50": _percentile(xs, 50), "p99": _percentile(xs, 99),
            "max": max(xs) if xs else None, "n": len(xs)}


def bench_node(duration=60.0, rate_hz=1000.0, domain_id=None, python=None, params_file=None,
               speeds=(2.5, 3.5), node_args=(), floor=False, mic_rate_hz=0.0,
               state_subscriber=False):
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
    params_file : str, optional
        The node's parameter file (e.g. a bank; default the paper's mode).
    speeds : (float, float)
        The step's speeds [m/s]: the node squeals at the first, not at the second.
    node_args : sequence of str
        More arguments of the node (e.g. ``["--wake-on-input"]``).
    floor : bool
        Run the echo :data:`FLOOR_MODULE` instead of the node (the latency floor).
    mic_rate_hz : float
        A microphone stream beside the inputs at this sample rate (S16LE mono, 1024-sample
        chunks; 0: none), for the node's CPU with its detector at work.
    state_subscriber : bool
        The driver also subscribes to the node's VibrationState stream (1 kHz; the node
        assembles and publishes its states only for a subscriber or a recording).

    Returns
    -------
    dict
        ``node_cpu_percent_one_core``, ``latency_ms`` {p50, p99, max, n} (to the
        SquealRisk), ``flag_latency_ms`` (to the Bool flag),
        ``lag_ms`` {first, last, max}, ``overruns``, ``risk_rate_hz``,
        ``machine_wakeup_lateness_ms`` {p50, p99, max, n, over_10ms} (scheduling jitter
        of an idle process on the node's CPU), and how each was measured.
    """
    python = python or sys.executable
    env = dict(os.environ)
    env.setdefault("HOME", tempfile.gettempdir())
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", FASTDDS_BUILTIN_TRANSPORTS="UDPv4",
               ROS_DOMAIN_ID=str(domain_id if domain_id is not None else random.randint(140, 160)))
    extra = (["--params-file", str(params_file)] if params_file else []) + list(node_args)
    cmd = ([python, "-m", FLOOR_MODULE, repr(0.5 * (speeds[0] + speeds[1]))] if floor
           else [python, "-m", "brake_squeal.ros.node", *extra])
    node = subprocess.Popen(cmd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_cpus("node"))
    try:
        res, jitter, cpu_percent = _measure_load(node, python, env, duration, rate_hz, speeds,
                                                 mic_rate_hz, state_subscriber)
    finally:
        if node.poll() is None:
            node.send_signal(2)
            try:
                node.wait(timeout=10)
            except subprocess.TimeoutExpired:
                node.kill()
    diags = res["diagnostics"]
    return {
        "node_cpu_percent_one_core": cpu_percent,
        "cpu_target_percent": 30.0,
        "latency_ms": _summary(res["latency_ms"]),
        "flag_latency_ms": _summary(res.get("flag_latency_ms", [])),
        "latency_target_ms": {"p50": 0.5, "p99": 1.0},
        "machine_wakeup_lateness_ms": jitter,
        "lag_ms": {"first": diags[0]["lag_ms"] if diags else None,
                   "last": diags[-1]["lag_ms"] if diags else None,
                   "max": max(d["lag_ms"] for d in diags) if diags else None},
        "overruns": diags[-1]["overruns"] if diags else None,
        "risk_rate_hz": res["risks"] / res["wall_s"],
        "inputs_hz_each": rate_hz,
        "params_file": str(params_file) if params_file else "paper.yaml (one mode)",
        "node_args": list(node_args),
        "process": FLOOR_MODULE if floor else "brake_squeal.ros.node",
        "step_speeds_m_s": list(speeds),
        "microphone_hz": mic_rate_hz,
        "microphone_chunks": res.get("mic_chunks", 0),
        "state_subscriber": bool(state_subscriber),
        "states_received_hz": res.get("states", 0) / res["wall_s"],
        "duration_s": duration,
        "placement": "node on CPU 0, driver on the other CPUs" if _cpus("node") else "shared",
        "method": "node and driver in separate processes over DDS (loopback, UDPv4); CPU = "
                  "utime+stime of the node process from /proc over the load window; latency = "
                  f"publish of the first wheel-speed sample of a {speeds[0]:g}<->{speeds[1]:g} m/s step (every 0.2 s) to DDS reception of the "
                  "first SquealRisk with the new squeal flag (flag latency: of the Bool flag); lag from the node's diagnostics; "
                  "machine wakeup lateness = how late a 2 ms sleep returns in a separate idle "
                  "process on the node's CPU during the load window (the machine's scheduling "
                  "jitter: a latency tail that size is the machine's, not the node's)",
    }


def _measure_load(node, python, env, duration, rate_hz, speeds, mic_rate_hz=0.0,
                  state_subscriber=False):
    """With the node process ``node`` started: run the input driver and the wake-up probe
    beside it for ``duration`` [s]; (the driver's result, the probe's lateness figures, the
    node's CPU over the load window [% of one core])."""
    line = node.stderr.readline()          # the "running" log line: warm and spinning
    if "running" not in line:
        raise RuntimeError(f"node did not start: {line.strip()}")
    threading.Thread(target=node.stderr.read, daemon=True).start()   # keep the pipe drained
    drv = subprocess.Popen([python, "-m", DRIVER_MODULE, str(duration + 2.0), str(rate_hz),
                            str(STEP_PERIOD_S), *map(str, speeds), str(mic_rate_hz),
                            "1" if state_subscriber else "0"], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=_cpus("driver"))
    # lateness of 2 ms sleeps on the node's CPU: what any process there sees from the
    # machine (its scheduling jitter), not from the node. Started now so that its
    # interpreter's start-up falls before the window it measures (it waits for it).
    t_window = time.monotonic() + 3.0        # discovery + the first second of the profile
    jit = subprocess.Popen([python, "-m", PROBE_MODULE, str(max(1.0, duration - 1.0)),
                            "--start-at", repr(t_window)],
                           stdout=subprocess.PIPE, text=True, preexec_fn=_cpus("node"))
    time.sleep(max(0.0, t_window - time.monotonic()))
    c0, w0 = _cpu_ticks(node.pid), time.monotonic()
    time.sleep(max(1.0, duration - 1.0))
    c1, w1 = _cpu_ticks(node.pid), time.monotonic()
    jitter = json.loads(jit.communicate(timeout=60)[0])
    out, err = drv.communicate(timeout=duration + 60)
    if drv.returncode != 0:
        raise RuntimeError(f"driver failed: {err.strip().splitlines()[-1:]}")
    res = json.loads(out.strip().splitlines()[-1])
    return res, jitter, 100.0 * (c1 - c0) / os.sysconf("SC_CLK_TCK") / (w1 - w0)


if __name__ == "__main__":
    print(json.dumps(bench_node(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0), indent=1))

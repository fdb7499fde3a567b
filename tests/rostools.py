"""Helpers for ROS tests: processes on a private domain over loopback-only DDS, the test
drivers (tests/drivers/), and what the machine's scheduling allows a timing assertion.

Timing assertions. A 2-core VM holds processes up now and then (10-150 ms when busy, more
with another busy process): a fixed margin is either too tight for such a machine or too
loose to catch a slow node. So a timing assertion here states the property (the order of
events) and bounds the delay by what the machine showed during the same test:
:func:`slack` = a small base (delivery and polling on a quiet machine) plus, per process
wake-up on the path (a "hop"), the worst hold-up seen in that time window by
:class:`LatenessProbe` (processes that sleep 2 ms, one per CPU, and record how late they
wake) or as a gap in a periodic stream the test received (e.g. the node's 50 Hz risk).
"""

import array
import atexit
import bisect
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path


__all__ = ["PY", "DRIVERS", "ros_env", "Proc", "stop_proc", "node", "driver", "result",
           "run_driver", "LatenessProbe", "machine_probe", "held_up", "slack", "gap_excess",
           "cpu_pressure_s", "BASE_S"]

PY = sys.executable
#: The test drivers: programs run as ``python tests/drivers/NAME.py ARGS`` (see their docstrings).
DRIVERS = Path(__file__).resolve().parent / "drivers"
#: Delivery and polling of one event chain on a quiet machine [s] (DDS over loopback ~1 ms,
#: the node's 2 ms tick, the drivers' 2 ms polls; p99 of the node's input-to-risk latency
#: is ~3 ms when quiet): the part of a timing bound that is not the machine's hold-ups.
BASE_S = 0.03


def ros_env(domain, **extra):
    """Environment of a ROS process on ``domain``: LOCALHOST discovery, UDPv4 only."""
    env = dict(os.environ)
    env.setdefault("HOME", tempfile.gettempdir())
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", **extra)
    return env


class Proc:
    """A process started from ``cmd`` whose stderr is collected line by line (``.log``).

    ``ready`` (a substring) makes the constructor wait until a stderr line holds it (and
    kill the process and raise if it does not within ``timeout``). stdout goes to
    ``stdout`` (default: discarded; ``subprocess.PIPE`` for a driver's result), stdin
    comes from ``stdin``.
    """

    def __init__(self, cmd, env, ready=None, timeout=60.0, stdout=subprocess.DEVNULL,
                 stdin=None):
        self.cmd = list(cmd)
        self.env = env
        self.proc = subprocess.Popen(self.cmd, env=env, stdin=stdin, stdout=stdout,
                                     stderr=subprocess.PIPE, text=True)
        self.pid = self.proc.pid
        self.log = []
        self._eof = False
        self._seen = threading.Condition()
        self._pump = threading.Thread(target=self._read_stderr, daemon=True)
        self._pump.start()
        if ready and not self.wait_for(ready, timeout):
            self.kill()
            raise RuntimeError(f"{self.cmd[:4]} did not start:\n" + self.text())

    def _read_stderr(self):
        for line in self.proc.stderr:
            with self._seen:
                self.log.append(line)
                self._seen.notify_all()
        with self._seen:
            self._eof = True
            self._seen.notify_all()

    def wait_for(self, text, timeout=30.0):
        """Wait until a stderr line holds ``text``; False on timeout or if stderr ends first."""
        def seen():
            return any(text in line for line in self.log)
        with self._seen:
            self._seen.wait_for(lambda: seen() or self._eof, timeout)
            return seen()

    def expect(self, text, timeout=60.0):
        """:meth:`wait_for`, but stop the process and raise (with its log) if it never comes."""
        if not self.wait_for(text, timeout):
            self.stop()
            raise RuntimeError(f"{self.cmd[:5]} never said {text!r}:\n" + self.text())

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
        """SIGKILL (only this process) and reap it. Returns the exit code."""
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


def node(domain, args=(), prefix=(), timeout=60.0):
    """The node (``python -m brake_squeal.node ARGS``, optionally wrapped by ``prefix``),
    returned once it logs "running"."""
    return Proc([*prefix, PY, "-m", "brake_squeal.node", *args], ros_env(domain),
                ready="running", timeout=timeout)


def driver(name, env, *args, ready=None, stdin=None, timeout=30.0):
    """``python tests/drivers/NAME.py ARGS`` in the background, stdout piped (see :func:`result`).

    ``env``: an environment or a ROS_DOMAIN_ID; ``ready``: wait until the driver logs
    this on stderr.
    """
    env = env if isinstance(env, dict) else ros_env(env)
    return Proc([PY, str(DRIVERS / f"{name}.py"), *map(str, args)], env, ready=ready,
                timeout=timeout, stdout=subprocess.PIPE, stdin=stdin)


def result(p, timeout=120.0, stdin=None):
    """Wait for a driver (sending ``stdin`` if given) and return its JSON result (last
    stdout line); fails the test with the driver's stderr if it did not exit 0.

    Only stdout is read here: stderr belongs to the Proc's reader thread. (``communicate``
    would read stderr too and can block in a read the reader thread emptied first, while
    the driver blocks writing a large result to a full stdout pipe: a deadlock seen on a
    loaded machine.) A driver that does not finish within ``timeout`` is killed.
    """
    if stdin is not None:
        p.proc.stdin.write(stdin)
        p.proc.stdin.close()
    box = {}
    reader = threading.Thread(target=lambda: box.setdefault("out", p.proc.stdout.read()),
                              daemon=True)
    reader.start()
    reader.join(timeout)
    if reader.is_alive():
        p.kill()
        reader.join(5)
        raise AssertionError(f"driver {p.cmd[1:3]} did not finish within {timeout:g} s:\n"
                             + p.text()[-3000:])
    p.proc.wait(timeout=30)
    p._pump.join(timeout=5)
    assert p.proc.returncode == 0, p.text()[-3000:]
    return json.loads(box["out"].strip().splitlines()[-1])


def run_driver(name, env, *args, timeout=120.0):
    """A driver run to its end: its JSON result."""
    return result(driver(name, env, *args), timeout)


# ---------------------------------------------------------------- the machine's hold-ups
class LatenessProbe:
    """How late this machine wakes a sleeping process, per CPU, while a test runs.

    One process per CPU (pinned to it where the OS allows; tests/drivers/lateness_stream.py)
    sleeps ``interval`` again and again and streams each wake-up to a reader thread here:
    ``time.monotonic()`` at the wake-up (system-wide, so comparable with the drivers'
    receive times) and how late it came [s]. A wake-up late by L means a process on that
    CPU could not run for about L before it. Separate processes, so the test's own threads
    (and the GIL) do not count.
    """

    def __init__(self, interval=0.002, cpus=None):
        self.interval = interval
        if cpus is None:
            cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [None]
        self._samples = {}
        self._procs = []
        self._threads = []
        for cpu in cpus:
            pin = None if cpu is None else (lambda c=cpu: os.sched_setaffinity(0, {c}))
            p = subprocess.Popen([PY, str(DRIVERS / "lateness_stream.py"), str(interval)],
                                 stdout=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                 preexec_fn=pin)
            self._procs.append(p)
            self._samples[cpu] = (array.array("d"), array.array("d"))
            t = threading.Thread(target=self._read, args=(p, *self._samples[cpu]), daemon=True,
                                 name=f"lateness-probe-{cpu}")
            t.start()
            self._threads.append(t)

    @staticmethod
    def _read(p, times, late):
        rest = b""
        fd = p.stdout.fileno()
        while True:
            data = os.read(fd, 65536)
            if not data:
                return
            data = rest + data
            n = len(data) // 16
            vals = array.array("d", data[:16 * n])
            if sys.byteorder != "little":
                vals.byteswap()
            rest = data[16 * n:]
            late.extend(vals[1::2])      # late first: a reader sees times[i] only with late[i]
            times.extend(vals[0::2])

    def _sync(self, t1, timeout=1.0):
        """Wait (briefly) until every CPU's probe has reported a wake-up after ``t1``."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if all(len(ts) and ts[-1] > t1 for ts, _ in self._samples.values()):
                return
            time.sleep(0.01)

    def stop(self):
        """End the probe processes (only those this probe started)."""
        for p in self._procs:
            if p.poll() is None:
                p.kill()
            p.wait()
        for t in self._threads:
            t.join(timeout=1.0)

    def lateness(self, t0, t1):
        """{cpu: [lateness [s] of the wake-ups whose sleep overlapped [t0, t1]]}."""
        self._sync(t1)
        out = {}
        for cpu, (times, late) in self._samples.items():
            n = len(times)                  # appended to concurrently: read a consistent prefix
            lo = bisect.bisect_left(times, t0, 0, n)
            hi = bisect.bisect_right(times, t1 + 10.0, lo, n)
            out[cpu] = [late[i] for i in range(lo, hi)
                        if times[i] - late[i] - self.interval <= t1]
        return out

    def max_late(self, t0, t1):
        """The longest any CPU held a sleeping thread up in [t0, t1] [s] (0 if no wake-up)."""
        return max((max(v) for v in self.lateness(t0, t1).values() if v), default=0.0)

    def percentile(self, q, t0, t1):
        """The ``q``-th percentile (0-100) of the lateness in [t0, t1], all CPUs [s]."""
        xs = sorted(x for v in self.lateness(t0, t1).values() for x in v)
        return xs[min(len(xs) - 1, int(round(q / 100.0 * (len(xs) - 1))))] if xs else 0.0

    def held_s(self, t0, t1, over=0.05):
        """Per CPU the sum of the lateness of wake-ups later than ``over`` in [t0, t1]; the
        largest such sum [s]: about how long a thread there was held up by long stalls."""
        return max((sum(x for x in v if x > over) for v in self.lateness(t0, t1).values()),
                   default=0.0)

    def summary(self, t0, t1):
        """Figures of a window for failure messages: p50, p99, max [ms], wake-ups."""
        n = sum(len(v) for v in self.lateness(t0, t1).values())
        return dict(p50_ms=round(self.percentile(50, t0, t1) * 1e3, 2),
                    p99_ms=round(self.percentile(99, t0, t1) * 1e3, 2),
                    max_ms=round(self.max_late(t0, t1) * 1e3, 2), n=n)


_PROBE = None
_PROBE_LOCK = threading.Lock()


def machine_probe():
    """The session's :class:`LatenessProbe` (started at the first call, runs until exit)."""
    global _PROBE
    with _PROBE_LOCK:
        if _PROBE is None:
            _PROBE = LatenessProbe()
            atexit.register(_PROBE.stop)
        return _PROBE


def cpu_pressure_s():
    """The machine's CPU pressure so far [s]: "some total" of /proc/pressure/cpu, the time in
    which at least one runnable task waited for a CPU (None without PSI). The difference of
    two readings bounds how long any task was kept waiting between them."""
    try:
        with open("/proc/pressure/cpu") as f:
            for line in f:
                if line.startswith("some "):
                    return int(line.rsplit("total=", 1)[1]) * 1e-6
    except (OSError, ValueError, IndexError):
        pass
    return None


def gap_excess(times, period, t0, t1):
    """Largest excess of a gap between consecutive ``times`` over ``period``, for gaps that
    end in [t0, t1] [s]: how long a stream that should arrive every ``period`` was held up."""
    times = sorted(times)
    gaps = [b - a - period for a, b in zip(times, times[1:]) if t0 <= b <= t1 + period]
    return max(gaps, default=0.0)


def held_up(t0, t1, streams=()):
    """The worst hold-up this machine showed in [t0, t1] [s]: the probe's largest wake-up
    lateness and, for each ``(times, period)`` in ``streams`` (a periodic stream the test
    received, e.g. the node's risk at 50 Hz), its largest gap beyond the period."""
    worst = machine_probe().max_late(t0, t1)
    for times, period in streams:
        worst = max(worst, gap_excess(times, period, t0, t1))
    return max(0.0, worst)


def slack(t0, t1, hops, streams=(), base=BASE_S):
    """What a timing bound allows beyond the nominal delay for a chain of ``hops`` process
    wake-ups (e.g. node tick -> diagnostics timer -> listener) in [t0, t1]: ``base`` +
    ``hops`` x :func:`held_up` (each wake-up may meet the worst hold-up once)."""
    return base + hops * held_up(t0, t1, streams)

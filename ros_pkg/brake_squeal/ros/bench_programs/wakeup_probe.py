"""Wake-up lateness probe (cyclictest-like): how late a short sleep returns on this machine.

Owns the measurement of the machine's scheduling jitter, not of any ROS process: a
process (or thread) that does nothing but sleep ``interval`` and records how late it
wakes sees what any process there sees from the machine. Used by the node load benchmark
(:mod:`brake_squeal.ros.node_latency`, on the node's CPU during the load window) and, through
:func:`run`, by the tests' lateness probe (``tests/rostools.py``).

Owns: the wake-up lateness loop and its summary.
May import: the standard library only (no rclpy: it must start fast and measure the
machine, and the tests load it by file, without the package).

Command line::

    python -m brake_squeal.ros.bench_programs.wakeup_probe DURATION [--interval S] [--start-at T]

DURATION and INTERVAL (default 0.002) in seconds; ``--start-at``: a ``time.monotonic()``
value to wait for before measuring (so that the start-up of this interpreter falls
before the window it measures). Prints one JSON line: lateness of the wake-ups [ms]
``{"p50", "p99", "max", "n", "over_10ms"}``.
"""

import argparse
import json
import sys
import time

__all__ = ["run", "summary", "main"]


def run(duration=None, interval=0.002, record=None, should_stop=None):
    """Sleep ``interval`` again and again; measure how late each sleep returns.

    Parameters
    ----------
    duration : float, optional
        Stop after this long [s] (default: until ``should_stop``).
    interval : float
        Requested sleep [s].
    record : callable, optional
        ``record(t_wake, late)`` per wake-up: ``time.monotonic()`` at the wake-up and its
        lateness [s] (time slept minus ``interval``).
    should_stop : callable, optional
        Polled after every wake-up; True stops.

    Returns
    -------
    list of float
        Lateness of every wake-up [s] (empty when ``record`` is given: it got them).
    """
    late = []
    record = record or (lambda _t, x: late.append(x))
    end = None if duration is None else time.monotonic() + duration
    while True:
        t = time.monotonic()
        if end is not None and t >= end:
            break
        time.sleep(interval)
        now = time.monotonic()
        record(now, now - t - interval)
        if should_stop is not None and should_stop():
            break
    return late


def summary(late_s):
    """p50 / p99 / max [ms], count and count over 10 ms of a list of lateness values [s]."""
    late = sorted(x * 1e3 for x in late_s)
    if not late:
        return dict(p50=None, p99=None, max=None, n=0, over_10ms=0)

    def q(f):
        return late[min(len(late) - 1, int(round(f * (len(late) - 1))))]
    return dict(p50=q(0.5), p99=q(0.99), max=late[-1], n=len(late),
                over_10ms=sum(x > 10.0 for x in late))


def main(argv=None):
    ap = argparse.ArgumentParser(prog="wakeup_probe", description=__doc__.split("\n")[0])
    ap.add_argument("duration", type=float, help="how long to measure [s]")
    ap.add_argument("--interval", type=float, default=0.002, help="sleep [s] (default 0.002)")
    ap.add_argument("--start-at", type=float, default=None,
                    help="time.monotonic() at which to start measuring")
    args = ap.parse_args(argv)
    if args.start_at is not None:
        time.sleep(max(0.0, args.start_at - time.monotonic()))
    print(json.dumps(summary(run(args.duration, args.interval))))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Noise-dynamometer command of ``brake-squeal``: ``matrix``.

Owns: its arguments, handler and output (a table, or one JSON object with
``--json``); the schedule is read by :mod:`brake_squeal.schedule`, the
applications are run by :func:`brake_squeal.sim.matrix.run_matrix` and the
summary and report come from :mod:`brake_squeal.matrix`.

May import: the core (schedule, matrix, params, errors, validation),
:mod:`brake_squeal.sim.matrix` and :mod:`brake_squeal.cli.common`; no bag or ROS module.
"""

import json
import sys

from brake_squeal.cli.common import CommandGroup, add_param_options, json_default, progress
from brake_squeal.errors import ParameterError
from brake_squeal.matrix import MIN_SQUEAL_S, json_safe, summarize, write_report
from brake_squeal.params import parse_assignments
from brake_squeal.schedule import SHIPPED_SCHEDULES, load_schedule
from brake_squeal.validation import check_range

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``register(subparsers)`` adds ``matrix``.
register = COMMANDS.register

_MAX_WORKERS = 256
#: Without ``--workers``, schedules with less braking time than this [s] run in process.
_POOL_MIN_S = 30.0


def _workers(text):
    try:
        n = int(text)
    except ValueError:
        raise ParameterError(f"--workers must be a whole number >= 1, got {text!r}") from None
    if not 1 <= n <= _MAX_WORKERS:
        raise ParameterError(f"--workers must be in [1, {_MAX_WORKERS}], got {n}")
    return n


def _matrix_arguments(p):
    p.add_argument("--schedule", default="j2521", metavar="|".join(SHIPPED_SCHEDULES) + "|FILE.yaml",
                   help="test schedule: a shipped one (default j2521, the J2521-style matrix "
                        "ros_pkg/params/schedules/j2521_style.yaml) or a schedule file")
    add_param_options(p)
    p.add_argument("--out", metavar="DIR",
                   help="write matrix.json, applications.csv and the plots into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--workers", default=None, metavar="N",
                   help="1: in this process; N > 1: a pool of N processes (default: the CPUs "
                        "this process may use; in process below 30 s of braking)")
    p.add_argument("--chunk-size", default=None, type=int, metavar="N",
                   help="applications per parallel task (results do not depend on it)")
    p.add_argument("--min-squeal-s", default=MIN_SQUEAL_S, metavar="S",
                   help=f"flag time that makes an application squeal (default {MIN_SQUEAL_S:g} s)")


@COMMANDS.command("matrix", _matrix_arguments, help="virtual noise dynamometer: every application "
                  "of a (J2521-style) schedule simulated, squeal occurrence matrix and report")
def _cmd_matrix(args):
    from brake_squeal.sim.matrix import default_workers, load_inputs, run_matrix
    schedule = load_schedule(args.schedule)
    bank, config, table = load_inputs(args.params, parse_assignments(args.set))
    if args.workers is not None:
        workers = _workers(args.workers)
    else:   # a pool pays ~2 s of start-up: small schedules run in this process
        workers = default_workers() if schedule.simulated_s > _POOL_MIN_S else 1
    min_s = check_range("--min-squeal-s", args.min_squeal_s, 0.0, None)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    with progress(len(schedule), "matrix", unit="app", enabled=not args.json) as update:
        results, wall = run_matrix(schedule, bank, config, table, workers=workers,
                                   chunk_size=args.chunk_size, min_squeal_s=min_s,
                                   on_progress=update)
    summary = summarize(results, wall)
    meta = {"schedule": schedule.name, "schedule_file": schedule.source,
            "params": str(args.params) if args.params else None, "modes": list(bank.names),
            "temperature_table": None if table.flat else table.to_values(),
            "min_squeal_s": min_s, "workers": workers,
            "simulated_s": schedule.simulated_s,
            "applications_per_s": len(results) / wall if wall > 0 else None,
            "level": "vibration level of the model's pad velocity, dB re 1e-3 m/s "
                     "(not a sound pressure level)"}
    paths = write_report(args.out, summary, results, extra=meta) if args.out else []
    if args.json:
        doc = {**summary, **meta, "report": [str(p) for p in paths]}
        print(json.dumps(json_safe(doc), default=json_default, allow_nan=False))
        return 0
    _print_table(schedule, summary, meta, paths)
    return 0


def _print_table(schedule, summary, meta, paths):
    out = sys.stdout
    n, q = summary["applications"], summary["squealing"]
    print(f"schedule {schedule.name}: {n} applications, {meta['simulated_s']:.0f} s of braking; "
          f"modes: {', '.join(meta['modes'])}", file=out)
    print(f"squealing: {q} ({summary['occurrence_percent']:.1f} %), flag >= "
          f"{meta['min_squeal_s']:g} s", file=out)
    print(f"{'section':<26} {'applications':>12} {'squealing':>10} {'%':>7}", file=out)
    for s in summary["by_section"]:
        print(f"{s['section']:<26} {s['applications']:>12} {s['squealing']:>10} "
              f"{s['percent']:>7.1f}", file=out)
    bands = [b for b in summary["by_band"] if b["count"]]
    if bands:
        print("1/3-octave band [Hz]    % of all applications", file=out)
        for b in bands:
            print(f"{b['center_hz']:>8.0f} ({b['band_hz'][0]:.0f}-{b['band_hz'][1]:.0f}) "
                  f"{b['percent']:>7.1f}  ({b['count']})", file=out)
    if summary["outside_bands"]:
        print(f"squealing outside 1.25-16 kHz: {summary['outside_bands']}", file=out)
    if len(summary["by_mode"]) > 1:
        print("per mode: " + ", ".join(f"{m['name']} {m['percent']:.1f} %" for m in summary["by_mode"]),
              file=out)
    if summary["diverged"]:
        print(f"diverged (a mode blew up and was stopped): {summary['diverged']}", file=out)
    rate = meta["applications_per_s"]
    print(f"wall time {summary['wall_s']:.1f} s ({rate:.1f} applications/s, "
          f"{meta['workers']} worker(s))", file=out)
    for p in paths:
        print(f"wrote {p}", file=out)

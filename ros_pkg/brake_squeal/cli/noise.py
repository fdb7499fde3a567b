"""Noise-dynamometer commands of ``brake-squeal``: ``matrix`` and ``study``.

Owns: its arguments, handler and output (a table, or one JSON object with
``--json``); the schedule is read by :mod:`brake_squeal.schedule`, the
applications are run by :func:`brake_squeal.batch.dyno.run_matrix` and the
summary and report come from :mod:`brake_squeal.noise_report`.

``study`` reads its file with :mod:`brake_squeal.batch.study`, runs it there and
prints its summary. Both run where ``--workers`` / ``--scheduler`` say
(:func:`brake_squeal.batch.executor.open_executor`).

May import: the core (schedule, noise_report, params, errors, validation),
``batch.dyno``, ``batch.study``, ``batch.executor`` and :mod:`brake_squeal.cli.common`; no bag or ROS module.
"""

import json
import math
import sys

from brake_squeal.cli.common import CommandGroup, add_param_options, json_default, progress
from brake_squeal.errors import ParameterError
from brake_squeal.noise_report import MIN_SQUEAL_S, json_safe, summarize, write_report
from brake_squeal.params import parse_assignments
from brake_squeal.schedule import SHIPPED_SCHEDULES, load_schedule
from brake_squeal.validation import check_range

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``register(subparsers)`` adds ``matrix``.
register = COMMANDS.register

def _cluster_options(p, what):
    """``--workers``, ``--scheduler``, ``--connect-timeout`` (the matrix and the study)."""
    p.add_argument("--workers", default=None, metavar="N",
                   help=f"1: in this process without Dask; N > 1: an embedded Dask cluster of N "
                        f"worker processes on 127.0.0.1 (default: the CPUs this process may use{what})")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786 "
                        "(started with dask scheduler / dask worker); not with --workers")
    p.add_argument("--connect-timeout", type=float, default=None, metavar="S",
                   help="give up reaching --scheduler (or its first worker) after S s (default 10)")


def _connect_timeout(args):
    from brake_squeal.batch.executor import DEFAULT_CONNECT_TIMEOUT_S
    if args.connect_timeout is None:
        return DEFAULT_CONNECT_TIMEOUT_S
    return check_range("--connect-timeout", args.connect_timeout, 0.1, 3600.0)


def _matrix_arguments(p):
    p.add_argument("--schedule", default="j2521", metavar="|".join(SHIPPED_SCHEDULES) + "|FILE.yaml",
                   help="test schedule: a shipped one (default j2521, the J2521-style matrix "
                        "ros_pkg/params/schedules/j2521_style.yaml) or a schedule file")
    add_param_options(p)
    p.add_argument("--out", metavar="DIR",
                   help="write matrix.json, applications.csv and the plots into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _cluster_options(p, "; in process when the braking to simulate, repeats once, is below "
                        "batch.dyno.CLUSTER_MIN_S")
    p.add_argument("--chunk-size", default=None, type=int, metavar="N",
                   help="applications per parallel task (results do not depend on it)")
    p.add_argument("--min-squeal-s", default=MIN_SQUEAL_S, metavar="S",
                   help=f"flag time that makes an application squeal (default {MIN_SQUEAL_S:g} s)")


@COMMANDS.command("matrix", _matrix_arguments, help="virtual noise dynamometer: every application "
                  "of a (J2521-style) schedule simulated, squeal occurrence matrix and report")
def _cmd_matrix(args):
    from brake_squeal.batch.executor import check_workers, open_executor
    from brake_squeal.batch.dyno import load_inputs, matrix_workers, run_matrix
    schedule = load_schedule(args.schedule)
    bank, config, table = load_inputs(args.params, parse_assignments(args.set))
    if args.workers is not None:
        workers = check_workers(args.workers)
    elif args.scheduler is None:   # a cluster pays ~4 s of start-up: small work runs here
        workers = matrix_workers(schedule, bank, config, table)
    else:
        workers = None
    min_s = check_range("--min-squeal-s", args.min_squeal_s, 0.0, None)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    with open_executor(workers, args.scheduler, None, _connect_timeout(args)) as ex, \
            progress(len(schedule), "matrix", unit="app", enabled=not args.json) as update:
        results, wall = run_matrix(schedule, bank, config, table, chunk_size=args.chunk_size,
                                   min_squeal_s=min_s, on_progress=update, executor=ex)
        engine = ex.describe()
        workers = ex.workers
    summary = summarize(results, wall)
    meta = {"schedule": schedule.name, "schedule_file": schedule.source,
            "params": str(args.params) if args.params else None, "modes": list(bank.names),
            "temperature_table": None if table.flat else table.to_values(),
            "min_squeal_s": min_s, "workers": workers, "engine": engine,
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


# ------------------------------------------------------------------- study
def _study_arguments(p):
    p.add_argument("--spec", required=True, metavar="STUDY.yaml",
                   help="the study: samples, seed, parameters (distributions), "
                        "operating_points (speed x pressure), criterion (linear|transient)")
    add_param_options(p)
    p.add_argument("--out", metavar="DIR",
                   help="write study.json, samples.csv and the plots into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _cluster_options(p, "")
    p.add_argument("--dashboard", metavar="HOST:PORT",
                   help="serve the embedded cluster's Dask dashboard there (needs bokeh; "
                        "default: none)")
    p.add_argument("--chunk-size", default=None, type=int, metavar="N",
                   help="samples per task (results do not depend on it)")


@COMMANDS.command("study", _study_arguments, help="Monte-Carlo parameter study on Dask: squeal "
                  "propensity, sensitivities and Hopf-point scatter over operating points")
def _cmd_study(args):
    from brake_squeal.batch import study as st
    from brake_squeal.batch.executor import check_workers, open_executor
    from brake_squeal.batch.dyno import load_inputs
    bank, config, _table = load_inputs(args.params, parse_assignments(args.set))
    spec = st.load_spec(args.spec, bank, config)
    workers = None if args.workers is None else check_workers(args.workers)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    with open_executor(workers, args.scheduler, args.dashboard, _connect_timeout(args)) as ex:
        with progress(spec.samples, "study", unit="sample", enabled=not args.json) as update:
            result = st.run_study(spec, bank, config, ex, args.chunk_size, on_progress=update)
    summary = st.summarize(result)
    summary["params"] = str(args.params) if args.params else None
    paths = st.write_report(args.out, summary, result) if args.out else []
    if args.json:
        doc = {**summary, "report": [str(p) for p in paths]}
        print(json.dumps(json_safe(doc), default=json_default, allow_nan=False))
        return 0
    _print_study(summary, paths)
    return 0


def _print_study(s, paths):
    out = sys.stdout
    eng = s["engine"]
    print(f"study {s['name']}: {s['samples']} samples (seed {s['seed']}, {s['invalid_samples']} "
          f"invalid), {len(s['by_operating_point'])} operating points, criterion {s['criterion']}, "
          f"modes: {', '.join(s['modes'])}", file=out)
    prop = s["propensity_percent"]
    print(f"squeal propensity: {'-' if prop is None else f'{prop:.1f}'} % of (sample, operating "
          f"point) pairs; {s['samples_squealing_percent'] or 0:.1f} % of samples squeal somewhere",
          file=out)
    print(f"{'speed [m/s]':>11} {'pressure [MPa]':>14} {'squeal %':>9} {'growth p50':>11} "
          f"{'p95 [1/s]':>10}", file=out)
    for o in s["by_operating_point"]:
        g = o["growth"]
        pct = "-" if o["percent"] is None else f"{o['percent']:.1f}"
        print(f"{o['speed']:>11g} {o['pressure'] / 1e6:>14g} {pct:>9} "
              f"{g.get('p50', math.nan):>11.3g} {g.get('p95', math.nan):>10.3g}", file=out)
    sens = sorted(s["sensitivity"].items(), key=lambda kv: -abs(kv[1] or 0.0))
    print("sensitivity (Spearman rank correlation with the worst growth rate): " +
          ", ".join(f"{k} {'-' if v is None else f'{v:+.2f}'}" for k, v in sens), file=out)
    for name, h in s["hopf"].items():
        if not h["count"]:
            print(f"Hopf point {name}: none in [0, 5] in any sample", file=out)
            continue
        none = f", none in {h['none']} samples" if h["none"] else ""
        print(f"Hopf point {name}: median {h['p50']:.4f}, 5-95 % {h['p05']:.4f}-"
              f"{h['p95']:.4f}{none}", file=out)
    rate = s["assessments_per_s"]
    where = eng["kind"] + (f" at {eng['address']}" if eng.get("address") else "")
    start = f", cluster start {eng['start_s']:.2f} s" if "start_s" in eng else ""
    per_s = f", {rate:.3g}/s" if rate else ""
    print(f"wall time {s['wall_s']:.2f} s ({s['assessments']} assessments{per_s}) on "
          f"{eng['workers']} worker(s), {where}{start}", file=out)
    for p in paths:
        print(f"wrote {p}", file=out)

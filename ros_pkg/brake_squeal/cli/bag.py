"""Recording commands of ``brake-squeal`` that need no ROS: ``info``, ``analyze``, ``resimulate``.

Owns: their arguments, handlers and output (``ros2 bag info``-like text, JSON,
``analyze --out`` summary.json, the ``analyze --matrix`` table and its schedule
mismatch messages); the work is done by :mod:`brake_squeal.bag` (reader,
report, applications, resimulate) and the matrix report writer. ``analyze
--measured`` is handled by :mod:`brake_squeal.cli.measured` (its arguments are
declared here). ``record`` and ``replay`` talk DDS and live in
:mod:`brake_squeal.cli.ros`.

May import: the core (errors, validation, schedule, noise_report: inside the
handlers), :mod:`brake_squeal.bag`, :mod:`brake_squeal.cli.common` and
:mod:`brake_squeal.cli.measured`; no ROS module (rclpy, messages, brake_squeal.ros).
"""

import json
import math
import sys
from pathlib import Path

from brake_squeal.cli.common import CommandGroup, damage_exit, emit_json, fmt_num, json_default, progress
from brake_squeal.errors import ParameterError
from brake_squeal.validation import check_positive

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()


#: ``register(subparsers)`` adds ``info``, ``analyze`` and ``resimulate``.
register = COMMANDS.register


# -------------------------------------------------------------------- info
def _info_arguments(p):
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("info", _info_arguments, help="what `ros2 bag info` shows for an MCAP recording")
def _cmd_info(args):
    from brake_squeal.bag.reader import Bag
    bag = Bag(args.file)
    info = bag.info()
    ros = info.metadata.get("rosbag2", {})
    distro = ""
    if ros.get("serialized_metadata"):
        import yaml
        try:
            distro = (yaml.safe_load(ros["serialized_metadata"]) or {}).get("ros_distro", "")
        except yaml.YAMLError:
            distro = ""
    out = {"files": [str(f) for f in info.files], "size_bytes": info.size_bytes, "storage_id": "mcap",
           "profile": info.profile, "library": info.library, "ros_distro": distro,
           "duration_s": info.duration_s, "start_ns": info.start_ns, "end_ns": info.end_ns,
           "message_count": info.message_count,
           "topics": [{"name": t.name, "type": t.type_name, "count": t.count,
                       "serialization_format": "cdr"} for t in info.topics],
           "compression": [c or "none" for c in info.compression], "has_summary": info.has_summary,
           "damage": info.damage, "metadata": sorted(info.metadata)}
    if args.json:
        emit_json(out)
        return damage_exit(info.damage)
    w = 19
    print(f"{'Files:':{w}}{', '.join(out['files'])}")
    print(f"{'Bag size:':{w}}{info.size_bytes / 1024:.1f} KiB")
    print(f"{'Storage id:':{w}}mcap (profile {info.profile or '-'}, library {info.library or '-'})")
    print(f"{'ROS Distro:':{w}}{distro or '-'}")
    print(f"{'Duration:':{w}}{info.duration_s:.9f}s")
    print(f"{'Start:':{w}}{_fmt_time(info.start_ns)}")
    print(f"{'End:':{w}}{_fmt_time(info.end_ns)}")
    print(f"{'Messages:':{w}}{info.message_count}")
    print(f"{'Chunk compression:':{w}}{', '.join(out['compression']) or 'none'}")
    lines = [f"Topic: {t.name} | Type: {t.type_name} | Count: {t.count} | Serialization Format: cdr"
             for t in info.topics]
    print(f"{'Topic information:':{w}}" + f"\n{'':{w}}".join(lines or ["-"]))
    if info.metadata:
        print(f"{'Metadata:':{w}}{', '.join(sorted(info.metadata))}")
    if not info.has_summary:
        print(f"{'Summary:':{w}}missing (the writer did not finish the file)")
    return damage_exit(info.damage)


def _fmt_time(ns):
    import datetime
    if ns is None:
        return "-"
    dt = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return f"{dt:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


# ----------------------------------------------------------------- analyze
def _analyze_arguments(p):
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--out", metavar="DIR", help="write plots and summary.json (with --matrix: the "
                   "matrix report, default <recording>_matrix/ beside the recording)")
    p.add_argument("--matrix", action="store_true",
                   help="cut the recording into brake applications (pressure on/off) and write "
                        "the noise-matrix report of `brake-squeal matrix` from what the node flagged")
    p.add_argument("--measured", action="store_true",
                   help="score the microphone's measured squeal (SAE J2521: >= 70 dB(A) in "
                        "1.25-16 kHz) against the model's prediction, application by application")
    p.add_argument("--schedule", metavar="FILE|NAME",
                   help="with --matrix: the schedule the rig played; labels the applications "
                        "with it and reports missing or extra ones (exit 1); with --measured: "
                        "sections and temperatures")
    p.add_argument("--on-pressure", type=float, metavar="PA",
                   help="with --matrix or --measured: brake-on threshold (default 5 %% of the "
                        "median pressure above 1e4 Pa, at least 1e4 Pa)")
    p.add_argument("--params", metavar="FILE|BANK.yaml",
                   help="with --measured: predict by re-simulating the recorded inputs with these "
                        "parameters (default: the recording's SquealRisk topic)")
    p.add_argument("--mic-pa-per-full-scale", type=float, metavar="PA",
                   help="with --measured: the microphone's calibration (default: the recorded node "
                        "parameter mic_pa_per_full_scale; see mic-calibrate)")
    p.add_argument("--channel", type=int, metavar="N",
                   help="with --measured: the microphone channel (0-based, default 0)")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("analyze", _analyze_arguments,
                  help="report on a recorded run: squeal episodes, critical speed; --matrix: "
                       "the noise matrix of its brake applications")
def _cmd_analyze(args):
    from brake_squeal.bag import report
    from brake_squeal.cli.measured import MEASURED_ONLY, analyze_measured
    if args.matrix and args.measured:
        raise ParameterError("--matrix and --measured are two reports: give one")
    if args.measured:
        return analyze_measured(args)
    for opt, attr in MEASURED_ONLY:
        if getattr(args, attr) is not None:
            raise ParameterError(f"{opt} needs --measured")
    if args.matrix:
        return _analyze_matrix(args)
    for opt, val in (("--schedule", args.schedule), ("--on-pressure", args.on_pressure)):
        if val is not None:
            raise ParameterError(f"{opt} needs --matrix or --measured")
    run = report.load_run(args.file)
    summary = report.summarize(run)
    if args.out:
        out_dir = Path(args.out)
        summary["plots"] = [str(pth) for pth in report.plot_report(run, summary, out_dir)]
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=json_default))
        summary["summary_json"] = str(out_dir / "summary.json")
    if args.json:
        emit_json(summary)
        return damage_exit(summary.get("damage"))
    print(f"duration {summary['duration_s']:.3f} s; messages: " +
          ", ".join(f"{k} {v}" for k, v in summary["message_counts"].items()))
    for topic, st in summary["inputs"].items():
        if st["count"]:
            print(f"input {topic}: {st['count']} messages, {st['rate_hz'] or 0:.1f} Hz, "
                  f"max gap {1e3 * (st['max_gap_s'] or 0):.1f} ms, {st['gaps_over_10ms']} gaps > 10 ms")
    print(f"squeal episodes: {len(summary['squeal_episodes'])} "
          f"({summary['squeal_time_s']:.3f} s in total)")
    for e in summary["squeal_episodes"]:
        sp = e["speed_range"] or [math.nan, math.nan]
        print(f"  {e['start_s']:8.3f}-{e['end_s']:8.3f} s  v {sp[0]:.2f}-{sp[1]:.2f} m/s  "
              f"f {e['freq_hz']:.0f} Hz  max Re {e['max_real_part']:.1f} 1/s")
    print(f"critical speed observed: {fmt_num(summary['critical_speed_observed'])} m/s")
    _print_mode_table(summary.get("modes", []))
    for pth in summary.get("plots", []):
        print(f"plot: {pth}")
    return damage_exit(summary.get("damage"))


def _matrix_out_dir(recording):
    """Default ``--out`` of ``analyze --matrix``: ``<name>_matrix`` beside the recording."""
    path = Path(recording)
    name = path.name if path.is_dir() else path.stem
    return path.parent / f"{name}_matrix"


def _analyze_matrix(args):
    """``analyze --matrix [--schedule FILE]``: the rig's noise matrix (bag.applications)."""
    from brake_squeal import noise_report as M
    from brake_squeal.bag import applications as A
    from brake_squeal.bag import report
    threshold = None if args.on_pressure is None else check_positive("--on-pressure", args.on_pressure)
    schedule = None
    if args.schedule is not None:
        from brake_squeal.schedule import load_schedule
        schedule = load_schedule(args.schedule)
    run = report.load_run(args.file)
    results, rig = A.rig_results(run, schedule.applications if schedule else None, threshold)
    if not rig["segments"]:
        raise ParameterError(f"no brake application in {args.file}: the pressure is never above "
                             f"{rig['on_threshold_pa']:g} Pa for {A.MIN_BLIP_S:g} s or longer")
    summary = M.summarize(results)
    meta = {"source": "rig", "recording": str(args.file),
            "schedule": schedule.name if schedule else None,
            "schedule_file": schedule.source if schedule else None,
            "modes": list(run.mode_names), "min_squeal_s": M.MIN_SQUEAL_S, "rig": rig,
            "level": "vibration level of the model's pad velocity, dB re 1e-3 m/s "
                     "(not a sound pressure level)", "damage": run.damage}
    out_dir = Path(args.out) if args.out else _matrix_out_dir(args.file)
    paths = [str(pth) for pth in M.write_report(out_dir, summary, results, extra=meta)]
    matched = schedule is None or rig["matched"]
    if not matched:
        print(f"brake-squeal analyze: error: the recording does not match schedule {schedule.name}: "
              f"{rig['scheduled']} applications scheduled, {rig['segments']} found, "
              f"{len(rig['missing'])} missing, {len(rig['extra'])} extra", file=sys.stderr)
        for line in rig["missing"]:
            print(f"  missing: {line}", file=sys.stderr)
        for line in rig["extra"]:
            print(f"  extra: {line}", file=sys.stderr)
    for line in rig.get("deviations", []):
        print(f"brake-squeal analyze: warning: differs from the schedule: {line}", file=sys.stderr)
    if args.json:       # the object of `brake-squeal matrix --json`, and the rig's own keys
        doc = {**summary, **meta, "report": paths}
        print(json.dumps(M.json_safe(doc), default=json_default, allow_nan=False))
    else:
        _print_matrix(results, rig, schedule, paths)
    code = damage_exit(run.damage)
    return code or (0 if matched else 1)


def _print_matrix(results, rig, schedule, paths):
    """One row per application: label, measured times, the node's verdict."""
    src = f"schedule {schedule.name}" if schedule else "labelled from the recording"
    print(f"{len(results)} applications ({src}; brake on above {rig['on_threshold_pa'] / 1e6:.3f} MPa), "
          f"{sum(r['squeal'] for r in results)} with squeal")
    rows = [("#", "section", "kind", "speed [m/s]", "p [MPa]", "T [degC]", "time [s]", "squeal",
             "squeal [s]", "freq [Hz]", "level [dB]")]
    for r in results:
        sp = f"{r['speed']:.2f}" if r["kind"] == "drag" else f"{r['speed']:.2f}->{r['speed_to']:.2f}"
        temp = r["temperature"]
        rows.append((str(r["index"]), str(r["section"]), r["kind"], sp, f"{r['pressure'] / 1e6:.3f}",
                     "-" if temp is None or not math.isfinite(temp) else f"{temp:g}",
                     f"{r['start_s']:.2f}-{r['end_s']:.2f}", "yes" if r["squeal"] else "no",
                     f"{r['squeal_s']:.3f}", fmt_num(r["freq_hz"], 0), fmt_num(r["level_db"], 1)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  " + "  ".join(c.ljust(w) if i in (1, 2) else c.rjust(w)
                               for i, (c, w) in enumerate(zip(row, widths))))
    for pth in paths:
        print(f"wrote {pth}")


def _print_mode_table(modes):
    """One row per mode: episodes, squeal time, frequency, speed range, observed critical speed."""
    if not modes:
        return
    rows = [("mode", "episodes", "squeal [s]", "freq [Hz]", "speed range [m/s]", "v_c observed [m/s]")]
    for m in modes:
        eps = m["squeal_episodes"]
        freqs = sorted({round(e["freq_hz"]) for e in eps if e.get("freq_hz") is not None})
        ranges = [e["speed_range"] for e in eps if e.get("speed_range")]
        speed = f"{min(r[0] for r in ranges):.2f}-{max(r[1] for r in ranges):.2f}" if ranges else "-"
        rows.append((m["name"], str(len(eps)), f"{m['squeal_time_s']:.3f}",
                     "/".join(str(f) for f in freqs) or "-", speed, fmt_num(m["critical_speed_observed"])))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    print("squeal per mode:")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))


# -------------------------------------------------------------- resimulate
def _resimulate_arguments(p):
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--params", metavar="YAML", help="parameters overriding the recorded ones")
    p.add_argument("--out", metavar="FILE.mcap", help="default: <name>_resim.mcap beside the input")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("resimulate", _resimulate_arguments,
                  help="re-run the model offline over a recording's inputs")
def _cmd_resimulate(args):
    from brake_squeal.bag import resimulate as R
    with progress(100, "resimulate", unit="%", enabled=not args.json) as update:
        stats = R.resimulate(args.file, args.params, args.out, overwrite=args.force,
                             progress=(lambda f: update(int(100 * f))) if update else None)
    out = {"out": stats.out, "inputs": stats.inputs, "outputs": stats.outputs,
           "recording_s": stats.recording_s, "wall_s": stats.wall_s, "speedup": stats.speedup,
           "total_wall_s": stats.total_wall_s, "total_speedup": stats.total_speedup,
           "damage": stats.damage}
    if args.json:
        emit_json(out)
    else:
        print(f"re-simulated {stats.recording_s:.3f} s of recorded inputs in {stats.wall_s:.2f} s "
              f"({stats.speedup:.1f}x real time; "
              f"{stats.total_wall_s:.2f} s with the read, {stats.total_speedup:.1f}x) -> {stats.out}")
        print("outputs: " + ", ".join(f"{k} {v}" for k, v in stats.outputs.items()))
    return damage_exit(stats.damage)

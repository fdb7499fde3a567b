"""The measured brake on the command line: ``mic-calibrate``, and the work of ``analyze --measured``.

Owns: the ``mic-calibrate`` command (arguments, handler, the parameter line it
prints), the handler of ``analyze --measured`` (:func:`analyze_measured`, called by
:mod:`brake_squeal.cli.bag`, which declares its arguments) and its output (the
per-application table and the scorecard, JSON, ``--out`` with measured.json and the
figures); the work is done by :mod:`brake_squeal.bag.measured`.
May import: the core (``errors``, ``validation``, ``schedule``, ``noise_report``,
``squeal_detector``, ``measured_plots``: inside the handlers), :mod:`brake_squeal.bag`
and :mod:`brake_squeal.cli.common`; no ROS module (rclpy, messages, brake_squeal.ros).
"""

import json
import math
import sys
from pathlib import Path

from brake_squeal.cli.common import CommandGroup, damage_exit, emit_json, fmt_num, json_default, progress
from brake_squeal.errors import ParameterError
from brake_squeal.validation import check_finite, check_positive

__all__ = ["COMMANDS", "register", "analyze_measured", "MEASURED_ONLY"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``register(subparsers)`` adds ``mic-calibrate``.
register = COMMANDS.register

#: Options of ``analyze`` that only ``--measured`` takes: (option, attribute).
MEASURED_ONLY = (("--params", "params"), ("--mic-pa-per-full-scale", "mic_pa_per_full_scale"),
                 ("--channel", "channel"))


# ------------------------------------------------------------------ analyze --measured
def analyze_measured(args):
    """``analyze REC --measured``: the recording's applications, predicted against measured."""
    from brake_squeal import noise_report
    from brake_squeal.bag import measured as MS
    scale = args.mic_pa_per_full_scale
    if scale is not None:
        scale = check_positive("--mic-pa-per-full-scale", scale)
    threshold = None if args.on_pressure is None else check_positive("--on-pressure", args.on_pressure)
    schedule = None
    if args.schedule is not None:
        from brake_squeal.schedule import load_schedule
        schedule = load_schedule(args.schedule)
    with progress(100, "analyze", unit="%", enabled=not args.json) as update:
        res = MS.analyze(args.file, args.params, scale, schedule, args.channel, threshold,
                         progress=(lambda f: update(int(100 * f))) if update else None)
    for line in res.warnings:
        print(f"brake-squeal analyze: warning: {line}", file=sys.stderr)
    doc = res.result
    if args.out:
        from brake_squeal import measured_plots
        out_dir = Path(args.out)
        doc["plots"] = [str(p) for p in measured_plots.write_plots(out_dir, res)]
        (out_dir / "measured.json").write_text(json.dumps(noise_report.json_safe(doc), indent=1,
                                                          default=json_default, allow_nan=False))
        doc["measured_json"] = str(out_dir / "measured.json")
    if args.json:
        print(json.dumps(noise_report.json_safe(doc), default=json_default, allow_nan=False))
    else:
        _print_measured(doc)
    return damage_exit(doc["damage"])


def _cell(x, digits):
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _print_measured(doc):
    """The per-application table, then the scorecard."""
    mic = doc["microphone"]
    cal = (f"calibrated {doc['mic_pa_per_full_scale']:g} Pa per full scale" if doc["calibrated"]
           else "uncalibrated (re 1 Pa per full scale)")
    src = f"risk topic {doc['risk_topic']}" if doc["source"] == "risk_topic" else "re-simulated inputs"
    print(f"{len(doc['applications'])} applications; predicted: {src}; measured: {mic['topic']} "
          f"({mic['sample_rate_hz']:g} Hz {mic['sample_format']}, channel {mic['channel']} of "
          f"{mic['channels']}, {mic['duration_s']:.1f} s, {mic['gaps']} gaps), {cal}")
    rows = [("#", "time [s]", "v [m/s]", "p [MPa]", "T [degC]", "predicted", "f [Hz]", "mode",
             "measured", "L [dB(A)]", "f [Hz]", "mode", "outcome")]
    for a in doc["applications"]:
        rows.append((str(a["index"]), f"{a['start_s']:.2f}-{a['end_s']:.2f}", _cell(a["speed_mps"], 2),
                     f"{a['pressure_pa'] / 1e6:.3f}", _cell(a["temperature_c"], 1),
                     "squeal" if a["predicted_squeal"] else "-", _cell(a["predicted_freq_hz"], 0),
                     a["predicted_mode"] or "-", "squeal" if a["measured_squeal"] else "-",
                     _cell(a["measured_level_dba"], 1), _cell(a["measured_freq_hz"], 0),
                     a["measured_mode"] or "-", a["outcome"].replace("_", " ")))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print(("  " + "  ".join(c.ljust(w) if i in (5, 7, 8, 11, 12) else c.rjust(w)
                                for i, (c, w) in enumerate(zip(r, widths)))).rstrip())
    c, err, occ = doc["confusion"], doc["frequency_error_pct"], doc["occurrence_percent"]
    print(f"scorecard: {c['hit']} hit, {c['miss']} miss, {c['false_alarm']} false alarm, "
          f"{c['silent']} silent; agreement {fmt_num(doc['agreement_percent'], 1)} %")
    print(f"frequency error of the hits matched to a mode: median {fmt_num(err['median'], 2)} %, "
          f"max {fmt_num(err['max'], 2)} %")
    print(f"occurrence: measured {fmt_num(occ['measured'], 1)} %, predicted "
          f"{fmt_num(occ['predicted'], 1)} % of the applications")
    bands = [k for k in occ["by_band"]["measured"]
             if occ["by_band"]["measured"][k] or occ["by_band"]["predicted"][k]]
    for k in bands:
        print(f"  {int(k):>5d} Hz band: measured {fmt_num(occ['by_band']['measured'][k], 1)} %, "
              f"predicted {fmt_num(occ['by_band']['predicted'][k], 1)} %")
    if len(doc["by_section"]) > 1:
        for s in doc["by_section"]:
            print(f"  section {s['section']}: {s['hit']} hit, {s['miss']} miss, {s['false_alarm']} "
                  f"false alarm, {s['silent']} silent; agreement {fmt_num(s['agreement_percent'], 1)} %")
    for p in doc.get("plots", []):
        print(f"plot: {p}")


# ------------------------------------------------------------------ mic-calibrate
def _mic_calibrate_arguments(p):
    p.add_argument("file", metavar="FILE|BAGDIR", help="a recording of an acoustic calibrator on the "
                   "microphone (audio_common's AudioDataStamped and AudioInfo)")
    p.add_argument("--tone-db", type=float, default=94.0, metavar="DB",
                   help="the calibrator's sound pressure level [dB re 20 uPa] (default 94)")
    p.add_argument("--tone-hz", type=float, default=1000.0, metavar="HZ",
                   help="its frequency [Hz] (default 1000)")
    p.add_argument("--channel", type=int, default=0, metavar="N", help="microphone channel (0-based)")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("mic-calibrate", _mic_calibrate_arguments,
                  help="the microphone's mic_pa_per_full_scale from a recorded acoustic calibrator")
def _cmd_mic_calibrate(args):
    from brake_squeal import squeal_detector as D
    from brake_squeal.bag import measured as MS
    from brake_squeal.bag.reader import Bag
    tone_db = check_finite("--tone-db", args.tone_db)
    tone_hz = check_positive("--tone-hz", args.tone_hz)
    bag = Bag(args.file)
    info = bag.info()
    topics = MS.find_topics(info, str(args.file), inputs=False)
    track, _temps = MS.read_measured(bag, topics, info.start_ns or 0, args.channel, str(args.file))
    run = max(track.runs, key=lambda r: r.samples.size)      # the longest gap-free stretch
    value = D.calibrator_pa_per_full_scale(run.samples, track.sample_rate_hz, tone_db, tone_hz)
    if not math.isfinite(value):
        raise ParameterError(f"{args.file}: no calibration: the calibrator tone reads as {value}")
    out = {"mic_pa_per_full_scale": value, "tone_db": tone_db, "tone_hz": tone_hz,
           "topic": track.topic, "channel": track.channel, "sample_rate_hz": track.sample_rate_hz,
           "duration_s": run.samples.size / track.sample_rate_hz,
           "full_scale_db": 20.0 * math.log10(value / math.sqrt(2.0) / 20e-6),
           "parameter_line": f"mic_pa_per_full_scale: {value:.6g}", "damage": info.damage}
    if args.json:
        emit_json(out)
    else:
        print(f"# {tone_db:g} dB at {tone_hz:g} Hz on {track.topic} channel {track.channel}, "
              f"{out['duration_s']:.2f} s: a full-scale sine reads {out['full_scale_db']:.1f} dB")
        print(out["parameter_line"])
    return damage_exit(info.damage)

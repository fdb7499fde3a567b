"""Calibrating the model to the rig on the command line: ``brake-squeal calibrate``.

Owns: the ``calibrate`` command (arguments, handler, the report it prints, its ``--json``
object, the calibrated parameter file of ``--out`` and the figures of ``--plot-dir``); the
recordings are read by :func:`brake_squeal.bag.measured.measured_applications`, the search
is :mod:`brake_squeal.batch.calibrate_search`, where it runs
:func:`brake_squeal.batch.executor.open_executor`.
May import: the core (``agreement``, ``errors``, ``noise_report``, ``params``, ``schedule``,
``validation``), ``bag.measured``, ``batch.calibrate``, ``batch.calibrate_search``,
``batch.calibrate_plots``, ``batch.dyno`` (its parameter-file reader), ``batch.executor``,
:mod:`brake_squeal.cli.common` and :mod:`brake_squeal.cli.noise` (the cluster options);
no ROS module.
"""

import json
import math
import sys
from datetime import datetime, timezone

import numpy as np

from brake_squeal.cli.common import CommandGroup, damage_exit, fmt_num, json_default, progress
from brake_squeal.cli.noise import _cluster_options, _connect_timeout
from brake_squeal.errors import ParameterError
from brake_squeal.validation import check_positive

__all__ = ["COMMANDS", "register", "OBJECTIVE", "write_calibrated"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``register(subparsers)`` adds ``calibrate``.
register = COMMANDS.register

#: The objective, as the JSON states it (README "Calibrating the model to the rig").
OBJECTIVE = ("J = sum_j |s_j - P_j| + 1/2 sum_k (e_k / 0.1 %)^2: s_j = 1 where application j "
             "squealed (measured), P_j = 1 / (1 + exp(-(g_j - squeal_on) / 2 1/s)) the smooth "
             "margin of its linearised growth rate g_j; e_k the frequency error [%] of each "
             "application measured squealing against its matched mode (the linearised "
             "frequency x the limit-cycle factor), clipped to the match tolerance. Agreement: "
             "the applications whose verdict g_j >= squeal_on is the measured one.")


def _arguments(p):
    p.add_argument("files", nargs="+", metavar="REC.mcap", help="rig recordings (microphone, "
                   "pressure and wheel speed)")
    p.add_argument("--params", metavar="FILE|BANK.yaml", help="the model to calibrate (a parameter "
                   "or bank file; default the paper's)")
    p.add_argument("--free", action="append", metavar="NAME[=LOW:HIGH][,NAME...]",
                   help="free parameters: any model parameter, modes.<name>.<field>, "
                        "mu_s_table[i]; default bounds: the start +- 10 %%")
    p.add_argument("--free-scale", action="append", metavar="NAME,NAME[=LOW:HIGH]",
                   help="one multiplier on several parameters (default 0.95:1.05), e.g. "
                        "k1,k2: the frequency follows their common scale, the Hopf point their ratio")
    p.add_argument("--mic-pa-per-full-scale", type=float, default=None, metavar="PA",
                   help="microphone calibration [Pa per full scale] (default: the recording's)")
    p.add_argument("--schedule", metavar="FILE", help="the schedule played (labels, temperatures)")
    p.add_argument("--samples", type=int, default=2048, metavar="N",
                   help="points of the global Sobol sample (default 2048)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the sample (default 0)")
    p.add_argument("--out", metavar="CAL.yaml", help="write the calibrated parameter file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot-dir", metavar="DIR", help="write the figures into DIR")
    _cluster_options(p, "")


def _freq(errors):
    e = np.abs(np.asarray([x for x in errors if x is not None and math.isfinite(x)], dtype=float))
    if not e.size:
        return {"median": None, "max": None, "count": 0}
    return {"median": float(np.median(e)), "max": float(e.max()), "count": int(e.size)}


def _outcomes(apps, pred, mode_names):
    from brake_squeal import agreement
    rows = []
    for j, a in enumerate(apps):
        squeal = bool(pred["squeal"][j])
        e = pred["freq_error_pct"][j]
        rows.append({"recording": a["recording"], "index": a["index"], "kind": a["kind"],
                     "speed_from": a["speed_from"], "speed_to": a["speed_to"],
                     "pressure_pa": a["pressure_pa"], "temperature_c": a["temperature_c"],
                     "measured_squeal": a["measured_squeal"], "measured_freq_hz": a["measured_freq_hz"],
                     "predicted_squeal": squeal, "growth_per_s": float(pred["growth"][j]),
                     "predicted_freq_hz": float(pred["freq_hz"][j]),
                     "mode": mode_names[int(pred["mode"][j])],
                     "frequency_error_pct": float(e) if math.isfinite(e) else None,
                     "outcome": agreement.outcome(squeal, a["measured_squeal"])})
    return rows


def _summary(rows):
    from brake_squeal import agreement
    c = agreement.Confusion(r["outcome"] for r in rows)
    return {"agreement_percent": c.agreement_percent, "confusion": c.as_dict(),
            "frequency_error_pct": _freq(r["frequency_error_pct"] for r in rows
                                         if r["measured_squeal"])}


def write_calibrated(path, params_file, changes, header):
    """The parameter file ``params_file`` with ``changes`` (flat names) applied, written to ``path``.

    Nested ``modes`` groups stay nested; every other entry of the file is kept.
    """
    from brake_squeal.params import PAPER_PARAMS_FILE, read_ros_parameters, write_ros_parameters
    values = read_ros_parameters(PAPER_PARAMS_FILE if params_file is None else params_file)
    for key, v in changes.items():
        parts = key.split(".")
        if len(parts) == 3 and isinstance(values.get("modes"), dict) and key not in values:
            values["modes"].setdefault(parts[1], {})[parts[2]] = v
        else:
            values[key] = v
    write_ros_parameters(path, values, header=header)


def _factors(problem):
    """min, median, max of the limit-cycle factors of the applications measured squealing."""
    f = problem.lc_factor[np.isfinite(problem.freq_hz)]
    if not f.size:
        return {"min": None, "median": None, "max": None}
    return {"min": float(f.min()), "median": float(np.median(f)), "max": float(f.max())}


def _read(args, schedule, scale):
    from brake_squeal.bag import measured as MS
    apps, warnings, damages = [], [], []
    for path in args.files:
        a, w, damage = MS.measured_applications(path, args.params, scale, schedule)
        bad = [x for x in a if not math.isfinite(x["speed_from"])]
        if bad:
            raise ParameterError(f"{path}: no inputs: application {bad[0]['index']} has no sliding "
                                 f"speed (the wheel speed is not recorded there)")
        apps += a
        warnings += [f"{path}: {line}" for line in w]
        damages.append(damage)
    return apps, warnings, next((d for d in damages if d), damages[0])


@COMMANDS.command("calibrate", _arguments, help="model updating from measured squeal: fit free "
                  "parameters to rig recordings (global Sobol search, then local, on Dask), with "
                  "identifiability")
def _cmd_calibrate(args):
    import dataclasses
    from brake_squeal.batch import calibrate as C
    from brake_squeal.batch import calibrate_search as S
    from brake_squeal.batch.dyno import load_inputs
    from brake_squeal.batch.executor import check_workers, open_executor
    from brake_squeal.noise_report import json_safe
    scale = None if args.mic_pa_per_full_scale is None else check_positive(
        "--mic-pa-per-full-scale", args.mic_pa_per_full_scale)
    if not 1 <= args.samples <= 10_000_000:
        raise ParameterError(f"--samples must be in [1, 10000000], got {args.samples}")
    bank, config, table = load_inputs(args.params)
    free = C.parse_free(args.free, args.free_scale, bank, table)
    schedule = None
    if args.schedule is not None:
        from brake_squeal.schedule import load_schedule
        schedule = load_schedule(args.schedule)
    apps, warnings, damage = _read(args, schedule, scale)
    problem = C.build_problem(apps, bank, config, table, free, config.match_tolerance_pct)
    workers = None if args.workers is None else check_workers(args.workers)
    with open_executor(workers, args.scheduler, None, _connect_timeout(args)) as ex, \
            progress(100, "calibrate", unit="%", enabled=not args.json) as update:
        res = S.run_calibration(problem, apps, bank, table, ex, args.samples, args.seed,
                                on_progress=_bar(update))
    params, corr, notes = S.identifiability(res)
    start_problem = dataclasses.replace(res.problem, lc_factor=res.start_factors)
    before = _outcomes(apps, C.predict(start_problem, res.start), bank.names)
    after = _outcomes(apps, C.predict(res.problem, res.best), bank.names)
    doc = {"recordings": [str(f) for f in args.files], "params": args.params,
           "free": [f.name for f in free], "objective": OBJECTIVE,
           "before": {**_summary(before), "objective": res.before["objective"]},
           "after": {**_summary(after), "objective": res.after["objective"]},
           "parameters": params, "correlation": corr, "notes": notes,
           "limit_cycle_factor": _factors(res.problem),
           "applications": after, "applications_before": before,
           "changes": C.changes_of(res.problem, res.best, bank, table),
           "engine": res.engine, "samples": res.samples, "seed": args.seed,
           "wall_s": res.wall_s, "warnings": warnings, "damage": damage}
    if args.out:
        write_calibrated(args.out, args.params, doc["changes"], _header(args, doc))
        doc["out"] = str(args.out)
    if args.plot_dir:
        from brake_squeal.batch import calibrate_plots
        doc["plots"] = [str(p) for p in calibrate_plots.write_plots(args.plot_dir, res, before,
                                                                    after, bank.names)]
    for line in warnings:
        print(f"brake-squeal calibrate: warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_safe(doc), default=json_default, allow_nan=False))
    else:
        _print(doc)
    return damage_exit(damage)


def _bar(update):
    """``on_progress(done, total)`` of the search driving a percent bar (None: no bar)."""
    if update is None:
        return None
    return lambda done, total: update(int(100 * min(1.0, done / max(total, 1))))


def _header(args, doc):
    a, b = doc["after"], doc["before"]
    lines = [f"brake_squeal parameters from `brake-squeal calibrate` "
             f"({datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')})",
             f"model: {args.params or 'the paper parameters'}; free: {', '.join(doc['free'])}",
             f"recordings: {', '.join(doc['recordings'])}",
             f"agreement: {fmt_num(b['agreement_percent'], 1)} % before, "
             f"{fmt_num(a['agreement_percent'], 1)} % after, over {len(doc['applications'])} "
             f"applications; median squeal frequency error "
             f"{fmt_num(b['frequency_error_pct']['median'], 3)} % -> "
             f"{fmt_num(a['frequency_error_pct']['median'], 3)} %"]
    for name, p in doc["parameters"].items():
        lines.append(f"{name}: {p['start']:.6g} -> {p['value']:.6g}, interval [{p['interval'][0]:.6g}, "
                     f"{p['interval'][1]:.6g}]{'' if p['identifiable'] else ' (not identifiable)'}")
    return "\n".join(lines)


def _print(doc):
    b, a = doc["before"], doc["after"]
    n = len(doc["applications"])
    print(f"{n} applications from {len(doc['recordings'])} recording(s), "
          f"{sum(x['measured_squeal'] for x in doc['applications'])} squealing (measured)")
    for label, s in (("before", b), ("after", a)):
        c = s["confusion"]
        print(f"{label:>6}: agreement {fmt_num(s['agreement_percent'], 1)} % ({c['hit']} hit, "
              f"{c['miss']} miss, {c['false_alarm']} false alarm, {c['silent']} silent); "
              f"frequency error median {fmt_num(s['frequency_error_pct']['median'], 3)} %, max "
              f"{fmt_num(s['frequency_error_pct']['max'], 3)} %")
    print(f"{'parameter':<22} {'start':>12} {'value':>12} {'interval':>27}  identifiable")
    for name, p in doc["parameters"].items():
        iv = f"[{p['interval'][0]:.6g}, {p['interval'][1]:.6g}]"
        print(f"{name:<22} {p['start']:>12.6g} {p['value']:>12.6g} {iv:>27}  "
              f"{'yes' if p['identifiable'] else 'no'}")
    for k, r in doc["correlation"].items():
        print(f"correlation {k.replace('|', ' / ')}: {'-' if r is None else f'{r:+.2f}'}")
    for line in doc["notes"]:
        print(f"note: {line}")
    eng = doc["engine"]
    print(f"{doc['samples']} parameter sets in {doc['wall_s']:.2f} s on {eng['workers']} "
          f"worker(s), {eng['kind']}")
    for key in ("out",):
        if doc.get(key):
            print(f"wrote {doc[key]}")
    for p in doc.get("plots", []):
        print(f"plot: {p}")

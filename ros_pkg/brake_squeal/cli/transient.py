"""Transient commands of ``brake-squeal``: ``simulate``, ``sweep`` and ``stability``.

Owns: their arguments, handlers and output (tables, JSON, ``simulate --out``
files; ``simulate`` with a bank file of several modes: per-mode and summed
output); the work is done by :mod:`brake_squeal.transient`, :mod:`brake_squeal.run_summary`,
:mod:`brake_squeal.analysis` and :mod:`brake_squeal.assessment` (the linear critical speeds
and growth rates).
May import: ``analysis``, ``assessment``, ``errors``, ``plots``, ``run_summary``,
``stability`` (its default threshold), ``transient``, ``validation``, ``cli.common``; no sim,
bag or ROS module.

``simulate`` of one mode without ``--out``/``--plot``/``--phase-plot`` keeps no
history: it integrates in blocks into two reused buffers and keeps only what the
summary needs (the last 0.1 s, the range of mu, the sample count), so its cost
beyond the kernel does not grow with the duration. The summary is the one of a
stored run, value for value.
"""

import math
import sys
from pathlib import Path

import numpy as np

from brake_squeal.cli.common import (CommandGroup, add_param_options, bank_from_args, emit_json,
                                     finite_or_none, fmt_num, parse_range, progress)
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.validation import check_finite, check_nonnegative, check_positive, check_range

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``simulate`` keeps at most about this many samples unless ``--decimation`` is given.
_AUTO_SAMPLES = 2_000_000


#: ``register(subparsers)`` adds ``simulate``, ``sweep`` and ``stability``.
register = COMMANDS.register


# ---------------------------------------------------------------- simulate
def _simulate_arguments(p):
    add_param_options(p)
    p.add_argument("--speed", type=float, required=True, metavar="V", help="disc speed [m/s]")
    p.add_argument("--force", type=float, metavar="F", help="brake force [N] (default F_brake)")
    p.add_argument("--duration", type=float, default=0.5, metavar="S", help="simulated time [s]")
    p.add_argument("--dt-per-period", type=float, default=40, metavar="N",
                   help="integrator steps per coalescence period (default 40)")
    p.add_argument("--integrator", choices=["rk4", "etd4"], default="rk4",
                   help="rk4 (the paper's, default) or etd4 (ETD-RK4, the linear part exact: at "
                        "--dt-per-period 24 more accurate than rk4 at 40; one mode or a bank)")
    p.add_argument("--decimation", type=int, metavar="K", help="keep every K-th step (default: auto)")
    p.add_argument("--initial", choices=["rest", "equilibrium"], default="rest")
    p.add_argument("--out", metavar="FILE.npz|.csv")
    p.add_argument("--plot", metavar="PNG", help="Ydot time history and mu (Figure 10); for a bank "
                   "of modes the summed Ydot and each mode's")
    p.add_argument("--phase-plot", metavar="PNG", help="phase portraits (Figure 11)")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("simulate", _simulate_arguments, help="transient simulation at one disc speed")
def _cmd_simulate(args):
    from brake_squeal import run_summary, transient
    bank = bank_from_args(args)
    if bank.n_modes > 1:
        return _simulate_bank(args, bank)
    p = bank.modes[0]
    speed = check_finite("--speed", args.speed)
    force = check_nonnegative("--force", p.F_brake if args.force is None else args.force)
    duration = check_positive("--duration", check_nonnegative("--duration", args.duration))
    if args.out and Path(args.out).suffix not in _RUN_FORMATS:
        raise ParameterError(f"--out must end in .npz or .csv, got {Path(args.out).name!r}")
    dt = transient.default_dt(p, args.dt_per_period)
    steps = int(round(duration / dt))
    decimation = args.decimation or max(1, -(-steps // _AUTO_SAMPLES))
    if not (args.out or args.plot or args.phase_plot):
        summary, why = run_summary.streamed_summary(p, speed, force, duration, dt, decimation,
                                                    args.initial, method=args.integrator)
        if why:
            print(f"brake-squeal simulate: {why}", file=sys.stderr)
        summary["steps_per_period"] = args.dt_per_period
        summary["integrator"] = args.integrator
        return _report_simulate(args, summary, 0 if why is None else 1)
    try:
        r = transient.simulate(p, speed, force, duration, dt=dt, decimation=decimation,
                               initial=args.initial, method=args.integrator)
        status = 0
    except DivergenceError as exc:
        r, status = exc.result, 1
        print(f"brake-squeal simulate: {exc}", file=sys.stderr)
    summary = run_summary.summarize_run(r, speed, force, duration)
    summary["steps_per_period"] = args.dt_per_period
    summary["integrator"] = args.integrator
    if args.out:
        _RUN_FORMATS[Path(args.out).suffix](args.out, r)
        summary["out"] = args.out
    if args.plot and r.t.size:
        from brake_squeal import plots
        plots.plot_transient(r, args.plot, title=f"v = {speed:g} m/s, F = {force:g} N, "
                             f"friction law {p.friction_law}")
        summary["plot"] = args.plot
    if args.phase_plot and r.t.size:
        from brake_squeal import plots
        plots.plot_limit_cycles({speed: r}, args.phase_plot)
        summary["phase_plot"] = args.phase_plot
    return _report_simulate(args, summary, status)


def _report_simulate(args, summary, status):
    """Print (or emit as JSON) a single-mode ``simulate`` summary; returns ``status``."""
    if args.json:
        emit_json(summary)
        return status
    rtf = summary["realtime_factor"]
    print(f"v = {summary['speed']:g} m/s, F = {summary['force']:g} N, {summary['duration']:g} s in "
          f"{summary['steps']} steps (dt = {summary['dt'] * 1e6:.3f} us), wall "
          f"{summary['wall_s'] * 1e3:.1f} ms, real-time factor {math.inf if rtf is None else rtf:.1f}")
    if summary["max_abs_Ydot_last_0_1s"] is not None:
        print(f"last 0.1 s: max |Ydot| = {summary['max_abs_Ydot_last_0_1s']:.4g} m/s, "
              f"max |Xdot| = {summary['max_abs_Xdot_last_0_1s']:.4g} m/s, "
              f"dominant frequency {summary['dominant_freq_hz'] or 0:.1f} Hz")
    for key in ("out", "plot", "phase_plot"):
        if key in summary:
            print(f"{key}: {summary[key]}")
    return status


def _write_npz(path, r):
    np.savez_compressed(path, t=r.t, X=r.states[:, 0], Y=r.states[:, 1], Xdot=r.states[:, 2],
                        Ydot=r.states[:, 3], mu=r.mu, speed=r.speed, force=r.force)


def _write_csv(path, r):
    data = np.column_stack([r.t, r.states, r.mu, r.speed, r.force])
    np.savetxt(path, data, delimiter=",", fmt="%.10g",
               header="t_s,X_m,Y_m,Xdot_m_per_s,Ydot_m_per_s,mu,speed_m_per_s,force_N",
               comments="")


#: ``simulate --out``: writer of a run by file suffix.
_RUN_FORMATS = {".npz": _write_npz, ".csv": _write_csv}


# ------------------------------------------------------- simulate, a bank of modes
def _simulate_bank(args, bank):
    """``simulate`` with a bank of several modes: one kernel call, per-mode and summed output."""
    from brake_squeal import run_summary, transient
    speed = check_finite("--speed", args.speed)
    force = check_nonnegative("--force", bank.shared.F_brake if args.force is None else args.force)
    duration = check_positive("--duration", check_nonnegative("--duration", args.duration))
    if args.out and Path(args.out).suffix not in _BANK_FORMATS:
        raise ParameterError(f"--out must end in .npz or .csv, got {Path(args.out).name!r}")
    dt = transient.bank_default_dt(bank, args.dt_per_period)
    steps = int(round(duration / dt))
    decimation = args.decimation or max(1, -(-steps * bank.n_modes // _AUTO_SAMPLES))
    try:
        r = transient.simulate_bank(bank, speed, force, duration, steps_per_period=args.dt_per_period,
                                    decimation=decimation, initial=args.initial,
                                    method=args.integrator)
        status = 0
    except DivergenceError as exc:
        r, status = exc.result, 1
        print(f"brake-squeal simulate: {exc}", file=sys.stderr)
    summary = run_summary.summarize_bank_run(r, speed, force, duration,
                                             steps_per_period=args.dt_per_period,
                                             integrator=args.integrator)
    modes = summary["modes"]
    if args.out:
        _BANK_FORMATS[Path(args.out).suffix](args.out, r)
        summary["out"] = args.out
    title = (f"v = {speed:g} m/s, F = {force:g} N, {r.n_modes} modes, "
             f"friction law {bank.shared.friction_law}")
    if args.plot and r.t.size:
        _plot_bank(r, args.plot, title)
        summary["plot"] = args.plot
    if args.phase_plot and r.t.size:
        from brake_squeal import plots
        plots.plot_limit_cycles({speed: run_summary.superposition(r)}, args.phase_plot)
        summary["phase_plot"] = args.phase_plot
    if args.json:
        emit_json(summary)
        return status
    print(f"v = {speed:g} m/s, F = {force:g} N, {duration:g} s, {r.n_modes} modes: {r.steps} steps "
          f"of the reference mode {summary['reference_mode']} (dt = {r.dt * 1e6:.3f} us), "
          f"wall {r.wall_s * 1e3:.1f} ms, real-time factor {r.realtime_factor:.1f}")
    width = max(4, *(len(n) for n in r.names))
    print(f"{'mode':<{width}} {'dt [us]':>8} {'steps/sample':>12} {'max|Ydot| [m/s]':>16} {'f [Hz]':>8}"
          f"   (last 0.1 s)")
    rows = [(m["name"], f"{m['dt'] * 1e6:8.3f}", f"{m['steps_per_sample']:12d}", m) for m in modes]
    rows.append(("sum", f"{'':8}", f"{'':12}", summary))
    for name, dt_col, n_col, m in rows:
        amp, f = m["max_abs_Ydot_last_0_1s"], m["dominant_freq_hz"]
        note = "  diverged" if name == summary["diverged_mode"] else ""
        print(f"{name:<{width}} {dt_col} {n_col} {'-' if amp is None else format(amp, '.4g'):>16} "
              f"{'-' if f is None else format(f, '.1f'):>8}{note}")
    for key in ("out", "plot", "phase_plot"):
        if key in summary:
            print(f"{key}: {summary[key]}")
    return status


def _bank_columns(r):
    """(name, column) of a bank run: t, the summed X, Y, Xdot, Ydot, each mode's, the inputs."""
    total = r.states.sum(axis=1)
    cols = [("t_s", r.t), ("X_m", total[:, 0]), ("Y_m", total[:, 1]), ("Xdot_m_per_s", total[:, 2]),
            ("Ydot_m_per_s", total[:, 3])]
    for i, name in enumerate(r.names):
        cols += [(f"{name}_X_m", r.states[:, i, 0]), (f"{name}_Y_m", r.states[:, i, 1]),
                 (f"{name}_Xdot_m_per_s", r.states[:, i, 2]), (f"{name}_Ydot_m_per_s", r.states[:, i, 3]),
                 (f"{name}_mu", r.mu[:, i])]
    return cols + [("speed_m_per_s", r.speed), ("force_N", r.force)]


def _write_bank_npz(path, r):
    total = r.states.sum(axis=1)
    per_mode = {}
    for i, name in enumerate(r.names):
        per_mode.update({f"X_{name}": r.states[:, i, 0], f"Y_{name}": r.states[:, i, 1],
                         f"Xdot_{name}": r.states[:, i, 2], f"Ydot_{name}": r.states[:, i, 3],
                         f"mu_{name}": r.mu[:, i]})
    np.savez_compressed(path, t=r.t, X=total[:, 0], Y=total[:, 1], Xdot=total[:, 2], Ydot=total[:, 3],
                        states=r.states, mu=r.mu, names=np.array(r.names), dts=r.dts,
                        steps_per_sample=r.steps_per_sample, speed=r.speed, force=r.force, **per_mode)


def _write_bank_csv(path, r):
    cols = _bank_columns(r)
    np.savetxt(path, np.column_stack([c for _, c in cols]), delimiter=",", fmt="%.10g",
               header=",".join(n for n, _ in cols), comments="")


#: ``simulate --out`` for a bank of modes (the summed X, Y, Xdot, Ydot, then each mode's).
_BANK_FORMATS = {".npz": _write_bank_npz, ".csv": _write_bank_csv}


def _plot_bank(r, path, title, zoom_s=0.003):
    """Summed Ydot (full and zoomed, with each mode's in the zoom) and each mode's Ydot."""
    from brake_squeal import plots
    plt = plots.plt
    fig, axes = plt.subplots(3, 1, figsize=(10, 9))
    t, total = r.t, r.y_dot
    axes[0].plot(t, total, lw=0.4, color="k")
    axes[0].set(xlabel="time [s]", ylabel="Y' [m/s]", title="pad velocity Y', sum of the modes")
    for i, name in enumerate(r.names):
        axes[1].plot(t, r.states[:, i, 3], lw=0.4, label=name)
    axes[1].set(xlabel="time [s]", ylabel="Y' [m/s]", title="Y' of each mode")
    axes[1].legend(fontsize=7, ncol=min(4, r.n_modes), loc="upper left")
    z = t >= t[-1] - zoom_s
    for i, name in enumerate(r.names):
        axes[2].plot(t[z] * 1e3, r.states[z, i, 3], lw=0.6, label=name)
    axes[2].plot(t[z] * 1e3, total[z], lw=1.2, color="k", label="sum")
    axes[2].set(xlabel="time [ms]", ylabel="Y' [m/s]", title=f"zoom: last {zoom_s * 1e3:g} ms")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return plots.save_figure(fig, path)


# ------------------------------------------------------------------- sweep
def _bank_and_speeds(args):
    """(Bank of the parameter options, the ``--speed`` range (n,) [m/s])."""
    return bank_from_args(args), parse_range(args.speed, "--speed")


def _sweep_arguments(p):
    add_param_options(p)
    p.add_argument("--speed", required=True, metavar="START:STOP:STEP|LIST")
    p.add_argument("--duration", type=float, default=0.5, metavar="S")
    p.add_argument("--force", type=float, metavar="F")
    p.add_argument("--plot", metavar="PNG")
    p.add_argument("--phase-plot", metavar="PNG", help="phase portraits of the first 6 speeds")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("sweep", _sweep_arguments,
                  help="limit-cycle amplitude and growth versus disc speed")
def _cmd_sweep(args):
    from brake_squeal import analysis, assessment, stability
    bank, speeds = _bank_and_speeds(args)
    check_range("--duration", args.duration, 0.1, None, low_open=True)
    if bank.n_modes > 1:
        return _bank_speeds(args, bank, speeds, "sweep")
    p = bank.modes[0]
    with progress(speeds.size, "sweep") as update:
        sw = analysis.speed_sweep(p, speeds, args.duration, args.force, progress=update)
    v_lin = assessment.critical_speed(p, args.force)
    hopf = analysis.hopf_criticality(p, args.force)
    bif = {"kind": hopf.kind, "speed_hopf": hopf.speed_hopf, "reason": hopf.reason,
           "amplitude_below": finite_or_none(hopf.amplitude_below),
           "amplitude_above": finite_or_none(hopf.amplitude_above)}
    if args.plot:
        from brake_squeal import plots
        plots.plot_sweep(sw, args.plot, v_lin)
    if args.phase_plot:
        from brake_squeal import plots, transient
        chosen = speeds[:6]
        runs = transient.simulate_ensemble(p, chosen, args.force, args.duration, decimation=2)
        plots.plot_limit_cycles({float(v): r for v, r in zip(chosen, runs)}, args.phase_plot)
    out = {"speed": sw.speed.tolist(), "amplitude_y_dot": sw.amplitude_y_dot.tolist(),
           "amplitude_x_dot": sw.amplitude_x_dot.tolist(), "growth_rate": sw.growth_rate.tolist(),
           "linear_growth_rate": sw.linear_growth_rate.tolist(),
           "dominant_freq_hz": sw.dominant_freq_hz.tolist(), "diverged": sw.diverged.tolist(),
           "duration": sw.duration,
           "tail_s": sw.tail_s, "critical_speed_linear": v_lin, "bifurcation": bif,
           "params": p.to_dict(), "plot": args.plot, "phase_plot": args.phase_plot}
    if args.json:
        emit_json(out)
        return 0
    print(f"{'v [m/s]':>8} {'max|Ydot|':>10} {'max|Xdot|':>10} {'growth':>9} {'linear':>9} {'f [Hz]':>8}")
    for i in range(sw.speed.size):
        note = "  diverged (no bounded limit cycle)" if sw.diverged[i] else ""
        print(f"{sw.speed[i]:8.3f} {sw.amplitude_y_dot[i]:10.4g} {sw.amplitude_x_dot[i]:10.4g} "
              f"{sw.growth_rate[i]:9.2f} {sw.linear_growth_rate[i]:9.2f} {sw.dominant_freq_hz[i]:8.1f}{note}")
    print(f"critical speed (linear, {stability.DEFAULT_GROWTH_THRESHOLD:g} 1/s): {fmt_num(v_lin)} m/s")
    print(f"Hopf bifurcation in v: {hopf.kind}: {hopf.reason}")
    for key in ("plot", "phase_plot"):
        if out[key]:
            print(f"{key}: {out[key]}")
    return 0


# --------------------------------------------------------------- stability
def _stability_arguments(p):
    add_param_options(p)
    p.add_argument("--speed", default="0.5:5:0.1", metavar="START:STOP:STEP|LIST")
    p.add_argument("--duration", type=float, default=1.0, metavar="S",
                   help="simulated time per speed for the transient criterion")
    p.add_argument("--force", type=float, metavar="F")
    p.add_argument("--threshold", type=float, default=6.0, metavar="1/S",
                   help="growth rate that counts as squeal (default 6)")
    p.add_argument("--damping", type=float, nargs="*", default=[], metavar="C",
                   help="also report the linear boundary with c1 = c2 = C [N s/m]")
    p.add_argument("--plot", metavar="PNG")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("stability", _stability_arguments,
                  help="critical speed: linearised vs transient criterion")
def _cmd_stability(args):
    from brake_squeal import analysis, assessment, stability
    bank, speeds = _bank_and_speeds(args)
    threshold = check_positive("--threshold", args.threshold)
    if speeds.size < 2:
        raise ParameterError("--speed needs at least 2 speeds")
    if bank.n_modes > 1:
        if args.damping:
            raise ParameterError("--damping applies to one mode; set modes.<name>.c1/c2 in the bank")
        return _bank_speeds(args, bank, speeds, "stability", threshold)
    p = bank.modes[0]
    with progress(speeds.size, "stability") as update:
        b = analysis.stability_boundary(p, speeds, args.duration, args.force, threshold,
                                        progress=update)
    damped = {}
    for c in args.damping:
        q = p.replace(c1=c, c2=c)
        damped[c] = {"growth": [assessment.operating_point(q, v, args.force).max_real_part
                                for v in speeds],
                     "critical_speed_linear": assessment.critical_speed(q, args.force, threshold),
                     "critical_speed_coupling": stability.coupling_critical_speed(q, args.force)}
    if args.plot:
        from brake_squeal import plots
        plots.plot_stability(b, args.plot, {f"linear, c1=c2={c:g} N s/m": (speeds, d["growth"])
                                            for c, d in damped.items()})
    sw = b.sweep
    out = {"critical_speed_linear": b.critical_speed_linear,
           "critical_speed_transient": b.critical_speed_transient,
           "critical_speed_coupling": b.critical_speed_coupling,
           "threshold": threshold, "paper_critical_speed": 3.1,
           "speed": sw.speed.tolist(), "growth_rate_linear": sw.linear_growth_rate.tolist(),
           "growth_rate_transient": sw.growth_rate.tolist(),
           "amplitude_y_dot": sw.amplitude_y_dot.tolist(), "duration": sw.duration,
           "damping": {str(c): d for c, d in damped.items()}, "params": p.to_dict(),
           "plot": args.plot}
    if args.json:
        emit_json(out)
        return 0
    print(f"{'v [m/s]':>8} {'linear [1/s]':>13} {'transient [1/s]':>16} {'max|Ydot| [m/s]':>16}")
    for i in range(sw.speed.size):
        print(f"{sw.speed[i]:8.3f} {sw.linear_growth_rate[i]:13.2f} {sw.growth_rate[i]:16.2f} "
              f"{sw.amplitude_y_dot[i]:16.4g}")
    print(f"critical speed, growth rate {threshold:g} 1/s: linear {fmt_num(b.critical_speed_linear)} m/s, "
          f"transient {fmt_num(b.critical_speed_transient)} m/s; mu(v) = mu0 at "
          f"{fmt_num(b.critical_speed_coupling)} m/s; paper: about 3.1 m/s")
    for c, d in damped.items():
        print(f"with c1 = c2 = {c:g} N s/m: linear {fmt_num(d['critical_speed_linear'])} m/s, "
              f"mu(v) = mu0 at {fmt_num(d['critical_speed_coupling'])} m/s")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


# ------------------------------------------------------- sweep / stability of a bank
def _bank_speeds(args, bank, speeds, command, threshold=None):
    """``sweep`` or ``stability`` of a bank: per-mode critical speeds (linear and transient,
    the bank's = the highest) and the summed pad velocity's amplitude."""
    from brake_squeal import analysis, stability
    threshold = threshold or stability.DEFAULT_GROWTH_THRESHOLD
    with progress(speeds.size, command) as update:
        b = analysis.bank_stability_boundary(bank, speeds, args.duration, args.force, threshold,
                                             progress=update)
    sw = b.sweep
    modes = []
    for (name, p), msw, mb in zip(bank, sw.modes, b.modes):
        modes.append({"name": name, "critical_speed_linear": mb.critical_speed_linear,
                      "critical_speed_transient": mb.critical_speed_transient,
                      "critical_speed_coupling": mb.critical_speed_coupling,
                      "amplitude_y_dot": msw.amplitude_y_dot.tolist(),
                      "growth_rate_linear": msw.linear_growth_rate.tolist(),
                      "growth_rate_transient": msw.growth_rate.tolist(),
                      "dominant_freq_hz": msw.dominant_freq_hz.tolist(),
                      "diverged": msw.diverged.tolist(), "params": p.to_dict()})
    if args.plot:
        from brake_squeal import plots
        plots.plot_bank_sweep(sw, args.plot, [m.critical_speed_linear for m in b.modes], threshold)
    out = {"speed": sw.speed.tolist(), "threshold": threshold, "duration": sw.duration,
           "tail_s": sw.tail_s, "critical_speed_linear": b.critical_speed_linear,
           "critical_speed_transient": b.critical_speed_transient,
           "amplitude_y_dot": sw.amplitude_y_dot.tolist(),
           "dominant_freq_hz": sw.dominant_freq_hz.tolist(), "modes": modes, "plot": args.plot}
    if args.json:
        emit_json(out)
        return 0
    print(f"{'v [m/s]':>8} {'pad max|Ydot|':>14} {'f [Hz]':>8}  squealing modes (linear growth > "
          f"{threshold:g} 1/s)")
    for i, v in enumerate(sw.speed):
        sq = [n for n, m in zip(bank.names, sw.modes) if m.linear_growth_rate[i] > threshold]
        print(f"{v:8.3f} {sw.amplitude_y_dot[i]:14.4g} {sw.dominant_freq_hz[i]:8.1f}  "
              f"{', '.join(sq) or '-'}")
    print(f"\n{'mode':>12} {'v_c linear':>11} {'v_c transient':>14} {'mu(v)=mu0':>10}  [m/s]")
    for m in modes:
        print(f"{m['name']:>12} {fmt_num(m['critical_speed_linear']):>11} "
              f"{fmt_num(m['critical_speed_transient']):>14} {fmt_num(m['critical_speed_coupling']):>10}")
    print(f"bank: squeal below {fmt_num(b.critical_speed_linear)} m/s (linear), "
          f"{fmt_num(b.critical_speed_transient)} m/s (transient): the highest mode's")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0

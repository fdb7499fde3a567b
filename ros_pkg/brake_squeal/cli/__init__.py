"""``brake-squeal`` command-line entry point.

Errors in the input end with one line on stderr and exit code 2; ``--json``
prints exactly one JSON object on stdout.
"""

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from brake_squeal import cea, fitting
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.params import load_params, parse_assignments, save_params
from brake_squeal.sim.config import FILE_KEYS
from brake_squeal.validation import check_finite

__all__ = ["main", "parse_range", "build_parser", "EXIT_BAD_INPUT"]

#: Exit code for bad input (argparse's convention).
EXIT_BAD_INPUT = 2
_MAX_GRID = 1_000_000


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def parse_range(text, name="range"):
    """Parse ``START:STOP:STEP`` (inclusive) or a comma-separated list of floats.

    Parameters
    ----------
    text : str
        The specification.
    name : str
        Option name for error messages.

    Returns
    -------
    ndarray, shape (n,)
        n >= 1.

    Raises
    ------
    ParameterError
        Malformed, non-finite, empty or too large a range.
    """
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ParameterError(f"{name} must be START:STOP:STEP or a list, got {text!r}")
        start, stop, step = (check_finite(name, s) for s in parts)
        if step <= 0:
            raise ParameterError(f"{name} step must be > 0, got {step:g}")
        if stop < start:
            raise ParameterError(f"{name} is empty: stop {stop:g} < start {start:g}")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > _MAX_GRID:
            raise ParameterError(f"{name} has {n} points, more than {_MAX_GRID}")
        return start + step * np.arange(n)
    items = [s for s in text.split(",") if s.strip()]
    if not items:
        raise ParameterError(f"{name} is empty")
    return np.array([check_finite(name, s) for s in items])


def _params_from_args(args):
    overrides = parse_assignments(getattr(args, "set", None))
    return load_params(args.params, overrides, other_keys=FILE_KEYS)


def _add_param_options(p):
    p.add_argument("--params", metavar="FILE", help="ROS parameter YAML (default: the paper's values)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override one parameter (repeatable), e.g. --set k1=2.4e9")


def _emit_json(obj):
    print(json.dumps(obj, default=_json_default))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


# --------------------------------------------------------------------- cea
def _cmd_cea(args):
    p = _params_from_args(args)
    mu = parse_range(args.mu, "--mu")
    sweep = cea.mu_sweep(p, mu)
    hopf = cea.hopf_point(p, float(mu.min()), float(mu.max())) if mu.max() > mu.min() else None
    if args.plot:
        from brake_squeal import plots
        plots.plot_cea(sweep, hopf, args.plot)
    if args.json:
        _emit_json({
            "mu": mu.tolist(),
            "eigenvalues": [[{"re": float(l.real), "im": float(l.imag)} for l in row]
                            for row in sweep.eigenvalues],
            "freq_hz": sweep.freq_hz.tolist(),
            "damping_ratio": sweep.damping_ratio.tolist(),
            "max_real_part": sweep.max_real_part.tolist(),
            "hopf_mu": None if hopf is None else hopf.mu,
            "coalescence_hz": None if hopf is None else hopf.freq_hz,
            "hopf_method": None if hopf is None else hopf.method.value,
            "params": p.to_dict(),
            "plot": args.plot,
        })
        return 0
    print(f"{'mu':>8} {'f1 [Hz]':>10} {'f2 [Hz]':>10} {'max Re [1/s]':>13} {'min zeta':>10}")
    stride = max(1, mu.size // 25)
    for i in range(0, mu.size, stride):
        f = np.sort(np.unique(np.round(sweep.freq_hz[i], 6)))
        f1, f2 = (f[0], f[-1]) if f.size else (math.nan, math.nan)
        print(f"{mu[i]:8.4f} {f1:10.2f} {f2:10.2f} {sweep.max_real_part[i]:13.3f} "
              f"{sweep.damping_ratio[i].min():10.5f}")
    if hopf is None:
        print(f"Hopf point: none in mu [{mu.min():g}, {mu.max():g}]")
    else:
        print(f"Hopf point mu0 = {hopf.mu:.6f}, coalescence frequency {hopf.freq_hz:.2f} Hz "
              f"({hopf.method.value})")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


# --------------------------------------------------------------------- fit
def _fmt_rel(x):
    return "      -" if x is None else f"{100 * x:+7.2f}%"


def _print_rsm_tables(tables):
    sc = tables["scans"]
    f, t = sc["frequency_vs_k1"], sc["hopf_vs_theta"]
    print("Initialisation scans (Figures 6, 7)")
    print(f"  k1 with zero coalescence-frequency error: ours {f['k1_best']:.4e} N/m, "
          f"paper {f['paper_k1_best']:.4e} N/m ({_fmt_rel((f['k1_best'] - f['paper_k1_best']) / f['paper_k1_best']).strip()})")
    print(f"  theta giving mu0 = 0.4 at k1=2.27e9: ours {t['theta_at_target']:.5f} rad, "
          f"paper {t['paper_theta_at_target']} rad")
    print("\nTable 2: steepest ascent (theta tuned per point for mu0 = 0.4)")
    print(f"  {'k1 [N/m]':>10} {'k2 [N/m]':>10} {'theta':>9} {'Re ours':>9} {'Re paper':>9} {'diff':>8}")
    for r in tables["table2"]:
        print(f"  {r['k1']:10.3e} {r['k2']:10.3e} {r['theta']:9.5f} {r['real_part']:9.1f} "
              f"{r['paper_real_part']:9.1f} {_fmt_rel(r['rel_diff'])}")
    print("\nTable 3: central composite design (delta = 0.03e9 N/m)")
    print(f"  {'lvl':>5} {'theta':>8} {'paper':>8} {'diff':>8} | {'Re':>7} {'paper':>7} {'diff':>8} "
          f"| {'f [Hz]':>8} {'paper':>8} {'diff':>8} | Re/f at paper theta")
    for r in tables["table3"]:
        print(f"  {r['level_k1']:+d},{r['level_k2']:+d} {r['theta']:8.5f} {r['paper_theta']:8.5f} "
              f"{_fmt_rel(r['rel_diff_theta'])} | {r['real_part']:7.1f} {r['paper_real_part']:7.1f} "
              f"{_fmt_rel(r['rel_diff_real_part'])} | {r['freq_hz']:8.1f} {r['paper_freq_hz']:8.1f} "
              f"{_fmt_rel(r['rel_diff_freq'])} | {r['real_part_at_paper_theta']:7.1f} "
              f"{r['freq_hz_at_paper_theta']:8.1f}")
    print("\nResponse surfaces (Eq. 19-21), raw coefficients on 1, k1, k2, k1^2, k2^2, k1 k2")
    for name, s in tables["surfaces"].items():
        ours = " ".join(f"{c:10.3e}" for c in s["raw_coeffs"])
        paper = " ".join(f"{c:10.3e}" for c in s["paper_raw_coeffs"])
        print(f"  {name:>9} ours : {ours}   (rms residual {s['rms_residual']:.3g})")
        print(f"  {'':>9} paper: {paper}")
    sol = tables["solution"]
    print("\nEq. 22 solution")
    for k in ("k1", "k2", "theta"):
        print(f"  {k:>5}: ours {sol[k]:.6g}, paper {sol['paper'][k]:.6g} "
              f"({_fmt_rel((sol[k] - sol['paper'][k]) / sol['paper'][k]).strip()})")


def _cmd_fit(args):
    base = _params_from_args(args)
    targets = fitting.FitTargets(freq_hz=args.target_freq, mu0=args.target_mu0, re=args.target_re)
    result = fitting.fit(args.method, base=base, targets=targets)
    paper = fitting.achieved_values(base.replace(**{k: fitting.PAPER_FINAL[k] for k in ("k1", "k2", "theta")}),
                                    targets)
    other_method = fitting.FitMethod.DIRECT if result.method is fitting.FitMethod.RSM else fitting.FitMethod.RSM
    other = fitting.fit(other_method, base=base, targets=targets)
    comparison = {
        "targets": {"coalescence_hz": targets.freq_hz, "hopf_mu": targets.mu0, "re_at_mu_0_9": targets.re},
        result.method.value: result.achieved,
        other.method.value: other.achieved,
        "paper_printed_params": paper,
        "paper_stated": {k: fitting.PAPER_FINAL[k] for k in ("coalescence_hz", "hopf_mu", "re_at_mu_0_9")},
    }
    if args.out:
        out = Path(args.out)
        if out.exists() and not args.force:
            raise ParameterError(f"--out {out} exists; pass --force to overwrite")
        a = result.achieved
        save_params(out, result.params,
                    header=(f"brake_squeal parameters from `brake-squeal fit --method {result.method.value}`\n"
                            f"targets: coalescence {targets.freq_hz} Hz, mu0 {targets.mu0}, "
                            f"Re(mu={targets.mu_re}) {targets.re} 1/s\n"
                            f"achieved: {a['coalescence_hz']:.6f} Hz, mu0 {a['hopf_mu']:.9f}, "
                            f"Re {a['re_at_mu_0_9']:.6f} 1/s"))
    plots_written = []
    if args.plot_dir:
        plots_written = _fit_plots(result if result.method is fitting.FitMethod.RSM else other,
                                   result, base, targets, Path(args.plot_dir))
    if args.json:
        _emit_json({"method": result.method.value, "params": result.params.to_dict(),
                    "achieved": result.achieved, "comparison": comparison,
                    "tables": result.tables, "out": args.out, "plots": plots_written})
        return 0
    if result.method is fitting.FitMethod.RSM:
        _print_rsm_tables(result.tables)
    print(f"\nFitted parameters ({result.method.value}): k1 = {result.params.k1:.6e} N/m, "
          f"k2 = {result.params.k2:.6e} N/m, theta = {result.params.theta:.6e} rad")
    print(f"\n{'':24} {'f_c [Hz]':>12} {'mu0':>12} {'Re(0.9) [1/s]':>14}")
    for label, row in comparison.items():
        print(f"{label:24} {_num(row['coalescence_hz']):>12} {_num(row['hopf_mu'], 6):>12} "
              f"{_num(row['re_at_mu_0_9']):>14}")
    if args.out:
        print(f"\nwrote {args.out}")
    for pth in plots_written:
        print(f"plot: {pth}")
    return 0


def _num(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def _fit_plots(rsm, result, base, targets, out_dir):
    from brake_squeal import plots
    mu = np.linspace(0.0, 1.0, 401)
    paper_p = base.replace(**{k: fitting.PAPER_FINAL[k] for k in ("k1", "k2", "theta")})
    sweeps = {"paper's printed parameters": cea.mu_sweep(paper_p, mu),
              "RSM (ours)": cea.mu_sweep(rsm.params, mu)}
    if result.method is fitting.FitMethod.DIRECT:
        sweeps["direct fit (ours)"] = cea.mu_sweep(result.params, mu)
    surfaces = {name: fitting.ResponseSurface(np.asarray(s["scaled_coeffs"]), s["k1_center"],
                                              s["k2_center"], s["delta"], s["rms_residual"])
                for name, s in rsm.tables["surfaces"].items()}
    design = [fitting.DesignPoint(r["k1"], r["k2"], r["theta"], r["real_part"], r["freq_hz"])
              for r in rsm.tables["table3"]]
    best = cea.mu_sweep(result.params, mu)
    return [
        plots.plot_scans(rsm.tables["scans"], out_dir / "fit_scans.png"),
        plots.plot_response_surfaces(surfaces, design, out_dir / "fit_response_surfaces.png"),
        plots.plot_fit_comparison(sweeps, targets, out_dir / "fit_comparison.png"),
        plots.plot_cea(best, cea.hopf_point(result.params), out_dir / "fit_cea.png",
                       title=f"CEA of the {result.method.value} fit"),
        plots.plot_cea_3d(best, out_dir / "fit_cea_3d.png"),
    ]


# --------------------------------------------------------------- transient
_AUTO_SAMPLES = 2_000_000


def _progress_bar(total, desc):
    """tqdm bar on a terminal (stderr), None otherwise."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="speed", file=sys.stderr, leave=False)


def _run_summary(r, speed, force, duration, tail_s=0.1):
    tail = r.t >= r.t[-1] - tail_s if r.t.size else np.zeros(0, dtype=bool)
    from brake_squeal import signals
    return {
        "speed": speed, "force": force, "duration": duration, "steps": r.steps, "dt": r.dt,
        "wall_s": r.wall_s, "realtime_factor": _finite_or_none(r.realtime_factor),
        "max_abs_Ydot_last_0_1s": float(np.abs(r.states[tail, 3]).max()) if tail.any() else None,
        "max_abs_Xdot_last_0_1s": float(np.abs(r.states[tail, 2]).max()) if tail.any() else None,
        "final_state": r.final_state.tolist(),
        "dominant_freq_hz": signals.dominant_frequency_hz(r.states[tail, 3], 1.0 / r.sample_dt)
        if tail.sum() > 4 else None,
        "mu_range": [float(r.mu.min()), float(r.mu.max())] if r.mu.size else None,
        "samples": int(r.t.size), "sample_dt": r.sample_dt, "diverged": r.diverged,
    }


def _write_run(path, r):
    path = Path(path)
    if path.suffix == ".npz":
        np.savez_compressed(path, t=r.t, X=r.states[:, 0], Y=r.states[:, 1], Xdot=r.states[:, 2],
                            Ydot=r.states[:, 3], mu=r.mu, speed=r.speed, force=r.force)
    elif path.suffix == ".csv":
        data = np.column_stack([r.t, r.states, r.mu, r.speed, r.force])
        np.savetxt(path, data, delimiter=",", fmt="%.10g",
                   header="t_s,X_m,Y_m,Xdot_m_per_s,Ydot_m_per_s,mu,speed_m_per_s,force_N",
                   comments="")
    else:
        raise ParameterError(f"--out must end in .npz or .csv, got {path.name!r}")


def _cmd_simulate(args):
    from brake_squeal import transient
    from brake_squeal.errors import DivergenceError
    from brake_squeal.validation import check_finite as _cf, check_nonnegative as _cnn
    p = _params_from_args(args)
    speed = _cf("--speed", args.speed)
    force = _cnn("--force", p.F_brake if args.force is None else args.force)
    duration = _cnn("--duration", args.duration)
    if duration == 0:
        raise ParameterError("--duration must be > 0")
    if args.out and Path(args.out).suffix not in (".npz", ".csv"):
        raise ParameterError(f"--out must end in .npz or .csv, got {Path(args.out).name!r}")
    dt = transient.default_dt(p, args.dt_per_period)
    steps = int(round(duration / dt))
    decimation = args.decimation or max(1, -(-steps // _AUTO_SAMPLES))
    try:
        r = transient.simulate(p, speed, force, duration, dt=dt, decimation=decimation,
                               initial=args.initial)
        status = 0
    except DivergenceError as exc:
        r, status = exc.result, 1
        print(f"brake-squeal simulate: {exc}", file=sys.stderr)
    summary = _run_summary(r, speed, force, duration)
    summary["steps_per_period"] = args.dt_per_period
    if args.out:
        _write_run(args.out, r)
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
    if args.json:
        _emit_json(summary)
        return status
    print(f"v = {speed:g} m/s, F = {force:g} N, {duration:g} s in {r.steps} steps "
          f"(dt = {r.dt * 1e6:.3f} us), wall {r.wall_s * 1e3:.1f} ms, "
          f"real-time factor {r.realtime_factor:.1f}")
    if summary["max_abs_Ydot_last_0_1s"] is not None:
        print(f"last 0.1 s: max |Ydot| = {summary['max_abs_Ydot_last_0_1s']:.4g} m/s, "
              f"max |Xdot| = {summary['max_abs_Xdot_last_0_1s']:.4g} m/s, "
              f"dominant frequency {summary['dominant_freq_hz'] or 0:.1f} Hz")
    for key in ("out", "plot", "phase_plot"):
        if key in summary:
            print(f"{key}: {summary[key]}")
    return status


def _cmd_sweep(args):
    from brake_squeal import analysis
    p = _params_from_args(args)
    speeds = parse_range(args.speed, "--speed")
    if not args.duration > 0.1:
        raise ParameterError(f"--duration must be > 0.1 s, got {args.duration:g}")
    bar = _progress_bar(speeds.size, "sweep")
    sw = analysis.speed_sweep(p, speeds, args.duration, args.force,
                              progress=(lambda k: bar.update(k - bar.n)) if bar else None)
    if bar:
        bar.close()
    from brake_squeal import stability
    v_lin = stability.critical_speed_exact(p, args.force)
    hopf = analysis.hopf_criticality(p, args.force)
    bif = {"kind": hopf.kind, "speed_hopf": hopf.speed_hopf, "reason": hopf.reason,
           "amplitude_below": _finite_or_none(hopf.amplitude_below),
           "amplitude_above": _finite_or_none(hopf.amplitude_above)}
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
        _emit_json(out)
        return 0
    print(f"{'v [m/s]':>8} {'max|Ydot|':>10} {'max|Xdot|':>10} {'growth':>9} {'linear':>9} {'f [Hz]':>8}")
    for i in range(sw.speed.size):
        note = "  diverged (no bounded limit cycle)" if sw.diverged[i] else ""
        print(f"{sw.speed[i]:8.3f} {sw.amplitude_y_dot[i]:10.4g} {sw.amplitude_x_dot[i]:10.4g} "
              f"{sw.growth_rate[i]:9.2f} {sw.linear_growth_rate[i]:9.2f} {sw.dominant_freq_hz[i]:8.1f}{note}")
    print(f"critical speed (linear, {stability.DEFAULT_GROWTH_THRESHOLD:g} 1/s): {_num(v_lin)} m/s")
    print(f"Hopf bifurcation in v: {hopf.kind}: {hopf.reason}")
    for key in ("plot", "phase_plot"):
        if out[key]:
            print(f"{key}: {out[key]}")
    return 0


def _cmd_stability(args):
    from brake_squeal import analysis, stability
    from brake_squeal.validation import check_positive as _cp
    p = _params_from_args(args)
    speeds = parse_range(args.speed, "--speed")
    threshold = _cp("--threshold", args.threshold)
    if speeds.size < 2:
        raise ParameterError("--speed needs at least 2 speeds")
    bar = _progress_bar(speeds.size, "stability")
    b = analysis.stability_boundary(p, speeds, args.duration, args.force, threshold,
                                    progress=(lambda k: bar.update(k - bar.n)) if bar else None)
    if bar:
        bar.close()
    damped = {}
    for c in args.damping:
        q = p.replace(c1=c, c2=c)
        damped[c] = {"growth": [stability.operating_point(q, v, args.force).max_real_part
                                for v in speeds],
                     "critical_speed_linear": stability.critical_speed_exact(q, args.force, threshold),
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
        _emit_json(out)
        return 0
    print(f"{'v [m/s]':>8} {'linear [1/s]':>13} {'transient [1/s]':>16} {'max|Ydot| [m/s]':>16}")
    for i in range(sw.speed.size):
        print(f"{sw.speed[i]:8.3f} {sw.linear_growth_rate[i]:13.2f} {sw.growth_rate[i]:16.2f} "
              f"{sw.amplitude_y_dot[i]:16.4g}")
    print(f"critical speed, growth rate {threshold:g} 1/s: linear {_num(b.critical_speed_linear)} m/s, "
          f"transient {_num(b.critical_speed_transient)} m/s; mu(v) = mu0 at "
          f"{_num(b.critical_speed_coupling)} m/s; paper: about 3.1 m/s")
    for c, d in damped.items():
        print(f"with c1 = c2 = {c:g} N s/m: linear {_num(d['critical_speed_linear'])} m/s, "
              f"mu(v) = mu0 at {_num(d['critical_speed_coupling'])} m/s")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def _register_transient(sub):
    p = sub.add_parser("simulate", help="transient simulation at one disc speed")
    _add_param_options(p)
    p.add_argument("--speed", type=float, required=True, metavar="V", help="disc speed [m/s]")
    p.add_argument("--force", type=float, metavar="F", help="brake force [N] (default F_brake)")
    p.add_argument("--duration", type=float, default=0.5, metavar="S", help="simulated time [s]")
    p.add_argument("--dt-per-period", type=float, default=40, metavar="N",
                   help="RK4 steps per coalescence period (default 40)")
    p.add_argument("--decimation", type=int, metavar="K", help="keep every K-th step (default: auto)")
    p.add_argument("--initial", choices=["rest", "equilibrium"], default="rest")
    p.add_argument("--out", metavar="FILE.npz|.csv")
    p.add_argument("--plot", metavar="PNG", help="Ydot time history and mu (Figure 10)")
    p.add_argument("--phase-plot", metavar="PNG", help="phase portraits (Figure 11)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("sweep", help="limit-cycle amplitude and growth versus disc speed")
    _add_param_options(p)
    p.add_argument("--speed", required=True, metavar="START:STOP:STEP|LIST")
    p.add_argument("--duration", type=float, default=0.5, metavar="S")
    p.add_argument("--force", type=float, metavar="F")
    p.add_argument("--plot", metavar="PNG")
    p.add_argument("--phase-plot", metavar="PNG", help="phase portraits of the first 6 speeds")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("stability", help="critical speed: linearised vs transient criterion")
    _add_param_options(p)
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
    p.set_defaults(func=_cmd_stability)


# --------------------------------------------------------------- recordings
def _fmt_time(ns):
    import datetime
    if ns is None:
        return "-"
    dt = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return f"{dt:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def _damage_exit(damage):
    """Exit code 1 with a one-line error when a recording was damaged (partial result)."""
    if damage:
        print(f"brake-squeal: error: recording damaged, used the readable part: {damage}", file=sys.stderr)
        return 1
    return 0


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
        _emit_json(out)
        return _damage_exit(info.damage)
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
    return _damage_exit(info.damage)


def _cmd_analyze(args):
    from brake_squeal.bag import report
    run = report.load_run(args.file)
    summary = report.summarize(run)
    if args.out:
        out_dir = Path(args.out)
        summary["plots"] = [str(pth) for pth in report.plot_report(run, summary, out_dir)]
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=_json_default))
        summary["summary_json"] = str(out_dir / "summary.json")
    if args.json:
        _emit_json(summary)
        return _damage_exit(summary.get("damage"))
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
    print(f"critical speed observed: {_num(summary['critical_speed_observed'])} m/s")
    for pth in summary.get("plots", []):
        print(f"plot: {pth}")
    return _damage_exit(summary.get("damage"))


def _ros_context():
    """Initialise rclpy with ROS arguments from the command line; returns rclpy."""
    from brake_squeal.ros.util import ensure_ros_home
    ensure_ros_home()
    import rclpy
    rclpy.init(args=sys.argv)
    return rclpy


def _stop_flag():
    import signal
    flag = {"stop": False}

    def handler(signum, frame):
        flag["stop"] = True
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return lambda: flag["stop"]


def _cmd_record(args):
    from brake_squeal.ros import recorder
    from brake_squeal.bag.writer import Compression
    if args.file is None and args.topics and (args.topics[-1].endswith(".mcap")
                                              or not args.topics[-1].startswith("/")):
        args.file = args.topics.pop()          # `record --topics /a /b FILE`: FILE came last
    if args.file is None:
        raise ParameterError("FILE is required (a .mcap file or a bag directory)")
    topics = args.topics or list(recorder.DEFAULT_TOPICS)
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration must be > 0, got {args.duration:g}")
    if Path(args.file).exists() and not args.force:
        raise ParameterError(f"recording {args.file} exists; pass --force to overwrite")
    rclpy = _ros_context()
    try:
        stats = recorder.record(args.file, topics, args.duration, Compression(args.compression),
                                overwrite=args.force, should_stop=_stop_flag())
    finally:
        rclpy.try_shutdown()
    out = {"path": stats.path, "counts": stats.counts, "missing": stats.missing, "wall_s": stats.wall_s}
    if args.json:
        _emit_json(out)
    else:
        print(f"recorded {sum(stats.counts.values())} messages in {stats.wall_s:.1f} s to {stats.path}: "
              + ", ".join(f"{k} {v}" for k, v in stats.counts.items()))
        if stats.missing:
            print("never seen: " + ", ".join(stats.missing))
    return 0


def _cmd_replay(args):
    from brake_squeal.ros import replay
    if not args.rate > 0:
        raise ParameterError(f"--rate must be > 0, got {args.rate:g}")
    if not 0 <= args.wait <= 3600:
        raise ParameterError(f"--wait must be in [0, 3600] s, got {args.wait:g}")
    if args.min_subscribers < 1:
        raise ParameterError(f"--min-subscribers must be >= 1, got {args.min_subscribers}")
    from brake_squeal.bag.reader import Bag
    Bag(args.file).info()           # bad files fail before any ROS set-up
    rclpy = _ros_context()
    try:
        stats = replay.replay(args.file, args.rate, args.loop, args.clock, args.topics,
                              should_stop=_stop_flag(), wait_s=args.wait,
                              min_subscribers=args.min_subscribers,
                              progress=(lambda t, span: print(f"\rreplay {t:8.2f} / {span:.2f} s", end="",
                                                              file=sys.stderr, flush=True))
                              if sys.stderr.isatty() else None)
    finally:
        rclpy.try_shutdown()
    out = {"published": stats.published, "loops": stats.loops, "wall_s": stats.wall_s,
           "recording_s": stats.recording_s, "max_lateness_s": stats.max_lateness_s,
           "clock_messages": stats.clock_messages, "damage": stats.damage}
    if args.json:
        _emit_json(out)
    else:
        print(f"replayed {sum(stats.published.values())} messages ({stats.loops} loop(s)) in "
              f"{stats.wall_s:.2f} s; max lateness {stats.max_lateness_s * 1e3:.2f} ms")
    return _damage_exit(stats.damage)


def _cmd_resimulate(args):
    from brake_squeal.bag import resimulate as R
    bar = _progress_bar(100, "resimulate") if not args.json else None
    if bar:
        bar.unit = "%"
    stats = R.resimulate(args.file, args.params, args.out, overwrite=args.force,
                         progress=(lambda f: bar.update(int(100 * f) - bar.n)) if bar else None)
    if bar:
        bar.close()
    out = {"out": stats.out, "inputs": stats.inputs, "outputs": stats.outputs,
           "recording_s": stats.recording_s, "wall_s": stats.wall_s, "speedup": stats.speedup,
           "damage": stats.damage}
    if args.json:
        _emit_json(out)
    else:
        print(f"re-simulated {stats.recording_s:.3f} s of recorded inputs in {stats.wall_s:.2f} s "
              f"({stats.speedup:.1f}x real time) -> {stats.out}")
        print("outputs: " + ", ".join(f"{k} {v}" for k, v in stats.outputs.items()))
    return _damage_exit(stats.damage)


def _register_recording(sub):
    p = sub.add_parser("info", help="what `ros2 bag info` shows for an MCAP recording")
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("analyze", help="report on a recorded run: squeal episodes, critical speed")
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--out", metavar="DIR", help="write plots and summary.json")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("resimulate", help="re-run the model offline over a recording's inputs")
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--params", metavar="YAML", help="parameters overriding the recorded ones")
    p.add_argument("--out", metavar="FILE.mcap", help="default: <name>_resim.mcap beside the input")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_resimulate)

    p = sub.add_parser("record", help="record topics to MCAP (rosbag2 layout)")
    p.add_argument("file", metavar="FILE.mcap|BAGDIR", nargs="?")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="default: inputs and outputs of the node")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.add_argument("--force", action="store_true", help="overwrite an existing recording")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_record)

    p = sub.add_parser("replay", help="republish a recording with its timing")
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--rate", type=float, default=1.0, help="time scale (default 1 = real time)")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--clock", action="store_true", help="publish /clock from the recorded times")
    p.add_argument("--topics", nargs="+", metavar="TOPIC")
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="wait up to S s for subscribers on every topic before starting")
    p.add_argument("--min-subscribers", type=int, default=1, metavar="N",
                   help="with --wait: subscribers to wait for per topic (default 1)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_replay)


# --------------------------------------------------------------------- main
def build_parser():
    """Build the ``brake-squeal`` argument parser.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = _Parser(prog="brake-squeal", description="2-DoF disc-brake squeal model: CEA, "
                     "parameter fit, transient simulation and ROS 2 node.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("cea", help="complex eigenvalue analysis over a mu sweep")
    _add_param_options(p)
    p.add_argument("--mu", default="0:1:0.005", metavar="LIST|START:STOP:STEP",
                   help="friction coefficients (default 0:1:0.005)")
    p.add_argument("--plot", metavar="PNG", help="write real part / frequency loci")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_cea)

    p = sub.add_parser("fit", help="determine k1, k2, theta from the FE targets")
    _add_param_options(p)
    p.add_argument("--method", choices=[m.value for m in fitting.FitMethod], default="direct")
    p.add_argument("--target-freq", type=float, default=7168.6, metavar="HZ")
    p.add_argument("--target-mu0", type=float, default=0.4)
    p.add_argument("--target-re", type=float, default=713.41, metavar="1/S")
    p.add_argument("--out", metavar="YAML", help="write the fitted parameters")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--plot-dir", metavar="DIR", help="write scans, surfaces and comparison plots")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_fit)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


def _register_ros(sub):
    from brake_squeal.cli import ros as ros_cli   # node, bench, monitor; rclpy only in their handlers
    ros_cli.register(sub)


#: Callables ``register(subparsers)`` adding further subcommands (transient, node, ...).
_EXTRA_COMMANDS = [_register_transient, _register_recording, _register_ros]


def main(argv=None):
    """Run the ``brake-squeal`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input, 1 other failure.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (BrakeSquealError, ValueError, OSError) as exc:
        print(f"brake-squeal {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""Model commands of ``brake-squeal``: ``cea`` and ``fit``.

Owns: their arguments, handlers and output (tables, JSON); the work is done by
:mod:`brake_squeal.cea` and :mod:`brake_squeal.fitting` (``fit`` compares both
methods with :func:`brake_squeal.fitting.compare_methods`; ``fit --fe-csv`` fits a
bank to an FE CEA export with :func:`brake_squeal.fe_cea.fit_fe_modes`).
``cea`` prints the complex eigenvalue analysis itself: LAPACK eigenvalues of the state
matrix over the mu grid and :func:`brake_squeal.cea.hopf_point` over its range (Brent's
method when damped) -- the reference figures, not the steady-sliding linearisation, which
production code takes from :mod:`brake_squeal.assessment`.
May import: ``bank``, ``cea``, ``errors``, ``fe_cea``, ``fitting``, ``params``, ``plots``,
``validation``, ``cli.common``; no sim, bag or ROS module.
"""

import math
import sys
from pathlib import Path

import numpy as np

from brake_squeal import cea, fe_cea, fitting
from brake_squeal.bank import save_bank
from brake_squeal.cli.common import (CommandGroup, add_param_options, bank_from_args, emit_json, fmt_num,
                                     params_from_args, parse_range)
from brake_squeal.errors import ParameterError
from brake_squeal.params import save_params
from brake_squeal.validation import check_positive, check_range

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()


#: ``register(subparsers)`` adds ``cea`` and ``fit``.
register = COMMANDS.register


# --------------------------------------------------------------------- cea
def _cea_arguments(p):
    add_param_options(p)
    p.add_argument("--mu", default="0:1:0.005", metavar="LIST|START:STOP:STEP",
                   help="friction coefficients (default 0:1:0.005)")
    p.add_argument("--plot", metavar="PNG", help="write real part / frequency loci")
    p.add_argument("--json", action="store_true", help="print one JSON object")


@COMMANDS.command("cea", _cea_arguments, help="complex eigenvalue analysis over a mu sweep "
                  "(every mode of a bank)")
def _cmd_cea(args):
    bank = bank_from_args(args)
    if bank.n_modes > 1:
        return _cea_bank(args, bank)
    p = bank.modes[0]
    mu = parse_range(args.mu, "--mu")
    sweep = cea.mu_sweep(p, mu)
    hopf = cea.hopf_point(p, float(mu.min()), float(mu.max())) if mu.max() > mu.min() else None
    if args.plot:
        from brake_squeal import plots
        plots.plot_cea(sweep, hopf, args.plot)
    if args.json:
        emit_json({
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


def _cea_bank(args, bank):
    """``cea`` of a bank: each mode's loci, Hopf point and coalescence frequency."""
    mu = parse_range(args.mu, "--mu")
    lo, hi = float(mu.min()), float(mu.max())
    sweeps = [cea.mu_sweep(p, mu) for p in bank.modes]
    hopfs = [cea.hopf_point(p, lo, hi) if hi > lo else None for p in bank.modes]
    if args.plot:
        from brake_squeal import plots
        plots.plot_cea_bank(sweeps, hopfs, bank.names, args.plot)
    if args.json:
        emit_json({
            "mu": mu.tolist(),
            "modes": [{"name": n, "hopf_mu": None if h is None else h.mu,
                       "coalescence_hz": None if h is None else h.freq_hz,
                       "hopf_method": None if h is None else h.method.value,
                       "freq_hz": s.freq_hz.tolist(), "max_real_part": s.max_real_part.tolist(),
                       "damping_ratio": s.damping_ratio.tolist(), "params": p.to_dict()}
                      for (n, p), s, h in zip(bank, sweeps, hopfs)],
            "plot": args.plot,
        })
        return 0
    print(f"{'mode':>12} {'mu0':>9} {'f_c [Hz]':>10} {'max Re at mu = ' + format(hi, 'g') + ' [1/s]':>24}")
    for (name, _p), s, h in zip(bank, sweeps, hopfs):
        print(f"{name:>12} {fmt_num(None if h is None else h.mu, 5):>9} "
              f"{fmt_num(None if h is None else h.freq_hz, 1):>10} {s.max_real_part[-1]:24.2f}")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


# --------------------------------------------------------------------- fit
def _fit_arguments(p):
    add_param_options(p)
    p.add_argument("--method", choices=[m.value for m in fitting.FitMethod], default="direct")
    p.add_argument("--target-freq", type=float, default=None, metavar="HZ",
                   help=f"(default {_TARGET_DEFAULTS.freq_hz})")
    p.add_argument("--target-mu0", type=float, default=None, help=f"(default {_TARGET_DEFAULTS.mu0})")
    p.add_argument("--target-re", type=float, default=None, metavar="1/S",
                   help=f"(default {_TARGET_DEFAULTS.re})")
    p.add_argument("--out", metavar="YAML", help="write the fitted parameters (with --fe-csv: the bank)")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--plot-dir", metavar="DIR", help="write scans, surfaces and comparison plots "
                   "(with --fe-csv: fe_fit.png, data vs fit per mode)")
    p.add_argument("--json", action="store_true")
    fe = p.add_argument_group("fit a bank to an FE CEA export (README: Fitting a bank from your "
                              "FE CEA export)")
    fe.add_argument("--fe-csv", metavar="FILE", help="CSV with columns mode, mu, freq_hz, real_part: "
                    "fit (k1, k2, theta) per mode to the whole curves")
    fe.add_argument("--modes", metavar="NAME,...", help="fit only these modes (names or ids), in this order")
    fe.add_argument("--masses", metavar="M1,M2", help="m1, m2 [kg] of every mode (default: those of "
                    "--params/--set, the paper's 1.2, 1.0)")
    fe.add_argument("--rms-limit", type=float, default=None, metavar="FRACTION",
                    help=f"skip a mode whose RMS residual exceeds this fraction of its data range "
                         f"(default {fe_cea.RMS_LIMIT})")


_TARGET_DEFAULTS = fitting.FitTargets()
_FE_ONLY = ("modes", "masses", "rms_limit")


@COMMANDS.command("fit", _fit_arguments, help="determine k1, k2, theta from the FE targets")
def _cmd_fit(args):
    if args.fe_csv:
        return _cmd_fit_fe(args)
    given = [f"--{k.replace('_', '-')}" for k in _FE_ONLY if getattr(args, k) is not None]
    if given:
        raise ParameterError(f"{', '.join(given)} need(s) --fe-csv")
    base = params_from_args(args)
    d = _TARGET_DEFAULTS
    targets = fitting.FitTargets(freq_hz=d.freq_hz if args.target_freq is None else args.target_freq,
                                 mu0=d.mu0 if args.target_mu0 is None else args.target_mu0,
                                 re=d.re if args.target_re is None else args.target_re)
    cmp = fitting.compare_methods(args.method, base=base, targets=targets)
    result = cmp.result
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
    plots_written = _fit_plots(cmp, targets, Path(args.plot_dir)) if args.plot_dir else []
    if args.json:
        emit_json({"method": result.method.value, "params": result.params.to_dict(),
                   "achieved": result.achieved, "comparison": cmp.table,
                   "tables": result.tables, "out": args.out, "plots": plots_written})
        return 0
    if result.method is fitting.FitMethod.RSM:
        _print_rsm_tables(result.tables)
    print(f"\nFitted parameters ({result.method.value}): k1 = {result.params.k1:.6e} N/m, "
          f"k2 = {result.params.k2:.6e} N/m, theta = {result.params.theta:.6e} rad")
    print(f"\n{'':24} {'f_c [Hz]':>12} {'mu0':>12} {'Re(0.9) [1/s]':>14}")
    for label, row in cmp.table.items():
        print(f"{label:24} {fmt_num(row['coalescence_hz']):>12} {fmt_num(row['hopf_mu'], 6):>12} "
              f"{fmt_num(row['re_at_mu_0_9']):>14}")
    if args.out:
        print(f"\nwrote {args.out}")
    for pth in plots_written:
        print(f"plot: {pth}")
    return 0


def _parse_masses(text):
    """``m1,m2`` [kg] of ``--masses``."""
    parts = [t for t in str(text).split(",") if t.strip()]
    if len(parts) != 2:
        raise ParameterError(f"--masses expects M1,M2 in kg, got {text!r}")
    return check_positive("--masses m1", parts[0]), check_positive("--masses m2", parts[1])


def _fe_command(args):
    cmd = f"brake-squeal fit --fe-csv {args.fe_csv}"
    for opt in ("modes", "masses", "rms_limit"):
        if getattr(args, opt) is not None:
            cmd += f" --{opt.replace('_', '-')} {getattr(args, opt)}"
    if args.params:
        cmd += f" --params {args.params}"
    for item in args.set or ():
        cmd += f" --set {item}"
    return cmd


def _cmd_fit_fe(args):
    """``fit --fe-csv``: a bank fitted to an FE CEA export (one minimal model per mode)."""
    if args.method != fitting.FitMethod.DIRECT.value:
        raise ParameterError("--fe-csv fits the curves by least squares from the direct fit; "
                             "--method rsm does not apply")
    given = [f"--target-{k}" for k in ("freq", "mu0", "re") if getattr(args, f"target_{k}") is not None]
    if given:
        raise ParameterError(f"{', '.join(given)}: with --fe-csv the targets come from the curves")
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not args.force:
        raise ParameterError(f"--out {out} exists; pass --force to overwrite")
    base = params_from_args(args)
    masses = _parse_masses(args.masses) if args.masses is not None else None
    limit = (fe_cea.RMS_LIMIT if args.rms_limit is None
             else check_range("--rms-limit", args.rms_limit, 0.0, None, low_open=True))
    select = None if args.modes is None else [m for m in args.modes.split(",") if m.strip()]
    modes = fe_cea.read_fe_csv(args.fe_csv)
    report = fe_cea.fit_fe_modes(modes, base=base, masses=masses, select=select, rms_limit=limit)
    for s in report.skipped:
        label = "" if s.label in ("", s.name) else f" ({s.label})"
        print(f"brake-squeal fit: skipped mode {s.name}{label}: {s.reason}", file=sys.stderr)
    bank = report.bank()                      # ParameterError (exit 2) when no mode is left
    if out is not None:
        save_bank(out, bank, header=report.header(_fe_command(args)))
    plots_written = []
    if args.plot_dir:
        from brake_squeal import plots
        plots_written.append(plots.plot_fe_fit(report.fits, Path(args.plot_dir) / "fe_fit.png"))
    if args.json:
        emit_json({**report.to_json(), "file": args.fe_csv, "out": args.out, "plots": plots_written,
                   "seconds": report.seconds})
        return 0
    print(f"{'mode':>10} {'FE id':>8} {'fit':>6} {'f_c [Hz]':>10} {'mu0':>8} {'Re [1/s]':>9} "
          f"{'at mu':>6} {'rms f [Hz]':>10} {'rms Re [1/s]':>12} {'k1 [N/m]':>11} {'k2 [N/m]':>11} "
          f"{'theta [rad]':>11}")
    for f in report.fits:
        a, r, p = f.fit.achieved, f.fit.rms_residual, f.params
        print(f"{f.name:>10} {f.data.label:>8} {f.fit.method:>6} {a['coalescence_hz']:10.2f} "
              f"{a['hopf_mu']:8.4f} {a['re_at_mu_0_9']:9.2f} {f.fit.mu_report:6.3g} {r['freq_hz']:10.3g} "
              f"{r['real_part']:12.3g} {p.k1:11.4e} {p.k2:11.4e} {p.theta:11.4e}")
    print(f"\nfitted {len(report.fits)} mode(s), skipped {len(report.skipped)}, in {report.seconds:.2f} s "
          f"(masses m1 = {report.base.m1:g} kg, m2 = {report.base.m2:g} kg)")
    if out is not None:
        print(f"wrote {out}")
    for pth in plots_written:
        print(f"plot: {pth}")
    return 0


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


def _fit_plots(cmp, targets, out_dir):
    """Plots of ``fit --plot-dir`` from a :class:`~brake_squeal.fitting.FitComparison`."""
    from brake_squeal import plots
    rsm, result = cmp.rsm, cmp.result
    mu = np.linspace(0.0, 1.0, 401)
    sweeps = {"paper's printed parameters": cea.mu_sweep(cmp.paper_params, mu),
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

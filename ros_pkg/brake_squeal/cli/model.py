"""Model commands of ``brake-squeal``: ``cea`` and ``fit``.

Owns: their arguments, handlers and output (tables, JSON); the work is done by
:mod:`brake_squeal.cea` and :mod:`brake_squeal.fitting` (``fit`` compares both
methods with :func:`brake_squeal.fitting.compare_methods`).

May import: the core (cea, fitting, params, plots, errors) and
:mod:`brake_squeal.cli.common`; no sim, bag or ROS module.
"""

import math
from pathlib import Path

import numpy as np

from brake_squeal import cea, fitting
from brake_squeal.cli.common import (CommandGroup, add_param_options, emit_json, fmt_num,
                                     params_from_args, parse_range)
from brake_squeal.errors import ParameterError
from brake_squeal.params import save_params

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


@COMMANDS.command("cea", _cea_arguments, help="complex eigenvalue analysis over a mu sweep")
def _cmd_cea(args):
    p = params_from_args(args)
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


# --------------------------------------------------------------------- fit
def _fit_arguments(p):
    add_param_options(p)
    p.add_argument("--method", choices=[m.value for m in fitting.FitMethod], default="direct")
    p.add_argument("--target-freq", type=float, default=7168.6, metavar="HZ")
    p.add_argument("--target-mu0", type=float, default=0.4)
    p.add_argument("--target-re", type=float, default=713.41, metavar="1/S")
    p.add_argument("--out", metavar="YAML", help="write the fitted parameters")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--plot-dir", metavar="DIR", help="write scans, surfaces and comparison plots")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("fit", _fit_arguments, help="determine k1, k2, theta from the FE targets")
def _cmd_fit(args):
    base = params_from_args(args)
    targets = fitting.FitTargets(freq_hz=args.target_freq, mu0=args.target_mu0, re=args.target_re)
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

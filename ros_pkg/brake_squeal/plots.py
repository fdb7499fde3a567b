"""Figure-quality plots (matplotlib, non-interactive Agg backend).

May import: matplotlib and the core; no ROS, no MCAP.

Every function writes one PNG and returns its path. Axes carry units.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["save_figure", "plot_cea", "plot_cea_bank", "plot_cea_3d", "plot_response_surfaces", "plot_fit_comparison", "plot_fe_fit", "plot_scans",
           "plot_transient", "plot_limit_cycles", "plot_sweep", "plot_bank_sweep", "plot_stability",
           "plot_occurrence_matrix", "plot_band_occurrence", "plot_frequency_vs_speed",
           "plot_section_occurrence", "plot_study_propensity", "plot_study_sensitivity",
           "plot_study_hopf", "plot_study_scatter"]

_DPI = 130


def save_figure(fig, path):
    """Save ``fig`` as PNG at ``path`` (parents created), close it and return the Path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _mark_hopf(axes, hopf):
    if hopf is not None:
        for ax in axes:
            ax.axvline(hopf.mu, color="0.4", ls=":", lw=1)
        axes[0].annotate(f"Hopf point mu0 = {hopf.mu:.4f}", (hopf.mu, 0), xytext=(6, 8),
                         textcoords="offset points", fontsize=8)


def _cea_axes(ax_re, ax_f):
    """Labels of a real part / frequency versus mu panel pair."""
    ax_re.axhline(0.0, color="k", lw=0.6)
    ax_re.set(xlabel="friction coefficient mu [-]", ylabel="real part Re(lambda) [1/s]",
              title="real part")
    ax_f.set(xlabel="friction coefficient mu [-]", ylabel="frequency Im(lambda)/2pi [Hz]",
             title="frequency")


def plot_cea(sweep, hopf, path, title="Complex eigenvalue analysis"):
    """Real part and frequency of the tracked eigenvalues versus mu (Figure 4a, b / 9).

    Parameters
    ----------
    sweep : MuSweep
    hopf : HopfPoint or None
    path : str or Path
        Output PNG.
    title : str

    Returns
    -------
    Path
    """
    fig, (ax_re, ax_f) = plt.subplots(1, 2, figsize=(11, 4.2))
    upper = np.imag(sweep.eigenvalues).mean(axis=0) > 0
    for j in np.flatnonzero(upper):
        ax_re.plot(sweep.mu, sweep.real_part[:, j], lw=1.6)
        ax_f.plot(sweep.mu, sweep.freq_hz[:, j], lw=1.6)
    _cea_axes(ax_re, ax_f)
    _mark_hopf((ax_re, ax_f), hopf)
    for ax in (ax_re, ax_f):
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_cea_bank(sweeps, hopfs, names, path, title="Complex eigenvalue analysis of the bank"):
    """Real part and frequency versus mu of every mode of a bank, one colour per mode.

    Parameters
    ----------
    sweeps : sequence of MuSweep
        One per mode.
    hopfs : sequence of HopfPoint or None
    names : sequence of str
    path : str or Path
        Output PNG.
    title : str

    Returns
    -------
    Path
    """
    fig, (ax_re, ax_f) = plt.subplots(1, 2, figsize=(12, 4.6))
    for k, (sweep, hopf, name) in enumerate(zip(sweeps, hopfs, names)):
        color = f"C{k % 10}"
        upper = np.imag(sweep.eigenvalues).mean(axis=0) > 0
        for i, j in enumerate(np.flatnonzero(upper)):
            label = None if i else (name if hopf is None else f"{name} (mu0 {hopf.mu:.3f})")
            ax_re.plot(sweep.mu, sweep.real_part[:, j], lw=1.4, color=color, label=label)
            ax_f.plot(sweep.mu, sweep.freq_hz[:, j], lw=1.4, color=color)
        if hopf is not None:
            for ax in (ax_re, ax_f):
                ax.axvline(hopf.mu, color=color, ls=":", lw=0.8)
    _cea_axes(ax_re, ax_f)
    ax_re.legend(fontsize=7, loc="upper left")
    for ax in (ax_re, ax_f):
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_cea_3d(sweep, path, title="Coalescence pattern"):
    """3D plot of real part and frequency versus mu (Figure 4c / 9a).

    Parameters
    ----------
    sweep : MuSweep
    path : str or Path

    Returns
    -------
    Path
    """
    fig = plt.figure(figsize=(6.5, 5))
    ax = fig.add_subplot(projection="3d")
    upper = np.imag(sweep.eigenvalues).mean(axis=0) > 0
    for j in np.flatnonzero(upper):
        re = sweep.real_part[:, j]
        color = "tab:red" if re.max() > 1e-6 else "tab:blue"
        ax.plot(sweep.mu, sweep.freq_hz[:, j], re, color=color, lw=1.6)
    ax.set_xlabel("mu [-]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_zlabel("real part [1/s]")
    ax.set_title(title)
    return save_figure(fig, path)


def plot_fit_comparison(sweeps, targets, path):
    """Paper versus ours (Figure 9b, c): CEA of several parameter sets with the FE targets.

    Parameters
    ----------
    sweeps : dict of str to MuSweep
        Label to sweep (e.g. paper's printed parameters, RSM fit, direct fit).
    targets : FitTargets
        Finite-element targets, drawn as markers.
    path : str or Path

    Returns
    -------
    Path
    """
    fig, (ax_re, ax_f) = plt.subplots(1, 2, figsize=(11, 4.2))
    for (label, sw), style in zip(sweeps.items(), ("-", "--", "-.", ":")):
        upper = np.imag(sw.eigenvalues).mean(axis=0) > 0
        cols = np.flatnonzero(upper)
        ax_re.plot(sw.mu, sw.real_part[:, cols].max(axis=1), style, lw=1.5, label=label)
        lines = ax_f.plot(sw.mu, sw.freq_hz[:, cols[0]], style, lw=1.5, label=label)
        ax_f.plot(sw.mu, sw.freq_hz[:, cols[1]], style, lw=1.5, color=lines[0].get_color())
    ax_re.plot([targets.mu0, targets.mu_re], [0.0, targets.re], "ks", ms=6,
               label="FE targets (mu0, real part)")
    ax_f.plot([targets.mu0], [targets.freq_hz], "ks", ms=6, label="FE target (coalescence)")
    ax_re.set(xlabel="friction coefficient mu [-]", ylabel="max real part [1/s]",
              title="real part: paper vs ours")
    ax_f.set(xlabel="friction coefficient mu [-]", ylabel="frequency [Hz]",
             title="frequency: paper vs ours")
    for ax in (ax_re, ax_f):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_fe_fit(fits, path, n_grid=401):
    """FE CEA data versus the fitted minimal model (as Figure 9b, c), one panel pair per mode.

    Parameters
    ----------
    fits : sequence of brake_squeal.fe_cea.ModeFit
        Fitted modes (``name``, ``data`` rows, ``fit`` with ``params``, ``achieved``).
    path : str or Path
        Output PNG.
    n_grid : int
        mu points of the model curves.

    Returns
    -------
    Path
    """
    from brake_squeal.fitting import upper_eigenvalues
    fits = list(fits)
    fig, axes = plt.subplots(max(len(fits), 1), 2, figsize=(11, 2.8 * max(len(fits), 1)),
                             squeeze=False)
    for (ax_re, ax_f), mf in zip(axes, fits):
        d, res = mf.data, mf.fit
        mu = np.linspace(0.0, float(d.mu.max()), int(n_grid))
        lam = upper_eigenvalues(res.params, mu)
        ax_re.plot(mu, lam.real.max(axis=1), "C0-", lw=1.5, label="fit (2-DoF)")
        ax_re.plot(mu, lam.real.min(axis=1), "C0-", lw=1.5)
        ax_f.plot(mu, lam.imag.min(axis=1) / (2 * np.pi), "C0-", lw=1.5, label="fit (2-DoF)")
        ax_f.plot(mu, lam.imag.max(axis=1) / (2 * np.pi), "C0-", lw=1.5)
        ax_re.plot(d.mu, d.real_part, "k.", ms=4, label="FE CEA data")
        ax_f.plot(d.mu, d.freq_hz, "k.", ms=4, label="FE CEA data")
        a = res.achieved
        for ax in (ax_re, ax_f):
            ax.axvline(a["hopf_mu"], color="0.4", ls=":", lw=1)
            ax.grid(alpha=0.3)
        ax_re.axhline(0.0, color="k", lw=0.6)
        label = mf.name if d.label == mf.name else f"{mf.name} (FE mode {d.label})"
        ax_re.set(ylabel="real part [1/s]",
                  title=f"{label}: mu0 = {a['hopf_mu']:.4f}, Re = {a['re_at_mu_0_9']:.1f} 1/s "
                        f"at mu = {res.mu_report:g}")
        ax_f.set(ylabel="frequency [Hz]",
                 title=f"coalescence {a['coalescence_hz']:.1f} Hz; rms {res.rms_residual['freq_hz']:.3g} Hz, "
                       f"{res.rms_residual['real_part']:.3g} 1/s ({res.method})")
        if res.method == "direct":
            ax_f.annotate("three-target form: only the Hopf row's frequency is used", (0.02, 0.04),
                          xycoords="axes fraction", fontsize=7)
        ax_re.legend(fontsize=7, loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("friction coefficient mu [-]")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_response_surfaces(surfaces, design, path):
    """Response surfaces of real part, frequency and theta over (k1, k2) (Figure 8).

    Parameters
    ----------
    surfaces : dict of str to ResponseSurface
        Keys ``real_part``, ``freq_hz``, ``theta``.
    design : list of DesignPoint
        Table 3 points, drawn as markers.
    path : str or Path

    Returns
    -------
    Path
    """
    labels = {"real_part": "real part at mu=0.9 [1/s]", "freq_hz": "coalescence frequency [Hz]",
              "theta": "theta for mu0=0.4 [rad]"}
    attr = {"real_part": "re", "freq_hz": "freq_hz", "theta": "theta"}
    fig = plt.figure(figsize=(15, 4.6))
    for i, (name, s) in enumerate(surfaces.items()):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        k1 = np.linspace(s.k1_center - 1.2 * s.delta, s.k1_center + 1.2 * s.delta, 30)
        k2 = np.linspace(s.k2_center - 1.2 * s.delta, s.k2_center + 1.2 * s.delta, 30)
        g1, g2 = np.meshgrid(k1, k2)
        ax.plot_surface(g1 / 1e9, g2 / 1e9, s(g1, g2), cmap="viridis", alpha=0.8)
        ax.scatter([d.k1 / 1e9 for d in design], [d.k2 / 1e9 for d in design],
                   [getattr(d, attr[name]) for d in design], color="k", s=12)
        ax.set_xlabel("k1 [1e9 N/m]")
        ax.set_ylabel("k2 [1e9 N/m]")
        ax.set_title(labels[name], fontsize=9)
    return save_figure(fig, path)


def plot_scans(scans, path):
    """Initialisation scans: frequency error versus k1 (Figure 6), mu0 versus theta (Figure 7).

    Parameters
    ----------
    scans : dict
        ``tables["scans"]`` of an RSM :class:`FitResult`.
    path : str or Path

    Returns
    -------
    Path
    """
    f, t = scans["frequency_vs_k1"], scans["hopf_vs_theta"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(np.asarray(f["k1"]) / 1e9, np.abs(f["error_pct"]), "o-", ms=3)
    a.axvline(f["k1_best"] / 1e9, color="tab:green", ls="--", label=f"ours {f['k1_best'] / 1e9:.4f}")
    a.axvline(f["paper_k1_best"] / 1e9, color="tab:red", ls=":", label=f"paper {f['paper_k1_best'] / 1e9:.2f}")
    a.set(xlabel="k1 [1e9 N/m]", ylabel="|frequency error| [%]", title="Fig. 6: coalescence frequency error")
    mu = np.array([np.nan if m is None else m for m in t["hopf_mu"]], dtype=float)
    b.semilogx(t["theta"], mu, "o-", ms=3)
    b.axvline(t["theta_at_target"], color="tab:green", ls="--", label=f"ours {t['theta_at_target']:.5f}")
    b.axvline(t["paper_theta_at_target"], color="tab:red", ls=":", label=f"paper {t['paper_theta_at_target']}")
    b.axhline(0.4, color="0.5", lw=0.7)
    b.set(xlabel="theta [rad]", ylabel="Hopf point mu0 [-]", title="Fig. 7: Hopf point versus theta")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_transient(result, path, title=None, zoom_s=0.003):
    """Time history of Y' (full and zoomed) and mu (Figure 10).

    Parameters
    ----------
    result : SimResult
    path : str or Path
    title : str, optional
    zoom_s : float
        Length of the zoom window at the end [s].

    Returns
    -------
    Path
    """
    fig, axes = plt.subplots(3, 1, figsize=(10, 8))
    t, yd = result.t, result.states[:, 3]
    axes[0].plot(t, yd, lw=0.4)
    axes[0].set(xlabel="time [s]", ylabel="Y' [m/s]", title="pad velocity Y'")
    z = t >= t[-1] - zoom_s
    axes[1].plot(t[z] * 1e3, yd[z], lw=1.0)
    axes[1].set(xlabel="time [ms]", ylabel="Y' [m/s]", title=f"zoom: last {zoom_s * 1e3:g} ms")
    axes[2].plot(t, result.mu, lw=0.4, color="tab:orange")
    axes[2].set(xlabel="time [s]", ylabel="mu [-]", title="friction coefficient")
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_limit_cycles(results, path, tail_s=0.05):
    """Phase portraits X-X' and Y-Y' per speed (Figure 11).

    Parameters
    ----------
    results : dict of float to SimResult
        Speed [m/s] to its simulation.
    path : str or Path
    tail_s : float
        Plotted window at the end of each run [s].

    Returns
    -------
    Path
    """
    n = len(results)
    fig, axes = plt.subplots(2, n, figsize=(3.4 * n, 6.4), squeeze=False)
    for j, (v, r) in enumerate(results.items()):
        z = r.t >= r.t[-1] - tail_s
        s = r.states[z]
        axes[0, j].plot(s[:, 0] * 1e6, s[:, 2], lw=0.3)
        axes[0, j].set(xlabel="X [um]", ylabel="X' [m/s]", title=f"v = {v:g} m/s")
        axes[1, j].plot(s[:, 1] * 1e6, s[:, 3], lw=0.3, color="tab:red")
        axes[1, j].set(xlabel="Y [um]", ylabel="Y' [m/s]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_sweep(sweep, path, v_c=None):
    """Limit-cycle amplitude and growth rate versus speed.

    Parameters
    ----------
    sweep : SpeedSweep
    path : str or Path
    v_c : float, optional
        Critical speed to mark [m/s].

    Returns
    -------
    Path
    """
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(sweep.speed, sweep.amplitude_y_dot, "o-", ms=3, label="max |Y'|")
    a.plot(sweep.speed, sweep.amplitude_x_dot, "s-", ms=3, label="max |X'|")
    a.set(xlabel="disc speed v [m/s]", ylabel=f"amplitude, last {sweep.tail_s:g} s [m/s]",
          title=f"limit-cycle amplitude after {sweep.duration:g} s")
    b.plot(sweep.speed, sweep.growth_rate, "o-", ms=3, label="transient (envelope fit)")
    b.plot(sweep.speed, sweep.linear_growth_rate, "-", label="linearised steady sliding")
    b.set(xlabel="disc speed v [m/s]", ylabel="growth rate [1/s]", title="growth rate")
    b.set_yscale("symlog", linthresh=10)
    for ax in (a, b):
        if v_c is not None:
            ax.axvline(v_c, color="0.4", ls=":", lw=1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_bank_sweep(sweep, path, critical_speeds=None, threshold=None):
    """A bank versus disc speed: each mode's and the summed limit-cycle amplitude, each
    mode's linearised and transient growth rate, the critical speeds marked.

    Parameters
    ----------
    sweep : BankSweep
    path : str or Path
        Output PNG.
    critical_speeds : sequence of float or None, optional
        Each mode's (linear) critical speed [m/s].
    threshold : float, optional
        Growth rate that counts as squeal [1/s].

    Returns
    -------
    Path
    """
    fig, (ax_a, ax_g) = plt.subplots(1, 2, figsize=(12, 4.4))
    for k, (name, sw) in enumerate(zip(sweep.names, sweep.modes)):
        color = f"C{k % 10}"
        ax_a.semilogy(sweep.speed, sw.amplitude_y_dot, "o-", ms=3, lw=1, color=color, label=name)
        ax_g.plot(sweep.speed, sw.linear_growth_rate, "-", lw=1.2, color=color, label=name)
        ax_g.plot(sweep.speed, sw.growth_rate, "x", ms=4, color=color)
        vc = None if critical_speeds is None else critical_speeds[k]
        if vc is not None and np.isfinite(vc):
            for ax in (ax_a, ax_g):
                ax.axvline(vc, color=color, ls=":", lw=0.8)
    ax_a.semilogy(sweep.speed, sweep.amplitude_y_dot, "k-", lw=2, label="pad (sum of modes)")
    if threshold is not None:
        ax_g.axhline(threshold, color="k", ls="--", lw=0.8, label=f"threshold {threshold:g} 1/s")
    ax_a.set(xlabel="disc speed v [m/s]", ylabel="max |Ydot| over the tail [m/s]",
             title="limit-cycle amplitude")
    ax_g.set(xlabel="disc speed v [m/s]", ylabel="growth rate [1/s]",
             title="growth rate: linearised (lines), transient (x)")
    ax_g.set_yscale("symlog", linthresh=10.0)
    for ax in (ax_a, ax_g):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def plot_stability(boundary, path, extra=None):
    """Growth rate versus speed by both criteria, with the critical speeds.

    Parameters
    ----------
    boundary : StabilityBoundary
    path : str or Path
    extra : dict of str to (speeds, growth), optional
        More linear growth curves (e.g. with damping) to overlay.

    Returns
    -------
    Path
    """
    sw = boundary.sweep
    fig, ax = plt.subplots(figsize=(8, 4.6))
    ax.plot(sw.speed, sw.linear_growth_rate, "-", lw=1.8, label="linear (steady sliding)")
    ax.plot(sw.speed, sw.growth_rate, "o", ms=4, label="transient (envelope fit)")
    for label, (v, g) in (extra or {}).items():
        ax.plot(v, g, "--", lw=1.2, label=label)
    ax.axhline(boundary.threshold, color="k", lw=0.8, ls="--",
               label=f"threshold {boundary.threshold:g} 1/s")
    for name, v, color in (("linear", boundary.critical_speed_linear, "tab:blue"),
                           ("transient", boundary.critical_speed_transient, "tab:orange"),
                           ("mu(v) = mu0", boundary.critical_speed_coupling, "tab:green")):
        if v is not None:
            ax.axvline(v, color=color, ls=":", label=f"{name}: {v:.3f} m/s")
    ax.axvline(3.1, color="tab:red", lw=0.8, alpha=0.6, label="paper: about 3.1 m/s")
    ax.set_yscale("symlog", linthresh=10)
    ax.set(xlabel="disc speed v [m/s]", ylabel="growth rate [1/s]",
           title="stability boundary of steady sliding")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


# ----------------------------------------------------------------- noise matrix (brake-squeal matrix)
def _temperature_label(t):
    return "no temperature given" if t is None else f"{t:g} degC"


def plot_occurrence_matrix(summary, path, title="Squeal occurrence"):
    """Heat maps of squeal occurrence, pressure x start speed: one panel per kind and temperature.

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.noise_report.summarize` (its ``matrix_by_kind``, else ``matrix``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    by_kind = summary.get("matrix_by_kind") or {"": summary["matrix"]}
    panels = [(kind, m, k) for kind, m in by_kind.items() for k in range(len(m["temperatures"]))]
    n = max(1, len(panels))
    ncols = min(4, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.9 * ncols + 1.4, 3.1 * nrows + 0.8),
                             squeeze=False, constrained_layout=True)
    image = None
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax, (kind, m, k) in zip(axes.flat, panels):
        speeds, pressures = m["speeds"], m["pressures"]
        grid = np.array([[np.nan if c is None else c for c in row] for row in m["percent"][k]],
                        dtype=float).reshape(len(pressures), len(speeds))
        image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="Reds",
                          vmin=0.0, vmax=100.0, interpolation="nearest")
        ax.set_facecolor("0.88")
        ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds], fontsize=7)
        ax.set_yticks(range(len(pressures)), [f"{p / 1e6:g}" for p in pressures], fontsize=7)
        if grid.size <= 120:
            for (i, j), val in np.ndenumerate(grid):
                if np.isfinite(val):
                    ax.text(j, i, f"{val:.0f}", ha="center", va="center", fontsize=5.5,
                            color="white" if val > 60 else "black")
        ax.set_xlabel("start speed [m/s]", fontsize=8)
        ax.set_ylabel("pressure [MPa]", fontsize=8)
        label = _temperature_label(m["temperatures"][k])
        ax.set_title(f"{kind}, {label}" if kind else label, fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.6,
                     label="applications that squeal [%]")
    fig.suptitle(f"{title}: {summary['squealing']} of {summary['applications']} applications "
                 f"({summary['occurrence_percent']:.1f} %); speed at the friction radius")
    return save_figure(fig, path)


def plot_band_occurrence(summary, path, title="Squeal occurrence by 1/3-octave band"):
    """Bar chart: percent of all applications that squeal in each 1/3-octave band.

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.noise_report.summarize` (its ``by_band``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    bands = summary["by_band"]
    fig, ax = plt.subplots(figsize=(8.5, 4.0))
    x = np.arange(len(bands))
    pct = [b["percent"] for b in bands]
    ax.bar(x, pct, color="tab:red", width=0.75)
    for xi, b in zip(x, bands):
        if b["count"]:
            ax.text(xi, b["percent"], str(b["count"]), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [f"{b['center_hz'] / 1e3:g}" for b in bands])
    ax.set(xlabel="1/3-octave band, nominal centre [kHz]",
           ylabel="applications squealing in the band [% of all]",
           title=f"{title} ({summary['applications']} applications)")
    ax.set_ylim(0.0, max(5.0, 1.15 * max(pct or [0.0])))
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_frequency_vs_speed(results, path, title="Squeal frequency versus speed"):
    """Scatter of the squealing applications: squeal frequency over start speed, colour = pressure.

    Parameters
    ----------
    results : sequence of dict
        Result records (:mod:`brake_squeal.noise_report`).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    fig, ax = plt.subplots(figsize=(8.0, 4.6))
    rows = [r for r in results if r.get("squeal") and r.get("freq_hz") is not None]
    scatter = None
    for kind, marker in (("drag", "o"), ("decel", "^")):
        sel = [r for r in rows if r.get("kind") == kind]
        if sel:
            scatter = ax.scatter([r["speed"] for r in sel], [r["freq_hz"] / 1e3 for r in sel],
                                 c=[r["pressure"] / 1e6 for r in sel], cmap="viridis",
                                 marker=marker, s=18, alpha=0.8, label=f"{kind} ({len(sel)})",
                                 vmin=min(r["pressure"] for r in rows) / 1e6,
                                 vmax=max(r["pressure"] for r in rows) / 1e6)
    if scatter is not None:
        fig.colorbar(scatter, ax=ax, label="pressure [MPa]")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no squealing application", transform=ax.transAxes, ha="center")
    ax.set(xlabel="start speed at the friction radius [m/s]", ylabel="squeal frequency [kHz]",
           title=title)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_section_occurrence(summary, path, title="Squeal occurrence by section"):
    """Horizontal bars: percent of each section's applications that squeal.

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.noise_report.summarize` (its ``by_section``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    secs = summary["by_section"]
    fig, ax = plt.subplots(figsize=(8.0, 0.8 + 0.32 * max(1, len(secs))))
    y = np.arange(len(secs))
    ax.barh(y, [s["percent"] for s in secs], color="tab:red", height=0.7)
    for yi, s in zip(y, secs):
        ax.text(min(s["percent"], 100.0) + 1.0, yi, f"{s['squealing']} / {s['applications']}",
                va="center", fontsize=7)
    ax.set_yticks(y, [s["section"] for s in secs], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0.0, 115.0)
    ax.set(xlabel="applications that squeal [%]", title=title)
    ax.grid(axis="x", alpha=0.3)
    return save_figure(fig, path)


def plot_study_propensity(summary, path, title="Squeal propensity under parameter scatter"):
    """Propensity [% of samples] versus sliding speed, one line per brake pressure.

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.batch.study.summarize` (its ``by_operating_point``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    ops = summary["by_operating_point"]
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for p in sorted({o["pressure"] for o in ops}):
        pts = sorted((o["speed"], o["percent"]) for o in ops if o["pressure"] == p)
        ax.plot([v for v, _ in pts], [np.nan if q is None else q for _, q in pts], "o-",
                label=f"{p / 1e6:g} MPa")
    ax.set_ylim(-2.0, 102.0)
    ax.set(xlabel="sliding speed v [m/s]", ylabel="samples that squeal [%]",
           title=f"{title} ({summary['samples']} samples, {summary['criterion']})")
    ax.grid(alpha=0.3)
    ax.legend(title="pressure", fontsize=8)
    return save_figure(fig, path)


def plot_study_sensitivity(summary, path, title="Sensitivity of the growth rate"):
    """Bars: Spearman rank correlation of each scattered parameter with the worst growth rate.

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.batch.study.summarize` (its ``sensitivity``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    sens = summary["sensitivity"]
    names = sorted(sens, key=lambda k: -abs(sens[k] or 0.0))
    vals = [sens[k] or 0.0 for k in names]
    fig, ax = plt.subplots(figsize=(7.0, 0.9 + 0.4 * max(1, len(names))))
    y = np.arange(len(names))
    ax.barh(y, vals, color=["tab:red" if v > 0 else "tab:blue" for v in vals], height=0.6)
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0.0, color="0.3", lw=0.8)
    ax.set_xlim(-1.05, 1.05)
    ax.set(xlabel="Spearman rank correlation with the worst growth rate [-]", title=title)
    ax.grid(axis="x", alpha=0.3)
    return save_figure(fig, path)


def plot_study_hopf(summary, path, title="Hopf point over the samples"):
    """Histogram of the Hopf point mu0 of each mode (a line where it does not scatter).

    Parameters
    ----------
    summary : dict
        From :func:`brake_squeal.batch.study.summarize` (its ``hopf``).
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    fixed = []
    for name, h in summary["hopf"].items():
        if not h["counts"]:
            continue
        edges = np.asarray(h["bins"])
        if edges[0] == edges[-1]:            # the same in every sample (its mode is not scattered)
            fixed.append((name, edges[0]))
            continue
        ax.stairs(h["counts"], edges, label=f"{name} (median {h['p50']:.4f})", fill=False)
    for i, (name, mu) in enumerate(fixed):
        ax.axvline(mu, color=f"C{i % 10}", ls=":", lw=1.2, label=f"{name} {mu:.4f} (not scattered)")
    ax.set(xlabel="Hopf point mu0 [-]", ylabel="samples", title=title)
    ax.grid(alpha=0.3)
    if summary["hopf"]:
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def plot_study_scatter(x, growth, valid, name, threshold, path):
    """Worst growth rate of each sample versus one scattered parameter, the threshold marked.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The parameter's sampled values (SI).
    growth : ndarray, shape (n,)
        Worst growth rate over the operating points [1/s].
    valid : ndarray of bool, shape (n,)
    name : str
    threshold : float
        ``squeal_on`` [1/s].
    path : str or Path

    Returns
    -------
    Path
    """
    ok = valid & np.isfinite(growth)
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    hot = ok & (growth > threshold)
    ax.scatter(x[ok & ~hot], growth[ok & ~hot], s=4, color="tab:blue", alpha=0.5, label="quiet")
    ax.scatter(x[hot], growth[hot], s=4, color="tab:red", alpha=0.5, label="squeals")
    ax.axhline(threshold, color="0.3", ls="--", lw=1, label=f"squeal_on {threshold:g} 1/s")
    ax.set(xlabel=name, ylabel="worst growth rate max Re(lambda) [1/s]",
           title=f"Growth rate versus {name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)

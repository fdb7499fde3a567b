"""The figures of ``brake-squeal calibrate --plot-dir``.

Owns: the agreement map across the two most influential free parameters
(:func:`plot_agreement_map`: the global sample coloured by agreement, the best set
marked), predicted against measured per application before and after
(:func:`plot_applications`), the frequency match per mode (:func:`plot_frequency_match`)
and :func:`write_plots` (all three).
May import: ``plots`` (the figure style and :func:`~brake_squeal.plots.save_figure`), numpy,
scipy (``scipy.stats``: the rank correlation); no ROS, no MCAP.
"""

from pathlib import Path

import numpy as np

from brake_squeal import plots

__all__ = ["FILES", "influence", "plot_agreement_map", "plot_applications", "plot_frequency_match",
           "write_plots"]

#: The files :func:`write_plots` writes, in order.
FILES = ("calibrate_agreement_map.png", "calibrate_applications.png", "calibrate_frequency.png")


def influence(values, errors):
    """|Spearman correlation| of each free parameter with the misclassified count, shape (F,)."""
    from scipy.stats import spearmanr
    out = []
    for k in range(values.shape[1]):
        x = values[:, k]
        r = spearmanr(x, errors).statistic if np.std(x) > 0 and np.std(errors) > 0 else 0.0
        out.append(0.0 if not np.isfinite(r) else abs(float(r)))
    return np.array(out)


def plot_agreement_map(result, path):
    """The global sample's agreement [%] over the two most influential free parameters (one
    free parameter: agreement against it), the best set marked."""
    plt = plots.plt
    v, s = result.global_values, result.global_scores
    n_apps = result.problem.n_apps
    agree = 100.0 * (1.0 - s["errors"] / n_apps)
    names = [f.name for f in result.problem.free]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if v.shape[1] == 1:
        order = np.argsort(v[:, 0])
        ax.plot(v[order, 0], agree[order], ".", ms=3)
        ax.axvline(result.best[0], color="tab:red", label="best")
        ax.set_xlabel(names[0])
        ax.set_ylabel("agreement [%]")
    else:
        i, j = np.argsort(-influence(v, s["errors"]), kind="stable")[:2]
        sc = ax.scatter(v[:, i], v[:, j], c=agree, s=6, cmap="viridis", vmin=0, vmax=100)
        fig.colorbar(sc, ax=ax, label="agreement [%]")
        ax.plot(result.best[i], result.best[j], "r*", ms=14, label="best")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
    ax.legend(loc="best")
    ax.set_title("Agreement over the global sample")
    return plots.save_figure(fig, path)


def plot_applications(before, after, path):
    """Growth rate per application before and after, measured squeal marked."""
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(max(6.4, 0.25 * len(after)), 4.8))
    x = np.arange(len(after))
    for rows, label, m in ((before, "before", "o"), (after, "after", "s")):
        g = np.array([r["growth_per_s"] for r in rows])
        ax.plot(x, np.clip(g, -50, 300), m, mfc="none", label=f"predicted growth, {label}")
    meas = np.array([r["measured_squeal"] for r in after])
    ax.plot(x[meas], np.full(meas.sum(), -40.0), "k^", label="measured squeal")
    ax.axhline(6.0, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("application")
    ax.set_ylabel("growth rate [1/s] (clipped to -50..300)")
    ax.set_title("Predicted against measured, before and after")
    ax.legend(loc="best", fontsize=8)
    return plots.save_figure(fig, path)


def plot_frequency_match(before, after, mode_names, path):
    """Measured against predicted squeal frequency per mode, before and after."""
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for rows, label, m in ((before, "before", "o"), (after, "after", "s")):
        for name in mode_names:
            sel = [r for r in rows if r["measured_squeal"] and r["measured_freq_hz"]
                   and r["mode"] == name]
            if sel:
                ax.plot([r["measured_freq_hz"] for r in sel], [r["predicted_freq_hz"] for r in sel],
                        m, mfc="none", label=f"{name}, {label}")
    lim = ax.get_xlim()
    ax.plot(lim, lim, "k-", lw=0.6)
    ax.set_xlabel("measured squeal frequency [Hz]")
    ax.set_ylabel("predicted (matched mode) [Hz]")
    ax.set_title("Frequency match per mode")
    ax.legend(loc="best", fontsize=8)
    return plots.save_figure(fig, path)


def write_plots(out_dir, result, before, after, mode_names):
    """The three figures of :data:`FILES` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f for f in FILES]
    plot_agreement_map(result, paths[0])
    plot_applications(before, after, paths[1])
    plot_frequency_match(before, after, mode_names, paths[2])
    return paths

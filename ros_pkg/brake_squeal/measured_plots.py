"""The figures of ``brake-squeal analyze --measured``: the measured brake beside the model.

Owns: the microphone's spectrogram with the modes' predicted frequencies and the
predicted and measured squeal over it (:func:`plot_spectrogram`), measured against
predicted occurrence by 1/3-octave band (:func:`plot_band_agreement`), the confusion
per schedule section (:func:`plot_section_confusion`), level against frequency
(:func:`plot_level_vs_frequency`) and :func:`write_plots` (all four).
May import: the core (``plots``: the figure style and :func:`~brake_squeal.plots.save_figure`;
``noise_report``: the bands; ``agreement``: the outcomes), numpy; no ROS, no MCAP, no
subpackage (the inputs are plain arrays and dicts, and objects with the attributes named).
"""

from pathlib import Path

import numpy as np

from brake_squeal import plots
from brake_squeal.agreement import OUTCOMES
from brake_squeal.noise_report import BANDS

__all__ = ["FILES", "OUTCOME_COLOURS", "spectrogram", "plot_spectrogram", "plot_band_agreement",
           "plot_section_confusion", "plot_level_vs_frequency", "write_plots"]

#: The files :func:`write_plots` writes, in order.
FILES = ("measured_spectrogram.png", "measured_by_band.png", "measured_confusion_by_section.png",
         "measured_level_vs_frequency.png")
#: Colour of each outcome.
OUTCOME_COLOURS = {"hit": "tab:green", "miss": "tab:red", "false_alarm": "tab:orange",
                   "silent": "0.6"}
#: Samples per spectrogram column and the most columns drawn over a recording.
_NPERSEG, _MAX_COLUMNS = 2048, 2000
#: Outcomes are written over the spectrogram up to this many applications.
_MAX_LABELS = 30
#: Frequency ticks of the level scatter [kHz].
_FREQ_TICKS_KHZ = (0.5, 1.0, 1.25, 2.0, 3.15, 5.0, 8.0, 12.5, 16.0, 20.0)
#: Reference of the spectrogram's levels [Pa].
_P_REF_PA = 20e-6


def spectrogram(run, pa_per_full_scale, hop):
    """Power spectral density of one gap-free run in dB re (20 uPa)^2/Hz.

    Parameters
    ----------
    run : object
        ``samples`` (full scale), ``rate_hz`` and ``time_at(index)`` [s] (an
        :class:`~brake_squeal.bag.measured.AudioRun`).
    pa_per_full_scale : float or None
        None: as if 1 Pa per full scale.
    hop : int
        Samples between columns.

    Returns
    -------
    t_s : ndarray, shape (m,)
        Column centres [s].
    f_hz : ndarray, shape (_NPERSEG // 2 + 1,)
    psd_db : ndarray, shape (_NPERSEG // 2 + 1, m)
    """
    x = np.asarray(run.samples, dtype=float) * (pa_per_full_scale or 1.0)
    if x.size < _NPERSEG:
        return np.zeros(0), np.zeros(0), np.zeros((0, 0))
    win = np.hanning(_NPERSEG)
    frames = np.lib.stride_tricks.sliding_window_view(x, _NPERSEG)[::hop]
    p = np.abs(np.fft.rfft(frames * win, axis=1)) ** 2 / (run.rate_hz * np.sum(win ** 2))
    p[:, 1:-1] *= 2.0
    starts = hop * np.arange(frames.shape[0])
    with np.errstate(divide="ignore"):
        db = 10.0 * np.log10(np.maximum(p, 1e-30) / _P_REF_PA ** 2)
    return (run.time_at(starts + _NPERSEG / 2), np.fft.rfftfreq(_NPERSEG, 1.0 / run.rate_hz), db.T)


def _shade_applications(ax, applications, label=True):
    for a in applications:
        ax.axvspan(a["start_s"], a["end_s"], color=OUTCOME_COLOURS[a["outcome"]], alpha=0.12, lw=0)
        if label:
            ax.text(0.5 * (a["start_s"] + a["end_s"]), 1.0, a["outcome"].replace("_", " "),
                    transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7,
                    color=OUTCOME_COLOURS[a["outcome"]])


def plot_spectrogram(runs, pa_per_full_scale, prediction, frames, applications, path,
                     title="Microphone with the model's prediction"):
    """The microphone's spectrogram, the modes' predicted frequencies over it, and the predicted
    and measured squeal flags below it.

    Parameters
    ----------
    runs : sequence of object
        Gap-free runs (see :func:`spectrogram`).
    pa_per_full_scale : float or None
    prediction : object
        ``risk`` (``t``, ``squeal``), ``risk_modes`` (per name ``freq_hz``) and
        ``mode_names`` (a :class:`~brake_squeal.bag.report.RunData`).
    frames : object
        ``centre_s`` and ``squeal`` (a :class:`~brake_squeal.bag.measured.FrameSeries`).
    applications : sequence of dict
        ``start_s``, ``end_s``, ``outcome``.
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    plt = plots.plt
    fig, (ax, flags) = plt.subplots(2, 1, figsize=(11, 6.2), sharex=True,
                                    gridspec_kw={"height_ratios": [4, 1]})
    total = sum(r.samples.size for r in runs)
    hop = max(_NPERSEG // 2, total // _MAX_COLUMNS)
    image, f_top = None, 0.0
    parts = [spectrogram(r, pa_per_full_scale, hop) for r in runs]
    levels = np.concatenate([d.ravel() for _, _, d in parts if d.size]) if parts else np.zeros(0)
    vmax = float(np.percentile(levels, 99.9)) if levels.size else 0.0
    for t, f, db in parts:
        if t.size > 1:              # columns evenly spaced within a run (its sample clock)
            half = 0.5 * (t[-1] - t[0]) / (t.size - 1)
            image = ax.imshow(db, origin="lower", aspect="auto", cmap="magma", vmin=vmax - 80.0,
                              vmax=vmax, interpolation="nearest",
                              extent=(t[0] - half, t[-1] + half, 0.0, f[-1] / 1e3))
            f_top = max(f_top, float(f[-1]))
    risk = prediction.risk
    for k, name in enumerate(prediction.mode_names or []):
        fm = prediction.risk_modes.get(name, {}).get("freq_hz")
        if fm is not None and np.isfinite(fm).any():
            ax.plot(risk["t"], fm / 1e3, lw=1.0, ls="--", color=f"C{k % 10}",
                    label=f"{name}: predicted frequency")
    ax.set_ylim(0.0, (f_top or 24000.0) / 1e3)
    ends = [run.time_at(run.samples.size) for run in runs] + list(risk["t"][-1:])
    ax.set_xlim(min([0.0] + [run.start_s for run in runs]), max(ends + [1e-3]))
    ax.set(ylabel="frequency [kHz]")
    fig.suptitle(title)
    if prediction.mode_names:
        ax.legend(fontsize=7, loc="upper right")
    if image is not None:
        unit = "dB re (20 uPa)^2/Hz" if pa_per_full_scale else "dB re (20 uPa)^2/Hz at 1 Pa/FS"
        fig.colorbar(image, ax=[ax, flags], label=unit, shrink=0.8)
    _shade_applications(ax, applications, label=len(applications) <= _MAX_LABELS)
    if risk["t"].size:
        flags.step(risk["t"], 1.0 + 0.8 * (risk["squeal"] > 0.5), where="post", color="tab:blue",
                   label="predicted squeal")
    flags.step(frames.centre_s, 0.8 * frames.squeal, where="mid", color="tab:red",
               label="measured squeal (>= threshold)")
    flags.set_yticks([0.4, 1.4], ["measured", "predicted"])
    flags.set(xlabel="time [s]")
    _shade_applications(flags, applications, label=False)
    flags.legend(fontsize=7, loc="upper right", ncol=2)
    return plots.save_figure(fig, path)


def plot_band_agreement(occurrence, path, title="Squeal occurrence by 1/3-octave band"):
    """Grouped bars: measured and predicted occurrence per band [% of all applications].

    Parameters
    ----------
    occurrence : dict
        ``occurrence_percent`` of :func:`brake_squeal.agreement.scorecard`.
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    plt = plots.plt
    keys = [str(int(b[3])) for b in BANDS]
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(9.0, 4.0))
    top = 0.0
    for side, dx, colour in (("measured", -0.2, "tab:red"), ("predicted", 0.2, "tab:blue")):
        pct = [occurrence["by_band"][side].get(k) or 0.0 for k in keys]
        total = occurrence[side]
        ax.bar(x + dx, pct, width=0.4, color=colour,
               label=f"{side} ({0.0 if total is None else total:.1f} % of all applications)")
        top = max(top, *pct)
    ax.set_xticks(x, [f"{int(k) / 1e3:g}" for k in keys])
    ax.set(xlabel="1/3-octave band, nominal centre [kHz]",
           ylabel="applications squealing in the band [% of all]", title=title)
    ax.set_ylim(0.0, max(5.0, 1.15 * top))
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return plots.save_figure(fig, path)


def plot_section_confusion(by_section, path, title="Agreement by section"):
    """Stacked horizontal bars: each section's hits, misses, false alarms and silent applications.

    Parameters
    ----------
    by_section : sequence of dict
        ``section``, the four outcome counts and ``agreement_percent``.
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(8.5, 1.2 + 0.4 * max(1, len(by_section))))
    y = np.arange(len(by_section))
    left = np.zeros(len(by_section))
    for o in OUTCOMES:
        n = np.array([s[o] for s in by_section], dtype=float)
        ax.barh(y, n, left=left, color=OUTCOME_COLOURS[o], height=0.7, label=o.replace("_", " "))
        left += n
    for yi, s, end in zip(y, by_section, left):
        pct = s["agreement_percent"]
        ax.text(end + 0.1, yi, "-" if pct is None else f"{pct:.0f} % agree", va="center", fontsize=7)
    ax.set_yticks(y, [s["section"] for s in by_section], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0.0, 1.2 * max(1.0, float(left.max()) if left.size else 1.0))
    ax.set(xlabel="applications", title=title)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.grid(axis="x", alpha=0.3)
    return plots.save_figure(fig, path)


def plot_level_vs_frequency(applications, threshold_dba, band_hz, path,
                            title="Measured level against frequency"):
    """Scatter of each application's peak level over its frequency, coloured by outcome, with
    the squeal threshold and band.

    Parameters
    ----------
    applications : sequence of dict
        ``measured_level_dba``, ``measured_freq_hz``, ``outcome``.
    threshold_dba : float
    band_hz : tuple of float
    path : str or Path
    title : str

    Returns
    -------
    Path
    """
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(8.0, 4.6))
    for o in OUTCOMES:
        sel = [a for a in applications if a["outcome"] == o and a["measured_level_dba"] is not None
               and a["measured_freq_hz"] is not None and np.isfinite(a["measured_level_dba"])]
        if sel:
            ax.scatter([a["measured_freq_hz"] / 1e3 for a in sel], [a["measured_level_dba"] for a in sel],
                       color=OUTCOME_COLOURS[o], s=22, label=f"{o.replace('_', ' ')} ({len(sel)})")
    ax.axhline(threshold_dba, color="k", lw=1.0, ls="--", label=f"threshold {threshold_dba:g} dB(A)")
    ax.axvspan(band_hz[0] / 1e3, band_hz[1] / 1e3, color="tab:red", alpha=0.05, lw=0,
               label=f"squeal band {band_hz[0] / 1e3:g}-{band_hz[1] / 1e3:g} kHz")
    ax.set_xscale("log")
    ax.minorticks_off()
    ax.set_xticks(_FREQ_TICKS_KHZ, [f"{f:g}" for f in _FREQ_TICKS_KHZ])
    ax.set(xlabel="frequency of the loudest frame [kHz]", ylabel="peak level [dB(A)]", title=title)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    return plots.save_figure(fig, path)


def write_plots(out_dir, analysis):
    """The four figures of a measured analysis.

    Parameters
    ----------
    out_dir : str or Path
    analysis : object
        ``result`` (the ``--json`` object), ``track`` (``runs``), ``frames``,
        ``prediction`` and ``config`` (``threshold_dba``, ``band_hz``) (a
        :class:`~brake_squeal.bag.measured.MeasuredAnalysis`).

    Returns
    -------
    list of Path
        In the order of :data:`FILES`.
    """
    out = Path(out_dir)
    res = analysis.result
    threshold_dba, band_hz = analysis.config.threshold_dba, analysis.config.band_hz
    return [plot_spectrogram(analysis.track.runs, res["mic_pa_per_full_scale"], analysis.prediction,
                             analysis.frames, res["applications"], out / FILES[0]),
            plot_band_agreement(res["occurrence_percent"], out / FILES[1]),
            plot_section_confusion(res["by_section"], out / FILES[2]),
            plot_level_vs_frequency(res["applications"], threshold_dba, band_hz, out / FILES[3])]

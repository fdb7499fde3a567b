"""Where the model agrees with the rig: predicted squeal scored against measured squeal.

Owns: the outcome of one brake application (:func:`outcome`: ``hit``, ``miss``,
``false_alarm``, ``silent``), the confusion counter (:class:`Confusion`) and the
agreement percentage, the matching of a measured frequency to a mode of the bank
(:func:`match_mode`), the frequency error of a prediction
(:func:`frequency_error_pct`, :func:`error_stats`), occurrence overall and by
1/3-octave band (:func:`occurrence_percent`) and the scorecard of a list of
applications (:func:`scorecard`). The one place that scores predicted against
measured: ``analyze --measured`` and the node's live diagnostics both use it.
May import: the core (``noise_report``: the 1/3-octave bands), numpy, the standard
library; no ROS, no MCAP, no subpackage.

The rules:

* **outcome** of an application from (predicted squeal, measured squeal): both
  ``hit``; measured only ``miss``; predicted only ``false_alarm``; neither
  ``silent``.
* **agreement** = (hit + silent) / n * 100 [%] (None for n = 0).
* **mode matching**: a measured frequency matches the mode whose predicted
  frequency is closest to it relative to that frequency, if within
  ``tolerance_pct`` (default 3 %) of it; else no mode (``""``).
* **frequency error** of a hit whose measured frequency matched a mode:
  ``100 (f_measured - f_mode) / f_mode`` [%]; its statistics are the median and
  the maximum of the absolute errors.
* **occurrence**: the percentage of all applications that squeal, measured and
  predicted; per 1/3-octave band (the bands of :data:`brake_squeal.noise_report.BANDS`,
  keyed by the nominal centre as a string, ``"1250"`` ... ``"16000"``) the
  percentage of all applications whose squeal frequency (measured, predicted)
  lies in the band; a squeal without a frequency, or outside 1.25-16 kHz, counts
  in the overall occurrence only.
"""

import math

import numpy as np

from brake_squeal.noise_report import BANDS, band_index

__all__ = ["OUTCOMES", "DEFAULT_TOLERANCE_PCT", "outcome", "Confusion", "agreement_percent",
           "match_mode", "frequency_error_pct", "error_stats", "occurrence_percent", "scorecard"]

#: The outcomes of an application, in the order of the confusion counter.
OUTCOMES = ("hit", "miss", "false_alarm", "silent")
#: A measured frequency matches a mode within this much of the mode's frequency [%].
DEFAULT_TOLERANCE_PCT = 3.0


def outcome(predicted_squeal, measured_squeal):
    """The outcome of one application.

    Parameters
    ----------
    predicted_squeal, measured_squeal : bool

    Returns
    -------
    str
        ``hit`` (both), ``miss`` (measured, not predicted), ``false_alarm``
        (predicted, not measured) or ``silent`` (neither).
    """
    if measured_squeal:
        return "hit" if predicted_squeal else "miss"
    return "false_alarm" if predicted_squeal else "silent"


def agreement_percent(counts):
    """(hit + silent) / n * 100 of a confusion mapping [%], None when it counts nothing.

    Parameters
    ----------
    counts : mapping of str to int
        ``hit``, ``miss``, ``false_alarm``, ``silent`` (missing keys count 0).

    Returns
    -------
    float or None
    """
    n = sum(int(counts.get(k, 0)) for k in OUTCOMES)
    return None if n == 0 else 100.0 * (int(counts.get("hit", 0)) + int(counts.get("silent", 0))) / n


class Confusion:
    """A confusion counter of outcomes: ``hit``, ``miss``, ``false_alarm``, ``silent``.

    Parameters
    ----------
    outcomes : iterable of str, optional
        Outcomes counted from the start.

    Raises
    ------
    ValueError
        An outcome that is none of :data:`OUTCOMES`.
    """

    def __init__(self, outcomes=()):
        self.counts = dict.fromkeys(OUTCOMES, 0)
        for o in outcomes:
            self.count(o)

    def count(self, name):
        """Count one outcome ``name``."""
        if name not in self.counts:
            raise ValueError(f"outcome must be one of {', '.join(OUTCOMES)}, got {name!r}")
        self.counts[name] += 1

    def add(self, predicted_squeal, measured_squeal):
        """Count the outcome of one application and return it (see :func:`outcome`)."""
        o = outcome(predicted_squeal, measured_squeal)
        self.counts[o] += 1
        return o

    @property
    def n(self):
        """int: applications counted."""
        return sum(self.counts.values())

    @property
    def agreement_percent(self):
        """float or None: (hit + silent) / n * 100 [%]."""
        return agreement_percent(self.counts)

    def as_dict(self):
        """dict: ``{hit, miss, false_alarm, silent}`` (a copy)."""
        return dict(self.counts)


def _finite(x):
    return x is not None and math.isfinite(float(x))


def match_mode(freq_hz, mode_names, mode_freqs_hz, tolerance_pct=DEFAULT_TOLERANCE_PCT):
    """The mode whose predicted frequency matches a measured one.

    Parameters
    ----------
    freq_hz : float or None
        Measured frequency [Hz].
    mode_names : sequence of str
        The bank's modes.
    mode_freqs_hz : sequence of float or None
        Their predicted frequencies [Hz], one per name (None / NaN / <= 0: no
        prediction, never matched).
    tolerance_pct : float
        Largest relative difference that matches [% of the mode's frequency].

    Returns
    -------
    str
        The closest mode (relative to its frequency) within the tolerance, ``""``
        if none is (or ``freq_hz`` is None / NaN).
    """
    if not _finite(freq_hz):
        return ""
    best, best_err = "", math.inf
    for name, f in zip(mode_names, mode_freqs_hz):
        if not _finite(f) or f <= 0:
            continue
        err = abs(frequency_error_pct(freq_hz, f))
        if err <= tolerance_pct and err < best_err:
            best, best_err = str(name), err
    return best


def frequency_error_pct(measured_hz, predicted_hz):
    """Relative error of a predicted frequency: ``100 (measured - predicted) / predicted`` [%].

    Parameters
    ----------
    measured_hz, predicted_hz : float
        [Hz]; ``predicted_hz`` > 0.

    Returns
    -------
    float
    """
    return 100.0 * (float(measured_hz) - float(predicted_hz)) / float(predicted_hz)


def error_stats(errors_pct):
    """Median and maximum of the absolute errors [%].

    Parameters
    ----------
    errors_pct : iterable of float
        Signed errors (non-finite ones are left out).

    Returns
    -------
    dict
        ``{"median", "max"}``, each None without any error.
    """
    e = np.abs(np.array([x for x in errors_pct if _finite(x)], dtype=float))
    if not e.size:
        return {"median": None, "max": None}
    return {"median": float(np.median(e)), "max": float(e.max())}


def _pct(k, n):
    return None if n == 0 else 100.0 * k / n


def _band_percent(freqs, n):
    """Per band (nominal centre as a string) the percent of ``n`` applications of ``freqs``."""
    counts = [0] * len(BANDS)
    for f in freqs:
        k = band_index(f)
        if k is not None:
            counts[k] += 1
    return {str(int(nom)): _pct(c, n) for c, (_lo, _hi, _exact, nom) in zip(counts, BANDS)}


def occurrence_percent(applications):
    """Occurrence of squeal, measured and predicted, overall and by 1/3-octave band.

    Parameters
    ----------
    applications : sequence of mapping
        Each with ``predicted_squeal``, ``measured_squeal`` (bool),
        ``predicted_freq_hz`` and ``measured_freq_hz`` (float or None).

    Returns
    -------
    dict
        ``{"measured", "predicted", "by_band": {"measured": {...}, "predicted":
        {...}}}``: percent of all applications (None without applications); a
        band mapping is keyed by the nominal centre (``"1250"`` ... ``"16000"``).
    """
    n = len(applications)
    out = {}
    for side in ("measured", "predicted"):
        squeal = [a for a in applications if a[f"{side}_squeal"]]
        out[side] = _pct(len(squeal), n)
        out.setdefault("by_band", {})[side] = _band_percent(
            [a.get(f"{side}_freq_hz") for a in squeal], n)
    return {"measured": out["measured"], "predicted": out["predicted"], "by_band": out["by_band"]}


def scorecard(applications, mode_errors_pct=()):
    """The scorecard of scored applications.

    Parameters
    ----------
    applications : sequence of mapping
        As :func:`occurrence_percent` takes them, each also with its ``outcome``.
    mode_errors_pct : iterable of float
        The frequency errors (:func:`frequency_error_pct`) of the hits whose
        measured frequency matched a mode, against that mode's frequency.

    Returns
    -------
    dict
        ``confusion`` ({hit, miss, false_alarm, silent}), ``agreement_percent``,
        ``frequency_error_pct`` ({median, max}), ``occurrence_percent``.
    """
    c = Confusion(a["outcome"] for a in applications)
    return {"confusion": c.as_dict(), "agreement_percent": c.agreement_percent,
            "frequency_error_pct": error_stats(mode_errors_pct),
            "occurrence_percent": occurrence_percent(applications)}

"""Signal summaries of simulated vibration: peak, RMS, dominant frequency, envelope growth.

May import: ``model``, ``errors``, numpy; no ROS, no MCAP.
"""

import math

import numpy as np

from brake_squeal.errors import ParameterError

__all__ = ["dominant_frequency_hz", "window_summary", "energy", "envelope_growth_rate"]


def dominant_frequency_hz(x, sample_rate_hz, hann=None):
    """Frequency of the largest spectral peak (Hann window, parabolic interpolation).

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit).
    sample_rate_hz : float
        Sampling rate [Hz].
    hann : ndarray, shape (n,), optional
        Precomputed ``numpy.hanning(n)`` (saves its cost in loops).

    Returns
    -------
    float
        [Hz]; 0.0 for fewer than 4 samples or a constant signal.
    """
    x = np.asarray(x, dtype=float)
    if x.size < 4:
        return 0.0
    x = x - x.mean()
    if not np.any(x):
        return 0.0
    window = hann if hann is not None and hann.size == x.size else np.hanning(x.size)
    spec = np.abs(np.fft.rfft(x * window))
    k = int(np.argmax(spec[1:])) + 1
    delta = 0.0
    if 1 <= k < spec.size - 1:
        a, b, c = np.log(spec[k - 1] + 1e-300), np.log(spec[k] + 1e-300), np.log(spec[k + 1] + 1e-300)
        den = a - 2 * b + c
        delta = 0.5 * (a - c) / den if den != 0 else 0.0
    return float((k + delta) * sample_rate_hz / x.size)


def window_summary(y_dot, sample_rate_hz, hann=None):
    """Peak, RMS and dominant frequency of a window of Y' samples.

    Parameters
    ----------
    y_dot : array_like, shape (n,)
        Pad velocity samples [m/s].
    sample_rate_hz : float
        Sampling rate [Hz].
    hann : ndarray, shape (n,), optional
        Precomputed Hann window (see :func:`dominant_frequency_hz`).

    Returns
    -------
    (float, float, float)
        Peak |Y'| [m/s], RMS of Y' [m/s], dominant frequency [Hz].
    """
    y = np.asarray(y_dot, dtype=float)
    if y.size == 0:
        return 0.0, 0.0, 0.0
    return (float(np.max(np.abs(y))), float(np.sqrt(np.dot(y, y) / y.size)),
            dominant_frequency_hz(y, sample_rate_hz, hann))


def energy(p, states, x_ref=None):
    """Mechanical energy of the vibration about ``x_ref`` with the frictionless K(0).

    ``E = 1/2 x'^T M x' + 1/2 (x - x_ref)^T K(0) (x - x_ref)``: a beat-free
    amplitude measure for two close modes.

    Parameters
    ----------
    p : ModelParams
    states : ndarray, shape (n, 4)
        (X, Y, X', Y') [m, m, m/s, m/s].
    x_ref : array_like, shape (2,), optional
        Reference displacement [m] (default: the last-sample mean, i.e. zero offset).

    Returns
    -------
    ndarray, shape (n,)
        [J].
    """
    from brake_squeal import model
    s = np.asarray(states, dtype=float)
    m = model.mass_matrix(p)
    k = model.stiffness_matrix(p, 0.0)
    d = s[:, :2] - (np.zeros(2) if x_ref is None else np.asarray(x_ref))
    v = s[:, 2:]
    return 0.5 * np.einsum("ni,ij,nj->n", v, m, v) + 0.5 * np.einsum("ni,ij,nj->n", d, k, d)


def envelope_growth_rate(t, e, window_s=2e-3, skip_s=5e-3, saturation_ratio=0.1, min_windows=10):
    """Exponential growth rate of an amplitude from its energy ``e`` [1/s].

    The energy is reduced to its maximum per ``window_s``; ``ln`` of that is
    fitted by least squares over the growth phase: from ``skip_s`` to where
    the energy first reaches ``saturation_ratio`` of its overall maximum (a
    saturating limit cycle), at least ``min_windows`` windows, or to the end
    when it keeps growing or decays. Amplitude growth = half the energy growth.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], uniform.
    e : array_like, shape (n,)
        Energy samples [J].
    window_s, skip_s : float
        Envelope window and initial transient to skip [s]. Two close modes beat
        at their frequency difference: use a window of at least one beat period
        (see :func:`brake_squeal.stability.beat_period_s`).
    saturation_ratio : float
        Energy ratio (to the maximum) that ends the growth phase.
    min_windows : int
        Shortest fit.

    Returns
    -------
    float
        Amplitude growth rate [1/s] (negative: decaying); NaN with < 3 windows.
    """
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if t.size < 2:
        raise ParameterError("need at least 2 samples for a growth rate")
    per = max(1, int(round(window_s / (t[1] - t[0]))))
    nw = t.size // per
    if nw < 3:
        return math.nan
    env = e[: nw * per].reshape(nw, per).max(axis=1)
    tw = t[: nw * per].reshape(nw, per).mean(axis=1)
    ok = (tw >= skip_s) & (env > 0)
    tw, env = tw[ok], env[ok]
    if tw.size < 3:
        return math.nan
    reached = np.flatnonzero(env >= saturation_ratio * env.max())
    end = int(reached[0]) + 1 if reached.size else tw.size
    end = min(tw.size, max(end, min_windows))
    if end < 3:
        return math.nan
    slope = np.polyfit(tw[:end], np.log(env[:end]), 1)[0]
    return float(0.5 * slope)

"""Compiled window summaries (numba): :func:`window_summary` of :mod:`brake_squeal.signals`
in two compiled passes around numpy's FFT, for the engine's one window per summary.

Owns: :func:`window_summary` (peak, RMS and dominant frequency of one window of Y' samples,
the definitions of :func:`brake_squeal.signals.window_summary`: Hann window, parabolic
interpolation of the log-magnitude peak), :func:`warm_up`.

May import: numba, numpy; no ROS, no MCAP.

:func:`brake_squeal.signals.window_summary` makes about fifteen numpy calls per window (the
mean, the reductions, the window, the magnitude, the peak and its neighbours); the engine
summarises a window every ``summary_window`` (10 ms) right after a wake-up, when each of
those calls runs from cold caches (measured in the node: 330 us per summary against 68 us
hot). Here one compiled pass gives the peak, the RMS and the mean-free windowed samples,
numpy's ``rfft`` transforms them, and a second compiled pass finds the peak bin and
interpolates it: three calls. The results equal the numpy reference's to rounding (the
sums run in another order: ``tests/test_signals.py`` bounds the difference); the node and
``resimulate`` both summarise through this function, so their outputs stay identical.
"""

import math

import numba
import numpy as np

__all__ = ["window_summary", "window_summaries", "warm_up"]


@numba.njit(cache=True)
def _prepare(y, hann, x):
    """Peak |y|, RMS of y, and ``x = (y - mean(y)) * hann`` written in place; whether the
    samples vary (a constant window has no dominant frequency: tested on the samples, not on
    ``y - mean(y)``, whose rounding is not zero for every constant)."""
    n = y.shape[0]
    peak, ss, s = 0.0, 0.0, 0.0
    for i in range(n):
        a = y[i]
        b = abs(a)
        if b > peak:
            peak = b
        ss += a * a
        s += a
    mean = s / n
    varies = False
    first = y[0]
    for i in range(n):
        a = y[i]
        if a != first:
            varies = True
        x[i] = (a - mean) * hann[i]
    return peak, math.sqrt(ss / n), varies


@numba.njit(cache=True)
def _peak_hz(spec, n, sample_rate_hz):
    """The dominant frequency [Hz] of the rfft ``spec`` of ``n`` samples: the largest
    magnitude above DC (found on the squared magnitudes: a product and a sum per bin, where
    the magnitude is a libm hypot, 15x the time; the bin is the same but where two bins'
    magnitudes tie to an ulp), parabolically interpolated in log magnitude."""
    nb = spec.shape[0]
    k, best = 1, -1.0
    for i in range(1, nb):
        z = spec[i]
        m = z.real * z.real + z.imag * z.imag
        if m > best:
            best, k = m, i
    delta = 0.0
    if k < nb - 1:
        a = math.log(abs(spec[k - 1]) + 1e-300)
        b = math.log(abs(spec[k]) + 1e-300)
        c = math.log(abs(spec[k + 1]) + 1e-300)
        den = a - 2.0 * b + c
        if den != 0.0:
            delta = 0.5 * (a - c) / den
    return (k + delta) * sample_rate_hz / n


def window_summary(y_dot, sample_rate_hz, hann, work):
    """Peak, RMS and dominant frequency of one window of Y' samples.

    Parameters
    ----------
    y_dot : ndarray of float64, shape (n,)
        Pad velocity samples [m/s], contiguous.
    sample_rate_hz : float
        Sampling rate [Hz].
    hann : ndarray, shape (n,)
        ``numpy.hanning(n)``.
    work : ndarray of float64, shape (n,)
        Scratch (overwritten).

    Returns
    -------
    (float, float, float)
        Peak |Y'| [m/s], RMS of Y' [m/s], dominant frequency [Hz] (0 for a constant window
        or fewer than 4 samples): :func:`brake_squeal.signals.window_summary` (which calls a
        constant window constant when its mean removes it exactly).
    """
    n = y_dot.shape[0]
    if n == 0:
        return 0.0, 0.0, 0.0
    peak, rms, varies = _prepare(y_dot, hann, work)
    if n < 4 or not varies:
        return peak, rms, 0.0
    return peak, rms, _peak_hz(np.fft.rfft(work), n, float(sample_rate_hz))


@numba.njit(cache=True)
def _prepare_rows(y, hann, x, out, varies):
    """:func:`_prepare` of each row of ``y`` (m, n) into ``x`` (m, n), the peak and RMS into
    ``out[:, 0:2]`` and whether the row varies into ``varies`` (m,)."""
    for r in range(y.shape[0]):
        out[r, 0], out[r, 1], varies[r] = _prepare(y[r], hann, x[r])


@numba.njit(cache=True)
def _peaks_hz(spec, n, sample_rate_hz, varies, out):
    """:func:`_peak_hz` of each row of ``spec`` (m, n // 2 + 1) that varies into ``out[:, 2]``
    (0 for the others)."""
    for r in range(spec.shape[0]):
        out[r, 2] = _peak_hz(spec[r], n, sample_rate_hz) if varies[r] else 0.0


def window_summaries(windows, sample_rate_hz, hann):
    """:func:`window_summary` of each row of ``windows``, value for value, in three calls for
    all of them (``resimulate``'s batches; numpy's rfft of the rows in one call is the rfft of
    each row, bit for bit).

    Parameters
    ----------
    windows : ndarray of float64, shape (m, n)
        Y' samples [m/s], C-contiguous rows.
    sample_rate_hz : float
    hann : ndarray, shape (n,)
        ``numpy.hanning(n)``.

    Returns
    -------
    ndarray, shape (m, 3)
        Peak |Y'| [m/s], RMS [m/s], dominant frequency [Hz] of each row.
    """
    m, n = windows.shape
    out = np.zeros((m, 3))
    if m == 0 or n == 0:
        return out
    x, varies = np.empty((m, n)), np.empty(m, dtype=np.bool_)
    _prepare_rows(windows, hann, x, out, varies)
    if n >= 4 and varies.any():
        _peaks_hz(np.fft.rfft(x, axis=1), n, float(sample_rate_hz), varies, out)
    return out


def warm_up():
    """Compile (or load) the kernels before a real-time loop's first summary."""
    y = np.sin(np.arange(8.0))
    window_summary(y, 8.0, np.hanning(8), np.empty(8))
    window_summaries(y[None], 8.0, np.hanning(8))

"""The Ydot window of the engine: a ring of the latest decimated samples and its summary.

Owns: :class:`YdotWindow` (ring buffer of pad normal velocity samples [m/s] at the
engine's output sample rate, the peak / RMS / dominant frequency summary over it,
with the Hann window cached) and :class:`BankWindow` (the same for the modes of a
bank and their sum, summarised in one FFT call).

May import: the core (:mod:`brake_squeal.signals`), numpy.
"""

import numpy as np

from brake_squeal import signals

__all__ = ["YdotWindow", "BankWindow"]


class YdotWindow:
    """Ring buffer of the last ``size`` Ydot samples [m/s].

    Parameters
    ----------
    size : int
        Samples kept (>= 1).
    """

    def __init__(self, size):
        self._ring = np.zeros(int(size))
        self._i = 0
        self.count = 0
        self._hann = None

    @property
    def size(self):
        """int: capacity [samples]."""
        return self._ring.size

    def push(self, y):
        """Append the samples ``y`` (k,) [m/s], dropping the oldest."""
        ring, w = self._ring, self._ring.size
        k = y.size
        if k >= w:
            ring[:] = y[-w:]
            self._i, self.count = 0, w
            return
        i = self._i
        first = min(k, w - i)
        ring[i:i + first] = y[:first]
        if k > first:
            ring[:k - first] = y[first:]
        self._i = (i + k) % w
        self.count = min(w, self.count + k)

    def samples(self):
        """ndarray (count,): the window, oldest first [m/s]."""
        if self.count < self._ring.size:
            return self._ring[:self.count]
        i = self._i
        return np.concatenate((self._ring[i:], self._ring[:i]))

    def summary(self, sample_rate_hz):
        """(peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz]) of the window."""
        y = self.samples()
        if self._hann is None or self._hann.size != y.size:
            self._hann = np.hanning(y.size) if y.size >= 4 else None
        return signals.window_summary(y, sample_rate_hz, hann=self._hann)


class BankWindow:
    """Ring buffers of the last ``size`` samples of several signals at once [m/s].

    Row 0 is the modes' sum (the pad's velocity), rows 1..n the modes.

    Parameters
    ----------
    size : int
        Samples kept per row (>= 1).
    rows : int
        Signals (n_modes + 1).
    """

    def __init__(self, size, rows):
        self._ring = np.zeros((int(rows), int(size)))
        self._i = 0
        self.count = 0
        self._hann = None

    @property
    def size(self):
        """int: capacity [samples]."""
        return self._ring.shape[1]

    def push(self, y):
        """Append the samples ``y`` (rows, k) [m/s], dropping the oldest."""
        ring, w = self._ring, self._ring.shape[1]
        k = y.shape[1]
        if k >= w:
            ring[:] = y[:, -w:]
            self._i, self.count = 0, w
            return
        i = self._i
        first = min(k, w - i)
        ring[:, i:i + first] = y[:, :first]
        if k > first:
            ring[:, :k - first] = y[:, first:]
        self._i = (i + k) % w
        self.count = min(w, self.count + k)

    def samples(self):
        """ndarray (rows, count): the windows, oldest first [m/s]."""
        if self.count < self._ring.shape[1]:
            return self._ring[:, :self.count]
        i = self._i
        return np.concatenate((self._ring[:, i:], self._ring[:, :i]), axis=1)

    def summaries(self, sample_rate_hz):
        """tuple of (peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz]), one per row."""
        y = self.samples()
        if self._hann is None or self._hann.size != y.shape[1]:
            self._hann = np.hanning(y.shape[1]) if y.shape[1] >= 4 else None
        peak, rms, freq = signals.window_summaries(y, sample_rate_hz, hann=self._hann)
        return tuple(zip(peak.tolist(), rms.tolist(), freq.tolist()))

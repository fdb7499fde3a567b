"""The Ydot window of the engine: a ring of the latest decimated samples and its summary.

Owns: :class:`YdotWindow` (ring buffer of pad normal velocity samples [m/s] at the
engine's output sample rate, for one mode or for every mode of a bank and their
sum, and the peak / RMS / dominant frequency summaries over it, with the Hann
window cached; a bank's rows are summarised in one FFT call).

May import: the core (:mod:`brake_squeal.signals`), numpy.
"""

import numpy as np

from brake_squeal import signals

__all__ = ["YdotWindow"]


class YdotWindow:
    """Ring buffer of the last ``size`` Ydot samples [m/s] of one mode or a bank.

    One mode: one row, the mode's Ydot (which is the sum). A bank of ``n_modes``
    modes: row 0 is the modes' sum (the pad's velocity), rows 1..n the modes.

    Parameters
    ----------
    size : int
        Samples kept per row (>= 1).
    n_modes : int
        Modes pushed per sample.
    """

    def __init__(self, size, n_modes=1):
        self.n_modes = int(n_modes)
        self._ring = np.zeros((1 if self.n_modes == 1 else self.n_modes + 1, int(size)))
        self._rows = np.empty((self._ring.shape[0], 0))     # push buffer (the sum and the modes)
        self._i = 0
        self.count = 0
        self._hann = None

    @property
    def size(self):
        """int: capacity [samples]."""
        return self._ring.shape[1]

    def push(self, y):
        """Append the samples ``y`` (rows, k) [m/s] (one mode: also (k,)), dropping the oldest."""
        y = y.reshape(self._ring.shape[0], -1) if y.ndim == 1 else y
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

    def push_modes(self, y_dot):
        """Append each mode's samples ``y_dot`` (k, n_modes) [m/s] (and, for a bank, their sum)."""
        if self.n_modes == 1:
            self.push(y_dot[:, 0])
            return
        k = y_dot.shape[0]
        if self._rows.shape[1] < k:
            self._rows = np.empty((self._ring.shape[0], k))
        rows = self._rows[:, :k]
        rows[1:] = y_dot.T
        np.sum(rows[1:], axis=0, out=rows[0])
        self.push(rows)

    def samples(self):
        """ndarray (rows, count): the window, oldest first [m/s]."""
        if self.count < self._ring.shape[1]:
            return self._ring[:, :self.count]
        i = self._i
        return np.concatenate((self._ring[:, i:], self._ring[:, :i]), axis=1)

    def summaries(self, sample_rate_hz):
        """The summaries of the sum and of each mode.

        Returns
        -------
        ((float, float, float), tuple of (float, float, float))
            (peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz]) of the sum,
            and of each mode in bank order (one mode: the same as the sum's).
        """
        y = self.samples()
        n = y.shape[1]
        if self._hann is None or self._hann.size != n:
            self._hann = np.hanning(n) if n >= 4 else None
        if self.n_modes == 1:
            total = signals.window_summary(y[0], sample_rate_hz, hann=self._hann)
            return total, (total,)
        peak, rms, freq = signals.window_summaries(y, sample_rate_hz, hann=self._hann)
        rows = tuple(zip(peak.tolist(), rms.tolist(), freq.tolist()))
        return rows[0], rows[1:]

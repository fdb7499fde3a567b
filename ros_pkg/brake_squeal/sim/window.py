"""The Ydot window of the engine: a ring of the latest decimated samples and its summary.

Owns: :class:`YdotWindow` (ring buffer of pad normal velocity samples [m/s] at the
engine's output sample rate, for one mode or for every mode of a bank and their
sum, and the peak / RMS / dominant frequency summaries over it, with the Hann
window cached; a bank's rows, and the windows of many ticks (:meth:`YdotWindow.summaries_at`),
are summarised in one FFT call; the kernel's samples are pushed in one compiled pass,
:meth:`YdotWindow.push_states`).

May import: the core (:mod:`brake_squeal.signal_kernels`), numba, numpy.
"""

import numba
import numpy as np

from brake_squeal import signal_kernels

__all__ = ["YdotWindow"]

#: ``keep`` of :func:`_push_states` that pushes every sample.
_EVERY = np.zeros(0, dtype=np.bool_)


@numba.njit(cache=True)
def _push_states(ring, i, count, states, keep):
    """Push Y' (column 3) of the kernel's samples ``states`` (K, n_modes, 4) whose ``keep``
    (K,) is True (every sample when ``keep`` is empty) into ``ring`` (rows, w) at index ``i``:
    one mode, its Y'; a bank, the modes' sum (added mode after mode, as numpy's sum over the
    modes' rows) and then each mode. Only the last ``w`` kept samples are written. Returns
    the new ``(i, count)``."""
    w, n_modes = ring.shape[1], states.shape[1]
    every = keep.shape[0] == 0
    kept = states.shape[0]
    if not every:
        kept = 0
        for k in range(states.shape[0]):
            kept += keep[k]
    skip = kept - w if kept > w else 0
    for k in range(states.shape[0]):
        if not (every or keep[k]):
            continue
        if skip:
            skip -= 1
            continue
        if n_modes == 1:
            ring[0, i] = states[k, 0, 3]
        else:
            acc = states[k, 0, 3]
            ring[1, i] = acc
            for q in range(1, n_modes):
                yd = states[k, q, 3]
                ring[1 + q, i] = yd
                acc += yd
            ring[0, i] = acc
        i += 1
        if i == w:
            i = 0
    return i, min(w, count + kept)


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
        self._i = 0
        self.count = 0
        self._hann = None
        self._work = None
        self._win = np.empty((self._ring.shape[0], 0))   # the one window of summaries_at

    @staticmethod
    def warm_up():
        """Compile (or load) the summary and push kernels before a real-time loop's first
        step."""
        signal_kernels.warm_up()
        _push_states(np.zeros((1, 4)), 0, 0, np.zeros((2, 1, 4)), _EVERY)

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

    def push_states(self, states, keep=None):
        """Append the Y' of the kernel's samples (one compiled pass, the node's per-step push).

        Parameters
        ----------
        states : ndarray, shape (K, n_modes, 4)
            (X, Y, X', Y') [m, m, m/s, m/s] of each sample and mode.
        keep : ndarray of bool, shape (K,), optional
            Which samples to push (default: all).

        The ring then holds what ``push(rows(states, keep))`` (:meth:`rows`) holds, value for
        value.
        """
        self._i, self.count = _push_states(self._ring, self._i, self.count, states,
                                           _EVERY if keep is None else keep)

    def rows(self, states, keep=None):
        """The Y' of the kernel's samples as :meth:`push` and :meth:`summaries_at` take them.

        Parameters
        ----------
        states : ndarray, shape (K, n_modes, 4)
            (X, Y, X', Y') [m, m, m/s, m/s] of each sample and mode.
        keep : ndarray of bool, shape (K,), optional
            Which samples (default: all).

        Returns
        -------
        ndarray, shape (rows, k)
            One mode: its Y' [m/s] (a view); a bank: the modes' sum (numpy's sum over the
            modes), then each mode.
        """
        ydot = (states if keep is None else states[keep])[:, :, 3]
        if self.n_modes == 1:
            return ydot.T
        y = np.empty((self.n_modes + 1, ydot.shape[0]))
        y[1:] = ydot.T
        np.sum(y[1:], axis=0, out=y[0])
        return y

    def samples(self):
        """ndarray (rows, count): the window, oldest first [m/s]."""
        if self.count < self._ring.shape[1]:
            return self._ring[:, :self.count]
        i = self._i
        return np.concatenate((self._ring[:, i:], self._ring[:, :i]), axis=1)

    def summaries(self, sample_rate_hz):
        """The summaries of the sum and of each mode over the window as it is.

        Uses none of the window's scratch arrays: another thread may call it while the
        pushing thread summarises (the engine's stats; a read torn by a push is the caller's
        to retry).

        Returns
        -------
        ((float, float, float), tuple of (float, float, float))
            (peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz]) of the sum,
            and of each mode in bank order (one mode: the same as the sum's).
        """
        win = np.array(self.samples(), order="C")
        n = win.shape[1]
        summ = self._summarise(win, sample_rate_hz, np.hanning(n), np.empty(n))
        rows = tuple(tuple(r) for r in summ.tolist())
        return rows[0], (rows[1:] if self.n_modes > 1 else rows)

    def summaries_at(self, y, ends, sample_rate_hz):
        """The summaries of the windows the ring would hold after pushing the first ``ends[i]``
        samples of ``y``, for each ``i`` (nothing is pushed): one FFT call for all the
        windows of full length (:func:`brake_squeal.signal_kernels.window_summaries`).

        Parameters
        ----------
        y : ndarray, shape (rows, k)
            New samples, as :meth:`push` takes them (rows: the sum, then each mode of a bank).
        ends : sequence of int, length r
            Samples of ``y`` pushed before each summary, in ``[0, k]``.
        sample_rate_hz : float

        Returns
        -------
        ndarray, shape (r, rows, 3)
            Peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz] of each row of each window.
        """
        w, rows = self.size, self._ring.shape[0]
        if len(ends) == 1:                      # one window (a tick of the node)
            return self._summarise(self._window_at(y, int(ends[0])), sample_rate_hz)[None]
        stop = np.asarray(ends, dtype=np.int64)
        if stop.size == 0:
            return np.empty((0, rows, 3))
        if int(stop.min()) < w:                 # some window reaches into the ring
            hist = self.samples()
            full = np.concatenate((hist, y), axis=1) if hist.shape[1] else y
            stop = stop + hist.shape[1]
        else:
            full = y
        out = np.empty((stop.size, rows, 3))
        whole = stop >= w
        if whole.all():
            idx = np.arange(stop.size)
        else:
            idx = np.flatnonzero(whole)
            for i in np.flatnonzero(~whole):    # the first windows of a run: shorter
                out[i] = self._summarise(np.ascontiguousarray(full[:, :stop[i]]), sample_rate_hz)
        if idx.size == 1:                       # one window (a tick of the node): a slice
            i = int(stop[idx[0]])
            out[idx[0]] = self._summarise(np.ascontiguousarray(full[:, i - w:i]), sample_rate_hz)
        elif idx.size:
            # (r, rows, w): window i of every row, contiguous, so one FFT call takes them all
            win = full[:, (stop[idx] - w)[:, None] + np.arange(w)].transpose(1, 0, 2)
            out[idx] = self._summarise(np.ascontiguousarray(win).reshape(-1, w),
                                       sample_rate_hz).reshape(-1, rows, 3)
        return out

    def _window_at(self, y, end):
        """(rows, n) contiguous: the window the ring would hold after pushing the first
        ``end`` samples of ``y`` (n = min(size, count + end)), copied from the ring's newest
        samples and ``y`` (the values :meth:`summaries_at` cuts from the whole history)."""
        ring, i, w = self._ring, self._i, self._ring.shape[1]
        n = min(w, self.count + end)
        from_y = min(end, n)
        from_ring = n - from_y
        if self._win.shape[1] != n:
            self._win = np.empty((ring.shape[0], n))
        win = self._win
        if from_ring:                           # the ring's newest: indices i - from_ring .. i - 1
            if from_ring <= i:
                win[:, :from_ring] = ring[:, i - from_ring:i]
            else:
                head = from_ring - i
                win[:, :head] = ring[:, w - head:]
                win[:, head:from_ring] = ring[:, :i]
        if from_y:
            win[:, from_ring:] = y[:, end - from_y:end]
        return win

    def _summarise(self, windows, sample_rate_hz, hann=None, work=None):
        """(m, 3) summaries of ``windows`` (m, n) (the Hann window of n cached, or ``hann``
        and the scratch ``work`` of a caller that must not share them): the compiled
        :func:`brake_squeal.signal_kernels.window_summary` (three calls where
        :func:`~brake_squeal.signals.window_summary` makes fifteen) for one window (a node's
        tick, one mode), its row-wise form
        :func:`~brake_squeal.signal_kernels.window_summaries` (the same values, three calls
        for all the rows) for a bank's rows and a batch's windows."""
        if hann is None:
            n = windows.shape[1]
            if self._hann is None or self._hann.size != n:
                self._hann = np.hanning(n)
                self._work = np.empty(n)
            hann, work = self._hann, self._work
        if windows.shape[0] > 1:                # a bank's rows, a batch: three calls for all
            return signal_kernels.window_summaries(windows, sample_rate_hz, hann)
        return np.array([signal_kernels.window_summary(windows[0], sample_rate_hz, hann, work)])

"""Compiled assembly of the VibrationStates of a step (numba).

Owns: :func:`assemble` (the rows of :class:`~brake_squeal.sim.engine.StateBlock` from the
kernel's samples of the states that fall due: the :data:`~brake_squeal.sim.messages.VIBRATION_FIELDS`
and the per-mode fields, and which are finite), :func:`warm_up`.

May import: numba, numpy; no ROS, no MCAP.

One compiled pass in place of a dozen numpy calls (index, sum over the modes, gather,
stack): the node assembles the two states of each 2 ms step right after a wake-up, when
every numpy call runs from cold caches; ``resimulate`` assembles a batch's states through the
same function, so the two stay identical.
"""

import math

import numba
import numpy as np

__all__ = ["assemble", "warm_up", "DUE_COLUMNS"]

#: Columns of ``due`` in :func:`assemble`: the tick, the sample's row in ``states``, the stamp
#: [ns], the window's samples pushed up to the tick's end, the row of ``total``/``modes``.
DUE_COLUMNS = ("tick", "sample", "stamp_ns", "pushed", "summary_row")


@numba.njit(cache=True)
def assemble(states, mus, due, held, window_size, count0, sample_rate_hz, total, modes):
    """The VibrationState rows of the samples that fall due.

    Parameters
    ----------
    states : ndarray, shape (K, n_modes, 4)
        The kernel's samples (X, Y, X', Y') [m, m, m/s, m/s] of each mode.
    mus : ndarray, shape (K, n_modes)
        Friction coefficient of each sample and mode [-].
    due : ndarray of int64, shape (m, 5)
        One row per state, the :data:`DUE_COLUMNS`.
    held : ndarray, shape (T, 2)
        Speed [m/s] and force [N] held in each tick.
    window_size : int
        Capacity of the Y' window [samples].
    count0 : int
        Samples in the window before this block.
    sample_rate_hz : float
        Output sample rate [Hz].
    total : ndarray, shape (r, 3)
        Window summaries of the sum (peak [m/s], RMS [m/s], frequency [Hz]) in force.
    modes : ndarray, shape (r, n_modes, 3)
        The same of each mode.

    Returns
    -------
    values : ndarray, shape (m, 11)
        The VIBRATION_FIELDS (state summed over the modes, the first mode's mu).
    mode_values : ndarray, shape (m, 3, n_modes)
        Each mode's Y' [m/s], peak [m/s] and frequency [Hz].
    finite : ndarray of bool, shape (m,)
        Whether the row's values and mode Y' are all finite.
    n_finite : int
        How many are.
    """
    m, n_modes = due.shape[0], states.shape[1]
    values = np.empty((m, 11))
    mode_values = np.empty((m, 3, n_modes))
    finite = np.empty(m, dtype=np.bool_)
    n_finite = 0
    for r in range(m):
        t, k, lat = due[r, 0], due[r, 1], due[r, 4]
        ok = True
        for c in range(4):
            acc = states[k, 0, c]
            for q in range(1, n_modes):
                acc += states[k, q, c]
            values[r, c] = acc
        values[r, 4] = mus[k, 0]
        values[r, 5] = held[t, 0]
        values[r, 6] = held[t, 1]
        values[r, 7] = min(window_size, count0 + due[r, 3]) / sample_rate_hz
        for c in range(3):
            values[r, 8 + c] = total[lat, c]
        for c in range(11):
            if not math.isfinite(values[r, c]):
                ok = False
        for q in range(n_modes):
            yd = states[k, q, 3]
            if not math.isfinite(yd):
                ok = False
            mode_values[r, 0, q] = yd
            mode_values[r, 1, q] = modes[lat, q, 0]
            mode_values[r, 2, q] = modes[lat, q, 2]
        finite[r] = ok
        n_finite += ok
    return values, mode_values, finite, n_finite


def warm_up(n_modes=1):
    """Compile (or load) :func:`assemble` before a real-time loop's first step."""
    assemble(np.zeros((1, n_modes, 4)), np.zeros((1, n_modes)), np.zeros((1, 5), dtype=np.int64),
             np.zeros((1, 2)), 8, 0, 1.0, np.zeros((1, 3)), np.zeros((1, n_modes, 3)))

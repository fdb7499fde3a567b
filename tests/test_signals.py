"""Signal summaries against exact answers."""

import math

import numpy as np
import pytest

from brake_squeal import signals as G
from brake_squeal.errors import ParameterError


def test_dominant_frequency_of_a_sine():
    fs = 100_000.0
    t = np.arange(4000) / fs
    assert G.dominant_frequency_hz(np.sin(2 * np.pi * 7168.6 * t), fs) == pytest.approx(7168.6, abs=2.0)
    assert G.dominant_frequency_hz(np.ones(10), fs) == 0.0
    assert G.dominant_frequency_hz([1.0, 2.0], fs) == 0.0


def test_window_summary_of_a_sine():
    fs = 1e5
    t = np.arange(10000) / fs
    peak, rms, f = G.window_summary(0.3 * np.sin(2 * np.pi * 1000 * t), fs)
    assert peak == pytest.approx(0.3, rel=1e-3)
    assert rms == pytest.approx(0.3 / math.sqrt(2), rel=1e-3)
    assert f == pytest.approx(1000, abs=1)
    assert G.window_summary([], fs) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("rate", [-20.0, 3.0, 150.0])
def test_envelope_growth_rate_recovers_exponential(rate):
    t = np.arange(200_000) / 200_000.0 * 0.5
    amp = np.exp(rate * t)
    e = (amp * np.sin(2 * np.pi * 7000 * t)) ** 2 + (amp * np.cos(2 * np.pi * 7000 * t)) ** 2
    assert G.envelope_growth_rate(t, e) == pytest.approx(rate, rel=0.02)
    with pytest.raises(ParameterError, match="at least 2 samples"):
        G.envelope_growth_rate(t[:1], e[:1])


def test_energy_is_conserved_for_free_undamped_vibration(paper):
    from brake_squeal import transient as T
    x0 = T.initial_state(paper, "equilibrium", v=0.0)
    r = T.simulate(paper, 0.0, duration=0.01, initial=x0 + [0, 0, 0.01, 0.0])
    e = G.energy(paper, r.states, x0[:2])
    assert e.max() / e.min() == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("n", [1, 3, 4, 9, 573, 1024])
def test_compiled_window_summary_equals_the_numpy_reference(n):
    """The engine's compiled summary (brake_squeal.signal_kernels) against the numpy
    definition (signals.window_summary) on sines, noise, offsets, tiny and constant windows.
    Tolerance: the sums run in another order (sequential against numpy's pairwise and BLAS
    dot), a few ulps of the RMS (rel 1e-13); the peak is a max (exact); the frequency is the
    same bin of the same FFT, interpolated from logs that differ by those ulps (rel 1e-12)."""
    from brake_squeal import signal_kernels as K
    rng = np.random.default_rng(n)
    fs = 57_346.0
    t = np.arange(n) / fs
    cases = [0.3 * np.sin(2 * np.pi * 7168.0 * t), 0.01 * np.sin(2 * np.pi * 4050.0 * t + 1) + 1e-3,
             rng.normal(size=n), 1e-9 * rng.normal(size=n)]
    constants = [np.zeros(n), np.full(n, 2.0), np.full(n, 0.1)]
    hann = np.hanning(n)
    for y in cases + constants:
        ref = G.window_summary(y, fs, hann if n >= 4 else None)
        got = K.window_summary(np.ascontiguousarray(y), fs, hann, np.empty(n))
        assert got[0] == ref[0]
        assert got[1] == pytest.approx(ref[1], rel=1e-13, abs=0.0)
        if any(y is c for c in constants):
            # no frequency (the reference finds one in its mean's rounding for some n)
            assert got[2] == 0.0
        else:
            assert got[2] == pytest.approx(ref[2], rel=1e-12, abs=0.0)
    # the batch form: each row's summary, value for value (two paths in one run)
    rows = np.array(cases + constants)
    want = [K.window_summary(np.ascontiguousarray(y), fs, hann, np.empty(n)) for y in rows]
    assert K.window_summaries(rows, fs, hann).tolist() == [list(w) for w in want]
    assert K.window_summaries(rows[:0], fs, hann).shape == (0, 3)

"""Sound levels: the A-weighting, dB re 20 uPa and the per-frame spectral analysis.

Owns: the reference pressure (:data:`P_REF_PA`), the A-weighting of IEC 61672-1
(:func:`a_weighting_db`, the closed form of its Annex E, exact at any sample rate), the
sound pressure level of a mean square (:func:`spl_db`) and :class:`FrameAnalyser`: per
frame of samples, its one-sided power spectrum and from it the level and frequency of
the strongest tonal peak, the 1/3-octave band levels and the level over a band. The
bands themselves are :data:`brake_squeal.noise_report.BANDS` (IEC 61260-1 base 10).
May import: ``noise_report`` (the bands), numpy, scipy (``scipy.fft.next_fast_len``);
no ROS, no MCAP, no subpackage.

The analysis (README "The measured squeal detector"): a frame of N samples is
multiplied by a periodic Hann window, zero-padded to a fast FFT length ``n_fft`` and
transformed (``numpy.fft.rfft``). Its one-sided power per bin,
``P_k = c_k |X_k|^2 / (n_fft * sum(w^2))`` (c_k = 2, 1 at DC and Nyquist), sums to the
window-weighted mean square of the frame (Parseval), so a band's mean square is the sum
of its bins and no separate ENBW correction is needed. The A-weighting multiplies each
bin by ``10^(A(f_k)/10)``. A **tonal peak** is a local maximum of the unweighted
spectrum whose bin lies in the search band (widened by one bin each side, so a tone on a
band edge is found whichever bin it falls nearest); the strongest by weighted power is
taken; its mean square is the weighted power within +-3 Hann bins (``3 fs / N``) of it
(the main lobe is +-2 bins; +-3 holds all but < 0.0005 dB of a tone) and its frequency
the vertex of a parabola through the log power of its bin and the two neighbours.

Every step works on each frame (row) alone, with the same operations whatever the
number of rows: the frames of a whole recording in blocks and those of a stream chunk
by chunk give bit-identical results.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.fft import next_fast_len

from brake_squeal.noise_report import BANDS

__all__ = ["P_REF_PA", "A_WEIGHTING_POLES_HZ", "a_weighting_db", "spl_db", "hann", "FrameLevels",
           "FrameAnalyser", "TONE_HALF_WIDTH_BINS", "default_bands_hz"]

#: Reference sound pressure [Pa].
P_REF_PA = 20e-6
#: Half width of a tone's neighbourhood, in bins of the frame (fs / N).
TONE_HALF_WIDTH_BINS = 3


def _poles_hz():
    """f1 ... f4 of IEC 61672-1 Annex E (E.2 - E.5) from their defining frequencies."""
    f_r, f_l, f_h = 1000.0, 10.0 ** 1.5, 10.0 ** 3.9
    d = math.sqrt(0.5)                        # D^2 = 1/2
    b = (f_r ** 2 + f_l ** 2 * f_h ** 2 / f_r ** 2 - d * (f_l ** 2 + f_h ** 2)) / (1.0 - d)
    c = f_l ** 2 * f_h ** 2
    root = math.sqrt(b * b - 4.0 * c)
    f1 = math.sqrt((-b - root) / 2.0)
    f4 = math.sqrt((-b + root) / 2.0)
    f_a = 10.0 ** 2.45
    f2 = (3.0 - math.sqrt(5.0)) / 2.0 * f_a
    f3 = (3.0 + math.sqrt(5.0)) / 2.0 * f_a
    return f1, f2, f3, f4


#: The A-weighting's pole frequencies f1, f2, f3, f4 [Hz] (20.60, 107.7, 737.9, 12194).
A_WEIGHTING_POLES_HZ = _poles_hz()


def _a_unnormalised_db(freq_hz):
    f1, f2, f3, f4 = A_WEIGHTING_POLES_HZ
    f2_ = np.square(np.asarray(freq_hz, dtype=float))
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(f4 ** 2 * f2_ ** 2 / ((f2_ + f1 ** 2) * np.sqrt(f2_ + f2 ** 2)
                                                     * np.sqrt(f2_ + f3 ** 2) * (f2_ + f4 ** 2)))


#: A1000 of Annex E: the gain that makes A(1 kHz) = 0 dB (the standard rounds it to -2.000).
_A1000_DB = float(_a_unnormalised_db(1000.0))


def a_weighting_db(freq_hz):
    """The A-weighting of IEC 61672-1 (Annex E, E.6) [dB].

    ``A(f) = 20 log10(f4^2 f^4 / ((f^2 + f1^2) sqrt(f^2 + f2^2) sqrt(f^2 + f3^2)
    (f^2 + f4^2))) - A1000``, the poles from their defining frequencies (E.2 - E.5) and
    A1000 = -1.9997 dB exactly the value that gives 0 dB at 1 kHz.

    Parameters
    ----------
    freq_hz : float or array_like
        [Hz], >= 0.

    Returns
    -------
    float or ndarray
        Same shape; -inf at 0 Hz.
    """
    out = _a_unnormalised_db(freq_hz) - _A1000_DB
    return float(out) if np.ndim(out) == 0 else out


def spl_db(mean_square_pa2):
    """Sound pressure level of a mean square pressure: ``10 log10(p^2 / P_REF_PA^2)`` [dB].

    Parameters
    ----------
    mean_square_pa2 : float or array_like
        [Pa^2], >= 0 (NaN stays NaN).

    Returns
    -------
    float or ndarray
        -inf for 0.
    """
    with np.errstate(divide="ignore"):
        out = 10.0 * np.log10(np.asarray(mean_square_pa2, dtype=float) / P_REF_PA ** 2)
    return float(out) if np.ndim(out) == 0 else out


def hann(n):
    """The periodic (DFT-even) Hann window ``0.5 - 0.5 cos(2 pi k / n)``, shape (n,)."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)


@dataclass(frozen=True)
class FrameLevels:
    """Mean squares of a block of frames, in (input unit)^2, weighted as the analyser is.

    Attributes
    ----------
    tone_ms : ndarray, shape (n,)
        The strongest tonal peak's mean square (0 when there is none: silence).
    peak_freq_hz : ndarray, shape (n,)
        Its frequency [Hz] (NaN when there is none).
    band_ms : ndarray, shape (n, n_bands)
        Each band's mean square (NaN for a band without a bin: wholly above Nyquist, or
        narrower than a bin; a band that Nyquist cuts holds its covered part).
    overall_ms : ndarray, shape (n,)
        The mean square over the overall band.
    peak_bin : ndarray, shape (n,), int
        The peak's bin, an index into :attr:`FrameAnalyser.freq_hz`.
    """

    tone_ms: np.ndarray
    peak_freq_hz: np.ndarray
    band_ms: np.ndarray
    overall_ms: np.ndarray
    peak_bin: np.ndarray


class FrameAnalyser:
    """Levels of frames of ``frame_len`` samples (precomputed window, weights, bin ranges).

    Parameters
    ----------
    sample_rate_hz : float
    frame_len : int
        N, samples per frame (>= 16).
    search_hz : tuple of float
        Where tonal peaks are searched ``(low, high)`` [Hz] (clipped below Nyquist).
    bands_hz : sequence of (float, float)
        Adjacent bands ``[low, high)`` [Hz] whose levels are wanted, in order (e.g.
        ``(b[0], b[1])`` of :data:`~brake_squeal.noise_report.BANDS`).
    overall_hz : tuple of float, optional
        The band ``[low, high)`` of the overall level [Hz] (default ``search_hz``).
    weighted : bool
        A-weight the spectrum (else unweighted).

    Attributes
    ----------
    n_fft : int
    bin_hz : float
        ``sample_rate_hz / n_fft``.
    freq_hz : ndarray, shape (m,)
        Frequencies of the bins the analysis keeps.
    half_width : int
        A tone's neighbourhood is its bin +- this many bins (``3 n_fft / N``, rounded up).
    """

    def __init__(self, sample_rate_hz, frame_len, search_hz, bands_hz=(), overall_hz=None,
                 weighted=True):
        fs, n = float(sample_rate_hz), int(frame_len)
        if n < 16:
            raise ValueError(f"frame_len must be >= 16 samples, got {n}")
        self.frame_len, self.n_fft = n, next_fast_len(n, real=True)
        self.bin_hz = fs / self.n_fft
        self.window = hann(n)
        nyq = self.n_fft // 2
        all_hz = np.arange(nyq + 1) * self.bin_hz
        self.half_width = math.ceil(TONE_HALF_WIDTH_BINS * self.n_fft / n)
        lo, hi = float(search_hz[0]), float(search_hz[1])
        s0 = max(math.ceil(lo / self.bin_hz) - 1, 1)
        s1 = max(min(math.floor(hi / self.bin_hz) + 1, nyq - 1), s0)      # inclusive
        edges = [float(b[0]) for b in bands_hz] + [float(b[1]) for b in bands_hz[-1:]]
        if any(float(a[1]) != float(b[0]) for a, b in zip(bands_hz[:-1], bands_hz[1:])):
            raise ValueError("bands_hz must be adjacent: each band's high edge is the next one's low")
        ov = (lo, hi) if overall_hz is None else (float(overall_hz[0]), float(overall_hz[1]))
        o0 = int(np.searchsorted(all_hz, ov[0], "left"))
        o1 = int(np.searchsorted(all_hz, ov[1], "left"))
        e = np.searchsorted(all_hz, edges, "left") if edges else np.zeros(0, int)
        k0 = max(0, min([s0 - self.half_width - 1, o0] + ([int(e[0])] if edges else [])))
        k1 = min(nyq, max([s1 + self.half_width + 1, o1 - 1] + ([int(e[-1]) - 1] if edges else [])))
        self._k0, self._k1 = k0, k1
        self._search = (s0 - k0, s1 - k0 + 1)
        self._overall = (o0 - k0, o1 - k0)
        self.freq_hz = all_hz[k0:k1 + 1]
        k = np.arange(k0, k1 + 1)
        c = np.where((k == 0) | (2 * k == self.n_fft), 1.0, 2.0)     # one-sided: DC, Nyquist once
        self._scale = c / (self.n_fft * np.sum(self.window ** 2))
        with np.errstate(under="ignore"):
            weights = 10.0 ** (a_weighting_db(self.freq_hz) / 10.0) if weighted else 1.0
        self._scale_w = self._scale * weights
        self.n_bands = len(bands_hz)
        e = e - k0
        nonempty = e[:-1] < e[1:]
        self._band_cols = np.flatnonzero(nonempty)                 # bands with a bin
        self._band_seg = (int(e[0]), int(e[-1])) if edges else (0, 0)
        self._band_idx = e[:-1][nonempty] - self._band_seg[0]
        self._offsets = np.arange(-self.half_width, self.half_width + 1)

    def power(self, frames):
        """The one-sided power spectra of frames, unweighted and weighted.

        Parameters
        ----------
        frames : ndarray, shape (n, frame_len)

        Returns
        -------
        p, p_w : ndarray, shape (n, m)
            Mean square per bin of :attr:`freq_hz` [(input unit)^2], unweighted and
            weighted (the same array when the analyser is unweighted).
        """
        spec = np.fft.rfft(frames * self.window, n=self.n_fft, axis=1)[:, self._k0:self._k1 + 1]
        e = spec.real ** 2 + spec.imag ** 2
        return e * self._scale, e * self._scale_w

    def analyse(self, frames):
        """Tone, band and overall mean squares of each frame.

        Parameters
        ----------
        frames : ndarray, shape (n, frame_len)
            Samples (any unit, e.g. Pa or full scale), one frame a row.

        Returns
        -------
        FrameLevels
        """
        p, p_w = self.power(frames)
        return self.levels(p, p_w)

    def levels(self, p, p_w):
        """:class:`FrameLevels` from the spectra of :meth:`power`."""
        n = p.shape[0]
        rows = np.arange(n)
        s0, s1 = self._search
        mid = p[:, s0:s1]
        peak = (mid >= p[:, s0 - 1:s1 - 1]) & (mid > p[:, s0 + 1:s1 + 1])
        cand = np.where(peak, p_w[:, s0:s1], -1.0)
        j = np.argmax(cand, axis=1)
        found = cand[rows, j] >= 0.0
        k = j + s0
        idx = k[:, None] + self._offsets
        inside = (idx >= 0) & (idx < p.shape[1])
        near = np.where(inside, p_w[rows[:, None], np.clip(idx, 0, p.shape[1] - 1)], 0.0)
        tone = np.where(found, near.sum(axis=1), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            la, lb, lc = np.log(p[rows, k - 1]), np.log(p[rows, k]), np.log(p[rows, k + 1])
            den = la - 2.0 * lb + lc
            delta = np.where(np.isfinite(den) & (den < 0.0),
                             np.clip(0.5 * (la - lc) / den, -0.5, 0.5), 0.0)
        freq = np.where(found & (tone > 0.0), (k + self._k0 + delta) * self.bin_hz, np.nan)
        band = np.full((n, self.n_bands), np.nan)
        if self._band_cols.size:
            seg = p_w[:, self._band_seg[0]:self._band_seg[1]]
            band[:, self._band_cols] = np.add.reduceat(seg, self._band_idx, axis=1)
        o0, o1 = self._overall
        overall = p_w[:, o0:o1].sum(axis=1)
        return FrameLevels(tone, freq, band, overall, k)


def default_bands_hz(band_hz):
    """The bands of :data:`~brake_squeal.noise_report.BANDS` whose exact centre lies in
    ``band_hz`` (closed, 1 % slack): ``(edges, nominal centres)``."""
    lo, hi = float(band_hz[0]) * 0.99, float(band_hz[1]) * 1.01
    chosen = [b for b in BANDS if lo <= b[2] <= hi]
    return tuple((b[0], b[1]) for b in chosen), tuple(float(b[3]) for b in chosen)

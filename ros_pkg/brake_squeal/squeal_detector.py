"""The measured squeal detector (SAE J2521's criterion on microphone samples).

Owns: the detector's settings (:class:`DetectorConfig`), its frames (:class:`Frame`, and
:class:`FrameArrays` for many), the streaming detector (:class:`Detector`, fed chunk by
chunk: the node), the whole-array one (:func:`detect`: ``analyze --measured``), the
measured squeal events and squeal time (:func:`frame_times_s`, :func:`squeal_events`,
:func:`squeal_time_s`) and the calibration from an acoustic calibrator's tone
(:func:`calibrator_pa_per_full_scale`, :class:`CalibrationError`).
May import: ``acoustics``, ``noise_report`` (``MIN_SQUEAL_S``), ``validation``,
``errors``, numpy; no ROS, no MCAP, no subpackage.

**Frames.** Frame k covers samples ``[k H, k H + N)`` of the stream (N =
``round(frame_s fs)``, 0.125 s: a sound level meter's "Fast"; H = ``round(hop_s fs)``,
0.04 s: 25 frames a second); its ``end_index`` is ``k H + N``. Frames are analysed by
:class:`~brake_squeal.acoustics.FrameAnalyser` (Hann, FFT, the IEC 61672-1 A-weighting
per bin). Per frame: ``level_dba``, the A-weighted level of the strongest tonal peak
between ``band_hz`` (1.25-16 kHz) in dB re 20 uPa; ``peak_freq_hz``; the 1/3-octave band
levels (bands of :data:`~brake_squeal.noise_report.BANDS` whose centre lies in
``band_hz``: 1122-17783 Hz for the default); ``overall_dba`` over those bands (the
energetic sum of the band levels); ``squeal`` = ``level_dba >=
threshold_dba`` (70 dB(A), J2521); ``clipped`` when a sample of the frame lies at the
format's extremes (``clip_limits_fs``, from :func:`brake_squeal.pcm.clip_limits_fs`).
Samples are in full-scale units; ``pa_per_full_scale`` turns them into Pa. Without it
(None) levels are computed as if 1 Pa per full scale (a full-scale sine reads 91 dB)
and frames say ``calibrated=False``: their levels, and so ``squeal``, are relative only.

**Stream = array.** :class:`Detector` keeps the samples of the next frame; :func:`detect`
feeds a whole array through it in blocks. The analysis of a frame depends on its samples
only, so any chunking gives bit-identical frames (tests/test_squeal_detector.py).

**Squeal time and events.** Frame k stands for the hop around its centre ``t_k = (end_index
- N / 2) / fs``: ``[t_k - H/2, t_k + H/2)``. The squeal time within ``[a, b)`` is the part of
the squealing frames' intervals inside it; a **squeal event** is a run of consecutive
squealing frames (no frame missing) whose intervals span at least ``min_squeal_s``
(0.05 s, the matrix's :data:`~brake_squeal.noise_report.MIN_SQUEAL_S`: with H = 0.04 s two
frames). The time a tone burst stays above the threshold is that of the Fast (0.125 s)
level, as on a sound level meter: a short loud burst lasts longer than itself.
"""

import math
from dataclasses import dataclass

import numpy as np

from brake_squeal.acoustics import FrameAnalyser, P_REF_PA, default_bands_hz, spl_db
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.noise_report import MIN_SQUEAL_S
from brake_squeal.validation import check_finite, check_nonnegative, check_positive

__all__ = ["DetectorConfig", "Frame", "FrameArrays", "Detector", "detect", "frame_times_s",
           "squeal_time_s", "SquealEvent", "squeal_events", "CalibrationError",
           "calibrator_pa_per_full_scale", "BLOCK_FRAMES", "DETECT_BLOCK_SAMPLES"]

#: Frames analysed in one vectorised block (bounds memory: ~6 MB at 48 kHz).
BLOCK_FRAMES = 64
#: Samples :func:`detect` feeds at a time.
DETECT_BLOCK_SAMPLES = 1 << 20


class CalibrationError(BrakeSquealError, ValueError):
    """No usable calibrator tone in a recording."""


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of the squeal detector.

    Attributes
    ----------
    sample_rate_hz : float
        [Hz], > 0.
    band_hz : tuple of float
        The squeal band ``(low, high)`` [Hz] (J2521: 1.25-16 kHz).
    threshold_dba : float
        A frame squeals at a tonal level >= this [dB(A) re 20 uPa] (J2521: 70).
    frame_s : float
        Frame length [s] (0.125: "Fast").
    hop_s : float
        Frame spacing [s], <= ``frame_s`` (0.04: 25 frames/s).
    pa_per_full_scale : float or None
        Pressure of a full-scale sample [Pa] (None: uncalibrated, as if 1).
    min_squeal_s : float
        A squeal event lasts at least this long [s].
    clip_limits_fs : tuple of float
        ``(low, high)``: a sample ``<= low`` or ``>= high`` is clipped (full scale).
    """

    sample_rate_hz: float
    band_hz: tuple = (1250.0, 16000.0)
    threshold_dba: float = 70.0
    frame_s: float = 0.125
    hop_s: float = 0.04
    pa_per_full_scale: float = None
    min_squeal_s: float = MIN_SQUEAL_S
    clip_limits_fs: tuple = (-1.0, 1.0)

    def __post_init__(self):
        fs = check_positive("sample_rate_hz", self.sample_rate_hz)
        band = tuple(self.band_hz) if isinstance(self.band_hz, (tuple, list)) else ()
        if len(band) != 2:
            raise ParameterError(f"band_hz must be (low, high) [Hz], got {self.band_hz!r}")
        lo, hi = (check_positive("band_hz", v) for v in band)
        if lo >= hi:
            raise ParameterError(f"band_hz must be (low, high) with low < high, got {self.band_hz!r}")
        if lo >= 0.5 * fs:
            raise ParameterError(f"band_hz starts at {lo:g} Hz, at or above Nyquist of sample_rate_hz "
                                 f"{fs:g}: sample faster")
        frame_s = check_positive("frame_s", self.frame_s)
        hop_s = check_positive("hop_s", self.hop_s)
        if hop_s > frame_s:
            raise ParameterError(f"hop_s must be <= frame_s ({frame_s:g} s), got {hop_s:g}")
        if round(frame_s * fs) < 16 or round(hop_s * fs) < 1:
            raise ParameterError(f"frame_s x sample_rate_hz must be >= 16 samples and hop_s x "
                                 f"sample_rate_hz >= 1, got {frame_s:g} s and {hop_s:g} s at {fs:g} Hz")
        pa = self.pa_per_full_scale
        if pa is not None:
            pa = check_positive("pa_per_full_scale", pa)
        clip = tuple(check_finite("clip_limits_fs", v) for v in self.clip_limits_fs)
        if len(clip) != 2 or clip[0] >= 0.0 or clip[1] <= 0.0:
            raise ParameterError(f"clip_limits_fs must be (low < 0, high > 0), got {self.clip_limits_fs!r}")
        for name, value in (("sample_rate_hz", fs), ("band_hz", (lo, hi)), ("frame_s", frame_s),
                            ("hop_s", hop_s), ("pa_per_full_scale", pa), ("clip_limits_fs", clip),
                            ("threshold_dba", check_finite("threshold_dba", self.threshold_dba)),
                            ("min_squeal_s", check_nonnegative("min_squeal_s", self.min_squeal_s))):
            object.__setattr__(self, name, value)

    @property
    def frame_len(self):
        """N, samples per frame: ``round(frame_s * sample_rate_hz)``."""
        return int(round(self.frame_s * self.sample_rate_hz))

    @property
    def hop_len(self):
        """H, samples between frames: ``round(hop_s * sample_rate_hz)``."""
        return int(round(self.hop_s * self.sample_rate_hz))

    @property
    def calibrated(self):
        """Whether ``pa_per_full_scale`` is given."""
        return self.pa_per_full_scale is not None


@dataclass(frozen=True)
class Frame:
    """One analysed frame (levels in dB re 20 uPa; -inf for silence).

    Attributes
    ----------
    end_index : int
        The sample index after the frame's last sample, from the stream's start.
    level_dba : float
        A-weighted level of the strongest tonal peak in the band.
    peak_freq_hz : float
        Its frequency [Hz] (NaN when there is none).
    band_center_hz : tuple of float
        Nominal centres of the 1/3-octave bands [Hz].
    band_level_dba : tuple of float
        Their A-weighted levels (NaN: a band above Nyquist).
    overall_dba : float
        A-weighted level over the bands (their energetic sum).
    squeal : bool
        ``level_dba >= threshold_dba``.
    clipped : bool
        A sample of the frame is clipped.
    calibrated : bool
        Levels are absolute (else as if 1 Pa per full scale).
    """

    end_index: int
    level_dba: float
    peak_freq_hz: float
    band_center_hz: tuple
    band_level_dba: tuple
    overall_dba: float
    squeal: bool
    clipped: bool
    calibrated: bool


@dataclass(frozen=True)
class FrameArrays:
    """Many frames as arrays (the fields of :class:`Frame`), n frames and n_bands bands.

    Attributes
    ----------
    end_index : ndarray, shape (n,), int64
    level_dba, peak_freq_hz, overall_dba : ndarray, shape (n,)
    band_level_dba : ndarray, shape (n, n_bands)
    squeal, clipped : ndarray, shape (n,), bool
    band_center_hz : tuple of float, length n_bands
    calibrated : bool
    """

    end_index: np.ndarray
    level_dba: np.ndarray
    peak_freq_hz: np.ndarray
    band_level_dba: np.ndarray
    overall_dba: np.ndarray
    squeal: np.ndarray
    clipped: np.ndarray
    band_center_hz: tuple
    calibrated: bool

    _ARRAYS = ("end_index", "level_dba", "peak_freq_hz", "band_level_dba", "overall_dba", "squeal",
               "clipped")

    def __len__(self):
        return int(self.end_index.size)

    @classmethod
    def empty(cls, band_center_hz, calibrated):
        """No frames."""
        n_bands = len(band_center_hz)
        f = np.zeros(0)
        return cls(np.zeros(0, np.int64), f, f.copy(), np.zeros((0, n_bands)), f.copy(),
                   np.zeros(0, bool), np.zeros(0, bool), tuple(band_center_hz), bool(calibrated))

    @classmethod
    def concatenate(cls, parts, band_center_hz, calibrated):
        """The frames of ``parts`` (a sequence of FrameArrays) in order."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty(band_center_hz, calibrated)
        if len(parts) == 1:
            return parts[0]
        cols = {name: np.concatenate([getattr(p, name) for p in parts]) for name in cls._ARRAYS}
        return cls(**cols, band_center_hz=tuple(band_center_hz), calibrated=bool(calibrated))

    def frames(self):
        """The frames as a list of :class:`Frame` (Python scalars)."""
        bands = self.band_level_dba.tolist()
        return [Frame(int(e), lv, f, self.band_center_hz, tuple(b), ov, bool(s), bool(c),
                      self.calibrated)
                for e, lv, f, b, ov, s, c in zip(self.end_index.tolist(), self.level_dba.tolist(),
                                                 self.peak_freq_hz.tolist(), bands,
                                                 self.overall_dba.tolist(), self.squeal.tolist(),
                                                 self.clipped.tolist())]


class _Analysis:
    """A config's analyser and the step from analysed frames to :class:`FrameArrays`."""

    def __init__(self, config):
        self.config = config
        bands_hz, self.band_center_hz = default_bands_hz(config.band_hz)
        overall = (bands_hz[0][0], bands_hz[-1][1]) if bands_hz else config.band_hz
        self.analyser = FrameAnalyser(config.sample_rate_hz, config.frame_len, config.band_hz,
                                      bands_hz, overall_hz=overall, weighted=True)
        pa = config.pa_per_full_scale if config.calibrated else 1.0
        self._pa2 = pa * pa

    def frames(self, windows, starts, clip_index):
        """Frames of ``windows`` (shape (n, N)) starting at samples ``starts`` (shape (n,));
        ``clip_index`` the sorted indices of clipped samples (int64)."""
        c = self.config
        parts = []
        for b in range(0, windows.shape[0], BLOCK_FRAMES):
            w, s = windows[b:b + BLOCK_FRAMES], starts[b:b + BLOCK_FRAMES]
            lv = self.analyser.analyse(w)
            level = spl_db(lv.tone_ms * self._pa2)
            clipped = (np.searchsorted(clip_index, s, "left")
                       < np.searchsorted(clip_index, s + c.frame_len, "left"))
            parts.append(FrameArrays(s + c.frame_len, level, lv.peak_freq_hz,
                                     spl_db(lv.band_ms * self._pa2), spl_db(lv.overall_ms * self._pa2),
                                     level >= c.threshold_dba, clipped, self.band_center_hz,
                                     c.calibrated))
        return FrameArrays.concatenate(parts, self.band_center_hz, c.calibrated)


class Detector:
    """The streaming detector: feed chunks of any size, get each frame once it is complete.

    Parameters
    ----------
    config : DetectorConfig

    Notes
    -----
    Cost at 48 kHz mono: 25 FFTs of 6000 points a second and the bookkeeping of each
    chunk (README "The measured squeal detector" has the measured figures).
    """

    def __init__(self, config):
        self.config = config
        self._analysis = _Analysis(config)
        self.reset()

    @property
    def band_center_hz(self):
        """Nominal centres of the frames' 1/3-octave bands [Hz]."""
        return self._analysis.band_center_hz

    @property
    def n_samples(self):
        """Samples fed since the start (or the last :meth:`reset`)."""
        return self._n

    def reset(self):
        """Forget every sample: the next one fed is sample 0 of a new stream."""
        self._buf = np.zeros(0)
        self._buf_start = 0          # stream index of _buf[0]
        self._n = 0                  # samples fed
        self._next = 0               # stream index of the next frame's first sample
        self._clips = np.zeros(0, np.int64)
        self._none = FrameArrays.empty(self.band_center_hz, self.config.calibrated)

    def feed(self, samples):
        """Add samples; return the frames they complete.

        Parameters
        ----------
        samples : array_like, shape (n,)
            Full-scale units (:func:`brake_squeal.pcm.decode`), any n >= 0.

        Returns
        -------
        list of Frame
        """
        out = self.feed_arrays(samples)
        return out.frames() if len(out) else []

    def feed_arrays(self, samples):
        """:meth:`feed`, the frames as :class:`FrameArrays`."""
        c = self.config
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 1:
            raise ParameterError(f"samples must be one channel, shape (n,), got shape {x.shape}")
        low, high = c.clip_limits_fs
        hits = np.flatnonzero((x <= low) | (x >= high))
        if hits.size:
            self._clips = np.concatenate([self._clips, hits + self._n])
        self._buf = np.concatenate([self._buf, x]) if self._buf.size else x.copy()
        self._n += x.size
        n_len, h_len = c.frame_len, c.hop_len
        ready = 0 if self._n < self._next + n_len else (self._n - self._next - n_len) // h_len + 1
        if not ready:
            return self._none
        off = self._next - self._buf_start
        windows = np.lib.stride_tricks.sliding_window_view(self._buf[off:], n_len)[::h_len][:ready]
        starts = self._next + h_len * np.arange(ready, dtype=np.int64)
        out = self._analysis.frames(windows, starts, self._clips)
        self._next += h_len * ready
        self._buf = self._buf[self._next - self._buf_start:].copy()
        self._buf_start = self._next
        if self._clips.size:
            self._clips = self._clips[self._clips >= self._next]
        return out


def detect(samples, config):
    """The frames of a whole array: :class:`Detector` fed in blocks (memory stays bounded).

    Parameters
    ----------
    samples : array_like, shape (n,)
        Full-scale units, from the stream's start.
    config : DetectorConfig

    Returns
    -------
    FrameArrays
        Bit-identical to feeding the same samples to a :class:`Detector` in any chunks.
    """
    x = np.asarray(samples)
    det = Detector(config)
    parts = [det.feed_arrays(x[i:i + DETECT_BLOCK_SAMPLES])
             for i in range(0, x.shape[0], DETECT_BLOCK_SAMPLES)]
    return FrameArrays.concatenate(parts, det.band_center_hz, config.calibrated)


def frame_times_s(end_index, config):
    """Centre times of frames [s] from the stream's start: ``(end_index - N/2) / fs``.

    Parameters
    ----------
    end_index : array_like of int, shape (n,)
    config : DetectorConfig

    Returns
    -------
    ndarray, shape (n,)
    """
    return (np.asarray(end_index, dtype=np.float64) - 0.5 * config.frame_len) / config.sample_rate_hz


def squeal_time_s(times_s, squeal, hop_s, start_s=-math.inf, stop_s=math.inf):
    """Time [s] within ``[start_s, stop_s)`` that squealing frames stand for.

    Parameters
    ----------
    times_s : array_like, shape (n,)
        Frame centres [s] (:func:`frame_times_s`).
    squeal : array_like of bool, shape (n,)
    hop_s : float
        Frame spacing [s] (``config.hop_len / config.sample_rate_hz``): frame k stands
        for ``[t_k - hop_s/2, t_k + hop_s/2)``.
    start_s, stop_s : float

    Returns
    -------
    float
    """
    t = np.asarray(times_s, dtype=np.float64)
    sq = np.asarray(squeal, dtype=bool)
    lo = np.maximum(t - 0.5 * hop_s, start_s)
    hi = np.minimum(t + 0.5 * hop_s, stop_s)
    return float(np.sum(np.where(sq, np.clip(hi - lo, 0.0, None), 0.0)))


@dataclass(frozen=True)
class SquealEvent:
    """A measured squeal: a run of squealing frames at least ``min_squeal_s`` long.

    Attributes
    ----------
    start_s, stop_s : float
        ``[t_first - hop/2, t_last + hop/2)`` [s].
    n_frames : int
    max_level_dba : float
        The loudest frame's ``level_dba`` (NaN if not given).
    freq_hz : float
        The median ``peak_freq_hz`` of its frames [Hz] (NaN if not given).
    """

    start_s: float
    stop_s: float
    n_frames: int
    max_level_dba: float
    freq_hz: float

    @property
    def duration_s(self):
        """``stop_s - start_s`` [s]."""
        return self.stop_s - self.start_s


def squeal_events(times_s, squeal, hop_s, min_squeal_s=MIN_SQUEAL_S, level_dba=None,
                  peak_freq_hz=None):
    """The squeal events of a series of frames.

    Parameters
    ----------
    times_s : array_like, shape (n,)
        Frame centres [s], increasing (:func:`frame_times_s`).
    squeal : array_like of bool, shape (n,)
    hop_s : float
        Frame spacing [s]; frames more than 1.5 hops apart are not consecutive (a gap
        in the audio ends a run).
    min_squeal_s : float
        A run whose frames span ``n hop_s >= min_squeal_s`` (to 1e-9 relative) is an event.
    level_dba, peak_freq_hz : array_like, shape (n,), optional

    Returns
    -------
    list of SquealEvent
    """
    t = np.asarray(times_s, dtype=np.float64)
    sq = np.asarray(squeal, dtype=bool)
    if not sq.any():
        return []
    brk = np.ones(t.size, dtype=bool)                 # a run may start here
    brk[1:] = ~sq[:-1] | (np.diff(t) > 1.5 * hop_s)
    run_id = np.cumsum(brk)
    events = []
    for r in np.unique(run_id[sq]):
        idx = np.flatnonzero(sq & (run_id == r))
        start, stop = t[idx[0]] - 0.5 * hop_s, t[idx[-1]] + 0.5 * hop_s
        if stop - start < min_squeal_s * (1.0 - 1e-9):
            continue
        lv = math.nan if level_dba is None else float(np.max(np.asarray(level_dba)[idx]))
        fr = math.nan
        if peak_freq_hz is not None:
            f = np.asarray(peak_freq_hz, dtype=np.float64)[idx]
            fr = float(np.median(f[np.isfinite(f)])) if np.isfinite(f).any() else math.nan
        events.append(SquealEvent(float(start), float(stop), int(idx.size), lv, fr))
    return events


# ------------------------------------------------------------------ calibration
#: A calibrator frame is steady when its tone level is within this of the median [dB].
_STEADY_DB = 0.25
#: The tone must stand this far above the noise in its neighbourhood [dB].
_MIN_SNR_DB = 10.0
#: Bins (of the frame) either side of the tone where its noise floor is taken.
_FLOOR_BINS = (8, 40)


def _tone_frames(x, fs, tone_hz, frame_s):
    """Per non-overlapping frame: (tone mean square, its frequency, noise mean square in the
    tone's neighbourhood) of the strongest peak within an octave of ``tone_hz``."""
    n = int(round(frame_s * fs))
    n_frames = x.size // n
    if n_frames < 4:
        raise CalibrationError(f"calibrator recording of {x.size / fs:.3g} s is too short: record "
                               f"the calibrator tone for a few seconds")
    nyq = 0.5 * fs
    if tone_hz * 1.05 >= nyq:
        raise CalibrationError(f"tone_hz {tone_hz:g} Hz is above what {fs:g} Hz sampling covers")
    an = FrameAnalyser(fs, n, (tone_hz / 2.0, min(2.0 * tone_hz, nyq)), weighted=False)
    p, _ = an.power(x[:n_frames * n].reshape(n_frames, n))
    lv = an.levels(p, p)
    k = lv.peak_bin
    z = an.n_fft / n
    off = np.arange(math.ceil(_FLOOR_BINS[0] * z), math.ceil(_FLOOR_BINS[1] * z) + 1)
    idx = np.concatenate([k[:, None] - off, k[:, None] + off], axis=1)
    ok = (idx >= 0) & (idx < p.shape[1])
    ring = np.where(ok, p[np.arange(n_frames)[:, None], np.clip(idx, 0, p.shape[1] - 1)], np.nan)
    # a periodogram bin of noise is ~exponential: its median is ln 2 x its mean
    floor = np.nanmedian(ring, axis=1) / math.log(2.0) * (2 * an.half_width + 1)
    return lv.tone_ms, lv.peak_freq_hz, floor


def calibrator_pa_per_full_scale(samples, sample_rate_hz, tone_db=94.0, tone_hz=1000.0,
                                 frame_s=0.125):
    """The pressure a full-scale sample stands for, from a recorded calibrator tone [Pa].

    The recording is cut into frames of ``frame_s``; in each, the strongest peak within an
    octave of ``tone_hz`` and its mean square (+-3 bins, as the detector's tone) less the
    noise floor around it (the median bin 8-40 bins away, over ln 2). Frames whose peak is
    within 5 % of ``tone_hz`` and 10 dB above that floor hold the tone; the **steady** ones
    are those within 0.25 dB of their median level, without the first and last of each
    steady run (the calibrator's start and stop). The result is ``p_rms / rms_fs`` with
    ``p_rms = 20e-6 * 10^(tone_db / 20)`` and ``rms_fs`` the RMS of the steady frames'
    tone (unweighted: a calibrator states its SPL so).

    Parameters
    ----------
    samples : array_like, shape (n,)
        The microphone channel in full-scale units, a few seconds of the tone.
    sample_rate_hz : float
    tone_db : float
        The calibrator's SPL [dB re 20 uPa] (94 or 114 typically).
    tone_hz : float
        Its frequency [Hz] (1000 typically).
    frame_s : float
        Frame length [s].

    Returns
    -------
    float
        ``pa_per_full_scale`` [Pa].

    Raises
    ------
    CalibrationError
        Too short a recording, no tone within 5 % of ``tone_hz`` (the message names the
        strongest peak), a tone less than 10 dB above the noise, or one not steady.
    """
    fs = check_positive("sample_rate_hz", sample_rate_hz)
    tone_hz = check_positive("tone_hz", tone_hz)
    tone_db = check_finite("tone_db", tone_db)
    x = np.asarray(samples, dtype=np.float64).ravel()
    tone_ms, freq, floor = _tone_frames(x, fs, tone_hz, check_positive("frame_s", frame_s))
    use = _steady_tone_frames(tone_ms, freq, floor, tone_hz)
    p_rms_pa = P_REF_PA * 10.0 ** (tone_db / 20.0)
    return p_rms_pa / math.sqrt(float(np.mean(tone_ms[use] - floor[use])))


def _steady_tone_frames(tone_ms, freq, floor, tone_hz):
    """The frames that hold the calibrator's steady tone (bool mask), or raise naming why not."""
    near = np.abs(np.nan_to_num(freq, nan=-1.0) - tone_hz) <= 0.05 * tone_hz
    with np.errstate(divide="ignore", invalid="ignore"):
        snr_db = 10.0 * np.log10((tone_ms - floor) / floor)
        level = 10.0 * np.log10(tone_ms)
    on = near & (snr_db >= _MIN_SNR_DB)
    if np.count_nonzero(on) < 3:
        if np.count_nonzero(near) >= max(3, near.size // 4):
            weak = float(np.nanmedian(np.where(near, snr_db, np.nan)))
            raise CalibrationError(f"calibrator tone at {tone_hz:g} Hz is only {weak:.3g} dB above "
                                   f"the noise (need {_MIN_SNR_DB:g} dB): record closer to the "
                                   f"calibrator or with more gain")
        seen = np.nanmedian(freq) if np.isfinite(freq).any() else math.nan
        raise CalibrationError(f"no calibrator tone near {tone_hz:g} Hz (the strongest peak is at "
                               f"{seen:.4g} Hz): put the calibrator on the microphone and check tone_hz")
    ref = float(np.median(level[on]))
    steady = on & (np.abs(level - ref) <= _STEADY_DB)
    inner = steady.copy()
    inner[1:] &= steady[:-1]
    inner[:-1] &= steady[1:]
    inner[[0, -1]] = False
    if np.count_nonzero(steady) < 3:
        spread = float(np.ptp(level[on]))
        raise CalibrationError(f"calibrator tone at {tone_hz:g} Hz is not steady (its level spans "
                               f"{spread:.3g} dB): hold the calibrator on the microphone for a few "
                               f"seconds")
    return inner if inner.any() else steady

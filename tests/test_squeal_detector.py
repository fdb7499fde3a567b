"""The measured squeal detector (brake_squeal.squeal_detector): tone levels and frequencies at
every sample rate, with and without noise, the 70 dB(A) threshold, stream = array bit for
bit, squeal events and time, clipping, the calibrator.

Tolerances: the spec is +-1 dB (a class-1 level meter, J2521) and max(0.5 %, one bin) for the
frequency. The analysis itself errs by < 0.001 dB on a steady tone (the main lobe outside
+-3 bins holds < 0.0005 dB, the A-weighting's change across them is symmetric to first
order) and noise 20 dB below the tone puts < 0.002 dB into its 7 bins, so levels are held
to 0.1 dB: 100 times the error, and still a tenth of the spec, to catch a regression early.
Comparisons are never bit for bit across machines; bit for bit only between the stream
and the array path of one run.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from brake_squeal.acoustics import P_REF_PA, a_weighting_db
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.noise_report import MIN_SQUEAL_S, NOMINAL_CENTERS_HZ
from brake_squeal.pcm import clip_limits_fs, decode, encode
from brake_squeal.squeal_detector import (CalibrationError, Detector, DetectorConfig, Frame,
                                          FrameArrays, calibrator_pa_per_full_scale, detect,
                                          frame_times_s, squeal_events, squeal_time_s)

RATES_HZ = (32000.0, 44100.0, 48000.0, 96000.0)
PA_PER_FS = 8.0
LEVEL_TOL_DB = 0.1


def _tone_fs(level_dba, freq_hz, fs, seconds, pa_per_fs=PA_PER_FS, phase=0.3):
    """A sine whose A-weighted level is ``level_dba``, in full-scale units."""
    p_rms = P_REF_PA * 10.0 ** ((level_dba - a_weighting_db(freq_hz)) / 20.0)
    t = np.arange(int(round(seconds * fs))) / fs
    return math.sqrt(2.0) * p_rms / pa_per_fs * np.sin(2.0 * np.pi * freq_hz * t + phase)


def _a_noise_gain(fs, n, kind):
    """Expected A-weighted mean square, over the bands 1122-17783 Hz (cut at Nyquist), of
    unit-variance white or pink noise of n samples: a sum over its rfft bins of the density
    (flat, or ~1/f from the first bin up) times 10^(A/10)."""
    f = np.fft.rfftfreq(n, 1.0 / fs)[1:]
    density = np.ones_like(f) if kind == "white" else 1.0 / f
    inside = (f >= 10.0 ** 3.05) & (f < 10.0 ** 4.25)
    return float(np.sum((density * 10.0 ** (a_weighting_db(f) / 10.0))[inside]) / np.sum(density))


def _noise_fs(level_dba, fs, seconds, kind, seed, pa_per_fs=PA_PER_FS):
    """White or pink noise at an A-weighted level over the bands [dB(A)], full scale."""
    n = int(round(seconds * fs))
    x = np.random.default_rng(seed).standard_normal(n)
    if kind == "pink":
        spec = np.fft.rfft(x)
        spec[1:] /= np.sqrt(np.fft.rfftfreq(n, 1.0 / fs)[1:])
        spec[0] = 0.0
        x = np.fft.irfft(spec, n)
        x /= math.sqrt(np.sum(1.0 / np.fft.rfftfreq(n, 1.0 / fs)[1:]) / (n / 2))
    ms_pa2 = (P_REF_PA * 10.0 ** (level_dba / 20.0)) ** 2
    return x * math.sqrt(ms_pa2 / _a_noise_gain(fs, n, kind)) / pa_per_fs


def _grid(fs):
    top = min(16000.0, fs / 2 - 100.0)        # a tone within its main lobe of Nyquist folds
    return [1250.0, 1251.7, 1600.0, 2345.6, 4000.0, 6789.0, 10000.0, 12500.0, 14321.0, top]


def _check_tone(frames, level_dba, freq_hz, fs, cfg):
    assert len(frames) >= 5
    assert np.max(np.abs(frames.level_dba - level_dba)) < LEVEL_TOL_DB
    bin_hz = fs / cfg.frame_len
    assert np.max(np.abs(frames.peak_freq_hz - freq_hz)) <= max(0.005 * freq_hz, bin_hz)


# --------------------------------------------------------------------------- tones
@pytest.mark.parametrize("fs", RATES_HZ)
def test_a_steady_tone_is_reported_at_its_a_weighted_level_and_frequency(fs):
    cfg = DetectorConfig(fs, pa_per_full_scale=PA_PER_FS)
    for f in _grid(fs):
        fr = detect(_tone_fs(80.0, f, fs, 0.35), cfg)
        _check_tone(fr, 80.0, f, fs, cfg)
        assert np.all(fr.squeal) and fr.calibrated and not fr.clipped.any()


@settings(max_examples=40, deadline=None)
@given(fs=st.sampled_from(RATES_HZ), freq_hz=st.floats(1250.0, 16000.0),
       level_dba=st.floats(40.0, 110.0), phase=st.floats(0.0, 6.28),
       pa_per_fs=st.floats(0.05, 200.0))
def test_any_tone_in_the_band_at_any_rate_and_calibration(fs, freq_hz, level_dba, phase, pa_per_fs):
    freq_hz = min(freq_hz, fs / 2 - 100.0)
    cfg = DetectorConfig(fs, pa_per_full_scale=pa_per_fs)
    x = _tone_fs(level_dba, freq_hz, fs, 0.3, pa_per_fs=pa_per_fs, phase=phase)
    _check_tone(detect(x, cfg), level_dba, freq_hz, fs, cfg)


@pytest.mark.parametrize("fs", RATES_HZ)
@pytest.mark.parametrize("kind", ["white", "pink"])
def test_a_tone_over_noise_20_db_below_it(fs, kind):
    cfg = DetectorConfig(fs, pa_per_full_scale=PA_PER_FS)
    for k, f in enumerate(_grid(fs)[::3]):
        x = _tone_fs(75.0, f, fs, 0.35) + _noise_fs(55.0, fs, 0.35, kind, seed=k)
        fr = detect(x, cfg)
        _check_tone(fr, 75.0, f, fs, cfg)
        assert np.max(np.abs(fr.overall_dba - 75.04)) < 0.3      # tone + noise 20 dB down


@pytest.mark.parametrize("kind", ["white", "pink"])
def test_noise_alone_at_65_dba_never_squeals(kind):
    """10 s of noise at 48 kHz (seeded), 247 frames: never squeal, the strongest 7 bins far
    below the threshold, and the level over the bands as made: on average within 0.15 dB,
    each frame within 1.5 dB (A-weighted pink noise is mostly 1-5 kHz: B T ~ 300 for a
    Hann frame, a relative standard error of ~6 %, 0.25 dB; 1.5 dB is 6 sigma)."""
    fs = 48000.0
    cfg = DetectorConfig(fs, pa_per_full_scale=PA_PER_FS)
    fr = detect(_noise_fs(65.0, fs, 10.0, kind, seed=7), cfg)
    assert len(fr) == 247 and not fr.squeal.any()
    assert np.max(fr.level_dba) < 55.0
    assert abs(10 * np.log10(np.mean(10 ** (fr.overall_dba / 10))) - 65.0) < 0.15
    assert np.max(np.abs(fr.overall_dba - 65.0)) < 1.5


@pytest.mark.parametrize("freq_hz", [1300.0, 5000.0, 15000.0])
def test_69_dba_is_not_squeal_and_71_dba_is(freq_hz):
    cfg = DetectorConfig(48000.0, pa_per_full_scale=PA_PER_FS)
    assert not detect(_tone_fs(69.0, freq_hz, 48000.0, 0.4), cfg).squeal.any()
    assert detect(_tone_fs(71.0, freq_hz, 48000.0, 0.4), cfg).squeal.all()


def test_tones_outside_the_band_are_not_its_peak():
    cfg = DetectorConfig(48000.0, pa_per_full_scale=PA_PER_FS)
    for f in (800.0, 1200.0, 17000.0):
        fr = detect(_tone_fs(90.0, f, 48000.0, 0.4) + _tone_fs(60.0, 3000.0, 48000.0, 0.4), cfg)
        assert not fr.squeal.any() and np.all(np.abs(fr.peak_freq_hz - 3000.0) < 8.0)


def test_bands_sum_to_overall_and_a_tone_lies_in_its_band():
    cfg = DetectorConfig(48000.0, pa_per_full_scale=PA_PER_FS)
    fr = detect(_tone_fs(80.0, 5000.0, 48000.0, 0.3) + _noise_fs(60.0, 48000.0, 0.3, "white", 1), cfg)
    assert fr.band_center_hz == tuple(float(c) for c in NOMINAL_CENTERS_HZ)
    total = 10 * np.log10(np.sum(10 ** (fr.band_level_dba / 10), axis=1))
    np.testing.assert_allclose(total, fr.overall_dba, atol=1e-9)
    k = fr.band_center_hz.index(5000.0)
    assert np.all(np.argmax(fr.band_level_dba, axis=1) == k)


def test_uncalibrated_levels_are_as_if_1_pa_per_full_scale():
    cfg = DetectorConfig(48000.0)
    fr = detect(0.5 * np.sin(2 * np.pi * 2000.0 * np.arange(24000) / 48000.0), cfg)
    want = 20 * math.log10(0.5 / math.sqrt(2) / P_REF_PA) + a_weighting_db(2000.0)
    assert not fr.calibrated and np.max(np.abs(fr.level_dba - want)) < LEVEL_TOL_DB
    assert not any(f.calibrated for f in fr.frames())


def test_silence_and_a_low_rate():
    cfg = DetectorConfig(16000.0, pa_per_full_scale=1.0)
    fr = detect(np.zeros(8000), cfg)
    assert np.all(fr.level_dba == -math.inf) and np.all(np.isnan(fr.peak_freq_hz))
    assert not fr.squeal.any()
    above = np.array(fr.band_center_hz) > 8000.0       # above Nyquist: not measured
    assert np.all(np.isnan(fr.band_level_dba[:, above]))
    assert np.all(fr.band_level_dba[:, ~above] == -math.inf)


# --------------------------------------------------------------------------- stream = array
def _bits(fa):
    return {n: (getattr(fa, n).dtype, getattr(fa, n).shape, getattr(fa, n).tobytes())
            for n in FrameArrays._ARRAYS}


@pytest.mark.parametrize("fs", [44100.0, 48000.0])
def test_the_stream_gives_the_arrays_frames_bit_for_bit(fs):
    rng = np.random.default_rng(int(fs))
    n = int(3.1 * fs)
    x = _noise_fs(60.0, fs, n / fs, "white", seed=3) + _tone_fs(85.0, 3210.0, fs, n / fs)
    x[n // 3: n // 3 + int(0.3 * fs)] = 0.0                          # silence: -inf, NaN
    x[12345] = 1.0                                                     # clipped
    cfg = DetectorConfig(fs, pa_per_full_scale=PA_PER_FS)
    whole = detect(x, cfg)
    assert whole.clipped.any() and np.isnan(whole.peak_freq_hz).any() and whole.squeal.any()
    det = Detector(cfg)
    for _ in range(2):
        parts, frames, i = [], [], 0
        while i < n:
            size = int(rng.choice([0, 1, 2, 511, cfg.hop_len - 1, cfg.hop_len, cfg.frame_len + 1,
                                   rng.integers(1, 40000)]))
            if size % 2:                                  # both entry points
                parts.append(det.feed_arrays(x[i:i + size]))
                frames += parts[-1].frames()
            else:
                got = det.feed(x[i:i + size])
                frames += got
                parts += [_from_frames(got, whole)] if got else []
            i += size
        streamed = FrameArrays.concatenate(parts, whole.band_center_hz, True)
        assert _bits(streamed) == _bits(whole)
        assert _bits(whole) == _bits(detect(x, cfg))
        assert len(frames) == len(whole) and det.n_samples == n
        det.reset()


def _from_frames(frames, like):
    return FrameArrays(np.array([f.end_index for f in frames], dtype=np.int64),
                       np.array([f.level_dba for f in frames]),
                       np.array([f.peak_freq_hz for f in frames]),
                       np.array([f.band_level_dba for f in frames]),
                       np.array([f.overall_dba for f in frames]),
                       np.array([f.squeal for f in frames]), np.array([f.clipped for f in frames]),
                       like.band_center_hz, like.calibrated)


def test_frames_fall_on_the_hop_grid():
    cfg = DetectorConfig(48000.0)
    assert (cfg.frame_len, cfg.hop_len) == (6000, 1920)
    det = Detector(cfg)
    assert det.feed(np.zeros(5999)) == []
    first = det.feed(np.zeros(1))
    assert [f.end_index for f in first] == [6000] and isinstance(first[0], Frame)
    assert [f.end_index for f in det.feed(np.zeros(3 * 1920))] == [7920, 9840, 11760]
    assert frame_times_s([6000], cfg).tolist() == [3000 / 48000]
    assert DetectorConfig(44100.0).frame_len == 5512 and DetectorConfig(44100.0).hop_len == 1764


def test_clipped_marks_exactly_the_frames_holding_a_clipped_sample():
    fs = 48000.0
    cfg = DetectorConfig(fs, clip_limits_fs=clip_limits_fs("S16LE"))
    x = 0.1 * np.sin(2 * np.pi * 2000.0 * np.arange(int(fs)) / fs)
    x[20000] = 1.2                                          # saturates to 32767
    data, n_clipped = encode(x, "S16LE")
    y, n = decode(data, "S16LE")
    assert n_clipped == n == 1
    fr = detect(y, cfg)
    start = fr.end_index - cfg.frame_len
    np.testing.assert_array_equal(fr.clipped, (start <= 20000) & (20000 < fr.end_index))
    assert fr.clipped.sum() == 3


# --------------------------------------------------------------------------- events and time
def test_squeal_events_need_min_squeal_s_of_consecutive_frames():
    hop = 0.04
    t = np.arange(20) * hop + 0.0625
    sq = np.zeros(20, bool)
    sq[2] = True                                     # one frame: 0.04 s < 0.05 s
    sq[5:7] = True                                   # two: 0.08 s
    sq[10:15] = True                                 # five: 0.2 s
    ev = squeal_events(t, sq, hop, MIN_SQUEAL_S, level_dba=np.arange(20.0),
                       peak_freq_hz=np.full(20, 2000.0))
    assert [(e.n_frames, round(e.duration_s, 12)) for e in ev] == [(2, 0.08), (5, 0.2)]
    assert ev[1].start_s == pytest.approx(t[10] - hop / 2) and ev[1].max_level_dba == 14.0
    assert ev[1].freq_hz == 2000.0
    assert len(squeal_events(t, sq, hop, 0.04)) == 3 and squeal_events(t, sq, hop, 0.21) == []
    gap = t.copy()
    gap[13:] += 1.0                                  # audio missing: the run breaks
    assert [e.n_frames for e in squeal_events(gap, sq, hop, MIN_SQUEAL_S)] == [2, 3, 2]
    assert squeal_events(t, np.zeros(20, bool), hop) == []


def test_squeal_time_within_an_interval():
    hop = 0.04
    t = np.arange(10) * hop
    sq = np.array([0, 1, 1, 1, 0, 0, 1, 0, 0, 0], bool)
    assert squeal_time_s(t, sq, hop) == pytest.approx(0.16)
    assert squeal_time_s(t, sq, hop, 0.06, 0.1) == pytest.approx(0.04)     # frame 2 only
    assert squeal_time_s(t, sq, hop, 0.05, 0.07) == pytest.approx(0.02)    # halves of 1 and 2
    assert squeal_time_s(t, sq, hop, 1.0, 2.0) == 0.0


def test_a_tone_burst_is_one_event_as_long_as_its_fast_level_is_above_the_threshold():
    fs = 48000.0
    cfg = DetectorConfig(fs, pa_per_full_scale=PA_PER_FS)
    x = np.zeros(int(2 * fs))
    a, b = int(0.8 * fs), int(1.1 * fs)
    x[a:b] = _tone_fs(90.0, 4321.0, fs, (b - a) / fs)
    fr = detect(x + _noise_fs(50.0, fs, 2.0, "white", 5), cfg)
    hop = cfg.hop_len / fs
    ev = squeal_events(frame_times_s(fr.end_index, cfg), fr.squeal, hop, cfg.min_squeal_s,
                       fr.level_dba, fr.peak_freq_hz)
    assert len(ev) == 1
    half = cfg.frame_s / 2 + hop
    assert 0.8 - half <= ev[0].start_s <= 0.8 and 1.1 <= ev[0].stop_s <= 1.1 + half
    assert abs(ev[0].max_level_dba - 90.0) < LEVEL_TOL_DB and abs(ev[0].freq_hz - 4321.0) < 8.0
    t = frame_times_s(fr.end_index, cfg)
    assert squeal_time_s(t, fr.squeal, hop, 0.0, 2.0) == pytest.approx(ev[0].duration_s)


# --------------------------------------------------------------------------- calibrator
def _calibrator(fs, pa_per_fs, tone_db=94.0, tone_hz=1000.0, noise_db_below=None, seed=0):
    """1 s of silence, a 0.2 s fade in, 3 s of tone, a fade out, 1 s of silence."""
    n_on, n_ramp, n_off = int(3 * fs), int(0.2 * fs), int(fs)
    env = np.concatenate([np.zeros(n_off), np.linspace(0, 1, n_ramp), np.ones(n_on),
                          np.linspace(1, 0, n_ramp), np.zeros(n_off)])
    p_rms = P_REF_PA * 10 ** (tone_db / 20)
    t = np.arange(env.size) / fs
    x = env * math.sqrt(2) * p_rms / pa_per_fs * np.sin(2 * np.pi * tone_hz * t + 1.0)
    if noise_db_below is not None:
        rms = p_rms / pa_per_fs * 10 ** (-noise_db_below / 20)
        x += np.random.default_rng(seed).standard_normal(x.size) * rms
    return x


@pytest.mark.parametrize("fs", [44100.0, 48000.0])
@pytest.mark.parametrize("tone_db, tone_hz, noise", [(94.0, 1000.0, None), (114.0, 1002.5, None),
                                                     (94.0, 1000.0, 20.0), (94.0, 996.0, 10.0)])
def test_the_calibrator_recovers_pa_per_full_scale(fs, tone_db, tone_hz, noise):
    """Within 0.1 dB (the spec; seen < 0.01 dB: with broadband noise 10 dB below the tone the
    noise in its 7 bins is ~36 dB down and is subtracted)."""
    true = 3.7
    x = _calibrator(fs, true, tone_db, tone_hz, noise)
    got = calibrator_pa_per_full_scale(x, fs, tone_db=tone_db, tone_hz=round(tone_hz))
    assert abs(20 * math.log10(got / true)) < 0.1


def test_a_calibrated_tone_reads_its_level():
    fs = 48000.0
    pa = calibrator_pa_per_full_scale(_calibrator(fs, 0.9, noise_db_below=30.0), fs)
    cfg = DetectorConfig(fs, pa_per_full_scale=pa)
    fr = detect(_tone_fs(82.0, 2500.0, fs, 0.3, pa_per_fs=0.9), cfg)
    assert np.max(np.abs(fr.level_dba - 82.0)) < LEVEL_TOL_DB


@pytest.mark.parametrize("make, match", [
    (lambda fs: _calibrator(fs, 1.0, tone_hz=1200.0), r"no calibrator tone near 1000 Hz \(the "
                                                       r"strongest peak is at 1200 Hz\)"),
    (lambda fs: np.random.default_rng(1).standard_normal(int(4 * fs)) * 0.01,
     "no calibrator tone near 1000 Hz"),
    (lambda fs: _calibrator(fs, 1.0)[:int(0.4 * fs)], "too short"),
    (lambda fs: _calibrator(fs, 1.0, tone_db=60.0) + np.random.default_rng(2).standard_normal(
        int(5.4 * fs)) * 0.2, "only .* dB above the noise"),
    (lambda fs: _calibrator(fs, 1.0) * np.geomspace(1.0, 4.0, int(5.4 * fs)), "not steady"),
])
def test_the_calibrator_names_what_is_wrong(make, match):
    fs = 48000.0
    with pytest.raises(CalibrationError, match=match) as info:
        calibrator_pa_per_full_scale(make(fs), fs)
    assert isinstance(info.value, BrakeSquealError) and "\n" not in str(info.value)


# --------------------------------------------------------------------------- settings
@pytest.mark.parametrize("kw, match", [
    (dict(sample_rate_hz=0.0), "sample_rate_hz must be > 0"),
    (dict(band_hz=(16000.0, 1250.0)), "low < high"),
    (dict(hop_s=0.2), r"hop_s must be <= frame_s \(0.125 s\)"),
    (dict(pa_per_full_scale=0.0), "pa_per_full_scale must be > 0"),
    (dict(threshold_dba=math.nan), "threshold_dba must be finite"),
    (dict(min_squeal_s=-1.0), "min_squeal_s must be >= 0"),
    (dict(frame_s=1e-4, hop_s=1e-4), ">= 16 samples"),
    (dict(clip_limits_fs=(0.0, 1.0)), "clip_limits_fs"),
    (dict(band_hz=1250.0), r"band_hz must be \(low, high\)"),
    (dict(sample_rate_hz=2000.0), "at or above Nyquist"),
])
def test_bad_settings_raise_naming_them(kw, match):
    with pytest.raises(ParameterError, match=match):
        DetectorConfig(**({"sample_rate_hz": 48000.0} | kw))


def test_defaults_are_j2521s():
    c = DetectorConfig(48000)
    assert (c.band_hz, c.threshold_dba, c.frame_s, c.hop_s, c.min_squeal_s) == \
        ((1250.0, 16000.0), 70.0, 0.125, 0.04, MIN_SQUEAL_S)
    assert c.sample_rate_hz == 48000.0 and not c.calibrated
    with pytest.raises(ParameterError, match="one channel"):
        Detector(c).feed(np.zeros((10, 2)))

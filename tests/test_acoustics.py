"""Levels and formats of the measured squeal detector: the A-weighting against IEC 61672-1,
the 1/3-octave bands, the spectral analysis (Parseval, and against pyfar), and the PCM
formats of audio_common (brake_squeal.acoustics, brake_squeal.pcm)."""

import math

import numpy as np
import pytest

from brake_squeal import noise_report
from brake_squeal.acoustics import (A_WEIGHTING_POLES_HZ, P_REF_PA, FrameAnalyser, a_weighting_db,
                                    default_bands_hz, hann, spl_db)
from brake_squeal.errors import BrakeSquealError
from brake_squeal.pcm import (AudioFormatError, SAMPLE_WIDTHS, band_warning, check_format,
                              clip_limits_fs, decode, encode, highest_covered_hz)

# IEC 61672-1:2013 Table 3, A-weighting design goals [dB], by nominal frequency [Hz].
IEC_TABLE = {10: -70.4, 20: -50.5, 31.5: -39.4, 63: -26.2, 100: -19.1, 500: -3.2, 800: -0.8,
             1000: 0.0, 1250: 0.6, 1600: 1.0, 2000: 1.2, 2500: 1.3, 3150: 1.2, 4000: 1.0,
             5000: 0.5, 6300: -0.1, 8000: -1.1, 10000: -2.5, 12500: -4.3, 16000: -6.6, 20000: -9.3}


# --------------------------------------------------------------------------- A-weighting
@pytest.mark.parametrize("nominal_hz, table_db", sorted(IEC_TABLE.items()))
def test_a_weighting_matches_the_iec_table(nominal_hz, table_db):
    """The table holds the closed form at the exact base-10 frequency 10^(n/10) (12589 Hz for
    "12.5 kHz"), rounded to 0.1 dB: a correct closed form is within the rounding's half step,
    0.05 dB, of every entry (at the nominal frequency 16 kHz it would be 0.11 dB off)."""
    exact_hz = 10.0 ** (round(10.0 * math.log10(nominal_hz)) / 10.0)
    assert abs(a_weighting_db(exact_hz) - table_db) <= 0.05


def test_a_weighting_is_zero_at_1khz_vectorised_and_minus_inf_at_dc():
    assert a_weighting_db(1000.0) == pytest.approx(0.0, abs=1e-12)
    f = np.array([[0.0, 1000.0], [2000.0, 16000.0]])
    a = a_weighting_db(f)
    assert a.shape == (2, 2) and a[0, 0] == -math.inf
    assert a[1, 0] == pytest.approx(a_weighting_db(2000.0), abs=0.0)
    f1, f2, f3, f4 = A_WEIGHTING_POLES_HZ          # Annex E's rounded values
    assert (round(f1, 2), round(f2, 1), round(f3, 1), round(f4)) == (20.60, 107.7, 737.9, 12194)


def test_spl_db_is_re_20_micropascal():
    assert spl_db(P_REF_PA ** 2) == pytest.approx(0.0, abs=1e-12)
    assert spl_db(1.0) == pytest.approx(93.979, abs=1e-3)          # 1 Pa rms
    assert spl_db(0.0) == -math.inf and math.isnan(spl_db(math.nan))
    assert spl_db(np.array([1.0, 4.0])).tolist() == pytest.approx([93.979, 100.0], abs=1e-3)


# --------------------------------------------------------------------------- bands
def test_the_detector_bands_are_noise_reports_bands():
    edges, centers = default_bands_hz((1250.0, 16000.0))
    assert centers == tuple(float(c) for c in noise_report.NOMINAL_CENTERS_HZ)
    assert [e[0] for e in edges] + [edges[-1][1]] == noise_report.band_edges().tolist()
    for (lo, hi), (_, _, exact, _) in zip(edges, noise_report.BANDS):
        assert lo == pytest.approx(exact * 10 ** -0.05, rel=1e-12)
        assert hi == pytest.approx(exact * 10 ** 0.05, rel=1e-12)
    assert all(a[1] == b[0] for a, b in zip(edges[:-1], edges[1:]))     # adjacent, one value
    assert default_bands_hz((2000.0, 4000.0))[1] == (2000.0, 2500.0, 3150.0, 4000.0)


def _analyser(fs, weighted, n=6000):
    bands, _ = default_bands_hz((1250.0, 16000.0))
    return FrameAnalyser(fs, n, (1250.0, 16000.0), bands, overall_hz=(bands[0][0], bands[-1][1]),
                         weighted=weighted)


def _frames(x, n=6000, hop=1920):
    return np.lib.stride_tricks.sliding_window_view(x, n)[::hop]


def test_band_powers_add_up_to_the_mean_square_of_white_noise():
    """Parseval: white noise of variance s^2 has s^2 * B / (fs/2) in a band of width B. Over
    40 frames of 6000 samples each band's average is within 0.3 dB of that (the relative
    standard error is ~1/sqrt(B * 0.125 s * 40 / 2) < 2 % = 0.08 dB for the narrowest band;
    0.3 dB is > 3.5 sigma)."""
    fs = 48000.0
    x = np.random.default_rng(3).standard_normal(6000 + 39 * 1920) * 0.5
    an = _analyser(fs, weighted=False)
    lv = an.analyse(_frames(x))
    want = [0.25 * (hi - lo) / (fs / 2) for lo, hi, _, _ in noise_report.BANDS]
    got = lv.band_ms.mean(axis=0)
    assert np.max(np.abs(10 * np.log10(got / want))) < 0.3
    np.testing.assert_allclose(lv.overall_ms, lv.band_ms.sum(axis=1), rtol=1e-12)


def test_bands_above_nyquist_are_nan_and_a_cut_band_holds_its_covered_part():
    lv = _analyser(16000.0, weighted=True, n=2000).analyse(np.ones((1, 2000)))
    centers = np.array(noise_report.NOMINAL_CENTERS_HZ)
    assert np.all(np.isnan(lv.band_ms[0, centers > 8000]))
    assert np.all(np.isfinite(lv.band_ms[0, centers <= 8000]))


def test_hann_is_periodic():
    w = hann(8)
    assert w[0] == 0.0 and w[4] == 1.0 and w[2] == pytest.approx(0.5)


# --------------------------------------------------------------------------- against pyfar
def test_a_weighting_matches_pyfar():
    """pyfar (MIT) evaluates the same Annex E formula with A1000 = -2.000 dB where ours is
    the exact -1.99966 dB: the two agree to 0.001 dB from 10 Hz to 20 kHz."""
    pf = pytest.importorskip("pyfar")
    f = np.geomspace(10.0, 20000.0, 200)
    assert np.max(np.abs(pf.constants.frequency_weighting_curve("A", f) - a_weighting_db(f))) < 1e-3


@pytest.mark.parametrize("kind", ["white", "pink"])
def test_band_levels_match_pyfars_filter_bank(kind):
    """An independent implementation: pyfar's IEC 61260 1/3-octave filter bank (Butterworth,
    time domain) against our FFT bin sums, on 4 s of noise at 48 kHz. Unweighted they agree
    to 0.15 dB (seen: < 0.06 dB; the Butterworth skirts and the finite record differ a
    little); A-weighted through pyfar's A-weighting IIR filter to 0.4 dB, because that
    filter itself is off the closed form by up to 0.31 dB near 16 kHz (its class-1 fit)."""
    pf = pytest.importorskip("pyfar")
    fs, rng = 48000, np.random.default_rng(11)
    x = rng.standard_normal(4 * fs)
    if kind == "pink":
        spec = np.fft.rfft(x)
        spec[1:] /= np.sqrt(np.fft.rfftfreq(x.size, 1.0 / fs)[1:])
        spec[0] = 0.0
        x = np.fft.irfft(spec, x.size)
    frames = _frames(x[fs // 2:])
    for weighted, tol in ((False, 0.15), (True, 0.4)):
        sig = pf.Signal(x, fs)
        if weighted:
            sig = pf.dsp.filter.frequency_weighting_filter(sig, "A")
        bank = pf.dsp.filter.fractional_octave_bands(sig, 3, frequency_range=(1250, 16000))
        theirs = spl_db(np.mean(bank.time[:, 0, fs // 2:] ** 2, axis=-1))
        ours = spl_db(_analyser(fs, weighted).analyse(frames).band_ms.mean(axis=0))
        assert theirs.shape == ours.shape == (12,)
        assert np.max(np.abs(theirs - ours)) < tol, (weighted, np.round(theirs - ours, 3))


# --------------------------------------------------------------------------- PCM formats
@pytest.mark.parametrize("fmt", sorted(SAMPLE_WIDTHS))
def test_encode_decode_round_trip(fmt):
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.99, 0.99, 1000)
    data, n_clipped = encode(x, fmt)
    assert len(data) == 1000 * SAMPLE_WIDTHS[fmt] and n_clipped == 0
    y, n = decode(data, fmt)
    step = 2.0 ** -23 if fmt == "F32LE" else 2.0 ** -(8 * SAMPLE_WIDTHS[fmt] - 1)
    assert y.dtype == np.float64 and n == 0
    assert np.max(np.abs(y - x)) <= step / 2 * (1 + 1e-9)      # rounding: half a step
    assert decode(memoryview(data), fmt)[0].tobytes() == y.tobytes()
    assert decode(bytearray(data), fmt)[0].tobytes() == y.tobytes()


@pytest.mark.parametrize("fmt", sorted(SAMPLE_WIDTHS))
def test_multichannel_selects_the_channel(fmt):
    x = np.random.default_rng(2).uniform(-0.9, 0.9, (500, 3))
    data, _ = encode(x, fmt)
    mono = [decode(encode(x[:, ch], fmt)[0], fmt)[0] for ch in range(3)]
    for ch in range(3):
        y, _ = decode(data, fmt, channels=3, channel=ch)
        assert y.tobytes() == mono[ch].tobytes()            # the channel, and only it


def test_integer_layouts_are_little_endian_and_s24_is_packed():
    assert encode([0.5, -1.0], "S16LE")[0] == b"\x00\x40\x00\x80"
    assert encode([0.5, -1.0], "S24LE")[0] == b"\x00\x00\x40\x00\x00\x80"
    assert encode([2.0 ** -23], "S24LE")[0] == b"\x01\x00\x00"
    assert decode(b"\xff\xff\xff\x01\x00\x00", "S24LE")[0].tolist() == [-2.0 ** -23, 2.0 ** -23]
    assert encode([0.25], "S32LE")[0] == (2 ** 29).to_bytes(4, "little")
    assert encode([0.25], "F32LE")[0] == np.float32(0.25).tobytes()


def test_clipping_is_counted_at_the_formats_extremes():
    raw = np.array([-32768, 32767, -32767, 32766, 0], dtype="<i2").tobytes()
    assert decode(raw, "S16LE")[1] == 2                      # -32767 is not an extreme
    assert clip_limits_fs("S16LE") == (-1.0, 32767 / 32768)
    data, n = encode([1.5, -2.0, 0.999999, 0.1], "S16LE")   # saturate; 0.999999 rounds to 32767
    assert n == 3 and decode(data, "S16LE") [1] == 3
    for fmt in ("S24LE", "S32LE"):
        data, n = encode([1.0, -1.0, 0.0], fmt)
        assert n == 2 and decode(data, fmt)[1] == 2
    f32 = np.array([1.0, -1.5, 0.99, np.nan, np.inf], dtype="<f4").tobytes()
    y, n = decode(f32, "F32LE")
    assert n == 4 and y[3] == 0.0 and y[4] == 0.0 and y[1] == -1.5


def test_a_partial_trailing_frame_raises():
    with pytest.raises(AudioFormatError, match="5 bytes is not a whole number of 4-byte frames"):
        decode(b"\x00" * 5, "S16LE", channels=2)
    with pytest.raises(AudioFormatError, match="not a whole number of 3-byte frames"):
        decode(b"\x00" * 4, "S24LE")


@pytest.mark.parametrize("args, match", [
    (("mp3", "S16LE", 1, 16000), r"coding_format 'mp3' is compressed: run audio_capture with "
                                 r"format:=wave \(sample_format S16LE, S24LE, S32LE or F32LE\)"),
    (("flac", "S16LE", 1, 16000), "not supported: run audio_capture with format:=wave"),
    (("wave", "U8", 1, 16000), "sample_format 'U8' is not supported: run audio_capture with "
                               "sample_format S16LE"),
    (("wave", "S16LE", 0, 16000), "channels must be a whole number >= 1"),
    (("wave", "S16LE", 2, 16000, 2), "channel 2 out of range for 2 channel.*from 0 to 1"),
    (("wave", "S16LE", 1, 0), "sample_rate 0 Hz is not a rate: run audio_capture with sample_rate:="),
    (("wave", "S16LE", 1, "x"), "sample_rate 'x' Hz is not a rate"),
])
def test_format_errors_name_the_fix(args, match):
    with pytest.raises(AudioFormatError, match=match) as info:
        check_format(*args)
    assert isinstance(info.value, BrakeSquealError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


def test_check_format_returns_the_frame_size():
    assert check_format("wave", "S24LE", 2, 48000) == 6
    assert check_format("WAVE", "F32LE", 1, 44100.0) == 4


def test_band_warning_names_the_highest_frequency_covered():
    assert highest_covered_hz(16000) == 8000.0
    text = band_warning(16000)
    assert "covers only up to 8 kHz" in text and "sample_rate:=48000" in text and "\n" not in text
    assert "14.4 kHz" in band_warning(32000)           # Nyquist 16 kHz, a codec flat to 0.45 fs
    for rate in (44100, 48000, 96000):
        assert band_warning(rate) is None
    assert band_warning(16000, (1250.0, 7000.0)) is None

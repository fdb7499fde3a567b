"""PCM audio of audio_common's ``AudioInfo`` / ``AudioData``: formats, decoding, encoding.

Owns: the supported formats (:data:`CODING_FORMAT`, :data:`SAMPLE_WIDTHS`), their check
(:func:`check_format`) and one-line errors (:class:`AudioFormatError`), the clip limits of
a format in full-scale units (:func:`clip_limits_fs`), :func:`decode` (bytes -> one
channel in full-scale units, clipped-sample count), :func:`encode` (the inverse, with
rounding and saturation: the virtual rig's microphone) and the frequency range a sample
rate covers (:func:`highest_covered_hz`, :func:`band_warning`).
May import: ``errors``, numpy, the standard library; no ROS, no MCAP, no subpackage.

Formats are those of ``audio_capture`` with ``format:=wave``: ``coding_format`` "wave"
and ``sample_format`` one of

* S16LE: 2 bytes, ``v / 2**15``; clipped at v = -2**15 or 2**15 - 1;
* S24LE: 3 bytes packed, little endian, ``v / 2**23``; clipped at -2**23 or 2**23 - 1;
* S32LE: 4 bytes, ``v / 2**31``; clipped at -2**31 or 2**31 - 1;
* F32LE: 4 bytes, the float itself; clipped when abs(x) >= 1 or not finite;

so full scale is [-1, 1) for the integer formats. Channels are interleaved (frame = one
sample of each channel); one channel (0-based) is taken. A chunk whose size is not a
multiple of the frame size (a partial trailing frame) raises :class:`AudioFormatError`:
the caller counts it as a bad chunk and drops it (its samples cannot be placed).
Non-finite F32 samples decode as 0.0 and count as clipped.
"""

import math

import numpy as np

from brake_squeal.errors import BrakeSquealError

__all__ = ["AudioFormatError", "CODING_FORMAT", "SAMPLE_WIDTHS", "ANTI_ALIAS_FRACTION",
           "check_format", "clip_limits_fs", "decode", "encode", "highest_covered_hz",
           "band_warning"]

#: The only coding format decoded (uncompressed PCM).
CODING_FORMAT = "wave"
#: Bytes per sample of each supported ``sample_format``.
SAMPLE_WIDTHS = {"S16LE": 2, "S24LE": 3, "S32LE": 4, "F32LE": 4}
#: Fraction of the sample rate up to which a typical codec's anti-alias (decimation) filter
#: is flat (sigma-delta ADCs: passband edge 0.45-0.4535 fs, stopband from ~0.55 fs).
ANTI_ALIAS_FRACTION = 0.45
_INT_BITS = {"S16LE": 16, "S24LE": 24, "S32LE": 32}
_INT_DTYPES = {"S16LE": "<i2", "S32LE": "<i4"}
_FORMATS_TEXT = "sample_format S16LE, S24LE, S32LE or F32LE"


class AudioFormatError(BrakeSquealError, ValueError):
    """Audio that cannot be decoded: a compressed or unknown format, bad channel layout or
    sample rate, or a chunk that is not a whole number of frames."""


def _check_sample_format(sample_format):
    if sample_format not in SAMPLE_WIDTHS:
        raise AudioFormatError(f"sample_format {sample_format!r} is not supported: run audio_capture "
                               f"with {_FORMATS_TEXT}")
    return SAMPLE_WIDTHS[sample_format]


def _check_channels(channels, channel):
    if isinstance(channels, bool) or not isinstance(channels, (int, np.integer)) or channels < 1:
        raise AudioFormatError(f"channels must be a whole number >= 1, got {channels!r}: run "
                               f"audio_capture with channels:=1 or more")
    if (isinstance(channel, bool) or not isinstance(channel, (int, np.integer))
            or not 0 <= channel < channels):
        raise AudioFormatError(f"channel {channel!r} out of range for {channels} channel(s): choose "
                               f"a channel from 0 to {channels - 1}")


def check_format(coding_format, sample_format, channels, sample_rate_hz, channel=0):
    """Check an ``AudioInfo`` (and the chosen channel); return the bytes per frame.

    Parameters
    ----------
    coding_format : str
        ``AudioInfo.coding_format``: "wave" (case-insensitive) is decoded; "mp3" and
        anything else raise.
    sample_format : str
        ``AudioInfo.sample_format``: S16LE, S24LE, S32LE or F32LE.
    channels : int
        ``AudioInfo.channels``, >= 1.
    sample_rate_hz : float
        ``AudioInfo.sample_rate`` [Hz], finite and > 0.
    channel : int
        The channel to decode, 0-based.

    Returns
    -------
    int
        Bytes per frame (``channels * width``).

    Raises
    ------
    AudioFormatError
        One line naming the fix, e.g. ``coding_format 'mp3' is compressed: run
        audio_capture with format:=wave (sample_format S16LE, S24LE, S32LE or F32LE)``.
    """
    if str(coding_format).lower() != CODING_FORMAT:
        what = "compressed" if str(coding_format).lower() == "mp3" else "not supported"
        raise AudioFormatError(f"coding_format {coding_format!r} is {what}: run audio_capture with "
                               f"format:=wave ({_FORMATS_TEXT})")
    width = _check_sample_format(sample_format)
    _check_channels(channels, channel)
    try:
        rate = float(sample_rate_hz)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0.0):
        raise AudioFormatError(f"sample_rate {sample_rate_hz!r} Hz is not a rate: run audio_capture "
                               f"with sample_rate:=48000 (or 44100, 96000)")
    return int(channels) * width


def clip_limits_fs(sample_format):
    """The format's extremes in full-scale units: a sample ``<= low`` or ``>= high`` is clipped.

    Parameters
    ----------
    sample_format : str

    Returns
    -------
    tuple of float
        ``(low, high)``: ``(-1, 1 - 2**-(bits - 1))`` for the integer formats (the
        values :func:`decode` gives for the most negative and most positive integer,
        exact in float64), ``(-1.0, 1.0)`` for F32LE.
    """
    _check_sample_format(sample_format)
    bits = _INT_BITS.get(sample_format)
    return (-1.0, 1.0) if bits is None else (-1.0, 1.0 - 2.0 ** -(bits - 1))


def _count_clipped(x, sample_format):
    low, high = clip_limits_fs(sample_format)
    return int(np.count_nonzero(x <= low) + np.count_nonzero(x >= high))


def decode(data, sample_format, channels=1, channel=0):
    """One channel of interleaved PCM as float64 in full-scale units, and its clipped count.

    Parameters
    ----------
    data : bytes-like
        ``AudioData.data`` (bytes, bytearray, memoryview, array.array('B'), uint8 array).
    sample_format : str
        S16LE, S24LE, S32LE or F32LE.
    channels : int
        Interleaved channels, >= 1.
    channel : int
        The channel to return, 0-based.

    Returns
    -------
    samples : ndarray, shape (n_frames,), float64
        Full-scale units (-1 .. 1).
    n_clipped : int
        Samples of that channel at the format's extremes (:func:`clip_limits_fs`; for
        F32LE also the non-finite ones, which decode as 0.0).

    Raises
    ------
    AudioFormatError
        An unsupported format, a bad channel, or a partial trailing frame (the byte
        count is not a multiple of ``channels * width``).
    """
    width = _check_sample_format(sample_format)
    _check_channels(channels, channel)
    raw = np.frombuffer(data, dtype=np.uint8)
    frame = channels * width
    if raw.size % frame:
        raise AudioFormatError(f"audio chunk of {raw.size} bytes is not a whole number of "
                               f"{frame}-byte frames ({channels} x {sample_format}): check the AudioInfo's "
                               f"channels and sample_format")
    if sample_format == "S24LE":
        b = raw.reshape(-1, channels, 3)[:, channel, :]
        word = np.zeros((b.shape[0], 4), dtype=np.uint8)
        word[:, 1:] = b                                    # 24 bits in the top of an int32
        x = (word.view("<i4")[:, 0] >> 8).astype(np.float64) * 2.0 ** -23
    elif sample_format == "F32LE":
        x = raw.view("<f4").reshape(-1, channels)[:, channel].astype(np.float64)
        bad = ~np.isfinite(x)
        n_bad = int(np.count_nonzero(bad))
        if n_bad:
            x[bad] = 0.0
        return x, n_bad + int(np.count_nonzero(np.abs(x) >= 1.0))
    else:
        v = raw.view(_INT_DTYPES[sample_format]).reshape(-1, channels)[:, channel]
        x = v.astype(np.float64) * 2.0 ** -(_INT_BITS[sample_format] - 1)
    return x, _count_clipped(x, sample_format)


def encode(samples_fs, sample_format):
    """PCM bytes of full-scale samples: rounded to the nearest step, saturated at full scale.

    Parameters
    ----------
    samples_fs : array_like, shape (n,) or (n, channels)
        Full-scale units; 2-D is interleaved row by row.
    sample_format : str
        S16LE, S24LE, S32LE or F32LE (F32LE is saturated to [-1, 1]).

    Returns
    -------
    data : bytes
    n_clipped : int
        Samples that end at the format's extremes (the count :func:`decode` gives back).
    """
    _check_sample_format(sample_format)
    x = np.nan_to_num(np.asarray(samples_fs, dtype=np.float64).ravel(), nan=0.0)
    if sample_format == "F32LE":
        y = np.clip(x, -1.0, 1.0).astype("<f4")
        return y.tobytes(), int(np.count_nonzero(np.abs(y) >= 1.0))
    bits = _INT_BITS[sample_format]
    top = 2 ** (bits - 1)
    v = np.clip(np.rint(x * top), -top, top - 1).astype(np.int64)
    n_clipped = int(np.count_nonzero(v == -top) + np.count_nonzero(v == top - 1))
    if sample_format == "S24LE":
        data = v.astype("<i4").view(np.uint8).reshape(-1, 4)[:, :3].tobytes()
    else:
        data = v.astype(_INT_DTYPES[sample_format]).tobytes()
    return data, n_clipped


def highest_covered_hz(sample_rate_hz):
    """The highest frequency a sample rate lets the detector see: the Nyquist frequency [Hz].

    The spectrum ends there. Two things read low below it, and neither is a property of
    the rate alone: a tone within the window's main lobe of Nyquist (3 bins, 24 Hz at
    the default 0.125 s frame) folds onto its mirror, and a codec's anti-alias filter is
    flat only to about :data:`ANTI_ALIAS_FRACTION` x the rate (:func:`band_warning`
    warns from there).

    Parameters
    ----------
    sample_rate_hz : float

    Returns
    -------
    float
        ``sample_rate_hz / 2``.
    """
    return 0.5 * float(sample_rate_hz)


def _khz(freq_hz):
    return f"{freq_hz / 1000.0:.4g} kHz"


def band_warning(sample_rate_hz, band_hz=(1250.0, 16000.0)):
    """A one-line WARN text when the squeal band's top lies above what the rate covers flat.

    Parameters
    ----------
    sample_rate_hz : float
    band_hz : tuple of float
        The squeal band ``(low, high)`` [Hz].

    Returns
    -------
    str or None
        None when ``band_hz[1] <= ANTI_ALIAS_FRACTION * sample_rate_hz``; else e.g.
        "sample rate 16000 Hz covers only up to 8 kHz (Nyquist; a codec is flat to about
        7.2 kHz) of the 1.25-16 kHz squeal band: run audio_capture with sample_rate:=48000".
    """
    rate = float(sample_rate_hz)
    if band_hz[1] <= ANTI_ALIAS_FRACTION * rate:
        return None
    nyq = highest_covered_hz(rate)
    band = f"{band_hz[0] / 1000.0:g}-{_khz(band_hz[1])} squeal band"
    flat = _khz(ANTI_ALIAS_FRACTION * rate)
    fix = "run audio_capture with sample_rate:=48000"
    if nyq < band_hz[1]:
        return (f"sample rate {rate:g} Hz covers only up to {_khz(nyq)} (Nyquist; a codec is flat "
                f"to about {flat}) of the {band}: {fix}")
    return (f"sample rate {rate:g} Hz: a codec is flat only to about {flat} (Nyquist {_khz(nyq)}), "
            f"below the top of the {band}: {fix}")

"""The rig's microphone as the node takes it: format, stream health and J2521 frames, no ROS.

Owns: :class:`MicrophoneInput` (the AudioInfo checked with :func:`brake_squeal.pcm.check_format`,
each AudioDataStamped chunk decoded, checked for gaps, lateness and clipping, and fed to the
one detector, :class:`brake_squeal.squeal_detector.Detector`), the stamp of a frame, and
:class:`MicrophoneStats` (the counts the "microphone" diagnostics read).
May import: the core (``pcm``, ``squeal_detector``), ``sim.cdr``; no ROS, no MCAP.

Stamps. An AudioDataStamped chunk is stamped with the time just after its last sample (the
end of the chunk; the convention of ``brake-squeal rig`` and of ``analyze --measured``), so
a chunk of ``n`` samples at rate ``fs`` covers ``[stamp - n / fs, stamp)``. A frame's stamp
is the end of its last sample, counted back from the stamp of the chunk that completed it,
so the audio clock never drifts from the stamps. A chunk that starts more than half a chunk
after the previous one ended is a gap (chunks were dropped: counted, the detector restarts
so no frame spans the gap); one that starts more than half a chunk before is out of order
(counted late, not analysed); one that arrives more than ``input_timeout`` after its stamp
is counted late and analysed.
"""

import math
from dataclasses import dataclass

import numpy as np

from brake_squeal import pcm
from brake_squeal.sim.cdr import CdrError, parse_audio_data_stamped, parse_audio_info
from brake_squeal.squeal_detector import Detector, DetectorConfig

__all__ = ["MicrophoneInput", "MicrophoneStats", "MicFrame"]


@dataclass(frozen=True)
class MicFrame:
    """One detector frame on the node clock.

    Attributes
    ----------
    stamp_ns : int
        End of the frame's last sample [ns].
    frame : Frame
        The detector's frame (levels, peak, bands, squeal, clipped).
    """

    stamp_ns: int
    frame: object


@dataclass(frozen=True)
class MicrophoneStats:
    """Counts of the microphone since start (what its diagnostics read).

    Attributes
    ----------
    topic, info_topic : str
    info : dict or None
        The last AudioInfo (channels, sample_rate, sample_format, bitrate, coding_format).
    format_error : str
        Why the stream cannot be analysed ("" when it can).
    rate_warning : str
        The sample rate cannot see the whole band ("" when it can).
    calibrated : bool
        ``mic_pa_per_full_scale`` was given.
    pa_per_full_scale : float
        [Pa] (1.0 when uncalibrated).
    chunks, samples : int
        Chunks and samples (of the analysed channel) taken.
    dropped, late, bad : int
        Chunks lost in gaps, chunks late or out of order, chunks that could not be decoded.
    clipped : int
        Samples at full scale.
    frames, squeal_frames : int
        Frames analysed, and of them those at or above the threshold.
    last_chunk_ns : int or None
        Node clock when the last chunk arrived [ns].
    last_level_dba, last_freq_hz : float
        The last frame's peak level [dB(A)] and frequency [Hz] (NaN before the first).
    """

    topic: str
    info_topic: str
    info: dict
    format_error: str
    rate_warning: str
    calibrated: bool
    pa_per_full_scale: float
    chunks: int
    samples: int
    dropped: int
    late: int
    bad: int
    clipped: int
    frames: int
    squeal_frames: int
    last_chunk_ns: object
    last_level_dba: float
    last_freq_hz: float


class MicrophoneInput:
    """The microphone stream (see the module docstring).

    Parameters
    ----------
    topic, info_topic : str
        Resolved names of the audio and info topics (diagnostics, reasons).
    config : NodeConfig
        ``mic_channel``, ``mic_pa_per_full_scale``, ``squeal_band_hz``,
        ``squeal_threshold_dba``, ``input_timeout``.
    """

    def __init__(self, topic, info_topic, config):
        self.topic, self.info_topic = topic, info_topic
        self.info = None
        self.format_error = f"no AudioInfo on {info_topic} yet"
        self.rate_warning = ""
        self.detector = None
        self.chunks = self.samples = self.dropped = self.late = self.bad = 0
        self.clipped = self.frames = self.squeal_frames = 0
        self.last_chunk_ns = None
        self.last_frame = None
        self._end_ns = None          # end of the last analysed chunk [ns]
        self.config = config
        self._settings = None

    # ------------------------------------------------------------ set-up
    def configure(self, config):
        """New settings (between chunks); the detector restarts when its own settings change."""
        self.config = config
        if self.info is not None and self._detector_settings(config) != self._settings:
            self._build_detector()

    @staticmethod
    def _detector_settings(config):
        return (int(config.mic_channel), float(config.mic_pa_per_full_scale),
                tuple(config.squeal_band_hz), float(config.squeal_threshold_dba),
                float(config.min_squeal_s))

    @property
    def calibrated(self):
        """bool: a full-scale pressure was given."""
        return self.config.mic_pa_per_full_scale > 0.0

    def _build_detector(self):
        info, config = self.info, self.config
        self._settings = self._detector_settings(config)
        self.detector = None
        try:
            pcm.check_format(info["coding_format"], info["sample_format"], info["channels"],
                             info["sample_rate"], config.mic_channel)
        except pcm.AudioFormatError as exc:
            self.format_error = str(exc)
            return
        self.format_error = ""
        rate = float(info["sample_rate"])
        self.rate_warning = pcm.band_warning(rate, tuple(config.squeal_band_hz)) or ""
        pa = config.mic_pa_per_full_scale
        self.detector = Detector(DetectorConfig(
            sample_rate_hz=rate, band_hz=tuple(config.squeal_band_hz),
            threshold_dba=config.squeal_threshold_dba, pa_per_full_scale=pa if pa > 0.0 else None,
            min_squeal_s=config.min_squeal_s,
            clip_limits_fs=pcm.clip_limits_fs(info["sample_format"])))
        self._restart()

    def _restart(self):
        if self.detector is not None:
            self.detector.reset()
        self._end_ns = None

    # ------------------------------------------------------------ taking
    def take_info(self, raw):
        """Take a serialized AudioInfo; the detector is (re)built when the format changed
        (audio_capture re-sends the same info every 5 s: nothing happens then)."""
        try:
            info = parse_audio_info(raw)
        except CdrError as exc:
            self.format_error = f"unreadable AudioInfo on {self.info_topic}: {exc}"
            self.detector, self.info = None, None
            return
        if info == self.info and self._settings == self._detector_settings(self.config):
            return
        self.info = info
        self._build_detector()

    def take_chunk(self, raw, now_ns):
        """Take a serialized AudioDataStamped; returns the frames it completed.

        Parameters
        ----------
        raw : bytes
        now_ns : int
            Node clock at arrival [ns].

        Returns
        -------
        list of MicFrame
        """
        self.chunks += 1
        self.last_chunk_ns = now_ns
        if self.detector is None:
            return []
        info = self.info
        try:
            stamp, data = parse_audio_data_stamped(raw)
            x, clipped = pcm.decode(data, info["sample_format"], info["channels"],
                                    self.config.mic_channel)
        except (*CdrError, pcm.AudioFormatError):
            self.bad += 1
            return []
        n = len(x)
        if n == 0:
            return []
        self.samples += n
        self.clipped += clipped
        rate = float(info["sample_rate"])
        chunk_ns = n * 1e9 / rate
        start = stamp - chunk_ns
        if now_ns - stamp > self.config.input_timeout * 1e9:
            self.late += 1
        if self._end_ns is not None:
            gap = start - self._end_ns
            if gap < -0.5 * chunk_ns:
                self.late += 1            # out of order or repeated: not analysed
                return []
            if gap > 0.5 * chunk_ns:
                self.dropped += max(1, int(round(gap / chunk_ns)))
                self._restart()
        self._end_ns = stamp
        frames = self.detector.feed(x)
        fed = self.detector.n_samples            # since the detector (re)started
        out = []
        for f in frames:
            ns = stamp - int(round((fed - f.end_index) * 1e9 / rate))
            out.append(MicFrame(ns, f))
            self.frames += 1
            self.squeal_frames += bool(f.squeal)
        if frames:
            self.last_frame = frames[-1]
        return out

    # ------------------------------------------------------------ state
    def age_s(self, now_ns):
        """Seconds since the last chunk arrived (inf before the first)."""
        return math.inf if self.last_chunk_ns is None else (now_ns - self.last_chunk_ns) * 1e-9

    def stats(self):
        """MicrophoneStats: the counts now."""
        f = self.last_frame
        calibrated = self.calibrated
        return MicrophoneStats(
            self.topic, self.info_topic, None if self.info is None else dict(self.info),
            self.format_error, self.rate_warning, calibrated,
            self.config.mic_pa_per_full_scale if calibrated else 1.0,
            self.chunks, self.samples, self.dropped, self.late, self.bad, self.clipped,
            self.frames, self.squeal_frames, self.last_chunk_ns,
            np.nan if f is None else float(f.level_dba), np.nan if f is None else float(f.peak_freq_hz))

"""A rig recording with a microphone, application by application: where the model agrees.

Owns: finding a recording's microphone, input, risk and temperature topics by type
(:func:`find_topics`), the time of an audio chunk (:data:`CHUNK_STAMP`), reading the
microphone into gap-free runs (:func:`read_measured`), the offline detection over a
whole recording (:func:`detect_recording`), the measured and predicted verdict of
one application, the measured side alone of every application (:func:`measured_applications`,
what ``calibrate`` learns from), the temperature of an application and the result of
``brake-squeal analyze --measured`` (:func:`analyze`).
May import: ``bag.reader``, ``bag.report``, ``bag.applications``, ``bag.resimulate``, ``bag.rig``,
``sim.cdr``, ``sim.config``, ``sim.topics``, the core (``agreement``, ``pcm``,
``squeal_detector``, ``noise_report``, ``params``, ``errors``); never rclpy, ``cli`` or ``ros``.

The rules (README "The measured brake"):

* **topics by type**: the microphone is the ``audio_common_msgs/msg/AudioDataStamped``
  topic, its format the ``AudioInfo`` one, the inputs the ``FluidPressure``
  (required: it cuts the applications) and ``JointState`` topics, the prediction
  the ``SquealRisk`` topic, the temperature the ``Temperature`` topic, under any
  namespace or remapping. Where a type has several topics, the one named as in the
  topic table under the microphone's namespace is taken, else the first by name.
* **the time of a chunk**: a chunk's header stamp is the time just after its last
  sample (the last sample's time + 1 / rate: the chunk's *end*), as the stamp of
  ``MeasuredNoise`` is the end of its frame; sample k of a chunk of n samples is at
  ``stamp - (n - k) / rate``. A chunk without a stamp (0) ends at its log time.
  The samples of consecutive chunks (in stamp order) are one contiguous run while
  each chunk starts within half its own length (:data:`GAP_FRACTION`) of where the
  previous ended, as the node counts gaps; a larger jump (lost chunks, a restart, a
  repeated chunk) starts a new run, so no detector frame spans a gap. Within a run
  the sample clock counts, anchored to the chunk stamps (no drift over long
  recordings).
* **measured squeal** of an application: the detector's frames whose centre lies
  within the application; squeal when frames flagged ``squeal`` cover at least the
  detector's ``min_squeal_s`` (one hop per flagged frame). Its level is the highest
  frame level over the application, its frequency that frame's peak frequency (the
  loudest *squealing* frame when it squeals), its mode the bank's mode whose predicted
  frequency matches (:func:`brake_squeal.agreement.match_mode`, only when it squeals).
* **predicted squeal**: the node's verdict over the application
  (:func:`brake_squeal.bag.applications.node_verdict` of the recording's SquealRisk
  topic, or of a re-simulation of the recorded inputs when it has none or parameters
  are given); its mode the squealing mode flagged longest; each mode's predicted
  frequency the median of its ``mode_freq_hz`` over the application.
* **temperature**: the mean of the temperature topic over the application, else the
  schedule's, else NaN.
* **settings**: the detector's band, threshold and ``min_squeal_s``, the mode matching
  tolerance, the channel and the calibration are the node's settings
  (:data:`SETTINGS`) as the recording carries them (metadata ``brake_squeal_params``;
  the node's defaults where it does not), overridden by a ``--params`` file's and by
  the options. **Calibration**: ``mic_pa_per_full_scale`` (0: none); uncalibrated,
  levels are re 1 Pa per full scale, and a warning says so.
"""

import dataclasses
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from brake_squeal import agreement, pcm
from brake_squeal import squeal_detector as D
from brake_squeal.bag import applications as A
from brake_squeal.bag import report
from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.bag.rig import RIG_METADATA
from brake_squeal.errors import ParameterError
from brake_squeal.params import read_ros_parameters
from brake_squeal.sim import cdr
from brake_squeal.sim.config import NodeConfig, coerce_value, parameters_from_record
from brake_squeal.sim.topics import TOPICS, key_of, namespace_of, resolve

__all__ = ["MIC_TYPE", "INFO_TYPE", "GAP_FRACTION", "CHUNK_STAMP", "SETTINGS", "RecordingTopics",
           "AudioRun", "AudioTrack", "FrameSeries", "MeasuredAnalysis", "find_topics",
           "measurement_settings", "read_measured", "detect_recording", "analyze",
           "measured_applications"]

MIC_TYPE = TOPICS["microphone"].type_name
INFO_TYPE = TOPICS["audio_info"].type_name
#: A chunk starting more than this fraction of its own length from where the previous one
#: ended starts a new run (the node's rule, :mod:`brake_squeal.sim.microphone`).
GAP_FRACTION = 0.5
#: The node settings of the measured side (:func:`measurement_settings`).
SETTINGS = ("mic_channel", "mic_pa_per_full_scale", "squeal_band_hz", "squeal_threshold_dba",
            "min_squeal_s", "match_tolerance_pct")
#: What an audio chunk's header stamp marks (see the module docstring).
CHUNK_STAMP = "end: the time of the chunk's last sample + 1 / sample_rate"
#: The roles :func:`find_topics` looks for: role -> (topic-table key, required).
_ROLES = {"microphone": ("microphone", True), "audio_info": ("audio_info", True),
          "pressure": ("pressure", True), "wheel": ("wheel", False), "risk": ("risk", False),
          "vibration": ("vibration", False), "temperature": ("temperature", False)}


@dataclass(frozen=True)
class RecordingTopics:
    """The topics of a recording by role (None: not recorded).

    Attributes
    ----------
    microphone, audio_info : str
    pressure, wheel, risk, vibration, temperature : str or None
    """

    microphone: str
    audio_info: str
    pressure: str = None
    wheel: str = None
    risk: str = None
    vibration: str = None
    temperature: str = None

    def run_topics(self):
        """The names :func:`brake_squeal.bag.report.load_run` reads (the recorded ones)."""
        return {k: getattr(self, k) for k in ("pressure", "wheel", "vibration", "risk")
                if getattr(self, k)}


def _pick(names, key, namespace):
    """The topic of one role among ``names`` (sorted) of its type (see the module docstring)."""
    if not names:
        return None
    want = resolve(key, namespace)
    if want in names:
        return want
    named = [n for n in names if key_of(n) == key]
    return (named or names)[0]


def find_topics(info, path="", inputs=True):
    """The recording's topics by type.

    Parameters
    ----------
    info : brake_squeal.bag.reader.BagInfo
    path : str
        For the messages.
    inputs : bool
        Require the pressure input (False: the microphone alone, a calibration).

    Returns
    -------
    RecordingTopics

    Raises
    ------
    BagReadError
        No microphone (AudioDataStamped), no AudioInfo, or (``inputs``) no pressure input.
    """
    by_type = {}
    for t in info.topics:
        by_type.setdefault(t.type_name, []).append(t.name)
    by_type = {k: sorted(v) for k, v in by_type.items()}
    mic = _pick(by_type.get(MIC_TYPE), "microphone", "")
    if mic is None:
        raise BagReadError(f"{path}: no microphone: no {MIC_TYPE} topic is recorded")
    ns = namespace_of(mic) if key_of(mic) == "microphone" else ""
    found = {role: _pick(by_type.get(TOPICS[key].type_name), key, ns)
             for role, (key, _req) in _ROLES.items()}
    if found["audio_info"] is None:
        raise BagReadError(f"{path}: the microphone's format is unknown: no {INFO_TYPE} topic "
                           "is recorded (audio_capture publishes it transient-local)")
    if inputs and found["pressure"] is None:
        raise BagReadError(f"{path}: no inputs: no {TOPICS['pressure'].type_name} topic is recorded "
                           "(the brake pressure cuts the recording into applications)")
    return RecordingTopics(**found)


def measurement_settings(info, params_file=None):
    """The node settings of the measured side a recording (and a parameter file) give.

    Parameters
    ----------
    info : brake_squeal.bag.reader.BagInfo
    params_file : str or os.PathLike, optional
        A ROS parameter YAML whose values override the recorded ones.

    Returns
    -------
    dict
        :data:`SETTINGS` (``mic_channel``, ``mic_pa_per_full_scale``, ``squeal_band_hz``,
        ``squeal_threshold_dba``, ``min_squeal_s``, ``match_tolerance_pct``): the node's
        defaults, then a virtual rig's microphone calibration (its metadata
        :data:`~brake_squeal.bag.rig.RIG_METADATA`), then the recording's
        ``brake_squeal_params``, then the file's.

    Raises
    ------
    BagReadError
        A recorded value that is not a number.
    """
    values = {k: getattr(NodeConfig(), k) for k in SETTINGS}
    rig = info.metadata.get(RIG_METADATA, {})
    if "mic_pa_per_full_scale" in rig:       # a virtual rig knows its microphone's full scale
        try:
            values["mic_pa_per_full_scale"] = float(rig["mic_pa_per_full_scale"])
        except ValueError:
            raise BagReadError(f"{RIG_METADATA}: mic_pa_per_full_scale is not a number: "
                               f"{rig['mic_pa_per_full_scale']!r}") from None
    try:
        recorded = parameters_from_record(info.metadata.get("brake_squeal_params", {}))
    except ParameterError as exc:
        raise BagReadError(f"recorded parameter: {exc}") from None
    values.update({k: recorded[k] for k in SETTINGS if k in recorded})
    if params_file is not None:
        given = read_ros_parameters(params_file)
        values.update({k: coerce_value(k, given[k]) for k in SETTINGS if k in given})
    return values


# ------------------------------------------------------------------ the microphone
@dataclass
class AudioRun:
    """Contiguous samples of one channel (no gap inside).

    Attributes
    ----------
    samples : ndarray, shape (n,)
        Full-scale units.
    chunk_ends : ndarray of int, shape (k,)
        Samples up to the end of each chunk (cumulative).
    chunk_end_s : ndarray, shape (k,)
        Each chunk's end (its stamp) [s from the recording's first message].
    rate_hz : float
    """

    samples: np.ndarray
    chunk_ends: np.ndarray
    chunk_end_s: np.ndarray
    rate_hz: float

    @property
    def start_s(self):
        """float: the time of the first sample [s]."""
        return float(self.chunk_end_s[0] - self.chunk_ends[0] / self.rate_hz)

    def time_at(self, index):
        """The instant just after ``index`` samples of the run (``index`` = the count of samples
        before it, so ``time_at(len(samples))`` is the run's end) [s]; array-like works."""
        i = np.asarray(index)
        j = np.minimum(np.searchsorted(self.chunk_ends, i, "left"), self.chunk_ends.size - 1)
        return self.chunk_end_s[j] - (self.chunk_ends[j] - i) / self.rate_hz


@dataclass
class AudioTrack:
    """The microphone of a recording.

    Attributes
    ----------
    topic : str
    sample_rate_hz : float
    channels : int
    sample_format : str
    channel : int
        The channel decoded (0-based).
    runs : list of AudioRun
        In time order.
    gaps : list of (float, float)
        (time [s], jump [s]) where a new run starts (a negative jump: a stamp went back).
    clipped : int
        Samples of the channel at the format's extremes.
    bad_chunks : int
        Chunks dropped (not a whole number of frames, or unparsable).
    """

    topic: str
    sample_rate_hz: float
    channels: int
    sample_format: str
    channel: int
    runs: list = field(default_factory=list)
    gaps: list = field(default_factory=list)
    clipped: int = 0
    bad_chunks: int = 0

    @property
    def samples_total(self):
        """int: samples over all runs."""
        return sum(r.samples.size for r in self.runs)


def _scan(bag, topics, t0_ns):
    """One pass over the measured topics: the first AudioInfo's payload (None: none), the
    chunks' (log time [ns], payload) and the temperature rows ((t [s], degC), by log time)."""
    info, chunks, temps = None, [], []
    wanted = [t for t in (topics.audio_info, topics.microphone, topics.temperature) if t]
    for m in bag.messages(wanted):
        if m.topic == topics.microphone:
            chunks.append((m.log_time_ns, m.data))
        elif m.topic == topics.audio_info:
            info = m.data if info is None else info
        else:
            try:
                temps.append(((m.log_time_ns - t0_ns) * 1e-9, cdr.parse_temperature(m.data)[1]))
            except cdr.CdrError:
                continue
    return info, chunks, np.array(temps, dtype=float).reshape(-1, 2)


def _chunks(raw_chunks, t0_ns, fmt, channel):
    """(samples, end [s]) of every decodable chunk in time order, clipped count, bad count."""
    chunks, clipped, bad = [], 0, 0
    for log_ns, raw in raw_chunks:
        try:
            stamp, data = cdr.parse_audio_data_stamped(raw)
            x, n_clip = pcm.decode(data, fmt["sample_format"], fmt["channels"], channel)
        except (pcm.AudioFormatError, *cdr.CdrError):
            bad += 1
            continue
        if x.size:
            end_ns = stamp if stamp else log_ns
            chunks.append((x, (end_ns - t0_ns) * 1e-9))
            clipped += n_clip
    chunks.sort(key=lambda c: c[1])
    return chunks, clipped, bad


def _runs(chunks, rate):
    """Chunks joined into gap-free runs (see the module docstring), and the gaps."""
    runs, gaps, cur, prev_end = [], [], [], None
    for x, end_s in chunks:
        start = end_s - x.size / rate
        if prev_end is not None and abs(start - prev_end) > GAP_FRACTION * x.size / rate:
            runs.append(cur)
            gaps.append((prev_end, start - prev_end))
            cur = []
        cur.append((x, end_s))
        prev_end = end_s
    if cur:
        runs.append(cur)
    out = []
    for run in runs:
        sizes = np.array([x.size for x, _ in run], dtype=np.int64)
        out.append(AudioRun(np.concatenate([x for x, _ in run]), np.cumsum(sizes),
                            np.array([e for _, e in run]), rate))
    return out, gaps


def read_measured(bag, topics, t0_ns, channel=0, path=""):
    """The microphone of a recording (one channel, in gap-free runs) and its temperatures.

    Parameters
    ----------
    bag : brake_squeal.bag.reader.Bag
    topics : RecordingTopics
    t0_ns : int
        The recording's start (times are s from it) [ns].
    channel : int
        The channel to decode (0-based).
    path : str
        For the messages.

    Returns
    -------
    track : AudioTrack
    temperatures : ndarray, shape (n, 2)
        (t [s] by log time, degC) of the temperature topic (empty without one).

    Raises
    ------
    BagReadError
        No (readable) AudioInfo message, or no decodable chunk.
    brake_squeal.pcm.AudioFormatError
        A format that cannot be decoded (mp3, an unknown sample format, a bad channel).
    """
    raw_info, raw_chunks, temps = _scan(bag, topics, t0_ns)
    if raw_info is None:
        raise BagReadError(f"{path}: the microphone's format is unknown: {topics.audio_info} "
                           "holds no AudioInfo")
    try:
        fmt = cdr.parse_audio_info(raw_info)
    except cdr.CdrError as exc:
        raise BagReadError(f"{path}: cannot parse the AudioInfo on {topics.audio_info}: {exc}") from None
    rate = float(fmt["sample_rate"])
    pcm.check_format(fmt["coding_format"], fmt["sample_format"], fmt["channels"], rate, channel)
    chunks, clipped, bad = _chunks(raw_chunks, t0_ns, fmt, channel)
    if not chunks:
        raise BagReadError(f"{path}: the microphone {topics.microphone} holds no audio"
                           + (f" ({bad} chunks could not be decoded)" if bad else ""))
    runs, gaps = _runs(chunks, rate)
    track = AudioTrack(topics.microphone, rate, int(fmt["channels"]), fmt["sample_format"], channel,
                       runs, gaps, clipped, bad)
    return track, temps


# ------------------------------------------------------------------ detection
@dataclass
class FrameSeries:
    """The detector's frames over a recording, in time order.

    Attributes
    ----------
    end_s : ndarray
        Each frame's end (the instant after its last sample) [s].
    level_dba, peak_freq_hz : ndarray
        The frame's level [dB(A)] and the frequency of its peak [Hz] (NaN: none).
    squeal, clipped : ndarray of bool
    frame_s, hop_s : float
        The detector's frame length and hop [s].
    """

    end_s: np.ndarray
    level_dba: np.ndarray
    peak_freq_hz: np.ndarray
    squeal: np.ndarray
    clipped: np.ndarray
    frame_s: float
    hop_s: float

    @property
    def centre_s(self):
        """ndarray: each frame's centre [s]."""
        return self.end_s - 0.5 * self.frame_s


def detect_recording(track, config, progress=None):
    """Run the squeal detector over every run of a microphone track.

    Parameters
    ----------
    track : AudioTrack
    config : brake_squeal.squeal_detector.DetectorConfig
        At the track's sample rate.
    progress : callable, optional
        Called with the fraction of samples done (0..1).

    Returns
    -------
    FrameSeries
    """
    parts, done, total = [], 0, max(track.samples_total, 1)
    for run in track.runs:                       # a new stream per run: no frame spans a gap
        det = D.Detector(config)
        for i in range(0, run.samples.size, D.DETECT_BLOCK_SAMPLES):
            f = det.feed_arrays(run.samples[i:i + D.DETECT_BLOCK_SAMPLES])
            if len(f):
                parts.append((run.time_at(f.end_index), f.level_dba, f.peak_freq_hz, f.squeal,
                              f.clipped))
            done += min(D.DETECT_BLOCK_SAMPLES, run.samples.size - i)
            if progress:
                progress(done / total)
    cols = [np.concatenate([p[k] for p in parts]) if parts else np.zeros(0, dtype)
            for k, dtype in enumerate((float, float, float, bool, bool))]
    rate = track.sample_rate_hz
    return FrameSeries(*cols, frame_s=config.frame_len / rate, hop_s=config.hop_len / rate)


def _measured_verdict(frames, a, b, min_squeal_s):
    """squeal, squeal_s, level_dba, freq_hz of the frames centred in [a, b)."""
    c = frames.centre_s
    sel = np.flatnonzero((c >= a) & (c < b))
    level = frames.level_dba[sel]
    squeal_s = D.squeal_time_s(c[sel], frames.squeal[sel], frames.hop_s, a, b)
    squeal = squeal_s >= min_squeal_s * (1.0 - 1e-9) and squeal_s > 0
    pool = sel[frames.squeal[sel]] if squeal else sel[np.isfinite(level)]
    if not pool.size:
        return {"squeal": False, "squeal_s": squeal_s, "level_dba": None, "freq_hz": None,
                "clipped": bool(np.any(frames.clipped[sel]))}
    k = pool[int(np.argmax(frames.level_dba[pool]))]
    freq = float(frames.peak_freq_hz[k])
    return {"squeal": squeal, "squeal_s": squeal_s, "level_dba": float(frames.level_dba[k]),
            "freq_hz": freq if math.isfinite(freq) else None,
            "clipped": bool(np.any(frames.clipped[sel]))}


# ------------------------------------------------------------------ the prediction
def _median_in(t, values, a, b):
    i0, i1 = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "left")
    v = np.asarray(values[i0:i1], dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return float(np.median(v)) if v.size else None


def _predicted_verdict(run, segment, min_squeal_s):
    """squeal, freq_hz, mode and the modes' predicted frequencies over one application."""
    v = A.node_verdict(run, segment, min_squeal_s)
    names = list(run.mode_names) or [report.SINGLE_MODE_NAME]
    t = run.risk["t"]
    freqs = {n: _median_in(t, run.risk_modes.get(n, {}).get("freq_hz", np.zeros(t.size)),
                           segment.start_s, segment.end_s) for n in names}
    flagged = [m for m in v["modes"] if m["squeal"]]
    mode = max(flagged, key=lambda m: m["squeal_s"])["name"] if flagged else ""
    if v["squeal"] and not mode and len(names) == 1:
        mode = names[0]
    return {"squeal": v["squeal"], "freq_hz": v["freq_hz"] if v["squeal"] else None, "mode": mode,
            "mode_freqs_hz": freqs}


def _shifted(run, offset_s):
    """``run`` with its times moved by ``offset_s`` [s] (a re-simulation in the original's time)."""
    def move(d):
        return {**d, "t": d["t"] + offset_s}
    return dataclasses.replace(
        run, risk=move(run.risk), vibration=move(run.vibration),
        pressure=run.pressure + [offset_s, 0.0] if run.pressure.size else run.pressure,
        wheel=run.wheel + [offset_s, 0.0] if run.wheel.size else run.wheel,
        duration_s=run.duration_s + offset_s, t0_ns=run.t0_ns - int(round(offset_s * 1e9)))


def _resimulated_run(path, params_file, progress):
    """The recording's inputs re-simulated (through a temporary file), in its own time base."""
    from brake_squeal.bag import resimulate as R
    with tempfile.TemporaryDirectory(prefix="brake_squeal_measured_") as tmp:
        out = Path(tmp) / "resimulated.mcap"
        R.resimulate(path, params_file, out, progress=progress)
        bag = Bag(out)
        by_type = {t.type_name: t.name for t in bag.info().topics}
        names = {k: by_type[TOPICS[k].type_name] for k in ("pressure", "wheel", "vibration", "risk")
                 if TOPICS[k].type_name in by_type}
        return report.load_run(out, names)


# ------------------------------------------------------------------ temperature
def _temperature(temps, segment, app):
    if temps.size:
        sel = (temps[:, 0] >= segment.start_s) & (temps[:, 0] < segment.end_s) & np.isfinite(temps[:, 1])
        if sel.any():
            return float(np.mean(temps[sel, 1]))
    if app is not None and math.isfinite(app.temperature):
        return float(app.temperature)
    return math.nan


# ------------------------------------------------------------------ the analysis
@dataclass
class MeasuredAnalysis:
    """The result of :func:`analyze`.

    Attributes
    ----------
    result : dict
        The ``--json`` object (see :func:`analyze`).
    track : AudioTrack
    frames : FrameSeries
    prediction : brake_squeal.bag.report.RunData
        The run the prediction came from (the recording, or its re-simulation moved
        into the recording's time).
    sections : list of str
        Per application its schedule section (``recorded`` without a schedule).
    warnings : list of str
    config : brake_squeal.squeal_detector.DetectorConfig
        The detector's settings.
    """

    result: dict
    track: AudioTrack
    frames: FrameSeries
    prediction: object
    sections: list
    warnings: list
    config: object = None


def _schedule_labels(segments, schedule, thr, warnings):
    """Per segment index its schedule application (or None), and the mismatch warnings."""
    if schedule is None:
        return {}
    mt = A.match_schedule(segments, list(schedule.applications), thr)
    warnings += [f"missing from the recording: {A.describe_application(a)}" for a in mt.missing]
    warnings += [f"not in schedule {schedule.name}: segment {s.index} at {s.describe()}"
                 for s in mt.extra]
    return {s.index: a for s, a in mt.pairs}


def _application(seg, pred, meas, temperature, tolerance_pct):
    """One entry of ``applications`` and its mode frequency error (None: not counted)."""
    names, freqs = list(pred["mode_freqs_hz"]), list(pred["mode_freqs_hz"].values())
    mode = agreement.match_mode(meas["freq_hz"], names, freqs, tolerance_pct) if meas["squeal"] else ""
    out = agreement.outcome(pred["squeal"], meas["squeal"])
    err = (agreement.frequency_error_pct(meas["freq_hz"], pred["mode_freqs_hz"][mode])
           if out == "hit" and mode else None)
    return {"index": seg.index, "start_s": seg.start_s, "end_s": seg.end_s,
            "speed_mps": seg.speed_from, "pressure_pa": seg.pressure, "temperature_c": temperature,
            "predicted_squeal": pred["squeal"], "predicted_freq_hz": pred["freq_hz"],
            "predicted_mode": pred["mode"], "measured_squeal": meas["squeal"],
            "measured_level_dba": meas["level_dba"], "measured_freq_hz": meas["freq_hz"],
            "measured_mode": mode, "outcome": out}, err


def _by_section(apps, sections):
    order = list(dict.fromkeys(sections))
    out = []
    for s in order:
        c = agreement.Confusion(a["outcome"] for a, sec in zip(apps, sections) if sec == s)
        out.append({"section": s, **c.as_dict(), "agreement_percent": c.agreement_percent})
    return out


def _calibration(settings, pa_per_full_scale, warnings):
    scale = pa_per_full_scale if pa_per_full_scale is not None else settings["mic_pa_per_full_scale"]
    if not scale or scale <= 0:
        warnings.append("the microphone is not calibrated: levels are dB(A) re 1 Pa per full scale "
                        "(give --mic-pa-per-full-scale, see brake-squeal mic-calibrate)")
        return None
    return float(scale)


def _measure(bag, topics, run, settings, channel, scale, path, progress, warnings):
    """The microphone track, the detector's frames over it, the detector's settings and the
    temperatures."""
    track, temps = read_measured(bag, topics, run.t0_ns,
                                 settings["mic_channel"] if channel is None else channel, path)
    band = tuple(settings["squeal_band_hz"])
    config = D.DetectorConfig(sample_rate_hz=track.sample_rate_hz, band_hz=band,
                              threshold_dba=settings["squeal_threshold_dba"], pa_per_full_scale=scale,
                              min_squeal_s=settings["min_squeal_s"],
                              clip_limits_fs=pcm.clip_limits_fs(track.sample_format))
    line = pcm.band_warning(track.sample_rate_hz, band)
    if line:
        warnings.append(line)
    return track, detect_recording(track, config, progress), config, temps


def _score(segments, prediction, frames, config, temps, labels, tolerance_pct):
    """The ``applications`` entries, the hits' mode frequency errors and the sections."""
    apps, errors, sections = [], [], []
    for seg in segments:
        app = labels.get(seg.index)
        entry, err = _application(seg, _predicted_verdict(prediction, seg, config.min_squeal_s),
                                  _measured_verdict(frames, seg.start_s, seg.end_s, config.min_squeal_s),
                                  _temperature(temps, seg, app), tolerance_pct)
        apps.append(entry)
        sections.append(app.section if app is not None else A.RECORDED_SECTION)
        if err is not None:
            errors.append(err)
    return apps, errors, sections


def _describe(track, frames, config):
    return {"microphone": {"topic": track.topic, "sample_rate_hz": track.sample_rate_hz,
                           "channels": track.channels, "sample_format": track.sample_format,
                           "channel": track.channel,
                           "duration_s": track.samples_total / track.sample_rate_hz,
                           "gaps": len(track.gaps), "clipped_samples": track.clipped,
                           "bad_chunks": track.bad_chunks},
            "detector": {"threshold_dba": config.threshold_dba, "band_hz": list(config.band_hz),
                         "frame_s": frames.frame_s, "hop_s": frames.hop_s,
                         "min_squeal_s": config.min_squeal_s},
            "chunk_stamp": CHUNK_STAMP}


def _prepare(path, params_file, pa_per_full_scale, threshold_pa):
    """The recording opened and cut into applications (no application: BagReadError)."""
    bag = Bag(path)
    info = bag.info()
    topics = find_topics(info, str(path))
    settings = measurement_settings(info, params_file)
    warnings = []
    scale = _calibration(settings, pa_per_full_scale, warnings)
    run = A.time_sorted(report.load_run(path, topics.run_topics()))
    segments, thr = A.find_segments(run, threshold_pa)
    if not segments:
        raise BagReadError(f"{path}: no brake application: the pressure on {topics.pressure} is "
                           f"never above {thr:g} Pa for {A.MIN_BLIP_S:g} s or longer")
    return bag, info, topics, settings, warnings, scale, run, segments, thr


def measured_applications(path, params_file=None, pa_per_full_scale=None, schedule=None,
                          channel=None, threshold_pa=None, progress=None):
    """The measured side of every application of a recording, without a prediction (what
    ``brake-squeal calibrate`` learns from).

    Parameters
    ----------
    path, params_file, pa_per_full_scale, schedule, channel, threshold_pa, progress
        As :func:`analyze`.

    Returns
    -------
    applications : list of dict
        ``recording, index, start_s, end_s, duration_s, kind, speed_from, speed_to``
        [m/s], ``pressure_pa``, ``temperature_c`` (NaN: none), ``measured_squeal``,
        ``measured_freq_hz``, ``measured_level_dba`` (None: none).
    warnings : list of str
    damage : object
        The recording's damage report (``BagInfo.damage``).

    Raises
    ------
    BagReadError
        No microphone, AudioInfo, pressure input or wheel speed, or no brake application.
    """
    bag, info, topics, settings, warnings, scale, run, segments, thr = _prepare(
        path, params_file, pa_per_full_scale, threshold_pa)
    if topics.wheel is None:
        raise BagReadError(f"{path}: no inputs: no wheel speed ({TOPICS['wheel'].type_name}) is "
                           "recorded (an application's sliding speed comes from it)")
    _track, frames, config, temps = _measure(bag, topics, run, settings, channel, scale, str(path),
                                             progress or (lambda f: None), warnings)
    labels = _schedule_labels(segments, schedule, thr, warnings)
    apps = []
    for seg in segments:
        meas = _measured_verdict(frames, seg.start_s, seg.end_s, config.min_squeal_s)
        apps.append({"recording": str(path), "index": seg.index, "start_s": seg.start_s,
                     "end_s": seg.end_s, "duration_s": seg.duration_s, "kind": seg.kind,
                     "speed_from": seg.speed_from, "speed_to": seg.speed_to,
                     "pressure_pa": seg.pressure,
                     "temperature_c": _temperature(temps, seg, labels.get(seg.index)),
                     "measured_squeal": bool(meas["squeal"]), "measured_freq_hz": meas["freq_hz"],
                     "measured_level_dba": meas["level_dba"]})
    return apps, warnings, info.damage


def analyze(path, params_file=None, pa_per_full_scale=None, schedule=None, channel=None,
            threshold_pa=None, tolerance_pct=None, progress=None):
    """Score a rig recording's measured squeal against the model, application by application.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP file or bag directory with a microphone and the inputs.
    params_file : str or os.PathLike, optional
        Parameters (ROS YAML or a bank file): predict by re-simulating the recorded
        inputs with them (else the recording's SquealRisk topic, re-simulating with
        the recorded parameters only when it has none); its measured-side settings
        override the recorded ones.
    pa_per_full_scale : float, optional
        Microphone calibration [Pa per full scale] (default: the settings').
    schedule : brake_squeal.schedule.Schedule, optional
        Labels the applications with sections and temperatures.
    channel : int, optional
        Microphone channel (0-based; default: the settings' ``mic_channel``).
    threshold_pa : float, optional
        Brake-on threshold (default: from the recording).
    tolerance_pct : float, optional
        Mode matching tolerance [%] (default: the settings' ``match_tolerance_pct``).
    progress : callable, optional
        Called with the fraction done (0..1).

    Returns
    -------
    MeasuredAnalysis
        ``result``: ``applications`` (one dict each: ``index, start_s, end_s,
        speed_mps, pressure_pa, temperature_c, predicted_squeal, predicted_freq_hz,
        predicted_mode, measured_squeal, measured_level_dba, measured_freq_hz,
        measured_mode, outcome``), ``confusion``, ``agreement_percent``,
        ``frequency_error_pct``, ``occurrence_percent`` (see
        :func:`brake_squeal.agreement.scorecard`), ``by_section``, ``calibrated``,
        ``mic_pa_per_full_scale``, ``source`` (``risk_topic`` or ``resimulated``),
        ``risk_topic``, ``params_file``, ``microphone`` (topic, format, channel,
        duration, gaps, clipped samples, bad chunks), ``detector`` (threshold,
        band, frame, hop, min_squeal_s), ``chunk_stamp``, ``tolerance_pct``,
        ``warnings``, ``damage``.

    Raises
    ------
    BagReadError
        No microphone, AudioInfo or pressure input, or no brake application.
    """
    report_progress = progress or (lambda f: None)
    bag, info, topics, settings, warnings, scale, run, segments, thr = _prepare(
        path, params_file, pa_per_full_scale, threshold_pa)
    tolerance_pct = settings["match_tolerance_pct"] if tolerance_pct is None else tolerance_pct
    resim = params_file is not None or topics.risk is None
    share = 0.5 if resim else 0.9
    track, frames, config, temps = _measure(bag, topics, run, settings, channel, scale, str(path),
                                            lambda f: report_progress(share * f), warnings)
    prediction = run
    if resim:
        sim = _resimulated_run(path, params_file, lambda f: report_progress(share + (1 - share) * f))
        prediction = A.time_sorted(_shifted(sim, (sim.t0_ns - run.t0_ns) * 1e-9))
    labels = _schedule_labels(segments, schedule, thr, warnings)
    apps, errors, sections = _score(segments, prediction, frames, config, temps, labels,
                                    tolerance_pct)
    report_progress(1.0)
    result = {"applications": apps, **agreement.scorecard(apps, errors),
              "by_section": _by_section(apps, sections), "calibrated": scale is not None,
              "mic_pa_per_full_scale": scale, "source": "resimulated" if resim else "risk_topic",
              "risk_topic": None if resim else topics.risk,
              "params_file": None if params_file is None else str(params_file),
              **_describe(track, frames, config), "tolerance_pct": tolerance_pct,
              "warnings": warnings, "damage": info.damage}
    return MeasuredAnalysis(result, track, frames, prediction, sections, warnings, config)

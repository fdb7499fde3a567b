"""Test helpers: rig recordings with a microphone, written by an independent writer (the
``mcap`` library's Writer, messages serialised by rosbags: the audio_common types registered
from their .msg text here, the others from cdrtools' typestore), with tones at known
levels and frequencies and independent acoustics (the IEC 61672-1 A-weighting in closed form).
"""

import math
from dataclasses import dataclass

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from cdrtools import encode

__all__ = ["AUDIO_MSGS", "App", "Writer", "a_weighting_db", "tone_amplitude_pa", "rig_recording",
           "calibrator_recording"]

#: audio_common_msgs (ROS 2), as their package defines them.
AUDIO_MSGS = {
    "audio_common_msgs/msg/AudioData": "uint8[] data\n",
    "audio_common_msgs/msg/AudioDataStamped": "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
    "audio_common_msgs/msg/AudioInfo": ("# Number of channels\nuint8 channels\n# Sampling rate [Hz]\n"
                                        "uint32 sample_rate\n# Audio format (e.g. S16LE)\nstring sample_format\n"
                                        "# Amount of audio data per second [bits/s]\nuint32 bitrate\n"
                                        "# Audio coding format (e.g. WAVE, MP3)\nstring coding_format\n"),
}
_STORE = []


def _audio_store():
    if not _STORE:
        ts = get_typestore(Stores.ROS2_JAZZY)
        for name, text in AUDIO_MSGS.items():
            ts.register(get_types_from_msg(text, name))
        _STORE.append(ts)
    return _STORE[0]


def _schema_text(type_name):
    """The ros2msg schema (dependencies appended), as rosbags generates it."""
    ts = _audio_store()
    if type_name.startswith("brake_squeal_msgs/"):
        from cdrtools import _store as project_store      # SquealRisk is registered there
        ts = project_store()
    return ts.generate_msgdef(type_name, ros_version=2)[0]


def _header(t_ns):
    return {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": "rig"}


def _audio_stamped(stamp_ns, data):
    ts = _audio_store()
    t = ts.types
    msg = t["audio_common_msgs/msg/AudioDataStamped"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
            sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="mic"),
        audio=t["audio_common_msgs/msg/AudioData"](data=np.frombuffer(data, dtype=np.uint8)))
    return bytes(ts.serialize_cdr(msg, "audio_common_msgs/msg/AudioDataStamped"))


def _audio_info(channels, rate, fmt, coding="wave"):
    ts = _audio_store()
    msg = ts.types["audio_common_msgs/msg/AudioInfo"](
        channels=channels, sample_rate=rate, sample_format=fmt, bitrate=rate * channels * 16,
        coding_format=coding)
    return bytes(ts.serialize_cdr(msg, "audio_common_msgs/msg/AudioInfo"))


class Writer:
    """A ROS 2 profile MCAP written with the ``mcap`` library alone."""

    def __init__(self, path, metadata=None):
        from mcap.writer import Writer as McapWriter
        self._fh = open(path, "wb")
        self._w = McapWriter(self._fh)
        self._w.start(profile="ros2", library="tests/mictools")
        for name, record in (metadata or {}).items():
            self._w.add_metadata(name, {k: str(v) for k, v in record.items()})
        self._schemas, self._channels = {}, {}

    def topic(self, name, type_name):
        if type_name not in self._schemas:
            self._schemas[type_name] = self._w.register_schema(
                type_name, "ros2msg", _schema_text(type_name).encode())
        self._channels[name] = self._w.register_channel(
            name, "cdr", self._schemas[type_name], {"offered_qos_profiles": ""})

    def write(self, topic, data, t_ns):
        self._w.add_message(self._channels[topic], log_time=t_ns, data=data, publish_time=t_ns)

    def close(self):
        self._w.finish()
        self._fh.close()


def a_weighting_db(f):
    """A(f) of IEC 61672-1 (closed form, 0 dB at 1 kHz) [dB]."""
    f2 = f * f
    ra = 12194.0 ** 2 * f2 * f2 / ((f2 + 20.6 ** 2) * math.sqrt((f2 + 107.7 ** 2) * (f2 + 737.9 ** 2))
                                   * (f2 + 12194.0 ** 2))
    return 20.0 * math.log10(ra) + 2.0


def tone_amplitude_pa(freq_hz, level_dba):
    """Amplitude [Pa] of a sine whose A-weighted level is ``level_dba``."""
    lp = level_dba - a_weighting_db(freq_hz)
    return math.sqrt(2.0) * 20e-6 * 10.0 ** (lp / 20.0)


@dataclass
class App:
    """One application of a test recording: speed [m/s], pressure [Pa], the mode the node
    predicts (None: no squeal), the microphone's tone (freq [Hz], level [dB(A)]) or None."""

    speed: float
    pressure: float
    predicted: str = None
    tone: tuple = None
    duration: float = 1.0


def _mic_signal(apps, times, rate, scale_pa, noise_pa, rng, lead_s, gap_s):
    """The microphone [full scale] over the recording: noise plus each application's tone
    (10 ms raised-cosine fades, 0.1 s in from each edge)."""
    n = int(round(times * rate))
    x = rng.standard_normal(n) * noise_pa
    t0 = lead_s
    for app in apps:
        if app.tone:
            f, level = app.tone
            a, b = int(round((t0 + 0.1) * rate)), int(round((t0 + app.duration - 0.1) * rate))
            k = np.arange(b - a)
            fade = np.minimum(1.0, np.minimum(k, k[::-1]) / (0.01 * rate))
            env = 0.5 - 0.5 * np.cos(np.pi * fade)
            x[a:b] += tone_amplitude_pa(f, level) * env * np.sin(2 * np.pi * f * (a + k) / rate)
        t0 += app.duration + gap_s
    return x / scale_pa


MODES = {"a": 7000.0, "b": 3000.0}


def rig_recording(path, apps, rate=48000, channels=2, mic_channel=1, chunk=1024, scale_pa=10.0,
                  noise_pa=2e-3, drop_after=None, drop_chunks=10, input_hz=200.0, risk=True,
                  temperature=None, namespace="", mic_topic=None, lead_s=0.3, gap_s=0.5, tail_s=0.3,
                  params=None, t0_ns=1_700_000_000 * 10**9, seed=3, jitter_s=1e-3):
    """A rig recording: inputs, (optionally) the node's SquealRisk, a temperature, a microphone.

    ``apps``: list of App. The node's risk (50 Hz) flags ``app.predicted`` while braking, per
    mode (:data:`MODES`: name -> predicted frequency). The microphone (``channels`` S16LE at
    ``rate``, the signal on ``mic_channel``, the others noise only) is cut into chunks of
    ``chunk`` frames stamped with their end (last sample + 1 / rate) plus a jitter up to
    ``jitter_s``, logged 2 ms later; ``drop_after``: drop ``drop_chunks`` chunks after that
    application (a gap). ``temperature``: callable(t [s]) -> degC for a Temperature topic.
    Returns the list of (start_s, end_s) of the applications [s from the first message].
    """
    rng = np.random.default_rng(seed)
    meta = {"brake_squeal_params": {"pad_radius": 0.1, "mode_names": "a,b", **(params or {})}}
    w = Writer(path, meta)
    ns = namespace.rstrip("/")
    topics = {"pressure": f"{ns}/brake/pressure", "wheel": f"{ns}/wheel/speed",
              "risk": f"{ns}/brake_squeal/risk", "temperature": f"{ns}/brake/temperature",
              "mic": mic_topic or f"{ns}/brake/microphone/audio_stamped",
              "info": f"{ns}/brake/microphone/audio_info"}
    w.topic(topics["info"], "audio_common_msgs/msg/AudioInfo")
    w.topic(topics["mic"], "audio_common_msgs/msg/AudioDataStamped")
    w.topic(topics["pressure"], "sensor_msgs/msg/FluidPressure")
    w.topic(topics["wheel"], "sensor_msgs/msg/JointState")
    if risk:
        w.topic(topics["risk"], "brake_squeal_msgs/msg/SquealRisk")
    if temperature:
        w.topic(topics["temperature"], "sensor_msgs/msg/Temperature")
    total = lead_s + sum(a.duration + gap_s for a in apps) - gap_s + tail_s
    spans, t = [], lead_s
    for a in apps:
        spans.append((t, t + a.duration))
        t += a.duration + gap_s
    msgs = [(t0_ns, topics["info"], _audio_info(channels, rate, "S16LE"))]
    msgs += _input_messages(apps, spans, total, input_hz, risk, temperature, topics, t0_ns)
    msgs += _mic_messages(apps, spans, total, rate, channels, mic_channel, chunk, scale_pa,
                          noise_pa, rng, lead_s, gap_s, drop_after, drop_chunks, jitter_s,
                          topics["mic"], t0_ns)
    msgs.sort(key=lambda m: m[0])
    for t_ns, topic, data in msgs:
        w.write(topic, data, t_ns)
    w.close()
    return spans


def _input_messages(apps, spans, total, input_hz, risk, temperature, topics, t0_ns):
    out = []
    n = int(total * input_hz)
    next_risk = 0.0
    for i in range(1, n):
        tt = i / input_hz
        t = t0_ns + int(round(tt * 1e9))
        k = next((j for j, (a, b) in enumerate(spans) if a <= tt < b), None)
        app = apps[k] if k is not None else None
        p = app.pressure if app else 0.0
        v = app.speed if app else 1.0
        out.append((t, topics["pressure"], encode("sensor_msgs/msg/FluidPressure",
                    {"header": _header(t), "fluid_pressure": p, "variance": 0.0})))
        out.append((t, topics["wheel"], encode("sensor_msgs/msg/JointState",
                    {"header": _header(t), "name": ["wheel"], "position": [], "velocity": [v / 0.1],
                     "effort": []})))
        if temperature and i % 20 == 0:
            out.append((t, topics["temperature"], encode("sensor_msgs/msg/Temperature",
                        {"header": _header(t), "temperature": float(temperature(tt)), "variance": 0.0})))
        if risk and tt >= next_risk:
            next_risk += 0.02
            sq = [bool(app and app.predicted == name) for name in MODES]
            top = app.predicted if app and app.predicted else "a"
            out.append((t, topics["risk"], encode("brake_squeal_msgs/msg/SquealRisk", {
                "header": _header(t), "squeal": any(sq), "level": 2 if any(sq) else 0,
                "max_real_part": 100.0 if any(sq) else -5.0, "min_damping_ratio": -0.002,
                "squeal_freq_hz": MODES[top], "hopf_margin": 0.0, "speed_margin": 0.0,
                "sliding_speed": v, "brake_force": p * 1e-4, "reason": "test",
                "mode_names": list(MODES), "mode_level": [2 if s else 0 for s in sq],
                "mode_squeal": sq, "mode_freq_hz": list(MODES.values()),
                "mode_max_real_part": [100.0 if s else -5.0 for s in sq],
                "mode_hopf_margin": [0.0, 0.0], "mode_critical_speed": [3.0, 3.0]})))
    return out


def _mic_messages(apps, spans, total, rate, channels, mic_channel, chunk, scale_pa, noise_pa, rng,
                  lead_s, gap_s, drop_after, drop_chunks, jitter_s, topic, t0_ns):
    x = _mic_signal(apps, total, rate, scale_pa, noise_pa, rng, lead_s, gap_s)
    frames = np.zeros((x.size, channels))
    frames[:, :] = (rng.standard_normal((x.size, channels)) * noise_pa / scale_pa)
    frames[:, mic_channel] = x
    out = []
    drop_from = None
    if drop_after is not None:
        drop_from = int((spans[drop_after][1] + 0.1) * rate) // chunk
    for c in range(x.size // chunk):
        if drop_from is not None and drop_from <= c < drop_from + drop_chunks:
            continue
        block = frames[c * chunk:(c + 1) * chunk]
        data = np.clip(np.rint(block * 32768.0), -32768, 32767).astype("<i2").tobytes()
        end_ns = t0_ns + int(round((c + 1) * chunk / rate * 1e9))
        stamp = end_ns + int(rng.uniform(-jitter_s, jitter_s) * 1e9)
        out.append((end_ns + 2_000_000, topic, _audio_stamped(stamp, data)))
    return out


def calibrator_recording(path, scale_pa, tone_db=94.0, tone_hz=1000.0, rate=48000, seconds=3.0,
                         t0_ns=1_700_000_000 * 10**9, inputs=False):
    """A calibrator on the microphone: a steady ``tone_db`` (unweighted SPL) sine at ``tone_hz``
    for ``seconds``, one S16LE channel, no inputs (unless ``inputs``)."""
    rng = np.random.default_rng(5)
    w = Writer(path)
    w.topic("/brake/microphone/audio_info", "audio_common_msgs/msg/AudioInfo")
    w.topic("/brake/microphone/audio_stamped", "audio_common_msgs/msg/AudioDataStamped")
    w.write("/brake/microphone/audio_info", _audio_info(1, rate, "S16LE"), t0_ns)
    n = int(seconds * rate)
    amp = math.sqrt(2.0) * 20e-6 * 10.0 ** (tone_db / 20.0)
    x = (amp * np.sin(2 * np.pi * tone_hz * np.arange(n) / rate) + 1e-3 * rng.standard_normal(n)) / scale_pa
    chunk = 1024
    for c in range(n // chunk):
        data = np.clip(np.rint(x[c * chunk:(c + 1) * chunk] * 32768.0), -32768, 32767).astype("<i2").tobytes()
        end_ns = t0_ns + int(round((c + 1) * chunk / rate * 1e9))
        w.write("/brake/microphone/audio_stamped", _audio_stamped(end_ns, data), end_ns)
    w.close()

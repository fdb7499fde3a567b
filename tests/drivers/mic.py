"""Microphone driver of tests/test_node_measured.py: plays an audio_capture-like stream (its
own rclpy publishers of audio_common_msgs) with the brake inputs, and records what the node
publishes on brake_squeal/measured and /diagnostics.

Command line::

    python tests/drivers/mic.py CFG_JSON

CFG_JSON: ``{"phases": [{"dur": s, "rate": Hz, "format": "S16LE", "coding": "wave",
"channels": n, "channel": i, "tone_hz": f or null, "tone_pa": Pa rms, "noise_pa": Pa rms,
"audio": bool, "speed": m/s, "pressure": Pa, "temperature": degC or null}, ...],
"pa_per_fs": Pa, "chunk": samples, "seed": n, "tail": s}``.
Each phase re-publishes the AudioInfo (latched, as audio_capture does) when its format
differs from the previous one's, then publishes chunks of ``chunk`` samples in real time
(stamped with the time just after their last sample), the tone on channel ``channel`` and
seeded white noise on every channel; ``audio: false`` publishes no audio (a stopped stream).
Pressure and wheel speed go out at 200 Hz, the temperature (when given) at 10 Hz.

Prints ``{"phases": [[start_ns, end_ns], ...] (node-clock stamps of each phase's audio),
"measured": [{stamp, squeal, level, freq, overall, calibrated, clipped, bands, band_levels,
mode, predicted, predicted_freq, t}], "diag": [{t, stamp, status}]}``.
"""

import json
import math
import sys
import time

import numpy as np
from audio_common_msgs.msg import AudioDataStamped, AudioInfo
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState, Temperature

from brake_squeal.ros.util import wait_for_subscribers
from brake_squeal.sim.cdr import pack_audio_data_stamped, pack_audio_info, pack_fluid_pressure, \
    pack_joint_state, pack_temperature
from brake_squeal_msgs.msg import MeasuredNoise

import common

_WIDTH = {"S16LE": 2, "S24LE": 3, "S32LE": 4, "F32LE": 4}


def encode(x, fmt):
    """Interleaved float samples (full scale 1.0) as PCM bytes of ``fmt`` (an independent
    encoder: numpy, saturated)."""
    x = np.clip(x, -1.0, 1.0)
    if fmt == "F32LE":
        return x.astype("<f4").tobytes()
    if fmt == "S16LE":
        return np.clip(np.round(x * 32768.0), -32768, 32767).astype("<i2").tobytes()
    if fmt == "S32LE":
        return np.clip(np.round(x * 2147483648.0), -2147483648, 2147483647).astype("<i4").tobytes()
    v = np.clip(np.round(x * 8388608.0), -8388608, 8388607).astype("<i4")
    return v.view(np.uint8).reshape(-1, 4)[:, :3].tobytes()


def main():
    cfg = json.loads(sys.argv[1])
    node = common.start("mic_driver")
    rng = np.random.default_rng(cfg.get("seed", 1))
    pa_per_fs, chunk = float(cfg.get("pa_per_fs", 20.0)), int(cfg.get("chunk", 1024))
    latched = common.LATCHED
    pub_audio = node.create_publisher(AudioDataStamped, "brake/microphone/audio_stamped", 10)
    pub_info = node.create_publisher(AudioInfo, "brake/microphone/audio_info", latched)
    pub_p = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
    pub_w = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
    pub_t = node.create_publisher(Temperature, "brake/temperature", qos_profile_sensor_data)
    inbox = common.Inbox(node, [("measured", MeasuredNoise, "brake_squeal/measured", common.depth(2000)),
                                ("diag", DiagnosticArray, "/diagnostics", common.depth(100))])
    wait_for_subscribers((pub_audio, pub_p), 1, 30.0)
    clock = node.get_clock()
    t0 = time.monotonic()
    out = {"phases": [], "measured": [], "diag": []}

    def collect():
        for key, msg in inbox.take():
            t = time.monotonic() - t0
            if key == "measured":
                out["measured"].append(dict(
                    t=t, stamp=common.stamp_ns(msg), squeal=msg.squeal, level=msg.level_dba,
                    freq=msg.peak_freq_hz, overall=msg.overall_dba, calibrated=msg.calibrated,
                    clipped=msg.clipped, bands=list(msg.band_center_hz),
                    band_levels=list(msg.band_level_dba), mode=msg.mode_name,
                    predicted=msg.predicted_squeal, predicted_freq=msg.predicted_freq_hz))
            else:
                out["diag"].append(dict(t=t, stamp=common.stamp_ns(msg),
                                        status=common.diag_status(msg)))

    info_key = None
    for ph in cfg["phases"]:
        rate, fmt = int(ph.get("rate", 48000)), ph.get("format", "S16LE")
        coding, nch = ph.get("coding", "wave"), int(ph.get("channels", 1))
        key = (rate, fmt, coding, nch)
        if key != info_key and ph.get("audio", True):
            pub_info.publish(AudioInfo(channels=nch, sample_rate=rate, sample_format=fmt,
                                       bitrate=rate * 8 * _WIDTH.get(fmt, 2) * nch,
                                       coding_format=coding))
            info_key = key
            time.sleep(0.2)            # the info goes first (as audio_capture's does)
        n_total = int(round(ph["dur"] * rate))
        start_wall = time.monotonic()
        start_ns = clock.now().nanoseconds
        sent, next_input = 0, 0.0
        phase_stamps = [None, None]
        while sent < n_total:
            el = time.monotonic() - start_wall
            if el >= next_input:          # inputs at 200 Hz, temperature at 10 Hz
                ns = clock.now().nanoseconds
                sec, nsec = divmod(ns, 1_000_000_000)
                pub_p.publish(pack_fluid_pressure(sec, nsec, float(ph.get("pressure", 1e6))))
                pub_w.publish(pack_joint_state(sec, nsec, "wheel", float(ph.get("speed", 5.0)) / 0.1))
                if ph.get("temperature") is not None and int(next_input * 200) % 20 == 0:
                    pub_t.publish(pack_temperature(sec, nsec, float(ph["temperature"])))
                next_input += 0.005
            due = min(n_total, int(el * rate))
            if ph.get("audio", True) and due - sent >= chunk or (due == n_total and sent < n_total
                                                               and ph.get("audio", True)):
                n = min(chunk, n_total - sent)
                idx = np.arange(sent, sent + n) / rate
                x = rng.standard_normal((n, nch)) * (float(ph.get("noise_pa", 0.0)) / pa_per_fs)
                if ph.get("tone_hz"):
                    amp = math.sqrt(2.0) * float(ph["tone_pa"]) / pa_per_fs
                    x[:, int(ph.get("channel", 0))] += amp * np.sin(2 * math.pi * ph["tone_hz"] * idx)
                sent += n
                stamp = start_ns + int(round(sent * 1e9 / rate))    # just after the last sample
                sec, nsec = divmod(stamp, 1_000_000_000)
                pub_audio.publish(pack_audio_data_stamped(sec, nsec, encode(x.ravel(), fmt)))
                phase_stamps[0] = phase_stamps[0] or start_ns
                phase_stamps[1] = stamp
            elif not ph.get("audio", True):
                sent = due
            collect()
            time.sleep(0.002)
        out["phases"].append([start_ns, start_ns + int(round(n_total * 1e9 / rate))])
    end = time.monotonic() + float(cfg.get("tail", 0.5))
    while time.monotonic() < end:
        collect()
        time.sleep(0.01)
    common.finish(node, out)


if __name__ == "__main__":
    main()

"""The node's measured side without ROS: the microphone stream (sim.microphone), the live
scorecard (sim.scorecard), the brake temperature (sim.inputs.TemperatureInput) and their
statuses (sim.health).

Stamps are exact integers here (ns); levels are compared with the tolerances the detector's
own tests justify (tests/test_squeal_detector.py): +-0.1 dB for a clean tone."""

import math

import numpy as np
import pytest

from brake_squeal import pcm
from brake_squeal.sim import health
from brake_squeal.sim.cdr import pack_audio_data_stamped, pack_audio_info, pack_temperature
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.inputs import TemperatureInput
from brake_squeal.sim.messages import RiskReport
from brake_squeal.sim.microphone import MicrophoneInput
from brake_squeal.sim.scorecard import LiveScorecard, PredictionTrack

RATE = 48000
CHUNK = 1024
T0 = 5_000_000_000


def _tone(n, start, level_pa=0.2, f=2000.0, pa_fs=20.0):
    t = (start + np.arange(n)) / RATE
    return math.sqrt(2) * level_pa / pa_fs * np.sin(2 * math.pi * f * t)


def _chunks(mic, x, t0=T0, chunk=CHUNK, skip=(), now_delay_ns=1_000_000):
    frames = []
    for k, a in enumerate(range(0, len(x), chunk)):
        part = x[a:a + chunk]
        end = t0 + int(round((a + len(part)) * 1e9 / RATE))
        if k in skip:
            continue
        data, _ = pcm.encode(part, "S16LE")
        sec, nsec = divmod(end, 1_000_000_000)
        frames += mic.take_chunk(pack_audio_data_stamped(sec, nsec, data), end + now_delay_ns)
    return frames


def _mic(**cfg):
    config = NodeConfig(mic_pa_per_full_scale=20.0, **cfg)
    mic = MicrophoneInput("/brake/microphone/audio_stamped", "/brake/microphone/audio_info", config)
    mic.take_info(pack_audio_info(1, RATE, "S16LE", RATE * 16, "wave"))
    return mic, config


def test_frames_are_stamped_at_their_end_and_levels_are_the_detectors():
    mic, _ = _mic()
    x = _tone(RATE, 0)
    frames = _chunks(mic, x)
    assert len(frames) == mic.frames >= 20
    n_frame, hop = round(0.125 * RATE), round(0.04 * RATE)
    for k, mf in enumerate(frames):
        end = n_frame + k * hop                           # samples after the frame's last
        assert mf.stamp_ns == pytest.approx(T0 + end * 1e9 / RATE, abs=1)
    level = 20 * math.log10(0.2 / 20e-6) + 1.2            # 2 kHz: A = +1.2 dB (IEC table)
    assert all(mf.frame.level_dba == pytest.approx(level, abs=0.1) for mf in frames)
    st = mic.stats()
    assert (st.chunks, st.dropped, st.late, st.bad, st.clipped) == (math.ceil(RATE / CHUNK), 0, 0, 0, 0)


def test_gaps_restart_the_detector_and_late_chunks_are_counted():
    mic, _ = _mic()
    x = _tone(2 * RATE, 0)
    frames = _chunks(mic, x, skip={10, 11})
    assert mic.dropped == 2
    stamps = [mf.stamp_ns for mf in frames]
    gap_start = T0 + 10 * CHUNK * 1e9 / RATE
    gap_end = T0 + 12 * CHUNK * 1e9 / RATE
    # no frame spans the gap: each lies wholly before it or wholly after it
    assert all(s <= gap_start + 1 or s - 0.125e9 >= gap_end - 1 for s in stamps)
    # a repeated chunk (out of order) is late and not analysed; one arriving after the
    # input timeout is late and analysed
    before = mic.frames
    _chunks(mic, x[:CHUNK], t0=T0)
    assert mic.late == 1 and mic.frames == before
    x2 = _tone(CHUNK, 0)
    end = T0 + int(round(2 * RATE * 1e9 / RATE)) + int(round(CHUNK * 1e9 / RATE))
    data, _ = pcm.encode(x2, "S16LE")
    mic.take_chunk(pack_audio_data_stamped(*divmod(end, 1_000_000_000), data), end + 2_000_000_000)
    assert mic.late == 2


def test_formats_errors_and_statuses():
    config = NodeConfig()
    mic = MicrophoneInput("/a", "/i", config)
    st = health.microphone_status(mic.stats(), mic.stats(), T0, config)
    assert st.level == health.STALE and "no audio" in st.message
    mic.take_info(pack_audio_info(1, 16000, "S16LE", 256000, "mp3"))
    x, _ = pcm.encode(np.zeros(CHUNK), "S16LE")
    assert mic.take_chunk(pack_audio_data_stamped(5, 0, x), T0) == []
    st = health.microphone_status(mic.stats(), mic.stats(), T0, config)
    assert st.level == health.ERROR and "format:=wave" in st.message
    mic.take_info(pack_audio_info(1, 16000, "S16LE", 256000, "wave"))
    mic.take_chunk(pack_audio_data_stamped(5, 0, x), T0)
    st = health.microphone_status(mic.stats(), mic.stats(), T0, config)
    assert st.level == health.WARN and "8 kHz" in st.message and "uncalibrated" in st.message
    mic.take_chunk(pack_audio_data_stamped(5, 0, x[:-1]), T0)      # half a sample: undecodable
    prev = mic.stats()
    assert prev.bad == 1
    st = health.microphone_status(mic.stats(), mic.stats(), T0 + 10**9, config)
    assert st.level == health.STALE and "stopped" in st.message
    mic.take_info(pack_audio_info(2, 48000, "S16LE", 0, "wave"))
    mic.configure(config.replace(mic_channel=2))
    assert "mic_channel" in mic.format_error or "channel" in mic.format_error


def _report(t_s, speed, force, squeal, freq=7000.0):
    return RiskReport(int(t_s * 1e9), squeal, 2 if squeal else 0, 0.0, 0.0, freq, 0.0, 0.0,
                      speed, force, "", ("m",), (0,), (squeal,), (freq,), (0.0,), (0.0,), (0.0,))


class _F:
    def __init__(self, level, f=7000.0, squeal=None):
        self.level_dba, self.peak_freq_hz = level, f
        self.squeal = level >= 70.0 if squeal is None else squeal


def test_live_scorecard_outcomes_per_application():
    config = NodeConfig()
    card, track = LiveScorecard(), PredictionTrack()
    # four applications of 1 s with 0.5 s gaps: predicted x measured = each combination
    plan = [(True, True, "hit"), (False, True, "miss"), (True, False, "false_alarm"),
            (False, False, "silent")]
    t = 0.0
    for pred, meas, _o in plan:
        for k in range(50):                      # reports at 50 Hz while braking
            rep = _report(t + k * 0.02, 2.0, 100.0, pred)
            track.push(rep)
            card.on_report(rep, config)
        for k in range(10):                      # released
            rep = _report(t + 1.0 + k * 0.05, 2.0, 0.0, False)
            track.push(rep)
            card.on_report(rep, config)
        for k in range(37):                      # frames every 0.04 s
            ts = t + 0.1 + k * 0.04
            card.on_frame(int(ts * 1e9), _F(80.0 if meas and ts < t + 1.0 else 50.0), 0.04,
                          ("m",), (7000.0,), 3.0, 0.05)
        t += 1.5
    card.on_frame(int((t + 0.5) * 1e9), _F(40.0), 0.04)
    assert card.counts == {"hit": 1, "miss": 1, "false_alarm": 1, "silent": 1, "unmeasured": 0}
    assert card.agreement_percent == pytest.approx(50.0)
    assert card.last.outcome == "silent"
    assert track.at(int(0.5e9)).squeal is True and track.at(int(1.6e9)).squeal is False
    assert track.at(-1) is None
    st = health.agreement_status(card, True)
    assert st.level == health.WARN and "50 % agree over 4" in st.message


def test_scorecard_blips_and_unmeasured():
    config = NodeConfig()
    card = LiveScorecard()
    for t, force in ((0.0, 100.0), (0.05, 0.0), (1.0, 100.0), (2.0, 0.0)):
        card.on_report(_report(t, 2.0, force, False), config)
    assert card.blips == 1 and len(card.pending) == 1
    card.expire(int(3.0e9))
    assert card.counts["unmeasured"] == 0
    card.expire(int(4.5e9))
    assert card.counts["unmeasured"] == 1 and card.scored == 0
    assert math.isnan(card.agreement_percent)


def test_temperature_input_and_status():
    config = NodeConfig(mu_s_temperature_c=(50.0, 300.0), mu_s_table=(0.42, 0.50),
                        temperature_timeout=1.0)
    track = TemperatureInput("/brake/temperature")
    assert track.temperature_c(config) == 20.0
    assert track.take(pack_temperature(1, 0, 175.0), 10**9, config)
    assert not track.take(pack_temperature(2, 0, math.nan), 2 * 10**9, config)
    assert not track.take(pack_temperature(3, 0, 5000.0), 3 * 10**9, config)
    assert track.temperature_c(config) == 175.0
    mu = config.temperature_table.mu_s_at(175.0, 0.4625)
    assert mu == pytest.approx(0.46)
    st = health.temperature_status(track, int(1.5e9), config, mu)
    assert st.level == health.OK and "175.0 degC" in st.message and "0.46" in st.message
    assert dict(st.values)["rejected"] == "2"
    st = health.temperature_status(track, int(5e9), config, mu)
    assert st.level == health.WARN and "STALE" in st.message and "175" in st.message

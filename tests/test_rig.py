"""The virtual rig (``brake-squeal rig``): its messages, its truth, its recording, live.

The truth is a bank of two damped modes (tests/banktools.py: 5.07 kHz with its critical
speed at 3.63 m/s, 7.17 kHz at 2.44 m/s; c1 = c2 = 50 N s/m, so the growth rate falls from
> +60 1/s to < -15 1/s across each boundary), played over drags both sides of the bank's
critical speed (the highest mode's). The recording is read back with the ``mcap`` library
and ``rosbags`` (types from the schemas in the file) and its microphone put through the
J2521 detector (``squeal_detector``). The live tests run the rig over DDS on loopback:
against tests/drivers/rig_listener.py (ROS_DOMAIN_ID 227), and beside the node, whose
recording ``analyze --measured`` scores (228).
"""

import json
import math
import signal
import subprocess
import sys

import numpy as np
import pytest

from brake_squeal import assessment, signals, transient
from brake_squeal.bank import save_bank
from brake_squeal.params import ModelParams
from brake_squeal.schedule import parse_schedule
from brake_squeal.sim.cdr import parse_audio_data_stamped, parse_fluid_pressure, parse_joint_state
from brake_squeal.sim.rig import RigSettings, VirtualRig

import rostools
from banktools import make_bank

FS = 48000
N = 1024
PA_PER_FS = 20.0
DOMAIN = 227
#: The truth: (name, stiffness scale, Hopf point mu0) as banktools, damped.
MODES = (("low", 0.5, 0.37), ("high", 1.0, 0.40))
DRAG_S, GAP_S = 1.0, 0.5


def _truth():
    return make_bank(MODES, base=ModelParams(c1=50.0, c2=50.0))


def _critical(bank):
    """Each mode's critical speed at 100 N [m/s] (the production assessment)."""
    return [assessment.critical_speed(p, 100.0) for p in bank.modes]


def _speeds(bank):
    """Drags: below both modes' critical speeds, between them (twice), above both (twice)."""
    lo, hi = sorted(_critical(bank))
    return [0.6 * lo, 0.5 * (lo + hi), 0.93 * hi, 1.15 * hi, 1.35 * hi]


def _schedule(speeds, duration=DRAG_S, extra=()):
    return parse_schedule({"name": "rig_test", "sections": [
        {"name": "drag", "kind": "drag", "speed": list(speeds), "pressure": 1.0e6,
         "duration": duration}, *extra]})


def _audio(msgs):
    """The microphone's samples [full scale] and the chunk stamps [ns]."""
    chunks = [parse_audio_data_stamped(d) for k, _s, d in msgs if k == "microphone"]
    data = b"".join(bytes(c[1]) for c in chunks)
    return np.frombuffer(data, "<i2") / 32768.0, [c[0] for c in chunks]


# ------------------------------------------------------------------ the messages
def test_same_seed_same_bytes_however_it_is_stepped():
    sched = _schedule([2.0, 5.0], duration=0.4)
    settings = RigSettings(seed=7, gap_s=0.3)
    one = VirtualRig(_truth(), sched, settings, start_ns=10**18).step(2**62)
    rig = VirtualRig(_truth(), sched, settings, start_ns=10**18)
    steps, t = [], 10**18
    rng = np.random.default_rng(0)
    while not rig.done:
        t += int(rng.integers(1, 80_000_000))
        steps += rig.step(t)
    assert steps == one and len(one) > 2000
    other = VirtualRig(_truth(), sched, RigSettings(seed=8, gap_s=0.3), start_ns=10**18).step(2**62)
    same = [m for m in one if m[0] != "microphone"]
    assert [m for m in other if m[0] != "microphone"] == same
    assert _audio(other)[0].tolist() != _audio(one)[0].tolist()


def test_streams_rates_stamps_and_values():
    truth = _truth()
    temps = {"name": "hot", "kind": "decel", "speed_from": 3.0, "speed_to": 1.0,
             "pressure": 2.0e6, "temperature": 80.0, "duration": 0.5}
    sched = _schedule([2.0], duration=0.5, extra=[temps])
    t0 = 1_700_000_000 * 10**9
    rig = VirtualRig(truth, sched, RigSettings(gap_s=0.25, info_period_s=0.5), start_ns=t0)
    msgs = rig.step(2**62)
    assert [m[1] for m in msgs] == sorted(m[1] for m in msgs)          # stamp order
    assert rig.duration_s == pytest.approx(1.5) and rig.done
    by = {k: [m for m in msgs if m[0] == k] for k in rig.counts}
    assert {k: len(v) for k, v in by.items()} == rig.counts
    # pressure and wheel at 1 kHz from t = 0, the application's pressure while applied
    stamps = [m[1] for m in by["pressure"]]
    assert stamps == [t0 + k * 10**6 for k in range(1501)] == [m[1] for m in by["wheel"]]
    p = np.array([parse_fluid_pressure(m[2])[1] for m in by["pressure"]])
    v = np.array([parse_joint_state(m[2], True)[2][0] for m in by["wheel"]]) * 0.1
    assert (p[:500] == 1e6).all() and (p[500:750] == 0).all() and (p[750:1250] == 2e6).all()
    assert v[:500] == pytest.approx(2.0) and v[750] == pytest.approx(3.0)
    assert v[1249] == pytest.approx(1.0, abs=0.01) and v[625] == pytest.approx(2.5)   # gap ramp
    # temperature only where the schedule gives one (the gap ramps to it, then it holds)
    temp_stamps = [m[1] for m in by["temperature"]]
    assert temp_stamps == [t0 + k * 100_000_000 for k in range(5, 16)]
    # AudioInfo at 0 and every info_period_s; chunks end-stamped and contiguous
    assert [m[1] for m in by["audio_info"]] == [t0 + k * 500_000_000 for k in range(4)]
    x, chunk_stamps = _audio(msgs)
    assert x.size == N * len(chunk_stamps) >= 1.5 * FS
    assert chunk_stamps == [t0 + ((c + 1) * N * 10**9 + FS // 2) // FS for c in range(len(chunk_stamps))]


def test_bad_settings_name_the_option(cli):
    for argv, match in ((["--audio-rate", "100"], "--audio-rate must be >= 8000"),
                        (["--gap", "0.01"], "--gap must be >= 0.2"),
                        (["--mic-pa-per-full-scale", "0"], "--mic-pa-per-full-scale must be > 0"),
                        (["--loop"], "--loop and --ros-args go with --live"),
                        (["--truth", "/no/such.yaml"], "no/such.yaml")):
        code, out, err = cli("rig", "--record", "/tmp/never_written.mcap", *argv)
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1 and not out, err
    code, _, err = cli("rig", "--schedule", "j2521")
    assert code == 2 and "one of the arguments --record --live is required" in err


# ------------------------------------------------------------------ the recording
@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The two-mode truth over the drags of :func:`_speeds`, recorded by the CLI."""
    from brake_squeal.cli import main
    d = tmp_path_factory.mktemp("rig")
    truth, sched = d / "truth.yaml", d / "schedule.yaml"
    bank = _truth()
    save_bank(truth, bank, header="rig test truth")
    speeds = _speeds(bank)
    sched.write_text(json.dumps({"name": "rig_test", "sections": [
        {"name": "drag", "kind": "drag", "speed": speeds, "pressure": 1.0e6, "duration": DRAG_S}]}))
    out = d / "rig.mcap"
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["rig", "--truth", str(truth), "--schedule", str(sched), "--record", str(out),
                     "--gap", str(GAP_S), "--seed", "3", "--start-time", "1800000000", "--json"])
    assert code == 0
    return dict(path=out, summary=json.loads(buf.getvalue()), bank=bank, speeds=speeds,
                truth=str(truth))


def _read(path):
    """Every message with its channel, and the metadata, by the mcap library; rosbags types
    from the schemas in the file."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.EMPTY)
    sep = "\n" + "=" * 80 + "\n"
    msgs, types = [], {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.name not in types:
                text = schema.data.decode()
                parts = text.split(sep)
                types[schema.name] = get_types_from_msg(parts[0], schema.name)
                for part in parts[1:]:
                    head, _, body = part.partition("\n")
                    types[head.removeprefix("MSG: ")] = get_types_from_msg(body, head.removeprefix("MSG: "))
            msgs.append((channel, schema.name, message))
    for t in types.values():
        ts.register(t)
    return msgs, meta, ts


def test_recording_is_readable_by_an_independent_reader(recording):
    msgs, meta, ts = _read(recording["path"])
    topics = {c.topic: name for c, name, _m in msgs}
    assert topics == {"/brake/pressure": "sensor_msgs/msg/FluidPressure",
                      "/wheel/speed": "sensor_msgs/msg/JointState",
                      "/brake/microphone/audio_stamped": "audio_common_msgs/msg/AudioDataStamped",
                      "/brake/microphone/audio_info": "audio_common_msgs/msg/AudioInfo"}
    qos = {c.topic: c.metadata["offered_qos_profiles"] for c, _n, _m in msgs}
    assert "transient_local" in qos["/brake/microphone/audio_info"]
    infos = [ts.deserialize_cdr(m.data, n) for c, n, m in msgs if c.topic.endswith("audio_info")]
    assert len(infos) == 2 and all((i.channels, i.sample_rate, i.sample_format, i.bitrate,
                                    i.coding_format) == (1, FS, "S16LE", 16 * FS, "wave")
                                   for i in infos)
    chunks = [(m.log_time, ts.deserialize_cdr(m.data, n)) for c, n, m in msgs
              if c.topic.endswith("audio_stamped")]
    stamps = [c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for _t, c in chunks]
    assert stamps == [t for t, _c in chunks]                        # log time = stamp
    assert all(c.audio.data.size == 2 * N for _t, c in chunks)
    steps = np.diff(np.array(stamps, dtype=np.int64))
    assert np.abs(steps - N * 1e9 / FS).max() <= 1                  # contiguous, 1 ns rounding
    assert stamps[0] == 1_800_000_000 * 10**9 + round(N * 1e9 / FS)  # the first chunk's end
    rig = meta["brake_squeal_virtual_rig"]
    assert rig["truth"] == recording["truth"] and rig["seed"] == "3"
    assert "brake_squeal_params" not in meta and "rosbag2" in meta
    s = recording["summary"]
    assert s["topics"]["/brake/microphone/audio_stamped"] == len(chunks) and s["clipped_samples"] == 0


def _detector_frames(path):
    from brake_squeal.squeal_detector import DetectorConfig, detect, frame_times_s
    msgs, _meta, ts = _read(path)
    data = b"".join(bytes(ts.deserialize_cdr(m.data, n).audio.data) for c, n, m in
                    sorted(msgs, key=lambda x: x[2].log_time) if c.topic.endswith("audio_stamped"))
    config = DetectorConfig(sample_rate_hz=FS, pa_per_full_scale=PA_PER_FS)
    frames = detect(np.frombuffer(data, "<i2") / 32768.0, config)
    return frames, frame_times_s(frames.end_index, config), config


def _limit_cycle_hz(bank, v):
    """The dominant frequency of the truth's own pad velocity at ``v`` (1 s from rest, the last
    0.5 s: the limit cycle), without the rig: transient.simulate_bank."""
    r = transient.simulate_bank(bank, v, 100.0, duration=1.0)
    fs = 1.0 / r.sample_dt
    return signals.dominant_frequency_hz(r.y_dot[int(0.5 * fs):], fs)


def test_squeals_exactly_below_the_critical_speed_at_the_truths_frequency(recording):
    """Applications below the bank's critical speed squeal (>= 0.05 s of frames at >= 70 dB(A)),
    the others stay at the noise floor. The measured frequency is the limit cycle's (the
    truth's own Y' simulated without the rig) within 0.1 % (seen: 0.003 %), and the
    linearised frequency of an unstable mode -- what the node predicts -- within 0.5 %: for this
    damped truth the limit cycle sits 0.15-0.35 % below it."""
    bank, speeds = recording["bank"], recording["speeds"]
    v_crit = max(_critical(bank))
    frames, t, config = _detector_frames(recording["path"])
    hop = config.hop_len / FS
    for app in recording["summary"]["played"]:
        v = speeds[app["index"]]
        inside = (t >= app["start_s"] + config.frame_s) & (t <= app["end_s"] - config.frame_s)
        sq = frames.squeal[inside]
        if v < v_crit:
            assert sq.sum() * hop >= 0.05 and frames.level_dba[inside].max() > 80.0, (v, app)
            late = inside & (t > app["start_s"] + 0.5)               # the limit cycle
            assert frames.squeal[late].all()
            f = float(np.median(frames.peak_freq_hz[late]))
            assert abs(f / _limit_cycle_hz(bank, v) - 1.0) < 0.001, (v, f)
            unstable = [assessment.operating_point(p, v, 100.0) for p in bank.modes]
            predicted = [op.freq_hz for op in unstable if op.max_real_part > 0]
            assert min(abs(f / fp - 1.0) for fp in predicted) < 0.005, (v, f, predicted)
        else:
            assert not sq.any(), (v, frames.level_dba[inside].max())
            floor = frames.overall_dba[inside & (t > app["start_s"] + 0.3)]
            assert floor.max() < 47.0 and floor.min() > 42.0, (v, floor.min(), floor.max())


def test_the_noise_is_the_level_asked_for():
    """Noise alone (no radiation) measures ``noise_dba`` A-weighted over the whole band
    (acoustics.a_weighting_db on its spectrum)."""
    from brake_squeal.acoustics import a_weighting_db
    for level in (45.0, 60.0):
        settings = RigSettings(noise_dba=level, seed=1, radiation_pa_per_mps=0.0)
        rig = VirtualRig(ModelParams(), _schedule([2.0], duration=1.0), settings)
        x, _ = _audio(rig.step(2**62))
        pa = x[FS // 2:2 * FS] * PA_PER_FS
        spec = np.abs(np.fft.rfft(pa)) ** 2 / pa.size ** 2 * 2
        f = np.fft.rfftfreq(pa.size, 1.0 / FS)
        la = 10 * np.log10(np.sum(spec * 10 ** (a_weighting_db(f) / 10)) / 2e-5 ** 2)
        assert la == pytest.approx(level, abs=0.3)


def test_the_truths_temperature_table_applies(tmp_path, cli):
    """mu_s(T) of the truth file at each application's temperature: hot, mu_s falls below the
    flutter onset and the brake is silent; cold it squeals."""
    truth = tmp_path / "hot.yaml"
    p = ModelParams(c1=50.0, c2=50.0)
    save_bank(truth, make_bank((("m", 1.0, 0.40),), base=p), header="t",
              extra={"mu_s_temperature_c": [50.0, 300.0], "mu_s_table": [0.4625, 0.30]})
    sched = tmp_path / "s.yaml"
    sched.write_text(json.dumps({"sections": [{"name": "d", "kind": "drag", "speed": 1.0,
                                               "pressure": 1e6, "temperature": [50.0, 300.0],
                                               "duration": 0.8}]}))
    out = tmp_path / "t.mcap"
    code, o, err = cli("rig", "--truth", str(truth), "--schedule", str(sched), "--record", str(out),
                       "--gap", "0.3", "--json")
    assert code == 0, err
    frames, t, _config = _detector_frames(out)
    cold, hot = json.loads(o)["played"]
    assert frames.squeal[(t > cold["start_s"] + 0.3) & (t < cold["end_s"] - 0.1)].all()
    assert not frames.squeal[(t > hot["start_s"]) & (t < hot["end_s"])].any()


# ------------------------------------------------------------------ live, over DDS
@pytest.mark.ros
def test_live_publishes_audio_info_and_inputs_over_dds(tmp_path):
    sched = tmp_path / "live.yaml"
    sched.write_text(json.dumps({"sections": [{"name": "d", "kind": "drag", "speed": 2.0,
                                               "pressure": 1e6, "temperature": 60.0,
                                               "duration": 1.5}]}))
    n_chunks = math.ceil(2.0 * FS / N)
    listener = rostools.driver("rig_listener", DOMAIN, json.dumps({"duration": 20, "chunks": n_chunks}),
                               ready="listening")
    rig = None
    try:
        rig = rostools.Proc([sys.executable, "-m", "brake_squeal.cli", "rig", "--live",
                             "--schedule", str(sched), "--gap", "0.5", "--wait", "10", "--json"],
                            rostools.ros_env(DOMAIN), stdout=subprocess.PIPE)
        summary = rostools.result(rig, timeout=30)
        got = rostools.result(listener, timeout=30)
    finally:
        rostools.stop_proc(rig)
        rostools.stop_proc(listener)
    pub = summary["published"]
    assert pub["/brake/pressure"] == pub["/wheel/speed"] == 2001 and pub["/brake/temperature"] == 21
    assert pub["/brake/microphone/audio_stamped"] == n_chunks
    assert got["info"][0] == dict(channels=1, sample_rate=FS, sample_format="S16LE",
                                  bitrate=16 * FS, coding_format="wave")
    chunks = got["chunks"]
    assert len(chunks) >= 0.9 * pub["/brake/microphone/audio_stamped"]   # best effort, loopback
    assert all(n == 2 * N for _s, n in chunks)
    steps = np.diff([s for s, _n in chunks])
    assert (np.abs(steps[steps < 1.5 * N * 1e9 / FS] - N * 1e9 / FS) <= 1).all()
    assert {p for _s, p in got["pressure"]} == {0.0, 1e6} and got["wheel"] and got["temperature"]


@pytest.mark.ros
def test_live_loop_stops_cleanly_on_sigterm(tmp_path):
    sched = tmp_path / "loop.yaml"
    sched.write_text(json.dumps({"sections": [{"name": "d", "kind": "drag", "speed": 5.0,
                                               "pressure": 1e6, "duration": 0.3}]}))
    rig = rostools.Proc([sys.executable, "-m", "brake_squeal.cli", "rig", "--live", "--loop",
                         "--schedule", str(sched), "--gap", "0.2", "--json"],
                        rostools.ros_env(DOMAIN), ready="pass 3", stdout=subprocess.PIPE,
                        timeout=30)
    try:
        rig.proc.send_signal(signal.SIGTERM)
        summary = rostools.result(rig, timeout=15)
    finally:
        rostools.stop_proc(rig)
    assert summary["stopped"] and summary["passes"] >= 3


@pytest.mark.ros
def test_the_node_scores_the_live_rig(tmp_path):
    """End to end over DDS (ROS_DOMAIN_ID 228): the node (calibrated to the rig's 20 Pa full
    scale, recording) beside ``rig --live`` with a damped truth at 2.0 m/s (squeal) and 4.5 m/s
    (quiet); ``analyze --measured`` of the node's recording: one hit, one silent."""
    sched = tmp_path / "e2e.yaml"
    sched.write_text(json.dumps({"sections": [{"name": "d", "kind": "drag", "speed": [2.0, 4.5],
                                               "pressure": 1e6, "temperature": 60.0,
                                               "duration": 2.0}]}))
    run = tmp_path / "node_run.mcap"
    node = rostools.node(228, ("--record", str(run), "--ros-args", "-p", "mic_pa_per_full_scale:=20.0"))
    try:
        rig = rostools.Proc([sys.executable, "-m", "brake_squeal.cli", "rig", "--live", "--set",
                             "c1=50", "--set", "c2=50", "--schedule", str(sched), "--wait", "15",
                             "--json"], rostools.ros_env(228), stdout=subprocess.PIPE)
        rostools.result(rig, timeout=60)
    finally:
        assert node.stop() == 0, node.text()
    r = subprocess.run([sys.executable, "-m", "brake_squeal.cli", "analyze", str(run), "--measured",
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["confusion"] == {"hit": 1, "miss": 0, "false_alarm": 0, "silent": 1}, doc["confusion"]

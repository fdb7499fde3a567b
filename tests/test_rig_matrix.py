"""The noise matrix from a rig, without ROS: a schedule played as a bench profile, and
``analyze --matrix`` cutting a (synthetic, node-like) recording into its applications."""

import json
import math

import numpy as np
import pytest

from brake_squeal.bag import applications as A
from brake_squeal.bag import report
from brake_squeal.bag import writer as R
from brake_squeal.errors import ParameterError
from brake_squeal.sim.profiles import DEFAULT_GAP_S, get_profile, load_profile_file

from bagtools import _add_topics, _header, encode

#: Two drags at 1 MPa, a decel through the boundary, a short decel above it (with a
#: temperature).
SCHEDULE = """\
name: small
sections:
  - name: drag
    kind: drag
    speed: [2.0, 4.0]
    pressure: [1.0e6]
    duration: 1.0
  - name: decel
    kind: decel
    speed_from: [5.0]
    speed_to: [1.0]
    pressure: [1.0e6]
    duration: 2.0
  - name: hot
    kind: decel
    speed_from: [4.5]
    speed_to: [3.5]
    pressure: [1.0e6]
    temperature: [80.0]
    duration: 1.0
"""
#: The synthetic node squeals below this sliding speed while braking [m/s].
V_C = 3.13
F_SQUEAL, F_QUIET = 7180.0, 7300.0
#: Per mode (bank recordings): name, squeal band (v_lo, v_hi) [m/s], frequency [Hz].
MODES = (("low", (-math.inf, V_C), 7180.0), ("high", (1.5, 2.5), 4100.0))


def schedule_file(tmp_path, text=SCHEDULE, name="small.yaml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def rig_run(path, profile, rate=500.0, modes=None, dropouts=(), lead_s=0.3, tail_s=0.0, noise=0.0,
            t0_ns=1_700_000_000 * 10**9, seed=1):
    """A node-like recording of ``profile`` played on the bench: inputs at ``rate``, the
    node's vibration at ``rate`` and its risk at 50 Hz (and on a change), the flag on while
    braking below :data:`V_C` (per mode: inside the mode's band).

    ``lead_s``: inputs at rest (pressure 0) before the profile starts; ``dropouts``:
    (t, dur) windows of profile time where the pressure reads 0; ``noise``: relative
    noise on pressure and speed.
    """
    rng = np.random.default_rng(seed)
    names = [m[0] for m in modes] if modes else None
    params = {"pad_radius": 0.1}
    if names:
        params["mode_names"] = names
    w = R.BagWriter(path, metadata={"brake_squeal_params": params})
    _add_topics(w)
    n = int((lead_s + profile.duration + tail_s) * rate)
    last_flag, next_risk = None, 0.0
    for i in range(n):
        tt = i / rate
        tp = tt - lead_s
        v, p = (profile.sample(tp) if tp >= 0 else (profile.speed(0.0), 0.0))
        if any(a <= tp < a + d for a, d in dropouts):
            p = 0.0
        if noise:
            v *= 1 + noise * rng.standard_normal()
            p = max(0.0, p * (1 + noise * rng.standard_normal())) if p > 0 else p
        t = t0_ns + int(round(tt * 1e9))
        w.write("/brake/pressure", encode("sensor_msgs/msg/FluidPressure",
                {"header": _header(t), "fluid_pressure": p, "variance": 0.0}), t)
        w.write("/wheel/speed", encode("sensor_msgs/msg/JointState",
                {"header": _header(t), "name": ["wheel"], "position": [], "velocity": [v / 0.1],
                 "effort": []}), t)
        braking = p > 1e4
        if modes:
            sq = [braking and lo < v < hi for _, (lo, hi), _ in modes]
        else:
            sq = [braking and v < V_C]
        flag = any(sq)
        amp = [0.4 if s else 0.01 for s in sq]
        fdom = ([f if s else f + 100.0 for (_, _, f), s in zip(modes, sq)] if modes
                else [F_SQUEAL if flag else F_QUIET])
        vib = {"header": _header(t), "x": 0.0, "y": 0.0, "x_dot": 0.0, "y_dot": sum(amp),
               "friction_coefficient": 0.4, "sliding_speed": v, "brake_force": p * 1e-4,
               "window_s": 0.01, "y_dot_peak": sum(amp), "y_dot_rms": sum(amp) / 1.4,
               "dominant_freq_hz": fdom[int(np.argmax(amp))]}
        if modes:
            vib.update(mode_y_dot=amp, mode_y_dot_peak=amp, mode_dominant_freq_hz=fdom)
        w.write("/brake_squeal/vibration", encode("brake_squeal_msgs/msg/VibrationState", vib), t)
        if tt >= next_risk or flag != last_flag:
            next_risk = tt + 0.02 if tt >= next_risk else next_risk
            last_flag = flag
            risk = {"header": _header(t), "squeal": flag, "level": 2 if flag else 0,
                    "max_real_part": 100.0 if flag else 2.0, "min_damping_ratio": -0.002,
                    "squeal_freq_hz": 7170.0, "hopf_margin": 0.0, "speed_margin": v - V_C,
                    "sliding_speed": v, "brake_force": p * 1e-4, "reason": "test"}
            if modes:
                risk.update(mode_names=names, mode_squeal=sq, mode_level=[2 if s else 0 for s in sq],
                            mode_freq_hz=[f for _, _, f in modes],
                            mode_max_real_part=[100.0 if s else 2.0 for s in sq],
                            mode_hopf_margin=[0.0] * len(sq), mode_critical_speed=[hi for _, (_, hi), _ in modes])
            w.write("/brake_squeal/risk", encode("brake_squeal_msgs/msg/SquealRisk", risk), t)
    w.close()
    return path


def expected_squeal_s(app):
    """Flag time of the synthetic node over one application [s]."""
    if app.kind == "drag":
        return app.duration if app.speed_from < V_C else 0.0
    lo, hi = sorted((app.speed_from, app.speed_to))
    below = max(0.0, min(hi, V_C) - lo)
    return app.duration * below / (hi - lo)


# ------------------------------------------------------------------ the bench profile
def test_schedule_profile_times_gaps_ramps(tmp_path):
    f = schedule_file(tmp_path)
    prof = get_profile(str(f), gap_s=0.5)
    apps = [ta.application for ta in prof.applications]
    assert [a.kind for a in apps] == ["drag", "drag", "decel", "decel"]
    assert [(ta.start_s, ta.end_s) for ta in prof.applications] == [
        (0.0, 1.0), (1.5, 2.5), (3.0, 5.0), (5.5, 6.5)]
    assert prof.duration == pytest.approx(7.0)          # a release after the last one too
    # drag: constant; decel: a linear ramp; pressure on for the application only
    assert prof.sample(0.5) == (2.0, 1e6) and prof.sample(2.0) == (4.0, 1e6)
    assert prof.speed(4.0) == pytest.approx(3.0) and prof.speed(4.5) == pytest.approx(2.0)
    assert prof.pressure(4.99) == 1e6 and prof.pressure(5.0) == 0.0
    # the gap: pressure 0 while the speed moves to the next start speed
    assert prof.pressure(1.25) == 0.0 and prof.speed(1.25) == pytest.approx(3.0)
    assert prof.speed(2.75) == pytest.approx(4.5) and prof.speed(5.25) == pytest.approx(2.75)
    assert prof.speed(6.75) == pytest.approx(3.5) and prof.pressure(6.75) == 0.0
    t = np.linspace(0, 7, 7001)
    assert np.all(np.isfinite(prof.speed(t))) and set(np.unique(prof.pressure(t))) == {0.0, 1e6}
    # the schedule's temperatures play: each application's from its start, held through the gap
    assert prof.notes == () and prof.has_temperature
    assert math.isnan(prof.temperature(0.5)) and math.isnan(prof.temperature(5.25))
    assert prof.temperature(5.5) == pytest.approx(80.0) and prof.temperature(6.75) == pytest.approx(80.0)


def test_schedule_profile_default_gap_and_errors(tmp_path):
    f = schedule_file(tmp_path)
    prof = load_profile_file(f)
    assert prof.applications[1].start_s == pytest.approx(1.0 + DEFAULT_GAP_S)
    with pytest.raises(ParameterError, match="gap"):
        load_profile_file(f, gap_s=0.05)
    g = tmp_path / "plain.yaml"
    g.write_text("time: [0, 1]\nspeed: [1, 1]\npressure: [0, 0]\n")
    with pytest.raises(ParameterError, match="schedule"):
        load_profile_file(g, gap_s=1.0)
    with pytest.raises(ParameterError, match="schedule"):
        get_profile("decel", gap_s=1.0)
    no_temp = schedule_file(tmp_path, SCHEDULE.replace("    temperature: [80.0]\n", ""), "cold.yaml")
    cold = load_profile_file(no_temp)
    assert cold.notes == () and not cold.has_temperature and math.isnan(cold.temperature(0.5))


def test_bench_gap_is_checked_before_ros(cli, tmp_path):
    code, out, err = cli("bench", "--profile", str(schedule_file(tmp_path)), "--gap", "0.01")
    assert code == 2 and "--gap must be >= 0.2" in err and not out
    code, out, err = cli("bench", "--profile", "decel", "--gap", "1")
    assert code == 2 and "schedule" in err


# ------------------------------------------------------------------ segmentation
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    f = schedule_file(d)
    prof = get_profile(str(f), gap_s=0.5)
    rec = rig_run(d / "run.mcap", prof, dropouts=[(0.40, 0.02)])     # a 20 ms pressure dropout
    return d, f, prof, rec


def test_segments_found_measured_and_flagged(small):
    _d, _f, prof, rec = small
    run = report.load_run(rec)
    segs, thr = A.find_segments(run)
    assert thr == pytest.approx(0.05 * 1e6)
    assert len(segs) == 4                                    # the dropout is bridged
    lead = 0.3
    for seg, ta in zip(segs, prof.applications):
        app = ta.application
        assert seg.start_s == pytest.approx(ta.start_s + lead, abs=0.003)
        assert seg.duration_s == pytest.approx(app.duration, abs=0.003)
        assert seg.pressure == pytest.approx(1e6, rel=0.01)
        assert seg.kind == app.kind
        assert seg.speed_from == pytest.approx(app.speed_from, abs=0.01)
        assert seg.speed_to == pytest.approx(app.speed_to if app.kind == "decel" else app.speed_from,
                                             abs=0.01)
        v = A.node_verdict(run, seg, 0.05)
        assert v["squeal_s"] == pytest.approx(expected_squeal_s(app), abs=0.03)
        assert v["squeal"] == (expected_squeal_s(app) >= 0.05)
        if v["squeal"]:
            assert v["freq_hz"] == F_SQUEAL and v["peak_y_dot"] == pytest.approx(0.4)
        else:
            assert v["freq_hz"] is None and v["peak_y_dot"] == pytest.approx(0.01)


def test_blips_and_noise(tmp_path):
    f = schedule_file(tmp_path)
    prof = get_profile(str(f), gap_s=0.5)
    # 2 % noise on pressure and speed, a 50 ms pressure blip in a gap: still 4 applications
    rec = rig_run(tmp_path / "noisy.mcap", prof, noise=0.02)
    run = report.load_run(rec)
    run.pressure[(run.pressure[:, 0] > 1.55) & (run.pressure[:, 0] < 1.60), 1] = 1e6
    segs, _ = A.find_segments(run)
    assert len(segs) == 4
    assert [s.kind for s in segs] == ["drag", "drag", "decel", "decel"]
    assert segs[2].speed_from == pytest.approx(5.0, abs=0.1) and segs[2].speed_to == pytest.approx(1.0, abs=0.1)
    # a fixed threshold above every application: nothing
    assert A.find_segments(run, threshold_pa=2e6)[0] == []


# ------------------------------------------------------------------ analyze --matrix
def test_analyze_matrix_with_schedule(small, cli):
    d, f, prof, rec = small
    out = d / "report_sched"
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--schedule", str(f), "--out", str(out),
                            "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["rig"]["matched"] and summary["rig"]["segments"] == 4
    assert not summary["rig"]["missing"] and not summary["rig"]["extra"]
    doc = json.loads((out / "matrix.json").read_text())
    assert doc["source"] == "rig" and doc["schedule"] == "small" and doc["rig"]["matched"]
    assert [r["squeal"] for r in doc["results"]] == [True, False, True, False]
    assert doc["results"][2]["measured"]["kind"] == "decel"
    assert doc["results"][2]["start_s"] == pytest.approx(3.3, abs=0.003)
    rows = (out / "applications.csv").read_text().strip().splitlines()
    assert len(rows) == 5 and rows[0].startswith("section,index,kind")
    assert [r["squeal"] for r in summary["results"]] == [True, False, True, False]
    from brake_squeal.bag.applications import rig_results
    from brake_squeal.schedule import load_schedule
    res, _rig = rig_results(report.load_run(rec), load_schedule(f).applications)
    assert [(r["section"], r["index"], r["kind"]) for r in res] == [
        ("drag", 0, "drag"), ("drag", 1, "drag"), ("decel", 2, "decel"), ("hot", 3, "decel")]
    assert [r["speed"] for r in res] == [2.0, 4.0, 5.0, 4.5]
    assert [r["squeal"] for r in res] == [True, False, True, False]
    assert res[3]["temperature"] == 80.0 and math.isnan(res[0]["temperature"])
    assert res[2]["freq_hz"] == F_SQUEAL and res[2]["modes"][0]["squeal"]
    assert res[2]["squeal_s"] == pytest.approx(2.0 * (V_C - 1.0) / 4.0, abs=0.03)
    assert summary["occurrence_percent"] == 50.0
    assert {pth.rsplit("/", 1)[-1] for pth in summary["report"]} >= {"matrix.json", "applications.csv"}


def test_analyze_matrix_without_schedule_labels_from_the_recording(small, cli):
    d, _f, _prof, rec = small
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["rig"]["segments"] == 4 and "missing" not in summary["rig"]
    assert (d / "run_matrix").is_dir()                 # default: beside the recording
    res, _ = A.rig_results(report.load_run(rec))
    assert {r["section"] for r in res} == {A.RECORDED_SECTION}
    assert [r["index"] for r in res] == [0, 1, 2, 3]
    assert [(r["kind"], r["speed"], r["speed_to"]) for r in res] == [
        ("drag", 2.0, 2.0), ("drag", 4.0, 4.0), ("decel", 5.0, 1.0), ("decel", 4.5, 3.5)]
    assert [r["pressure"] for r in res] == [1e6] * 4
    assert [r["squeal"] for r in res] == [True, False, True, False]


def test_analyze_matrix_text_output(small, cli, tmp_path):
    _d, f, _prof, rec = small
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--schedule", str(f), "--out",
                            str(tmp_path / "m"))
    assert code == 0, err
    assert "4 applications" in stdout and "squeal" in stdout


def test_mismatched_schedule_is_reported(small, cli, tmp_path):
    _d, _f, _prof, rec = small
    # the schedule has one drag more (3.0 m/s) than the recording played: missing
    longer = schedule_file(tmp_path, SCHEDULE.replace("speed: [2.0, 4.0]", "speed: [2.0, 3.0, 4.0]"),
                           "longer.yaml")
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--schedule", str(longer), "--out",
                            str(tmp_path / "m1"), "--json")
    assert code == 1
    rig = json.loads(stdout)["rig"]
    assert not rig["matched"] and rig["scheduled"] == 5 and rig["segments"] == 4
    assert len(rig["missing"]) == 1 and "application 1" in rig["missing"][0] and "3.00 m/s" in rig["missing"][0]
    assert rig["extra"] == []
    assert "missing" in err and "application 1" in err
    # one application fewer: the recording's 4.0 m/s drag is extra
    shorter = schedule_file(tmp_path, SCHEDULE.replace("speed: [2.0, 4.0]", "speed: [2.0]"), "shorter.yaml")
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--schedule", str(shorter), "--out",
                            str(tmp_path / "m2"), "--json")
    assert code == 1
    rig = json.loads(stdout)["rig"]
    assert rig["missing"] == [] and len(rig["extra"]) == 1 and "4.00 m/s" in rig["extra"][0]
    assert "extra" in err
    # same count, one pressure off: labelled, but a deviation is reported
    off = schedule_file(tmp_path, SCHEDULE.replace("    pressure: [1.0e6]\n    duration: 2.0",
                                                   "    pressure: [2.0e6]\n    duration: 2.0"), "off.yaml")
    code, stdout, err = cli("analyze", str(rec), "--matrix", "--schedule", str(off), "--out",
                            str(tmp_path / "m3"), "--json")
    rig = json.loads(stdout)["rig"]
    assert code == 0 and rig["matched"]
    assert len(rig["deviations"]) == 1 and "pressure" in rig["deviations"][0]


def test_match_schedule_alignment():
    from types import SimpleNamespace as NS

    def seg(i, v, p=1e6):
        return A.Segment(i, 2.0 * i, 2.0 * i + 1.0, p, v, v, "drag")

    def app(i, v, p=1e6):
        return NS(section="s", index=i, kind="drag", speed_from=v, speed_to=v, pressure=p,
                  temperature=math.nan, duration=1.0)
    apps = [app(i, v) for i, v in enumerate((1.0, 2.0, 3.0, 4.0))]
    m = A.match_schedule([seg(0, 1.0), seg(1, 2.0), seg(2, 3.0), seg(3, 4.0)], apps)
    assert m.ok and [(s.index, a.index) for s, a in m.pairs] == [(0, 0), (1, 1), (2, 2), (3, 3)]
    m = A.match_schedule([seg(0, 1.0), seg(1, 3.0), seg(2, 4.0)], apps)
    assert [a.index for a in m.missing] == [1] and [(s.index, a.index) for s, a in m.pairs] == [
        (0, 0), (1, 2), (2, 3)]
    m = A.match_schedule([seg(0, 1.0), seg(1, 2.0), seg(2, 0.5, 3e5), seg(3, 3.0), seg(4, 4.0)], apps)
    assert [s.index for s in m.extra] == [2] and not m.missing
    assert A.match_schedule([], apps).missing == apps


def test_bank_recording_per_mode(tmp_path):
    f = schedule_file(tmp_path)
    prof = get_profile(str(f), gap_s=0.5)
    rec = rig_run(tmp_path / "bank.mcap", prof, modes=MODES)
    from brake_squeal.schedule import load_schedule
    res, rig = A.rig_results(report.load_run(rec), load_schedule(f).applications)
    assert rig["matched"]
    by = {r["index"]: {m["name"]: m for m in r["modes"]} for r in res}
    assert list(by[0]) == ["low", "high"]
    assert by[0]["low"]["squeal"] and by[0]["high"]["squeal"]                 # drag 2.0 m/s
    assert by[0]["high"]["freq_hz"] == 4100.0 and by[0]["low"]["freq_hz"] == 7180.0
    assert not by[1]["low"]["squeal"] and not by[1]["high"]["squeal"]         # drag 4.0 m/s
    # the decel 5 -> 1 m/s passes the high mode's band 2.5 -> 1.5 m/s: 0.5 s
    assert by[2]["high"]["squeal_s"] == pytest.approx(0.5, abs=0.03)
    assert by[2]["high"]["peak_y_dot"] == pytest.approx(0.4)
    assert not by[3]["high"]["squeal"] and by[3]["high"]["freq_hz"] is None


def test_analyze_matrix_needs_applications_and_options(tmp_path, cli):
    from bagtools import synthetic_run
    f = tmp_path / "plain.mcap"
    synthetic_run(f, duration_s=0.5)
    code, out, err = cli("analyze", str(f), "--matrix", "--on-pressure", "2e6")
    assert code == 2 and "no brake application" in err and not out
    code, out, err = cli("analyze", str(f), "--schedule", "x.yaml")
    assert code == 2 and "--schedule needs --matrix" in err
    # without --matrix analyze is unchanged
    code, out, err = cli("analyze", str(f), "--json")
    assert code == 0 and "squeal_episodes" in json.loads(out)


def test_held_flag_time_and_unsorted_series(small):
    t = np.array([0.0, 1.0, 2.0, 3.0])
    flag = np.array([True, False, True, True])
    assert A._held_overlap(t, flag, 0.5, 1.5, 10.0) == pytest.approx(0.5)   # held from t = 0
    assert A._held_overlap(t, flag, 2.5, 5.0, 4.0) == pytest.approx(1.5)    # the last: to t_stop 4.0
    assert A._held_overlap(t, flag, -1.0, -0.5, 4.0) == 0.0
    assert A._held_overlap(np.zeros(0), np.zeros(0, bool), 0.0, 1.0, 1.0) == 0.0
    # series out of log-time order give the same applications
    _d, _f, _prof, rec = small
    run = report.load_run(rec)
    want, _ = A.rig_results(run)
    rng = np.random.default_rng(3)
    o = rng.permutation(run.pressure.shape[0])
    ov = rng.permutation(run.vibration["t"].size)
    shuffled = report.RunData(**{**run.__dict__, "pressure": run.pressure[o], "wheel": run.wheel[o],
                                 "vibration": {k: v[ov] for k, v in run.vibration.items()},
                                 "vibration_modes": {n: {k: v[ov] for k, v in d.items()}
                                                     for n, d in run.vibration_modes.items()}})
    got, _ = A.rig_results(shuffled)
    assert [(r["kind"], r["speed"], r["squeal"], r["freq_hz"]) for r in got] == \
        [(r["kind"], r["speed"], r["squeal"], r["freq_hz"]) for r in want]

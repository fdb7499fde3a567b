"""The measured brake: agreement rules, ``analyze --measured`` on rig recordings with a
microphone (written by an independent writer, tests/mictools.py) whose outcomes are designed,
and ``mic-calibrate``. No ROS: everything goes through rosbags and the mcap library."""

import json
import math

import numpy as np
import pytest

from brake_squeal import agreement as G
from brake_squeal.bag import measured as MS
from brake_squeal.bag.reader import Bag

from bagtools import synthetic_run
from mictools import App, calibrator_recording, rig_recording

#: Pa per full scale of the test microphone (recorded as the node parameter).
SCALE = 10.0
#: Mode frequencies of the synthetic node: a 7000 Hz, b 3000 Hz (mictools.MODES).
#: Application: (speed, pressure, predicted mode, tone (Hz, dB(A))), and the outcome it is built for.
DESIGN = [
    (App(2.0, 1.0e6, "a", (7050.0, 85.0)), "hit"),            # matched to mode a, +0.71 %
    (App(3.0, 1.5e6, None, (3020.0, 80.0)), "miss"),          # matched to mode b
    (App(4.0, 1.0e6, "b"), "false_alarm"),                    # quiet
    (App(5.0, 0.8e6), "silent"),                              # quiet; chunks lost after it
    (App(2.5, 1.0e6, None, (18000.0, 95.0)), "silent"),       # loud, above the band
    (App(3.5, 1.2e6, "a", (7000.0, 65.0)), "false_alarm"),    # in band, below the threshold
    (App(1.5, 1.0e6, None, (800.0, 90.0)), "silent"),         # loud, below the band
    (App(2.0, 2.0e6, "b", (2950.0, 75.0)), "hit"),            # matched to mode b, -1.67 %
    (App(3.0, 1.0e6, "a", (5000.0, 80.0)), "hit"),            # no mode within 3 %
]
APP_KEYS = {"index", "start_s", "end_s", "speed_mps", "pressure_pa", "temperature_c",
            "predicted_squeal", "predicted_freq_hz", "predicted_mode", "measured_squeal",
            "measured_level_dba", "measured_freq_hz", "measured_mode", "outcome"}


def _temperature(t):
    return 40.0 + 2.0 * t


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    d = tmp_path_factory.mktemp("measured")
    f = d / "rig.mcap"
    spans = rig_recording(f, [a for a, _ in DESIGN], drop_after=3, temperature=_temperature,
                          params={"mic_pa_per_full_scale": SCALE, "mic_channel": 1})
    return f, spans


@pytest.fixture(scope="module")
def rig_json(rig):
    from brake_squeal.cli import main
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["analyze", str(rig[0]), "--measured", "--json"]) == 0
    return json.loads(out.getvalue())


# ------------------------------------------------------------------ the rules
def test_outcomes_confusion_and_agreement():
    assert [G.outcome(p, m) for p, m in ((1, 1), (0, 1), (1, 0), (0, 0))] == list(G.OUTCOMES)
    c = G.Confusion()
    assert c.agreement_percent is None and c.n == 0
    assert [c.add(True, True), c.add(False, False), c.add(True, False)] == ["hit", "silent", "false_alarm"]
    assert c.as_dict() == {"hit": 1, "miss": 0, "false_alarm": 1, "silent": 1}
    assert c.agreement_percent == pytest.approx(200.0 / 3.0)
    assert G.agreement_percent({"miss": 2}) == 0.0
    with pytest.raises(ValueError, match="outcome must be one of"):
        G.Confusion(["maybe"])


def test_mode_matching_and_frequency_error():
    names, freqs = ["a", "b", "c"], [7000.0, 7150.0, None]
    assert G.match_mode(7100.0, names, freqs) == "b"             # the closest within 3 %
    assert G.match_mode(6800.0, names, freqs) == "a"             # -2.9 % of a
    assert G.match_mode(6780.0, names, freqs) == ""              # -3.1 %: none
    assert G.match_mode(6780.0, names, freqs, tolerance_pct=5.0) == "a"
    assert G.match_mode(None, names, freqs) == "" and G.match_mode(math.nan, names, freqs) == ""
    assert G.match_mode(100.0, ["z"], [0.0]) == ""
    assert G.frequency_error_pct(7070.0, 7000.0) == pytest.approx(1.0)
    assert G.error_stats([1.0, -3.0, math.nan, 2.0]) == {"median": 2.0, "max": 3.0}
    assert G.error_stats([]) == {"median": None, "max": None}


def test_occurrence_by_band_keyed_by_nominal_centre():
    apps = [{"predicted_squeal": True, "measured_squeal": True, "predicted_freq_hz": 7000.0,
             "measured_freq_hz": 7100.0},           # 6300 and 8000 Hz bands (edge 7079 Hz)
            {"predicted_squeal": True, "measured_squeal": False, "predicted_freq_hz": 900.0,
             "measured_freq_hz": None},             # below the bands: overall only
            {"predicted_squeal": False, "measured_squeal": False, "predicted_freq_hz": None,
             "measured_freq_hz": None},
            {"predicted_squeal": False, "measured_squeal": True, "predicted_freq_hz": None,
             "measured_freq_hz": None}]
    occ = G.occurrence_percent(apps)
    assert set(occ) == {"measured", "predicted", "by_band"}
    assert occ["measured"] == 50.0 and occ["predicted"] == 50.0
    keys = ["1250", "1600", "2000", "2500", "3150", "4000", "5000", "6300", "8000", "10000",
            "12500", "16000"]
    assert list(occ["by_band"]["measured"]) == keys == list(occ["by_band"]["predicted"])
    assert occ["by_band"]["measured"]["8000"] == 25.0 and occ["by_band"]["predicted"]["6300"] == 25.0
    assert sum(occ["by_band"]["predicted"].values()) == 25.0
    assert G.occurrence_percent([])["measured"] is None


def test_chunks_join_into_runs_by_their_end_stamps():
    """A chunk's stamp is its end: its first sample lies n / rate before it; a chunk that
    starts more than half a chunk away from where the previous ended starts a new run."""
    rate, n = 1000.0, 100
    ends = [0.1, 0.2, 0.3001, 0.6, 0.7, 0.7]         # jitter; two lost chunks; a repeated one
    chunks = [(np.full(n, k, dtype=float), e) for k, e in enumerate(ends)]
    runs, gaps = MS._runs(chunks, rate)
    assert [r.samples.size for r in runs] == [300, 200, 100]
    assert [round(g[1], 4) for g in gaps] == [0.1999, -0.1]
    r = runs[0]
    assert r.start_s == pytest.approx(0.0)
    assert r.time_at(np.array([0, 100, 250, 300])) == pytest.approx([0.0, 0.1, 0.3001 - 0.05, 0.3001])
    assert runs[1].start_s == pytest.approx(0.5)


# ------------------------------------------------------------------ analyze --measured
def test_outcomes_levels_and_frequencies_as_designed(rig, rig_json):
    d = rig_json
    apps = d["applications"]
    assert [a["outcome"] for a in apps] == [o for _, o in DESIGN]
    assert all(set(a) == APP_KEYS for a in apps)
    assert [a["index"] for a in apps] == list(range(len(DESIGN)))
    for a, (app, _), (t0, t1) in zip(apps, DESIGN, rig[1]):
        assert a["start_s"] == pytest.approx(t0, abs=0.006) and a["end_s"] == pytest.approx(t1, abs=0.006)
        assert a["speed_mps"] == pytest.approx(app.speed, rel=1e-6)
        assert a["pressure_pa"] == pytest.approx(app.pressure, rel=1e-6)
        assert a["temperature_c"] == pytest.approx(_temperature(0.5 * (t0 + t1)), abs=0.3)
        assert a["predicted_squeal"] == (app.predicted is not None)
        assert a["predicted_mode"] == (app.predicted or "")
        if app.predicted:
            assert a["predicted_freq_hz"] == {"a": 7000.0, "b": 3000.0}[app.predicted]
        else:
            assert a["predicted_freq_hz"] is None
        f, level = app.tone if app.tone and 1250.0 <= app.tone[0] <= 16000.0 else (None, None)
        if f is not None:                             # an in-band tone: its level and frequency
            assert a["measured_level_dba"] == pytest.approx(level, abs=1.0)
            assert a["measured_freq_hz"] == pytest.approx(f, rel=0.005)
        else:                                         # quiet in the band: the noise floor
            assert a["measured_level_dba"] < 40.0
        assert a["measured_squeal"] == (level is not None and level >= 70.0)
    assert [a["measured_mode"] for a in apps] == ["a", "b", "", "", "", "", "", "b", ""]
    assert d["confusion"] == {"hit": 3, "miss": 1, "false_alarm": 2, "silent": 3}
    assert d["agreement_percent"] == pytest.approx(600.0 / 9.0)
    errs = [100.0 * (apps[0]["measured_freq_hz"] - 7000.0) / 7000.0,
            100.0 * (apps[7]["measured_freq_hz"] - 3000.0) / 3000.0]
    assert errs[0] == pytest.approx(0.714, abs=0.05) and errs[1] == pytest.approx(-1.667, abs=0.05)
    assert d["frequency_error_pct"]["median"] == pytest.approx(np.mean(np.abs(errs)), rel=1e-9)
    assert d["frequency_error_pct"]["max"] == pytest.approx(max(map(abs, errs)), rel=1e-9)
    occ = d["occurrence_percent"]
    assert occ["measured"] == pytest.approx(400.0 / 9.0) and occ["predicted"] == pytest.approx(500.0 / 9.0)
    nonzero = {side: {k: v for k, v in occ["by_band"][side].items() if v} for side in occ["by_band"]}
    assert nonzero["measured"] == pytest.approx({"3150": 200.0 / 9, "5000": 100.0 / 9, "6300": 100.0 / 9})
    assert nonzero["predicted"] == pytest.approx({"3150": 200.0 / 9, "6300": 300.0 / 9})
    assert d["calibrated"] is True and d["mic_pa_per_full_scale"] == SCALE
    assert d["source"] == "risk_topic" and d["risk_topic"] == "/brake_squeal/risk"
    mic = d["microphone"]
    assert (mic["channel"], mic["channels"], mic["sample_rate_hz"], mic["gaps"]) == (1, 2, 48000.0, 1)
    assert d["by_section"] == [{"section": "recorded", **d["confusion"],
                                "agreement_percent": d["agreement_percent"]}]
    assert d["warnings"] == [] and d["damage"] is None


def test_human_output_and_plots(cli, rig, tmp_path):
    code, out, err = cli("analyze", str(rig[0]), "--measured", "--out", str(tmp_path / "m"))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("9 applications; predicted: risk topic /brake_squeal/risk")
    assert sum(" hit" in ln for ln in lines[2:11]) == 3 and sum("false alarm" in ln for ln in lines[2:11]) == 2
    assert "scorecard: 3 hit, 1 miss, 2 false alarm, 3 silent; agreement 66.7 %" in out
    assert "frequency error of the hits matched to a mode: median 1.19 %" in out
    from brake_squeal.measured_plots import FILES
    for name in FILES:
        assert (tmp_path / "m" / name).stat().st_size > 10_000, name
    doc = json.loads((tmp_path / "m" / "measured.json").read_text())
    assert doc["confusion"]["hit"] == 3 and len(doc["plots"]) == 4


def test_options_override_the_recorded_settings(cli, rig, rig_json):
    code, out, err = cli("analyze", str(rig[0]), "--measured", "--json", "--mic-pa-per-full-scale",
                         str(2 * SCALE))
    assert code == 0, err
    d = json.loads(out)
    for a, b in zip(d["applications"], rig_json["applications"]):
        assert a["measured_level_dba"] == pytest.approx(b["measured_level_dba"] + 20 * math.log10(2), abs=1e-6)
    assert d["confusion"] == {"hit": 4, "miss": 1, "false_alarm": 1, "silent": 3}   # 65 -> 71 dB(A)
    code, out, err = cli("analyze", str(rig[0]), "--measured", "--json", "--channel", "0")
    d = json.loads(out)                        # channel 0 holds noise only: nothing measured
    assert code == 0 and d["microphone"]["channel"] == 0
    assert d["confusion"] == {"hit": 0, "miss": 0, "false_alarm": 5, "silent": 4}


def test_resimulated_with_params_and_schedule(cli, tmp_path):
    """No SquealRisk in the recording (a namespace, a remapped microphone): the inputs are
    re-simulated with --params; the schedule gives sections and temperatures."""
    from pathlib import Path
    f = tmp_path / "rig1.mcap"
    apps = [App(2.0, 1.0e6, tone=(7200.0, 80.0)), App(4.5, 1.0e6), App(2.0, 1.0e6, duration=0.8)]
    rig_recording(f, apps, risk=False, namespace="/rig1", mic_topic="/rig1/mic/audio",
                  params={"mode_names": None, "mic_channel": 1})
    sched = tmp_path / "s.yaml"
    sched.write_text("name: s\nsections:\n"
                     "  - {name: slow, kind: drag, speed: [2.0], pressure: [1.0e6], duration: 1.0, temperature: [60.0]}\n"
                     "  - {name: fast, kind: drag, speed: [4.5], pressure: [1.0e6], duration: 1.0}\n"
                     "  - {name: short, kind: drag, speed: [2.0], pressure: [1.0e6], duration: 0.8}\n")
    paper = Path(__file__).resolve().parents[1] / "ros_pkg" / "params" / "paper.yaml"
    code, out, err = cli("analyze", str(f), "--measured", "--json", "--params", str(paper),
                         "--schedule", str(sched), "--mic-pa-per-full-scale", str(SCALE))
    assert code == 0, err
    d = json.loads(out)
    apps = d["applications"]
    assert d["source"] == "resimulated" and d["risk_topic"] is None
    assert d["microphone"]["topic"] == "/rig1/mic/audio"
    assert [a["outcome"] for a in apps] == ["hit", "silent", "false_alarm"]   # squeal below 3.13 m/s
    assert apps[0]["predicted_mode"] == "mode" and apps[0]["measured_mode"] == "mode"
    assert apps[0]["predicted_freq_hz"] == pytest.approx(7168.0, rel=0.01)
    assert apps[0]["measured_level_dba"] == pytest.approx(80.0, abs=1.0)
    assert apps[0]["temperature_c"] == 60.0 and apps[1]["temperature_c"] is None
    assert [s["section"] for s in d["by_section"]] == ["slow", "fast", "short"]
    assert d["frequency_error_pct"]["max"] < 1.0


# ------------------------------------------------------------------ bad input, calibration
def test_bad_input_one_line_exit_2(cli, rig, tmp_path):
    no_mic = tmp_path / "no_mic.mcap"
    synthetic_run(no_mic, duration_s=0.3)
    cal = tmp_path / "cal.mcap"
    calibrator_recording(cal, SCALE, seconds=1.0)
    cases = [(["analyze", str(no_mic), "--measured"], "no microphone"),
             (["analyze", str(cal), "--measured"], "no inputs"),
             (["analyze", str(tmp_path / "nope.mcap"), "--measured"], "recording not found"),
             (["analyze", str(rig[0]), "--measured", "--channel", "2"], "channel 2 out of range"),
             (["analyze", str(rig[0]), "--measured", "--mic-pa-per-full-scale", "-1"], "must be > 0"),
             (["analyze", str(rig[0]), "--params", "x.yaml"], "--params needs --measured"),
             (["analyze", str(rig[0]), "--matrix", "--measured"], "give one"),
             (["mic-calibrate", str(no_mic)], "no microphone"),
             (["mic-calibrate", str(rig[0])], "no calibrator tone near 1000 Hz")]
    for argv, match in cases:
        code, out, err = cli(*argv)
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert "Traceback" not in err


def test_uncalibrated_warns_once(cli, tmp_path):
    f = tmp_path / "uncal.mcap"
    rig_recording(f, [App(2.0, 1.0e6, "a", (7000.0, 85.0))], channels=1, mic_channel=0)
    code, out, err = cli("analyze", str(f), "--measured", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["calibrated"] is False and d["mic_pa_per_full_scale"] is None
    assert d["applications"][0]["measured_level_dba"] == pytest.approx(85.0 - 20.0, abs=1.0)
    assert err.count("warning:") == 1 and "not calibrated" in err


def test_mic_calibrate_recovers_the_calibration(cli, tmp_path):
    from brake_squeal.sim.config import load_node_file
    f = tmp_path / "cal.mcap"
    calibrator_recording(f, 7.5, tone_db=94.0)
    code, out, err = cli("mic-calibrate", str(f), "--tone-db", "94")
    assert code == 0, err
    line = out.strip().splitlines()[-1]
    assert line.startswith("mic_pa_per_full_scale: ")
    assert float(line.split(":")[1]) == pytest.approx(7.5, rel=0.01)
    params = tmp_path / "node.yaml"                 # the line goes into a node parameter file
    params.write_text("brake_squeal_node:\n  ros__parameters:\n    " + "\n    ".join(out.strip().splitlines()) + "\n")
    assert load_node_file(params)[1].mic_pa_per_full_scale == pytest.approx(7.5, rel=0.01)
    code, out, err = cli("mic-calibrate", str(f), "--tone-db", "114", "--json")
    d = json.loads(out)
    assert code == 0 and d["mic_pa_per_full_scale"] == pytest.approx(75.0, rel=0.01)
    assert d["parameter_line"] == f"mic_pa_per_full_scale: {d['mic_pa_per_full_scale']:.6g}"
    assert Bag(f).info().topics[0].type_name == "audio_common_msgs/msg/AudioInfo"


def test_a_virtual_rigs_recording_carries_its_microphone_calibration():
    """The rig knows its microphone's full scale (its metadata); a node run's parameters and a
    file still come after it, and a bad value is one error."""
    from types import SimpleNamespace
    from brake_squeal.bag.measured import measurement_settings
    from brake_squeal.bag.reader import BagReadError
    from brake_squeal.bag.rig import RIG_METADATA
    rig = SimpleNamespace(metadata={RIG_METADATA: {"mic_pa_per_full_scale": "20.0"}})
    assert measurement_settings(rig)["mic_pa_per_full_scale"] == 20.0
    both = SimpleNamespace(metadata={RIG_METADATA: {"mic_pa_per_full_scale": "20.0"},
                                     "brake_squeal_params": {"mic_pa_per_full_scale": "7.5"}})
    assert measurement_settings(both)["mic_pa_per_full_scale"] == 7.5
    assert measurement_settings(SimpleNamespace(metadata={}))["mic_pa_per_full_scale"] == 0.0
    with pytest.raises(BagReadError, match="mic_pa_per_full_scale"):
        measurement_settings(SimpleNamespace(metadata={RIG_METADATA: {"mic_pa_per_full_scale": "x"}}))

"""Offline run analysis of a bank of modes: per-mode episodes, speeds, frequencies, plots."""

import json
from pathlib import Path

import numpy as np
import pytest

from brake_squeal.bag import report
from brake_squeal.bag import writer as R
from brake_squeal.bag.reader import Bag

from bagtools import synthetic_run

ROOT = Path(__file__).resolve().parents[1]
#: Three modes over the 5 -> 1 m/s ramp: two squeal in a speed band, one below its v_c.
BANK = [("m_high", (3.8, 4.6), 7200.0), ("m_mid", (2.6, 3.2), 5600.0), ("m_low", 2.0, 4100.0)]
#: Two nested modes: each squeals below its own critical speed.
NESTED = [("low", 2.0, 4100.0), ("high", 4.0, 7200.0)]
V_STEP = 4.0 / 2000 * 20          # sliding-speed change between two risk messages [m/s]


@pytest.fixture(scope="module")
def bank_run(tmp_path_factory):
    f = tmp_path_factory.mktemp("bank") / "bank.mcap"
    synthetic_run(f, duration_s=2.0, modes=BANK)
    run = report.load_run(f)
    return f, run, report.summarize(run)


def _modes(summary):
    return {m["name"]: m for m in summary["modes"]}


def test_load_run_reads_the_per_mode_arrays(bank_run):
    _, run, _ = bank_run
    assert run.mode_names == ["m_high", "m_mid", "m_low"]
    n_risk, n_vib = run.risk["t"].size, run.vibration["t"].size
    for name, _, f_hz in BANK:
        rm, vm = run.risk_modes[name], run.vibration_modes[name]
        assert {"squeal", "level", "freq_hz", "max_real_part", "hopf_margin", "critical_speed"} <= set(rm)
        assert all(a.shape == (n_risk,) for a in rm.values())
        assert all(a.shape == (n_vib,) for a in vm.values())
        assert np.all(rm["freq_hz"] == f_hz)
        assert np.all((rm["squeal"] > 0.5) == (rm["max_real_part"] > 0))
    # the overall flag is "any mode"
    any_mode = np.any([run.risk_modes[n]["squeal"] > 0.5 for n in run.mode_names], axis=0)
    assert np.array_equal(run.risk["squeal"] > 0.5, any_mode)


def test_per_mode_episodes_speed_ranges_and_frequencies(bank_run):
    _, _, s = bank_run
    m = _modes(s)
    assert list(m) == ["m_high", "m_mid", "m_low"]
    for name, vc, f_hz in BANK:
        lo, hi = vc if isinstance(vc, tuple) else (1.0, vc)
        (e,) = m[name]["squeal_episodes"]
        assert e["freq_hz"] == f_hz and e["dominant_freq_hz"] == f_hz - 10.0
        v0, v1 = e["speed_range"]
        assert lo <= v0 <= lo + V_STEP + 1e-9 and hi - V_STEP - 1e-9 <= v1 < hi
        assert e["duration_s"] == pytest.approx(e["end_s"] - e["start_s"])
        assert m[name]["squeal_time_s"] == pytest.approx(e["duration_s"])
        assert e["y_dot_peak"] == pytest.approx(0.4)
    # the critical speed of each mode: where its flag first turns on (the band's upper edge)
    for name, vc, _ in BANK:
        hi = vc[1] if isinstance(vc, tuple) else vc
        assert m[name]["critical_speed_observed"] == pytest.approx(hi, abs=V_STEP)
        assert m[name]["critical_speed_onsets"] == [m[name]["critical_speed_observed"]]
        assert m[name]["critical_speed_predicted"] == hi
    # band modes also release above standstill; the low mode squeals down to the end of the ramp
    assert m["m_high"]["critical_speed_releases"] == [pytest.approx(3.8, abs=V_STEP)]
    assert m["m_mid"]["critical_speed_releases"] == [pytest.approx(2.6, abs=V_STEP)]
    assert m["m_low"]["critical_speed_releases"] == []


def test_overall_episodes_are_the_union(bank_run):
    _, _, s = bank_run
    m = _modes(s)
    overall = s["squeal_episodes"]
    assert len(overall) == 3            # disjoint bands: one overall episode per mode, in time order
    for e, name in zip(overall, ["m_high", "m_mid", "m_low"]):
        (me,) = m[name]["squeal_episodes"]
        assert (e["start_s"], e["end_s"]) == (me["start_s"], me["end_s"])
        assert e["speed_range"] == me["speed_range"]
        assert set(e) >= {"start_s", "end_s", "speed_range", "force_range", "pressure_range",
                          "freq_hz", "max_real_part"}
    assert s["squeal_time_s"] == pytest.approx(sum(x["squeal_time_s"] for x in s["modes"]))
    # unchanged meaning: the mean over all genuine transitions of the overall flag
    assert s["critical_speed_onsets"] == pytest.approx([4.6, 3.2, 2.0], abs=V_STEP)
    assert s["critical_speed_releases"] == pytest.approx([3.8, 2.6], abs=V_STEP)
    assert s["critical_speed_observed"] == pytest.approx(
        np.mean(s["critical_speed_onsets"] + s["critical_speed_releases"]))


def test_nested_modes(tmp_path):
    f = tmp_path / "nested.mcap"
    synthetic_run(f, duration_s=2.0, modes=NESTED)
    s = report.summarize(report.load_run(f))
    m = _modes(s)
    assert [x["name"] for x in s["modes"]] == ["low", "high"]
    for name, vc, f_hz in NESTED:
        (e,) = m[name]["squeal_episodes"]
        assert e["freq_hz"] == f_hz and e["speed_range"][1] < vc
        assert m[name]["critical_speed_observed"] == pytest.approx(vc, abs=V_STEP)
    (e,) = s["squeal_episodes"]                     # the union is the high mode's episode
    (eh,) = m["high"]["squeal_episodes"]
    assert (e["start_s"], e["end_s"]) == (eh["start_s"], eh["end_s"])
    assert s["critical_speed_observed"] == pytest.approx(4.0, abs=V_STEP)


def test_default_synthetic_run_is_one_mode(tmp_path):
    f = tmp_path / "run.mcap"
    synthetic_run(f, duration_s=1.0, v_c=4.0)       # per-mode arrays left empty
    run = report.load_run(f)
    s = report.summarize(run)
    assert run.mode_names == ["mode"]
    (m,) = s["modes"]
    assert m["name"] == "mode" and m["critical_speed_predicted"] is None
    assert [(e["start_s"], e["end_s"]) for e in m["squeal_episodes"]] == \
        [(e["start_s"], e["end_s"]) for e in s["squeal_episodes"]]
    assert m["squeal_episodes"][0]["freq_hz"] == 7170.0


def test_old_recording_is_one_mode_named_mode():
    run = report.load_run(ROOT / "recordings" / "node_decel_run.mcap")
    s = report.summarize(run)
    assert run.mode_names == ["mode"]
    (m,) = s["modes"]
    assert m["name"] == "mode"
    (e,) = s["squeal_episodes"]
    (me,) = m["squeal_episodes"]
    assert (me["start_s"], me["end_s"], me["speed_range"]) == (e["start_s"], e["end_s"], e["speed_range"])
    assert m["squeal_time_s"] == pytest.approx(s["squeal_time_s"])
    assert m["critical_speed_observed"] == pytest.approx(s["critical_speed_observed"])
    assert m["critical_speed_observed"] == pytest.approx(3.131, abs=1e-3)
    assert 7000 < me["freq_hz"] < 7400


def test_bank_changing_mid_recording(tmp_path):
    """Two runs of different banks back to back: modes keyed by name, absent = NaN / flag off."""
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    synthetic_run(a, duration_s=1.0, modes=[("p", 4.5, 3000.0), ("q", 4.0, 6000.0)])
    synthetic_run(b, duration_s=1.0, t0_ns=1_700_000_001 * 10**9, modes=[("q", 2.5, 6000.0), ("r", 2.0, 9000.0)])
    out = tmp_path / "ab.mcap"
    # concatenate by re-writing every message of both files into one recording
    w = R.BagWriter(out)
    added = set()
    for src in (a, b):
        bag = Bag(src)
        info = bag.info()
        for t in info.topics:
            if t.name not in added:
                w.add_topic(t.name, t.type_name)
                added.add(t.name)
        for m in bag.messages([t.name for t in info.topics]):
            w.write(m.topic, m.data, m.log_time_ns)
    w.close()
    run = report.load_run(out)
    assert run.mode_names == ["p", "q", "r"]
    n = run.risk["t"].size
    assert np.isnan(run.risk_modes["r"]["freq_hz"][: n // 2]).all()
    assert np.isnan(run.risk_modes["p"]["freq_hz"][n // 2:]).all()
    assert not (run.risk_modes["p"]["squeal"][n // 2:] > 0.5).any()
    m = _modes(report.summarize(run))
    assert len(m["q"]["squeal_episodes"]) == 2     # once in each part
    assert len(m["p"]["squeal_episodes"]) == 1 and len(m["r"]["squeal_episodes"]) == 1
    assert m["r"]["squeal_episodes"][0]["freq_hz"] == 9000.0


def test_analyze_cli_with_a_bank(cli, bank_run, tmp_path):
    f, _, _ = bank_run
    code, out, err = cli("analyze", str(f), "--out", str(tmp_path / "rep"), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [m["name"] for m in d["modes"]] == ["m_high", "m_mid", "m_low"]
    assert set(d["modes"][0]) >= {"name", "squeal_episodes", "squeal_time_s", "critical_speed_observed"}
    assert set(d["modes"][0]["squeal_episodes"][0]) >= {"start_s", "end_s", "duration_s", "freq_hz",
                                                        "speed_range"}
    assert len(d["plots"]) == 4
    for p in d["plots"]:
        assert Path(p).exists() and Path(p).stat().st_size > 10_000
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["modes"] == d["modes"]

    code, out, err = cli("analyze", str(f))
    assert code == 0, err
    lines = out.splitlines()
    i = lines.index("squeal per mode:")
    header, rows = lines[i + 1].split(), [ln.split() for ln in lines[i + 2:i + 5]]
    assert header[0] == "mode" and "episodes" in header
    assert [r[0] for r in rows] == ["m_high", "m_mid", "m_low"]
    assert [r[3] for r in rows] == ["7200", "5600", "4100"]
    assert rows[2][5] == f"{_modes(report.summarize(report.load_run(f)))['m_low']['critical_speed_observed']:.3f}"


def test_analyze_cli_single_mode_table(cli):
    code, out, err = cli("analyze", str(ROOT / "recordings" / "node_decel_run.mcap"))
    assert code == 0, err
    lines = out.splitlines()
    i = lines.index("squeal per mode:")
    assert lines[i + 2].split()[:2] == ["mode", "1"] and len(lines) == i + 3
    assert "critical speed observed: 3.131 m/s" in out


def test_plot_with_a_bank(bank_run, tmp_path):
    _, run, s = bank_run
    written = report.plot_report(run, s, tmp_path / "plots")
    assert [p.name for p in written] == ["risk_timeline.png", "frequency.png", "phase_portrait.png",
                                         "input_gaps.png"]
    assert all(p.exists() for p in written)
    # the bank's timeline has a lane per mode under the overall flag: a taller figure than one mode's
    import matplotlib.image as mpimg
    single = report.load_run(ROOT / "recordings" / "node_decel_run.mcap")
    (one,) = [p for p in report.plot_report(single, report.summarize(single), tmp_path / "one")
              if p.name == "risk_timeline.png"]
    assert mpimg.imread(written[0]).shape[0] > mpimg.imread(one).shape[0]

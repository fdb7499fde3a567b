"""The virtual noise dynamometer (brake_squeal.batch.dyno) and its report (brake_squeal.noise_report):
hand-computed occurrence, the node's flag tick by tick, bands, temperature, banks, determinism."""

import csv
import json
import math

import numpy as np
import pytest

from brake_squeal import stability
from brake_squeal.bank import Bank, load_bank
from brake_squeal.errors import ParameterError
from brake_squeal.noise_report import (BANDS, MIN_SQUEAL_S, NOMINAL_CENTERS_HZ, REPORT_FILES, band_edges,
                                 band_index, dominant_frequency, level_db, summarize, write_report)
from brake_squeal.params import PAPER_PARAMS_FILE, ModelParams
from brake_squeal.schedule import Application, parse_schedule
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.engine import Engine
from brake_squeal.batch.dyno import flag_timeline, load_inputs, run_chunk, run_matrix
from brake_squeal.temperature import TemperatureTable

MS = 1_000_000
PAPER = Bank.of(ModelParams())


def app(kind, v0, v1=None, pa=1e6, duration=0.3, temperature=math.nan, section="s", index=0):
    return Application(section, index, kind, v0, v0 if v1 is None else v1, pa, temperature, duration)


@pytest.fixture(scope="module")
def bank2():
    return load_bank(PAPER_PARAMS_FILE.parent / "bank_example.yaml").select(["m7nd", "mode_35"])


# --------------------------------------------------------------------------- hand-computed cases
def test_drag_below_and_above_the_critical_speed_and_a_deceleration_through_it():
    vc = stability.critical_speed_exact(ModelParams(), 100.0)
    assert vc == pytest.approx(3.13, abs=0.01)            # published parameters, 1 MPa = 100 N
    apps = [app("drag", 2.5, duration=0.4, index=0), app("drag", 3.5, duration=0.4, index=1),
            app("decel", 5.0, 0.0, duration=3.0, index=2)]
    below, above, decel = run_chunk(PAPER, NodeConfig(), apps)
    assert below["squeal"] and below["squeal_s"] == pytest.approx(0.4)
    assert 7100 < below["freq_hz"] < 7300 and below["peak_y_dot"] > 0.3
    assert below["level_db"] == pytest.approx(level_db(below["peak_y_dot"]))
    assert not above["squeal"] and above["squeal_s"] == 0.0 and above["freq_hz"] is None
    assert above["peak_y_dot"] < 0.05 and above["level_db"] < below["level_db"] - 15
    # the flag rises where the ramp reaches vc (within one assessment: <= 14 ms here) and
    # falls when the disc stops (v < v_stop at the last tick)
    t_on = (5.0 - vc) / 5.0 * 3.0
    assert 3.0 - t_on - 0.03 <= decel["squeal_s"] <= 3.0 - t_on + 0.001
    assert decel["squeal"] and 7100 < decel["freq_hz"] < 7300
    assert [m["name"] for m in below["modes"]] == ["mode"]
    assert below["modes"][0]["freq_hz"] == below["freq_hz"] and not above["modes"][0]["squeal"]
    s = summarize([below, above, decel], wall_s=1.0)
    assert (s["applications"], s["squealing"]) == (3, 2)
    assert s["occurrence_percent"] == pytest.approx(200.0 / 3.0)
    band = next(b for b in s["by_band"] if b["center_hz"] == 8000)
    assert band["count"] == 2 and band["percent"] == pytest.approx(200.0 / 3.0)
    assert sum(b["percent"] for b in s["by_band"]) == pytest.approx(s["occurrence_percent"])


def test_backward_applications_follow_the_direction_aware_law():
    """Backward (v < 0) the friction force reverses and this geometry has no mode coupling:
    the linearised growth stays ~1 1/s (< squeal_on 6 1/s), so a backward drag and a
    backward stop never squeal while the same applications forward do."""
    for v in (-0.5, -2.0, -4.0):
        assert stability.operating_point(ModelParams(), v, 100.0).max_real_part < 2.0
    apps = [app("drag", -2.0, duration=0.4, index=0), app("drag", 2.0, duration=0.4, index=1),
            app("decel", -5.0, 0.0, duration=2.0, index=2), app("decel", 5.0, 0.0, duration=2.0,
                                                                 index=3)]
    back, fwd, back_stop, fwd_stop = run_chunk(PAPER, NodeConfig(), apps)
    assert not back["squeal"] and back["squeal_s"] == 0.0 and fwd["squeal"]
    assert not back_stop["squeal"] and fwd_stop["squeal"]
    assert back["peak_y_dot"] < 0.01 * fwd["peak_y_dot"]


def test_min_squeal_s_decides_a_short_crossing():
    vc = stability.critical_speed_exact(ModelParams(), 100.0)
    a = app("decel", 3.3, 3.0, duration=0.3)        # 1 m/s^2: flagged below vc, (vc - 3) / 1 s
    (r,) = run_chunk(PAPER, NodeConfig(), [a])
    assert r["squeal_s"] == pytest.approx(vc - 3.0, abs=0.016)
    assert r["squeal"] and MIN_SQUEAL_S == 0.05
    (r2,) = run_chunk(PAPER, NodeConfig(), [a], min_squeal_s=0.2)
    assert not r2["squeal"] and r2["freq_hz"] is None and r2["squeal_s"] == r["squeal_s"]
    (r3,) = run_chunk(PAPER, NodeConfig(), [app("decel", 3.2, 3.1, duration=0.1)])
    assert 0.0 < r3["squeal_s"] < MIN_SQUEAL_S and not r3["squeal"]   # flagged ~0.03 s only


def test_pressure_moves_the_boundary():
    # 200 N: the 6 1/s crossing moves to ~4.0 m/s (README), so 3.5 m/s squeals at 2 MPa only
    lo, hi = run_chunk(PAPER, NodeConfig(), [app("drag", 3.5, pa=1e6), app("drag", 3.5, pa=2e6)])
    assert not lo["squeal"] and hi["squeal"]


# --------------------------------------------------------------------------- the node's flag
def _engine_flags(bank, config, a):
    """Each mode's squeal flag per tick from the node's own Engine, driven at 1 kHz / 2 ms ticks."""
    e = Engine(bank, config)
    tick = int(round(config.block_period * 1e9))
    n = max(1, math.ceil(a.duration / (tick * 1e-9) - 1e-9))
    flags = np.zeros((bank.n_modes, n), dtype=bool)
    for k in range(n):
        now = (k + 1) * tick
        v = a.speed_from if a.kind == "drag" else \
            a.speed_from + (a.speed_to - a.speed_from) * min(k * tick * 1e-9 / a.duration, 1.0)
        stamp = divmod(now, 10**9)
        e.tick(now, [("pressure", pack_fluid_pressure(*stamp, a.pressure)),
                     ("wheel", pack_joint_state(*stamp, "wheel", v / config.pad_radius))])
        flags[:, k] = [m.assessment.squeal for m in e.risk.modes]
    return flags


@pytest.mark.parametrize("a", [
    app("drag", 2.5, duration=0.2), app("drag", 3.5, pa=2e6, duration=0.2),
    app("decel", 5.0, 0.0, duration=2.0), app("decel", 3.5, 2.5, pa=0.5e6, duration=1.0),
    app("decel", 4.0, 3.0, pa=1.5e6, duration=0.7),
], ids=["drag_below", "drag_above_2MPa", "stop", "slow_ramp", "ramp_1.5MPa"])
def test_flags_are_the_nodes_tick_by_tick(a):
    config = NodeConfig(pad_radius=1.0)             # wheel speed = sliding speed exactly
    mine = flag_timeline(PAPER, config, a)
    assert np.array_equal(mine, _engine_flags(PAPER, config, a))


def test_bank_flags_are_the_nodes_and_each_mode_is_reported(bank2):
    config = NodeConfig(pad_radius=1.0)
    a = app("decel", 8.0, 2.0, duration=1.0)
    mine = flag_timeline(bank2, config, a)
    assert np.array_equal(mine, _engine_flags(bank2, config, a))
    assert mine[1].any() and mine[0].any() and not np.array_equal(mine[0], mine[1])
    # 5 m/s: only mode_35 (9.0 kHz, critical ~6.7 m/s) squeals
    (r,) = run_chunk(bank2, NodeConfig(), [app("drag", 5.0, duration=0.3)])
    assert [m["name"] for m in r["modes"]] == ["m7nd", "mode_35"]
    m7, m35 = r["modes"]
    assert not m7["squeal"] and m7["freq_hz"] is None and m35["squeal"]
    assert 8900 < m35["freq_hz"] < 9200 and r["squeal"] and r["freq_hz"] == pytest.approx(m35["freq_hz"], rel=0.01)
    assert band_index(r["freq_hz"]) == NOMINAL_CENTERS_HZ.index(10000)
    assert r["peak_y_dot"] > 0 and m35["peak_y_dot"] > m7["peak_y_dot"]


# --------------------------------------------------------------------------- bands and levels
def test_band_centres_and_edges():
    edges = band_edges()
    assert len(BANDS) == 12 and [b[3] for b in BANDS] == [1250, 1600, 2000, 2500, 3150, 4000, 5000,
                                                          6300, 8000, 10000, 12500, 16000]
    for k, (lo, hi, c, nom) in enumerate(BANDS):
        assert c == pytest.approx(10 ** ((31 + k) / 10)) and abs(c - nom) / nom < 0.015
        assert lo == pytest.approx(c * 10 ** -0.05) and hi == pytest.approx(c * 10 ** 0.05)
        assert lo == edges[k] and hi == edges[k + 1]
        assert band_index(lo) == k                       # an edge belongs to the upper band
        assert band_index(np.nextafter(lo, 0.0)) == (k - 1 if k else None)
        assert band_index(c) == k and band_index(np.nextafter(hi, 0.0)) == k
    assert band_index(edges[-1]) is None and band_index(20000.0) is None
    assert band_index(1000.0) is None and band_index(None) is None and band_index(math.nan) is None
    assert band_index(7168.6) == 8 and band_index(7079.0) == 7


def test_band_occurrence_is_a_percentage_of_all_applications():
    # records as a rig recording would give them: no mode entries, NaN temperature
    recs = [{"section": "a", "index": i, "kind": "drag", "speed": 1.0, "speed_to": 1.0,
             "pressure": 1e6, "temperature": math.nan, "squeal": sq, "squeal_s": 0.1 if sq else 0.0,
             "freq_hz": f, "peak_y_dot": 0.1, "level_db": 40.0}
            for i, (sq, f) in enumerate([(True, 7168.6), (True, 1000.0), (False, None),
                                         (True, band_edges()[9]), (False, None)])]
    s = summarize(recs)
    by = {b["center_hz"]: b for b in s["by_band"]}
    assert by[8000]["percent"] == 20.0 and by[10000]["percent"] == 20.0 and s["outside_bands"] == 1
    assert s["occurrence_percent"] == 60.0
    assert s["matrix"]["temperatures"] == [None] and s["matrix"]["percent"] == [[[60.0]]]
    assert s["results"][0]["temperature"] is None and s["wall_s"] is None
    assert [b["center_exact_hz"] for b in s["by_band"]][8] == pytest.approx(10 ** 3.9)


def test_level_and_dominant_frequency():
    assert level_db(1e-3) == 0.0 and level_db(1.0) == pytest.approx(60.0)
    assert level_db(0.0) == -math.inf
    fs, n = 57_000.0, 1024
    t = np.arange(n) / fs
    spec = np.abs(np.fft.rfft(np.hanning(n) * np.sin(2 * np.pi * 7168.6 * t))) ** 2
    assert dominant_frequency(spec, fs, n) == pytest.approx(7168.6, abs=5.0)
    assert dominant_frequency(np.zeros(n // 2 + 1), fs, n) is None


# --------------------------------------------------------------------------- temperature
def test_temperature_enters_through_mu_s():
    # mu_s 0.4625 at 50 degC, 0.40 at 300 degC: at 2.5 m/s mu = mu_s - 0.0625 falls below mu0 = 0.3895
    # from mu_s < 0.452, i.e. above ~92 degC
    table = TemperatureTable((50.0, 300.0), (0.4625, 0.40))
    apps = [app("drag", 2.5, temperature=t, index=i) for i, t in enumerate((50.0, 80.0, 175.0, 300.0, 900.0))]
    apps.append(app("drag", 2.5, index=5))                 # no temperature: the scalar mu_s
    recs = run_chunk(PAPER, NodeConfig(), apps, table)
    assert [r["squeal"] for r in recs] == [True, True, False, False, False, True]
    assert [r["temperature"] for r in recs] == [50.0, 80.0, 175.0, 300.0, 900.0, None]
    s = summarize(recs)
    assert s["matrix"]["temperatures"] == [None, 50.0, 80.0, 175.0, 300.0, 900.0]
    flat = run_chunk(PAPER, NodeConfig(), apps)
    assert all(r["squeal"] for r in flat)


def test_load_inputs_reads_bank_node_settings_and_table(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    k1: 2.3658e9\n    squeal_on: 8.0\n"
                 "    squeal_off: 7.0\n    force_per_pascal: 2.0e-4\n"
                 "    mu_s_temperature_c: [0.0, 1.0e2]\n    mu_s_table: [0.45, 0.47]\n")
    bank, config, table = load_inputs(f, {"c1": 1.0})
    assert config.squeal_on == 8.0 and config.force_per_pascal == 2e-4
    assert bank.shared.c1 == 1.0 and table.mu_s == (0.45, 0.47)
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    mu_s_table: [0.45]\n")
    with pytest.raises(ParameterError, match="mu_s_table in .*p.yaml needs mu_s_temperature_c"):
        load_inputs(f)


def test_node_limits_are_checked_naming_section_and_key():
    with pytest.raises(ParameterError, match=r"section 'x': pressure: .* above the node's max_pressure"):
        run_chunk(PAPER, NodeConfig(max_pressure=1e5), [app("drag", 1.0, section="x")])
    with pytest.raises(ParameterError, match=r"section 'x': speed_from: .* max_sliding_speed"):
        run_matrix([app("decel", 8.0, 0.0, section="x")], PAPER, NodeConfig(max_sliding_speed=5.0))


# --------------------------------------------------------------------------- runner and report
def _small():
    return parse_schedule({"sections": [
        {"name": "drag", "kind": "drag", "speed": [-2.0, 2.5, 3.5], "pressure": [1e6, 2e6],
         "temperature": [50, 250], "duration": 0.15},
        {"name": "stop", "kind": "decel", "speed_from": [4.0], "speed_to": 2.5, "pressure": 1e6,
         "duration": 0.5, "repeat": 2},
    ]}, "small")


def test_results_identical_for_any_worker_count_and_chunking():
    s = _small()
    table = TemperatureTable((50.0, 250.0), (0.4625, 0.43))
    one, _ = run_matrix(s, PAPER, NodeConfig(), table, workers=1, chunk_size=5)
    two, _ = run_matrix(s, PAPER, NodeConfig(), table, workers=2, chunk_size=3)
    single = [run_chunk(PAPER, NodeConfig(), [a], table)[0] for a in s.applications]
    assert one == two == single
    assert [r["index"] for r in one] == list(range(len(s)))


def test_report_files(tmp_path):
    s = _small()
    recs, wall = run_matrix(s, PAPER, NodeConfig())
    summary = summarize(recs, wall)
    paths = write_report(tmp_path / "rep", summary, recs, extra={"schedule": s.name})
    names = [p.name for p in paths]
    assert names == ["matrix.json", "applications.csv", *REPORT_FILES]
    assert all(p.stat().st_size > 0 for p in paths)
    text = (tmp_path / "rep" / "matrix.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    doc = json.loads(text)
    assert doc["schedule"] == "small" and len(doc["results"]) == len(s)
    rows = list(csv.DictReader((tmp_path / "rep" / "applications.csv").open()))
    assert len(rows) == len(s)
    assert {"section", "index", "speed", "pressure", "temperature", "squeal", "freq_hz",
            "peak_y_dot", "level_db", "modes"} <= set(rows[0])
    sq = [r for r in rows if r["squeal"] == "1"]
    assert sq and all(r["modes"].startswith("mode:") for r in sq)
    assert all(r["freq_hz"] == "" for r in rows if r["squeal"] == "0")
    assert summary["by_section"][1] == {"section": "stop", "applications": 2, "squealing": 2,
                                        "percent": 100.0}
    assert set(summary["matrix_by_kind"]) == {"drag", "decel"}


def test_cli_json(cli, tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("sections:\n  - name: drag\n    kind: drag\n    speed: [2.5, 3.5]\n"
                 "    pressure: [1.0e6]\n    duration: 0.1\n")
    code, out, err = cli("matrix", "--schedule", str(f), "--json", "--workers", "1",
                         "--out", str(tmp_path / "r"))
    assert code == 0, err
    d = json.loads(out)
    assert (d["applications"], d["squealing"], d["occurrence_percent"]) == (2, 1, 50.0)
    assert set(d["by_band"][0]) >= {"band_hz", "center_hz", "percent"} and len(d["by_band"]) == 12
    assert set(d["matrix"]) >= {"speeds", "pressures", "temperatures", "percent"}
    assert d["matrix"]["speeds"] == [2.5, 3.5] and d["matrix"]["percent"] == [[[100.0, 0.0]]]
    assert set(d["results"][0]) >= {"section", "speed", "pressure", "temperature", "squeal",
                                    "freq_hz", "peak_y_dot"}
    assert d["wall_s"] > 0 and "not a sound pressure" in d["level"]
    assert (tmp_path / "r" / "matrix.json").is_file() and len(d["report"]) == 6
    code, out, err = cli("matrix", "--schedule", str(f), "--workers", "0")
    assert code == 2 and "--workers must be in [1, 256], got 0" in err


def test_bank_results_do_not_depend_on_chunking(bank2):
    apps = [app("drag", 5.0, duration=0.1, index=0), app("decel", 8.0, 4.0, duration=0.3, index=1),
            app("drag", 2.0, pa=2e6, duration=0.12, index=2)]
    together = run_chunk(bank2, NodeConfig(), apps)
    alone = [run_chunk(bank2, NodeConfig(), [a])[0] for a in apps]
    assert together == alone
    assert all(len(r["modes"]) == 2 for r in together) and together[1]["squeal"]

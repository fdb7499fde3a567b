"""Calibrating the model to the rig (brake-squeal calibrate; brake_squeal.batch.calibrate,
batch.calibrate_search, bag.measured.measured_applications, cli.calibrate).

The known truth: the virtual rig plays ros_pkg/params/schedules/rig_calibrate.yaml (drags across
the boundary at two pressures, three stops) with the brake ros_pkg/params/truth_example.yaml
(paper.yaml with mu_s 0.02 lower, k1 and k2 x 1.03, c1 = c2 = 20 N s/m). The model under test is
ros_pkg/params/paper_damped.yaml, paper.yaml with the same damping (c1 = c2 = 20), so only mu_s
and the stiffness scale differ.
"""

import json
import math

import numpy as np
import pytest

from brake_squeal.bank import load_bank
from brake_squeal.batch import calibrate as C
from brake_squeal.batch import calibrate_search as S
from brake_squeal.batch.dyno import load_inputs
from brake_squeal.batch.executor import open_executor
from brake_squeal.errors import ParameterError
from brake_squeal.params import PAPER_PARAMS_FILE
from brake_squeal.schedule import SCHEDULES_DIR
from brake_squeal.temperature import TemperatureTable

TRUTH_FILE = PAPER_PARAMS_FILE.parent / "truth_example.yaml"
SCHEDULE = SCHEDULES_DIR / "rig_calibrate.yaml"
TRUTH = load_bank(TRUTH_FILE).modes[0]
PAPER = load_bank(PAPER_PARAMS_FILE).modes[0]
TRUTH_SCALE = TRUTH.k1 / PAPER.k1


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """(recording, damped model file) of the known truth."""
    from brake_squeal.cli import main
    d = tmp_path_factory.mktemp("calibrate")
    rec = d / "truth.mcap"
    assert main(["rig", "--truth", str(TRUTH_FILE), "--schedule", str(SCHEDULE), "--record",
                 str(rec), "--seed", "1"]) == 0
    model = PAPER_PARAMS_FILE.parent / "paper_damped.yaml"
    p = load_bank(model).modes[0]
    assert p == PAPER.replace(c1=20.0, c2=20.0) and p.c1 == TRUTH.c1 and p.c2 == TRUTH.c2
    return rec, model


@pytest.fixture(scope="module")
def measured(rig):
    from brake_squeal.bag.measured import measured_applications
    apps, warnings, _ = measured_applications(rig[0], rig[1], 20.0)
    return apps


def calibrate_json(cli, rig, *extra):
    code, out, err = cli("calibrate", str(rig[0]), "--params", str(rig[1]),
                         "--mic-pa-per-full-scale", "20", "--samples", "1024", "--seed", "3",
                         "--workers", "1", "--json", *extra)
    assert code == 0, err
    return json.loads(out)


# ------------------------------------------------------------------ the known truth
def test_a_known_truth_is_recovered_inside_its_intervals(cli, rig, tmp_path):
    out = tmp_path / "CAL.yaml"
    d = calibrate_json(cli, rig, "--free", "mu_s", "--free-scale", "k1,k2", "--out", str(out),
                       "--plot-dir", str(tmp_path / "plots"))
    mu, sc = d["parameters"]["mu_s"], d["parameters"]["scale:k1,k2"]
    assert mu["interval"][0] <= TRUTH.mu_s <= mu["interval"][1], mu
    assert sc["interval"][0] <= TRUTH_SCALE <= sc["interval"][1], sc
    assert mu["interval"][0] <= mu["value"] <= mu["interval"][1]
    assert (mu["interval"][1] - mu["interval"][0]) / 2 <= 0.005
    assert (sc["interval"][1] - sc["interval"][0]) / 2 <= 0.005
    assert mu["identifiable"] and sc["identifiable"]
    assert d["before"]["agreement_percent"] < 70.0 <= 95.0 <= d["after"]["agreement_percent"]
    assert d["before"]["frequency_error_pct"]["median"] > 1.0
    assert d["after"]["frequency_error_pct"]["median"] < 0.5
    assert set(d["before"]) >= {"agreement_percent", "confusion", "frequency_error_pct"}
    assert len(d["applications"]) == 25 and {"engine", "samples", "wall_s"} <= set(d)
    lc = d["limit_cycle_factor"]         # the limit cycle runs below the linearised frequency
    assert 0.995 < lc["min"] <= lc["median"] < 1.0 and lc["max"] < 1.0002
    # the file: the node, matrix and study take it; it holds the calibrated values
    bank, _config, _table = load_inputs(out)
    p = bank.modes[0]
    assert p.mu_s == pytest.approx(mu["value"], rel=1e-12)
    assert p.k1 / PAPER.k1 == pytest.approx(sc["value"], rel=1e-12)
    assert p.k2 / PAPER.k2 == pytest.approx(sc["value"], rel=1e-12) and p.c1 == 20.0
    head = out.read_text().splitlines()[:4]
    assert any(str(rig[0]) in line for line in head) and any("agreement" in line for line in head)
    assert sorted(x.name for x in (tmp_path / "plots").iterdir()) == sorted(
        __import__("brake_squeal.batch.calibrate_plots", fromlist=["FILES"]).FILES)


def test_an_unidentifiable_pair_is_flagged(cli, rig):
    d = calibrate_json(cli, rig, "--free", "mu_s,theta")
    mu, th = d["parameters"]["mu_s"], d["parameters"]["theta"]
    assert not mu["identifiable"] and not th["identifiable"]
    r = d["correlation"]["mu_s|theta"]
    assert r is not None and abs(r) > 0.9
    assert any("mu_s and theta cannot be told apart" in n for n in d["notes"])
    assert d["after"]["agreement_percent"] >= 95.0


def test_the_same_on_any_cluster(measured, rig, tmp_path, cli):
    """In process, on an embedded cluster and on an external one (``dask scheduler`` and two
    ``dask worker`` processes on 127.0.0.1): bit for bit, through the API and the command."""
    from test_study import Cluster
    bank, config, table = load_inputs(rig[1])
    free = C.parse_free(["mu_s"], ["k1,k2"], bank, table)
    prob = C.build_problem(measured, bank, config, table, free, config.match_tolerance_pct)

    def run(ex):
        r = S.run_calibration(prob, measured, bank, table, ex, samples=512, seed=5)
        return r.values, r.scores, r.best

    with open_executor(1) as ex:
        ref = run(ex)
    cluster = Cluster(tmp_path)
    try:
        for ex in (open_executor(2), open_executor(scheduler=cluster.address)):
            with ex:
                got = run(ex)
                assert ex.workers == 2
            assert np.array_equal(got[0], ref[0]) and np.array_equal(got[2], ref[2])
            for k in ref[1]:
                assert np.array_equal(got[1][k], ref[1][k], equal_nan=True), k
        argv = ["--free", "mu_s", "--free-scale", "k1,k2", "--samples", "256"]
        here = calibrate_json(cli, rig, *argv)
        code, out, err = cli("calibrate", str(rig[0]), "--params", str(rig[1]),
                             "--mic-pa-per-full-scale", "20", "--seed", "3", "--scheduler",
                             cluster.address, "--json", *argv)
        assert code == 0, err
        there = json.loads(out)
        assert there["engine"]["kind"] == "scheduler" and there["engine"]["workers"] == 2
        assert there["parameters"] == here["parameters"] and there["after"] == here["after"]
        assert there["applications"] == here["applications"]
    finally:
        cluster.stop()


# ------------------------------------------------------------------ the free parameters
def test_free_parameters_scales_bank_modes_and_table_entries():
    bank, _c, _t = load_inputs(PAPER_PARAMS_FILE)
    table = TemperatureTable((50.0, 150.0), (0.44, 0.48))
    free = C.parse_free(["mu_k,theta=0.001:0.003"], ["k1,k2=0.9:1.1"], bank, TemperatureTable())
    assert [f.name for f in free] == ["mu_k", "theta", "scale:k1,k2"]
    assert free[0].low == pytest.approx(0.0225) and free[0].high == pytest.approx(0.0275)
    assert (free[1].low, free[1].high) == (0.001, 0.003) and free[2].scale
    assert C.parse_free(["mu_s_table[1]"], [], bank, table)[0].start == 0.48
    cases = [(["nope"], [], "unknown model parameter"), (["F_brake"], [], "fixed by the recordings"),
             (["mu_s=0.5:0.4"], [], "LOW must be below HIGH"),
             (["mu_s=0.5:0.6"], [], "outside its bounds"), (["c1"], [], "give bounds"),
             (["k1"], ["k1,k2"], "free twice"), (["mu_s_table[0]"], [], "no temperature table"),
             ([], [], "nothing to calibrate")]
    for fr, sc, match in cases:
        with pytest.raises(ParameterError, match=match):
            C.parse_free(fr, sc, bank, TemperatureTable())
    with pytest.raises(ParameterError, match="fixed by the file's temperature table"):
        C.parse_free(["mu_s"], [], bank, table)


def test_a_temperature_table_entry_is_learned_from_applications_at_its_temperature():
    """Synthetic applications: squeal measured where the truth table's mu_s(T) makes the
    linearisation unstable; the model's entry at 150 degC is recovered."""
    bank, config, _t = load_inputs(PAPER_PARAMS_FILE)
    bank = bank.replace_shared(c1=20.0, c2=20.0) if bank.single else bank
    truth = TemperatureTable((50.0, 150.0), (0.4625, 0.44))
    from brake_squeal import assessment
    apps = []
    for t in (50.0, 150.0):
        p = truth.bank_at(bank, t).modes[0]
        vc = assessment.critical_speed(p, force=100.0, threshold=config.squeal_on)
        for dv in (-0.3, -0.12, -0.04, 0.04, 0.12, 0.3):
            apps.append({"recording": "synthetic", "index": len(apps), "kind": "drag",
                         "speed_from": vc + dv, "speed_to": vc + dv, "duration_s": 1.0,
                         "pressure_pa": 1e6, "temperature_c": t, "measured_squeal": dv < 0,
                         "measured_freq_hz": None})
    model = TemperatureTable((50.0, 150.0), (0.4625, 0.4625))
    free = C.parse_free(["mu_s_table[1]=0.42:0.48"], [], bank, model)
    prob = C.build_problem(apps, bank, config, model, free, 3.0)
    with open_executor(1) as ex:
        res = S.run_calibration(prob, apps, bank, model, ex, samples=256, seed=1)
    params, _corr, notes = S.identifiability(res)
    iv = params["mu_s_table[1]"]["interval"]
    assert iv[0] <= 0.44 <= iv[1] and iv[1] - iv[0] < 0.01
    assert res.after["errors"] == 0 and res.before["errors"] == 3
    assert any("no squeal frequency" in n for n in notes)
    assert C.changes_of(prob, res.best, bank, model)["mu_s_table"][0] == 0.4625


# ------------------------------------------------------------------ bad input, one-sided data
def test_bad_input_one_line_exit_2(cli, rig, tmp_path):
    from bagtools import synthetic_run
    from mictools import App, calibrator_recording, rig_recording
    no_mic = tmp_path / "no_mic.mcap"
    synthetic_run(no_mic, duration_s=0.3)
    cal = tmp_path / "cal.mcap"
    calibrator_recording(cal, 10.0, seconds=1.0)
    idle = tmp_path / "idle.mcap"
    rig_recording(idle, [App(3.0, 5e3)])
    base = ["--params", str(rig[1]), "--workers", "1"]
    cases = [([str(no_mic), "--free", "mu_s"], "no microphone"),
             ([str(cal), "--free", "mu_s"], "no inputs"),
             ([str(idle), "--free", "mu_s"], "no brake application"),
             ([str(rig[0]), "--free", "zeta"], "unknown model parameter"),
             ([str(rig[0]), "--free", "F_brake"], "fixed by the recordings"),
             ([str(rig[0]), "--free", "mu_s=0.5:0.4"], "LOW must be below HIGH"),
             ([str(rig[0]), "--free", "mu_s=0.30:0.40"], "outside its bounds")]
    for argv, match in cases:
        code, out, err = cli("calibrate", *argv, *base)
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert "Traceback" not in err and not out


@pytest.mark.parametrize("squeals", [False, True], ids=["nothing_squeals", "everything_squeals"])
def test_one_sided_data_still_calibrates_and_says_what_it_cannot_learn(cli, tmp_path, squeals):
    from mictools import App, rig_recording
    f = tmp_path / "one_sided.mcap"
    tone = (7200.0, 85.0) if squeals else None
    rig_recording(f, [App(v, 1e6, tone=tone) for v in (2.0, 3.2, 3.6)], channels=1, mic_channel=0)
    code, out, err = cli("calibrate", str(f), "--free", "mu_s", "--mic-pa-per-full-scale", "10",
                         "--samples", "128", "--workers", "1", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert not d["parameters"]["mu_s"]["identifiable"]
    side = "every application squealed" if squeals else "no application squealed"
    assert any(side in n for n in d["notes"]), d["notes"]
    assert math.isfinite(d["after"]["agreement_percent"])


def test_a_bank_mode_is_calibrated_and_written_back_into_the_bank_file(tmp_path):
    """Synthetic drags measured against a bank whose second mode's k2 is 0.3 % higher:
    modes.<name>.k2 is recovered and the file written keeps the bank's nested groups."""
    from brake_squeal import assessment
    from brake_squeal.cli.calibrate import write_calibrated
    path = PAPER_PARAMS_FILE.parent / "bank_example.yaml"
    bank, config, table = load_inputs(path)
    name = bank.names[1]
    truth = bank.replace_mode(name, k2=bank.mode(name).k2 * 1.003)
    speeds = np.linspace(0.5, 6.0, 40)
    g, f = assessment.assess_grid(assessment.param_matrix(truth.modes), speeds, 100.0)
    g = g.reshape(bank.n_modes, -1)
    apps = [{"recording": "synthetic", "index": j, "kind": "drag", "speed_from": v, "speed_to": v,
             "duration_s": 1.0, "pressure_pa": 1e6, "temperature_c": math.nan,
             "measured_squeal": bool(g[:, j].max() >= config.squeal_on),
             "measured_freq_hz": float(f[int(np.argmax(g[:, j])), j])
             if g[:, j].max() >= config.squeal_on else None} for j, v in enumerate(speeds)]
    key = f"modes.{name}.k2"
    k2 = bank.mode(name).k2
    free = C.parse_free([f"{key}={k2 * 0.99}:{k2 * 1.01}"], [], bank, table)
    prob = C.build_problem(apps, bank, config, table, free, 3.0)
    with open_executor(1) as ex:
        res = S.run_calibration(prob, apps, bank, table, ex, samples=256, seed=2)
    params, _c, _n = S.identifiability(res)
    iv = params[key]["interval"]
    assert iv[0] <= k2 * 1.003 <= iv[1], (iv, k2 * 1.003)
    out = tmp_path / "CAL.yaml"
    write_calibrated(out, path, C.changes_of(prob, res.best, bank, table), "calibrated\nbank")
    cal, _cfg, _t = load_inputs(out)
    assert cal.names == bank.names and cal.mode(name).k2 == pytest.approx(res.best[0], rel=1e-12)
    assert cal.mode(bank.names[0]) == bank.mode(bank.names[0])
    assert "modes:" in out.read_text() and out.read_text().startswith("# calibrated")

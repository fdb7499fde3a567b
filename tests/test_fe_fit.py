"""Fitting a bank to an FE CEA export: the CSV, the curve fit, skips, ``fit --fe-csv``."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from brake_squeal import bank, fe_cea, fitting, model
from brake_squeal.errors import ParameterError
from brake_squeal.params import FITTED_PARAMS_FILE, ModelParams, load_params

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_CSV = ROOT / "ros_pkg" / "params" / "fe_cea_example.csv"
EXAMPLE_BANK = ROOT / "ros_pkg" / "params" / "bank_example.yaml"
FITTED = {"k1": 2365785127.8287535, "k2": 2086208002.352519, "theta": 0.0017653237684450566}
#: A second known mode, far from the paper's (4122 Hz, mu0 = 0.433, Re(0.9) = 588 1/s).
OTHER = ModelParams(k1=7.7e8, k2=7.0e8, theta=0.004)
THREE_TARGETS = "mode,mu,freq_hz,real_part\nm7nd,0.2,7168.6,0\nm7nd,0.4,7168.6,0\nm7nd,0.9,7213.0,713.41\n"


def _rows(name, p, mu, branches="both", below="lower", noise=False, seed=0):
    m, f, r = fe_cea.model_rows(p, mu, branches, below)
    if noise:
        rng = np.random.default_rng(seed)
        f = f + rng.normal(0.0, 2e-4 * f)                         # 0.02 % frequency noise
        r = np.where(r != 0.0, r + rng.normal(0.0, 0.01 * np.abs(r) + 0.02), 0.0)   # 1 % + 0.02 1/s
    return [(name, a, b, c) for a, b, c in zip(m, f, r)]


def _csv(tmp_path, rows, name="fe.csv"):
    path = tmp_path / name
    fe_cea.write_fe_csv(path, rows)
    return path


def _write(tmp_path, text, name="fe.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------- the core
@pytest.mark.parametrize("p", [ModelParams(), ModelParams(c1=2.0, c2=1.0)], ids=["undamped", "damped"])
def test_upper_eigenvalues_are_the_models(p):
    mu = np.linspace(0.0, 1.0, 41)
    lam = fitting.upper_eigenvalues(p, mu)
    for m, row in zip(mu, lam):
        ref = model.eigenvalues(p, m)
        ref = ref[ref.imag > 0]
        assert len(ref) == 2
        for lam_i in row:                  # each one is one of the model's (nearest within 1e-9)
            assert np.min(np.abs(ref - lam_i)) < 1e-9 * abs(lam_i) + 1e-3
    assert np.all(lam[:, 0].imag <= lam[:, 1].imag)


@pytest.mark.parametrize("branches,below", [("both", "lower"), ("unstable", "lower"), ("unstable", "upper")])
@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
@pytest.mark.parametrize("truth", [load_params(FITTED_PARAMS_FILE), OTHER], ids=["7nd", "4khz"])
def test_round_trip_recovers_the_targets(tmp_path, truth, noise, branches, below):
    path = _csv(tmp_path, _rows("7", truth, np.linspace(0.0, 1.0, 71), branches, below, noise, seed=3))
    report = fe_cea.fit_fe_modes(path)
    assert not report.skipped and [f.name for f in report.fits] == ["mode_7"]
    got, want = report.fits[0].fit.achieved, fitting.achieved_values(truth)
    assert got["coalescence_hz"] == pytest.approx(want["coalescence_hz"], rel=1e-3)
    assert got["hopf_mu"] == pytest.approx(want["hopf_mu"], abs=0.005)
    assert got["re_at_mu_0_9"] == pytest.approx(want["re_at_mu_0_9"], rel=0.02)
    if not noise:      # exact data: the parameters themselves come back
        p = report.fits[0].params
        for k in ("k1", "k2", "theta"):
            assert getattr(p, k) == pytest.approx(getattr(truth, k), rel=1e-6)
        assert report.fits[0].fit.rms_residual["freq_hz"] < 1e-3


def test_three_target_csv_gives_the_direct_fit_of_fitted_yaml(tmp_path):
    """The three-target form: rows (stable marker, Hopf row with real part 0, real-part row)."""
    modes = fe_cea.read_fe_csv(_write(tmp_path, THREE_TARGETS))
    assert fe_cea.is_three_target_form(modes[0])
    f = fe_cea.fit_fe_modes(modes).fits[0]
    assert f.fit.method == "direct"
    for k, v in FITTED.items():
        assert getattr(f.params, k) == pytest.approx(v, rel=1e-9)
    a = f.fit.achieved
    assert a["coalescence_hz"] == pytest.approx(7168.6, rel=1e-9)
    assert a["hopf_mu"] == pytest.approx(0.4, rel=1e-9)
    assert a["re_at_mu_0_9"] == pytest.approx(713.41, rel=1e-9)
    assert f.fit.mu_report == 0.9
    # frequencies of the marker and real-part rows are not used
    other = THREE_TARGETS.replace("0.2,7168.6", "0.0,5000").replace("7213.0", "9999")
    g = fe_cea.fit_fe_modes(fe_cea.read_fe_csv(_write(tmp_path, other, "b.csv"))).fits[0]
    assert g.params.k1 == pytest.approx(f.params.k1, rel=1e-9)


@pytest.mark.parametrize("rows,form", [
    ([(0.2, 0.0), (0.4, 0.0), (0.9, 713.41)], True),
    ([(0.2, -1.0), (0.4, 0.0), (0.9, 713.41)], True),
    ([(0.2, 0.0), (0.4, 5.0), (0.9, 713.41)], False),      # no row exactly at the Hopf point
    ([(0.2, 0.0), (0.4, 0.0), (0.9, 0.0)], False),         # stable
    ([(0.2, 0.0), (0.4, 0.0), (0.6, 100.0), (0.9, 713.41)], False),
])
def test_three_target_rule(tmp_path, rows, form):
    path = _csv(tmp_path, [("a", m, 7168.6, r) for m, r in rows])
    assert fe_cea.is_three_target_form(fe_cea.read_fe_csv(path)[0]) is form


@pytest.mark.parametrize("raw,name", [("12", "mode_12"), ("12.0", "mode_12"), ("7-ND", "mode_7_ND"),
                                      ("m7nd", "m7nd"), ("disc mode 3", "disc_mode_3"),
                                      ("_x", "x")])
def test_mode_names_are_ros_parameter_groups(raw, name):
    assert fe_cea.mode_name(raw) == name
    assert bank.check_mode_name(name) == name


def test_two_ids_one_name_is_an_error(tmp_path):
    rows = _rows("7-ND", OTHER, [0, 0.5, 1]) + _rows("7 ND", OTHER, [0, 0.5, 1])
    with pytest.raises(ParameterError, match="both become mode name 'mode_7_ND'"):
        fe_cea.read_fe_csv(_csv(tmp_path, rows))


def test_rows_in_any_order_and_extra_columns(tmp_path):
    rows = _rows("12", OTHER, np.linspace(0, 1, 21))
    text = "Real_Part , FREQ_HZ,comment,mu,mode\n" + "".join(
        f"{r},{f},x,{m},{n}\n" for n, m, f, r in reversed(rows))
    modes = fe_cea.read_fe_csv(_write(tmp_path, text))
    assert modes[0].name == "mode_12" and modes[0].label == "12" and modes[0].n_mu == 21
    assert np.all(np.diff(modes[0].mu) >= 0)
    assert fe_cea.fit_fe_modes(modes).fits[0].params.k1 == pytest.approx(OTHER.k1, rel=1e-6)


def test_four_modes_of_71_points_fit_in_under_2_s(tmp_path):
    truths = [OTHER, load_params(FITTED_PARAMS_FILE), OTHER.replace(theta=0.008),     # mu0 0.22
              load_params(FITTED_PARAMS_FILE).replace(k1=4e9, k2=3.5e9)]
    rows = []
    for i, p in enumerate(truths):
        rows += _rows(str(i + 1), p, np.linspace(0, 0.7 if i % 2 else 1.0, 71),
                      "both" if i < 2 else "unstable", noise=True, seed=i)
    modes = fe_cea.read_fe_csv(_csv(tmp_path, rows))
    t0 = time.perf_counter()
    report = fe_cea.fit_fe_modes(modes)
    elapsed = time.perf_counter() - t0
    assert len(report.fits) == 4 and not report.skipped
    assert elapsed < 2.0
    assert report.fits[1].fit.mu_report == pytest.approx(0.7)      # data stops below 0.9


# --------------------------------------------------------------- skipping
def test_stable_and_unreachable_modes_are_skipped_with_reasons(tmp_path):
    mu = np.linspace(0, 1, 51)
    stable = [("quiet", m, 4000.0 + 10 * m, -1.0) for m in mu]
    ramp = [("ramp", m, 5000.0 + 500 * m, 800 * np.sqrt(max(m - 0.4, 0.0))) for m in mu]
    report = fe_cea.fit_fe_modes(_csv(tmp_path, _rows("good", OTHER, mu) + stable + ramp))
    assert [f.name for f in report.fits] == ["good"]
    reasons = {s.name: s.reason for s in report.skipped}
    assert "no positive real part" in reasons["quiet"]
    assert "cannot reach" in reasons["ramp"] and "% of the data range" in reasons["ramp"]
    # a looser limit keeps it
    loose = fe_cea.fit_fe_modes(_csv(tmp_path, ramp, "r.csv"), rms_limit=0.5)
    assert [f.name for f in loose.fits] == ["ramp"]


def test_cli_skips_stable_mode_on_stderr_and_in_json(cli, tmp_path):
    mu = np.linspace(0, 1, 31)
    path = _csv(tmp_path, _rows("12", OTHER, mu) + [("13", m, 4000.0, 0.0) for m in mu])
    code, out, err = cli("fit", "--fe-csv", str(path), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [m["name"] for m in d["modes"]] == ["mode_12"]
    assert d["skipped"] == [{"name": "mode_13", "reason": d["skipped"][0]["reason"]}]
    assert "no positive real part" in d["skipped"][0]["reason"]
    assert "skipped mode mode_13 (13): no positive real part" in err


def test_cli_all_skipped_exits_2(cli, tmp_path):
    mu = np.linspace(0, 1, 11)
    path = _csv(tmp_path, [("a", m, 4000.0, -0.5) for m in mu] + [("b", m, 5000.0, 0.0) for m in mu])
    code, out, err = cli("fit", "--fe-csv", str(path), "--out", str(tmp_path / "bank.yaml"))
    assert code == 2
    assert "skipped mode a" in err and "skipped mode b" in err
    assert err.strip().splitlines()[-1].startswith("brake-squeal fit: error: no mode left to fit")
    assert not (tmp_path / "bank.yaml").exists()


# --------------------------------------------------------------- bad input
_GOOD = "mode,mu,freq_hz,real_part\n1,0,4000,0\n1,0.5,4001,0\n1,1,4002,100\n"


@pytest.mark.parametrize("text,where,what", [
    ("mode,mu,freq_hz\n1,0,4000\n", "row 1, column 'real_part'", "missing from the header"),
    ("mode,freq_hz,real_part\n1,4000,0\n", "row 1, column 'mu'", "missing from the header"),
    (_GOOD.replace("4001", "abc"), "row 3, column 'freq_hz'", "not a number: 'abc'"),
    (_GOOD.replace("1,1,4002,100", "1,1,4002,"), "row 4, column 'real_part'", "not a number"),
    (_GOOD.replace("1,1,4002,100", "1,1,4002"), "row 4, column 'real_part'", "not a number"),
    (_GOOD.replace("4002,100", "4002,nan"), "row 4, column 'real_part'", "not finite"),
    (_GOOD.replace("1,0.5,", "1,inf,"), "row 3, column 'mu'", "not finite"),
    (_GOOD.replace("4001", "-4001"), "row 3, column 'freq_hz'", "negative frequency"),
    (_GOOD.replace("1,0.5,", "1,-0.5,"), "row 3, column 'mu'", "must be >= 0"),
    (_GOOD.replace("1,0.5,", "1,1,"), "row 2, column 'mu'", "mode 1 has 2 distinct mu"),
    (_GOOD + "1,0,4010,0\n1,0,4020,0\n", "row 6, column 'mu'", "a third row for mode 1 at mu = 0"),
    (_GOOD.replace("1,0.5,", ",0.5,"), "row 3, column 'mode'", "empty mode id"),
    ("", "row 1", "empty file"),
    ("mode,mu,freq_hz,real_part\n", "row 2", "no data rows"),
])
def test_bad_csv_one_line_naming_file_row_column_exit_2(cli, tmp_path, text, where, what):
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError, match="row"):
        fe_cea.read_fe_csv(path)
    code, out, err = cli("fit", "--fe-csv", str(path))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"{path}: {where}" in err and what in err


@pytest.mark.parametrize("argv,match", [
    (["--fe-csv", "/no/such.csv"], "FE CEA file not found: /no/such.csv"),
    (["--modes", "1"], "--modes need(s) --fe-csv"),
    (["--masses", "1,1"], "--masses need(s) --fe-csv"),
    (["--fe-csv", "{csv}", "--method", "rsm"], "--method rsm does not apply"),
    (["--fe-csv", "{csv}", "--target-mu0", "0.3"], "--target-mu0: with --fe-csv"),
    (["--fe-csv", "{csv}", "--masses", "1.2"], "--masses expects M1,M2"),
    (["--fe-csv", "{csv}", "--masses", "1.2,-1"], "--masses m2 must be > 0"),
    (["--fe-csv", "{csv}", "--modes", "nope"], "--modes: no mode 'nope' in the file"),
    (["--fe-csv", "{csv}", "--rms-limit", "0"], "--rms-limit must be > 0"),
])
def test_bad_options_exit_2(cli, tmp_path, argv, match):
    csv_path = _csv(tmp_path, _rows("1", OTHER, [0, 0.5, 1]))
    code, out, err = cli("fit", *[a.replace("{csv}", str(csv_path)) for a in argv])
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------- CLI
@pytest.fixture
def two_modes(tmp_path):
    mu = np.linspace(0, 1, 41)
    rows = _rows("12", OTHER, mu) + _rows("m7nd", load_params(FITTED_PARAMS_FILE), mu, "unstable")
    return _csv(tmp_path, rows, "two.csv")


def test_cli_json_schema(cli, two_modes):
    code, out, err = cli("fit", "--fe-csv", str(two_modes), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert {"modes", "skipped"} <= set(d) and d["skipped"] == []
    assert [m["name"] for m in d["modes"]] == ["mode_12", "m7nd"]
    for m in d["modes"]:
        assert {"name", "params", "achieved", "rms_residual"} <= set(m)
        assert set(m["params"]) == set(bank.MODE_FIELDS)
        assert set(m["achieved"]) == {"coalescence_hz", "hopf_mu", "re_at_mu_0_9"}
        assert set(m["rms_residual"]) == {"freq_hz", "real_part"}
        assert all(isinstance(v, float) for v in m["achieved"].values())
    assert d["modes"][1]["achieved"]["hopf_mu"] == pytest.approx(0.4, abs=1e-6)


def test_cli_modes_selection_and_masses(cli, two_modes):
    code, out, err = cli("fit", "--fe-csv", str(two_modes), "--modes", "m7nd,12", "--json")
    assert code == 0, err
    assert [m["name"] for m in json.loads(out)["modes"]] == ["m7nd", "mode_12"]
    code, out, err = cli("fit", "--fe-csv", str(two_modes), "--modes", "mode_12", "--masses", "0.6,0.5",
                         "--json")
    d = json.loads(out)
    assert [m["name"] for m in d["modes"]] == ["mode_12"]
    p = d["modes"][0]["params"]
    assert (p["m1"], p["m2"]) == (0.6, 0.5)
    # halving the masses halves the stiffnesses for the same curves
    assert p["k1"] == pytest.approx(OTHER.k1 / 2, rel=1e-6)


def test_cli_out_is_a_bank_and_plot_dir(cli, tmp_path, two_modes):
    out = tmp_path / "bank.yaml"
    code, text, err = cli("fit", "--fe-csv", str(two_modes), "--out", str(out), "--set", "F_brake=50",
                          "--plot-dir", str(tmp_path / "plots"))
    assert code == 0, err
    assert "mode_12" in text and "wrote" in text
    b = bank.load_bank(out)
    assert b.names == ("mode_12", "m7nd") and not b.single
    assert b.mode("mode_12").k1 == pytest.approx(OTHER.k1, rel=1e-6)
    assert b.shared.F_brake == 50.0
    head = out.read_text().splitlines()[0]
    assert head.startswith("# brake_squeal bank from `brake-squeal fit --fe-csv") and "F_brake=50" in head
    assert "mode_12 (FE mode 12):" in out.read_text()
    png = tmp_path / "plots" / "fe_fit.png"
    assert png.stat().st_size > 10_000
    code, _, err = cli("fit", "--fe-csv", str(two_modes), "--out", str(out))
    assert code == 2 and "exists; pass --force" in err
    code, _, err = cli("fit", "--fe-csv", str(two_modes), "--out", str(out), "--force")
    assert code == 0, err


# ------------------------------------------------------------ example data
#: Agreement of a regenerated example CSV with the shipped one, relative to each row's
#: eigenvalue magnitude |lambda| = 2 pi f. The rows are CEA loci computed with LAPACK, and
#: many sit at or near a coalescence: a double eigenvalue, where a perturbation of relative
#: size EPS (another BLAS kernel, another FMA contraction) moves the eigenvalues by
#: O(sqrt(EPS)) relative, not O(EPS). Seen: mode 9 at mu = 0.44, real part -0.437382 on one
#: CPU and -0.437205 on another (1.8e-4 1/s at |lambda| = 2.6e4 1/s: 0.46 sqrt(EPS)). The
#: bound is 8 sqrt(EPS) |lambda| (LAPACK's backward error is a small multiple of EPS); the
#: CSV's 6 decimals (5e-7) are below it. Modes, mu grids, sources and row order are exact.
CSV_SQRT_EPS_FACTOR = 8.0


def _assert_same_csv(got_path, want_path):
    import csv
    got = list(csv.DictReader(got_path.open()))
    want = list(csv.DictReader(want_path.open()))
    assert len(got) == len(want)
    tol_rel = CSV_SQRT_EPS_FACTOR * np.sqrt(np.finfo(float).eps)
    for i, (g, w) in enumerate(zip(got, want)):
        assert (g["mode"], g["mu"], g["source"]) == (w["mode"], w["mu"], w["source"]), i
        lam = 2.0 * np.pi * abs(float(w["freq_hz"]))
        for k in ("freq_hz", "real_part"):
            assert abs(float(g[k]) - float(w[k])) <= tol_rel * lam + 5e-7, (i, k, g[k], w[k])


def test_example_csv_regenerates_and_the_bank_is_its_fit(tmp_path):
    csv_path = tmp_path / "example.csv"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_fe_example.py"), "--out", str(csv_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    _assert_same_csv(csv_path, EXAMPLE_CSV)
    report = fe_cea.fit_fe_modes(EXAMPLE_CSV)
    assert not report.skipped
    shipped = bank.load_bank(EXAMPLE_BANK)
    assert shipped.names == tuple(f.name for f in report.fits) and len(shipped) == 8
    # The shipped bank is the fit of this CSV. A least-squares minimum pins its parameters
    # only to ~sqrt(EPS) times the condition of its Jacobian (the cost is quadratic in them,
    # so the iteration stops once a step no longer lowers it): theta and the stiffness ratio
    # trade off along a long valley of the cost (both move the Hopf point), and refits on
    # two CPUs differed by 9e-7 relative in theta, 5e-9 in k1. So the parameters agree to
    # 1e-5 relative, and what the fit is for, the model's RMS residuals against the data,
    # to 1e-6 relative of the data's scale (the valley is flat in the cost).
    for f in report.fits:
        mode = shipped.mode(f.name)
        for k in ("k1", "k2", "theta", "m1", "m2"):
            assert getattr(mode, k) == pytest.approx(getattr(f.params, k), rel=1e-5), (f.name, k)
        if f.fit.method == "curve":
            sf, sr = f.fit.scales["freq_hz"], f.fit.scales["real_part"]
            df, dr = fitting.curve_residuals(mode, f.data.mu, f.data.freq_hz, f.data.real_part,
                                             (sf, sr))
            assert np.sqrt(np.mean(df ** 2)) == pytest.approx(f.fit.rms_residual["freq_hz"], abs=1e-6 * sf)
            assert np.sqrt(np.mean(dr ** 2)) == pytest.approx(f.fit.rms_residual["real_part"], abs=1e-6 * sr)
    m7 = shipped.mode("m7nd")
    for k, v in FITTED.items():
        assert getattr(m7, k) == pytest.approx(v, rel=1e-9)
    assert all(s.startswith("synthetic") for f in report.fits if f.name != "m7nd" for s in f.data.notes)
    text = EXAMPLE_BANK.read_text()
    assert "synthetic: invented for the example" in text


def test_example_modes_squeal_in_different_speed_ranges():
    report = fe_cea.fit_fe_modes(EXAMPLE_CSV)
    mu0 = np.array([f.fit.achieved["hopf_mu"] for f in report.fits])
    assert np.all(mu0 < 0.4625)                        # each can squeal with mu(v) = mu_s - mu_k v
    v_c = (0.4625 - mu0) / 0.025
    assert v_c.min() < 1.5 and v_c.max() > 6.0
    f09 = [fitting.upper_eigenvalues(f.params, [0.9])[0].imag.max() / (2 * np.pi) for f in report.fits]
    paper = [4060.2, 5525.5, 7213.0, 8429.0, 9042.1, 11056, 11198, 11496]
    assert np.allclose(f09, paper, rtol=0.01)            # the paper's list, within the drift

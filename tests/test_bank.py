"""The bank of minimal models: the bank file, a bank of one keeping the single-mode
engine's behaviour (stored values, stated tolerances), per-mode risk against each mode's
linearisation, the superposition."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from brake_squeal import cea, stability
from brake_squeal.assessment import BankLinearisation
from brake_squeal.bank import Bank, bank_from_values, flat_values, flatten, load_bank
from brake_squeal.bag.reader import Bag
from brake_squeal.bag.resimulate import resimulate
from brake_squeal.errors import ParameterError
from brake_squeal.params import FITTED_PARAMS_FILE, PAPER_PARAMS_FILE, ModelParams, load_params
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.sim.config import NodeConfig, from_values, parameters_from_record, run_parameters
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.risk import RiskLevel

import goldens
from banktools import THREE_MODES, bank_file, make_bank

ROOT = Path(__file__).resolve().parent.parent
MS = 1_000_000


@pytest.fixture(scope="module")
def bank3():
    return make_bank()


# ------------------------------------------------------------------ the bank file
def test_single_mode_files_are_a_bank_of_one():
    for f in (PAPER_PARAMS_FILE, FITTED_PARAMS_FILE):
        b = load_bank(f)
        assert b.single and b.names == ("mode",) and b.modes[0] == load_params(f)
        assert flat_values(b) == load_params(f).to_dict()


def test_bank_file_round_trip(tmp_path, bank3):
    path, bank = bank_file(tmp_path / "b.yaml", extra={"squeal_on": 7.0})
    assert load_bank(path, other_keys={"squeal_on"}) == bank3
    b, c, values = from_values(__import__("yaml").safe_load(path.read_text())
                               ["brake_squeal_node"]["ros__parameters"])
    assert b == bank3 and c.squeal_on == 7.0
    assert values["modes.mid.k1"] == bank3.mode("mid").k1 and "modes" not in values
    # flat (ROS) form and the recording's form give the same bank
    assert bank_from_values(flatten(values)) == bank3
    rec = {k: str(v) for k, v in run_parameters(bank3, NodeConfig()).items()}
    assert bank_from_values(parameters_from_record(rec)) == bank3


def test_mode_fields_default_to_the_top_level(tmp_path):
    f = tmp_path / "b.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    c1: 2.0\n    mu_s: 0.5\n"
                 "    mode_names: [a]\n    modes:\n      a: {k1: 2.0e9, k2: 1.9e9, theta: 0.002}\n")
    b = load_bank(f)
    assert not b.single and b.mode("a").c1 == 2.0 and b.mode("a").mu_s == 0.5


@pytest.mark.parametrize("body, match", [
    ("mode_names: [a]\n", "has no group modes.a"),
    ("mode_names: [a]\n    modes:\n      a: {k1: 2.0e9, k2: 1.9e9}\n", "lacks theta"),
    ("mode_names: [a]\n    modes:\n      a: {k1: 2.0e9, k2: 1.9e9, theta: 0.002, mu_s: 0.3}\n",
     "modes.a.mu_s.*not a mode field"),
    ("mode_names: [a, a]\n    modes:\n      a: {k1: 2.0e9, k2: 1.9e9, theta: 0.002}\n", "duplicate"),
    ("mode_names: [1a]\n", "mode name must be"),
    ("mode_names: [a]\n    modes:\n      a: {k1: 2.0e9, k2: 1.9e9, theta: 0.002}\n"
     "      b: {k1: 2.0e9, k2: 1.9e9, theta: 0.002}\n", "b.* not in mode_names"),
    ("mode_names: [a]\n    modes:\n      a: {k1: -2.0e9, k2: 1.9e9, theta: 0.002}\n",
     "modes.a: k1 must be > 0"),
    ("modes:\n      a: {k1: 2.0e9, k2: 1.9e9, theta: 0.002}\n", "but no mode_names"),
])
def test_bad_bank_files_name_the_problem(tmp_path, body, match):
    f = tmp_path / "bad.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    " + body)
    with pytest.raises(ParameterError, match=match) as exc:
        load_bank(f)
    assert str(f) in str(exc.value) and "\n" not in str(exc.value)


def test_shared_and_mode_changes(bank3):
    b = bank3.replace_shared(mu_s=0.5)
    assert all(p.mu_s == 0.5 for p in b.modes)
    with pytest.raises(ParameterError, match="belong to each mode"):
        bank3.replace_shared(k1=1e9)
    b = bank3.replace_mode("mid", c1=3.0)
    assert b.mode("mid").c1 == 3.0 and b.mode("low").c1 == 0.0
    with pytest.raises(ParameterError, match="shared by all modes"):
        bank3.replace_mode("mid", mu_s=0.3)
    with pytest.raises(ParameterError, match="shared parameter"):
        Bank(("a", "b"), (ModelParams(), ModelParams(mu_s=0.3)))


# ------------------------------------------------------------------ the single-mode golden
def _topics(path):
    topics = {}
    for m in Bag(path).messages(["/brake_squeal/vibration", "/brake_squeal/risk",
                                 "/brake_squeal/squeal"]):
        topics.setdefault(m.topic, []).append(m)
    return topics


#: hopf_margin (mu0 - mu) is the closed-form Hopf point, a root of the discriminant whose
#: ~k^2 terms cancel (~100 EPS seen), minus an input-derived mu: 1e-12 absolute [-].
_HOPF_MARGIN_ABS = 1e-12


@pytest.mark.parametrize("name", ["bench_decel_inputs", "node_decel_run"])
def test_resimulated_recordings_keep_the_single_mode_behaviour(tmp_path, name):
    """The recorded outputs of the single-mode engine (before banks), pinned as values
    (``tests/goldens.py``): message counts and log times, flags, levels and reasons
    exact; vibration values within ``goldens.trajectory_rtol`` of the run's length
    (rounding drift of the oscillation's phase: another CPU's FMA and vector width);
    the risk's eigenvalue fields equal the LAPACK linearisation at each message's inputs
    to rounding; the per-mode arrays of the bank of one equal the scalars bit for bit
    (same message)."""
    from mcap_ros2.decoder import DecoderFactory  # independent decoder of the new fields
    golden, arrays = goldens.load_single_mode(name)
    out = tmp_path / "resim.mcap"
    resimulate(ROOT / "recordings" / f"{name}.mcap", out=out)
    got_part, got_arrays = goldens.recording_outputs(out)
    got = _topics(out)
    assert set(got) == set(golden)
    # flags, levels, reasons, times: exact; hopf margins to the closed form's rounding
    for topic in ("/brake_squeal/risk", "/brake_squeal/squeal"):
        want_rows, got_rows = golden[topic], got_part[topic]
        assert len(got_rows) == len(want_rows), topic
        for i, (g, w) in enumerate(zip(got_rows, want_rows)):
            for k in ("hopf_margin", "mode_hopf_margin"):
                if k in w:
                    assert g.pop(k) == pytest.approx(w[k], abs=_HOPF_MARGIN_ABS), (topic, i, k)
            assert g == {k: v for k, v in w.items() if k not in ("hopf_margin", "mode_hopf_margin")}, \
                (topic, i)
    vib = golden["/brake_squeal/vibration"]
    assert got_part["/brake_squeal/vibration"] == vib
    assert np.array_equal(got_arrays["t_diff"], arrays["t_diff"])
    duration_s = float(arrays["t_diff"].sum()) * 1e-9
    goldens.assert_close_fields(got_arrays["values"], arrays["values"],
                                goldens.trajectory_rtol(duration_s), goldens.VIB_FIELDS,
                                where=f"{name} vibration ")
    bag = Bag(out)
    decode = bag.decoder()
    # the eigenvalue fields: LAPACK's (stability.operating_point) at the message's inputs
    p = from_values(parameters_from_record(bag.info().metadata["brake_squeal_params"]))[0].shared
    hopf = cea.hopf_point(p, 0.0, 5.0)
    vc = {}
    n_live = 0
    for m in got["/brake_squeal/risk"]:
        r = decode(m)
        if r.level == RiskLevel.STALE:
            continue
        n_live += 1
        op = stability.operating_point(p, r.sliding_speed, r.brake_force, hopf)
        assert r.max_real_part == pytest.approx(op.max_real_part, abs=1e-8)
        assert r.min_damping_ratio == pytest.approx(op.min_damping_ratio, abs=1e-12)
        assert r.squeal_freq_hz == pytest.approx(op.freq_hz, rel=1e-9, abs=1e-6)
        assert list(r.mode_max_real_part) == [r.max_real_part]
        if r.brake_force not in vc:
            vc[r.brake_force] = stability.critical_speed_exact(p, r.brake_force, threshold=6.0)
        assert list(r.mode_critical_speed) == [pytest.approx(vc[r.brake_force], abs=1e-8)]
        assert r.speed_margin == pytest.approx(abs(r.sliding_speed) - vc[r.brake_force], abs=1e-8)
    assert n_live > 500 and len(vc) == 1
    # and the appended arrays say: one mode, equal to the scalars
    info = bag.info()
    for m in list(bag.messages(["/brake_squeal/risk"]))[:50]:
        r = decode(m)
        assert list(r.mode_names) == ["mode"] and list(r.mode_max_real_part) == [r.max_real_part]
        assert list(r.mode_squeal) == [r.squeal] and list(r.mode_level) == [r.level]
    for m in list(bag.messages(["/brake_squeal/vibration"]))[:50]:
        v = decode(m)
        assert list(v.mode_y_dot) == [v.y_dot] and list(v.mode_y_dot_peak) == [v.y_dot_peak]
    assert info.metadata["brake_squeal_params"]["k1"]
    assert DecoderFactory is not None


# ------------------------------------------------------------------ several modes
def _drive(e, speed, t_ms, pa=1e6, t0_ms=0):
    outs = []
    t = t0_ms
    while t < t_ms:
        now = (1_000 + t) * MS
        sec, nsec = divmod(now, 10**9)
        samples = [("pressure", pack_fluid_pressure(sec, nsec, pa)),
                   ("wheel", pack_joint_state(sec, nsec, "wheel", speed / e.config.pad_radius))]
        outs.append(e.tick(now, samples))
        t += 2
    return outs


@pytest.mark.parametrize("speed, squealing", [(5.5, set()), (3.5, {"low"}), (2.0, {"low", "mid"}),
                                              (1.0, {"low", "mid", "high"})])
def test_per_mode_risk_is_each_modes_own_linearisation(bank3, speed, squealing):
    e = Engine(bank3, NodeConfig())
    outs = _drive(e, speed, 100)
    reports = [r for o in outs for r in o.risks]
    r = reports[-1]
    assert r.mode_names == ("low", "mid", "high")
    for i, (name, p) in enumerate(bank3):
        # this mode's own linearisation (the compiled kernel, bit for bit; LAPACK to rounding)
        alone = BankLinearisation([p], [cea.hopf_point(p, 0.0, 5.0)]).operating_points(speed, 100.0)[0]
        assert r.mode_max_real_part[i] == alone.max_real_part
        assert r.mode_freq_hz[i] == alone.freq_hz and r.mode_hopf_margin[i] == alone.hopf_margin
        op = stability.operating_point(p, speed, 100.0)
        assert r.mode_max_real_part[i] == pytest.approx(op.max_real_part, abs=1e-8)
        assert r.mode_freq_hz[i] == pytest.approx(op.freq_hz, rel=1e-9)
        assert r.mode_hopf_margin[i] == pytest.approx(op.hopf_margin, abs=1e-12)
        vc = stability.critical_speed_exact(p, 100.0, threshold=6.0)
        assert r.mode_critical_speed[i] == pytest.approx(vc, abs=1e-9)
    assert {n for n, s in zip(r.mode_names, r.mode_squeal) if s} == squealing
    assert r.squeal == bool(squealing)
    top = int(np.argmax(r.mode_max_real_part))
    assert r.max_real_part == r.mode_max_real_part[top] and r.squeal_freq_hz == r.mode_freq_hz[top]
    assert r.reason.startswith(f"mode {r.mode_names[top]}:")
    assert r.level == max(r.mode_level)
    assert e.risk.critical_speed == pytest.approx(max(r.mode_critical_speed))


def test_vibration_is_the_superposition_of_the_modes(bank3):
    e = Engine(bank3, NodeConfig())
    outs = _drive(e, 2.0, 300)
    states = [s for o in outs for s in o.states]
    assert len(states) == pytest.approx(300, abs=3)
    for _ns, vals, (y_dots, peaks, freqs) in states:
        assert len(y_dots) == len(peaks) == len(freqs) == 3
        assert vals[3] == pytest.approx(math.fsum(y_dots), rel=1e-12, abs=1e-15)
    # two modes squeal at 2 m/s: each window peaks at its own coalescence frequency
    _ns, vals, (y_dots, peaks, freqs) = states[-1]
    f_low, f_mid = (stability.operating_point(bank3.mode(n), 2.0, 100.0).freq_hz
                    for n in ("low", "mid"))
    assert freqs[0] == pytest.approx(f_low, rel=0.03) and freqs[1] == pytest.approx(f_mid, rel=0.03)
    assert peaks[0] > 10 * peaks[2] and peaks[1] > 10 * peaks[2]
    s = e.stats(0)
    assert s.mode_names == ("low", "mid", "high") and len(s.mode_states) == 3
    assert s.state[3] == pytest.approx(sum(m[3] for m in s.mode_states))


def test_hysteresis_per_mode(bank3):
    """Each mode keeps its own hysteresis band: 'mid' flagged at 2.6 m/s (below its 2.71 m/s
    onset) stays flagged at 2.75 m/s (inside its band), released well above."""
    e = Engine(bank3, NodeConfig())
    _drive(e, 2.6, 60)
    assert e.risk.modes[1].assessment.squeal
    _drive(e, 2.75, 120, t0_ms=60)
    assert e.risk.modes[1].assessment.squeal
    _drive(e, 3.2, 180, t0_ms=120)
    assert not e.risk.modes[1].assessment.squeal and e.risk.modes[0].assessment.squeal


def test_mode_level_change_is_reported_at_once(bank3):
    e = Engine(bank3, NodeConfig().replace(risk_rate_hz=0.1))
    _drive(e, 3.5, 20)
    out = _drive(e, 2.0, 24, t0_ms=20)     # 'mid' starts squealing; the bank already squealed
    reports = [r for o in out for r in o.risks]
    assert reports and reports[0].mode_squeal == (True, True, False)
    assert reports[0].level == RiskLevel.SQUEAL


def test_stale_reports_every_mode_stale(bank3):
    e = Engine(bank3, NodeConfig())
    out = e.tick(1_000 * MS)
    e.tick(1_200 * MS)
    r = [r for r in out.risks] or [None]
    s = e.stats(0)
    assert all(m.assessment.level is RiskLevel.STALE for m in s.modes)
    assert r[0] is None or r[0].mode_level == (3, 3, 3)


def test_bank_resimulates_per_mode(tmp_path, bank3):
    """A bank file over a recording: each mode's flag rises at its own critical speed."""
    from brake_squeal.bag import report
    path, _ = bank_file(tmp_path / "b3.yaml")
    out = tmp_path / "r.mcap"
    st = resimulate(ROOT / "recordings" / "bench_decel_inputs.mcap", params_file=path, out=out)
    assert st.params["mode_names"] == "low,mid,high"
    s = report.summarize(report.load_run(out))
    onsets = {m["name"]: m["critical_speed_observed"] for m in s["modes"]}
    for name, p in bank3:
        vc = stability.critical_speed_exact(p, 100.0, threshold=6.0)
        assert onsets[name] == pytest.approx(vc, abs=0.05), name
    assert len(THREE_MODES) == 3


# ------------------------------------------------------------------ the commands on a bank
def _cli_json(capsys, argv):
    from brake_squeal.cli import main
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cea_sweep_stability_on_a_bank(tmp_path, capsys, bank3):
    from brake_squeal import analysis, cea
    path, _ = bank_file(tmp_path / "b3.yaml")
    out = _cli_json(capsys, ["cea", "--params", str(path), "--mu", "0:0.6:0.01", "--json",
                             "--plot", str(tmp_path / "cea.png")])
    assert [m["name"] for m in out["modes"]] == ["low", "mid", "high"]
    for m, (_n, p) in zip(out["modes"], bank3):
        h = cea.hopf_point(p, 0.0, 0.6)
        assert m["hopf_mu"] == pytest.approx(h.mu) and m["coalescence_hz"] == pytest.approx(h.freq_hz)
    assert (tmp_path / "cea.png").stat().st_size > 0
    out = _cli_json(capsys, ["stability", "--params", str(path), "--speed", "1:5.5:0.5",
                             "--duration", "0.3", "--json", "--plot", str(tmp_path / "st.png")])
    lin = [m["critical_speed_linear"] for m in out["modes"]]
    for v, (_n, p) in zip(lin, bank3):
        assert v == pytest.approx(stability.critical_speed_exact(p, 100.0, threshold=6.0))
    assert out["critical_speed_linear"] == max(lin)         # the bank squeals below the highest
    assert out["critical_speed_transient"] == max(m["critical_speed_transient"] for m in out["modes"])
    # the summed pad velocity: larger than any mode's alone where two modes squeal
    i = out["speed"].index(2.0)
    amps = [m["amplitude_y_dot"][i] for m in out["modes"]]
    assert out["amplitude_y_dot"][i] > max(amps)
    # each mode's transient equals that mode simulated alone (same kernel maths, own step)
    sw = analysis.bank_speed_sweep(bank3, [2.0], 0.3)
    assert sw.modes[0].amplitude_y_dot[0] == pytest.approx(amps[0], rel=1e-9)
    out = _cli_json(capsys, ["sweep", "--params", str(path), "--speed", "2,4", "--duration", "0.3",
                             "--json"])
    assert len(out["modes"]) == 3 and len(out["amplitude_y_dot"]) == 2


def test_single_mode_commands_refuse_a_bank(tmp_path, capsys):
    from brake_squeal.cli import main
    path, _ = bank_file(tmp_path / "b3.yaml")
    assert main(["fit", "--params", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "bank of 3 modes" in err and "\n" not in err

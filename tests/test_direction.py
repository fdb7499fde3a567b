"""Direction of sliding: the paper law follows sign(v) (a backward application is the mirror
image), unchanged for v > 0 (against stored values of the code before, to a stated
tolerance), continuous through v = 0, no squeal backwards."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from brake_squeal import cea, friction as Fr, model, stability as S, transient as T
from brake_squeal.params import ModelParams
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.risk import RiskLevel

sys.path.insert(0, str(Path(__file__).resolve().parent))
import goldens  # noqa: E402
from banktools import make_bank  # noqa: E402
from test_engine import Sink, drive  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"


def forward_outputs():
    """The forward (v > 0) outputs the direction-aware paper law must leave unchanged, by
    name: kernel runs from rest (20 ms, 10 ms for the bank), a series, the friction law,
    its slope and the right-hand side (``tests/goldens.py`` stores them)."""
    paper = ModelParams()
    out = {}

    def put(name, **arrays):
        out.update({f"{name}/{k}": np.atleast_1d(np.asarray(v, dtype=float)) for k, v in arrays.items()})
    every = 8                      # of the 5735 samples of a 20 ms run, every 8th is stored
    for v in (0.5, 2.5, 3.5, 7.0):
        r = T.simulate(paper, v, duration=0.02)
        put(f"sim_paper_{v}", states=r.states[::every], mu=r.mu[::every], final_state=r.final_state)
    r = T.simulate_series(paper, [0, 0.004, 0.008], [3.0, 2.0, 0.02], [100, 80, 120], 0.012,
                          decimation=3)
    put("series_paper", states=r.states, mu=r.mu, final_state=r.final_state, speed=r.speed,
        force=r.force)
    bank = make_bank()
    for v in (1.0, 2.0, 3.5):
        b = T.simulate_bank(bank, v, duration=0.01)
        put(f"bank_paper_{v}", states=b.states, mu=b.mu, final_state=b.final_state)
    vv = np.linspace(0.0, 20.0, 401)
    put("mu_paper", mu=Fr.friction_coefficient(paper, vv, 0.01 * np.sin(vv)))
    put("slope_paper", slope=[Fr.friction_slope(paper, v) for v in vv])
    put("rhs_paper", rhs=[T.rhs(paper, [1e-6, -2e-5, 0.3, -0.1], v) for v in (0.01, 2.5, 4.0)])
    # the signed law is unchanged in both directions
    r = T.simulate(paper.replace(friction_law="signed"), -2.5, duration=0.02)
    put("sim_signed_-2.5", states=r.states[::every], mu=r.mu[::every], final_state=r.final_state)
    return out


#: Simulated time of each golden case [s] (sets its tolerance, goldens.trajectory_rtol);
#: the friction law, its slope and the right-hand side are closed forms: 64 EPS.
_DURATION_S = {"sim": 0.02, "series": 0.012, "bank": 0.01}


@pytest.fixture(scope="module")
def forward():
    return forward_outputs()


@pytest.fixture(scope="module")
def before():
    """The outputs of the code before the paper law became direction-aware (one-direction
    Eq. 23), stored as values (``tests/goldens.py``)."""
    with np.load(DATA / "direction_golden.npz") as z:
        return {k: z[k] for k in z.files}


def test_forward_outputs_are_those_before(forward, before):
    """v > 0 is unchanged: every array of every case within its tolerance (a trajectory's:
    ``trajectory_rtol`` of its duration relative to each column's magnitude; a closed
    form's: 64 EPS), shapes exact."""
    assert set(forward) == set(before)
    for key, want in sorted(before.items()):
        got = forward[key]
        assert got.shape == want.shape, key
        case = key.split("/")[0]
        kind = case.split("_")[0]
        rtol = goldens.trajectory_rtol(_DURATION_S[kind]) if kind in _DURATION_S else 64 * goldens.EPS
        cols = want.reshape(want.shape[0], -1) if want.ndim > 1 else want.reshape(-1, 1)
        gcols = got.reshape(cols.shape)
        if key.endswith("final_state"):
            cols, gcols = cols.reshape(1, -1), gcols.reshape(1, -1)
        goldens.assert_close_fields(gcols, cols, rtol, [str(i) for i in range(cols.shape[1])],
                                    where=f"{key} ")


def test_forward_growth_is_the_documented_one(paper):
    op = S.operating_point(paper, 2.5)
    assert op.max_real_part == pytest.approx(105, abs=0.5) and 7165 < op.freq_hz < 7175
    assert op.mu == 0.4 - 0.0 and op.hopf_margin == pytest.approx(0.3895 - 0.4, abs=1e-4)


# ------------------------------------------------------------------ v < 0: the mirror image
def test_paper_law_is_odd_in_the_direction(paper):
    v = np.array([-15.0, -3.0, -2.0, -0.5, -0.02])
    xd = np.array([0.3, -1.0, 2.0, 0.1, 0.0])
    mu = Fr.friction_coefficient(paper, v, xd)
    assert np.array_equal(mu, -Fr.friction_coefficient(paper, -v, -xd))
    assert np.all(mu < 0.0)
    assert Fr.friction_coefficient(paper, -2.0, 0.0) == -(0.4625 - 0.025 * 2.0)
    # scalars and arrays alike
    assert Fr.friction_coefficient(paper, -2.0, 2.0) == mu[2]
    assert Fr.direction(-2.0) == -1.0 and Fr.direction(0.0) == 1.0 == Fr.direction(3.0)


@pytest.mark.parametrize("v", [-0.5, -2.0, -2.5, -5.0, -12.0])
def test_backward_paper_law_linearises_like_the_signed_law(paper, v):
    """|v| >> v_reg: the signed law's tanh is -1, so the two laws coincide backwards."""
    a, b = S.operating_point(paper, v), S.operating_point(paper.replace(friction_law="signed"), v)
    assert a.mu == pytest.approx(b.mu, rel=1e-12) and a.mu < 0
    assert np.allclose(np.sort_complex(a.eigenvalues), np.sort_complex(b.eigenvalues),
                       rtol=1e-9, atol=1e-6)
    assert a.max_real_part == pytest.approx(b.max_real_part, abs=1e-6)
    assert 0.5 < a.max_real_part < 2.0 < S.DEFAULT_GROWTH_THRESHOLD     # no mode coupling
    assert a.freq_hz > 7280                                             # the upper, separated mode
    assert S.friction_slope(paper, v) == pytest.approx(S.friction_slope(paper, -v), rel=1e-15)


def test_backward_no_flutter_at_minus_2_linear_and_transient(paper):
    """The issue's case: v = -2 m/s, F = 100 N was ~154 1/s with the one-direction law."""
    signed = paper.replace(friction_law="signed")
    op = S.operating_point(paper, -2.0, 100.0)
    assert op.max_real_part == pytest.approx(S.operating_point(signed, -2.0, 100.0).max_real_part,
                                             abs=1e-6)
    assert op.max_real_part == pytest.approx(1.06, abs=0.02)
    assert S.operating_point(paper, 2.0, 100.0).max_real_part == pytest.approx(155, abs=1)
    a = T.simulate(paper, -2.0, 100.0, duration=0.5, decimation=4)
    b = T.simulate(signed, -2.0, 100.0, duration=0.5, decimation=4)
    tail = a.t >= 0.4
    ya, yb = np.abs(a.states[tail, 3]).max(), np.abs(b.states[tail, 3]).max()
    assert ya == pytest.approx(yb, rel=1e-3)
    assert ya < 0.005                                 # forward at 2 m/s: ~0.55 m/s
    assert np.all(a.mu < 0.0) and a.mu.min() > -0.4625


def test_no_coalescence_for_any_negative_mu(paper):
    """K01 K10 = -k1^2 t (mu - t) >= 0 for mu <= t: the discriminant D(mu) stays positive."""
    d2, d1, d0 = cea.discriminant_coefficients(paper)
    roots = np.roots([d2, d1, d0])
    assert np.all(roots.real > 0) and min(roots.real) == pytest.approx(0.3895, abs=1e-4)
    mus = np.linspace(-5.0, 0.0, 501)
    assert d0 > 0 and np.all((d2 * mus + d1) * mus + d0 >= d0)
    for mu in (-0.4625, -0.2, 0.0):
        lam = model.eigenvalues(paper, mu)
        assert np.abs(lam.real).max() < 1e-6
        f = np.sort(model.frequencies_hz(lam))[::2]
        assert f[1] - f[0] > 200.0                   # two separated modes, no coalescence
    # the mirror geometry (theta -> -theta) couples backwards at -mu0
    mirror = paper.replace(theta=-paper.theta)
    assert model.eigenvalues(mirror, -0.4).real.max() == pytest.approx(
        model.eigenvalues(paper, 0.4).real.max(), rel=1e-9)
    assert S.operating_point(mirror, -2.0).max_real_part == pytest.approx(
        S.operating_point(paper, 2.0).max_real_part, rel=1e-9)
    assert S.operating_point(mirror, 2.0).max_real_part == pytest.approx(
        S.operating_point(paper, -2.0).max_real_part, rel=1e-9)


def test_backward_bank_kernel_matches_the_single_mode_kernel(paper):
    bank = make_bank()
    b = T.simulate_bank(bank, -2.0, duration=0.01)
    assert np.all(b.mu < 0)
    for i, p in enumerate(bank.modes):
        ops = S.operating_points(bank.modes, -2.0)
        assert ops[i].max_real_part == S.operating_point(p, -2.0).max_real_part
        assert ops[i].max_real_part < 3.0
    one = T.simulate_bank(paper, -2.0, duration=0.01)
    r = T.simulate(paper, -2.0, duration=0.01, decimation=5)
    assert np.array_equal(one.states[:, 0], r.states) and np.array_equal(one.mu[:, 0], r.mu)
    # a bank of several lanes with the same mode: the vector loop agrees to rounding
    from brake_squeal.bank import Bank
    twin = Bank(("a", "b"), (paper, paper))
    bt = T.simulate_bank(twin, -2.0, duration=0.01)
    k = min(bt.t.size, r.t.size)
    assert np.allclose(bt.states[:k, 1], r.states[:k], rtol=1e-8, atol=1e-12)
    assert np.allclose(bt.mu[:k, 0], r.mu[:k], rtol=1e-10)


# ------------------------------------------------------------------ v = 0: continuous
def test_continuous_through_zero(paper):
    vs = np.linspace(-2 * paper.v_stop, 2 * paper.v_stop, 41)
    mu = np.array([S.steady_state(paper, v)[1] for v in vs])
    grow = np.array([S.operating_point(paper, v).max_real_part for v in vs])
    states = np.array([S.steady_state(paper, v)[0] for v in vs])
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(grow)) and np.all(np.isfinite(states))
    dv = vs[1] - vs[0]
    assert np.abs(np.diff(mu)).max() <= 1.01 * paper.mu_s / paper.v_stop * dv   # Lipschitz
    assert mu[20] == 0.0 and np.all(np.sign(mu) == np.sign(vs))
    # the steady state is a smooth function of mu (K(mu)^-1 F): equal difference quotients
    for j in (0, 1):
        q = np.diff(states[:, j]) / np.diff(mu)
        assert np.allclose(q, q[20], rtol=0.05)
    assert abs(grow[20]) < 1e-6                        # the frictionless structure
    near = np.abs(vs) <= 0.5 * paper.v_stop            # growth ~ |v| on both sides of 0
    assert np.abs(np.diff(grow[near])).max() < 0.2 and np.all(grow[near] <= 200.0 * np.abs(vs[near]) + 1e-6)
    assert np.all(grow[vs < 0] < 1.1)                  # backward: no coupling while mu fades in
    # forward, the fade takes mu through mu0 near v = v_stop mu0 / mu_s: a steep but continuous
    # onset (the step shrinks with the grid)
    fine = np.linspace(0.0083, 0.0086, 61)
    g = np.array([S.operating_point(paper, v).max_real_part for v in fine])
    assert g[0] < 6 < 80 < g[-1] and np.abs(np.diff(g)).max() < 5.0
    # the kernel's right-hand side too, and short runs stay finite
    s = np.array([1e-7, -3e-5, 0.01, -0.02])
    r0 = T.rhs(paper, s, 0.0)
    d = {eps: T.rhs(paper, s, eps) - r0 for eps in (1e-7, 1e-9, -1e-9, -1e-7)}
    assert np.abs(d[1e-7]).max() > 0.0
    assert np.allclose(d[1e-9], 1e-2 * d[1e-7], rtol=1e-3, atol=1e-9)      # -> 0 linearly
    assert np.allclose(d[-1e-7], -d[1e-7], rtol=1e-3, atol=1e-9)           # odd in v
    assert np.allclose(d[-1e-9], -d[1e-9], rtol=1e-3, atol=1e-9)
    for v in (-2 * paper.v_stop, -0.5 * paper.v_stop, 0.0, 0.5 * paper.v_stop):
        r = T.simulate(paper, v, duration=0.005)
        assert np.all(np.isfinite(r.states)) and not r.diverged


# ------------------------------------------------------------------ the slope
@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v", [-3.0, -2.0, -0.5, -0.005, 0.5, 2.0, 3.0])
def test_friction_slope_matches_finite_differences(paper, law, v):
    p = paper.replace(friction_law=law)
    h = 1e-6
    fd = (Fr.friction_coefficient(p, v, h) - Fr.friction_coefficient(p, v, -h)) / (2 * h)
    assert Fr.friction_slope(p, v) == pytest.approx(fd, rel=1e-6, abs=1e-9)
    if law == "paper" and abs(v) > p.v_stop:
        assert Fr.friction_slope(p, v) == pytest.approx(p.mu_k / math.cos(p.theta), rel=1e-12)
    # and through the integrator's right-hand side: the X' column of the Jacobian
    s0, _ = S.steady_state(p, v)
    d = np.array([0.0, 0.0, 1e-6, 0.0])
    col = (T.rhs(p, s0 + d, v) - T.rhs(p, s0 - d, v)) / 2e-6
    jac = S.jacobian(p, v)
    assert np.allclose(jac[:, 2], col, rtol=1e-5, atol=1e-6 * np.abs(jac).max())


# ------------------------------------------------------------------ the node's engine
def test_engine_backward_wheel_speed_gives_no_squeal():
    sink = Sink()
    e = Engine(ModelParams(), NodeConfig())
    drive(sink, e, 300, -2.0)
    assert e.speed == pytest.approx(-2.0) and sink.risks
    assert e.risk.assessment.level is not RiskLevel.SQUEAL and not any(sink.squeal)
    assert all(level is not RiskLevel.SQUEAL and not squeal and v == pytest.approx(-2.0)
               for _ns, level, squeal, v, _f in sink.risks)
    assert all(math.isfinite(x) for _, vals, _m in sink.states for x in vals)
    # the same engine forward: squeal
    t = drive(sink, e, 600, 2.0, t0_ms=300)
    assert t == 600 and e.risk.assessment.level is RiskLevel.SQUEAL and sink.squeal[-1] is True


# ------------------------------------------------------------------ simulate without history
@pytest.mark.parametrize("argv", [["--speed", "-2", "--duration", "0.3"],
                                  ["--speed", "2.5", "--duration", "0.25", "--decimation", "3"],
                                  ["--speed", "1", "--duration", "0.2", "--set", "mu_k=0"],
                                  ["--speed", "2.5", "--duration", "0.00002"]])
def test_simulate_summary_streamed_equals_the_stored_run(cli, tmp_path, monkeypatch, argv):
    """Without --out/--plot the run is summarised block by block (no history kept): the
    JSON is the stored run's, value for value (block boundaries, decimation phase, divergence)."""
    import json
    from brake_squeal import run_summary
    monkeypatch.setattr(run_summary, "BLOCK_SAMPLES", 1000)         # several blocks
    code_a, out_a, err_a = cli("simulate", *argv, "--json")
    code_b, out_b, err_b = cli("simulate", *argv, "--json", "--out", str(tmp_path / "r.npz"))
    a, b = json.loads(out_a), json.loads(out_b)
    assert code_a == code_b and ("diverged" in err_a) == ("diverged" in err_b)
    assert list(a) == [k for k in b if k != "out"]
    for k in ("wall_s", "realtime_factor"):
        a.pop(k), b.pop(k)
    b.pop("out")
    assert a == b

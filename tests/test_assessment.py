"""The batched linearised assessment (brake_squeal.assessment) against the per-point path
(stability.operating_point: LAPACK eigvals of the Jacobian) and the Hopf points against cea."""

import math

import numpy as np
import pytest

from brake_squeal import assessment as A
from brake_squeal import cea, stability
from brake_squeal.params import ModelParams
from brake_squeal.sim.risk import RiskClassifier, RiskThresholds

BASE = ModelParams()
#: Operating points covering both directions, the stopped disc, the speed and force fades,
#: flutter, the slope-only region and the clipped law (mu_s - mu_k |v| <= 0 above 18.5 m/s).
SPEEDS = np.array([-3.0, -0.5, 0.0, 0.004, 0.5, 1.0, 2.0, 3.0, 3.13, 4.0, 6.0, 12.0, 19.0, 40.0])
FORCES = np.array([100.0, 100.0, 100.0, 100.0, 0.5, 100.0, 30.0, 100.0, 100.0, 250.0, 100.0,
                   100.0, 100.0, 100.0])


def _population(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        out.append(BASE.replace(
            mu_s=rng.normal(0.4625, 0.04), mu_k=rng.uniform(0.0, 0.05),
            k1=rng.uniform(2.2e9, 2.5e9), k2=rng.uniform(1.95e9, 2.2e9),
            m1=rng.uniform(0.8, 1.6), m2=rng.uniform(0.7, 1.3),
            theta=0.0018 * math.exp(0.4 * rng.standard_normal()) * (1 if i % 7 else -1),
            c1=0.0 if i % 2 else rng.uniform(0.0, 40.0), c2=0.0 if i % 3 else rng.uniform(0.0, 40.0),
            friction_law="signed" if i % 5 == 0 else "paper"))
    # overdamped modes (real eigenvalues): the iteration leaves the conjugate-pair form
    out += [BASE.replace(c1=c, c2=c) for c in (1e5, 3e5, 1e6, 3e6)]
    return out


@pytest.fixture(scope="module")
def population():
    ps = _population(240)
    ops = [[stability.operating_point(p, v, f) for v, f in zip(SPEEDS, FORCES)] for p in ps]
    return ps, ops


def test_growth_rates_equal_the_per_point_path(population):
    ps, ops = population
    g, f = A.assess_grid(A.param_matrix(ps), SPEEDS, FORCES)
    ref = np.array([[op.max_real_part for op in row] for row in ops])
    assert np.isfinite(g).all()
    # LAPACK's eigvals and the quartic's roots agree to rounding (~1e-9 1/s of ~45,000 rad/s)
    assert np.abs(g - ref).max() < 1e-7
    assert (np.abs(np.array([op.eigenvalues.imag for op in ops[-1]])) < 1e-9).any()   # real roots
    # frequencies: where the least stable eigenvalue is unique (a conservative system at
    # v = 0 has all real parts 0: either method may pick either mode)
    for i, row in enumerate(ops):
        for j, op in enumerate(row):
            re = np.sort(op.eigenvalues.real)
            if re[-1] - re[-3] > 1e-6:
                assert f[i, j] == pytest.approx(op.freq_hz, rel=1e-10)


def test_flags_equal_the_nodes_classifier(population):
    ps, ops = population
    th = RiskThresholds()
    g, _ = A.assess_grid(A.param_matrix(ps), SPEEDS, FORCES)
    batched = g > th.squeal_on
    node = np.array([[RiskClassifier(th).classify(op).squeal for op in row] for row in ops])
    assert np.array_equal(batched, node)
    assert 0 < node.sum() < node.size          # both classes present


def test_bank_linearisation_equals_the_per_point_path(population):
    """The node's compiled operating points (all four eigenvalues, damping, Hopf margin)
    against LAPACK's, and its growth rates bit for bit against assess_grid's."""
    ps, ops = population
    g, _ = A.assess_grid(A.param_matrix(ps), SPEEDS, FORCES)
    lin = A.BankLinearisation(ps, [cea.hopf_point(p, 0.0, 5.0) for p in ps])
    for j, (v, force) in enumerate(zip(SPEEDS, FORCES)):
        got = lin.operating_points(v, force)
        assert [o.max_real_part for o in got] == g[:, j].tolist()
        for i, o in enumerate(got):
            ref = ops[i][j]
            assert (o.speed, o.force) == (ref.speed, ref.force)
            assert o.mu == pytest.approx(ref.mu, abs=1e-15)
            assert o.hopf_margin == pytest.approx(ref.hopf_margin, abs=1e-12) or (
                math.isnan(o.hopf_margin) and math.isnan(ref.hopf_margin))
            # the same spectrum: each root has its LAPACK twin (conjugate pairs, any order)
            scale = np.abs(ref.eigenvalues).max()
            for lam in o.eigenvalues:
                assert np.abs(ref.eigenvalues - lam).min() < 1e-9 * scale
            assert o.min_damping_ratio == pytest.approx(ref.min_damping_ratio, abs=1e-9)
    # the buffers are reused, the operating points keep their own eigenvalues
    a = lin.operating_points(1.0, 100.0)[0].eigenvalues.copy()
    first = lin.operating_points(1.0, 100.0)[0]
    lin.operating_points(5.0, 100.0)
    assert np.array_equal(first.eigenvalues, a)
    with pytest.raises(ValueError):
        lin.operating_points(float("nan"), 100.0)


def test_critical_speeds_equal_brents_root_on_the_per_point_path(population):
    """BankLinearisation.critical_speeds (the node's critical speed, compiled) against
    stability.critical_speed_exact (LAPACK + Brent), with the monitor's fallback (v_max
    when above the threshold at v_max, else 0)."""
    ps = population[0][::12] + population[0][-2:]
    lin = A.BankLinearisation(ps, [cea.hopf_point(p, 0.0, 5.0) for p in ps])
    kinds = set()
    for force in (0.5, 100.0, 2000.0):
        for th in (6.0, 40.0):
            got = lin.critical_speeds(force, th)
            for p, vc in zip(ps, got):
                ref = stability.critical_speed_exact(p, force, threshold=th)
                if ref is None:
                    ref = 20.0 if stability.operating_point(p, 20.0, force).max_real_part > th else 0.0
                kinds.add("root" if 0.0 < ref < 20.0 else ref)
                assert vc == pytest.approx(ref, abs=1e-7), (p, force, th)
    assert "root" in kinds and 0.0 in kinds


def test_an_exact_coalescence_and_the_threshold_region():
    # at the Hopf point the undamped CEA matrix has a double eigenvalue pair: the most
    # ill-conditioned case; both methods agree to ~sqrt(eps) of the frequency
    hopf = cea.hopf_point(BASE, 0.0, 5.0)
    v = (BASE.mu_s - hopf.mu) / BASE.mu_k
    g, _ = A.assess_grid(A.param_matrix([BASE]), [v], [100.0])
    ref = stability.operating_point(BASE, v, 100.0).max_real_part
    assert math.isfinite(g[0, 0]) and abs(g[0, 0] - ref) < 1e-3
    # around the critical speed the growth rate crosses the threshold at the same speed
    vc = stability.critical_speed_exact(BASE, 100.0)
    vs = vc + np.array([-1e-6, 1e-6])
    g, _ = A.assess_grid(A.param_matrix([BASE]), vs, [100.0, 100.0])
    assert g[0, 0] > stability.DEFAULT_GROWTH_THRESHOLD > g[0, 1]


def test_hopf_points_equal_cea(population):
    ps, _ = population
    h = A.hopf_points(A.param_matrix(ps))
    for p, x in zip(ps, h):
        ref = cea.hopf_point(p, 0.0, A.HOPF_MU_MAX)
        if ref is None:
            assert math.isnan(x)
        elif p.undamped:
            assert x == ref.mu                          # the same closed form, bit for bit
        else:
            assert x == pytest.approx(ref.mu, abs=1e-10)  # bisection vs Brent


def test_set_column_and_check_values():
    ps = [BASE, BASE.replace(theta=0.01, k1=2.4e9)]
    pv = A.param_matrix([BASE, BASE])
    A.set_column(pv, "theta", [0.0018, 0.01])
    A.set_column(pv, "k1", [BASE.k1, 2.4e9])
    assert np.array_equal(pv, A.param_matrix(ps))
    assert A.check_values("k1", np.array([1.0, 0.0, -1.0, np.nan])).tolist() == [True, False, False, False]
    assert A.check_values("theta", np.array([0.1, -math.pi / 2, 2.0])).tolist() == [True, False, False]
    assert A.check_values("c1", np.array([0.0, -1e-9])).tolist() == [True, False]
    assert set(A.SCATTER_FIELDS) == {"m1", "m2", "k1", "k2", "theta", "c1", "c2", "mu_s", "mu_k",
                                     "v_reg", "v_stop", "f_contact"}

"""Steady-sliding linearisation: finite differences, reference growth rates, critical speeds."""

import math

import numpy as np
import pytest

from brake_squeal import cea, stability as S, transient as T


@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v", [0.5, 2.5, 3.5, 0.005])
def test_jacobian_matches_finite_differences_of_rhs(paper, law, v):
    p = paper.replace(friction_law=law, c1=2.0, c2=3.0)
    s0, _ = S.steady_state(p, v)
    assert T.rhs(p, s0, v) == pytest.approx(np.zeros(4), abs=1e-6)   # really an equilibrium
    scale = np.array([1e-10, 1e-10, 1e-6, 1e-6])
    fd = np.empty((4, 4))
    for j in range(4):
        d = np.zeros(4)
        d[j] = scale[j]
        fd[:, j] = (T.rhs(p, s0 + d, v) - T.rhs(p, s0 - d, v)) / (2 * scale[j])
    jac = S.jacobian(p, v)
    assert np.allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(jac).max())


@pytest.mark.parametrize("v,growth", [(0.5, 251), (1.5, 193), (2.5, 105), (2.8, 57), (2.9, 28),
                                      (3.0, 9.2), (3.1, 6.4), (3.5, 3.8), (5.0, 2.3)])
def test_growth_rates_match_notes(paper, v, growth):
    op = S.operating_point(paper, v)
    assert op.max_real_part == pytest.approx(growth, rel=0.02, abs=0.1)
    assert 7165 < op.freq_hz < 7210


def test_critical_speeds(paper):
    mu0 = cea.hopf_point(paper).mu
    assert S.coupling_critical_speed(paper) == pytest.approx((0.4625 - mu0) / 0.025, rel=1e-12)
    assert S.coupling_critical_speed(paper) == pytest.approx(2.92, abs=0.005)
    v = S.critical_speed_exact(paper, threshold=6.0)
    assert S.operating_point(paper, v).max_real_part == pytest.approx(6.0, abs=1e-6)
    assert 3.1 < v < 3.15
    assert S.critical_speed([1, 2, 3], [10, 8, 2], threshold=6.0) == pytest.approx(2 + 2 / 6)
    assert S.critical_speed([1, 2, 3], [1, 1, 1]) is None


def test_stopped_disc_and_released_brake_are_stable(paper):
    for v, f in ((0.0, 100.0), (2.0, 0.0)):
        op = S.operating_point(paper, v, f)
        assert op.mu == 0.0
        assert op.max_real_part < 1e-6


def test_damping_effect(paper):
    damped = paper.replace(c1=5.0, c2=5.0)
    assert S.operating_point(damped, 3.5).max_real_part < S.operating_point(paper, 3.5).max_real_part
    assert S.critical_speed_exact(damped) < S.critical_speed_exact(paper)


def test_bad_operating_point(paper):
    from brake_squeal.errors import ParameterError
    with pytest.raises(ParameterError, match="speed must be finite"):
        S.operating_point(paper, float("nan"))
    with pytest.raises(ParameterError, match="force must be >= 0"):
        S.operating_point(paper, 1.0, -5.0)


@pytest.mark.parametrize("law", ["paper", "signed"])
def test_batched_operating_points_equal_each_mode_alone(law):
    """One stacked solve/eigvals for a bank gives every mode's operating point bit for bit."""
    from banktools import make_bank
    bank = make_bank().replace_shared(friction_law=law)
    bank = bank.replace_mode("mid", c1=2.0, c2=1.0)
    hopfs = [cea.hopf_point(p, 0.0, 5.0) for p in bank.modes]
    for v in (-2.0, 0.0, 0.004, 0.5, 2.0, 2.7, 4.0, 8.0, 30.0):
        for force in (0.0, 0.3, 100.0, 300.0):
            ops = S.operating_points(bank.modes, v, force, hopfs)
            for p, h, op in zip(bank.modes, hopfs, ops):
                ref = S.operating_point(p, v, force, h)
                assert np.array_equal(op.eigenvalues, ref.eigenvalues)
                assert (op.max_real_part, op.freq_hz, op.min_damping_ratio, op.mu) == \
                    (ref.max_real_part, ref.freq_hz, ref.min_damping_ratio, ref.mu)
                assert op.hopf_margin == ref.hopf_margin or (math.isnan(op.hopf_margin)
                                                             and math.isnan(ref.hopf_margin))

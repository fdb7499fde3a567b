"""Solver results are accepted by their residual, not by the solver's progress flag
(issue 19): each solver of the package, forced down its "no progress" path at a root,
still gives the root; a real failure raises and states the residual reached."""

import numpy as np
import pytest
from scipy import optimize

from brake_squeal import assessment as A, cea, convergence, fitting, stability
from brake_squeal.errors import ConvergenceError


_FSOLVE, _BRENTQ, _LEAST_SQUARES = optimize.fsolve, optimize.brentq, optimize.least_squares


def _fsolve_no_progress(fun, x0, **kw):
    """MINPACK's ``fsolve`` as seen on an AMD EPYC: the root to the last bit, but
    ``ier = 5`` ("not making good progress")."""
    x, info, _ier, _msg = _FSOLVE(fun, x0, **kw)
    return x, info, 5, "The iteration is not making good progress (forced by the test)."


def _brentq_unconverged(f, a, b, **kw):
    """Brent's method reporting ``converged = False`` at the root it found."""
    x, r = _BRENTQ(f, a, b, **kw)
    r.converged = False
    r.flag = "convergence error (forced by the test)"
    return x, r


# ------------------------------------------------------------------ the primitives
def test_solve_accepts_a_root_whatever_the_flag(monkeypatch):
    monkeypatch.setattr(convergence.optimize, "fsolve", _fsolve_no_progress)
    x, res = convergence.solve(lambda z: [z[0] ** 2 - 2.0, z[1] - 1.0], [1.0, 0.0],
                               residual_tol=1e3 * convergence.EPS)
    assert x[0] == pytest.approx(np.sqrt(2.0), rel=1e-14) and np.max(np.abs(res)) < 1e-13


def test_solve_refuses_a_non_root_and_states_the_residual():
    with pytest.raises(ConvergenceError, match=r"^x\^2 \+ 1 has no solution near the start: residual 1 > 2\.22e-13 \(The iteration is not making good progress, as measured by the improvement from the last ten iterations\.\)$"):
        convergence.solve(lambda z: [z[0] ** 2 + 1.0], [0.0], residual_tol=1e3 * convergence.EPS,
                          what="x^2 + 1")


def test_bracketed_root_accepts_by_the_residual(monkeypatch):
    monkeypatch.setattr(convergence.optimize, "brentq", _brentq_unconverged)
    assert convergence.bracketed_root(lambda x: x - 0.25, 0.0, 1.0, xtol=1e-14) == 0.25
    # a sign change that is a jump, not a root: |f| = 1 there, not rounding
    with pytest.raises(ConvergenceError, match=r"\|f\| = 1 at 0\.5"):
        convergence.bracketed_root(lambda x: -1.0 if x < 0.5 else 1.0, 0.0, 1.0, xtol=1e-14,
                                   what="a step")


def test_least_squares_accepted_by_its_gradient():
    sol = optimize.least_squares(lambda z: [z[0] - 3.0, 2.0 * (z[0] - 3.0)], [0.0], method="lm")
    assert convergence.least_squares_accepted(sol)[0]
    sol.status = 0                                # "budget spent", yet at the minimum
    assert convergence.least_squares_accepted(sol)[0]
    sol.optimality, sol.cost = 1.0, 0.5
    ok, msg = convergence.least_squares_accepted(sol)
    assert not ok and "first-order optimality 1 > 1e-08" in msg


def test_aberth_accepts_roots_by_the_backward_error_when_the_step_test_does_not_fire():
    """Both Aberth iterations of the compiled assessment, given a budget too small for
    their step test (one step) at the exact roots, accept them by the residual; from a
    start away from the roots, one step is not a root and is refused."""
    r = np.array([1 + 2j, 1 - 2j, -0.5 + 3j, -0.5 - 3j])
    b3, b2, b1, b0 = np.poly(r).real[1:]
    u, v, ok = A._roots_pairs(r[0], r[2], b3, b2, b1, b0, 1)
    assert ok and (u, v) == (r[0], r[2])
    assert not A._roots_pairs(r[0] + 0.3, r[2] - 0.2, b3, b2, b1, b0, 1)[2]
    *z, ok = A._roots_four(*r, b3, b2, b1, b0, 1)
    assert ok and np.allclose(z, r, rtol=0, atol=1e-15)
    assert not A._roots_four(*(r + 0.1), b3, b2, b1, b0, 1)[-1]
    # with the default budget, the same start converges
    u, v, ok = A._roots_pairs(r[0] + 0.3, r[2] - 0.2, b3, b2, b1, b0)
    assert ok and abs(u - r[0]) < 1e-14 and abs(v - r[2]) < 1e-14


# ------------------------------------------------------------------ the package's solvers
def test_rsm_fit_is_the_same_when_minpack_reports_no_progress(monkeypatch):
    """The failure seen on another CPU: Eq. 22's root with ``ier = 5``. Same run, same
    machine, so the two solutions are compared bit for bit."""
    want = fitting.fit_rsm()
    monkeypatch.setattr(convergence.optimize, "fsolve", _fsolve_no_progress)
    got = fitting.fit_rsm()
    assert (got.params.k1, got.params.k2, got.params.theta) == \
        (want.params.k1, want.params.k2, want.params.theta)


def test_brent_roots_of_the_package_are_accepted_by_their_residual(monkeypatch, paper):
    want_theta = fitting.tune_theta(paper, 0.4)
    want_hopf = cea.hopf_point(paper.replace(c1=1.0, c2=1.0), 0.0, 1.0, method="numerical")
    want_vc = stability.critical_speed_exact(paper, 100.0, 6.0)
    monkeypatch.setattr(convergence.optimize, "brentq", _brentq_unconverged)
    assert fitting.tune_theta(paper, 0.4) == want_theta
    got_hopf = cea.hopf_point(paper.replace(c1=1.0, c2=1.0), 0.0, 1.0, method="numerical")
    assert got_hopf.mu == want_hopf.mu
    assert stability.critical_speed_exact(paper, 100.0, 6.0) == want_vc


def test_fit_curve_success_is_the_gradient_test(monkeypatch):
    """A least squares that spends its budget at the minimum is a success."""
    p = fitting.PAPER_FINAL
    base = fitting.ModelParams().replace(k1=p["k1"], k2=p["k2"], theta=p["theta"])
    mu = np.linspace(0.0, 1.0, 21)
    lam = fitting.upper_eigenvalues(base, mu)
    f = np.abs(lam.imag).max(axis=1) / (2 * np.pi)
    r = lam.real.max(axis=1)
    def budget_spent(*a, **kw):
        sol = _LEAST_SQUARES(*a, **kw)
        sol.status = 0
        return sol
    monkeypatch.setattr(fitting, "least_squares", budget_spent)
    fit = fitting.fit_curve(mu, f, r)
    assert fit.success, fit.message

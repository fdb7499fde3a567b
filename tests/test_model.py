"""Model matrices, equilibrium and eigenvalues against independent computations."""

import math

import numpy as np
import pytest
import scipy.linalg

from brake_squeal import model
from brake_squeal.params import ModelParams


def _pencil_eigenvalues(p, mu):
    """Quadratic eigenvalue problem (M l^2 + C l + K) v = 0 via the companion pencil."""
    w = math.sqrt(p.k1 / p.m1)        # time scaling lambda = w sigma keeps the pencil balanced
    m, c, k = model.mass_matrix(p), model.damping_matrix(p, mu) / w, model.stiffness_matrix(p, mu) / w**2
    z, i = np.zeros((2, 2)), np.eye(2)
    a = np.block([[z, i], [-k, -c]])
    b = np.block([[i, z], [z, m]])
    return _sorted(w * scipy.linalg.eig(a, b, right=False))


def _sorted(lam):
    """Sort by imaginary part, then real part (robust to round-off in Re)."""
    lam = np.asarray(lam)
    return lam[np.lexsort((np.round(lam.real, 3), np.round(lam.imag, 3)))]


def test_matrices_follow_equation_1_with_erratum(paper):
    t = math.tan(paper.theta)
    k = model.stiffness_matrix(paper, 0.3)
    assert k[1, 1] == pytest.approx(+paper.k1)       # erratum: Eq. 7 prints -k1
    assert k[1, 0] == pytest.approx(-paper.k1 * t)
    assert k[0, 1] == pytest.approx(paper.k1 * (0.3 - t))
    assert k[0, 0] == pytest.approx(paper.k1 * (t * t - 0.3 * t) + paper.k2 * (1 + 0.3 * t))
    m = model.mass_matrix(paper)
    assert m[0, 0] == pytest.approx(paper.m2 / math.cos(paper.theta) ** 2)
    assert model.force_vector(paper).tolist() == [0.0, -100.0]


def test_matrices_derived_from_force_balance():
    """Eliminating N from Eq. 1 by hand, for one state, gives M x'' = F - C x' - K x."""
    p = ModelParams(c1=3.0, c2=7.0, theta=0.2)
    mu, t = 0.45, math.tan(0.2)
    x, y, xd, yd = 1e-6, -2e-6, 0.3, -0.1
    # Eq. 1 with y = X tan(theta), T = mu N: unknowns Xdd, Ydd, N
    a = np.array([
        [0.0, p.m1, 0.0],
        [p.m2, 0.0, math.sin(0.2) - mu * math.cos(0.2)],
        [p.m2 * t, 0.0, -(math.cos(0.2) + mu * math.sin(0.2))],
    ])
    rhs = np.array([
        -p.F_brake - p.c1 * (yd - t * xd) - p.k1 * (y - t * x),
        -p.c2 * xd - p.k2 * x,
        p.c1 * (yd - t * xd) + p.k1 * (y - t * x),
    ])
    xdd, ydd, _ = np.linalg.solve(a, rhs)
    acc = np.linalg.solve(model.mass_matrix(p), model.force_vector(p)
                          - model.damping_matrix(p, mu) @ [xd, yd]
                          - model.stiffness_matrix(p, mu) @ [x, y])
    assert acc == pytest.approx([xdd, ydd], rel=1e-10)


@pytest.mark.parametrize("mu", [0.0, 0.2, 0.389, 0.5, 0.9])
@pytest.mark.parametrize("damping", [0.0, 5.0])
def test_eigenvalues_match_companion_pencil(paper, mu, damping):
    p = paper.replace(c1=damping, c2=2 * damping)
    ours = _sorted(model.eigenvalues(p, mu))
    ref = _pencil_eigenvalues(p, mu)
    assert np.allclose(ours, ref, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("mu", [0.1, 0.389, 0.3895])
def test_undamped_frequencies_match_exact_quadratic(paper, mu):
    """50-digit solution of det(M s + K) = 0, s = lambda^2 (undamped, below mu0)."""
    from decimal import Decimal, getcontext
    getcontext().prec = 50
    m, k = model.mass_matrix(paper), model.stiffness_matrix(paper, mu)
    ma, mb = Decimal(m[0, 0]), Decimal(m[1, 1])
    k00, k01, k10, k11 = (Decimal(x) for x in k.ravel())
    a, b, c = ma * mb, ma * k11 + mb * k00, k00 * k11 - k01 * k10
    d = (b * b - 4 * a * c).sqrt()
    exact = sorted(float((-(-b + sgn * d) / (2 * a)).sqrt()) for sgn in (1, -1))
    ours = np.sort(np.abs(model.eigenvalues(paper, mu).imag))[::2]
    assert ours == pytest.approx(exact, rel=1e-11)


def test_static_equilibrium_solves_k_x_f(paper):
    x0 = model.static_equilibrium(paper, 0.4)
    assert model.stiffness_matrix(paper, 0.4) @ x0 == pytest.approx(model.force_vector(paper), abs=1e-9)
    t = math.tan(paper.theta)
    assert x0[0] == pytest.approx(paper.F_brake * (0.4 - t) / (paper.k2 * (1 + 0.4 * t)), rel=1e-9)


def test_frequencies_and_damping_ratio():
    lam = np.array([-3 + 4j, -3 - 4j, 2 + 0j, 0j])
    assert model.frequencies_hz(lam) == pytest.approx([4 / (2 * math.pi)] * 2 + [0, 0])
    assert model.damping_ratios(lam) == pytest.approx([0.6, 0.6, -1.0, 0.0])


def test_undamped_below_hopf_is_neutrally_stable(paper):
    lam = model.eigenvalues(paper, 0.2)
    assert np.max(np.abs(lam.real)) < 1e-6
    assert model.max_real_part(paper, 0.9) == pytest.approx(727.94, abs=0.05)   # NOTES.md

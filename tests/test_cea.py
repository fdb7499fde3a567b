"""Mu sweeps and the Hopf point: closed form against the numerical root."""

import numpy as np
import pytest

from brake_squeal import cea, model
from brake_squeal.errors import ParameterError


def test_paper_params_hopf_point_matches_notes(paper):
    h = cea.hopf_point(paper)
    assert h.method is cea.HopfMethod.CLOSED_FORM
    assert h.mu == pytest.approx(0.38950, abs=1e-5)
    assert h.freq_hz == pytest.approx(7168.3, abs=0.1)


@pytest.mark.parametrize("theta", [0.0018, 0.0021, 0.0065, 0.05])
def test_closed_form_agrees_with_numerical_root(paper, theta):
    p = paper.replace(theta=theta)
    closed = cea.hopf_point(p, 0.0, 1.0, method="closed_form")
    num = cea.hopf_point(p, 0.0, 1.0, method="numerical")
    assert closed.mu == pytest.approx(num.mu, abs=1e-10)
    assert closed.freq_hz == pytest.approx(num.freq_hz, rel=1e-7)   # 0.7 mHz: sqrt(eps) at a defective eigenvalue


def test_discriminant_sign_matches_flutter(paper):
    d2, d1, d0 = cea.discriminant_coefficients(paper)
    for mu in np.linspace(0, 1, 21):
        unstable = model.max_real_part(paper, mu) > 1e-3
        assert ((d2 * mu + d1) * mu + d0 < 0) == unstable


def test_damping_moves_hopf_point_down(paper):
    h = cea.hopf_point(paper.replace(c1=1.0, c2=1.0))
    assert h.method is cea.HopfMethod.NUMERICAL
    assert h.mu == pytest.approx(0.3879, abs=2e-4)      # NOTES.md: damping destabilises
    assert h.mu < cea.hopf_point(paper).mu
    assert model.max_real_part(paper.replace(c1=1.0, c2=1.0), h.mu - 1e-6) < 0
    assert model.max_real_part(paper.replace(c1=1.0, c2=1.0), h.mu + 1e-6) > 0


def test_no_hopf_point_in_range_is_none(paper):
    assert cea.hopf_point(paper, 0.0, 0.3) is None
    assert cea.hopf_point(paper, 0.5, 0.9) is None          # already unstable at start
    assert cea.hopf_point(paper.replace(c1=1.0, c2=1.0), 0.0, 0.3) is None


def test_pad_damping_alone_destabilises_above_tan_theta(paper):
    """With c2 = 0, C[0][0] = c1 tan(theta) (tan(theta) - mu) < 0 once mu > tan(theta)."""
    h = cea.hopf_point(paper.replace(c1=1.0), 0.0, 0.3)
    assert h.mu == pytest.approx(np.tan(paper.theta), rel=0.05)


def test_sweep_tracks_branches_continuously(paper):
    mu = np.linspace(0.0, 1.0, 201)
    sw = cea.mu_sweep(paper, mu)
    assert sw.eigenvalues.shape == (201, 4)
    steps = np.abs(np.diff(sw.eigenvalues, axis=0))
    # continuity: no branch jumps by more than a small fraction of the frequency
    assert steps.max() < 0.05 * np.abs(sw.eigenvalues).max()
    assert sw.max_real_part[-1] == pytest.approx(model.max_real_part(paper, 1.0))
    # each tracked set is the full spectrum
    for i in (0, 80, 200):
        assert np.allclose(np.sort_complex(sw.eigenvalues[i]),
                           np.sort_complex(model.eigenvalues(paper, mu[i])))


def test_sweep_rejects_bad_grids(paper):
    with pytest.raises(ParameterError, match="empty"):
        cea.mu_sweep(paper, [])
    with pytest.raises(ParameterError, match="finite"):
        cea.mu_sweep(paper, [0.1, float("nan")])
    with pytest.raises(ParameterError, match="method must be one of"):
        cea.hopf_point(paper, method="bisect")
    with pytest.raises(ParameterError, match="c1 = c2 = 0"):
        cea.hopf_point(paper.replace(c2=1.0), method="closed_form")
    with pytest.raises(ParameterError, match="mu_max must be > mu_min"):
        cea.hopf_point_numerical(paper, 0.5, 0.5)

"""Friction laws: Eq. 23, the signed law, fade-out at standstill and release, slope."""

import numpy as np
import pytest

from brake_squeal import friction as F


def test_paper_law_eq23(paper):
    assert F.friction_coefficient(paper, 2.5, 0.0) == pytest.approx(0.4625 - 0.025 * 2.5)
    # backwards relative sliding still gives the same sign (Eq. 23 uses |v_rel|)
    c = np.cos(paper.theta)
    assert F.friction_coefficient(paper, 1.0, 5.0 * c) == pytest.approx(0.4625 - 0.025 * 4.0)


def test_signed_law_follows_relative_velocity(paper):
    p = paper.replace(friction_law="signed")
    c = np.cos(p.theta)
    assert F.friction_coefficient(p, 2.5, 0.0) == pytest.approx(0.4, rel=1e-9)
    assert F.friction_coefficient(p, 1.0, 5.0 * c) == pytest.approx(-(0.4625 - 0.1), rel=1e-9)
    assert F.friction_coefficient(p, 1.0, 1.0 * c) == pytest.approx(0.0, abs=1e-12)


def test_fade_out_at_standstill_and_release(paper):
    assert F.friction_coefficient(paper, 0.0, 0.3) == 0.0
    assert F.friction_coefficient(paper, 0.005, 0.0) == pytest.approx(0.5 * (0.4625 - 0.025 * 0.005))
    assert F.friction_coefficient(paper, 2.0, 0.0, force=0.0) == 0.0
    assert F.contact_factor(paper, -3.0, 50.0) == 1.0


@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v", [0.5, 2.5, -1.0, 0.02])
def test_slope_matches_numerical_derivative(paper, law, v):
    p = paper.replace(friction_law=law)
    h = 1e-7
    num = (F.friction_coefficient(p, v, h) - F.friction_coefficient(p, v, -h)) / (2 * h)
    assert F.friction_slope(p, v) == pytest.approx(num, rel=1e-5)


def test_law_validation(paper):
    from brake_squeal.errors import ParameterError
    with pytest.raises(ParameterError, match="friction_law must be one of paper, signed"):
        paper.replace(friction_law="coulomb")
    with pytest.raises(ParameterError, match="v_reg must be > 0"):
        paper.replace(v_reg=0.0)

"""Speed sweeps and the two stability criteria."""

import pytest

from brake_squeal import analysis


def test_stability_boundary_criteria(paper):
    b = analysis.stability_boundary(paper, [2.5, 2.9, 3.0, 3.1, 3.2, 3.5], duration=0.6)
    assert b.critical_speed_linear == pytest.approx(3.127, abs=0.005)
    assert 2.9 < b.critical_speed_transient < 3.2
    assert b.critical_speed_coupling == pytest.approx(2.92, abs=0.005)
    sw = b.sweep
    # transient growth tracks the linear growth rate in the flutter regime
    assert sw.growth_rate[0] == pytest.approx(sw.linear_growth_rate[0], rel=0.15)
    assert sw.amplitude_y_dot[0] > 10 * sw.amplitude_y_dot[-1]


def test_sweep_amplitude_grows_as_speed_drops(paper):
    sw = analysis.speed_sweep(paper, [0.5, 1.5, 2.5, 3.5], duration=0.5)
    assert list(sw.amplitude_y_dot) == sorted(sw.amplitude_y_dot, reverse=True)
    assert all(7100 < f < 7300 for f in sw.dominant_freq_hz)
    assert analysis.classify_bifurcation(sw, 3.13) in ("supercritical", "subcritical")


def test_sweep_bad_input(paper):
    from brake_squeal.errors import ParameterError
    with pytest.raises(ParameterError, match="speed range is empty"):
        analysis.speed_sweep(paper, [], 0.5)
    with pytest.raises(ParameterError, match="duration must be >"):
        analysis.speed_sweep(paper, [1.0], 0.05)

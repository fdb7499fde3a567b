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
    assert not sw.diverged.any()


def test_hopf_criticality(paper):
    none = analysis.hopf_criticality(paper)          # c = 0: slope term unstable at all speeds
    assert none.kind == "none" and "every speed" in none.reason
    sup = analysis.hopf_criticality(paper.replace(c1=20.0, c2=20.0))
    assert sup.kind == "supercritical"
    assert sup.speed_hopf == pytest.approx(2.917, abs=0.01)
    assert sup.amplitude_above < 1e-3 * sup.amplitude_below


def test_signed_law_does_not_saturate_at_low_speed(paper):
    """With the sign-consistent law the friction drop no longer limits the flutter:
    at 0.5 m/s the amplitude is two orders above the paper law's; at 3.5 m/s they agree."""
    signed = analysis.speed_sweep(paper.replace(friction_law="signed"), [0.5, 3.5], duration=0.5)
    ref = analysis.speed_sweep(paper, [0.5, 3.5], duration=0.5)
    assert signed.diverged[0] or signed.amplitude_y_dot[0] > 50 * ref.amplitude_y_dot[0]
    assert signed.amplitude_y_dot[1] == pytest.approx(ref.amplitude_y_dot[1], rel=1e-6)


def test_sweep_bad_input(paper):
    from brake_squeal.errors import ParameterError
    with pytest.raises(ParameterError, match="speed range is empty"):
        analysis.speed_sweep(paper, [], 0.5)
    with pytest.raises(ParameterError, match="duration must be >"):
        analysis.speed_sweep(paper, [1.0], 0.05)

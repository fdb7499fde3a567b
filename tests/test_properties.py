"""Property-based tests (hypothesis) of the core's input handling: any float either
is rejected with a ParameterError naming the argument, or gives finite results."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brake_squeal import ModelParams, cea, stability, transient
from brake_squeal.errors import ParameterError
from brake_squeal.params import PARAM_SPECS

any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
numeric_names = sorted(n for n, s in PARAM_SPECS.items() if s.type == "double")
_settings = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_settings
@given(name=st.sampled_from(numeric_names), value=any_float)
def test_parameter_update_is_rejected_or_valid(name, value):
    try:
        p = ModelParams().replace(**{name: value})
    except ParameterError as exc:
        assert name in str(exc)
        return
    assert math.isfinite(getattr(p, name))
    h = cea.hopf_point(p, 0.0, 5.0)
    assert h is None or (math.isfinite(h.mu) and math.isfinite(h.freq_hz))


@_settings
@given(v=any_float, f=any_float)
def test_operating_point_never_returns_nan(v, f):
    p = ModelParams()
    try:
        op = stability.operating_point(p, v, f)
    except ParameterError as exc:
        assert "speed" in str(exc) or "force" in str(exc)
        return
    assert math.isfinite(op.max_real_part) and math.isfinite(op.min_damping_ratio)
    assert math.isfinite(op.freq_hz)


@settings(max_examples=40, deadline=None)
@given(v=st.floats(-50, 50), f=st.floats(0, 1e4), n=st.integers(0, 3000))
def test_integrator_block_is_finite_or_raises(v, f, n):
    it = transient.Integrator(ModelParams())
    try:
        states, mu = it.advance(n, v, f, decimation=7)
    except Exception as exc:  # noqa: BLE001 - only DivergenceError is allowed
        from brake_squeal.errors import DivergenceError
        assert isinstance(exc, DivergenceError)
        assert np.all(np.isfinite(it.state))
        return
    assert np.all(np.isfinite(states)) and np.all(np.isfinite(mu)) and np.all(np.isfinite(it.state))
    assert states.shape == (n // 7, 4)


@pytest.mark.parametrize("bad", ["k1: [1, 2]", "k1: .nan", "k1: !!python/object:os.system {}"])
def test_yaml_from_outside_is_parsed_safely(tmp_path, bad):
    from brake_squeal.errors import ParameterFileError
    from brake_squeal.params import load_params
    f = tmp_path / "p.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    " + bad + "\n")
    with pytest.raises((ParameterError, ParameterFileError), match="k1|malformed"):
        load_params(f)

"""Property-based tests of the node's engine: any input sample or parameter update
is accepted or rejected and counted; nothing non-finite ever leaves the engine."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brake_squeal.sim.engine import Engine
from brake_squeal.errors import ParameterError
from brake_squeal.sim.config import NODE_PARAM_SPECS, NodeConfig
from brake_squeal.params import ModelParams

MS = 1_000_000
any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
stamp = st.one_of(st.just(0), st.integers(0, 2**62))
sample = st.one_of(
    st.tuples(st.just("p"), stamp, any_float),
    st.tuples(st.just("w"), stamp, st.lists(st.text(max_size=5), max_size=3),
              st.lists(any_float, max_size=3)),
)
_settings = settings(max_examples=120, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _engine(**cfg):
    out = []

    def check(ns, vals):
        assert all(math.isfinite(v) for v in vals), vals
        out.append(vals)

    def check_risk(ns, a, op, v, f, vc):
        assert math.isfinite(v) and math.isfinite(f) and math.isfinite(vc)
        if op is not None:
            assert math.isfinite(op.max_real_part)
    return Engine(ModelParams(), NodeConfig().replace(**cfg), on_state=check, on_risk=check_risk), out


@_settings
@given(samples=st.lists(sample, max_size=40), joint=st.sampled_from(["", "wheel"]))
def test_any_input_is_counted_and_outputs_stay_finite(samples, joint):
    e, out = _engine(wheel_joint=joint)
    now = 10_000 * MS
    fed = {"p": 0, "w": 0}
    for k, smp in enumerate(samples):
        now += 2 * MS
        e.integrate_to(now)
        if smp[0] == "p":
            e.accept_pressure(smp[1], smp[2], now)
        else:
            names = smp[2] if joint else len(smp[2])
            e.accept_wheel(smp[1], names, smp[3], now)
        fed[smp[0]] += 1
        e.maybe_assess(now)
        e.periodic_risk(now)
    assert e.in_pressure.accepted + e.in_pressure.rejected_total == fed["p"]
    assert e.in_wheel.accepted + e.in_wheel.rejected_total == fed["w"]
    assert math.isfinite(e.speed) and math.isfinite(e.force)
    assert abs(e.speed) <= e.config.max_sliding_speed and 0 <= e.force


numeric = sorted(n for n, s in NODE_PARAM_SPECS.items() if s.type == "double")


@_settings
@given(name=st.sampled_from(numeric), value=any_float)
def test_any_parameter_update_is_validated(name, value):
    try:
        c = NodeConfig().replace(**{name: value})
    except ParameterError as exc:
        assert name in str(exc) or "max_lag" in str(exc) or "input_rate" in str(exc) \
            or "squeal" in str(exc) or "warn" in str(exc)
        return
    e, out = _engine()
    e.configure(ModelParams(), c)           # applied between blocks, as the node does
    now = 1_000 * MS
    for k in range(5):
        now += 2 * MS
        e.integrate_to(now)
        e.accept_pressure(now, 1e6, now)
        e.accept_wheel(now, 1, [25.0], now)
        e.periodic_risk(now)

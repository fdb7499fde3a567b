"""Property-based tests of the node's engine: any input sample or parameter update
is accepted or rejected and counted; nothing non-finite ever leaves the engine."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brake_squeal.sim.engine import Engine
from brake_squeal.errors import ParameterError
from brake_squeal.sim.config import NODE_PARAM_SPECS, NodeConfig
from brake_squeal.params import ModelParams
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state

MS = 1_000_000
any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
stamp = st.one_of(st.just(0), st.integers(0, (2**31 - 1) * 10**9))   # int32 seconds in CDR
sample = st.one_of(
    st.tuples(st.just("pressure"), stamp, any_float),
    st.tuples(st.just("wheel"), stamp, st.lists(st.text(max_size=5), max_size=3),
              st.lists(any_float, max_size=3)),
)
_settings = settings(max_examples=120, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _raw(smp):
    sec, nsec = divmod(smp[1], 10**9)
    if smp[0] == "pressure":
        return "pressure", pack_fluid_pressure(sec, nsec, smp[2])
    return "wheel", pack_joint_state(sec, nsec, smp[2], smp[3])


def _check(out):
    for _ns, vals, mode_vals in out.states:
        assert all(math.isfinite(v) for v in vals), vals
        assert all(math.isfinite(v) for arr in mode_vals for v in arr), mode_vals
    for r in out.risks:
        assert all(math.isfinite(v) for v in r.floats()), r


@_settings
@given(samples=st.lists(sample, max_size=40), joint=st.sampled_from(["", "wheel"]))
def test_any_input_is_counted_and_outputs_stay_finite(samples, joint):
    e = Engine(ModelParams(), NodeConfig().replace(wheel_joint=joint))
    now = 10_000 * MS
    fed = {"pressure": 0, "wheel": 0}
    for smp in samples:
        now += 2 * MS
        _check(e.tick(now, [_raw(smp)]))
        fed[smp[0]] += 1
    assert e.in_pressure.accepted + e.in_pressure.rejected_total == fed["pressure"]
    assert e.in_wheel.accepted + e.in_wheel.rejected_total == fed["wheel"]
    assert e.in_pressure.received == fed["pressure"] and e.in_wheel.received == fed["wheel"]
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
    e = Engine(ModelParams(), NodeConfig())
    e.configure(ModelParams(), c)           # applied between ticks, as the node does
    now = 1_000 * MS
    for k in range(5):
        now += 2 * MS
        _check(e.tick(now, [_raw(("pressure", now, 1e6)), _raw(("wheel", now, ["w"], [25.0]))]))

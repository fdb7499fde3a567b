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


_stamped = st.one_of(st.integers(1, (2**31 - 1) * 10**9), st.integers(1, 10**10), stamp)
_finite_or_not = st.one_of(st.floats(-10.0, 200.0), st.floats(-10.0, 200.0), any_float)
_uniform_runs = st.one_of(
    st.tuples(st.just("pressure"), st.just(()), st.lists(st.tuples(_stamped, _finite_or_not, st.floats(0, 1)),
                                                         min_size=1, max_size=8)),
    st.tuples(st.just("wheel"), st.lists(st.sampled_from(["wheel", "hub", ""]), max_size=3),
              st.lists(st.tuples(_stamped, _finite_or_not, st.floats(-5, 5)), min_size=1, max_size=8)))


@_settings
@given(st.one_of(_uniform_runs, _uniform_runs, st.lists(sample, min_size=1, max_size=8)),
       st.sampled_from(["", "wheel"]), st.one_of(st.none(), st.just(1), stamp), st.booleans())
def test_one_pass_take_is_the_take_in_turn(run, joint, last_stamp, in_order):
    """``InputTrack.all_accepted`` + ``hold_run`` (resimulate's one pass over a batch's
    samples) against ``take`` of each sample in turn: whenever the one pass answers, every
    take accepts and holds the value and stamp it said, and ``hold_run`` leaves the track
    as the takes do (counters, value, times: exact, same run); for payloads of one layout,
    stamped and all accepted, it does answer. Layouts of one kind: a pressure run
    (values and variances differ), a JointState run with the same names (velocity, position
    and effort arrays of the names' length) and mixed samples of any layout."""
    from brake_squeal.sim.inputs import PressureInput, WheelInput
    config = NodeConfig(wheel_joint=joint)
    if isinstance(run, tuple):
        key, names, rows = run
        if in_order:                                  # stamps in order (a recording's usual)
            rows = sorted(rows)
        if key == "pressure":
            raws = [pack_fluid_pressure(*divmod(t, 10**9), pa, var) for t, pa, var in rows]
        else:
            from cdrtools import encode
            raws = [encode("sensor_msgs/msg/JointState", {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}}, "name": names,
                "position": [p] * len(names), "velocity": [w] * len(names),
                "effort": [p + w] * len(names)}) for t, w, p in rows]
        stamps = [t for t, *_ in rows]
    else:
        key = run[0][0]
        raws = [_raw(s)[1] for s in run if s[0] == key]
        stamps = None
    kind = PressureInput if key == "pressure" else WheelInput
    tracks = [kind("t") for _ in range(3)]
    for t in tracks:
        t.last_stamp_ns = last_stamp
    got = tracks[0].all_accepted(raws, config)
    now = 5 * 10**18
    taken = [tracks[1].take(r, now, config) for r in raws]
    if got is not None:
        assert all(taken)
        s_got, v_got = got
        assert repr(v_got[-1].item()) == repr(tracks[1].value)
        assert int(s_got[-1]) == tracks[1].last_stamp_ns
        tracks[2].hold_run(len(raws), v_got[-1].item(), int(s_got[-1]), now)
        assert vars(tracks[2]) == vars(tracks[1])
        for r, t_k, v_k in zip(raws, s_got.tolist(), v_got.tolist()):    # each one as its take
            stamp_k, *rest = kind.parse(r, config)
            assert t_k == stamp_k and repr(v_k) == repr(kind.select(*rest, config))
    elif stamps is not None and all(taken) and min(stamps) > 0:
        assert False, "one layout, stamped, all accepted: the one pass should answer"
    assert vars(tracks[0])["received"] == 0                   # read-only


_PLAN_FIELDS = ("_steps", "_next_state_step", "integrated_s", "sim_ns", "_origin_ns", "overruns",
                "capped_ticks", "skipped_s", "clock_jumps")


@_settings
@given(gaps=st.lists(st.one_of(st.integers(1, 4 * MS), st.integers(1, 400 * MS)), min_size=2,
                     max_size=60),
       before=st.lists(st.integers(1, 3 * MS), max_size=4),
       rate=st.sampled_from([1000.0, 300.0, 77.0]), block=st.sampled_from([0.002, 0.0005]))
def test_planning_ticks_as_arrays_is_the_plan_tick_by_tick(gaps, before, rate, block):
    """``Engine._plan_ticks`` (run's batches) gives exactly the steps, the states due (tick,
    sample, stamp) and the counters of planning each tick in turn, or declines (a skip
    ahead, a capped tick, a step count off the decimation grid), in which case the engine
    is as before: exact equality, two paths in one run."""
    cfg = NodeConfig().replace(state_rate_hz=rate, block_period=block)
    a, b = Engine(ModelParams(), cfg), Engine(ModelParams(), cfg)
    now = 1_000 * MS
    for g in before:                       # some ticks first (one tick at a time in both)
        now += g
        for e in (a, b):
            e._plan_each([now])
    ticks = []
    for g in gaps:
        now += g
        ticks.append(now)
    plan = b._plan_ticks(ticks)
    if plan is None:
        plan = b._plan_each(ticks)
    assert plan == a._plan_each(ticks)
    for f in _PLAN_FIELDS:
        assert getattr(b, f) == getattr(a, f), f

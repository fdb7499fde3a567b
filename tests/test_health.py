"""Diagnostic statuses as pure functions of engine and loop snapshots (no DDS)."""

import dataclasses

import pytest

from brake_squeal.params import ModelParams
from brake_squeal.sim import health
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.engine import Engine

MS = 1_000_000
CFG = NodeConfig()


def _run(e, t0_ms, t1_ms, pa=1e6, w=25.0, inputs=True):
    for t in range(t0_ms, t1_ms, 2):
        now = t * MS
        sec, nsec = divmod(now, 10**9)
        e.tick(now, [("pressure", pack_fluid_pressure(sec, nsec, pa)),
                     ("wheel", pack_joint_state(sec, nsec, "wheel", w))] * 2 if inputs else [])
    return t1_ms * MS


def _snap(e, now, loop=None):
    return health.Snapshot(e.stats(now), loop or health.LoopStats())


def _window(*snaps):
    w = health.HealthWindow()
    for s in snaps:
        w.advance(s)
    return w


def test_fresh_inputs_are_ok_with_their_rate():
    e = Engine(ModelParams(), CFG)
    a = _snap(e, _run(e, 1000, 1500))
    w = _window(a, _snap(e, _run(e, 1500, 2500)))
    for i in (0, 1):
        st = health.input_status(w, i, CFG)
        assert st.level == health.OK, st.message
        assert float(st.as_dict()["rate [Hz]"]) == pytest.approx(1000.0, rel=0.01)
    risk = health.risk_status(w)
    assert risk.level == health.WARN and risk.message.startswith("SQUEAL")   # 2.5 m/s squeals
    assert risk.as_dict()["squeal"] == "true"


def test_silent_input_goes_stale_after_the_timeout_only():
    e = Engine(ModelParams(), CFG)
    a = _snap(e, _run(e, 1000, 1500))
    t_b = _run(e, 1500, 1500 + int(CFG.input_timeout * 1e3) - 10, inputs=False)
    b = _snap(e, t_b)
    st = health.input_status(_window(a, b), 0, CFG)
    assert st.level == health.WARN and "rate 0.0 Hz" in st.message      # silent, not yet stale
    c = _snap(e, _run(e, t_b // MS, t_b // MS + 100, inputs=False))
    st = health.input_status(_window(b, c), 0, CFG)
    assert st.level == health.STALE and "holding the last value" in st.message
    assert health.risk_status(_window(c)).level == health.STALE


def test_never_received_and_all_rejected():
    e = Engine(ModelParams(), CFG)
    a = _snap(e, _run(e, 1000, 1100, pa=-1.0))           # every pressure sample negative
    st = health.input_status(_window(a), 0, CFG)
    assert st.level == health.STALE and "negative" in st.message
    b = _snap(e, _run(e, 1100, 1200))
    c = _snap(e, _run(e, 1200, 1300, pa=float("nan")))
    st = health.input_status(_window(b, c), 0, CFG)
    assert st.level == health.ERROR and "all" in st.message and "non_finite" in st.message


def test_realtime_levels_follow_the_loop_and_the_engine():
    e = Engine(ModelParams(), CFG)
    loop_a = health.LoopStats(mono_s=1.0, cpu_s=0.1, ticks=100)
    loop_b = dataclasses.replace(loop_a, mono_s=1.2, cpu_s=0.15, ticks=200, tick_wall_sum_s=0.02)
    t_a = _run(e, 1000, 1200)
    a = _snap(e, t_a, loop_a)
    t_b = _run(e, 1200, 1400)
    b = _snap(e, t_b, loop_b)
    st = health.realtime_status(_window(a, b), CFG)
    d = st.as_dict()
    assert st.level == health.OK and float(d["realtime_factor"]) == pytest.approx(1.0, abs=0.02)
    assert float(d["tick_rate [Hz]"]) == pytest.approx(500.0) and float(d["process_cpu [% of one core]"]) == pytest.approx(25.0)
    silent = health.Snapshot(b.engine, dataclasses.replace(loop_b, silent_s=2.0))
    assert health.realtime_status(_window(a, silent), CFG).level == health.ERROR
    # a stall longer than max_lag: the engine skips ahead and the window reports the overrun
    e.tick(t_b + 500 * MS)
    st = health.realtime_status(_window(b, _snap(e, t_b + 500 * MS, loop_b)), CFG)
    assert st.level == health.WARN and "overrun" in st.message


def test_integrator_and_recorder():
    e = Engine(ModelParams(), CFG)
    st = health.integrator_status(_window(_snap(e, _run(e, 1000, 1300))))
    assert st.level == health.OK and st.as_dict()["finite"] == "true"
    assert 7000 < float(st.as_dict()["dominant_freq [Hz]"]) < 7400
    assert health.recorder_status(None, "").level == health.OK
    bad = health.recorder_status(health.RecorderInfo(error="No space left on device"), "/x.mcap")
    assert bad.level == health.ERROR and "No space" in bad.message
    ok = health.recorder_status(health.RecorderInfo("/x.mcap", "", True, 5, 100, 1.0, "zstd"), "/x.mcap")
    assert ok.level == health.OK and ok.as_dict()["messages"] == "5"

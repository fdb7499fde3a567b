"""The node's engine without ROS, driven through its one step method ``Engine.tick``:
schedule, inputs, window summary, risk transitions, the written tick contract."""

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from brake_squeal import signals
from brake_squeal.params import ModelParams
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.engine import Engine, EngineStats
from brake_squeal.sim.messages import VIBRATION_FIELDS, RiskReport
from brake_squeal.sim.risk import RiskAssessment, RiskLevel

MS = 1_000_000


def pressure(stamp_ns, pa):
    return ("pressure", pack_fluid_pressure(*divmod(stamp_ns, 10**9), pa))


def wheel(stamp_ns, w, name="wheel"):
    return ("wheel", pack_joint_state(*divmod(stamp_ns, 10**9), name, w))


class Sink:
    """Collects what the ticks return (what the node publishes)."""

    def __init__(self):
        self.states, self.risks, self.squeal = [], [], []

    def engine(self, **cfg):
        return Engine(ModelParams(), NodeConfig().replace(**cfg))

    def tick(self, e, now, samples=()):
        out = e.tick(now, samples)
        self.states += out.states
        self.risks += [(r.stamp_ns, RiskLevel(r.level), r.squeal, r.sliding_speed, r.brake_force)
                       for r in out.risks]
        self.squeal += [flag for _ns, flag in out.squeal]
        return out


def drive(sink, e, t_end_ms, speed, pa=1e6, t0_ms=0, step_ms=2, input_ms=1):
    """Feed inputs at 1 kHz and tick every 2 ms, as the node does."""
    t = t0_ms
    while t < t_end_ms:
        now = (1_000 + t) * MS
        samples = []
        for _ in range(step_ms // input_ms):
            samples += [pressure(now, pa), wheel(now, speed / e.config.pad_radius)]
        sink.tick(e, now, samples)
        t += step_ms
    return t


def test_state_rate_and_clock_schedule():
    sink = Sink()
    e = sink.engine()
    drive(sink, e, 1000, 2.5)
    ns = np.array([s[0] for s in sink.states])
    assert len(ns) == pytest.approx(1000, abs=3)                       # 1000 Hz for 1 s
    assert np.allclose(np.diff(ns), 1e6, atol=2e4)      # on the 17.4 us output-sample grid
    assert abs(e.sim_ns - (1_000 + 998) * MS) < 2 * e.config.block_period * 1e9
    assert all(math.isfinite(x) for _, vals, _m in sink.states for x in vals)
    assert all(len(vals) == len(VIBRATION_FIELDS) for _, vals, _m in sink.states)
    # a bank of one: the per-mode arrays hold that mode (Ydot, window peak, frequency)
    assert all(m[0] == (vals[3],) and m[1] == (vals[8],) and m[2] == (vals[10],)
               for _, vals, m in sink.states)
    assert e.overruns == 0 and e.clock_jumps == 0


def test_squeal_flag_by_speed_and_hysteresis():
    sink = Sink()
    e = sink.engine()
    t = drive(sink, e, 300, 2.5)
    assert e.risk.assessment.level is RiskLevel.SQUEAL and sink.squeal[-1] is True
    t = drive(sink, e, t + 300, 3.5, t0_ms=t)
    assert e.risk.assessment.squeal is False and sink.squeal[-1] is False
    # inside the hysteresis band the flag keeps its state
    t = drive(sink, e, t + 200, 3.15, t0_ms=t)
    assert e.risk.assessment.squeal is False
    t = drive(sink, e, t + 200, 3.0, t0_ms=t)
    assert e.risk.assessment.squeal is True
    t = drive(sink, e, t + 200, 3.15, t0_ms=t)
    assert e.risk.assessment.squeal is True
    assert sink.squeal == [False, True, False, True] or sink.squeal == [True, False, True]


def test_inputs_rejected_and_held():
    sink = Sink()
    e = sink.engine()
    now = 5 * MS
    out = e.tick(now, [pressure(now, 1e6)])
    assert out.accepted == 1 and e.force == pytest.approx(100.0)
    out = e.tick(now + MS, [pressure(now, bad) for bad in (float("nan"), float("inf"), -1.0, 1e12)])
    assert out.accepted == 0 and e.force == pytest.approx(100.0)
    assert set(e.in_pressure.rejected) == {"non_finite", "negative", "out_of_range"}
    e.tick(now + 2 * MS, [wheel(now, 25.0)])
    assert e.speed == pytest.approx(2.5)
    out = e.tick(now + 3 * MS, [("wheel", pack_joint_state(0, 0, [], [])), wheel(now, float("nan")),
                                wheel(now - 10 * MS, 10.0)])     # empty, NaN, stamp backwards
    assert out.accepted == 0 and e.speed == pytest.approx(2.5)
    assert e.in_wheel.rejected == {"empty": 1, "non_finite": 1, "stamp_backwards": 1}
    named = sink.engine(wheel_joint="front_left")
    named.tick(now, [wheel(now, 1.0, "rear")])
    assert named.in_wheel.rejected == {"joint_not_found": 1}
    named.tick(now + MS, [("wheel", pack_joint_state(*divmod(now, 10**9), ["rear", "front_left"],
                                                     [1.0, 20.0]))])
    assert named.speed == 2.0
    named.tick(now + 2 * MS, [("wheel", pack_joint_state(0, 0, ["front_left"], []))])
    assert named.in_wheel.rejected["no_velocity"] == 1


def test_undecodable_uses_the_fallback_then_counts():
    calls = []

    class Msg:                       # what a full decoder returns
        class header:
            class stamp:
                sec, nanosec = 1, 0
        fluid_pressure = 2e6

    def decoder(raw):
        calls.append(raw)
        if raw == b"bad":
            raise ValueError("garbage")
        return Msg
    e = Engine(ModelParams(), NodeConfig(), decoders={"pressure": decoder})
    out = e.tick(2 * 10**9, [("pressure", b"\x01\x00odd"), ("pressure", b"bad")])
    assert calls == [b"\x01\x00odd", b"bad"] and out.accepted == 1
    assert e.force == pytest.approx(200.0) and e.in_pressure.rejected == {"undecodable": 1}
    assert Engine(ModelParams(), NodeConfig()).tick(10**9, [("wheel", b"x")]).accepted == 0


def test_stale_when_input_stops():
    sink = Sink()
    e = sink.engine(input_timeout=0.1)
    t = drive(sink, e, 100, 2.5)
    assert e.risk.assessment.level is RiskLevel.SQUEAL
    for k in range(100):                       # 200 ms of ticks without input
        sink.tick(e, (1_000 + t + 2 * k) * MS)
    assert e.risk.assessment.level is RiskLevel.STALE and "silent" in e.risk.assessment.reason
    assert sink.risks[-1][1] is RiskLevel.STALE


def test_window_summary_is_signals_summary():
    sink = Sink()
    e = sink.engine()
    drive(sink, e, 200, 2.5)
    ref = signals.window_summary(e.window.samples()[0], e.sample_rate_hz)
    total, modes = e.window.summaries(e.sample_rate_hz)
    assert total == pytest.approx(ref, rel=1e-12) and modes == (total,)
    assert 7100 < ref[2] < 7300


def test_deterministic():
    runs = []
    for _ in range(2):
        sink = Sink()
        drive(sink, sink.engine(), 200, 2.0)
        runs.append((sink.states, sink.risks))
    assert runs[0] == runs[1]


def test_tick_contract():
    """What a tick returns: states stamped after the previous tick's end and up to
    now, risks at now (periodic at risk_rate_hz, plus level changes), squeal changes
    with their assessment; a non-positive clock does nothing."""
    sink = Sink()
    e = sink.engine()
    assert e.tick(0, [pressure(0, 1e6)]).accepted == 0 and e.in_pressure.received == 0
    prev_end = None
    n_risk = 0
    for k in range(200):
        now = (1_000 + 2 * k) * MS
        out = e.tick(now, [pressure(now, 1e6), wheel(now, 25.0)])
        assert out.accepted == 2
        for ns, _vals, _m in out.states:
            assert ns <= now and (prev_end is None or ns > prev_end - 2 * MS)
        if out.states:
            prev_end = out.states[-1][0]
        assert all(isinstance(r, RiskReport) and r.stamp_ns == now for r in out.risks)
        assert all(ns == now for ns, _f in out.squeal)
        n_risk += len(out.risks)
    assert n_risk == pytest.approx(0.4 * 50, abs=3)        # 0.4 s at 50 Hz, + level changes
    s = e.stats(now)
    assert isinstance(s, EngineStats) and s.states_emitted == pytest.approx(400, abs=3)
    assert s.input("/brake/pressure").accepted == 200 and s.risks_emitted == n_risk


def test_assess_gives_the_risk_before_the_integration_and_nothing_changes():
    """``assess(now, samples)`` then ``advance(now)``: the step's risk reports and flag
    changes come from assess before the kernel integrates (the integrator has not moved, the
    held inputs are still the old ones), the states from advance; every output is the same
    as from ``tick`` in one call, in content and order per topic."""
    plain, split = Engine(ModelParams(), NodeConfig()), Engine(ModelParams(), NodeConfig())
    got_plain = []
    speeds = [2.5] * 100 + [3.5] * 100 + [2.0] * 100       # flag changes both ways
    for k, v in enumerate(speeds):
        now = (1_000 + 2 * k) * MS
        samples = [pressure(now, 1e6), wheel(now, v / 0.1)]
        a = plain.tick(now, samples)
        got_plain.append((a.states, a.risks, a.squeal, a.accepted))
        steps_before, speed_before = split.integrator.steps, split.speed
        risk = split.assess(now, samples)
        assert (split.integrator.steps, split.speed, risk.states) == (steps_before, speed_before, [])
        states = split.advance(now)
        assert not states.risks and not states.squeal and not states.accepted
        assert (states.states, risk.risks, risk.squeal, risk.accepted) == got_plain[-1]
    flags = [f for _s, _r, sq, _a in got_plain for _ns, f in sq]
    assert flags == [True, False, True]


def test_one_encoder_for_the_node_and_resimulate():
    """:func:`sim.outputs.step` (what the node and resimulate both call): the risk messages
    are emitted before the kernel runs, then the states; the returned file order is the
    states, the risks, the flag changes, each encoded once with the raw packers (the bytes of
    ``pack_state`` / ``pack_risk`` / ``pack_bool`` of ``tick``'s outputs)."""
    from brake_squeal.sim.cdr import pack_bool, pack_risk, pack_state
    from brake_squeal.sim.outputs import OutputMessage, step
    plain, stepped = Engine(ModelParams(), NodeConfig()), Engine(ModelParams(), NodeConfig())
    speeds = [2.5] * 60 + [3.5] * 60
    n_flags = 0
    for k, v in enumerate(speeds):
        now = (1_000 + 2 * k) * MS
        samples = [pressure(now, 1e6), wheel(now, v / 0.1)]
        a = plain.tick(now, samples)
        want = ([OutputMessage("vibration", ns, pack_state(ns, vals, modes))
                 for ns, vals, modes in a.states]
                + [OutputMessage("risk", r.stamp_ns, pack_risk(r)) for r in a.risks]
                + [OutputMessage("squeal", ns, pack_bool(f)) for ns, f in a.squeal])
        emitted = []

        def emit(m):
            emitted.append((m, stepped.integrator.steps))
        steps_before = stepped.integrator.steps
        got = step(stepped, now, samples, emit)
        assert got == want
        n_risk = len(a.risks) + len(a.squeal)
        assert [m for m, _s in emitted] == want[len(a.states):] + want[:len(a.states)]
        assert all(s == steps_before for _m, s in emitted[:n_risk])   # before the kernel
        n_flags += len(a.squeal)
    assert n_flags >= 1


@pytest.mark.parametrize("modes,rejects", [(1, False), (3, False), ("diverging", False), (1, True)])
def test_run_in_batches_gives_the_messages_of_step_per_tick(modes, rejects, monkeypatch):
    """:func:`sim.outputs.run` (resimulate's batches of steps through ``Engine.run``) gives,
    step for step, the messages :func:`sim.outputs.step` gives one tick at a time: the same
    bytes (two paths in the same run), for one mode and a bank, batches of any length, a
    speed sweep through the squeal range (flag changes, window summaries refreshed inside
    batches), a silent input (STALE), a clock that jumps back (stepped one at a time) and
    a mode that diverges again and again (mu = 0.9 without slope: restarts from rest).
    Batches are planned as arrays (``Engine._plan_ticks``). Clean batches take their
    samples in one pass (``Engine._accepted_runs``); with
    rejected samples (negative pressures, stamps that go back, another joint layout) in
    some batches those take them one by one, and the counters agree as well."""
    from banktools import make_bank
    from brake_squeal.sim.outputs import run, step
    bank = {1: ModelParams(), 3: make_bank(),
            "diverging": ModelParams().replace(mu_s=0.9, mu_k=0.0)}[modes]
    one, batched = Engine(bank, NodeConfig()), Engine(bank, NodeConfig())
    one_pass, planned = [], []
    monkeypatch.setattr(batched, "_assess_runs", lambda *a, f=batched._assess_runs: (
        one_pass.append(a[2]), f(*a))[1])
    monkeypatch.setattr(batched, "_plan_ticks", lambda t, f=batched._plan_ticks: (
        lambda plan: (planned.append(plan is not None), plan)[1])(f(t)))
    ticks, samples, ends = [], [], []
    for k in range(900):
        now = (1_000 + 2 * k - (1_000 if k >= 700 else 0)) * MS      # jumps back at k = 700
        v = 4.5 - 3.5 * k / 900
        if not 300 <= k < 400:                                       # the wheel silent a while
            samples.append(wheel(now, v / 0.1))
        samples.append(pressure(now, 1e6))
        if rejects and k in (10, 150, 205):
            samples += [pressure(now, -1.0), wheel(now - 50 * MS, v / 0.1),
                        wheel(now, v / 0.1, name="other")]
        ticks.append(now)
        ends.append(len(samples))
    want, a = [], 0
    for now, e in zip(ticks, ends):
        want.append(step(one, now, samples[a:e]))
        a = e
    got, i = [], 0
    for n in (1, 2, 137, 5, 255, 300, 200):
        a = ends[i - 1] if i else 0
        got += run(batched, ticks[i:i + n], samples[a:ends[i + n - 1]],
                   [e - a for e in ends[i:i + n]])
        i += n
    assert i == len(ticks) and len(got) == len(want)
    assert got == want
    assert len(one_pass) >= (300 if rejects else 600)      # the batches before the clock jump
    assert sum(planned) >= 4                 # batches planned as arrays (Engine._plan_ticks)
    assert one.in_pressure.rejected_total == (3 if rejects else 0)
    kinds = {m.key for msgs in want for m in msgs}
    assert kinds == {"vibration", "risk", "squeal"}
    assert (one.divergences > 1) == (modes == "diverging")
    sb, so = batched.stats(ticks[-1]), one.stats(ticks[-1])
    for f in dataclasses.fields(EngineStats):
        if f.name == "sim_time_s":          # summed per kernel call: to the sum's rounding
            assert sb.sim_time_s == pytest.approx(so.sim_time_s, rel=1e-12)
        elif f.name != "step_wall_s":
            assert repr(getattr(sb, f.name)) == repr(getattr(so, f.name)), f.name


def test_risk_report_builds_speed_margin_once():
    sink = Sink()
    e = sink.engine()
    drive(sink, e, 100, 2.5)
    r = e.tick((1_000 + 100) * MS, [pressure((1_000 + 100) * MS, 1e6)])
    top = e.risk.modes[0]
    rep = RiskReport.build(1, e.risk.assessment, top, -2.5, 100.0, e.risk.modes)
    assert rep.speed_margin == pytest.approx(2.5 - e.risk.critical_speed)
    assert rep.floats()[-2:] == (-2.5, 100.0)
    assert rep.mode_names == ("mode",) and rep.mode_critical_speed == (e.risk.critical_speed,)
    assert rep.mode_max_real_part == (rep.max_real_part,)
    stale = RiskReport.build(1, RiskAssessment(RiskLevel.STALE, False, "x"), None, float("nan"),
                             1.0, e.risk.modes)
    assert stale.floats() == (0.0,) * 6 + (1.0,) and r.states is not None


def test_clock_jump_back_resyncs_input_stamps():
    """Simulated time jumps back 5 s and the inputs' stamps with it: after the jump
    new samples stamped near the clock are accepted again (not 'stamp_backwards')."""
    e = Engine(ModelParams(), NodeConfig())
    t = 20_000 * MS
    for k in range(100):                      # 200 ms at the old time, stamped with it
        t += 2 * MS
        assert e.tick(t, [pressure(t, 1e6)]).accepted == 1
    t_new = t - 5_000 * MS
    e.tick(t_new)
    assert e.clock_jumps == 1
    assert e.tick(t_new, [pressure(t - 1 * MS, 1e6)]).accepted == 0     # a stale sample from before
    for k in range(10):
        t_new += 2 * MS
        assert e.tick(t_new, [pressure(t_new, 1e6)]).accepted == 1
    assert e.in_pressure.stamp_resyncs == 1


# ------------------------------------------------------------------ stats: a consistent snapshot
def test_stats_read_during_a_tick_in_another_thread_is_the_state_after_it():
    """A reader in another thread calling stats() while a tick is halfway (the kernel has
    run, the counters are not yet updated) gets the state after that tick, not a mix; the
    ticking thread does not wait for it (the reader is parked the whole time)."""
    import threading
    sink = Sink()
    e = sink.engine()
    drive(sink, e, 100, 2.5)
    real_advance = e.integrator.advance_segments       # the engine's one kernel call
    got, started = [], threading.Event()

    def reader():
        started.set()
        got.append(e.stats(0))

    def advance_then_read(*a, **kw):
        res = real_advance(*a, **kw)              # the steps are taken, integrated_s not yet
        t = threading.Thread(target=reader)
        t.start()
        started.wait(5.0)
        time.sleep(0.05)                          # the reader runs now, mid-tick
        assert not got, "stats() returned a snapshot of a tick in progress"
        advance_then_read.thread = t
        return res
    e.integrator.advance_segments = advance_then_read
    drive(sink, e, 104, 2.5, t0_ms=100)
    e.integrator.advance_segments = real_advance
    advance_then_read.thread.join(5.0)
    s = got[0]
    assert s.steps == e.integrator.steps and s.integrated_s == e.integrated_s
    assert s.sim_ns == e.sim_ns and s.states_emitted == e.emitted_states


def test_stats_are_consistent_while_another_thread_ticks():
    """Snapshots taken continuously while a thread ticks: within each, the simulated time
    integrated is the integrator's steps times dt (to the float sum's rounding), the
    accepted samples are those received, and the inputs' counts never go back."""
    import threading
    sink = Sink()
    e = sink.engine()
    drive(sink, e, 20, 2.5)
    stop = threading.Event()

    def ticker():
        t = 20
        while not stop.is_set() and t < 3000:
            t = drive(sink, e, t + 2, 2.5, t0_ms=t)
            time.sleep(0.0005)                    # a real-time driver waits between ticks
    th = threading.Thread(target=ticker)
    th.start()
    snaps = []
    try:
        while th.is_alive() and len(snaps) < 2000:
            snaps.append(e.stats(0))
    finally:
        stop.set()
        th.join(30.0)
    assert len(snaps) > 50
    last = 0
    for s in snaps:
        assert s.integrated_s == pytest.approx(s.steps * s.dt_s, rel=1e-12)
        assert s.sim_time_s == pytest.approx(s.steps * s.dt_s, rel=1e-12)
        assert all(i.accepted == i.received for i in s.inputs)
        assert s.inputs[0].received >= last
        last = s.inputs[0].received


# ------------------------------------------------------------------ warm-up: nothing compiled in a tick
def _dispatchers():
    """Every numba dispatcher of the package's modules: {qualified name: dispatcher}."""
    import importlib
    import pkgutil

    import brake_squeal
    from numba.core.registry import CPUDispatcher
    out = {}
    for info in pkgutil.walk_packages(brake_squeal.__path__, "brake_squeal."):
        if ".ros" in info.name or ".cli" in info.name or info.name.endswith(".node"):
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{info.name}.{name}"] = obj
    return out


def _ticks_after(warm_up):
    """{dispatcher: (signatures before, after)} of the kernels that gained a signature (were
    compiled or loaded from the cache) in ticks after the engine was built (and warmed up).
    The ticks cover inputs moving, a force step (new critical speeds), STALE, recovery
    and a reconfiguration."""
    from brake_squeal.bank import Bank
    sink = Sink()
    e = Engine(ModelParams(), NodeConfig())
    if warm_up:
        e.warm_up()
    seen = {k: len(d.signatures) for k, d in _dispatchers().items()}
    t = drive(sink, e, 300, 2.5)
    t = drive(sink, e, t + 300, 3.5, pa=5e5, t0_ms=t)
    t = drive(sink, e, t + 300, 0.0, pa=0.0, t0_ms=t)
    for k in range(300):                          # no input: STALE after input_timeout
        sink.tick(e, (1_000 + t + 2 * k) * MS)
    t = drive(sink, e, t + 1200, 2.0, t0_ms=t + 600)
    e.configure(Bank.of(ModelParams(k2=2.09e9)), e.config.replace(squeal_on=8.0))
    drive(sink, e, t + 300, 2.5, t0_ms=t)
    assert any(level is RiskLevel.STALE for _t, level, *_ in sink.risks)
    return {k: (seen.get(k, 0), len(d.signatures)) for k, d in _dispatchers().items()
            if len(d.signatures) != seen.get(k, 0)}


@pytest.mark.parametrize("warm_up", [True, False])
def test_warm_up_loads_every_kernel_a_tick_uses(warm_up):
    """After Engine.warm_up no tick compiles or loads a kernel (a new signature of any numba
    dispatcher): a cold cache load in the real-time thread's first ticks took ~0.33 s and
    made the node skip ahead at start-up (the one-off test_node failure of issue 19; since
    warm_up also loads the critical-speed kernel, tested here). In a fresh process, so no
    earlier test has loaded them; without warm_up the ticks do load some (the check sees
    them)."""
    import subprocess
    import sys
    code = (f"import json, test_engine; "
            f"print(json.dumps(test_engine._ticks_after({warm_up})))")
    r = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parent,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    grown = json.loads(r.stdout.strip().splitlines()[-1])
    if warm_up:
        assert not grown, f"compiled or loaded during ticks (before, after): {grown}"
    else:
        assert grown


@pytest.mark.parametrize("n_modes,size", [(1, 8), (1, 37), (3, 8), (3, 37)])
def test_one_window_summary_equals_the_many_window_path(n_modes, size):
    """YdotWindow.summaries_at of one window (the node's tick: copied from the ring's newest
    samples) gives the bits of the many-window path (cut from the whole history), for rings
    empty, filling, full and wrapped, and pushes shorter and longer than the ring."""
    from brake_squeal.sim.window import YdotWindow
    rng = np.random.default_rng(size + n_modes)
    win = YdotWindow(size, n_modes)
    rows = win._ring.shape[0]
    for _ in range(60):
        k = int(rng.integers(1, 2 * size))
        y = rng.normal(size=(rows, k))
        for end in sorted({0, 1, k // 2, k}):
            one = win.summaries_at(y, [end], 1000.0)
            many = win.summaries_at(y, [end, end], 1000.0)
            assert np.array_equal(one[0], many[0]) and np.array_equal(one[0], many[1])
        win.push(y)


@pytest.mark.parametrize("n_modes,size", [(1, 8), (1, 37), (3, 8), (3, 37), (8, 37)])
def test_push_states_is_push_of_the_rows(n_modes, size):
    """YdotWindow.push_states (the engine's compiled push of the kernel's samples) leaves the
    window that push of the rows (one mode: its Y'; a bank: numpy's sum over the modes, then
    each mode) of the kept samples leaves: the same samples, oldest first, bit for bit, and
    the same count; for pushes shorter and longer than the ring, with and without a mask."""
    from brake_squeal.sim.window import YdotWindow
    rng = np.random.default_rng(3 * size + n_modes)
    a, b = YdotWindow(size, n_modes), YdotWindow(size, n_modes)
    for _ in range(80):
        k = int(rng.integers(1, 3 * size))
        states = rng.normal(size=(k, n_modes, 4)) * 10.0 ** rng.integers(-6, 1, size=(k, n_modes, 1))
        keep = None if rng.random() < 0.5 else rng.random(k) < 0.7
        kept = states if keep is None else states[keep]
        ydot = kept[:, :, 3]
        if n_modes == 1:
            y = ydot.T
        else:
            y = np.empty((n_modes + 1, ydot.shape[0]))
            y[1:] = ydot.T
            np.sum(y[1:], axis=0, out=y[0])
        a.push(y)
        b.push_states(states, keep)
        assert a.count == b.count
        assert np.array_equal(a.samples(), b.samples())


def test_etd_integrator_in_the_engine():
    """integrator=etd4: the engine runs ETD-RK4 (at 24 steps per period, 8 samples per
    period as RK4's 40), whose window summary after 0.3 s agrees with RK4's at 40 steps per
    period to RK4's own error there (peak and RMS 10 %, frequency 0.1 %; measured 0.9 %, 2.1 %,
    0.02 %; ETD at 40 steps per period is 4.5 % off RK4 in RMS: the envelope beats);
    switching the scheme at run time takes effect, and a bank of two modes runs it too."""
    from brake_squeal.bank import Bank
    from brake_squeal.errors import ParameterError
    summaries = {}
    for integ, spp in (("rk4", 40.0), ("etd4", 24.0)):
        sink = Sink()
        e = sink.engine(integrator=integ, steps_per_period=spp)
        assert e.integrator.method.value == integ and e.sample_rate_hz == pytest.approx(
            8 * e.integrator.frequencies_hz[0], rel=1e-9)
        drive(sink, e, 300, 2.5)
        summaries[integ] = e.window.summaries(e.sample_rate_hz)[0]
    (pk_r, rms_r, f_r), (pk_e, rms_e, f_e) = summaries["rk4"], summaries["etd4"]
    assert pk_e == pytest.approx(pk_r, rel=0.1) and rms_e == pytest.approx(rms_r, rel=0.1)
    assert f_e == pytest.approx(f_r, rel=1e-3)
    e = Sink().engine()
    e.configure(ModelParams(), e.config.replace(integrator="etd4"))
    assert e.integrator.method.value == "etd4"
    two = Bank(("a", "b"), (ModelParams(), ModelParams(k1=2.3e9)))
    assert Engine(two, NodeConfig().replace(integrator="etd4")).integrator.method.value == "etd4"
    with pytest.raises(ParameterError, match="integrator must be one of"):
        Engine(two, NodeConfig().replace(integrator="euler"))


def test_take_reuses_what_peek_decoded(monkeypatch):
    """InputTrack.take of a payload object that peek (Engine.moves) decoded uses that decoding
    (one parse per sample at a wake-up and its step); another object, or the same payload under
    another config, is decoded again; and what is held and counted is a fresh track's."""
    from brake_squeal.sim.inputs import PEEKED_KEPT, WheelInput
    calls = []
    parse = WheelInput.parse
    monkeypatch.setattr(WheelInput, "parse", staticmethod(
        lambda raw, config: calls.append(raw) or parse(raw, config)))
    config = NodeConfig()
    track, fresh = WheelInput("/wheel"), WheelInput("/wheel")
    raws = [wheel(k * MS, 20.0 + k)[1] for k in range(1, 4 + PEEKED_KEPT)]
    for raw in raws:
        assert track.peek(raw, config) == parse(raw, config)[2][0]
    assert len(calls) == len(raws)
    for k, raw in enumerate(raws):               # the oldest were dropped: decoded again
        assert track.take(raw, 100 * MS, config) == fresh.take(raw, 100 * MS, config)
        assert (track.value, track.accepted, track.received) == (fresh.value, fresh.accepted,
                                                                  fresh.received)
    again = len(raws) - PEEKED_KEPT
    assert len(calls) == 2 * len(raws) + again   # fresh's takes, and the dropped ones
    other = config.replace(wheel_joint="")
    raw = wheel(50 * MS, 30.0)[1]
    track.peek(raw, config)
    n = len(calls)
    assert track.take(raw, 200 * MS, other)      # another config: decoded again
    assert len(calls) == n + 1 and track.value == 30.0
    equal = bytes(bytearray(raw))                # equal bytes, another object: decoded again
    track.peek(raw, config)
    track.take(equal, 300 * MS, config)
    assert len(calls) == n + 3



@pytest.mark.parametrize("bank", [False, True])
def test_steps_without_a_taker_for_their_states(bank):
    """``advance(now, states=False)`` (the node with no state subscriber and no recording):
    the integration, the window and the risk are those of steps that assemble their states
    (bit for bit, two engines of the same run), the states are counted, not assembled;
    meanwhile ``stats`` summarises the window as it is, and the first state assembled after
    them carries a fresh summary (of the window at its step's end), the rest of every later
    state as the other engine's."""
    from brake_squeal.bank import load_bank
    params = (load_bank(Path(__file__).parents[1] / "ros_pkg/params/bank_example.yaml")
              if bank else ModelParams())
    a, b = (Engine(params, NodeConfig()) for _ in range(2))
    r = 1.0 / a.config.pad_radius
    out = {"a": [], "b": []}
    untaken = 0
    for k in range(300):
        now = (1_000 + 2 * k) * MS
        speed = 2.5 if k < 150 else 3.5
        smp = [pressure(now, 1e6), wheel(now, speed * r), pressure(now + MS, 1e6),
               wheel(now + MS, speed * r)]
        taken = not 40 <= k < 220                  # b's states have no taker for 180 steps
        for name, e, want in (("a", a, True), ("b", b, taken)):
            o = e.assess(now, smp)
            o.states = e.advance(now, want).states
            out[name].append(o)
        assert np.array_equal(a.integrator.state, b.integrator.state)
        assert np.array_equal(a.window.samples(), b.window.samples())
        if not taken:
            untaken += len(out["a"][-1].states)
            assert out["b"][-1].states == []
            assert b.stats(now).summary == b.window.summaries(b.sample_rate_hz)[0]
        if k == 220:                               # the first step with states again
            fresh = b.window.summaries(b.sample_rate_hz)
    for oa, ob in zip(out["a"], out["b"]):
        assert [dataclasses.astuple(x) for x in oa.risks] == \
            [dataclasses.astuple(x) for x in ob.risks] and oa.squeal == ob.squeal
    assert untaken > 300 and b.untaken_states == untaken == b.stats(0).states_untaken
    assert b.emitted_states == a.emitted_states - untaken
    sa = [s for o in out["a"][220:] for s in o.states]
    sb = [s for o in out["b"][220:] for s in o.states]
    assert len(sa) == len(sb) > 100
    for i, ((na, va, ma), (nb, vb, mb)) in enumerate(zip(sa, sb)):
        assert na == nb and va[:8] == vb[:8] and ma[0] == mb[0]   # stamp, state, inputs
    # the first one's summary is the window's at its step's end (peak, RMS, frequency of the
    # sum; each mode's peak and frequency)
    total, modes = fresh
    assert sb[0][1][8:11] == pytest.approx(total, rel=1e-12)
    assert sb[0][2][1] == pytest.approx(tuple(m[0] for m in modes), rel=1e-12)
    assert sb[0][2][2] == pytest.approx(tuple(m[2] for m in modes), rel=1e-12)

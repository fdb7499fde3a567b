"""The node's engine without ROS: schedule, inputs, window summary, risk transitions."""

import math

import numpy as np
import pytest

from brake_squeal import signals
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.config import NodeConfig
from brake_squeal.params import ModelParams
from brake_squeal.sim.risk import RiskLevel

MS = 1_000_000


class Sink:
    def __init__(self):
        self.states, self.risks, self.squeal = [], [], []

    def engine(self, **cfg):
        return Engine(ModelParams(), NodeConfig().replace(**cfg), on_state=self._s, on_risk=self._r,
                      on_squeal=self.squeal.append)

    def _s(self, ns, vals):
        self.states.append((ns, vals))

    def _r(self, ns, a, op, v, f, vc):
        self.risks.append((ns, a.level, a.squeal, v, f))


def drive(e, t_end_ms, speed, pressure=1e6, t0_ms=0, step_ms=2, input_ms=1):
    """Feed inputs at 1 kHz and tick every 2 ms, as the node does."""
    t = t0_ms
    while t < t_end_ms:
        now = (1_000 + t) * MS
        e.integrate_to(now)
        moved = False
        for k in range(step_ms // input_ms):
            moved |= e.accept_pressure(now, pressure, now)
            moved |= e.accept_wheel(now, 1, [speed / e.config.pad_radius], now)
        if moved:
            e.maybe_assess(now)
        e.periodic_risk(now)
        t += step_ms
    return t


def test_state_rate_and_clock_schedule():
    sink = Sink()
    e = sink.engine()
    drive(e, 1000, 2.5)
    ns = np.array([s[0] for s in sink.states])
    assert len(ns) == pytest.approx(1000, abs=3)                       # 1000 Hz for 1 s
    assert np.allclose(np.diff(ns), 1e6, atol=2e4)      # on the 17.4 us output-sample grid
    assert abs(e.sim_ns - (1_000 + 998) * MS) < 2 * e.config.block_period * 1e9
    assert all(math.isfinite(x) for _, vals in sink.states for x in vals)
    assert e.overruns == 0 and e.clock_jumps == 0


def test_squeal_flag_by_speed_and_hysteresis():
    sink = Sink()
    e = sink.engine()
    t = drive(e, 300, 2.5)
    assert e.assessment.level is RiskLevel.SQUEAL and sink.squeal[-1] is True
    t = drive(e, t + 300, 3.5, t0_ms=t)
    assert e.assessment.squeal is False and sink.squeal[-1] is False
    # inside the hysteresis band the flag keeps its state
    t = drive(e, t + 200, 3.15, t0_ms=t)
    assert e.assessment.squeal is False
    t = drive(e, t + 200, 3.0, t0_ms=t)
    assert e.assessment.squeal is True
    t = drive(e, t + 200, 3.15, t0_ms=t)
    assert e.assessment.squeal is True
    assert sink.squeal == [False, True, False, True] or sink.squeal == [True, False, True]


def test_inputs_rejected_and_held():
    sink = Sink()
    e = sink.engine()
    now = 5 * MS
    assert e.accept_pressure(now, 1e6, now) and e.force == pytest.approx(100.0)
    for bad in (float("nan"), float("inf"), -1.0, 1e12):
        assert not e.accept_pressure(now, bad, now)
    assert e.force == pytest.approx(100.0)
    assert set(e.in_pressure.rejected) == {"non_finite", "negative", "out_of_range"}
    assert e.accept_wheel(now, 1, [25.0], now) and e.speed == pytest.approx(2.5)
    assert not e.accept_wheel(now, 0, [], now)
    assert not e.accept_wheel(now, 1, [float("nan")], now)
    assert not e.accept_wheel(now - 10 * MS, 1, [10.0], now)        # stamp backwards
    assert e.speed == pytest.approx(2.5)
    assert e.in_wheel.rejected == {"empty": 1, "non_finite": 1, "stamp_backwards": 1}
    named = sink.engine(wheel_joint="front_left")
    assert not named.accept_wheel(now, ["rear"], [1.0], now)
    assert named.in_wheel.rejected == {"joint_not_found": 1}
    assert named.accept_wheel(now, ["rear", "front_left"], [1.0, 20.0], now) and named.speed == 2.0


def test_stale_when_input_stops():
    sink = Sink()
    e = sink.engine(input_timeout=0.1)
    t = drive(e, 100, 2.5)
    assert e.assessment.level is RiskLevel.SQUEAL
    for k in range(100):                       # 200 ms of ticks without input
        now = (1_000 + t + 2 * k) * MS
        e.integrate_to(now)
        e.periodic_risk(now)
    assert e.assessment.level is RiskLevel.STALE and "silent" in e.assessment.reason


def test_window_summary_is_signals_summary():
    sink = Sink()
    e = sink.engine()
    drive(e, 200, 2.5)
    ref = signals.window_summary(e.window(), e.sample_rate_hz)
    assert e.window_summary() == pytest.approx(ref, rel=1e-12)
    assert 7100 < ref[2] < 7300


def test_deterministic():
    runs = []
    for _ in range(2):
        sink = Sink()
        drive(sink.engine(), 200, 2.0)
        runs.append((sink.states, sink.risks))
    assert runs[0] == runs[1]


def test_clock_jump_back_resyncs_input_stamps():
    """Simulated time jumps back 5 s and the inputs' stamps with it: after the jump
    new samples stamped near the clock are accepted again (not 'stamp_backwards')."""
    sink = Sink()
    e = sink.engine()
    t = 20_000 * MS
    for k in range(100):                      # 200 ms at the old time, stamped with it
        t += 2 * MS
        e.integrate_to(t)
        assert e.accept_pressure(t, 1e6, t)
    t_new = t - 5_000 * MS
    e.integrate_to(t_new)
    assert e.clock_jumps == 1
    assert not e.accept_pressure(t - 1 * MS, 1e6, t_new)            # a stale sample from before
    for k in range(10):
        t_new += 2 * MS
        e.integrate_to(t_new)
        assert e.accept_pressure(t_new, 1e6, t_new)
    assert e.in_pressure.stamp_resyncs == 1

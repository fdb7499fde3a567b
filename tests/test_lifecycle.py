"""The managed (lifecycle) node over real DDS, driven by a plain rclpy client.

The node (``--managed``) and the client (tests/drivers/lifecycle_client.py, calling
lifecycle_msgs/srv/ChangeState, GetState, GetAvailableTransitions) run in separate
processes on domains of their own. Order properties (nothing before activate, nothing
after deactivate) are checked on the stamps the node puts on its outputs and on the log
times of its recording against the client's wall-clock times of the transitions; the one
delay with a stated bound (outputs within 0.5 s of activate) gets the machine's hold-ups
of that run on top (``rostools.slack``).
"""

import importlib.util
import json
import signal
import time

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from fault_tools import final_counts  # noqa: E402
from rostools import PY  # noqa: E402

DOMAIN_CYCLE, DOMAIN_BAD_FILE, DOMAIN_BAD_ARG, DOMAIN_TERM = 221, 222, 223, 224
NODE = "brake_squeal_node"
#: The stated bound: outputs within this long after activate [s].
ACTIVATE_BOUND_S = 0.5
OUTPUTS = ("risk", "vib", "squeal")
STALE = 3


def _client(domain, ops, timeout=120.0):
    return rostools.run_driver("lifecycle_client", domain, NODE, json.dumps(ops), timeout=timeout)


def _t(m):
    return m["t"] if isinstance(m, dict) else m[0]


def _received(out, t0, t1, keys=OUTPUTS):
    """Output messages received in [t0, t1] (client monotonic times)."""
    return [(k, m) for k in keys for m in out[k] if t0 <= _t(m) <= t1]


def _first(out, key, t0):
    ts = [_t(m) for m in out[key] if _t(m) >= t0]
    return min(ts) if ts else None


def _ops(out, kind, arg=None):
    return [o for o in out["ops"] if o["op"] == kind and (arg is None or o["arg"][:1] == [arg])]


def _non_lifecycle(entry):
    return {name: s for name, s in entry["status"].items() if not name.endswith("lifecycle")}


# ---------------------------------------------------------------- the engine entries (no DDS)
def _samples(now_ns, speed, pa=1e6):
    from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
    sec, nsec = divmod(now_ns, 10**9)
    return [("pressure", pack_fluid_pressure(sec, nsec, pa)),
            ("wheel", pack_joint_state(sec, nsec, "wheel", speed / 0.1))]


def _engine_at(speed, t_ms=500):
    """An engine fed 1 kHz inputs at ``speed`` and ticked every 2 ms for ``t_ms``."""
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    from brake_squeal.sim.engine import Engine
    e = Engine(ModelParams(), NodeConfig())
    for k in range(t_ms // 2):
        now = (1000 + 2 * k) * 1_000_000
        e.tick(now, _samples(now - 1_000_000, speed) + _samples(now, speed))
    return e, now


def test_engine_hold_resumes_the_held_state_without_catching_up():
    """Engine.hold (the managed node's deactivate/activate): the next tick re-bases on its
    clock: no overrun, nothing skipped or integrated for the pause, the state kept."""
    e, now = _engine_at(2.5)
    before = e.stats(now)
    assert before.integrated_s > 0.45 and max(abs(x) for x in before.state) > 0
    e.hold()
    later = now + 5_000_000_000                  # 5 s inactive
    e.tick(later, [])
    e.tick(later + 2_000_000, _samples(later + 2_000_000, 2.5))
    after = e.stats(later + 2_000_000)
    assert (after.overruns, after.skipped_s, after.clock_jumps) == (0, 0.0, 0)
    assert after.integrated_s - before.integrated_s < 0.003      # the pause not integrated
    assert max(abs(x) for x in after.state) > 0                  # not restarted from rest
    assert after.steps > before.steps


def test_engine_moves_tells_which_input_assesses_at_once_and_changes_nothing():
    """Engine.moves (the wake-up per input): True exactly for samples that the next tick
    assesses at once (a speed step beyond risk_speed_step, or STALE), read-only."""
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    from brake_squeal.sim.engine import Engine
    fresh = Engine(ModelParams(), NodeConfig())
    assert fresh.moves(_samples(10**9, 2.5))                      # STALE: assess at once
    assert not fresh.moves([])
    e, now = _engine_at(2.5)
    counts = [(i.received, i.accepted, i.value) for i in e.inputs]
    assert not e.moves(_samples(now, 2.5))
    assert not e.moves(_samples(now, 2.5 + 0.5 * e.config.risk_speed_step))
    assert e.moves(_samples(now, 3.5))
    assert e.moves(_samples(now, 2.5, pa=2e6))                   # a force step
    assert e.moves([("wheel", b"not cdr")])                      # undecodable: the tick decides
    assert [(i.received, i.accepted, i.value) for i in e.inputs] == counts
    out = e.tick(now + 500_000, _samples(now + 500_000, 3.5))   # between periodic ticks
    assert out.risks and not out.risks[-1].squeal                # assessed at once: 3.5 m/s
    assert out.risks[-1].stamp_ns == now + 500_000


# ---------------------------------------------------------------- the managed node over DDS
def test_transitions_outputs_diagnostics_and_recording(tmp_path):
    from brake_squeal.bag.reader import Bag
    f = tmp_path / "managed.mcap"
    rostools.machine_probe()
    n = rostools.node(DOMAIN_CYCLE, ["--managed", "--record", str(f), "--ros-args",
                                     "-p", "diagnostic_period:=0.25"])
    try:
        out = _client(DOMAIN_CYCLE, [
            ["get_state"], ["transitions"], ["wait", 0.6],
            ["transition", "configure"], ["get_state"], ["transitions"], ["wait", 0.7],
            ["transition", "activate"], ["get_state"], ["wait", 1.0],
            ["transition", "deactivate"], ["get_state"], ["wait", 0.8],
            ["transition", "activate"], ["wait", 0.6],
            ["transition", "shutdown"], ["get_state"]])
    finally:
        rc = n.stop()
    log = n.text()
    assert rc == 0, log
    # --- states and the transitions on offer, as the services report them
    assert [o["state"] for o in _ops(out, "get_state")] == \
        ["unconfigured", "inactive", "active", "inactive", "finalized"], out["ops"]
    assert [o["labels"] for o in _ops(out, "transitions")] == \
        [["configure", "shutdown"], ["activate", "cleanup", "shutdown"]]
    assert all(o["ok"] for o in _ops(out, "transition")), out["ops"]
    configure, = _ops(out, "transition", "configure")
    act1, act2 = _ops(out, "transition", "activate")
    deact, = _ops(out, "transition", "deactivate")
    shut, = _ops(out, "transition", "shutdown")
    # --- transition events: every step, in order
    assert [(e["start"], e["goal"]) for e in out["events"]] == [
        ("unconfigured", "configuring"), ("configuring", "inactive"),
        ("inactive", "activating"), ("activating", "active"),
        ("active", "deactivating"), ("deactivating", "inactive"),
        ("inactive", "activating"), ("activating", "active"),
        ("active", "shuttingdown"), ("shuttingdown", "finalized")], out["events"]
    # --- no output before activate, though inputs flowed from the start
    assert out["inputs_sent"] > 2000
    assert not _received(out, 0.0, act1["t_send"]), _received(out, 0.0, act1["t_send"])[:3]
    assert not [m for m in out["diag"] if m["t"] < configure["t_send"]]     # nothing unconfigured
    # --- outputs within 0.5 s of each activate, plus what the machine held the run up
    for act in (act1, act2):
        for key in ("risk", "vib"):
            t = _first(out, key, act["t_send"])
            assert t is not None, (key, act)
            bound = ACTIVATE_BOUND_S + rostools.slack(act["t_send"], t, hops=3)
            assert t - act["t_done"] <= bound, (key, t - act["t_done"], bound)
    # --- nothing published while inactive: every stamp falls outside the inactive span
    # (stamps are the node's clock at the assessment / the simulated time of the state)
    for key in ("risk", "vib"):
        inside = [m for m in out[key] if deact["wall_done_ns"] <= m["stamp"] <= act2["wall_send_ns"]]
        assert not inside, (key, inside[:3])
    late = [(k, m) for k, m in _received(out, deact["t_done"], act2["t_send"])
            if _t(m) > deact["t_done"] + rostools.slack(deact["t_send"], _t(m), hops=1)]
    assert not late, late[:3]
    # --- the simulation state was kept: the flutter goes on at once after re-activation
    # (from rest it would need ~50 ms to grow above 0.05 m/s at 105 1/s)
    resumed = [m for m in out["vib"] if m["t"] >= act2["t_send"]][:10]
    assert max(abs(m["y_dot"]) for m in resumed) > 0.05, resumed
    # --- diagnostics: inactive said as such, active as usual
    inactive_windows = [(configure["t_done"], act1["t_send"]),
                        (deact["t_done"] + 0.1, act2["t_send"])]
    for t0, t1 in inactive_windows:
        diags = [d for d in out["diag"] if t0 <= d["t"] <= t1]
        assert diags, (t0, t1)
        for d in diags:
            lc = next(s for name, s in d["status"].items() if name.endswith("lifecycle"))
            assert lc["values"]["state"] == "inactive" and "inactive" in lc["message"], lc
            for name, s in _non_lifecycle(d).items():
                assert s["level"] == STALE and "inactive" in s["message"], (name, s)
    active = [d for d in out["diag"] if act2["t_done"] + 0.3 <= d["t"] <= shut["t_send"]]
    assert active
    rt = next(s for name, s in active[-1]["status"].items() if name.endswith("real-time"))
    assert rt["level"] != STALE, rt
    # the 0.8 s pause was neither integrated nor skipped (an overrun would count it)
    inactive_s = (act2["t_send"] - deact["t_done"])
    assert float(rt["values"]["skipped [s]"]) < 0.5 * inactive_s, rt["values"]
    # --- the recording: closed (summary), nothing in it from outside the active spans
    assert "recording closed" in log and "shut down (from active)" in log, log
    info = Bag(f).info()
    assert info.has_summary and info.damage is None, info
    counts = {t.name: t.count for t in info.topics}
    assert counts == final_counts(n.log)["recorded"], (counts, final_counts(n.log))
    assert counts["/brake/pressure"] > 0 and counts["/brake_squeal/vibration"] > 0
    assert counts["/brake_squeal/risk"] > 0 and counts["/diagnostics"] > 0
    times = [m.log_time_ns for m in Bag(f).messages()]
    spans = [(act1["wall_send_ns"], deact["wall_done_ns"]), (act2["wall_send_ns"], shut["wall_done_ns"])]
    outside = [t for t in times if not any(a <= t <= b for a, b in spans)]
    assert not outside, (len(outside), len(times))
    assert any(spans[1][0] <= t for t in times)          # recorded again after re-activation


def test_failing_configure_leaves_it_unconfigured_with_the_reason(tmp_path):
    """An invalid parameter file value: configure fails, naming it; the node stays up and
    unconfigured (and a second configure fails the same way)."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("brake_squeal_node:\n  ros__parameters:\n    block_period: 0.002\n"
                   "    max_lag: 0.003\n")
    n = rostools.node(DOMAIN_BAD_FILE, ["--managed", "--params-file", str(bad)])
    try:
        out = _client(DOMAIN_BAD_FILE, [["transition", "configure"], ["get_state"],
                                        ["transition", "configure"], ["get_state"],
                                        ["transitions"], ["wait", 0.3]])
        assert n.alive()
    finally:
        rc = n.stop()
    log = n.text()
    assert rc == 0, log
    assert [o["ok"] for o in _ops(out, "transition")] == [False, False]
    assert [o["state"] for o in _ops(out, "get_state")] == ["unconfigured", "unconfigured"]
    assert _ops(out, "transitions")[0]["labels"] == ["configure", "shutdown"]
    assert "configure failed" in log and "max_lag must be >= 2 * block_period" in log, log
    assert str(bad) in log
    assert [(e["start"], e["goal"]) for e in out["events"]][:2] == \
        [("unconfigured", "configuring"), ("configuring", "unconfigured")], out["events"]
    assert not out["risk"] and not out["vib"] and not out["diag"]     # nothing was set up


def test_refused_start_value_fails_configure_until_replaced():
    """A start value outside its range (``-p pad_radius:=-1``): the managed node starts,
    configure fails naming the parameter; set to a valid value, configure succeeds."""
    n = rostools.node(DOMAIN_BAD_ARG, ["--managed", "--ros-args", "-p", "pad_radius:=-1.0"])
    try:
        out = _client(DOMAIN_BAD_ARG, [["transition", "configure"], ["get_state"],
                                       ["set", "pad_radius", 0.12],
                                       ["transition", "configure"], ["get_state"],
                                       ["transition", "shutdown"], ["get_state"]])
    finally:
        rc = n.stop()
    log = n.text()
    assert rc == 0, log
    assert [o["ok"] for o in _ops(out, "transition")] == [False, True, True], out["ops"]
    assert [o["state"] for o in _ops(out, "get_state")] == ["unconfigured", "inactive", "finalized"]
    assert _ops(out, "set")[0]["ok"], out["ops"]
    assert "configure failed: invalid parameter(s): pad_radius" in log, log


def test_sigterm_runs_the_shutdown_transition_and_closes_the_recording(tmp_path):
    """``brake-squeal node --managed --wake-on-input``: SIGTERM while active runs the
    shutdown transition (rclpy does not on destroy): the recording is complete. (With the
    thread woken per input: it runs, deactivates and stops as the periodic one does.)"""
    from brake_squeal.bag.reader import Bag
    f = tmp_path / "term.mcap"
    n = rostools.Proc([PY, "-m", "brake_squeal.cli", "node", "--managed", "--wake-on-input",
                       "--record", str(f)],
                      rostools.ros_env(DOMAIN_TERM), ready="running", timeout=60)
    try:
        out = _client(DOMAIN_TERM, [["transition", "configure"], ["transition", "activate"],
                                    ["wait", 0.5], ["transition", "deactivate"], ["wait", 0.3],
                                    ["transition", "activate"], ["wait", 0.5], ["get_state"]])
        assert _ops(out, "get_state")[0]["state"] == "active"
        assert all(o["ok"] for o in _ops(out, "transition")), out["ops"]
        act1, _act2 = _ops(out, "transition", "activate")
        deact, = _ops(out, "transition", "deactivate")
        for key in ("risk", "vib"):
            assert _first(out, key, act1["t_send"]) is not None
            inside = [m for m in out[key]
                      if deact["wall_done_ns"] <= m["stamp"] <= _act2["wall_send_ns"]]
            assert not inside, (key, inside[:3])
        time.sleep(0.2)
    finally:
        rc = n.stop(signal.SIGTERM)
    log = n.text()
    assert rc == 0, log
    assert "shut down (from active)" in log and "recording closed" in log, log
    info = Bag(f).info()
    assert info.has_summary and info.damage is None
    counts = {t.name: t.count for t in info.topics}
    assert counts == final_counts(n.log)["recorded"] and counts["/brake_squeal/vibration"] > 0

"""The ROS 2 node over real DDS: node and test driver in separate processes.

Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, UDPv4 only and a
ROS_DOMAIN_ID private to this module's node (scripts/test runs pytest inside a
loopback-only network namespace). One node process serves most tests; tests that
need another configuration start their own on another domain.
"""

import importlib.util
import json
import math
import subprocess
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from rostools import PY, ros_env  # noqa: E402

DOMAIN_MAIN, DOMAIN_NS, DOMAIN_CLI = 171, 172, 173
#: The main node's input_timeout and diagnostic_period [s]; its defaults: 2 ms tick, 50 Hz
#: risk, max_lag 0.1 s.
TIMEOUT, PERIOD = 0.3, 0.25
TICK, RISK_PERIOD, MAX_LAG = 0.002, 0.02, 0.1
STALE = 3


@pytest.fixture(scope="module")
def node():
    rostools.machine_probe()                 # running before the node: see _keeps_real_time
    t_start = time.monotonic()
    n = rostools.node(DOMAIN_MAIN, ["--ros-args", "-p", "wheel_joint:=wheel",
                                    "-p", f"input_timeout:={TIMEOUT}",
                                    "-p", f"diagnostic_period:={PERIOD}"])
    n.t_start = t_start
    yield n
    n.stop()
    assert n.proc.returncode == 0, n.text()


def drive(env, phases, extra=(), **cfg):
    """tests/drivers/phases.py: play ``phases`` into the node once it assesses the driver's
    inputs (warm-up), return what it published (receive times ``t`` [s] since the driver's
    ``t0``, a ``time.monotonic()`` value)."""
    cfg.update(phases=phases, warmup=True)
    return rostools.run_driver("phases", env, json.dumps(cfg), *extra)


def _in(items, t0, t1):
    return [x for x in items if t0 <= x["t"] <= t1]


def _status(diag_entry, suffix):
    return next(s for name, s in diag_entry["status"].items() if name.endswith(suffix))


def _live(out):
    """The risk messages that assess inputs (not STALE)."""
    return [r for r in out["risk"] if r["level"] != STALE]


def _slack(out, t0, t1, hops, base=rostools.BASE_S):
    """rostools.slack over driver times [t0, t1], with the node's 50 Hz risk stream as it
    reached the driver as a second witness of hold-ups (besides the lateness probe)."""
    z = out["t0"]
    return rostools.slack(z + t0, z + t1, hops, [([z + r["t"] for r in out["risk"]], RISK_PERIOD)],
                          base=base)


def _timeline(out, t_from, keys=("input /brake/pressure",)):
    """Receive time, risk level and the given diagnostic levels from ``t_from`` on (for messages)."""
    ev = [(round(r["t"] - t_from, 3), "risk", r["level"]) for r in out["risk"] if r["t"] >= t_from]
    ev += [(round(d["t"] - t_from, 3), "diag", [_status(d, k)["level"] for k in keys])
           for d in out["diag"] if d["t"] >= t_from]
    return sorted(ev)[:40]


def _keeps_real_time(n, out, d):
    """The real-time status ``d`` accounts for the node's time: it integrates the clock time
    but for what it skipped ahead (overruns), and it skips only when the machine held it up
    (the lateness probe's long stalls since the node started) or by a little at start-up."""
    v = _status(d, "real-time")["values"]
    since, rtf_run = float(v["since_start [s]"]), float(v["realtime_factor_since_start"])
    skipped = float(v["skipped [s]"])
    tol = (MAX_LAG + 2 * TICK) / since               # the lag it may carry at either end
    assert since >= 1.0 and 1.0 - skipped / since - tol <= rtf_run <= 1.0 + tol, v
    held = rostools.machine_probe().held_s(n.t_start, out["t0"] + d["t"], over=0.02)
    assert skipped <= 0.02 * since + held, (skipped, since, held, v)


# ---------------------------------------------------------------- in-process (no DDS)
def test_cdr_fast_paths_match_rclpy_serialization():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import FluidPressure, JointState
    from brake_squeal_msgs.msg import VibrationState
    from brake_squeal.sim.cdr import (pack_fluid_pressure, pack_joint_state, pack_vibration,
                                  parse_fluid_pressure, parse_joint_state)
    vals = tuple(float(i) * 1.5 - 3 for i in range(11))
    m = deserialize_message(pack_vibration(7, 9, vals), VibrationState)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (7, 9)
    assert (m.x, m.y_dot, m.dominant_freq_hz) == (vals[0], vals[3], vals[10])
    j = deserialize_message(pack_joint_state(3, 4, "wheel", 25.0), JointState)
    assert list(j.name) == ["wheel"] and list(j.velocity) == [25.0] and not len(j.position)
    assert deserialize_message(pack_fluid_pressure(3, 4, 1e6), FluidPressure).fluid_pressure == 1e6
    for names, pos, vel, eff, fid in [([], [], [], [], ""), (["a", "bb", "ccc"], [1.0, 2.0, 3.0],
                                      [4.0, 5.0, 6.0], [], "frame"), (["w"], [], [math.nan], [1.0], "xy"),
                                      (["l", "wheel"], [0.1], [1.0, 2.0], [3.0, 4.0], "abc")]:
        js = JointState(name=names, position=pos, velocity=vel, effort=eff)
        js.header.frame_id = fid
        js.header.stamp.sec, js.header.stamp.nanosec = 11, 12
        stamp, got_names, got_vel = parse_joint_state(serialize_message(js), True)
        assert stamp == 11_000_000_012 and got_names == names
        assert np.array_equal(got_vel, vel, equal_nan=True)
    fp = FluidPressure(fluid_pressure=-2.5)
    fp.header.frame_id = "abcde"
    assert parse_fluid_pressure(serialize_message(fp)) == (0, -2.5)
    with pytest.raises(ValueError):
        parse_joint_state(b"\x00\x01\x00\x00\x01", False)


def test_descriptors_cover_all_parameters():
    from rcl_interfaces.msg import ParameterType
    from brake_squeal.ros.node_parameters import descriptor as _descriptor
    from brake_squeal.sim.config import NODE_PARAM_SPECS
    from brake_squeal.params import PARAM_SPECS
    d = _descriptor(PARAM_SPECS["theta"])
    assert "[rad]" in d.description and d.floating_point_range[0].to_value == pytest.approx(math.pi / 2)
    assert _descriptor(PARAM_SPECS["friction_law"]).type == ParameterType.PARAMETER_STRING
    assert "[m]" in _descriptor(NODE_PARAM_SPECS["pad_radius"]).description


# ---------------------------------------------------------------- over DDS
def test_squeal_flag_flips_at_the_right_speed_and_rates(node):
    out = drive(node.env, [dict(dur=1.5, speed=2.5, pressure=1e6),
                           dict(dur=1.5, speed=3.5, pressure=1e6)], tail=1.0)
    p0, p1, p2 = out["phases"]
    s0, s1, s2 = out["phase_stamps"]
    live = _live(out)
    # by what each message assessed (its sliding speed), not by when it came
    low = [r for r in live if r["v"] == pytest.approx(2.5)]
    high = [r for r in live if r["v"] == pytest.approx(3.5)]
    assert low and high and len(low) + len(high) == len(live), {r["v"] for r in live}
    assert all(r["squeal"] and r["level"] == 2 for r in low)
    assert all(not r["squeal"] and r["level"] in (0, 1) for r in high)   # released at once
    assert all(r["finite"] for r in out["risk"]) and out["vib_nonfinite"] == 0
    assert low[-1]["g"] == pytest.approx(105.1, rel=0.01) and high[-1]["g"] == pytest.approx(3.85, rel=0.01)
    assert high[-1]["v"] == pytest.approx(3.5) and high[-1]["f"] == pytest.approx(100.0)
    # in order: 2.5 m/s until the step, 3.5 m/s after it (never before it was sent), re-assessed
    # at once: within a tick and the hold-ups of publisher, node and driver
    assert max(r["t"] for r in low) <= high[0]["t"] and high[0]["t"] >= p1
    step = high[0]["t"] - p1
    assert step <= TICK + _slack(out, p1 - 0.1, high[0]["t"], hops=3), (step, _timeline(out, p1))
    flags = [b for _t, b in out["squeal"]]
    assert True in flags and flags[-1] is False
    # rates in the node's own time (stamps): one vibration state per ms of integrated time
    # (none for time skipped ahead), risk every 20 ms (plus level changes) with gaps only as
    # long as the machine held the node up
    a, b = s0 + 500_000_000, s2
    span = (b - a) * 1e-9
    vib = sorted(st for st in out["vib_stamp"] if a <= st <= b)
    skipped = _skipped_between(out["diag"], a, b)
    assert skipped is not None, "no diagnostics after the run"
    assert 0.99 * 1000 * (span - skipped) - 2 <= len(vib) <= 1000 * span + 2, (len(vib), span, skipped)
    a = s1 + 200_000_000
    span = (b - a) * 1e-9
    risk = sorted(r["stamp"] for r in out["risk"] if a <= r["stamp"] <= b)
    changes = sum(1 for x, y in zip(out["risk"], out["risk"][1:]) if x["level"] != y["level"])
    assert len(risk) <= span / RISK_PERIOD + changes + 2, (len(risk), span)
    gaps = np.diff(risk) * 1e-9
    assert abs(np.median(gaps) - RISK_PERIOD) <= 0.1 * RISK_PERIOD, np.median(gaps)
    t_a, t_b = out["t0"] + p1, out["t0"] + p2
    assert gaps.max() <= RISK_PERIOD + TICK + rostools.slack(t_a, t_b, hops=1), \
        (gaps.max(), rostools.machine_probe().summary(t_a, t_b))
    d = [e for e in out["diag"] if e["t"] <= p2][-1]            # while inputs still flow
    assert all(s["hw"] == "brake_squeal_sim" and name.startswith("brake_squeal_node: ")
               for name, s in d["status"].items())
    rt = _status(d, "real-time")
    assert rt["level"] in (0, 1), rt
    # over one window the node integrates the window's clock time, but for what it skipped
    # and for the change of its lag (<= max_lag at either end)
    prev = [e for e in out["diag"] if e["stamp"] < d["stamp"]]
    if prev:
        win = (d["stamp"] - prev[-1]["stamp"]) * 1e-9
        d_skip = (float(rt["values"]["skipped [s]"])
                  - float(_status(prev[-1], "real-time")["values"]["skipped [s]"]))
        rtf = float(rt["values"]["realtime_factor"])
        assert 1.0 - (d_skip + MAX_LAG + TICK) / win <= rtf <= 1.0 + (MAX_LAG + TICK) / win, rt
    _keeps_real_time(node, out, d)
    assert _status(d, "squeal risk")["level"] == 1            # no squeal at 3.5 m/s, WARN band
    assert _status(d, "input /wheel/speed")["level"] == 0


def _skipped_between(diag, a_ns, b_ns):
    """At most how much simulated time the node skipped ahead between node times [a, b] [s]:
    the growth of its cumulative "skipped [s]" from the last diagnostics stamped before ``a``
    to the first stamped after ``b`` (None if none came after ``b``)."""
    def skipped(d):
        return float(_status(d, "real-time")["values"]["skipped [s]"])
    before = [d for d in diag if d["stamp"] <= a_ns]
    after = [d for d in diag if d["stamp"] >= b_ns]
    if not after:
        return None
    return skipped(after[0]) - (skipped(before[-1]) if before else 0.0)


def test_diagnostics_report_stale_input(node):
    out = drive(node.env, [dict(dur=0.8, speed=2.5, pressure=1e6),
                           dict(dur=1.0, speed=2.5, pressure=1e6, pressure_on=False),
                           dict(dur=0.6, speed=2.5, pressure=1e6)])
    p0, p1, p2, p3 = out["phases"]
    risk = out["risk"]
    # the risk: live until input_timeout after the last pressure sample (sent just before
    # p1), then STALE (not squealing, naming the input) until the pressure returns at p2
    assert [r for r in _in(risk, p0, p1) if r["level"] != STALE], _timeline(out, p0)
    stale = [r for r in risk if p1 < r["t"] and r["level"] == STALE]
    assert stale and stale[0]["t"] < p2, _timeline(out, p1)
    t_s = stale[0]["t"] - p1
    # not before the timeout (less only the driver's own delay in receiving, one hop) ...
    assert t_s >= TIMEOUT - _slack(out, p1 - 0.1, p1 + TIMEOUT, hops=1, base=TICK), \
        (t_s, _timeline(out, p1))
    # ... and at the next risk assessment after it (the node's tick, then the driver)
    assert t_s <= TIMEOUT + RISK_PERIOD + _slack(out, p1, stale[0]["t"], hops=2), \
        (t_s, _timeline(out, p1))
    # (from stale[0] on in arrival order: the driver stamps each poll's batch with one
    # receive time, so a time window would also hold what came just before it in its batch)
    in_gap = [r for r in risk[risk.index(stale[0]):] if r["t"] < p2]
    assert all(r["level"] == STALE and not r["squeal"] for r in in_gap), _timeline(out, p1)
    assert "/brake/pressure" in in_gap[-1]["reason"]
    # recovery: only after the first new sample was sent, at once, and for good
    back = [r for r in risk if r["t"] >= p2 and r["level"] != STALE]
    assert back, _timeline(out, p2)
    t_b = back[0]["t"] - p2
    assert t_b <= TICK + _slack(out, p2, back[0]["t"], hops=3), (t_b, _timeline(out, p2))
    assert all(r["level"] == 2 for r in risk[risk.index(back[0]):] if r["t"] <= p3), \
        _timeline(out, p2)
    # the diagnostics: pressure STALE from the first diagnostics after the timeout (one
    # period at most, then the listener) until the pressure returns; the wheel stays OK
    diag = out["diag"]
    sd = [d for d in diag if d["t"] > p1 and _status(d, "input /brake/pressure")["level"] == STALE]
    assert sd and sd[0]["t"] < p2, _timeline(out, p1)
    t_d = sd[0]["t"] - p1
    assert t_d >= TIMEOUT - _slack(out, p1 - 0.1, p1 + TIMEOUT, hops=1, base=TICK), \
        (t_d, _timeline(out, p1))
    assert t_d <= TIMEOUT + PERIOD + _slack(out, p1, sd[0]["t"], hops=3), (t_d, _timeline(out, p1))
    gap = [d for d in diag if sd[0]["t"] <= d["t"] < p2]
    assert all(_status(d, "input /brake/pressure")["level"] == STALE for d in gap)
    st = _status(gap[-1], "input /brake/pressure")
    assert "no valid sample" in st["message"] and float(st["values"]["age [s]"]) > TIMEOUT
    assert _status(gap[-1], "input /wheel/speed")["level"] == 0
    assert _status(gap[-1], "squeal risk")["level"] == STALE


def test_bad_inputs_are_rejected_counted_and_never_published(node):
    bad = ["nan_pressure", "inf_pressure", "neg_pressure", "empty_js", "wrong_joint", "nan_speed",
           "back_stamp"]
    out = drive(node.env, [dict(dur=0.5, speed=2.5, pressure=1e6),
                           dict(dur=1.0, speed=2.5, pressure=1e6, bad=bad)])
    assert all(r["finite"] for r in out["risk"]) and out["vib_nonfinite"] == 0
    p0, p1, p2 = out["phases"]
    s0, s1, s2 = out["phase_stamps"]
    live = _live(out)
    assert _in(live, p1, p2), _timeline(out, p1)
    assert all(r["v"] == pytest.approx(2.5) and r["f"] == pytest.approx(100.0)
               for r in live)                                   # last good input held
    d = out["diag"][-1]
    ps, ws = _status(d, "input /brake/pressure"), _status(d, "input /wheel/speed")
    pv, wv = ps["values"], ws["values"]
    for key in ("rejected.non_finite", "rejected.negative", "rejected.stamp_backwards"):
        assert int(pv[key]) >= 5, (key, pv)
    for key in ("rejected.empty", "rejected.joint_not_found", "rejected.non_finite",
                "rejected.stamp_backwards"):
        assert int(wv[key]) >= 5, (key, wv)
    # every diagnostics window (node stamps) that lies within the bad phase reports the
    # rejections; the phase's first samples may reach the node as late as the machine's
    # hold-ups allow (driver, then node)
    lead = int(1e9 * _slack(out, p1, p2, hops=2))
    inside = [d for prev, d in zip(out["diag"], out["diag"][1:])
              if prev["stamp"] >= s1 + lead and d["stamp"] <= s2]
    assert inside, ([(d["t"], d["stamp"] - s1) for d in out["diag"]], lead)
    for d in inside:
        assert _status(d, "input /brake/pressure")["level"] in (1, 2), _status(d, "input /brake/pressure")
        assert _status(d, "input /wheel/speed")["level"] in (1, 2), _status(d, "input /wheel/speed")


def test_parameter_changes_are_validated(node):
    ops = [["set", "m1", -1.0], ["set", "squeal_off", 7.0], ["set", "pad_radius", "big"],
           ["set", "theta", 2.0], ["set", "friction_law", "magic"], ["get", "m1"],
           ["set", "risk_rate_hz", 25.0], ["get", "risk_rate_hz"], ["set", "risk_rate_hz", 50.0],
           ["set", "c1", 1.0], ["set", "c1", 0.0]]
    res = rostools.run_driver("params", node.env, "/brake_squeal_node", json.dumps(ops), timeout=60)
    assert res[0]["ok"] is False and "m1" in res[0]["reason"]
    assert res[1]["ok"] is False and "squeal_off" in res[1]["reason"]
    assert res[2]["ok"] is False
    assert res[3]["ok"] is False and "theta" in res[3]["reason"]
    assert res[4]["ok"] is False and "friction_law" in res[4]["reason"]
    assert res[5]["value"] == 1.2                                 # state untouched
    assert res[6]["ok"] is True and res[7]["value"] == 25.0 and res[8]["ok"] is True
    assert res[9]["ok"] is True and res[10]["ok"] is True
    # the node still runs and still classifies correctly after the changes
    out = drive(node.env, [dict(dur=1.0, speed=2.5, pressure=1e6)])
    live = _live(out)
    assert live and all(x["squeal"] and x["v"] == pytest.approx(2.5) for x in live)
    rt = _status(out["diag"][-1], "real-time")["values"]
    assert int(rt["parameter_changes rejected"]) >= 3   # m1, squeal_off, friction_law (rclpy itself rejects type and range)


def test_params_file_and_namespace(tmp_path):
    from brake_squeal.params import ModelParams, save_params
    f = tmp_path / "fitted.yaml"
    save_params(f, ModelParams())
    f.write_text(f.read_text() + "    pad_radius: 0.2\n    hardware_id: rig7\n")
    n = rostools.node(DOMAIN_NS, ["--params-file", str(f), "--ros-args", "-r", "__ns:=/rig1"])
    try:
        out = drive(n.env, [dict(dur=1.0, speed=2.5, pressure=1e6)],
                    extra=["--ros-args", "-r", "__ns:=/rig1"], pad=0.2)
        live = _live(out)
        assert live and all(x["squeal"] and x["v"] == pytest.approx(2.5) for x in live)
        assert out["diag"] and all(s["hw"] == "rig7" for s in out["diag"][-1]["status"].values())
    finally:
        n.stop()
    assert n.proc.returncode == 0


def test_cli_errors_are_one_line(tmp_path):
    env = ros_env(DOMAIN_CLI)
    r = subprocess.run([PY, "-m", "brake_squeal.ros.node", "--params-file", str(tmp_path / "none.yaml")],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not found" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("brake_squeal_node:\n  ros__parameters:\n    m1: -1.0\n")
    r = subprocess.run([PY, "-m", "brake_squeal.ros.node", "--params-file", str(bad)],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "m1" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([PY, "-m", "brake_squeal.ros.node", "--ros-args", "-p", "squeal_off:=9.0"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "squeal_off" in r.stderr
    r = subprocess.run([PY, "-m", "brake_squeal.cli.ros", "bench", "--profile", "nope"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown profile" in r.stderr
    r = subprocess.run([PY, "-m", "brake_squeal.cli.ros", "bench", "--min-subscribers", "-1"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--min-subscribers" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    # nothing on the domain: the monitor gives up after --timeout with one line
    r = subprocess.run([PY, "-m", "brake_squeal.cli.ros", "monitor", "--duration", "5",
                        "--timeout", "0.5", "--json"], env=ros_env(179),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "nothing received within 0.5 s" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not r.stdout


def test_bench_and_monitor_commands(tmp_path):
    env = ros_env(DOMAIN_CLI)
    n = rostools.node(DOMAIN_CLI, [])
    try:
        b = subprocess.Popen([PY, "-m", "brake_squeal.cli.ros", "bench", "--profile", "dwell",
                              "--loop", "--quiet"], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        time.sleep(2.0)
        # --duration counts from the first message (discovery can take a few seconds)
        m = subprocess.run([PY, "-m", "brake_squeal.cli.ros", "monitor", "--duration", "3.5",
                            "--json"], env=env, capture_output=True, text=True, timeout=60)
        b.send_signal(signal.SIGINT)
        b.wait(timeout=30)
        assert m.returncode == 0 and b.returncode == 0, m.stderr + b.stderr.read()
        d = json.loads(m.stdout)
        assert d["duration_s"] - d["first_message_s"] >= 3.5
        assert d["risk"]["squeal"] is True and d["risk"]["sliding_speed"] == pytest.approx(2.5)
        assert d["squeal"] is True and d["counts"]["vibration"] > 500
        assert any(s["name"] == "brake_squeal_node: real-time" for s in d["diagnostics"])
    finally:
        n.stop()

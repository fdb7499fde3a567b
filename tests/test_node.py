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

from rostools import PY, NodeProc, ros_env
DOMAIN_MAIN, DOMAIN_NS, DOMAIN_CLI = 171, 172, 173

# A test-side process: plays phases of inputs at 1 kHz and records what the node publishes.
DRIVER = r'''
import json, math, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from diagnostic_msgs.msg import DiagnosticArray
from brake_squeal_msgs.msg import SquealRisk, VibrationState
from brake_squeal.ros.util import raw_subscription, take_all, wait_for_subscribers

cfg = json.loads(sys.argv[1])
rclpy.init(args=["driver"] + sys.argv[2:])
node = rclpy.create_node("test_driver")
pp = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
pw = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
subs = {key: (typ, raw_subscription(node, typ, topic, qos)) for key, typ, topic, qos in (
    ("risk", SquealRisk, "brake_squeal/risk", QoSProfile(depth=500)),
    ("vib", VibrationState, "brake_squeal/vibration", QoSProfile(depth=2000)),
    ("squeal", Bool, "brake_squeal/squeal", latched),
    ("diag", DiagnosticArray, "/diagnostics", QoSProfile(depth=50)))}
wait_for_subscribers((pp, pw), 1, 15.0)
time.sleep(0.3)
out = dict(risk=[], vib_t=[], vib_nonfinite=0, squeal=[], diag=[], phases=[])
t0 = time.monotonic()

def finite(m, fields):
    return all(math.isfinite(getattr(m, f)) for f in fields)

VF = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
      "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
RF = ("max_real_part", "min_damping_ratio", "squeal_freq_hz", "hopf_margin", "speed_margin",
      "sliding_speed", "brake_force")

def poll():
    now = time.monotonic() - t0
    for key, (typ, h) in subs.items():
        for raw, _info in take_all(h, typ):
            m = deserialize_message(raw, typ)
            if key == "risk":
                out["risk"].append(dict(t=now, squeal=m.squeal, level=m.level, g=m.max_real_part,
                                        v=m.sliding_speed, f=m.brake_force, finite=finite(m, RF),
                                        reason=m.reason))
            elif key == "vib":
                out["vib_t"].append(now)
                if not finite(m, VF):
                    out["vib_nonfinite"] += 1
            elif key == "squeal":
                out["squeal"].append([now, m.data])
            else:
                st = []
                for s in m.status:
                    lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
                    st.append(dict(name=s.name, level=lvl, message=s.message, hw=s.hardware_id,
                                   values={kv.key: kv.value for kv in s.values}))
                out["diag"].append(dict(t=now, status=st))

# both directions matched: wait for the node's risk stream (50 Hz, STALE without inputs) too
t_wait = time.monotonic() + 15
while not out["risk"] and time.monotonic() < t_wait:
    poll()
    time.sleep(0.01)
out = dict(risk=[], vib_t=[], vib_nonfinite=0, squeal=out["squeal"], diag=[], phases=[])
t0 = time.monotonic()
stamp_ns = time.time_ns()
k = 0
for ph in cfg["phases"]:
    start = time.monotonic() - t0
    out["phases"].append(start)
    n = int(ph["dur"] * 1000)
    for i in range(n):
        d = t0 + k * 1e-3 - time.monotonic()
        if d > 0:
            time.sleep(d)
        k += 1
        stamp_ns += 1_000_000
        bad = ph.get("bad", [])
        kind = bad[i % len(bad)] if bad and i % 2 == 1 else None
        st = stamp_ns - 5_000_000_000 if kind == "back_stamp" else stamp_ns
        fp = FluidPressure()
        fp.header.stamp.sec, fp.header.stamp.nanosec = st // 1_000_000_000, st % 1_000_000_000
        fp.fluid_pressure = {"nan_pressure": math.nan, "inf_pressure": math.inf,
                             "neg_pressure": -1.0e5}.get(kind, ph["pressure"])
        js = JointState()
        js.header.stamp = fp.header.stamp
        js.name, js.velocity = [cfg.get("joint", "wheel")], [ph["speed"] / cfg.get("pad", 0.1)]
        if kind == "empty_js":
            js.name, js.velocity = [], []
        elif kind == "wrong_joint":
            js.name = ["spindle"]
        elif kind == "nan_speed":
            js.velocity = [math.nan]
        if ph.get("pressure_on", True):
            pp.publish(fp)
        if ph.get("wheel_on", True):
            pw.publish(js)
        if i % 2 == 0:
            poll()
end = time.monotonic() - t0
out["phases"].append(end)
t_wait = time.monotonic() + cfg.get("tail", 0.3)
while time.monotonic() < t_wait:
    poll()
    time.sleep(0.005)
print(json.dumps(out))
node.destroy_node()
rclpy.try_shutdown()
'''

PARAMS_DRIVER = r'''
import json, sys
import rclpy
from rclpy.parameter import Parameter
from rcl_interfaces.srv import GetParameters, SetParameters
rclpy.init()
node = rclpy.create_node("param_driver")
name = sys.argv[1]
set_cli = node.create_client(SetParameters, f"{name}/set_parameters")
get_cli = node.create_client(GetParameters, f"{name}/get_parameters")
assert set_cli.wait_for_service(timeout_sec=15) and get_cli.wait_for_service(timeout_sec=15)

def call(cli, req):
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
    return fut.result()

out = []
for item in json.loads(sys.argv[2]):
    if item[0] == "set":
        req = SetParameters.Request(parameters=[Parameter(item[1], value=item[2]).to_parameter_msg()])
        r = call(set_cli, req).results[0]
        out.append(dict(name=item[1], ok=r.successful, reason=r.reason))
    else:
        r = call(get_cli, GetParameters.Request(names=[item[1]]))
        v = r.values[0]
        out.append(dict(name=item[1], value=[None, v.bool_value, v.integer_value, v.double_value,
                                             v.string_value][v.type] if v.type <= 4 else None))
print(json.dumps(out))
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.fixture(scope="module")
def node():
    n = NodeProc(DOMAIN_MAIN, ["--ros-args", "-p", "wheel_joint:=wheel", "-p", "input_timeout:=0.3",
                                "-p", "diagnostic_period:=0.25"])
    yield n
    n.stop()
    assert n.proc.returncode == 0, "".join(n.log)


def _script(tmp_path, text, name):
    f = tmp_path / name
    f.write_text(text)
    return f


def drive(tmp_path, env, phases, extra=(), **cfg):
    f = _script(tmp_path, DRIVER, "driver.py")
    cfg["phases"] = phases
    r = subprocess.run([PY, str(f), json.dumps(cfg), *extra], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _in(items, t0, t1):
    return [x for x in items if t0 <= x["t"] <= t1]


def _status(diag_entry, suffix):
    return next(s for s in diag_entry["status"] if s["name"].endswith(suffix))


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
    from brake_squeal.ros.node import _descriptor
    from brake_squeal.sim.config import NODE_PARAM_SPECS
    from brake_squeal.params import PARAM_SPECS
    d = _descriptor(PARAM_SPECS["theta"])
    assert "[rad]" in d.description and d.floating_point_range[0].to_value == pytest.approx(math.pi / 2)
    assert _descriptor(PARAM_SPECS["friction_law"]).type == ParameterType.PARAMETER_STRING
    assert "[m]" in _descriptor(NODE_PARAM_SPECS["pad_radius"]).description


# ---------------------------------------------------------------- over DDS
def test_squeal_flag_flips_at_the_right_speed_and_rates(node, tmp_path):
    out = drive(tmp_path, node.env, [dict(dur=1.5, speed=2.5, pressure=1e6),
                                     dict(dur=1.5, speed=3.5, pressure=1e6)])
    p0, p1, p2 = out["phases"]
    low = _in(out["risk"], p0 + 0.5, p1)
    high = _in(out["risk"], p1 + 0.5, p2)
    assert low and all(r["squeal"] and r["level"] == 2 for r in low)
    assert high and all(not r["squeal"] and r["level"] in (0, 1) for r in high)
    assert all(r["finite"] for r in out["risk"]) and out["vib_nonfinite"] == 0
    assert low[-1]["g"] == pytest.approx(105.1, rel=0.01) and high[-1]["g"] == pytest.approx(3.85, rel=0.01)
    assert high[-1]["v"] == pytest.approx(3.5) and high[-1]["f"] == pytest.approx(100.0)
    flags = [b for _t, b in out["squeal"]]
    assert True in flags and flags[-1] is False
    # rates, roughly: risk 50 Hz (+ change events), vibration 1000 Hz
    risk_rate = len(_in(out["risk"], p1 + 0.2, p2)) / (p2 - p1 - 0.2)
    vib = [t for t in out["vib_t"] if p0 + 0.5 <= t <= p2]
    vib_rate = len(vib) / (p2 - p0 - 0.5)
    assert 35 <= risk_rate <= 70, risk_rate
    assert 800 <= vib_rate <= 1200, vib_rate
    d = [e for e in out["diag"] if e["t"] <= p2][-1]            # while inputs still flow
    assert all(s["hw"] == "brake_squeal_sim" and s["name"].startswith("brake_squeal_node: ")
               for s in d["status"])
    rt = _status(d, "real-time")
    # Over one 0.25 s window the factor may exceed 1 while a lag (<= max_lag 0.1 s) is caught
    # up; since start it converges to 1 (skipped time is not counted): the node keeps real time.
    assert rt["level"] in (0, 1), rt
    assert 0.5 < float(rt["values"]["realtime_factor"]) < 2.0, rt
    # (above 1 only by the lag caught up, <= max_lag; below 1 by overruns, i.e. a VM's stalls)
    since = float(rt["values"]["since_start [s]"])
    assert since >= 1.0 and 0.8 <= float(rt["values"]["realtime_factor_since_start"]) \
        <= 1.0 + 0.15 / since, rt
    assert _status(d, "squeal risk")["level"] == 1            # no squeal at 3.5 m/s, WARN band
    assert _status(d, "input /wheel/speed")["level"] == 0


def test_diagnostics_report_stale_input(node, tmp_path):
    out = drive(tmp_path, node.env, [dict(dur=0.8, speed=2.5, pressure=1e6),
                                     dict(dur=1.0, speed=2.5, pressure=1e6, pressure_on=False),
                                     dict(dur=0.6, speed=2.5, pressure=1e6)])
    p0, p1, p2, p3 = out["phases"]
    stale_diag = [d for d in out["diag"] if p1 + 0.6 <= d["t"] <= p2]
    assert stale_diag
    st = _status(stale_diag[-1], "input /brake/pressure")
    assert st["level"] == 3 and "no valid sample" in st["message"]
    assert _status(stale_diag[-1], "input /wheel/speed")["level"] == 0
    assert _status(stale_diag[-1], "squeal risk")["level"] == 3
    stale_risk = _in(out["risk"], p1 + 0.5, p2)
    assert stale_risk and all(r["level"] == 3 and not r["squeal"] for r in stale_risk)
    assert "/brake/pressure" in stale_risk[-1]["reason"]
    back = _in(out["risk"], p2 + 0.3, p3)
    assert back and all(r["level"] == 2 for r in back)


def test_bad_inputs_are_rejected_counted_and_never_published(node, tmp_path):
    bad = ["nan_pressure", "inf_pressure", "neg_pressure", "empty_js", "wrong_joint", "nan_speed",
           "back_stamp"]
    out = drive(tmp_path, node.env, [dict(dur=0.5, speed=2.5, pressure=1e6),
                                     dict(dur=1.0, speed=2.5, pressure=1e6, bad=bad)])
    assert all(r["finite"] for r in out["risk"]) and out["vib_nonfinite"] == 0
    p0, p1, p2 = out["phases"]
    during = _in(out["risk"], p1 + 0.1, p2 + 0.3)
    assert during and all(r["v"] == pytest.approx(2.5) and r["f"] == pytest.approx(100.0)
                          for r in during)                        # last good input held
    d = out["diag"][-1]
    ps, ws = _status(d, "input /brake/pressure"), _status(d, "input /wheel/speed")
    pv, wv = ps["values"], ws["values"]
    for key in ("rejected.non_finite", "rejected.negative", "rejected.stamp_backwards"):
        assert int(pv[key]) >= 5, (key, pv)
    for key in ("rejected.empty", "rejected.joint_not_found", "rejected.non_finite",
                "rejected.stamp_backwards"):
        assert int(wv[key]) >= 5, (key, wv)
    warned = [e for e in out["diag"] if p1 + 0.3 <= e["t"] <= p2]
    assert warned and _status(warned[-1], "input /brake/pressure")["level"] in (1, 2)
    assert _status(warned[-1], "input /wheel/speed")["level"] in (1, 2)


def test_parameter_changes_are_validated(node, tmp_path):
    f = _script(tmp_path, PARAMS_DRIVER, "params.py")
    ops = [["set", "m1", -1.0], ["set", "squeal_off", 7.0], ["set", "pad_radius", "big"],
           ["set", "theta", 2.0], ["set", "friction_law", "magic"], ["get", "m1"],
           ["set", "risk_rate_hz", 25.0], ["get", "risk_rate_hz"], ["set", "risk_rate_hz", 50.0],
           ["set", "c1", 1.0], ["set", "c1", 0.0]]
    r = subprocess.run([PY, str(f), "/brake_squeal_node", json.dumps(ops)], env=node.env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res[0]["ok"] is False and "m1" in res[0]["reason"]
    assert res[1]["ok"] is False and "squeal_off" in res[1]["reason"]
    assert res[2]["ok"] is False
    assert res[3]["ok"] is False and "theta" in res[3]["reason"]
    assert res[4]["ok"] is False and "friction_law" in res[4]["reason"]
    assert res[5]["value"] == 1.2                                 # state untouched
    assert res[6]["ok"] is True and res[7]["value"] == 25.0 and res[8]["ok"] is True
    assert res[9]["ok"] is True and res[10]["ok"] is True
    # the node still runs and still classifies correctly after the changes
    out = drive(tmp_path, node.env, [dict(dur=1.0, speed=2.5, pressure=1e6)])
    late = _in(out["risk"], out["phases"][0] + 0.5, out["phases"][1])
    assert late and all(x["squeal"] for x in late)
    rt = _status(out["diag"][-1], "real-time")["values"]
    assert int(rt["parameter_changes rejected"]) >= 3   # m1, squeal_off, friction_law (rclpy itself rejects type and range)


def test_params_file_and_namespace(tmp_path):
    from brake_squeal.params import ModelParams, save_params
    f = tmp_path / "fitted.yaml"
    save_params(f, ModelParams())
    f.write_text(f.read_text() + "    pad_radius: 0.2\n    hardware_id: rig7\n")
    n = NodeProc(DOMAIN_NS, ["--params-file", str(f), "--ros-args", "-r", "__ns:=/rig1"])
    try:
        out = drive(tmp_path, n.env, [dict(dur=1.0, speed=2.5, pressure=1e6)],
                    extra=["--ros-args", "-r", "__ns:=/rig1"], pad=0.2)
        late = _in(out["risk"], out["phases"][0] + 0.5, out["phases"][1])
        assert late and all(x["squeal"] and x["v"] == pytest.approx(2.5) for x in late)
        assert out["diag"] and out["diag"][-1]["status"][0]["hw"] == "rig7"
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
    n = NodeProc(DOMAIN_CLI, [])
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

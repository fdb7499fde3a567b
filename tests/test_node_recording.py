"""The node's own recording over real DDS: contents, kill -9, unwritable path."""

import importlib.util
import json
import signal
import subprocess
import time

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

from rostools import PY, NodeProc, ros_env  # noqa: E402

DOMAIN_REC, DOMAIN_KILL, DOMAIN_BAD = 174, 175, 176


def _bench(env, profile="steps", duration=2.0):
    r = subprocess.run([PY, "-m", "brake_squeal.cli", "bench", "--profile", profile, "--duration",
                        str(duration), "--quiet"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_recording_holds_inputs_outputs_and_parameters(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    f = tmp_path / "run.mcap"
    n = NodeProc(DOMAIN_REC, ["--record", str(f), "--ros-args", "-p", "diagnostic_period:=0.25",
                              "-p", "pad_radius:=0.12"])
    try:
        _bench(n.env, duration=2.0)
        time.sleep(0.3)
    finally:
        n.stop()
    assert n.proc.returncode == 0
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: k for c, k in summary.statistics.channel_message_counts.items()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert counts["/brake/pressure"] > 1500 and counts["/wheel/speed"] > 1500
    assert counts["/brake_squeal/vibration"] > 1500 and counts["/brake_squeal/risk"] > 80
    assert counts["/brake_squeal/squeal"] >= 2 and counts["/diagnostics"] >= 4
    assert meta["brake_squeal_params"]["pad_radius"] == "0.12"
    assert meta["brake_squeal_version"]["ros_distro"] == "jazzy"
    with AnyReader([f]) as r:                     # an independent reader decodes everything
        flags = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()
                 if c.topic == "/brake_squeal/squeal"]
    assert True in flags and False in flags       # the steps profile crosses the boundary


def test_kill_9_loses_at_most_the_flush_period(tmp_path):
    from brake_squeal.bag.reader import Bag
    f = tmp_path / "killed.mcap"
    n = NodeProc(DOMAIN_KILL, ["--record", str(f), "--ros-args", "-p", "record_flush_period:=0.2"])
    try:
        _bench(n.env, profile="dwell", duration=2.0)
        t_kill_ns = time.time_ns()
        n.proc.send_signal(signal.SIGKILL)
        n.proc.wait(timeout=10)
    finally:
        n.stop()
    info = Bag(f).info()
    assert not info.has_summary                  # the writer never finished the file
    assert info.message_count > 3000             # ~2 s of 2 kHz input + 1 kHz output
    last = max(info.end_ns, 0)
    # at most the flush period (plus the tick and the bench's tail) was lost
    assert (t_kill_ns - last) * 1e-9 < 0.2 + 0.5
    from mcap.stream_reader import StreamReader        # a standard reader reads it too
    with open(f, "rb") as fh:
        n_msgs = 0
        try:
            for rec in StreamReader(fh).records:
                n_msgs += type(rec).__name__ == "Message"
        except Exception:  # noqa: BLE001 - the truncated tail
            pass
    assert n_msgs >= info.message_count - 10


def test_unwritable_record_path_is_an_error_in_diagnostics_not_a_crash(tmp_path):
    driver = tmp_path / "diag.py"
    driver.write_text(r'''
import json, time, rclpy
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init()
n = rclpy.create_node("t")
got = []
n.create_subscription(DiagnosticArray, "/diagnostics", lambda m: got.append(m), 10)
t0 = time.time()
while time.time() - t0 < 8 and not got:
    rclpy.spin_once(n, timeout_sec=0.1)
st = {s.name: (s.level[0], s.message) for s in got[-1].status} if got else {}
print(json.dumps(st))
''')
    n = NodeProc(DOMAIN_BAD, ["--ros-args", "-p", "record_path:=/proc/brake_squeal/run.mcap",
                              "-p", "diagnostic_period:=0.25"])
    try:
        r = subprocess.run([PY, str(driver)], env=ros_env(DOMAIN_BAD), capture_output=True, text=True,
                           timeout=30)
        st = json.loads(r.stdout.strip().splitlines()[-1])
        assert n.proc.poll() is None                       # still running
    finally:
        n.stop()
    level, msg = st["brake_squeal_node: recorder"]
    assert level == 2 and "recording failed" in msg      # ERROR
    assert st["brake_squeal_node: integrator"][0] == 0    # simulation goes on

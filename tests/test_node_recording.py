"""The node's own recording over real DDS: contents, kill -9, unwritable path."""

import importlib.util
import signal
import subprocess
import time

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from fault_tools import final_counts  # noqa: E402
from rostools import PY  # noqa: E402

DOMAIN_REC, DOMAIN_KILL, DOMAIN_BAD = 174, 175, 176
BENCH_S = 2.0


def _bench(env, profile="steps", duration=2.0):
    """``brake-squeal bench`` to its end; returns the samples it sent per topic."""
    r = subprocess.run([PY, "-m", "brake_squeal.cli", "bench", "--profile", profile, "--duration",
                        str(duration)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return int(r.stderr.split("done: ", 1)[1].split()[0])


def test_recording_holds_inputs_outputs_and_parameters(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    f = tmp_path / "run.mcap"
    probe = rostools.machine_probe()
    t_start = time.monotonic()
    n = rostools.node(DOMAIN_REC, ["--record", str(f), "--ros-args", "-p", "diagnostic_period:=0.25",
                                   "-p", "pad_radius:=0.12"])
    try:
        t_launch_ns = time.time_ns()
        sent = _bench(n.env, duration=BENCH_S)
        time.sleep(0.3)
    finally:
        n.stop()
    t_stop = time.monotonic()
    assert n.proc.returncode == 0
    node_counts = final_counts(n.log)
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: k for c, k in summary.statistics.channel_message_counts.items()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    # what the node says it wrote is in the file
    assert counts == node_counts["recorded"], (counts, node_counts)
    for topic in ("/brake/pressure", "/wheel/speed"):
        assert counts[topic] == node_counts["inputs_received"][topic], (counts, node_counts)
    # outputs by the node's own time: one state per ms of integrated time; it integrated the
    # clock time of its run but for what it skipped ahead, which only the machine's stalls
    # (the probe's long wake-ups during the run) explain
    integrated, skipped = node_counts["integrated_s"], node_counts["skipped_s"]
    states = node_counts["states_published"]
    # at most 2 more at either end; fewer also by the last step's states, integrated but not
    # published when the context shut down under its publish: a step is capped at 4 block
    # periods (8 states at 1 kHz; seen 2 short under a busy loop on one CPU)
    ends = 2 + node_counts["overruns"]
    assert 1000 * integrated - ends - 8 <= states <= 1000 * integrated + ends, (states, integrated)
    assert states - 5 <= counts["/brake_squeal/vibration"] <= states   # (a few at shutdown)
    # no one subscribed to the state stream: none was handed to DDS, all were recorded
    assert node_counts["states_unsubscribed"] == states, node_counts
    held = probe.held_s(t_start, t_stop, over=0.02)
    assert integrated + skipped >= BENCH_S and skipped <= 0.02 * (t_stop - t_start) + held, \
        (integrated, skipped, held)
    # risk at 50 Hz (+ changes) but for the time the node was held up
    assert counts["/brake_squeal/risk"] >= 0.9 * 50 * (BENCH_S - skipped - held), (counts, held)
    assert counts["/brake_squeal/squeal"] >= 2 and counts["/diagnostics"] >= 4
    assert meta["brake_squeal_params"]["pad_radius"] == "0.12"
    assert meta["brake_squeal_version"]["ros_distro"] == "jazzy"
    with AnyReader([f]) as r:                     # an independent reader decodes everything
        flags, first_input_ns = [], None
        for c, _, raw in r.messages():
            if c.topic == "/brake_squeal/squeal":
                flags.append(r.deserialize(raw, c.msgtype).data)
            elif c.topic == "/brake/pressure" and first_input_ns is None:
                st = r.deserialize(raw, c.msgtype).header.stamp
                first_input_ns = st.sec * 1_000_000_000 + st.nanosec
    assert True in flags and False in flags       # the steps profile crosses the boundary
    # it received what the bench sent, but for what the bench sent before DDS had matched it
    # to the node (the bench waits for its own match only): at most 1 kHz from the bench's
    # launch to the first sample recorded (2 % more allowed)
    missed_max = 1000 * (first_input_ns - t_launch_ns) * 1e-9 + 0.02 * sent
    for topic in ("/brake/pressure", "/wheel/speed"):
        assert sent - missed_max <= counts[topic] <= sent, (sent, missed_max, counts)


def test_kill_9_loses_at_most_the_flush_period(tmp_path):
    from brake_squeal.bag.reader import Bag
    f = tmp_path / "killed.mcap"
    flush = 0.2
    probe = rostools.machine_probe()
    n = rostools.node(DOMAIN_KILL, ["--record", str(f), "--ros-args",
                                    "-p", f"record_flush_period:={flush}"])
    try:
        _bench(n.env, profile="dwell", duration=2.0)
        t_kill, t_kill_ns = time.monotonic(), time.time_ns()
        assert n.kill() == -signal.SIGKILL
    finally:
        n.stop()
    info = Bag(f).info()
    assert not info.has_summary                  # the writer never finished the file
    assert info.message_count > 3000             # ~2 s of 2 kHz input + 1 kHz output
    # nothing after the kill; before it, at most what came since the last flush: the node's
    # outputs run until the kill, so the file ends within a flush period before it, later
    # only by the hold-ups of the flush timer and the write (the test's kill is one more)
    lost = (t_kill_ns - max(info.end_ns, 0)) * 1e-9
    allowed = flush + rostools.slack(t_kill - flush - 0.5, t_kill, hops=3)
    print(f"\nFIGURES kill -9: lost {lost:.3f} s, allowed {allowed:.3f} s")
    assert -rostools.slack(t_kill - 0.1, t_kill, hops=1) <= lost <= allowed, \
        (lost, allowed, probe.summary(t_kill - flush - 0.5, t_kill))
    from mcap.stream_reader import StreamReader        # a standard reader reads it too
    with open(f, "rb") as fh:
        n_msgs = 0
        try:
            for rec in StreamReader(fh).records:
                n_msgs += type(rec).__name__ == "Message"
        except Exception:  # noqa: BLE001 - the truncated tail
            pass
    assert n_msgs >= info.message_count - 10


def test_unwritable_record_path_is_an_error_in_diagnostics_not_a_crash():
    n = rostools.node(DOMAIN_BAD, ["--ros-args", "-p", "record_path:=/proc/brake_squeal/run.mcap",
                                   "-p", "diagnostic_period:=0.25"])
    try:
        st = rostools.run_driver("diag_once", n.env, 8.0, timeout=30)
        assert n.alive()                                   # still running
    finally:
        n.stop()
    level, msg = st["brake_squeal_node: recorder"]
    assert level == 2 and "recording failed" in msg      # ERROR
    assert st["brake_squeal_node: integrator"][0] == 0    # simulation goes on

"""Record and replay over real DDS: `brake-squeal record` of a bench run, replay into fresh nodes.

Node, bench, recorder, replay and a watcher run as separate processes (like
tests/test_node.py), each with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, UDPv4
only and a ROS_DOMAIN_ID private to its part of this module (180-199):

* 181: node A + `brake-squeal bench --profile steps` (2.5 <-> 3.5 m/s every 0.5 s
  at 1 MPa) + `brake-squeal record` -> the recording;
* 182: node B, re-driven by `brake-squeal replay --topics /brake/pressure /wheel/speed`;
* 183: node C with use_sim_time, driven by `replay --clock`;
* 184: error paths (those that must not touch DDS run with a bogus RMW, so any
  rclpy initialisation would fail loudly).
"""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

PY = sys.executable
DOMAIN_REC, DOMAIN_REPLAY, DOMAIN_CLOCK, DOMAIN_ERR = 181, 182, 183, 184
INPUTS = ["/brake/pressure", "/wheel/speed"]
BENCH_S = 7.0            # steps profile: 2.5 m/s, 3.5, 2.5, ... (an edge every 0.5 s, 13 in all)
#: A process that joins a domain may take a few seconds to be matched on a busy machine (seen:
#: ~3 s, one retransmission period of Fast DDS endpoint discovery): the recorder or the node
#: then misses the first input samples of the bench, a node the first messages of a replay [s].
DISCOVERY_S = 3.0

# Watches a domain: inputs (receive time, speed), squeal flag, risk, vibration stamps, /clock.
# Prints "ready" on stderr once the node's squeal publisher is matched; stops on a line on stdin.
WATCHER = r'''
import json, select, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from brake_squeal_msgs.msg import SquealRisk, VibrationState
from brake_squeal.ros.util import raw_subscription, take_all

rclpy.init(args=["watcher"])
node = rclpy.create_node("test_watcher")
latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
specs = [("wheel", JointState, "/wheel/speed", qos_profile_sensor_data),
         ("pressure", FluidPressure, "/brake/pressure", qos_profile_sensor_data),
         ("squeal", Bool, "/brake_squeal/squeal", latched),
         ("risk", SquealRisk, "/brake_squeal/risk", QoSProfile(depth=500)),
         ("vib", VibrationState, "/brake_squeal/vibration", QoSProfile(depth=2000)),
         ("clock", Clock, "/clock", QoSProfile(depth=1000))]
subs = {key: (typ, raw_subscription(node, typ, topic, qos)) for key, typ, topic, qos in specs}
t_end = time.monotonic() + 30
while node.count_publishers("/brake_squeal/squeal") == 0 and time.monotonic() < t_end:
    time.sleep(0.02)
time.sleep(0.5)                      # let the matching settle on both sides
print("ready", file=sys.stderr, flush=True)
out = dict(wheel=[], pressure=0, squeal=[], risk=[], vib_stamps=[], clock=[])
t0 = time.monotonic()

def stamp(m):
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec

def poll():
    now = time.monotonic() - t0
    for key, (typ, h) in subs.items():
        for raw, _info in take_all(h, typ):
            m = deserialize_message(raw, typ)
            if key == "wheel":
                out["wheel"].append([now, float(m.velocity[0]) if len(m.velocity) else None, stamp(m),
                                     time.time_ns()])
            elif key == "pressure":
                out["pressure"] += 1
            elif key == "squeal":
                out["squeal"].append([now, bool(m.data)])
            elif key == "risk":
                out["risk"].append([now, bool(m.squeal), int(m.level), stamp(m), m.sliding_speed])
            elif key == "vib":
                out["vib_stamps"].append(stamp(m))
            else:
                out["clock"].append(m.clock.sec * 1_000_000_000 + m.clock.nanosec)

while time.monotonic() - t0 < 60:
    poll()
    if select.select([sys.stdin], [], [], 0.001)[0]:
        break
poll()
print(json.dumps(out))
node.destroy_node()
rclpy.try_shutdown()
'''


def _env(domain, **extra):
    env = dict(os.environ)
    env.setdefault("HOME", tempfile.gettempdir())
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", **extra)
    return env


def _cli(*args):
    return [PY, "-m", "brake_squeal.cli", *args]


def _stop(proc, timeout=10):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class _Proc:
    """A background process whose stderr is collected; ``wait_for(text)`` waits for a line."""

    def __init__(self, argv, env, stdin=None, stdout=subprocess.PIPE):
        self.proc = subprocess.Popen(argv, env=env, stdin=stdin, stdout=stdout,
                                     stderr=subprocess.PIPE, text=True)
        self.log = []
        self._seen = threading.Condition()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stderr:
            with self._seen:
                self.log.append(line)
                self._seen.notify_all()
        with self._seen:
            self.log.append("")           # EOF marker
            self._seen.notify_all()

    def wait_for(self, text, timeout=60):
        with self._seen:
            ok = self._seen.wait_for(lambda: any(text in ln for ln in self.log) or
                                     (self.log and self.log[-1] == ""), timeout)
        if not ok or not any(text in ln for ln in self.log):
            self.stop()
            raise RuntimeError(f"{self.proc.args[2:5]} never said {text!r}:\n" + "".join(self.log))

    def stop(self):
        return _stop(self.proc)


def _node(domain, *ros_args):
    return _Proc(_cli("node", *(("--ros-args", *ros_args) if ros_args else ())), _env(domain),
                 stdout=subprocess.DEVNULL)


RUNNING = "]: running"          # the node's start-up log line


def _watcher(tmp_path, domain):
    f = tmp_path / "watcher.py"
    f.write_text(WATCHER)
    return _Proc([PY, str(f)], _env(domain), stdin=subprocess.PIPE)


def _finish_watcher(w):
    out, _ = w.proc.communicate("stop\n", timeout=30)
    assert w.proc.returncode == 0, "".join(w.log)[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def _edges(samples):
    """Times at which a [(t, value)] series changes value: [(t, new value)]."""
    out, last = [], None
    for t, v in samples:
        if v is None:
            continue
        if last is not None and v != last:
            out.append((t, v))
        last = v
    return out


def _input_edges(wheel):
    """Speed edges seen exactly (consecutive samples, header stamps <= 5 ms apart):
    {header stamp of the first sample at the new speed [ns]:
    (receive/log time [s], new speed, wall time of the sample [ns])}; the wall time is the
    header stamp itself for a live bench and the receive time for a replay."""
    out = {}
    for (t0, v0, s0, *_), (t1, v1, s1, *rest) in zip(wheel, wheel[1:]):
        if v0 is not None and v1 is not None and v1 != v0 and 0 < s1 - s0 <= 5_000_000:
            out[s1] = (t1, v1, rest[0] if rest else s1)
    return out


def _flips_by_edge(edges, risk, window_s=0.4):
    """{edge stamp: [(flag value, delay [s]), ...]}: the squeal-flag changes of the node's risk
    stream (``risk`` = [(node stamp [ns], squeal)]) from 0.1 s before to ``window_s`` after
    each edge's wall time (edges of the steps profile are 0.5 s apart). Node stamps, so the
    delays of the recorder or watcher receiving the outputs do not count."""
    flips = _edges(risk)
    return {stamp: [(val, (ts - wall) * 1e-9) for ts, val in flips
                    if -0.1 <= (ts - wall) * 1e-9 < window_s]
            for stamp, (_t, _v, wall) in edges.items()}


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def nodes():
    """Nodes B (replay target) and C (use_sim_time), started early so their start-up overlaps."""
    b = _node(DOMAIN_REPLAY, "-p", "wheel_joint:=wheel")
    c = _node(DOMAIN_CLOCK, "-p", "use_sim_time:=true", "-p", "input_timeout:=5.0")
    yield {"replay": b, "clock": c}
    for n in (b, c):
        rc = n.stop()
        assert rc == 0, "".join(n.log)[-3000:]


def _wait_recording(path, rec, timeout=30):
    """Wait until the recorder has flushed node outputs into ``path`` (chunks every 1 s)."""
    from brake_squeal.bag.reader import Bag, BagReadError
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        assert rec.proc.poll() is None, "".join(rec.log)
        try:
            if any(t.count for t in Bag(path).info().topics if t.name == "/brake_squeal/vibration"):
                return
        except (BagReadError, OSError):
            pass
        time.sleep(0.1)
    raise RuntimeError("the recorder never recorded the node's outputs:\n" + "".join(rec.log))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """`brake-squeal record` (default topics) of node A while the steps profile plays."""
    path = tmp_path_factory.mktemp("rec") / "steps.mcap"
    env = _env(DOMAIN_REC)
    node = _node(DOMAIN_REC, "-p", "wheel_joint:=wheel")
    rec = None
    try:
        node.wait_for(RUNNING)
        rec = _Proc(_cli("record", str(path), "--json"), env)
        _wait_recording(path, rec)                # recorder up and writing the node's outputs
        t_bench = time.monotonic()
        b = subprocess.run(_cli("bench", "--profile", "steps", "--duration", str(BENCH_S),
                                "--min-subscribers", "2", "--wait", "15", "--quiet"),
                           env=env, capture_output=True, text=True, timeout=60)
        assert b.returncode == 0, b.stderr
        bench_wall_s = time.monotonic() - t_bench    # incl. waiting for both subscribers
        time.sleep(0.5)                           # the last outputs reach the recorder
        assert rec.stop() == 0, "".join(rec.log)
        stats = json.loads(rec.proc.stdout.read().strip().splitlines()[-1])
    finally:
        if rec is not None:
            rec.stop()
        rc = node.stop()
    assert rc == 0, "".join(node.log)[-3000:]
    return dict(path=path, stats=stats, bench_wall_s=bench_wall_s)


def _recorded(path):
    """Decoded recording: wheel samples (t, omega, header stamp), squeal flag and risk flag,
    log times [s] from the recording's start."""
    from brake_squeal.bag.reader import Bag
    bag = Bag(path)
    decode = bag.decoder()
    info = bag.info()
    t0 = info.start_ns
    wheel, squeal, risk = [], [], []
    for m in bag.messages(["/wheel/speed", "/brake_squeal/squeal", "/brake_squeal/risk"]):
        t = (m.log_time_ns - t0) * 1e-9
        d = decode(m)
        if m.topic == "/wheel/speed":
            wheel.append((t, float(d.velocity[0]), d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec))
        elif m.topic == "/brake_squeal/squeal":
            squeal.append((t, bool(d.data)))
        else:
            risk.append((t, bool(d.squeal), int(d.level),
                         d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec))
    return dict(bag=bag, info=info, wheel=wheel, squeal=squeal, risk=risk)


def _input_span(rec):
    """Recorded time span of the input topics [s] (what a replay of them lasts at rate 1)."""
    ts = [m.log_time_ns for m in rec["bag"].messages(INPUTS)]
    return (max(ts) - min(ts)) * 1e-9


# ---------------------------------------------------------------- (a) record
def test_record_has_expected_topics_types_and_counts(recording):
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    rec = _recorded(recording["path"])
    info = rec["info"]
    types = {t.name: t.type_name for t in info.topics}
    assert types == {"/brake/pressure": "sensor_msgs/msg/FluidPressure",
                     "/wheel/speed": "sensor_msgs/msg/JointState",
                     "/brake_squeal/vibration": "brake_squeal_msgs/msg/VibrationState",
                     "/brake_squeal/risk": "brake_squeal_msgs/msg/SquealRisk",
                     "/brake_squeal/squeal": "std_msgs/msg/Bool",
                     "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    counts = {t.name: t.count for t in info.topics}
    assert counts == recording["stats"]["counts"] and info.has_summary and info.damage is None
    n_bench = int(BENCH_S * 1000)
    # the recorder subscribes to an input once it has discovered the bench's publisher
    for topic in INPUTS:
        assert n_bench - 1000 * DISCOVERY_S <= counts[topic] <= n_bench, counts
    assert abs(counts["/brake/pressure"] - counts["/wheel/speed"]) <= 100, counts
    stamps = [st for _t, _v, st in rec["wheel"]]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))     # in order, none twice
    span = info.duration_s
    assert BENCH_S <= span <= recording["bench_wall_s"] + DISCOVERY_S + 3.0, span
    assert counts["/brake_squeal/vibration"] >= 0.8 * 1000 * BENCH_S, counts   # 1 kHz
    assert counts["/brake_squeal/risk"] >= 0.8 * 50 * BENCH_S, counts          # 50 Hz + changes
    assert counts["/diagnostics"] >= 2, counts
    # the squeal flag flips at the speed edges: on at 2.5 m/s, off at 3.5 m/s
    edges = _edges(rec["squeal"])
    assert len(edges) >= 4 and counts["/brake_squeal/squeal"] >= 4, rec["squeal"]
    assert [v for _t, v in edges] == [v for _t, v in _edges([(t, sq) for t, sq, *_ in rec["risk"]])]
    speeds = {round(v, 6) for _t, v, _s in rec["wheel"]}
    assert speeds == {25.0, 35.0}                       # 2.5 and 3.5 m/s at pad_radius 0.1 m
    # the independent reader: same topics, types and counts, and the values decode
    with AnyReader([Path(recording["path"])]) as reader:
        seen, last, risks = {}, {}, []
        for conn, _ts, raw in reader.messages():
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
            last[conn.topic] = (conn.msgtype, raw)
            if conn.topic == "/brake_squeal/risk":
                risks.append(reader.deserialize(raw, conn.msgtype))
        assert seen == counts
        assert {c.topic: c.msgtype for c in reader.connections} == types
        p = reader.deserialize(last["/brake/pressure"][1], last["/brake/pressure"][0])
        assert p.fluid_pressure == 1.0e6
        v = reader.deserialize(last["/brake_squeal/vibration"][1], last["/brake_squeal/vibration"][0])
        assert np.isfinite([v.x, v.y, v.x_dot, v.y_dot, v.dominant_freq_hz]).all()
        assert v.brake_force == pytest.approx(100.0)
        live = [r for r in risks if r.level != r.LEVEL_STALE]   # STALE once the bench stopped
        assert live and {round(r.sliding_speed, 6) for r in live} == {2.5, 3.5}
        assert {r.squeal for r in live if r.sliding_speed == 2.5} == {True}
        assert {r.squeal for r in live if r.sliding_speed == 3.5} == {False}   # released at once


# ---------------------------------------------------------------- (b) replay re-drives a node
def test_replay_redrives_a_fresh_node_with_the_same_flag_transitions(recording, nodes, tmp_path):
    rec = _recorded(recording["path"])
    nodes["replay"].wait_for(RUNNING)
    w = _watcher(tmp_path, DOMAIN_REPLAY)
    w.wait_for("ready")
    # wait for both subscribers (the fresh node and the watcher) before playing: discovery of a
    # new participant can take seconds on a loaded machine
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--wait", "15",
                            "--min-subscribers", "2", "--json"),
                       env=_env(DOMAIN_REPLAY), capture_output=True, text=True, timeout=60)
    time.sleep(0.3)
    got = _finish_watcher(w)
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    counts = {t.name: t.count for t in rec["info"].topics}
    assert stats["published"] == {t: counts[t] for t in INPUTS}
    assert stats["wall_s"] == pytest.approx(_input_span(rec), abs=0.2)
    # The replayed messages are the recorded bytes: their header stamps identify the speed
    # edges in both runs. The fresh node must flip the flag after the same edges, to the
    # same value, with about the same delay (node stamps of the risk stream).
    rec_edges, rep_edges = _input_edges(rec["wheel"]), _input_edges(got["wheel"])
    # only edges after both nodes had both inputs (each may have been matched late)
    fed_a = [stamp for _t, _sq, level, stamp in rec["risk"] if level != 3]
    fed_b = [t for t, _sq, level, *_ in got["risk"] if level != 3]
    assert fed_a and fed_b, (rec["risk"][:3], got["risk"][:3])
    common = sorted(st for st in rec_edges.keys() & rep_edges.keys()
                    if rec_edges[st][2] > fed_a[0] + 300_000_000 and rep_edges[st][0] > fed_b[0] + 0.3)
    assert len(common) >= 3, (len(rec_edges), len(rep_edges), len(common))
    for st in common:
        assert rec_edges[st][1] == rep_edges[st][1]
    assert np.allclose(np.diff([rep_edges[st][2] for st in common]) * 1e-9,
                       np.diff([rec_edges[st][2] for st in common]) * 1e-9, atol=0.1)  # timing kept
    rec_fl = _flips_by_edge(rec_edges, [(stamp, sq) for _t, sq, _l, stamp in rec["risk"]])
    rep_fl = _flips_by_edge(rep_edges, [(stamp, sq) for _t, sq, _l, stamp, _v in got["risk"]])
    assert [rep_fl[st] and rep_fl[st][0][0] for st in common] == \
        [rec_fl[st] and rec_fl[st][0][0] for st in common]
    for st in common:
        want = rec_edges[st][1] == 25.0                 # 2.5 m/s squeals, 3.5 m/s does not
        assert [v for v, _d in rec_fl[st]] == [want], (st, rec_fl[st])
        assert [v for v, _d in rep_fl[st]] == [want], (st, rep_fl[st])
        # immediate re-evaluation on a speed step: a few ms (0.1 s allows for a loaded machine,
        # where the watcher's receive time of the edge, the replay's reference, lags too)
        assert abs(rec_fl[st][0][1]) <= 0.1 and abs(rep_fl[st][0][1]) <= 0.1, (rec_fl[st], rep_fl[st])
        assert rep_fl[st][0][1] == pytest.approx(rec_fl[st][0][1], abs=0.1)
    # the latched /brake_squeal/squeal topic agrees with the risk stream
    assert [v for _t, v in _edges(got["squeal"])][-len(common):] == \
        [v for _t, v in _edges([(t, sq) for t, sq, *_ in got["risk"]])][-len(common):]


# ---------------------------------------------------------------- (c) rate and /clock
def test_replay_rate_2_takes_half_the_time(recording, nodes):
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--rate", "2",
                            "--json"), env=_env(DOMAIN_REPLAY), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    span = _input_span(_recorded(recording["path"]))
    assert span > BENCH_S - DISCOVERY_S
    assert stats["wall_s"] == pytest.approx(span / 2, abs=0.15), (span, stats)
    assert sum(stats["published"].values()) > 0


def test_replay_clock_drives_a_sim_time_node(recording, nodes, tmp_path):
    rec = _recorded(recording["path"])
    start, end = rec["info"].start_ns, rec["info"].end_ns
    nodes["clock"].wait_for(RUNNING)
    w = _watcher(tmp_path, DOMAIN_CLOCK)
    w.wait_for("ready")
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--clock",
                            "--json"), env=_env(DOMAIN_CLOCK), capture_output=True, text=True,
                       timeout=60)
    time.sleep(0.3)
    got = _finish_watcher(w)
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    clock = np.array(got["clock"], dtype=np.int64)
    assert stats["clock_messages"] > 100 and clock.size > 100
    assert np.all(np.diff(clock) >= 0), "clock went backwards"
    assert start <= clock.min() and clock.max() <= end
    # the clock spans the replayed inputs (after the watcher discovered the replay)
    assert (clock.max() - clock.min()) * 1e-9 >= 1.0
    # the sim-time node stamps its outputs with the replayed clock, not the wall clock
    vib = np.array([s for s in got["vib_stamps"] if s > 0], dtype=np.int64)
    risk = [x for x in got["risk"] if x[3] > 0]
    tol = 50_000_000
    assert vib.size > 500 and risk
    assert start - tol <= vib.min() and vib.max() <= end + tol, (start, end, vib.min(), vib.max())
    assert all(start - tol <= x[3] <= end + tol for x in risk)
    assert abs(time.time_ns() - int(vib.max())) > 1e9           # far from wall time by now
    # and it simulated the run: squeal at 2.5 m/s, none at 3.5 m/s
    assert {x[1] for x in risk if x[2] != 3} == {True, False}


# ---------------------------------------------------------------- (d) error paths
def test_error_paths_are_one_line_with_exit_code_2(recording, tmp_path):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("not a recording\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    existing = recording["path"]
    # These must fail before any rclpy/DDS set-up: a bogus RMW would make that fail loudly.
    no_dds = _env(DOMAIN_ERR, RMW_IMPLEMENTATION="rmw_does_not_exist")
    cases_no_dds = [
        (("replay", str(tmp_path / "missing.mcap")), "not found"),
        (("replay", str(not_mcap)), "not an MCAP file"),
        (("replay", str(empty)), "empty"),
        (("replay", str(existing), "--rate", "0"), "--rate"),
        (("info", str(not_mcap)), "not an MCAP file"),
        (("record", str(existing)), "--force"),
        (("record", str(tmp_path / "x.mcap"), "--duration", "0"), "--duration"),
    ]
    # These need the recording's topics or the writer: rclpy is initialised, no node is created.
    cases_ros = [
        (("replay", str(existing), "--topics", "/brake/pressure", "/no/such/topic"),
         "/no/such/topic"),
        (("record", str(not_mcap / "x.mcap")), "cannot write"),
    ]
    procs = [(subprocess.Popen(_cli(*a), env=no_dds, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True), a, want) for a, want in cases_no_dds]
    procs += [(subprocess.Popen(_cli(*a), env=_env(DOMAIN_ERR), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True), a, want) for a, want in cases_ros]
    for p, a, want in procs:
        out, err = p.communicate(timeout=60)
        lines = err.strip().splitlines()
        assert p.returncode == 2, (a, p.returncode, err)
        assert len(lines) == 1 and want in lines[0] and "error" in lines[0], (a, err)
        assert out == "", (a, out)
    assert existing.stat().st_size > 0                   # never overwritten without --force


# ---------------------------------------------------------------- the shipped recordings
def test_shipped_recordings_are_small_and_complete():
    from pathlib import Path
    from brake_squeal.bag.reader import Bag
    rec_dir = Path(__file__).resolve().parents[1] / "recordings"
    inputs = Bag(rec_dir / "bench_decel_inputs.mcap").info()
    run = Bag(rec_dir / "node_decel_run.mcap").info()
    for info in (inputs, run):
        assert info.size_bytes < 5 * 2**20 and info.has_summary and info.damage is None
        assert info.profile == "ros2" and "rosbag2" in info.metadata
    assert {t.name: t.count for t in inputs.topics} == {"/brake/pressure": 11001, "/wheel/speed": 11001}
    counts = {t.name: t.count for t in run.topics}
    assert set(counts) == {*INPUTS, "/brake_squeal/vibration", "/brake_squeal/risk",
                           "/brake_squeal/squeal", "/diagnostics"}
    assert all(counts[t] > 10000 for t in INPUTS) and counts["/brake_squeal/squeal"] >= 2
    assert {"brake_squeal_params", "brake_squeal_version"} <= set(run.metadata)


def test_wait_for_subscribers_waits_for_every_publisher_then_gives_up():
    from brake_squeal.ros.util import wait_for_subscribers

    class Pub:                       # get_subscription_count() walks through ``counts``
        def __init__(self, counts):
            self.counts, self.last = iter(counts), 0

        def get_subscription_count(self):
            self.last = next(self.counts, self.last)
            return self.last

    assert wait_for_subscribers([Pub([0, 1, 2]), Pub([2])], 2, 5.0, poll_s=0.001)
    t0 = time.monotonic()
    assert not wait_for_subscribers([Pub([1])], 2, 0.05, poll_s=0.001)
    assert 0.05 <= time.monotonic() - t0 < 1.0
    assert not wait_for_subscribers([Pub([0])], 1, 5.0, should_stop=lambda: True)
    assert wait_for_subscribers([Pub([0])], 0, 0.0)

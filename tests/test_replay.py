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
import subprocess
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from brake_squeal.sim.config import NodeConfig  # noqa: E402
from rostools import PY, Proc, ros_env  # noqa: E402

DOMAIN_REC, DOMAIN_REPLAY, DOMAIN_CLOCK, DOMAIN_ERR = 181, 182, 183, 184
INPUTS = ["/brake/pressure", "/wheel/speed"]
TICK = 0.002                     # the node's block_period [s]
BENCH_S = 7.0            # steps profile: 2.5 m/s, 3.5, 2.5, ... (an edge every 0.5 s, 13 in all)
#: A process that joins a domain may take a few seconds to be matched on a busy machine (seen:
#: ~3 s, one retransmission period of Fast DDS endpoint discovery): the recorder or the node
#: then misses the first input samples of the bench, a node the first messages of a replay [s].
DISCOVERY_S = 3.0

def _cli(*args):
    return [PY, "-m", "brake_squeal.cli", *args]


def _node(domain, *ros_args):
    """The node through the CLI (``brake-squeal node``), not waited for: see ``RUNNING``."""
    return Proc(_cli("node", *(("--ros-args", *ros_args) if ros_args else ())), ros_env(domain))


RUNNING = "]: running"          # the node's start-up log line


def _watcher(domain):
    """tests/drivers/watcher.py on ``domain``, returned once it is matched to the node."""
    w = rostools.driver("watcher", domain, stdin=subprocess.PIPE)
    w.expect("ready")
    return w


def _finish_watcher(w):
    return rostools.result(w, timeout=30, stdin="stop\n")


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


def _flips_by_edge(edges, risk, window_s, pad_radius=None):
    """{edge stamp: [(flag value, delay [s]), ...]}: the squeal-flag changes of the node's risk
    stream (``risk`` = [(node stamp [ns], squeal)]) within ``window_s[edge stamp]`` (at least
    0.1 s and 0.4 s, at most 0.49 s: edges of the steps profile are 0.5 s apart) before and
    after each edge's wall time. Node stamps, so the delays of the recorder or watcher
    receiving the outputs do not count.

    With ``pad_radius`` [m] (``risk`` = [(node stamp, squeal, sliding speed [m/s])]), a flip
    counts for an edge only if the risk message carrying it assessed that edge's speed
    (wheel speed x pad radius). A replay's edge times are the watcher's receive times: a
    watcher held up by 0.1 s at one edge would otherwise pull the next edge's flip, 0.5 s
    after the true edge, into this edge's window at +0.4 s (the one-off failure of issue 19:
    a flip to False at +0.395 s, 0.1 s before the next edge)."""
    if pad_radius is None:
        flips = [(ts, val, None) for ts, val in _edges(risk)]
    else:
        flips, last = [], None
        for ts, val, speed in risk:
            if last is not None and val != last:
                flips.append((ts, val, speed))
            last = val
    out = {}
    for stamp, (_t, v, wall) in edges.items():
        w = window_s.get(stamp, 0.0)
        lo, hi = -min(0.49, max(0.1, w)), min(0.49, max(0.4, w))
        out[stamp] = [(val, (ts - wall) * 1e-9) for ts, val, speed in flips
                      if lo <= (ts - wall) * 1e-9 < hi
                      and (speed is None or abs(speed - v * pad_radius) <= 1e-9)]
    return out


def _assert_keeps_time(wall_s, span_s, t0, t1):
    """A replay of ``span_s`` of recording took that long (never less: it publishes on
    schedule), more only by its lateness at the end, which the machine's hold-ups in
    [t0, t1] bound (one hop)."""
    late_max = rostools.slack(t0, t1, hops=1)
    assert span_s - 0.005 <= wall_s <= span_s + late_max, (wall_s, span_s, late_max)


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def nodes():
    """Nodes B (replay target) and C (use_sim_time), started early so their start-up overlaps."""
    b = _node(DOMAIN_REPLAY, "-p", "wheel_joint:=wheel")
    c = _node(DOMAIN_CLOCK, "-p", "use_sim_time:=true", "-p", "input_timeout:=5.0")
    yield {"replay": b, "clock": c}
    for n in (b, c):
        rc = n.stop()
        assert rc == 0, n.text()[-3000:]


def _wait_recording(path, rec, timeout=30):
    """Wait until the recorder has flushed node outputs into ``path`` (chunks every 1 s)."""
    from brake_squeal.bag.reader import Bag, BagReadError
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        assert rec.proc.poll() is None, rec.text()
        try:
            if any(t.count for t in Bag(path).info().topics if t.name == "/brake_squeal/vibration"):
                return
        except (BagReadError, OSError):
            pass
        time.sleep(0.1)
    raise RuntimeError("the recorder never recorded the node's outputs:\n" + rec.text())


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """`brake-squeal record` (default topics) of node A while the steps profile plays."""
    path = tmp_path_factory.mktemp("rec") / "steps.mcap"
    env = ros_env(DOMAIN_REC)
    node = _node(DOMAIN_REC, "-p", "wheel_joint:=wheel")
    rec = None
    rostools.machine_probe()
    try:
        node.expect(RUNNING)
        t_rec = time.monotonic()
        rec = Proc(_cli("record", str(path), "--json"), env, stdout=subprocess.PIPE)
        _wait_recording(path, rec)                # recorder up and writing the node's outputs
        t_bench = time.monotonic()
        b = subprocess.run(_cli("bench", "--profile", "steps", "--duration", str(BENCH_S),
                                "--min-subscribers", "2", "--wait", "15"),
                           env=env, capture_output=True, text=True, timeout=60)
        assert b.returncode == 0, b.stderr
        t_bench_done = time.monotonic()
        sent = int(b.stderr.split("done: ", 1)[1].split()[0])
        time.sleep(0.5)                           # the last outputs reach the recorder
        assert rec.stop() == 0, rec.text()
        t_rec_done = time.monotonic()
        stats = json.loads(rec.proc.stdout.read().strip().splitlines()[-1])
    finally:
        if rec is not None:
            rec.stop()
        rc = node.stop()
    assert rc == 0, node.text()[-3000:]
    return dict(path=path, stats=stats, sent=sent, t_rec=t_rec, t_rec_done=t_rec_done,
                t_bench=t_bench, t_bench_done=t_bench_done)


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
                     # advertised by the node, silent without a microphone
                     "/brake_squeal/measured": "brake_squeal_msgs/msg/MeasuredNoise",
                     "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    counts = {t.name: t.count for t in info.topics}
    assert counts == recording["stats"]["counts"] and info.has_summary and info.damage is None
    sent = recording["sent"]           # what the bench published (not what it skipped, starved)
    # the recorder subscribes to an input once it has discovered the bench's publisher
    for topic in INPUTS:
        assert sent - 1000 * DISCOVERY_S <= counts[topic] <= sent, (sent, counts)
    assert abs(counts["/brake/pressure"] - counts["/wheel/speed"]) <= 100, counts
    stamps = [st for _t, _v, st in rec["wheel"]]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))     # in order, none twice
    # the recording spans the bench run, and no more than the recorder ran
    span = info.duration_s
    assert BENCH_S <= span <= recording["t_rec_done"] - recording["t_rec"], (span, recording)
    # the node's outputs while the bench ran: 1 kHz and 50 Hz (+ changes), but for the time
    # the machine held the node up
    held = rostools.machine_probe().held_s(recording["t_bench"], recording["t_bench_done"], over=0.02)
    assert counts["/brake_squeal/vibration"] >= 0.95 * 1000 * (BENCH_S - held), (counts, held)
    assert counts["/brake_squeal/risk"] >= 0.9 * 50 * (BENCH_S - held), (counts, held)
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
        assert seen == {t: n for t, n in counts.items() if n}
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
def test_replay_redrives_a_fresh_node_with_the_same_flag_transitions(recording, nodes):
    rec = _recorded(recording["path"])
    nodes["replay"].expect(RUNNING)
    w = _watcher(DOMAIN_REPLAY)
    # wait for both subscribers (the fresh node and the watcher) before playing: discovery of a
    # new participant can take seconds on a loaded machine
    t_replay = time.monotonic()
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--wait", "15",
                            "--min-subscribers", "2", "--json"),
                       env=ros_env(DOMAIN_REPLAY), capture_output=True, text=True, timeout=60)
    t_replay_done = time.monotonic()
    time.sleep(0.3)
    got = _finish_watcher(w)
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    counts = {t.name: t.count for t in rec["info"].topics}
    assert stats["published"] == {t: counts[t] for t in INPUTS}
    _assert_keeps_time(stats["wall_s"], _input_span(rec), t_replay, t_replay_done)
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
    # timing kept: the replayed edges came as far apart as the recorded ones, but for the
    # replay's lateness behind its schedule (which it measures itself) and the watcher's
    # receive delay, at either end. The watcher's delays show in the machine's hold-ups and
    # in the gaps of the node's 50 Hz risk stream as the watcher got it.
    risk_rx = [([got["t0"] + x[0] for x in got["risk"]], 0.02)]
    gaps_rep = np.diff([rep_edges[st][2] for st in common]) * 1e-9
    gaps_rec = np.diff([rec_edges[st][2] for st in common]) * 1e-9
    replay_late = stats.get("max_lateness_s")
    if replay_late is None:                      # (not reported: the machine's hold-ups)
        replay_late = rostools.held_up(t_replay, t_replay_done)
    atol = 2 * (replay_late + rostools.slack(t_replay, t_replay_done, hops=1, streams=risk_rx))
    assert np.allclose(gaps_rep, gaps_rec, atol=atol), (np.abs(gaps_rep - gaps_rec).max(), atol)
    # immediate re-evaluation on a speed step: a tick after the node got the edge; beyond
    # that only the hold-ups then (recording: bench stamp -> node's stamp of the flip, the
    # node's delivery and tick; replay: the watcher's receive time of the edge, its
    # reference, may lag or lead the node's by their hold-ups)
    wall = time.time() - time.monotonic()

    def step_slack(wall_ns, streams=()):
        t = wall_ns * 1e-9 - wall
        return TICK + rostools.slack(t - 0.1, t + 0.5, hops=2, streams=streams)
    bound = {st: (step_slack(rec_edges[st][2]), step_slack(rep_edges[st][2], risk_rx))
             for st in common}
    rec_fl = _flips_by_edge(rec_edges, [(stamp, sq) for _t, sq, _l, stamp in rec["risk"]],
                            {st: b[0] for st, b in bound.items()})
    rep_fl = _flips_by_edge(rep_edges, [(stamp, sq, v) for _t, sq, _l, stamp, v in got["risk"]],
                            {st: b[1] for st, b in bound.items()}, NodeConfig().pad_radius)
    assert [rep_fl[st] and rep_fl[st][0][0] for st in common] == \
        [rec_fl[st] and rec_fl[st][0][0] for st in common]
    for st in common:
        want = rec_edges[st][1] == 25.0                 # 2.5 m/s squeals, 3.5 m/s does not
        assert [v for v, _d in rec_fl[st]] == [want], (st, rec_fl[st])
        assert [v for v, _d in rep_fl[st]] == [want], (st, rep_fl[st], [   # with the levels
            (round((x[3] - rep_edges[st][2]) * 1e-9, 4), x[1], x[2]) for x in got["risk"]
            if -0.05 < (x[3] - rep_edges[st][2]) * 1e-9 < 0.5])
        b_rec, b_rep = bound[st]
        assert -0.005 <= rec_fl[st][0][1] <= b_rec, (rec_fl[st], b_rec)   # not before the edge
        assert abs(rep_fl[st][0][1]) <= b_rep, (rep_fl[st], b_rep)
        assert rep_fl[st][0][1] == pytest.approx(rec_fl[st][0][1], abs=b_rec + b_rep)
    # the latched /brake_squeal/squeal topic agrees with the risk stream
    assert [v for _t, v in _edges(got["squeal"])][-len(common):] == \
        [v for _t, v in _edges([(t, sq) for t, sq, *_ in got["risk"]])][-len(common):]


# ---------------------------------------------------------------- (c) rate and /clock
def test_replay_rate_2_takes_half_the_time(recording, nodes):
    t0 = time.monotonic()
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--rate", "2",
                            "--json"), env=ros_env(DOMAIN_REPLAY), capture_output=True, text=True,
                       timeout=60)
    t1 = time.monotonic()
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    span = _input_span(_recorded(recording["path"]))
    assert span > BENCH_S - DISCOVERY_S
    _assert_keeps_time(stats["wall_s"], span / 2, t0, t1)
    assert sum(stats["published"].values()) > 0


def test_replay_clock_drives_a_sim_time_node(recording, nodes):
    rec = _recorded(recording["path"])
    start, end = rec["info"].start_ns, rec["info"].end_ns
    nodes["clock"].expect(RUNNING)
    w = _watcher(DOMAIN_CLOCK)
    r = subprocess.run(_cli("replay", str(recording["path"]), "--topics", *INPUTS, "--clock",
                            "--json"), env=ros_env(DOMAIN_CLOCK), capture_output=True, text=True,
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
    no_dds = ros_env(DOMAIN_ERR, RMW_IMPLEMENTATION="rmw_does_not_exist")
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
    procs += [(subprocess.Popen(_cli(*a), env=ros_env(DOMAIN_ERR), stdout=subprocess.PIPE,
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
    rostools.machine_probe()
    t0 = time.monotonic()
    assert not wait_for_subscribers([Pub([1])], 2, 0.05, poll_s=0.001)
    t1 = time.monotonic()
    # gives up at the timeout: not before, and after it by a poll and the machine's hold-ups
    assert 0.05 <= t1 - t0 <= 0.05 + 0.001 + rostools.slack(t0, t1, hops=1), t1 - t0
    assert not wait_for_subscribers([Pub([0])], 1, 5.0, should_stop=lambda: True)
    assert wait_for_subscribers([Pub([0])], 0, 0.0)

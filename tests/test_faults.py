"""Process faults, time and load (issue 6): the node over real DDS, every actor its own process.

* soak: 1 kHz inputs, recording on, 60 s (default) / 600 s (``-m slow``): RSS flat, no lag
  growth, message counts in the recording exact;
* an input publisher killed (-9): STALE within input_timeout + a diagnostic period, recovery;
* the node killed (-9) while recording and restarted: the bench notices nothing, the killed
  file reads up to its last flush;
* the disk filling up under the recorder (tmpfs in a private mount namespace);
* use_sim_time with /clock pausing and jumping back;
* CPU contention (busy processes): the node keeps publishing, overruns are reported, lag recovers;
* several nodes in namespaces on one domain.

Discovery limit: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, Fast DDS only probes the
unicast ports of participant ids 0..31 (roughly 31 processes with an rclpy context) per
ROS_DOMAIN_ID; more processes on one domain silently fail to discover each other. A
multi-corner rig (node + bench per corner, plus monitor/record tools) stays well below it
(4 corners = 8 participants + tools); beyond it, split the rig over domains. Not tested here.

Each test uses its own ROS_DOMAIN_ID (201-209), so no test sees another's traffic.
Run ``pytest -s`` to see the measured figures (printed with the prefix ``FIGURES``).
"""

import faulthandler
import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import fault_tools as ft  # noqa: E402

DOMAIN_SOAK, DOMAIN_PUB_DIES, DOMAIN_NODE_KILL, DOMAIN_DISK = 201, 202, 203, 204
DOMAIN_SIM_TIME, DOMAIN_CPU, DOMAIN_NS, DOMAIN_SOAK_SLOW = 205, 206, 207, 208
DOMAIN_SIM_TIME_WALL_STAMPS = 209

RT = "brake_squeal_node: real-time"
RISK = "brake_squeal_node: squeal risk"
IN_P = "brake_squeal_node: input /brake/pressure"
IN_W = "brake_squeal_node: input /wheel/speed"
REC = "brake_squeal_node: recorder"
STALE = 3


def _figures(name, **values):
    print(f"\nFIGURES {name}: " + json.dumps(values))


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return 0.5 * (xs[(n - 1) // 2] + xs[n // 2]) if xs else math.nan


@pytest.fixture(autouse=True)
def _watchdog(request):
    """Dump every thread's stack if a test hangs (no pytest-timeout in the venv)."""
    duration = request.node.callspec.params.get("duration", 0) if hasattr(request.node, "callspec") else 0
    faulthandler.dump_traceback_later(240 + 1.5 * duration, exit=False, file=sys.__stderr__)
    yield
    faulthandler.cancel_dump_traceback_later()


def _cleanup(*procs):
    for p in procs:
        ft.stop_proc(p)


# ---------------------------------------------------------------- 1. soak
@pytest.mark.parametrize("duration", [
    pytest.param(60, id="60s"),
    pytest.param(600, id="600s", marks=pytest.mark.slow),
])
def test_soak_memory_lag_and_exact_counts(tmp_path, duration):
    domain = DOMAIN_SOAK if duration == 60 else DOMAIN_SOAK_SLOW
    f = tmp_path / "soak.mcap"
    node = ft.node(domain, ["--record", str(f)])
    bench = None
    try:
        t_start_ns = time.time_ns()
        bench = ft.bench(domain, "--profile", "dwell", "--loop", "--duration", str(duration),
                         quiet=False)
        time.sleep(5.0)
        rss0, cpu0, mono0 = ft.rss_mb(node.pid), ft.cpu_s(node.pid), time.monotonic()
        bench.proc.wait(timeout=duration + 60)
        t_end_ns = time.time_ns()
        rss1, cpu1, mono1 = ft.rss_mb(node.pid), ft.cpu_s(node.pid), time.monotonic()
        assert bench.proc.returncode == 0, bench.text()
        time.sleep(0.3)
    finally:
        _cleanup(bench)
        node.stop()
    assert ft.clean_exit(node), node.text()[-3000:]
    counts = ft.final_counts(node.log)
    sent = next(int(line.split("done: ")[1].split()[0]) for line in bench.log if "done: " in line)

    # memory flat
    assert rss1 - rss0 < 30.0, (rss0, rss1)

    # message counts exact: what the node says it wrote == what the file holds
    from brake_squeal.bag.reader import Bag
    info = Bag(f).info()
    assert info.has_summary and info.damage is None
    in_file = {t.name: t.count for t in info.topics}
    assert counts["recorded"] == in_file, (counts["recorded"], in_file)
    assert counts["record_error"] is None
    for topic in ("/brake/pressure", "/wheel/speed"):
        assert counts["recorded"][topic] == counts["inputs_received"][topic]
        assert counts["inputs_received"][topic] >= 0.98 * sent, (topic, sent, counts)
    assert in_file["/brake_squeal/vibration"] == counts["states_published"]
    assert in_file["/brake_squeal/risk"] == counts["risks_published"]
    # one state per ms of integrated time; skipped time (overruns, a starved machine) has none
    assert counts["states_published"] == pytest.approx(1000 * counts["integrated_s"],
                                                       abs=2 + counts["overruns"])
    # the node keeps up on average (this VM stalls processes for 50-150 ms now and then:
    # up to ~1 s skipped per minute was seen; a node that cannot keep up loses far more)
    assert counts["integrated_s"] >= duration and counts["skipped_s"] <= 0.1 * duration

    # no lag growth: lag of the recorded real-time status while the inputs flowed
    series = [(t, lag, ov, cpu) for t, lag, ov, cpu in ft.lag_series(f)
              if t_start_ns * 1e-9 + 5.0 <= t <= t_end_ns * 1e-9]
    assert len(series) >= 0.8 * (duration - 5), len(series)
    lags = [s[1] for s in series]
    overruns_window = (series[0][2], series[-1][2])
    third = max(3, len(lags) // 3)
    first, last = _median(lags[:third]), _median(lags[-third:])
    tail = lags[-10:]
    _figures(f"soak {duration}s", rss_start_mb=round(rss0, 1), rss_end_mb=round(rss1, 1),
             rss_growth_mb=round(rss1 - rss0, 2),
             lag_ms_median_first_third=round(first, 2), lag_ms_median_last_third=round(last, 2),
             lag_ms_max=round(max(lags), 2), lag_ms_last10=[round(x, 2) for x in tail],
             overruns=counts["overruns"], overruns_5s_and_end=overruns_window,
             node_cpu_percent=round(100 * (cpu1 - cpu0) / (mono1 - mono0), 1),
             inputs_sent_per_topic=sent, inputs_received=counts["inputs_received"],
             recorded=counts["recorded"])
    # last values bounded: lag is sampled when the diagnostics fire, so a loaded machine shows
    # single spikes of tens of ms; past max_lag (100 ms) the node skips ahead at its next tick
    # (a sample taken during a stall of the whole process reads up to ~160 ms on this VM)
    assert _median(tail) <= 50.0 and max(tail) <= 300.0, tail
    assert last - first <= 10.0, (first, last)                     # no upward trend


# ---------------------------------------------------------------- 2. input publisher dies
def test_input_publisher_killed_goes_stale_then_recovers(tmp_path):
    timeout, period = 0.3, 0.25
    stop = tmp_path / "stop"
    node = ft.node(DOMAIN_PUB_DIES, ["--ros-args", "-p", f"input_timeout:={timeout}",
                                     "-p", f"diagnostic_period:={period}"])
    lis = b1 = b2 = None
    try:
        lis = ft.start_script(tmp_path, DOMAIN_PUB_DIES, ft.LISTENER, "listener.py",
                              dict(duration=40, vib=False, stop_file=str(stop)), ready="listening")
        b1 = ft.bench(DOMAIN_PUB_DIES, "--profile", "dwell", "--duration", "60", quiet=False)
        time.sleep(2.5)
        assert b1.alive()
        t_kill = time.monotonic()
        assert b1.kill() == -signal.SIGKILL
        time.sleep(1.5)
        t_restart = time.monotonic()
        b2 = ft.bench(DOMAIN_PUB_DIES, "--profile", "dwell", "--duration", "3", quiet=False)
        t_started = time.monotonic()      # the new bench publishes from about now
        assert b2.proc.wait(timeout=30) == 0, b2.text()
        stop.write_text("")
        out = ft.result(lis)
        assert node.alive()
    finally:
        _cleanup(lis, b1, b2)
        node.stop()
    assert ft.clean_exit(node), node.text()[-3000:]
    diag, risk = out["diag"], out["risk"]

    before = [d for d in diag if t_kill - 1.0 <= d["t"] <= t_kill]
    assert before and all(d["status"][IN_P]["level"] == 0 and d["status"][IN_W]["level"] == 0
                          for d in before)
    assert all(r["level"] == 2 for r in risk if t_kill - 1.0 <= r["t"] <= t_kill)

    def all_stale(d):
        return all(d["status"][k]["level"] == STALE for k in (IN_P, IN_W, RISK))
    stale = [d for d in diag if t_kill < d["t"] < t_restart and all_stale(d)]
    assert stale, [(round(d["t"] - t_kill, 2), {k: d["status"][k]["level"] for k in (IN_P, IN_W, RISK)})
                   for d in diag if d["t"] > t_kill][:10]
    t_stale_diag = stale[0]["t"] - t_kill
    # the last sample left the bench just before t_kill: STALE after input_timeout, reported
    # by the next diagnostics (one period later at most); 0.3 s for delivery and scheduling
    # (this VM holds processes up for 50-150 ms now and then)
    assert t_stale_diag <= timeout + period + 0.3, t_stale_diag
    # and it stays STALE until the publisher returns
    assert all(all_stale(d) for d in diag if t_kill + timeout + period + 0.3 < d["t"] < t_restart)
    assert "no valid sample for" in stale[0]["status"][IN_P]["message"]
    stale_risk = [r for r in risk if t_kill < r["t"] < t_restart and r["level"] == STALE]
    assert stale_risk and not any(r["squeal"] for r in stale_risk)
    t_stale_risk = stale_risk[0]["t"] - t_kill
    assert t_stale_risk <= timeout + 0.3, t_stale_risk       # risk is assessed at 50 Hz
    assert all(r["level"] == STALE for r in risk if t_kill + timeout + 0.3 < r["t"] < t_restart)

    # recovery: the new publisher is discovered and its samples accepted
    back = [d for d in diag if d["t"] > t_restart and not any(
        d["status"][k]["level"] in (2, 3) for k in (IN_P, IN_W, RISK))]
    assert back, "no recovery after the publisher returned"
    # the first diagnostics after the new samples arrive (plus one period for the rate
    # window); when they arrive is DDS discovery's business (a few seconds at worst here)
    def received(d):
        return int(d["status"][IN_P]["values"]["received"])
    n_before = received([d for d in diag if d["t"] <= t_restart][-1])
    seen = next(d["t"] for d in diag if d["t"] > t_restart and received(d) > n_before)
    assert seen - t_started < 5.0, seen - t_started
    t_back = back[0]["t"] - seen
    assert t_back < 2 * period + 0.3, t_back
    assert back[-1]["status"][RISK]["level"] in (0, 1)      # diagnostic level of SQUEAL is WARN
    assert back[-1]["status"][RISK]["message"].startswith("SQUEAL")
    risk_back = [r for r in risk if r["t"] > t_started and r["level"] != STALE]
    assert risk_back and risk_back[-1]["level"] == 2 and risk_back[-1]["squeal"]
    _figures("input publisher killed", stale_after_s_diag=round(t_stale_diag, 3),
             stale_after_s_risk=round(t_stale_risk, 3), recovered_after_restart_s=round(t_back, 3),
             input_timeout_s=timeout, diagnostic_period_s=period)


# ---------------------------------------------------------------- 3. node killed while recording
def test_node_killed_while_recording_restarts_and_bench_is_unaffected(tmp_path):
    from brake_squeal.bag.reader import Bag
    f1, f2 = tmp_path / "killed.mcap", tmp_path / "restarted.mcap"
    flush = 0.2
    n1 = ft.node(DOMAIN_NODE_KILL, ["--record", str(f1), "--ros-args",
                                    "-p", f"record_flush_period:={flush}"])
    n2 = bench = None
    duration = 11.0
    try:
        bench = ft.bench(DOMAIN_NODE_KILL, "--profile", "dwell", "--loop", "--duration",
                         str(duration), quiet=False)
        time.sleep(3.0)
        t_kill_ns = time.time_ns()
        assert n1.kill() == -signal.SIGKILL
        time.sleep(0.5)
        assert bench.alive()
        n2 = ft.node(DOMAIN_NODE_KILL, ["--record", str(f2)])
        assert bench.alive()
        assert bench.proc.wait(timeout=duration + 30) == 0, bench.text()
        time.sleep(0.3)
    finally:
        _cleanup(bench, n1)
        if n2 is not None:
            n2.stop()
    assert ft.clean_exit(n2), n2.text()[-3000:]

    # the rig side: ran to the end at its rate, no error. Samples it skipped are its own CPU
    # starvation (the new node's imports take both cores of a 2-core machine for ~1 s), which
    # it reports as resynchronisations; best-effort publishers never block on a missing reader.
    blog = bench.text()
    done = [line for line in bench.log if "done: " in line]
    assert done, blog
    sent = int(done[0].split("done: ")[1].split()[0])
    skipped = int(done[0].split(", ")[1].split()[0]) if "skipped" in done[0] else 0
    assert sent + skipped == int(duration * 1000) and sent >= 0.7 * duration * 1000, blog
    assert "error" not in blog.lower() and "Traceback" not in blog

    # the killed recording: readable up to the last flush
    i1 = Bag(f1).info()
    c1 = {t.name: t.count for t in i1.topics}
    assert not i1.has_summary
    assert c1["/brake/pressure"] > 1000 and c1["/wheel/speed"] > 1000
    assert c1["/brake_squeal/vibration"] > 1000
    lost_s = (t_kill_ns - i1.end_ns) * 1e-9
    assert lost_s < flush + 0.3, lost_s
    # the restarted node's recording holds the bench's inputs (and is complete)
    counts = ft.final_counts(n2.log)
    i2 = Bag(f2).info()
    c2 = {t.name: t.count for t in i2.topics}
    assert i2.has_summary and c2 == counts["recorded"]
    assert c2["/brake/pressure"] > 2000 and c2["/wheel/speed"] > 2000
    assert c2["/brake_squeal/vibration"] > 2000
    _figures("node killed", lost_before_kill_s=round(lost_s, 3), flush_period_s=flush,
             killed_file_counts=c1, restarted_file_counts=c2, bench_sent=sent)


# ---------------------------------------------------------------- 4. disk full
def test_disk_full_under_the_recorder_keeps_publishing_and_reports_error(tmp_path):
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "-m", "true"], capture_output=True, timeout=30).returncode != 0:
        pytest.skip("no mount namespace (unshare -m) available: needs root or user namespaces")
    small = tmp_path / "small"
    small.mkdir()
    wrap = ["unshare", "-m", "sh", "-c",
            f"mount -t tmpfs -o size=300k tmpfs '{small}' && exec \"$@\"", "sh"]
    r = subprocess.run([*wrap, "true"], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs in a mount namespace: {r.stderr.strip()}")
    node = ft.node(DOMAIN_DISK, ["--record", str(small / "run.mcap"), "--ros-args",
                                 "-p", "diagnostic_period:=0.25", "-p", "record_flush_period:=0.2"],
                   prefix=wrap)
    lis = bench = None
    try:
        lis = ft.start_script(tmp_path, DOMAIN_DISK, ft.LISTENER, "listener.py", dict(duration=10),
                              ready="listening")
        bench = ft.bench(DOMAIN_DISK, "--profile", "dwell", "--duration", "60", quiet=False)
        out = ft.result(lis, timeout=60)
        assert node.alive()
        assert bench.alive()
    finally:
        _cleanup(lis, bench)
        node.stop()
    assert ft.clean_exit(node), node.text()[-3000:]
    diag = out["diag"]
    full = [d for d in diag if d["status"][REC]["level"] == 2]
    assert full, [d["status"][REC] for d in diag[-3:]]
    t_full = full[0]["t"]
    msg = full[0]["status"][REC]["message"]
    assert "recording failed" in msg and ("No space" in msg or "space" in msg.lower()), msg
    assert all(d["status"][REC]["level"] == 2 for d in diag if d["t"] >= t_full)   # stays ERROR
    # after the disk is full the node goes on: vibration at ~1 kHz, risk, healthy integrator
    t_end = max(v[0] for v in out["vib"])
    assert t_end - t_full > 3.0, (t_full, t_end)
    vib_after = [v for v in out["vib"] if v[0] > t_full + 0.5]
    rate = len(vib_after) / (t_end - t_full - 0.5)
    assert rate > 800, rate
    risk_after = [r for r in out["risk"] if r["t"] > t_full + 0.5]
    assert len(risk_after) > 50 and all(r["level"] == 2 for r in risk_after)
    assert out["vib_nonfinite"] == 0
    assert all(d["status"]["brake_squeal_node: integrator"]["level"] == 0 for d in diag)
    counts = ft.final_counts(node.log)
    assert counts["record_error"] and "space" in counts["record_error"].lower()
    _figures("disk full", error=msg, vibration_rate_after_full_hz=round(rate, 1),
             risk_after_full=len(risk_after), recorded_before_full=counts["recorded"])


# ---------------------------------------------------------------- 5. use_sim_time
#: Known bug (engine.py, Engine.integrate_to / InputTrack.check_stamp): a backwards clock jump
#: re-bases the schedule and the inputs' last_accept_ns, but not their last_stamp_ns, so inputs
#: stamped with the (jumped) simulated clock are rejected as stamp_backwards until the clock
#: passes its old maximum: the risk stays STALE for as long as the jump.

@pytest.mark.parametrize("stamps", ["sim", "wall"])
def test_sim_time_pause_and_backwards_jump(tmp_path, stamps):
    """Inputs stamped with the simulated clock (a rig on sim time) or the wall clock."""
    start = 1000.0
    domain = DOMAIN_SIM_TIME if stamps == "sim" else DOMAIN_SIM_TIME_WALL_STAMPS
    node = ft.node(domain, ["--ros-args", "-p", "use_sim_time:=true",
                            "-p", "diagnostic_period:=0.25", "-p", "input_timeout:=0.3"])
    try:
        out = ft.run_script(tmp_path, domain, ft.SIM_CLOCK, "sim_clock.py", dict(
            start_s=start, rate=500, speed=2.5, pressure=1e6, stamp=stamps,
            phases=[dict(kind="run", dur=2.0), dict(kind="pause", dur=1.0),
                    dict(kind="run", dur=0.7), dict(kind="jump", by=5.0),
                    dict(kind="run", dur=2.0)]), timeout=90)
        assert node.alive()
    finally:
        node.stop()
    assert ft.clean_exit(node), node.text()[-3000:]
    assert "Traceback" not in node.text()
    ph = out["phases"]
    run1, pause, run2, jump, run3, end = ph
    tol = 2_000_000     # 2 ms: one output sample, rounding
    vib, risk = out["vib"], out["risk"]
    assert out["nonfinite"] == 0
    assert len(vib) > 2000

    # stamps never run ahead of the clock published so far
    clock_max = max(p["clock"] for p in ph)
    assert all(s <= c + tol for _t, c, s in vib if _t < jump["t"]), "stamp ahead of /clock"
    assert max(s for _t, _c, s in vib) <= clock_max + tol
    # while the clock follows real time the outputs follow it closely
    follow = [c - s for t, c, s in vib if run1["t"] + 0.8 <= t <= pause["t"]]
    assert all(r["level"] == 2 for r in risk if run1["t"] + 0.8 <= r["t"] <= pause["t"])
    # (within max_lag = 0.1 s, plus scheduling on a busy machine: a node that ignored /clock
    # would be off by the 1000 s offset)
    assert follow and max(follow) < 0.25e9, max(follow)
    # paused: nothing beyond the paused clock, and (almost) nothing at all
    paused_clock = pause["clock"]
    in_pause = [(t, s) for t, _c, s in vib if pause["t"] + 0.1 <= t <= run2["t"]]
    assert all(s <= paused_clock + tol for _t, s in in_pause)
    assert len(in_pause) < 50, len(in_pause)
    # after the backwards jump: outputs resume, stamped near the new clock
    after = [(t, c, s) for t, c, s in vib if t >= jump["t"] + 0.5]
    assert len(after) > 500, len(after)
    assert all(abs(c - s) < 0.2e9 for _t, c, s in after), max(abs(c - s) for _t, c, s in after)
    assert all(s < jump["clock"] for _t, _c, s in after)
    # the real-time status counts the jump
    diag_after = [d for d in out["diag"] if d["t"] >= jump["t"] + 0.5]
    assert diag_after, "no diagnostics after the backwards jump"
    jumps = int(diag_after[-1]["status"][RT]["values"]["clock_jumps"])
    assert jumps >= 1
    # risk: squeal while the clock runs, stamps near the clock after the jump
    risk_after = [r for r in risk if r["t"] >= jump["t"] + 0.5]
    assert risk_after and all(abs(r["clock"] - r["stamp"]) < 0.2e9 for r in risk_after)
    late_levels = [r["level"] for r in risk if r["t"] >= jump["t"] + 1.0]
    _figures(f"sim time ({stamps} stamps)", clock_jumps=jumps, vib_in_pause=len(in_pause),
             follow_lag_ms_max=round(max(follow) * 1e-6, 2),
             levels_after_jump=sorted(set(late_levels)),
             input_status_after_jump=diag_after[-1]["status"][IN_P]["message"],
             pressure_rejected_stamp_backwards=diag_after[-1]["status"][IN_P]["values"].get(
                 "rejected.stamp_backwards", "0"))
    # the inputs keep being accepted after the jump: squeal again (2.5 m/s), not STALE
    recovered = bool(late_levels) and all(lv == 2 for lv in late_levels)
    assert recovered, sorted(set(late_levels))


# ---------------------------------------------------------------- 6. CPU contention
#: Three busy processes pinned to the node's CPU, at niceness -5 when we may (root): the node then
#: gets about 1024 / (3 * 3121 + 1024) = 10 % of its core (measured: ~15 % of one core, against
#: ~30 % unloaded), so it falls behind by more than max_lag (0.1 s), skips ahead and counts
#: overruns (measured 19-24 in 5 s). At niceness -10 it is starved outright (GIL hand-offs
#: between its threads stall for up to ~1 s), which tests the scheduler more than the node.
HOG_NICE, HOG_COUNT, HOG_SECONDS = -5, 3, 5.0


def test_cpu_contention_overruns_reported_and_lag_recovers(tmp_path):
    stop = tmp_path / "stop"
    node = ft.node(DOMAIN_CPU, ["--ros-args", "-p", "diagnostic_period:=0.25"])
    lis = bench = None
    hogs = []
    ncpu = os.cpu_count() or 1
    node_cpu = {0}
    try:
        ft.pin_threads(node.pid, node_cpu)
        lis = ft.start_script(tmp_path, DOMAIN_CPU, ft.LISTENER, "listener.py",
                              dict(duration=60, stop_file=str(stop)), ready="listening")
        bench = ft.bench(DOMAIN_CPU, "--profile", "dwell", "--duration", "60", quiet=False)
        for p in (lis, bench):            # driver side off the node's CPU when there is another
            if ncpu > 1:
                ft.pin_threads(p.pid, set(range(1, ncpu)))
        time.sleep(2.5)
        cpu0, m0 = ft.cpu_s(node.pid), time.monotonic()
        t_busy = time.monotonic()
        hogs = [ft.start_hog(node_cpu, HOG_NICE) for _ in range(HOG_COUNT)]
        time.sleep(HOG_SECONDS)
        for h, _nice in hogs:
            h.kill()
            h.wait()
        t_free = time.monotonic()
        cpu1 = ft.cpu_s(node.pid)
        time.sleep(4.5)
        stop.write_text("")
        out = ft.result(lis)
        assert node.alive()
    finally:
        for h, _nice in hogs:
            if h.poll() is None:
                h.kill()
                h.wait()
        _cleanup(lis, bench)
        node.stop()
    assert ft.clean_exit(node), node.text()[-3000:]
    boosted = all(nice == HOG_NICE for _h, nice in hogs)
    rt = [(d["t"], d["status"][RT]) for d in out["diag"]]
    assert rt and all("overruns" in s["values"] and "lag [ms]" in s["values"] for _t, s in rt)
    lag = [(t, float(s["values"]["lag [ms]"])) for t, s in rt]
    base = [x for t, x in lag if t_busy - 2.0 <= t < t_busy]
    busy = [x for t, x in lag if t_busy <= t < t_free]
    after = [(t, x) for t, x in lag if t >= t_free]
    assert base and busy and after, (len(lag), t_busy, t_free, lag[:3])
    ov = [(t, int(s["values"]["overruns"])) for t, s in rt]
    ov_before = max([n for t, n in ov if t < t_busy], default=0)
    ov_end = ov[-1][1]
    # the node keeps publishing under contention (slower: it skips ahead)
    vib_busy = [v for v in out["vib"] if t_busy + 0.5 <= v[0] < t_free]
    vib_rate = len(vib_busy) / (t_free - t_busy - 0.5)
    assert vib_rate > 50, vib_rate
    assert sum(1 for r in out["risk"] if t_busy <= r["t"] < t_free) > 10
    assert out["vib_nonfinite"] == 0 and all(r["finite"] for r in out["risk"])
    if boosted:
        # starved for longer than max_lag: it skipped ahead and says so
        assert ov_end > ov_before, (ov_before, ov_end)
        assert any(s["level"] == 1 and "overrun" in s["message"] for t, s in rt
                   if t_busy <= t < t_free + 1.0)
    # lag never unbounded (the node skips ahead past max_lag = 0.1 s) ...
    assert max(x for _t, x in lag) < 1000.0
    # ... and back below 20 ms once free (median over 1 s windows: single samples show
    # scheduling spikes of tens of ms on a loaded machine), staying bounded afterwards
    def window_median(t):
        return _median([x for tt, x in after if t <= tt < t + 1.0])
    good = [t for t, _x in after if t <= after[-1][0] - 1.0 and window_median(t) <= 20.0]
    assert good, after
    t_rec = good[0] - t_free
    assert t_rec < 3.0, (t_rec, after)
    settled = [x for t, x in after if t >= good[0] + 1.0]   # after the first good window
    assert _median(settled) <= 20.0 and max(settled) <= 300.0, settled
    _figures("cpu contention", hogs_nice=[n for _h, n in hogs], pinned_cpu=sorted(node_cpu),
             lag_ms_before_median=round(_median(base), 2),
             lag_ms_busy_max=round(max(busy), 2), lag_ms_busy_median=round(_median(busy), 2),
             lag_ms_after_max=round(max(settled), 2), lag_ms_after_median=round(_median(settled), 2),
             recovered_after_s=round(t_rec, 2), overruns_before=ov_before, overruns_end=ov_end,
             vibration_rate_busy_hz=round(vib_rate, 1),
             node_cpu_percent_busy=round(100 * (cpu1 - cpu0) / (t_free - m0), 1),
             node_cpu_reported=[round(float(s["values"]["process_cpu [% of one core]"]), 1)
                                for t, s in rt if t_busy - 1 <= t < t_free + 1])


# ---------------------------------------------------------------- 7. namespaces
def test_several_nodes_in_namespaces_on_one_domain(tmp_path):
    # 2 nodes + 2 benches + 1 listener = 5 participants, far below the LOCALHOST limit of
    # ~31 participants per domain (see the module docstring)
    prof = tmp_path / "fast.csv"
    prof.write_text("time,speed,pressure\n0,3.5,1.0e6\n10,3.5,1.0e6\n")
    nodes, benches, lis = [], [], None
    try:
        for ns in ("/fl", "/fr"):
            nodes.append(ft.node(DOMAIN_NS, ["--ros-args", "-r", f"__ns:={ns}"]))
        lis = ft.start_script(tmp_path, DOMAIN_NS, ft.LISTENER, "listener.py",
                              dict(duration=7, ns=["/fl", "/fr"], vib=False, diag=False),
                              ready="listening")
        for ns, profile in (("/fl", "dwell"), ("/fr", str(prof))):
            benches.append(ft.bench(DOMAIN_NS, "--profile", profile, "--duration", "6",
                                    "--ros-args", "-r", f"__ns:={ns}"))
        out = ft.result(lis)
        for b in benches:
            assert b.proc.wait(timeout=30) == 0, b.text()
    finally:
        _cleanup(lis, *benches)
        for n in nodes:
            n.stop()
    assert len(nodes) == 2 and all(ft.clean_exit(n) for n in nodes), [n.text()[-2000:] for n in nodes]
    for n, ns in zip(nodes, ("/fl", "/fr")):
        assert f"inputs {ns}/brake/pressure, {ns}/wheel/speed" in n.text()
    risk = out["risk"]
    t_last = max(r["t"] for r in risk)
    summary = {}
    for ns, squeal, v in (("/fl", True, 2.5), ("/fr", False, 3.5)):
        rs = [r for r in risk if r["ns"] == ns and r["level"] != STALE]
        assert len(rs) > 100, (ns, len(rs))
        late = [r for r in rs if r["t"] > rs[0]["t"] + 1.0 and r["t"] < t_last - 1.0]
        assert late and all(r["squeal"] is squeal and r["v"] == pytest.approx(v) for r in late), \
            (ns, late[:3])
        assert all(r["finite"] for r in rs)
        summary[ns] = dict(n=len(rs), squeal=late[-1]["squeal"], speed=late[-1]["v"],
                           growth=round(late[-1]["g"], 2))
    _figures("namespaces", **summary)

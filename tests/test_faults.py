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
import rostools  # noqa: E402

DOMAIN_SOAK, DOMAIN_PUB_DIES, DOMAIN_NODE_KILL, DOMAIN_DISK = 201, 202, 203, 204
DOMAIN_SIM_TIME, DOMAIN_CPU, DOMAIN_NS, DOMAIN_SOAK_SLOW = 205, 206, 207, 208
DOMAIN_SIM_TIME_WALL_STAMPS = 209

RT = "brake_squeal_node: real-time"
RISK = "brake_squeal_node: squeal risk"
IN_P = "brake_squeal_node: input /brake/pressure"
IN_W = "brake_squeal_node: input /wheel/speed"
REC = "brake_squeal_node: recorder"
STALE = 3
TICK, MAX_LAG = 0.002, 0.1      # the node's defaults: block_period, max_lag [s]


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
    probe = rostools.machine_probe()
    t_node = time.monotonic()
    node = ft.node(domain, ["--record", str(f)])
    bench = None
    try:
        t_start_ns, t_start = time.time_ns(), time.monotonic()
        bench = ft.bench(domain, "--profile", "dwell", "--loop", "--duration", str(duration),
                         quiet=False)
        time.sleep(5.0)
        rss0, cpu0, mono0 = ft.rss_mb(node.pid), ft.cpu_s(node.pid), time.monotonic()
        bench.proc.wait(timeout=duration + 60)
        t_end_ns, t_end = time.time_ns(), time.monotonic()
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
    # the node takes every input but those that overflowed its 200-deep input queues (0.2 s
    # at 1 kHz) while the machine held it up for longer than that
    lost_max = 0.02 * sent + 1000 * probe.held_s(t_start, t_end, over=0.2)
    for topic in ("/brake/pressure", "/wheel/speed"):
        assert counts["recorded"][topic] == counts["inputs_received"][topic]
        assert counts["inputs_received"][topic] >= sent - lost_max, (topic, sent, lost_max, counts)
    assert in_file["/brake_squeal/vibration"] == counts["states_published"]
    assert in_file["/brake_squeal/risk"] == counts["risks_published"]
    # one state per ms of integrated time; skipped time (overruns, a starved machine) has none
    assert counts["states_published"] == pytest.approx(1000 * counts["integrated_s"],
                                                       abs=2 + counts["overruns"])
    # the node's clock covered the run, and it kept up on average: it skipped ahead only
    # for the time the machine held it up (this VM stalls processes for 50-150 ms now and
    # then; a node that cannot keep up loses far more), 2 % more allowed
    held = probe.held_s(t_node, t_end, over=0.02)
    assert counts["integrated_s"] + counts["skipped_s"] >= duration
    assert counts["skipped_s"] <= 0.02 * duration + held, (counts["skipped_s"], held)

    # no lag growth: lag of the recorded real-time status while the inputs flowed
    series = [(t, lag, ov, cpu) for t, lag, ov, cpu in ft.lag_series(f)
              if t_start_ns * 1e-9 + 5.0 <= t <= t_end_ns * 1e-9]
    # one status a second (the default diagnostic_period), but for the machine's hold-ups
    span = (t_end_ns - t_start_ns) * 1e-9 - 5.0
    assert len(series) >= 0.95 * (span - probe.held_s(t_start + 5.0, t_end, over=0.1)) - 2, \
        (len(series), span)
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
    # single spikes of tens of ms; past max_lag (100 ms) the node skips ahead at its next tick,
    # and a sample taken during a stall of the whole process reads more by that stall (up to
    # ~160 ms on this VM): bounded by the machine's largest hold-up over those samples
    t_tail = t_end - (t_end_ns * 1e-9 - series[-len(tail)][0])      # as time.monotonic()
    tail_max = 1e3 * (MAX_LAG + TICK + rostools.slack(t_tail - 1.0, t_end, hops=1))
    assert _median(tail) <= 0.5 * 1e3 * MAX_LAG and max(tail) <= tail_max, (tail, tail_max)
    # no upward trend: the median lag of the last third no more than 10 ms above the first's
    # (and above the machine's median wake-up lateness then, which the lag samples contain)
    machine = 1e3 * probe.percentile(50, t_end - (t_end - t_start - 5.0) / 3, t_end)
    assert last - first <= 10.0 + machine, (first, last, machine)


# ---------------------------------------------------------------- 2. input publisher dies
class PublisherDies:
    """The scenario "an input publisher is killed and comes back", run once, as a timeline.

    Phases (monotonic times [s] of this process): the node is fed by bench 1 from
    ``t_live`` (its first assessment of the bench's inputs) to ``t_kill`` (SIGKILL); its
    last sample ``(t_last, st_last)``; bench 2 starts at ``t_restart`` and ends at
    ``t_b2_done``. ``diag`` and ``risk`` are what a listener received (``t`` receive time,
    ``stamp`` the node's header stamp [ns]). The phase events the tests check are found
    here once: ``stale`` / ``stale_risk`` (the first STALE diagnostics and risk after the
    last sample), ``seen`` (the first diagnostics that counted a new sample, its window
    opened by ``prev``), ``back`` / ``risk_back`` (the recovery).
    """

    timeout, period = 0.3, 0.25

    def __init__(self, tmp_path):
        stop = tmp_path / "stop"
        self.probe = rostools.machine_probe()
        node = ft.node(DOMAIN_PUB_DIES, ["--ros-args", "-p", f"input_timeout:={self.timeout}",
                                         "-p", f"diagnostic_period:={self.period}"])
        lis = b1 = b2 = None
        try:
            lis = ft.listener(DOMAIN_PUB_DIES, duration=90, vib=False, inputs=True,
                              stop_file=str(stop))
            # each bench starts once the node and the listener both take its inputs (a CI run
            # saw the second bench's 3 s pass before the listener matched it: no new sample)
            matched = ("--min-subscribers", "2", "--wait", "20")
            b1 = ft.bench(DOMAIN_PUB_DIES, "--profile", "dwell", "--duration", "60", *matched,
                          quiet=False)
            # the node may be matched to the bench seconds after the bench to the node: wait
            # for the node's first assessment of the bench's inputs, then 1.5 s as normal
            assert lis.wait_for("live", 30.0), lis.text()
            self.t_live = time.monotonic()
            time.sleep(1.5)
            assert b1.alive()
            self.t_kill = time.monotonic()
            assert b1.kill() == -signal.SIGKILL
            time.sleep(1.5)
            self.t_restart = time.monotonic()
            b2 = ft.bench(DOMAIN_PUB_DIES, "--profile", "dwell", "--duration", "3", *matched,
                          quiet=False)
            assert b2.proc.wait(timeout=30) == 0, b2.text()
            self.t_b2_done = time.monotonic()
            time.sleep(0.2)
            stop.write_text("")
            out = ft.result(lis)
            assert node.alive()
        finally:
            _cleanup(lis, b1, b2)
            node.stop()
        assert ft.clean_exit(node), node.text()[-3000:]
        self.diag, self.risk = out["diag"], out["risk"]
        self.wall = time.time() - time.monotonic()   # header stamps [ns, wall] -> monotonic
        inputs = sorted((t, st) for samples in out["inputs"].values() for t, st in samples)
        old = [x for x in inputs if x[0] < self.t_restart]
        new = [x for x in inputs if x[0] >= self.t_restart]
        assert old and new, (len(old), len(new))
        (self.t_last, self.st_last), (self.t_first, _) = old[-1], new[0]
        self._find_events()

    def _find_events(self):
        diag, risk = self.diag, self.risk
        self.stale = [d for d in diag if self.t_last < d["t"] < self.t_restart and self.all_stale(d)]
        self.stale_risk = [r for r in risk if self.t_last < r["t"] < self.t_restart
                           and r["level"] == STALE]
        self.n_before = self.received([d for d in diag if d["t"] <= self.t_restart][-1])
        self.seen = next((d for d in diag if d["t"] > self.t_restart
                          and self.received(d) > self.n_before), None)
        self.prev = ([d for d in diag if d["stamp"] < self.seen["stamp"]][-1]
                     if self.seen is not None else None)
        self.back = [d for d in diag if d["t"] > self.t_restart and not any(
            d["status"][k]["level"] in (2, 3) for k in (IN_P, IN_W, RISK))]
        self.risk_back = [r for r in risk if r["t"] > self.t_restart and r["level"] != STALE]

    # -------------------------------------------------------- reading the timeline
    def mono(self, stamp_ns):
        """A header stamp [ns, wall clock] as ``time.monotonic()`` [s]."""
        return stamp_ns * 1e-9 - self.wall

    def held(self, t0, t1):
        """The machine's hold-ups in [t0, t1]: the probe, and the node's 50 Hz risk stream
        and its diagnostics as the listener received them."""
        return rostools.held_up(t0, t1, [([r["t"] for r in self.risk], 0.02),
                                         ([d["t"] for d in self.diag], self.period)])

    @staticmethod
    def levels(d):
        return {k.rsplit(" ", 1)[-1]: d["status"][k]["level"] for k in (IN_P, IN_W, RISK)}

    @staticmethod
    def all_stale(d):
        return all(d["status"][k]["level"] == STALE for k in (IN_P, IN_W, RISK))

    @staticmethod
    def received(d):
        return int(d["status"][IN_P]["values"]["received"])

    def timeline(self, t_from):
        """The diagnostics around ``t_from`` (failure messages)."""
        return [(round(d["t"] - t_from, 3), round(self.mono(d["stamp"]) - t_from, 3), self.levels(d),
                 d["status"][IN_P]["values"].get("age [s]"),
                 d["status"][IN_P]["values"].get("received"))
                for d in self.diag if d["t"] > t_from - 0.6][:14]


@pytest.fixture(scope="module")
def publisher_dies(tmp_path_factory):
    return PublisherDies(tmp_path_factory.mktemp("publisher_dies"))


def test_publisher_dies_last_sample_is_the_killed_benchs(publisher_dies):
    s = publisher_dies
    assert s.mono(s.st_last) <= s.t_kill + rostools.slack(s.t_kill - 0.1, s.t_kill + 0.1, hops=1)


def test_publisher_dies_fed_phase_inputs_ok_and_squealing(publisher_dies):
    """Inputs OK from the first full diagnostics window after the node's first assessment
    on, squeal at every assessment until the kill."""
    s = publisher_dies
    before = [d for d in s.diag if s.t_live + 2 * s.period <= d["t"] <= s.t_kill]
    assert before and all(d["status"][IN_P]["level"] == 0 and d["status"][IN_W]["level"] == 0
                          for d in before), s.timeline(s.t_live)
    assert all(r["level"] == 2 for r in s.risk if s.t_live <= r["t"] <= s.t_kill)


def test_publisher_dies_goes_stale_after_input_timeout_never_before(publisher_dies):
    """In the node's own time (its header stamps): STALE input_timeout after the last sample
    was published - never before (the node accepted it after its stamp: exact for the risk,
    which is stamped when assessed; the diagnostics' stamp precedes the age check by the
    time to build them) - at the next risk assessment (50 Hz) and at the next diagnostics
    (one period) after it; later only by the machine's hold-ups of the node (the sample's
    delivery, its tick or timer: two hops). A STALE risk never squeals."""
    s = publisher_dies
    assert s.stale, s.timeline(s.t_last)
    assert s.stale_risk and not any(r["squeal"] for r in s.stale_risk)
    assert "no valid sample for" in s.stale[0]["status"][IN_P]["message"]
    d_risk = (s.stale_risk[0]["stamp"] - s.st_last) * 1e-9
    d_diag = (s.stale[0]["stamp"] - s.st_last) * 1e-9
    # the machine's hold-ups (the probe) and the node's own (a gap in its 50 Hz assessments,
    # in its stamps: seen once under a busy core, 0.7 s right after the kill; a node that
    # assessed on time but not STALE leaves no gap and still fails)
    own = [([s.mono(r["stamp"]) for r in s.risk], 0.02)]
    node_slack = rostools.slack(s.mono(s.st_last) - 0.1, s.mono(s.stale[0]["stamp"]), hops=2,
                                streams=own)
    assert s.timeout <= d_risk <= s.timeout + 0.02 + TICK + node_slack, \
        (d_risk, node_slack, s.timeline(s.t_last))
    t_diag = s.mono(s.stale[0]["stamp"])
    build = 0.005 + rostools.held_up(t_diag - 0.1, t_diag + 0.1)
    assert s.timeout - build <= d_diag <= s.timeout + s.period + node_slack, \
        (d_diag, build, node_slack, s.timeline(s.t_last))
    _figures("input publisher killed: stale", stale_after_s_diag=round(s.stale[0]["t"] - s.t_last, 3),
             stale_after_s_risk=round(s.stale_risk[0]["t"] - s.t_last, 3),
             stale_node_s_risk=round(d_risk, 3), stale_node_s_diag=round(d_diag, 3),
             node_slack_s=round(node_slack, 3), input_timeout_s=s.timeout,
             diagnostic_period_s=s.period, machine=s.probe.summary(s.t_kill - 1.0, s.t_b2_done))


def test_publisher_dies_listener_gets_the_stale_reports_at_once(publisher_dies):
    """The listener got the first STALE risk and diagnostics as soon as the machine let it
    (one hop)."""
    s = publisher_dies
    assert s.stale and s.stale_risk, s.timeline(s.t_last)
    for m in (s.stale_risk[0], s.stale[0]):
        late = m["t"] - s.mono(m["stamp"])
        assert late <= rostools.BASE_S + s.held(s.mono(m["stamp"]) - 0.1, m["t"]), \
            (late, s.timeline(s.t_last))


def test_publisher_dies_stays_stale_until_new_samples_are_counted(publisher_dies):
    """The new publisher's samples reach the node when DDS has matched them (the node counts
    them; it may be matched later or earlier than the listener): STALE until the first
    diagnostics that counted one (``seen``), the risk until that window opened."""
    s = publisher_dies
    assert s.stale and s.stale_risk and s.seen is not None, s.timeline(s.t_restart)
    assert all(s.all_stale(d) for d in s.diag
               if s.stale[0]["t"] <= d["t"] and d["stamp"] < s.seen["stamp"]), s.timeline(s.t_last)
    assert all(r["level"] == STALE for r in s.risk
               if s.stale_risk[0]["t"] <= r["t"] and r["stamp"] < s.prev["stamp"]), s.timeline(s.t_first)


def test_publisher_dies_diagnostics_recover_within_the_rate_window(publisher_dies):
    """Recovery only once the node counted new samples, then within the rate window (up to
    two periods), while the new bench still publishes; the risk status is SQUEAL again."""
    s = publisher_dies
    assert s.back, "no recovery after the publisher returned: " + repr(s.timeline(s.t_restart))
    assert s.seen is not None and s.received(s.back[0]) > s.n_before, s.timeline(s.t_first)
    t_back = (s.back[0]["stamp"] - s.seen["stamp"]) * 1e-9
    hi_back = 2 * s.period + rostools.slack(s.mono(s.seen["stamp"]) - s.period, s.back[0]["t"], hops=2)
    assert t_back <= hi_back, (t_back, hi_back, s.timeline(s.t_first))
    assert s.mono(s.back[0]["stamp"]) <= s.t_b2_done + s.period + rostools.slack(
        s.t_b2_done - 0.5, s.t_b2_done, hops=2)
    assert s.back[-1]["status"][RISK]["level"] in (0, 1)      # diagnostic level of SQUEAL is WARN
    assert s.back[-1]["status"][RISK]["message"].startswith("SQUEAL")
    _figures("input publisher killed: recovery", recovered_after_first_count_s=round(t_back, 3),
             bound_s_recovery=round(hi_back, 3),
             node_matched_new_bench_after_listener_s=round(s.mono(s.seen["stamp"]) - s.t_first, 3))


def test_publisher_dies_risk_recovers_at_the_first_new_sample(publisher_dies):
    """The risk recovers at the first new sample the node takes (a tick): not before the
    diagnostics window in which the node counted it began, not after a tick past its end."""
    s = publisher_dies
    assert s.seen is not None, s.timeline(s.t_restart)
    assert s.risk_back and s.risk_back[-1]["level"] == 2 and s.risk_back[-1]["squeal"]
    first = s.risk_back[0]
    assert s.prev["stamp"] <= first["stamp"], (s.timeline(s.t_first), first)
    assert first["stamp"] <= s.seen["stamp"] + 1e9 * (TICK + rostools.slack(
        s.mono(s.prev["stamp"]), s.mono(s.seen["stamp"]) + 0.1, hops=1)), (s.timeline(s.t_first), first)


# ---------------------------------------------------------------- 3. node killed while recording
def test_node_killed_while_recording_restarts_and_bench_is_unaffected(tmp_path):
    from brake_squeal.bag.reader import Bag
    f1, f2 = tmp_path / "killed.mcap", tmp_path / "restarted.mcap"
    flush = 0.2
    probe = rostools.machine_probe()
    psi0 = rostools.cpu_pressure_s()
    n1 = ft.node(DOMAIN_NODE_KILL, ["--record", str(f1), "--ros-args",
                                    "-p", f"record_flush_period:={flush}"])
    n2 = bench = None
    duration = 11.0
    try:
        t_bench = time.monotonic()
        bench = ft.bench(DOMAIN_NODE_KILL, "--profile", "dwell", "--loop", "--duration",
                         str(duration), quiet=False)
        time.sleep(3.0)
        t_kill_ns, t_kill = time.time_ns(), time.monotonic()
        assert n1.kill() == -signal.SIGKILL
        time.sleep(0.5)
        assert bench.alive()
        n2 = ft.node(DOMAIN_NODE_KILL, ["--record", str(f2)])
        assert bench.alive()
        assert bench.proc.wait(timeout=duration + 30) == 0, bench.text()
        t_done, psi1 = time.monotonic(), rostools.cpu_pressure_s()
        time.sleep(0.3)
    finally:
        _cleanup(bench, n1)
        if n2 is not None:
            n2.stop()
    assert ft.clean_exit(n2), n2.text()[-3000:]

    # the rig side: ran to the end at its rate, no error. Samples it skipped are its own CPU
    # starvation (the new node's imports take both cores of a 2-core machine for ~1 s), which
    # it reports as resynchronisations; best-effort publishers never block on a missing reader.
    # It skips only while it was kept waiting for a CPU: no more than the machine's CPU
    # pressure ("some" of /proc/pressure/cpu: time in which a task waited) plus the probe's
    # stalls (a VM's, which the guest does not count), 2 % more allowed.
    blog = bench.text()
    done = [line for line in bench.log if "done: " in line]
    assert done, blog
    sent = int(done[0].split("done: ")[1].split()[0])
    skipped = int(done[0].split(", ")[1].split()[0]) if "skipped" in done[0] else 0
    waited = (psi1 - psi0 if psi0 is not None and psi1 is not None else duration) \
        + probe.held_s(t_bench, t_done, over=0.05)
    assert sent + skipped == int(duration * 1000), blog
    assert skipped <= 1000 * (0.02 * duration + waited), (skipped, waited, blog)
    assert "error" not in blog.lower() and "Traceback" not in blog

    # the killed recording: readable up to the last flush
    i1 = Bag(f1).info()
    c1 = {t.name: t.count for t in i1.topics}
    assert not i1.has_summary
    assert c1["/brake/pressure"] > 1000 and c1["/wheel/speed"] > 1000
    assert c1["/brake_squeal/vibration"] > 1000
    # lost: what came since the last flush before the kill, a flush period but for the
    # hold-ups of the flush timer, the write and the kill
    lost_s = (t_kill_ns - i1.end_ns) * 1e-9
    lost_max = flush + rostools.slack(t_kill - flush - 0.5, t_kill, hops=3)
    assert lost_s <= lost_max, (lost_s, lost_max, probe.summary(t_kill - flush - 0.5, t_kill))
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
    rostools.machine_probe()
    node = ft.node(DOMAIN_DISK, ["--record", str(small / "run.mcap"), "--ros-args",
                                 "-p", "diagnostic_period:=0.25", "-p", "record_flush_period:=0.2"],
                   prefix=wrap)
    lis = bench = None
    try:
        lis = ft.listener(DOMAIN_DISK, duration=10)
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
    span = t_end - t_full - 0.5
    rate = len(vib_after) / span
    # ~1 kHz but for the time the machine held the node up (2 % for delivery)
    held = rostools.machine_probe().held_s(t_full + 0.5, t_end, over=0.02)
    assert rate >= 0.98 * 1000 * (1 - held / span), (rate, held, span)
    risk_after = [r for r in out["risk"] if r["t"] > t_full + 0.5]
    assert len(risk_after) >= 0.9 * 50 * (span - held), (len(risk_after), held, span)
    assert all(r["level"] == 2 for r in risk_after), [r for r in risk_after if r["level"] != 2][:3]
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
def test_sim_time_pause_and_backwards_jump(stamps):
    """Inputs stamped with the simulated clock (a rig on sim time) or the wall clock."""
    start = 1000.0
    domain = DOMAIN_SIM_TIME if stamps == "sim" else DOMAIN_SIM_TIME_WALL_STAMPS
    rate = 500
    probe = rostools.machine_probe()
    node = ft.node(domain, ["--ros-args", "-p", "use_sim_time:=true",
                            "-p", "diagnostic_period:=0.25", "-p", "input_timeout:=0.3"])
    try:
        out = ft.sim_clock(domain, start_s=start, rate=rate, speed=2.5, pressure=1e6, stamp=stamps,
                           phases=[dict(kind="run", dur=2.0), dict(kind="pause", dur=1.0),
                                   dict(kind="run", dur=0.7), dict(kind="jump", by=5.0),
                                   dict(kind="run", dur=2.0)])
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
    # driver times (s since its start) -> time.monotonic(), for the probe
    t0 = out["t0"]

    def held(a, b):
        return rostools.held_up(t0 + a, t0 + b)

    def near_clock(a, b):
        """How far behind the driver's clock an output may be stamped when it is received in
        [a, b] [ns]: the node's lag (<= max_lag), a tick, a clock period, and the hold-ups of
        /clock's delivery to the node, of the output's to the driver and of the driver."""
        return 1e9 * (0.1 + 0.002 + 1.0 / rate + rostools.slack(t0 + a, t0 + b, hops=3))
    running = 2.0 + 0.7 + 2.0                            # s of the clock running
    assert len(vib) >= 0.5 * 1000 * (running - probe.held_s(t0, t0 + end["t"], over=0.02)), len(vib)

    # stamps never run ahead of the clock published so far
    clock_max = max(p["clock"] for p in ph)
    assert all(s <= c + tol for _t, c, s in vib if _t < jump["t"]), "stamp ahead of /clock"
    assert max(s for _t, _c, s in vib) <= clock_max + tol
    # while the clock follows real time the outputs follow it closely: from the first
    # assessed risk on (the node must have discovered the driver), squeal until the pause
    live = [r for r in risk if r["level"] != STALE and r["t"] < pause["t"]]
    assert live and live[0]["t"] < pause["t"] - 0.5, risk[:5]
    t_live = max(live[0]["t"], run1["t"] + 0.8)
    assert all(r["level"] == 2 for r in risk if t_live <= r["t"] <= pause["t"])
    follow = [c - s for t, c, s in vib if t_live <= t <= pause["t"]]
    # (a node that ignored /clock would be off by the 1000 s offset)
    assert follow and max(follow) <= near_clock(t_live, pause["t"]), \
        (max(follow), near_clock(t_live, pause["t"]))
    # paused: nothing beyond the paused clock, and (almost) nothing at all: what was in
    # flight (the node's lag, up to 50 ms allowed) and what the machine's hold-ups delayed
    paused_clock = pause["clock"]
    in_pause = [(t, s) for t, _c, s in vib if pause["t"] + 0.1 <= t <= run2["t"]]
    assert all(s <= paused_clock + tol for _t, s in in_pause)
    in_flight = 50 + 1000 * 2 * held(pause["t"] - 0.2, pause["t"] + 0.5)
    assert len(in_pause) <= in_flight, (len(in_pause), in_flight)
    # after the backwards jump: outputs resume (after the node re-based, 0.5 s, and the
    # machine's hold-ups then), stamped near the new clock
    settle = 0.5 + 2 * held(jump["t"] - 0.1, jump["t"] + 1.5)
    after = [(t, c, s) for t, c, s in vib if t >= jump["t"] + settle]
    span = end["t"] - jump["t"] - settle
    assert len(after) >= 0.5 * 1000 * (span - probe.held_s(t0 + jump["t"], t0 + end["t"], over=0.02)), \
        (len(after), span)
    bound = near_clock(jump["t"], end["t"] + 0.3)
    assert all(abs(c - s) <= bound for _t, c, s in after), (max(abs(c - s) for _t, c, s in after), bound)
    assert all(s < jump["clock"] for _t, _c, s in after)
    # the real-time status counts the jump
    diag_after = [d for d in out["diag"] if d["t"] >= jump["t"] + settle]
    assert diag_after, "no diagnostics after the backwards jump"
    jumps = int(diag_after[-1]["status"][RT]["values"]["clock_jumps"])
    assert jumps >= 1
    # risk: squeal while the clock runs, stamps near the clock after the jump
    risk_after = [r for r in risk if r["t"] >= jump["t"] + settle]
    assert risk_after and all(abs(r["clock"] - r["stamp"]) <= bound for r in risk_after)
    late_levels = [r["level"] for r in risk if r["t"] >= jump["t"] + 0.5 + settle]
    _figures(f"sim time ({stamps} stamps)", clock_jumps=jumps, vib_in_pause=len(in_pause),
             follow_lag_ms_max=round(max(follow) * 1e-6, 2),
             follow_bound_ms=round(near_clock(t_live, pause["t"]) * 1e-6, 2),
             settle_after_jump_s=round(settle, 3),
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
    period = 0.25
    probe = rostools.machine_probe()
    node = ft.node(DOMAIN_CPU, ["--ros-args", "-p", f"diagnostic_period:={period}"])
    lis = bench = None
    hogs = []
    ncpu = os.cpu_count() or 1
    node_cpu = {0}
    try:
        ft.pin_threads(node.pid, node_cpu)
        lis = ft.listener(DOMAIN_CPU, duration=60, stop_file=str(stop))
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
    # Starved for longer than max_lag, the node skips ahead and says so. Whether the hogs
    # starve it that long is the scheduler's choice (a thread that sleeps 2 ms between ticks
    # gets a sleeper's credit), so the evidence is the node's own output: one VibrationState
    # per ms of integrated time, so the states missing between the hogs' start and 2 s after
    # they stop (the lag is small again by then) are the simulated time skipped. More than
    # max_lag of it, beyond what the listener's delivery at the two window edges can shift,
    # must show as counted overruns and a WARN.
    t_settled = t_free + 2.0
    published = sum(1 for v in out["vib"] if t_busy <= v[0] < t_settled)
    missing_s = (t_settled - t_busy) - published / 1000.0
    edges = (rostools.slack(t_busy - 0.2, t_busy + 0.2, hops=1)
             + rostools.slack(t_settled - 0.2, t_settled + 0.2, hops=1))
    if missing_s > MAX_LAG + edges:
        assert ov_end > ov_before, (ov_before, ov_end, missing_s, edges)
        assert any(s["level"] == 1 and "overrun" in s["message"] for t, s in rt
                   if t_busy <= t < t_free + 1.0)
    if ov_end > ov_before:   # and an overrun is counted only when (> max_lag - a block) was skipped
        assert missing_s > MAX_LAG - TICK - edges, (ov_before, ov_end, missing_s, edges)
    # lag never unbounded: the node skips ahead past max_lag (0.1 s); a status sampled while
    # the whole node was held up reads more by that hold-up (what the probe saw on a CPU)
    # or as the node's own outputs show it: its longest silence in the vibration stream
    # (the listener runs on another CPU), as ``streams`` of held_up
    t_first, t_last = rt[0][0], rt[-1][0]
    vib_stream = [([v[0] for v in out["vib"]], 0.001)]
    lag_max = 1e3 * (MAX_LAG + TICK + rostools.slack(t_first, t_last, hops=1, streams=vib_stream))
    assert max(x for _t, x in lag) <= lag_max, (max(x for _t, x in lag), lag_max,
                                                probe.summary(t_first, t_last))

    # ... and back to a small lag once free (median over 1 s windows: single samples show the
    # machine's scheduling spikes), staying bounded afterwards. Small: 20 ms, more by twice
    # the machine's median wake-up lateness in that second.
    def small(t):
        return 20.0 + 2e3 * probe.percentile(50, t, t + 1.0)

    def window_median(t):
        return _median([x for tt, x in after if t <= tt < t + 1.0])
    good = [t for t, _x in after if t <= after[-1][0] - 1.0 and window_median(t) <= small(t)]
    assert good, after
    t_rec = good[0] - t_free
    # at the diagnostics after the first that the node built unhindered (two periods at most)
    rec_max = 2 * period + rostools.slack(t_free, good[0], hops=2)
    assert t_rec <= rec_max, (t_rec, rec_max, after[:12])
    settled = [(t, x) for t, x in after if t >= good[0] + 1.0]   # after the first good window
    t_s = settled[0][0] if settled else t_last
    settled_max = 1e3 * (MAX_LAG + TICK + rostools.slack(t_s, t_last, hops=1, streams=vib_stream))
    assert settled and _median([x for _t, x in settled]) <= small(t_s), settled
    assert max(x for _t, x in settled) <= settled_max, (settled, settled_max)
    settled = [x for _t, x in settled]
    _figures("cpu contention", hogs_nice=[n for _h, n in hogs], boosted=boosted,
             pinned_cpu=sorted(node_cpu), skipped_s_from_stream=round(missing_s, 3),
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
    prof.write_text("time,speed,pressure\n0,3.5,1.0e6\n12,3.5,1.0e6\n")
    nodes, benches, lis = [], [], None
    try:
        for ns in ("/fl", "/fr"):
            nodes.append(ft.node(DOMAIN_NS, ["--ros-args", "-r", f"__ns:={ns}"]))
        # the benches run long enough that both fall inside the listener's window with more
        # than the 2 s checked below even when their start-up and discovery are slow (a busy
        # core: ~2-3 s each)
        lis = ft.listener(DOMAIN_NS, duration=10, ns=["/fl", "/fr"], vib=False, diag=False)
        for ns, profile in (("/fl", "dwell"), ("/fr", str(prof))):
            benches.append(ft.bench(DOMAIN_NS, "--profile", profile, "--duration", "9",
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
    summary = {}
    for ns, squeal, v in (("/fl", True, 2.5), ("/fr", False, 3.5)):
        # each node assesses its own inputs only (constant profiles: every assessment alike)
        rs = [r for r in risk if r["ns"] == ns and r["level"] != STALE]
        assert rs and all(r["squeal"] is squeal and r["v"] == pytest.approx(v) for r in rs), \
            (ns, rs[:3])
        assert all(r["finite"] for r in rs)
        # at 50 Hz while its bench ran, but for the time the machine held the node up
        span = rs[-1]["t"] - rs[0]["t"]
        held = rostools.machine_probe().held_s(rs[0]["t"], rs[-1]["t"], over=0.02)
        assert span >= 2.0 and len(rs) >= 0.9 * 50 * (span - held), (ns, len(rs), span, held)
        summary[ns] = dict(n=len(rs), span_s=round(span, 2), squeal=rs[-1]["squeal"],
                           speed=rs[-1]["v"], growth=round(rs[-1]["g"], 2))
    _figures("namespaces", **summary)

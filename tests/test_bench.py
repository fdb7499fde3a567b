"""scripts/bench machinery: the JSON it prints and the node load section (figures are not
asserted against their targets here: speed belongs to scripts/bench, not to timed tests)."""

import json
import math
import subprocess
import sys
import time

import rostools
from brake_squeal.ros import benchmarks as bench
from brake_squeal.ros.node_bench import _percentile, bench_node

PY = sys.executable
TICK = 0.002                     # the node's block_period [s]


def test_median_time_counts_runs_and_takes_the_median():
    calls = []
    t = bench.median_time(lambda: calls.append(1), repeats=5, warmup=2)
    assert len(calls) == 7 and 0.0 <= t < 0.01


def test_percentile_is_an_order_statistic():
    xs = [5.0, 1.0, 3.0, 2.0, 4.0]
    assert _percentile(xs, 50) == 3.0 and _percentile(xs, 0) == 1.0 and _percentile(xs, 100) == 5.0
    assert _percentile(list(range(101)), 99) == 99 and _percentile([], 99) is None


def test_fit_section_prints_one_json_object():
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--json", "--only", "fit"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) == {"machine", "date", "fit"}
    fit = out["fit"]
    for key in ("fit_direct_s", "fit_rsm_pipeline_s", "cea_mu_sweep_201_points_s", "hopf_numerical_ms"):
        assert math.isfinite(fit[key]) and fit[key] > 0, key
    assert fit["cea_evaluations_per_s"] > 0 and "median" in fit["method"]


def test_unknown_section_is_refused():
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--only", "nope"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "invalid choice: 'nope'" in r.stderr


def test_node_section_measures_latency_cpu_and_lag_over_dds():
    probe = rostools.machine_probe()
    t0 = time.monotonic()
    res = bench_node(duration=4.0, domain_id=161)
    t1 = time.monotonic()
    held = probe.held_s(t0, t1, over=0.02)
    lat = res["latency_ms"]
    # 4 s of 0.2 s speed steps (the first second is not probed): ~15 latency samples
    assert lat["n"] >= 8, res
    # a latency is a tick and three wake-ups (the node's DDS thread and tick, the driver's
    # DDS thread): more only by the machine's hold-ups during the run
    lat_max = 1e3 * (TICK + rostools.slack(t0, t1, hops=3))
    assert 0.0 < lat["p50"] <= lat["p99"] <= lat["max"] <= lat_max, (lat, lat_max, probe.summary(t0, t1))
    flag = res["flag_latency_ms"]          # the Bool flag: published right after the risk
    assert flag["n"] >= 8 and 0.0 < flag["p50"] <= flag["max"] <= lat_max, (flag, lat_max)
    assert 0.0 < res["node_cpu_percent_one_core"] < 200.0
    assert res["lag_ms"]["max"] is not None and res["overruns"] is not None
    # 50 Hz + change events (~55 Hz; the driver also counts what came while it waited for
    # the node, hence the upper 1.5 x), less only for the time the machine held the node up
    wall = 4.0 + 2.0                  # the driver's duration
    assert 0.9 * 50.0 * (1.0 - held / wall) <= res["risk_rate_hz"] <= 1.5 * 55.0, \
        (res["risk_rate_hz"], held)
    # the jitter probe: 2 ms sleeps over its 3 s window, each late by its lateness
    jit = res["machine_wakeup_lateness_ms"]
    window = 4.0 - 1.0
    assert 0.0 <= jit["p50"] <= jit["p99"] <= jit["max"]
    assert 0.9 * (window - held) / (0.002 + 0.001 + 1e-3 * jit["p50"]) <= jit["n"] <= window / 0.002 + 1, \
        (jit, held)


def test_latency_floor_is_the_echo_in_the_nodes_place():
    """bench_node(floor=True): the rclpy echo answers the same driver with the flipped flag
    (no tick to wait for: three wake-ups), and has no diagnostics."""
    probe = rostools.machine_probe()
    t0 = time.monotonic()
    res = bench_node(duration=4.0, domain_id=162, floor=True)
    t1 = time.monotonic()
    assert res["process"].endswith("echo_floor")
    lat_max = 1e3 * rostools.slack(t0, t1, hops=3)
    for key in ("latency_ms", "flag_latency_ms"):
        lat = res[key]
        assert lat["n"] >= 8, res
        assert 0.0 < lat["p50"] <= lat["p99"] <= lat["max"] <= lat_max, (key, lat, lat_max,
                                                                        probe.summary(t0, t1))
    assert res["lag_ms"] == {"first": None, "last": None, "max": None} and res["overruns"] is None

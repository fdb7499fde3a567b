"""scripts/bench machinery: the JSON it prints and the node load section (figures are not
asserted against their targets here: speed belongs to scripts/bench, not to timed tests)."""

import json
import math
import subprocess
import sys

import pytest

from brake_squeal.ros import benchmarks as bench
from brake_squeal.ros.node_bench import _percentile, bench_node

PY = sys.executable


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
    res = bench_node(duration=4.0, domain_id=161)
    lat = res["latency_ms"]
    # 4 s of 0.2 s speed steps (the first second is not probed): ~15 latency samples
    assert lat["n"] >= 8, res
    assert 0.0 < lat["p50"] <= lat["p99"] <= lat["max"] < 1000.0
    assert 0.0 < res["node_cpu_percent_one_core"] < 200.0
    assert res["lag_ms"]["max"] is not None and res["overruns"] is not None
    assert res["risk_rate_hz"] == pytest.approx(50.0 + 5.0, rel=0.5)   # 50 Hz + change events
    jit = res["machine_wakeup_lateness_ms"]           # ~1500 sleeps of 2 ms in 3 s
    assert 500 <= jit["n"] <= 1500 and 0.0 <= jit["p50"] <= jit["p99"] <= jit["max"]

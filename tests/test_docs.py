"""The README's generated tables are current."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_parameter_tables_are_current():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_param_table.py"), "--check",
                        str(ROOT / "README.md")], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_benchmark_table_renders():
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_table
    text = bench_table.render({"machine": {"processor": "x86_64", "cpu_count": 2, "python": "3.11"},
                               "fit": {"fit_direct_s": 0.002, "fit_rsm_pipeline_s": 0.01,
                                       "cea_evaluations_per_s": 2e4, "cea_mu_sweep_201_points_s": 0.01,
                                       "hopf_closed_form_us": 5.0, "hopf_numerical_ms": 5.0}})
    assert text.startswith(bench_table.BEGIN) and text.endswith(bench_table.END)
    assert "| direct fit | 2.0 ms | < 1 s |" in text
    node = {"node_cpu_percent_one_core": 25.0, "duration_s": 60.0, "overruns": 0,
            "latency_ms": {"p50": 2.5, "p99": 9.0, "max": 20.0, "n": 300},
            "lag_ms": {"first": 1.0, "last": 1.0, "max": 3.0},
            "targets": {"cpu_percent_one_core": 20.0, "latency_p50_ms": 0.6, "latency_p99_ms": 1.5,
                        "bank8_cpu_ratio": 1.3},
            "met": {"cpu_percent_one_core": False, "latency_p50_ms": False, "latency_p99_ms": True},
            "machine_wakeup_lateness_ms": {"p50": 0.1, "p99": 0.5, "max": 40.0, "n": 29000,
                                           "over_10ms": 12}}
    text = bench_table.render({"machine": {}, "node": node})
    assert ("| input-to-risk latency p50 / p99 | 2.50 / 9.00 ms (p50 NOT met, p99 met) | floor + 0.25 / "
            "floor p99 + 0.5 = 0.60 / 1.50 ms | n = 300, max 20.0 ms |") in text
    assert "| 25.0 % of one core (NOT met) | <= 20 %, <= `--periodic` |" in text
    assert "| 0.10 / 0.50 / 40.0 ms |  | idle probe process during the load; 12 of 29000 wakeups" in text


def test_input_queue_depth_is_documented():
    from brake_squeal.sim.topics import INPUT_DEPTH
    readme = (ROOT / "README.md").read_text()
    assert readme.count(f"keep last (node queue {INPUT_DEPTH}:") == 2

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

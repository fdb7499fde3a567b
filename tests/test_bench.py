"""scripts/bench machinery: the JSON it prints, every section in its quick mode, and the node
load section (figures are not asserted against their targets here: speed belongs to
scripts/bench, not to timed tests; nor compared with stored numbers: they depend on the CPU).

ROS_DOMAIN_IDs: 161 and 162 (the node load tests), 163 (the all-sections quick run).
"""

import importlib.util
import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rostools
from brake_squeal.ros import bench_scaling
from brake_squeal.ros import benchmarks as bench
from brake_squeal.ros.node_latency import _percentile, bench_node

PY = sys.executable
TICK = 0.002                     # the node's block_period [s]
ROOT = Path(__file__).resolve().parents[1]
DOMAIN_QUICK = 163

#: The keys of each section's object (the README's table reads them: scripts/bench_table.py).
#: A quick run has the same keys as a full one: the sizes change, not the code.
NODE_RUN_KEYS = {"node_cpu_percent_one_core", "cpu_target_percent", "latency_ms", "flag_latency_ms",
                 "latency_target_ms", "machine_wakeup_lateness_ms", "lag_ms", "overruns",
                 "risk_rate_hz", "inputs_hz_each", "params_file", "node_args", "process",
                 "step_speeds_m_s", "duration_s", "placement", "microphone_hz", "microphone_chunks",
                 "state_subscriber", "states_received_hz", "method"}
SECTION_KEYS = {
    "fit": {"fit_fe_csv_4_modes_71_mu_s", "fit_fe_csv_target_s", "fit_direct_s", "fit_direct_target_s",
            "fit_rsm_pipeline_s", "fit_rsm_target_s", "cea_evaluations_per_s",
            "cea_mu_sweep_201_points_s", "hopf_closed_form_us", "hopf_numerical_ms", "method"},
    "transient": {"realtime_factor_rk4_40", "realtime_factor_target", "ns_per_step",
                  "realtime_factor_rk4_80", "rel_error_0_05s_rk4_40", "rel_error_0_05s_rk4_80",
                  "dop853_equal_accuracy", "ratio_to_dop853_equal_accuracy", "ratio_target",
                  "ensemble_8_speeds_0_1s_wall_s", "method"},
    "kernel": {"single_mode", "single_mode_etd4", "realtime_factor_target_single_mode",
               "bank_8_modes", "bank_8_modes_etd4", "realtime_factor_target_8_modes",
               "speedup_per_mode_step",
               "bank_8_modes_decimation_1", "bank_8_modes_signed_law", "single_mode_signed_law",
               "simulate_bank_8_modes_realtime_factor", "method"},
    "recording": {"zstd", "lz4", "none", "read_messages_per_s", "method"},
    "replay_resimulate": {"resimulate_x_realtime", "resimulate_recording_s", "replay_max_x_realtime",
                          "replay_messages_per_s", "resimulate_bank8_x_realtime",
                          "resimulate_x_realtime_target", "resimulate_bank8_x_realtime_target",
                          "resimulate_bank8_params_file", "resimulate_end_to_end_x_realtime",
                          "resimulate_bank8_end_to_end_x_realtime", "method"},
    "node": NODE_RUN_KEYS | {"bank8", "bank8_cpu_ratio", "bank8_cpu_ratio_target", "periodic",
                             "periodic_cpu_ratio", "latency_floor", "microphone_48k",
                             "microphone_cpu_delta_percent", "with_state_subscriber",
                             "state_subscriber_cpu_delta_percent", "targets", "met"},
    "detector": {"audio_s", "sample_rate_hz", "detect_audio_s_per_s", "stream_audio_s_per_s",
                 "stream_cpu_percent_at_real_time", "method"},
    "matrix": {"schedule", "applications", "simulated_s", "squealing", "occurrence_percent", "workers",
               "wall_s", "wall_target_s", "cpu_s", "applications_per_s", "applications_per_s_per_core",
               "applications_per_cpu_s", "realtime_factor", "method", "engine", "numba_threads",
               "cores", "outside_wall_s", "distinct_applications", "distinct_simulated_s",
               "schedule_lane_steps", "lane_steps", "kernel_ns_per_lane_step", "kernel_floor_s",
               "kernel_floor_integrated_s", "ns_per_lane_step_end_to_end"},
    "study": {"assessments_per_s_one_core", "assessments_target_per_s", "batched_assessments",
              "batched_wall_s", "per_point_assessments_per_s", "per_point_us", "batched_over_per_point",
              "max_abs_growth_difference_per_s", "study_5000x10_total_s", "study_5000x10_target_s",
              "study_5000x10_cluster_start_s", "study_5000x10_wall_s", "study_5000x10_workers",
              "study_5000x10_in_process_s", "study_5000x10_same_as_in_process", "transient_study",
              "transient_1_worker_s", "transient_2_workers_s", "speedup_2_over_1", "speedup_target",
              "cluster_start_1_worker_s", "cluster_start_2_workers_s", "method"},
    "calibrate": {"parameter_sets", "applications", "assessments", "wall_s", "wall_target_s",
                  "assessments_per_s", "workers", "cluster_start_s", "one_core_assessments_per_s",
                  "same_as_in_process", "method"},
    "simulate_end_to_end": {"10s", "30s", "ratio_target", "method"},
    "scaling": {"node_cpu_vs_modes", "matrix_wall_vs_applications", "resimulate_wall_vs_recording_s",
                "study_wall_vs_samples", "section_wall_s", "method"},
}
#: The accuracy beside the speed in a kernel row (its Y' error vs DOP853).
ACCURACY_KEYS = {"rel_error_ydot_vs_dop853", "accuracy_window_s", "accuracy_reference"}
NONLINEAR_ACCURACY_KEYS = {"rel_error_ydot_vs_dop853_nonlinear", "nonlinear_window_s"}
#: Keys of the objects inside the sections.
NESTED_KEYS = {
    ("kernel", "single_mode"): {"realtime_factor", "decimation", "simulated_s", "wall_s", "ns_per_step",
                                "coalescence_hz", *ACCURACY_KEYS, *NONLINEAR_ACCURACY_KEYS},
    ("kernel", "single_mode_etd4"): {"realtime_factor", "decimation", "simulated_s", "wall_s",
                                     "ns_per_step", "steps_per_period", "method_name",
                                     "as_accurate_as_rk4_40", "error_ratio_to_rk4_40", *ACCURACY_KEYS,
                                     *NONLINEAR_ACCURACY_KEYS},
    ("kernel", "single_mode_signed_law"): {"realtime_factor", "decimation", "simulated_s", "wall_s",
                                           "ns_per_step"},
    ("transient", "dop853_equal_accuracy"): {"rtol", "error", "wall_s", "nfev", "wall_s_0_2s"},
    ("simulate_end_to_end", "10s"): {"kernel_realtime_factor", "process_realtime_factor", "ratio",
                                     "startup_s"},
}
_BANK_RUN = {"realtime_factor", "decimation", "simulated_s", "wall_s", "ns_per_mode_step",
             "ns_per_reference_step", "mode_steps_per_simulated_s", "steps_per_sample", "lane_utilisation"}
NESTED_KEYS.update({("kernel", "bank_8_modes"): _BANK_RUN | ACCURACY_KEYS | NONLINEAR_ACCURACY_KEYS
                    | {"frequencies_hz", "rel_error_ydot_vs_dop853_per_mode"},
                    ("kernel", "bank_8_modes_etd4"): _BANK_RUN | ACCURACY_KEYS | NONLINEAR_ACCURACY_KEYS
                    | {"rel_error_ydot_vs_dop853_per_mode", "steps_per_period", "method_name",
                       "as_accurate_as_rk4_40", "error_ratio_to_rk4_40"},
                    ("kernel", "bank_8_modes_decimation_1"): _BANK_RUN,
                    ("kernel", "bank_8_modes_signed_law"): _BANK_RUN,
                    ("simulate_end_to_end", "30s"): NESTED_KEYS[("simulate_end_to_end", "10s")]})
NESTED_KEYS.update({("recording", c): {"messages_per_s", "MB_per_s", "file_MB"} for c in ("zstd", "lz4", "none")})
NESTED_KEYS.update({("node", k): NODE_RUN_KEYS
                    for k in ("bank8", "periodic", "latency_floor", "microphone_48k",
                              "with_state_subscriber")})
NESTED_KEYS.update({("node", "targets"): {"cpu_percent_one_core", "latency_p50_ms", "latency_p99_ms",
                                          "bank8_cpu_ratio"},
                    ("node", "met"): {"cpu_percent_one_core", "cpu_not_above_periodic", "latency_p50_ms",
                                      "latency_p99_ms", "bank8_cpu_ratio", "bank8_cpu_percent_one_core",
                                      "bank8_latency_p50_ms", "bank8_latency_p99_ms"}})
#: Every row of the scaling section: sizes, costs and the fits (bench_scaling.fit_growth).
_SCALING_ROW = {"size_unit", "sizes", "cost_unit", "cost", "cost_per_unit", "exponent_b", "power_law_a",
                "local_exponents", "startup_c0", "per_unit_c1", "linear_residual_rms",
                "linear_residual_max_relative", "method"}
NESTED_KEYS.update({
    ("scaling", "node_cpu_vs_modes"): _SCALING_ROW | {"latency_p50_ms", "latency_p99_ms", "latency_n",
                                                     "overruns", "coalescence_hz_mean", "duration_s",
                                                     "step_speeds_m_s", "node_args"},
    ("scaling", "matrix_wall_vs_applications"): _SCALING_ROW | {"braked_s", "distinct_simulated_s", "engine",
                                                               "cluster_start_s", "workers",
                                                               "reused_matrix_section", "warmup_s"},
    ("scaling", "resimulate_wall_vs_recording_s"): _SCALING_ROW | {"x_realtime", "warmup_s"},
    ("scaling", "study_wall_vs_samples"): _SCALING_ROW | {"cluster_start_s", "study_s", "workers",
                                                         "operating_points", "warmup_s"},
})
#: The only values that may be null: the echo in the node's place has no diagnostics.
MAY_BE_NULL = {"node.latency_floor.lag_ms.first", "node.latency_floor.lag_ms.last",
               "node.latency_floor.lag_ms.max", "node.latency_floor.overruns"}


def _leaves(x, path):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, x


def _bench_table():
    spec = importlib.util.spec_from_file_location("bench_table", ROOT / "scripts" / "bench_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_median_time_counts_runs_and_takes_the_median():
    calls = []
    t = bench.median_time(lambda: calls.append(1), repeats=5, warmup=2)
    assert len(calls) == 7 and 0.0 <= t < 0.01


def test_percentile_is_an_order_statistic():
    xs = [5.0, 1.0, 3.0, 2.0, 4.0]
    assert _percentile(xs, 50) == 3.0 and _percentile(xs, 0) == 1.0 and _percentile(xs, 100) == 5.0
    assert _percentile(list(range(101)), 99) == 99 and _percentile([], 99) is None


def test_only_prints_one_json_object_of_those_sections():
    """``--only fit`` (quick): the object holds that section alone. No DDS: this runs in the
    numerical lanes too (the fit section is the one a solver flag broke on another CPU)."""
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--json", "--quick", "--only", "fit"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) == {"machine", "date", "quick", "fit", "machine_reference"} and out["quick"] is True
    ref = out["machine_reference"]
    assert list(ref["sections_ms"]) == ["fit"] and 0 < ref["min_ms"] <= ref["max_ms"]
    fit = out["fit"]
    assert set(fit) == SECTION_KEYS["fit"]
    for key in ("fit_direct_s", "fit_rsm_pipeline_s", "cea_mu_sweep_201_points_s", "hopf_numerical_ms"):
        assert math.isfinite(fit[key]) and fit[key] > 0, key
    assert fit["cea_evaluations_per_s"] > 0 and "median" in fit["method"]


def test_unknown_section_and_bad_domain_id_are_refused():
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--only", "nope"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "invalid choice: 'nope'" in r.stderr
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--domain-id", "233", "--only", "fit"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "expected an integer in 0-232, got '233'" in r.stderr, r.stderr


@pytest.mark.ros
def test_quick_run_exercises_every_section_with_its_json_keys(tmp_path):
    """``scripts/bench --json --quick``: one process runs every section (the node's over DDS
    on this test's domain) at small sizes and prints one object with each section's keys,
    every number finite, and the README's table renders from it with no figure missing.
    Speed is not asserted (scripts/bench's targets are for a full run on a quiet machine);
    counts, flags and the agreement of two methods within the same run are."""
    t0 = time.monotonic()
    r = subprocess.run([PY, "-m", "brake_squeal.ros.benchmarks", "--json", "--quick",
                        "--domain-id", str(DOMAIN_QUICK)], env=rostools.ros_env(DOMAIN_QUICK),
                       capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-4000:]
    out = json.loads(r.stdout)
    assert list(out) == ["machine", "date", "quick", *bench.SECTIONS, "machine_reference"], list(out)
    assert list(out["machine_reference"]["sections_ms"]) == list(bench.SECTIONS)
    assert out["quick"] is True and set(SECTION_KEYS) == set(bench.SECTIONS)
    for name, keys in SECTION_KEYS.items():
        assert set(out[name]) == keys, (name, sorted(set(out[name]) ^ keys))
    for (name, key), keys in NESTED_KEYS.items():
        assert set(out[name][key]) == keys, (name, key, sorted(set(out[name][key]) ^ keys))
    for path, x in _leaves({k: out[k] for k in bench.SECTIONS}, ""):
        path = path[1:]
        if x is None:
            assert path in MAY_BE_NULL, f"{path} is null"
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            assert math.isfinite(x), f"{path} = {x}"
        else:
            assert isinstance(x, (str, bool)), (path, x)
    for name in bench.SECTIONS:          # each names its statistic and sizes
        assert isinstance(out[name]["method"], str) and out[name]["method"], name

    # the sizes of the quick mode, and what does not depend on the machine
    from brake_squeal.schedule import load_schedule
    schedule = load_schedule("j2521")
    mx = out["matrix"]
    assert mx["applications"] == len(schedule.sections) and mx["schedule"] == schedule.name
    assert 0 <= mx["squealing"] <= mx["applications"] and mx["workers"] >= 1
    sd = out["study"]
    assert sd["batched_assessments"] == bench.STUDY_SIZES_QUICK["batched"] * 10
    assert sd["study_5000x10_same_as_in_process"] is True        # cluster == in process, bit for bit
    # batched assessment against LAPACK eigvals on the same matrices in the same run: growth
    # rates of 1-1000 1/s agree to ~1e-9 1/s (full run 4.8e-9); 1e-6 leaves room for other CPUs
    assert sd["max_abs_growth_difference_per_s"] < 1e-6
    cb = out["calibrate"]
    assert (cb["parameter_sets"], cb["applications"]) == bench.CALIBRATE_SIZES_QUICK
    assert cb["assessments"] == cb["parameter_sets"] * cb["applications"]
    assert cb["same_as_in_process"] is True                       # cluster == in process, bit for bit
    assert sd["transient_study"].startswith(f"{bench.STUDY_SIZES_QUICK['transient']} samples x 10 points")
    assert out["transient"]["dop853_equal_accuracy"]["rtol"] in (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6,
                                                                 1e-7, 1e-8, 1e-9)
    assert out["kernel"]["bank_8_modes"]["frequencies_hz"] and len(out["kernel"]["bank_8_modes"]
                                                                   ["steps_per_sample"]) == 8
    for row in ("single_mode", "bank_8_modes"):       # accuracy beside the speed: RK4 40/period
        assert 0.0 < out["kernel"][row]["rel_error_ydot_vs_dop853"] < 0.05, row
    etd = out["kernel"]["single_mode_etd4"]           # ETD at 24 per period: RK4 40's accuracy
    assert etd["as_accurate_as_rk4_40"] is True and 0.0 < etd["rel_error_ydot_vs_dop853_nonlinear"]
    # the bank's worst mode (the highest, 11.5 kHz: more periods into its limit cycle): ETD 24
    # is 200x more accurate over the first window and equal to RK4 40 within 1 % over 50 ms
    # (full run; the quick run's windows are shorter): deterministic up to rounding
    assert out["kernel"]["bank_8_modes_etd4"]["error_ratio_to_rk4_40"][0] < 0.1
    assert out["kernel"]["bank_8_modes_etd4"]["error_ratio_to_rk4_40"][1] < 1.1
    assert abs(out["replay_resimulate"]["resimulate_recording_s"] - 2.0) < 0.01     # no replay_error
    assert out["replay_resimulate"]["resimulate_bank8_x_realtime"] > 0
    assert out["replay_resimulate"]["resimulate_bank8_params_file"].endswith("bank_example.yaml")
    nd = out["node"]
    runs = {"node": nd, "bank8": nd["bank8"], "periodic": nd["periodic"],
            "latency_floor": nd["latency_floor"], "microphone_48k": nd["microphone_48k"],
            "with_state_subscriber": nd["with_state_subscriber"]}
    for key, run in runs.items():
        assert run["duration_s"] == bench.NODE_RUN_QUICK_S, key
        assert run["latency_ms"]["n"] >= 1 and run["flag_latency_ms"]["n"] >= 1, (key, run["latency_ms"])
        assert 0.0 < run["node_cpu_percent_one_core"] < 200.0 and run["risk_rate_hz"] > 0, key
    assert nd["periodic"]["node_args"] == ["--periodic"] and nd["node_args"] == []
    assert set(nd["met"].values()) <= {True, False}
    assert nd["microphone_48k"]["microphone_hz"] == 48000.0 and nd["microphone_48k"]["microphone_chunks"] > 0
    # the state subscriber gets the 1 kHz stream (3 s runs: discovery takes a part of it)
    heard = nd["with_state_subscriber"]
    assert heard["state_subscriber"] and not nd["state_subscriber"] and nd["states_received_hz"] == 0
    assert heard["states_received_hz"] > 100
    assert out["detector"]["detect_audio_s_per_s"] > 0 and out["detector"]["stream_audio_s_per_s"] > 0
    assert nd["bank8"]["params_file"].endswith("bank_example.yaml")
    assert nd["latency_floor"]["process"].endswith("echo_floor") and nd["overruns"] is not None
    # the scaling table: its quick sizes, a cost per size, the node at its defaults, the
    # matrix section (13 applications, the first of each section) not taken for a point
    sc, sizes = out["scaling"], bench_scaling.SCALING_SIZES_QUICK
    for key, size_key in (("node_cpu_vs_modes", "node_modes"),
                          ("matrix_wall_vs_applications", "matrix_applications"),
                          ("resimulate_wall_vs_recording_s", "resimulate_recording_s"),
                          ("study_wall_vs_samples", "study_samples")):
        row = sc[key]
        assert row["sizes"] == list(sizes[size_key]), key
        assert len(row["cost"]) == len(row["sizes"]) == len(row["local_exponents"]) + 1, key
        assert all(c > 0 for c in row["cost"]), (key, row["cost"])
    sn = sc["node_cpu_vs_modes"]
    assert sn["node_args"] == [] and sn["duration_s"] == bench.NODE_RUN_QUICK_S
    assert all(n >= 1 for n in sn["latency_n"]), sn["latency_n"]          # the flag flips at every size
    sm = sc["matrix_wall_vs_applications"]
    assert sm["reused_matrix_section"] is False and sm["braked_s"] == sorted(sm["braked_s"])
    assert sc["study_wall_vs_samples"]["operating_points"] == 10

    # the README's table: every row, no figure missing; a quick run is said so and not written
    table = _bench_table()
    rows = table.rows(out)
    missing = re.compile(r"(?<![\w.`-])-(?![\w.-])|\bnan\b|\bNone\b")
    for row in rows:
        assert not any(missing.search(cell) for cell in row[1:]), row
    n_rows = {"fit": 6, "kernel": 3, "transient": 4, "simulate_end_to_end": 1, "recording": 1,
              "replay_resimulate": 4, "node": 10, "detector": 1, "matrix": 2, "study": 3,
              "calibrate": 1, "scaling": 4}
    assert len(rows) == sum(n_rows.values()), [r[0] for r in rows]
    assert "A quick run" in table.render(out)
    (tmp_path / "bench.json").write_text(r.stdout)
    readme = tmp_path / "README.md"
    readme.write_text(f"x\n{table.BEGIN}\nold\n{table.END}\n")
    assert table.main([str(tmp_path / "bench.json"), "--write", str(readme)]) == 2
    assert "old" in readme.read_text()
    print(f"quick run of every section: {wall:.1f} s (stderr tail: {r.stderr.strip().splitlines()[-1]})")


@pytest.mark.ros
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


@pytest.mark.ros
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


# ------------------------------------------------------------------------------ scaling table
def test_fit_growth_recovers_an_exact_power_law_and_line():
    """The fits of every scaling row on costs with a known shape: a power law gives its
    exponent (globally and between each pair of sizes) and a line its start-up and slope,
    to rounding (1e-12: a few ulps of log and of the normal equations at these sizes)."""
    n = [1.0, 8.0, 16.0, 32.0]
    fit = bench_scaling.fit_growth(n, [3.0 * x ** 1.5 for x in n])
    assert fit["exponent_b"] == pytest.approx(1.5, abs=1e-12)
    assert fit["power_law_a"] == pytest.approx(3.0, rel=1e-12)
    assert fit["local_exponents"] == pytest.approx([1.5] * 3, abs=1e-12)
    line = bench_scaling.fit_growth(n, [2.0 + 0.5 * x for x in n])
    assert line["startup_c0"] == pytest.approx(2.0, abs=1e-12)
    assert line["per_unit_c1"] == pytest.approx(0.5, abs=1e-12)
    assert line["linear_residual_rms"] < 1e-12 and line["linear_residual_max_relative"] < 1e-12
    # a start-up the sizes have not outgrown: exponent below 1, local exponents rising to 1
    loc = line["local_exponents"]
    assert 0.0 < line["exponent_b"] < 1.0 and loc == sorted(loc) and loc[-1] < 1.0
    # a cost that is not a line shows in the residuals; a power law with NaN where a cost <= 0
    assert fit["linear_residual_max_relative"] > 0.1
    zero = bench_scaling.fit_growth([1.0, 2.0, 3.0], [0.0, 1.0, 2.0])
    assert math.isnan(zero["exponent_b"]) and zero["per_unit_c1"] == pytest.approx(1.0, abs=1e-12)
    two = bench_scaling.fit_growth([10.0, 300.0], [1.0, 20.0])           # two sizes: exact line
    assert two["linear_residual_rms"] < 1e-12
    assert two["exponent_b"] == pytest.approx(math.log(20.0) / math.log(30.0), abs=1e-12)
    for sizes, costs in (([1.0], [1.0]), ([1.0, 2.0], [1.0]), ([1.0, 1.0], [1.0, 2.0]),
                         ([0.0, 2.0], [1.0, 2.0])):
        with pytest.raises(ValueError):
            bench_scaling.fit_growth(sizes, costs)


def test_spread_schedule_keeps_the_mix_of_the_schedule():
    """The matrix row's sizes: n applications evenly through the schedule, in order, with
    about its braked seconds per application (within 10 % at 100 of 1909)."""
    from brake_squeal.schedule import load_schedule
    full = load_schedule("j2521")
    apps = list(full.applications)
    for n in (4, 13, 100, 500):
        cut = bench_scaling.spread_schedule(full, n)
        idx = [apps.index(a) for a in cut.applications]
        assert len(cut) == n and idx[0] == 0 and idx == sorted(set(idx)), n
    cut = bench_scaling.spread_schedule(full, 100)
    assert cut.simulated_s / 100 == pytest.approx(full.simulated_s / len(full), rel=0.1)
    assert bench_scaling.spread_schedule(full, len(full)) is full
    with pytest.raises(ValueError):
        bench_scaling.spread_schedule(full, 0)


def test_the_matrix_sections_run_is_the_whole_schedules_point_only():
    """The scaling row takes the matrix section's run for its last point when that section
    ran the whole schedule in this invocation, not a --quick cut, not another size."""
    from brake_squeal.schedule import load_schedule
    full = load_schedule("j2521")
    section = {"schedule": full.name, "applications": len(full), "simulated_s": full.simulated_s,
               "wall_s": 12.5}
    assert bench_scaling.matrix_point_of_section(section, full, len(full)) == (12.5, full.simulated_s)
    assert bench_scaling.matrix_point_of_section(section, full, 500) is None
    assert bench_scaling.matrix_point_of_section(None, full, len(full)) is None
    quick = bench._first_of_each_section(full)
    cut = {**section, "applications": len(quick), "simulated_s": quick.simulated_s}
    assert bench_scaling.matrix_point_of_section(cut, full, len(full)) is None


def test_the_node_rows_banks_have_the_mix_and_hopf_point_of_the_kernel_bank():
    """8 modes: the kernel section's bank; 16 and 32: copies of its frequencies, every mode
    at the paper's Hopf point (mu0), so that one speed step flips the flag at every size:
    the bank's largest growth rate at 2.5 m/s above the node's squeal_on, at 3.5 below
    squeal_off (F = 1 MPa at the node's force per pascal)."""
    import numpy as np
    from brake_squeal import assessment, cea
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    from brake_squeal.sim.risk import RiskThresholds
    assert bench_scaling.scaled_frequencies_hz(8) == bench.BANK8_FREQUENCIES_HZ
    with pytest.raises(ValueError):
        bench_scaling.scaled_frequencies_hz(12)
    mu0 = cea.hopf_point(ModelParams()).mu
    thresholds, force = RiskThresholds(), 1e6 * NodeConfig().force_per_pascal
    for n in (16, 32):
        f = bench_scaling.scaled_frequencies_hz(n)
        assert len(set(f)) == n and np.mean(f) == pytest.approx(np.mean(bench.BANK8_FREQUENCIES_HZ),
                                                                 rel=0.02)
        bank = bench.synthetic_bank(f)
        hopf = [cea.hopf_point(p) for p in bank.modes]
        assert [h.mu for h in hopf] == pytest.approx([mu0] * n, abs=1e-9)
        assert [h.freq_hz for h in hopf] == pytest.approx(f, rel=2e-3)
        lo, hi = bench_scaling.NODE_SPEEDS_M_S
        growth, _ = assessment.assess_grid(assessment.param_matrix(bank.modes), [lo, hi], [force, force])
        assert growth[:, 0].max() > thresholds.squeal_on and growth[:, 1].max() < thresholds.squeal_off

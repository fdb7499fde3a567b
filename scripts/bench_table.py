#!/usr/bin/env python3
"""Render the README's benchmark table from `scripts/bench --json` output.

usage: scripts/bench --json > out/bench.json
       .venv/bin/python scripts/bench_table.py out/bench.json [--write README.md]

With --write, replaces the text between <!-- bench:begin --> and <!-- bench:end -->.
The output of `scripts/bench --quick` (small sizes, "quick": true) renders with a header
that says so (its method column is the full run's) and is never written into a file.
"""

import json
import sys
from pathlib import Path

BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def _f(x, fmt):
    return "-" if x is None else format(x, fmt)


def _scaled(x, factor):
    """``x * factor``, None for None (a figure the run does not have)."""
    return None if x is None else x * factor


def _p50_p99(d, fmt):
    """``"p50 / p99 ms"`` of a latency summary ``{p50, p99, ...}``."""
    return f"{_f(d.get('p50'), fmt)} / {_f(d.get('p99'), fmt)} ms"


def rows(b):
    out = []
    fit = b.get("fit", {})
    if fit:
        out += [
            ("direct fit", f"{_f(fit['fit_direct_s'] * 1e3, '.1f')} ms", "< 1 s", "median of 7"),
            ("whole RSM pipeline (scans, Tables 2-3, surfaces, Eq. 22)", f"{_f(fit['fit_rsm_pipeline_s'] * 1e3, '.0f')} ms",
             "< 10 s", "median of 5"),
            ("CEA evaluations (4x4 eigvals)", f"{_f(fit['cea_evaluations_per_s'], ',.0f')} /s", "", "2000 calls"),
            ("mu sweep, 201 points with tracking", f"{_f(fit['cea_mu_sweep_201_points_s'] * 1e3, '.1f')} ms", "", ""),
            ("Hopf point, closed form / numerical",
             f"{_f(fit['hopf_closed_form_us'], '.1f')} us / {_f(fit['hopf_numerical_ms'], '.1f')} ms", "", ""),
        ]
    if fit and "fit_fe_csv_4_modes_71_mu_s" in fit:
        out.append(("fit --fe-csv, 4 modes x 71 mu, both branches (read + fit)",
                    f"{_f(fit['fit_fe_csv_4_modes_71_mu_s'] * 1e3, '.0f')} ms", "< 2 s", "median of 5"))
    kn = b.get("kernel", {})
    if kn and "bank_8_modes" in kn:
        s1, b8 = kn["single_mode"], kn["bank_8_modes"]
        out.append(("kernel real-time factor: 1 mode / 8-mode bank, 40 steps/period",
                    f"{_f(s1['realtime_factor'], '.0f')}x / {_f(b8['realtime_factor'], '.0f')}x "
                    f"({_f(b8['ns_per_mode_step'], '.1f')} ns per mode-step; Y' error vs DOP853 "
                    f"{_f(_scaled(s1.get('rel_error_ydot_vs_dop853'), 100), '.2f')} % / "
                    f"{_f(_scaled(b8.get('rel_error_ydot_vs_dop853'), 100), '.2f')} % over "
                    f"{_f(_scaled(s1.get('accuracy_window_s'), 1e3), '.0f')} ms)",
                    f">= {_f(kn.get('realtime_factor_target_single_mode'), '.0f')}x / "
                    f">= {_f(kn.get('realtime_factor_target_8_modes'), '.0f')}x",
                    "one core, blocks as the node calls them, same run"))
        etd = kn.get("single_mode_etd4")
        if etd:
            out.append((f"kernel real-time factor: 1 mode, ETD-RK4 (`integrator: etd4`) at "
                        f"{etd['steps_per_period']} steps/period",
                        f"{_f(etd['realtime_factor'], '.0f')}x ({_f(etd['ns_per_step'], '.1f')} ns/step; "
                        f"Y' error {_f(_scaled(etd['rel_error_ydot_vs_dop853'], 100), '.4f')} % over "
                        f"{_f(_scaled(etd['accuracy_window_s'], 1e3), '.0f')} ms, "
                        f"{_f(_scaled(etd['rel_error_ydot_vs_dop853_nonlinear'], 100), '.2f')} % over "
                        f"{_f(_scaled(etd['nonlinear_window_s'], 1e3), '.0f')} ms against RK4 40's "
                        f"{_f(_scaled(s1['rel_error_ydot_vs_dop853'], 100), '.2f')} % / "
                        f"{_f(_scaled(s1['rel_error_ydot_vs_dop853_nonlinear'], 100), '.2f')} %)",
                        ">= 200x at RK4 40's accuracy", "one core, same run"))
        be = kn.get("bank_8_modes_etd4")
        if be and "rel_error_ydot_vs_dop853_nonlinear" in b8:
            out.append((f"kernel real-time factor: 8-mode bank, ETD-RK4 at {be['steps_per_period']} "
                        f"steps/period", f"{_f(be['realtime_factor'], '.0f')}x "
                        f"({_f(be['ns_per_mode_step'], '.1f')} ns per mode-step; worst mode's Y' error "
                        f"{_f(_scaled(be['rel_error_ydot_vs_dop853'], 100), '.4f')} % over "
                        f"{_f(_scaled(be['accuracy_window_s'], 1e3), '.0f')} ms, "
                        f"{_f(_scaled(be['rel_error_ydot_vs_dop853_nonlinear'], 100), '.2f')} % over "
                        f"{_f(_scaled(be['nonlinear_window_s'], 1e3), '.0f')} ms against RK4 40's "
                        f"{_f(_scaled(b8['rel_error_ydot_vs_dop853'], 100), '.2f')} % / "
                        f"{_f(_scaled(b8['rel_error_ydot_vs_dop853_nonlinear'], 100), '.2f')} %)",
                        f">= {_f(kn.get('realtime_factor_target_8_modes'), '.0f')}x",
                        "one core, same run"))
    tr = b.get("transient", {})
    if tr:
        d = tr.get("dop853_equal_accuracy") or {}
        out += [
            ("RK4 real-time factor, 40 steps/period (simulated s / wall s)",
             f"{_f(tr['realtime_factor_rk4_40'], '.0f')} ({_f(tr['ns_per_step'], '.0f')} ns/step)", ">= 50",
             "median of 7 x 1 s at 2.5 m/s"),
            ("RK4 real-time factor, 80 steps/period", _f(tr["realtime_factor_rk4_80"], ".0f"), "", ""),
            ("RK4 error over 0.05 s vs DOP853 rtol 1e-10 (40 / 80 steps/period)",
             f"{_f(100 * tr['rel_error_0_05s_rk4_40'], '.2f')} % / {_f(100 * tr['rel_error_0_05s_rk4_80'], '.3f')} %", "", ""),
            ("ratio to DOP853 at equal or better accuracy",
             f"{_f(tr['ratio_to_dop853_equal_accuracy'], '.0f')}x (DOP853 rtol {d.get('rtol', '-')}, "
             f"error {_f(100 * d.get('error', float('nan')), '.2f')} %)", ">= 500x", "same problem, one run each"),
        ]
    e2e = b.get("simulate_end_to_end", {})
    if e2e:
        out.append(("`simulate --duration 10 / 30` as a process: real-time factor / kernel's",
                    " / ".join(f"{_f(e2e[k]['process_realtime_factor'], '.0f')} / "
                               f"{_f(e2e[k]['kernel_realtime_factor'], '.0f')} "
                               f"({_f(e2e[k]['ratio'], '.2f')}x)" for k in ("10s", "30s") if k in e2e),
                    ">= 0.8x", "fresh processes, after start-up "
                    f"({_f(e2e.get('10s', {}).get('startup_s'), '.2f')} s)"))
    rec = b.get("recording", {})
    if rec:
        out.append(("recording throughput (zstd / lz4 / none)",
                    " / ".join(f"{_f(rec[c]['messages_per_s'], ',.0f')} msg/s ({_f(rec[c]['MB_per_s'], '.1f')} MB/s)"
                               for c in ("zstd", "lz4", "none")), "", "100k VibrationState"))
    rr = b.get("replay_resimulate", {})
    if rr:
        out.append(("resimulate speed", f"{_f(rr.get('resimulate_x_realtime'), '.1f')}x real time",
                    f">= {_f(rr.get('resimulate_x_realtime_target', 50.0), '.0f')}x",
                    "10 s of 2 x 1 kHz inputs"))
        out.append(("resimulate, the whole call (with the read)",
                    f"{_f(rr.get('resimulate_end_to_end_x_realtime'), '.1f')}x / "
                    f"{_f(rr.get('resimulate_bank8_end_to_end_x_realtime'), '.1f')}x real time", "",
                    "one mode / the 8-mode bank"))
        out.append(("resimulate speed, 8-mode bank",
                    f"{_f(rr.get('resimulate_bank8_x_realtime'), '.1f')}x real time",
                    f">= {_f(rr.get('resimulate_bank8_x_realtime_target', 20.0), '.0f')}x",
                    "10 s of 2 x 1 kHz inputs, bank_example.yaml"))
        out.append(("replay speed, --rate 1000 (publisher bound)",
                    f"{_f(rr.get('replay_max_x_realtime'), '.0f')}x real time "
                    f"({_f(rr.get('replay_messages_per_s'), ',.0f')} msg/s)", "", ""))
    nd = b.get("node", {})
    if nd and "node_cpu_percent_one_core" in nd:
        lat = nd.get("latency_ms", {})
        lag = nd.get("lag_ms", {})
        tg, met = nd.get("targets", {}), nd.get("met", {})

        def _met(*keys):
            known = [k for k in keys if k in met]
            if not known:
                return ""
            return " (" + ", ".join(("" if len(known) == 1 else k.split("_")[1] + " ")
                                    + ("met" if met[k] else "NOT met") for k in known) + ")"
        out.append(("node CPU at 1 kHz inputs each, defaults (wake on input)",
                    f"{_f(nd['node_cpu_percent_one_core'], '.1f')} % of one core{_met('cpu_percent_one_core')}",
                    f"<= {_f(tg.get('cpu_percent_one_core'), '.0f')} %, <= `--periodic`",
                    f"{nd.get('duration_s', '-')} s run, {nd.get('placement', '')}"))
        out.append(("real-time lag first / last / max", f"{_f(lag.get('first'), '.1f')} / {_f(lag.get('last'), '.1f')} / "
                    f"{_f(lag.get('max'), '.1f')} ms", "no growth", f"overruns {nd.get('overruns', '-')}"))
        flat = nd.get("flag_latency_ms", {})
        out.append(("input-to-risk latency p50 / p99", _p50_p99(lat, '.2f')
                    + _met("latency_p50_ms", "latency_p99_ms"),
                    f"floor + 0.25 / floor p99 + 0.5 = {_f(tg.get('latency_p50_ms'), '.2f')} / "
                    f"{_f(tg.get('latency_p99_ms'), '.2f')} ms",
                    f"n = {lat.get('n', '-')}, max {_f(lat.get('max'), '.1f')} ms"
                    + (f"; to the Bool flag {_p50_p99(flat, '.2f')}"
                       if flat else "")))
        bk = nd.get("bank8")
        if bk:
            blat = bk.get("latency_ms", {})
            out.append(("node CPU with the 8-mode example bank / ratio to one mode",
                        f"{_f(bk['node_cpu_percent_one_core'], '.1f')} % / "
                        f"{_f(nd.get('bank8_cpu_ratio'), '.2f')}x{_met('bank8_cpu_ratio')}",
                        f"<= {_f(nd.get('bank8_cpu_ratio_target'), '.1f')}x",
                        f"same run; overruns {bk.get('overruns', '-')}"))
            out.append(("8-mode bank: input-to-risk latency p50 / p99",
                        _p50_p99(blat, '.2f'), "as one mode",
                        f"steps {bk.get('step_speeds_m_s')} m/s, n = {blat.get('n', '-')}, "
                        f"max {_f(blat.get('max'), '.1f')} ms"))
        pr = nd.get("periodic")
        if pr:
            out.append(("`--periodic` (a step per block_period only): CPU / input-to-risk p50 / p99",
                        f"{_f(pr.get('node_cpu_percent_one_core'), '.1f')} % / "
                        f"{_p50_p99(pr.get('latency_ms', {}), '.2f')}", "the option",
                        f"same run; the default's CPU is {_f(1 / nd['periodic_cpu_ratio'], '.2f')}x its"
                        if nd.get("periodic_cpu_ratio") else "same run"))
        mic = nd.get("microphone_48k")
        if mic:
            out.append(("node CPU with a 48 kHz S16 microphone (J2521 detector) / without",
                        f"{_f(mic.get('node_cpu_percent_one_core'), '.1f')} % / "
                        f"{_f(nd.get('node_cpu_percent_one_core'), '.1f')} %", "",
                        f"same run, {mic.get('microphone_chunks', '-')} chunks of 1024; "
                        f"latency p50 / p99 {_p50_p99(mic.get('latency_ms', {}), '.1f')}"))
        hs = nd.get("with_state_subscriber")
        if hs:
            out.append(("node CPU with a subscriber to its 1 kHz state stream / without",
                        f"{_f(hs.get('node_cpu_percent_one_core'), '.1f')} % / "
                        f"{_f(nd.get('node_cpu_percent_one_core'), '.1f')} %", "",
                        f"same run, {_f(hs.get('states_received_hz'), '.0f')} states/s received "
                        "(states are assembled only for a subscriber or a recording); latency "
                        f"p50 / p99 {_p50_p99(hs.get('latency_ms', {}), '.2f')}"))
        fl = nd.get("latency_floor")
        if fl:
            flat = fl.get("latency_ms", {})
            out.append(("latency floor: an rclpy echo in the node's place (`echo_floor`), p50 / p99",
                        _p50_p99(flat, '.2f'), "",
                        f"same driver and run, n = {flat.get('n', '-')}, max {_f(flat.get('max'), '.1f')} ms; "
                        f"its CPU {_f(fl.get('node_cpu_percent_one_core'), '.1f')} %"))
        jit = nd.get("machine_wakeup_lateness_ms")
        if jit:
            out.append(("machine: lateness of a 2 ms sleep on the node's CPU, p50 / p99 / max",
                        f"{_f(jit.get('p50'), '.2f')} / {_f(jit.get('p99'), '.2f')} / {_f(jit.get('max'), '.1f')} ms",
                        "", f"idle probe process during the load; {jit.get('over_10ms', '-')} of "
                            f"{jit.get('n', '-')} wakeups > 10 ms late"))
    dt = b.get("detector", {})
    if dt and "detect_audio_s_per_s" in dt:
        out.append(("J2521 detector, 48 kHz mono, one core: whole recording / node's chunked path",
                    f"{_f(dt['detect_audio_s_per_s'], '.0f')} / {_f(dt.get('stream_audio_s_per_s'), '.0f')}"
                    " audio-s per s", "",
                    f"{_f(dt.get('stream_cpu_percent_at_real_time'), '.2f')} % of a core at real time"))
    mx = b.get("matrix", {})
    if mx and "wall_s" in mx:
        out.append(("noise matrix: shipped J2521-style schedule, transient (`brake-squeal matrix`)",
                    f"{_f(mx['wall_s'], '.1f')} s for {mx.get('applications', '-')} applications "
                    f"({_f(mx.get('simulated_s'), ',.0f')} s of braking, "
                    f"{_f(mx.get('realtime_factor'), '.0f')}x real time)",
                    f"< {_f(mx.get('wall_target_s', 120.0), '.0f')} s",
                    f"one run, {mx.get('workers', '-')} worker processes on all CPUs"))
        out.append(("noise matrix: applications per second per core",
                    f"{_f(mx.get('applications_per_s_per_core'), '.1f')} /s per core "
                    f"({_f(mx.get('applications_per_cpu_s'), '.1f')} per CPU-second)", "",
                    f"wall: {_f(mx.get('applications_per_s'), '.1f')} /s on {mx.get('workers', '-')} cores"))
    sd = b.get("study", {})
    if sd and "assessments_per_s_one_core" in sd:
        out.append(("batched linearised assessments, one core / per-point path (LAPACK), same run",
                    f"{_f(sd['assessments_per_s_one_core'], ',.0f')} /s / "
                    f"{_f(sd.get('per_point_assessments_per_s'), ',.0f')} /s "
                    f"({_f(sd.get('batched_over_per_point'), '.0f')}x)",
                    f">= {_f(sd.get('assessments_target_per_s', 1e6), ',.0f')} /s",
                    f"100,000 samples x 10 points, best of 3; max growth difference "
                    f"{_f(sd.get('max_abs_growth_difference_per_s'), '.1e')} 1/s"))
        out.append(("study 5,000 samples x 10 points, linear, embedded Dask cluster",
                    f"{_f(sd.get('study_5000x10_total_s'), '.1f')} s (cluster start "
                    f"{_f(sd.get('study_5000x10_cluster_start_s'), '.2f')} s, study "
                    f"{_f(sd.get('study_5000x10_wall_s'), '.2f')} s)",
                    f"< {_f(sd.get('study_5000x10_target_s', 5.0), '.0f')} s",
                    f"{sd.get('study_5000x10_workers', '-')} worker processes; in process "
                    f"{_f(sd.get('study_5000x10_in_process_s'), '.2f')} s, same results: "
                    f"{'yes' if sd.get('study_5000x10_same_as_in_process') else 'NO'}"))
        out.append(("study speed-up, 2 Dask workers over 1 (transient criterion)",
                    f"{_f(sd.get('speedup_2_over_1'), '.2f')}x "
                    f"({_f(sd.get('transient_1_worker_s'), '.1f')} s / "
                    f"{_f(sd.get('transient_2_workers_s'), '.1f')} s)",
                    f">= {_f(sd.get('speedup_target', 1.6), '.1f')}x",
                    f"{sd.get('transient_study', '')}; cluster start 1 / 2 workers "
                    f"{_f(sd.get('cluster_start_1_worker_s'), '.2f')} / "
                    f"{_f(sd.get('cluster_start_2_workers_s'), '.2f')} s (not included)"))
    cb = b.get("calibrate", {})
    if cb and "assessments_per_s" in cb:
        out.append((f"calibrate: {cb['parameter_sets']:,} parameter sets x {cb['applications']:,} "
                    f"applications ({cb['assessments']:,} assessments), 2 Dask workers",
                    f"{_f(cb['wall_s'], '.2f')} s ({_f(cb['assessments_per_s'], ',.0f')} /s)",
                    f"< {_f(cb.get('wall_target_s', 10.0), '.0f')} s",
                    f"batched objective (assess_grid + margins + frequency errors); one core "
                    f"{_f(cb.get('one_core_assessments_per_s'), ',.0f')} /s; cluster start "
                    f"{_f(cb.get('cluster_start_s'), '.2f')} s (not included); same results as in "
                    f"process: {'yes' if cb.get('same_as_in_process') else 'NO'}"))
    out += _scaling_rows(b.get("scaling", {}))
    return out


#: The scaling section's rows: (key, what grows against what, the cost's format, the unit of
#: size, the method).
_SCALING = (("node_cpu_vs_modes", "node CPU at defaults against bank modes", ".1f", "mode",
             "CPU over the load window, one run per size"),
            ("matrix_wall_vs_applications", "`matrix` wall against J2521 applications", ".1f",
             "application", "cluster up, one run per size"),
            ("resimulate_wall_vs_recording_s", "`resimulate` wall against recorded seconds", ".2f",
             "recorded s", "one core, kernels loaded"),
            ("study_wall_vs_samples", "linear study (10 points) against samples, embedded Dask",
             ".2f", "sample", "cluster start + study + close"))


def _scaling_rows(sc):
    """One row per row of the scaling section: the costs at the sizes and both fits."""
    out = []
    for key, what, fmt, per, how in _SCALING:
        r = sc.get(key)
        if not r:
            continue
        unit = "%" if r["cost_unit"].startswith("%") else f" {r['cost_unit']}"
        sizes = " / ".join(f"{n:g}" for n in r["sizes"])
        costs = " / ".join(f"{_f(c, fmt)}" for c in r["cost"])
        out.append((f"how it grows: {what} ({sizes})",
                    f"{costs}{unit}; exponent {_f(r['exponent_b'], '.2f')} (local "
                    + ", ".join(_f(x, ".2f") for x in r["local_exponents"])
                    + f"); c0 + c1 n: {_f(r['startup_c0'], fmt)}{unit} + "
                      f"{_f(r['per_unit_c1'], '.3g')}{unit} per {per}",
                    "", f"{how}; fits: log-log least squares, and least-squares line (max "
                        f"residual {_f(100 * r['linear_residual_max_relative'], '.0f')} %)"))
    return out


def _reference_line(b):
    """The machine's speed during the run (``machine_reference``), where the run has it."""
    ref = b.get("machine_reference")
    if not ref or ref.get("min_ms") is None:
        return ""
    return (f" The machine's speed over the run: a fixed Python workload ({ref['workload']}) took "
            f"{ref['min_ms']:.0f}-{ref['max_ms']:.0f} ms, measured before and after each section "
            "(`machine_reference`; every CPU-time figure scales with it).")


def render(b):
    m = b.get("machine", {})
    quick = b.get("quick")
    lines = [BEGIN, "",
             ("A quick run (small sizes: these figures are not benchmarks, the method column is "
              "the full run's). " if quick else "")
             + f"Measured by `scripts/bench --json{' --quick' if quick else ''}` on {m.get('processor', '?')}, {m.get('cpu_count', '?')} cores, "
             f"Python {m.get('python', '?')}, {b.get('date', '?')} (one core pinned for the core figures); "
             "table rendered by `scripts/bench_table.py`." + _reference_line(b), "",
             "| figure | value | target | method |", "|---|---|---|---|"]
    lines += [f"| {a} | {v} | {t} | {meth} |" for a, v, t, meth in rows(b)]
    lines += ["", END]
    return "\n".join(lines)


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 2
    try:
        b = json.loads(Path(argv[0]).read_text())
    except (OSError, ValueError) as exc:
        print(f"bench_table: error: {exc}", file=sys.stderr)
        return 2
    table = render(b)
    if "--write" in argv and b.get("quick"):
        print(f"bench_table: error: {argv[0]} is a --quick run (small sizes): not written",
              file=sys.stderr)
        return 2
    if "--write" in argv:
        readme = Path(argv[argv.index("--write") + 1])
        text = readme.read_text()
        if BEGIN in text and END in text:
            head, rest = text.split(BEGIN, 1)
            text = head + table + rest.split(END, 1)[1]
        else:
            print(f"bench_table: error: no {BEGIN} ... {END} markers in {readme}", file=sys.stderr)
            return 2
        readme.write_text(text)
    else:
        print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

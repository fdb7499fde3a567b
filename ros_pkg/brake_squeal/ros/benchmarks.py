"""Benchmarks behind ``scripts/bench``: one JSON object on stdout.

Owns: the benchmark sections and their runner. It measures the whole stack (core,
bag and the node over DDS), so it lives in the top runtime layer.
May import: ``assessment``, ``bank``, ``cea``, ``fe_cea``, ``fitting``, ``model``,
``noise_report``, ``params``, ``pcm``, ``schedule``, ``squeal_detector``, ``stability`` (the LAPACK reference beside the
compiled assessment), ``transient``, ``sim.cdr``, ``sim.config``, ``sim.topics``,
``bag.reader``, ``bag.resimulate``, ``bag.writer``, ``batch.dyno``, ``batch.executor``,
``batch.study``, ``batch.calibrate``, ``batch.calibrate_search``, ``temperature``,
``ros.bench_scaling`` (the ``scaling`` section), ``ros.node_latency``, ``ros.replay``,
``ros.util``; rclpy inside the DDS sections.

Each figure records how it was measured (repeats, statistic) and the machine.
Timings are medians of several runs on one core (the process is pinned to one
CPU where the OS allows it).

``--quick`` runs every section with small sizes (few repeats, short runs, a few
applications of the schedule, few study samples, node runs of a few seconds): the same
code paths and the same JSON keys, so that the test suite exercises every section
(``tests/test_bench.py``). Its figures are not benchmarks: the object says
``"quick": true`` and ``scripts/bench_table.py`` will not write them into the README.
"""

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time

from brake_squeal.sim.topics import TOPICS, resolve

__all__ = ["main", "median_time", "SECTIONS"]


def median_time(fn, repeats=5, warmup=1):
    """Median wall time of ``fn()`` over ``repeats`` runs after ``warmup`` runs.

    Parameters
    ----------
    fn : callable
        Function to time (no arguments).
    repeats, warmup : int
        Timed and untimed runs.

    Returns
    -------
    float
        Median wall time [s].
    """
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _bench_fit(quick=False):
    from brake_squeal import cea, fitting, model
    from brake_squeal.params import ModelParams
    import numpy as np
    p = ModelParams()
    r_direct, r = (2, 1) if quick else (7, 5)
    direct = median_time(lambda: fitting.fit_direct(p), repeats=r_direct)
    rsm = median_time(lambda: fitting.fit_rsm(p), repeats=r)
    n = 100 if quick else 2000
    t_eig = median_time(lambda: [model.max_real_part(p, 0.9) for _ in range(n)], repeats=r) / n
    mu = np.linspace(0.0, 1.0, 201)
    t_sweep = median_time(lambda: cea.mu_sweep(p, mu), repeats=r)
    t_hopf = median_time(lambda: [cea.hopf_point(p) for _ in range(n)], repeats=r) / n
    t_hopf_num = median_time(lambda: cea.hopf_point(p, method="numerical"), repeats=r)
    fe_csv = _fe_fit_time(repeats=r)
    return {
        "fit_fe_csv_4_modes_71_mu_s": fe_csv, "fit_fe_csv_target_s": 2.0,
        "fit_direct_s": direct, "fit_direct_target_s": 1.0,
        "fit_rsm_pipeline_s": rsm, "fit_rsm_target_s": 10.0,
        "cea_evaluations_per_s": 1.0 / t_eig,
        "cea_mu_sweep_201_points_s": t_sweep,
        "hopf_closed_form_us": t_hopf * 1e6,
        "hopf_numerical_ms": t_hopf_num * 1e3,
        "method": f"median wall time; direct {r_direct} runs, rsm {r} runs, CEA evaluation = one 4x4 "
                  f"eigvals (max real part) averaged over {n} calls",
    }


def _fe_fit_time(repeats=5):
    """Median time of ``fit --fe-csv`` work (read + fit) for 4 modes x 71 mu, both branches."""
    import tempfile
    from pathlib import Path
    import numpy as np
    from brake_squeal import fe_cea
    from brake_squeal.params import ModelParams
    mu = np.linspace(0.0, 0.7, 71)
    rows = []
    for k, (scale, theta) in enumerate(((0.35, 0.0022), (0.6, 0.0019), (1.0, 0.0018), (1.6, 0.0016))):
        p = ModelParams(k1=2.3658e9 * scale, k2=2.0858e9 * scale, theta=theta)
        rows += [(k + 1, *r) for r in zip(*fe_cea.model_rows(p, mu))]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "four.csv"
        fe_cea.write_fe_csv(path, rows)
        return median_time(lambda: fe_cea.fit_fe_modes(path), repeats=repeats)


#: The reference of every accuracy figure: DOP853 at these tolerances, from rest.
DOP853_REFERENCE = {"rtol": 1e-10, "atol": 1e-14}


def dop853_ydot(p, v, t_eval):
    """Y' of the mode ``p`` at disc speed ``v`` [m/s] and F_brake, from rest, at ``t_eval``
    [s] by DOP853 at :data:`DOP853_REFERENCE` (Python right-hand side: slow)."""
    import numpy as np
    from scipy.integrate import solve_ivp
    from brake_squeal import transient as T
    return solve_ivp(lambda t, s: T.rhs(p, s, v), (0, t_eval[-1]), np.zeros(4), method="DOP853",
                     t_eval=t_eval, **DOP853_REFERENCE).y[3]


def rel_error(ydot, ref):
    """max |Y' - ref| / max |ref| (the accuracy figure of the benchmarks)."""
    import numpy as np
    return float(np.abs(ydot - ref).max() / np.abs(ref).max())


def _bench_transient(quick=False):
    import numpy as np
    from scipy.integrate import solve_ivp
    from brake_squeal import transient as T
    from brake_squeal.params import ModelParams
    p = ModelParams()
    v = 2.5
    duration, r7, r5, r3 = (0.1, 2, 2, 1) if quick else (1.0, 7, 5, 3)
    T.warm_up()
    runs = [T.simulate(p, v, duration=duration, decimation=10) for _ in range(r7)]
    rtf = statistics.median(r.realtime_factor for r in runs)
    ns_per_step = statistics.median(r.wall_s / r.steps for r in runs) * 1e9
    runs80 = [T.simulate(p, v, duration=duration, steps_per_period=80, decimation=10) for _ in range(r5)]
    rtf80 = statistics.median(r.realtime_factor for r in runs80)

    # accuracy over 0.05 s against DOP853 at rtol 1e-10, and DOP853 at equal accuracy
    # (quick: over 0.01 s, and the timing on 0.05 s: DOP853 with a Python RHS is slow)
    t_acc, t_cmp = (0.01, 0.05) if quick else (0.05, 0.2)
    r40 = T.simulate(p, v, duration=t_acc)
    t_eval = r40.t[::25]
    f = lambda t, s: T.rhs(p, s, v)  # noqa: E731
    ref = dop853_ydot(p, v, t_eval)
    err40 = rel_error(r40.states[::25, 3], ref)
    r80 = T.simulate(p, v, duration=t_acc, steps_per_period=80)
    err80 = rel_error(r80.states[1::50, 3], ref)   # same times: 2x steps
    chosen = None
    for rtol in (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0, t_eval[-1]), np.zeros(4), method="DOP853", rtol=rtol,
                        atol=rtol * 1e-4, t_eval=t_eval)
        wall = time.perf_counter() - t0
        err = rel_error(sol.y[3], ref)
        if err <= err40:
            chosen = {"rtol": rtol, "error": err, "wall_s": wall, "nfev": int(sol.nfev)}
            break
    # time both on the same, longer problem (t_cmp) at the tolerance that matched the accuracy
    if chosen:
        t0 = time.perf_counter()
        solve_ivp(f, (0, t_cmp), np.zeros(4), method="DOP853", rtol=chosen["rtol"],
                  atol=chosen["rtol"] * 1e-4)
        chosen["wall_s_0_2s"] = time.perf_counter() - t0
    rk4_wall = median_time(lambda: T.simulate(p, v, duration=t_cmp, decimation=10), repeats=r7)
    ens = median_time(lambda: T.simulate_ensemble(p, np.linspace(0.5, 5.0, 8), duration=0.1,
                                                   decimation=10), repeats=r3)
    return {
        "realtime_factor_rk4_40": rtf, "realtime_factor_target": 50.0,
        "ns_per_step": ns_per_step, "realtime_factor_rk4_80": rtf80,
        "rel_error_0_05s_rk4_40": err40, "rel_error_0_05s_rk4_80": err80,
        "dop853_equal_accuracy": chosen,
        "ratio_to_dop853_equal_accuracy": (chosen["wall_s_0_2s"] / rk4_wall) if chosen else None,
        "ratio_target": 500.0,
        "ensemble_8_speeds_0_1s_wall_s": ens,
        "method": f"median of {r7} runs of {duration:g} s simulated at v = 2.5 m/s (decimation 10); error = max "
                  f"|Ydot - ref| / max |ref| over {t_acc:g} s vs DOP853 rtol 1e-10; DOP853 at the loosest "
                  "rtol in 1e-3..1e-9 matching RK4's error; ratio = DOP853 wall time (one run, python RHS) over "
                  f"RK4 median, both integrating {t_cmp:g} s of the same problem",
    }


#: ETD-RK4's steps per period in the kernel benchmark: as accurate as RK4 at 40 (both windows).
ETD_STEPS_PER_PERIOD = 24
#: Coalescence frequencies of the synthetic 8-mode bank of the kernel benchmark [Hz].
BANK8_FREQUENCIES_HZ = (4060.0, 5525.0, 7213.0, 8429.0, 9042.0, 11056.0, 11198.0, 11496.0)


def synthetic_bank(freqs=BANK8_FREQUENCIES_HZ, friction_law="paper"):
    """The paper's mode moved to each frequency: k1, k2 scaled by (f / 7168 Hz)^2 (theta kept)."""
    from brake_squeal.bank import Bank
    from brake_squeal.params import ModelParams
    p = ModelParams(friction_law=friction_law)
    modes = tuple(p.replace(k1=p.k1 * (f / 7168.0) ** 2, k2=p.k2 * (f / 7168.0) ** 2) for f in freqs)
    return Bank(tuple(f"m{int(f)}" for f in freqs), modes)


def _blocked_wall(integ, n_blocks, block_steps, decimation, out, out_mu, v=2.5, force=100.0):
    """Wall time of ``n_blocks`` advance calls of ``block_steps`` from rest (reused buffers)."""
    integ.state[:] = 0.0
    t0 = time.perf_counter()
    for _ in range(n_blocks):
        integ.advance(block_steps, v, force, decimation, out, out_mu)
    return time.perf_counter() - t0


def _bench_kernel(quick=False):
    """Single-mode kernel and the 8-mode bank kernel, side by side in one run."""
    import numpy as np
    from brake_squeal import transient as T
    from brake_squeal.params import ModelParams
    duration, repeats, block_samples = (0.1, 2, 1000) if quick else (1.0, 7, 1000)
    T.warm_up_bank()

    def measure(integ, decimation):
        n = integ.n_modes if hasattr(integ, "n_modes") else 0
        block = block_samples * decimation
        n_blocks = max(1, int(round(duration / (integ.dt * block))))
        shape = (block_samples, n, 4) if n else (block_samples, 4)
        out, out_mu = np.zeros(shape), np.zeros(shape[:-1])
        _blocked_wall(integ, 1, block, decimation, out, out_mu)             # warm-up
        wall = statistics.median(_blocked_wall(integ, n_blocks, block, decimation, out, out_mu)
                                 for _ in range(repeats))
        simulated = n_blocks * block * integ.dt
        res = {"realtime_factor": simulated / wall, "decimation": decimation,
               "simulated_s": simulated, "wall_s": wall}
        if not n:
            res["ns_per_step"] = wall / (n_blocks * block) * 1e9
            return res
        per_sample = integ.steps_per_sample(decimation)
        mode_steps = n_blocks * block_samples * int(per_sample.sum())
        res.update({"ns_per_mode_step": wall / mode_steps * 1e9,
                    "ns_per_reference_step": wall / (n_blocks * block) * 1e9,
                    "mode_steps_per_simulated_s": mode_steps / simulated,
                    "steps_per_sample": per_sample.tolist(),
                    "lane_utilisation": float(per_sample.sum()) / (integ.lanes * int(per_sample.max()))})
        return res

    t_acc = 0.01 if quick else 0.02
    t_nonlinear = 0.02 if quick else 0.05      # into the limit cycle (|Y'| 0.44 m/s at 0.05 s)

    def mode_errors(modes, run):
        """Each mode's Y' error of a run's samples vs DOP853 (:data:`DOP853_REFERENCE`)."""
        ydot = run.states[1:, :, 3] if run.states.ndim == 3 else run.states[1:, None, 3]
        return [rel_error(ydot[:, i], dop853_ydot(m, 2.5, run.t[1:])) for i, m in enumerate(modes)]

    def accuracy(res, modes, run):
        """The Y' error over ``t_acc``, the worst mode's, into the row beside the speed."""
        errs = mode_errors(modes, run)
        res.update({"rel_error_ydot_vs_dop853": max(errs), "accuracy_window_s": t_acc,
                    "accuracy_reference": f"DOP853 rtol {DOP853_REFERENCE['rtol']:g}, "
                                          f"atol {DOP853_REFERENCE['atol']:g}"})
        if len(errs) > 1:
            res["rel_error_ydot_vs_dop853_per_mode"] = errs
        return res

    def nonlinear_accuracy(res, p, **scheme):
        """The same error over ``t_nonlinear`` (the oscillation grown into the friction's
        nonlinearity), of one mode ``p`` (ModelParams) or a bank's worst mode."""
        if hasattr(p, "modes"):
            run, modes = T.simulate_bank(p, 2.5, duration=t_nonlinear, **scheme), p.modes
        else:
            run, modes = T.simulate(p, 2.5, duration=t_nonlinear, **scheme), [p]
        res.update({"rel_error_ydot_vs_dop853_nonlinear": max(mode_errors(modes, run)),
                    "nonlinear_window_s": t_nonlinear})
        return res

    p = ModelParams()
    dec = 5          # the node's: 8 samples per period at 40 steps per period
    single = accuracy(measure(T.Integrator(p), dec), [p],
                      T.simulate(p, 2.5, duration=t_acc, decimation=dec))
    single = nonlinear_accuracy(single, p, decimation=dec)
    single["coalescence_hz"] = T.reference_frequency_hz(p)
    # ETD-RK4 at 24 steps per period (8 samples per period at decimation 3): its accuracy
    # beside RK4's at 40, in both windows
    etd = {"steps_per_period": ETD_STEPS_PER_PERIOD, "method_name": "etd4"}
    etd.update(accuracy(measure(T.Integrator(p, steps_per_period=ETD_STEPS_PER_PERIOD, method="etd4"),
                                ETD_STEPS_PER_PERIOD // 8), [p],
                        T.simulate(p, 2.5, duration=t_acc, steps_per_period=ETD_STEPS_PER_PERIOD,
                                   decimation=ETD_STEPS_PER_PERIOD // 8, method="etd4")))
    etd = nonlinear_accuracy(etd, p, steps_per_period=ETD_STEPS_PER_PERIOD,
                             decimation=ETD_STEPS_PER_PERIOD // 8, method="etd4")
    bank = synthetic_bank()
    b8 = accuracy(measure(T.BankIntegrator(bank), dec), bank.modes,
                  T.simulate_bank(bank, 2.5, duration=t_acc, decimation=dec))
    b8["frequencies_hz"] = [float(f) for f in T.BankIntegrator(bank).frequencies_hz]
    b8 = nonlinear_accuracy(b8, bank, decimation=dec)
    # the same bank under ETD-RK4 at 24 steps per period of each mode (decimation 3: the same
    # 8 samples per period of the highest mode), both windows beside RK4's at 40
    edec = ETD_STEPS_PER_PERIOD // 8
    b8_etd = {"steps_per_period": ETD_STEPS_PER_PERIOD, "method_name": "etd4"}
    b8_etd.update(accuracy(
        measure(T.BankIntegrator(bank, ETD_STEPS_PER_PERIOD, method="etd4"), edec), bank.modes,
        T.simulate_bank(bank, 2.5, duration=t_acc, steps_per_period=ETD_STEPS_PER_PERIOD,
                        decimation=edec, method="etd4")))
    b8_etd = nonlinear_accuracy(b8_etd, bank, steps_per_period=ETD_STEPS_PER_PERIOD,
                                decimation=edec, method="etd4")
    for row, ref in ((etd, single), (b8_etd, b8)):
        row["as_accurate_as_rk4_40"] = bool(
            row["rel_error_ydot_vs_dop853"] <= ref["rel_error_ydot_vs_dop853"]
            and row["rel_error_ydot_vs_dop853_nonlinear"] <= ref["rel_error_ydot_vs_dop853_nonlinear"])
        row["error_ratio_to_rk4_40"] = [row["rel_error_ydot_vs_dop853"] / ref["rel_error_ydot_vs_dop853"],
                                        row["rel_error_ydot_vs_dop853_nonlinear"]
                                        / ref["rel_error_ydot_vs_dop853_nonlinear"]]
    b8_d1 = measure(T.BankIntegrator(bank), 1)
    b8_signed = measure(T.BankIntegrator(synthetic_bank(friction_law="signed")), dec)
    single_signed = measure(T.Integrator(p.replace(friction_law="signed")), dec)
    one_call = [T.simulate_bank(bank, 2.5, duration=duration, decimation=dec)
                for _ in range(1 if quick else 3)]
    return {
        "single_mode": single,
        "single_mode_etd4": etd,
        "realtime_factor_target_single_mode": 200.0,
        "bank_8_modes": b8,
        "bank_8_modes_etd4": b8_etd,
        "realtime_factor_target_8_modes": 60.0,          # issue 23 (20x before it)
        "speedup_per_mode_step": single["ns_per_step"] / b8["ns_per_mode_step"],
        "bank_8_modes_decimation_1": b8_d1,
        "bank_8_modes_signed_law": b8_signed,
        "single_mode_signed_law": single_signed,
        "simulate_bank_8_modes_realtime_factor": statistics.median(r.realtime_factor for r in one_call),
        "method": (f"median of {repeats} runs of {duration:g} s simulated at v = 2.5 m/s, F = 100 N, "
                   f"40 steps per period of each mode, from rest, in advance() blocks of "
                   f"{block_samples} output samples into reused buffers (as the node does), one "
                   f"pinned core; bank: the paper's mode with k1, k2 scaled by (f/7168 Hz)^2 to the "
                   f"listed frequencies, one BankIntegrator (SIMD across modes); ns_per_mode_step = "
                   f"wall / steps summed over the modes; simulate_bank: one call, median of "
                   f"{len(one_call)}; rel_error_ydot_vs_dop853 = max |Ydot - ref| / max |ref| "
                   f"over the first {t_acc:g} s at the output samples (the worst mode for the "
                   f"bank), ref = DOP853 at rtol {DOP853_REFERENCE['rtol']:g}; _nonlinear: the "
                   f"same over {t_nonlinear:g} s (every step); single_mode_etd4: ETD-RK4 at "
                   f"{ETD_STEPS_PER_PERIOD} steps per period, decimation {ETD_STEPS_PER_PERIOD // 8} "
                   f"(8 samples per period, as RK4's 40 at 5); bank_8_modes_etd4: the bank the same "
                   f"way (its ETD bank kernel), errors the worst mode's"),
    }


def _bench_recording(quick=False):
    import tempfile
    from pathlib import Path

    from brake_squeal.bag import writer as R
    from brake_squeal.bag.reader import Bag
    from brake_squeal.sim.cdr import pack_vibration
    type_name, topic = TOPICS["vibration"].type_name, resolve("vibration")
    # x, y, x_dot, y_dot, friction_coefficient, sliding_speed, brake_force, window_s,
    # y_dot_peak, y_dot_rms, dominant_freq_hz
    data = pack_vibration(1, 0, (1e-4, 2e-6, 3.0, 0.3, 0.4, 2.5, 100.0, 0.01, 0.4, 0.3, 7180.0))
    n, repeats = (5_000, 1) if quick else (100_000, 3)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for comp in ("zstd", "lz4", "none"):
            path = Path(d) / f"b_{comp}.mcap"

            def write(path=path, comp=comp):
                w = R.BagWriter(path, compression=comp, overwrite=True)
                w.add_topic(topic, type_name)
                for i in range(n):
                    w.write(topic, data, i * 1_000_000)
                w.close()
            wall = median_time(write, repeats=repeats)
            out[comp] = {"messages_per_s": n / wall, "MB_per_s": n * len(data) / wall / 1e6,
                         "file_MB": path.stat().st_size / 1e6}
        read = median_time(lambda: sum(1 for _ in Bag(Path(d) / "b_zstd.mcap").messages()),
                           repeats=repeats)
        out["read_messages_per_s"] = n / read
    out["method"] = (f"{n} VibrationState messages ({len(data)} B CDR each) through BagWriter "
                     f"(1 MiB chunks, flush every 1 s), median of {repeats}; read = bagfile linear scan")
    return out


def _synthetic_inputs(path, seconds=10.0, rate_hz=1000.0):
    """A decelerating bench run (5 -> 0.5 m/s at 1 MPa), inputs only, written with the project's writer."""
    from brake_squeal.bag import writer as R
    from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
    w = R.BagWriter(path, overwrite=True)
    tp, tw = resolve("pressure"), resolve("wheel")
    for key, name in (("pressure", tp), ("wheel", tw)):
        w.add_topic(name, TOPICS[key].type_name, TOPICS[key].qos)
    n = int(seconds * rate_hz)
    t0 = 1_800_000_000 * 10**9
    for i in range(n):
        t = t0 + int(i * 1e9 / rate_hz)
        sec, nsec = divmod(t, 10**9)
        v = 5.0 - 4.5 * i / n
        w.write(tp, pack_fluid_pressure(sec, nsec, 1e6), t)
        w.write(tw, pack_joint_state(sec, nsec, "wheel", v / 0.1), t)
    w.close()


#: resimulate's speed targets [x real time]: one mode, the 8-mode example bank (issue 23).
RESIMULATE_TARGET_X, RESIMULATE_BANK8_TARGET_X = 50.0, 20.0


def _bench_replay_resim(quick=False, domain_id=None):
    import tempfile
    from pathlib import Path

    from brake_squeal.bag.resimulate import resimulate
    from brake_squeal.params import PAPER_PARAMS_FILE
    seconds, repeats = (2.0, 1) if quick else (10.0, 3)
    bank_file = PAPER_PARAMS_FILE.parent / "bank_example.yaml"
    out = {}
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "inputs.mcap"
        _synthetic_inputs(src, seconds=seconds)
        for key, params in (("resimulate_x_realtime", None), ("resimulate_bank8_x_realtime", bank_file)):
            resimulate(src, params_file=params, out=Path(d) / "warm.mcap", overwrite=True)  # compiled
            runs = [resimulate(src, params_file=params, out=Path(d) / f"r{i}.mcap", overwrite=True)
                    for i in range(repeats)]
            out[key] = statistics.median(r.speedup for r in runs)
            # with the recording's read: what the user waits for
            out[key.replace("_x_", "_end_to_end_x_")] = statistics.median(r.total_speedup for r in runs)
        out["resimulate_x_realtime_target"] = RESIMULATE_TARGET_X
        out["resimulate_bank8_x_realtime_target"] = RESIMULATE_BANK8_TARGET_X
        out["resimulate_bank8_params_file"] = str(bank_file)
        out["resimulate_recording_s"] = runs[0].recording_s
        try:
            from brake_squeal.ros.replay import replay
            from brake_squeal.ros.util import ensure_ros_home
            ensure_ros_home()
            import rclpy
            rclpy.init(domain_id=domain_id)
            try:
                st = replay(src, rate=1000.0)
            finally:
                rclpy.try_shutdown()
            out["replay_max_x_realtime"] = st.recording_s / st.wall_s
            out["replay_messages_per_s"] = sum(st.published.values()) / st.wall_s
        except Exception as exc:  # noqa: BLE001 - report, do not fail the other figures
            out["replay_error"] = f"{type(exc).__name__}: {exc}"
    out["method"] = (f"{seconds:g} s of 2 x 1 kHz recorded inputs (5 -> 0.5 m/s at 1 MPa); resimulate "
                     f"(the paper's mode, and the 8-mode example bank): median of {repeats} after a "
                     "warm-up run "
                     "(node schedule, 2 ms ticks, outputs written to MCAP; x_realtime: the simulation "
                     "and its writing, end_to_end: with the recording's read, the whole call); replay: --rate 1000 "
                     "(as fast as the publisher goes, no subscriber)")
    return out


#: Measured load of each node run of the ``node`` section [s] (full / ``--quick``).
NODE_RUN_S, NODE_RUN_QUICK_S = 60.0, 3.0
#: Issue 23: the node at its defaults (wake on input) within this share of one core [%].
NODE_CPU_TARGET_PERCENT = 20.0


#: Audio the detector benchmark analyses [s] (48 kHz mono).
DETECTOR_AUDIO_S, DETECTOR_AUDIO_QUICK_S = 60.0, 4.0


def _bench_detector(quick=False):
    """The J2521 detector's throughput on one core at 48 kHz mono: whole arrays (``detect``,
    what ``analyze --measured`` runs) and the node's path (``pcm.decode`` then
    ``Detector.feed`` in audio_capture-like chunks of 1024 S16LE samples)."""
    import numpy as np
    from brake_squeal import pcm
    from brake_squeal.squeal_detector import Detector, DetectorConfig, detect
    rate, seconds = 48000.0, DETECTOR_AUDIO_QUICK_S if quick else DETECTOR_AUDIO_S
    n = int(rate * seconds)
    t = np.arange(n) / rate
    x = 0.05 * np.sin(2 * np.pi * 2500.0 * t) + 0.005 * np.random.default_rng(1).standard_normal(n)
    data, _ = pcm.encode(x, "S16LE")
    config = DetectorConfig(sample_rate_hz=rate, pa_per_full_scale=20.0,
                            clip_limits_fs=pcm.clip_limits_fs("S16LE"))
    repeats = 1 if quick else 3
    whole = median_time(lambda: detect(x, config), repeats=repeats)
    chunk = 2 * 1024

    def stream():
        det = Detector(config)
        for a in range(0, len(data), chunk):
            det.feed(pcm.decode(data[a:a + chunk], "S16LE")[0])
    streamed = median_time(stream, repeats=repeats)
    return {"audio_s": seconds, "sample_rate_hz": rate,
            "detect_audio_s_per_s": seconds / whole,
            "stream_audio_s_per_s": seconds / streamed,
            "stream_cpu_percent_at_real_time": 100.0 * streamed / seconds,
            "method": f"median of {repeats} runs on one core: {seconds:g} s of a 2.5 kHz tone in "
                      "white noise at 48 kHz; detect over the whole array (blocks), and the node's "
                      "path: decode + Detector.feed per 1024-sample S16LE chunk"}


def _bench_node(quick=False, domain_id=None):
    """The node at its defaults (wake on input) with the paper's mode and with the 8-mode
    example bank, the paper's mode with ``--periodic`` (a step per block_period only, the
    default before issue 23), with a 48 kHz microphone (its CPU with the J2521 detector
    at work) and with a subscriber to its 1 kHz state stream (as a Foxglove plot; the node
    assembles and publishes states only for a subscriber or a recording), and the latency
    floor (an rclpy echo in the node's place, :mod:`brake_squeal.ros.bench_programs.echo_floor`), in the same run (one after the
    other, on ``domain_id`` if given). ``targets`` are issue 23's at defaults: CPU, p50 and
    p99 latency against the floor of the same run, and the bank's CPU ratio; ``met`` says
    which hold in this run."""
    from brake_squeal.params import PAPER_PARAMS_FILE
    from brake_squeal.ros.node_latency import bench_node
    kw = {"duration": NODE_RUN_QUICK_S if quick else NODE_RUN_S, "domain_id": domain_id}
    single = bench_node(**kw)
    # the bank squeals below 6.66 m/s (its highest mode, mode_35): step across that
    bank = bench_node(params_file=PAPER_PARAMS_FILE.parent / "bank_example.yaml",
                      speeds=(6.0, 7.5), **kw)
    periodic = bench_node(node_args=["--periodic"], **kw)
    mic = bench_node(mic_rate_hz=48000.0, **kw)
    heard = bench_node(state_subscriber=True, **kw)
    floor = bench_node(floor=True, **kw)
    cpu = single["node_cpu_percent_one_core"]
    targets = {"cpu_percent_one_core": NODE_CPU_TARGET_PERCENT,
               "latency_p50_ms": floor["latency_ms"]["p50"] + 0.25,
               "latency_p99_ms": floor["latency_ms"]["p99"] + 0.5,
               "bank8_cpu_ratio": 1.3}
    ratio = bank["node_cpu_percent_one_core"] / cpu
    met = {"cpu_percent_one_core": cpu <= targets["cpu_percent_one_core"],
           "cpu_not_above_periodic": cpu <= periodic["node_cpu_percent_one_core"],
           "latency_p50_ms": single["latency_ms"]["p50"] <= targets["latency_p50_ms"],
           "latency_p99_ms": single["latency_ms"]["p99"] <= targets["latency_p99_ms"],
           "bank8_cpu_ratio": ratio <= targets["bank8_cpu_ratio"],
           "bank8_cpu_percent_one_core": bank["node_cpu_percent_one_core"] <= 1.3 * targets[
               "cpu_percent_one_core"],
           "bank8_latency_p50_ms": bank["latency_ms"]["p50"] <= targets["latency_p50_ms"],
           "bank8_latency_p99_ms": bank["latency_ms"]["p99"] <= targets["latency_p99_ms"]}
    return {**single, "bank8": bank, "bank8_cpu_ratio": ratio,
            "bank8_cpu_ratio_target": targets["bank8_cpu_ratio"],
            "periodic": periodic,
            "periodic_cpu_ratio": periodic["node_cpu_percent_one_core"] / cpu,
            "microphone_48k": mic,
            "microphone_cpu_delta_percent": mic["node_cpu_percent_one_core"] - cpu,
            "with_state_subscriber": heard,
            "state_subscriber_cpu_delta_percent": heard["node_cpu_percent_one_core"] - cpu,
            "latency_floor": floor, "targets": targets, "met": met}


@contextlib.contextmanager
def _all_cpus():
    """Widen the CPU affinity of every thread of this process (the bench pins to one; threads
    started since, such as numba's, inherit that) to every CPU, and numba's thread count to
    its pool's, while inside; restored after."""
    if not hasattr(os, "sched_setaffinity"):
        yield
        return
    every = set(range(os.cpu_count() or 1))
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    pinned = {}
    for tid in tids:
        try:
            pinned[tid] = os.sched_getaffinity(tid)
            os.sched_setaffinity(tid, every)
        except OSError:
            pass
    import numba
    threads = numba.get_num_threads()
    numba.set_num_threads(min(len(every), numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(threads)
        for tid, cpus in pinned.items():
            with contextlib.suppress(OSError):
                os.sched_setaffinity(tid, cpus)


def _first_of_each_section(schedule):
    """The schedule cut to the first application of each of its sections (``--quick``)."""
    import dataclasses
    firsts = {}
    for app in schedule:
        firsts.setdefault(app.section, app)
    return dataclasses.replace(schedule, applications=tuple(firsts.values()))


def _lanes_ns_per_step(members=64, segments=36, samples=115):
    """The single-mode SIMD-lane kernel (:func:`brake_squeal.transient.run_ensemble_block`) on
    numba's threads: CPU ns per lane-step (median of 5 runs) and the thread count."""
    import numba
    import numpy as np
    from brake_squeal import transient
    from brake_squeal.params import ModelParams
    p = ModelParams()
    dt = transient.default_dt(p)
    pvs = np.tile(transient.param_vector(p), (members, 1))
    dts = np.full(members, dt)
    seg_v = np.full((members, segments), 2.5)
    seg_f = np.full((members, segments), 100.0)
    counts = np.full((members, segments), samples, dtype=np.int64)
    out = np.zeros((members, segments * samples))
    status = np.zeros(members, dtype=np.int64)

    def run():
        transient.run_ensemble_block(np.zeros((members, 4)), pvs, dts, seg_v, seg_f, counts, 5, out,
                                     status)
    run()
    cpu = []
    for _ in range(5):          # CPU time of every thread: what others on the machine take is not in it
        c0 = time.process_time()
        run()
        cpu.append(time.process_time() - c0)
    return statistics.median(cpu) / (members * segments * samples * 5) * 1e9, numba.get_num_threads()


def _bench_matrix(quick=False):
    """The shipped J2521-style matrix (`brake-squeal matrix`), on every CPU of the machine.

    The one section that is not pinned to one core: the run goes where the command sends it
    (:func:`brake_squeal.batch.dyno.matrix_workers`: in process with numba's threads on every
    CPU for small work, else an embedded Dask cluster of one worker process per CPU); the
    affinity is widened for it and restored after. Per-core throughput from the wall time
    and from the CPU time (this process and its workers, ``RUSAGE_CHILDREN``). The kernel's
    floor: the schedule's RK4 lane-steps (every application, repeats too) at the lane
    kernel's own ns per lane-step, over the CPUs. ``quick``: the first application
    of each section of the schedule (every kind of application).
    """
    import resource
    from brake_squeal.noise_report import summarize
    from brake_squeal.schedule import load_schedule
    from brake_squeal.batch.executor import default_workers, open_executor
    from brake_squeal.batch.dyno import load_inputs, matrix_workers, run_matrix, simulated_work
    with _all_cpus():
        schedule = load_schedule("j2521")
        if quick:
            schedule = _first_of_each_section(schedule)
        bank, config, table = load_inputs()
        cores = default_workers()
        kernel_ns, threads = _lanes_ns_per_step(members=16 if quick else 64)
        work = simulated_work(schedule, bank, config, table)
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        s0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        workers = matrix_workers(schedule, bank, config, table)
        with open_executor(workers) as ex:
            results, wall = run_matrix(schedule, bank, config, table, executor=ex)
            engine = ex.describe()
        outside = time.perf_counter() - t0
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        s1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime
           + s1.ru_utime + s1.ru_stime - s0.ru_utime - s0.ru_stime)
    summary = summarize(results, wall)
    n = len(results)
    return {
        "schedule": schedule.name, "applications": n, "simulated_s": schedule.simulated_s,
        "squealing": summary["squealing"], "occurrence_percent": summary["occurrence_percent"],
        "workers": workers, "engine": engine["kind"], "numba_threads": threads, "cores": cores,
        "wall_s": wall, "outside_wall_s": outside, "wall_target_s": 10.0, "cpu_s": cpu,
        "applications_per_s": n / wall,
        "applications_per_s_per_core": n / wall / cores,
        "applications_per_cpu_s": n / cpu if cpu > 0 else None,
        "realtime_factor": schedule.simulated_s / wall,
        **work,
        "kernel_ns_per_lane_step": kernel_ns,
        "kernel_floor_s": work["schedule_lane_steps"] * kernel_ns * 1e-9 / cores,
        "kernel_floor_integrated_s": work["lane_steps"] * kernel_ns * 1e-9 / cores,
        "ns_per_lane_step_end_to_end": wall * cores / work["lane_steps"] * 1e9,
        "method": ("one run of the shipped schedule" + (" cut to the first application of each "
                                                          "section" if quick else "")
                   + " with the paper's parameters, transient from rest, where "
                   "`brake-squeal matrix` runs it (engine: in process on numba's threads or an "
                   "embedded Dask cluster of one worker per CPU); repeats of an application "
                   "(same bank, same inputs) simulated once (distinct_*); wall_s is the run's, "
                   "outside_wall_s adds choosing and starting the engine; cpu_s = CPU time of "
                   "this process and its workers; kernel_ns_per_lane_step: the SIMD-lane kernel "
                   "alone (64 members, 2.5 m/s, median of 5), CPU time of its threads; kernel_floor_s: the "
                   "schedule's lane-steps (repeats too) at that speed over the cores; "
                   "kernel_floor_integrated_s: the distinct applications' lane-steps"),
    }


#: Child of :func:`_bench_simulate_end_to_end`: start-up (imports, the parser with its command
#: groups, kernel load), then the
#: command as a user runs it, timed from after the start-up to its return.
_E2E_CHILD = """
import contextlib, io, json, sys, time
t0 = time.perf_counter()
from brake_squeal.cli import build_parser, dispatch
from brake_squeal import transient
parser = build_parser()          # imports every command group
transient.warm_up()
t1 = time.perf_counter()
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    dispatch(parser, ["simulate", "--speed", "2.5", "--json", "--duration", sys.argv[1]])
t2 = time.perf_counter()
print(json.dumps({"startup_s": t1 - t0, "command_s": t2 - t1,
                  "kernel_s": json.loads(buf.getvalue())["wall_s"]}))
"""


def _bench_simulate_end_to_end(quick=False):
    """``brake-squeal simulate --duration D --json`` in a fresh process: its real-time factor
    beyond start-up (D over the command's wall time once the interpreter, the package and the
    compiled kernel are loaded) against the kernel's own; start-up reported beside it."""
    import json as _json
    import subprocess
    import sys
    rounds = 1 if quick else 7
    res = {}
    for duration in (10.0, 30.0):
        runs = [_json.loads(subprocess.run([sys.executable, "-c", _E2E_CHILD, repr(duration)],
                                           capture_output=True, text=True, check=True).stdout)
                for _ in range(rounds)]
        command = statistics.median(r["command_s"] for r in runs)
        kernel = statistics.median(r["kernel_s"] for r in runs)
        res[f"{duration:g}s"] = {"kernel_realtime_factor": duration / kernel,
                                 "process_realtime_factor": duration / command,
                                 "ratio": kernel / command,
                                 "startup_s": statistics.median(r["startup_s"] for r in runs)}
    res["ratio_target"] = 0.8
    res["method"] = (f"{rounds} fresh processes per duration, medians; process factor = D / wall "
                     "time of the command (parse, run, JSON) after imports, parser and kernel load (start-up, "
                     "~0.5-1 s on this VM, and interpreter teardown do not depend on D and are excluded); "
                     "kernel factor from the run's JSON wall_s")
    return res


_STUDY_DOC = {"seed": 1,
              "parameters": {"mu_s": {"dist": "normal", "mean": 0.4625, "std": 0.02},
                             "k1": {"dist": "uniform", "low": 2.30e9, "high": 2.43e9},
                             "theta": {"dist": "lognormal", "median": 0.0018, "sigma": 0.2}},
              "operating_points": {"speed": [0.5, 1.0, 2.0, 3.0, 4.0], "pressure": [0.5e6, 1.0e6]}}


#: Sizes of the ``study`` section: batched samples, per-point pairs, the linear study's
#: samples, the transient study's samples and run length [s], repeats (best of).
STUDY_SIZES = {"batched": 100_000, "per_point": 2000, "linear": 5000, "transient": 160,
               "transient_s": 0.3, "repeats": 3}
STUDY_SIZES_QUICK = {"batched": 2000, "per_point": 100, "linear": 200, "transient": 8,
                     "transient_s": 0.05, "repeats": 1}


def _bench_study(quick=False):
    """Parameter studies: the batched assessment against the per-point path (one core, the
    same run), the issue's 5,000 x 10 linear study on the embedded cluster, and the speed-up
    of 2 Dask workers over 1 on a transient-criterion study (``quick``: the same steps with
    :data:`STUDY_SIZES_QUICK`; the keys keep the full sizes' names)."""
    from brake_squeal.bank import Bank
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    bank, config = Bank.of(ModelParams()), NodeConfig()
    size = STUDY_SIZES_QUICK if quick else STUDY_SIZES
    rates, about = _study_assessment_rates(size, bank, config)
    with _all_cpus():
        runs, spec5, spec_t = _study_runs(size, bank, config)
    return {
        **rates, **runs,
        "transient_study": f"{spec_t.samples} samples x {len(spec_t.operating_points)} points, "
                           f"{spec_t.duration_s:g} s runs, 4 samples per task",
        "speedup_2_over_1": runs["transient_1_worker_s"] / runs["transient_2_workers_s"],
        "speedup_target": 1.6,
        "method": f"assessments: assess_grid over {about[0]:,} samples x {about[1]} operating "
                  f"points, best of {size['repeats']}, "
                  "pinned to one core; per point: stability.operating_point (LAPACK eigvals, the Hopf "
                  f"point precomputed as the node caches it) over {about[2]} of the same pairs, best of "
                  f"{size['repeats']}, same run. {spec5.samples} x {len(spec5.operating_points)} (the "
                  "study_5000x10 keys): brake-squeal study's default "
                  "embedded cluster (one worker process per CPU), total = cluster start + study + "
                  "close. Speed-up: embedded clusters of 1 and 2 worker processes, wall time of the "
                  "study after a warm-up task per worker (cluster start excluded, stated apart)",
    }


def _study_assessment_rates(size, bank, config):
    """Assessments per second on one core (this process is pinned), the batched compiled
    path and the per-point LAPACK reference side by side: (figures, (samples, operating
    points, per-point pairs))."""
    import numpy as np
    from brake_squeal import assessment, cea, stability
    from brake_squeal.batch import study as st
    from brake_squeal.params import ModelParams
    spec = st.parse_spec({**_STUDY_DOC, "samples": size["batched"]}, bank)
    values = st.draw(spec, 0, spec.samples)
    pv, _valid = st.param_rows(spec, bank, values)
    speeds = np.array([v for v, _ in spec.operating_points])
    forces = np.array([p * config.force_per_pascal for _, p in spec.operating_points])
    assessment.assess_grid(pv[:10], speeds, forces)             # load the compiled kernel
    batched = []
    for _ in range(size["repeats"]):
        t0 = time.perf_counter()
        g, _f = assessment.assess_grid(pv, speeds, forces)
        batched.append(time.perf_counter() - t0)
    n_point = size["per_point"]
    plist = [ModelParams().replace(mu_s=float(values[i, 0]), k1=float(values[i, 1]),
                                   theta=float(values[i, 2])) for i in range(n_point // speeds.size)]
    hopfs = [cea.hopf_point(p, 0.0, 5.0) for p in plist]       # cached per mode, as the node does
    point = []
    for _ in range(size["repeats"]):
        t0 = time.perf_counter()
        ref = np.array([[stability.operating_point(p, v, f, h).max_real_part
                         for v, f in zip(speeds, forces)] for p, h in zip(plist, hopfs)])
        point.append(time.perf_counter() - t0)
    per_s, point_per_s = g.size / min(batched), ref.size / min(point)
    return ({"assessments_per_s_one_core": per_s, "assessments_target_per_s": 1_000_000,
             "batched_assessments": g.size, "batched_wall_s": min(batched),
             "per_point_assessments_per_s": point_per_s, "per_point_us": 1e6 / point_per_s,
             "batched_over_per_point": per_s / point_per_s,
             "max_abs_growth_difference_per_s": float(np.abs(ref - g[:len(plist)]).max())},
            (spec.samples, speeds.size, ref.size))


def _study_runs(size, bank, config):
    """The issue's study on the embedded cluster (every CPU, start-up stated) and in process,
    and a transient study on 1 and 2 workers: (figures, the linear spec, the transient spec)."""
    import numpy as np
    from brake_squeal.batch import study as st
    from brake_squeal.batch.executor import Executor, open_executor
    spec5 = st.parse_spec({**_STUDY_DOC, "samples": size["linear"]}, bank)
    t0 = time.perf_counter()
    with open_executor() as ex:
        r = st.run_study(spec5, bank, config, ex)
        start_s, workers = ex.start_s, ex.workers
    total5 = time.perf_counter() - t0
    t0 = time.perf_counter()
    r1 = st.run_study(spec5, bank, config, Executor("in-process", 1))
    inproc5 = time.perf_counter() - t0
    same = all(np.array_equal(r.arrays[k], r1.arrays[k], equal_nan=True) for k in r.arrays)
    # 2 workers over 1: a transient study (compute-bound, small results)
    spec_t = st.parse_spec({**_STUDY_DOC, "samples": size["transient"], "criterion": "transient",
                            "transient": {"duration_s": size["transient_s"]}}, bank)
    walls, starts = {}, {}
    for n in (1, 2):
        with open_executor(n) if n > 1 else _one_worker_cluster() as ex:
            st.run_study(st.parse_spec({**_STUDY_DOC, "samples": 2 * n, "criterion": "transient",
                                        "transient": {"duration_s": 0.05}}, bank),
                         bank, config, ex, 1)         # load the kernels in every worker
            rt = st.run_study(spec_t, bank, config, ex, 4)
            walls[n], starts[n] = rt.wall_s, ex.start_s
    return ({"study_5000x10_total_s": total5, "study_5000x10_target_s": 5.0,
             "study_5000x10_cluster_start_s": start_s, "study_5000x10_wall_s": r.wall_s,
             "study_5000x10_workers": workers, "study_5000x10_in_process_s": inproc5,
             "study_5000x10_same_as_in_process": same,
             "transient_1_worker_s": walls[1], "transient_2_workers_s": walls[2],
             "cluster_start_1_worker_s": starts[1], "cluster_start_2_workers_s": starts[2]},
            spec5, spec_t)


@contextlib.contextmanager
def _one_worker_cluster():
    """An embedded cluster of one worker process (``open_executor(1)`` runs in process)."""
    from brake_squeal.batch import executor
    ex = executor.embedded_cluster(1)
    try:
        yield ex
    finally:
        ex.close()


#: Sizes of the ``calibrate`` section (full / ``--quick``): parameter sets x applications.
CALIBRATE_SIZES, CALIBRATE_SIZES_QUICK = (10_000, 2000), (1000, 200)


def _bench_calibrate(quick=False):
    """The objective of ``calibrate`` (free mu_s and a k1,k2 scale) over N Sobol sets x A drags
    (synthetic: measured squeal and frequency of a truth), on an embedded cluster of 2 workers
    (a warm-up task each first), and in process on one core."""
    import numpy as np
    from brake_squeal import assessment
    from brake_squeal.bank import Bank
    from brake_squeal.batch import calibrate as C
    from brake_squeal.batch import calibrate_search as S
    from brake_squeal.batch.executor import Executor, open_executor
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    from brake_squeal.temperature import TemperatureTable
    n, a = CALIBRATE_SIZES_QUICK if quick else CALIBRATE_SIZES
    bank, config = Bank.of(ModelParams(c1=20.0, c2=20.0)), NodeConfig()
    truth = ModelParams(c1=20.0, c2=20.0, mu_s=0.4425, k1=2.436774e9, k2=2.148374e9)
    rng = np.random.default_rng(1)
    v, p = rng.uniform(1.5, 3.5, a), rng.uniform(0.5e6, 1.5e6, a)
    g, f = assessment.assess_grid(assessment.param_matrix([truth]), v, p * config.force_per_pascal)
    apps = [{"kind": "drag", "speed_from": v[j], "speed_to": v[j], "duration_s": 1.0,
             "pressure_pa": p[j], "temperature_c": float("nan"), "measured_squeal": g[0, j] >= 6.0,
             "measured_freq_hz": f[0, j]} for j in range(a)]
    free = C.parse_free(["mu_s"], ["k1,k2"], bank, TemperatureTable())
    prob = C.build_problem(apps, bank, config, TemperatureTable(), free, 3.0)
    values = S.sobol_points(n, 0, 0, [0.41625, 0.95], [0.50875, 1.05])
    t0 = time.perf_counter()
    ref = C.evaluate_chunk(prob, values[:S.CHUNK_SAMPLES])
    one = time.perf_counter() - t0
    with _all_cpus(), open_executor(2) as ex:
        ex.map(C.evaluate_chunk, (prob,), [values[:2], values[2:4]])      # load the kernels
        t0 = time.perf_counter()
        out = S.evaluate(ex, prob, values)
        wall, start = time.perf_counter() - t0, ex.start_s
    same = all(np.array_equal(out[k][:S.CHUNK_SAMPLES], ref[k], equal_nan=True) for k in ref)
    return {"parameter_sets": n, "applications": a, "assessments": n * a, "wall_s": wall,
            "wall_target_s": 10.0, "assessments_per_s": n * a / wall, "workers": 2,
            "cluster_start_s": start, "one_core_assessments_per_s": ref["errors"].size * a / one,
            "same_as_in_process": same,
            "method": f"calibrate's objective (evaluate_chunk: assess_grid of every set at every "
                      f"application, then the margins and frequency errors) over {n:,} Sobol sets "
                      f"x {a:,} drags in chunks of {S.CHUNK_SAMPLES} on an embedded cluster of 2 "
                      "worker processes (a warm-up task each, cluster start excluded, stated "
                      f"apart); one core: one chunk in process, one run"}


def _bench_scaling(quick=False, domain_id=None, earlier=None):
    """How each cost grows with its size (:mod:`brake_squeal.ros.bench_scaling`): the node's
    CPU against modes, the matrix against applications, resimulate against the recording's
    length, a study against samples; the matrix section's run of this invocation (in
    ``earlier``, the sections run so far) is the whole schedule's point."""
    from brake_squeal.ros.bench_scaling import bench_scaling
    return bench_scaling(quick=quick, domain_id=domain_id,
                         matrix_section=(earlier or {}).get("matrix"))


#: Benchmark sections by name, in run order: ``fn(quick=False)``; those in
#: :data:`DDS_SECTIONS` also take ``domain_id`` (the ROS_DOMAIN_ID of their DDS traffic),
#: those in :data:`READING_SECTIONS` ``earlier`` (the sections already run in this invocation).
SECTIONS = {"fit": _bench_fit, "transient": _bench_transient, "kernel": _bench_kernel,
            "recording": _bench_recording, "detector": _bench_detector,
            "replay_resimulate": _bench_replay_resim, "node": _bench_node,
            "matrix": _bench_matrix, "study": _bench_study, "calibrate": _bench_calibrate,
            "simulate_end_to_end": _bench_simulate_end_to_end, "scaling": _bench_scaling}
#: The sections that talk over DDS (the replay, the node runs).
DDS_SECTIONS = ("replay_resimulate", "node", "scaling")
#: The sections that read the figures of the sections run before them in the same invocation.
READING_SECTIONS = ("scaling",)


def _domain_id(text):
    """argparse type of ``--domain-id``: an int in 0-232."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"expected an integer in 0-232, got {text!r}")
    return value


#: What :func:`reference_ms` runs: fixed pure-Python arithmetic (the interpreter's speed).
REFERENCE_WORKLOAD = "sum(i * i) over 500,000 ints, CPU time, median of 3 (on the bench's pinned CPU)"


def reference_ms():
    """The CPU time of a fixed workload now [ms] (:data:`REFERENCE_WORKLOAD`): how fast this
    machine runs Python at this moment. Measured before and after each section, so that a
    section's figures can be read against the machine's speed in the same minute (on a
    shared VM it varies by 2x within minutes, and every CPU-time figure with it)."""
    runs = []
    for _ in range(3):
        t = time.thread_time()
        s = 0
        for i in range(500_000):
            s += i * i
        runs.append(1e3 * (time.thread_time() - t))
    return statistics.median(runs)


def _machine():
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "pinned_cpu": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None}


def main(argv=None):
    """Run the benchmarks and print one JSON object.

    Parameters
    ----------
    argv : list of str, optional
        ``[--json] [--quick] [--only SECTION ...] [--domain-id N]``.

    Returns
    -------
    int
        Exit code.
    """
    ap = argparse.ArgumentParser(prog="bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="JSON on stdout (the default output)")
    ap.add_argument("--only", nargs="+", choices=sorted(SECTIONS), help="run these sections only")
    ap.add_argument("--quick", action="store_true",
                    help="small sizes (few repeats, short runs, one application per schedule section, "
                         f"few study samples, {NODE_RUN_QUICK_S:g} s node runs): the same code and JSON "
                         "keys, figures that are not benchmarks (for the test suite)")
    ap.add_argument("--domain-id", type=_domain_id, default=None, metavar="N",
                    help="ROS_DOMAIN_ID of the DDS sections (default: the node runs on a random id "
                         "in 140-160, the replay on $ROS_DOMAIN_ID)")
    args = ap.parse_args(argv)
    # numba's pool is sized when it is imported: every CPU (the matrix section runs on them),
    # one thread while pinned (_all_cpus widens both)
    os.environ.setdefault("NUMBA_NUM_THREADS", str(os.cpu_count() or 1))
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        except OSError:
            pass
    import numba
    numba.set_num_threads(1)
    out = {"machine": _machine(), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "quick": args.quick}
    reference = {"workload": REFERENCE_WORKLOAD, "sections_ms": {}}
    t_all = time.perf_counter()
    for name in args.only or SECTIONS:
        print(f"bench: {name} ...", file=sys.stderr)
        t0, before = time.perf_counter(), reference_ms()
        kw = {"domain_id": args.domain_id} if name in DDS_SECTIONS else {}
        if name in READING_SECTIONS:
            kw["earlier"] = {k: v for k, v in out.items() if k in SECTIONS}
        out[name] = SECTIONS[name](quick=args.quick, **kw)
        reference["sections_ms"][name] = [before, reference_ms()]
        print(f"bench: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    ref = [x for pair in reference["sections_ms"].values() for x in pair]
    reference["min_ms"], reference["max_ms"] = min(ref, default=None), max(ref, default=None)
    out["machine_reference"] = reference
    print(f"bench: all done in {time.perf_counter() - t_all:.1f} s", file=sys.stderr)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

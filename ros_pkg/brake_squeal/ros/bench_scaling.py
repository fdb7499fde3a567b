"""The ``scaling`` section of ``scripts/bench``: how each cost grows with its size, in one run.

Owns: the section (:func:`bench_scaling`), its four rows (the node's CPU against the
bank's modes, the noise matrix's wall time against applications, ``resimulate``'s
against the recording's length, a linear study's against samples), the banks of the
node rows (:func:`scaled_frequencies_hz`), the evenly spaced cut of a schedule
(:func:`spread_schedule`) and the fit of a row (:func:`fit_growth`, pure: numpy only).
May import: ``ros.benchmarks`` (the other sections' machinery: ``synthetic_bank``,
``BANK8_FREQUENCIES_HZ``, ``_synthetic_inputs``, ``_all_cpus``, ``_STUDY_DOC``,
``NODE_RUN_QUICK_S``), ``ros.node_latency``, ``bank``, ``cea``, ``params``, ``schedule``,
``sim.config``, ``bag.resimulate``, ``batch.dyno``, ``batch.executor``, ``batch.study``; numpy.

Every row holds its sizes ``n``, the cost measured at each (one run per size, in this
run), the cost per unit and the fits of :func:`fit_growth`:

* ``exponent_b`` of ``cost = a * n**b`` (least squares of ``log cost`` on ``log n``) and
  ``local_exponents`` (the same slope between neighbouring sizes): 1 is linear, below 1
  a fixed part that the sizes have not outgrown (the local exponent rises towards 1);
* ``startup_c0`` and ``per_unit_c1`` of ``cost = c0 + c1 * n`` (least squares), with its
  residuals: small residuals say the cost *is* a fixed start-up plus a linear part.

This module is imported by :mod:`brake_squeal.ros.benchmarks` inside its ``_bench_scaling``
only (it imports that module at its top).
"""

import dataclasses
import math
import statistics
import tempfile
import time
from pathlib import Path

from brake_squeal.ros.benchmarks import (BANK8_FREQUENCIES_HZ, NODE_RUN_QUICK_S, _STUDY_DOC,
                                         _all_cpus, _synthetic_inputs, synthetic_bank)

__all__ = ["bench_scaling", "fit_growth", "scaled_frequencies_hz", "spread_schedule",
           "matrix_point_of_section", "SCALING_SIZES", "SCALING_SIZES_QUICK",
           "SCALING_NODE_RUN_S", "ROW_KEYS"]

#: Sizes of each row (full run): bank modes, matrix applications, recording length [s],
#: study samples.
SCALING_SIZES = {"node_modes": (1, 8, 16, 32), "matrix_applications": (100, 500, 1909),
                 "resimulate_recording_s": (10.0, 60.0, 300.0),
                 "study_samples": (1_000, 10_000, 100_000)}
#: Sizes of ``--quick`` (the same code paths: the node's default parameters and a written
#: bank file, clusters, resimulate, studies).
SCALING_SIZES_QUICK = {"node_modes": (1, 16), "matrix_applications": (4, 13),
                       "resimulate_recording_s": (1.0, 2.0), "study_samples": (200, 2_000)}
#: Measured load of each node run of the scaling table [s] (``--quick``: the node section's).
SCALING_NODE_RUN_S = 20.0
#: Frequency step between the copies of :data:`BANK8_FREQUENCIES_HZ` in the 16- and 32-mode
#: banks (a fraction of the frequency).
COPY_FREQUENCY_STEP = 0.005
#: The keys of every row (besides the row's own lists, see :data:`ROW_EXTRA_KEYS`).
ROW_KEYS = ("size_unit", "sizes", "cost_unit", "cost", "cost_per_unit", "exponent_b",
            "power_law_a", "local_exponents", "startup_c0", "per_unit_c1", "linear_residual_rms",
            "linear_residual_max_relative", "method")
#: The row's own keys, by row.
ROW_EXTRA_KEYS = {
    "node_cpu_vs_modes": ("latency_p50_ms", "latency_p99_ms", "latency_n", "overruns",
                          "coalescence_hz_mean", "duration_s", "step_speeds_m_s", "node_args"),
    "matrix_wall_vs_applications": ("braked_s", "distinct_simulated_s", "engine",
                                    "cluster_start_s", "workers", "reused_matrix_section",
                                    "warmup_s"),
    "resimulate_wall_vs_recording_s": ("x_realtime", "warmup_s"),
    "study_wall_vs_samples": ("cluster_start_s", "study_s", "workers", "operating_points",
                              "warmup_s"),
}


def fit_growth(sizes, costs):
    """Fit ``cost = a * n**b`` (log-log least squares) and ``cost = c0 + c1 * n`` (least squares).

    Parameters
    ----------
    sizes : sequence of float, length k >= 2
        The sizes ``n`` (> 0, distinct).
    costs : sequence of float, length k
        The cost at each size, in the row's unit (> 0 for the power law: else its
        figures are NaN).

    Returns
    -------
    dict
        ``exponent_b`` and ``power_law_a`` (cost unit at n = 1) of the power law,
        ``local_exponents`` (list, length k - 1: ``log(c[i+1]/c[i]) / log(n[i+1]/n[i])``),
        ``startup_c0`` (cost unit), ``per_unit_c1`` (cost unit per unit of n),
        ``linear_residual_rms`` (cost unit: RMS of the line's residuals; 0 for two sizes,
        whose line is exact) and ``linear_residual_max_relative`` (max over the sizes of
        |residual| / |cost|).

    Raises
    ------
    ValueError
        Fewer than two sizes, as many costs, a size <= 0 or repeated.
    """
    import numpy as np
    n, c = np.asarray(sizes, float), np.asarray(costs, float)
    if n.ndim != 1 or n.size < 2 or n.shape != c.shape:
        raise ValueError(f"fit_growth needs >= 2 sizes and as many costs, got {n.size} and {c.size}")
    if (n <= 0).any() or np.unique(n).size != n.size:
        raise ValueError(f"fit_growth needs distinct sizes > 0, got {n.tolist()}")
    if (c > 0).all():
        b, log_a = np.polyfit(np.log(n), np.log(c), 1)
        local = np.diff(np.log(c)) / np.diff(np.log(n))
    else:
        b, log_a, local = math.nan, math.nan, np.full(n.size - 1, math.nan)
    c1, c0 = np.polyfit(n, c, 1)
    residual = c - (c0 + c1 * n)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.abs(residual) / np.abs(c)         # inf where a cost is 0
    return {"exponent_b": float(b), "power_law_a": float(np.exp(log_a)),
            "local_exponents": [float(x) for x in local],
            "startup_c0": float(c0), "per_unit_c1": float(c1),
            "linear_residual_rms": float(np.sqrt(np.mean(residual ** 2))),
            "linear_residual_max_relative": float(np.max(relative))}


def _row(size_unit, sizes, cost_unit, costs, method, **extra):
    """One row of the table: sizes, costs, cost per unit, the fits, then ``extra``."""
    return {"size_unit": size_unit, "sizes": list(sizes), "cost_unit": cost_unit,
            "cost": [float(c) for c in costs],
            "cost_per_unit": [float(c) / n for n, c in zip(sizes, costs)],
            **fit_growth(sizes, costs), **extra, "method": method}


def scaled_frequencies_hz(n_modes):
    """The coalescence frequencies of the ``n_modes`` bank of the node rows [Hz].

    :data:`BANK8_FREQUENCIES_HZ` (the kernel section's bank) and, for more modes, copies
    of it: copy ``j`` (0, 1, ...) has every frequency up by ``j * COPY_FREQUENCY_STEP``
    of itself. Every size has the same mix of frequencies (the kernel's steps per mode:
    40 per period) and, with :func:`~brake_squeal.ros.benchmarks.synthetic_bank`, the
    paper's Hopf point ``mu0`` in every mode (a common scale on k1, k2 keeps it).

    Parameters
    ----------
    n_modes : int
        A multiple of 8.

    Returns
    -------
    tuple of float, length n_modes
    """
    copies, rest = divmod(int(n_modes), len(BANK8_FREQUENCIES_HZ))
    if rest or not copies:
        raise ValueError(f"{n_modes} modes: not a multiple of {len(BANK8_FREQUENCIES_HZ)}")
    return tuple(f * (1.0 + j * COPY_FREQUENCY_STEP) for j in range(copies)
                 for f in BANK8_FREQUENCIES_HZ)


def _node_bank(n_modes, directory):
    """The node's parameter file for ``n_modes`` and its bank: (None, the paper's mode) for 1
    (the node's default), else the bank of :func:`scaled_frequencies_hz`, written into
    ``directory``."""
    from brake_squeal.bank import Bank, save_bank
    from brake_squeal.params import ModelParams
    if n_modes == 1:
        return None, Bank.of(ModelParams())
    path, bank = Path(directory) / f"bank_{n_modes}_modes.yaml", synthetic_bank(scaled_frequencies_hz(n_modes))
    save_bank(path, bank, header=f"scripts/bench scaling: {n_modes} modes, the paper's mode moved "
                                 "to each frequency (k1, k2 scaled by (f / 7168 Hz)^2)")
    return path, bank


#: Speed steps of every node run [m/s]: the paper's mode, and every synthetic mode (its
#: Hopf point), squeals at the first and not at the second (the node section's).
NODE_SPEEDS_M_S = (2.5, 3.5)


def _node_row(sizes, duration, domain_id):
    """The node's CPU (% of one core, load window) against the bank's modes, at its defaults."""
    from brake_squeal.ros.node_latency import bench_node
    from brake_squeal import cea
    runs, mean_hz = [], []
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            params_file, bank = _node_bank(n, d)
            mean_hz.append(statistics.fmean(cea.hopf_point(p).freq_hz for p in bank.modes))
            runs.append(bench_node(params_file=params_file, speeds=NODE_SPEEDS_M_S,
                                   duration=duration, domain_id=domain_id))
    return _row("modes", sizes, "% of one core", [r["node_cpu_percent_one_core"] for r in runs],
                f"bench_node at the node's defaults (the node section's load: 2 x 1 kHz inputs, "
                f"{NODE_SPEEDS_M_S[0]:g} <-> {NODE_SPEEDS_M_S[1]:g} m/s steps every 0.2 s at "
                f"1 MPa) for {duration:g} s per size, one run each; 1 mode: the node's default "
                "parameters (the paper's mode), 8: the kernel section's synthetic bank (the "
                "paper's mode moved to 4.1-11.5 kHz), 16 and 32: copies of its frequencies "
                f"{100 * COPY_FREQUENCY_STEP:g} % apart; cost = the node process's CPU over the "
                "load window (start-up and discovery excluded), so c0 is the per-tick and "
                "per-input work that does not depend on the modes",
                latency_p50_ms=[r["latency_ms"]["p50"] for r in runs],
                latency_p99_ms=[r["latency_ms"]["p99"] for r in runs],
                latency_n=[r["latency_ms"]["n"] for r in runs],
                overruns=[r["overruns"] for r in runs],
                coalescence_hz_mean=mean_hz, duration_s=duration,
                step_speeds_m_s=list(NODE_SPEEDS_M_S), node_args=runs[0]["node_args"])


def spread_schedule(schedule, n):
    """``schedule`` cut to ``n`` of its applications, evenly spaced through it.

    Application ``floor(i * N / n)`` for ``i`` in ``0..n-1`` (``N`` its applications), so
    every section keeps its share (the mix of drags and stops and their braked seconds per
    application); ``n >= N`` is the whole schedule.

    Parameters
    ----------
    schedule : Schedule
    n : int
        >= 1.

    Returns
    -------
    Schedule
    """
    apps = schedule.applications
    if n < 1:
        raise ValueError(f"spread_schedule needs n >= 1, got {n}")
    if n >= len(apps):
        return schedule
    return dataclasses.replace(schedule, applications=tuple(apps[i * len(apps) // n]
                                                            for i in range(n)))


def matrix_point_of_section(section, schedule, n):
    """The ``matrix`` section's run as this row's point at ``n`` applications, if it is one.

    Parameters
    ----------
    section : dict or None
        The ``matrix`` section's object of this invocation (None: it did not run).
    schedule : Schedule
        The whole schedule of the row.
    n : int

    Returns
    -------
    (float, float) or None
        ``(wall_s, simulated_s)`` of the section's run when it ran the whole ``schedule``
        and ``n`` is the whole schedule (a full, not a ``--quick``, matrix section), else None.
    """
    if (not section or n < len(schedule) or section.get("schedule") != schedule.name
            or section.get("applications") != len(schedule)
            or section.get("simulated_s") != schedule.simulated_s):
        return None
    return float(section["wall_s"]), float(section["simulated_s"])


def _matrix_row(sizes, matrix_section=None):
    """``brake-squeal matrix``'s run wall time (its engine up) against applications."""
    from brake_squeal.batch.dyno import load_inputs, matrix_workers, run_matrix, simulated_work
    from brake_squeal.batch.executor import open_executor
    from brake_squeal.schedule import load_schedule
    full = load_schedule("j2521")
    bank, config, table = load_inputs()
    t0 = time.perf_counter()
    run_matrix(spread_schedule(full, 1), bank, config, table)   # the kernels compiled, cached
    warmup_s = time.perf_counter() - t0
    walls, starts, braked, distinct, engines, n_workers = [], [], [], [], [], []
    reused = False
    with _all_cpus():
        for n in sizes:
            schedule = spread_schedule(full, n)
            workers = matrix_workers(schedule, bank, config, table)   # as the CLI chooses
            n_workers.append(workers)
            distinct.append(simulated_work(schedule, bank, config, table)["distinct_simulated_s"])
            point = matrix_point_of_section(matrix_section, full, n)
            if point is not None and matrix_section.get("workers") == workers:
                walls.append(point[0])
                braked.append(point[1])
                engines.append(matrix_section.get("engine", "-"))
                reused = True
                continue
            with open_executor(workers) as ex:
                starts.append(ex.start_s)
                engines.append(ex.kind)
                _results, wall = run_matrix(schedule, bank, config, table, executor=ex)
            walls.append(wall)
            braked.append(schedule.simulated_s)
    return _row("applications", sizes, "s", walls,
                f"the shipped {full.name} schedule ({len(full)} applications) cut to n evenly "
                "spaced applications (every N/n-th: each section keeps its share), the paper's "
                "parameters, each size on the engine `brake-squeal matrix` chooses for it "
                "(batch.dyno.matrix_workers: in process on numba's threads below CLUSTER_MIN_S "
                "of distinct braking, else a fresh embedded Dask cluster; engine per size), one "
                "run each; cost = run_matrix's wall time, the matrix section's wall_s (engine "
                "up: a cluster's start-up is not in it, cluster_start_s is the median over this "
                "row's clusters, 0 without one; repeats of an application are simulated once, "
                "distinct_simulated_s per size; warmup_s: one application in this process "
                "first, which loads the kernels)"
                + ("; the whole schedule's point is the matrix section's run of this invocation"
                   if reused else ""),
                braked_s=braked, distinct_simulated_s=distinct, engine=engines,
                cluster_start_s=statistics.median(starts) if starts else 0.0,
                workers=n_workers,
                reused_matrix_section=reused, warmup_s=warmup_s)


def _resimulate_row(sizes):
    """``resimulate``'s wall time against the recording's length (2 x 1 kHz inputs)."""
    from brake_squeal.bag.resimulate import resimulate
    walls, speedups = [], []
    with tempfile.TemporaryDirectory() as d:
        warm = Path(d) / "warm.mcap"
        _synthetic_inputs(warm, seconds=1.0)
        t0 = time.perf_counter()
        resimulate(warm, out=Path(d) / "warm_out.mcap")          # load the compiled kernels
        warmup_s = time.perf_counter() - t0
        for s in sizes:
            src, out = Path(d) / f"inputs_{s:g}.mcap", Path(d) / f"out_{s:g}.mcap"
            _synthetic_inputs(src, seconds=s)
            t0 = time.perf_counter()
            st = resimulate(src, out=out)
            walls.append(time.perf_counter() - t0)
            speedups.append(st.speedup)
            src.unlink()
            out.unlink()
    return _row("recorded s", sizes, "s", walls,
                "resimulate (node schedule, 2 ms ticks, outputs written to MCAP) of the replay "
                "section's synthetic recording (2 x 1 kHz inputs, 5 -> 0.5 m/s at 1 MPa over the "
                "recording: the same squealing share at every length), one run per length, in "
                "this process, pinned to one core, after a warm-up on 1 s (warmup_s: that first "
                "call, the kernels loaded); cost = wall of the call (open, read, run, write)",
                x_realtime=speedups, warmup_s=warmup_s)


def _study_row(sizes):
    """A linear study's wall time (cluster start, study, close) against samples."""
    from brake_squeal.bank import Bank
    from brake_squeal.batch import study as st
    from brake_squeal.batch.executor import Executor, open_executor
    from brake_squeal.params import ModelParams
    from brake_squeal.sim.config import NodeConfig
    bank, config = Bank.of(ModelParams()), NodeConfig()
    t0 = time.perf_counter()
    st.run_study(st.parse_spec({**_STUDY_DOC, "samples": 10}, bank), bank, config,
                 Executor("in-process", 1))                     # the kernels compiled, cached
    warmup_s = time.perf_counter() - t0
    totals, starts, studies, workers, points = [], [], [], None, None
    with _all_cpus():
        for n in sizes:
            spec = st.parse_spec({**_STUDY_DOC, "samples": int(n)}, bank)
            points = len(spec.operating_points)
            t0 = time.perf_counter()
            with open_executor() as ex:
                r = st.run_study(spec, bank, config, ex)
                starts.append(ex.start_s)
                workers = ex.workers
            totals.append(time.perf_counter() - t0)
            studies.append(r.wall_s)
    return _row("samples", sizes, "s", totals,
                f"the study section's linear study (3 parameters x {points} operating points) "
                "at each size, one run each, each on a fresh default embedded Dask cluster "
                f"({workers} worker processes, every CPU), as the study section's study_5000x10; "
                "cost = wall of cluster start + study + close (cluster_start_s, and study_s: "
                "the study's own wall_s; the first task on each worker loads the kernels from "
                "numba's cache and is in it; warmup_s: 10 samples in this process first, which "
                "fills that cache)",
                cluster_start_s=starts, study_s=studies, workers=workers, operating_points=points,
                warmup_s=warmup_s)


def bench_scaling(quick=False, domain_id=None, matrix_section=None):
    """The scaling table: one row per cost, each measured at its sizes in this run.

    Parameters
    ----------
    quick : bool
        :data:`SCALING_SIZES_QUICK` and node runs of ``NODE_RUN_QUICK_S`` (the same code
        paths and keys; the figures are not benchmarks).
    domain_id : int, optional
        ROS_DOMAIN_ID of the node runs.
    matrix_section : dict, optional
        The ``matrix`` section's object if it ran in this invocation: its run is the
        whole schedule's point (:func:`matrix_point_of_section`).

    Returns
    -------
    dict
        ``node_cpu_vs_modes``, ``matrix_wall_vs_applications``,
        ``resimulate_wall_vs_recording_s``, ``study_wall_vs_samples`` (rows:
        :data:`ROW_KEYS` and :data:`ROW_EXTRA_KEYS`), ``section_wall_s`` (this section's
        wall time [s]) and ``method``.
    """
    size = SCALING_SIZES_QUICK if quick else SCALING_SIZES
    t0 = time.perf_counter()
    out = {"node_cpu_vs_modes": _node_row(size["node_modes"],
                                          NODE_RUN_QUICK_S if quick else SCALING_NODE_RUN_S,
                                          domain_id),
           "matrix_wall_vs_applications": _matrix_row(size["matrix_applications"], matrix_section),
           "resimulate_wall_vs_recording_s": _resimulate_row(size["resimulate_recording_s"]),
           "study_wall_vs_samples": _study_row(size["study_samples"])}
    out["section_wall_s"] = time.perf_counter() - t0
    out["method"] = ("each row measured in this run, one run per size; exponent_b: least squares "
                     "of log cost on log n (cost = a n^b), local_exponents: the same slope "
                     "between neighbouring sizes; startup_c0, per_unit_c1: least squares of "
                     "cost = c0 + c1 n, its residuals' RMS (cost unit) and max |residual| / cost")
    return out

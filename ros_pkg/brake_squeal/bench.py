"""Benchmarks behind ``scripts/bench``: one JSON object on stdout.

Each figure records how it was measured (repeats, statistic) and the machine.
Timings are medians of several runs on one core (the process is pinned to one
CPU where the OS allows it).
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time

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


def _bench_fit():
    from . import cea, fitting, model
    from .params import ModelParams
    import numpy as np
    p = ModelParams()
    direct = median_time(lambda: fitting.fit_direct(p), repeats=7)
    rsm = median_time(lambda: fitting.fit_rsm(p), repeats=5)
    n = 2000
    t_eig = median_time(lambda: [model.max_real_part(p, 0.9) for _ in range(n)], repeats=5) / n
    mu = np.linspace(0.0, 1.0, 201)
    t_sweep = median_time(lambda: cea.mu_sweep(p, mu), repeats=5)
    t_hopf = median_time(lambda: [cea.hopf_point(p) for _ in range(n)], repeats=5) / n
    t_hopf_num = median_time(lambda: cea.hopf_point(p, method="numerical"), repeats=5)
    return {
        "fit_direct_s": direct, "fit_direct_target_s": 1.0,
        "fit_rsm_pipeline_s": rsm, "fit_rsm_target_s": 10.0,
        "cea_evaluations_per_s": 1.0 / t_eig,
        "cea_mu_sweep_201_points_s": t_sweep,
        "hopf_closed_form_us": t_hopf * 1e6,
        "hopf_numerical_ms": t_hopf_num * 1e3,
        "method": "median wall time; direct 7 runs, rsm 5 runs, CEA evaluation = one 4x4 "
                  "eigvals (max real part) averaged over 2000 calls",
    }


#: Benchmark sections by name; later modules add theirs.
SECTIONS = {"fit": _bench_fit}


def _machine():
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "pinned_cpu": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None}


def main(argv=None):
    """Run the benchmarks and print one JSON object.

    Parameters
    ----------
    argv : list of str, optional
        ``[--json] [--only SECTION ...]``.

    Returns
    -------
    int
        Exit code.
    """
    ap = argparse.ArgumentParser(prog="bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="JSON on stdout (the default output)")
    ap.add_argument("--only", nargs="+", choices=sorted(SECTIONS), help="run these sections only")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        except OSError:
            pass
    out = {"machine": _machine(), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    for name in args.only or SECTIONS:
        print(f"bench: {name} ...", file=sys.stderr)
        out[name] = SECTIONS[name]()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

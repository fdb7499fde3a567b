"""Summaries of transient runs: what ``brake-squeal simulate`` reports of a run.

Owns: the run summary (:func:`summarize_run`: amplitudes and dominant frequency over the
last :data:`TAIL_S` seconds, the range of mu, the final state), the same summary of a run
integrated in blocks without storing it (:func:`streamed_summary`), a bank run's modal
superposition (:func:`superposition`) and its summary with every mode's
(:func:`summarize_bank_run`).
May import: ``errors``, ``friction``, ``signals``, ``transient``, numpy; no ROS, no MCAP.

A summary is a dictionary of JSON-able values: ``speed`` [m/s], ``force`` [N], ``duration``,
``dt``, ``wall_s``, ``sample_dt`` [s], ``steps``, ``samples``, ``realtime_factor`` (None when
infinite), ``max_abs_Ydot_last_0_1s``, ``max_abs_Xdot_last_0_1s`` [m/s] and
``dominant_freq_hz`` [Hz] of the tail (None without samples there), ``mu_range``
([min, max] or None), ``final_state`` (X, Y, X', Y') and ``diverged``.
"""

import math
import time

import numpy as np

from brake_squeal import signals, transient
from brake_squeal.errors import DivergenceError
from brake_squeal.friction import check_inputs

__all__ = ["TAIL_S", "BLOCK_SAMPLES", "MODE_KEYS", "summarize_run", "streamed_summary",
           "superposition", "summarize_bank_run"]

#: The summary's tail: the last ``TAIL_S`` seconds of the run [s].
TAIL_S = 0.1
#: Least output samples per kernel call of :func:`streamed_summary` (two buffers, each at
#: least the summary's tail).
BLOCK_SAMPLES = 1 << 13
#: Keys of a mode's entry in :func:`summarize_bank_run`'s ``"modes"`` taken from its run summary.
MODE_KEYS = ("max_abs_Ydot_last_0_1s", "max_abs_Xdot_last_0_1s", "dominant_freq_hz", "mu_range",
             "final_state", "diverged")


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _summary(run, t, states, tail_s):
    """The summary dictionary of ``run`` (the scalar entries, a dict) from its samples ``t``
    (k,) [s] and ``states`` (k, 4): the run's or its last ones only (at least its last
    ``tail_s``)."""
    tail = t >= t[-1] - tail_s if t.size else np.zeros(0, dtype=bool)
    return {
        "speed": run["speed"], "force": run["force"], "duration": run["duration"],
        "steps": run["steps"], "dt": run["dt"], "wall_s": run["wall_s"],
        "realtime_factor": _finite_or_none(run["realtime_factor"]),
        "max_abs_Ydot_last_0_1s": float(np.abs(states[tail, 3]).max()) if tail.any() else None,
        "max_abs_Xdot_last_0_1s": float(np.abs(states[tail, 2]).max()) if tail.any() else None,
        "final_state": run["final_state"].tolist(),
        "dominant_freq_hz": signals.dominant_frequency_hz(states[tail, 3], 1.0 / run["sample_dt"])
        if tail.sum() > 4 else None,
        "mu_range": run["mu_range"],
        "samples": run["samples"], "sample_dt": run["sample_dt"], "diverged": run["diverged"],
    }


def summarize_run(r, speed, force, duration, tail_s=TAIL_S):
    """Summary of a stored run.

    Parameters
    ----------
    r : SimResult
    speed : float
        Disc speed [m/s].
    force : float
        Brake force [N].
    duration : float
        Requested simulated time [s].
    tail_s : float
        The tail [s].

    Returns
    -------
    dict
        The module docstring's keys.
    """
    run = {"speed": speed, "force": force, "duration": duration, "steps": r.steps, "dt": r.dt,
           "wall_s": r.wall_s, "realtime_factor": r.realtime_factor,
           "mu_range": [float(r.mu.min()), float(r.mu.max())] if r.mu.size else None,
           "final_state": r.final_state, "samples": int(r.t.size), "sample_dt": r.sample_dt,
           "diverged": r.diverged}
    return _summary(run, r.t, r.states, tail_s)


def _two_buffers(block):
    """Two (samples (block, 4), mu (block,)) buffers, touched now: no first-touch page faults
    inside the kernel."""
    bufs = []
    for _ in range(2):
        out, out_mu = np.empty((block, 4)), np.empty(block)
        out.fill(0.0)
        out_mu.fill(0.0)
        bufs.append((out, out_mu))
    return bufs


def streamed_summary(p, speed, force, duration, dt, decimation, initial, tail_s=TAIL_S, method="rk4"):
    """:func:`summarize_run` of ``transient.simulate(p, speed, force, duration, dt=dt,
    decimation=decimation, initial=initial)`` without storing the run.

    The same kernel in blocks of whole output samples (bit for bit the same states: the
    integrator carries state and decimation phase across calls) into two reused buffers;
    kept: the samples of the last two blocks (at least the last ``tail_s``), the range of
    mu, the count. ``wall_s`` is the kernel calls' time.

    Parameters
    ----------
    p : ModelParams
    speed, force : float
        Disc speed [m/s] and brake force [N].
    duration, dt : float
        Simulated time and step [s].
    decimation : int
        Steps per output sample.
    initial : InitialState or str
    tail_s : float
        The tail [s].
    method : Method or str
        The integrator (:class:`~brake_squeal.integrators.Method`).

    Returns
    -------
    (dict, str or None)
        The summary, and why the run stopped early (the state diverged) or None.
    """
    speed, force = check_inputs(speed, force)
    n_steps = transient.steps_for(duration, dt)
    decimation = max(1, int(decimation))
    sample_dt = decimation * dt
    integ = transient.Integrator(p, dt=dt, state=transient.initial_state(p, initial, speed, force),
                                 method=method)
    block = max(BLOCK_SAMPLES, int(tail_s / sample_dt) + 3)    # the tail spans <= 2 blocks
    bufs = _two_buffers(block)
    transient.warm_up()
    wall, written, mu_lo, mu_hi = 0.0, 0, math.inf, -math.inf
    kept = []                            # [(index of the first sample, states)] of the last blocks
    remaining, err, i_block = n_steps, None, 0
    while remaining > 0 and err is None:
        n = min(remaining, block * decimation)   # whole samples: the phase stays 0 between blocks
        out, out_mu = bufs[i_block % 2]
        i_block += 1
        t0 = time.perf_counter()
        try:
            states, mu = integ.advance(n, speed, force, decimation, out, out_mu)
        except DivergenceError as exc:
            (states, mu), err = exc.result, exc
        wall += time.perf_counter() - t0
        remaining -= n
        if mu.size:
            mu_lo, mu_hi = min(mu_lo, float(mu.min())), max(mu_hi, float(mu.max()))
        kept = kept[-1:] + [(written, states)]
        written += states.shape[0]
    first = kept[0][0] if kept else 0
    states = np.concatenate([s for _i, s in kept]) if kept else np.zeros((0, 4))
    t = (np.arange(first, written) + 1) * decimation * dt        # as SimResult.t
    steps = integ.steps
    run = {"speed": speed, "force": force, "duration": duration, "steps": steps, "dt": dt,
           "wall_s": wall, "realtime_factor": steps * dt / wall if wall > 0 else math.inf,
           "mu_range": [mu_lo, mu_hi] if written else None, "final_state": integ.state.copy(),
           "samples": written,
           "sample_dt": (2 * decimation) * dt - decimation * dt if written > 1 else dt,  # t[1] - t[0]
           "diverged": err is not None}
    why = None if err is None else (f"simulation diverged (non-finite state) at t = "
                                    f"{steps * dt:.6g} s; {written} samples up to there are kept")
    return _summary(run, t, states, tail_s), why


def superposition(r):
    """A bank run's modal superposition (summed states) as a SimResult; mu of all modes.

    Parameters
    ----------
    r : BankResult

    Returns
    -------
    SimResult
        ``states`` (k, 4) the sum over the modes, ``mu`` (k, n_modes).
    """
    return transient.SimResult(t=r.t, states=r.states.sum(axis=1), mu=r.mu, dt=r.dt, steps=r.steps,
                               wall_s=r.wall_s, final_state=r.final_state, diverged=r.diverged,
                               speed=r.speed, force=r.force)


def summarize_bank_run(r, speed, force, duration, tail_s=TAIL_S, **extra):
    """Summary of a bank run: its superposition's, and each mode's.

    Parameters
    ----------
    r : BankResult
    speed, force, duration, tail_s
        As :func:`summarize_run`.
    **extra
        Entries placed after the superposition's (e.g. the CLI's ``steps_per_period``).

    Returns
    -------
    dict
        :func:`summarize_run` of :func:`superposition` plus ``n_modes``, ``reference_mode``
        and ``diverged_mode`` (names; None when none diverged) and ``modes``: per mode its
        ``name``, ``dt`` [s], ``steps_per_sample`` and the :data:`MODE_KEYS` of its own run.
    """
    summary = summarize_run(superposition(r), speed, force, duration, tail_s)
    summary.update(extra)
    summary["n_modes"] = r.n_modes
    summary["reference_mode"] = r.names[r.reference]
    summary["diverged_mode"] = None if r.diverged_mode is None else r.names[r.diverged_mode]
    modes = []
    for i, name in enumerate(r.names):
        m = summarize_run(r.mode_result(i), speed, force, duration, tail_s)
        modes.append({"name": name, "dt": float(r.dts[i]), "steps_per_sample": int(r.steps_per_sample[i]),
                      **{k: m[k] for k in MODE_KEYS}})
    summary["modes"] = modes
    return summary

"""Transient analysis: compiled fixed-step integration of the nonlinear model, its drivers.

Owns: the drivers :func:`simulate` (constant inputs), :func:`simulate_series` (zero-order
hold input series), :func:`simulate_ensemble` (independent members in parallel) and
:func:`simulate_bank` (every mode of a bank in one kernel call), the run guards
(:data:`MAX_STEPS`, :data:`MAX_SAMPLES`, :func:`steps_for`) and :func:`run_ensemble_block`
(one block of ensemble members as SIMD lanes, for callers that step an ensemble themselves). The public
drivers module: it re-exports the integrator objects and results
(:mod:`brake_squeal.integrators`) and the kernels' public names
(:mod:`brake_squeal.transient_kernels`), so ``transient.simulate``,
``transient.BankIntegrator``, ``transient.param_vector``, ... are all here.
May import: ``bank``, ``errors``, ``friction``, ``integrators``, ``transient_kernels``,
``validation``, numpy; no ROS, no MCAP.

The equations of motion are those of :mod:`brake_squeal.model` with mu evaluated
from the current state at every right-hand-side call (:mod:`brake_squeal.friction`),
``M x'' + C(mu) x' + K(mu) x = F``, state ``s = (X, Y, X', Y')`` [m, m, m/s, m/s].
Methods: classic RK4 (the paper's) at 40 steps per period of the coalescence frequency by
default (:mod:`brake_squeal.integrators` on its numerical damping). Banks of modes
(:class:`~brake_squeal.bank.Bank`): :class:`BankIntegrator` and :func:`simulate_bank`
integrate all modes of a bank in one compiled call, each mode at its own step, on a common
output-sample grid; a bank of one mode runs the single-mode kernel (bit-for-bit the results
of :class:`Integrator`).
"""

import math
import time

import numpy as np

from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.friction import check_inputs
from brake_squeal.integrators import (DEFAULT_STEPS_PER_PERIOD, BankIntegrator, BankResult,
                                      InitialState, Integrator, Method, SimResult,
                                      bank_default_dt, default_dt,
                                      initial_state, method_scheme, method_value, reference_frequency_hz,
                                      reference_mode)
from brake_squeal.transient_kernels import (ENSEMBLE_LANES, PARAM_VECTOR_COLUMNS, param_vector, rhs,
                                            rk4_ensemble, rk4_lanes, rk4_segments, warm_up,
                                            warm_up_bank)
from brake_squeal.validation import check_nonnegative, check_positive

__all__ = [  # the drivers, then what they re-export
    "simulate", "simulate_series", "simulate_ensemble", "simulate_bank", "steps_for",
    "run_ensemble_block", "MAX_STEPS", "MAX_SAMPLES",
    "Method", "method_scheme", "method_value", "InitialState", "DEFAULT_STEPS_PER_PERIOD", "SimResult", "Integrator", "BankResult",
    "BankIntegrator", "reference_frequency_hz", "default_dt", "initial_state", "reference_mode",
    "bank_default_dt", "rhs", "warm_up", "warm_up_bank", "param_vector", "PARAM_VECTOR_COLUMNS",
    "ENSEMBLE_LANES",
]

#: Upper bound on the steps of one run (memory and time guard).
MAX_STEPS = 2_000_000_000
#: Upper bound on stored output samples of one run (each 5 float64).
MAX_SAMPLES = 20_000_000


def steps_for(duration, dt):
    """Steps of a run: ``round(duration / dt)``.

    Parameters
    ----------
    duration : float
        Simulated time [s] (>= 0).
    dt : float
        Step [s].

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        A negative duration, or more than :data:`MAX_STEPS` steps.
    """
    duration = check_nonnegative("duration", duration)
    n = int(round(duration / dt))
    if n > MAX_STEPS:
        raise ParameterError(f"duration {duration:g} s needs {n} steps, more than {MAX_STEPS}")
    return n


def _decimation_for(n_steps, decimation, max_samples):
    decimation = max(1, int(decimation))
    if n_steps // decimation > max_samples:
        raise ParameterError(f"{n_steps // decimation} output samples exceed {max_samples}; "
                             f"raise the decimation")
    return decimation


def run_ensemble_block(states, pvs, dts, seg_v, seg_f, seg_samples, decimation, out_y, status):
    """Advance independent single-mode members as SIMD lanes (groups of
    :data:`~brake_squeal.transient_kernels.ENSEMBLE_LANES`, the groups over numba's threads), in
    place: :func:`~brake_squeal.transient_kernels.rk4_lanes`.

    Every member samples on the same grid (the segments' samples follow each other) until
    its end: a member's segment has the common number of samples or fewer (its last), then 0.

    Parameters
    ----------
    states : ndarray, shape (n, 4)
        Members' states (X, Y, X', Y') [m, m, m/s, m/s], advanced in place.
    pvs : ndarray, shape (n, 14)
        Parameter vectors (:func:`param_vector`), one friction law.
    dts : ndarray, shape (n,)
        Steps [s].
    seg_v, seg_f : ndarray, shape (n, n_seg)
        Disc speed [m/s] and brake force [N] of each segment of constant inputs.
    seg_samples : ndarray of int64, shape (n, n_seg)
        Output samples of each segment.
    decimation : int
        Steps per output sample.
    out_y : ndarray, shape (n, m)
        Y' [m/s] at each sample from column 0 (columns a member does not reach: untouched).
    status : ndarray of int64, shape (n,)
        In: 1 for a member already stopped (it takes no step). Out: also 1 for a member that
        reached a non-finite or blown-up state in this call (its later samples: not written).
    """
    rk4_lanes(states, pvs, dts, seg_v, seg_f, seg_samples, decimation, out_y, status)


def simulate_series(p, t_knots, speed, force, duration, dt=None,
                    steps_per_period=DEFAULT_STEPS_PER_PERIOD, decimation=1,
                    initial=InitialState.REST, max_samples=MAX_SAMPLES, method=Method.RK4):
    """Simulate with piecewise-constant (zero-order hold) input series.

    Parameters
    ----------
    p : ModelParams
    t_knots : array_like, shape (k,)
        Times where the inputs change, increasing, first at 0 [s].
    speed : array_like, shape (k,)
        Disc speed from each knot on [m/s].
    force : array_like, shape (k,)
        Brake force from each knot on [N] (>= 0).
    duration : float
        Simulated time [s].
    dt : float, optional
        Step [s] (default 40 steps per coalescence period).
    steps_per_period : float
    decimation : int
        Keep every ``decimation``-th step.
    initial : InitialState or str or array_like (4,)
    max_samples : int
        Guard on stored samples.
    method : Method or str
        'rk4' (default) or 'etd4' (:class:`Method`).

    Returns
    -------
    SimResult

    Raises
    ------
    DivergenceError
        With ``.result`` the :class:`SimResult` up to the last finite sample.
    ParameterError
        Bad inputs, or a method that cannot run at ``dt`` (:func:`method_scheme`).
    """
    t_knots = np.atleast_1d(np.asarray(t_knots, dtype=float))
    speed = np.broadcast_to(np.asarray(speed, dtype=float), t_knots.shape).copy()
    force = np.broadcast_to(np.asarray(force, dtype=float), t_knots.shape).copy()
    if t_knots.size == 0 or t_knots[0] != 0.0 or np.any(np.diff(t_knots) <= 0):
        raise ParameterError("t_knots must start at 0 and increase strictly")
    for v_, f_ in zip(speed, force):
        check_inputs(v_, f_)
    dt = default_dt(p, steps_per_period) if dt is None else check_positive("dt", dt)
    scheme = method_scheme(method, p, dt)
    n_steps = steps_for(duration, dt)
    decimation = _decimation_for(n_steps, decimation, max_samples)
    edges = np.minimum(np.round(np.append(t_knots, math.inf) / dt), n_steps)
    edges[-1] = n_steps
    seg_steps = np.diff(edges).astype(np.int64)
    keep = seg_steps > 0
    seg_v, seg_f, seg_steps = speed[keep], force[keep], seg_steps[keep]
    if isinstance(initial, (str, InitialState)):
        state = initial_state(p, initial, speed[0], force[0])
    else:
        state = np.array(initial, dtype=float).reshape(4)
    m = n_steps // decimation
    out, out_mu = np.empty((m, 4)), np.empty(m)
    pv = param_vector(p)
    warm_up()
    t0 = time.perf_counter()
    n, done, _, status = rk4_segments(state, pv, dt, seg_v, seg_f, seg_steps, decimation, 0,
                                       out, out_mu, scheme)
    wall = time.perf_counter() - t0
    t = (np.arange(n) + 1) * decimation * dt
    seg_end_t = np.cumsum(seg_steps) * dt
    idx = np.minimum(np.searchsorted(seg_end_t, t - 0.5 * dt), seg_v.size - 1) if seg_v.size else []
    res = SimResult(t=t, states=out[:n], mu=out_mu[:n], dt=dt, steps=done, wall_s=wall,
                    final_state=state.copy(), diverged=bool(status),
                    speed=seg_v[idx] if n else np.empty(0), force=seg_f[idx] if n else np.empty(0))
    if status:
        raise DivergenceError(f"simulation diverged (non-finite state) at t = {done * dt:.6g} s; "
                              f"{n} samples up to there are kept", result=res)
    return res


def simulate(p, speed, force=None, duration=0.5, dt=None, steps_per_period=DEFAULT_STEPS_PER_PERIOD,
             decimation=1, initial=InitialState.REST, max_samples=MAX_SAMPLES, method=Method.RK4):
    """Simulate at constant disc speed and brake force.

    Parameters
    ----------
    p : ModelParams
    speed : float
        Disc sliding speed v [m/s].
    force : float, optional
        Brake force [N] (default ``p.F_brake``).
    duration : float
        Simulated time [s].
    dt, steps_per_period, decimation, initial, max_samples, method
        As :func:`simulate_series`.

    Returns
    -------
    SimResult
    """
    force = p.F_brake if force is None else force
    speed, force = check_inputs(speed, force)
    return simulate_series(p, [0.0], [speed], [force], duration, dt, steps_per_period,
                           decimation, initial, max_samples, method)


def simulate_ensemble(params, speeds, forces=None, duration=0.5, steps_per_period=DEFAULT_STEPS_PER_PERIOD,
                      decimation=1, initial=InitialState.REST, max_samples=MAX_SAMPLES):
    """Integrate independent members (speeds and/or parameter sets) in parallel.

    Parameters
    ----------
    params : ModelParams or sequence of ModelParams, length n
    speeds : float or array_like, shape (n,)
        Disc speed per member [m/s].
    forces : float or array_like, shape (n,), optional
        Brake force per member [N] (default each member's ``F_brake``).
    duration : float
        Simulated time [s] (the same for all; steps differ if dt differs).
    steps_per_period, decimation, initial, max_samples
        As :func:`simulate_series`; each member's dt follows its own parameters.

    Returns
    -------
    list of SimResult
        One per member; ``wall_s`` is the shared wall time of the ensemble.
    """
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    plist = list(params) if isinstance(params, (list, tuple)) else [params]
    n = max(len(plist), speeds.size)
    plist = plist * n if len(plist) == 1 else plist
    speeds = np.broadcast_to(speeds, (n,)).copy()
    if len(plist) != n:
        raise ParameterError(f"params ({len(plist)}) and speeds ({speeds.size}) lengths differ")
    forces = np.array([q.F_brake for q in plist]) if forces is None else \
        np.broadcast_to(np.asarray(forces, dtype=float), (n,)).copy()
    for v_, f_ in zip(speeds, forces):
        check_inputs(v_, f_)
    dts = np.array([default_dt(q, steps_per_period) for q in plist])
    steps = np.array([steps_for(duration, d) for d in dts], dtype=np.int64)
    decimation = _decimation_for(int(steps.max()), decimation, max_samples // n)
    m = int(steps.max()) // decimation
    states = np.stack([initial_state(q, initial, v_, f_) for q, v_, f_ in zip(plist, speeds, forces)])
    pvs = np.stack([param_vector(q) for q in plist])
    out, out_mu = np.zeros((n, m, 4)), np.zeros((n, m))
    status = np.zeros(n, dtype=np.int64)
    rk4_ensemble(states[:1].copy(), pvs[:1], dts[:1], speeds[:1, None], forces[:1, None],
                  np.zeros((1, 1), dtype=np.int64), decimation, out[:1], out_mu[:1], status[:1])
    t0 = time.perf_counter()
    rk4_ensemble(states, pvs, dts, speeds[:, None], forces[:, None], steps[:, None], decimation,
                  out, out_mu, status)
    wall = time.perf_counter() - t0
    results = []
    for i in range(n):
        k = int(steps[i]) // decimation
        results.append(SimResult(
            t=(np.arange(k) + 1) * decimation * dts[i], states=out[i, :k], mu=out_mu[i, :k],
            dt=float(dts[i]), steps=int(steps[i]), wall_s=wall, final_state=states[i].copy(),
            diverged=bool(status[i]), speed=np.full(k, speeds[i]), force=np.full(k, forces[i])))
    return results


def simulate_bank(bank, speed, force=None, duration=0.5, steps_per_period=DEFAULT_STEPS_PER_PERIOD,
                  decimation=None, initial=InitialState.REST, max_samples=MAX_SAMPLES,
                  method=Method.RK4):
    """Simulate every mode of a bank at constant disc speed and brake force (one kernel call).

    Parameters
    ----------
    bank : Bank or ModelParams
    speed : float
        Disc sliding speed v [m/s].
    force : float, optional
        Brake force [N] (default the bank's ``F_brake``).
    duration : float
        Simulated time [s]: ``round(duration / dt)`` reference steps, with
        several modes rounded down to whole output samples.
    steps_per_period : float
        Steps per period of each mode's own reference frequency (see :class:`BankIntegrator`).
    decimation : int, optional
        Reference steps per output sample (default ``round(steps_per_period / 8)``:
        8 samples per period of the reference mode).
    initial : InitialState or str or array_like (n_modes, 4)
        As :func:`simulate`, for every mode.
    max_samples : int
        Guard on stored values (samples times modes).
    method : Method or str
        ``rk4`` (default) or ``etd4`` (:class:`Method`).

    Returns
    -------
    BankResult
        For a bank of one, ``states[:, 0]``, ``mu[:, 0]`` and ``t`` equal those of
        :func:`simulate` at the same decimation (bit for bit).

    Raises
    ------
    DivergenceError
        With ``.result`` the :class:`BankResult` up to the last complete sample
        and ``.mode`` the index of the mode that diverged.
    """
    bank = Bank.of(bank)
    force = bank.shared.F_brake if force is None else force
    speed, force = check_inputs(speed, force)
    integ = BankIntegrator(bank, steps_per_period, method=method)
    n, dt = integ.n_modes, integ.dt
    n_steps = steps_for(duration, dt)
    if decimation is None:
        decimation = max(1, int(round(steps_per_period / 8)))
    decimation = _decimation_for(n_steps, decimation, max(1, max_samples // n))
    if n > 1:
        n_steps -= n_steps % decimation
    if isinstance(initial, (str, InitialState)):
        integ.state = np.stack([initial_state(p, initial, speed, force) for p in bank.modes])
    else:
        integ.state = initial
    m = n_steps // decimation
    # touched before the timed call: first-touch page faults inside the kernel cost more
    # than the integration itself on some machines (VMs)
    out, out_mu = np.empty((m, n, 4)), np.empty((m, n))
    out.fill(0.0)
    out_mu.fill(0.0)
    integ.steps_per_sample(decimation)          # plans the lanes before the timed call
    if n == 1:
        warm_up()
    else:
        warm_up_bank(bank.shared.friction_law)
    err = None
    t0 = time.perf_counter()
    try:
        states, mu = integ.advance(n_steps, speed, force, decimation, out, out_mu)
    except DivergenceError as exc:
        (states, mu), err = exc.result, exc
    res = _bank_result(integ, decimation, states, mu, time.perf_counter() - t0, speed, force, err)
    if err is not None:
        exc = DivergenceError(f"simulation diverged (non-finite state) in mode {err.mode_name} at "
                              f"t = {integ.time_s:.6g} s; {res.t.size} samples up to there are kept",
                              result=res)
        exc.mode, exc.mode_name = err.mode, err.mode_name
        raise exc
    return res


def _bank_result(integ, decimation, states, mu, wall, speed, force, err):
    """The BankResult of a run of ``integ`` (BankIntegrator) that wrote ``states``
    (k, n_modes, 4) and ``mu`` (k, n_modes) in ``wall`` [s] at constant (speed [m/s],
    force [N]); ``err`` the DivergenceError that stopped it, or None."""
    k, dt = states.shape[0], integ.dt
    ns, hs = integ.steps_per_sample(decimation), integ.mode_dts(decimation)
    if integ.n_modes == 1:
        mode_steps = np.array([integ.steps], dtype=np.int64)
    else:
        mode_steps = (integ.steps // decimation) * ns
    return BankResult(t=(np.arange(k) + 1) * decimation * dt, states=states, mu=mu,
                      names=integ.bank.names, dt=dt, dts=hs, steps_per_sample=ns,
                      reference=integ.reference, steps=integ.steps, wall_s=wall,
                      final_state=integ.state.copy(), diverged=err is not None,
                      diverged_mode=None if err is None else err.mode,
                      speed=np.full(k, speed), force=np.full(k, force), mode_steps=mode_steps)

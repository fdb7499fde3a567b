"""Speed sweeps and stability boundaries from transient simulations (paper Sec. 4).

Owns: speed sweeps of one mode and of a bank (:func:`speed_sweep`, :func:`bank_speed_sweep`),
their stability boundaries, the Hopf criticality in disc speed and the transient growth rate.
May import: ``assessment``, ``signals``, ``stability``, ``transient``, ``errors``; no ROS, no MCAP.

Two criteria for the critical braking speed, side by side:

linear
    growth rate (max Re lambda) of the model linearised about steady sliding,
    including the friction-slope term (:mod:`brake_squeal.stability`), computed by the
    production linearisation :mod:`brake_squeal.assessment`; the critical speed is where it
    falls below a growth-rate threshold.
transient
    the envelope growth rate fitted from simulations from rest (the paper's
    method, made quantitative), with the same threshold.
"""

import math
from dataclasses import dataclass

import numpy as np

from brake_squeal import assessment, signals, stability, transient
from brake_squeal.errors import DivergenceError, ParameterError

__all__ = ["SpeedSweep", "speed_sweep", "StabilityBoundary", "stability_boundary",
           "BankSweep", "bank_speed_sweep", "BankBoundary", "bank_stability_boundary",
           "HopfCriticality", "hopf_criticality", "transient_growth_rate"]

#: Output decimation of sweep simulations (~36 samples per period at 40 steps/period).
_SWEEP_DECIMATION = 4
#: Members integrated per ensemble call (progress granularity).
_BATCH = 2


@dataclass
class SpeedSweep:
    """Transient results versus disc speed.

    Attributes
    ----------
    speed : ndarray, shape (n,)
        [m/s].
    amplitude_y_dot : ndarray, shape (n,)
        max |Y'| over the last ``tail_s`` of each run [m/s].
    amplitude_x_dot : ndarray, shape (n,)
        max |X'| over the same window [m/s].
    growth_rate : ndarray, shape (n,)
        Envelope growth rate fitted from the run [1/s].
    linear_growth_rate : ndarray, shape (n,)
        max Re(lambda) of the steady-sliding linearisation [1/s].
    dominant_freq_hz : ndarray, shape (n,)
        Of Y' over the last ``tail_s`` [Hz].
    duration, tail_s : float
        Simulated time and evaluation window [s].
    diverged : ndarray of bool, shape (n,)
    """

    speed: np.ndarray
    amplitude_y_dot: np.ndarray
    amplitude_x_dot: np.ndarray
    growth_rate: np.ndarray
    linear_growth_rate: np.ndarray
    dominant_freq_hz: np.ndarray
    duration: float
    tail_s: float
    diverged: np.ndarray


def speed_sweep(p, speeds, duration=0.5, force=None, tail_s=0.1, progress=None):
    """Simulate from rest at each speed (in parallel batches) and summarise.

    Parameters
    ----------
    p : ModelParams
    speeds : array_like, shape (n,)
        Disc speeds [m/s], n >= 1.
    duration : float
        Simulated time per speed [s] (> tail_s).
    force : float, optional
        Brake force [N] (default ``p.F_brake``).
    tail_s : float
        Window at the end for amplitudes and frequency [s].
    progress : callable, optional
        Called with the number of speeds finished after each batch.

    Returns
    -------
    SpeedSweep
    """
    speeds = _check_sweep(speeds, duration, tail_s)
    force = p.F_brake if force is None else force
    hopf = assessment.hopf_point(p)
    n = speeds.size
    amp_y, amp_x, growth, lin, freq = (np.full(n, math.nan) for _ in range(5))
    div = np.zeros(n, dtype=bool)
    for start in range(0, n, _BATCH):
        batch = speeds[start:start + _BATCH]
        results = transient.simulate_ensemble(p, batch, force, duration,
                                              decimation=_SWEEP_DECIMATION)
        for j, (v, r) in enumerate(zip(batch, results)):
            i = start + j
            op = assessment.operating_point(p, v, force, hopf)
            lin[i] = op.max_real_part
            div[i], amp_y[i], amp_x[i], freq[i], growth[i] = _run_summary(p, r, op, tail_s)
        if progress:
            progress(min(n, start + _BATCH))
    return SpeedSweep(speeds, amp_y, amp_x, growth, lin, freq, float(duration), float(tail_s), div)


def _check_sweep(speeds, duration, tail_s):
    """The speeds as a flat array; an empty range or a duration not above the tail raise."""
    speeds = np.asarray(speeds, dtype=float).ravel()
    if speeds.size == 0:
        raise ParameterError("speed range is empty")
    if not duration > tail_s:
        raise ParameterError(f"duration must be > {tail_s:g} s, got {duration:g}")
    return speeds


def _run_summary(p, r, op, tail_s):
    """(diverged, max |Y'|, max |X'|, dominant frequency of Y' over the tail, envelope growth
    rate) of one run ``r`` (SimResult) at the operating point ``op``."""
    if r.diverged or r.t.size < 2:     # unbounded growth: no limit cycle, amplitudes undefined
        return (True, math.nan, math.nan, math.nan,
                transient_growth_rate(p, r, op) if r.t.size > 10 else math.nan)
    tail = r.t >= r.t[-1] - tail_s
    return (False, np.abs(r.states[tail, 3]).max(), np.abs(r.states[tail, 2]).max(),
            signals.dominant_frequency_hz(r.states[tail, 3], 1.0 / r.sample_dt),
            transient_growth_rate(p, r, op))


@dataclass
class BankSweep:
    """Transient results of a bank versus disc speed: each mode's and their superposition.

    Attributes
    ----------
    speed : ndarray, shape (n,)
        [m/s].
    names : tuple of str
    modes : tuple of SpeedSweep
        Each mode's summary (from its own run in the bank's kernel call).
    amplitude_y_dot : ndarray, shape (n,)
        max |sum of the modes' Y'| over the tail: the pad's velocity [m/s].
    dominant_freq_hz : ndarray, shape (n,)
        Of the sum over the tail [Hz].
    duration, tail_s : float
    """

    speed: np.ndarray
    names: tuple
    modes: tuple
    amplitude_y_dot: np.ndarray
    dominant_freq_hz: np.ndarray
    duration: float
    tail_s: float


def bank_speed_sweep(bank, speeds, duration=0.5, force=None, tail_s=0.1, progress=None):
    """:func:`speed_sweep` of every mode of a bank, simulated together, plus the superposition.

    Parameters
    ----------
    bank : Bank
    speeds : array_like, shape (n,)
        Disc speeds [m/s], n >= 1.
    duration : float
        Simulated time per speed [s] (> tail_s).
    force : float, optional
        Brake force [N] (default the bank's ``F_brake``).
    tail_s : float
    progress : callable, optional
        Called with the number of speeds finished.

    Returns
    -------
    BankSweep
    """
    speeds = _check_sweep(speeds, duration, tail_s)
    force = bank.shared.F_brake if force is None else force
    lin = assessment.BankLinearisation(bank.modes, [assessment.hopf_point(p) for p in bank.modes])
    n, m = speeds.size, bank.n_modes
    per = np.full((m, 6, n), math.nan)          # diverged, amp_y, amp_x, freq, growth, linear
    amp, freq = np.full(n, math.nan), np.full(n, math.nan)
    for i, v in enumerate(speeds):
        try:
            r = transient.simulate_bank(bank, v, force, duration)
        except DivergenceError as exc:     # one mode blew up: the run stops there for all
            r = exc.result
        for k, (p, op) in enumerate(zip(bank.modes, lin.operating_points(v, force))):
            per[k, :5, i] = _run_summary(p, r.mode_result(k), op, tail_s)
            per[k, 5, i] = op.max_real_part
        if r.diverged_mode is None:
            tail = r.t >= r.t[-1] - tail_s
            amp[i] = np.abs(r.y_dot[tail]).max()
            freq[i] = signals.dominant_frequency_hz(r.y_dot[tail], 1.0 / r.sample_dt)
        if progress:
            progress(i + 1)
    modes = tuple(SpeedSweep(speeds, q[1], q[2], q[4], q[5], q[3], float(duration), float(tail_s),
                             q[0] == 1.0) for q in per)
    return BankSweep(speeds, bank.names, modes, amp, freq, float(duration), float(tail_s))


def transient_growth_rate(p, result, op):
    """Envelope growth rate of a simulation from rest [1/s].

    The amplitude measure is the vibration energy about steady sliding
    (:func:`signals.energy`); the envelope window is 1 ms for a flutter pair
    (fast growth) and one beat period of the two modes otherwise.

    Parameters
    ----------
    p : ModelParams
    result : SimResult
    op : OperatingPoint
        Linearisation at the run's speed (for the steady state and beat period).

    Returns
    -------
    float
        [1/s].
    """
    xs, _ = stability.steady_state(p, op.speed, op.force)
    e = signals.energy(p, result.states, xs[:2])
    fast = op.max_real_part > 2.0 * stability.DEFAULT_GROWTH_THRESHOLD
    window = 1e-3 if fast else max(1e-3, stability.beat_period_s(op))
    return signals.envelope_growth_rate(result.t, e, window_s=window)


@dataclass
class StabilityBoundary:
    """Critical speeds from both criteria.

    Attributes
    ----------
    sweep : SpeedSweep
    threshold : float
        Growth-rate threshold [1/s].
    critical_speed_linear : float or None
        Where the linearised growth rate crosses the threshold
        (:func:`brake_squeal.assessment.critical_speed`) [m/s].
    critical_speed_transient : float or None
        Where the fitted envelope growth rate crosses it (grid interpolation) [m/s].
    critical_speed_coupling : float or None
        Where mu(v) = mu0: mode-coupling onset without the slope term [m/s].
    """

    sweep: SpeedSweep
    threshold: float
    critical_speed_linear: float
    critical_speed_transient: float
    critical_speed_coupling: float


def stability_boundary(p, speeds, duration=1.0, force=None,
                       threshold=stability.DEFAULT_GROWTH_THRESHOLD, progress=None):
    """Critical braking speed by the linear and the transient criterion.

    Parameters
    ----------
    p : ModelParams
    speeds : array_like, shape (n,)
        Increasing disc speeds [m/s].
    duration : float
        Simulated time per speed [s].
    force : float, optional
        Brake force [N].
    threshold : float
        Growth rate that counts as squeal [1/s].
    progress : callable, optional

    Returns
    -------
    StabilityBoundary
    """
    return _boundary(p, speed_sweep(p, speeds, duration, force, progress=progress), force,
                     threshold)


def _boundary(p, sw, force, threshold):
    """StabilityBoundary of mode ``p`` from its sweep ``sw``."""
    lin = assessment.critical_speed(p, force, threshold, v_max=max(20.0, float(np.max(sw.speed))))
    return StabilityBoundary(
        sweep=sw, threshold=threshold, critical_speed_linear=lin,
        critical_speed_transient=stability.critical_speed(sw.speed, sw.growth_rate, threshold),
        critical_speed_coupling=stability.coupling_critical_speed(p, force))


@dataclass
class BankBoundary:
    """Critical speeds of a bank: each mode's, and the bank's = the highest.

    Attributes
    ----------
    sweep : BankSweep
    names : tuple of str
    modes : tuple of StabilityBoundary
        Each mode's critical speeds (linear, transient, coupling).
    critical_speed_linear, critical_speed_transient : float or None
        The highest of the modes' (None when no mode has one) [m/s].
    """

    sweep: BankSweep
    names: tuple
    modes: tuple
    critical_speed_linear: float
    critical_speed_transient: float


def _highest(values):
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return max(vals) if vals else None


def bank_stability_boundary(bank, speeds, duration=1.0, force=None,
                            threshold=stability.DEFAULT_GROWTH_THRESHOLD, progress=None):
    """:func:`stability_boundary` of every mode of a bank; the bank squeals below the highest.

    Parameters
    ----------
    bank : Bank
    speeds, duration, force, threshold, progress
        As :func:`stability_boundary`.

    Returns
    -------
    BankBoundary
    """
    sw = bank_speed_sweep(bank, speeds, duration, force, progress=progress)
    modes = tuple(_boundary(p, s, force, threshold) for p, s in zip(bank.modes, sw.modes))
    return BankBoundary(sw, bank.names, modes,
                        _highest(m.critical_speed_linear for m in modes),
                        _highest(m.critical_speed_transient for m in modes))


@dataclass
class HopfCriticality:
    """Super- or subcritical character of the Hopf bifurcation in disc speed.

    Attributes
    ----------
    speed_hopf : float or None
        Speed where the linearised growth rate crosses zero [m/s].
    kind : str
        ``"supercritical"``, ``"subcritical"``, ``"none"`` (steady sliding
        unstable or stable at every speed in range) or ``"undetermined"`` (no
        limit cycle reached within the duration).
    amplitude_below : float
        Limit-cycle max |Y'| at ``speed_hopf - delta`` from rest [m/s].
    amplitude_above : float
        max |Y'| at ``speed_hopf + delta`` continued from that limit cycle [m/s].
    delta : float
        Speed offset [m/s].
    reason : str
    """

    speed_hopf: float
    kind: str
    amplitude_below: float
    amplitude_above: float
    delta: float
    reason: str


def hopf_criticality(p, force=None, delta=0.1, duration=2.0, v_max=20.0):
    """Classify the Hopf bifurcation by continuation across the zero-growth speed.

    A limit cycle grown at ``v_h - delta`` is continued at ``v_h + delta``,
    where steady sliding is linearly stable: if the vibration persists there
    (bistability: a stable limit cycle coexists with stable sliding) the
    bifurcation is subcritical; if it dies out it is supercritical.

    Parameters
    ----------
    p : ModelParams
    force : float, optional
        Brake force [N].
    delta : float
        Speed offset either side of the bifurcation [m/s].
    duration : float
        Simulated time on each side [s].
    v_max : float
        Search limit for the zero-growth speed [m/s].

    Returns
    -------
    HopfCriticality
    """
    force = p.F_brake if force is None else force
    v_h = assessment.critical_speed(p, force, threshold=0.0, v_max=v_max)
    if v_h is None:
        unstable = assessment.operating_point(p, v_max, force).max_real_part > 0
        why = ("steady sliding is unstable at every speed up to "
               f"{v_max:g} m/s: the friction-slope negative damping exceeds the structural damping"
               if unstable else "steady sliding is stable at every speed")
        return HopfCriticality(None, "none", math.nan, math.nan, delta, why)
    below = transient.simulate(p, v_h - delta, force, duration, decimation=_SWEEP_DECIMATION)
    above = transient.simulate(p, v_h + delta, force, duration, decimation=_SWEEP_DECIMATION,
                               initial=below.final_state)
    tail_b = below.t >= below.t[-1] - 0.1
    tail_a = above.t >= above.t[-1] - 0.1
    a_below = float(np.abs(below.states[tail_b, 3]).max())
    a_above = float(np.abs(above.states[tail_a, 3]).max())
    prev_b = (below.t >= below.t[-1] - 0.2) & ~tail_b
    a_prev = float(np.abs(below.states[prev_b, 3]).max())
    if a_below > 1.05 * a_prev:
        return HopfCriticality(v_h, "undetermined", a_below, a_above, delta,
                               f"no limit cycle within {duration:g} s at {v_h - delta:.3f} m/s "
                               "(still growing): use a longer duration or larger delta")
    decay = math.exp(assessment.operating_point(p, v_h + delta, force).max_real_part * duration)
    if decay > 0.25:
        return HopfCriticality(v_h, "undetermined", a_below, a_above, delta,
                               f"steady sliding at {v_h + delta:.3f} m/s is too weakly stable to "
                               f"tell within {duration:g} s (linear decay factor {decay:.2f})")
    sub = a_above > 0.5 * a_below
    kind = "subcritical" if sub else "supercritical"
    reason = (f"limit cycle of {a_below:.3g} m/s at {v_h - delta:.3f} m/s "
              + ("persists" if sub else "decays") + f" ({a_above:.3g} m/s) at {v_h + delta:.3f} m/s "
              "where steady sliding is linearly stable")
    return HopfCriticality(v_h, kind, a_below, a_above, delta, reason)

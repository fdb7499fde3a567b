"""Transient analysis: compiled fixed-step integration of the nonlinear model.

May import: ``cea``, ``model``, ``friction``, ``bank``, ``errors``, ``validation``, numba; no ROS,
no MCAP.

The equations of motion are those of :mod:`brake_squeal.model` with mu evaluated
from the current state at every right-hand-side call (:mod:`brake_squeal.friction`),
``M x'' + C(mu) x' + K(mu) x = F``, state ``s = (X, Y, X', Y')`` [m, m, m/s, m/s].

The kernel is numba-compiled (``cache=True``): it advances the state in place for
a block of steps with inputs (disc speed v [m/s], brake force F [N]) held
constant per segment, writes every ``decimation``-th state into preallocated
arrays, and stops at the first non-finite value. Callers step in blocks (about
1 ms of simulated time or more), never per step.

Methods: classic RK4 (the paper's) at 40 steps per period of the coalescence
frequency by default. RK4 damps the 7 kHz oscillation numerically by about
3 %/s at 40 steps/period (amplification |R(i w dt)| = 1 - (w dt)^6/144 per step);
more steps per period cut that as the 6th power (80 steps/period: ~0.05 %/s).

Banks of modes (:class:`~brake_squeal.bank.Bank`): :class:`BankIntegrator` and
:func:`simulate_bank` integrate all modes of a bank in one compiled call, each
mode at its own step, on a common output-sample grid. The modes are lanes of
arrays (structure of arrays, padded to a multiple of 8 lanes) and the loop over
lanes has no branches, so LLVM vectorises it (4 doubles per AVX2 instruction
on x86: one RK4 step of 8 modes costs about 1.4 scalar steps with the 'paper'
law; the 'signed' law calls libm tanh per lane and does not vectorise). A bank
of one mode runs the single-mode kernel (bit-for-bit the results of
:class:`Integrator`).
"""

import enum
import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from brake_squeal import cea, model
from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.friction import FrictionLaw, check_inputs
from brake_squeal.validation import check_nonnegative, check_positive

__all__ = [
    "Method",
    "InitialState",
    "DEFAULT_STEPS_PER_PERIOD",
    "MAX_STEPS",
    "SimResult",
    "Integrator",
    "reference_frequency_hz",
    "default_dt",
    "initial_state",
    "rhs",
    "warm_up",
    "simulate",
    "simulate_series",
    "simulate_ensemble",
    "BankResult",
    "BankIntegrator",
    "reference_mode",
    "bank_default_dt",
    "warm_up_bank",
    "simulate_bank",
    "param_vector",
    "PARAM_VECTOR_COLUMNS",
]

#: Default RK4 steps per period of the coalescence frequency.
DEFAULT_STEPS_PER_PERIOD = 40
#: Upper bound on the steps of one run (memory and time guard).
MAX_STEPS = 2_000_000_000
#: Upper bound on stored output samples of one run (each 5 float64).
MAX_SAMPLES = 20_000_000
#: |state| above this counts as diverged [m or m/s].
_BLOWUP = 1e6
#: Lanes of the bank kernel are padded to a multiple of this (the vectorised loop body
#: handles 8 lanes per iteration; fewer lanes would run its scalar remainder).
_BANK_LANES = 8
#: Number of per-lane constants of the bank kernel (``_coeffs`` without the law flag).
_NK = 18
#: LLVM fast-math flags for the kernel: contraction (FMA) and reassociation, no
#: finite-math assumptions (the blow-up check must still see inf and NaN).
_FASTMATH = {"contract", "reassoc", "arcp", "nsz"}


class Method(str, enum.Enum):
    """Integration method."""

    RK4 = "rk4"


class InitialState(str, enum.Enum):
    """Initial condition of a simulation."""

    REST = "rest"                 #: X = Y = X' = Y' = 0 (the paper)
    EQUILIBRIUM = "equilibrium"   #: static equilibrium at mu(v), velocities 0


#: Columns of the kernels' parameter vector (:func:`param_vector`) by model parameter
#: (``theta``: its tangent and its cosine; ``friction_law``: its code).
PARAM_VECTOR_COLUMNS = {"m1": (0,), "m2": (1,), "k1": (2,), "k2": (3,), "theta": (4, 5),
                        "c1": (6,), "c2": (7,), "mu_s": (8,), "mu_k": (9,), "v_reg": (10,),
                        "v_stop": (11,), "f_contact": (12,)}


def param_vector(p):
    """Float64 vector of parameters in the kernels' order, shape (14,) (:data:`PARAM_VECTOR_COLUMNS`)."""
    return np.array([p.m1, p.m2, p.k1, p.k2, math.tan(p.theta), math.cos(p.theta), p.c1, p.c2,
                     p.mu_s, p.mu_k, p.v_reg, p.v_stop, p.f_contact,
                     float(FrictionLaw(p.friction_law).code)])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _coeffs(pv, v, force):
    """Per-segment constants: M^-1 C(mu) and M^-1 K(mu) split as A0 + mu A1, friction terms.

    Index 17 is the signed-law flag, 18 the direction factor of the paper law
    (``sign(v)``, +1 for v >= 0 and for the signed law), already folded into A1
    (indices 4-7): the step uses the magnitude ``mu(|v_rel|)``."""
    m1, m2, k1, k2, t, c = pv[0], pv[1], pv[2], pv[3], pv[4], pv[5]
    c1, c2, mu_s, mu_k, v_reg, v_stop, f_contact = pv[6], pv[7], pv[8], pv[9], pv[10], pv[11], pv[12]
    im = 1.0 / (m2 * (1.0 + t * t))
    fade = min(1.0, abs(v) / v_stop) * min(1.0, max(force, 0.0) / f_contact)
    signed = pv[13] == 1.0
    # the mu-terms M^-1 (dC/dmu, dK/dmu): for the paper law and v < 0 the friction force
    # follows the sliding direction, mu_eff = -mu(|v_rel|): the sign is folded in here
    # (an exact negation), so the step is the same code for both directions
    a4, a5, a6, a7 = t * (c2 - c1) * im, c1 * im, t * (k2 - k1) * im, k1 * im
    sgn = 1.0
    if v < 0.0 and not signed:
        a4, a5, a6, a7, sgn = -a4, -a5, -a6, -a7, -1.0
    return ((c1 * t * t + c2) * im, -c1 * t * im, (k1 * t * t + k2) * im, -k1 * t * im,
            a4, a5, a6, a7,
            c1 / m1, k1 / m1, t, -force / m1,
            v, 1.0 / c, fade * mu_s, fade * mu_k, 1.0 / v_reg, signed, sgn)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _accel(k, x, y, xd, yd):
    """Accelerations (X'', Y'') and the effective mu (signed: ``sign(v) mu`` for the paper law)
    for the constants ``k`` from :func:`_coeffs`."""
    v_rel = k[12] - xd * k[13]
    mu = max(k[14] - k[15] * abs(v_rel), 0.0)
    if k[17]:
        mu *= math.tanh(v_rel * k[16])
    xdd = -(k[0] * xd + k[1] * yd + k[2] * x + k[3] * y) - mu * (k[4] * xd + k[5] * yd + k[6] * x + k[7] * y)
    ydd = k[8] * (k[10] * xd - yd) + k[9] * (k[10] * x - y) + k[11]
    return xdd, ydd, mu * k[18]


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rk4_segments(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu):
    """Advance ``state`` (4,) in place over segments of constant inputs.

    Returns (samples written, steps done, new phase, status); status 0 ok,
    1 non-finite or blown-up state (the state is left at the last good step).
    A sample is written after every ``decim``-th step (global count, ``phase``
    carries the count across calls); ``out`` (n, 4) and ``out_mu`` (n,).
    """
    x, y, xd, yd = state[0], state[1], state[2], state[3]
    h2, h6 = 0.5 * dt, dt / 6.0
    n_out, done = 0, 0
    cap = out.shape[0]
    for s in range(seg_v.shape[0]):
        k = _coeffs(pv, seg_v[s], seg_f[s])
        for _ in range(seg_steps[s]):
            a1x, a1y, mu = _accel(k, x, y, xd, yd)
            vx2, vy2 = xd + h2 * a1x, yd + h2 * a1y
            a2x, a2y, _m = _accel(k, x + h2 * xd, y + h2 * yd, vx2, vy2)
            vx3, vy3 = xd + h2 * a2x, yd + h2 * a2y
            a3x, a3y, _m = _accel(k, x + h2 * vx2, y + h2 * vy2, vx3, vy3)
            vx4, vy4 = xd + dt * a3x, yd + dt * a3y
            a4x, a4y, _m = _accel(k, x + dt * vx3, y + dt * vy3, vx4, vy4)
            nx = x + h6 * (xd + 2.0 * vx2 + 2.0 * vx3 + vx4)
            ny = y + h6 * (yd + 2.0 * vy2 + 2.0 * vy3 + vy4)
            nxd = xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
            nyd = yd + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
            if not (abs(nx) < _BLOWUP and abs(ny) < _BLOWUP and abs(nxd) < _BLOWUP
                    and abs(nyd) < _BLOWUP):
                state[0], state[1], state[2], state[3] = x, y, xd, yd
                return n_out, done, phase, 1
            x, y, xd, yd = nx, ny, nxd, nyd
            done += 1
            phase += 1
            if phase >= decim:
                phase = 0
                if n_out < cap:
                    out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = x, y, xd, yd
                    out_mu[n_out] = _accel(k, x, y, xd, yd)[2]
                    n_out += 1
    state[0], state[1], state[2], state[3] = x, y, xd, yd
    return n_out, done, phase, 0


@numba.njit(cache=True, parallel=True)
def _rk4_ensemble(states, pvs, dts, seg_v, seg_f, seg_steps, decim, out, out_mu, status):
    """Independent members in parallel: states (n, 4), pvs (n, 14), dts (n,),
    seg_* (n, n_seg), out (n, m, 4), out_mu (n, m), status (n,)."""
    for i in numba.prange(states.shape[0]):
        _n, _d, _p, st = _rk4_segments(states[i], pvs[i], dts[i], seg_v[i], seg_f[i], seg_steps[i],
                                       decim, 0, out[i], out_mu[i])
        status[i] = st


def warm_up():
    """Load (or compile) the kernel so that timings exclude it (~0.3-2 s once per process)."""
    _rk4_segments(np.zeros(4), np.ones(14), 1e-6, np.zeros(1), np.zeros(1),
                  np.zeros(1, dtype=np.int64), 1, 0, np.empty((1, 4)), np.empty(1))


def rhs(p, s, v, force=None):
    """Right-hand side ``s' = f(s)`` of the nonlinear model (same code as the kernel).

    Parameters
    ----------
    p : ModelParams
    s : array_like, shape (4,)
        State (X, Y, X', Y') [m, m, m/s, m/s].
    v : float
        Disc sliding speed [m/s].
    force : float, optional
        Brake force [N] (default ``p.F_brake``).

    Returns
    -------
    ndarray, shape (4,)
        (X', Y', X'', Y'') [m/s, m/s, m/s^2, m/s^2].
    """
    force = p.F_brake if force is None else force
    k = _coeffs(param_vector(p), float(v), float(force))
    xdd, ydd, _ = _accel(k, *map(float, s))
    return np.array([s[2], s[3], xdd, ydd])


def reference_frequency_hz(p):
    """Frequency that sets the default step: the coalescence frequency [Hz].

    Parameters
    ----------
    p : ModelParams

    Returns
    -------
    float
        Coalescence frequency for mu in [0, 5], or the highest modal frequency
        at mu = 0 when there is no Hopf point [Hz].
    """
    h = cea.hopf_point(p, 0.0, 5.0)
    if h is not None:
        return h.freq_hz
    return float(model.frequencies_hz(model.eigenvalues(p, 0.0)).max())


def default_dt(p, steps_per_period=DEFAULT_STEPS_PER_PERIOD):
    """Time step giving ``steps_per_period`` steps per reference period [s].

    Parameters
    ----------
    p : ModelParams
    steps_per_period : float
        Steps per period of :func:`reference_frequency_hz`, in [4, 100000].

    Returns
    -------
    float
        dt [s].
    """
    from brake_squeal.validation import check_range
    n = check_range("steps_per_period", steps_per_period, 4, 100000)
    return 1.0 / (n * reference_frequency_hz(p))


def initial_state(p, kind=InitialState.REST, v=0.0, force=None):
    """Initial state vector.

    Parameters
    ----------
    p : ModelParams
    kind : InitialState or str
        ``rest`` (all zero, the paper) or ``equilibrium`` (static equilibrium at
        mu(v) with zero velocities).
    v : float
        Disc speed used for the equilibrium friction [m/s].
    force : float, optional
        Brake force [N] (default ``p.F_brake``).

    Returns
    -------
    ndarray, shape (4,)
    """
    try:
        kind = InitialState(kind)
    except ValueError:
        raise ParameterError(f"initial must be 'rest' or 'equilibrium', got {kind!r}") from None
    if kind is InitialState.REST:
        return np.zeros(4)
    from brake_squeal.friction import friction_coefficient
    force = p.F_brake if force is None else force
    mu = float(friction_coefficient(p, v, 0.0, force))
    x0 = model.static_equilibrium(p.replace(F_brake=force), mu)
    return np.array([x0[0], x0[1], 0.0, 0.0])


@dataclass
class SimResult:
    """Decimated output of a simulation.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    states : ndarray, shape (n, 4)
        (X, Y, X', Y') [m, m, m/s, m/s].
    mu : ndarray, shape (n,)
        Friction coefficient at each sample [-].
    dt : float
        Integration step [s].
    steps : int
        Steps integrated.
    wall_s : float
        Wall time of the integration [s] (excludes compilation).
    final_state : ndarray, shape (4,)
        State after the last step.
    diverged : bool
        True if the run stopped early at a non-finite / blown-up state.
    speed, force : ndarray, shape (n,)
        Inputs held at each sample [m/s], [N].
    """

    t: np.ndarray
    states: np.ndarray
    mu: np.ndarray
    dt: float
    steps: int
    wall_s: float
    final_state: np.ndarray
    diverged: bool = False
    speed: np.ndarray = field(default=None)
    force: np.ndarray = field(default=None)

    @property
    def sample_dt(self):
        """float: time between output samples [s]."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else self.dt

    @property
    def realtime_factor(self):
        """float: simulated seconds per wall second."""
        return self.steps * self.dt / self.wall_s if self.wall_s > 0 else math.inf


class Integrator:
    """Stateful block integrator (what the node drives in real time).

    Parameters
    ----------
    p : ModelParams
    dt : float, optional
        Step [s]; default :func:`default_dt` with ``steps_per_period``.
    steps_per_period : float
        Used when ``dt`` is not given.
    state : array_like, shape (4,), optional
        Initial state (default at rest).

    Attributes
    ----------
    state : ndarray, shape (4,)
        Current state, advanced in place.
    time_s : float
        Simulated time since construction [s].
    """

    def __init__(self, p, dt=None, steps_per_period=DEFAULT_STEPS_PER_PERIOD, state=None):
        self.params = p
        self.dt = check_positive("dt", dt) if dt is not None else default_dt(p, steps_per_period)
        self._pv = param_vector(p)
        self.state = np.zeros(4) if state is None else np.array(state, dtype=float).reshape(4)
        self.time_s = 0.0
        self.steps = 0
        self._phase = 0
        # one input segment per call, reused (no array allocations in the real-time loop)
        self._seg_v, self._seg_f = np.empty(1), np.empty(1)
        self._seg_n = np.empty(1, dtype=np.int64)

    def set_params(self, p):
        """Switch to new parameters between blocks (the state is kept).

        Parameters
        ----------
        p : ModelParams
        """
        self.params = p
        self._pv = param_vector(p)

    def advance(self, n_steps, v, force, decimation=1, out=None, out_mu=None):
        """Integrate ``n_steps`` steps with constant inputs.

        Parameters
        ----------
        n_steps : int
            Steps to take (>= 0).
        v : float
            Disc speed [m/s].
        force : float
            Brake force [N].
        decimation : int
            Store every ``decimation``-th state (counted across calls).
        out : ndarray, shape (m, 4), optional
            Preallocated output; default sized for the block.
        out_mu : ndarray, shape (m,), optional

        Returns
        -------
        (ndarray, ndarray)
            Views ``(states (k, 4), mu (k,))`` of the samples written.

        Raises
        ------
        DivergenceError
            The state became non-finite; ``state`` holds the last good step.
        """
        decimation = max(1, int(decimation))
        if out is None:
            m = n_steps // decimation + 1
            out, out_mu = np.empty((m, 4)), np.empty(m)
        self._seg_v[0], self._seg_f[0], self._seg_n[0] = v, force, n_steps
        n, done, self._phase, status = _rk4_segments(
            self.state, self._pv, self.dt, self._seg_v, self._seg_f, self._seg_n,
            decimation, self._phase, out, out_mu)
        self.steps += done
        self.time_s += done * self.dt
        if status:
            raise DivergenceError(f"state became non-finite at t = {self.time_s:.6g} s "
                                  f"(v = {v:g} m/s, F = {force:g} N)", result=(out[:n], out_mu[:n]))
        return out[:n], out_mu[:n]


def _check_inputs(speed, force):
    return check_inputs(speed, force)


def _steps_for(duration, dt):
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


def simulate_series(p, t_knots, speed, force, duration, dt=None,
                    steps_per_period=DEFAULT_STEPS_PER_PERIOD, decimation=1,
                    initial=InitialState.REST, max_samples=MAX_SAMPLES):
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

    Returns
    -------
    SimResult

    Raises
    ------
    DivergenceError
        With ``.result`` the :class:`SimResult` up to the last finite sample.
    """
    t_knots = np.atleast_1d(np.asarray(t_knots, dtype=float))
    speed = np.broadcast_to(np.asarray(speed, dtype=float), t_knots.shape).copy()
    force = np.broadcast_to(np.asarray(force, dtype=float), t_knots.shape).copy()
    if t_knots.size == 0 or t_knots[0] != 0.0 or np.any(np.diff(t_knots) <= 0):
        raise ParameterError("t_knots must start at 0 and increase strictly")
    for v_, f_ in zip(speed, force):
        _check_inputs(v_, f_)
    dt = default_dt(p, steps_per_period) if dt is None else check_positive("dt", dt)
    n_steps = _steps_for(duration, dt)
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
    n, done, _, status = _rk4_segments(state, pv, dt, seg_v, seg_f, seg_steps, decimation, 0,
                                       out, out_mu)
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
             decimation=1, initial=InitialState.REST, max_samples=MAX_SAMPLES):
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
    dt, steps_per_period, decimation, initial, max_samples
        As :func:`simulate_series`.

    Returns
    -------
    SimResult
    """
    force = p.F_brake if force is None else force
    speed, force = _check_inputs(speed, force)
    return simulate_series(p, [0.0], [speed], [force], duration, dt, steps_per_period,
                           decimation, initial, max_samples)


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
        _check_inputs(v_, f_)
    dts = np.array([default_dt(q, steps_per_period) for q in plist])
    steps = np.array([_steps_for(duration, d) for d in dts], dtype=np.int64)
    decimation = _decimation_for(int(steps.max()), decimation, max_samples // n)
    m = int(steps.max()) // decimation
    states = np.stack([initial_state(q, initial, v_, f_) for q, v_, f_ in zip(plist, speeds, forces)])
    pvs = np.stack([param_vector(q) for q in plist])
    out, out_mu = np.zeros((n, m, 4)), np.zeros((n, m))
    status = np.zeros(n, dtype=np.int64)
    _rk4_ensemble(states[:1].copy(), pvs[:1], dts[:1], speeds[:1, None], forces[:1, None],
                  np.zeros((1, 1), dtype=np.int64), decimation, out[:1], out_mu[:1], status[:1])
    t0 = time.perf_counter()
    _rk4_ensemble(states, pvs, dts, speeds[:, None], forces[:, None], steps[:, None], decimation,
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


# ---------------------------------------------------------------- banks of modes
@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rk4_step(k, h, x, y, xd, yd):
    """One classic RK4 step of size ``h``: the expressions of :func:`_rk4_segments` (compiled
    into a vector loop the results agree with it to rounding, not bit for bit).

    ``h = 0`` leaves a finite state unchanged (the padding steps of a bank)."""
    h2, h6 = 0.5 * h, h / 6.0
    a1x, a1y, _m = _accel(k, x, y, xd, yd)
    vx2, vy2 = xd + h2 * a1x, yd + h2 * a1y
    a2x, a2y, _m = _accel(k, x + h2 * xd, y + h2 * yd, vx2, vy2)
    vx3, vy3 = xd + h2 * a2x, yd + h2 * a2y
    a3x, a3y, _m = _accel(k, x + h2 * vx2, y + h2 * vy2, vx3, vy3)
    vx4, vy4 = xd + h * a3x, yd + h * a3y
    a4x, a4y, _m = _accel(k, x + h * vx3, y + h * vy3, vx4, vy4)
    return (x + h6 * (xd + 2.0 * vx2 + 2.0 * vx3 + vx4),
            y + h6 * (yd + 2.0 * vy2 + 2.0 * vy3 + vy4),
            xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
            yd + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y))


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _lane(kk, i, signed):
    """The :func:`_coeffs` tuple of lane ``i`` from the per-lane constants ``kk`` (18, L)."""
    return (kk[0, i], kk[1, i], kk[2, i], kk[3, i], kk[4, i], kk[5, i], kk[6, i], kk[7, i],
            kk[8, i], kk[9, i], kk[10, i], kk[11, i], kk[12, i], kk[13, i], kk[14, i], kk[15, i],
            kk[16, i], signed, kk[17, i])


@numba.njit(cache=True, fastmath=_FASTMATH)
def _bank_replay(s, s0, kk, hs, ns, n_modes, signed):
    """Redo a flagged sample lane by lane with the exact blow-up rule of :func:`_rk4_segments`.

    From the sample-start states ``s0``. Returns the diverged mode whose first bad
    step ends earliest (ties: the lowest index), or -1 if none diverged (then ``s``
    holds the end of the sample). Diverged modes are left at their last good step,
    the others at the sample start.
    """
    bad = np.zeros(n_modes, dtype=np.bool_)
    first, first_t = -1, math.inf
    for i in range(n_modes):
        k = _lane(kk, i, signed)
        x, y, xd, yd = s0[0, i], s0[1, i], s0[2, i], s0[3, i]
        h = hs[i]
        for j in range(ns[i]):
            nx, ny, nxd, nyd = _rk4_step(k, h, x, y, xd, yd)
            if not (abs(nx) < _BLOWUP and abs(ny) < _BLOWUP and abs(nxd) < _BLOWUP
                    and abs(nyd) < _BLOWUP):
                bad[i] = True
                if (j + 1) * h < first_t:
                    first, first_t = i, (j + 1) * h
                break
            x, y, xd, yd = nx, ny, nxd, nyd
        s[0, i], s[1, i], s[2, i], s[3, i] = x, y, xd, yd
    if first >= 0:
        for i in range(n_modes):
            if not bad[i]:
                s[0, i], s[1, i], s[2, i], s[3, i] = s0[0, i], s0[1, i], s0[2, i], s0[3, i]
    return first


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rk4_bank_run(s, pvs, v, force, hs, ns, max_n, n_samples, n_modes, kk, s0, out, out_mu, signed):
    """Body of the bank kernels (``signed`` is a constant in each of them).

    Lanes i < L (``s`` (4, L) structure of arrays, L a multiple of 8): lane i takes
    ``ns[i]`` steps of ``hs[i]`` per output sample and zero-length steps up to
    ``max_n``; padding lanes (i >= n_modes) have ``ns = 0``. The loop over lanes
    is branch-free (selects only) so that it vectorises; the blow-up test is
    accumulated into one flag per sample (sum of |state| >= _BLOWUP or NaN, a
    superset of the exact rule) and a flagged sample is redone by
    :func:`_bank_replay`. Returns (samples written, samples done, status, mode).
    """
    n_lanes = s.shape[1]
    for i in range(n_lanes):
        k = _coeffs(pvs[i], v, force)
        kk[0, i], kk[1, i], kk[2, i], kk[3, i] = k[0], k[1], k[2], k[3]
        kk[4, i], kk[5, i], kk[6, i], kk[7, i] = k[4], k[5], k[6], k[7]
        kk[8, i], kk[9, i], kk[10, i], kk[11, i] = k[8], k[9], k[10], k[11]
        kk[12, i], kk[13, i], kk[14, i], kk[15, i], kk[16, i] = k[12], k[13], k[14], k[15], k[16]
        kk[17, i] = k[18]                 # direction factor of the paper law (k[17]: the law flag)
    cap = out.shape[0]
    n_out = 0
    for smp in range(n_samples):
        for i in range(n_lanes):
            s0[0, i], s0[1, i], s0[2, i], s0[3, i] = s[0, i], s[1, i], s[2, i], s[3, i]
        flag = 0.0
        for j in range(max_n):
            for i in range(n_lanes):
                h = hs[i] if j < ns[i] else 0.0
                nx, ny, nxd, nyd = _rk4_step(_lane(kk, i, signed), h, s[0, i], s[1, i], s[2, i], s[3, i])
                s[0, i], s[1, i], s[2, i], s[3, i] = nx, ny, nxd, nyd
                flag += 0.0 if abs(nx) + abs(ny) + abs(nxd) + abs(nyd) < _BLOWUP else 1.0
        if flag != 0.0:
            mode = _bank_replay(s, s0, kk, hs, ns, n_modes, signed)
            if mode >= 0:
                return n_out, smp, 1, mode
        if n_out < cap:
            for i in range(n_modes):
                x, y, xd, yd = s[0, i], s[1, i], s[2, i], s[3, i]
                out[n_out, i, 0], out[n_out, i, 1], out[n_out, i, 2], out[n_out, i, 3] = x, y, xd, yd
                out_mu[n_out, i] = _accel(_lane(kk, i, signed), x, y, xd, yd)[2]
            n_out += 1
    return n_out, n_samples, 0, -1


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rk4_bank_paper(s, pvs, v, force, hs, ns, max_n, n_samples, n_modes, kk, s0, out, out_mu):
    """Bank kernel for the 'paper' friction law (no tanh: the lane loop vectorises)."""
    return _rk4_bank_run(s, pvs, v, force, hs, ns, max_n, n_samples, n_modes, kk, s0, out, out_mu,
                         False)


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rk4_bank_signed(s, pvs, v, force, hs, ns, max_n, n_samples, n_modes, kk, s0, out, out_mu):
    """Bank kernel for the 'signed' friction law (libm tanh per lane: not vectorised)."""
    return _rk4_bank_run(s, pvs, v, force, hs, ns, max_n, n_samples, n_modes, kk, s0, out, out_mu,
                         True)


def _bank_kernel(law):
    return _rk4_bank_signed if FrictionLaw(law) is FrictionLaw.SIGNED else _rk4_bank_paper


def warm_up_bank(friction_law=None):
    """Load (or compile) the bank kernels so that timings exclude it (once per process).

    Parameters
    ----------
    friction_law : str, optional
        ``paper`` or ``signed``: only that kernel (default both). The single-mode
        kernel (:func:`warm_up`) is loaded too: a bank of one mode uses it.
    """
    warm_up()
    laws = [FrictionLaw.PAPER, FrictionLaw.SIGNED] if friction_law is None else [friction_law]
    n = _BANK_LANES
    for law in laws:
        _bank_kernel(law)(np.zeros((4, n)), np.ones((n, 14)), 0.0, 0.0, np.zeros(n),
                          np.zeros(n, dtype=np.int64), 1, 0, 2, np.empty((_NK, n)),
                          np.empty((4, n)), np.empty((1, 2, 4)), np.empty((1, 2)))


def reference_mode(bank):
    """Index of the bank's reference mode: the highest :func:`reference_frequency_hz`.

    Parameters
    ----------
    bank : Bank or ModelParams

    Returns
    -------
    int
        The first of equal maxima.
    """
    bank = Bank.of(bank)
    return int(np.argmax([reference_frequency_hz(p) for p in bank.modes]))


def bank_default_dt(bank, steps_per_period=DEFAULT_STEPS_PER_PERIOD):
    """The bank's step: :func:`default_dt` of its reference mode [s].

    Parameters
    ----------
    bank : Bank or ModelParams
    steps_per_period : float

    Returns
    -------
    float
    """
    bank = Bank.of(bank)
    return default_dt(bank.modes[reference_mode(bank)], steps_per_period)


class BankIntegrator:
    """Stateful block integrator of a bank of modes (the counterpart of :class:`Integrator`).

    The modes are independent minimal models driven by the same disc speed and
    brake force. The reference mode ``r`` (highest :func:`reference_frequency_hz`)
    steps at ``dt``; an output sample is taken every ``decimation`` reference
    steps, ``sample_dt = decimation * dt``, and every mode lands on that grid:
    mode i takes ``n_i = ceil(sample_dt / dt_i)`` steps of ``h_i = sample_dt / n_i``
    per sample, with ``dt_i = default_dt(mode_i, steps_per_period)`` its nominal
    step (a ratio within 1e-9 of an integer counts as that integer), so each mode
    gets at least ``steps_per_period`` steps per period of its own frequency. The
    reference mode takes exactly ``decimation`` steps of ``dt``.

    Parameters
    ----------
    bank : Bank or ModelParams
        A ModelParams is a bank of one.
    steps_per_period : float
        Steps per period of each mode's reference frequency, in [4, 100000].
    state : array_like, shape (n_modes, 4), optional
        Initial states (default all at rest).
    dt : float, optional
        Reference step [s] (default :func:`bank_default_dt`).

    Attributes
    ----------
    bank : Bank
    names : tuple of str
    n_modes : int
    reference : int
        Index of the reference mode.
    frequencies_hz : ndarray, shape (n_modes,)
        Reference frequency of each mode [Hz].
    dts : ndarray, shape (n_modes,)
        Nominal step of each mode, ``default_dt(mode_i, steps_per_period)`` [s]
        (the steps taken at a decimation are :meth:`mode_dts`).
    steps_per_period : float
    dt : float
        Step of the reference mode [s]; settable (the per-mode steps follow).
    state : ndarray, shape (n_modes, 4)
        Current states (X, Y, X', Y') per mode, advanced in place (a view of
        the kernel's lanes; assigning to it copies into them).
    steps : int
        Reference-mode steps integrated.
    time_s : float
        Simulated time since construction [s].

    Notes
    -----
    A bank of one mode runs the single-mode kernel: states, mu, ``steps`` and
    ``time_s`` are bit-for-bit those of :class:`Integrator` with the same ``dt``,
    including the decimation phase carried across calls. With several modes
    each :meth:`advance` covers whole output samples.
    """

    def __init__(self, bank, steps_per_period=DEFAULT_STEPS_PER_PERIOD, state=None, dt=None):
        bank = Bank.of(bank)
        n = bank.n_modes
        self.n_modes = n
        self.steps_per_period = steps_per_period
        self._lanes = 1 if n == 1 else -(-n // _BANK_LANES) * _BANK_LANES
        lanes = self._lanes
        self._s = np.zeros((4, lanes))           # structure of arrays: row = state component
        self._state_view = self._s[:, :n].T      # (n, 4) view of the lanes
        self._s_single = self._s[:, 0]           # (4,) contiguous when lanes == 1
        self._s0 = np.empty((4, lanes))
        self._kk = np.empty((_NK, lanes))
        self._pvs = np.empty((lanes, 14))
        self._hs = np.zeros(lanes)
        self._ns = np.zeros(lanes, dtype=np.int64)
        self._max_n = 0
        self._plan_decimation = None
        self._seg_v, self._seg_f = np.empty(1), np.empty(1)
        self._seg_n = np.empty(1, dtype=np.int64)
        self._phase = 0
        self.steps = 0
        self.time_s = 0.0
        self._set_bank(bank)
        # default: default_dt of the reference mode (bank_default_dt), computed once
        self._dt = float(self.dts[self.reference]) if dt is None else check_positive("dt", dt)
        if state is not None:
            self.state = state

    # ------------------------------------------------------------ set-up
    def _set_bank(self, bank):
        self.bank = bank
        self.names = bank.names
        self.frequencies_hz = np.array([reference_frequency_hz(p) for p in bank.modes])
        self.dts = np.array([default_dt(p, self.steps_per_period) for p in bank.modes])
        self.reference = int(np.argmax(self.frequencies_hz))
        pvs = [param_vector(p) for p in bank.modes]
        self._pvs[:] = pvs[0]                     # padding lanes: finite constants, never stepped
        self._pvs[:self.n_modes] = pvs
        self._kernel = _bank_kernel(bank.shared.friction_law)
        self._plan_decimation = None

    def set_params(self, bank, steps_per_period=None):
        """Switch to a new bank between blocks (same number of modes; the states are kept).

        The modes' frequencies and nominal steps, the reference mode and ``dt``
        (:func:`bank_default_dt`) are derived again; ``steps``, ``time_s`` and the
        decimation phase are kept. (Unlike :meth:`Integrator.set_params`, which
        keeps ``dt``: compare ``dt`` before and after to re-base a step count.)

        Parameters
        ----------
        bank : Bank or ModelParams
        steps_per_period : float, optional
            New steps per period (default: unchanged).

        Raises
        ------
        ParameterError
            A different number of modes, or ``steps_per_period`` out of range.
        """
        bank = Bank.of(bank)
        if bank.n_modes != self.n_modes:
            raise ParameterError(f"set_params: the bank has {bank.n_modes} modes, the integrator "
                                 f"{self.n_modes}")
        if steps_per_period is not None:
            self.steps_per_period = steps_per_period
        self._set_bank(bank)
        self._dt = float(self.dts[self.reference])

    @property
    def lanes(self):
        """int: kernel lanes (``n_modes`` padded to a multiple of 8; 1 for one mode)."""
        return self._lanes

    @property
    def dt(self):
        """float: step of the reference mode [s]."""
        return self._dt

    @dt.setter
    def dt(self, value):
        self._dt = check_positive("dt", value)
        self._plan_decimation = None

    @property
    def state(self):
        """ndarray, shape (n_modes, 4): current states, advanced in place."""
        return self._state_view

    @state.setter
    def state(self, value):
        self._state_view[...] = np.asarray(value, dtype=float).reshape(self.n_modes, 4)

    def sample_dt(self, decimation=1):
        """Output sample interval ``decimation * dt`` [s]."""
        return max(1, int(decimation)) * self._dt

    def _plan(self, decimation):
        """(Re)compute the per-lane steps for ``decimation`` (only when it or dt changed)."""
        if decimation == self._plan_decimation:
            return
        n, r = self.n_modes, self.reference
        sample_dt = decimation * self._dt
        ns = np.maximum(1, np.ceil(sample_dt / self.dts - 1e-9)).astype(np.int64)
        hs = sample_dt / ns
        ns[r], hs[r] = decimation, self._dt
        self._ns[:] = 0
        self._hs[:] = 0.0
        self._ns[:n], self._hs[:n] = ns, hs
        self._max_n = int(ns.max())
        self._plan_decimation = decimation

    def steps_per_sample(self, decimation=1):
        """Steps each mode takes per output sample.

        Parameters
        ----------
        decimation : int
            Reference steps per sample.

        Returns
        -------
        ndarray of int, shape (n_modes,)
            ``n_i``; the reference mode's is ``decimation``.
        """
        decimation = max(1, int(decimation))
        self._plan(decimation)
        return self._ns[:self.n_modes].copy()

    def mode_dts(self, decimation=1):
        """Step each mode takes at ``decimation``: ``h_i = decimation * dt / n_i`` [s].

        Returns
        -------
        ndarray, shape (n_modes,)
            The reference mode's is ``dt``.
        """
        decimation = max(1, int(decimation))
        self._plan(decimation)
        return self._hs[:self.n_modes].copy()

    # ------------------------------------------------------------ the step
    def advance(self, n_steps, v, force, decimation=1, out=None, out_mu=None):
        """Integrate ``n_steps`` reference steps with constant inputs.

        Parameters
        ----------
        n_steps : int
            Reference-mode steps (>= 0); with several modes a multiple of
            ``decimation`` (whole output samples).
        v : float
            Disc speed [m/s].
        force : float
            Brake force [N].
        decimation : int
            Reference steps per output sample (for one mode counted across calls,
            as :meth:`Integrator.advance`).
        out : ndarray, shape (m, n_modes, 4), optional
            Preallocated output; default sized for the block. Samples beyond ``m``
            are integrated but not stored.
        out_mu : ndarray, shape (m, n_modes), optional

        Returns
        -------
        (ndarray, ndarray)
            Views ``(states (k, n_modes, 4), mu (k, n_modes))`` of the samples written.

        Raises
        ------
        ValueError
            Several modes and ``n_steps`` not a non-negative multiple of
            ``decimation``; ``out`` of the wrong shape.
        DivergenceError
            A mode's state became non-finite or blew up (|value| >= 1e6).
            ``.result`` holds the samples before it, ``.mode`` the index and
            ``.mode_name`` the name of the mode that diverged first in time. With
            one mode as :meth:`Integrator.advance`; with several, every diverged
            mode's state is left at its last good step and the other modes' at
            the last complete sample, and ``steps``/``time_s`` stop there.
        """
        decimation = max(1, int(decimation))
        n = self.n_modes
        if out is None:
            m = max(0, n_steps) // decimation + 1
            out, out_mu = np.empty((m, n, 4)), np.empty((m, n))
        if out.shape[1:] != (n, 4) or out_mu.shape != out.shape[:2]:
            raise ValueError(f"out must be (m, {n}, 4) and out_mu (m, {n}), got {out.shape} "
                             f"and {out_mu.shape}")
        if n == 1:
            self._seg_v[0], self._seg_f[0], self._seg_n[0] = v, force, n_steps
            k, done, self._phase, status = _rk4_segments(
                self._s_single, self._pvs[0], self._dt, self._seg_v, self._seg_f, self._seg_n,
                decimation, self._phase, out[:, 0, :], out_mu[:, 0])
            self.steps += done
            self.time_s += done * self._dt
            if status:
                exc = DivergenceError(f"state became non-finite at t = {self.time_s:.6g} s "
                                      f"(v = {v:g} m/s, F = {force:g} N)", result=(out[:k], out_mu[:k]))
                exc.mode, exc.mode_name = 0, self.names[0]
                raise exc
            return out[:k], out_mu[:k]
        if n_steps < 0 or n_steps % decimation:
            raise ValueError(f"a bank of {n} modes advances whole output samples: n_steps "
                             f"({n_steps}) must be a non-negative multiple of decimation ({decimation})")
        self._plan(decimation)
        k, samples, status, mode = self._kernel(
            self._s, self._pvs, float(v), float(force), self._hs, self._ns, self._max_n,
            n_steps // decimation, n, self._kk, self._s0, out, out_mu)
        done = samples * decimation
        self.steps += done
        self.time_s += done * self._dt
        if status:
            exc = DivergenceError(f"mode {self.names[mode]} (index {mode}) became non-finite within "
                                  f"the sample after t = {self.time_s:.6g} s (v = {v:g} m/s, "
                                  f"F = {force:g} N)", result=(out[:k], out_mu[:k]))
            exc.mode, exc.mode_name = int(mode), self.names[mode]
            raise exc
        return out[:k], out_mu[:k]


@dataclass
class BankResult:
    """Decimated output of a bank simulation (all modes on one sample grid).

    Attributes
    ----------
    t : ndarray, shape (k,)
        Sample times [s].
    states : ndarray, shape (k, n_modes, 4)
        (X, Y, X', Y') of each mode [m, m, m/s, m/s].
    mu : ndarray, shape (k, n_modes)
        Friction coefficient of each mode at each sample [-].
    names : tuple of str
        Mode names, bank order.
    dt : float
        Reference-mode step [s].
    dts : ndarray, shape (n_modes,)
        Step of each mode [s] (the reference mode's is ``dt``).
    steps_per_sample : ndarray of int, shape (n_modes,)
        Steps of each mode per output sample.
    reference : int
        Index of the reference mode.
    steps : int
        Reference-mode steps integrated.
    wall_s : float
        Wall time of the integration [s] (excludes compilation).
    final_state : ndarray, shape (n_modes, 4)
        States after the last step.
    diverged : bool
        True if the run stopped early at a non-finite / blown-up state.
    diverged_mode : int or None
        Index of the mode that diverged.
    speed, force : ndarray, shape (k,)
        Inputs held at each sample [m/s], [N].
    mode_steps : ndarray of int, shape (n_modes,)
        Steps integrated by each mode.
    """

    t: np.ndarray
    states: np.ndarray
    mu: np.ndarray
    names: tuple
    dt: float
    dts: np.ndarray
    steps_per_sample: np.ndarray
    reference: int
    steps: int
    wall_s: float
    final_state: np.ndarray
    diverged: bool = False
    diverged_mode: int = None
    speed: np.ndarray = field(default=None)
    force: np.ndarray = field(default=None)
    mode_steps: np.ndarray = field(default=None)

    @property
    def n_modes(self):
        """int: number of modes."""
        return len(self.names)

    @property
    def y_dot(self):
        """ndarray, shape (k,): the pad's velocity, the superposition (sum) of the modes' Y' [m/s]."""
        return self.states[:, :, 3].sum(axis=1)

    @property
    def sample_dt(self):
        """float: time between output samples [s]."""
        return float(self.steps_per_sample[self.reference]) * self.dt

    @property
    def realtime_factor(self):
        """float: simulated seconds per wall second (all modes together)."""
        return self.steps * self.dt / self.wall_s if self.wall_s > 0 else math.inf

    def mode_result(self, mode):
        """One mode's run as a :class:`SimResult` (views; ``wall_s`` is the bank's).

        Parameters
        ----------
        mode : int or str
            Index or name.

        Returns
        -------
        SimResult
        """
        i = self.names.index(mode) if isinstance(mode, str) else int(mode)
        return SimResult(t=self.t, states=self.states[:, i], mu=self.mu[:, i], dt=float(self.dts[i]),
                         steps=int(self.mode_steps[i]), wall_s=self.wall_s,
                         final_state=self.final_state[i], diverged=self.diverged_mode == i,
                         speed=self.speed, force=self.force)


def simulate_bank(bank, speed, force=None, duration=0.5, steps_per_period=DEFAULT_STEPS_PER_PERIOD,
                  decimation=None, initial=InitialState.REST, max_samples=MAX_SAMPLES):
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
    speed, force = _check_inputs(speed, force)
    integ = BankIntegrator(bank, steps_per_period)
    n, dt = integ.n_modes, integ.dt
    n_steps = _steps_for(duration, dt)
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
    ns, hs = integ.steps_per_sample(decimation), integ.mode_dts(decimation)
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
    wall = time.perf_counter() - t0
    k = states.shape[0]
    if n == 1:
        mode_steps = np.array([integ.steps], dtype=np.int64)
    else:
        mode_steps = (integ.steps // decimation) * ns
    res = BankResult(t=(np.arange(k) + 1) * decimation * dt, states=states, mu=mu, names=bank.names,
                     dt=dt, dts=hs, steps_per_sample=ns, reference=integ.reference, steps=integ.steps,
                     wall_s=wall, final_state=integ.state.copy(), diverged=err is not None,
                     diverged_mode=None if err is None else err.mode,
                     speed=np.full(k, speed), force=np.full(k, force), mode_steps=mode_steps)
    if err is not None:
        exc = DivergenceError(f"simulation diverged (non-finite state) in mode {err.mode_name} at "
                              f"t = {integ.time_s:.6g} s; {k} samples up to there are kept", result=res)
        exc.mode, exc.mode_name = err.mode, err.mode_name
        raise exc
    return res

"""Transient analysis: compiled fixed-step integration of the nonlinear model.

May import: ``cea``, ``model``, ``friction``, ``errors``, ``validation``, numba; no ROS, no MCAP.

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
"""

import enum
import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from brake_squeal import cea, model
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
]

#: Default RK4 steps per period of the coalescence frequency.
DEFAULT_STEPS_PER_PERIOD = 40
#: Upper bound on the steps of one run (memory and time guard).
MAX_STEPS = 2_000_000_000
#: Upper bound on stored output samples of one run (each 5 float64).
MAX_SAMPLES = 20_000_000
#: |state| above this counts as diverged [m or m/s].
_BLOWUP = 1e6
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


def _param_vector(p):
    """Float64 vector of parameters in the kernel's order."""
    return np.array([p.m1, p.m2, p.k1, p.k2, math.tan(p.theta), math.cos(p.theta), p.c1, p.c2,
                     p.mu_s, p.mu_k, p.v_reg, p.v_stop, p.f_contact,
                     float(FrictionLaw(p.friction_law).code)])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _coeffs(pv, v, force):
    """Per-segment constants: M^-1 C(mu) and M^-1 K(mu) split as A0 + mu A1, friction terms."""
    m1, m2, k1, k2, t, c = pv[0], pv[1], pv[2], pv[3], pv[4], pv[5]
    c1, c2, mu_s, mu_k, v_reg, v_stop, f_contact = pv[6], pv[7], pv[8], pv[9], pv[10], pv[11], pv[12]
    im = 1.0 / (m2 * (1.0 + t * t))
    fade = min(1.0, abs(v) / v_stop) * min(1.0, max(force, 0.0) / f_contact)
    return ((c1 * t * t + c2) * im, -c1 * t * im, (k1 * t * t + k2) * im, -k1 * t * im,
            t * (c2 - c1) * im, c1 * im, t * (k2 - k1) * im, k1 * im,
            c1 / m1, k1 / m1, t, -force / m1,
            v, 1.0 / c, fade * mu_s, fade * mu_k, 1.0 / v_reg, pv[13] == 1.0)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _accel(k, x, y, xd, yd):
    """Accelerations (X'', Y'') and mu for the constants ``k`` from :func:`_coeffs`."""
    v_rel = k[12] - xd * k[13]
    mu = max(k[14] - k[15] * abs(v_rel), 0.0)
    if k[17]:
        mu *= math.tanh(v_rel * k[16])
    xdd = -(k[0] * xd + k[1] * yd + k[2] * x + k[3] * y) - mu * (k[4] * xd + k[5] * yd + k[6] * x + k[7] * y)
    ydd = k[8] * (k[10] * xd - yd) + k[9] * (k[10] * x - y) + k[11]
    return xdd, ydd, mu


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
    k = _coeffs(_param_vector(p), float(v), float(force))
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
        self._pv = _param_vector(p)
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
        self._pv = _param_vector(p)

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
    pv = _param_vector(p)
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
    pvs = np.stack([_param_vector(q) for q in plist])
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

"""The integrator objects of the transient analysis and their results.

Owns: the step (:func:`reference_frequency_hz`, :func:`default_dt`, a bank's
:func:`reference_mode` and :func:`bank_default_dt`), the initial state
(:class:`InitialState`, :func:`initial_state`), the stateful block integrators
:class:`BankIntegrator` (the one integrator: a bank of modes, and a bank of one is a bank)
and :class:`Integrator` (its named single-mode fast special case: one mode's (4,) state and
(k, 4) samples, bit for bit a bank of one), and the results :class:`SimResult` (one mode)
and :class:`BankResult` (a bank, every mode on one sample grid). The compiled kernels are
:mod:`brake_squeal.transient_kernels`, the drivers :mod:`brake_squeal.transient`.
May import: ``bank``, ``cea``, ``errors``, ``friction``, ``model``, ``transient_kernels``,
``validation``, numpy; no ROS, no MCAP.

Methods (:class:`Method`): classic RK4 (the paper's, the default) at 40 steps per period of
the coalescence frequency by default. RK4 damps the 7 kHz oscillation numerically by about
3 %/s at 40 steps/period (amplification |R(i w dt)| = 1 - (w dt)^6/144 per step);
more steps per period cut that as the 6th power (80 steps/period: ~0.05 %/s).
ETD-RK4 ('etd4') takes the linear part, the mode coupling at the static mu
included, exactly (its matrix exponential) and only the friction's slope and kinks
numerically: at the same cost per step its error against DOP853 is 10-2000x RK4's, so
24 steps per period (8 output samples per period at decimation 3) are more accurate than
RK4's 40 (:func:`~brake_squeal.transient_kernels._step_base_etd`; ``scripts/bench``
kernel section). One mode runs it through the single-mode kernel's table, a bank of several
through the ETD bank kernel (the same scheme in matrix form, its lanes vectorised:
:func:`~brake_squeal.transient_kernels.bank_segments_kernel` ``scheme=1``).

A bank steps every mode at its own step on a common output-sample grid in one
compiled call (:func:`~brake_squeal.transient_kernels.bank_segments_kernel`); a bank of one mode
runs the single-mode kernel (:func:`~brake_squeal.transient_kernels.rk4_blocks`), the same
block step as :class:`Integrator` (:class:`_SingleStepper`).
"""

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from brake_squeal import cea, model
from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.transient_kernels import (BANK_LANES, LANE_CONSTANTS, SCHEMES, TABLE_ROWS,
                                            bank_segments_kernel, etd_bank_blocks, param_vector,
                                            rk4_blocks)
from brake_squeal.validation import check_positive, check_range

__all__ = ["Method", "method_scheme", "method_value", "InitialState", "DEFAULT_STEPS_PER_PERIOD", "reference_frequency_hz",
           "default_dt", "initial_state", "reference_mode", "bank_default_dt", "SimResult",
           "BankResult", "Integrator", "BankIntegrator"]

#: Default RK4 steps per period of the coalescence frequency.
DEFAULT_STEPS_PER_PERIOD = 40


class Method(str, enum.Enum):
    """Integration method (the single-mode kernel's scheme,
    :data:`~brake_squeal.transient_kernels.SCHEMES`)."""

    RK4 = "rk4"     #: classic RK4 (the paper's; the default, and the matrix's ensembles)
    ETD4 = "etd4"   #: ETD-RK4, Cox & Matthews (2002): the linear part exact


def method_scheme(method, p, dt):
    """The kernel's scheme code of ``method`` for mode ``p`` at step ``dt`` [s].

    Raises
    ------
    ParameterError
        An unknown method; ETD at fewer than 4 steps per reference period (where its
        series of matrix functions is not kept accurate).
    """
    method = Method(method_value(method))
    if method is Method.ETD4 and dt * reference_frequency_hz(p) > 0.25 * (1.0 + 1e-9):
        raise ParameterError(f"method 'etd4' needs at least 4 steps per period of "
                             f"{reference_frequency_hz(p):.6g} Hz, got dt = {dt:g} s")
    return SCHEMES[method.value]


class InitialState(str, enum.Enum):
    """Initial condition of a simulation."""

    REST = "rest"                 #: X = Y = X' = Y' = 0 (the paper)
    EQUILIBRIUM = "equilibrium"   #: static equilibrium at mu(v), velocities 0



def method_value(method):
    """The :class:`Method` value of ``method`` (a Method or its string); ParameterError if
    it is none."""
    try:
        return Method(method).value
    except ValueError:
        raise ParameterError(f"integrator must be one of {', '.join(m.value for m in Method)}, "
                             f"got {method!r}") from None


def reference_frequency_hz(p):
    """Frequency that sets the default step: the coalescence frequency [Hz].

    Parameters
    ----------
    p : ModelParams
        The mode.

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



class _SingleStepper:
    """The single-mode block step shared by :class:`Integrator` and a bank of one: one
    segment of constant inputs through :func:`~brake_squeal.transient_kernels.rk4_blocks`,
    its input buffers and step table reused (no array allocations in the real-time loop;
    the table's costly part rebuilt only when the parameters or the step change), the
    decimation phase carried across calls."""

    __slots__ = ("_v", "_f", "_n", "_table", "phase", "scheme")

    def __init__(self, scheme=0):
        self._v, self._f = np.empty(1), np.empty(1)
        self._n = np.empty(1, dtype=np.int64)
        self._table = np.full(TABLE_ROWS, np.nan)
        self.phase = 0
        self.scheme = scheme           # of SCHEMES (the table's key holds it: a change rebuilds)

    def run(self, state, pv, dt, n_steps, v, force, decimation, out, out_mu):
        """(samples written, steps done, status) of ``n_steps`` steps at (v [m/s], F [N])."""
        self._v[0], self._f[0], self._n[0] = v, force, n_steps
        return self.run_segments(state, pv, dt, self._v, self._f, self._n, decimation, out, out_mu)

    def run_segments(self, state, pv, dt, seg_v, seg_f, seg_n, decimation, out, out_mu):
        """(samples written, steps done, status) of segments of constant inputs: ``seg_n[i]``
        steps at (``seg_v[i]`` [m/s], ``seg_f[i]`` [N]), arrays (n_seg,), in one kernel call."""
        n, done, self.phase, status = rk4_blocks(state, pv, dt, seg_v, seg_f, seg_n,
                                                 decimation, self.phase, out, out_mu, self._table,
                                                 self.scheme)
        return n, done, status


def _divergence(time_s, v, force, result):
    """The DivergenceError of a single-mode block that stopped at ``time_s`` [s]."""
    return DivergenceError(f"state became non-finite at t = {time_s:.6g} s "
                           f"(v = {v:g} m/s, F = {force:g} N)", result=result)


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
    """The single-mode fast special case of :class:`BankIntegrator`: one mode's (4,) state and
    (k, 4) samples, with the same block step as a bank of one (:class:`_SingleStepper`: bit
    for bit its states, mu, steps and decimation phase). The node drives a
    :class:`BankIntegrator` (a bank of one is a bank); this is for callers that hold one
    mode (the streamed ``simulate`` summary, the kernel benchmark).

    Parameters
    ----------
    p : ModelParams
    dt : float, optional
        Step [s]; default :func:`default_dt` with ``steps_per_period``.
    steps_per_period : float
        Used when ``dt`` is not given.
    state : array_like, shape (4,), optional
        Initial state (default at rest).
    method : Method or str
        'rk4' (default) or 'etd4' (:class:`Method`).

    Attributes
    ----------
    state : ndarray, shape (4,)
        Current state, advanced in place.
    time_s : float
        Simulated time since construction [s].
    """

    def __init__(self, p, dt=None, steps_per_period=DEFAULT_STEPS_PER_PERIOD, state=None,
                 method=Method.RK4):
        self.params = p
        self.dt = check_positive("dt", dt) if dt is not None else default_dt(p, steps_per_period)
        self._stepper = _SingleStepper(method_scheme(method, p, self.dt))
        self.method = Method(method)
        self._pv = param_vector(p)
        self.state = np.zeros(4) if state is None else np.array(state, dtype=float).reshape(4)
        self.time_s = 0.0
        self.steps = 0

    def set_params(self, p):
        """Switch to new parameters between blocks (the state is kept).

        Parameters
        ----------
        p : ModelParams
        """
        self._stepper.scheme = method_scheme(self.method, p, self.dt)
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
        n, done, status = self._stepper.run(self.state, self._pv, self.dt, n_steps, v, force,
                                            decimation, out, out_mu)
        self.steps += done
        self.time_s += done * self.dt
        if status:
            raise _divergence(self.time_s, v, force, (out[:n], out_mu[:n]))
        return out[:n], out_mu[:n]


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
    method : Method or str
        'rk4' (default); 'etd4' for a bank of one (:class:`Method`).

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

    def __init__(self, bank, steps_per_period=DEFAULT_STEPS_PER_PERIOD, state=None, dt=None,
                 method=Method.RK4):
        bank = Bank.of(bank)
        n = bank.n_modes
        self.n_modes = n
        self.steps_per_period = steps_per_period
        self._lanes = 1 if n == 1 else -(-n // BANK_LANES) * BANK_LANES
        lanes = self._lanes
        self._s = np.zeros((4, lanes))           # structure of arrays: row = state component
        self._state_view = self._s[:, :n].T      # (n, 4) view of the lanes
        self._s_single = self._s[:, 0]           # (4,) contiguous when lanes == 1
        self._s0 = np.empty((4, lanes))
        self._lane_k = np.empty((LANE_CONSTANTS, lanes))
        self._pvs = np.empty((lanes, 14))
        self._pv0 = self._pvs[0]            # the single mode's row (a view: updated in place)
        self._hs = np.zeros(lanes)
        self._ns = np.zeros(lanes, dtype=np.int64)
        self._plan_decimation = None
        self._stepper = _SingleStepper()
        self._blocks = None
        self.steps = 0
        self.time_s = 0.0
        self._set_bank(bank)
        # default: default_dt of the reference mode (bank_default_dt), computed once
        self._dt = float(self.dts[self.reference]) if dt is None else check_positive("dt", dt)
        self._set_method(method)
        if state is not None:
            self.state = state

    def _set_method(self, method):
        """Check ``method`` (:class:`Method`) for this bank at ``dt`` (its reference mode; every
        other mode steps at or below its own nominal step) and set the kernels' scheme: the
        single-mode stepper's, and for several modes the bank kernel of the scheme (ETD: with
        its blocks, :func:`~brake_squeal.transient_kernels.etd_bank_blocks`)."""
        scheme = method_scheme(method, self.bank.modes[self.reference], self._dt)
        self._stepper.scheme = scheme
        self.method = Method(method)
        self._segments_kernel = bank_segments_kernel(self.bank.shared.friction_law, self._damped,
                                                     scheme)
        if scheme == SCHEMES["etd4"] and self.n_modes > 1:
            if self._blocks is None:
                self._blocks = etd_bank_blocks(self._lanes)
        else:
            self._blocks = None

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
        self._damped = any(p.c1 != 0.0 or p.c2 != 0.0 for p in bank.modes)
        self._plan_decimation = None

    def set_params(self, bank, steps_per_period=None, method=None):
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
        method : Method or str, optional
            New method (default: unchanged).

        Raises
        ------
        ParameterError
            A different number of modes, ``steps_per_period`` out of range, or a method
            this bank cannot run at its step (:func:`method_scheme`).
        """
        bank = Bank.of(bank)
        if bank.n_modes != self.n_modes:
            raise ParameterError(f"set_params: the bank has {bank.n_modes} modes, the integrator "
                                 f"{self.n_modes}")
        if steps_per_period is not None:
            self.steps_per_period = steps_per_period
        self._set_bank(bank)
        self._dt = float(self.dts[self.reference])
        self._set_method(self.method if method is None else method)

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
        self._set_method(self.method)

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
        if out is None:
            m = max(0, n_steps) // decimation + 1
            out, out_mu = np.empty((m, self.n_modes, 4)), np.empty((m, self.n_modes))
        if self.n_modes == 1:
            self._check_out(out, out_mu)
            k, done, status = self._stepper.run(self._s_single, self._pv0, self._dt, n_steps, v,
                                                force, decimation, out[:, 0, :], out_mu[:, 0])
            return self._single_done(k, done, status, v, force, out, out_mu)
        return self._bank_segment_arrays(np.array([v], dtype=float), np.array([force], dtype=float),
                                         np.array([n_steps], dtype=np.int64), decimation, out, out_mu)

    def advance_segments(self, seg_v, seg_f, seg_n, decimation, out, out_mu):
        """Integrate segments of constant inputs one after the other: :meth:`advance` of
        ``seg_n[i]`` steps at (``seg_v[i]``, ``seg_f[i]``) for each ``i`` in order, the
        samples of all of them written one after the other (bit for bit the same as those
        :meth:`advance` calls; one kernel call for one mode, one per segment for a bank).

        Parameters
        ----------
        seg_v, seg_f : ndarray, shape (n_seg,)
            Disc speed [m/s] and brake force [N] of each segment (float64).
        seg_n : ndarray of int64, shape (n_seg,)
            Reference steps of each segment (for a bank, multiples of ``decimation``).
        decimation : int
        out : ndarray, shape (m, n_modes, 4)
        out_mu : ndarray, shape (m, n_modes)

        Returns
        -------
        (ndarray, ndarray)
            Views of the samples written, as :meth:`advance`.

        Raises
        ------
        ValueError, DivergenceError
            As :meth:`advance`; ``.result`` holds every sample written before the divergence.
        """
        decimation = max(1, int(decimation))
        if self.n_modes == 1:
            self._check_out(out, out_mu)
            k, done, status = self._stepper.run_segments(
                self._s_single, self._pv0, self._dt, seg_v, seg_f, seg_n, decimation,
                out[:, 0, :], out_mu[:, 0])
            if status:      # the inputs of the segment that diverged
                i = min(int(np.searchsorted(np.cumsum(seg_n), done, side="right")), len(seg_n) - 1)
                return self._single_done(k, done, status, seg_v[i], seg_f[i], out, out_mu)
            return self._single_done(k, done, status, 0.0, 0.0, out, out_mu)
        return self._bank_segment_arrays(seg_v, seg_f, seg_n, decimation, out, out_mu)

    def _bank_segment_arrays(self, seg_v, seg_f, seg_n, decimation, out, out_mu):
        """The bank kernel over the segments ``(seg_v[i], seg_f[i], seg_n[i])`` in one compiled
        call (:func:`~brake_squeal.transient_kernels.bank_segments_kernel`), the steps and time
        counted segment by segment."""
        self._check_out(out, out_mu)
        n = self.n_modes
        seg_n = np.asarray(seg_n, dtype=np.int64)
        bad = np.flatnonzero((seg_n < 0) | (seg_n % decimation != 0))
        if bad.size:
            raise ValueError(f"a bank of {n} modes advances whole output samples: n_steps "
                             f"({int(seg_n[bad[0]])}) must be a non-negative multiple of "
                             f"decimation ({decimation})")
        self._plan(decimation)
        args = (self._s, self._s0, self._lane_k, self._pvs, self._hs, self._ns,
                np.asarray(seg_v, dtype=float), np.asarray(seg_f, dtype=float), seg_n // decimation,
                out, out_mu)
        k, completed, samples, status, mode = (self._segments_kernel(*args) if self._blocks is None
                                               else self._segments_kernel(*args, self._blocks))
        dt = self._dt
        for n_steps in seg_n[:completed].tolist():      # as one call per segment adds them
            self.steps += n_steps
            self.time_s += n_steps * dt
        if status:
            done = samples * decimation
            self.steps += done
            self.time_s += done * dt
            v, force = float(seg_v[completed]), float(seg_f[completed])
            exc = DivergenceError(f"mode {self.names[mode]} (index {mode}) became non-finite "
                                  f"within the sample after t = {self.time_s:.6g} s "
                                  f"(v = {v:g} m/s, F = {force:g} N)",
                                  result=(out[:k], out_mu[:k]))
            exc.mode, exc.mode_name = int(mode), self.names[mode]
            raise exc
        return out[:k], out_mu[:k]

    def _check_out(self, out, out_mu):
        n = self.n_modes
        if out.shape[1:] != (n, 4) or out_mu.shape != out.shape[:2]:
            raise ValueError(f"out must be (m, {n}, 4) and out_mu (m, {n}), got {out.shape} "
                             f"and {out_mu.shape}")

    def _single_done(self, k, done, status, v, force, out, out_mu):
        """Count the steps of a single-mode kernel call; raise its divergence."""
        self.steps += done
        self.time_s += done * self._dt
        if status:
            exc = _divergence(self.time_s, v, force, (out[:k], out_mu[:k]))
            exc.mode, exc.mode_name = 0, self.names[0]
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


"""The virtual noise dynamometer: every application of a schedule simulated from rest,
with the node's squeal flag along it.

Owns: :func:`run_chunk` (a pure function: bank, settings, applications -> result
records; the unit of parallel work, importable so that a process pool or a Dask
cluster can run it), :func:`run_matrix` (chunks in process, on an embedded Dask
cluster or on any :class:`~brake_squeal.batch.executor.Executor`), :func:`flag_timeline` (the squeal
flags the node raises along an application) and :func:`load_inputs` (bank, node
settings and temperature table of one parameter file). The records and the
report are :mod:`brake_squeal.noise_report`'s.
May import: ``assessment``, ``bank``, ``cea``, ``errors``, ``noise_report``, ``params``,
``schedule``, ``temperature``, ``transient``, ``sim.config``, ``sim.risk``, ``sim.monitor``
(when the node assesses, how it classifies), ``sim.engine`` (its sample rate),
``batch.executor``; no ROS, no MCAP.

What an application is, as the node would see it
--------------------------------------------------
The inputs are sampled at the node's ticks (``block_period``, 2 ms): sliding
speed ``v(t_k)`` (a drag: constant; a deceleration: the linear ramp) and force
``F = pressure * force_per_pascal``, held until the next tick (the node's
zero-order hold, its integration segments). From rest, every mode of the bank
is integrated with the compiled RK4 kernel at the node's step
(:class:`~brake_squeal.transient.BankIntegrator`'s plan: every mode lands on the
common output grid of 8 samples per period of the highest coalescence
frequency). One mode: the applications of a chunk are the members of
:func:`brake_squeal.transient.run_ensemble_block`, one call per block advances all of
them in parallel over numba's threads. A bank: the modes are independent given
v and F, and the node's own vectorised bank kernel
(:meth:`BankIntegrator.advance <brake_squeal.transient.BankIntegrator.advance>`,
all modes as SIMD lanes, ~5x faster per mode than one ensemble member per mode)
runs each application, one call per run of equal inputs; parallelism then comes
from the executor's worker processes.

The squeal flag is the node's: at every tick the inputs are taken, an
assessment runs when they moved by more than ``risk_speed_step`` /
``risk_force_step`` since the last one (and on the first tick), and one runs
periodically at ``risk_rate_hz``: the monitor's own schedule,
:meth:`AssessmentSchedule.due <brake_squeal.sim.monitor.AssessmentSchedule.due>`, the order of
:class:`~brake_squeal.sim.monitor.RiskMonitor` (``tests/test_matrix.py`` checks the flags
against it tick by tick). Each assessment linearises every mode
(:class:`brake_squeal.assessment.BankLinearisation`, as the node's monitor) and classifies it
with the monitor's :func:`~brake_squeal.sim.monitor.classify_mode` and its own
:class:`~brake_squeal.sim.risk.RiskClassifier` (thresholds and hysteresis of the
:class:`~brake_squeal.sim.config.NodeConfig`); the bank squeals when a mode does. The flag depends on the inputs only, so it is known before the
integration; linearisations are cached per bank and operating point.

An application **squeals** when the flag is raised for at least
``min_squeal_s`` (:data:`~brake_squeal.noise_report.MIN_SQUEAL_S`, 0.05 s) in total.
Its peak |Y'| is over the whole application (the pad velocity: the sum of the
modes'); its squeal frequency is the dominant frequency of Y' while the flag is
raised: power spectra (Hann, 1024 samples on a fixed grid) of the flagged
samples only, summed, peak interpolated. Per mode the same with the mode's own
flag and Y'. Post-processing is vectorised per block of 4096 samples: no
per-sample Python, and only spectra of flagged blocks are kept.

Results are identical for any worker count and chunking: every application
runs alone from rest, and each step of its post-processing has a shape that
depends on that application only.
"""

import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from brake_squeal import cea
from brake_squeal import transient
from brake_squeal.assessment import BankLinearisation
from brake_squeal.bank import Bank
from brake_squeal.errors import BrakeSquealError, DivergenceError, ParameterError
from brake_squeal.noise_report import MIN_SQUEAL_S, dominant_frequency, level_db
from brake_squeal.params import PAPER_PARAMS_FILE, read_ros_parameters
from brake_squeal.schedule import Schedule
from brake_squeal.sim.config import NodeConfig, from_values
from brake_squeal.sim.engine import SAMPLES_PER_PERIOD
from brake_squeal.batch.executor import Executor, check_workers, open_executor
from brake_squeal.sim.monitor import AssessmentSchedule, classify_mode
from brake_squeal.sim.risk import RiskClassifier
from brake_squeal.temperature import TEMPERATURE_KEYS, TemperatureTable, table_from_values

__all__ = ["run_chunk", "run_matrix", "flag_timeline", "load_inputs", "check_applications",
           "matrix_workers", "simulated_work", "NFFT", "BLOCK_SAMPLES", "CLUSTER_MIN_S"]

#: Samples per spectrum segment (Hann) of the squeal-frequency estimate.
NFFT = 1024
#: Samples integrated per kernel call and post-processed together (a multiple of NFFT).
BLOCK_SAMPLES = 4 * NFFT
_HANN = np.hanning(NFFT)
_SEGS = BLOCK_SAMPLES // NFFT
#: Linearisations kept per bank (then the cache starts over).
_OPS_CACHE_MAX = 200_000
#: Flag timelines kept per bank.
_FLAGS_CACHE_MAX = 4096
#: Banks whose caches are kept.
_BANKS_MAX = 64
#: Braking to simulate [s] (repeats once, :func:`simulated_work`) from which a matrix without
#: ``--workers`` runs on an embedded cluster (:func:`matrix_workers`). Measured on 2 cores: the
#: cluster's fixed cost is ~4 s of wall and ~6 s of CPU (start 1.2 s; each worker imports the
#: package, 1.8 s, and loads the kernels, 0.7 s), while in process only the flag timelines and
#: the spectra (~2 ms a braked second) are not parallel (the kernel runs on numba's threads):
#: the two break even near 3000 s on 2 cores.
CLUSTER_MIN_S = 3000.0


# --------------------------------------------------------------------------- inputs
def load_inputs(path=None, overrides=None):
    """Bank, node settings and temperature table of one parameter file.

    Parameters
    ----------
    path : str or os.PathLike, optional
        ROS parameter YAML (a single mode or a bank, node settings, the
        temperature table); default the paper's parameters.
    overrides : mapping of str to object, optional
        Model parameters applied on top (``--set``).

    Returns
    -------
    (Bank, NodeConfig, TemperatureTable)

    Raises
    ------
    ParameterFileError, ParameterError
        Unreadable file, unknown name, invalid value (named).
    """
    path = PAPER_PARAMS_FILE if path is None else path
    values = read_ros_parameters(path)
    where = f" in {path}"
    table = table_from_values(values, where)
    rest = {k: v for k, v in values.items() if k not in TEMPERATURE_KEYS}
    bank, config, _ = from_values(rest, where)
    if overrides:
        bank = bank.replace_shared(**overrides)
    return bank, config, table


def check_applications(applications, config):
    """Raise if an application's speed or pressure is beyond the node's limits.

    Raises
    ------
    ParameterError
        Naming the section and the key (``speed``/``speed_from``/``speed_to``, ``pressure``).
    """
    for a in applications:
        for key, v in ((("speed", a.speed_from),) if a.kind == "drag" else
                       (("speed_from", a.speed_from), ("speed_to", a.speed_to))):
            if abs(v) > config.max_sliding_speed:
                raise ParameterError(f"section {a.section!r}: {key}: {v:g} m/s is above the node's "
                                     f"max_sliding_speed {config.max_sliding_speed:g} m/s")
        if a.pressure > config.max_pressure:
            raise ParameterError(f"section {a.section!r}: pressure: {a.pressure:g} Pa is above the "
                                 f"node's max_pressure {config.max_pressure:g} Pa")


# --------------------------------------------------------------------------- per-bank caches
@dataclass(frozen=True)
class _Plan:
    """The integration plan of a bank (as :class:`~brake_squeal.transient.BankIntegrator`)."""

    sample_dt: float
    ns: tuple          # steps per output sample, per mode
    hs: tuple          # step, per mode [s]
    reference: int     # the reference mode (its steps per sample: the decimation)


class _BankCache:
    """Hopf points, integration plan, linearisations and flag timelines of one bank."""

    def __init__(self, bank):
        self.bank = bank
        self.hopfs = [cea.hopf_point(p, 0.0, 5.0) for p in bank.modes]
        self.ops = {}
        self.flags = OrderedDict()
        self.plans = {}
        self.pvs = np.stack([transient.param_vector(p) for p in bank.modes])
        self.linearisation = BankLinearisation(bank.modes, self.hopfs)   # the node's monitor's

    def plan(self, steps_per_period):
        plan = self.plans.get(steps_per_period)
        if plan is None:
            integ = transient.BankIntegrator(self.bank, steps_per_period)
            dec = max(1, int(round(steps_per_period / SAMPLES_PER_PERIOD)))
            plan = _Plan(float(integ.sample_dt(dec)),
                         tuple(int(n) for n in integ.steps_per_sample(dec)),
                         tuple(float(h) for h in integ.mode_dts(dec)), int(integ.reference))
            self.plans[steps_per_period] = plan
        return plan

    def operating_points(self, v, force):
        key = (v, force)
        ops = self.ops.get(key)
        if ops is None:
            if len(self.ops) >= _OPS_CACHE_MAX:
                self.ops.clear()
            try:
                ops = tuple(self.linearisation.operating_points(v, force))
            except (BrakeSquealError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                ops = ()
            self.ops[key] = ops
        return ops


_CACHES = OrderedDict()


def _cache(bank):
    cache = _CACHES.get(bank)
    if cache is None:
        cache = _CACHES[bank] = _BankCache(bank)
        if len(_CACHES) > _BANKS_MAX:
            _CACHES.popitem(last=False)
    else:
        _CACHES.move_to_end(bank)
    return cache


# --------------------------------------------------------------------------- the node's flag
def _ticks(app, config):
    """(tick period [s], tick period [ns], number of ticks, speed at each tick (K,))."""
    tick_ns = int(round(config.block_period * 1e9))
    bp = tick_ns * 1e-9
    k = max(1, int(math.ceil(app.duration / bp - 1e-9)))
    t = np.arange(k) * bp
    if app.kind == "drag":
        v = np.full(k, app.speed_from)
    else:
        x = np.minimum(t / app.duration, 1.0)
        v = app.speed_from + (app.speed_to - app.speed_from) * x
    return bp, tick_ns, k, v


def _timeline(cache, config, app):
    """Each mode's squeal flag (n_modes, K) at every tick of ``app``: the node's monitor's
    schedule (:meth:`AssessmentSchedule.due <brake_squeal.sim.monitor.AssessmentSchedule.due>`;
    samples arrive every tick: 1 kHz inputs, 2 ms ticks) and classification
    (:func:`~brake_squeal.sim.monitor.classify_mode`). Ticks that make no assessment hold
    the flags; only the ticks that do are visited (:func:`_next_due`)."""
    _bp, tick_ns, n_ticks, speeds = _ticks(app, config)
    n = cache.bank.n_modes
    force = app.pressure * config.force_per_pascal
    classifiers = [RiskClassifier(config.thresholds) for _ in range(n)]
    schedule = AssessmentSchedule(config, cache.bank.shared.f_contact)
    flags = np.zeros((n, n_ticks), dtype=bool)
    cur = [False] * n
    vs = speeds.tolist()
    d = np.diff(speeds)
    monotone = bool(np.all(d >= 0.0) or np.all(d <= 0.0))
    moves = np.flatnonzero(d)
    constant_from = int(moves[-1]) + 1 if moves.size else 0     # the inputs' last change
    k, last_ops = 0, None
    while k < n_ticks:
        v = vs[k]
        for _periodic in schedule.due((k + 1) * tick_ns, v, force):
            ops = cache.operating_points(v, force) or (None,) * n
            levels = [c.level for c in classifiers]
            cur = [classify_mode(c, op).squeal for c, op in zip(classifiers, ops)]
            schedule.evaluated(v, force)
            if k >= constant_from and ops is last_ops and \
                    levels == [c.level for c in classifiers]:
                # a second assessment of the same operating point that left every classifier
                # where it was: so will every later one (the inputs no longer change)
                flags[:, k:] = np.array(cur)[:, None]
                flags.setflags(write=False)
                return flags
            last_ops = ops
        k_next = _next_due(schedule, vs, force, k, tick_ns, monotone)
        flags[:, k:k_next] = np.array(cur)[:, None]
        k = k_next
    flags.setflags(write=False)
    return flags


def _next_due(schedule, vs, force, k, tick_ns, monotone):
    """The first tick after ``k`` (or ``len(vs)``) at which ``schedule`` assesses: its periodic
    time (:attr:`~brake_squeal.sim.monitor.AssessmentSchedule.next_periodic_ns`) or the first
    tick whose speed ``vs`` [m/s] :meth:`~brake_squeal.sim.monitor.AssessmentSchedule.moved`
    (bisection when the speeds are ``monotone``: |v - v_eval| then only grows). The ticks
    before it would make none (``due`` returns [] without a change of state)."""
    n_ticks = len(vs)
    nxt = schedule.next_periodic_ns
    hi = n_ticks if nxt is None else min(n_ticks, max(k + 1, -(-nxt // tick_ns) - 1))
    lo = k + 1
    if not monotone:
        while lo < hi and not schedule.moved(vs[lo], force):
            lo += 1
        return lo
    while lo < hi:               # the first tick in [lo, hi) that moved, else hi
        mid = (lo + hi) // 2
        if schedule.moved(vs[mid], force):
            hi = mid
        else:
            lo = mid + 1
    return lo


def flag_timeline(bank, config, app):
    """The squeal flags the node raises along an application, tick by tick.

    Parameters
    ----------
    bank : Bank
        At the application's temperature.
    config : NodeConfig
        Thresholds, ``block_period``, ``risk_rate_hz``, the risk steps,
        ``force_per_pascal``.
    app : Application

    Returns
    -------
    ndarray of bool, shape (n_modes, K)
        Each mode's squeal flag during tick ``k`` (``[k, k + 1) * block_period``,
        K ticks cover the duration); the node's flag is ``flags.any(axis=0)``.
        Read-only (shared by equal applications).
    """
    cache = _cache(Bank.of(bank))
    key = (config, app.kind, app.speed_from, app.speed_to, app.pressure, app.duration)
    flags = cache.flags.get(key)
    if flags is None:
        flags = _timeline(cache, config, app)
        cache.flags[key] = flags
        if len(cache.flags) > _FLAGS_CACHE_MAX:
            cache.flags.popitem(last=False)
    return flags


# --------------------------------------------------------------------------- the chunk
def _flag_seconds(flags, bp, duration):
    """Time [s] the flags (K,) are raised, the last tick cut at ``duration``."""
    k = flags.shape[0]
    full = int(np.count_nonzero(flags[:-1]))
    last = duration - (k - 1) * bp if flags[-1] else 0.0
    return full * bp + max(0.0, last)


def _ensemble_block(state, pv, dt, seg_v, seg_f, counts, decim, alive, samples, length, status,
                    diverged, y):
    """One block of single-mode applications: one kernel call (SIMD lanes), Y' into ``y[:, 0]``."""
    yb = y[:, 0, :]
    status[:] = ~alive
    transient.run_ensemble_block(state, pv, dt, seg_v, seg_f, counts, decim, yb, status)
    bad = (status != 0) & alive
    if bad.any():            # stopped at a blown-up state: its samples from this block on are dropped
        alive &= ~bad
        diverged |= bad
    # columns the kernel did not fill (ended, stopped) hold old samples: zero them
    cut = np.flatnonzero((samples < length) | ~alive)
    if cut.size:
        filled = np.arange(length)[None, :] < np.where(alive[cut], samples[cut], 0)[:, None]
        yb[cut, :length] = np.where(filled, yb[cut, :length], 0.0)


def _bank_block(integs, banks, config, seg_v, seg_f, counts, decim, alive, samples, length, buf,
                buf_mu, diverged, y):
    """One block of bank applications, one after the other: every mode of an application in one
    :class:`~brake_squeal.transient.BankIntegrator` call per run of equal inputs; each mode's Y'
    into ``y[:, 1 + i]``, their sum into ``y[:, 0]``."""
    n_modes = y.shape[1] - 1
    for j, integ in enumerate(integs):
        y[j, :, :length] = 0.0
        if not alive[j] or samples[j] == 0:
            continue
        cnt, vs, fs = counts[j], seg_v[j], seg_f[j]
        off, p, n_p = 0, 0, cnt.size
        try:
            while p < n_p:
                q, n = p, 0
                while q < n_p and vs[q] == vs[p] and fs[q] == fs[p]:
                    n += int(cnt[q])
                    q += 1
                if n:
                    integ.advance(n * decim, float(vs[p]), float(fs[p]), decim, buf[off:off + n],
                                  buf_mu[off:off + n])
                    off += n
                p = q
        except DivergenceError:   # a mode blew up: the application stops here
            alive[j] = False
            diverged[j] = True
        yj = y[j]
        for i in range(n_modes):
            yj[1 + i, :off] = buf[:off, i, 3]
        for i in range(n_modes):
            yj[0, :off] += yj[1 + i, :off]


def _simulate(plan, apps, banks, flags, config, min_squeal_s):
    """Integrate ``apps`` (same plan) in blocks; records in the order of ``apps``."""
    n_apps = len(apps)
    n_modes = banks[0].n_modes
    sdt = plan.sample_dt
    fs = 1.0 / sdt
    tick_ns = int(round(config.block_period * 1e9))
    bp = tick_ns * 1e-9
    n_ticks = np.array([f.shape[1] for f in flags])
    k_max = int(n_ticks.max())
    n_samp = np.array([int(round(a.duration / sdt)) for a in apps], dtype=np.int64)
    s_max = int(n_samp.max())
    edges = np.round(np.arange(k_max + 1) * bp / sdt).astype(np.int64)
    edges[-1] = max(edges[-1], s_max)
    speeds, fb, fm = _tick_inputs(apps, flags, config, n_modes, k_max)
    force = np.array([a.pressure * config.force_per_pascal for a in apps])
    alive = np.ones((1, n_apps), dtype=bool)
    if n_modes == 1:     # one member per application, all in one parallel kernel call
        pvs = [np.ascontiguousarray(np.stack([_cache(b).pvs[0] for b in banks]))]
        dts = [np.full(n_apps, plan.hs[0])]
        states = [np.zeros((n_apps, 4))]
        status = np.zeros(n_apps, dtype=np.int64)
    else:                # a bank: the node's vectorised bank kernel, every mode in one call
        integs = [transient.BankIntegrator(b, config.steps_per_period) for b in banks]
        buf = np.zeros((BLOCK_SAMPLES, n_modes, 4))
        buf_mu = np.zeros((BLOCK_SAMPLES, n_modes))
    peak = np.zeros(n_apps)
    mode_peak = np.zeros((n_apps, n_modes))
    rows = 1 if n_modes == 1 else n_modes + 1           # the sum, then each mode
    psd = np.zeros((n_apps, rows, NFFT // 2 + 1))
    y = np.zeros((n_apps, rows, BLOCK_SAMPLES))
    diverged = np.zeros(n_apps, dtype=bool)
    for b0 in range(0, s_max, BLOCK_SAMPLES):
        b1 = min(b0 + BLOCK_SAMPLES, s_max)
        length = b1 - b0
        k_lo = int(np.searchsorted(edges, b0, side="right")) - 1
        k_hi = int(np.searchsorted(edges, b1, side="left"))
        ticks = np.arange(k_lo, k_hi)
        s0 = np.maximum(edges[ticks], b0)
        s1 = np.minimum(edges[ticks + 1], b1)
        counts = np.clip(np.minimum(s1[None, :], n_samp[:, None]) - s0[None, :], 0, None)
        seg_v = np.ascontiguousarray(speeds[:, ticks])
        seg_f = np.ascontiguousarray(np.repeat(force[:, None], ticks.size, axis=1))
        samples = counts.sum(axis=1)            # samples each application has in this block
        if n_modes == 1:
            _ensemble_block(states[0], pvs[0], dts[0], seg_v, seg_f, counts, plan.ns[0], alive[0],
                            samples, length, status, diverged, y)
        else:
            _bank_block(integs, banks, config, seg_v, seg_f, counts, plan.ns[plan.reference],
                        alive[0], samples, length, buf, buf_mu, diverged, y)
        np.maximum(peak, np.abs(y[:, 0, :length]).max(axis=1), out=peak)
        if rows == 1:
            np.maximum(mode_peak[:, 0], peak, out=mode_peak[:, 0])
        else:
            np.maximum(mode_peak, np.abs(y[:, 1:, :length]).max(axis=2), out=mode_peak)
        # the applications with a flagged tick here (the bank's flag: any mode's) and samples;
        # their flags per sample (past an application's end: not flagged) mask the spectra
        hot = np.flatnonzero(fb[:, ticks].any(axis=1) & (samples > 0))
        if hot.size:         # the flagged applications' spectra, all in one transform
            idx = np.arange(b0, b1)
            tick_of = np.searchsorted(edges, idx, side="right") - 1
            valid = idx[None, :] < n_samp[hot, None]
            mask = np.zeros((hot.size, rows, BLOCK_SAMPLES), dtype=bool)
            mask[:, 0, :length] = fb[hot][:, tick_of] & valid
            if rows > 1:
                mask[:, 1:, :length] = fm[hot][:, :, tick_of] & valid[:, None, :]
            seg = (y[hot] * mask).reshape(hot.size, rows, _SEGS, NFFT) * _HANN
            psd[hot] += (np.abs(np.fft.rfft(seg, axis=-1)) ** 2).sum(axis=2)
    return _records(apps, banks, flags, fb, bp, (peak, mode_peak, psd, diverged), fs, min_squeal_s)


def _tick_inputs(apps, flags, config, n_modes, k_max):
    """Per application and tick (``k_max`` ticks; an application's last value held past its
    end): the speed (n_apps, k_max) [m/s], the node's (bank) flag (n_apps, k_max) and each
    mode's (n_apps, n_modes, k_max)."""
    n_apps = len(apps)
    speeds = np.empty((n_apps, k_max))
    fb = np.zeros((n_apps, k_max), dtype=bool)          # the node's (bank) flag
    fm = np.zeros((n_apps, n_modes, k_max), dtype=bool)  # each mode's
    for j, a in enumerate(apps):
        v = _ticks(a, config)[3]
        speeds[j, :v.size], speeds[j, v.size:] = v, v[-1]
        fm[j, :, :v.size] = flags[j]
        fb[j, :v.size] = flags[j].any(axis=0)
    return speeds, fb, fm


def _records(apps, banks, flags, fb, bp, sums, fs, min_squeal_s):
    """The result records of ``apps`` from their flags (``flags`` per mode, ``fb`` the bank's,
    ticks of ``bp`` [s]) and ``sums`` = (peak |Y'| (n_apps,), each mode's (n_apps, n_modes)
    [m/s], summed power spectra (n_apps, rows, NFFT // 2 + 1), diverged (n_apps,)); ``fs``
    the sample rate [Hz]."""
    peak, mode_peak, psd, diverged = sums
    n_modes, rows = mode_peak.shape[1], psd.shape[1]
    records = []
    for j, a in enumerate(apps):
        n_ticks = flags[j].shape[1]
        mode_s = [_flag_seconds(flags[j][i], bp, a.duration) for i in range(n_modes)]
        bank_s = _flag_seconds(fb[j, :n_ticks], bp, a.duration)
        squeal = bank_s >= min_squeal_s - 1e-9
        modes = []
        for i, name in enumerate(banks[j].names):
            m_sq = mode_s[i] >= min_squeal_s - 1e-9
            spec = psd[j, 0] if rows == 1 else psd[j, 1 + i]
            modes.append({"name": name, "squeal": bool(m_sq), "squeal_s": float(mode_s[i]),
                          "freq_hz": dominant_frequency(spec, fs, NFFT) if m_sq else None,
                          "peak_y_dot": float(mode_peak[j, i])})
        lv = level_db(peak[j])
        records.append({
            **_labels(a), "squeal": bool(squeal), "squeal_s": float(bank_s),
            "freq_hz": dominant_frequency(psd[j, 0], fs, NFFT) if squeal else None,
            "peak_y_dot": float(peak[j]), "level_db": lv if math.isfinite(lv) else None,
            "modes": modes, "diverged": bool(diverged[j])})
    return records


def _labels(a):
    """The fields of a record that name its application (the rest are its results)."""
    return {"section": a.section, "index": int(a.index), "kind": a.kind,
            "speed": float(a.speed_from), "speed_to": float(a.speed_to),
            "pressure": float(a.pressure),
            "temperature": None if math.isnan(a.temperature) else float(a.temperature)}


def _distinct(apps, banks):
    """The distinct applications of ``apps`` (``banks``: each one's bank at its temperature).

    Every application runs alone from rest, so two with the same bank and the same inputs
    (kind, speeds, pressure, duration) have the same results: a schedule's repeats (the same
    application at another temperature of a flat table, in another section) are simulated
    once.

    Returns
    -------
    (list of int, list of int)
        The index of the first of each distinct application, and for every application
        the position of its distinct one in that list.
    """
    first, where, of = [], {}, []
    for j, (a, b) in enumerate(zip(apps, banks)):
        key = (b, a.kind, a.speed_from, a.speed_to, a.pressure, a.duration)
        k = where.get(key)
        if k is None:
            k = where[key] = len(first)
            first.append(j)
        of.append(k)
    return first, of


def _expand(records, apps, first, of):
    """Every application's record from its distinct one's (:func:`_distinct`), named after it."""
    out = []
    for j, (a, k) in enumerate(zip(apps, of)):
        r = records[k]
        out.append(r if first[k] == j else
                   {**r, **_labels(a), "modes": [dict(m) for m in r["modes"]]})
    return out


def run_chunk(bank, config, applications, table=None, min_squeal_s=MIN_SQUEAL_S):
    """Simulate applications from rest and classify them: the unit of parallel work.

    A pure function of its arguments (module-level caches only hold values
    derived from them), picklable, importable: a process pool or a Dask worker
    can run it. Applications run together in one kernel call per mode and block
    (numba ``prange`` over them), each alone from rest.

    Parameters
    ----------
    bank : Bank or ModelParams
    config : NodeConfig or None
        Node settings (thresholds, ticks, risk steps, ``force_per_pascal``,
        ``steps_per_period``); default the defaults.
    applications : sequence of Application
    table : TemperatureTable, optional
        ``mu_s`` by temperature (default flat: the bank's ``mu_s``).
    min_squeal_s : float
        Flag time that makes an application squeal [s].

    Returns
    -------
    list of dict
        One record per application, in order (:mod:`brake_squeal.noise_report`), plus
        ``diverged`` (a mode's state blew up; it was stopped there). Repeats of an
        application are simulated once (:func:`_distinct`).
    """
    bank = Bank.of(bank)
    config = NodeConfig() if config is None else config
    table = TemperatureTable() if table is None else table
    every = list(applications)
    if not every:
        return []
    check_applications(every, config)
    every_bank = [table.bank_at(bank, a.temperature) for a in every]
    first, of = _distinct(every, every_bank)
    apps, banks = [every[j] for j in first], [every_bank[j] for j in first]
    plans = [_cache(b).plan(config.steps_per_period) for b in banks]
    flags = [flag_timeline(b, config, a) for b, a in zip(banks, apps)]
    out = [None] * len(apps)
    for plan in dict.fromkeys(plans):
        idx = [j for j, p in enumerate(plans) if p == plan]
        recs = _simulate(plan, [apps[j] for j in idx], [banks[j] for j in idx],
                         [flags[j] for j in idx], config, min_squeal_s)
        for j, r in zip(idx, recs):
            out[j] = r
    return _expand(out, every, first, of)


# --------------------------------------------------------------------------- the runner
def simulated_work(applications, bank, config=None, table=None):
    """What a matrix run integrates: repeats of an application once (:func:`_distinct`).

    Parameters
    ----------
    applications, bank, config, table
        As :func:`run_matrix`.

    Returns
    -------
    dict
        ``distinct_applications``, ``distinct_simulated_s`` [s], and the RK4 steps of each
        mode (lane-steps of the kernels) of the whole schedule (``schedule_lane_steps``: the
        floor without repeats taken once) and of what is integrated (``lane_steps``).
    """
    apps = list(applications.applications if isinstance(applications, Schedule) else applications)
    bank = Bank.of(bank)
    config = NodeConfig() if config is None else config
    table = TemperatureTable() if table is None else table
    banks = [table.bank_at(bank, a.temperature) for a in apps]
    first, _of = _distinct(apps, banks)

    def steps(j):
        plan = _cache(banks[j]).plan(config.steps_per_period)
        return int(round(apps[j].duration / plan.sample_dt)) * sum(plan.ns)

    per = [steps(j) for j in range(len(apps))]
    return {"distinct_applications": len(first),
            "distinct_simulated_s": float(sum(apps[j].duration for j in first)),
            "schedule_lane_steps": int(sum(per)), "lane_steps": int(sum(per[j] for j in first))}


def matrix_workers(applications, bank, config=None, table=None, workers=None):
    """Worker processes for a matrix run: in process (1; the kernel on numba's threads) below
    :data:`CLUSTER_MIN_S` of braking to simulate, else ``workers``.

    Parameters
    ----------
    applications, bank, config, table
        As :func:`run_matrix`.
    workers : int, optional
        The cluster's size (default :func:`~brake_squeal.batch.executor.default_workers`).

    Returns
    -------
    int
    """
    from brake_squeal.batch.executor import default_workers
    work = simulated_work(applications, bank, config, table)
    if work["distinct_simulated_s"] < CLUSTER_MIN_S:
        return 1
    return default_workers() if workers is None else check_workers(workers)


def _matrix_task(bank, config, table, min_squeal_s, applications):
    """One chunk on an executor: :func:`run_chunk` with the shared arguments first."""
    return run_chunk(bank, config, applications, table, min_squeal_s)


def run_matrix(applications, bank, config=None, table=None, workers=1, chunk_size=None,
               min_squeal_s=MIN_SQUEAL_S, on_progress=None, executor=None):
    """Run every application: in process, on an embedded Dask cluster or on a given executor.

    Parameters
    ----------
    applications : Schedule or sequence of Application
    bank : Bank or ModelParams
    config : NodeConfig, optional
    table : TemperatureTable, optional
    workers : int
        Without ``executor``: 1 in this process (the kernel uses numba's threads);
        N > 1 an embedded Dask cluster of N worker processes, one numba thread each
        (:func:`brake_squeal.batch.executor.open_executor`).
    chunk_size : int, optional
        Distinct applications per :func:`run_chunk` task (default 64 in process; on a
        cluster about a quarter of each worker's share in whole groups of SIMD lanes, 16-64).
    min_squeal_s : float
    on_progress : callable, optional
        ``on_progress(done)`` after each chunk (applications done so far).
    executor : Executor, optional
        Where the chunks run (e.g. a cluster reached with ``--scheduler``); ``workers``
        is then ignored.

    Returns
    -------
    (list of dict, float)
        The records in schedule order (identical for any executor, worker count and
        ``chunk_size``) and the wall time [s] (without starting a cluster).
    """
    apps = list(applications.applications if isinstance(applications, Schedule) else applications)
    bank = Bank.of(bank)
    config = NodeConfig() if config is None else config
    check_applications(apps, config)
    if executor is None:
        workers = check_workers(workers)
        if workers > 1 and len(apps) > 1:
            with open_executor(workers) as ex:
                return run_matrix(apps, bank, config, table, chunk_size=chunk_size,
                                  min_squeal_s=min_squeal_s, on_progress=on_progress, executor=ex)
        executor = Executor("in-process", 1)
    t0 = time.perf_counter()
    tbl = TemperatureTable() if table is None else table
    first, of = _distinct(apps, [tbl.bank_at(bank, a.temperature) for a in apps])
    # the distinct applications, longest first: chunks of similar lengths, the long ones
    # started first (results do not depend on the order)
    order = sorted(range(len(first)), key=lambda k: -apps[first[k]].duration)
    repeats = np.bincount(np.asarray(of, dtype=np.int64), minlength=len(first))
    n_workers = executor.workers
    if chunk_size is None:   # whole groups of SIMD lanes (a chunk's last group is padded)
        lanes = transient.ENSEMBLE_LANES
        chunk_size = 64 if executor.kind == "in-process" else \
            lanes * max(1, min(64 // lanes, -(-len(order) // (4 * n_workers)) // lanes))
    chunk_size = max(1, int(chunk_size))
    chunks = [order[i:i + chunk_size] for i in range(0, len(order), chunk_size)]
    done = [0]

    def progress(i, _records):
        done[0] += int(repeats[chunks[i]].sum())
        if on_progress:
            on_progress(done[0])

    parts = executor.map(_matrix_task, (bank, config, table, min_squeal_s),
                         [[apps[first[k]] for k in c] for c in chunks], on_progress=progress)
    distinct = [None] * len(first)
    for c, part in zip(chunks, parts):
        for k, r in zip(c, part):
            distinct[k] = r
    return _expand(distinct, apps, first, of), time.perf_counter() - t0

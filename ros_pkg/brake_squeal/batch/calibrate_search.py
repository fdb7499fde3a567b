"""The search of ``brake-squeal calibrate``: global, then local, then what the data pin down.

Owns: the driver (:func:`run_calibration`: a seeded Sobol sample of the free parameters,
the limit-cycle correction of the predicted frequency, local refinement, profiles),
:func:`limit_cycle_factors`, the identifiability report (:func:`identifiability`) and
:class:`CalibrationResult`.
May import: ``batch.calibrate``, ``batch.executor`` (the executor is passed in),
``errors``, ``signals``, ``temperature``, ``transient``, numpy, scipy (``scipy.stats.qmc``);
no ROS, no MCAP.

The search (README "Calibrating the model to the rig")
------------------------------------------------------
1. **Global**: the start values and ``samples`` points of a scrambled Sobol sequence
   (``scipy.stats.qmc.Sobol``, seeded) over the bounds, each assessed at every
   application (:func:`brake_squeal.batch.calibrate.evaluate_chunk`, chunks on the executor).
2. **Limit-cycle correction**: the linearised frequency is not the squeal's: a
   damped model's limit cycle runs 0.02-0.35 % below it (further below deeper in
   the unstable range). The best set's matched mode is simulated from rest
   (:func:`brake_squeal.transient.simulate_ensemble`, RK4 at 40 steps per period) at
   each application that squealed, at its least stable point, for the
   application's duration; the factor ``c_j = f_limit_cycle / f_linear`` of its
   last third multiplies that application's predicted frequency from here on
   (applications the model does not predict unstable, or beyond
   :data:`LC_MAX_APPS`: the median factor). The start values get their own factors
   (the "before" figures).
3. **Local**: :data:`LOCAL_ROUNDS` rounds of ``max(256, samples // 2)`` Sobol points in
   the box of the near-best sets so far (padded by a quarter of its width, at
   least :data:`MIN_BOX_FRACTION` of the bounds), then a profile of each free
   parameter (:data:`PROFILE_POINTS` values over its bounds, the others at the best).
4. **Near-best**: the sets (with the correction) whose misclassified applications
   are at most one more than the best's and, with measured frequencies, whose
   mean frequency error is within ``max(2 sd / sqrt(n), FREQ_FLOOR_PCT)`` of the
   best's (``sd``: the best's frequency errors' spread over its ``n`` squealing
   applications). A parameter's **interval** is the range of its near-best values; it
   is **identifiable** when that reaches neither bound and spans at most
   :data:`IDENTIFIABLE_FRACTION` of them. The correlation of every pair over the
   near-best sets says which parameters trade against each other.

Deterministic: every point is a function of the seed, the round and its index, every
assessment of its point only, every choice of the results in index order: the same
for any chunking, worker count or cluster, bit for bit.
"""

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from brake_squeal.batch import calibrate as C

__all__ = ["CalibrationResult", "run_calibration", "evaluate", "sobol_points", "limit_cycle_factors", "identifiability",
           "LOCAL_ROUNDS", "PROFILE_POINTS", "FREQ_FLOOR_PCT", "IDENTIFIABLE_FRACTION",
           "LC_MAX_APPS", "CHUNK_SAMPLES"]

#: Rounds of the local refinement.
LOCAL_ROUNDS = 3
#: Values of each free parameter's profile.
PROFILE_POINTS = 201
#: The local box is never narrower than this fraction of the bounds.
MIN_BOX_FRACTION = 0.02
#: Floor of the near-best mean frequency band [%]: the limit-cycle correction moves by about
#: 0.03 % when mu_s moves within its interval; the detector's peak frequency ~0.01 %.
FREQ_FLOOR_PCT = 0.05
#: A parameter whose interval spans more than this fraction of its bounds is not identifiable.
IDENTIFIABLE_FRACTION = 0.5
#: Applications simulated for the limit-cycle correction (the rest: the median factor).
LC_MAX_APPS = 24
#: Samples per task.
CHUNK_SAMPLES = 1024
#: |correlation| from which two unidentifiable parameters are reported as traded.
TRADE_CORRELATION = 0.8


@dataclass
class CalibrationResult:
    """What :func:`run_calibration` found.

    Attributes
    ----------
    problem : brake_squeal.batch.calibrate.Problem
        With the limit-cycle factors of the best set.
    start, best : ndarray, shape (F,)
    before, after : dict
        :func:`brake_squeal.batch.calibrate.evaluate_chunk` of the start (with its own
        limit-cycle factors) and of the best, one value each.
    values : ndarray, shape (n, F)
        Every set assessed with the correction (local rounds, profiles, the best).
    scores : dict of ndarray, shape (n,)
    global_values : ndarray, shape (g, F)
    global_scores : dict of ndarray
    near : ndarray of bool, shape (n,)
        The near-best sets.
    start_factors : ndarray, shape (A,)
    samples : int
        Sets assessed in all.
    wall_s : float
    engine : dict
    """

    problem: object
    start: np.ndarray
    best: np.ndarray
    before: dict
    after: dict
    values: np.ndarray
    scores: dict
    global_values: np.ndarray
    global_scores: dict
    near: np.ndarray
    start_factors: np.ndarray
    samples: int = 0
    wall_s: float = 0.0
    engine: dict = field(default_factory=dict)


def evaluate(executor, problem, values, on_progress=None):
    """:func:`brake_squeal.batch.calibrate.evaluate_chunk` of ``values`` (n, F) in chunks of
    :data:`CHUNK_SAMPLES` on ``executor``; ``on_progress(sets)`` as each chunk finishes."""
    spans = [values[a:a + CHUNK_SAMPLES] for a in range(0, values.shape[0], CHUNK_SAMPLES)]
    parts = executor.map(C.evaluate_chunk, (problem,), spans,
                         on_progress=(lambda i, r: on_progress(spans[i].shape[0]))
                         if on_progress else None)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def sobol_points(n, seed, key, lo, hi):
    """``n`` points of a scrambled Sobol sequence in the box ``[lo, hi]`` (arrays of shape (F,)),
    from the stream ``SeedSequence(seed, spawn_key=(key,))``: shape (n, F)."""
    return _scaled(_sobol(len(lo), n, seed, key), np.asarray(lo, float), np.asarray(hi, float))


def _sobol(d, n, seed, key):
    from scipy.stats import qmc
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # balance properties want a power of 2
        return qmc.Sobol(d, scramble=True, seed=rng).random(n)


def _scaled(u, lo, hi):
    return lo + u * (hi - lo)


def _one(scores, i):
    return {k: v[i].item() for k, v in scores.items()}


def _take(scores, keep):
    return {k: v[keep] for k, v in scores.items()}


def _freq_band(problem, row):
    e = C.predict(problem, row)["freq_error_pct"]
    e = e[np.isfinite(e)]
    if e.size < 2:
        return FREQ_FLOOR_PCT
    return max(2.0 * float(np.std(e, ddof=1)) / math.sqrt(e.size), FREQ_FLOOR_PCT)


def _near(scores, i_best, band):
    ok = scores["valid"] & (scores["errors"] <= scores["errors"][i_best] + 1)
    fm = scores["freq_mean"]
    if math.isfinite(fm[i_best]):
        ok &= np.abs(fm - fm[i_best]) <= band
    return ok


def limit_cycle_factors(problem, applications, bank, table, row, steps_per_period=None):
    """Per application, the limit-cycle factor ``f_limit_cycle / f_linear`` of a parameter set.

    Parameters
    ----------
    problem : brake_squeal.batch.calibrate.Problem
    applications : list of dict
        As :func:`brake_squeal.batch.calibrate.build_problem` took them.
    bank : brake_squeal.bank.Bank
    table : brake_squeal.temperature.TemperatureTable
    row : ndarray, shape (F,)
    steps_per_period : int, optional

    Returns
    -------
    ndarray, shape (A,)
        1 where nothing squealed with a measured frequency.
    """
    from brake_squeal import signals, transient
    from brake_squeal.temperature import TemperatureTable
    plain = dataclasses.replace(problem, lc_factor=np.ones(problem.n_apps))
    pred = C.predict(plain, row)
    changes = C.changes_of(plain, row, bank, table)
    tab = changes.pop("mu_s_table", None)
    cal = bank.with_values(changes) if changes else bank
    table = TemperatureTable(table.temperatures_c, tab) if tab is not None else table
    wanted = [j for j in range(problem.n_apps)
              if math.isfinite(problem.freq_hz[j]) and pred["growth"][j] > 0.0]
    if len(wanted) > LC_MAX_APPS:
        wanted = [wanted[int(k)] for k in np.linspace(0, len(wanted) - 1, LC_MAX_APPS).round()]
    members = []
    for j in wanted:
        a = applications[j]
        mode = int(pred["mode"][j])
        p = table.bank_at(cal, a.get("temperature_c", math.nan)).modes[mode]
        pts = problem.index[j][problem.index[j] >= 0]
        v = float(problem.speeds[pts[0]]) if pts.size == 1 else _least_stable(plain, row, pts, mode)
        members.append((j, p, v, float(problem.forces[pts[0]]), min(max(a["duration_s"], 0.3), 1.0)))
    factors = np.full(problem.n_apps, np.nan)
    for dur in sorted({m[4] for m in members}):
        batch = [m for m in members if m[4] == dur]
        kw = {} if steps_per_period is None else {"steps_per_period": steps_per_period}
        runs = transient.simulate_ensemble([m[1] for m in batch], [m[2] for m in batch],
                                           [m[3] for m in batch], dur, decimation=4, **kw)
        for (j, _p, _v, _f, _d), r in zip(batch, runs):
            tail = r.t >= r.t[-1] - dur / 3.0
            if r.diverged or tail.sum() < 64:
                continue
            f_lc = signals.dominant_frequency_hz(r.states[tail, 3], 1.0 / r.sample_dt)
            f_lin = pred["freq_hz"][j]
            if math.isfinite(f_lc) and f_lin > 0 and abs(f_lc / f_lin - 1.0) < 0.02:
                factors[j] = f_lc / f_lin
    ok = np.isfinite(factors)
    fill = float(np.median(factors[ok])) if ok.any() else 1.0
    return np.where(ok, factors, np.where(np.isfinite(problem.freq_hz), fill, 1.0))


def _least_stable(problem, row, pts, mode):
    """The speed of the point of ``pts`` where ``mode`` is least stable."""
    g, _f, _v = C._grid(problem, C.values_matrix(problem, [row]))
    return float(problem.speeds[pts[int(np.argmax(np.nan_to_num(g[0, mode, pts], nan=-np.inf)))]])


def _box(values, near, lo, hi):
    v = values[near] if near.any() else values
    a, b = v.min(axis=0), v.max(axis=0)
    pad = np.maximum(0.25 * (b - a), MIN_BOX_FRACTION * (hi - lo))
    return np.maximum(lo, a - pad), np.minimum(hi, b + pad)


def _profiles(best, lo, hi):
    rows = []
    for k in range(best.size):
        r = np.repeat(best[None], PROFILE_POINTS, axis=0)
        r[:, k] = np.linspace(lo[k], hi[k], PROFILE_POINTS)
        rows.append(r)
    return np.concatenate(rows)


def _argbest(scores):
    return int(np.argmin(np.where(scores["valid"], scores["objective"], np.inf)))


def run_calibration(problem, applications, bank, table, executor, samples=2048, seed=0,
                    on_progress=None, steps_per_period=None):
    """Calibrate: the search of the module docstring.

    Parameters
    ----------
    problem : brake_squeal.batch.calibrate.Problem
    applications : list of dict
    bank : brake_squeal.bank.Bank
    table : brake_squeal.temperature.TemperatureTable
    executor : brake_squeal.batch.executor.Executor
    samples : int
        Points of the global sample.
    seed : int
    on_progress : callable, optional
        ``on_progress(sets_done, sets_total)``.
    steps_per_period : int, optional
        Of the limit-cycle simulation (default the package's 40).

    Returns
    -------
    CalibrationResult
    """
    t0 = time.perf_counter()
    free = problem.free
    lo = np.array([f.low for f in free])
    hi = np.array([f.high for f in free])
    start = np.array([f.start for f in free])
    n_local = max(256, samples // 2)
    total = 1 + samples + LOCAL_ROUNDS * n_local + PROFILE_POINTS * len(free) + 2
    done = [0]

    def tick(n):
        done[0] += n
        if on_progress:
            on_progress(done[0], total)

    gv = np.vstack([start[None], _scaled(_sobol(len(free), samples, seed, 0), lo, hi)])
    gs = evaluate(executor, problem, gv, tick)
    g_best = gv[_argbest(gs)]
    start_factors = limit_cycle_factors(problem, applications, bank, table, start, steps_per_period)
    factors = limit_cycle_factors(problem, applications, bank, table, g_best, steps_per_period)
    before = _one(C.evaluate_chunk(dataclasses.replace(problem, lc_factor=start_factors), start), 0)
    prob = dataclasses.replace(problem, lc_factor=factors)
    values = np.vstack([start[None], g_best[None]])
    scores = evaluate(executor, prob, values, tick)
    near = _near(gs, _argbest(gs), _freq_band(problem, g_best))
    box_src, box_near = gv, near
    for r in range(1, LOCAL_ROUNDS + 1):
        a, b = _box(box_src, box_near, lo, hi)
        lv = _scaled(_sobol(len(free), n_local, seed, r), a, b)
        ls = evaluate(executor, prob, lv, tick)
        values = np.vstack([values, lv])
        scores = {k: np.concatenate([scores[k], ls[k]]) for k in scores}
        i = _argbest(scores)
        box_src, box_near = values, _near(scores, i, _freq_band(prob, values[i]))
    best = values[_argbest(scores)]
    pv = _profiles(best, lo, hi)
    ps = evaluate(executor, prob, pv, tick)
    values = np.vstack([values, pv])
    scores = {k: np.concatenate([scores[k], ps[k]]) for k in scores}
    i = _argbest(scores)
    best = values[i]
    near = _near(scores, i, _freq_band(prob, best))
    return CalibrationResult(prob, start, best, before, _one(scores, i), values, scores, gv, gs,
                             near, start_factors, samples=int(gv.shape[0] + values.shape[0]),
                             wall_s=time.perf_counter() - t0, engine=executor.describe())


def identifiability(result):
    """Per free parameter its interval and whether the data pin it, the correlations, notes.

    Parameters
    ----------
    result : CalibrationResult

    Returns
    -------
    parameters : dict
        ``NAME: {start, value, low, high, interval: [lo, hi], identifiable}``.
    correlation : dict
        ``"A|B"``: Pearson correlation over the near-best sets (None: undefined).
    notes : list of str
        One line per parameter the data cannot pin, pair they cannot tell apart, and
        what squealed.
    """
    prob, free = result.problem, result.problem.free
    v = result.values[result.near]
    params, notes = {}, []
    for k, f in enumerate(free):
        a, b = float(v[:, k].min()), float(v[:, k].max())
        step = (f.high - f.low) / (PROFILE_POINTS - 1)
        at_bound = a <= f.low + 0.5 * step or b >= f.high - 0.5 * step
        ident = bool(not at_bound and (b - a) <= IDENTIFIABLE_FRACTION * (f.high - f.low))
        params[f.name] = {"start": f.start, "value": float(result.best[k]), "low": f.low,
                          "high": f.high, "interval": [a, b], "identifiable": ident}
        if not ident:
            notes.append(f"{f.name} is not pinned by the data: every value in [{a:.6g}, {b:.6g}] "
                         f"agrees within one application of the best"
                         + (" (the interval reaches a bound)" if at_bound else ""))
    corr = {}
    for i in range(len(free)):
        for j in range(i + 1, len(free)):
            x, y = v[:, i], v[:, j]
            r = None
            if x.size >= 3 and np.std(x) > 0 and np.std(y) > 0:
                r = float(np.corrcoef(x, y)[0, 1])
            corr[f"{free[i].name}|{free[j].name}"] = r
            fi, fj = params[free[i].name], params[free[j].name]
            if r is not None and abs(r) >= TRADE_CORRELATION and not (fi["identifiable"]
                                                                     and fj["identifiable"]):
                notes.append(f"{free[i].name} and {free[j].name} cannot be told apart: the data fix "
                             f"only a combination (correlation {r:+.2f} over the near-best sets)")
    n, s = prob.n_apps, int(prob.measured.sum())
    if s == 0:
        notes.append("no application squealed: the data bound the squeal boundary from one side "
                     "only, and no frequency can be learned")
    elif s == n:
        notes.append("every application squealed: the data bound the squeal boundary from one "
                     "side only")
    if s and not np.isfinite(prob.freq_hz).any():
        notes.append("no squeal frequency was measured: a stiffness scale cannot be learned")
    return params, corr, notes

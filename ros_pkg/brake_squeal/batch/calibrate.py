"""Model updating from measured squeal: the free parameters, the problem and its objective.

Owns: the free parameters of ``brake-squeal calibrate`` (:class:`FreeParameter`,
:func:`parse_free`: ``--free NAME[=LOW:HIGH]`` and ``--free-scale NAME,NAME[=LOW:HIGH]``),
the problem (:class:`Problem`, :func:`build_problem`: every application of the
recordings as operating points of the linearisation), the objective of a parameter
set (:func:`evaluate_chunk`: the unit of parallel work, and :func:`predict`: the
per-application outcome of one set) and the parameter changes a set makes
(:func:`changes_of`).
May import: ``assessment``, ``bank``, ``errors``, ``temperature``, ``sim.config``, numpy;
no ROS, no MCAP (the applications come in as plain records).

The objective (README "Calibrating the model to the rig")
---------------------------------------------------------
Application ``j`` is an operating point (a drag: its speed and force) or
:data:`DECEL_POINTS` points spread evenly in time over a deceleration's ramp. At each
point the linearisation gives each mode's growth rate [1/s] and frequency
(:func:`brake_squeal.assessment.assess_grid`; the temperature table's ``mu_s`` at the
application's temperature). The application's growth ``g_j`` is, over its points, the
``r``-th largest of the largest growth over the modes, ``r = ceil(min_squeal_s / point
duration)`` (a ramp squeals when it does for ``min_squeal_s``); it is **predicted to
squeal** when ``g_j >= squeal_on``. Its predicted frequency is, in the mode matched to
the measured frequency (the nearest), the frequency at that mode's least stable
point, times the application's limit-cycle factor ``c_j`` (1 unless the search
measured it, see :mod:`brake_squeal.batch.calibrate_search`). Then

``J = sum_j |s_j - P_j| + 1/2 sum_k (e_k / TAU)^2``

with ``s_j`` 1 where squeal was measured, ``P_j = 1 / (1 + exp(-(g_j - squeal_on) / W))``
the smooth margin (:data:`MARGIN_WIDTH_PER_S`), and ``e_k`` the frequency errors of the
applications measured squealing, ``100 (f_measured - f_predicted) / f_predicted`` [%]
clipped to the match tolerance, ``TAU =`` :data:`FREQ_SCALE_PCT`. Reported beside it:
``errors`` (applications whose predicted verdict differs from the measured one: the
classification agreement is ``100 (1 - errors / A)``) and the frequency errors' mean,
median |e| and max |e|.
"""

import math
import re
from dataclasses import dataclass, field

import numpy as np

from brake_squeal import assessment
from brake_squeal.bank import MODE_FIELDS
from brake_squeal.errors import ParameterError
from brake_squeal.temperature import TEMPERATURE_KEYS

__all__ = ["FreeParameter", "Problem", "parse_free", "build_problem", "evaluate_chunk", "predict",
           "changes_of", "values_matrix", "DECEL_POINTS", "MARGIN_WIDTH_PER_S", "FREQ_SCALE_PCT",
           "DEFAULT_RELATIVE_RANGE", "DEFAULT_SCALE_RANGE", "SCALE_PREFIX"]

#: Points of a deceleration's ramp (evenly in time: the centres of equal spans).
DECEL_POINTS = 8
#: Width of the smooth margin's logistic [1/s].
MARGIN_WIDTH_PER_S = 2.0
#: The frequency errors' scale in the objective [%].
FREQ_SCALE_PCT = 0.1
#: A free parameter without bounds: its start value +- this fraction.
DEFAULT_RELATIVE_RANGE = 0.10
#: A scale without bounds [-].
DEFAULT_SCALE_RANGE = (0.95, 1.05)
#: A scale's name in the JSON: this prefix and its parameters joined by commas.
SCALE_PREFIX = "scale:"
_TABLE = re.compile(r"^mu_s_table\[(\d+)\]$")


@dataclass(frozen=True)
class FreeParameter:
    """One free dimension of the search.

    Attributes
    ----------
    name : str
        ``mu_s``, ``modes.m7nd.k1``, ``mu_s_table[1]`` or ``scale:k1,k2``.
    targets : tuple of (str, str or None, int or None)
        (field, mode, table index) of each parameter it sets: a field of every mode
        (mode None) or of one, or the table's entry (field ``mu_s_table``).
    scale : bool
        A multiplier on the targets' start values (start 1).
    start, low, high : float
        Start value and bounds (a scale's: of the multiplier).
    """

    name: str
    targets: tuple
    scale: bool
    start: float
    low: float
    high: float


def _bounds(text, where):
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ParameterError(f"{where}: bounds must be LOW:HIGH, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParameterError(f"{where}: bounds must be finite, got {text!r}")
    if lo >= hi:
        raise ParameterError(f"{where}: LOW must be below HIGH, got {lo:g}:{hi:g}")
    return lo, hi


def _target(name, bank, table):
    """(field, mode, index) and start value of parameter ``name``."""
    m = _TABLE.match(name)
    if m:
        i = int(m.group(1))
        if table.flat:
            raise ParameterError(f"--free {name}: the parameter file has no temperature table "
                                 f"({', '.join(TEMPERATURE_KEYS)})")
        if i >= len(table.mu_s):
            raise ParameterError(f"--free {name}: the table has {len(table.mu_s)} entries "
                                 f"(mu_s_table[0]..[{len(table.mu_s) - 1}])")
        return ("mu_s_table", None, i), float(table.mu_s[i])
    if name.startswith("modes."):
        parts = name.split(".")
        if len(parts) != 3 or parts[1] not in bank.names or parts[2] not in MODE_FIELDS:
            raise ParameterError(f"--free {name}: unknown (modes.<name>.<field>, modes "
                                 f"{', '.join(bank.names)}, fields {', '.join(MODE_FIELDS)})")
        return (parts[2], parts[1], None), float(getattr(bank.mode(parts[1]), parts[2]))
    if name in ("F_brake", "friction_law"):
        raise ParameterError(f"--free {name}: fixed by the recordings (the force comes from the "
                             f"recorded pressure; the friction law is not a number)")
    if name not in assessment.SCATTER_FIELDS:
        raise ParameterError(f"--free {name}: unknown model parameter (one of "
                             f"{', '.join(assessment.SCATTER_FIELDS)}, modes.<name>.<field> or "
                             f"mu_s_table[i])")
    if name in MODE_FIELDS and not bank.single:
        raise ParameterError(f"--free {name}: belongs to each mode of the bank: write "
                             f"modes.<name>.{name} ({', '.join(bank.names)})")
    if name == "mu_s" and not table.flat:
        raise ParameterError("--free mu_s: fixed by the file's temperature table (mu_s_table); "
                             "free its entries mu_s_table[i] instead")
    return (name, None, None), float(getattr(bank.modes[0], name))


def _split(item):
    name, _, rng = item.partition("=")
    return name.strip(), (rng.strip() or None)


def parse_free(free, scales, bank, table):
    """The free parameters of ``--free`` and ``--free-scale``.

    Parameters
    ----------
    free : list of str
        Each ``NAME[=LOW:HIGH][,NAME[=LOW:HIGH]...]``.
    scales : list of str
        Each ``NAME,NAME[=LOW:HIGH]``: one multiplier on all of them.
    bank : brake_squeal.bank.Bank
    table : brake_squeal.temperature.TemperatureTable

    Returns
    -------
    list of FreeParameter

    Raises
    ------
    ParameterError
        Unknown or fixed name, a name given twice, bad bounds, a start outside its bounds.
    """
    out, seen = [], set()
    for text in free or ():
        for item in (x for x in text.split(",") if x.strip()):
            name, rng = _split(item)
            tgt, start = _target(name, bank, table)
            if rng is None:
                if start == 0.0:
                    raise ParameterError(f"--free {name}: its start value is 0: give bounds "
                                         f"{name}=LOW:HIGH (the default is +-10 % of the start)")
                d = abs(start) * DEFAULT_RELATIVE_RANGE
                lo, hi = start - d, start + d
            else:
                lo, hi = _bounds(rng, f"--free {name}")
            out.append(FreeParameter(name, (tgt,), False, start, lo, hi))
    for text in scales or ():
        names, rng = _split(text)
        parts = [n.strip() for n in names.split(",") if n.strip()]
        if not parts:
            raise ParameterError(f"--free-scale {text!r}: no parameter named")
        tgts = tuple(_target(n, bank, table)[0] for n in parts)
        lo, hi = DEFAULT_SCALE_RANGE if rng is None else _bounds(rng, f"--free-scale {names}")
        out.append(FreeParameter(SCALE_PREFIX + ",".join(parts), tgts, True, 1.0, lo, hi))
    for f in out:
        keys = [t for t in f.targets]
        if any(k in seen for k in keys):
            raise ParameterError(f"{f.name}: a parameter is free twice (in --free and --free-scale)")
        seen.update(keys)
        if not f.low <= f.start <= f.high:
            raise ParameterError(f"{f.name}: the start value {f.start:g} is outside its bounds "
                                 f"[{f.low:g}, {f.high:g}]")
    if not out:
        raise ParameterError("nothing to calibrate: give --free or --free-scale")
    return out


# ------------------------------------------------------------------ the problem
@dataclass
class Problem:
    """Everything a chunk needs (picklable: sent to the workers).

    Attributes
    ----------
    base : ndarray, shape (M, 14)
        The bank's parameter matrix.
    mode_names : tuple of str
    free : tuple of FreeParameter
    table_t, table_mu : ndarray, shape (K,)
        The temperature table (empty: flat).
    speeds, forces : ndarray, shape (P,)
        Operating points [m/s], [N].
    weights : ndarray, shape (P, K)
        Table interpolation weights of each point's temperature.
    has_t : ndarray of bool, shape (P,)
        The point has a temperature (and the table applies).
    index : ndarray of int, shape (A, R)
        Each application's points (-1: padding).
    rank : ndarray of int, shape (A,)
        The order statistic ``r`` of each application (1-based).
    measured : ndarray of bool, shape (A,)
    freq_hz : ndarray, shape (A,)
        Measured squeal frequency (NaN: none, or no squeal).
    lc_factor : ndarray, shape (A,)
        Limit-cycle factor of the predicted frequency.
    squeal_on, tolerance_pct : float
    """

    base: np.ndarray
    mode_names: tuple
    free: tuple
    table_t: np.ndarray
    table_mu: np.ndarray
    speeds: np.ndarray
    forces: np.ndarray
    weights: np.ndarray
    has_t: np.ndarray
    index: np.ndarray
    rank: np.ndarray
    measured: np.ndarray
    freq_hz: np.ndarray
    lc_factor: np.ndarray
    squeal_on: float
    tolerance_pct: float
    labels: list = field(default_factory=list)

    @property
    def n_apps(self):
        return int(self.measured.size)


def _interp_weights(temps, table_t):
    """(P, K) weights of linear interpolation in ``table_t`` (ends held); NaN rows zero."""
    w = np.zeros((temps.size, table_t.size))
    for p, t in enumerate(temps):
        if not math.isfinite(t) or not table_t.size:
            continue
        if t <= table_t[0] or table_t.size == 1:
            w[p, 0 if t <= table_t[0] else -1] = 1.0
        elif t >= table_t[-1]:
            w[p, -1] = 1.0
        else:
            k = int(np.searchsorted(table_t, t)) - 1
            a = (t - table_t[k]) / (table_t[k + 1] - table_t[k])
            w[p, k], w[p, k + 1] = 1.0 - a, a
    return w


def _points(app, min_squeal_s):
    """Speeds of an application's points and its rank."""
    if app["kind"] != "decel" or not math.isfinite(app["speed_to"]):
        return [app["speed_from"]], 1
    k = DECEL_POINTS
    frac = (np.arange(k) + 0.5) / k
    speeds = app["speed_from"] + (app["speed_to"] - app["speed_from"]) * frac
    span = max(app["duration_s"], 1e-9) / k
    return list(speeds), int(min(k, max(1, math.ceil(min_squeal_s / span - 1e-9))))


def build_problem(applications, bank, config, table, free, tolerance_pct):
    """The problem of a list of measured applications.

    Parameters
    ----------
    applications : list of dict
        Each with ``kind`` (drag/decel), ``speed_from``, ``speed_to`` [m/s], ``duration_s``,
        ``pressure_pa``, ``temperature_c`` (NaN: none), ``measured_squeal``,
        ``measured_freq_hz`` (None: none).
    bank : brake_squeal.bank.Bank
    config : brake_squeal.sim.config.NodeConfig
        ``force_per_pascal``, ``min_squeal_s``, the thresholds.
    table : brake_squeal.temperature.TemperatureTable
    free : list of FreeParameter
    tolerance_pct : float
        Mode matching tolerance [%] (frequency errors are clipped to it).

    Returns
    -------
    Problem
    """
    speeds, temps, forces, index, rank = [], [], [], [], []
    for a in applications:
        v, r = _points(a, config.min_squeal_s)
        index.append(list(range(len(speeds), len(speeds) + len(v))))
        speeds += v
        forces += [a["pressure_pa"] * config.force_per_pascal] * len(v)
        t = a.get("temperature_c")
        temps += [math.nan if t is None else float(t)] * len(v)
        rank.append(r)
    width = max(len(i) for i in index)
    idx = np.full((len(index), width), -1, dtype=np.int64)
    for j, i in enumerate(index):
        idx[j, :len(i)] = i
    table_t = np.asarray(table.temperatures_c, dtype=float)
    temps = np.asarray(temps, dtype=float)
    meas = np.array([bool(a["measured_squeal"]) for a in applications])
    freq = np.array([a["measured_freq_hz"] if a["measured_squeal"] and a["measured_freq_hz"]
                     else math.nan for a in applications], dtype=float)
    return Problem(assessment.param_matrix(bank.modes), tuple(bank.names), tuple(free), table_t,
                   np.asarray(table.mu_s, dtype=float), np.asarray(speeds, dtype=float),
                   np.asarray(forces, dtype=float), _interp_weights(temps, table_t),
                   np.isfinite(temps) & (table_t.size > 0), idx, np.asarray(rank, dtype=np.int64),
                   meas, freq, np.ones(meas.size), float(config.thresholds.squeal_on),
                   float(tolerance_pct))


def values_matrix(problem, rows):
    """``rows`` (n, F) of free values as a float array; checks the width."""
    v = np.atleast_2d(np.asarray(rows, dtype=float))
    if v.shape[1] != len(problem.free):
        raise ValueError(f"{v.shape[1]} values per row for {len(problem.free)} free parameters")
    return v


def _rows(problem, values):
    """Parameter matrix (n*M, 14), table values (n, K) and validity (n,) of free values."""
    n, m = values.shape[0], problem.base.shape[0]
    pv = np.tile(problem.base, (n, 1))
    table = np.tile(problem.table_mu, (n, 1))
    valid = np.ones(n, dtype=bool)
    names = problem.mode_names
    for j, f in enumerate(problem.free):
        col = values[:, j]
        for fld, mode, i in f.targets:
            if fld == "mu_s_table":
                table[:, i] = col * problem.table_mu[i] if f.scale else col
                valid &= np.isfinite(table[:, i]) & (table[:, i] >= 0.0)
                continue
            k = None if mode is None else names.index(mode)
            rows = pv if k is None else pv[k::m]
            c = assessment.PARAM_VECTOR_COLUMNS[fld][0] if fld != "theta" else None
            start = (problem.base[:, c] if k is None else problem.base[k, c]) if c is not None \
                else None
            if f.scale and fld == "theta":
                theta0 = np.arctan(problem.base[:, 4] if k is None else problem.base[k, 4])
                x = (np.outer(col, theta0).ravel() if k is None else col * theta0)
            elif f.scale:
                x = np.outer(col, start).ravel() if k is None else col * start
            else:
                x = np.repeat(col, m) if k is None else col
            valid &= assessment.check_values(fld, x).reshape(n, -1).all(axis=1)
            assessment.set_column(rows, fld, x)
    return pv, table, valid


def _grid(problem, values):
    """Growth and frequency (n, M, P) of free values at every operating point, validity (n,)."""
    pv, table, valid = _rows(problem, values)
    n, m = values.shape[0], problem.base.shape[0]
    mu = None
    if problem.table_t.size:
        mu = np.repeat(pv[::m, 8][:, None], problem.speeds.size, axis=1)
        mu[:, problem.has_t] = (table @ problem.weights.T)[:, problem.has_t]
        mu = np.repeat(mu, m, axis=0)
    g, f = assessment.assess_grid(pv, problem.speeds, problem.forces, mu)
    return g.reshape(n, m, -1), f.reshape(n, m, -1), valid


def _per_application(problem, values):
    """Per application (n, A): growth g_j, each mode's frequency (n, M, A) at its least stable
    point, validity (n,)."""
    g, f, valid = _grid(problem, values)
    idx = problem.index
    if idx.shape[1] == 1:                      # drags only: one point each, no order statistic
        i0 = idx[:, 0]
        if not np.array_equal(i0, np.arange(g.shape[2])):
            g, f = g[:, :, i0], f[:, :, i0]
        growth = g[:, 0] if g.shape[1] == 1 else np.fmax.reduce(g, axis=1)
        return growth, f * problem.lc_factor, valid & np.isfinite(growth).all(axis=1)
    pad = idx < 0
    safe = np.where(pad, 0, idx)
    top = np.where(np.isnan(g), -np.inf, g).max(axis=1)                     # (n, P)
    ga = np.where(pad[None], -np.inf, top[:, safe])                         # (n, A, R)
    ga = -np.sort(-ga, axis=2)
    growth = np.take_along_axis(ga, (problem.rank - 1)[None, :, None], axis=2)[:, :, 0]
    gm = np.where(pad[None, None], -np.inf, np.where(np.isnan(g), -np.inf, g)[:, :, safe])
    best = np.argmax(gm, axis=3)                                            # (n, M, A)
    fm = np.take_along_axis(f[:, :, safe], best[..., None], axis=3)[..., 0]
    valid &= np.isfinite(growth).all(axis=1)
    return growth, fm * problem.lc_factor, valid


def _match(problem, fm):
    """Matched mode (n, A) and clipped frequency errors (n, A) [%] (NaN: no measured freq)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        err = 100.0 * (problem.freq_hz[None, None, :] - fm) / fm                    # (n, M, A)
    if err.shape[1] == 1:
        mode, e = np.zeros((err.shape[0], err.shape[2]), dtype=np.int64), err[:, 0, :]
    else:
        a = np.where(np.isfinite(err), np.abs(err), np.inf)
        mode = np.argmin(a, axis=1)
        e = np.take_along_axis(err, mode[:, None, :], axis=1)[:, 0, :]
    tol = problem.tolerance_pct
    has = np.isfinite(problem.freq_hz)
    e = np.clip(e, -tol, tol, out=e if err.shape[1] == 1 else None)
    e[:, has] = np.where(np.isnan(e[:, has]), tol, e[:, has])
    e[:, ~has] = np.nan
    return mode, e


def evaluate_chunk(problem, values):
    """The objective of free-parameter rows: the unit of parallel work (a pure function).

    Parameters
    ----------
    problem : Problem
    values : ndarray, shape (n, F)

    Returns
    -------
    dict of ndarray, shape (n,)
        ``objective`` (J; inf when invalid), ``smooth`` (the margins' sum), ``errors``
        (misclassified applications), ``freq_mean`` (mean frequency error [%]; NaN
        without measured frequencies), ``freq_median_abs``, ``freq_max_abs`` [%],
        ``valid``.
    """
    values = values_matrix(problem, values)
    growth, fm, valid = _per_application(problem, values)
    pred = growth >= problem.squeal_on
    errors = (pred != problem.measured[None]).sum(axis=1)
    z = np.clip((growth - problem.squeal_on) / MARGIN_WIDTH_PER_S, -60.0, 60.0)
    p = 1.0 / (1.0 + np.exp(-np.nan_to_num(z, nan=-60.0)))
    smooth = np.where(problem.measured[None], 1.0 - p, p).sum(axis=1)
    has_f = np.isfinite(problem.freq_hz)
    out = {"errors": np.where(valid, errors, problem.n_apps), "smooth": smooth, "valid": valid}
    if has_f.any():
        _mode, e = _match(problem, fm)
        e = e[:, has_f]
        chi = 0.5 * ((e / FREQ_SCALE_PCT) ** 2).sum(axis=1)
        out.update(freq_mean=e.mean(axis=1), freq_median_abs=np.median(np.abs(e), axis=1),
                   freq_max_abs=np.abs(e).max(axis=1))
    else:
        chi = np.zeros(values.shape[0])
        out.update({k: np.full(values.shape[0], np.nan)
                    for k in ("freq_mean", "freq_median_abs", "freq_max_abs")})
    out["objective"] = np.where(valid, smooth + chi, np.inf)
    return out


def predict(problem, row):
    """Per-application prediction of one parameter set.

    Parameters
    ----------
    problem : Problem
    row : array_like, shape (F,)

    Returns
    -------
    dict of ndarray, shape (A,)
        ``growth`` [1/s], ``squeal`` (bool), ``mode`` (matched mode index), ``freq_hz``
        (the matched mode's predicted frequency, limit-cycle factor applied),
        ``freq_error_pct`` (NaN without a measured frequency), ``mode_freq_hz`` (M, A).
    """
    values = values_matrix(problem, [row])
    growth, fm, _valid = _per_application(problem, values)
    mode, e = _match(problem, fm)                # no measured frequency: the first mode
    f = np.take_along_axis(fm, mode[:, None, :], axis=1)[0, 0]
    return {"growth": growth[0], "squeal": growth[0] >= problem.squeal_on, "mode": mode[0],
            "freq_hz": f, "freq_error_pct": e[0], "mode_freq_hz": fm[0]}


def changes_of(problem, row, bank, table):
    """The parameter file changes of one set of free values.

    Returns
    -------
    dict
        Flat parameter names (``mu_s``, ``modes.<name>.<field>``, ``mu_s_table``: the whole
        list) to values.
    """
    out = {}
    tab = list(table.mu_s)
    for f, x in zip(problem.free, row):
        for fld, mode, i in f.targets:
            if fld == "mu_s_table":
                tab[i] = float(x * table.mu_s[i] if f.scale else x)
                out["mu_s_table"] = tab
                continue
            p = bank.modes[0] if mode is None else bank.mode(mode)
            out[fld if mode is None else f"modes.{mode}.{fld}"] = \
                float(x * getattr(p, fld) if f.scale else x)
    return out

"""Monte-Carlo parameter studies: squeal propensity of a brake whose parameters scatter,
over a grid of operating points.

Owns: the study file (:class:`StudySpec`, :class:`Scatter`, :func:`load_spec`,
:func:`parse_spec`), the sampling (:func:`draw`: per-block random streams, so every
sample is a function of the seed and its index only), the unit of parallel work
(:func:`study_chunk`: samples ``[start, stop)`` assessed at every operating point),
the driver (:func:`run_study`, through a :class:`~brake_squeal.batch.executor.Executor`),
the summary (:func:`summarize`) and the report (:func:`write_report`).
May import: ``analysis``, ``assessment``, ``bank``, ``errors``, ``noise_report`` (its JSON
helper), ``params``, ``plots``, ``signals``, ``transient``, ``validation``, ``sim.config``,
numpy, scipy; no ROS, no MCAP (the executor it runs on is passed in).

The study file::

    samples: 5000
    seed: 1
    parameters:                        # any model parameter; unlisted ones from --params
      mu_s:  {dist: normal, mean: 0.4625, std: 0.02}
      k1:    {dist: uniform, low: 2.30e9, high: 2.43e9}
      theta: {dist: lognormal, median: 0.0018, sigma: 0.2}
      modes.m7nd.k2: {dist: normal, mean: 2.09e9, std: 1.0e7}   # one mode of a bank
    operating_points: {speed: [0.5, 1.0, 2.0, 3.0, 4.0], pressure: [0.5e6, 1.0e6]}
    criterion: linear                  # or transient
    transient: {duration_s: 0.5}       # transient criterion only (optional)

Parameter names are those of a parameter file: with a bank, shared parameters
(``mu_s``, ``mu_k``, ...) scatter every mode together and ``modes.<name>.<field>``
one mode; with a single mode any model parameter. Distributions: ``normal``
(``mean``, ``std`` > 0), ``uniform`` (``low`` < ``high``), ``lognormal``
(``median`` > 0, ``sigma`` > 0: ``median * exp(sigma N(0, 1))``). A sample with a
value outside the parameter's range (e.g. a negative stiffness from a wide
normal) is counted as invalid and left out of every figure.

Operating points: the product of ``speed`` [m/s] and ``pressure`` [Pa] (force =
pressure x the node's ``force_per_pascal``), speed varying slowest.

Criteria
--------
``linear``
    The node's classifier: the steady-sliding linearisation of every mode
    (:func:`brake_squeal.assessment.assess_grid`, batched and compiled); a sample
    squeals at an operating point when a mode's growth rate is above the node's
    ``squeal_on`` (a fresh :class:`~brake_squeal.sim.risk.RiskClassifier`: no
    hysteresis, one assessment). Its growth rate is the largest over the modes.
``transient``
    Every mode simulated from rest for ``duration_s`` (RK4 at the node's 40 steps
    per period); the growth rate is the envelope growth fitted from the run
    (:func:`brake_squeal.analysis.transient_growth_rate`), a run that blows up
    squeals. ~1-3 ms per mode and operating point: slower by ~10^4.

Figures
-------
``propensity_percent``: squealing (sample, operating point) pairs in % of all
valid pairs; per operating point the % of valid samples;
``samples_squealing_percent``: samples that squeal at one operating point at
least. ``sensitivity``: Spearman rank correlation of each scattered parameter
with the sample's worst growth rate (its maximum over the operating points);
per operating point with the growth rate there. ``hopf``: the Hopf point mu0
(:func:`brake_squeal.assessment.hopf_points`) of each mode over the samples.

Determinism: sample ``i`` is drawn from the stream of block ``i // 1024``
(``SeedSequence(seed, spawn_key=(block,))``, parameters in file order), and
every assessment depends on its own sample only, so the results are identical
for any chunking, worker count or cluster.
"""

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from brake_squeal import assessment
from brake_squeal.bank import MODE_FIELDS, Bank
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.noise_report import json_safe
from brake_squeal.params import PARAM_SPECS, yaml_load
from brake_squeal.sim.config import NodeConfig
from brake_squeal.validation import file_number, read_text_file

__all__ = ["StudySpec", "Scatter", "DISTRIBUTIONS", "CRITERIA", "BLOCK_SAMPLES", "MAX_SAMPLES",
           "load_spec", "parse_spec", "draw", "param_rows", "study_chunk", "run_study", "summarize",
           "write_report", "StudyResult"]

#: Distributions and their arguments, in the order they are documented.
DISTRIBUTIONS = {"normal": ("mean", "std"), "uniform": ("low", "high"),
                 "lognormal": ("median", "sigma")}
#: Criteria of a study.
CRITERIA = ("linear", "transient")
#: Samples per random stream (fixed: it makes sample i independent of the chunking).
BLOCK_SAMPLES = 1024
#: Upper bound on ``samples``.
MAX_SAMPLES = 100_000_000
#: Upper bound on the operating points.
MAX_OPERATING_POINTS = 10_000
#: Longest run of the transient criterion [s] (one run holds up to ~1.5 MB per simulated s).
MAX_TRANSIENT_S = 10.0
#: Histogram bins of the Hopf point.
HOPF_BINS = 40
_TOP_KEYS = ("samples", "seed", "parameters", "operating_points", "criterion", "transient",
             "name", "description")
_TRANSIENT_KEYS = {"duration_s": 0.5}
_TRANSIENT_BATCH = 16
_SCATTERABLE = tuple(k for k in assessment.SCATTER_FIELDS)


@dataclass(frozen=True)
class Scatter:
    """One scattered parameter.

    Attributes
    ----------
    name : str
        As written in the file (``mu_s``, ``modes.m7nd.k1``).
    field : str
        The model parameter.
    mode : str or None
        The one mode it belongs to (None: every mode).
    dist : str
        One of :data:`DISTRIBUTIONS`.
    args : tuple of float
        The distribution's arguments in :data:`DISTRIBUTIONS` order (SI units of the parameter).
    """

    name: str
    field: str
    mode: object
    dist: str
    args: tuple

    def sample(self, rng, n):
        """``n`` values drawn from ``rng`` (numpy Generator)."""
        a, b = self.args
        if self.dist == "normal":
            return rng.normal(a, b, n)
        if self.dist == "uniform":
            return rng.uniform(a, b, n)
        return a * np.exp(b * rng.standard_normal(n))

    def describe(self):
        """dict: ``{"dist", <args>...}`` as in the file."""
        return {"dist": self.dist, **dict(zip(DISTRIBUTIONS[self.dist], self.args))}


@dataclass(frozen=True)
class StudySpec:
    """A checked study file (see the module docstring).

    Attributes
    ----------
    samples : int
    seed : int
    parameters : tuple of Scatter
    speeds : tuple of float
        [m/s].
    pressures : tuple of float
        [Pa].
    criterion : str
    duration_s : float
        Simulated time per run of the transient criterion [s].
    name, source : str
    """

    samples: int
    seed: int
    parameters: tuple
    speeds: tuple
    pressures: tuple
    criterion: str = "linear"
    duration_s: float = 0.5
    name: str = "study"
    source: str = ""

    @property
    def operating_points(self):
        """list of (speed [m/s], pressure [Pa]): speed slowest."""
        return [(v, p) for v in self.speeds for p in self.pressures]

    @property
    def names(self):
        """tuple of str: the scattered parameters' names, in file order."""
        return tuple(s.name for s in self.parameters)


# --------------------------------------------------------------------------- the file
def _err(where, key, message):
    return ParameterError(f"{where}: {key}: {message}")


def _number(where, key, x):
    return file_number(f"{where}: {key}", x)


def _whole(where, key, x, low, high):
    v = _number(where, key, x)
    if v != int(v) or not low <= v <= high:
        raise _err(where, key, f"must be a whole number in [{low}, {high:.0f}], got {x!r}")
    return int(v)


def _target(where, key, bank):
    """(field, mode) of parameter name ``key`` for ``bank``."""
    if key.startswith("modes."):
        parts = key.split(".")
        if len(parts) != 3:
            raise _err(where, f"parameters.{key}", "expected modes.<name>.<field>")
        _, mode, fld = parts
        if mode not in bank.names:
            raise _err(where, f"parameters.{key}",
                       f"no mode {mode!r} in the bank ({', '.join(bank.names)})")
        if fld not in MODE_FIELDS:
            raise _err(where, f"parameters.{key}", f"{fld!r} is not a mode field "
                       f"({', '.join(MODE_FIELDS)})")
        return fld, mode
    if key == "F_brake":
        raise _err(where, f"parameters.{key}", "the brake force comes from the operating "
                   "points' pressure (scatter force_per_pascal in the node file instead)")
    if key not in _SCATTERABLE:
        known = ", ".join(k for k in PARAM_SPECS if k in _SCATTERABLE)
        raise _err(where, f"parameters.{key}", f"unknown model parameter (one of {known}, "
                   f"or modes.<name>.<field> of a bank)")
    if key in MODE_FIELDS and not bank.single:
        raise _err(where, f"parameters.{key}", f"belongs to each mode of the bank: write "
                   f"modes.<name>.{key} ({', '.join(bank.names)})")
    return key, None


def _scatter(where, key, raw, bank):
    fld, mode = _target(where, key, bank)
    name = f"parameters.{key}"
    if not isinstance(raw, dict):
        raise _err(where, name, f"must be a mapping with dist: and its arguments, got {raw!r}")
    dist = raw.get("dist")
    if dist not in DISTRIBUTIONS:
        raise _err(where, f"{name}.dist", f"unknown distribution {dist!r} (one of "
                   f"{', '.join(DISTRIBUTIONS)})")
    want = DISTRIBUTIONS[dist]
    extra = sorted(set(raw) - set(want) - {"dist"})
    if extra:
        raise _err(where, f"{name}.{extra[0]}", f"not an argument of {dist} ({', '.join(want)})")
    missing = [a for a in want if a not in raw]
    if missing:
        raise _err(where, f"{name}.{missing[0]}", f"missing (a {dist} distribution needs "
                   f"{' and '.join(want)})")
    a, b = (_number(where, f"{name}.{k}", raw[k]) for k in want)
    if dist == "normal" and not b > 0.0:
        raise _err(where, f"{name}.std", f"must be > 0, got {b:g}")
    if dist == "uniform" and not a < b:
        raise _err(where, f"{name}.high", f"must be > low ({a:g}), got {b:g}")
    if dist == "lognormal":
        if not a > 0.0:
            raise _err(where, f"{name}.median", f"must be > 0, got {a:g}")
        if not b > 0.0:
            raise _err(where, f"{name}.sigma", f"must be > 0, got {b:g}")
    return Scatter(str(key), fld, mode, dist, (a, b))


def _list(where, key, raw, low, high, unit):
    items = raw if isinstance(raw, (list, tuple)) else [raw]
    if raw is None or not items:
        raise _err(where, key, "is empty: give at least one value")
    out = []
    for x in items:
        v = _number(where, key, x)
        if not low <= v <= high:
            raise _err(where, key, f"{v:g} {unit} is out of range [{low:g}, {high:g}]")
        out.append(v)
    return tuple(out)


def parse_spec(doc, bank, config=None, where="study", name=None, source=""):
    """Check a parsed study file against the bank it scatters.

    Parameters
    ----------
    doc : mapping
        The YAML document.
    bank : Bank or ModelParams
        The nominal parameters (``--params``).
    config : NodeConfig, optional
        The node's limits (``max_sliding_speed``, ``max_pressure``).
    where : str
        File name for the messages.

    Returns
    -------
    StudySpec

    Raises
    ------
    ParameterError
        One line naming the file and the key (``parameters.mu_s.std``,
        ``operating_points.speed``, ...).
    """
    bank = Bank.of(bank)
    config = NodeConfig() if config is None else config
    if not isinstance(doc, dict):
        raise ParameterError(f"{where}: expected a mapping with samples:, parameters:, "
                             f"operating_points:")
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    if unknown:
        raise _err(where, unknown[0], f"unknown key (one of {', '.join(_TOP_KEYS)})")
    for key in ("samples", "parameters", "operating_points"):
        if key not in doc:
            raise _err(where, key, "missing")
    samples = _whole(where, "samples", doc["samples"], 1, MAX_SAMPLES)
    seed = _whole(where, "seed", doc.get("seed", 0), 0, 2 ** 63 - 1)
    raw = doc["parameters"]
    if not isinstance(raw, dict) or not raw:
        raise _err(where, "parameters", "must be a non-empty mapping of parameter: {dist: ...}")
    params = tuple(_scatter(where, str(k), v, bank) for k, v in raw.items())
    ops = doc["operating_points"]
    if not isinstance(ops, dict):
        raise _err(where, "operating_points", "must be a mapping with speed: and pressure:")
    extra = sorted(set(ops) - {"speed", "pressure"})
    if extra:
        raise _err(where, f"operating_points.{extra[0]}", "unknown key (speed, pressure)")
    for key in ("speed", "pressure"):
        if key not in ops:
            raise _err(where, f"operating_points.{key}", "missing")
    speeds = _list(where, "operating_points.speed", ops["speed"], -config.max_sliding_speed,
                   config.max_sliding_speed, "m/s")
    pressures = _list(where, "operating_points.pressure", ops["pressure"], 0.0,
                      config.max_pressure, "Pa")
    if len(speeds) * len(pressures) > MAX_OPERATING_POINTS:
        raise _err(where, "operating_points", f"{len(speeds) * len(pressures)} points: at most "
                   f"{MAX_OPERATING_POINTS}")
    criterion = doc.get("criterion", "linear")
    if criterion not in CRITERIA:
        raise _err(where, "criterion", f"must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    tr = doc.get("transient") or {}
    if not isinstance(tr, dict):
        raise _err(where, "transient", "must be a mapping (duration_s:)")
    bad = sorted(set(tr) - set(_TRANSIENT_KEYS))
    if bad:
        raise _err(where, f"transient.{bad[0]}", f"unknown key ({', '.join(_TRANSIENT_KEYS)})")
    duration = _number(where, "transient.duration_s", tr.get("duration_s", 0.5))
    if not 0.05 <= duration <= MAX_TRANSIENT_S:
        raise _err(where, "transient.duration_s",
                   f"must be in [0.05, {MAX_TRANSIENT_S:g}] s, got {duration:g}")
    title = doc.get("name", name or "study")
    return StudySpec(samples, seed, params, speeds, pressures, criterion, duration,
                     str(title), str(source))


def load_spec(path, bank, config=None):
    """Read and check a study file (see :func:`parse_spec`).

    Raises
    ------
    ParameterFileError
        Missing or unreadable file, malformed YAML.
    ParameterError
        Invalid content (one line naming the key).
    """
    path = Path(path)
    doc = yaml_load(read_text_file(path, "study file"), str(path))
    return parse_spec(doc, bank, config, where=str(path), name=path.stem, source=str(path))


# --------------------------------------------------------------------------- sampling
def draw(spec, start, stop):
    """The scattered values of samples ``[start, stop)``.

    Sample ``i`` comes from the stream of block ``i // BLOCK_SAMPLES``: each block
    draws all its samples, parameter after parameter in file order, from
    ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(block,)))``.

    Returns
    -------
    ndarray, shape (stop - start, n_parameters)
        SI units of each parameter.
    """
    out = np.empty((stop - start, len(spec.parameters)))
    b0, b1 = start // BLOCK_SAMPLES, (stop - 1) // BLOCK_SAMPLES if stop > start else -1
    for b in range(b0, b1 + 1):
        lo, hi = b * BLOCK_SAMPLES, min((b + 1) * BLOCK_SAMPLES, spec.samples)
        rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(b,)))
        vals = np.stack([s.sample(rng, hi - lo) for s in spec.parameters], axis=1)
        a, z = max(lo, start), min(hi, stop)
        out[a - start:z - start] = vals[a - lo:z - lo]
    return out


def param_rows(spec, bank, values):
    """The samples' parameter matrix and which samples are valid.

    Parameters
    ----------
    spec : StudySpec
    bank : Bank
    values : ndarray, shape (n, n_parameters)
        From :func:`draw`.

    Returns
    -------
    pv : ndarray, shape (n * n_modes, 14)
        Sample-major (the rows of sample i are ``i * n_modes ... + n_modes - 1``).
    valid : ndarray of bool, shape (n,)
        Every value in its parameter's range.
    """
    n, m = values.shape[0], bank.n_modes
    base = assessment.param_matrix(bank.modes)
    pv = np.tile(base, (n, 1))
    valid = np.ones(n, dtype=bool)
    for j, s in enumerate(spec.parameters):
        col = values[:, j]
        valid &= assessment.check_values(s.field, col)
        if s.mode is None:
            assessment.set_column(pv, s.field, np.repeat(col, m))
        else:
            k = bank.names.index(s.mode)
            assessment.set_column(pv[k::m], s.field, col)      # a view: set in place
    return pv, valid


# --------------------------------------------------------------------------- the chunk
def study_chunk(spec, bank, config, span):
    """Assess samples ``span = (start, stop)`` at every operating point: the unit of work.

    A pure function of its arguments (picklable, importable: a Dask worker runs it).

    Parameters
    ----------
    spec : StudySpec
    bank : Bank
        Nominal parameters.
    config : NodeConfig
        ``squeal_on`` threshold, ``force_per_pascal``, ``steps_per_period``.
    span : (int, int)

    Returns
    -------
    dict of ndarray
        ``values`` (n, n_par), ``valid`` (n,), ``growth`` (n, P) [1/s] (the largest
        over the modes; NaN for invalid samples), ``squeal`` (n, P), ``mode_squeal``
        (n, M, P), ``freq_hz`` (n, P) [Hz] (of the most unstable mode), ``hopf_mu``
        (n, M) [-] (NaN: none or invalid).
    """
    start, stop = (int(x) for x in span)
    bank = Bank.of(bank)
    values = draw(spec, start, stop)
    pv, valid = param_rows(spec, bank, values)
    n, m = values.shape[0], bank.n_modes
    ops = spec.operating_points
    speeds = np.array([v for v, _ in ops])
    forces = np.array([p * config.force_per_pascal for _, p in ops])
    if spec.criterion == "linear":
        g, f = assessment.assess_grid(pv, speeds, forces)
    else:
        g, f = _transient_grid(spec, bank, config, values, valid, speeds, forces)
    g = g.reshape(n, m, -1)
    f = f.reshape(n, m, -1)
    g[~valid] = np.nan
    mode_squeal = g > config.thresholds.squeal_on       # NaN compares False: not squeal
    with np.errstate(invalid="ignore"):
        top = np.argmax(np.where(np.isnan(g), -np.inf, g), axis=1)       # (n, P)
    growth = np.take_along_axis(g, top[:, None, :], axis=1)[:, 0, :]
    freq = np.take_along_axis(f, top[:, None, :], axis=1)[:, 0, :]
    hopf = assessment.hopf_points(pv).reshape(n, m)
    hopf[~valid] = np.nan
    return {"values": values, "valid": valid, "growth": growth, "squeal": mode_squeal.any(axis=1),
            "mode_squeal": mode_squeal, "freq_hz": freq, "hopf_mu": hopf}


def _transient_grid(spec, bank, config, values, valid, speeds, forces):
    """(growth, freq) (n * M, P) of the transient criterion: every valid (sample, mode) run
    from rest at every operating point, in ensemble batches."""
    from brake_squeal import analysis, signals, transient
    n, m, n_ops = values.shape[0], bank.n_modes, speeds.size
    g = np.full((n * m, n_ops), np.nan)
    f = np.full((n * m, n_ops), np.nan)
    members = []
    for i in np.flatnonzero(valid):
        changes = [{} for _ in range(m)]
        for j, s in enumerate(spec.parameters):
            for k in (range(m) if s.mode is None else [bank.names.index(s.mode)]):
                changes[k][s.field] = float(values[i, j])
        for k in range(m):
            p = bank.modes[k].replace(**changes[k]) if changes[k] else bank.modes[k]
            hopf = assessment.hopf_point(p)             # once per parameter set, not per point
            for o in range(n_ops):
                members.append((i * m + k, o, p, hopf))
    th = config.thresholds.squeal_on
    for b in range(0, len(members), _TRANSIENT_BATCH):
        batch = members[b:b + _TRANSIENT_BATCH]
        plist = [p for _, _, p, _ in batch]
        vs = np.array([speeds[o] for _, o, _, _ in batch])
        fs = np.array([forces[o] for _, o, _, _ in batch])
        runs = transient.simulate_ensemble(plist, vs, fs, spec.duration_s,
                                           steps_per_period=config.steps_per_period,
                                           decimation=4)
        for (row, o, p, hopf), r, v, F in zip(batch, runs, vs, fs):
            if r.t.size < 10:
                continue
            op = assessment.operating_point(p, float(v), float(F), hopf)
            rate = analysis.transient_growth_rate(p, r, op)
            if r.diverged:
                rate = max(rate, th * 10.0) if math.isfinite(rate) else th * 10.0
            g[row, o] = rate
            tail = r.t >= r.t[-1] - min(0.1, 0.5 * spec.duration_s)
            try:
                f[row, o] = signals.dominant_frequency_hz(r.states[tail, 3], 1.0 / r.sample_dt)
            except (ValueError, DivergenceError):
                f[row, o] = math.nan
    return g, f


# --------------------------------------------------------------------------- the driver
@dataclass
class StudyResult:
    """All samples of a study, in sample order (the concatenated :func:`study_chunk` outputs).

    Attributes
    ----------
    spec : StudySpec
    bank : Bank
    config : NodeConfig
    arrays : dict of ndarray
        As :func:`study_chunk`, over all samples.
    wall_s : float
        Wall time of the study (without starting the cluster) [s].
    engine : dict
        :meth:`Executor.describe <brake_squeal.batch.executor.Executor.describe>`.
    chunks : int
    """

    spec: StudySpec
    bank: Bank
    config: NodeConfig
    arrays: dict
    wall_s: float
    engine: dict = field(default_factory=dict)
    chunks: int = 0


def default_chunk_samples(spec, workers):
    """Samples per task: a few tasks per worker, but enough work in each to pay its overhead.

    Linear: >= 2048 samples per task (~20,000 assessments); transient: ~8 tasks
    per worker, at most 64 samples (progress granularity).
    """
    per_worker = -(-spec.samples // max(1, workers))
    if spec.criterion == "linear":
        return int(max(2048, -(-per_worker // 4)))
    return int(max(1, min(64, -(-per_worker // 8))))


def run_study(spec, bank, config, executor, chunk_samples=None, on_progress=None):
    """Run a study through an executor.

    Parameters
    ----------
    spec : StudySpec
    bank : Bank or ModelParams
    config : NodeConfig or None
    executor : Executor
        From :func:`brake_squeal.batch.executor.open_executor`.
    chunk_samples : int, optional
        Samples per task (default :func:`default_chunk_samples`); the results do not depend on it.
    on_progress : callable, optional
        ``on_progress(samples_done)``.

    Returns
    -------
    StudyResult
    """
    bank = Bank.of(bank)
    config = NodeConfig() if config is None else config
    size = default_chunk_samples(spec, executor.workers) if chunk_samples is None \
        else int(chunk_samples)
    if size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {size}")
    spans = [(a, min(a + size, spec.samples)) for a in range(0, spec.samples, size)]
    done = [0]

    def progress(i, _result):
        done[0] += spans[i][1] - spans[i][0]
        if on_progress:
            on_progress(done[0])

    t0 = time.perf_counter()
    parts = executor.map(study_chunk, (spec, bank, config), spans, on_progress=progress)
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return StudyResult(spec, bank, config, arrays, time.perf_counter() - t0, executor.describe(),
                       len(spans))


# --------------------------------------------------------------------------- the summary
def _spearman(x, y):
    """Spearman rank correlation (average ranks for ties); None if undefined."""
    from scipy.stats import rankdata
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return None
    rx, ry = rankdata(x[ok]), rankdata(y[ok])
    sx, sy = rx.std(), ry.std()
    if sx == 0.0 or sy == 0.0:
        return None
    return float(np.mean((rx - rx.mean()) * (ry - ry.mean())) / (sx * sy))


def _stats(x):
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"count": 0}
    q = np.quantile(x, [0.05, 0.5, 0.95])
    return {"count": int(x.size), "mean": float(x.mean()), "std": float(x.std()),
            "min": float(x.min()), "p05": float(q[0]), "p50": float(q[1]), "p95": float(q[2]),
            "max": float(x.max())}


def summarize(result):
    """The study's figures (the ``--json`` document without the report paths).

    Returns
    -------
    dict
        ``samples``, ``valid_samples``, ``invalid_samples``, ``propensity_percent``,
        ``samples_squealing_percent``, ``by_operating_point`` (``speed``,
        ``pressure``, ``force``, ``percent``, ``squealing``, ``growth`` stats,
        ``sensitivity``, per-mode ``modes`` %), ``sensitivity``, ``hopf`` (per mode:
        stats, ``bins``, ``counts``, ``none``), ``parameters``, ``criterion``,
        ``thresholds``, ``engine``, ``wall_s``, ``assessments``, ``assessments_per_s``.
    """
    spec, bank, a = result.spec, result.bank, result.arrays
    valid = a["valid"]
    nv = int(valid.sum())
    sq = a["squeal"][valid]
    growth = a["growth"][valid]
    values = a["values"][valid]
    worst = np.max(np.where(np.isnan(growth), -np.inf, growth), axis=1) if nv else np.zeros(0)
    worst[~np.isfinite(worst)] = np.nan
    ops = []
    for o, (v, p) in enumerate(spec.operating_points):
        count = int(sq[:, o].sum())
        ops.append({
            "speed": v, "pressure": p, "force": p * result.config.force_per_pascal,
            "percent": 100.0 * count / nv if nv else None, "squealing": count,
            "growth": _stats(growth[:, o]),
            "sensitivity": {s.name: _spearman(values[:, j], growth[:, o])
                            for j, s in enumerate(spec.parameters)},
            "modes": {name: (100.0 * float(a["mode_squeal"][valid][:, k, o].mean()) if nv else None)
                      for k, name in enumerate(bank.names)}})
    hopf = {}
    for k, name in enumerate(bank.names):
        h = a["hopf_mu"][valid][:, k]
        fin = h[np.isfinite(h)]
        if not fin.size:
            counts, edges = np.zeros(0, dtype=int), np.zeros(0)
        elif fin.min() == fin.max():           # not scattered: one degenerate bin
            counts, edges = np.array([fin.size]), np.array([fin[0], fin[0]])
        else:
            counts, edges = np.histogram(fin, bins=HOPF_BINS)
        hopf[name] = {**_stats(h), "none": int(nv - fin.size), "bins": edges.tolist(),
                      "counts": counts.tolist()}
    n_assess = spec.samples * len(ops) * bank.n_modes
    th = result.config.thresholds
    return {
        "name": spec.name, "study_file": spec.source, "samples": spec.samples, "seed": spec.seed,
        "valid_samples": nv, "invalid_samples": int(spec.samples - nv),
        "criterion": spec.criterion,
        "propensity_percent": 100.0 * float(sq.mean()) if nv else None,
        "samples_squealing_percent": 100.0 * float(sq.any(axis=1).mean()) if nv else None,
        "by_operating_point": ops,
        "sensitivity": {s.name: _spearman(values[:, j], worst) for j, s in enumerate(spec.parameters)},
        "hopf": hopf,
        "parameters": {s.name: s.describe() for s in spec.parameters},
        "modes": list(bank.names),
        "thresholds": {"squeal_on": th.squeal_on},
        "transient_duration_s": spec.duration_s if spec.criterion == "transient" else None,
        "engine": dict(result.engine), "chunks": result.chunks,
        "wall_s": result.wall_s, "assessments": n_assess,
        "assessments_per_s": n_assess / result.wall_s if result.wall_s > 0 else None}


# --------------------------------------------------------------------------- the report
def write_report(out_dir, summary, result):
    """Write ``study.json``, ``samples.csv`` and the plots into ``out_dir``.

    ``samples.csv``: one row per sample (index, valid, the scattered values, the
    worst growth rate [1/s], the number of operating points where it squeals,
    each mode's Hopf point). Plots: propensity versus speed per pressure, the
    sensitivities, the Hopf-point histogram, growth rate versus the most
    influential parameter.

    Returns
    -------
    list of Path
    """
    from brake_squeal import plots
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "study.json"]
    paths[0].write_text(json.dumps(json_safe(summary), indent=1, allow_nan=False) + "\n")
    a, spec, bank = result.arrays, result.spec, result.bank
    g = np.where(np.isnan(a["growth"]), -np.inf, a["growth"]).max(axis=1)
    path = out / "samples.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sample", "valid", *spec.names, "worst_growth_per_s", "squealing_points",
                    *[f"hopf_mu_{n}" for n in bank.names]])
        for i in range(spec.samples):
            w.writerow([i, int(a["valid"][i]), *(f"{x:.10g}" for x in a["values"][i]),
                        f"{g[i]:.6g}" if np.isfinite(g[i]) else "",
                        int(a["squeal"][i].sum()),
                        *(f"{x:.10g}" if np.isfinite(x) else "" for x in a["hopf_mu"][i])])
    paths.append(path)
    paths.append(plots.plot_study_propensity(summary, out / "propensity.png"))
    paths.append(plots.plot_study_sensitivity(summary, out / "sensitivity.png"))
    paths.append(plots.plot_study_hopf(summary, out / "hopf_histogram.png"))
    sens = {k: v for k, v in summary["sensitivity"].items() if v is not None}
    if sens:
        name = max(sens, key=lambda k: abs(sens[k]))
        j = spec.names.index(name)
        unit = PARAM_SPECS[spec.parameters[j].field].unit
        label = f"{name} [{unit}]" if unit and unit != "-" else name
        paths.append(plots.plot_study_scatter(a["values"][:, j], g, a["valid"], label,
                                              summary["thresholds"]["squeal_on"],
                                              out / "growth_scatter.png"))
    return paths

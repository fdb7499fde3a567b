"""Finite-element CEA exports: reading a friction sweep and fitting a bank of minimal models.

Owns: the FE CEA CSV format (:func:`read_fe_csv`, :class:`ModeData`), the rule
that turns an FE mode id into a bank mode name (:func:`mode_name`), the
three-target form of a mode (:func:`is_three_target_form`), the per-mode fit with
its skip criterion (:func:`fit_mode`) and the whole run (:func:`fit_fe_modes`,
:class:`FEFitReport`: the fitted :class:`~brake_squeal.bank.Bank`, its JSON and
the bank file's header). The curve fit itself is
:func:`brake_squeal.fitting.fit_curve`.
May import: ``fitting``, ``model``, ``bank``, ``params``, ``errors``, numpy;
no sim, bag, ros or cli module, no ROS, no MCAP.

The CSV
-------
A header row, then one row per eigenvalue::

    mode,mu,freq_hz,real_part
    12,0.00,4010.31,0.0
    12,0.00,4093.77,0.0
    12,0.02,4011.02,-0.3
    ...

``mode`` (a name or an FE mode number), ``mu`` [-] (friction coefficient,
>= 0), ``freq_hz`` [Hz] (>= 0) and ``real_part`` [1/s] (Re(lambda): > 0 is
unstable); header names are matched case-insensitively, other columns are
ignored (except an optional ``source`` column: its distinct values per mode are
quoted in the bank file's header, e.g. to say that data is synthetic), rows may
come in any order. Per (mode, mu) one or two rows: both
branches of the coupled pair, or only the unstable / relevant one. A mode needs
at least three distinct mu. Errors name the file, the row (the header is row 1,
as an editor or a spreadsheet counts) and the column.

Mode names
----------
Names become ROS parameter groups ``modes.<name>`` (:func:`brake_squeal.bank.check_mode_name`:
letters, digits, ``_``, starting with a letter). A valid name is kept; an FE mode
number ``12`` (or ``12.0``) becomes ``mode_12``; anything else has each run of
other characters replaced by ``_`` and gets ``mode_`` in front if it does not
start with a letter (``7-ND`` -> ``mode_7_ND``). Two ids giving one name are an error.

The three-target form
---------------------
A mode of exactly three rows (three mu, one row each) whose real parts, in mu
order, are ``<= 0``, ``== 0`` and ``> 0`` is read as the paper's three targets
and fitted by :func:`brake_squeal.fitting.fit_direct` alone: the Hopf point mu0 is
the mu of the middle row, the coalescence frequency its ``freq_hz``, the
real-part target the last row's real part at its mu (where the achieved real
part is reported too, ``mu_re``). The first row only marks
the stable side; the frequencies of the first and last rows are not used (a
2-DoF model cannot follow the frequency drift of an FE mode after
coalescence). Every other mode is fitted as a curve (:func:`brake_squeal.fitting.fit_curve`).

Skip criterion
--------------
A mode is skipped (listed with its reason, never silently dropped) when its data
has no positive real part (above :data:`brake_squeal.fitting.STABLE_TOL` omega) or
is unstable already at mu = 0, when the fit does not converge (the direct fit of a
three-target mode, or the least squares running out of evaluations; a curve fit
whose direct start fails starts from the scaled guess instead), when the fitted
model has no Hopf point, or when it "cannot reach" its data: the RMS residual of
either curve exceeds :data:`RMS_LIMIT` (10 %) of that curve's data range (the
scales of :func:`brake_squeal.fitting.curve_scales`). Curves a 2-DoF pair cannot
produce (a frequency ramp across the sweep, diverging frequencies, noise) land at
17-36 %, realistic FE-like curves with a frequency drift after coalescence at < 7 %.
"""

import csv
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from brake_squeal import fitting, model
from brake_squeal.bank import MODE_FIELDS, Bank, check_mode_name
from brake_squeal.errors import ConvergenceError, ParameterError, ParameterFileError
from brake_squeal.params import ModelParams

__all__ = ["COLUMNS", "RMS_LIMIT", "ModeData", "ModeFit", "ModeSkip", "FEFitReport",
           "mode_name", "read_fe_csv", "write_fe_csv", "model_rows", "select_modes",
           "is_three_target_form", "fit_mode", "fit_fe_modes"]

#: Required columns of the CSV, in the order documented.
COLUMNS = ("mode", "mu", "freq_hz", "real_part")
#: "Cannot reach": RMS residual of a curve above this fraction of its data range [-].
RMS_LIMIT = 0.10
#: Units of the numeric columns (for messages and docs).
_UNITS = {"mu": "-", "freq_hz": "Hz", "real_part": "1/s"}
_OTHER = re.compile(r"[^A-Za-z0-9_]+")


def mode_name(raw):
    """Bank mode name of the FE mode id ``raw`` (see the module docstring).

    Parameters
    ----------
    raw : str
        The ``mode`` cell as written.

    Returns
    -------
    str
        A valid mode name: ``12`` -> ``mode_12``, ``7-ND`` -> ``mode_7_ND``, ``m7nd`` -> ``m7nd``.

    Raises
    ------
    ParameterError
        Empty id.
    """
    text = str(raw).strip()
    if not text:
        raise ParameterError("mode id is empty")
    try:
        number = float(text)
    except ValueError:
        number = None
    if number is not None and math.isfinite(number) and number == int(number):
        return check_mode_name(f"mode_{int(number)}")
    name = _OTHER.sub("_", text).strip("_") or "x"
    if not name[0].isalpha():
        name = f"mode_{name}"
    return check_mode_name(name)


@dataclass(frozen=True)
class ModeData:
    """The rows of one FE mode (pair) of a CEA export.

    Attributes
    ----------
    name : str
        Bank mode name (:func:`mode_name`).
    label : str
        The id as written in the file.
    mu : ndarray, shape (n,)
        Friction coefficients [-], sorted (ties keep file order).
    freq_hz : ndarray, shape (n,)
        Frequencies [Hz].
    real_part : ndarray, shape (n,)
        Re(lambda) [1/s].
    rows : ndarray of int, shape (n,)
        Row number of each value in the file (header = row 1).
    source : str
        The file.
    notes : tuple of str
        Distinct values of the optional ``source`` column for this mode, in file order.
    """

    name: str
    label: str
    mu: np.ndarray
    freq_hz: np.ndarray
    real_part: np.ndarray
    rows: np.ndarray
    source: str = ""
    notes: tuple = ()

    @property
    def n_rows(self):
        """int: number of rows."""
        return int(self.mu.size)

    @property
    def n_mu(self):
        """int: number of distinct mu."""
        return int(np.unique(self.mu).size)


def _where(path, row, column):
    return f"{path}: row {row}, column '{column}'"


def _number(path, row, column, text):
    try:
        x = float(text)
    except ValueError:
        shown = text if text.strip() else "(empty)"
        raise ParameterError(f"{_where(path, row, column)}: not a number: {shown!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{_where(path, row, column)}: not finite: {text.strip()!r}")
    if column == "mu" and x < 0.0:
        raise ParameterError(f"{_where(path, row, column)}: friction coefficient must be >= 0, got {x:g}")
    if column == "freq_hz" and x < 0.0:
        raise ParameterError(f"{_where(path, row, column)}: negative frequency {x:g} Hz "
                             f"(give |Im(lambda)| / 2 pi)")
    return x


def read_fe_csv(path):
    """Read and check a CEA friction-sweep export (format: module docstring).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    list of ModeData
        In order of first appearance in the file.

    Raises
    ------
    ParameterFileError
        Missing or unreadable file.
    ParameterError
        One line naming file, row and column: missing column, empty, non-numeric
        or non-finite value, negative mu or frequency, more than two rows for one
        (mode, mu), fewer than three distinct mu for a mode, two ids giving one
        mode name, no data rows.
    """
    path = Path(path)
    reader, index, i_note = _open_csv(path)
    modes = {}                                      # name -> dict(label, rows, values)
    labels = {}
    seen = {}                                       # (name, mu) -> count
    for cells in reader:
        row = reader.line_num
        if not any(c.strip() for c in cells):
            continue
        values, label = _row_values(path, row, cells, index)
        name = values["mode"]
        other = labels.setdefault(name, label)
        if other != label:
            raise ParameterError(f"{_where(path, row, 'mode')}: ids {other!r} and {label!r} both "
                                 f"become mode name {name!r}")
        key = (name, values["mu"])
        seen[key] = seen.get(key, 0) + 1
        if seen[key] > 2:
            raise ParameterError(f"{_where(path, row, 'mu')}: a third row for mode {label} at "
                                 f"mu = {values['mu']:g} (at most two: the branches of the pair)")
        m = modes.setdefault(name, {"label": label, "rows": [], "mu": [], "freq_hz": [], "real_part": [],
                                    "notes": []})
        m["rows"].append(row)
        note = cells[i_note].strip() if i_note is not None and i_note < len(cells) else ""
        if note and note not in m["notes"]:
            m["notes"].append(note)
        for col in ("mu", "freq_hz", "real_part"):
            m[col].append(values[col])
    if not modes:
        raise ParameterError(f"{path}: row 2: no data rows after the header")
    return [_mode_data(path, name, m) for name, m in modes.items()]


def _open_csv(path):
    """(csv reader after the header, column index of each of COLUMNS, index of ``source`` or
    None) of the export at ``path``; raises as :func:`read_fe_csv`."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ParameterFileError(f"FE CEA file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterFileError(f"cannot read FE CEA file {path}: {exc}") from None
    reader = csv.reader(text.splitlines())
    try:
        header = next(reader)
    except StopIteration:
        raise ParameterError(f"{path}: row 1: empty file (expected a header with "
                             f"{', '.join(COLUMNS)})") from None
    names = [h.strip().lower() for h in header]
    index = {}
    for col in COLUMNS:
        if col not in names:
            raise ParameterError(f"{_where(path, 1, col)}: missing from the header "
                                 f"(found: {', '.join(h.strip() for h in header) or 'nothing'})")
        index[col] = names.index(col)
    return reader, index, (names.index("source") if "source" in names else None)


def _row_values(path, row, cells, index):
    """({column: the mode name or a number} of one data row, the row's mode id as written)."""
    values, label = {}, None
    for col in COLUMNS:
        i = index[col]
        cell = cells[i] if i < len(cells) else ""
        if col == "mode":
            if not cell.strip():
                raise ParameterError(f"{_where(path, row, col)}: empty mode id")
            label = cell.strip()
            try:
                values[col] = mode_name(label)
            except ParameterError as exc:
                raise ParameterError(f"{_where(path, row, col)}: {exc}") from None
        else:
            values[col] = _number(path, row, col, cell)
    return values, label


def _mode_data(path, name, m):
    """The ModeData of one mode's collected rows ``m``, sorted by mu (>= 3 distinct mu)."""
    mu = np.array(m["mu"])
    distinct = np.unique(mu)
    if distinct.size < 3:
        rows = ", ".join(str(r) for r in m["rows"][:6]) + (", ..." if len(m["rows"]) > 6 else "")
        raise ParameterError(f"{path}: row {m['rows'][0]}, column 'mu': mode {m['label']} has "
                             f"{distinct.size} distinct mu ({', '.join(f'{x:g}' for x in distinct)}; "
                             f"rows {rows}); a curve needs >= 3")
    order = np.argsort(mu, kind="stable")
    return ModeData(name=name, label=m["label"], mu=mu[order],
                    freq_hz=np.array(m["freq_hz"])[order],
                    real_part=np.array(m["real_part"])[order],
                    rows=np.array(m["rows"])[order], source=str(path),
                    notes=tuple(m["notes"]))

def select_modes(modes, wanted):
    """The modes named in ``wanted`` (bank names or ids as written), in that order.

    Parameters
    ----------
    modes : sequence of ModeData
    wanted : sequence of str or None
        None: all modes.

    Returns
    -------
    list of ModeData

    Raises
    ------
    ParameterError
        A name matching no mode, or one mode named twice.
    """
    if wanted is None:
        return list(modes)
    out = []
    for w in wanted:
        w = str(w).strip()
        hit = [m for m in modes if w in (m.name, m.label)]
        if not hit:
            raise ParameterError(f"--modes: no mode {w!r} in the file (modes: "
                                 f"{', '.join(m.label if m.label == m.name else f'{m.label} ({m.name})' for m in modes)})")
        if hit[0] in out:
            raise ParameterError(f"--modes: mode {w!r} given twice")
        out.append(hit[0])
    if not out:
        raise ParameterError("--modes: no mode selected")
    return out


def model_rows(p, mu, branches="both", below="lower"):
    """CEA rows of a minimal model, shaped like an FE export (for examples and tests).

    Parameters
    ----------
    p : ModelParams
    mu : array_like, shape (n,)
        Friction coefficients [-].
    branches : {"both", "unstable"}
        Both eigenvalues of the pair per mu, or one: the one with the larger real
        part, and below coalescence the ``below`` one.
    below : {"lower", "upper"}
        Which frequency stands for the unstable branch where the pair is stable.

    Returns
    -------
    tuple of ndarray
        ``(mu, freq_hz, real_part)``, each shape (n,) or (2 n,) [-], [Hz], [1/s];
        real parts below 1e-9 omega in magnitude are set to 0 (solver noise).
    """
    if branches not in ("both", "unstable"):
        raise ParameterError(f"branches must be 'both' or 'unstable', got {branches!r}")
    if below not in ("lower", "upper"):
        raise ParameterError(f"below must be 'lower' or 'upper', got {below!r}")
    mu = np.asarray(mu, dtype=float).ravel()
    lam = fitting.upper_eigenvalues(p, mu)
    re = np.where(np.abs(lam.real) < 1e-9 * np.abs(lam.imag), 0.0, lam.real)
    f = lam.imag / (2.0 * np.pi)
    if branches == "both":
        return np.concatenate([mu, mu]), f.T.ravel(), re.T.ravel()
    coupled = re[:, 1] > 0.0
    j = np.where(coupled, 1, 0 if below == "lower" else 1)
    i = np.arange(mu.size)
    return mu, f[i, j], re[i, j]


def write_fe_csv(path, rows, extra=None):
    """Write rows in the CSV format :func:`read_fe_csv` reads.

    Parameters
    ----------
    path : str or os.PathLike
    rows : iterable of tuple
        ``(mode, mu, freq_hz, real_part)`` (mode: str or int) [-], [Hz], [1/s].
    extra : sequence of str, optional
        Names of further columns; each row then carries their values after the four.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(list(COLUMNS) + list(extra or ()))
        for row in rows:
            mode, mu, f, r, *more = row
            w.writerow([mode, f"{mu:.6g}", f"{f:.6f}", f"{r:.6f}", *more])


def is_three_target_form(mode):
    """True when ``mode`` is given as the three targets (module docstring).

    Parameters
    ----------
    mode : ModeData

    Returns
    -------
    bool
        Three rows at three mu, real parts (in mu order) <= 0, == 0, > 0.
    """
    r = mode.real_part
    return bool(mode.n_rows == 3 and mode.n_mu == 3 and r[0] <= 0.0 and r[1] == 0.0 and r[2] > 0.0)


@dataclass
class ModeFit:
    """One fitted mode.

    Attributes
    ----------
    data : ModeData
    fit : brake_squeal.fitting.CurveFit
    """

    data: ModeData
    fit: fitting.CurveFit

    @property
    def name(self):
        """str: bank mode name."""
        return self.data.name

    @property
    def params(self):
        """ModelParams: the fitted parameters."""
        return self.fit.params

    def to_json(self):
        """JSON-ready dict: ``name``, ``params`` (mode fields), ``achieved``,
        ``rms_residual`` and the details ``label``, ``method``, ``mu_re``,
        ``relative_rms``, ``targets_from_data``, ``n_rows``, ``n_mu``, ``nfev``."""
        f, t = self.fit, self.fit.targets
        return {"name": self.name, "params": {k: getattr(f.params, k) for k in MODE_FIELDS},
                "achieved": dict(f.achieved), "rms_residual": dict(f.rms_residual),
                "label": self.data.label, "method": f.method, "mu_re": f.mu_report,
                "relative_rms": f.relative_rms,
                "targets_from_data": {"coalescence_hz": t.freq_hz, "hopf_mu": t.mu0,
                                      "real_part": t.re, "mu_re": t.mu_re},
                "n_rows": self.data.n_rows, "n_mu": self.data.n_mu, "nfev": f.nfev}


@dataclass(frozen=True)
class ModeSkip:
    """A mode left out of the bank.

    Attributes
    ----------
    name : str
        Bank mode name.
    reason : str
        Why (one line).
    label : str
        The id as written in the file.
    """

    name: str
    reason: str
    label: str = ""

    def to_json(self):
        """``{"name", "reason"}``."""
        return {"name": self.name, "reason": self.reason}


def _fit_three_targets(mode, base):
    targets = fitting.curve_targets(mode.mu, mode.freq_hz, mode.real_part)
    res = fitting.fit_direct(base, targets, x0=fitting.direct_start(targets, base))
    p = res.params
    a = fitting.achieved_values(p, fitting.FitTargets(mu_re=targets.mu_re))
    re_model = np.array([model.max_real_part(p, m) for m in mode.mu])
    df = 0.0 if a["coalescence_hz"] is None else a["coalescence_hz"] - targets.freq_hz
    sf, sr = fitting.curve_scales(mode.freq_hz, mode.real_part)
    return fitting.CurveFit(params=p, achieved=a, mu_report=targets.mu_re,
                            rms_residual={"freq_hz": abs(float(df)),
                                          "real_part": float(np.sqrt(np.mean((re_model - mode.real_part) ** 2)))},
                            scales={"freq_hz": sf, "real_part": sr}, targets=targets, method="direct",
                            start=res, success=True, message="three-target form: direct fit",
                            nfev=int(res.tables.get("evaluations", 0)))


def fit_mode(mode, base=None, rms_limit=RMS_LIMIT):
    """Fit one mode, or say why it is skipped.

    Parameters
    ----------
    mode : ModeData
    base : ModelParams, optional
        Masses, damping and shared parameters (default: the paper's).
    rms_limit : float
        "Cannot reach" limit on the relative RMS residuals [-] (:data:`RMS_LIMIT`).

    Returns
    -------
    ModeFit or ModeSkip
    """
    base = ModelParams() if base is None else base

    def skip(reason):
        return ModeSkip(mode.name, reason, mode.label)

    try:
        if is_three_target_form(mode):
            result = _fit_three_targets(mode, base)
        else:
            result = fitting.fit_curve(mode.mu, mode.freq_hz, mode.real_part, base=base)
    except (ParameterError, ConvergenceError) as exc:
        return skip(str(exc))
    if not result.success:
        return skip(f"fit is not a minimum: {result.message}")
    if result.achieved["hopf_mu"] is None:
        return skip("the fitted model has no Hopf point")
    rel = result.relative_rms
    for key, unit, what in (("freq_hz", "Hz", "frequency"), ("real_part", "1/s", "real part")):
        if rel[key] > rms_limit:
            return skip(f"fit cannot reach the data: RMS {what} residual "
                        f"{result.rms_residual[key]:.4g} {unit} is {100 * rel[key]:.1f} % of the "
                        f"data range {result.scales[key]:.4g} {unit} (limit {100 * rms_limit:g} %)")
    return ModeFit(mode, result)


@dataclass
class FEFitReport:
    """Result of :func:`fit_fe_modes`.

    Attributes
    ----------
    fits : list of ModeFit
        Fitted modes, in input order.
    skipped : list of ModeSkip
    base : ModelParams
        Shared parameters and masses used.
    source : str
        The CSV file.
    seconds : float
        Wall time of the fits [s].
    """

    fits: list
    skipped: list
    base: ModelParams
    source: str = ""
    seconds: float = field(default=0.0)

    def bank(self):
        """Bank of the fitted modes (shared parameters from ``base``).

        Raises
        ------
        ParameterError
            No mode was fitted.
        """
        if not self.fits:
            raise ParameterError(f"no mode left to fit in {self.source}: "
                                 + "; ".join(f"{s.name}: {s.reason}" for s in self.skipped))
        return Bank(tuple(f.name for f in self.fits), tuple(f.params for f in self.fits))

    def to_json(self):
        """``{"modes": [...], "skipped": [...]}`` (see :meth:`ModeFit.to_json`)."""
        return {"modes": [f.to_json() for f in self.fits],
                "skipped": [s.to_json() for s in self.skipped]}

    def header(self, command=None):
        """Comment text for the bank file: provenance and achieved values per mode."""
        lines = [f"brake_squeal bank from `{command or 'brake-squeal fit --fe-csv ' + self.source}`",
                 f"masses m1 = {self.base.m1:g} kg, m2 = {self.base.m2:g} kg; damping c1 = "
                 f"{self.base.c1:g}, c2 = {self.base.c2:g} N s/m",
                 "per mode: achieved coalescence frequency, Hopf point mu0, max real part at mu_re;"
                 " RMS residuals (frequency, real part)"]
        for f in self.fits:
            a, r = f.fit.achieved, f.fit.rms_residual
            label = "" if f.data.label == f.name else f" (FE mode {f.data.label})"
            lines.append(f"  {f.name}{label}: {a['coalescence_hz']:.3f} Hz, mu0 {a['hopf_mu']:.6f}, "
                         f"Re {a['re_at_mu_0_9']:.3f} 1/s at mu {f.fit.mu_report:g}; rms "
                         f"{r['freq_hz']:.3g} Hz, {r['real_part']:.3g} 1/s ({f.fit.method} fit)")
            lines += [f"    data: {n}" for n in f.data.notes]
        for s in self.skipped:
            lines.append(f"  skipped {s.name}: {s.reason}")
        return "\n".join(lines)


def fit_fe_modes(modes, base=None, masses=None, select=None, rms_limit=RMS_LIMIT):
    """Fit every (selected) mode of a CEA export; report the skipped ones.

    Parameters
    ----------
    modes : sequence of ModeData or str or os.PathLike
        The modes, or a CSV path (:func:`read_fe_csv`).
    base : ModelParams, optional
        Shared parameters, damping and default masses (default: the paper's).
    masses : tuple of float, optional
        ``(m1, m2)`` [kg] for every mode (default: those of ``base``, the paper's 1.2, 1.0).
    select : sequence of str, optional
        Mode names or ids to fit (:func:`select_modes`), in bank order.
    rms_limit : float
        :data:`RMS_LIMIT`.

    Returns
    -------
    FEFitReport
        Possibly with no fit (every mode skipped): :meth:`FEFitReport.bank` raises then.
    """
    t0 = time.perf_counter()
    source = ""
    if isinstance(modes, (str, Path)):
        source = str(modes)
        modes = read_fe_csv(modes)
    elif modes:
        source = modes[0].source
    base = ModelParams() if base is None else base
    if masses is not None:
        m1, m2 = masses
        base = base.replace(m1=float(m1), m2=float(m2))
    fits, skipped = [], []
    for mode in select_modes(modes, select):
        out = fit_mode(mode, base, rms_limit)
        (fits if isinstance(out, ModeFit) else skipped).append(out)
    return FEFitReport(fits, skipped, base, source, time.perf_counter() - t0)

"""Bench braking profiles: sliding speed and brake pressure as functions of time.

Owns: :class:`Profile` and the shipped profiles (decel, dwell, sweep, steps), CSV/YAML profiles,
and a test schedule played as a profile (:func:`schedule_profile`).
May import: the core (errors, validation, schedule); no ROS, no MCAP.

Pure core (no ROS): ``brake-squeal bench`` samples a :class:`Profile` and
publishes the two input topics of the node (``/wheel/speed`` as a wheel speed
omega = v / pad_radius [rad/s], ``/brake/pressure`` [Pa]).

Built-in profiles (F_brake = pressure * force_per_pascal; 1 MPa -> 100 N at the
default 1e-4 N/Pa):

``decel``
    The paper's braking: 5 m/s to standstill at constant 1 MPa over 10 s, then
    1 s at rest. Crosses the squeal boundary (~3.1 m/s) at t ~ 3.7 s.
``dwell``
    Constant 2.5 m/s at 1 MPa for 10 s (inside the squeal region).
``sweep``
    Pressure sweep 0 -> 2 MPa over 10 s at a constant 3.5 m/s: the friction
    slope's negative damping grows with the force, so squeal appears at about
    1.5 MPa (~150 N).
``steps``
    Speed alternating 2.5 / 3.5 m/s every 0.5 s at 1 MPa for 10 s (a squeal /
    no-squeal square wave: for latency measurements and tests).

Profile files: CSV with a header row or YAML, columns ``time`` [s] (strictly
increasing, from >= 0), ``speed`` [m/s sliding speed] *or* ``wheel_speed``
[rad/s], and ``pressure`` [Pa]. YAML is either a mapping of column lists
(``time: [...]``) or a list of row mappings (``- {time: 0, speed: 5, pressure: 1e6}``).
Values are interpolated linearly between rows and held after the last row.

Schedule files: a YAML with ``sections:`` is a test schedule
(:mod:`brake_squeal.schedule`, the offline noise matrix's input); it plays as
the applications back to back (:func:`schedule_profile`): each application's
speed (drag: constant, decel: a linear ramp from ``speed_from`` to
``speed_to``) at its pressure for its duration, then a release gap of
``gap_s`` (default :data:`DEFAULT_GAP_S`, ``brake-squeal bench --gap``) at
pressure 0 in which the speed ramps linearly to the next application's start
speed (after the last application it holds). A schedule's temperatures play too
(:meth:`Profile.temperature`): each application's from its start, held through its release
gap and until the next application that gives one (NaN before the first; the bench
publishes ``brake/temperature`` when the schedule gives any).
"""

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.validation import check_positive, check_range, read_text_file

__all__ = ["Profile", "TimedApplication", "BUILTIN_PROFILES", "DEFAULT_GAP_S", "MIN_GAP_S",
           "builtin_profile", "load_profile_file", "get_profile", "profile_names",
           "schedule_profile", "is_schedule_document"]

#: Release gap between two applications of a schedule played on the bench [s].
DEFAULT_GAP_S = 1.0
#: Shortest release gap [s]: ``analyze --matrix`` ignores releases shorter than 0.1 s
#: (pressure dropouts), so a gap must be clearly longer to separate two applications.
MIN_GAP_S = 0.2


@dataclass(frozen=True)
class TimedApplication:
    """One application of a schedule profile and where the profile plays it.

    Attributes
    ----------
    application : brake_squeal.schedule.Application
    start_s, end_s : float
        Brake applied on [start_s, end_s) of profile time [s]; the release gap follows.
    """

    application: object
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Profile:
    """A bench profile.

    Attributes
    ----------
    name : str
    duration : float
        Length [s] (sampling past it holds the last value).
    speed_fn : callable
        ``speed_fn(t)`` -> sliding speed [m/s], vectorised over ndarray ``t``.
    pressure_fn : callable
        ``pressure_fn(t)`` -> brake pressure [Pa], vectorised.
    description : str
    applications : tuple of TimedApplication
        A schedule profile's applications with their times (empty otherwise).
    notes : tuple of str
        What the bench cannot play; the CLI prints them once.
    temperature_fn : callable or None
        ``temperature_fn(t)`` -> brake temperature [degC] (NaN: none given), vectorised;
        None: the profile has no temperatures.
    """

    name: str
    duration: float
    speed_fn: object = field(repr=False)
    pressure_fn: object = field(repr=False)
    description: str = ""
    applications: tuple = ()
    notes: tuple = ()
    temperature_fn: object = field(default=None, repr=False)

    @property
    def has_temperature(self):
        """bool: the profile gives temperatures (a schedule's)."""
        return self.temperature_fn is not None

    def temperature(self, t):
        """Brake temperature [degC] at ``t`` (NaN where none is given; float for scalar ``t``)."""
        if self.temperature_fn is None:
            return math.nan if np.ndim(t) == 0 else np.full(np.shape(t), np.nan)
        out = np.asarray(self.temperature_fn(self._clip(t)), dtype=float)
        return float(out) if out.ndim == 0 else out

    def _clip(self, t):
        return np.clip(np.asarray(t, dtype=float), 0.0, self.duration)

    def speed(self, t):
        """Sliding speed v(t) [m/s] (float for scalar ``t``, else ndarray)."""
        out = np.asarray(self.speed_fn(self._clip(t)), dtype=float)
        return float(out) if out.ndim == 0 else out

    def pressure(self, t):
        """Brake pressure p(t) [Pa] (float for scalar ``t``, else ndarray)."""
        out = np.asarray(self.pressure_fn(self._clip(t)), dtype=float)
        return float(out) if out.ndim == 0 else out

    def wheel_speed(self, t, pad_radius):
        """Wheel angular speed omega(t) = v(t) / pad_radius [rad/s].

        Parameters
        ----------
        t : float or ndarray
            Time [s].
        pad_radius : float
            Effective friction radius [m] (must match the node's ``pad_radius``).
        """
        return self.speed(t) / check_positive("pad_radius", pad_radius)

    def sample(self, t):
        """(speed [m/s], pressure [Pa]) at ``t``."""
        return self.speed(t), self.pressure(t)


def _const(value):
    return lambda t: np.full(np.shape(t), float(value))


def _decel(t):
    return np.maximum(0.0, 5.0 * (1.0 - np.asarray(t) / 10.0))


def _steps(t):
    return np.where(np.floor(np.asarray(t) / 0.5) % 2 == 0, 2.5, 3.5)


#: Built-in profiles by name.
BUILTIN_PROFILES = {
    "decel": Profile("decel", 11.0, _decel, _const(1.0e6),
                     "5 m/s -> 0 over 10 s at 1 MPa, then 1 s at rest"),
    "dwell": Profile("dwell", 10.0, _const(2.5), _const(1.0e6),
                     "constant 2.5 m/s at 1 MPa for 10 s"),
    "sweep": Profile("sweep", 10.0, _const(3.5), lambda t: 2.0e6 * np.asarray(t) / 10.0,
                     "pressure 0 -> 2 MPa over 10 s at 3.5 m/s"),
    "steps": Profile("steps", 10.0, _steps, _const(1.0e6),
                     "2.5 / 3.5 m/s alternating every 0.5 s at 1 MPa for 10 s"),
}


def profile_names():
    """Names of the built-in profiles."""
    return sorted(BUILTIN_PROFILES)


def builtin_profile(name):
    """Built-in profile by name (raises :class:`ParameterError` for unknown names)."""
    try:
        return BUILTIN_PROFILES[name]
    except KeyError:
        raise ParameterError(f"unknown profile {name!r}; built-in: {', '.join(profile_names())} "
                             f"(or a .csv/.yaml file, a schedule file or a shipped schedule)") from None


def _columns_from_rows(rows, path):
    cols = {}
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ParameterFileError(f"{path}: row {i + 1} is not a mapping")
        for k, v in row.items():
            cols.setdefault(str(k).strip(), []).append(v)
    return cols


def _read_columns(path):
    suffix = path.suffix.lower()
    text = read_text_file(path, "profile")
    if suffix == ".csv":
        lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        reader = csv.DictReader(lines)
        if not reader.fieldnames:
            raise ParameterFileError(f"{path}: empty CSV (expected a header time,speed,pressure)")
        return _columns_from_rows(list(reader), path)
    if suffix in (".yaml", ".yml"):
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ParameterFileError(f"malformed YAML in profile file {path}") from None
        if isinstance(doc, dict) and "profile" in doc:
            doc = doc["profile"]
        if isinstance(doc, list):
            return _columns_from_rows(doc, path)
        if isinstance(doc, dict):
            return {str(k).strip(): v if isinstance(v, list) else [v] for k, v in doc.items()}
        raise ParameterFileError(f"{path}: expected column lists or a list of rows")
    raise ParameterFileError(f"profile file {path} must end in .csv, .yaml or .yml")


def _column(cols, name, path):
    try:
        arr = np.array([float(x) for x in cols[name]], dtype=float)
    except (TypeError, ValueError):
        raise ParameterFileError(f"{path}: column {name!r} has a non-numeric value") from None
    if not np.all(np.isfinite(arr)):
        raise ParameterFileError(f"{path}: column {name!r} has a non-finite value")
    return arr


def is_schedule_document(doc):
    """True for a parsed YAML document that is a test schedule (a mapping with ``sections``)."""
    return isinstance(doc, dict) and "sections" in doc


def _is_schedule_file(path):
    if path.suffix.lower() not in (".yaml", ".yml") or not path.is_file():
        return False
    try:
        return is_schedule_document(yaml.safe_load(read_text_file(path, "profile")))
    except yaml.YAMLError:
        return False


def _pieces(schedule, gap_s):
    """The profile's linear pieces ``(start, end, v0, v1, pressure)`` as arrays, and the
    timed applications: each application, then its release gap."""
    rows, timed = [], []
    apps = list(schedule.applications)
    t = 0.0
    for i, app in enumerate(apps):
        dur = check_positive(f"application {app.index} duration", app.duration)
        vf = float(app.speed_from)
        vt = vf if app.kind == "drag" else float(app.speed_to)
        if not (math.isfinite(vf) and math.isfinite(vt)):
            raise ParameterError(f"application {app.index}: speeds must be finite")
        pa = float(app.pressure)
        if not (math.isfinite(pa) and pa >= 0):
            raise ParameterError(f"application {app.index}: pressure must be >= 0 Pa")
        rows.append((t, t + dur, vf, vt, pa))
        timed.append(TimedApplication(app, t, t + dur))
        t += dur
        nxt = float(apps[i + 1].speed_from) if i + 1 < len(apps) else vt
        rows.append((t, t + gap_s, vt, nxt, 0.0))
        t += gap_s
    return tuple(np.array(col, dtype=float) for col in zip(*rows)), tuple(timed)


def schedule_profile(schedule, gap_s=DEFAULT_GAP_S):
    """A test schedule played as a bench profile (see the module docstring).

    Parameters
    ----------
    schedule : brake_squeal.schedule.Schedule
        ``name`` and ``applications`` (each with ``kind``, ``speed_from``,
        ``speed_to`` [m/s], ``pressure`` [Pa], ``temperature`` [degC, nan if
        not given], ``duration`` [s]).
    gap_s : float
        Release gap after each application [s] (>= :data:`MIN_GAP_S`).

    Returns
    -------
    Profile
        ``applications``: where each application plays; ``notes``: a line
        about the temperatures if the schedule gives any (not played).
    """
    gap_s = check_range("gap", gap_s, MIN_GAP_S, 3600.0)
    if not list(schedule.applications):
        raise ParameterError(f"schedule {schedule.name!r} has no applications")
    (st, en, v0, v1, pr), timed = _pieces(schedule, gap_s)

    def piece(t):
        t = np.asarray(t, dtype=float)
        return np.clip(np.searchsorted(st, t, side="right") - 1, 0, st.size - 1)

    def speed_fn(t):
        k = piece(t)
        frac = np.clip((np.asarray(t, dtype=float) - st[k]) / (en[k] - st[k]), 0.0, 1.0)
        return v0[k] + (v1[k] - v0[k]) * frac

    def pressure_fn(t):
        return pr[piece(t)]

    n = len(timed)
    return Profile(schedule.name, float(en[-1]), speed_fn, pressure_fn,
                   f"schedule, {n} application{'s' if n != 1 else ''} with {gap_s:g} s release gaps",
                   applications=timed, temperature_fn=_temperature_fn(timed))


def _temperature_fn(timed):
    """The held temperature of the timed applications (None when none gives one)."""
    given = [(ta.start_s, float(ta.application.temperature)) for ta in timed
             if ta.application.temperature is not None and math.isfinite(ta.application.temperature)]
    if not given:
        return None
    starts = np.array([g[0] for g in given])
    temps = np.array([g[1] for g in given])

    def temperature_fn(t):
        k = np.searchsorted(starts, np.asarray(t, dtype=float), side="right") - 1
        return np.where(k >= 0, temps[np.clip(k, 0, temps.size - 1)], np.nan)
    return temperature_fn


def _load_schedule(spec):
    from brake_squeal.schedule import load_schedule
    return load_schedule(spec)


def load_profile_file(path, pad_radius=0.1, gap_s=None):
    """Load a profile from CSV or YAML, or a schedule YAML (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
    pad_radius : float
        Converts a ``wheel_speed`` column [rad/s] to sliding speed [m/s].
    gap_s : float, optional
        A schedule's release gap [s] (default :data:`DEFAULT_GAP_S`); an error
        for any other profile file.

    Returns
    -------
    Profile

    Raises
    ------
    ParameterFileError
        Missing file, malformed content, missing or invalid columns.
    """
    path = Path(path)
    if _is_schedule_file(path):
        return schedule_profile(_load_schedule(path), DEFAULT_GAP_S if gap_s is None else gap_s)
    if gap_s is not None:
        raise ParameterError(f"a release gap applies to a schedule (a YAML with sections:), "
                             f"not to the profile file {path}")
    cols = _read_columns(path)
    for need in ("time", "pressure"):
        if need not in cols:
            raise ParameterFileError(f"{path}: missing column {need!r} "
                                     f"(need time, speed or wheel_speed, pressure)")
    t = _column(cols, "time", path)
    if "speed" in cols:
        v = _column(cols, "speed", path)
    elif "wheel_speed" in cols:
        v = _column(cols, "wheel_speed", path) * check_positive("pad_radius", pad_radius)
    else:
        raise ParameterFileError(f"{path}: missing column 'speed' [m/s] or 'wheel_speed' [rad/s]")
    p = _column(cols, "pressure", path)
    if not (t.size == v.size == p.size) or t.size == 0:
        raise ParameterFileError(f"{path}: columns must have the same, non-zero length")
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise ParameterFileError(f"{path}: time must start at >= 0 and increase strictly")
    if np.any(p < 0):
        raise ParameterFileError(f"{path}: pressure must be >= 0 Pa")
    t0 = t.copy()
    return Profile(path.stem, float(t0[-1]), lambda tt: np.interp(tt, t0, v),
                   lambda tt: np.interp(tt, t0, p), f"from {path} ({t0.size} rows)")


def get_profile(spec, pad_radius=0.1, gap_s=None):
    """A built-in profile name or a profile file path (a schedule YAML too).

    Parameters
    ----------
    spec : str
        Name (``decel``, ``dwell``, ``sweep``, ``steps``), a shipped schedule's
        name (``j2521``), or a .csv/.yaml path.
    pad_radius : float
        For ``wheel_speed`` columns.
    gap_s : float, optional
        Release gap of a schedule [s] (default :data:`DEFAULT_GAP_S`).

    Returns
    -------
    Profile
    """
    spec = str(spec)
    if spec in BUILTIN_PROFILES:
        if gap_s is not None:
            raise ParameterError(f"a release gap applies to a schedule, not to the profile {spec!r}")
        return BUILTIN_PROFILES[spec]
    if Path(spec).suffix.lower() in (".csv", ".yaml", ".yml") or Path(spec).exists():
        return load_profile_file(spec, pad_radius, gap_s)
    from brake_squeal.schedule import SHIPPED_SCHEDULES
    if spec in SHIPPED_SCHEDULES:
        return schedule_profile(_load_schedule(spec), DEFAULT_GAP_S if gap_s is None else gap_s)
    return builtin_profile(spec)

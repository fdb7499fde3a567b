"""Bench braking profiles: sliding speed and brake pressure as functions of time.

Owns: :class:`Profile` and the shipped profiles (decel, dwell, sweep, steps), CSV/YAML profiles.
May import: the core (errors, validation); no ROS, no MCAP.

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
"""

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.validation import check_positive, read_text_file

__all__ = ["Profile", "BUILTIN_PROFILES", "builtin_profile", "load_profile_file",
           "get_profile", "profile_names"]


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
    """

    name: str
    duration: float
    speed_fn: object = field(repr=False)
    pressure_fn: object = field(repr=False)
    description: str = ""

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
                             f"(or a .csv/.yaml file)") from None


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


def load_profile_file(path, pad_radius=0.1):
    """Load a profile from CSV or YAML (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
    pad_radius : float
        Converts a ``wheel_speed`` column [rad/s] to sliding speed [m/s].

    Returns
    -------
    Profile

    Raises
    ------
    ParameterFileError
        Missing file, malformed content, missing or invalid columns.
    """
    path = Path(path)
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


def get_profile(spec, pad_radius=0.1):
    """A built-in profile name or a profile file path.

    Parameters
    ----------
    spec : str
        Name (``decel``, ``dwell``, ``sweep``, ``steps``) or a .csv/.yaml path.
    pad_radius : float
        For ``wheel_speed`` columns.

    Returns
    -------
    Profile
    """
    spec = str(spec)
    if spec in BUILTIN_PROFILES:
        return BUILTIN_PROFILES[spec]
    if Path(spec).suffix.lower() in (".csv", ".yaml", ".yml") or Path(spec).exists():
        return load_profile_file(spec, pad_radius)
    return builtin_profile(spec)

"""Noise-dynamometer test schedules: sections of brake applications, read from YAML.

Owns: :class:`Application` (one brake application: a drag at constant speed or a
deceleration ramp, at one pressure and temperature), :class:`Schedule` (the
applications of a schedule file in order), reading and checking schedule files
(:func:`load_schedule`, :func:`parse_schedule`) and the shipped schedules
(:data:`SCHEDULES_DIR`, ``j2521`` -> ``j2521_style.yaml``).
May import: ``params`` (its YAML reader and the shipped-files directory), ``errors``,
``validation``, ``temperature``; no ROS, no MCAP, no subpackage.

A schedule file::

    name: my_matrix                  # optional (default: the file name)
    description: ...                 # optional
    sections:
      - name: drag_forward
        kind: drag                   # constant speed and pressure for `duration`
        speed: [0.5, 1.0, 2.0]       # m/s at the friction radius (negative = backward)
        pressure: [0.5e6, 1.0e6]     # Pa
        temperature: [50, 100]       # degC, optional
        duration: 1.0                # s
        repeat: 1                    # optional, default 1
      - name: decel
        kind: decel                  # linear ramp speed_from -> speed_to at constant pressure
        speed_from: [5.0]
        speed_to: 0.0
        pressure: [1.0e6]
        duration: 3.0

Every list key also takes a single number. A section expands to the product of
its lists, times ``repeat``, sections in file order; within a section the
order is repeat, temperature, speed (``speed_from``, then ``speed_to``),
pressure (the last varies fastest). Numbers are read as users write them
(``1.0e6``, ``2.30e9``: :func:`brake_squeal.params.yaml_load`).
Every error is one line naming the section and the key.
"""

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.params import PAPER_PARAMS_FILE, yaml_load
from brake_squeal.temperature import TEMPERATURE_RANGE_C
from brake_squeal.validation import file_number, read_text_file

__all__ = ["Application", "Schedule", "load_schedule", "parse_schedule", "SCHEDULES_DIR",
           "SHIPPED_SCHEDULES", "KINDS", "MAX_APPLICATIONS", "MAX_SPEED", "MAX_PRESSURE",
           "MAX_DURATION"]

#: Directory of the shipped schedules (source tree or ``share/brake_squeal/params/schedules``).
SCHEDULES_DIR = PAPER_PARAMS_FILE.parent / "schedules"
#: Short names of the shipped schedules.
SHIPPED_SCHEDULES = {"j2521": "j2521_style.yaml"}
#: Section kinds.
KINDS = ("drag", "decel")
#: Upper bound on the applications of one schedule.
MAX_APPLICATIONS = 1_000_000
#: Largest |speed| [m/s] (the node's default ``max_sliding_speed``).
MAX_SPEED = 100.0
#: Largest pressure [Pa] (the node's default ``max_pressure``).
MAX_PRESSURE = 1e8
#: Longest application [s].
MAX_DURATION = 600.0

_COMMON = ("name", "kind", "pressure", "temperature", "duration", "repeat")
_KEYS = {"drag": _COMMON + ("speed",), "decel": _COMMON + ("speed_from", "speed_to")}
_REQUIRED = {"drag": ("speed", "pressure", "duration"),
             "decel": ("speed_from", "speed_to", "pressure", "duration")}
_TOP_KEYS = ("name", "description", "sections")


@dataclass(frozen=True)
class Application:
    """One brake application of a schedule (SI units, speed at the friction radius).

    Attributes
    ----------
    section : str
        Name of its section.
    index : int
        0-based position in the whole schedule.
    kind : str
        ``"drag"`` (constant speed) or ``"decel"`` (linear ramp).
    speed_from, speed_to : float
        Sliding speed at the start and at the end [m/s]; equal for a drag;
        negative = backward rotation.
    pressure : float
        Brake pressure [Pa], constant.
    temperature : float
        [degC]; ``math.nan`` when the section gives none.
    duration : float
        [s].
    """

    section: str
    index: int
    kind: str
    speed_from: float
    speed_to: float
    pressure: float
    temperature: float
    duration: float

    def speed_at(self, t):
        """Sliding speed at time ``t`` [s] after the start [m/s] (held after the end)."""
        if self.kind == "drag" or self.duration <= 0.0:
            return self.speed_from
        x = min(max(t / self.duration, 0.0), 1.0)
        return self.speed_from + (self.speed_to - self.speed_from) * x

    @property
    def has_temperature(self):
        """bool: a temperature was given."""
        return not math.isnan(self.temperature)


@dataclass(frozen=True)
class Schedule:
    """The applications of a schedule, in order.

    Attributes
    ----------
    name : str
    applications : tuple of Application
    sections : tuple of str
        Section names in file order.
    description : str
    source : str
        File it was read from ("" if built from a mapping).
    """

    name: str
    applications: tuple
    sections: tuple
    description: str = ""
    source: str = ""

    def __len__(self):
        return len(self.applications)

    def __iter__(self):
        return iter(self.applications)

    @property
    def simulated_s(self):
        """float: total duration of the applications [s]."""
        return math.fsum(a.duration for a in self.applications)


def _label(where, section, key):
    sec = f"section {section!r}" if isinstance(section, str) else f"section {section}"
    return f"{where}: {sec}: {key}"


def _err(where, section, key, message):
    return ParameterError(f"{_label(where, section, key)}: {message}")


def _number(where, section, key, x):
    return file_number(_label(where, section, key), x)


def _values(where, section, key, raw, low, high, what):
    """The values of list key ``key`` (a number or a non-empty list) checked in [low, high]."""
    items = raw if isinstance(raw, (list, tuple)) else [raw]
    if not items:
        raise _err(where, section, key, "is an empty list")
    out = []
    for x in items:
        if isinstance(x, (list, tuple, dict)):
            raise _err(where, section, key, f"must be a number or a list of numbers, got {x!r}")
        v = _number(where, section, key, x)
        if not low <= v <= high:
            raise _err(where, section, key, f"{v:g} is out of range: {what}")
        out.append(v)
    return out


def _section(where, i, sec, names):
    """(name, kind, lists, repeat) of section ``i`` (checked)."""
    if not isinstance(sec, dict):
        raise ParameterError(f"{where}: section {i + 1}: expected a mapping with name, kind, ..., "
                             f"got {type(sec).__name__}")
    name = sec.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _err(where, i + 1, "name", f"must be a non-empty string, got {name!r}")
    name = name.strip()
    if name in names:
        raise _err(where, name, "name", "is used by an earlier section (names must be unique)")
    kind = sec.get("kind")
    if kind not in KINDS:
        raise _err(where, name, "kind", f"unknown section kind {kind!r} (one of: {', '.join(KINDS)})")
    unknown = [k for k in sec if k not in _KEYS[kind]]
    if unknown:
        raise _err(where, name, unknown[0], f"unknown key for a {kind} section (keys: "
                   f"{', '.join(_KEYS[kind])})")
    for k in _REQUIRED[kind]:
        if k not in sec or sec[k] is None:
            raise _err(where, name, k, f"missing (a {kind} section needs "
                       f"{', '.join(_REQUIRED[kind])})")
    speed_range = f"|speed| <= {MAX_SPEED:g} m/s"
    lists = {}
    if kind == "drag":
        lists["speed"] = _values(where, name, "speed", sec["speed"], -MAX_SPEED, MAX_SPEED, speed_range)
    else:
        lists["speed_from"] = _values(where, name, "speed_from", sec["speed_from"], -MAX_SPEED,
                                      MAX_SPEED, speed_range)
        lists["speed_to"] = _values(where, name, "speed_to", sec["speed_to"], -MAX_SPEED,
                                    MAX_SPEED, speed_range)
        for a in lists["speed_from"]:
            for b in lists["speed_to"]:
                if a * b < 0.0:
                    raise _err(where, name, "speed_to", f"{b:g} m/s has the other sign than "
                               f"speed_from {a:g} m/s (a ramp does not cross standstill; use "
                               f"two sections)")
    lists["pressure"] = _values(where, name, "pressure", sec["pressure"], 0.0, MAX_PRESSURE,
                                f"0 <= pressure <= {MAX_PRESSURE:g} Pa")
    lo, hi = TEMPERATURE_RANGE_C
    temps = sec.get("temperature")
    lists["temperature"] = ([math.nan] if temps is None else
                            _values(where, name, "temperature", temps, lo, hi,
                                    f"{lo:g} <= temperature <= {hi:g} degC"))
    raw = sec["duration"]
    if isinstance(raw, (list, tuple, dict)):
        raise _err(where, name, "duration", "must be one number (make a section per duration)")
    duration = _number(where, name, "duration", raw)
    if not 0.0 < duration <= MAX_DURATION:
        raise _err(where, name, "duration", f"{duration:g} is out of range: 0 < duration <= "
                   f"{MAX_DURATION:g} s")
    repeat = sec.get("repeat", 1)
    if isinstance(repeat, bool) or not isinstance(repeat, (int, float)) or repeat != int(repeat) \
            or not 1 <= repeat <= MAX_APPLICATIONS:
        raise _err(where, name, "repeat", f"must be a whole number in [1, {MAX_APPLICATIONS}], "
                   f"got {repeat!r}")
    return name, kind, lists, duration, int(repeat)


def parse_schedule(doc, name="schedule", where=None, source=""):
    """The :class:`Schedule` of a parsed schedule document.

    Parameters
    ----------
    doc : mapping
        ``{"sections": [...], "name": ..., "description": ...}`` (see the module docstring).
    name : str
        Default name when the document has none.
    where : str, optional
        Named first in error messages (default ``name``).
    source : str
        Recorded in :attr:`Schedule.source`.

    Returns
    -------
    Schedule

    Raises
    ------
    ParameterError
        One line naming the section and the key: unknown kind or key, missing or
        empty lists, non-numbers, non-finite or out-of-range values, more than
        :data:`MAX_APPLICATIONS` applications.
    """
    where = name if where is None else where
    if doc is None:
        raise ParameterError(f"{where}: the schedule is empty (expected 'sections: [...]')")
    if not isinstance(doc, dict):
        raise ParameterError(f"{where}: expected a mapping with 'sections: [...]', got "
                             f"{type(doc).__name__}")
    unknown = [k for k in doc if k not in _TOP_KEYS]
    if unknown:
        raise ParameterError(f"{where}: unknown top-level key {unknown[0]!r} "
                             f"(keys: {', '.join(_TOP_KEYS)})")
    sections = doc.get("sections")
    if not isinstance(sections, list) or not sections:
        raise ParameterError(f"{where}: sections: must be a non-empty list of sections")
    title = doc.get("name", name)
    if not isinstance(title, str) or not title.strip():
        raise ParameterError(f"{where}: name: must be a non-empty string, got {title!r}")
    description = doc.get("description", "") or ""
    if not isinstance(description, str):
        raise ParameterError(f"{where}: description: must be a string")
    parsed, names, total = [], [], 0
    for i, sec in enumerate(sections):
        sname, kind, lists, duration, repeat = _section(where, i, sec, names)
        n = repeat * math.prod(len(v) for v in lists.values())
        total += n
        if total > MAX_APPLICATIONS:
            key = "repeat" if repeat > 1 else max(lists, key=lambda k: len(lists[k]))
            raise _err(where, sname, key, f"the schedule reaches {total} applications here, more "
                       f"than {MAX_APPLICATIONS}")
        names.append(sname)
        parsed.append((sname, kind, lists, duration, repeat))
    apps = []
    for sname, kind, lists, duration, repeat in parsed:
        speeds_from = lists["speed"] if kind == "drag" else lists["speed_from"]
        speeds_to = [None] if kind == "drag" else lists["speed_to"]
        for _r, temp, v0, v1, p in itertools.product(range(repeat), lists["temperature"],
                                                     speeds_from, speeds_to, lists["pressure"]):
            apps.append(Application(sname, len(apps), kind, v0, v0 if v1 is None else v1, p,
                                    temp, duration))
    return Schedule(title.strip(), tuple(apps), tuple(names), description.strip(), str(source))


def schedule_path(name_or_path):
    """The file of a shipped schedule name (``j2521``) or of a path.

    Raises
    ------
    ParameterFileError
        A name that is neither shipped nor an existing file.
    """
    text = str(name_or_path)
    if text in SHIPPED_SCHEDULES:
        return SCHEDULES_DIR / SHIPPED_SCHEDULES[text]
    path = Path(text)
    if not path.exists() and path.suffix.lower() not in (".yaml", ".yml") and "/" not in text:
        raise ParameterFileError(f"unknown schedule {text!r}: not a shipped one "
                                 f"({', '.join(SHIPPED_SCHEDULES)}) and no such file")
    return path


def load_schedule(name_or_path="j2521"):
    """Read and check a schedule: a shipped name (``"j2521"``) or a YAML file.

    Parameters
    ----------
    name_or_path : str or os.PathLike

    Returns
    -------
    Schedule

    Raises
    ------
    ParameterFileError
        Missing or unreadable file, malformed YAML, unknown name.
    ParameterError
        Invalid content (one line naming the section and key).
    """
    path = schedule_path(name_or_path)
    doc = yaml_load(read_text_file(path, "schedule"), str(path))
    return parse_schedule(doc, path.stem, where=f"schedule {path}", source=str(path))

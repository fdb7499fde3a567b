"""Shared argument validators and the one parameter-spec format.

Owns: the ``check_*`` validators (each names the offending argument in its
:class:`ParameterError` message and returns the value, so command-line tools and
ROS parameter callbacks can show the message as it is) and :class:`ParamSpec`,
the single description of a parameter (type ``double``, ``string``, ``bool`` or
``string_array``; default, unit, range, choices, ``read_only``) used by the model
parameters (:mod:`brake_squeal.params`), the
risk thresholds and the node settings (:mod:`brake_squeal.sim.config`): ROS
descriptors, validation and the README tables are all generated from it.

May import: :mod:`brake_squeal.errors` only.
"""

import dataclasses
import math
from dataclasses import dataclass

from brake_squeal.errors import ParameterError, ParameterFileError

__all__ = ["file_number", "check_finite", "check_positive", "check_nonnegative", "check_range", "parse_float",
           "ParamSpec", "spec_field", "specs_of", "validate_fields", "Specified", "read_text_file"]


def parse_float(name, value):
    """Convert ``value`` to float, raising :class:`ParameterError` naming ``name``.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        Value to convert (number or numeric string).

    Returns
    -------
    float
    """
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None


def file_number(label, value):
    """Return a value read from a file as a finite float, or raise naming where it stood.

    Parameters
    ----------
    label : str
        Where the value stood, e.g. ``"s.yaml: section 'drag': pressure"``.
    value : object

    Raises
    ------
    ParameterError
        ``{label}: must be a number, got ...`` or ``{label}: must be finite, got ...``.
    """
    try:
        x = parse_float(label, value)
    except ParameterError:
        raise ParameterError(f"{label}: must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{label}: must be finite, got {value!r}")
    return x


def check_finite(name, value):
    """Return ``value`` as a finite float or raise :class:`ParameterError`."""
    x = parse_float(name, value)
    if not math.isfinite(x):
        raise ParameterError(f"{name} must be finite, got {x!r}")
    return x


def check_positive(name, value):
    """Return ``value`` as a finite float > 0 or raise :class:`ParameterError`."""
    x = check_finite(name, value)
    if x <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {x!r}")
    return x


def check_nonnegative(name, value):
    """Return ``value`` as a finite float >= 0 or raise :class:`ParameterError`."""
    x = check_finite(name, value)
    if x < 0.0:
        raise ParameterError(f"{name} must be >= 0, got {x!r}")
    return x


def check_range(name, value, low, high, *, low_open=False, high_open=False):
    """Return ``value`` as a finite float inside [low, high] or raise.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        Value to check.
    low, high : float
        Bounds (``None`` for unbounded).
    low_open, high_open : bool
        Exclude the bound itself.

    Returns
    -------
    float
    """
    x = check_finite(name, value)
    if low is not None and (x < low or (low_open and x == low)):
        op = ">" if low_open else ">="
        raise ParameterError(f"{name} must be {op} {low:g}, got {x!r}")
    if high is not None and (x > high or (high_open and x == high)):
        op = "<" if high_open else "<="
        raise ParameterError(f"{name} must be {op} {high:g}, got {x!r}")
    return x


#: Texts :meth:`ParamSpec.parse` reads as a ``bool``.
_BOOL_WORDS = {"true": True, "false": False, "1": True, "0": False}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: what it is, its unit and what values it takes.

    Attributes
    ----------
    name : str
    default : float, int, str, bool, tuple of str or tuple of float
    unit : str
        SI unit (``""`` for dimensionless or text).
    description : str
    low, high : float or None
        Bounds of a ``double`` (None: unbounded).
    low_open, high_open : bool
        Exclude the bound itself.
    choices : tuple of str or None
        Allowed values of a ``string``.
    type : {"double", "integer", "string", "bool", "string_array", "double_array"}
        A ``string_array`` value is a tuple of str (ROS ``PARAMETER_STRING_ARRAY``), a
        ``double_array`` a tuple of finite floats (``PARAMETER_DOUBLE_ARRAY``; ``low`` and
        ``high`` bound each element), an ``integer`` an int (``PARAMETER_INTEGER``).
    read_only : bool
        Fixed at start (a ROS ``read_only`` descriptor; run-time changes are refused).
    """

    name: str
    default: object
    unit: str = ""
    description: str = ""
    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = None
    type: str = "double"
    read_only: bool = False

    def validate(self, value):
        """Return ``value`` checked against this spec (a float for ``double``).

        Raises
        ------
        ParameterError
            Naming the parameter.
        """
        if self.type == "string":
            if not isinstance(value, str):
                raise ParameterError(f"{self.name} must be a string, got {value!r}")
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f"{self.name} must be one of {', '.join(self.choices)}, "
                                     f"got {value!r}")
            return value
        if self.type == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name} must be true or false, got {value!r}")
            return value
        if self.type == "string_array":
            if isinstance(value, str) or not isinstance(value, (list, tuple)) \
                    or not all(isinstance(x, str) for x in value):
                raise ParameterError(f"{self.name} must be a list of strings, got {value!r}")
            return tuple(value)
        if self.type == "double_array":
            if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
                raise ParameterError(f"{self.name} must be a list of numbers, got {value!r}")
            return tuple(check_range(f"{self.name}[{i}]", parse_float(f"{self.name}[{i}]", x),
                                     self.low, self.high, low_open=self.low_open,
                                     high_open=self.high_open) for i, x in enumerate(value))
        if self.type == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{self.name} must be an integer, got {value!r}")
            return int(check_range(self.name, value, self.low, self.high,
                                   low_open=self.low_open, high_open=self.high_open))
        return check_range(self.name, value, self.low, self.high,
                           low_open=self.low_open, high_open=self.high_open)

    def coerce(self, value):
        """Values as YAML gives them: an int for a ``double`` becomes a float, a tuple for a
        ``string_array`` a list (what a ROS parameter holds)."""
        if self.type == "double" and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.type in ("string_array", "double_array") and isinstance(value, tuple):
            value = list(value)
        if self.type == "double_array" and isinstance(value, list):
            return [float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in value]
        return value

    def parse(self, text):
        """Value from a text (``--set``, a recorded metadata string); raises ParameterError.

        A ``bool`` reads ``true``/``false`` (any case, also ``1``/``0``); a ``string_array``
        comma-separated names (``""``: empty), as :meth:`format` writes them.
        """
        if self.type == "string":
            return self.validate(text)
        if self.type == "bool":
            word = str(text).strip().lower()
            if word not in _BOOL_WORDS:
                raise ParameterError(f"{self.name} must be true or false, got {text!r}")
            return _BOOL_WORDS[word]
        if self.type == "string_array":
            return tuple(x.strip() for x in str(text).split(",") if x.strip())
        if self.type == "double_array":
            return self.validate([x for x in str(text).split(",") if x.strip()])
        if self.type == "integer":
            try:
                return self.validate(int(str(text).strip()))
            except ValueError:
                raise ParameterError(f"{self.name} must be an integer, got {text!r}") from None
        return self.validate(parse_float(self.name, text))

    def format(self, value):
        """A value as a text that :meth:`parse` reads back (a recording's metadata): a
        ``bool`` as ``true``/``false``, a ``string_array`` comma-separated; others as is."""
        if self.type == "bool":
            return "true" if value else "false"
        if self.type == "string_array":
            return ",".join(value)
        if self.type == "double_array":
            return ",".join(repr(float(x)) for x in value)
        return value

    def constraint_text(self):
        """str: the allowed values, e.g. ``>= 0 and <= 10`` or ``one of: zstd, lz4``."""
        if self.choices is not None:
            return "one of: " + ", ".join(self.choices)
        cons = []
        if self.low is not None:
            cons.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            cons.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return " and ".join(cons)


def spec_field(name, default, unit="", description="", low=None, high=None, *, low_open=False,
               high_open=False, choices=None, read_only=False, kind=None):
    """A dataclass field whose metadata holds its :class:`ParamSpec` (``metadata["spec"]``).

    The type follows the default unless ``kind`` names it: a str is a ``string``, a bool a
    ``bool``, a tuple of str (or an empty tuple) a ``string_array``, a
    tuple of numbers a ``double_array``, anything else a ``double``.
    """
    if kind is None:
        if isinstance(default, str):
            kind = "string"
        elif isinstance(default, bool):
            kind = "bool"
        elif isinstance(default, (tuple, list)):
            numbers = bool(default) and not any(isinstance(x, str) for x in default)
            kind = "double_array" if numbers else "string_array"
        else:
            kind = "double"
    if kind in ("string_array", "double_array"):
        default = tuple(float(x) for x in default) if kind == "double_array" else tuple(default)
    elif kind == "double":
        default = float(default)
    elif kind == "integer":
        default = int(default)
    spec = ParamSpec(name, default, unit, description, low, high, low_open, high_open,
                     tuple(choices) if choices else None, kind, read_only)
    return dataclasses.field(default=spec.default, metadata={"spec": spec})


def specs_of(cls):
    """``{name: ParamSpec}`` of a dataclass declared with :func:`spec_field`, in field order."""
    return {f.name: f.metadata["spec"] for f in dataclasses.fields(cls)}


def validate_fields(obj):
    """Validate every :func:`spec_field` of a frozen dataclass instance in place."""
    for f in dataclasses.fields(obj):
        object.__setattr__(obj, f.name, f.metadata["spec"].validate(getattr(obj, f.name)))


class Specified:
    """Mixin of the frozen dataclasses declared with :func:`spec_field`.

    Validates every field on construction and gives :meth:`replace` (a validated
    copy; unknown names raise, named) and :meth:`to_dict`. ``_KIND`` names the
    kind in the unknown-name message.
    """

    _KIND = "parameter"

    def __post_init__(self):
        validate_fields(self)

    def replace(self, **changes):
        """Validated copy with ``changes`` (unknown names raise :class:`ParameterError`)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ParameterError(f"unknown {self._KIND}(s): {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self):
        """``{name: value}`` in SI units, in declaration order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def read_text_file(path, what):
    """Text of the file ``path``; a missing or unreadable file raises, naming ``what`` it is.

    Raises
    ------
    ParameterFileError
        ``"<what> file not found: <path>"`` or ``"cannot read <what> file <path>: <reason>"``.
    """
    try:
        return path.read_text()
    except FileNotFoundError:
        raise ParameterFileError(f"{what} file not found: {path}") from None
    except OSError as exc:
        raise ParameterFileError(f"cannot read {what} file {path}: {exc.strerror}") from None

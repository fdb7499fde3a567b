"""Shared argument validators.

Each validator names the offending argument in its :class:`ParameterError`
message, so command-line tools and ROS parameter callbacks can show the
message as it is.
"""

import math

from brake_squeal.errors import ParameterError

__all__ = ["check_finite", "check_positive", "check_nonnegative", "check_range", "parse_float"]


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

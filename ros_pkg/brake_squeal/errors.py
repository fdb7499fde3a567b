"""Exception tree of brake_squeal.

Owns: the exception tree (each class subclasses a built-in too).
May import: nothing of the package.

Every error the package raises on purpose derives from :class:`BrakeSquealError`
and also from the matching built-in, so callers may catch either.
"""

__all__ = [
    "BrakeSquealError",
    "ParameterError",
    "ParameterFileError",
    "ConvergenceError",
    "DivergenceError",
    "ClusterError",
]


class BrakeSquealError(Exception):
    """Base class of all brake_squeal errors."""


class ParameterError(BrakeSquealError, ValueError):
    """A model or tool parameter is unknown, non-finite or out of range."""


class ParameterFileError(BrakeSquealError, OSError):
    """A parameter file is missing, unreadable or malformed."""


class ClusterError(BrakeSquealError, ConnectionError):
    """A Dask scheduler cannot be reached, or has no worker, in the time allowed."""


class ConvergenceError(BrakeSquealError, RuntimeError):
    """A root finder or fit did not converge."""


class DivergenceError(BrakeSquealError, FloatingPointError):
    """A simulation produced a non-finite state.

    Attributes
    ----------
    result : object
        The partial result up to the last finite sample (set by the raiser).
    """

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result

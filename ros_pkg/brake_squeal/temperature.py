"""Temperature in the friction law: a table of the static friction coefficient ``mu_s(T)``.

Owns: the two parameter names of the table (:data:`TEMPERATURE_KEYS`:
``mu_s_temperature_c``, ``mu_s_table``), their validation
(:func:`table_from_values`) and :class:`TemperatureTable` (linear interpolation,
the bank at a temperature).
May import: ``errors``, ``validation``, numpy; no ROS, no MCAP, no subpackage.

Brake friction depends on the pad temperature; here it enters the model through
``mu_s`` only (Eq. 23: ``mu = mu_s - mu_k |v_rel|``), so the flutter onset
``mu(v) = mu0`` moves with temperature and a noise matrix over temperature is
meaningful. The scalar ``mu_s`` of :class:`~brake_squeal.params.ModelParams` is
unchanged (the node and the kernels know no temperature); something that has a
temperature -- an application of ``brake-squeal matrix`` today, a
``/brake/temperature`` input of the node later -- takes the bank with ``mu_s``
replaced by the table's value (:meth:`TemperatureTable.bank_at`, via
:meth:`Bank.replace_shared <brake_squeal.bank.Bank.replace_shared>`).

In a parameter file, beside the model parameters::

    mu_s_temperature_c: [50.0, 150.0, 300.0]   # degC, strictly increasing
    mu_s_table: [0.42, 0.4625, 0.50]           # mu_s at those temperatures

Between the points ``mu_s`` is interpolated linearly; outside them the end
values hold; both lists empty (or absent) is the flat default: the scalar
``mu_s`` at every temperature.
"""

import math
from dataclasses import dataclass

import numpy as np

from brake_squeal.errors import ParameterError
from brake_squeal.validation import parse_float

__all__ = ["TEMPERATURE_KEYS", "TEMPERATURE_RANGE_C", "TemperatureTable", "table_from_values"]

#: The parameter names of the table: temperatures [degC] and mu_s at each [-].
TEMPERATURE_KEYS = ("mu_s_temperature_c", "mu_s_table")
#: Temperatures accepted anywhere [degC] (absolute zero to well above any brake).
TEMPERATURE_RANGE_C = (-273.15, 2000.0)


def _numbers(key, value, where):
    """``value`` (a list of numbers) as a tuple of finite floats; raises naming ``key``."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
        raise ParameterError(f"{key}{where} must be a list of numbers, got {value!r}")
    out = []
    for i, x in enumerate(value):
        try:
            f = parse_float(f"{key}[{i}]", x)
        except ParameterError as exc:
            raise ParameterError(f"{exc}{where}") from None
        if not math.isfinite(f):
            raise ParameterError(f"{key}[{i}]{where} must be finite, got {f!r}")
        out.append(f)
    return tuple(out)


@dataclass(frozen=True)
class TemperatureTable:
    """``mu_s`` versus temperature, linear between points, end values held outside.

    Parameters
    ----------
    temperatures_c : tuple of float
        Strictly increasing, within :data:`TEMPERATURE_RANGE_C` [degC].
    mu_s : tuple of float
        Same length, each >= 0 [-]. Both empty: flat (the scalar ``mu_s``).

    Raises
    ------
    ParameterError
        Lengths differ, not increasing, not finite, out of range, ``mu_s < 0``
        (the key named).
    """

    temperatures_c: tuple = ()
    mu_s: tuple = ()

    def __post_init__(self):
        t = _numbers(TEMPERATURE_KEYS[0], self.temperatures_c, "")
        m = _numbers(TEMPERATURE_KEYS[1], self.mu_s, "")
        object.__setattr__(self, "temperatures_c", t)
        object.__setattr__(self, "mu_s", m)
        if len(t) != len(m):
            raise ParameterError(f"{TEMPERATURE_KEYS[1]} has {len(m)} values for {len(t)} "
                                 f"temperatures in {TEMPERATURE_KEYS[0]} (same length needed)")
        lo, hi = TEMPERATURE_RANGE_C
        for i, x in enumerate(t):
            if not lo <= x <= hi:
                raise ParameterError(f"{TEMPERATURE_KEYS[0]}[{i}] must be in [{lo:g}, {hi:g}] "
                                     f"degC, got {x!r}")
            if i and x <= t[i - 1]:
                raise ParameterError(f"{TEMPERATURE_KEYS[0]} must increase strictly, got "
                                     f"{t[i - 1]!r} then {x!r} at index {i}")
        for i, x in enumerate(m):
            if x < 0.0:
                raise ParameterError(f"{TEMPERATURE_KEYS[1]}[{i}] must be >= 0, got {x!r}")

    @property
    def flat(self):
        """bool: no table (every temperature takes the scalar ``mu_s``)."""
        return not self.temperatures_c

    def mu_s_at(self, temperature_c, default):
        """``mu_s`` at ``temperature_c`` [degC].

        Parameters
        ----------
        temperature_c : float
            NaN (no temperature given) gives ``default``.
        default : float
            The scalar ``mu_s`` (used when the table is flat).

        Returns
        -------
        float
        """
        if self.flat or temperature_c is None or math.isnan(temperature_c):
            return float(default)
        return float(np.interp(float(temperature_c), self.temperatures_c, self.mu_s))

    def bank_at(self, bank, temperature_c):
        """``bank`` with ``mu_s`` at ``temperature_c`` (the bank itself if that changes nothing).

        Parameters
        ----------
        bank : Bank
        temperature_c : float
            [degC]; NaN: the bank unchanged.

        Returns
        -------
        Bank
        """
        mu = self.mu_s_at(temperature_c, bank.shared.mu_s)
        return bank if mu == bank.shared.mu_s else bank.replace_shared(mu_s=mu)

    def to_values(self):
        """The two parameters as a parameter file holds them (lists)."""
        return {TEMPERATURE_KEYS[0]: list(self.temperatures_c), TEMPERATURE_KEYS[1]: list(self.mu_s)}


def table_from_values(values, where=""):
    """The table of a parameter mapping (flat when neither name is present).

    Parameters
    ----------
    values : mapping of str to object
        A parameter file's ``ros__parameters``; other names are ignored.
    where : str
        Appended to error messages (e.g. ``" in FILE"``).

    Returns
    -------
    TemperatureTable

    Raises
    ------
    ParameterError
        One name without the other, or an invalid table (the key named).
    """
    t_key, m_key = TEMPERATURE_KEYS
    has_t, has_m = t_key in values, m_key in values
    if not has_t and not has_m:
        return TemperatureTable()
    if has_t != has_m:
        given, missing = (t_key, m_key) if has_t else (m_key, t_key)
        v = values[given]
        if v is None or (isinstance(v, (list, tuple)) and not v):
            return TemperatureTable()
        raise ParameterError(f"{given}{where} needs {missing} (the table has both)")
    t = _numbers(t_key, values[t_key] if values[t_key] is not None else (), where)
    m = _numbers(m_key, values[m_key] if values[m_key] is not None else (), where)
    try:
        return TemperatureTable(t, m)
    except ParameterError as exc:
        raise ParameterError(f"{exc}{where}") from None

"""A bank of minimal models: one 2-DoF model per unstable finite-element mode pair.

Owns: :class:`Bank` (named modes sharing the friction law, brake force and
thresholds), its ROS parameter form (the bank file) and reading / writing it.
May import: ``params``, ``errors``, ``validation``, PyYAML; no ROS, no MCAP, no subpackage.

The paper models one FE mode (7-ND) with the minimal model and notes that a
minimal model "can consider only a certain order mode". A brake has several
unstable mode pairs, each squealing in its own speed range at its own frequency:
a bank holds one :class:`~brake_squeal.params.ModelParams` per pair. The modes are
independent minimal models driven by the same disc speed and brake force; what
the brake does is their superposition (the pad's velocity is the sum of the
modes' pad velocities).

Which parameters belong to a mode and which are shared
-------------------------------------------------------
:data:`MODE_FIELDS` (``m1, m2, k1, k2, theta, c1, c2``) are per mode; every
other model parameter (friction law, ``mu_s``, ``mu_k``, ``F_brake``, the fades)
is shared by all modes, as are the node settings and thresholds.

The bank file
-------------
A ROS parameter file (``--params-file`` takes it unchanged). Shared parameters
at the top, the mode names in bank order in ``mode_names`` and one group per
mode under ``modes``::

    brake_squeal_node:
      ros__parameters:
        friction_law: paper
        mu_s: 0.4625
        ...
        mode_names: [m4060, m7nd]
        modes:
          m4060: {m1: 1.2, m2: 1.0, k1: 7.7e8, k2: 6.9e8, theta: 0.0021, c1: 0.0, c2: 0.0}
          m7nd:  {m1: 1.2, m2: 1.0, k1: 2.366e9, k2: 2.086e9, theta: 0.00177, c1: 0.0, c2: 0.0}

ROS flattens the groups to the parameter names ``modes.<name>.<field>``;
:func:`bank_from_values` takes either form. A field a group leaves out is taken
from the top-level value of the same name (or its default). A file without
``mode_names`` (``paper.yaml``, ``fitted.yaml``) is a bank of one mode named
:data:`SINGLE_MODE_NAME` whose fields are the top-level ones: every single-mode
file keeps working everywhere.
"""

import re
from dataclasses import dataclass

from brake_squeal.errors import ParameterError
from brake_squeal.params import (PAPER_PARAMS_FILE, PARAM_SPECS, ModelParams, read_ros_parameters,
                                 write_ros_parameters)

__all__ = ["MODE_FIELDS", "SHARED_FIELDS", "SINGLE_MODE_NAME", "BANK_KEYS", "Bank",
           "mode_param_name", "bank_from_values", "bank_values", "flat_values", "load_bank",
           "save_bank", "check_mode_name", "is_bank_key", "flatten"]

#: Model parameters that belong to one mode (the rest are shared by the bank).
MODE_FIELDS = ("m1", "m2", "k1", "k2", "theta", "c1", "c2")
#: Model parameters shared by every mode of a bank.
SHARED_FIELDS = tuple(k for k in PARAM_SPECS if k not in MODE_FIELDS)
#: Name of the one mode of a single-mode parameter file.
SINGLE_MODE_NAME = "mode"
#: Names a parameter file may hold for the bank (besides model and node parameters).
BANK_KEYS = frozenset({"mode_names", "modes"})

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def check_mode_name(name):
    """Return ``name`` if it is a valid mode name (a ROS parameter name token), else raise.

    Parameters
    ----------
    name : object

    Returns
    -------
    str

    Raises
    ------
    ParameterError
        Not a string of letters, digits and ``_`` starting with a letter.
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise ParameterError(f"mode name must be letters, digits and '_' starting with a letter "
                             f"(it becomes the ROS parameter group modes.<name>), got {name!r}")
    return name


def mode_param_name(mode, field):
    """ROS parameter name of ``field`` of ``mode``: ``modes.<mode>.<field>``."""
    return f"modes.{mode}.{field}"


@dataclass(frozen=True)
class Bank:
    """Named minimal models sharing the friction law and the brake (see the module docstring).

    Parameters
    ----------
    names : tuple of str, length n
        Mode names in bank order (unique, :func:`check_mode_name`).
    modes : tuple of ModelParams, length n
        One complete parameter set per mode; the :data:`SHARED_FIELDS` must be
        equal across modes.
    single : bool
        Built from a single-mode parameter file (no ``mode_names``): the mode's
        fields are the top-level parameters. Kept so the file round-trips.

    Raises
    ------
    ParameterError
        No mode, duplicate or invalid names, length mismatch, shared fields that differ.
    """

    names: tuple
    modes: tuple
    single: bool = False

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "modes", tuple(self.modes))
        if not self.modes:
            raise ParameterError("a bank needs at least one mode")
        if len(self.names) != len(self.modes):
            raise ParameterError(f"{len(self.names)} mode names for {len(self.modes)} modes")
        for n in self.names:
            check_mode_name(n)
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise ParameterError(f"duplicate mode name(s): {', '.join(dup)}")
        if self.single and len(self.modes) != 1:
            raise ParameterError("a single-mode bank has exactly one mode")
        first = self.modes[0]
        for name, p in zip(self.names, self.modes):
            if not isinstance(p, ModelParams):
                raise ParameterError(f"mode {name}: expected ModelParams, got {type(p).__name__}")
            diff = [k for k in SHARED_FIELDS if getattr(p, k) != getattr(first, k)]
            if diff:
                raise ParameterError(f"mode {name}: shared parameter(s) {', '.join(diff)} differ "
                                     f"from mode {self.names[0]}")

    @classmethod
    def of(cls, p, name=SINGLE_MODE_NAME):
        """The bank of one mode ``p`` (a single-mode parameter set).

        Parameters
        ----------
        p : ModelParams or Bank
            A Bank is returned unchanged.
        name : str
        """
        if isinstance(p, Bank):
            return p
        return cls((name,), (p,), single=True)

    @property
    def n_modes(self):
        """int: number of modes."""
        return len(self.modes)

    @property
    def shared(self):
        """ModelParams: the shared values (those of the first mode; its mode fields are the first mode's)."""
        return self.modes[0]

    def __len__(self):
        return len(self.modes)

    def __iter__(self):
        return iter(zip(self.names, self.modes))

    def mode(self, name):
        """ModelParams of mode ``name`` (ParameterError if there is none)."""
        try:
            return self.modes[self.names.index(name)]
        except ValueError:
            raise ParameterError(f"no mode {name!r} in the bank ({', '.join(self.names)})") from None

    def replace_shared(self, **changes):
        """A copy with shared parameters changed in every mode (mode fields raise).

        Parameters
        ----------
        **changes
            Shared model parameters (:data:`SHARED_FIELDS`).
        """
        bad = sorted(k for k in changes if k in MODE_FIELDS)
        if bad and not self.single:
            raise ParameterError(f"{', '.join(bad)} belong to each mode of a bank: set "
                                 f"{mode_param_name('<name>', bad[0])}")
        return Bank(self.names, tuple(p.replace(**changes) for p in self.modes), self.single)

    def replace_mode(self, name, **changes):
        """A copy with mode fields of mode ``name`` changed.

        Raises
        ------
        ParameterError
            No such mode, or a shared parameter among ``changes``.
        """
        bad = sorted(k for k in changes if k not in MODE_FIELDS)
        if bad:
            raise ParameterError(f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'} shared by "
                                 f"all modes, not a field of mode {name}")
        self.mode(name)
        i = self.names.index(name)
        modes = list(self.modes)
        modes[i] = modes[i].replace(**changes)
        return Bank(self.names, tuple(modes), self.single)

    def with_values(self, values):
        """A copy with parameter changes in their flat ROS form applied (a node's parameter set).

        Parameters
        ----------
        values : mapping of str to object
            Shared model parameters (every mode; with a single-mode bank its mode
            fields too) and ``modes.<name>.<field>`` (one mode).

        Raises
        ------
        ParameterError
            ``mode_names`` (fixed at start), a mode field at the top level of a bank of
            several modes, an unknown mode or field, an invalid value.
        """
        if "mode_names" in values:
            raise ParameterError("mode_names is fixed at start")
        shared = {k: v for k, v in values.items() if not is_bank_key(k)}
        bank = self.replace_shared(**shared) if shared else self
        for mode, changes in _groups(values, "").items():
            bank = bank.replace_mode(mode, **changes)
        return bank

    def select(self, names):
        """The bank of the modes ``names`` (in that order)."""
        names = list(names)
        return Bank(tuple(names), tuple(self.mode(n) for n in names), False)


def bank_values(bank):
    """The ROS parameter mapping of ``bank`` (nested ``modes`` groups; a single bank: flat).

    Parameters
    ----------
    bank : Bank

    Returns
    -------
    dict
        Shared parameters, then ``mode_names`` and ``modes`` (or the single mode's
        fields at the top level for a single-mode bank).
    """
    values = flat_values(bank)
    if bank.single:
        return values
    values = {k: v for k, v in values.items() if not k.startswith("modes.")}
    values["modes"] = {n: {k: getattr(p, k) for k in MODE_FIELDS} for n, p in bank}
    return values


def flat_values(bank):
    """The bank as flat ROS parameter names (what a node declares and a recording stores).

    Parameters
    ----------
    bank : Bank

    Returns
    -------
    dict
        Shared parameters; a single-mode bank its mode fields at the top level,
        else ``mode_names`` (list of str) and ``modes.<name>.<field>`` values.
    """
    if bank.single:
        return bank.modes[0].to_dict()
    shared = bank.shared.to_dict()
    values = {k: shared[k] for k in SHARED_FIELDS}
    values["mode_names"] = list(bank.names)
    for n, p in bank:
        for k in MODE_FIELDS:
            values[mode_param_name(n, k)] = getattr(p, k)
    return values


def flatten(values):
    """``values`` with nested ``modes`` groups replaced by ``modes.<name>.<field>`` names
    (the form ROS gives parameters read from a file).

    Parameters
    ----------
    values : mapping of str to object

    Returns
    -------
    dict
    """
    out = {k: v for k, v in values.items() if k != "modes"}
    nested = values.get("modes")
    if isinstance(nested, dict):
        for name, group in nested.items():
            for field, v in (group.items() if isinstance(group, dict) else ()):
                out[mode_param_name(name, field)] = v
    elif nested is not None:
        out["modes"] = nested
    return out


def is_bank_key(name):
    """True for ``mode_names``, ``modes`` and ``modes.<name>.<field>`` names."""
    return name in BANK_KEYS or name.startswith("modes.")


def _groups(values, where):
    """``{mode: {field: value}}`` from nested ``modes`` groups and/or flat ``modes.X.f`` names."""
    groups = {}
    nested = values.get("modes")
    if nested is not None:
        if not isinstance(nested, dict):
            raise ParameterError(f"'modes'{where} must be a mapping of mode groups")
        for name, group in nested.items():
            if not isinstance(group, dict):
                raise ParameterError(f"modes.{name}{where} must be a mapping of {', '.join(MODE_FIELDS)}")
            groups.setdefault(str(name), {}).update(group)
    for key, value in values.items():
        if key.startswith("modes."):
            parts = key.split(".")
            if len(parts) != 3:
                raise ParameterError(f"unknown parameter {key!r}{where} (expected modes.<name>.<field>)")
            groups.setdefault(parts[1], {})[parts[2]] = value
    return groups


def bank_from_values(values, where="", base=None):
    """The bank of a parameter mapping (a file, a recording, the node's parameters).

    Parameters
    ----------
    values : mapping of str to object
        Model parameters (shared ones, and the single mode's fields when there is
        no ``mode_names``), ``mode_names`` and the ``modes`` groups (nested or
        flattened to ``modes.<name>.<field>``). Other names are ignored here (the
        caller checks them).
    where : str
        Appended to error messages (e.g. ``" in FILE"``).
    base : ModelParams, optional
        Values for model parameters not given (default: the paper's).

    Returns
    -------
    Bank

    Raises
    ------
    ParameterError
        Invalid or duplicate names, a group for a mode not in ``mode_names`` (or
        the reverse), an unknown or shared field in a group, an invalid value (named).
    """
    top = {k: PARAM_SPECS[k].coerce(v) for k, v in values.items() if k in PARAM_SPECS}
    try:
        defaults = (base or ModelParams()).replace(**top)
    except ParameterError as exc:
        raise ParameterError(f"{exc}{where}") from None
    names = values.get("mode_names")
    groups = _groups(values, where)
    if names is None or (isinstance(names, (list, tuple)) and not names):
        if groups:
            raise ParameterError(f"mode groups {', '.join(sorted(groups))}{where} but no mode_names")
        return Bank.of(defaults)
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise ParameterError(f"mode_names{where} must be a list of strings, got {names!r}")
    try:
        names = [check_mode_name(n) for n in names]
    except ParameterError as exc:
        raise ParameterError(f"{exc}{where}") from None
    extra = sorted(set(groups) - set(names))
    if extra:
        raise ParameterError(f"mode group(s) {', '.join(extra)}{where} not in mode_names")
    modes = []
    for name in names:
        group = groups.get(name, {})
        if not group:
            raise ParameterError(f"mode {name}{where} has no group modes.{name} (needs k1, k2, theta)")
        bad = sorted(k for k in group if k not in MODE_FIELDS)
        if bad:
            raise ParameterError(f"modes.{name}.{bad[0]}{where}: not a mode field (mode fields: "
                                 f"{', '.join(MODE_FIELDS)}; the others are shared)")
        missing = [k for k in ("k1", "k2", "theta") if k not in group]
        if missing:
            raise ParameterError(f"modes.{name}{where} lacks {', '.join(missing)}")
        try:
            modes.append(defaults.replace(**{k: PARAM_SPECS[k].coerce(v) for k, v in group.items()}))
        except ParameterError as exc:
            raise ParameterError(f"modes.{name}: {exc}{where}") from None
    try:
        return Bank(tuple(names), tuple(modes))
    except ParameterError as exc:
        raise ParameterError(f"{exc}{where}") from None


def load_bank(path=None, overrides=None, other_keys=("use_sim_time",)):
    """The bank of a ROS parameter file (a single-mode file gives a bank of one).

    Parameters
    ----------
    path : str or os.PathLike, optional
        Default :data:`~brake_squeal.params.PAPER_PARAMS_FILE`.
    overrides : mapping of str to object, optional
        Shared model parameters applied on top (``--set``); with a single-mode
        file the mode fields too.
    other_keys : iterable of str
        Non-model names the file may hold (ignored here).

    Returns
    -------
    Bank

    Raises
    ------
    ParameterFileError, ParameterError
    """
    path = PAPER_PARAMS_FILE if path is None else path
    values = read_ros_parameters(path)
    allowed = set(other_keys) | BANK_KEYS
    unknown = sorted(k for k in values if k not in PARAM_SPECS and k not in allowed
                     and not k.startswith("modes."))
    if unknown:
        raise ParameterError(f"unknown parameter(s) in {path}: {', '.join(unknown)}")
    bank = bank_from_values(values, f" in {path}")
    if overrides:
        bank = bank.replace_shared(**overrides)
    return bank


def save_bank(path, bank, header=None, extra=None):
    """Write ``bank`` as a ROS parameter file (the bank file).

    Parameters
    ----------
    path : str or os.PathLike
    bank : Bank
    header : str, optional
        Comment lines at the top.
    extra : mapping, optional
        Further parameters (node settings, thresholds) written after the shared ones.
    """
    values = bank_values(bank)
    if extra:
        head = {k: v for k, v in values.items() if k not in BANK_KEYS}
        tail = {k: v for k, v in values.items() if k in BANK_KEYS}
        values = {**head, **dict(extra), **tail}
    write_ros_parameters(path, values, header=header)

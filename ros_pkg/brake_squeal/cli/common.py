"""Helpers shared by the command groups of ``brake-squeal``.

Owns: the argparse parser whose errors are one line with exit code 2
(:class:`Parser`), the one way a group declares its subcommands
(:class:`CommandGroup`) and the parser built from the groups
(:func:`make_parser`), running a parsed command with the CLI's error
convention (:func:`dispatch`), ``START:STOP:STEP`` ranges (:func:`parse_range`),
the ``--params``/``--set`` options, JSON output, number formatting, the
terminal progress bar and the exit code of a damaged recording.

May import: the core (errors, params, bank, validation) and :mod:`brake_squeal.sim.config`;
no sim engine, bag or ROS module.
"""

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path

import numpy as np

from brake_squeal.bank import load_bank
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.params import parse_assignments
from brake_squeal.sim.config import FILE_KEYS
from brake_squeal.validation import check_finite

__all__ = ["EXIT_BAD_INPUT", "Parser", "CommandGroup", "make_parser", "dispatch", "parse_range",
           "add_param_options", "params_from_args", "bank_from_args", "emit_json", "json_default",
           "finite_or_none", "fmt_num", "progress", "damage_exit"]

#: Exit code for bad input (argparse's convention).
EXIT_BAD_INPUT = 2
_MAX_GRID = 1_000_000


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


class CommandGroup:
    """The subcommands of one command group, each declared on its handler.

    A group module declares every subcommand once, next to its handler::

        COMMANDS = CommandGroup()

        def _cea_arguments(p):          # p: the subcommand's ArgumentParser
            p.add_argument(...)

        @COMMANDS.command("cea", _cea_arguments, help="...")
        def _cmd_cea(args):              # returns the exit code
            ...

    and :meth:`register` adds them, in the order declared, to argparse subparsers.
    """

    def __init__(self):
        self._commands = []

    def command(self, name, arguments, help):
        """Decorator declaring the handler of subcommand ``name``.

        Parameters
        ----------
        name : str
            Subcommand name.
        arguments : callable
            ``arguments(parser)`` adds the subcommand's arguments.
        help : str
            One-line help shown by ``brake-squeal --help``.

        Returns
        -------
        callable
            Decorator returning the handler unchanged.
        """
        def declare(handler):
            self._commands.append((name, arguments, help, handler))
            return handler
        return declare

    @property
    def names(self):
        """list of str: the subcommand names, in the order declared."""
        return [c[0] for c in self._commands]

    def register(self, subparsers):
        """Add the group's subcommands to ``subparsers`` (from ``add_subparsers``)."""
        for name, arguments, help_text, handler in self._commands:
            p = subparsers.add_parser(name, help=help_text)
            arguments(p)
            p.set_defaults(func=handler)


def make_parser(registers, description=None):
    """The ``brake-squeal`` parser with the subcommands added by ``registers``.

    Parameters
    ----------
    registers : iterable of callable
        ``register(subparsers)`` of each command group, in order.
    description : str, optional
        Shown by ``--help``.

    Returns
    -------
    Parser
    """
    parser = Parser(prog="brake-squeal", description=description)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for register in registers:
        register(sub)
    return parser


def dispatch(parser, argv=None):
    """Run the handler of the subcommand that ``parser`` finds in ``argv`` (None: sys.argv).

    Errors of the package (:class:`BrakeSquealError`), ``ValueError`` and
    ``OSError`` end with one line ``brake-squeal COMMAND: error: ...`` on stderr
    and exit code 2; Ctrl-C exits 130; otherwise the handler's exit code.
    """
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (BrakeSquealError, ValueError, OSError) as exc:
        print(f"brake-squeal {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


def parse_range(text, name="range"):
    """Parse ``START:STOP:STEP`` (inclusive) or a comma-separated list of floats.

    Parameters
    ----------
    text : str
        The specification.
    name : str
        Option name for error messages.

    Returns
    -------
    ndarray, shape (n,)
        n >= 1.

    Raises
    ------
    ParameterError
        Malformed, non-finite, empty or too large a range.
    """
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ParameterError(f"{name} must be START:STOP:STEP or a list, got {text!r}")
        start, stop, step = (check_finite(name, s) for s in parts)
        if step <= 0:
            raise ParameterError(f"{name} step must be > 0, got {step:g}")
        if stop < start:
            raise ParameterError(f"{name} is empty: stop {stop:g} < start {start:g}")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > _MAX_GRID:
            raise ParameterError(f"{name} has {n} points, more than {_MAX_GRID}")
        return start + step * np.arange(n)
    items = [s for s in text.split(",") if s.strip()]
    if not items:
        raise ParameterError(f"{name} is empty")
    return np.array([check_finite(name, s) for s in items])


def add_param_options(p):
    """Add ``--params FILE`` and ``--set NAME=VALUE`` (repeatable) to parser ``p``."""
    p.add_argument("--params", metavar="FILE", help="ROS parameter YAML (default: the paper's values)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override one parameter (repeatable), e.g. --set k1=2.4e9")


def params_from_args(args):
    """ModelParams from ``--params`` and ``--set`` (see :func:`add_param_options`), for the
    commands that take one mode: a bank file of one mode gives it, a larger bank is an error."""
    bank = bank_from_args(args)
    if bank.n_modes > 1:
        raise ParameterError(f"{args.params} holds a bank of {bank.n_modes} modes "
                             f"({', '.join(bank.names)}); this command takes one mode")
    return bank.modes[0]


def bank_from_args(args):
    """The :class:`~brake_squeal.bank.Bank` of ``--params`` and ``--set`` (a single-mode file:
    a bank of one; ``--set`` changes shared parameters, or with one mode its fields too)."""
    return load_bank(args.params, parse_assignments(getattr(args, "set", None)),
                     other_keys=FILE_KEYS | {"use_sim_time"})


def json_default(o):
    """``json.dumps`` default: numpy scalars and arrays, paths."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def emit_json(obj):
    """Print ``obj`` as one JSON object on stdout."""
    print(json.dumps(obj, default=json_default))


def finite_or_none(x):
    """``x`` as float, or None if it is None or not finite."""
    return None if x is None or not math.isfinite(x) else float(x)


def fmt_num(x, digits=3):
    """``x`` with ``digits`` decimals, ``-`` for None."""
    return "-" if x is None else f"{x:.{digits}f}"


@contextlib.contextmanager
def progress(total, desc, unit="speed", enabled=True):
    """A tqdm bar on stderr if it is a terminal (and ``enabled``).

    Parameters
    ----------
    total : int
        Count at completion.
    desc : str
        Label.
    unit : str
    enabled : bool
        False: no bar.

    Yields
    ------
    callable or None
        ``update(done)`` setting the bar to ``done`` of ``total``; None off a terminal.
    """
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    from tqdm import tqdm
    bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False)
    try:
        yield lambda done: bar.update(done - bar.n)
    finally:
        bar.close()


def damage_exit(damage):
    """Exit code 1 with a one-line error when a recording was damaged (partial result)."""
    if damage:
        print(f"brake-squeal: error: recording damaged, used the readable part: {damage}", file=sys.stderr)
        return 1
    return 0

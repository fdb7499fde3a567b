"""``brake-squeal`` command-line entry point: the parser and its command groups.

Errors in the input end with one line on stderr and exit code 2; ``--json``
prints exactly one JSON object on stdout.

Owns: only the wiring -- :func:`build_parser` adds the subcommands of every
command group in :data:`GROUPS` (each a module ``brake_squeal.cli.<group>``
exposing ``register(subparsers)``; see :class:`~brake_squeal.cli.common.CommandGroup`)
and :func:`main` runs the chosen one. The groups:

``model`` (cea, fit), ``transient`` (simulate, sweep, stability), ``noise``
(matrix, study), ``bag`` (info, analyze, resimulate), ``measured`` (mic-calibrate, and
the work of analyze --measured), ``rig`` (the virtual rig: recorded offline, or live through
``ros``), ``calibrate`` (model updating from rig recordings), ``ros`` (record, replay, node, bench,
monitor).

Shared arguments and the command-group type: ``common``.

May import: :mod:`brake_squeal.cli.common`; the group modules are imported by
:func:`build_parser` (not at import time, so ``python -m brake_squeal.cli.ros``
runs that module only once). No ROS module.
"""

import importlib

from brake_squeal.cli.common import EXIT_BAD_INPUT, dispatch, make_parser, parse_range

__all__ = ["main", "parse_range", "build_parser", "EXIT_BAD_INPUT", "GROUPS", "group_modules"]

#: The command groups (modules of this package), in the order of ``brake-squeal --help``.
GROUPS = ("model", "transient", "noise", "bag", "measured", "rig", "calibrate", "ros")


def group_modules():
    """The command-group modules of :data:`GROUPS`, in order (imported on first use).

    Returns
    -------
    list of module
        Each with ``COMMANDS`` (a CommandGroup) and ``register(subparsers)``.
    """
    return [importlib.import_module(f"{__name__}.{name}") for name in GROUPS]


def build_parser():
    """Build the ``brake-squeal`` argument parser.

    Returns
    -------
    argparse.ArgumentParser
    """
    return make_parser([group.register for group in group_modules()],
                       description="2-DoF disc-brake squeal model: CEA, "
                       "parameter fit, transient simulation and ROS 2 node.")


def main(argv=None):
    """Run the ``brake-squeal`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input, 1 other failure.
    """
    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())

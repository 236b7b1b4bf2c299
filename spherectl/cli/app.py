"""The ``spherectl`` command: the parser of every subcommand, and the one place errors become exit statuses.

Every subcommand that uses a robot takes ``--preset NAME``, ``--params FILE.toml`` and any
number of ``--set field=value`` (vector fields as ``--set pendulum_inertia=0.05,0.05,0.05``),
applied in that order (:func:`spherectl.model.params.robot_from_sources`).

Exit status: 0 success; 1 a result that failed its criteria (see each command); 2 bad input,
reported as one line naming the field, the value and what is allowed, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from .._version import __version__
from ..exceptions import ModelSpecError, ParameterError, SimulationError
from . import batch, check, design, mobility, model, params, report, simulate, sweep

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = (check, params, model, sweep, simulate, mobility, batch, design, report)
"""The subcommand modules, each with ``register(subparsers)`` (which adds its parser and sets
``func``, a callable taking the parsed arguments and returning the exit status)."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``spherectl`` command, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="spherectl", description="spherectl: dynamics, stability analysis and control design of pendulum-driven spherical robots.",
        epilog="exit status: 0 success, 1 a result that failed its criteria, 2 bad input")
    parser.add_argument("--version", action="version", version=f"spherectl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spherectl`` console command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ParameterError, ModelSpecError, SimulationError) as exc:
        print(f"spherectl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

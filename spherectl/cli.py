"""The ``spherectl`` command: subcommands over the public API.

Every subcommand that uses a robot takes ``--preset NAME``, ``--params FILE.toml`` and any
number of ``--set field=value`` (vector fields as ``--set pendulum_inertia=0.05,0.05,0.05``),
applied in that order. Bad input ends with a one-line message and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from . import __version__
from .exceptions import ModelSpecError, ParameterError, SimulationError
from .model import ERRATA, JOINT_MODES, ModelSpec, build_model
from .params import PRESETS, RobotParams, apply_assignments, load_params, preset, save_params

__all__ = ["main", "build_parser", "add_robot_arguments", "robot_from_arguments"]

# Subcommands that live in their own modules: each module exposes ``register(subparsers)``,
# which adds its parser and sets ``func`` (a callable taking the parsed arguments, returning the
# exit status).
COMMAND_MODULES: tuple[str, ...] = (
    "spherectl.sweep_cli",
    "spherectl.simulate_cli",
    "spherectl.mobility_cli",
    "spherectl.study_cli",
    "spherectl.design_cli",
    "spherectl.report_cli",
)


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--preset``, ``--params`` and ``--set`` to *parser*."""
    group = parser.add_argument_group("robot parameters")
    group.add_argument("--preset", default="thesis", metavar="NAME",
                       help=f"built-in parameter set: {', '.join(PRESETS)} (default: thesis)")
    group.add_argument("--params", type=Path, metavar="FILE.toml",
                       help="TOML parameter file (applied over the preset when it names one)")
    group.add_argument("--set", dest="assignments", action="append", default=[], metavar="FIELD=VALUE",
                       help="override one parameter, e.g. --set pendulum_mass=12 or "
                            "--set pendulum_inertia=0.05,0.05,0.05 (repeatable)")


def robot_from_arguments(args: argparse.Namespace) -> RobotParams:
    """The parameter set the arguments describe: preset, then file, then ``--set``."""
    params = load_params(args.params) if args.params is not None else preset(args.preset)
    return apply_assignments(params, args.assignments)


def _cmd_params(args) -> int:
    params = robot_from_arguments(args)
    for key, value in params.to_dict().items():
        print(f"{key:<18s} = {value}")
    print(f"{'total_mass':<18s} = {params.total_mass:g} kg (derived)")
    print(f"{'com_displacement':<18s} = {params.com_displacement:g} m below the centre (derived)")
    if args.out is not None:
        print(f"wrote {save_params(params, args.out)}")
    return 0


def _cmd_model(args) -> int:
    spec = ModelSpec(chart=args.chart, drive=args.drive, tilt=args.tilt, errata=tuple(args.errata))
    model = build_model(spec)
    print(model.describe())
    print(f"derived and compiled in {model.build_seconds:.3f} s")
    return 0


def _cmd_check(args) -> int:
    from .checks import run_checks, write_checks

    params = robot_from_arguments(args)
    results = run_checks(params, progress=not args.quiet)
    path = write_checks(results, params, args.out)
    for r in results:
        print(f"[{'PASS' if r.passed else 'FAIL'}] {r.name}: {r.description}")
        for key, value in _flatten(r.figures):
            print(f"         {key} = {value:.6g}" if isinstance(value, float) else f"         {key} = {value}")
    print(f"wrote {path}")
    return 0 if all(r.passed for r in results) else 1


def _flatten(figures: dict, prefix: str = ""):
    for key, value in figures.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``spherectl`` command, with every subcommand."""
    parser = argparse.ArgumentParser(prog="spherectl", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"spherectl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="run the thesis checks (chapter 5.3) and closed-form limits")
    add_robot_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("params", help="show a parameter set, optionally save it as TOML")
    add_robot_arguments(p)
    p.add_argument("--out", type=Path, metavar="FILE.toml", help="write the parameters here")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("model", help="describe a model's state, inputs and constants")
    p.add_argument("--chart", default="simulation", help="simulation, analysis or thesis")
    p.add_argument("--drive", default="torque", help=f"drive joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--tilt", default="torque", help=f"tilt joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--errata", nargs="*", default=[], metavar="NAME",
                   help=f"thesis errata to switch on (thesis chart): {', '.join(ERRATA)}")
    p.set_defaults(func=_cmd_model)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spherectl`` console command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ParameterError, ModelSpecError, SimulationError) as exc:
        print(f"spherectl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

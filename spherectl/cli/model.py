"""``spherectl model``: describe a model's state, inputs and constants; ``--export DIR`` saves its CasADi
Functions for plain CasADi (:func:`spherectl.interop.casadi_files.save_casadi`)."""

from __future__ import annotations

from ..interop.casadi_files import save_casadi
from ..model.sphere import ERRATA, JOINT_MODES, ModelSpec, build_model
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``model`` subcommand to *subparsers*."""
    p = subparsers.add_parser("model", help="describe a model's state, inputs and constants")
    p.add_argument("--chart", default="simulation", help="simulation, analysis or thesis")
    p.add_argument("--drive", default="torque", help=f"drive joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--tilt", default="torque", help=f"tilt joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--errata", nargs="*", default=[], metavar="NAME",
                   help=f"thesis errata to switch on (thesis chart): {', '.join(ERRATA)}")
    p.add_argument("--export", type=path_argument, default=None, metavar="DIR",
                   help="save every CasADi Function (Function.save, <name>.casadi) and model.json (names, units, "
                        "the robot's parameters by name) into DIR, for use with plain CasADi")
    add_robot_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the description of the model *args* name (and save it with ``--export``, a folder the
    command line has checked and locked like any ``--out``); exit status 0."""
    spec = ModelSpec(chart=args.chart, drive=args.drive, tilt=args.tilt, errata=tuple(args.errata))
    # The robot is read (and so checked) before any work even when only --export uses it: a
    # --params/--set the command would otherwise ignore is still an error the user should see.
    robot = robot_from_arguments(args)
    built = build_model(spec)
    print(built.describe())
    print(f"derived and compiled in {built.build_seconds:.3f} s")
    if args.export is not None:
        for path in save_casadi(built, args.export, robot):
            print(f"wrote {path}")
    return 0

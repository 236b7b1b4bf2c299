"""``spherectl model``: describe a model's state, inputs and constants."""

from __future__ import annotations

from ..model.sphere import ERRATA, JOINT_MODES, ModelSpec, build_model

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``model`` subcommand to *subparsers*."""
    p = subparsers.add_parser("model", help="describe a model's state, inputs and constants")
    p.add_argument("--chart", default="simulation", help="simulation, analysis or thesis")
    p.add_argument("--drive", default="torque", help=f"drive joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--tilt", default="torque", help=f"tilt joint mode: {', '.join(JOINT_MODES)}")
    p.add_argument("--errata", nargs="*", default=[], metavar="NAME",
                   help=f"thesis errata to switch on (thesis chart): {', '.join(ERRATA)}")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the description of the model *args* name; exit status 0."""
    spec = ModelSpec(chart=args.chart, drive=args.drive, tilt=args.tilt, errata=tuple(args.errata))
    built = build_model(spec)
    print(built.describe())
    print(f"derived and compiled in {built.build_seconds:.3f} s")
    return 0

"""``spherectl params``: show a parameter set, optionally save it as TOML."""

from __future__ import annotations

from ..model.params import apply_assignments, save_params
from ..model.urdf import import_urdf, parse_mapping
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``params`` subcommand to *subparsers*."""
    p = subparsers.add_parser("params", help="show a parameter set, optionally save it as TOML")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, metavar="FILE.toml", help="write the parameters here")
    p.add_argument("--from-urdf", type=path_argument, metavar="FILE.urdf",
                   help="read the robot from a URDF (shell, hub, pendulum links; drive, steer joints); "
                        "--set still applies after it; the assumptions made are printed")
    p.add_argument("--urdf-map", action="append", default=[], metavar="ROLE=NAME",
                   help="URDF name of a role (shell, hub, pendulum, drive, steer, contact); default "
                        "RoboBall's names (repeatable)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the parameter set of *args* (and save it with ``--out``); exit status 0."""
    if args.from_urdf is not None:
        imported = import_urdf(args.from_urdf, parse_mapping(args.urdf_map))
        robot = apply_assignments(imported.params, args.assignments)
        print(f"# from {imported.source}; assumed:")
        for note in imported.assumptions:
            print(f"#   {note}")
    else:
        robot = robot_from_arguments(args)
    for key, value in robot.to_dict().items():
        print(f"{key:<18s} = {value}")
    print(f"{'total_mass':<18s} = {robot.total_mass:g} kg (derived)")
    print(f"{'com_displacement':<18s} = {robot.com_displacement:g} m below the centre (derived)")
    if args.out is not None:
        print(f"wrote {save_params(robot, args.out)}")
    return 0

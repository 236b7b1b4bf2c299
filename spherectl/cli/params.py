"""``spherectl params``: show a parameter set, optionally save it as TOML."""

from __future__ import annotations


from ..model.params import save_params
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``params`` subcommand to *subparsers*."""
    p = subparsers.add_parser("params", help="show a parameter set, optionally save it as TOML")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, metavar="FILE.toml", help="write the parameters here")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the parameter set of *args* (and save it with ``--out``); exit status 0."""
    robot = robot_from_arguments(args)
    for key, value in robot.to_dict().items():
        print(f"{key:<18s} = {value}")
    print(f"{'total_mass':<18s} = {robot.total_mass:g} kg (derived)")
    print(f"{'com_displacement':<18s} = {robot.com_displacement:g} m below the centre (derived)")
    if args.out is not None:
        print(f"wrote {save_params(robot, args.out)}")
    return 0

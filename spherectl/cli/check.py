"""``spherectl check``: the thesis checks (chapter 5.3) and the closed-form limits."""

from __future__ import annotations

from ..fileio import flatten
from .. import simulation
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``check`` subcommand to *subparsers*."""
    p = subparsers.add_parser("check", help="run the thesis checks (chapter 5.3) and closed-form limits")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the checks; exit status 0 when every check passes, 1 otherwise."""
    robot = robot_from_arguments(args)
    results = simulation.thesis_checks.run_checks(robot, progress=not args.quiet)
    path = simulation.thesis_checks.write_checks(results, robot, args.out)
    for r in results:
        print(f"[{'PASS' if r.passed else 'FAIL'}] {r.name}: {r.description}")
        for key, value in flatten(r.figures):
            print(f"         {key} = {value:.6g}" if isinstance(value, float) else f"         {key} = {value}")
    print(f"wrote {path}")
    return 0 if all(r.passed for r in results) else 1

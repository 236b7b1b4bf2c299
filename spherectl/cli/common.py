"""What every subcommand shares: the robot arguments, ranges, built-in file names."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .. import stability
from ..bounds import check_bound
from ..data import builtin_names, builtin_path
from ..exceptions import ParameterError
from ..model.params import PRESETS, RobotParams, robot_from_sources

__all__ = ["add_robot_arguments", "robot_from_arguments", "parse_range", "design_file"]


def path_argument(text: str) -> Path:
    """An argparse ``type`` for a file or folder path: an empty one (``--out ''``, which would
    mean the current folder) is refused."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not a path: give a file or folder name")
    return Path(text)


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--preset``, ``--params`` and ``--set`` to *parser*."""
    group = parser.add_argument_group("robot parameters")
    group.add_argument("--preset", default="thesis", metavar="NAME",
                       help=f"built-in parameter set: {', '.join(PRESETS)} (default: thesis)")
    group.add_argument("--params", type=path_argument, metavar="FILE.toml",
                       help="TOML parameter file (applied over the preset when it names one)")
    group.add_argument("--set", dest="assignments", action="append", default=[], metavar="FIELD=VALUE",
                       help="override one parameter, e.g. --set pendulum_mass=12 or "
                            "--set pendulum_inertia=0.05,0.05,0.05 (repeatable)")


def robot_from_arguments(args: argparse.Namespace, *, tables=(), assignments: bool = True) -> RobotParams:
    """The parameter set the arguments describe (:func:`~spherectl.model.params.robot_from_sources`:
    preset, then file, then *tables*, then ``--set`` unless *assignments* is False)."""
    return robot_from_sources(preset=args.preset, file=args.params, tables=tables,
                              assignments=args.assignments if assignments else ())


def parse_range(text: str, *, what: str = "--speeds") -> np.ndarray:
    """``START:STOP:N`` -> ``numpy.linspace(START, STOP, N)`` (N >= 2, START < STOP)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"{what} {text!r} must look like START:STOP:N, e.g. 0:10:200")
    try:
        start, stop = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ParameterError(f"{what} {text!r}: START and STOP must be numbers and N an integer") from None
    if not (np.isfinite(start) and np.isfinite(stop)) or stop <= start:
        raise ParameterError(f"{what} {text!r}: STOP must be a finite number greater than START")
    if n < 2:
        raise ParameterError(f"{what} {text!r}: N = {n} must be at least 2")
    check_bound("points", n, f"{what} {text!r}: N")
    return np.linspace(start, stop, n)


def design_file(text: str | Path, kind: str = "controllers") -> Path:
    """A design (or study) file argument: a path, or the name of a built-in file of *kind*
    (``lqr_cruise``, ``mpc_cruise``, ...), so an installed package runs its own designs."""
    path = Path(text)
    if path.is_dir():
        raise ParameterError(f"{text!r} is a directory; give a design or study .toml file or a built-in "
                             f"{kind[:-1]} name ({', '.join(builtin_names(kind))})")
    if path.is_file() or path.suffix == ".toml" and path.parent != Path("."):
        return path
    try:
        return builtin_path(kind, str(text))
    except FileNotFoundError:
        if path.suffix == ".toml":
            return path  # the reader names the missing file
        raise ParameterError(f"{text!r} is neither a file nor a built-in {kind[:-1]} "
                             f"({', '.join(builtin_names(kind))})") from None


def check_reachable_speeds(params: RobotParams, speeds, what: str = "--speeds") -> None:
    """Refuse, before any work, a speed grid reaching past the fastest steady straight rolling of
    *params* (:func:`~spherectl.stability.steady.max_straight_speed`: where the pendulum would have
    to stand horizontal against the rolling resistance)."""
    top = float(np.max(np.abs(speeds)))
    limit = stability.max_straight_speed(params)
    if top >= limit:
        raise ParameterError(f"{what}: a speed of {top:g} m/s is not possible for this robot: steady straight "
                             f"rolling needs |speed| < {limit:.6g} m/s (Mp g d / (f3 r), the pendulum horizontal)")

"""``spherectl mobility``: mobility limits (2.6), CMG figures (3.1.4, 3.2) and step climbs.

``spherectl mobility [--preset NAME] [--params FILE] [--set F=V] --out DIR [--quick]`` writes
``DIR/mobility.json`` and the plots of :func:`spherectl.mobility.report.write_mobility_outputs`.
``--preset prototype`` reproduces the claims of thesis chapter 3.2.
"""

from __future__ import annotations

import math

from ..exceptions import ParameterError
from .. import mobility
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``mobility`` subcommand to *subparsers* (see the module docstring)."""
    p = subparsers.add_parser("mobility", help="mobility limits (2.6), CMG figures (3.1.4, 3.2) and step climbs")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quick", action="store_true", help="coarse bisections (a few seconds)")
    p.add_argument("--steps", type=float, nargs="+", default=[0.10, 0.13], metavar="H",
                   help="step heights [m] for the CMG climbs (default: the thesis's 0.10 hole and 0.13 step)")
    p.add_argument("--gimbal-amplitude", type=float, default=15.0, metavar="DEG",
                   help="gimbal sweep from +A to -A [deg], 0 < A < 90 (default 15)")
    p.add_argument("--sweep-time", type=float, default=0.8, metavar="S", help="gimbal sweep duration [s] (default 0.8)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Compute and write the mobility report; exit status 0."""
    params = robot_from_arguments(args)
    if not 0.0 < args.gimbal_amplitude < 90.0:  # NaN fails it too
        raise ParameterError(f"--gimbal-amplitude {args.gimbal_amplitude!r} must satisfy 0 < A < 90 degrees")
    if not (math.isfinite(args.sweep_time) and 0.0 < args.sweep_time <= 60.0):
        raise ParameterError(f"--sweep-time {args.sweep_time!r} must be > 0 seconds, finite and at most 60")
    for h in args.steps:
        if not (math.isfinite(h) and 0.0 < h < 2 * params.shell_radius):
            raise ParameterError(f"--steps {h!r} must be a step height in metres, 0 < H < the shell's diameter "
                                 f"{2 * params.shell_radius:g} m")
    report = mobility.mobility_report(params, steps=tuple(args.steps), gimbal_amplitude=math.radians(args.gimbal_amplitude),
                             sweep_time=args.sweep_time, quick=args.quick)
    limits = report.limits
    paths = mobility.write_mobility_outputs(report, args.out)
    data = report.data
    pa = data["pendulum_alone"]
    print(f"x = {limits.com_displacement:.4g} m = {limits.displacement_ratio:.4f} R: max incline "
          f"{limits.max_incline_deg:.2f} deg, max step {100 * limits.max_step:.3f} cm = {limits.max_step_ratio:.4f} R, "
          f"usable volume {100 * limits.usable_volume_fraction:.1f} %")
    print(f"pendulum alone: simulated max step {100 * pa['simulated_max_step']:.3f} cm "
          f"({pa['simulated_over_closed_form']:.4f} x closed form)")
    for entry in data["cmg_climbs"]:
        w, wo = entry["with_cmg"], entry["without_cmg"]
        time = "" if w["climb_time"] is None else f" in {w['climb_time']:.2f} s"
        mu = "" if w["required_friction"] is None else f", needs mu >= {w['required_friction']:.2f}"
        print(f"step {100 * entry['step_height']:.1f} cm: with CMGs {w['outcome']}{time}{mu}; without {wo['outcome']}")
    print(data["cmg"]["verdict"])
    for path in paths:
        print(f"wrote {path}")
    return 0

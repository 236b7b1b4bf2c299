"""The ``spherectl sweep`` command: eigenvalues of straight rolling over speed, and onset maps.

``spherectl sweep [--preset NAME] [--params FILE] [--set FIELD=VALUE ...] --tilt locked|passive|servo
--speeds START:STOP:N [--param AXIS=START:STOP:N [--param ...]] [--servo-kp KP --servo-kd KD]
--out DIR`` writes ``DIR/sweep.json`` (keys ``speeds`` [m/s], ``eigenvalues`` (per speed a list
of ``[real, imag]``, tracked mode by mode), ``modes``, ``onset_speeds`` [m/s, ascending],
``parameters``, ...), ``DIR/sweep.csv`` and the plots ``eigenvalues_vs_speed.png`` and
``eigenvalue_loci.png``. With one or two ``--param`` axes it also computes the lowest onset
speed over them: the JSON then holds it under ``map`` and ``map.csv``, ``map.png`` are written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..bounds import check_bound
from ..exceptions import ParameterError
from .. import stability
from ..stability.axes import PARAMETER_AXES, SWEEP_TILT_MODES, check_axis_name
from .common import add_robot_arguments, check_reachable_speeds, parse_range, path_argument, robot_from_arguments

__all__ = ["register", "parse_axis", "run"]


def parse_axis(text: str) -> tuple[str, np.ndarray]:
    """``AXIS=START:STOP:N`` -> ``(AXIS, values)``; AXIS one of :data:`~spherectl.stability.axes.PARAMETER_AXES`."""
    if "=" not in text:
        raise ParameterError(f"--param {text!r} must look like AXIS=START:STOP:N, e.g. "
                             "pendulum_offset=0.05:0.2:20; axes: " + ", ".join(PARAMETER_AXES))
    name, _, rng = text.partition("=")
    name = name.strip()
    check_axis_name(name)
    return name, parse_range(rng, what=f"--param {name}=")


def run(args: argparse.Namespace) -> int:
    """Run the command for parsed *args*; returns the exit status."""
    params = robot_from_arguments(args)
    speeds = parse_range(args.speeds)
    check_reachable_speeds(params, speeds)
    axes = [parse_axis(a) for a in args.param]
    if len(axes) > 2:
        raise ParameterError(f"--param given {len(axes)} times: a map takes one or two axes")
    if len({name for name, _ in axes}) != len(axes):
        raise ParameterError("--param: the two axes must be different parameters")
    if axes:
        check_bound("map_points", speeds.size * int(np.prod([v.size for _, v in axes])),
                    "--param axes x --speeds: the map's point count")
    for flag, value in (("--servo-kp", args.servo_kp), ("--servo-kd", args.servo_kd)):
        if value is not None and not (np.isfinite(value) and value >= 0):
            raise ParameterError(f"{flag} {value!r} must be a finite number >= 0")
    gains = dict(servo_kp=args.servo_kp, servo_kd=args.servo_kd)
    sweep = stability.speed_sweep(params, speeds, args.tilt, **gains)
    out = Path(args.out)
    extra = {}
    if axes:
        result = stability.parameter_sweep(params, axes, speeds, args.tilt, progress=not args.quiet, **gains)
        result.save(out, name="map")
        result.plot(out, name="map")
        extra["map"] = result.to_dict()
    paths = sweep.save(out, extra=extra)
    sweep.plot(out)
    print(f"straight rolling, tilt {args.tilt}: {speeds.size} speeds from {speeds[0]:g} to {speeds[-1]:g} m/s, "
          f"largest steady-motion residual {np.max(sweep.residuals):.1e} 1/s^2")
    if sweep.onsets:
        for o in sweep.onsets:
            print(f"  onset at {o.speed:.7f} m/s: {o.direction} ({o.label}, eigenvalue "
                  f"{o.eigenvalue.real:+.4g} {o.eigenvalue.imag:+.4g}j 1/s)")
    else:
        state = "stable" if sweep.growth_rates[-1] <= 0 else "unstable"
        print(f"  no onset in the speed range: {state} throughout (largest real part "
              f"{np.max(sweep.growth_rates):.4g} 1/s)")
    if axes:
        finite = extra["map"]["onset_speed"]
        flat = [v for v in np.ravel(np.array(finite, dtype=object)) if v is not None]
        print(f"  map over {' x '.join(n for n, _ in axes)}: onset speeds from "
              f"{min(flat) if flat else float('nan'):.4g} to {max(flat) if flat else float('nan'):.4g} m/s "
              f"({len(flat)} of {np.size(np.array(finite, dtype=object))} points have one)")
    print(f"wrote {paths['json']}, {paths['csv']} and plots in {out}")
    return 0


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand to *subparsers*."""
    p = subparsers.add_parser("sweep", help="eigenvalues of straight rolling over speed; onset-speed maps",
                              description=__doc__.splitlines()[0])
    add_robot_arguments(p)
    p.add_argument("--tilt", required=True, choices=SWEEP_TILT_MODES, help="tilt joint mode")
    p.add_argument("--speeds", required=True, metavar="START:STOP:N", help="speed grid [m/s], e.g. 0:10:200")
    p.add_argument("--param", action="append", default=[], metavar="AXIS=START:STOP:N",
                   help="parameter axis of an onset-speed map (once or twice); axes: " + ", ".join(PARAMETER_AXES))
    p.add_argument("--servo-kp", type=float, default=None, metavar="KP", help="tilt servo stiffness [N m/rad]")
    p.add_argument("--servo-kd", type=float, default=None, metavar="KD", help="tilt servo damping [N m s/rad]")
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)

"""``spherectl identify STUDY.toml --out DIR`` and ``spherectl validate --params FILE --log LOG.toml --out DIR``
(issue 15 items 4 and 5; docs/guide/identify.md)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .. import identification as ident  # lazy package: its modules load when a command runs, not with the CLI
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run_identify", "run_validate"]


def register(subparsers) -> None:
    """Add the ``identify`` and ``validate`` subcommands to *subparsers*."""
    p = subparsers.add_parser("identify", help="fit model parameters to measured logs (grey-box identification)")
    p.add_argument("study", type=Path, metavar="STUDY.toml", help="the study: free parameters, logs, experiment")
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--compiled", action="store_true",
                   help="evaluate the residual and its exact Jacobian through a C build (cached): on the stand "
                        "forward sensitivities in a C loop (built in seconds) and a Levenberg-Marquardt iteration; "
                        "on the ground a C build of the single-shooting chain (minutes)")
    p.set_defaults(func=run_identify)
    v = subparsers.add_parser("validate", help="the fit of a parameter set on logs, without fitting it")
    add_robot_arguments(v)
    v.add_argument("--log", type=Path, required=True, action="append", metavar="LOG.toml",
                   help="a log mapping (repeatable); every segment of it is validated")
    v.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    v.add_argument("--measured-initial", action="store_true",
                   help="start from the measured first sample instead of estimating each segment's initial state")
    v.add_argument("--offset", action="append", default=[], metavar="SIGNAL",
                   help="also estimate a constant sensor offset of SIGNAL (repeatable; with estimated initial states)")
    v.add_argument("--dt", type=float, default=0.02, help="resampling step [s] (default 0.02)")
    v.set_defaults(func=run_validate)


def run_identify(args) -> int:
    """Run an identification study; exit status 0."""
    study = ident.load_study(args.study)
    problem = ident.build_problem(study)
    result = ident.identify(problem, compiled=args.compiled)
    paths = ident.write_identification(problem, result, args.out, extra={"study": str(args.study)})
    for name, value, err in zip(result.names, result.values, result.standard_errors):
        print(f"{name:<22s} = {value:.6g} +- {err:.2g}")
    for s, v in result.offsets.items():
        print(f"{'offset.' + s:<22s} = {v:.6g} +- {result.offset_errors[s]:.2g}")
    for fit in result.fits:
        print(f"fit {fit['segment']}: " + ", ".join(f"{s} {fit[s]['fit_percent']:.1f} %" for s in problem.signals))
    print(f"{result.status} in {result.iterations} iterations, {result.seconds:.2f} s; wrote "
          + ", ".join(str(p) for p in paths.values()))
    return 0


def run_validate(args) -> int:
    """Validate a parameter set on logs; exit status 0."""
    params = robot_from_arguments(args)
    logs = [ident.read_log(path) for path in args.log]
    experiment = logs[0].mapping.experiment
    study = ident.Study(path=Path("."), experiment=experiment, base=params, drive="locked", tilt="passive", dt=args.dt,
                  shooting_interval=10 * args.dt, substeps=4, offsets=tuple(args.offset), fixed_initial=(),
                  signals=None, free=[], sigma={}, logs=[(log, list(range(len(log.segments)))) for log in logs])
    if experiment == "ground":
        study = replace(study, fixed_initial=("x", "y", "heading", "spin"))
    problem = ident.build_problem(study)
    result = ident.validate(problem, estimate_initial=not args.measured_initial)
    paths = ident.write_identification(problem, result, args.out, kind="validation",
                                 extra={"logs": [str(p) for p in args.log]})
    for fit in result.fits:
        print(f"fit {fit['segment']}: " + ", ".join(f"{s} {fit[s]['fit_percent']:.1f} %" for s in problem.signals))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0

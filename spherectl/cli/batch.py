"""The ``spherectl batch`` command: run (or resume) a batch study described in a TOML file.

``spherectl batch STUDY.toml --out DIR [--workers N] [--scheduler ADDRESS]
[--backend inprocess|processes|dask] [--preset NAME] [--params FILE] [--set FIELD=VALUE ...]
[--criterion FIGURE] [--no-plots] [--allow-plugin MODULE ...] [--quiet]``

The study file's schema is in :mod:`spherectl.studies.study`; what lands in ``DIR`` (``study.json``,
``records.jsonl`` streamed as samples finish, ``summary.json``, ``records.csv``, plots) in
:mod:`spherectl.studies.run`. Run the same command again to resume an interrupted study. The
robot a study starts from is ``--preset``/``--params``, then the study's ``[robot]`` table (a
``preset`` there replaces the command's), then ``--set``. Backends: ``processes`` (the default,
one worker per core), ``inprocess``, ``dask`` (a loopback ``LocalCluster`` it starts itself, or
the scheduler at ``--scheduler``, which implies it; an unreachable one fails within seconds).
A study names a registered task kind; a user task comes from an installed ``spherectl.tasks``
entry point or from a module allowed with ``--allow-plugin MODULE`` (``kind = "MODULE:function"``).
"""

from __future__ import annotations

import argparse

from ..bounds import check_bound
from ..exceptions import ParameterError
from ..studies.backends import BACKENDS
from .. import studies
from .common import add_robot_arguments, design_file, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run the command for parsed *args*; returns the exit status (0, or 1 if no sample succeeded)."""
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers {args.workers} must be at least 1")
    if args.workers is not None:
        check_bound("workers", args.workers, "--workers")
    backend = args.backend
    if args.scheduler is not None:
        if backend not in (None, "dask"):
            raise ParameterError(f"--scheduler {args.scheduler} needs --backend dask (got --backend {backend})")
        backend = "dask"
    backend = backend or "processes"
    if backend == "inprocess" and args.workers not in (None, 1):
        raise ParameterError(f"--workers {args.workers}: the inprocess backend runs one sample at a time; use "
                             "--backend processes or dask")
    for module in args.allow_plugin:
        studies.allow_plugin(module)
    base = robot_from_arguments(args, assignments=False)
    study = studies.load_study(design_file(args.study, "studies"), base=base, assignments=args.assignments)
    print(f"study {study.name!r}: {study.n_samples} samples ({study.method}) of task {study.task!r} over "
          f"{', '.join(study.axes)} -> {args.out}")
    run = studies.run_study(study, args.out, backend=backend, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.quiet, plots=not args.no_plots, criterion=args.criterion)
    s = run.summary
    print(f"{run.backend}: ran {run.ran} samples in {run.seconds:.2f} s"
          + (f" ({run.throughput:.3g} samples/s)" if run.ran else "")
          + (f", {run.resumed} resumed from an earlier run" if run.resumed else ""))
    print("status: " + ", ".join(f"{k} {v}" for k, v in s["counts"].items()))
    for name, dist in s["figures"].items():
        if dist["kind"] == "number":
            print(f"  {name}: median {dist['median']:.6g}, 5-95 % {dist['p05']:.6g} .. {dist['p95']:.6g} "
                  f"({dist['count']} values)")
        elif dist["kind"] == "boolean":
            lo, hi = dist["ci95"]
            print(f"  {name}: holds in {dist['probability']:.1%} of {dist['evaluated']} evaluated samples "
                  f"(95 % {lo:.1%} .. {hi:.1%})")
    for err in s["errors"][:3]:
        print(f"  {err['count']} x {err['error'][:160]}")
    for key, path in run.files.items():
        print(f"wrote {path}")
    return 0 if s["counts"]["ok"] or not s["finished"] else 1


def register(subparsers) -> None:
    """Add the ``batch`` subcommand."""
    p = subparsers.add_parser("batch", help="run or resume a batch study (Monte Carlo, design space) from a TOML file",
                              description=__doc__.splitlines()[0])
    p.add_argument("study", metavar="STUDY.toml", help="the study file (schema: spherectl.studies.study) or a built-in study name")
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder (run again to resume)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="where samples run (default: processes; dask with --scheduler)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="workers (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (implies --backend dask)")
    p.add_argument("--criterion", default=None, metavar="FIGURE",
                   help="a boolean figure marking the failure region in the plots")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--allow-plugin", action="append", default=[], metavar="MODULE",
                   help="let the study name MODULE:function as its task kind (repeatable); a study file "
                        "alone never imports code")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_robot_arguments(p)
    p.set_defaults(func=run)

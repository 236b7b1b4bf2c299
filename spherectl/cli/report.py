"""The ``spherectl report`` command: the whole analysis of one robot design in one page.

``spherectl report [--preset NAME] [--params FILE.toml] [--set FIELD=VALUE ...] --out DIR
[--fresh] [--force] [--quick] [--compare DIR_A DIR_B] [--lqr-design FILE.toml] [--sweep-speeds START:STOP:N] [--quiet] [--workers N] [--scenario-workers N]`` runs the
stages of :mod:`spherectl.report` with a progress bar each (the uncached stages at once on one worker
process per idle core, at most one per stage, :func:`spherectl.report.auto_workers`; ``--workers 1``: in
turn, here) and writes ``DIR/index.html`` (one
self-contained page), ``DIR/report.json`` (every figure of the page), ``DIR/figures/`` and
``DIR/cache/``. ``--compare DIR_A DIR_B`` instead writes ``DIR/compare.html``: two finished reports
side by side, the differences highlighted. A folder that holds another robot's report is refused
unless ``--force`` is given. A re-run reuses the finished stages whose inputs are unchanged; ``--fresh``
recomputes all. Exit status 0 when every stage completed (failed design criteria are results,
shown on the page and listed on the terminal), 1 when a stage could not complete, or with
``--strict`` also when a criterion failed; 2 for bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import report
from ..bounds import check_bound
from ..exceptions import ParameterError
from .common import add_robot_arguments, check_reachable_speeds, parse_range, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``report`` subcommand to *subparsers*."""
    p = subparsers.add_parser("report", help="the whole analysis in one self-contained page (the main job)")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--fresh", action="store_true", help="recompute every stage, ignoring the cache")
    p.add_argument("--force", action="store_true",
                   help="write into DIR even when it holds the report of another robot (refused otherwise)")
    p.add_argument("--quick", action="store_true",
                   help="reduced grids and scenarios (spherectl.report.ReportSettings.quick)")
    p.add_argument("--lqr-design", type=path_argument, metavar="FILE.toml", default=None,
                   help="LQR design file (default: controllers/lqr_cruise.toml)")
    p.add_argument("--sweep-speeds", metavar="START:STOP:N", default=None,
                   help="speeds of the eigenvalue sweeps (default 0:10:401)")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("DIR_A", "DIR_B"), default=None,
                   help="put two finished reports side by side (differences highlighted) in DIR/compare.html; "
                        "computes nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="stages computed at once, each in a worker process (default: one per idle core, at most one "
                        "per stage to compute; 1: here, in turn; same results)")
    p.add_argument("--scenario-workers", type=int, default=None, metavar="N",
                   help="worker processes for the verification scenarios inside the LQR and MPC stages (default 1: "
                        "in turn; same results; applies to stages computed here, i.e. with --workers 1 or one stage to compute)")
    p.add_argument("--strict", action="store_true",
                   help="exit status 1 when any criterion fails (default: only when a stage fails)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``spherectl report`` for parsed *args*; returns the exit status."""
    if args.compare is not None:
        page, data = report.write_comparison(*args.compare, args.out)
        print(f"wrote {page} and {data}")
        return 0
    params = robot_from_arguments(args)
    changes = {}
    if args.lqr_design is not None:
        changes["lqr_design"] = args.lqr_design
    if args.sweep_speeds is not None:
        speeds = parse_range(args.sweep_speeds, what="--sweep-speeds")
        changes["sweep_speeds"] = (float(speeds[0]), float(speeds[-1]), int(speeds.size))
    settings = report.ReportSettings.quick(**changes) if args.quick else report.ReportSettings(**changes)
    start, stop, _ = settings.sweep_speeds
    check_reachable_speeds(params, [start, stop], "--sweep-speeds" if args.sweep_speeds is not None else
                           f"the default sweep speeds {start:g}:{stop:g} (give --sweep-speeds)")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers} is not allowed: an integer >= 1")
    if args.workers is not None:
        check_bound("workers", args.workers, "--workers")
    if args.scenario_workers is not None and args.scenario_workers < 1:
        raise ParameterError(f"--scenario-workers = {args.scenario_workers} is not allowed: an integer >= 1")
    if args.scenario_workers is not None:
        check_bound("workers", args.scenario_workers, "--scenario-workers")
    result = report.run_report(params, args.out, settings, fresh=args.fresh, progress=not args.quiet,
                               workers=args.workers, force=args.force, scenario_workers=args.scenario_workers)
    for r in result.records:
        state = ("PASS" if r.passed else "FAIL") if r.status == "completed" else "FAILED"
        origin = "reused" if r.cached else f"{r.seconds:.1f} s"
        print(f"[{state}] {r.name:<9s} {r.title} ({origin})" + (f": {r.reason}" if r.reason else ""))
        if r.status == "completed":
            for c in r.output.criteria:
                if c["passed"] is False:
                    print(f"         FAIL {c['name']}: {c['criterion']}")
    print(f"{len(result.ran)} stage(s) computed, {len(result.reused)} reused, {result.wall_seconds:.1f} s; "
          f"wrote {Path(args.out) / 'index.html'} and {Path(args.out) / 'report.json'}")
    completed = all(r.status == "completed" for r in result.records)
    failed = [f"{r.name}.{c['name']}" for r in result.records if r.status == "completed"
              for c in r.output.criteria if c["passed"] is False]
    if failed:
        print(f"{len(failed)} criterion(s) failed: {', '.join(failed)}")
    if not completed:
        return 1
    return 1 if (args.strict and failed) else 0

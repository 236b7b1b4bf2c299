"""``spherectl design lqr|mpc FILE.toml --out DIR``: a controller design from a TOML design file.

``spherectl design lqr FILE.toml [--preset NAME] [--params FILE] [--set FIELD=VALUE ...] --out DIR
[--scenarios NAME ...] [--no-verify]`` runs :func:`spherectl.control.lqr_design.run_lqr_design`;
``spherectl design mpc FILE.toml ... [--scenarios NAME ...] [--limit-scenarios NAME ...]`` runs
:func:`spherectl.control.mpc.design.run_mpc_design`. FILE is a path or the name of a built-in
design (``lqr_cruise``, ``mpc_cruise``, ``nmpc_track``).

Exit status 0 when the design passes (LQR: stable at every grid speed and midpoint and every
scenario passes; MPC: every hard limit honoured and every scenario passes), 1 otherwise, 2 for
bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from .. import control
from .common import add_robot_arguments, design_file, path_argument, robot_from_arguments

__all__ = ["register", "run_lqr", "run_mpc"]


def register(subparsers) -> None:
    """Add the ``design`` group with its methods ``lqr`` and ``mpc``."""
    p = subparsers.add_parser("design", help="design a controller from a TOML design file")
    methods = p.add_subparsers(dest="method", required=True, metavar="METHOD")
    p = methods.add_parser("lqr", help="gain-scheduled LQR on drive and tilt, verified in nonlinear simulation")
    p.add_argument("design_file", metavar="FILE.toml",
                   help="design file or built-in design name (e.g. controllers/lqr_cruise.toml, lqr_cruise)")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--scenarios", nargs="*", default=None, metavar="NAME",
                   help="verification scenarios to run (default: all)")
    p.add_argument("--no-verify", action="store_true", help="design and check only, no closed-loop simulation")
    p.set_defaults(func=run_lqr)
    p = methods.add_parser("mpc", help="linear or nonlinear MPC on drive and tilt, verified beside the LQR")
    p.add_argument("design_file", metavar="FILE.toml",
                   help="design file or built-in design name (e.g. controllers/mpc_cruise.toml, mpc_cruise)")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--scenarios", nargs="*", default=None, metavar="NAME",
                   help="LQR-issue scenarios to run (default: the design file's)")
    p.add_argument("--limit-scenarios", nargs="*", default=None, metavar="NAME",
                   help="limit scenarios to run (default: the design file's)")
    p.set_defaults(func=run_mpc)


def run_lqr(args: argparse.Namespace) -> int:
    """Run ``spherectl design lqr`` for parsed *args*; returns the exit status."""
    params = robot_from_arguments(args)
    config = control.load_lqr_config(design_file(args.design_file))
    run = control.run_lqr_design(params, config, args.out, scenarios=args.scenarios, verify_closed_loop=not args.no_verify)
    checks = run.checks
    print(f"designed {len(run.schedule.designs)} grid speeds 0..{config.top_speed:g} m/s in "
          f"{run.schedule.design_seconds:.2f} s; frozen-speed closed loop {'stable' if run.stable else 'NOT stable'} "
          f"at every grid speed and midpoint (largest real part {max(c.max_real_continuous for c in checks):.3g} 1/s, "
          f"largest |z| {max(c.max_abs_discrete for c in checks):.6f})")
    if not args.no_verify:
        print(run.report.summary())
    out = Path(args.out)
    print(f"wrote {out / 'design.json'}, {out / 'verification.json'} and plots")
    return 0 if run.passed else 1


def run_mpc(args: argparse.Namespace) -> int:
    """Run ``spherectl design mpc`` for parsed *args*: exit status 0 when every hard limit is
    honoured and every scenario passes, else 1."""
    params = robot_from_arguments(args)
    config = control.load_mpc_config(design_file(args.design_file))
    if args.scenarios is not None or args.limit_scenarios is not None:
        config = dataclasses.replace(
            config, scenarios=tuple(config.scenarios if args.scenarios is None else args.scenarios),
            limit_scenarios=tuple(config.limit_scenarios if args.limit_scenarios is None else args.limit_scenarios))
    run = control.run_mpc_design(params, config, args.out)
    print(run.report.summary())
    for name, v in run.comparison.items():
        m, q = v["mpc"], v["lqr"]
        print(f"[{'OK' if m['hard_limits_honoured'] else 'VIOLATED'}] {name}: MPC peak tilt {m['peak_tilt_deg']:.2f} deg, "
              f"pitch {m['peak_pendulum_pitch_deg']:.2f} deg, rms speed err {m['rms_speed_error_m_s']:.3f} m/s | LQR "
              f"peak tilt {q['peak_tilt_deg']:.2f} deg, pitch {q['peak_pendulum_pitch_deg']:.2f} deg, rms speed err "
              f"{q['rms_speed_error_m_s']:.3f} m/s; MPC solve median "
              f"{1e3 * m['solve_time']['median_s']:.2f} ms, p95 {1e3 * m['solve_time']['p95_s']:.2f} ms, "
              f"fallbacks {m['solve_time']['fallbacks']}")
    out = Path(args.out)
    print(f"wrote {out / 'design.json'}, {out / 'verification.json'} and plots")
    return 0 if run.passed else 1

"""The ``spherectl design`` command group: controller designs from a TOML design file.

``spherectl design lqr FILE.toml [--preset NAME] [--params FILE] [--set FIELD=VALUE ...] --out DIR
[--scenarios NAME ...] [--no-verify]`` designs the gain-scheduled LQR of the file
(:class:`~spherectl.schedule.LqrConfig`, e.g. ``controllers/lqr_cruise.toml``), checks the
frozen-speed closed loop at every grid speed and midpoint, computes the loop margins, runs the
closed-loop verification scenarios on the nonlinear model (:mod:`spherectl.verification`) and
writes, atomically:

* ``DIR/design.json`` -- for every grid speed the gain matrices with ``state_names`` and
  ``input_names``, the operating point (state and torques), each state's definition and unit,
  the control law in words, the frozen-speed eigenvalues and the table the controller runs on
  (:func:`~spherectl.schedule.load_schedule` reads it back);
* ``DIR/verification.json`` -- per scenario the criterion, the metrics and pass/fail, and the
  margins per grid speed;
* ``DIR/eigenvalues_vs_speed.png`` (closed-loop beside open-loop), ``DIR/verification_*.png``
  (time histories).

Exit status 0 when the loop is stable everywhere and every scenario passes, 1 otherwise, 2 for
bad input.

**Adding a design method** (the MPC issue): write a module with ``register_design(subparsers)``
that adds its parser to the ``design`` group's subparsers and sets ``func``; append the module's
name to :data:`DESIGN_METHOD_MODULES`. ``spherectl design METHOD ...`` then dispatches to it.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import numpy as np

from .cli import add_robot_arguments, robot_from_arguments
from .exceptions import ParameterError

__all__ = ["register", "register_lqr", "run_lqr_design", "plot_eigenvalues", "DESIGN_METHOD_MODULES"]

DESIGN_METHOD_MODULES: tuple[str, ...] = ("spherectl.mpc_design",)
"""Further modules with ``register_design(subparsers)``, each adding one ``spherectl design METHOD``."""


def register(subparsers) -> None:
    """Add the ``design`` group with its methods (``lqr`` and those of :data:`DESIGN_METHOD_MODULES`)."""
    p = subparsers.add_parser("design", help="design a controller from a TOML design file")
    methods = p.add_subparsers(dest="method", required=True, metavar="METHOD")
    register_lqr(methods)
    for name in DESIGN_METHOD_MODULES:
        importlib.import_module(name).register_design(methods)


def register_lqr(methods) -> None:
    """Add ``spherectl design lqr``."""
    p = methods.add_parser("lqr", help="gain-scheduled LQR on drive and tilt, verified in nonlinear simulation")
    p.add_argument("design_file", type=Path, metavar="FILE.toml", help="design file (e.g. controllers/lqr_cruise.toml)")
    add_robot_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--scenarios", nargs="*", default=None, metavar="NAME",
                   help="verification scenarios to run (default: all)")
    p.add_argument("--no-verify", action="store_true", help="design and check only, no closed-loop simulation")
    p.set_defaults(func=run_lqr_design)


def run_lqr_design(args: argparse.Namespace) -> int:
    """Run ``spherectl design lqr`` for parsed *args*; returns the exit status."""
    from .model import ModelSpec, build_model
    from .schedule import ScheduledLqr, design_schedule, load_lqr_config
    from .verification import SCENARIOS, VerificationReport, loop_margins, verify

    params = robot_from_arguments(args)
    config = load_lqr_config(args.design_file)
    scenarios = SCENARIOS if args.scenarios is None else tuple(args.scenarios)
    for name in scenarios:
        if name not in SCENARIOS:
            from .exceptions import did_you_mean

            raise ParameterError(f"--scenarios {name!r} is not a scenario{did_you_mean(name, SCENARIOS)}; "
                                 f"scenarios: {', '.join(SCENARIOS)}")
    schedule = design_schedule(params, config)
    out = Path(args.out)
    schedule.save(out / "design.json")
    checks = schedule.stability()
    plot_eigenvalues(checks, out / "eigenvalues_vs_speed.png")
    margins = loop_margins(schedule)
    stable = all(c.stable for c in checks)
    print(f"designed {len(schedule.designs)} grid speeds 0..{config.top_speed:g} m/s in {schedule.design_seconds:.2f} s; "
          f"frozen-speed closed loop {'stable' if stable else 'NOT stable'} at every grid speed and midpoint "
          f"(largest real part {max(c.max_real_continuous for c in checks):.3g} 1/s, largest |z| "
          f"{max(c.max_abs_discrete for c in checks):.6f})")
    if args.no_verify:
        report = VerificationReport(f"ScheduledLqr {config.name}", [], margins)
    else:
        model = build_model(ModelSpec(chart="simulation", drive="torque", tilt="torque"))
        controller = ScheduledLqr(schedule.table(), model)
        report = verify(controller, params, scenarios=scenarios, description=f"ScheduledLqr {config.name}",
                        margins=margins)
        print(report.summary())
    report.save(out)
    print(f"wrote {out / 'design.json'}, {out / 'verification.json'} and plots")
    return 0 if stable and report.passed else 1


def plot_eigenvalues(checks, path: Path) -> Path:
    """Real parts and frequencies of the closed-loop (frozen-speed, continuous) and open-loop
    eigenvalues against speed."""
    from .trajectory import _pyplot, _save

    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for c in checks:
        for ev, style, label in ((c.eigenvalues_open_loop, "x", "open loop"),
                                 (c.eigenvalues_continuous, "o", "closed loop (LQR)")):
            v = np.full(len(ev), c.speed)
            axes[0].plot(v, ev.real, style, ms=4, color="tab:red" if style == "x" else "tab:blue", label=label)
            axes[1].plot(v, np.abs(ev.imag), style, ms=4, color="tab:red" if style == "x" else "tab:blue")
    handles, labels = axes[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    axes[0].legend(unique.values(), unique.keys())
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set_ylabel("real part [1/s]")
    axes[1].set_ylabel("|imaginary part| [rad/s]")
    axes[1].set_xlabel("forward speed [m/s]")
    axes[0].set_title("eigenvalues of straight rolling: open loop (tilt torque held) and frozen-speed LQR")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _save(fig, path)

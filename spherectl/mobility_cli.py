"""The ``spherectl mobility`` command and the mobility report: limits, CMG figures and step climbs.

``spherectl mobility [--preset NAME] [--params FILE] [--set F=V] --out DIR [--quick]`` writes
``DIR/mobility.json`` (the report of :func:`mobility_report`) and the plots: ``mobility_limits.png``
(thesis figure 2-18), ``limit_geometry.png`` (figure 2-17) and one ``climb_*.png`` per CMG climb.
``--preset prototype`` reproduces the claims of thesis chapter 3.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .cmg import CMGPair, prototype_cmg, prototype_cmg_figures
from .exceptions import ParameterError
from .mobility import (MobilityLimits, max_incline, max_step_from_rest, mobility_limits, plot_limit_geometry,
                       plot_mobility_limits, usable_volume_fraction, write_json_atomic)
from .params import RobotParams
from .stepclimb import (StepClimbSetup, cmg_climb_setup, max_climbable_step, simulate_step_climb,
                        static_friction_bound)

__all__ = ["register", "MobilityReport", "mobility_report", "write_mobility_outputs", "THESIS_MOBILITY_FIGURES"]

THESIS_MOBILITY_FIGURES = {
    "volume_fraction": {"1/3": 0.56, "1/2": 0.34, "2/3": 0.16},
    "incline_deg_at_R/2": 30.0,
    "step_ratio_at_R/2": 0.14,
    "prototype_incline_deg": 20.0,
    "prototype_step_ratio": 0.06,
    "prototype_step_m": 0.014,
    "prototype_radius_m": 0.23,
    "prototype_displacement_m": 0.08,
    "cmg_hole_depth_m": 0.10,
    "cmg_step_height_m": 0.13,
    "cmg_climb_time_s": "about 0.5 (hole) to 1.0 (step)",
}
"""The figures thesis chapters 2.6 and 3.2 quote (rounded as printed)."""


@dataclass
class MobilityReport:
    """The result of :func:`mobility_report`.

    Attributes
    ----------
    data : dict
        The JSON-ready report (what ``mobility.json`` holds).
    limits : MobilityLimits
        The robot's chapter 2.6 limits.
    climbs : list of StepClimbResult
        The CMG climbs, one per step height, with their time series (for the plots).
    """

    data: dict
    limits: MobilityLimits
    climbs: list = field(default_factory=list)


def register(subparsers) -> None:
    """Add the ``mobility`` subcommand to *subparsers* (see the module docstring)."""
    from .cli import add_robot_arguments

    p = subparsers.add_parser("mobility", help="mobility limits (2.6), CMG figures (3.1.4, 3.2) and step climbs")
    add_robot_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quick", action="store_true", help="coarse bisections (a few seconds)")
    p.add_argument("--steps", type=float, nargs="+", default=[0.10, 0.13], metavar="H",
                   help="step heights [m] for the CMG climbs (default: the thesis's 0.10 hole and 0.13 step)")
    p.add_argument("--gimbal-amplitude", type=float, default=15.0, metavar="DEG",
                   help="gimbal sweep from +A to -A [deg], 0 < A < 90 (default 15)")
    p.add_argument("--sweep-time", type=float, default=0.8, metavar="S", help="gimbal sweep duration [s] (default 0.8)")
    p.set_defaults(func=_cmd_mobility)


def mobility_report(params: RobotParams, *, cmg: CMGPair | None = None, steps=(0.10, 0.13),
                    gimbal_amplitude: float = math.radians(15.0), sweep_time: float = 0.8,
                    quick: bool = False) -> dict:
    """Everything ``spherectl mobility`` reports for *params*, as a JSON-ready dict.

    Parameters
    ----------
    params : RobotParams
        The robot.
    cmg : CMGPair, optional
        The CMG pair; the prototype's (:func:`~spherectl.cmg.prototype_cmg`) if None.
    steps : sequence of float
        Step heights [m] climbed with the CMG manoeuvre (and tried without the pair).
    gimbal_amplitude : float
        [rad], the sweep's amplitude (:func:`~spherectl.stepclimb.cmg_climb_setup`).
    sweep_time : float
        [s], the sweep's duration.
    quick : bool
        Coarse bisections (tolerance 0.5 mm instead of 0.02 mm) and no slip re-runs.

    Returns
    -------
    MobilityReport
        Its ``data`` has ``limits``, ``thesis_reference``, ``cmg``, ``pendulum_alone`` and
        ``cmg_climbs`` sections (SI units; each climb's ``outcome``, ``climb_time``,
        ``required_friction``, ...).
    """
    cmg = prototype_cmg() if cmg is None else cmg
    if len(steps) == 0:
        raise ParameterError("steps = [] : give at least one step height for the CMG climbs")
    limits = mobility_limits(params)
    r = params.shell_radius
    tolerance = 5e-4 if quick else 2e-5
    h_max = limits.max_step
    below = simulate_step_climb(params, StepClimbSetup(step_height=0.98 * h_max), samples_per_second=50.0)
    above = simulate_step_climb(params, StepClimbSetup(step_height=1.02 * h_max), samples_per_second=50.0)
    climbed_max = max_climbable_step(params, StepClimbSetup(step_height=h_max, duration=6.0),
                                     low=0.9 * h_max, high=1.1 * h_max, tolerance=tolerance)
    pendulum_alone = {
        "closed_form_max_step": h_max,
        "simulated_max_step": climbed_max,
        "simulated_over_closed_form": climbed_max / h_max,
        "at_0.98_max_step": below.summary(),
        "at_1.02_max_step": above.summary(),
        "static_friction_bound_at_max_step": static_friction_bound(h_max, r),
    }
    climbs = []
    for h in steps:
        setup = cmg_climb_setup(h, cmg, gimbal_amplitude=gimbal_amplitude, sweep_time=sweep_time)
        with_cmg = simulate_step_climb(params, setup, samples_per_second=100.0)
        without = simulate_step_climb(params, setup.replace(cmg=None), samples_per_second=20.0)
        entry = {"step_height": h, "with_cmg": with_cmg.summary(), "without_cmg": without.summary(),
                 "static_friction_bound": static_friction_bound(h, r)}
        if with_cmg.climbed and not quick:
            mu = with_cmg.required_friction
            entry["with_mu_0.99_required"] = simulate_step_climb(params, setup.replace(friction=0.99 * mu),
                                                                 samples_per_second=20.0).outcome
            entry["with_mu_1.01_required"] = simulate_step_climb(params, setup.replace(friction=1.01 * mu),
                                                                 samples_per_second=20.0).outcome
        climbs.append((entry, with_cmg))
    impulse = 4.0 * cmg.momentum * math.sin(gimbal_amplitude)
    data = {
        "parameters": params.to_dict(),
        "limits": limits.to_dict(),
        "thesis_reference": _thesis_reference(),
        "cmg": {**prototype_cmg_figures(), "pair_used": cmg.to_dict(),
                "manoeuvre": {"gimbal_amplitude_deg": math.degrees(gimbal_amplitude), "sweep_time": sweep_time,
                              "angular_impulse": impulse, "mean_output_torque": impulse / sweep_time,
                              "peak_output_torque": 1.875 * impulse / sweep_time}},
        "pendulum_alone": pendulum_alone,
        "cmg_climbs": [entry for entry, _ in climbs],
    }
    return MobilityReport(data=data, limits=limits, climbs=[res for _, res in climbs])


def write_mobility_outputs(report: "MobilityReport", out: str | Path) -> list[Path]:
    """Write ``mobility.json`` and the plots of a :func:`mobility_report` into folder *out*.

    Parameters
    ----------
    report : MobilityReport
        From :func:`mobility_report`.
    out : str or Path
        Output folder (created).

    Returns
    -------
    list of Path
        The written files.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    limits = report.limits
    fig = plot_mobility_limits(limits)
    written.append(_save(fig, out / "mobility_limits.png"))
    fig = plot_limit_geometry(limits.com_displacement, limits.shell_radius)
    written.append(_save(fig, out / "limit_geometry.png"))
    for result in report.climbs:
        fig = result.plot()
        written.append(_save(fig, out / f"climb_{1000 * result.step_height:.0f}mm.png"))
    plt.close("all")
    written.insert(0, write_json_atomic(report.data, out / "mobility.json"))
    return written


def _cmd_mobility(args) -> int:
    from .cli import robot_from_arguments

    params = robot_from_arguments(args)
    if not 0.0 < args.gimbal_amplitude < 90.0:
        raise ParameterError(f"--gimbal-amplitude {args.gimbal_amplitude!r} must satisfy 0 < A < 90 degrees")
    if not args.sweep_time > 0.0:
        raise ParameterError(f"--sweep-time {args.sweep_time!r} must be > 0 seconds")
    report = mobility_report(params, steps=tuple(args.steps), gimbal_amplitude=math.radians(args.gimbal_amplitude),
                             sweep_time=args.sweep_time, quick=args.quick)
    limits = report.limits
    paths = write_mobility_outputs(report, args.out)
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


def _thesis_reference() -> dict:
    ratios = {"1/3": 1.0 / 3.0, "1/2": 0.5, "2/3": 2.0 / 3.0}
    table = {}
    for label, k in ratios.items():
        table[label] = {"volume_fraction": usable_volume_fraction(k, 1.0),
                        "max_incline_deg": math.degrees(max_incline(k, 1.0)),
                        "max_step_ratio": max_step_from_rest(k, 1.0)}
    proto_r = THESIS_MOBILITY_FIGURES["prototype_radius_m"]
    return {
        "quoted": THESIS_MOBILITY_FIGURES,
        "by_displacement_ratio": table,
        "prototype_at_x_equal_R/3": {"max_incline_deg": math.degrees(max_incline(proto_r / 3.0, proto_r)),
                                     "max_step": max_step_from_rest(proto_r / 3.0, proto_r)},
        "prototype_at_x_equal_0.08_m": {"max_incline_deg": math.degrees(max_incline(0.08, proto_r)),
                                        "max_step": max_step_from_rest(0.08, proto_r)},
        "notes": ("R/3 of a 0.23 m radius is 0.0767 m, not 0.08 m: at x = R/3 the limits are 19.5 deg and "
                  "0.057 R = 1.32 cm (the thesis rounds to 20 deg and 0.06 R = 1.4 cm); at x = 0.08 m they are "
                  "20.4 deg and 1.44 cm. At x = R/2 eq. 2.2 gives 0.134 R, printed as 0.14 R."),
    }


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=90)
    tmp.replace(path)
    return path

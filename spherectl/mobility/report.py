"""The mobility report: limits, CMG figures and step climbs (what ``spherectl mobility`` writes).

:func:`write_mobility_outputs` writes ``DIR/mobility.json`` (the report of :func:`mobility_report`) and the plots: ``mobility_limits.png``
(thesis figure 2-18), ``limit_geometry.png`` (figure 2-17) and one ``climb_*.png`` per CMG climb.
``--preset prototype`` reproduces the claims of thesis chapter 3.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..exceptions import ParameterError
from ..figures import save_figure
from ..fileio import atomic_write_json
from ..model.params import RobotParams
from .climbmodel import StepClimbSetup, cmg_climb_setup, static_friction_bound
from .cmg import CMGPair, prototype_cmg, prototype_cmg_figures
from .limits import (
    MobilityLimits,
    max_incline,
    max_step_from_rest,
    mobility_limits,
    plot_limit_geometry,
    plot_mobility_limits,
    usable_volume_fraction,
)
from .stepclimb import max_climbable_step, simulate_step_climb

__all__ = ["MobilityReport", "mobility_report", "write_mobility_outputs", "THESIS_MOBILITY_FIGURES"]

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


def mobility_report(params: RobotParams, *, cmg: CMGPair | None = None, steps=(0.10, 0.13),
                    gimbal_amplitude: float = math.radians(15.0), sweep_time: float = 0.8,
                    quick: bool = False) -> dict:
    """Everything ``spherectl mobility`` reports for *params*, as a JSON-ready dict.

    Parameters
    ----------
    params : RobotParams
        The robot.
    cmg : CMGPair, optional
        The CMG pair; the prototype's (:func:`~spherectl.mobility.cmg.prototype_cmg`) if None.
    steps : sequence of float
        Step heights [m] climbed with the CMG manoeuvre (and tried without the pair).
    gimbal_amplitude : float
        [rad], the sweep's amplitude (:func:`~spherectl.mobility.climbmodel.cmg_climb_setup`).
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
    out = Path(out)
    limits = report.limits
    written = [atomic_write_json(out / "mobility.json", report.data, indent=2),
               _save(plot_mobility_limits(limits), out / "mobility_limits.png"),
               _save(plot_limit_geometry(limits.com_displacement, limits.shell_radius), out / "limit_geometry.png")]
    for result in report.climbs:
        written.append(_save(result.plot(), out / f"climb_{1000 * result.step_height:.0f}mm.png"))
    return written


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
    return save_figure(fig, path, dpi=90, tight=False)

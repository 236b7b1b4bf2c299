"""The computations of the report's stages (:data:`spherectl.report.STAGES`).

Each stage function takes ``(params, settings, progress)`` -- a
:class:`~spherectl.model.params.RobotParams`, a :class:`~spherectl.report.ReportSettings` and a
progress handle with ``total(n)`` and ``step(text)`` -- and returns a
:class:`~spherectl.report.StageOutput`: JSON-ready data, images and pass/fail criteria. They
call the same public functions as the individual commands (``spherectl check``, ``spherectl
sweep``, ``spherectl design lqr``, ``spherectl mobility``), so the report's figures are theirs.
Plots are the library's own, written to a scratch folder and read back as PNG bytes.

**Verification scenarios** run through :func:`spherectl.report.jobs.run_scenarios`: in turn here, or
on the process pool with ``scenario_workers`` > 1, and taken from the run's memo when an earlier stage
of the same run made the same run (:mod:`spherectl.report.jobs`).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np

from ..control.lqr_design import plot_eigenvalues
from ..control.mpc.design import LIMIT_SCENARIOS, compare_on_limits, design_mpc, load_mpc_config
from ..control.mpc.plots import plot_limit_comparison
from ..control.schedule import design_schedule
from ..control.scheduled_lqr import ScheduledLqr
from ..control.verification import VerificationReport, loop_margins, plot_outcome, run_scenario_named
from ..figures import figure_bytes
from ..mobility.limits import mobility_limits, plot_limit_geometry, plot_mobility_limits
from ..exceptions import ParameterError
from ..model import closed_forms
from ..model.params import RobotParams, preset
from ..model.sphere import simulation_model
from ..simulation import thesis_checks as checks
from ..simulation.animation import animate
from ..simulation.replay import REPLAY_MIME, figure_json, replay_figure
from ..simulation.scenarios import BUILTIN, fixed_pendulum_rocking_frequency, run_scenario
from ..simulation.thesis_checks import pitch_wobble_frequency, rocking_frequency
from ..stability.steady import max_straight_speed
from ..stability.modes import NEUTRAL_TOL
from ..stability.sweep import speed_sweep
from ..testing.assertions import frozen_speed_eigenvalues
from .jobs import run_scenarios
from .nmpc import nonlinear_mpc_run
from .plots import mpc_solve_time_spec, plot_mode_shape, plot_stability_scan, run_series, sweep_spec
from .records import Image, StageOutput
from .settings import DEFAULT_MPC_DESIGN

__all__ = [
    "PARAM_UNITS",
    "THESIS_QUOTED",
    "NOT_APPLICABLE",
    "is_thesis_robot",
    "model_stage",
    "mobility_stage",
    "checks_stage",
    "scenarios_stage",
    "sweep_stage",
    "lqr_stage",
    "mpc_stage",
    "controller_figures",
    "stable_intervals",
    "run_scenarios",
]

THESIS_QUOTED: dict[str, tuple[str, ...]] = {
    "pendulum-period": ("period",), "nutation": ("time_axle_45deg", "time_axle_vertical", "speed_at_45deg"),
}
"""Scenario figures held to numbers the thesis quotes for its own robot (appendix C): they apply only
to the thesis parameters; the closed-form and conservation figures apply to every robot."""

NOT_APPLICABLE = "not applicable: thesis values"
"""The verdict of a thesis-quoted check on another robot."""


def is_thesis_robot(params: RobotParams) -> bool:
    """True when *params* are the thesis's (appendix C), the robot its quoted numbers belong to."""
    return params.to_dict() == preset("thesis").to_dict()


PARAM_UNITS: dict[str, str] = {
    "shell_mass": "kg", "shell_radius": "m", "shell_inertia": "kg m^2", "pendulum_mass": "kg",
    "pendulum_offset": "m", "pendulum_inertia": "kg m^2", "gravity": "m/s^2", "drive_damping": "N m s/rad",
    "tilt_damping": "N m s/rad", "rolling_damping": "N s/m", "spin_damping": "N m s/rad",
}
"""Unit of each :class:`~spherectl.model.params.RobotParams` field, for the parameter table."""


# ---------------------------------------------------------------------- model and mobility
def model_stage(params: RobotParams, settings, progress) -> StageOutput:
    """Parameters with units and the derived quantities (masses, offsets, closed-form
    frequencies, the largest speed of straight rolling)."""
    progress.total(1)
    p = params
    weight = closed_forms.gravity_moment(p)  # hub + bob
    derived = {
        "total_mass_kg": p.total_mass,
        "com_displacement_m": p.com_displacement,
        "com_displacement_over_radius": p.com_displacement / p.shell_radius,
        "pendulum_weight_moment_nm": weight,
        "pendulum_period_shell_held_s": 2 * math.pi / closed_forms.stand_drive_frequency(p) if weight > 0 else None,
        "tilt_period_shell_held_s": 2 * math.pi / closed_forms.stand_tilt_frequency(p) if weight > 0 else None,
        "pitch_wobble_frequency_rad_s": _closed_form(pitch_wobble_frequency, p, weight),
        "rocking_frequency_tilt_locked_rad_s": _closed_form(rocking_frequency, p, weight),
        "rocking_frequency_pendulum_fixed_rad_s": _closed_form(fixed_pendulum_rocking_frequency, p, weight),
        "max_straight_speed_m_s": max_straight_speed(p),
        "axisymmetric_shell": bool(p.shell_inertia[0] == p.shell_inertia[2]),
    }
    progress.step()
    return StageOutput({"parameters": p.to_dict(), "units": PARAM_UNITS, "derived": derived})


def _closed_form(fn, params: RobotParams, weight: float):
    """*fn* (a closed form of :mod:`spherectl.model.closed_forms`) of the robot, or None where it does
    not apply (no hanging weight; a shell centre of mass off its axis)."""
    if weight <= 0:
        return None
    try:
        return fn(params)
    except (ParameterError, ValueError):
        return None


def mobility_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The limits of thesis 2.6 (:func:`~spherectl.mobility.mobility_limits`) with figures 2-17
    and 2-18 for this robot."""
    progress.total(2)
    limits = mobility_limits(params)
    images = [Image("limits", "maximum incline and step versus x/R (thesis figure 2-18), this robot marked",
                    _png(plot_mobility_limits(limits)))]
    progress.step("figure 2-18")
    images.append(Image("geometry", "the limiting incline and step (thesis figure 2-17)",
                        _png(plot_limit_geometry(limits.com_displacement, limits.shell_radius))))
    progress.step("figure 2-17")
    return StageOutput({"limits": limits.to_dict()}, images)


# ---------------------------------------------------------------------- thesis
def checks_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The thesis checks of :mod:`spherectl.simulation.thesis_checks` (as ``spherectl check`` runs them, or
    shortened with ``settings.checks = "quick"``)."""
    if settings.checks == "full":
        steps = [(checks.pendulum_period, {}), (checks.energy_conservation, {}), (checks.small_oscillations, {}),
                 (checks.errata_effects, {})]
    else:
        steps = [(checks.pendulum_period, {}), (checks.energy_conservation, {"duration": 2.0}),
                 (checks.small_oscillations, {}), (checks.errata_effects, {"duration": 1.0})]
    progress.total(len(steps) + 1)
    results = []
    for fn, kwargs in steps:
        results.append(fn(params, **kwargs))
        progress.step(fn.__name__)
    by_name = {r.name: r for r in results}
    images = [Image(name, title, _page_png(plot(by_name[check]), dpi=110)) for name, check, plot, title in
              (("pendulum_period", "pendulum_period", checks.plot_pendulum_period,
                "pendulum period test (thesis figure 5-2)"),
               ("energy", "energy_conservation", checks.plot_energy,
                "energy of the undamped complex motion (thesis figure 5-4)"))
              if check in by_name]
    progress.step("plots")
    thesis = is_thesis_robot(params)
    criteria, dicts = [], []
    for r in results:
        d = r.to_dict()
        if r.name == "pendulum_period":  # two criteria: the closed form (every robot), the quoted 2.40 s (thesis)
            f = r.figures
            closed = bool(f["relative_error_vs_amplitude_corrected"] < 5e-3)
            quoted = bool(f["relative_error_vs_2.40"] < 5e-3) if thesis else None
            criteria.append({"name": "check pendulum_period (closed form)", "passed": closed,
                             "criterion": "period within 0.5 % of the amplitude-corrected compound-pendulum "
                                          "period of hub + bob "
                                          f"(measured {f['measured_period_s']:.4g} s, closed form "
                                          f"{f['amplitude_corrected_formula_s']:.4g} s)"})
            criteria.append({"name": "check pendulum_period (thesis 2.40 s)", "passed": quoted,
                             "criterion": "thesis 5.3.1 (figure 5-2): period within 0.5 % of 2.40 s"
                                          + ("" if thesis else f" ({NOT_APPLICABLE}: this robot is not the thesis's)"),
                             **({} if thesis else {"not_applicable": "thesis values"})})
            d["passed"] = closed and quoted is not False
            if not thesis:
                d["description"] += f"; the 2.40 s part is {NOT_APPLICABLE}"
        elif "not_applicable" in r.figures:  # a closed form that does not hold for this robot (reason given)
            criteria.append({"name": f"check {r.name}", "passed": None, "not_applicable": r.figures["not_applicable"],
                             "criterion": f"{r.description} ({NOT_APPLICABLE}: {r.figures['not_applicable']})"})
            d["passed"] = None
        else:
            criteria.append({"name": f"check {r.name}", "criterion": r.description, "passed": bool(r.passed)})
        dicts.append(d)
    return StageOutput({"mode": settings.checks, "thesis_robot": thesis, "checks": dicts}, images, criteria)


def scenarios_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The five thesis scenarios of chapter 5.3 (:func:`~spherectl.simulation.scenarios.run_scenario`),
    each figure against the thesis's; the nutation run's time histories as a figure."""
    if not settings.thesis_scenarios:
        progress.total(1)
        progress.step("not run")
        return StageOutput({"run": False, "thesis_robot": is_thesis_robot(params), "scenarios": []})
    progress.total(len(BUILTIN))
    summaries, criteria, images = [], [], []
    thesis = is_thesis_robot(params)
    for name in BUILTIN:
        result = run_scenario(name, params)
        summary = result.summary()
        quoted = () if thesis else THESIS_QUOTED.get(name, ())
        for entry in summary["figures"]:
            if entry["name"] in quoted and entry["reference"] is not None:
                entry["passed"], entry["not_applicable"] = None, "thesis values"
        if quoted:
            summary["passed"] = None if summary["passed"] is None else all(
                e["passed"] is not False for e in summary["figures"])
        summaries.append(summary)
        for f in result.figures:
            if f.reference is not None:
                tol = f" within {100 * f.relative_tolerance:g} %" if f.relative_tolerance else ""
                na = f.name in quoted
                criteria.append({"name": f"{name}: {f.name}",
                                 "criterion": f"{f.description}: measured {_num(f.value)} {f.unit}, reference "
                                              f"{_num(f.reference)}{tol} ({f.source})"
                                              + (f"; {NOT_APPLICABLE}, this robot is not the thesis's" if na else ""),
                                 "passed": None if na else f.passed, **({"not_applicable": "thesis values"} if na else {})})
        if name == "nutation" and len(result.trajectory.t) >= 2:
            if settings.replays:
                images.append(_replay("nutation_replay", "replay: the nutation flip, open loop (thesis figure 5-7): "
                                      "10 N m drive torque from rest, 1 deg lean, tilt locked", result.trajectory))
            images.append(Image("nutation", "open-loop nutation scenario (thesis figure 5-7): time histories",
                                _page_png(result.trajectory.plot_time_histories())))
        progress.step(name)
    return StageOutput({"run": True, "thesis_robot": thesis, "scenarios": summaries}, images, criteria)


# ---------------------------------------------------------------------- stability
def sweep_stage(params: RobotParams, settings, progress) -> StageOutput:
    """Eigenvalue sweeps of straight rolling for the tilt modes ``locked``, ``passive`` and
    ``servo`` (:func:`~spherectl.stability.sweep.speed_sweep`), their onsets and the shape of the mode
    that loses stability first."""
    start, stop, n = settings.sweep_speeds
    speeds = np.linspace(start, stop, n)
    modes = {"locked": {}, "passive": {}, "servo": {"servo_kp": settings.servo_kp, "servo_kd": settings.servo_kd}}
    progress.total(len(modes))
    data = {"speeds_m_s": [start, stop, n], "servo_gains": {"kp": settings.servo_kp, "kd": settings.servo_kd},
            "tilt_modes": {}}
    images = []
    for mode, gains in modes.items():
        sweep = speed_sweep(params, speeds, mode, **gains)
        losses = [o for o in sweep.onsets if o.direction == "loses stability"]
        first = losses[0].to_dict() if losses else None
        data["tilt_modes"][mode] = {
            "onsets": [o.to_dict() for o in sweep.onsets], "onset_speeds": sweep.onset_speeds,
            "first_loss": first, "stable_at_lowest_speed": bool(sweep.growth_rates[0] <= NEUTRAL_TOL),
            "growth_rate_at_highest_speed": float(sweep.growth_rates[-1]), "modes": sweep.modes(),
        }
        images.append(Image(f"{mode}_eigenvalues_interactive", f"tilt {mode}: real part of the eigenvalues of "
                            "straight rolling versus speed (interactive: hover for mode, frequency, damping)",
                            figure_json(sweep_spec(sweep, mode).to_plotly()), REPLAY_MIME))
        images.append(Image(f"{mode}_eigenvalues", f"tilt {mode}: eigenvalues of straight rolling versus speed",
                            _page_png(sweep.plot_eigenvalues(), dpi=110)))
        if losses:
            images.append(Image(f"{mode}_mode_shape", f"tilt {mode}: shape of the {losses[0].label} mode at its "
                                f"onset {losses[0].speed:.4g} m/s", _shape_png(losses[0], mode)))
        progress.step(mode)
    return StageOutput(data, images)


# ---------------------------------------------------------------------- controllers
def lqr_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The gain-scheduled LQR of ``settings.lqr_design``: design, frozen-speed stability at the
    grid speeds and midpoints, the frozen-speed scan for the speed range it stabilises, loop
    margins, closed-loop verification and the animation of the nutation case."""
    config = settings.lqr_design
    progress.total(3 + len(settings.scenarios) + bool(settings.margins) + (settings.animation_seconds > 0)
                   + bool(settings.replays))
    schedule = design_schedule(params, config)
    progress.step("design")
    checks = schedule.stability()
    images = [Image("eigenvalues", "frozen-speed closed loop (LQR) beside the open loop, grid speeds and midpoints",
                    _page_png(plot_eigenvalues(checks)))]
    scan = _stability_scan(schedule, settings)
    images.append(Image("stability_scan", "largest real part of the frozen-speed closed loop versus speed",
                        _scan_png(scan, "LQR", config.top_speed)))
    progress.step("stability")
    margins = loop_margins(schedule) if settings.margins else []
    if settings.margins:
        progress.step("margins")
    model = simulation_model()
    controller = ScheduledLqr(schedule.table(), model)
    report = VerificationReport(f"ScheduledLqr {config.name}",
                                [o for o, _, _ in run_scenarios(controller, params, settings.scenarios, progress)],
                                list(margins or []))
    for o in report.outcomes:
        images.append(Image(f"verification_{o.name}", f"LQR, {o.name}: {o.description}", _page_png(plot_outcome(o))))
    if settings.replays:
        images += _controller_replays("LQR", controller, params, report)
        progress.step("replays")
    if settings.animation_seconds > 0:
        images.append(_animation(controller, params, report, settings))
        progress.step("animation")
    grid_stable = all(c.stable for c in checks)
    criteria = [{"name": "LQR frozen-speed stability",
                 "criterion": f"frozen-speed closed loop asymptotically stable (continuous and discrete) at every "
                              f"grid speed and midpoint 0..{config.top_speed:g} m/s", "passed": grid_stable}]
    criteria += [{"name": f"LQR {o.name}", "criterion": o.criterion, "passed": bool(o.passed)} for o in report.outcomes]
    data = {
        "design": {"name": config.name, "description": config.description, "grid_speeds": list(config.speeds),
                   "sample_rate_hz": config.sample_rate, "torque_limits_nm": [config.drive_torque_limit,
                                                                              config.tilt_torque_limit],
                   "design_seconds": schedule.design_seconds},
        "frozen_stability": [c.to_dict() for c in checks],
        "stability_scan": scan,
        "margins": margins,
        "margin_summary": _margin_summary(margins),
        "verification": report.to_dict(),
        "controller": controller_figures("LQR", report, scan, (config.drive_torque_limit, config.tilt_torque_limit)),
        "series": {o.name: run_series(o) for o in report.outcomes},
    }
    return StageOutput(data, images, criteria)


def mpc_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The MPC of ``controllers/mpc_cruise.toml`` (:mod:`spherectl.control.mpc.design`), verified by the
    same scenarios as the LQR.

    ``design_mpc`` builds it (its LQR file's schedule at the MPC's sample rate is the terminal
    cost and the fallback). Its frozen-speed scan is that of this terminal LQR: with no limit
    active the MPC's first input is the LQR's (the theorem of the :mod:`spherectl.control.mpc.base`
    docstring). Each scenario also reports the solver statistics of its (last) run. The nonlinear
    MPC runs ``settings.nmpc_scenarios`` (:mod:`spherectl.report.nmpc`); the solve-time histograms
    of both are one figure.
    """
    nmpc = settings.nmpc_scenarios
    progress.total(3 + len(settings.scenarios) + bool(settings.limit_scenarios) + (1 + len(nmpc) if nmpc else 0))
    config = load_mpc_config(DEFAULT_MPC_DESIGN)
    schedule, mpc = design_mpc(params, config)
    progress.step("design")
    scan = _stability_scan(schedule, settings)
    top = schedule.config.top_speed
    images = [Image("stability_scan", "largest real part of the frozen-speed closed loop of the unconstrained MPC "
                    f"(its terminal LQR at {config.sample_rate:g} Hz) versus speed", _scan_png(scan, "MPC", top))]
    progress.step("stability")
    limits = config.limits
    outcomes, solver, histograms = [], {}, {}
    for name, (outcome, stats, histogram) in zip(settings.scenarios,
                                                 run_scenarios(mpc, params, settings.scenarios, progress)):
        outcomes.append(outcome)
        solver[name], histograms[name] = stats, histogram
    report = VerificationReport(f"{type(mpc).__name__} {config.name}: horizon {config.horizon} at "
                                f"{config.sample_rate:g} Hz", outcomes)
    for o in report.outcomes:
        images.append(Image(f"verification_{o.name}", f"MPC, {o.name}: {o.description}", _page_png(plot_outcome(o))))
    progress.step("plots")
    limit_runs, limit_criteria = {}, []
    if settings.limit_scenarios:
        comparison = compare_on_limits(mpc, schedule, params, limits, LIMIT_SCENARIOS)
        for name, res in comparison.items():
            images.append(Image(f"limits_{name}", f"limit scenario {name}: the MPC beside the saturated LQR "
                                "(dotted: the hard limits)", _page_png(plot_limit_comparison(name, res, limits))))
            limit_runs[name] = {"mpc": res["mpc"], "lqr": res["lqr"]}
            m = res["mpc"]
            limit_criteria.append({"name": f"MPC limits {name}", "passed": bool(m["hard_limits_honoured"]
                                                                               and m["status"] != "failed"),
                                   "criterion": "every hard limit honoured (tilt, pendulum pitch, torques and their "
                                                f"rates): peak tilt {m['peak_tilt_deg']:.4g} deg (limit "
                                                f"{limits.tilt_deg:g}; LQR {res['lqr']['peak_tilt_deg']:.4g}), peak "
                                                f"pendulum pitch {m['peak_pendulum_pitch_deg']:.4g} deg (limit "
                                                f"{limits.pendulum_pitch_deg:g}; LQR "
                                                f"{res['lqr']['peak_pendulum_pitch_deg']:.4g})"})
        progress.step("limit scenarios")
    steps = int(sum(s["steps"] for s in solver.values()))
    fallbacks = int(sum(s["fallbacks"] for s in solver.values()))
    reasons: dict = {}
    for s in solver.values():
        for reason, count in s["fallback_reasons"].items():
            reasons[reason] = reasons.get(reason, 0) + count
    criteria = [{"name": "MPC solver", "criterion": f"every step solved by the QP, no fallback to the saturated LQR "
                 f"(this run: {fallbacks} of {steps} steps fell back"
                 + (f"; reasons: {', '.join(f'{k} ({v})' for k, v in reasons.items())}" if reasons else "") + ")",
                 "passed": fallbacks == 0}]
    criteria += [{"name": f"MPC {o.name}", "criterion": o.criterion, "passed": bool(o.passed)} for o in outcomes]
    criteria += limit_criteria
    nonlinear = None
    if nmpc:
        nonlinear, nmpc_criteria, nmpc_images = nonlinear_mpc_run(params, nmpc, config, schedule, progress)
        criteria += nmpc_criteria
        images += nmpc_images
    figures = controller_figures("MPC", report, scan, (limits.drive_torque, limits.tilt_torque))
    figures["tracking"]["solver_max_median_solve_ms"] = 1e3 * max(s["median_s"] for s in solver.values())
    figures["tracking"]["solver_max_p95_solve_ms"] = 1e3 * max(s["p95_s"] for s in solver.values())
    figures["tracking"]["solver_fallbacks"] = f"{fallbacks} of {steps} steps"
    data = {"design": {"controller": report.controller, "design_file": str(DEFAULT_MPC_DESIGN),
                       "grid_speeds": list(schedule.config.speeds), "sample_rate_hz": config.sample_rate,
                       "horizon": config.horizon, "limits": limits.to_dict()},
            "stability_scan": scan, "solver": solver, "verification": report.to_dict(), "controller": figures,
            "limit_scenarios": limit_runs, "series": {o.name: run_series(o) for o in outcomes},
            "solve_time_histograms": histograms, "sample_time_ms": 1e3 / config.sample_rate}
    if nonlinear is not None:
        data["nonlinear"] = nonlinear
    images.append(Image("solve_times", "solve time per step of the linear" + (" and the nonlinear" if nonlinear else "")
                        + " MPC, per scenario (histograms, log-spaced bins)",
                        _page_png(mpc_solve_time_spec(data).to_matplotlib())))
    return StageOutput(data, images, criteria)


def controller_figures(label: str, report, scan: dict, limits) -> dict:
    """The summary-table figures of one controller: the speed range it stabilises, tracking
    and limit figures and the verdict of each scenario.

    Parameters
    ----------
    label : str
        Name shown in the table (``"LQR"``).
    report : VerificationReport
    scan : dict
        From the frozen-speed scan (``intervals``, ``scan``).
    limits : (float, float)
        Drive and tilt torque limits [N m].
    """
    m = {o.name: o.metrics for o in report.outcomes}
    tracking = {}
    if "cruise_lean" in m:
        tracking["cruise_lean_settling_time_s"] = m["cruise_lean"]["lean_settling_time_s"]
    if "speed_steps" in m:
        steps = [v for k, v in m["speed_steps"].items() if k.startswith("step_")]
        tracking["speed_step_max_rise_time_s"] = max(s["rise_time_s"] for s in steps)
        tracking["speed_step_max_overshoot_pct"] = max(s["overshoot_pct"] for s in steps)
        tracking["speed_step_max_abs_steady_error_m_s"] = max(abs(s["steady_state_error"]) for s in steps)
    if "heading_step" in m:
        tracking["heading_step_settling_time_s"] = m["heading_step"]["heading_settling_time_s"]
        tracking["heading_step_overshoot_pct"] = m["heading_step"]["heading_overshoot_pct"]
    if "figure_eight" in m:
        tracking["figure_eight_rms_heading_error_deg"] = m["figure_eight"]["rms_heading_error_deg"]
    if "push" in m:
        pushes = [v for k, v in m["push"].items() if k.startswith("push_")]
        tracking["push_max_recovery_time_s"] = max(p["recovery_time_s"] for p in pushes)
    if "mismatch" in m:
        tracking["mismatch_stable_corners"] = f"{m['mismatch']['stable_corners']} of {m['mismatch']['corners']}"
    peak = {"peak_drive_torque_nm": 0.0, "peak_tilt_torque_nm": 0.0, "peak_lean_deg": 0.0}
    for o in report.outcomes:
        for t in o.trajectories.values():
            peak["peak_drive_torque_nm"] = max(peak["peak_drive_torque_nm"], float(np.max(np.abs(t.u[:, 0]))))
            peak["peak_tilt_torque_nm"] = max(peak["peak_tilt_torque_nm"], float(np.max(np.abs(t.u[:, 1]))))
            peak["peak_lean_deg"] = max(peak["peak_lean_deg"], float(np.max(np.abs(np.degrees(t.signals["lean"])))))
    peak["drive_torque_limit_nm"], peak["tilt_torque_limit_nm"] = float(limits[0]), float(limits[1])
    first = scan["intervals"][0] if scan["intervals"] else None
    return {"label": label, "stabilised_speed_range_m_s": first, "stable_intervals_m_s": scan["intervals"],
            "scan_m_s": scan["scan"], "tracking": tracking, "limits": peak,
            "scenarios": {o.name: {"passed": bool(o.passed), "criterion": o.criterion} for o in report.outcomes}}


def stable_intervals(speeds, stable) -> list[list[float]]:
    """Contiguous runs of stable speeds as ``[[first, last], ...]`` [m/s] (grid points)."""
    out, begin = [], None
    for v, s in zip(speeds, stable):
        if s and begin is None:
            begin = v
        if not s and begin is not None:
            out.append([float(begin), float(prev)])
            begin = None
        prev = v
    if begin is not None:
        out.append([float(begin), float(prev)])
    return out


# ---------------------------------------------------------------------- helpers
def _stability_scan(design, settings) -> dict:
    start, stop, n = settings.stability_speeds
    vmax = max_straight_speed(design.params)
    stop = min(stop, 0.95 * vmax)
    speeds = np.linspace(start, stop, n)
    loops = frozen_speed_eigenvalues(design, speeds)
    stable = [lp.stable() for lp in loops]
    return {"scan": [float(start), float(stop), int(n)], "speeds": speeds.tolist(),
            "max_real_continuous": [lp.max_real_continuous for lp in loops],
            "max_abs_discrete": [lp.max_abs_discrete for lp in loops],
            "max_real_open_loop": [lp.max_real_open_loop for lp in loops],
            "stable": stable, "intervals": stable_intervals(speeds, stable)}


def _margin_summary(margins: list) -> dict:
    out = {}
    for name in ("drive_torque", "tilt_torque"):
        pm = [m[name]["phase_margin_deg"] for m in margins if m[name]["phase_margin_deg"] is not None]
        dm = [m[name]["disk_margin"] for m in margins if m[name]["disk_margin"] is not None]
        out[name] = {"min_phase_margin_deg": min(pm) if pm else None, "min_disk_margin": min(dm) if dm else None}
    return out


def _animation(controller, params, report, settings) -> Image:
    outcome = next((o for o in report.outcomes if o.name == "cruise_lean"), None)
    if outcome is None:
        outcome = run_scenario_named("cruise_lean", controller, params)
    traj = outcome.trajectories["cruise"]
    keep = traj.t <= settings.animation_seconds + 1e-9
    short = dataclasses.replace(traj, t=traj.t[keep], x=traj.x[keep], u=traj.u[keep], events=[])
    with tempfile.TemporaryDirectory() as tmp:
        path = animate(short, Path(tmp) / "nutation_closed_loop.gif", fps=settings.animation_fps, dpi=70)[0]
        data = path.read_bytes()
    return Image("nutation_closed_loop", f"closed loop (LQR), the nutation case: cruise at 3 m/s from a 5 deg lean, "
                 f"first {settings.animation_seconds:g} s at {settings.animation_fps:g} frames/s", data, "image/gif")


def _replay(name: str, title: str, trajectory) -> Image:
    figure = replay_figure(trajectory, title=title, max_frames=100)
    return Image(name, title, figure_json(figure), REPLAY_MIME)


def _controller_replays(label: str, controller, params, report) -> list:
    """Replays of the closed-loop cruise (the nutation case) and of the heading step (run here when
    the verification did not)."""
    out = []
    for scenario, key, text in (("cruise_lean", "cruise", "the nutation case: cruise at 3 m/s from a 5 deg lean"),
                                ("heading_step", "heading_step", "verification scenario heading_step")):
        outcome = next((o for o in report.outcomes if o.name == scenario), None)
        if outcome is None:
            outcome = run_scenario_named(scenario, controller, params)
        out.append(_replay(f"replay_{scenario}", f"replay: closed loop ({label}), {text} ({outcome.description})",
                           outcome.trajectories[key]))
    return out


def _page_png(fig, *, dpi: int = 100) -> bytes:
    """A figure for the page: PNG quantised to 128 colours (a third of the bytes, the same look)."""
    return figure_bytes(fig, dpi=dpi, palette=128)


def _png(fig) -> bytes:
    return _page_png(fig, dpi=90)


def _shape_png(onset, mode: str) -> bytes:
    return _png(plot_mode_shape(onset, mode))


def _scan_png(scan: dict, label: str, top_speed: float) -> bytes:
    return _png(plot_stability_scan(scan, label, top_speed))


def _num(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)

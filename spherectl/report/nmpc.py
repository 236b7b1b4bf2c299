"""The nonlinear MPC in the report's ``mpc`` stage: a short run of ``controllers/nmpc_track.toml``.

The nonlinear MPC (:class:`~spherectl.control.mpc.nonlinear.NonlinearMpc`: multiple shooting on the
analysis-chart model, real-time iteration with a condensed DAQP QP) runs the verification scenarios
of ``settings.nmpc_scenarios`` (default the nutation case ``cruise_lean``, 10 s) on the same
nonlinear plant as the LQR and the linear MPC; the page overlays its runs on theirs and shows its
solve times beside the linear MPC's. A full verification of it is ``spherectl design mpc
controllers/nmpc_track.toml --out DIR``.

Its terminal cost and fallback is the LQR schedule of its LQR file at its sample rate with its
torque limits (:func:`~spherectl.control.mpc.design.design_mpc`). When those equal the linear MPC's
(the built-in files: ``lqr_cruise.toml`` at 50 Hz, 10 N m), the linear MPC's schedule is that same
schedule and is used as it is, instead of being designed a second time.
"""

from __future__ import annotations

import time

from ..control.mpc.design import MpcConfig, design_mpc, load_mpc_config
from ..control.mpc.nonlinear import NonlinearMpc
from ..control.verification import VerificationReport, plot_outcome, run_scenario_named
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from ..figures import figure_bytes
from .plots import run_series, solve_time_histogram
from .records import Image
from .settings import DEFAULT_NMPC_DESIGN

__all__ = ["nonlinear_mpc_run", "same_schedule"]


def same_schedule(a: MpcConfig, b: MpcConfig) -> bool:
    """True when the LQR schedules of MPC designs *a* and *b* are the same design: the same LQR file,
    sample rate and drive and tilt torque limits (what :func:`~spherectl.control.mpc.design.design_mpc`
    reads of them)."""
    return (a.lqr_file == b.lqr_file and a.sample_rate == b.sample_rate
            and a.limits.drive_torque == b.limits.drive_torque and a.limits.tilt_torque == b.limits.tilt_torque)


def nonlinear_mpc_run(params: RobotParams, scenarios, linear: MpcConfig, schedule, progress) -> tuple:
    """Run the nonlinear MPC of :data:`~spherectl.report.settings.DEFAULT_NMPC_DESIGN` on *scenarios*.

    Parameters
    ----------
    params : RobotParams
    scenarios : sequence of str
        Verification scenarios (:data:`~spherectl.control.verification.SCENARIOS`).
    linear : MpcConfig
        The linear MPC's design; its LQR *schedule* is reused when :func:`same_schedule`.
    schedule : GainSchedule
    progress
        ``step(text)`` after the design and after each scenario.

    Returns
    -------
    data : dict
        ``design`` (name, file, horizon, sample rate, solver, seconds), ``solver`` (solve-time
        statistics per scenario), ``verification``, ``series`` (:func:`~spherectl.report.plots.run_series`),
        ``solve_time_histograms``, ``seconds`` (wall time of the whole run [s]).
    criteria : list of dict
    images : list of Image
        The static figure of each scenario.
    """
    start = time.perf_counter()
    config = load_mpc_config(DEFAULT_NMPC_DESIGN)
    if same_schedule(config, linear):
        nmpc = NonlinearMpc(schedule, simulation_model(), config.limits, horizon=config.horizon, solver=config.solver)
    else:
        schedule, nmpc = design_mpc(params, config)
    design_seconds = time.perf_counter() - start
    progress.step("nonlinear MPC design")
    outcomes, solver, histograms, images = [], {}, {}, []
    for name in scenarios:
        outcome = run_scenario_named(name, nmpc, params)
        outcomes.append(outcome)
        solver[name] = nmpc.log.statistics()
        histograms[name] = solve_time_histogram(nmpc.log)
        images.append(Image(f"nmpc_verification_{name}", f"nonlinear MPC, {name}: {outcome.description}",
                            figure_bytes(plot_outcome(outcome), dpi=100, palette=128)))
        progress.step(f"nonlinear MPC {name}")
    report = VerificationReport(f"NonlinearMpc {config.name}: horizon {config.horizon} at {config.sample_rate:g} Hz, "
                                f"solver {config.solver}", outcomes)
    steps = sum(s["steps"] for s in solver.values())
    fallbacks = sum(s["fallbacks"] for s in solver.values())
    criteria = [{"name": "NMPC solver", "passed": fallbacks == 0,
                 "criterion": f"every step of the nonlinear MPC solved, no fallback to the saturated LQR (this run: "
                              f"{fallbacks} of {steps} steps fell back)"}]
    criteria += [{"name": f"NMPC {o.name}", "criterion": o.criterion, "passed": bool(o.passed)} for o in outcomes]
    data = {"design": {"controller": report.controller, "design_file": DEFAULT_NMPC_DESIGN.name,
                       "description": config.description, "horizon": config.horizon,
                       "sample_rate_hz": config.sample_rate, "solver": config.solver,
                       "design_seconds": design_seconds},
            "solver": solver, "verification": report.to_dict(), "series": {o.name: run_series(o) for o in outcomes},
            "solve_time_histograms": histograms, "seconds": time.perf_counter() - start}
    return data, criteria, images

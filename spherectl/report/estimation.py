"""The report's ``estimation`` stage: observability, estimation error with its 3-sigma band, full state vs output feedback.

It reads the output-feedback LQR design ``controllers/lqr_cruise_imu.toml`` (:data:`DEFAULT_IMU_DESIGN`)
and computes, with the same public functions as ``spherectl design lqr`` on that file:

* the observability of the estimator's linearised model at straight rolling at the design's grid
  speeds (:func:`spherectl.estimation.observability.observability_table`): rank, unobservable and
  weakest directions, conditioning; criterion: only the position and the heading are unobservable;
* the estimation error of the EKF in the ``cruise_lean`` scenario with its 3-sigma band (figure);
* the verification scenarios of the report in both modes, side by side
  (:func:`spherectl.control.output_feedback.verify_output_feedback`), with the filter's NEES/NIS;
  criteria: each scenario passes with the estimator in the loop;
* with ``push`` among the scenarios, the Monte Carlo NEES/NIS check through the pushes
  (:func:`push_consistency`: 10 seeded runs of the push scenario shortened to pushes at 0.5 and 1.5 s of
  2.5 s, the plant driven by the filter's process noise, each run a job on the report's pool); criterion:
  the ANEES and ANIS means inside their 95 % bounds and the ANEES of each push update and the five after it
  within a quarter above the upper bound (docs/guide/estimation.md, "Consistency, measured").

Kept in its own module so that the page's layout (:mod:`spherectl.report.html`) stays untouched: the
page shows the stage's data with its generic table and its images.
"""

from __future__ import annotations

import numpy as np

from ..control.output_feedback import OutputFeedbackReport, consistency, consistency_run, monte_carlo_summary
from ..control.lqr_config import load_lqr_config
from ..control.schedule import design_schedule
from ..control.scheduled_lqr import ScheduledLqr
from ..control.verification import run_scenario_named
from ..data import builtin_path
from ..estimation.design import output_feedback
from ..estimation.observability import observability_table
from ..figures import axes_for, figure_bytes, figure_or_axes
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from .records import Image, StageOutput
from .jobs import run_jobs, run_scenarios

__all__ = ["DEFAULT_IMU_DESIGN", "estimation_stage", "plot_estimation_error", "error_record", "push_consistency",
           "PUSH_MONTE_CARLO"]

DEFAULT_IMU_DESIGN = builtin_path("controllers", "lqr_cruise_imu")
"""The output-feedback LQR design file the stage reads."""

PUSH_MONTE_CARLO = {"runs": 10, "times": (0.5, 1.5), "duration": 2.5}
"""The push scenario's Monte Carlo consistency check of the stage (:func:`push_consistency`)."""

_BAND_STATES = ("lean", "pendulum_pitch", "tilt", "axle_rate", "normal_rate", "gyro_bias_z")


def estimation_stage(params: RobotParams, settings, progress) -> StageOutput:
    """The stage of the module docstring (``settings.scenarios`` are the scenarios run in both modes)."""
    config = load_lqr_config(DEFAULT_IMU_DESIGN)
    est = config.estimator
    scenarios = list(settings.scenarios)
    plotted = "cruise_lean"  # its estimation error is the figure; run once more only when not verified
    extra = [] if plotted in scenarios else [plotted]
    push = "push" in scenarios
    progress.total(2 + 2 * len(scenarios) + len(extra) + (PUSH_MONTE_CARLO["runs"] if push else 0))
    speeds = [v for v in config.speeds if float(v).is_integer()]
    rows = observability_table(params, est.sensors, speeds, config.sample_time, quantisation=est.encoder_quantisation)
    progress.step("observability")
    controller = ScheduledLqr(design_schedule(params, config).table(), simulation_model())
    # the full-state runs: the LQR stage's own when it ran in this process with the same gains (the run's memo)
    full = [o for o, _, _ in run_scenarios(controller, params, scenarios, progress)]
    # the estimator in the loop: each scenario on a fresh loop (seed 0), as verify_output_feedback runs them
    # on one loop it resets (same outcomes); on the scenario pool when the report has one
    jobs = [(name, controller, params, est, tuple(config.speeds), 0) for name in scenarios + extra]
    runs = run_jobs(_output_feedback_job, jobs, [f"{n} with the EKF" for n in scenarios + extra], progress)
    report = OutputFeedbackReport(f"ScheduledLqr {config.name}", est.to_dict(), full,
                                  [o for o, _, _ in runs[:len(scenarios)]],
                                  {name: c for name, (_, c, _) in zip(scenarios, runs)})
    record = next(r for name, (_, _, r) in zip(scenarios + extra, runs) if name == plotted)
    images = [Image("estimation_error", "EKF estimation error with its 3-sigma band, cruise_lean (LQR on the estimate)",
                    figure_bytes(plot_estimation_error(record)))]
    progress.step("estimation error")
    expected = [["heading"], ["x"], ["y"]]
    # standing still, the encoders' held counts (rounding-error states, encoder_quantisation = "markov") add the
    # spin and the lean/tilt split, each known to a count (spherectl.estimation.observability)
    held = sorted(expected + ([["lean", "tilt", "tilt_quantisation"], ["spin", "drive_quantisation"]]
                              if est.encoder_quantisation == "markov" else []))
    criteria = [{"name": "observability", "criterion": "at every moving grid speed only the position and the heading "
                 "(no compass) are unobservable" + (", at standstill also the spin and the lean/tilt split to a "
                                                     "held count" if held != expected else ""),
                 "passed": all(r.unobservable == (expected if r.speed > 0 else held) for r in rows)}]
    side = report.side_by_side()
    for row in side:
        criteria.append({"name": f"LQR + EKF {row['scenario']}",
                         "criterion": f"{row['criterion']} -- with the estimator in the loop (full state: "
                                      f"{'pass' if row['passed_full_state'] else 'FAIL'})",
                         "passed": bool(row["passed_output_feedback"])})
    data = {
        "design": config.name,
        "estimator": {k: v for k, v in est.to_dict().items() if k != "sensors"},
        "observability": {f"{r.speed:g} m/s": {"rank": f"{r.rank} of {r.n_states}",
                                               "unobservable": ", ".join("+".join(d) for d in r.unobservable),
                                               "weakest": "+".join(r.weakest), "weakest_sigma": r.weakest_sigma,
                                               "condition": r.condition} for r in rows},
        "full_state_vs_output_feedback": {row["scenario"]: _compact(row) for row in side},
    }
    if push:
        summary, criterion = push_consistency(controller, params, est, config.speeds, progress)
        data["push_consistency"] = summary
        criteria.append(criterion)
    return StageOutput(data, images, criteria)


def push_consistency(controller, params: RobotParams, estimator, speeds, progress, **check) -> tuple[dict, dict]:
    """``(data, criterion)`` of the Monte Carlo NEES/NIS check through the pushes (module docstring;
    :data:`PUSH_MONTE_CARLO`, whose entries *check* overrides): the runs as jobs on the report's pool,
    the same numbers as :func:`~spherectl.control.output_feedback.monte_carlo_consistency`."""
    options = {**PUSH_MONTE_CARLO, **check}
    runs, times = int(options.pop("runs")), tuple(options["times"])
    seeds = [1000 + i for i in range(runs)]
    jobs = [(controller, params, estimator, tuple(speeds), seed, options) for seed in seeds]
    results = run_jobs(_push_run_job, jobs, [f"push NEES/NIS, seed {seed}" for seed in seeds], progress)
    mc = monte_carlo_summary(results, scenario="push", plant_process_noise=estimator.process_noise)
    anees, anis = np.array(mc["anees"]), np.array(mc["anis"])
    (lo, hi), (lo_m, hi_m) = mc["nees_bounds"], mc["nis_bounds"]
    at = [round(t * estimator.sensors.sample_rate) for t in times]
    window = np.concatenate([np.arange(k, min(k + 6, anees.size)) for k in at])
    passed = bool(lo <= mc["mean_anees"] <= hi and lo_m <= mc["mean_anis"] <= hi_m
                  and np.all(anees[window] <= 1.25 * hi) and np.all(anees[window] >= lo))
    data = {"runs": runs, "updates": mc["updates"], "pushes_s": list(times),
            "ANEES mean": mc["mean_anees"], "ANEES 95 % bounds": mc["nees_bounds"],
            "ANEES inside": mc["anees_inside_95"], "ANEES at the pushes": [float(anees[k]) for k in at],
            "ANEES max after a push (6 updates)": float(anees[window].max()),
            "ANIS mean": mc["mean_anis"], "ANIS 95 % bounds": mc["nis_bounds"], "ANIS inside": mc["anis_inside_95"]}
    criterion = {"name": "EKF push NEES/NIS", "criterion": (
        f"{runs} seeded runs of the push scenario (pushes at {', '.join(f'{t:g}' for t in times)} s of "
        f"{options['duration']:g} s, the plant with the filter's process noise): ANEES and ANIS means inside "
        f"their 95 % bounds, the ANEES at each push and the 5 updates after it inside [{lo:.3g}, 1.25 x {hi:.3g}] "
        f"(ANEES {mc['mean_anees']:.2f}, inside at {100 * mc['anees_inside_95']:.0f} % of the updates; ANIS "
        f"{mc['mean_anis']:.2f}, inside at {100 * mc['anis_inside_95']:.0f} %)"), "passed": passed}
    return data, criterion


def _push_run_job(item):
    """One seeded push run of :func:`push_consistency` (in a worker or here)."""
    controller, params, estimator, speeds, seed, options = item
    return consistency_run(controller, params, estimator, scenario="push", seed=seed, speeds=speeds,
                           plant_process_noise=estimator.process_noise, **options)


def _output_feedback_job(item):
    """One scenario with the estimator in the loop (in a worker or here): ``(outcome, consistency,
    error record)``; the loop is built here from its design (it does not pickle), fresh, so the run
    is the one :func:`~spherectl.control.output_feedback.verify_output_feedback` makes of it."""
    name, controller, params, estimator, speeds, seed = item
    loop = output_feedback(controller, params, estimator, speeds=speeds, seed=seed)
    outcome = run_scenario_named(name, loop, params)
    return outcome, consistency(loop.log, len(loop.em.nees_indices), loop.em.ny), error_record(loop)


def error_record(loop) -> dict:
    """What :func:`plot_estimation_error` draws of a run of *loop* (an
    :class:`~spherectl.estimation.loop.OutputFeedback` after a run): time [s], estimation error and
    the filter's one-sigma per estimator state (SI units), and the state names."""
    a = loop.log.arrays()
    return {"t": a["t"], "error": a["error"], "sigma": a["sigma"], "state_names": list(loop.em.state_names)}


def plot_estimation_error(loop, states=_BAND_STATES, ax=None, *, fig=None):
    """Estimation error (estimate minus truth) of *states* over the run of *loop* (an
    :class:`~spherectl.estimation.loop.OutputFeedback` after a run, or its :func:`error_record`) with
    its 3-sigma band, one row per state; *ax*: one Axes per state, a Figure, or None (a new figure;
    ``fig=`` is the older name). Returns the Figure."""
    a = loop if isinstance(loop, dict) else error_record(loop)
    names = a["state_names"]
    states = [s for s in states if s in names]
    fig, axes = axes_for(figure_or_axes(ax, fig), len(states), 1, figsize=(8, 1.6 * len(states) + 1),
                         what="plot_estimation_error", sharex=True, squeeze=False)
    axes = axes.ravel()
    for ax, name in zip(np.atleast_1d(axes), states):
        i = names.index(name)
        scale, unit = (np.degrees(1.0), "deg" if "rate" not in name and "bias" not in name else "deg/s")
        ax.fill_between(a["t"], -3 * scale * a["sigma"][:, i], 3 * scale * a["sigma"][:, i], color="tab:blue",
                        alpha=0.2, label="3 sigma")
        ax.plot(a["t"], scale * a["error"][:, i], color="tab:blue", lw=0.8, label="error")
        ax.set_ylabel(f"{name}\n[{unit}]")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    np.atleast_1d(axes)[0].set_title("estimate minus truth, and the filter's own 3-sigma band")
    return fig


def _compact(row: dict) -> dict:
    c = row.get("consistency") or {}
    out = {"full_state": "pass" if row["passed_full_state"] else "FAIL",
           "output_feedback": "pass" if row["passed_output_feedback"] else "FAIL",
           "NEES per state": c.get("mean_nees_per_state"), "NIS per measurement": c.get("mean_nis_per_measurement")}
    for key, m in row["metrics"].items():
        if key.startswith(("peak_lean", "lean_settling", "rms_", "settling", "recovery", "overshoot")):
            out[key] = f"{_num(m['full'])} -> {_num(m['output'])}"
    return out


def _num(value) -> str:
    return "n/a" if value is None else f"{value:.4g}"

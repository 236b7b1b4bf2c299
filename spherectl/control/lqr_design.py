"""The LQR design run that ``spherectl design lqr`` writes: schedule, frozen-speed checks, margins, verification.

:func:`run_lqr_design` designs the gain-scheduled LQR of a design file
(:class:`~spherectl.control.lqr_config.LqrConfig`, e.g. ``controllers/lqr_cruise.toml``), checks the
frozen-speed closed loop at every grid speed and midpoint, computes the loop margins, runs the
closed-loop verification scenarios on the nonlinear model (:mod:`spherectl.control.verification`)
and writes, atomically:

* ``DIR/design.json`` -- for every grid speed the gain matrices with ``state_names`` and
  ``input_names``, the operating point (state and torques), each state's definition and unit,
  the control law in words, the frozen-speed eigenvalues and the table the controller runs on
  (:func:`~spherectl.control.schedule.load_schedule` reads it back);
* ``DIR/verification.json`` -- per scenario the criterion, the metrics and pass/fail, and the
  margins per grid speed;
* ``DIR/eigenvalues_vs_speed.png`` (closed-loop beside open-loop), ``DIR/verification_*.png``
  (time histories);
* with ``[sensors]``/``[estimator]`` tables, ``DIR/output_feedback.json``: the same scenarios with
  the estimator in the loop, side by side with the full-state results
  (:mod:`spherectl.control.output_feedback`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..fileio import atomic_write_json
from ..figures import axes_for, figure_or_axes, save_figure
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from .lqr_config import LqrConfig
from .output_feedback import OutputFeedbackReport, verify_output_feedback
from .schedule import GainSchedule, design_schedule
from .scheduled_lqr import ScheduledLqr
from .verification import SCENARIOS, VerificationReport, loop_margins, verify

__all__ = ["LqrDesignRun", "run_lqr_design", "plot_eigenvalues"]


@dataclass
class LqrDesignRun:
    """What :func:`run_lqr_design` computed and wrote.

    Attributes
    ----------
    schedule : GainSchedule
    checks : list of FrozenCheck
        The frozen-speed closed loops at every grid speed and midpoint.
    report : VerificationReport
        The closed-loop scenarios (none with ``verify=False``) and the margins.
    files : list of Path
    output_feedback : OutputFeedbackReport or None
        The scenarios with the estimator in the loop (designs with ``[sensors]``/``[estimator]``).
    """

    schedule: GainSchedule
    checks: list
    report: VerificationReport
    files: list
    output_feedback: OutputFeedbackReport | None = None

    @property
    def stable(self) -> bool:
        """Every frozen-speed closed loop is stable."""
        return all(c.stable for c in self.checks)

    @property
    def passed(self) -> bool:
        """Stable everywhere and every scenario passed (with the estimator too, when there is one)."""
        return self.stable and self.report.passed and (self.output_feedback is None or self.output_feedback.passed)


def run_lqr_design(params: RobotParams, config: LqrConfig, out: str | Path, *, scenarios=None,
                   verify_closed_loop: bool = True) -> LqrDesignRun:
    """Design, check, verify and write the LQR of *config* for *params* into folder *out* (module docstring).

    Parameters
    ----------
    scenarios : sequence of str, optional
        Verification scenarios (names of :data:`~spherectl.control.verification.SCENARIOS`); all if None.
    verify_closed_loop : bool
        Run the closed-loop scenarios (False: design, checks and margins only).
    """
    scenarios = SCENARIOS if scenarios is None else tuple(scenarios)
    for name in scenarios:
        if name not in SCENARIOS:
            raise ParameterError(f"--scenarios {name!r} is not a scenario{did_you_mean(name, SCENARIOS)}; "
                                 f"scenarios: {', '.join(SCENARIOS)}")
    schedule = design_schedule(params, config)
    out = Path(out)
    files = [schedule.save(out / "design.json")]
    checks = schedule.stability()
    files.append(save_figure(plot_eigenvalues(checks), out / "eigenvalues_vs_speed.png"))
    margins = loop_margins(schedule)
    if verify_closed_loop:
        controller = ScheduledLqr(schedule.table(), simulation_model())
        report = verify(controller, params, scenarios=scenarios, description=f"ScheduledLqr {config.name}",
                        margins=margins)
    else:
        report = VerificationReport(f"ScheduledLqr {config.name}", [], margins)
    report.save(out)
    files.append(out / "verification.json")
    of_report = None
    if verify_closed_loop and config.estimator is not None:
        of_report = verify_output_feedback(controller, params, config.estimator, scenarios=scenarios,
                                           speeds=config.speeds, full_state=report.outcomes,
                                           description=f"ScheduledLqr {config.name}")
        files.append(atomic_write_json(out / "output_feedback.json", of_report.to_dict(), indent=1))
    return LqrDesignRun(schedule, checks, report, files, of_report)


def plot_eigenvalues(checks, ax=None, *, fig=None):
    """Real parts and frequencies of the closed-loop (frozen-speed, continuous) and open-loop
    eigenvalues against speed, on *ax* (two Axes, a Figure, or None: a new figure; ``fig=`` is the older
    name); returns the :class:`~matplotlib.figure.Figure`."""
    fig, axes = axes_for(figure_or_axes(ax, fig), 2, 1, figsize=(8, 7), what="plot_eigenvalues", sharex=True)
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
    return fig

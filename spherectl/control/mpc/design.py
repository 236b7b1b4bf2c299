"""MPC design files, limit-binding verification scenarios beside the LQR, and the design run of ``spherectl design mpc``.

**Design file** (TOML; ``controllers/mpc_cruise.toml``, ``controllers/nmpc_track.toml``): a
``[design]`` table (``name``, ``description``, ``kind`` = ``"linear"`` or ``"nonlinear"``,
``lqr_file`` -- the LQR design file whose weights give the stage and terminal cost, relative to
the MPC file --, ``sample_rate`` [Hz], ``horizon``, and for ``linear`` ``route`` and ``solver``
(:data:`~spherectl.control.mpc.base.ROUTES`, :data:`~spherectl.control.mpc.base.SOLVERS`), for ``nonlinear`` ``solver``
(:data:`~spherectl.control.mpc.nonlinear.NLP_SOLVERS`)), a ``[limits]`` table (the fields of
:class:`~spherectl.control.mpc.limits.MpcLimits`) and an optional ``[verification]`` table (``scenarios``: the
LQR issue's :data:`~spherectl.control.verification.SCENARIOS` to run, ``limit_scenarios``: names of
:data:`LIMIT_SCENARIOS`). The LQR schedule is designed again at the MPC's sample rate (its
terminal cost and fallback must belong to the MPC's sample time).

**Limit scenarios** (:data:`LIMIT_SCENARIOS`), each run with the MPC and with the saturated LQR
of the same schedule on the nonlinear plant, side by side (:func:`compare_on_limits`):

``tilt_limit_turn``
    A 90 degree heading step at 3 m/s: the LQR tilts the pendulum as far as its gains ask.
``torque_limit_acceleration``
    From standstill to 5 m/s in one step: the drive torque saturates.
``pendulum_swing``
    0 -> 4 m/s, then 4 -> 0 m/s: accelerating and braking swing the pendulum far.

For each: tracking (RMS speed and heading errors), peak lean, peak |tilt|, peak |pendulum pitch|,
peak |torque| and |torque rate|, and the *violations* of the hard limits (amount beyond each
limit, zero when honoured), on the recorded plant samples and the applied inputs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ...estimation.config import EstimatorConfig
from ...exceptions import ParameterError, did_you_mean
from ...figures import save_figure
from ...fileio import JSON_CONVENTIONS, atomic_write_json, read_toml
from ...schema import check_table, integer, number, string, string_list
from ...model.params import RobotParams
from ...model.sphere import simulation_model
from ...simulation.controller import Controller
from ...simulation.initial import InitialCondition
from ...simulation.simulator import SimulationOptions, Simulator
from ..lqr_config import load_lqr_config
from ..output_feedback import verify_output_feedback
from ..schedule import GainSchedule, design_schedule
from ..scheduled_lqr import Reference, ScheduledLqr
from ..verification import SCENARIOS, plot_outcome, verify
from .base import SOLVERS, LinearMpc, check_route_solver
from .limits import MpcLimits
from .nonlinear import NLP_SOLVERS, NonlinearMpc
from .plots import plot_limit_comparison, plot_solve_times
from .prediction import previewed
from .problem import design_check_steps, qp_description

__all__ = ["MPC_KINDS", "LIMIT_SCENARIOS", "MPC_DESIGN_SCHEMA", "MPC_LIMITS_SCHEMA", "MPC_VERIFICATION_SCHEMA", "MpcConfig", "load_mpc_config", "design_mpc", "limit_violations",
           "compare_on_limits", "MpcDesignRun", "run_mpc_design"]

MPC_KINDS: tuple[str, ...] = ("linear", "nonlinear")
"""``linear``: :class:`~spherectl.control.mpc.base.LinearMpc`; ``nonlinear``: :class:`~spherectl.control.mpc.nonlinear.NonlinearMpc`."""

LIMIT_SCENARIOS: tuple[str, ...] = ("tilt_limit_turn", "torque_limit_acceleration", "pendulum_swing")
"""Scenarios in which the limits bind (module docstring)."""

MPC_DESIGN_SCHEMA = {
    "name": string(required=True), "kind": string(MPC_KINDS, required=True), "lqr_file": string(required=True),
    "sample_rate": number("Hz", 1.0, 1e4, required=True), "horizon": integer(1, 2000, required=True),
    "route": string(), "solver": string(), "constraint_tail": integer(0, 500), "description": string(),
}
"""The ``[design]`` table of an MPC design file (:mod:`spherectl.schema`); route and solver are
checked against each other by :class:`MpcConfig`."""

MPC_LIMITS_SCHEMA = {
    "drive_torque": number("N m", 0.0, 1e6, low_open=True, required=True),
    "tilt_torque": number("N m", 0.0, 1e6, low_open=True, required=True),
    "drive_torque_rate": number("N m/s", 0.0, 1e9, low_open=True, allow_inf=True),
    "tilt_torque_rate": number("N m/s", 0.0, 1e9, low_open=True, allow_inf=True),
    "tilt_deg": number("deg", 0.0, 90.0, low_open=True, allow_inf=True),
    "pendulum_pitch_deg": number("deg", 0.0, 180.0, low_open=True, allow_inf=True),
    "lean_deg": number("deg", 0.0, 90.0, low_open=True, allow_inf=True),
    "lean_penalty_linear": number("1/rad", 0.0, 1e12), "lean_penalty_quadratic": number("1/rad^2", 0.0, 1e12, low_open=True),
    "state_margin": number("", 0.0, 0.5, high_open=True),
    "state_penalty_linear": number("", 0.0, 1e12, low_open=True),
    "state_penalty_quadratic": number("", 0.0, 1e12, low_open=True),
}
"""The ``[limits]`` table of an MPC design file (:class:`~spherectl.control.mpc.limits.MpcLimits`; ``"inf"``: no limit)."""

MPC_VERIFICATION_SCHEMA = {"scenarios": string_list(SCENARIOS), "limit_scenarios": string_list(LIMIT_SCENARIOS)}
"""The ``[verification]`` table of an MPC design file."""

_OPTIONS = SimulationOptions(lean_limit_deg=60.0, pendulum_limit_deg=150.0, output_step=0.005)


@dataclass(frozen=True)
class MpcConfig:
    """An MPC design file (module docstring).

    Attributes
    ----------
    name : str
    kind : str
        One of :data:`MPC_KINDS`.
    lqr_file : Path
        The LQR design file (absolute, resolved against the MPC file's folder).
    sample_rate : float
        [Hz], > 0.
    horizon : int
        Stages, >= 1.
    limits : MpcLimits
    route, solver : str
        Linear: a route of :data:`~spherectl.control.mpc.base.ROUTES` and a solver of :data:`~spherectl.control.mpc.base.SOLVERS`;
        nonlinear: ``solver`` one of :data:`~spherectl.control.mpc.nonlinear.NLP_SOLVERS` (``route`` unused).
    description : str
    constraint_tail : int
        Linear, condensed route: stages after the horizon on which the softened state limits are
        also imposed, the LQR alone acting there (:mod:`spherectl.control.mpc.condensed`), >= 0.
    scenarios : tuple of str
        LQR-issue scenarios to verify with.
    limit_scenarios : tuple of str
        :data:`LIMIT_SCENARIOS` to run beside the LQR.
    estimator : EstimatorConfig or None
        The ``[estimator]`` and ``[sensors]`` tables of an output-feedback design; ``None`` for full state.
    """

    name: str
    kind: str
    lqr_file: Path
    sample_rate: float
    horizon: int
    limits: MpcLimits
    route: str = "condensed"
    solver: str = "daqp"
    description: str = ""
    constraint_tail: int = 0
    scenarios: tuple[str, ...] = ("cruise_lean", "heading_step")
    limit_scenarios: tuple[str, ...] = LIMIT_SCENARIOS
    estimator: EstimatorConfig | None = None

    def __post_init__(self) -> None:
        if self.kind not in MPC_KINDS:
            raise ParameterError(f"kind = {self.kind!r} is not one of {', '.join(MPC_KINDS)}"
                                 f"{did_you_mean(str(self.kind), MPC_KINDS)}")
        rate = float(self.sample_rate)
        if not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"sample_rate = {self.sample_rate!r} Hz must be a finite number > 0")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ParameterError(f"horizon = {self.horizon!r} must be an integer >= 1")
        allowed = SOLVERS if self.kind == "linear" else NLP_SOLVERS
        if self.solver not in allowed:
            raise ParameterError(f"solver = {self.solver!r} is not one of {', '.join(allowed)} for kind "
                                 f"{self.kind!r}{did_you_mean(str(self.solver), allowed)}")
        if self.kind == "linear":
            check_route_solver(self.route, self.solver)
        if isinstance(self.constraint_tail, bool) or not isinstance(self.constraint_tail, int) \
                or not 0 <= self.constraint_tail <= 500:
            raise ParameterError(f"constraint_tail = {self.constraint_tail!r} must be an integer number of stages in "
                                 "[0, 500]")
        if self.constraint_tail and not (self.kind == "linear" and self.route == "condensed"):
            raise ParameterError(f"constraint_tail = {self.constraint_tail} needs kind 'linear' with route 'condensed'")
        for name in self.scenarios:
            if name not in SCENARIOS:
                raise ParameterError(f"scenario {name!r} is not one of {', '.join(SCENARIOS)}"
                                     f"{did_you_mean(name, SCENARIOS)}")
        for name in self.limit_scenarios:
            if name not in LIMIT_SCENARIOS:
                raise ParameterError(f"limit scenario {name!r} is not one of {', '.join(LIMIT_SCENARIOS)}"
                                     f"{did_you_mean(name, LIMIT_SCENARIOS)}")
        object.__setattr__(self, "sample_rate", rate)
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "limit_scenarios", tuple(self.limit_scenarios))

    def to_dict(self) -> dict:
        """Plain dict (for ``design.json``)."""
        return {"name": self.name, "kind": self.kind, "lqr_file": str(self.lqr_file), "sample_rate": self.sample_rate,
                "horizon": self.horizon, "route": self.route if self.kind == "linear" else None,
                "solver": self.solver, "constraint_tail": self.constraint_tail, "description": self.description,
                "limits": self.limits.to_dict(),
                "scenarios": list(self.scenarios), "limit_scenarios": list(self.limit_scenarios),
                "estimator": None if self.estimator is None else self.estimator.to_dict()}


def load_mpc_config(path: str | Path) -> MpcConfig:
    """Read an MPC design file (module docstring)."""
    path = Path(path)
    data = read_toml(path, "design file", ParameterError)
    return _config_from_mapping(data, path)


def _config_from_mapping(data: Mapping[str, Any], path: Path) -> MpcConfig:
    src = f"design file {path.name}"
    tables = ("design", "limits", "verification", "sensors", "estimator")
    for key in data:
        if key not in tables:
            raise ParameterError(f"{src}: unknown table [{key}]{did_you_mean(key, tables)}"
                                 "; tables: [design], [limits], [verification], [sensors], [estimator]")
    if "design" not in data or "limits" not in data:
        raise ParameterError(f"{src} needs the tables [design] and [limits]")
    design = check_table(data["design"], MPC_DESIGN_SCHEMA, where=src, name="design")
    limits_table = check_table(data["limits"], MPC_LIMITS_SCHEMA, where=src, name="limits", noun="limit")
    try:
        limits = MpcLimits(**{k: (math.inf if v == "inf" else v) for k, v in limits_table.items()})
    except ParameterError as exc:
        raise ParameterError(f"{src}: [limits] {exc}") from None
    ver = check_table(data.get("verification", {}), MPC_VERIFICATION_SCHEMA, where=src, name="verification")
    lqr = Path(design.pop("lqr_file"))
    lqr = lqr if lqr.is_absolute() else (path.parent / lqr)
    if design.get("kind") == "nonlinear" and "solver" not in design:
        design["solver"] = "ipopt"
    estimator = EstimatorConfig.from_tables(data.get("estimator"), data.get("sensors"), source=src)
    try:
        return MpcConfig(lqr_file=lqr.resolve(), limits=limits, estimator=estimator, **design, **ver)
    except ParameterError as exc:
        raise ParameterError(f"{src}: {exc}") from None


def design_mpc(params: RobotParams, config: MpcConfig) -> tuple[GainSchedule, Controller]:
    """The LQR schedule at the MPC's sample rate and the MPC controller of *config*."""
    lqr = dataclasses.replace(load_lqr_config(config.lqr_file), sample_rate=config.sample_rate,
                              drive_torque_limit=config.limits.drive_torque, tilt_torque_limit=config.limits.tilt_torque)
    schedule = design_schedule(params, lqr)
    model = simulation_model()
    if config.kind == "linear":
        ctrl = LinearMpc(schedule, model, config.limits, horizon=config.horizon, route=config.route,
                         solver=config.solver, constraint_tail=config.constraint_tail)
    else:
        ctrl = NonlinearMpc(schedule, model, config.limits, horizon=config.horizon, solver=config.solver)
    return schedule, ctrl


# ---------------------------------------------------------------------- limit scenarios
def limit_violations(traj, limits: MpcLimits, sample_time: float) -> dict:
    """How far a run went beyond each hard limit (0 when honoured) and the peaks, from the
    recorded samples (states) and the applied inputs (held per controller sample)."""
    s = traj.signals
    tilt = np.abs(s["tilt"])
    pitch = np.abs(np.angle(np.exp(1j * s["pendulum_pitch"])))
    u = traj.u
    step = max(1, int(round(sample_time / float(np.median(np.diff(traj.t))))))
    held = u[::step]
    rates = np.abs(np.diff(held, axis=0)) / sample_time if len(held) > 1 else np.zeros((1, 2))
    out = {"peak_tilt_deg": float(np.degrees(tilt.max())), "peak_pendulum_pitch_deg": float(np.degrees(pitch.max())),
           "peak_lean_deg": float(np.degrees(np.abs(s["lean"]).max())),
           "peak_drive_torque_nm": float(np.abs(u[:, 0]).max()), "peak_tilt_torque_nm": float(np.abs(u[:, 1]).max()),
           "peak_drive_torque_rate_nm_s": float(rates[:, 0].max()), "peak_tilt_torque_rate_nm_s": float(rates[:, 1].max())}
    viol = {"tilt_deg": out["peak_tilt_deg"] - limits.tilt_deg,
            "pendulum_pitch_deg": out["peak_pendulum_pitch_deg"] - limits.pendulum_pitch_deg,
            "drive_torque_nm": out["peak_drive_torque_nm"] - limits.drive_torque,
            "tilt_torque_nm": out["peak_tilt_torque_nm"] - limits.tilt_torque,
            "drive_torque_rate_nm_s": out["peak_drive_torque_rate_nm_s"] - limits.drive_torque_rate,
            "tilt_torque_rate_nm_s": out["peak_tilt_torque_rate_nm_s"] - limits.tilt_torque_rate}
    out["violations"] = {k: max(0.0, float(v)) if math.isfinite(v) else 0.0 for k, v in viol.items()}
    # honoured up to 1e-4 of the limit: the QP solver's tolerance on an active input or rate limit
    # (tilt and pitch have the MPC's margin, so any excess there is real)
    scale = {"tilt_deg": 1e-9, "pendulum_pitch_deg": 1e-9, "drive_torque_nm": 1e-4 * limits.drive_torque,
             "tilt_torque_nm": 1e-4 * limits.tilt_torque, "drive_torque_rate_nm_s": 1e-4 * limits.drive_torque_rate,
             "tilt_torque_rate_nm_s": 1e-4 * limits.tilt_torque_rate}
    out["hard_limits_honoured"] = all(v <= scale[k] for k, v in out["violations"].items())
    return out


def _scenario(name: str):
    if name == "tilt_limit_turn":
        return InitialCondition(speed=3.0), 8.0, lambda t: Reference(3.0, math.radians(90.0) if t >= 1.0 else 0.0)
    if name == "torque_limit_acceleration":
        return InitialCondition(), 8.0, lambda t: Reference(5.0 if t >= 0.5 else 0.0, 0.0)
    if name == "pendulum_swing":
        return InitialCondition(), 12.0, lambda t: Reference(4.0 if 0.5 <= t < 6.5 else 0.0, 0.0)
    raise ParameterError(f"limit scenario {name!r} is not one of {', '.join(LIMIT_SCENARIOS)}"
                         f"{did_you_mean(name, LIMIT_SCENARIOS)}")


def _run_one(controller: Controller, params: RobotParams, name: str, limits: MpcLimits):
    ic, duration, ref = _scenario(name)
    model = simulation_model()
    traj = Simulator(model, params, options=_OPTIONS).run(ic.state(model, params), duration, controller,
                                                          reference=previewed(ref))
    s = traj.signals
    ref_v = np.array([ref(t).speed for t in traj.t])
    ref_h = np.array([ref(t).heading for t in traj.t])
    metrics = {"status": traj.status, "reason": traj.reason,
               "rms_speed_error_m_s": float(np.sqrt(np.mean((s["forward_speed"] - ref_v) ** 2))),
               "rms_heading_error_deg": float(np.degrees(np.sqrt(np.mean(np.angle(np.exp(1j * (s["heading"] - ref_h)))
                                                                         ** 2)))),
               **limit_violations(traj, limits, controller.sample_time)}
    log = getattr(controller, "log", None)
    if log is not None:
        metrics["solve_time"] = log.statistics()
    return metrics, traj


def compare_on_limits(mpc: Controller, schedule: GainSchedule, params: RobotParams, limits: MpcLimits,
                      scenarios=LIMIT_SCENARIOS) -> dict:
    """Each scenario with the MPC and the saturated LQR (same schedule) side by side:
    ``{scenario: {"mpc": metrics, "lqr": metrics, "trajectories": {...}}}``."""
    model = simulation_model()
    lqr = ScheduledLqr(schedule.table(), model)
    out = {}
    for name in scenarios:
        m_mpc, t_mpc = _run_one(mpc, params, name, limits)
        m_lqr, t_lqr = _run_one(lqr, params, name, limits)
        out[name] = {"mpc": m_mpc, "lqr": m_lqr, "trajectories": {"mpc": t_mpc, "lqr": t_lqr}}
    return out


# ---------------------------------------------------------------------- the design run
@dataclass
class MpcDesignRun:
    """What :func:`run_mpc_design` computed and wrote.

    Attributes
    ----------
    schedule : GainSchedule
        The LQR schedule at the MPC's sample time (terminal cost and fallback).
    controller : LinearMpc or NonlinearMpc
    report : VerificationReport
        The LQR issue's scenarios run with the MPC.
    comparison : dict
        Per limit scenario the MPC's and the LQR's figures and trajectories (:func:`compare_on_limits`).
    verification : dict
        What ``verification.json`` holds.
    files : list of Path
    """

    schedule: GainSchedule
    controller: Controller
    report: object
    comparison: dict
    verification: dict
    files: list

    @property
    def passed(self) -> bool:
        """Every hard limit honoured and every scenario passed."""
        return bool(self.verification["all_passed"])


def run_mpc_design(params: RobotParams, config: MpcConfig, out: str | Path) -> MpcDesignRun:
    """Design the MPC of *config* for *params*, verify it beside the LQR and write into folder *out*:
    ``design.json``, ``verification.json``, ``verification_*.png``, ``limits_*.png``, ``solve_times.png``."""
    schedule, mpc = design_mpc(params, config)
    out = Path(out)
    design = {"format": "spherectl.mpc_design", "format_version": 2, "conventions": JSON_CONVENTIONS,
              "config": config.to_dict(),
              "controller": type(mpc).__name__, "sample_time": mpc.sample_time,
              "params": params.to_dict(),
              "lqr_schedule": schedule.to_dict()}
    design["problem"] = ("see spherectl.control.mpc.base (linear) / spherectl.control.mpc.nonlinear (nonlinear): stage cost Q Ts, R Ts from the LQR "
                         "weights, terminal cost the LQR's discrete Riccati solution, hard torque and torque-rate "
                         "limits, tilt and pendulum-pitch limits as exact-penalty soft constraints (L1 weight "
                         "state_penalty_linear above their multipliers: the hard solution whenever one exists, and "
                         "always feasible), soft lean limit with penalties lean_penalty_linear, lean_penalty_quadratic; "
                         "written out in full under 'qp' (format_version 2)")
    if config.kind == "linear" and config.route == "condensed":  # the QP, rebuildable without spherectl
        design["qp"] = qp_description(mpc)
        design["qp"]["check_steps"] = design_check_steps(
            mpc, params, [(name, ic, previewed(ref)) for name in config.limit_scenarios
                          for ic, _, ref in [_scenario(name)]])
    else:
        design["qp"] = None
        design["qp_note"] = ("written out for the linear MPC on route 'condensed' only (the sparse routes carry a "
                             "slack per stage, the nonlinear MPC a QP that changes every step)")
    files = [atomic_write_json(out / "design.json", design, indent=1)]
    report = verify(mpc, params, scenarios=config.scenarios, description=f"{type(mpc).__name__} {config.name}")
    stats_all = mpc.log.statistics() if report.outcomes else {}
    comparison = compare_on_limits(mpc, schedule, params, config.limits, config.limit_scenarios)
    honoured = all(c["mpc"]["hard_limits_honoured"] for c in comparison.values())
    verification = {"controller": report.controller, "all_passed": bool(report.passed and honoured),
                    "hard_limits_honoured": honoured, "limits": config.limits.to_dict(),
                    "scenarios": [o.to_dict() for o in report.outcomes],
                    "solve_time_last_scenario": stats_all,
                    "limit_scenarios": {k: {"mpc": v["mpc"], "lqr": v["lqr"]} for k, v in comparison.items()}}
    if config.estimator is not None and report.outcomes:
        of_report = verify_output_feedback(mpc, params, config.estimator, scenarios=config.scenarios,
                                           speeds=tuple(schedule.speeds), full_state=report.outcomes,
                                           description=f"{type(mpc).__name__} {config.name}")
        verification["output_feedback"] = of_report.to_dict()
        verification["all_passed"] = bool(verification["all_passed"] and of_report.passed)
        files.append(atomic_write_json(out / "output_feedback.json", of_report.to_dict(), indent=1))
    files.append(atomic_write_json(out / "verification.json", verification, indent=1))
    for o in report.outcomes:
        files.append(plot_outcome(o, out / f"verification_{o.name}.png"))
    for name, v in comparison.items():
        files.append(save_figure(plot_limit_comparison(name, v, config.limits), out / f"limits_{name}.png"))
    files.append(save_figure(plot_solve_times(comparison, mpc.sample_time), out / "solve_times.png"))
    return MpcDesignRun(schedule, mpc, report, comparison, verification, files)

"""Task kinds that design or verify a controller on every sample: the scheduled LQR's design, and
the closed-loop verification scenarios with the LQR or the MPC of a design file.

``lqr_design``
    The gain-scheduled LQR of a design file (:func:`spherectl.design_schedule`) designed for
    the sample, and its frozen-speed closed-loop stability over the grid.
``lqr_verification``
    The closed-loop verification scenarios (:mod:`spherectl.control.verification`) with the scheduled
    LQR on the sample as the plant; the controller is designed once for the study's nominal
    robot (``design_for = "nominal"``, the robustness question) or for each sample
    (``"sample"``). Figures: ``<scenario>_passed``, ``all_passed`` and every metric as
    ``<scenario>.<metric>``.
``mpc_verification``
    The same with the MPC of an MPC design file (:func:`spherectl.control.mpc.design.design_mpc`),
    and the fallbacks of each scenario's last simulation.

Each kind is declared here (:data:`LQR_DESIGN_TASK`, ...) and registered by :mod:`spherectl.studies.tasks`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..control.lqr_config import load_lqr_config
from ..control.mpc.design import design_mpc, load_mpc_config
from ..control.schedule import design_schedule
from ..control.scheduled_lqr import ScheduledLqr
from ..control.verification import SCENARIOS, run_scenario_named
from ..exceptions import ParameterError, StudyError, did_you_mean
from ..fileio import flatten
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from .taskkind import REQUIRED, TaskKind

__all__ = ["lqr_design_task", "lqr_verification_task", "mpc_verification_task", "LQR_DESIGN_TASK",
           "LQR_VERIFICATION_TASK", "MPC_VERIFICATION_TASK"]


def lqr_design_task(params: RobotParams, settings: Mapping[str, Any]) -> dict:
    """The scheduled LQR of a design file designed for *params* (task kind ``lqr_design``).

    Parameters
    ----------
    params : RobotParams
    settings : dict
        ``design`` (an LQR design file, :func:`spherectl.load_lqr_config`), ``midpoints``
        (check the frozen closed loop between grid speeds too).

    Returns
    -------
    dict
        See ``TASKS["lqr_design"].figures``.
    """
    schedule = design_schedule(params, _lqr_config(settings["design"]))
    checks = schedule.stability(midpoints=settings["midpoints"])
    return {"design_stable": all(c.stable for c in checks),
            "unstable_checks": sum(not c.stable for c in checks),
            "worst_max_real_continuous": max(c.max_real_continuous for c in checks),
            "worst_max_abs_discrete": max(c.max_abs_discrete for c in checks),
            "design_seconds": schedule.design_seconds}


def lqr_verification_task(params: RobotParams, settings: Mapping[str, Any], *, nominal: RobotParams) -> dict:
    """Verification scenarios with the scheduled LQR on the plant *params* (``lqr_verification``).

    Parameters
    ----------
    params : RobotParams
        The plant of this sample.
    settings : dict
        ``design`` (an LQR design file), ``scenarios`` (names of
        :data:`spherectl.control.verification.SCENARIOS`), ``options`` (``scenario -> {option: value}``,
        e.g. ``{cruise_lean = {duration = 6.0}}``), ``design_for`` ("nominal" or "sample").
    nominal : RobotParams
        The study's base robot (the controller is designed for it with ``design_for = "nominal"``).

    Returns
    -------
    dict
        ``<scenario>_passed``, ``all_passed`` and ``<scenario>.<metric>`` for every number.
    """
    designed_for = nominal if settings["design_for"] == "nominal" else params
    table = _lqr_table(designed_for, settings["design"])
    controller = ScheduledLqr(table, simulation_model())
    return _verify(controller, params, settings)


def mpc_verification_task(params: RobotParams, settings: Mapping[str, Any], *, nominal: RobotParams) -> dict:
    """Verification scenarios with the MPC of an MPC design file on the plant *params*
    (``mpc_verification``).

    Parameters
    ----------
    params : RobotParams
        The plant of this sample.
    settings : dict
        ``design`` (an MPC design file, :func:`spherectl.control.mpc.design.load_mpc_config`), and
        ``scenarios``, ``options``, ``design_for`` as for ``lqr_verification``.
    nominal : RobotParams
        The study's base robot (the MPC and its LQR are designed for it with
        ``design_for = "nominal"``).

    Returns
    -------
    dict
        ``<scenario>_passed``, ``all_passed``, ``<scenario>.<metric>`` for every number, and the
        MPC's ``<scenario>.fallbacks`` (steps of the scenario's last simulation that fell back
        to the saturated LQR).
    """
    designed_for = nominal if settings["design_for"] == "nominal" else params
    _, controller = design_mpc(designed_for, load_mpc_config(settings["design"]))
    return _verify(controller, params, settings)


def _verify(controller, params: RobotParams, settings: Mapping[str, Any]) -> dict:
    """Run the study's verification scenarios with *controller* on the plant *params* (with an
    MPC's solve log, also the fallbacks of each scenario's last simulation)."""
    out: dict[str, Any] = {}
    passed = []
    log = getattr(controller, "log", None)
    for name in settings["scenarios"]:
        outcome = run_scenario_named(name, controller, params, **settings["options"].get(name, {}))
        out[f"{name}_passed"] = bool(outcome.passed)
        passed.append(bool(outcome.passed))
        for key, value in flatten(outcome.metrics, f"{name}."):
            if isinstance(value, _FIGURE_TYPES) or value is None:
                out[key] = value
        if log is not None and hasattr(log, "records"):
            out[f"{name}.fallbacks"] = int(sum(bool(r.fallback) for r in log.records))
    out["all_passed"] = all(passed)
    return out


@functools.lru_cache(maxsize=8)
def _lqr_config(path: str):
    return load_lqr_config(path)


@functools.lru_cache(maxsize=8)
def _lqr_table(params: RobotParams, path: str):
    return design_schedule(params, _lqr_config(path)).table()


_FIGURE_TYPES = (bool, np.bool_, int, float, np.integer, np.floating, str)
"""The metric values a verification task records as figures (nested tables are flattened)."""


def _check_design_file(s: dict, where: str, root: Path, *, kind: str = "LQR") -> dict:
    path = s["design"]
    if not isinstance(path, str):
        raise StudyError(f"{where}: [task] design = {path!r} must be the path of an {kind} design file (.toml)")
    full = Path(path) if Path(path).is_absolute() else (root / path).resolve()
    try:
        if kind == "MPC":
            load_mpc_config(full)
        else:
            _lqr_config(str(full))
    except ParameterError as exc:
        raise StudyError(f"{where}: [task] design: {exc}") from None
    except OSError as exc:
        raise StudyError(f"{where}: [task] design = {path!r}: cannot read {full}: {exc.strerror}") from None
    s["design"] = str(full)
    return s


def _check_lqr_design(s: dict, where: str, root: Path) -> dict:
    s = _check_design_file(s, where, root)
    if not isinstance(s["midpoints"], bool):
        raise StudyError(f"{where}: [task] midpoints = {s['midpoints']!r} must be true or false")
    return s


def _check_lqr_verification(s: dict, where: str, root: Path, *, kind: str = "LQR") -> dict:
    s = _check_design_file(s, where, root, kind=kind)
    scenarios = s["scenarios"]
    if not isinstance(scenarios, list) or not scenarios:
        raise StudyError(f"{where}: [task] scenarios = {scenarios!r} must be a non-empty list of "
                         f"{', '.join(SCENARIOS)}")
    for name in scenarios:
        if name not in SCENARIOS:
            raise StudyError(f"{where}: [task] scenarios: {name!r} is not a verification scenario"
                             f"{did_you_mean(str(name), SCENARIOS)}; scenarios: {', '.join(SCENARIOS)}")
    options = s["options"]
    if not isinstance(options, dict):
        raise StudyError(f"{where}: [task] options = {options!r} must be a table of scenario -> options")
    for name, table in options.items():
        if name not in scenarios:
            raise StudyError(f"{where}: [task] options.{name}: {name!r} is not one of the scenarios run"
                             f"{did_you_mean(str(name), scenarios)} ({', '.join(scenarios)})")
        if not isinstance(table, dict):
            raise StudyError(f"{where}: [task] options.{name} = {table!r} must be a table of keyword options")
    if s["design_for"] not in ("nominal", "sample"):
        raise StudyError(f"{where}: [task] design_for = {s['design_for']!r} must be 'nominal' (one controller, "
                         "designed for the base robot) or 'sample' (designed for each sample)"
                         f"{did_you_mean(str(s['design_for']), ('nominal', 'sample'))}")
    return s


def _check_mpc_verification(s: dict, where: str, root: Path) -> dict:
    return _check_lqr_verification(s, where, root, kind="MPC")


LQR_DESIGN_TASK = TaskKind(
    name="lqr_design", function=lqr_design_task,
    description="the scheduled LQR of a design file designed for the sample, frozen-speed stability",
    settings={"design": REQUIRED, "midpoints": True},
    figures={
        "design_stable": "bool: every frozen-speed closed loop (continuous and discrete) is stable",
        "unstable_checks": "1: frozen-speed checks that are not stable",
        "worst_max_real_continuous": "1/s: largest real part of the continuous closed-loop eigenvalues",
        "worst_max_abs_discrete": "1: largest modulus of the discrete closed-loop eigenvalues",
        "design_seconds": "s: wall time of the design",
    },
    check=_check_lqr_design, rank_by="worst_max_real_continuous", worst="highest")
"""The ``lqr_design`` kind."""

LQR_VERIFICATION_TASK = TaskKind(
    name="lqr_verification", function=lqr_verification_task,
    description="verification scenarios on the sample with the scheduled LQR (designed for nominal or the sample)",
    settings={"design": REQUIRED, "scenarios": ["cruise_lean"], "options": {}, "design_for": "nominal"},
    figures=None, check=_check_lqr_verification, rank_by=None, needs_nominal=True)
"""The ``lqr_verification`` kind."""

MPC_VERIFICATION_TASK = TaskKind(
    name="mpc_verification", function=mpc_verification_task,
    description="verification scenarios on the sample with the MPC of a design file (designed for nominal or the sample)",
    settings={"design": REQUIRED, "scenarios": ["cruise_lean"], "options": {}, "design_for": "nominal"},
    figures=None, check=_check_mpc_verification, rank_by=None, needs_nominal=True)
"""The ``mpc_verification`` kind."""

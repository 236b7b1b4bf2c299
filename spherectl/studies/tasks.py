"""The tasks a batch study runs on each sample: a registry of kinds, and the built-in ones.

A task kind is a function ``function(params, settings) -> dict`` of figures (numbers, booleans,
strings or ``None``) with a declaration of its settings (names and defaults, a check that
normalises them and names a wrong one) and of its figures (name -> unit and meaning). Kinds live
in :data:`TASKS` under their name; :func:`register_task` adds one, which is how controller
design and closed-loop verification tasks plug in. A study may also name any importable
function as ``kind = "package.module:function"`` (settings then pass through unchecked, and the
figures are whatever it returns).

Built-in kinds
--------------
``onset_speed``
    An eigenvalue sweep of steady straight rolling over speed for one tilt mode
    (:func:`spherectl.speed_sweep`): the onset speed of the instability, the crossing mode.
``scenario``
    A simulation scenario (:func:`spherectl.run_scenario`: a built-in thesis case or a file)
    and its measured figures, with ``<figure>_passed`` where the figure has a tolerance.
``speed_hold``
    A closed-loop run with :class:`spherectl.SpeedHoldPD` from a leaning start: how well the
    speed is held, how far the axle leans, and pass/fail verification criteria.
``lqr_design``
    The gain-scheduled LQR of a design file (:func:`spherectl.design_schedule`) designed for
    the sample, and its frozen-speed closed-loop stability over the grid.
``lqr_verification``
    The closed-loop verification scenarios (:mod:`spherectl.control.verification`) with the scheduled
    LQR on the sample as the plant; the controller is designed once for the study's nominal
    robot (``design_for = "nominal"``, the robustness question) or for each sample
    (``"sample"``). Figures: ``<scenario>_passed``, ``all_passed`` and every metric as
    ``<scenario>.<metric>``.

Extension point: an MPC (not in the package yet) plugs in as one more kind, a function of
``(params, settings, nominal=...)`` registered with :func:`register_task`; the verification
scenarios take any :class:`~spherectl.simulation.controller.Controller`.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..control.mpc.design import design_mpc, load_mpc_config
from ..control.lqr_config import load_lqr_config
from ..control.schedule import design_schedule
from ..control.scheduled_lqr import ScheduledLqr
from ..control.verification import SCENARIOS, run_scenario_named
from ..exceptions import ParameterError, StudyError, did_you_mean
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from ..simulation.controller import SpeedHoldPD
from ..simulation.initial import InitialCondition
from ..simulation.scenarios import BUILTIN, ScenarioError, load_scenario, run_scenario
from ..simulation.simulator import SimulationOptions, Simulator
from ..stability.axes import SWEEP_TILT_MODES
from ..stability.modes import NEUTRAL_TOL
from ..stability.sweep import speed_sweep

__all__ = [
    "TaskKind",
    "TASKS",
    "REQUIRED",
    "register_task",
    "task_kind",
    "onset_speed_task",
    "scenario_task",
    "speed_hold_task",
    "lqr_design_task",
    "lqr_verification_task",
    "mpc_verification_task",
]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED = _Required()
"""Default of a setting that a study must give."""


@dataclass(frozen=True)
class TaskKind:
    """A kind of task a study can run on every sample.

    Attributes
    ----------
    name : str
        Registry name (``[task] kind``).
    function : callable
        ``function(params: RobotParams, settings: dict) -> dict`` of figures. It may raise: the
        sample is then recorded as failed with the error. It must be importable by name
        (a module-level function) for the process-pool and Dask backends.
    description : str
        One line.
    settings : dict or None
        ``name -> default`` (:data:`REQUIRED` for none); ``None`` accepts any settings unchecked.
    figures : dict or None
        ``name -> "unit: meaning"``; ``None`` when the figures depend on the settings in a way
        only a run reveals.
    check : callable or None
        ``check(settings, where, root) -> dict``: normalise the completed settings (types,
        ranges, paths relative to *root*), raising :class:`~spherectl.studies.study.StudyError` that
        names the key.
    rank_by : str or None
        The figure whose extreme marks the worst samples by default.
    worst : {"lowest", "highest"}
        Which end of ``rank_by`` is worst.
    needs_nominal : bool
        Call ``function(params, settings, nominal=base)`` with the study's base robot too (a
        controller designed for the nominal robot, verified on the sample).
    """

    name: str
    function: Callable[[RobotParams, dict], dict]
    description: str = ""
    settings: Mapping[str, Any] | None = None
    figures: Mapping[str, str] | None = None
    check: Callable[[dict, str, Path], dict] | None = None
    rank_by: str | None = None
    worst: str = "lowest"
    needs_nominal: bool = False

    def check_settings(self, table: Mapping[str, Any], *, where: str = "<study>", root: Path | None = None) -> dict:
        """The completed, checked settings from a study's ``[task]`` table (without ``kind``)."""
        if self.settings is None:
            return dict(table)
        for key in table:
            if key not in self.settings:
                raise StudyError(f"{where}: [task] {key!r} is not a setting of task {self.name!r}"
                                 f"{did_you_mean(str(key), self.settings)}; settings: {', '.join(self.settings)}")
        merged = {k: table.get(k, v) for k, v in self.settings.items()}
        missing = [k for k, v in merged.items() if v is REQUIRED]
        if missing:
            raise StudyError(f"{where}: [task] {self.name!r} needs {', '.join(missing)}")
        if self.check is not None:
            merged = self.check(merged, where, root or Path.cwd())
        return merged

    def figure_names(self, settings: Mapping[str, Any] | None = None) -> list[str] | None:
        """Names of the figures this task returns (``None``: known only from a run)."""
        return None if self.figures is None else list(self.figures)


TASKS: dict[str, TaskKind] = {}
"""Task kinds by name (the built-in ones: ``onset_speed``, ``scenario``, ``speed_hold``)."""


def register_task(kind: TaskKind, *, replace: bool = False) -> TaskKind:
    """Add *kind* to :data:`TASKS` (``replace=True`` to overwrite one of the same name)."""
    if not isinstance(kind, TaskKind):
        raise TypeError(f"register_task takes a TaskKind, got {type(kind).__name__}")
    if kind.name in TASKS and not replace:
        raise ParameterError(f"a task kind named {kind.name!r} is already registered; pass replace=True to "
                             "overwrite it")
    if kind.worst not in ("lowest", "highest"):
        raise ParameterError(f"task {kind.name!r}: worst = {kind.worst!r} must be 'lowest' or 'highest'")
    TASKS[kind.name] = kind
    return kind


def task_kind(name: str, *, where: str = "<study>") -> TaskKind:
    """The kind named *name*: a key of :data:`TASKS`, or ``"module:function"`` to import."""
    if name in TASKS:
        return TASKS[name]
    if ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            obj = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise StudyError(f"{where}: [task] kind = {name!r} cannot be imported: {exc}") from None
        if isinstance(obj, TaskKind):
            return obj
        if not callable(obj):
            raise StudyError(f"{where}: [task] kind = {name!r} is not callable")
        return TaskKind(name=name, function=obj, description=f"imported {name}")
    raise StudyError(f"{where}: [task] kind = {name!r} is not a task kind{did_you_mean(name, TASKS)}; kinds: "
                     f"{', '.join(TASKS)} (or \"package.module:function\")")


# ====================================================================== onset_speed
def onset_speed_task(params: RobotParams, settings: Mapping[str, Any]) -> dict:
    """Onset speed of the instability of straight rolling (task kind ``onset_speed``).

    Parameters
    ----------
    params : RobotParams
    settings : dict
        ``tilt_mode`` ("locked", "passive", "servo"), ``speeds`` (increasing list [m/s]),
        ``servo_kp``, ``servo_kd`` (servo only), ``refine`` (bool).

    Returns
    -------
    dict
        See ``TASKS["onset_speed"].figures``.
    """
    s = settings
    gains = {"servo_kp": s["servo_kp"], "servo_kd": s["servo_kd"]} if s["tilt_mode"] == "servo" else {}
    sweep = speed_sweep(params, np.asarray(s["speeds"], dtype=float), s["tilt_mode"], refine=s["refine"], **gains)
    g = sweep.growth_rates
    losses = [o for o in sweep.onsets if o.direction == "loses stability"]
    unstable_at_start = bool(g[0] > NEUTRAL_TOL)
    first = None if unstable_at_start or not losses else losses[0]
    if unstable_at_start:
        onset, label, freq = float(sweep.speeds[0]), str(sweep.labels[0][int(np.argmax(sweep.eigenvalues[0].real))]), None
    elif first is not None:
        onset, label, freq = first.speed, first.label, abs(first.eigenvalue.imag)
    else:
        onset = label = freq = None
    return {"onset_speed": onset, "onset_mode": label, "onset_frequency": freq,
            "stable_at_lowest_speed": not unstable_at_start, "stable_over_range": bool(np.all(g <= NEUTRAL_TOL)),
            "max_growth_rate": float(np.max(g)), "growth_rate_at_top": float(g[-1])}


def _check_onset(s: dict, where: str, root: Path) -> dict:
    if s["tilt_mode"] not in SWEEP_TILT_MODES:
        raise StudyError(f"{where}: [task] tilt_mode = {s['tilt_mode']!r} is not a sweep tilt mode"
                         f"{did_you_mean(str(s['tilt_mode']), SWEEP_TILT_MODES)}; modes: {', '.join(SWEEP_TILT_MODES)}")
    for key in ("servo_kp", "servo_kd"):
        if s["tilt_mode"] == "servo":
            if s[key] is None:
                raise StudyError(f"{where}: [task] {key} is needed with tilt_mode = \"servo\"")
            s[key] = _number(s[key], f"[task] {key}", where)
        elif s[key] is not None:
            raise StudyError(f"{where}: [task] {key} applies to tilt_mode = \"servo\" only (tilt_mode is "
                             f"{s['tilt_mode']!r}); remove it")
    s["speeds"] = _speed_grid(s["speeds"], where)
    if not isinstance(s["refine"], bool):
        raise StudyError(f"{where}: [task] refine = {s['refine']!r} must be true or false")
    return s


def _speed_grid(value, where: str) -> list[float]:
    if isinstance(value, dict):
        extra = [k for k in value if k not in ("start", "stop", "num")]
        if extra or any(k not in value for k in ("start", "stop", "num")):
            raise StudyError(f"{where}: [task] speeds = {value!r} must be {{ start = .., stop = .., num = .. }} "
                             "or a list of speeds [m/s]")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 2:
            raise StudyError(f"{where}: [task] speeds.num = {num!r} must be an integer >= 2")
        speeds = np.linspace(_number(value["start"], "[task] speeds.start", where),
                             _number(value["stop"], "[task] speeds.stop", where), num).tolist()
    elif isinstance(value, list):
        speeds = [_number(v, "[task] speeds", where) for v in value]
    else:
        raise StudyError(f"{where}: [task] speeds = {value!r} must be a list of speeds [m/s] or "
                         "{ start = .., stop = .., num = .. }")
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise StudyError(f"{where}: [task] speeds must be at least two strictly increasing speeds [m/s], got {speeds}")
    return [float(v) for v in speeds]


# ====================================================================== scenario
def scenario_task(params: RobotParams, settings: Mapping[str, Any]) -> dict:
    """A simulation scenario's measured figures (task kind ``scenario``).

    Parameters
    ----------
    params : RobotParams
        The sample; the scenario's own ``[parameters]`` table is applied over it when
        ``settings["scenario_parameters"]`` is true (it defines the scenario, e.g. a shell held
        fixed), so a swept field that the scenario also sets has no effect then.
    settings : dict
        ``scenario`` (a built-in name or an absolute path), ``duration`` [s] or ``None`` (the
        scenario's), ``scenario_parameters`` (bool).

    Returns
    -------
    dict
        ``run_status``, ``passed`` and every measured figure, with ``<figure>_passed`` where the
        figure is held to a tolerance.
    """
    scenario = _scenario(settings["scenario"])
    changes = {}
    if settings["duration"] is not None:
        changes["duration"] = float(settings["duration"])
    if not settings["scenario_parameters"]:
        changes["parameter_changes"] = {}
    if changes:
        scenario = dataclasses.replace(scenario, **changes)
    result = run_scenario(scenario, base=params)
    out: dict[str, Any] = {"run_status": result.trajectory.status, "passed": result.passed}
    for fig in result.figures:
        out[fig.name] = fig.value
        if fig.passed is not None:
            out[f"{fig.name}_passed"] = bool(fig.passed)
    return out


@functools.lru_cache(maxsize=16)
def _scenario(name: str):
    return load_scenario(name)


def _check_scenario(s: dict, where: str, root: Path) -> dict:
    name = s["scenario"]
    if not isinstance(name, str):
        raise StudyError(f"{where}: [task] scenario = {name!r} must be a built-in name ({', '.join(BUILTIN)}) or "
                         "a .toml file")
    if name not in BUILTIN and name.endswith(".toml") and not Path(name).is_absolute():
        name = str((root / name).resolve())
    try:
        _scenario(name)
    except ScenarioError as exc:
        raise StudyError(f"{where}: [task] scenario: {exc}") from None
    s["scenario"] = name
    if s["duration"] is not None:
        s["duration"] = _number(s["duration"], "[task] duration", where)
        if not s["duration"] > 0:
            raise StudyError(f"{where}: [task] duration = {s['duration']!r} s must be > 0")
    if not isinstance(s["scenario_parameters"], bool):
        raise StudyError(f"{where}: [task] scenario_parameters = {s['scenario_parameters']!r} must be true or false")
    return s


# ====================================================================== speed_hold
def speed_hold_task(params: RobotParams, settings: Mapping[str, Any]) -> dict:
    """Closed-loop speed hold with :class:`spherectl.SpeedHoldPD` (task kind ``speed_hold``).

    The robot starts at rest with the axle leaned by ``initial_lean_deg`` and the controller
    holds the reference ``speed``; the last ``window`` seconds are the steady part.

    Parameters
    ----------
    params : RobotParams
    settings : dict
        See ``TASKS["speed_hold"].settings``.

    Returns
    -------
    dict
        See ``TASKS["speed_hold"].figures``; the criteria are booleans.
    """
    s = settings
    model = simulation_model(tilt=s["tilt"])
    ctrl = SpeedHoldPD(model, params, sample_time=s["sample_time"], speed_gain=s["speed_gain"],
                       drive_damping_gain=s["drive_damping_gain"], tilt_kp=s["tilt_kp"], tilt_kd=s["tilt_kd"],
                       torque_limit=s["torque_limit"])
    constants = {"tilt_lock_angle": 0.0} if s["tilt"] == "locked" else {}
    sim = Simulator(model, params, constants, options=SimulationOptions(
        output_step=s["sample_time"], rtol=s["rtol"], atol=s["rtol"] * 1e-2, lean_limit_deg=s["abort_lean_deg"]))
    x0 = InitialCondition(lean_deg=s["initial_lean_deg"]).state(model, params)
    traj = sim.run(x0, s["duration"], inputs=ctrl, reference=s["speed"])
    sig = traj.signals
    t = traj.t
    lean = np.degrees(np.abs(sig["lean"]))
    late = t >= t[-1] - s["window"]
    speed_err = float(np.max(np.abs(sig["forward_speed"][late] - s["speed"])))
    completed = traj.status == "completed"
    max_lean = float(np.max(lean))
    late_lean = float(np.max(lean[late]))
    torque = float(np.max(np.abs(traj.u[:, 0])))
    held = completed and speed_err <= s["speed_tolerance"] * abs(s["speed"])
    bounded = completed and max_lean <= s["lean_limit_deg"]
    decays = completed and late_lean < abs(s["initial_lean_deg"])
    return {"run_status": traj.status, "final_speed": float(np.mean(sig["forward_speed"][late])),
            "speed_error": speed_err, "max_lean_deg": max_lean, "final_lean_amplitude_deg": late_lean,
            "max_drive_torque": torque, "speed_held": bool(held), "lean_bounded": bool(bounded),
            "lean_decays": bool(decays), "all_criteria": bool(held and bounded and decays)}


def _check_speed_hold(s: dict, where: str, root: Path) -> dict:
    if s["tilt"] not in ("torque", "locked"):
        raise StudyError(f"{where}: [task] tilt = {s['tilt']!r} must be 'torque' (SpeedHoldPD centres it) or "
                         f"'locked'{did_you_mean(str(s['tilt']), ('torque', 'locked'))}")
    for key in ("speed", "initial_lean_deg"):
        s[key] = _number(s[key], f"[task] {key}", where)
    for key in ("duration", "sample_time", "speed_tolerance", "lean_limit_deg", "window", "rtol", "torque_limit"):
        value = s[key]
        if key == "torque_limit" and value == math.inf:
            continue
        s[key] = _number(value, f"[task] {key}", where)
        if not s[key] > 0:
            raise StudyError(f"{where}: [task] {key} = {s[key]!r} must be > 0")
    for key in ("speed_gain", "drive_damping_gain", "tilt_kp", "tilt_kd"):
        s[key] = _number(s[key], f"[task] {key}", where)
    s["abort_lean_deg"] = _number(s["abort_lean_deg"], "[task] abort_lean_deg", where)
    if not 0 < s["abort_lean_deg"] < 90:
        raise StudyError(f"{where}: [task] abort_lean_deg = {s['abort_lean_deg']!r} must lie in (0, 90) degrees")
    if s["window"] > s["duration"]:
        raise StudyError(f"{where}: [task] window = {s['window']} s is longer than duration = {s['duration']} s")
    if abs(s["initial_lean_deg"]) >= s["abort_lean_deg"]:
        raise StudyError(f"{where}: [task] initial_lean_deg = {s['initial_lean_deg']} starts past "
                         f"abort_lean_deg = {s['abort_lean_deg']}")
    return s


# ====================================================================== LQR design and verification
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
        for key, value in _flatten(outcome.metrics, f"{name}."):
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


def _flatten(metrics: Mapping, prefix: str):
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            yield from _flatten(value, f"{prefix}{key}.")
        elif isinstance(value, (bool, np.bool_, int, float, np.integer, np.floating, str)) or value is None:
            yield f"{prefix}{key}", value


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


# ====================================================================== helpers
def _number(value, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StudyError(f"{where}: {key} = {value!r} must be a finite number")
    return float(value)


register_task(TaskKind(
    name="onset_speed", function=onset_speed_task,
    description="eigenvalue sweep of straight rolling over speed: the onset speed of the instability",
    settings={"tilt_mode": "locked", "speeds": REQUIRED, "servo_kp": None, "servo_kd": None, "refine": True},
    figures={
        "onset_speed": "m/s: lowest speed of the range at which straight rolling is unstable (the first loss of "
                       "stability, or the lowest speed if unstable there already); None if stable throughout",
        "onset_mode": "-: label of the mode that goes unstable there (spherectl.stability.sweep)",
        "onset_frequency": "rad/s: its frequency at the onset (None if real or no onset)",
        "stable_at_lowest_speed": "bool: stable at the range's lowest speed",
        "stable_over_range": "bool: stable at every speed of the grid",
        "max_growth_rate": "1/s: largest growth rate over the grid",
        "growth_rate_at_top": "1/s: growth rate at the highest speed",
    },
    check=_check_onset, rank_by="onset_speed", worst="lowest"))

register_task(TaskKind(
    name="scenario", function=scenario_task,
    description="a simulation scenario (thesis chapter 5 cases or a file) and its measured figures",
    settings={"scenario": REQUIRED, "duration": None, "scenario_parameters": True},
    figures=None, check=_check_scenario, rank_by=None))

register_task(TaskKind(
    name="speed_hold", function=speed_hold_task,
    description="closed loop with SpeedHoldPD from a leaning start: speed held, lean bounded and decaying",
    settings={"speed": 0.5, "duration": 4.0, "tilt": "torque", "initial_lean_deg": 2.0, "sample_time": 0.01,
              "speed_gain": 20.0, "drive_damping_gain": 2.0, "tilt_kp": 20.0, "tilt_kd": 2.0,
              "torque_limit": math.inf, "speed_tolerance": 0.15, "lean_limit_deg": 10.0, "window": 1.0,
              "abort_lean_deg": 60.0, "rtol": 1e-6},
    figures={
        "run_status": "-: completed, event (axle past abort_lean_deg) or failed",
        "final_speed": "m/s: mean forward speed over the last window",
        "speed_error": "m/s: largest |forward speed - reference| over the last window",
        "max_lean_deg": "deg: largest |lean| of the axle",
        "final_lean_amplitude_deg": "deg: largest |lean| over the last window",
        "max_drive_torque": "N m: largest |drive torque|",
        "speed_held": "bool: speed_error <= speed_tolerance * |speed| (and the run completed)",
        "lean_bounded": "bool: max_lean_deg <= lean_limit_deg",
        "lean_decays": "bool: final_lean_amplitude_deg < |initial_lean_deg|",
        "all_criteria": "bool: all three criteria hold",
    },
    check=_check_speed_hold, rank_by="speed_error", worst="highest"))

register_task(TaskKind(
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
    check=_check_lqr_design, rank_by="worst_max_real_continuous", worst="highest"))

register_task(TaskKind(
    name="lqr_verification", function=lqr_verification_task,
    description="verification scenarios on the sample with the scheduled LQR (designed for nominal or the sample)",
    settings={"design": REQUIRED, "scenarios": ["cruise_lean"], "options": {}, "design_for": "nominal"},
    figures=None, check=_check_lqr_verification, rank_by=None, needs_nominal=True))

register_task(TaskKind(
    name="mpc_verification", function=mpc_verification_task,
    description="verification scenarios on the sample with the MPC of a design file (designed for nominal or the sample)",
    settings={"design": REQUIRED, "scenarios": ["cruise_lean"], "options": {}, "design_for": "nominal"},
    figures=None, check=_check_mpc_verification, rank_by=None, needs_nominal=True))

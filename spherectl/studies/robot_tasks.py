"""Task kinds that analyse the robot itself: the onset speed of straight rolling, a simulation
scenario, and the closed loop of the speed-hold PD controller.

``onset_speed``
    An eigenvalue sweep of steady straight rolling over speed for one tilt mode
    (:func:`spherectl.speed_sweep`): the onset speed of the instability, the crossing mode.
``scenario``
    A simulation scenario (:func:`spherectl.run_scenario`: a built-in thesis case or a file)
    and its measured figures, with ``<figure>_passed`` where the figure has a tolerance.
``speed_hold``
    A closed-loop run with :class:`spherectl.SpeedHoldPD` from a leaning start: how well the
    speed is held, how far the axle leans, and pass/fail verification criteria.

Each kind is declared here (:data:`ONSET_SPEED_TASK`, ...) and registered by :mod:`spherectl.studies.tasks`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..exceptions import ScenarioError, StudyError, did_you_mean
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from ..simulation.controller import SpeedHoldPD
from ..simulation.initial import InitialCondition
from ..simulation.scenarios import BUILTIN, load_scenario, run_scenario
from ..simulation.simulator import SimulationOptions, Simulator
from ..stability.axes import SWEEP_TILT_MODES
from ..stability.modes import NEUTRAL_TOL
from ..stability.sweep import speed_sweep
from .taskkind import REQUIRED, TaskKind

__all__ = ["onset_speed_task", "scenario_task", "speed_hold_task", "ONSET_SPEED_TASK", "SCENARIO_TASK",
           "SPEED_HOLD_TASK"]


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


def _number(value, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StudyError(f"{where}: {key} = {value!r} must be a finite number")
    return float(value)


ONSET_SPEED_TASK = TaskKind(
    name="onset_speed", function=onset_speed_task,
    description="eigenvalue sweep of straight rolling over speed: the onset speed of the instability",
    settings={"tilt_mode": "locked", "speeds": REQUIRED, "servo_kp": None, "servo_kd": None, "refine": True},
    figures={
        "onset_speed": "m/s: lowest speed of the range at which straight rolling is unstable (the first loss of "
                       "stability, or the lowest speed if unstable there already); None if stable throughout",
        "onset_mode": "-: label of the mode that goes unstable there (spherectl.stability.modes)",
        "onset_frequency": "rad/s: its frequency at the onset (None if real or no onset)",
        "stable_at_lowest_speed": "bool: stable at the range's lowest speed",
        "stable_over_range": "bool: stable at every speed of the grid",
        "max_growth_rate": "1/s: largest growth rate over the grid",
        "growth_rate_at_top": "1/s: growth rate at the highest speed",
    },
    check=_check_onset, rank_by="onset_speed", worst="lowest")
"""The ``onset_speed`` kind."""

SCENARIO_TASK = TaskKind(
    name="scenario", function=scenario_task,
    description="a simulation scenario (thesis chapter 5 cases or a file) and its measured figures",
    settings={"scenario": REQUIRED, "duration": None, "scenario_parameters": True},
    figures=None, check=_check_scenario, rank_by=None)
"""The ``scenario`` kind."""

SPEED_HOLD_TASK = TaskKind(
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
    check=_check_speed_hold, rank_by="speed_error", worst="highest")
"""The ``speed_hold`` kind."""

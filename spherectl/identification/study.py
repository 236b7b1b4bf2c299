"""Identification study files (issue 15 item 4): which parameters, logs, segments, experiment.

::

    [study]
    experiment = "stand"            # stand (shell held; the stand chart) | ground (analysis chart)
    preset = "roboball"             # the base robot; or params = "robot.toml" (relative to this file)
    drive = "locked"                # joint modes (defaults: drive locked, tilt passive)
    tilt = "passive"
    dt = 0.02                       # [s] resampling step
    shooting_interval = 0.2         # [s] multiple-shooting node spacing (a multiple of dt)
    substeps = 4                    # RK4 steps per sample
    offsets = ["tilt"]              # signals with an estimated constant sensor offset
    fixed_initial = []              # states taken from the log's first sample, not estimated
    signals = ["tilt"]              # the fitted signals (default: every mapped one that is a state)

    [set]                           # fixed changes to the base robot before fitting
    friction_velocity = 0.05

    [free.tilt_damping]             # a free entry of PARAM_NAMES
    initial = 0.2
    lower = 0.0
    upper = 20.0
    prior_mean = 0.22               # optional Gaussian prior (both or neither)
    prior_sigma = 0.1

    [sigma]                         # measurement noise per signal (weights) [signal unit]
    tilt = 0.01

    [[logs]]
    mapping = "stand.toml"          # a log mapping (spherectl.identification.logs)
    segments = [0]                  # which of its segments (default: all)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..fileio import read_toml
from ..model.params import PARAM_NAMES, RobotParams, load_params, preset
from ..model.sphere import JOINT_MODES, ModelSpec, build_model
from ..schema import boolean, check_table, number, require_table, string, string_list
from .logs import Log, read_log
from .problem import FreeParameter, Problem, SegmentData

__all__ = ["Study", "load_study", "build_problem", "EXPERIMENT_CHARTS", "model_for"]

EXPERIMENT_CHARTS = {"stand": "stand", "ground": "analysis"}
_STUDY = {"experiment": string(tuple(EXPERIMENT_CHARTS), required=True), "preset": string(), "params": string(),
          "drive": string(JOINT_MODES), "tilt": string(JOINT_MODES), "dt": number("s", 0.0, 1.0, low_open=True),
          "shooting_interval": number("s", 0.0, 10.0, low_open=True), "substeps": number("", 1, 100),
          "offsets": string_list(), "fixed_initial": string_list(), "signals": string_list(),
          "expand": boolean()}
_FREE = {"initial": number(required=True), "lower": number(), "upper": number(), "prior_mean": number(),
         "prior_sigma": number("", 0.0, low_open=True)}
_LOGS = {"mapping": string(required=True), "segments": None}


@dataclass
class Study:
    """A parsed study file."""

    path: Path
    experiment: str
    base: RobotParams
    drive: str
    tilt: str
    dt: float
    shooting_interval: float
    substeps: int
    offsets: tuple[str, ...]
    fixed_initial: tuple[str, ...]
    signals: tuple[str, ...] | None
    free: list[FreeParameter]
    sigma: dict[str, float]
    logs: list[tuple[Log, list[int]]]


def model_for(experiment: str, drive: str = "locked", tilt: str = "passive"):
    """The model of an experiment (the stand chart, or the analysis chart on the ground)."""
    return build_model(ModelSpec(chart=EXPERIMENT_CHARTS[experiment], drive=drive, tilt=tilt))


def load_study(path: str | Path) -> Study:
    """Read and check a study file (module docstring); every error names field, value and allowed."""
    path = Path(path)
    where = f"study {path}"
    data = read_toml(path, "study", ParameterError)
    tables = ("study", "set", "free", "sigma", "logs")
    for key in data:
        if key not in tables:
            raise ParameterError(f"{where}: {key!r} is not a table of a study{did_you_mean(key, tables)}; "
                                 f"tables: {', '.join(tables)}")
    st = check_table(require_table(data.get("study"), "study", where), _STUDY, where=where, name="study")
    if "params" in st and "preset" in st:
        raise ParameterError(f"{where}: [study] give preset or params, not both")
    base = load_params(path.parent / st["params"]) if "params" in st else preset(st.get("preset", "thesis"))
    if data.get("set"):
        changes = require_table(data["set"], "set", where)
        try:
            base = base.replace(**{k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()})
        except (ParameterError, TypeError) as exc:
            raise ParameterError(f"{where}: [set] {exc}") from None
    free = []
    for name, table in require_table(data.get("free", {}), "free", where).items():
        if name not in PARAM_NAMES:
            raise ParameterError(f"{where}: [free.{name}] is not a parameter{did_you_mean(name, PARAM_NAMES)}; "
                                 f"parameters: {', '.join(PARAM_NAMES)}")
        f = check_table(table, _FREE, where=where, name=f"free.{name}")
        lower, upper = f.get("lower", -np.inf), f.get("upper", np.inf)
        if not lower <= f["initial"] <= upper:
            raise ParameterError(f"{where}: [free.{name}] initial = {f['initial']!r} is not allowed: it must lie in "
                                 f"[lower, upper] = [{lower:g}, {upper:g}]")
        if ("prior_mean" in f) != ("prior_sigma" in f):
            raise ParameterError(f"{where}: [free.{name}] give prior_mean and prior_sigma together")
        prior = (f["prior_mean"], f["prior_sigma"]) if "prior_mean" in f else None
        free.append(FreeParameter(name, f["initial"], lower, upper, prior))
    sigma = {}
    for k, v in require_table(data.get("sigma", {}), "sigma", where).items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1e6:
            raise ParameterError(f"{where}: [sigma] {k} = {v!r} is not allowed: a measurement's standard deviation "
                                 "in its signal's unit, a number in (0, 1e6)")
        sigma[str(k)] = float(v)
    logs = []
    raw_logs = data.get("logs")
    if not isinstance(raw_logs, list) or not raw_logs:
        raise ParameterError(f"{where}: logs = {raw_logs!r}: give at least one [[logs]] table with a mapping")
    for i, entry in enumerate(raw_logs):
        if not isinstance(entry, dict) or not isinstance(entry.get("mapping"), str):
            raise ParameterError(f"{where}: [[logs]] entry {i} = {entry!r} must be a table with mapping = \"LOG.toml\"")
        for key in entry:
            if key not in _LOGS:
                raise ParameterError(f"{where}: [[logs]] {key!r} is not a setting; settings: mapping, segments")
        log = read_log(path.parent / entry["mapping"])
        if log.mapping.experiment != st["experiment"]:
            raise ParameterError(f"{where}: [[logs]] mapping {entry['mapping']!r} is a {log.mapping.experiment} log; "
                                 f"this study's experiment is {st['experiment']!r}")
        chosen = entry.get("segments", list(range(len(log.segments))))
        if not isinstance(chosen, list) or not all(isinstance(k, int) and 0 <= k < len(log.segments) for k in chosen):
            raise ParameterError(f"{where}: [[logs]] segments = {chosen!r} is not allowed: indices in "
                                 f"0..{len(log.segments) - 1} of {entry['mapping']}'s segments")
        logs.append((log, chosen))
    return Study(path, st["experiment"], base, st.get("drive", "locked"), st.get("tilt", "passive"),
                 st.get("dt", 0.02), st.get("shooting_interval", 0.2), int(st.get("substeps", 4)),
                 tuple(st.get("offsets", ())), tuple(st.get("fixed_initial", ())),
                 tuple(st["signals"]) if "signals" in st else None, free, sigma, logs)


def build_problem(study: Study, *, base: RobotParams | None = None, free=None, logs=None) -> Problem:
    """The :class:`Problem` of *study* (optionally another base robot, free list or logs: validation
    uses the same data with nothing free)."""
    model = model_for(study.experiment, study.drive, study.tilt)
    base = study.base if base is None else base
    ns = int(round(study.shooting_interval / study.dt))
    if ns < 1 or abs(ns * study.dt - study.shooting_interval) > 1e-9:
        raise ParameterError(f"[study] shooting_interval = {study.shooting_interval!r} s is not allowed: a whole "
                             f"multiple of dt = {study.dt!r} s")
    names = model.state_names
    segments = []
    for log, chosen in (study.logs if logs is None else logs):
        signals = study.signals or tuple(s for s in log.signals if s in names)
        for s in signals:
            if s not in log.signals or s not in names:
                raise ParameterError(f"[study] signals: {s!r} is not allowed: a mapped signal of "
                                     f"{log.mapping.path.name} that is a state of the model ({', '.join(names)})")
        for k in chosen:
            t, v = log.window(log.segments[k])
            segments.append(SegmentData.from_log(f"{log.mapping.path.stem}[{k}]", t, {s: v[s] for s in signals},
                                                 signals, study.dt, ns, model, _rest_state(model)))
    c = np.zeros(len(model.constants))
    for s in study.offsets:
        if s not in segments[0].signals:
            raise ParameterError(f"[study] offsets: {s!r} is not allowed: one of the fitted signals "
                                 f"({', '.join(segments[0].signals)})")
    for s in study.fixed_initial:
        if s not in names:
            raise ParameterError(f"[study] fixed_initial: {s!r} is not a state; states: {', '.join(names)}")
    return Problem(model, base, list(study.free if free is None else free), list(study.offsets), segments,
                   study.sigma, study.dt, ns, study.substeps, c, study.fixed_initial)


def _rest_state(model) -> np.ndarray:
    """Zeros (the analysis chart's upright rest)."""
    return np.zeros(model.nx)

"""Simulation scenarios: the thesis's chapter-5.3 cases, as TOML files, run and measured.

A scenario says which model (joint modes), which parameter changes, how the robot starts
(:class:`~spherectl.simulation.initial.InitialCondition`), which constant inputs act, how to integrate
(:class:`~spherectl.simulation.simulator.SimulationOptions`), for how long, and which figures to measure
from the trajectory. The five built-in ones (:data:`BUILTIN`) live in ``analyses/scenarios/``
(users copy and edit them); :func:`load_scenario` reads either a built-in name or a file and
checks every key, naming a wrong one with a "did you mean".

Schema (all tables optional except ``[initial]``; units in the key names or the docs)::

    name = "nutation"            # identifier
    title = "..."                # one line
    thesis = "5.3.3, figure 5-7" # where in the thesis
    duration = 6.0               # [s] simulated time, > 0
    measure = "nutation"         # one of MEASURES (or "none")
    [model]       drive = "torque"  tilt = "locked"   (joint modes; chart is always simulation)
    [parameters]  any RobotParams field = value        (over the preset, under --set)
    [constants]   servo gains, e.g. tilt_servo_kp = 50 (lock angles come from [initial])
    [initial]     InitialCondition fields
    [inputs]      drive_torque = -10.0  tilt_torque = 0.0  (or *_reference for servo joints)
    [options]     SimulationOptions fields
    [animation]   fps = 12

Measured figures are :class:`Figure` objects: a value with its unit and, where the thesis or
a closed form gives one, the reference, its source, the tolerance and whether it is met.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..bounds import check_bound
from ..schema import boolean, check_table, integer, number, string
from ..data import builtin_path
from ..exceptions import ParameterError, ScenarioError, SimulationError, did_you_mean
from ..fileio import read_toml
from ..model import closed_forms
from ..model.params import RobotParams, robot_from_sources
from ..model.sphere import JOINT_MODES, ModelSpec, build_model
from .initial import InitialCondition
from .simulator import METHODS, SimulationOptions, Simulator
from .thesis_checks import pendulum_period, rocking_frequency
from .trajectory import Trajectory

__all__ = [
    "Scenario",
    "FPS_RANGE",
    "SCENARIO_LIMITS",
    "check_fps",
    "ScenarioError",
    "ScenarioResult",
    "Figure",
    "BUILTIN",
    "MEASURES",
    "SCENARIO_DIR",
    "load_scenario",
    "run_scenario",
    "fixed_pendulum_rocking_frequency",
    "fixed_pendulum_damping_ratio",
]

SCENARIO_LIMITS: dict[str, tuple[float, str]] = {"torque": (1e4, "N m"), "reference": (100.0, "rad"),
                                                 "kp": (1e6, "N m/rad"), "kd": (1e5, "N m s/rad")}
"""Largest constant input (a torque; a servo's reference angle) and servo gain a scenario may ask
for: far beyond any robot's motors, small enough for the integrator (1e300 N m ended inside
CVODES with "too much work")."""

FPS_RANGE: tuple[float, float] = (1.0, 100.0)
"""[frames/s] animation frame rates allowed: a GIF stores a frame's duration in centiseconds
(16 bits), so below 1 frame/s a frame lasts minutes, and above 100 it cannot be shown."""


def check_fps(value: Any, name: str = "fps") -> float:
    """*value* as a frame rate in :data:`FPS_RANGE`; else :class:`ParameterError` naming *name*."""
    lo, hi = FPS_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (lo <= value <= hi):
        raise ParameterError(f"{name} = {value!r} must be a number of frames per second in [{lo:g}, {hi:g}]")
    return float(value)

SCENARIO_DIR = builtin_path("scenarios", "nutation").parent
"""Folder of the built-in scenario files."""

BUILTIN: tuple[str, ...] = ("pendulum-period", "energy", "wobble", "turn-wobble", "nutation")

_TOP_KEYS = ("name", "title", "thesis", "description", "duration", "measure",
             "model", "parameters", "constants", "initial", "inputs", "options", "animation")
_TABLES = ("model", "parameters", "constants", "initial", "inputs", "options", "animation")


# ---------------------------------------------------------------------- closed forms
OPTIONS_SCHEMA = {
    "method": string(METHODS), "rtol": number("", 0.0, 1.0, low_open=True), "atol": number("", 0.0, 1.0, low_open=True),
    "output_step": number("s", 0.0, 10.0, low_open=True), "rk4_substeps": integer(1, 1000),
    "lean_limit_deg": number("deg", 0.0, 90.0, low_open=True, high_open=True),
    "pendulum_limit_deg": number("deg", 0.0, 180.0, low_open=True, high_open=True),
    "stop_at_events": boolean(), "event_time_tolerance": number("s", 0.0, 1.0, low_open=True),
    "max_steps": integer(1, 10**8), "compiled": boolean(),
}
"""A scenario's ``[options]`` table (:class:`~spherectl.simulation.simulator.SimulationOptions`)."""


def fixed_pendulum_rocking_frequency(params: RobotParams) -> float:
    """Small-oscillation frequency [rad/s] of the rocking with the pendulum fixed in the shell.

    Thesis 5.3.3 (figure 5-5): drive and tilt locked at zero, the robot is one rigid body. Rolling
    by the angle ``theta`` about the axle moves the centre by ``r theta``; the pendulum's centre of
    mass then moves ``(r - d) theta`` horizontally (to first order) and rises ``d theta^2 / 2``. So
    (no hub, shell centre of mass at its centre)

    ``T = 1/2 (Iyy_s + Ms r^2 + Iyy_p + Mp (r - d)^2) theta'^2``, ``V = 1/2 Mp g d theta^2``,

    ``omega^2 = Mp g d / (Iyy_s + Iyy_p + Ms r^2 + Mp (r - d)^2)``: a compound pendulum about
    the contact point. With a hub and an axial shell centre-of-mass offset ``cz`` the general form
    :func:`spherectl.model.closed_forms.fixed_pendulum_frequency` (which this returns) adds
    ``Mh (r - dh)^2 + Iyy_h`` to the inertia, ``Ms (r + cz)^2`` replaces ``Ms r^2``, and the moment
    is ``g (Mp d + Mh dh - Ms cz)``.
    """
    return closed_forms.fixed_pendulum_frequency(params)


def fixed_pendulum_damping_ratio(params: RobotParams) -> float:
    """Damping ratio of that rocking: the rolling damping ``f3`` acts on the centre velocity
    ``r theta'``, a torque ``f3 r^2 theta'`` about the contact (drive and tilt damping do no
    work with the joints locked; spin damping none in planar rocking):
    ``zeta = f3 r^2 / (2 sqrt(K I))`` with ``I`` the inertia and ``K`` the moment above."""
    p = params
    inertia = closed_forms.fixed_pendulum_inertia(p)
    k = inertia * closed_forms.fixed_pendulum_frequency(p) ** 2
    return p.rolling_damping * p.shell_radius**2 / (2.0 * math.sqrt(k * inertia))


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class Figure:
    """One measured figure: value [unit], and optionally what it is held to."""

    name: str
    value: float | None
    unit: str
    description: str
    reference: float | str | None = None
    source: str = ""
    relative_tolerance: float | None = None
    passed: bool | None = None

    def to_dict(self) -> dict:
        """Plain dict, as written to ``summary.json``."""
        return asdict(self)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring)."""

    name: str
    title: str
    thesis: str
    description: str
    duration: float
    measure: str
    spec: ModelSpec
    parameter_changes: dict
    constants: dict
    initial: InitialCondition
    inputs: dict
    options: SimulationOptions
    fps: float = 12.0
    source: str = ""

    def params(self, base: RobotParams) -> RobotParams:
        """*base* with this scenario's parameter changes."""
        return robot_from_sources(base, tables=[self.parameter_changes])

    def constant_values(self) -> dict[str, float]:
        """The model's joint constants: lock angles from the initial condition, servo gains
        from ``[constants]``."""
        model = build_model(self.spec)
        values = dict(self.initial.lock_angles())
        values.update(self.constants)
        return {n: values[n] for n in model.constant_names}

    def input_vector(self) -> np.ndarray:
        """The constant inputs in ``model.input_names`` order (0 for any not given)."""
        model = build_model(self.spec)
        return np.array([self.inputs.get(n, 0.0) for n in model.input_names])


@dataclass
class ScenarioResult:
    """A scenario run: the scenario, its parameters, the trajectory and the measured figures."""

    scenario: Scenario
    params: RobotParams
    trajectory: Trajectory
    figures: list = field(default_factory=list)

    @property
    def passed(self) -> bool | None:
        """False if any figure misses its tolerance; None if none has one; else True."""
        checked = [f.passed for f in self.figures if f.passed is not None]
        if not checked:
            return None
        return all(checked)

    def figure(self, name: str) -> Figure:
        """The measured figure called *name*."""
        names = [f.name for f in self.figures]
        if name not in names:
            raise KeyError(f"{name!r} is not a figure of {self.scenario.name}{did_you_mean(name, names)}: {names}")
        return self.figures[names.index(name)]

    def summary(self) -> dict:
        """What ``summary.json`` holds."""
        t = self.trajectory
        return {
            "scenario": self.scenario.name, "title": self.scenario.title, "thesis": self.scenario.thesis,
            "source": self.scenario.source, "status": t.status, "reason": t.reason,
            "simulated_seconds": float(t.t[-1]) if len(t.t) else 0.0,
            "wall_seconds": t.metadata.get("wall_seconds"), "evaluation": t.metadata.get("evaluation"),
            "passed": self.passed, "figures": [f.to_dict() for f in self.figures],
            "events": [asdict(e) for e in t.events], "parameters": self.params.to_dict(),
            "model": {"drive": self.scenario.spec.drive, "tilt": self.scenario.spec.tilt},
            "initial": self.scenario.initial.to_dict(), "inputs": self.scenario.inputs,
        }


# ---------------------------------------------------------------------- loading
def load_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name (:data:`BUILTIN`) or a TOML file.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, unknown key (with a suggestion), wrong type or range.
    """
    text = str(name_or_path)
    path = Path(text)
    if text in BUILTIN:
        path = SCENARIO_DIR / f"{text}.toml"
    elif path.suffix != ".toml":
        raise ScenarioError(f"scenario {text!r} is neither a built-in scenario{did_you_mean(text, BUILTIN)} "
                            f"({', '.join(BUILTIN)}) nor a .toml file")
    data = read_toml(path, "scenario file", ScenarioError)
    return scenario_from_dict(data, source=str(path))


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario table (see the module docstring for the schema)."""
    where = source
    for key in data:
        if key not in _TOP_KEYS:
            raise ScenarioError(f"{where}: unknown key {key!r}{did_you_mean(key, _TOP_KEYS)}; "
                                f"keys: {', '.join(_TOP_KEYS)}")
    for key in _TABLES:
        if key in data and not isinstance(data[key], dict):
            raise ScenarioError(f"{where}: {key!r} must be a table ([{key}]), got {data[key]!r}")
    if "initial" not in data:
        raise ScenarioError(f"{where}: the [initial] table is missing (use an empty [initial] for all zeros)")
    name = _string(data, "name", where, default=Path(source).stem)
    duration = data.get("duration")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (0 < duration < math.inf):
        raise ScenarioError(f"{where}: duration = {duration!r} must be a number of seconds > 0")
    check_bound("duration", duration, f"{where}: duration")
    measure = _string(data, "measure", where, default="none")
    if measure not in MEASURES:
        raise ScenarioError(f"{where}: measure = {measure!r} is not a measurement{did_you_mean(measure, MEASURES)}; "
                            f"choose one of {', '.join(MEASURES)}")
    model_table = data.get("model", {})
    for key, value in model_table.items():
        if key not in ("drive", "tilt"):
            raise ScenarioError(f"{where}: [model] {key!r} is unknown{did_you_mean(key, ('drive', 'tilt'))}; "
                                "keys: drive, tilt (the chart is always 'simulation')")
        if value not in JOINT_MODES:
            raise ScenarioError(f"{where}: [model] {key} = {value!r} is not a joint mode"
                                f"{did_you_mean(str(value), JOINT_MODES)}; modes: {', '.join(JOINT_MODES)}")
    spec = ModelSpec(chart="simulation", drive=model_table.get("drive", "torque"), tilt=model_table.get("tilt", "torque"))
    model = build_model(spec)
    changes = dict(data.get("parameters", {}))
    for key in changes:
        if key not in PARAM_NAMES_FIELDS:
            raise ScenarioError(f"{where}: [parameters] {key!r} is not a robot parameter"
                                f"{did_you_mean(key, PARAM_NAMES_FIELDS)}; fields: {', '.join(PARAM_NAMES_FIELDS)}")
    constants = dict(data.get("constants", {}))
    servo_names = [n for n in model.constant_names if not n.endswith("_lock_angle")]
    for key, value in constants.items():
        if key not in servo_names:
            raise ScenarioError(f"{where}: [constants] {key!r} is not a constant of this model (drive={spec.drive}, "
                                f"tilt={spec.tilt}){did_you_mean(key, servo_names)}; it takes "
                                f"{servo_names or 'none'} (lock angles come from [initial])")
        gain = _number(value, f"[constants] {key}", where)
        limit, unit = SCENARIO_LIMITS["kd" if key.endswith("_kd") else "kp"]
        if not 0.0 <= gain <= limit:
            raise ScenarioError(f"{where}: [constants] {key} = {value!r} {unit} is not allowed: a servo gain lies "
                                f"in [0, {limit:g}] {unit}")
    missing = [n for n in servo_names if n not in constants]
    if missing:
        raise ScenarioError(f"{where}: [constants] is missing {missing} (servo gains of this model)")
    inputs = dict(data.get("inputs", {}))
    for key, value in inputs.items():
        if key not in model.input_names:
            raise ScenarioError(f"{where}: [inputs] {key!r} is not an input of this model (drive={spec.drive}, "
                                f"tilt={spec.tilt}){did_you_mean(key, model.input_names)}; inputs: "
                                f"{model.input_names or 'none'}")
        amount = _number(value, f"[inputs] {key}", where)
        limit, unit = SCENARIO_LIMITS["torque" if key.endswith("_torque") else "reference"]
        if abs(amount) > limit:
            raise ScenarioError(f"{where}: [inputs] {key} = {value!r} {unit} is not allowed: |{key}| <= {limit:g} "
                                f"{unit} (far beyond any motor; the integrator's range)")
    try:
        initial = InitialCondition.from_mapping(data["initial"], where="initial")
        option_values = check_table(data.get("options", {}), OPTIONS_SCHEMA, where=where, name="options")
        options = SimulationOptions(**option_values)
        check_bound("samples", float(duration) / options.output_step,
                    f"{where}: duration / [options] output_step (trajectory samples)")
    except (ParameterError, SimulationError, TypeError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        text = str(exc)
        raise ScenarioError(text if text.startswith(f"{where}: ") else f"{where}: {text}") from None
    anim = data.get("animation", {})
    for key in anim:
        if key != "fps":
            raise ScenarioError(f"{where}: [animation] {key!r} is unknown{did_you_mean(key, ('fps',))}; keys: fps")
    fps = _number(anim.get("fps", 12.0), "[animation] fps", where)
    try:
        check_fps(fps, "[animation] fps")
    except ParameterError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    return Scenario(name=name, title=_string(data, "title", where, default=name),
                    thesis=_string(data, "thesis", where, default=""),
                    description=_string(data, "description", where, default=""), duration=float(duration),
                    measure=measure, spec=spec, parameter_changes=changes, constants=constants, initial=initial,
                    inputs={k: float(v) for k, v in inputs.items()}, options=options, fps=fps, source=source)


PARAM_NAMES_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RobotParams))


def _string(data, key, where, default):
    value = data.get(key, default)
    if not isinstance(value, str):
        raise ScenarioError(f"{where}: {key} = {value!r} must be a string")
    return value


def _number(value, key, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {key} = {value!r} must be a finite number")
    return float(value)


# ---------------------------------------------------------------------- running
def run_scenario(scenario: Scenario | str, base: RobotParams | None = None, *, assignments=(),
                 progress: bool = False) -> ScenarioResult:
    """Simulate *scenario* (a :class:`Scenario`, built-in name or file) and measure its figures.

    The parameters are *base* (default: the thesis preset), then the scenario's
    ``[parameters]``, then *assignments* (``"field=value"`` strings, as ``--set`` takes).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    params = robot_from_sources(base, tables=[scenario.parameter_changes], assignments=assignments)
    model = build_model(scenario.spec)
    x0 = scenario.initial.state(model, params)
    sim = Simulator(model, params, scenario.constant_values(), options=scenario.options)
    traj = sim.run(x0, scenario.duration, inputs=scenario.input_vector(), progress=progress,
                   metadata={"scenario": scenario.name, "initial": scenario.initial.to_dict(),
                             "inputs": scenario.inputs, "duration": scenario.duration})
    figures = MEASURES[scenario.measure](traj, scenario, params) if scenario.measure != "none" else []
    return ScenarioResult(scenario, params, traj, figures)


# ---------------------------------------------------------------------- measurements
def _crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Interpolated times where *y* changes sign."""
    idx = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


def _within(value, reference, tol):
    if value is None or reference is None or not math.isfinite(value):
        return False
    return abs(value - reference) <= tol * abs(reference)


def _measure_pendulum_period(traj: Trajectory, scenario: Scenario, params: RobotParams) -> list[Figure]:
    angle = traj.signal("pendulum_pitch")
    crossings = _crossings(traj.t, angle)
    period = float(2 * np.mean(np.diff(crossings))) if len(crossings) >= 2 else None
    amplitude = abs(scenario.initial.pendulum_pitch_deg)
    check = pendulum_period(params, amplitude_deg=amplitude, held_shell_mass=params.shell_mass).figures
    return [
        Figure("period", period, "s", "pendulum period from the zero crossings of its pitch", 2.40,
               "thesis 5.3.1 (eq. 5.1 with Iyy_p + Mp d^2 = 2.15 kg m^2; figure 5-2 reads 2.41 s)", 5e-3,
               _within(period, 2.40, 5e-3)),
        Figure("period_vs_amplitude_corrected", period, "s", "the same against the exact large-amplitude "
               "physical-pendulum period (elliptic integral)", check["amplitude_corrected_formula_s"],
               "closed form, spherectl.simulation.thesis_checks.pendulum_period", 1e-4,
               _within(period, check["amplitude_corrected_formula_s"], 1e-4)),
        Figure("small_amplitude_period", check["small_amplitude_formula_s"], "s",
               "2 pi sqrt(I_d / K_d), hub + bob about the axle: I_d = Iyy_p + Mp d^2 + Iyy_h + Mh dh^2, "
               "K_d = g (Mp d + Mh dh)"),
        Figure("amplitude", amplitude, "deg", "initial swing of the pendulum in front"),
    ]


def _measure_energy(traj: Trajectory, scenario: Scenario, params: RobotParams) -> list[Figure]:
    s = traj.signals
    e = s["energy"]
    drift = float(np.max(np.abs(e - e[0])) / abs(e[0]))
    return [
        Figure("max_relative_energy_drift", drift, "1", "max |E - E0| / |E0| over the run", 0.0,
               "thesis 5.3.2 (figure 5-4: 'fairly constant'); exact conservation undamped and unforced; "
               "the tolerance 1e-8 is absolute", None, drift < 1e-8),
        Figure("initial_energy", float(e[0]), "J", "total energy at the start"),
        Figure("max_abs_lean", float(np.degrees(np.max(np.abs(s["lean"])))), "deg",
               "largest axle lean: how far from simple rolling the motion goes"),
        Figure("max_power_balance_residual", float(np.max(np.abs(s["power_balance_residual"]))), "W",
               "max |dE/dt - power balance| (zero for exact dynamics)"),
        Figure("max_quaternion_norm_drift", float(np.max(np.abs(s["quaternion_norm_drift"]))), "1", "max ||q| - 1|"),
    ]


def _measure_wobble(traj: Trajectory, scenario: Scenario, params: RobotParams) -> list[Figure]:
    angle = traj.signal("shell_pitch")
    t = traj.t
    crossings = _crossings(t, angle)
    omega = 2 * math.pi / (2 * float(np.mean(np.diff(crossings)))) if len(crossings) >= 3 else None
    expected = fixed_pendulum_rocking_frequency(params)
    zeta_cf = fixed_pendulum_damping_ratio(params)
    peaks = [np.max(np.abs(angle[(t >= a) & (t <= b)])) for a, b in zip(crossings[:-1], crossings[1:])]
    zeta = None
    if len(peaks) >= 4:
        # log decrement per half period from a fit of log|peak| over time
        slope = np.polyfit(np.arange(len(peaks)), np.log(peaks), 1)[0]
        delta = -2.0 * slope  # per full period
        zeta = float(delta / math.sqrt(4 * math.pi**2 + delta**2))
    return [
        Figure("rocking_frequency", omega, "rad/s", "rocking frequency from the zero crossings of the shell "
               "pitch", expected, "closed form: omega^2 = g (Mp d + Mh dh - Ms cz) / (Iyy_s + Iyy_p + Iyy_h "
               "+ Ms (r + cz)^2 + Mp (r - d)^2 + Mh (r - dh)^2) "
               "(thesis figure 5-5 shows the rocking, no number)", 2e-3, _within(omega, expected, 2e-3)),
        Figure("rocking_period", 2 * math.pi / omega if omega else None, "s", "2 pi / rocking_frequency",
               2 * math.pi / expected, "closed form", 2e-3, _within(2 * math.pi / omega if omega else None,
                                                                     2 * math.pi / expected, 2e-3)),
        # an undamped robot (f3 = 0, RoboBall's URDF) has zeta = 0, which no relative tolerance can hold: there
        # the measured ratio must be below 1e-4 (the peaks decaying by less than 0.07 % per period)
        Figure("damping_ratio", zeta, "1", "from the decay of the rocking peaks (log decrement)", zeta_cf,
               "closed form: zeta = f3 r^2 / (2 sqrt(K I)), K = g (Mp d + Mh dh - Ms cz) (within 1e-4 when it is 0)",
               0.05, _within(zeta, zeta_cf, 0.05) if zeta_cf > 0 else (zeta is not None and abs(zeta) < 1e-4)),
        Figure("amplitude", float(np.degrees(np.max(np.abs(angle)))), "deg", "largest rocking angle"),
    ]


def _measure_turn_wobble(traj: Trajectory, scenario: Scenario, params: RobotParams) -> list[Figure]:
    s, t = traj.signals, traj.t
    window = t >= 0.5
    lean = s["lean"][window]
    tw = t[window]
    fit = np.polyval(np.polyfit(tw, lean, 2), tw)  # the slow drift of the mean lean as speed grows
    crossings = _crossings(tw, lean - fit)
    omega = 2 * math.pi / (2 * float(np.mean(np.diff(crossings)))) if len(crossings) >= 3 else None
    radius = s["turn_radius"][window]
    speed = s["forward_speed"][window]
    speed_fit = np.polyval(np.polyfit(tw, speed, 2), tw)
    curvature = s["yaw_rate"][window] / speed
    curvature_fit = np.polyval(np.polyfit(tw, curvature, 2), tw)
    rest = rocking_frequency(params)
    return [
        Figure("lean_oscillation_frequency", omega, "rad/s", "frequency of the wobble into and out of the "
               "turn (lean about its slow trend, t >= 0.5 s)", rest,
               "sideways rocking at rest, spherectl.simulation.thesis_checks.rocking_frequency (a comparison: speed and the "
               "turn shift it; thesis figure 5-6 shows the wobble, no number)", None, None),
        Figure("turn_radius_median", float(np.nanmedian(radius)), "m", "median turn radius, t >= 0.5 s"),
        Figure("turn_radius_min", float(np.nanmin(np.abs(radius))), "m", "smallest |turn radius|, t >= 0.5 s"),
        Figure("curvature_oscillation", float(np.max(np.abs(curvature - curvature_fit))), "1/m",
               "largest deviation of the path curvature (yaw_rate / forward_speed, 1 / turn radius) from its "
               "slow trend: how far the robot wobbles into and out of the turn (the radius itself passes "
               "through infinity when the wobble briefly turns the other way)"),
        Figure("turn_direction_reversals", float(np.count_nonzero(np.diff(np.sign(curvature)) != 0)), "1",
               "times the turn changes direction, t >= 0.5 s"),
        Figure("speed_oscillation", float(np.max(np.abs(speed - speed_fit))), "m/s",
               "largest deviation of the forward speed from its slow trend"),
        Figure("final_speed", float(s["forward_speed"][-1]), "m/s", "forward speed at the end"),
        Figure("lean_oscillation_amplitude", float(np.degrees(np.max(np.abs(lean - fit)))), "deg",
               "largest deviation of the lean from its slow trend"),
    ]


def _measure_nutation(traj: Trajectory, scenario: Scenario, params: RobotParams) -> list[Figure]:
    s, t = traj.signals, traj.t
    lean = np.abs(s["lean"])
    above = lean >= math.radians(45)
    t45 = t90 = lean90 = None
    speed45 = None
    if np.any(above):
        i45 = int(np.argmax(above))
        t45 = float(_crossings(t[i45 - 1:i45 + 1], lean[i45 - 1:i45 + 1] - math.radians(45))[0]) if i45 else 0.0
        speed45 = float(np.interp(t45, t, s["forward_speed"]))
        # excursions above 45 degrees; a flip is one across which the axle's horizontal
        # projection reverses (the heading jumps by more than 90 degrees): it passed the vertical
        edges = np.flatnonzero(np.diff(above.astype(int)))
        starts = [i + 1 for i in edges if not above[i]] if not above[0] else [0]
        for a in starts:
            b = a + int(np.argmax(~above[a:])) if np.any(~above[a:]) else len(t) - 1
            if math.cos(s["heading"][b] - s["heading"][a]) < 0:
                k = a + int(np.argmax(lean[a:b + 1]))
                t90, lean90 = float(t[k]), float(np.degrees(lean[k]))
                break
    peak_speed = float(np.max(s["forward_speed"][t <= (t45 if t45 is not None else t[-1])]))
    return [
        Figure("time_axle_45deg", t45, "s", "first time the drive axis is 45 degrees from horizontal",
               "1.0 - 2.5", "thesis 5.3.3 / figure 5-7: nutation from about 1 s, the axis flips end over end "
               "between 1.0 and 2.5 s (drive torque not stated)"),
        Figure("time_axle_vertical", t90, "s", "the drive axis passes the vertical (90 degrees from horizontal) "
               "in its first end-over-end flip: time of its closest approach to vertical", "1.0 - 2.5",
               "thesis figure 5-7"),
        Figure("lean_at_flip", lean90, "deg", "axle elevation at that closest approach (90 = exactly vertical)"),
        Figure("speed_at_45deg", speed45, "m/s", "forward speed when the axis reaches 45 degrees", 3.0,
               "thesis 3.3: the prototype's nutation went unstable above about 3 m/s (a comparison)"),
        Figure("peak_speed_before_45deg", peak_speed, "m/s", "highest forward speed before the axis reaches 45 deg"),
        Figure("max_constraint_residual", float(np.max(s["constraint_residual"])), "m/s",
               "max contact-point speed (rolling without slip) along the run, through the flip", 1e-9,
               "bound (rounding level)", None, bool(np.max(s["constraint_residual"]) < 1e-9)),
        Figure("max_quaternion_norm_drift", float(np.max(np.abs(s["quaternion_norm_drift"]))), "1",
               "max ||q| - 1| along the run", 1e-6, "bound", None,
               bool(np.max(np.abs(s["quaternion_norm_drift"])) < 1e-6)),
    ]


MEASURES: dict[str, Any] = {
    "none": None,
    "pendulum_period": _measure_pendulum_period,
    "energy_drift": _measure_energy,
    "rocking": _measure_wobble,
    "turn_wobble": _measure_turn_wobble,
    "nutation": _measure_nutation,
}
"""Measurement name -> function ``(trajectory, scenario, params) -> list[Figure]``."""

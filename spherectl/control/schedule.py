"""Gain scheduling of the LQR over forward speed, and the scheduled controller.

**Schedule.** :func:`design_schedule` designs :func:`~spherectl.control.lqr.design_lqr` at every speed
of a grid from standstill (0 m/s) to the top speed the user names. Between grid speeds the gains
and the operating point (pendulum pitch, drive torque) are interpolated linearly; outside the
grid they are held at the end values. Below ``heading_min_speed`` the heading is left out of the
design (it is uncontrollable at standstill, :mod:`spherectl.control.lqr`), so the heading gain fades
linearly to zero between the first speed that has it and the one below. :meth:`GainSchedule.stability`
checks the *frozen-speed* closed loop -- the plant linearised at a speed, the interpolated gain
at the same speed -- at every grid speed and every midpoint, continuous (``A - B K_c``) and
discrete (``Ad - Bd K_d``).

**Controller** (:class:`ScheduledLqr`, the :class:`~spherectl.simulation.controller.Controller`
interface). Every ``sample_time`` it

1. maps the measured simulation-chart state to the analysis chart (:func:`measure`: heading,
   lean, spin from the ZXY Euler angles of the shell quaternion; the shell's angular velocity in
   the axle frame; ``pendulum_pitch = spin + drive_angle`` wrapped to (-pi, pi]);
2. schedules the gain on the *measured* forward speed ``v`` and takes the operating point at the
   *reference* speed ``v_ref``: ``u = u0(v_ref) - K(v) x_dev`` with ``x_dev = (lean,
   pendulum_pitch - pitch0(v_ref), tilt, lean_rate, axle_rate - v_ref / r, normal_rate,
   pendulum_pitch_rate, tilt_rate, heading_error, speed_error_integral)``. (Scheduling the
   operating point on the measured speed would make the speed error zero by construction.)
   ``heading_error`` is clipped to ``+-heading_error_limit`` (a large heading step then turns at
   a bounded rate instead of saturating the tilt motor for a long time). With a yaw-rate
   reference ``w`` the operating point is the steady turn to first order, ``x0 + w dx``,
   ``u0 + w du`` (:func:`~spherectl.control.lqr.turn_trim_slopes`): lean, tilt, normal rate and tilt
   torque of the turn as feedforward;
3. saturates each torque to its motor limit;
4. updates its integrator ``z += Ts (v - v_ref)`` -- with ``anti_windup = "clamp"`` only when
   the step does not push a saturated torque further into saturation (conditional
   integration); ``"none"`` always integrates.

**Reference**: a :class:`Reference` ``(speed [m/s], heading [rad] or None)``, a mapping with
those keys, a number (the speed; heading held), or a callable of time returning one of these
(the simulator evaluates it). A heading of ``None`` holds the heading measured at the first
call after :meth:`ScheduledLqr.reset`.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..fileio import atomic_write_bytes, read_toml, write_json
from ..interop.statefbk import schedule_statefbk
from ..model.params import RobotParams
from ..model.rotations import np_euler_zxy, np_quat_to_matrix, np_rot_x, np_rot_z
from ..model.sphere import SphereModel
from ..simulation.controller import Controller
from ..stability.steady import max_straight_speed, straight_rolling
from .lqr import (
    DESIGN_INPUTS,
    DESIGN_STATES,
    INPUT_DEFINITIONS,
    STATE_DEFINITIONS,
    LqrDesign,
    LqrWeights,
    augmented_model,
    design_lqr,
    turn_trim_slopes,
)

__all__ = [
    "ANTI_WINDUP_MODES",
    "LqrConfig",
    "load_lqr_config",
    "GainSchedule",
    "ScheduleTable",
    "FrozenCheck",
    "design_schedule",
    "load_schedule",
    "Reference",
    "ScheduledLqr",
    "measure",
]

ANTI_WINDUP_MODES: tuple[str, ...] = ("clamp", "none")
"""``clamp``: conditional integration (stop integrating into saturation); ``none``: always integrate."""

_I_HEADING = DESIGN_STATES.index("heading_error")
_I_INTEGRAL = DESIGN_STATES.index("speed_error_integral")


# ---------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class LqrConfig:
    """A scheduled-LQR design, as written in a TOML design file (``controllers/lqr_cruise.toml``).

    Attributes
    ----------
    name : str
    description : str
    sample_rate : float
        [Hz] of the controller, > 0.
    speeds : tuple of float
        [m/s] the design grid: starts at 0, strictly increasing, ends at the top speed.
    heading_min_speed : float
        [m/s] grid speeds below this are designed without the heading, >= 0 and <= the top speed.
    drive_torque_limit, tilt_torque_limit : float
        [N m] motor limits, finite and > 0.
    heading_error_limit_deg : float
        [deg] clip of the heading error fed back, in (0, 180].
    anti_windup : str
        One of :data:`ANTI_WINDUP_MODES`.
    weights : dict
        ``{"allowed_deviation": {...}, "allowed_input": {...}}`` (Bryson's rule,
        :meth:`~spherectl.control.lqr.LqrWeights.bryson`) or ``{"Q": [[...]], "R": [[...]]}`` (raw, SI).
    """

    name: str
    sample_rate: float
    speeds: tuple[float, ...]
    heading_min_speed: float
    drive_torque_limit: float
    tilt_torque_limit: float
    weights: dict
    heading_error_limit_deg: float = 180.0
    anti_windup: str = "clamp"
    description: str = ""

    def __post_init__(self) -> None:
        _finite_positive("sample_rate", self.sample_rate, "Hz")
        try:
            speeds = tuple(float(v) for v in self.speeds)
        except (TypeError, ValueError):
            raise ParameterError(f"speeds = {self.speeds!r} must be a list of numbers in m/s") from None
        if len(speeds) < 2 or speeds[0] != 0.0 or not all(b > a for a, b in zip(speeds, speeds[1:])) \
                or not all(math.isfinite(v) for v in speeds):
            raise ParameterError(f"speeds = {list(self.speeds)!r} is not allowed: the grid must start at 0 m/s "
                                 "(standstill), be strictly increasing and finite, with at least two speeds")
        object.__setattr__(self, "speeds", speeds)
        h = float(self.heading_min_speed)
        if not (0.0 <= h <= speeds[-1]):
            raise ParameterError(f"heading_min_speed = {self.heading_min_speed!r} m/s must lie in [0, top speed "
                                 f"{speeds[-1]:g}]")
        object.__setattr__(self, "heading_min_speed", h)
        for name in ("drive_torque_limit", "tilt_torque_limit"):
            object.__setattr__(self, name, _finite_positive(name, getattr(self, name), "N m"))
        lim = float(self.heading_error_limit_deg)
        if not (0.0 < lim <= 180.0):
            raise ParameterError(f"heading_error_limit_deg = {self.heading_error_limit_deg!r} must lie in (0, 180]")
        object.__setattr__(self, "heading_error_limit_deg", lim)
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise ParameterError(f"anti_windup = {self.anti_windup!r} is not one of {', '.join(ANTI_WINDUP_MODES)}"
                                 f"{did_you_mean(str(self.anti_windup), ANTI_WINDUP_MODES)}")
        w = dict(self.weights)
        bryson, raw = {"allowed_deviation", "allowed_input"}, {"Q", "R"}
        if set(w) not in (bryson, raw):
            raise ParameterError(f"[weights] has keys {sorted(w)}: give either allowed_deviation and allowed_input "
                                 "(Bryson's rule, physical units) or Q and R (raw, SI)")
        object.__setattr__(self, "weights", w)

    @property
    def sample_time(self) -> float:
        """[s] ``1 / sample_rate``."""
        return 1.0 / self.sample_rate

    @property
    def top_speed(self) -> float:
        """[m/s] the last grid speed."""
        return self.speeds[-1]

    def lqr_weights(self, params: RobotParams) -> LqrWeights:
        """The :class:`~spherectl.control.lqr.LqrWeights` for *params* (Bryson needs the shell radius)."""
        if "Q" in self.weights:
            return LqrWeights(self.weights["Q"], self.weights["R"])
        return LqrWeights.bryson(self.weights["allowed_deviation"], self.weights["allowed_input"],
                                 shell_radius=params.shell_radius)

    def to_mapping(self) -> dict:
        """The TOML tables of this design (inverse of :meth:`from_mapping`)."""
        design = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("weights",)}
        design["speeds"] = list(self.speeds)
        return {"design": design, "weights": self.weights}

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "design file") -> "LqrConfig":
        """Build from the tables ``[design]`` and ``[weights]``; unknown keys raise with a suggestion."""
        for key in data:
            if key not in ("design", "weights"):
                raise ParameterError(f"{source}: unknown table [{key}]{did_you_mean(key, ('design', 'weights'))}; "
                                     "tables: [design], [weights]")
        if "design" not in data or "weights" not in data:
            raise ParameterError(f"{source} needs the tables [design] and [weights]")
        names = [f.name for f in fields(cls) if f.name != "weights"]
        for key in data["design"]:
            if key not in names:
                raise ParameterError(f"{source}: [design] {key!r} is not a setting{did_you_mean(key, names)}; "
                                     f"settings: {', '.join(names)}")
        missing = [n for n in ("name", "sample_rate", "speeds", "heading_min_speed", "drive_torque_limit",
                               "tilt_torque_limit") if n not in data["design"]]
        if missing:
            raise ParameterError(f"{source}: [design] is missing {', '.join(missing)}")
        return cls(weights=dict(data["weights"]), **dict(data["design"]))

    def save_toml(self, path: str | Path) -> Path:
        """Write this design as TOML (atomically)."""
        import tomli_w

        data = self.to_mapping()
        dev = data["weights"].get("allowed_deviation")
        if dev is not None:
            data["weights"]["allowed_deviation"] = {k: (1e300 if math.isinf(float(v)) else v) for k, v in dev.items()}
        return atomic_write_bytes(Path(path), tomli_w.dumps(data).encode())


def load_lqr_config(path: str | Path) -> LqrConfig:
    """Read a TOML design file (see ``controllers/lqr_cruise.toml``)."""
    path = Path(path)
    data = read_toml(path, "design file", ParameterError)
    return LqrConfig.from_mapping(data, source=f"design file {path.name}")


# ---------------------------------------------------------------------- schedule table
@dataclass(frozen=True)
class ScheduleTable:
    """What the controller needs: gains and operating points on the speed grid (round-trips
    through ``design.json``; usable without the design objects).

    Attributes
    ----------
    speeds : ndarray, shape (n,)
        [m/s].
    K_discrete, K_continuous : ndarray, shape (n, 2, 10)
        Gains in :data:`~spherectl.control.lqr.DESIGN_INPUTS` x :data:`~spherectl.control.lqr.DESIGN_STATES`.
    pendulum_pitch, drive_torque, tilt_torque : ndarray, shape (n,)
        Operating point at each speed [rad], [N m], [N m].
    sample_time : float
        [s].
    shell_radius : float
        [m].
    turn_state_slope, turn_input_slope : ndarray, shape (n, 10) and (n, 2)
        Turn feedforward per unit yaw rate (:func:`~spherectl.control.lqr.turn_trim_slopes`).
    limits : tuple of float
        ``(drive_torque_limit, tilt_torque_limit)`` [N m].
    heading_error_limit : float
        [rad].
    anti_windup : str
    """

    speeds: np.ndarray
    K_discrete: np.ndarray
    K_continuous: np.ndarray
    pendulum_pitch: np.ndarray
    drive_torque: np.ndarray
    tilt_torque: np.ndarray
    turn_state_slope: np.ndarray
    turn_input_slope: np.ndarray
    sample_time: float
    shell_radius: float
    limits: tuple[float, float]
    heading_error_limit: float
    anti_windup: str

    def _weights(self, speed: float) -> tuple[int, float]:
        v = min(max(float(speed), self.speeds[0]), self.speeds[-1])
        i = int(np.clip(np.searchsorted(self.speeds, v, side="right") - 1, 0, len(self.speeds) - 2))
        return i, (v - self.speeds[i]) / (self.speeds[i + 1] - self.speeds[i])

    def gain(self, speed: float, *, discrete: bool = True) -> np.ndarray:
        """The gain at *speed* [m/s], interpolated linearly (held outside the grid)."""
        k = self.K_discrete if discrete else self.K_continuous
        i, s = self._weights(speed)
        return (1.0 - s) * k[i] + s * k[i + 1]

    def trim(self, speed: float, yaw_rate: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(x0, u0)``: operating design state and torques at *speed* [m/s], rolling straight
        or, to first order, turning at *yaw_rate* [rad/s]."""
        i, s = self._weights(speed)
        x0 = np.zeros(len(DESIGN_STATES))
        x0[DESIGN_STATES.index("pendulum_pitch")] = (1 - s) * self.pendulum_pitch[i] + s * self.pendulum_pitch[i + 1]
        x0[DESIGN_STATES.index("axle_rate")] = speed / self.shell_radius
        u0 = np.array([(1 - s) * self.drive_torque[i] + s * self.drive_torque[i + 1],
                       (1 - s) * self.tilt_torque[i] + s * self.tilt_torque[i + 1]])
        if yaw_rate != 0.0:
            x0 = x0 + yaw_rate * ((1 - s) * self.turn_state_slope[i] + s * self.turn_state_slope[i + 1])
            u0 = u0 + yaw_rate * ((1 - s) * self.turn_input_slope[i] + s * self.turn_input_slope[i + 1])
        return x0, u0

    def to_dict(self) -> dict:
        """Plain dict (the ``table`` entry of ``design.json``)."""
        return {"speeds": self.speeds.tolist(), "K_discrete": self.K_discrete.tolist(),
                "K_continuous": self.K_continuous.tolist(), "pendulum_pitch": self.pendulum_pitch.tolist(),
                "drive_torque": self.drive_torque.tolist(), "tilt_torque": self.tilt_torque.tolist(),
                "turn_state_slope": self.turn_state_slope.tolist(), "turn_input_slope": self.turn_input_slope.tolist(),
                "sample_time": self.sample_time, "shell_radius": self.shell_radius, "limits": list(self.limits),
                "heading_error_limit": self.heading_error_limit, "anti_windup": self.anti_windup}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ScheduleTable":
        """Inverse of :meth:`to_dict`."""
        arr = {k: np.asarray(data[k], dtype=float) for k in ("speeds", "K_discrete", "K_continuous",
                                                             "pendulum_pitch", "drive_torque", "tilt_torque",
                                                             "turn_state_slope", "turn_input_slope")}
        return cls(**arr, sample_time=float(data["sample_time"]), shell_radius=float(data["shell_radius"]),
                   limits=tuple(float(v) for v in data["limits"]),
                   heading_error_limit=float(data["heading_error_limit"]), anti_windup=str(data["anti_windup"]))

    def replace(self, **changes) -> "ScheduleTable":
        """A copy with *changes* (e.g. ``anti_windup="none"`` to compare)."""
        import dataclasses

        if "anti_windup" in changes and changes["anti_windup"] not in ANTI_WINDUP_MODES:
            raise ParameterError(f"anti_windup = {changes['anti_windup']!r} is not one of {ANTI_WINDUP_MODES}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class FrozenCheck:
    """The frozen-speed closed loop at one speed: plant linearised there, interpolated gain.

    Attributes
    ----------
    speed : float
        [m/s].
    where : {"grid", "midpoint"}
    max_real_continuous : float
        Largest real part of ``eig(A - B K_c)`` [1/s].
    max_abs_discrete : float
        Largest ``|eig(Ad - Bd K_d)|``.
    heading_included : bool
        False at standstill, where the heading is uncontrollable and left out of the check.
    eigenvalues_continuous, eigenvalues_discrete, eigenvalues_open_loop : ndarray
    """

    speed: float
    where: str
    max_real_continuous: float
    max_abs_discrete: float
    heading_included: bool
    eigenvalues_continuous: np.ndarray = field(repr=False)
    eigenvalues_discrete: np.ndarray = field(repr=False)
    eigenvalues_open_loop: np.ndarray = field(repr=False)

    @property
    def stable(self) -> bool:
        """Both closed loops asymptotically stable."""
        return self.max_real_continuous < 0.0 and self.max_abs_discrete < 1.0

    def to_dict(self) -> dict:
        """Plain dict (eigenvalues as ``[real, imag]`` pairs)."""
        pairs = lambda ev: [[float(e.real), float(e.imag)] for e in ev]  # noqa: E731
        return {"speed": self.speed, "where": self.where, "stable": self.stable,
                "max_real_continuous": self.max_real_continuous, "max_abs_discrete": self.max_abs_discrete,
                "heading_included": self.heading_included,
                "eigenvalues_continuous": pairs(self.eigenvalues_continuous),
                "eigenvalues_discrete": pairs(self.eigenvalues_discrete),
                "eigenvalues_open_loop": pairs(self.eigenvalues_open_loop)}


# ---------------------------------------------------------------------- schedule
@dataclass(frozen=True)
class GainSchedule:
    """LQR designs on a speed grid (see the module docstring).

    Attributes
    ----------
    params : RobotParams
        The parameters designed for.
    config : LqrConfig
    designs : tuple of LqrDesign
        One per grid speed.
    design_seconds : float
        Wall time of the design.
    """

    params: RobotParams
    config: LqrConfig
    designs: tuple[LqrDesign, ...]
    design_seconds: float = 0.0

    @property
    def speeds(self) -> np.ndarray:
        """Grid speeds [m/s]."""
        return np.array([d.speed for d in self.designs])

    def table(self) -> ScheduleTable:
        """The controller's :class:`ScheduleTable` (computed once)."""
        return self._table

    @functools.cached_property
    def _table(self) -> ScheduleTable:
        c = self.config
        slopes = [turn_trim_slopes(d.operating_point) for d in self.designs]
        return ScheduleTable(
            speeds=self.speeds, K_discrete=np.array([d.K_discrete for d in self.designs]),
            K_continuous=np.array([d.K_continuous for d in self.designs]),
            pendulum_pitch=np.array([d.operating_point.pendulum_pitch for d in self.designs]),
            drive_torque=np.array([d.operating_point.drive_torque for d in self.designs]),
            tilt_torque=np.array([d.operating_point.tilt_torque for d in self.designs]),
            turn_state_slope=np.array([a for a, _ in slopes]), turn_input_slope=np.array([b for _, b in slopes]),
            sample_time=c.sample_time, shell_radius=self.params.shell_radius,
            limits=(c.drive_torque_limit, c.tilt_torque_limit),
            heading_error_limit=math.radians(c.heading_error_limit_deg), anti_windup=c.anti_windup)

    def stability(self, *, midpoints: bool = True) -> list[FrozenCheck]:
        """Frozen-speed closed-loop eigenvalues at every grid speed and (by default) midpoint."""
        table = self.table()
        speeds = self.speeds
        checks = [(float(v), "grid") for v in speeds]
        if midpoints:
            checks += [(float(0.5 * (a + b)), "midpoint") for a, b in zip(speeds, speeds[1:])]
        out = []
        for v, where in sorted(checks):
            aug = augmented_model(straight_rolling(self.params, v), heading=True)
            ad, bd = aug.discrete(table.sample_time)
            kc, kd = table.gain(v, discrete=False), table.gain(v)
            heading = bool(np.any(kd[:, _I_HEADING] != 0.0))
            keep = [i for i in range(len(DESIGN_STATES)) if heading or i != _I_HEADING]
            ix = np.ix_(keep, keep)
            evc = np.linalg.eigvals(aug.A[ix] - aug.B[keep] @ kc[:, keep])
            evd = np.linalg.eigvals(ad[ix] - bd[keep] @ kd[:, keep])
            evo = np.linalg.eigvals(aug.A[ix])
            out.append(FrozenCheck(v, where, float(np.max(evc.real)), float(np.max(np.abs(evd))), heading,
                                   _sorted(evc), evd[np.argsort(-np.abs(evd))], _sorted(evo)))
        return out

    def to_dict(self) -> dict:
        """The content of ``design.json`` (see :mod:`spherectl.cli.design`)."""
        checks = self.stability()
        return {
            "format": "spherectl.lqr_schedule",
            "format_version": 1,
            "control_law": ("u = u0(v_ref) - K(v) x_dev; x_dev = design states minus the operating point at the "
                            "reference speed v_ref (heading_error = wrap(heading - heading_ref), "
                            "speed_error_integral = integral (v - v_ref) dt); K linearly interpolated in the measured "
                            "forward speed v; torques clipped to the limits. With a yaw-rate reference w [rad/s] the "
                            "operating point is the steady turn to first order: x0 = x0(v_ref) + w turn_state_slope(v_ref), "
                            "u0 = u0(v_ref) + w turn_input_slope(v_ref), the slopes (per rad/s of yaw rate, in the units "
                            "of state_names and input_names) interpolated in v_ref like the trim"),
            "state_names": list(DESIGN_STATES),
            "input_names": list(DESIGN_INPUTS),
            "state_definitions": {k: {"unit": u, "definition": d} for k, (u, d) in STATE_DEFINITIONS.items()},
            "input_definitions": {k: {"unit": u, "definition": d} for k, (u, d) in INPUT_DEFINITIONS.items()},
            "config": self.config.to_mapping(),
            "params": self.params.to_dict(),
            "weights": self.designs[0].weights.to_dict(),
            "design_seconds": self.design_seconds,
            "grid": [d.to_dict() for d in self.designs],
            "table": self.table().to_dict(),
            "frozen_stability": [c.to_dict() for c in checks],
            "all_stable": all(c.stable for c in checks),
        }

    def save(self, path: str | Path) -> Path:
        """Write ``design.json`` (atomically)."""
        return write_json(Path(path), self.to_dict())


def design_schedule(params: RobotParams, config: LqrConfig) -> GainSchedule:
    """Design the LQR at every grid speed of *config* for *params*.

    Raises
    ------
    ParameterError
        If the top speed is not reachable in steady straight rolling, or a design fails (the
        message names the speed).

    Examples
    --------
    >>> import spherectl as sc
    >>> config = sc.load_lqr_config("controllers/lqr_cruise.toml")
    >>> schedule = sc.design_schedule(sc.preset(), config)
    >>> all(c.stable for c in schedule.stability())
    True
    """
    import time

    start = time.perf_counter()
    vmax = max_straight_speed(params)
    if config.top_speed >= vmax:
        raise ParameterError(f"top speed {config.top_speed:g} m/s is not reachable: steady straight rolling exists "
                             f"only below {vmax:.6g} m/s for these parameters (pendulum horizontal)")
    weights = config.lqr_weights(params)
    designs = tuple(design_lqr(straight_rolling(params, v), weights, config.sample_time,
                               heading=v >= config.heading_min_speed and v > 0.0) for v in config.speeds)
    return GainSchedule(params, config, designs, time.perf_counter() - start)


def load_schedule(path: str | Path) -> ScheduleTable:
    """The :class:`ScheduleTable` of a ``design.json`` written by :meth:`GainSchedule.save`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"design file {str(path)!r} does not exist") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{str(path)!r} is not JSON: {exc}") from None
    if data.get("format") != "spherectl.lqr_schedule":
        raise ParameterError(f"{str(path)!r} is not a spherectl LQR schedule (format = {data.get('format')!r})")
    return ScheduleTable.from_dict(data["table"])


# ---------------------------------------------------------------------- controller
@dataclass(frozen=True)
class Reference:
    """What the robot should do: forward *speed* [m/s], *heading* [rad] (``None``: hold) and an
    optional *yaw_rate* feedforward [rad/s] (the rate of a moving heading reference; the
    controller then regulates ``normal_rate`` about it instead of about zero)."""

    speed: float = 0.0
    heading: float | None = None
    yaw_rate: float = 0.0

    @classmethod
    def parse(cls, value) -> "Reference":
        """A :class:`Reference` from a Reference, a mapping, a number (the speed) or ``None``."""
        if isinstance(value, Reference):
            return value
        if value is None:
            return cls()
        if isinstance(value, Mapping):
            unknown = [k for k in value if k not in ("speed", "heading", "yaw_rate")]
            if unknown:
                raise ParameterError(f"reference key {unknown[0]!r} is not one of speed, heading, yaw_rate")
            return cls(float(value.get("speed", 0.0)), None if value.get("heading") is None else float(value["heading"]),
                       float(value.get("yaw_rate", 0.0)))
        try:
            return cls(float(value))
        except (TypeError, ValueError):
            raise ParameterError(f"reference = {value!r} must be a Reference, a mapping with speed [m/s] and heading "
                                 "[rad], or a number (the speed)") from None


def measure(x: np.ndarray, model: SphereModel, params: RobotParams) -> dict[str, float]:
    """Analysis-chart quantities of a simulation-chart state *x* (module docstring, step 1):
    ``heading, lean, spin, pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate,
    pendulum_pitch_rate, tilt_rate`` [rad, rad/s] and ``forward_speed`` [m/s]."""
    idx = _indices(model)
    return _measure(np.asarray(x, dtype=float), idx, params.shell_radius)


class ScheduledLqr(Controller):
    """The gain-scheduled LQR (module docstring).

    Parameters
    ----------
    table : ScheduleTable
        From :meth:`GainSchedule.table` or :func:`load_schedule`.
    model : SphereModel
        The simulation-chart model it controls (torque drive and torque tilt).
    discrete : bool
        Use the discrete gains (designed for this sample time); False uses the continuous
        gains, for comparison.

    Examples
    --------
    >>> import spherectl as sc
    >>> schedule = sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml"))
    >>> model = sc.build_model(sc.ModelSpec(chart="simulation"))
    >>> ctrl = sc.ScheduledLqr(schedule.table(), model)
    >>> x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, sc.preset())
    >>> traj = sc.Simulator(model, sc.preset()).run(x0, 4.0, ctrl, reference=sc.Reference(3.0, 0.0))
    >>> bool(abs(traj.signal("lean")[-1]) < 0.01)
    True
    """

    def __init__(self, table: ScheduleTable, model: SphereModel, *, discrete: bool = True):
        if model.spec.chart != "simulation" or model.spec.drive != "torque" or model.spec.tilt != "torque":
            raise ParameterError(f"ScheduledLqr needs the simulation chart with torque drive and tilt; got chart="
                                 f"{model.spec.chart!r}, drive={model.spec.drive!r}, tilt={model.spec.tilt!r}")
        self.table = table
        self.sample_time = float(table.sample_time)
        self.discrete = bool(discrete)
        self._idx = _indices(model)
        self._limits = np.array(table.limits, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Zero the speed-error integrator and forget the held heading."""
        self.integral = 0.0
        self._held_heading: float | None = None
        self.saturated_samples = 0

    def to_statefbk(self):
        """This controller's law as python-control's gain-scheduled state feedback
        (``create_statefbk_iosystem`` with ``gainsched_indices``), from the same table and gains:
        :func:`spherectl.interop.statefbk.schedule_statefbk`, which says what differs (continuous,
        unsaturated)."""
        return schedule_statefbk(self.table, discrete=self.discrete)

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] for state *x* and *reference*."""
        ref = Reference.parse(reference)
        tab = self.table
        if not (tab.speeds[0] - 1e-9 <= ref.speed <= tab.speeds[-1] + 1e-9):
            raise ParameterError(f"reference speed {ref.speed!r} m/s is outside the schedule's grid "
                                 f"[{tab.speeds[0]:g}, {tab.speeds[-1]:g}] m/s")
        m = _measure(np.asarray(x, dtype=float), self._idx, tab.shell_radius)
        if ref.heading is None:
            if self._held_heading is None:
                self._held_heading = m["heading"]
            heading_ref = self._held_heading
        else:
            heading_ref = ref.heading
        x0, u0 = tab.trim(ref.speed, ref.yaw_rate)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[DESIGN_STATES.index("pendulum_pitch")] = _wrap(dev[DESIGN_STATES.index("pendulum_pitch")])
        dev[_I_HEADING] = np.clip(_wrap(m["heading"] - heading_ref), -tab.heading_error_limit, tab.heading_error_limit)
        dev[_I_INTEGRAL] = self.integral
        k = tab.gain(m["forward_speed"], discrete=self.discrete)
        u_raw = u0 - k @ dev
        u = np.clip(u_raw, -self._limits, self._limits)
        saturated = u != u_raw
        self.saturated_samples += int(np.any(saturated))
        step = self.sample_time * (m["forward_speed"] - ref.speed)
        if tab.anti_windup == "clamp" and np.any(saturated):
            push = -k[:, _I_INTEGRAL] * step  # change of each raw torque this step would cause
            if np.any(saturated & (np.sign(push) == np.sign(u_raw)) & (push != 0.0)):
                step = 0.0
        self.integral += step
        return u


# ---------------------------------------------------------------------- helpers
def _indices(model: SphereModel) -> dict[str, int]:
    names = ("quat_w", "drive_angle", "tilt", "omega_x", "drive_rate", "tilt_rate")
    return {n: model.index(n) for n in names}


def _measure(x: np.ndarray, idx: dict[str, int], radius: float) -> dict[str, float]:
    q = idx["quat_w"]
    rot = np_quat_to_matrix(x[q:q + 4])
    heading, lean, spin = np_euler_zxy(rot)
    frame = np_rot_z(heading) @ np_rot_x(lean)
    o = idx["omega_x"]
    w = frame.T @ (rot @ x[o:o + 3])
    spin_rate = w[1] - w[2] * math.tan(lean)
    return {"heading": heading, "lean": lean, "spin": spin,
            "pendulum_pitch": _wrap(spin + x[idx["drive_angle"]]), "tilt": float(x[idx["tilt"]]),
            "lean_rate": float(w[0]), "axle_rate": float(w[1]), "normal_rate": float(w[2]),
            "pendulum_pitch_rate": float(spin_rate + x[idx["drive_rate"]]), "tilt_rate": float(x[idx["tilt_rate"]]),
            "forward_speed": float(radius * (w[1] * math.cos(lean) - w[2] * math.sin(lean)))}


def _wrap(angle: float) -> float:
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)


def _sorted(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((-ev.imag, -ev.real))]


def _finite_positive(name: str, value, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number in {unit}") from None
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name} = {value!r} {unit} is not allowed: it must be a finite number > 0")
    return v



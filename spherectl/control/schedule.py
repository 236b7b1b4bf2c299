"""Gain scheduling of the LQR over forward speed: the designs on a speed grid and the table a controller runs.

**Schedule.** :func:`design_schedule` designs :func:`~spherectl.control.lqr.design_lqr` at every speed
of a grid from standstill (0 m/s) to the top speed the user names. Between grid speeds the gains
and the operating point (pendulum pitch, drive torque) are interpolated linearly; outside the
grid they are held at the end values. Below ``heading_min_speed`` the heading is left out of the
design (it is uncontrollable at standstill, :mod:`spherectl.control.lqr`), so the heading gain fades
linearly to zero between the first speed that has it and the one below. :meth:`GainSchedule.stability`
checks the *frozen-speed* closed loop -- the plant linearised at a speed, the interpolated gain
at the same speed -- at every grid speed and every midpoint, continuous (``A - B K_c``) and
discrete (``Ad - Bd K_d``).

The controller that runs the schedule is :class:`~spherectl.control.scheduled_lqr.ScheduledLqr`;
the design file it is designed from, :class:`~spherectl.control.lqr_config.LqrConfig`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..exceptions import ParameterError
from ..fileio import atomic_write_json
from ..model.params import RobotParams
from ..stability.steady import max_straight_speed, straight_rolling
from .lqr import (
    DESIGN_INPUTS,
    DESIGN_STATES,
    INPUT_DEFINITIONS,
    STATE_DEFINITIONS,
    STATE_INDEX,
    LqrDesign,
    augmented_model,
    design_lqr,
    turn_trim_slopes,
)
from .lqr_config import ANTI_WINDUP_MODES, LqrConfig

__all__ = ["ScheduleTable", "FrozenCheck", "GainSchedule", "design_schedule", "load_schedule"]

_I_HEADING = STATE_INDEX["heading_error"]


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
        i = min(max(int(np.searchsorted(self.speeds, v, side="right")) - 1, 0), len(self.speeds) - 2)  # np.clip's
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
        return atomic_write_json(path, self.to_dict(), indent=1)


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


def _sorted(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((-ev.imag, -ev.real))]

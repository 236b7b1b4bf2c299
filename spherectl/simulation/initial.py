"""Initial conditions in the robot's own terms, turned into an exact rolling state.

A user says how the robot starts -- forward speed, heading, lean of the axle, pendulum pitch and
tilt, their rates, spin about the vertical -- and :class:`InitialCondition` produces the
chart-free :class:`~spherectl.model.charts.PhysicalState` and the state vector of any chart. The
shell's angular velocity is computed from those rates; the centre velocity is never part of a
state (every chart derives it from the rolling constraint ``v = r omega x e_Z``), so the state
satisfies the constraint exactly.

Angles follow the analysis chart (:mod:`spherectl.model.charts`): ``R_S = Rz(heading) Rx(lean)
Ry(spin)``; the pendulum pitch is the pendulum's absolute pitch about the axle, ``spin + drive
angle``; a negative pitch puts the pendulum up in front (towards the direction of travel).
With ``w = (lean_rate, w_axle, yaw_rate cos(lean))`` the shell's angular velocity in the axle
frame ``Rz(heading) Rx(lean)``, the centre moves forward at ``r (cos(lean) w_axle - sin(lean)
w_normal)`` and sideways at ``-r lean_rate``; the forward speed fixes ``w_axle``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..model.charts import PhysicalState
from ..model.params import RobotParams
from ..model.rotations import np_euler_zxy, np_rot_x, np_rot_y, np_rot_z
from ..model.sphere import SphereModel

__all__ = ["InitialCondition", "MAX_INITIAL_LEAN_DEG", "INITIAL_LIMITS"]

MAX_INITIAL_LEAN_DEG = 89.0
"""Largest initial lean [deg]: at 90 degrees the axle is vertical, and forward speed and spin
about the vertical are no longer distinct."""


INITIAL_LIMITS: dict[str, tuple[float, str]] = {"position": (1e6, "m"), "speed": (100.0, "m/s"),
                                                "angle": (3600.0, "deg"), "rate": (1e5, "deg/s")}
"""Largest magnitude of each kind of initial-condition field: far beyond any pendulum-driven sphere
(100 m/s, ten turns, 280 turns a second), small enough that the integrator's tolerances still mean
something (a speed of 1e300 m/s overflowed the energy)."""


def _limit(name: str) -> tuple[float, str]:
    if name in ("x", "y"):
        return INITIAL_LIMITS["position"]
    if name == "speed":
        return INITIAL_LIMITS["speed"]
    return INITIAL_LIMITS["rate" if name.endswith("_deg_s") else "angle"]


@dataclass(frozen=True)
class InitialCondition:
    """How the robot starts, in its own terms (angles in degrees, rates in degrees per second).

    Attributes
    ----------
    x, y : float
        [m] ground position of the shell centre.
    speed : float
        [m/s] forward speed of the centre, along ``(cos heading, sin heading)``.
    heading_deg : float
        [deg] direction of travel from the world X axis (the axle points 90 degrees to its left).
    lean_deg : float
        [deg] lean of the axle (rotation about the direction of travel; positive lifts the
        axle's +y end), ``|lean_deg| <= MAX_INITIAL_LEAN_DEG``.
    spin_deg : float
        [deg] angle of the shell about its axle.
    pendulum_pitch_deg : float
        [deg] absolute pitch of the pendulum about the axle (0: hanging; negative: up in front).
    tilt_deg : float
        [deg] tilt joint angle (the lock angle for a locked tilt).
    lean_rate_deg_s : float
        [deg/s] rate of the lean (moves the centre sideways at ``-r lean_rate``).
    yaw_rate_deg_s : float
        [deg/s] spin about the vertical: rate of the heading.
    pendulum_pitch_rate_deg_s : float or None
        [deg/s] absolute pitch rate of the pendulum. ``None``: the drive joint at rest when the
        drive is locked (the only possible value), else 0 (the pendulum not swinging).
    tilt_rate_deg_s : float
        [deg/s] tilt joint rate; must be 0 for a locked tilt.
    """

    x: float = 0.0
    y: float = 0.0
    speed: float = 0.0
    heading_deg: float = 0.0
    lean_deg: float = 0.0
    spin_deg: float = 0.0
    pendulum_pitch_deg: float = 0.0
    tilt_deg: float = 0.0
    lean_rate_deg_s: float = 0.0
    yaw_rate_deg_s: float = 0.0
    pendulum_pitch_rate_deg_s: float | None = None
    tilt_rate_deg_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "pendulum_pitch_rate_deg_s":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ParameterError(f"initial condition {f.name} = {value!r} must be a number")
            if not math.isfinite(value):
                raise ParameterError(f"initial condition {f.name} = {value!r} must be finite")
            limit, unit = _limit(f.name)
            if abs(value) > limit:
                raise ParameterError(f"initial condition {f.name} = {value!r} {unit} is not allowed: |{f.name}| "
                                     f"<= {limit:g} {unit} (far beyond any robot; the integrator's range)")
            object.__setattr__(self, f.name, float(value))
        if abs(self.lean_deg) > MAX_INITIAL_LEAN_DEG:
            raise ParameterError(
                f"initial condition lean_deg = {self.lean_deg!r} is not allowed: the axle must start "
                f"at most {MAX_INITIAL_LEAN_DEG} degrees from horizontal (|lean_deg| <= "
                f"{MAX_INITIAL_LEAN_DEG}); at 90 degrees forward speed and yaw rate coincide"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = "initial") -> "InitialCondition":
        """Build from a dict (a TOML table), naming unknown keys with a suggestion."""
        names = [f.name for f in fields(cls)]
        for key in values:
            if key not in names:
                raise ParameterError(
                    f"[{where}] {key!r} is not an initial-condition field{did_you_mean(key, names)}; "
                    f"fields: {', '.join(names)}"
                )
        return cls(**dict(values))

    @classmethod
    def from_physical(cls, state: PhysicalState, params: RobotParams) -> "InitialCondition":
        """The user-terms description of a chart-free state (inverse of :meth:`physical`)."""
        rot = np.asarray(state.shell_rotation, dtype=float)
        heading, lean, spin = np_euler_zxy(rot)
        frame_a = np_rot_z(heading) @ np_rot_x(lean)
        w = frame_a.T @ np.asarray(state.shell_omega, dtype=float)
        spin_rate = w[1] - w[2] * math.tan(lean)
        return cls(
            x=float(state.centre[0]), y=float(state.centre[1]),
            speed=params.shell_radius * (math.cos(lean) * w[1] - math.sin(lean) * w[2]),
            heading_deg=math.degrees(heading), lean_deg=math.degrees(lean), spin_deg=math.degrees(spin),
            pendulum_pitch_deg=math.degrees(spin + state.alpha), tilt_deg=math.degrees(state.beta),
            lean_rate_deg_s=math.degrees(w[0]), yaw_rate_deg_s=math.degrees(w[2] / math.cos(lean)),
            pendulum_pitch_rate_deg_s=math.degrees(spin_rate + state.alpha_dot),
            tilt_rate_deg_s=math.degrees(state.beta_dot),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (``pendulum_pitch_rate_deg_s`` left out when ``None``), as in TOML."""
        return {k: v for k, v in asdict(self).items() if v is not None}

    # ------------------------------------------------------------------ conversion
    def physical(self, params: RobotParams, *, drive_locked: bool = False) -> PhysicalState:
        """The chart-free state. With ``drive_locked``, an unset pendulum pitch rate follows the
        shell's spin (the drive joint at rest)."""
        heading, lean, spin = (math.radians(v) for v in (self.heading_deg, self.lean_deg, self.spin_deg))
        frame_a = np_rot_z(heading) @ np_rot_x(lean)
        w_normal = math.radians(self.yaw_rate_deg_s) * math.cos(lean)
        w_axle = (self.speed / params.shell_radius + math.sin(lean) * w_normal) / math.cos(lean)
        w = np.array([math.radians(self.lean_rate_deg_s), w_axle, w_normal])
        spin_rate = w_axle - w_normal * math.tan(lean)
        if self.pendulum_pitch_rate_deg_s is None:
            alpha_dot = 0.0 if drive_locked else -spin_rate
        else:
            alpha_dot = math.radians(self.pendulum_pitch_rate_deg_s) - spin_rate
        return PhysicalState(
            centre=np.array([self.x, self.y]),
            shell_rotation=frame_a @ np_rot_y(spin),
            shell_omega=frame_a @ w,
            alpha=math.radians(self.pendulum_pitch_deg) - spin,
            beta=math.radians(self.tilt_deg),
            alpha_dot=alpha_dot,
            beta_dot=math.radians(self.tilt_rate_deg_s),
        )

    def lock_angles(self) -> dict[str, float]:
        """``{"drive_lock_angle": alpha, "tilt_lock_angle": beta}`` [rad] of this start: the
        constants a locked joint needs."""
        return {"drive_lock_angle": math.radians(self.pendulum_pitch_deg - self.spin_deg),
                "tilt_lock_angle": math.radians(self.tilt_deg)}

    def state(self, model: SphereModel, params: RobotParams) -> np.ndarray:
        """The state vector of *model*'s chart.

        Raises
        ------
        ParameterError
            If a locked joint is asked to move (a nonzero tilt rate with a locked tilt, or a
            pendulum pitch rate other than the shell's spin rate with a locked drive).
        """
        drive_locked = model.spec.drive == "locked"
        phys = self.physical(params, drive_locked=drive_locked)
        if drive_locked and abs(phys.alpha_dot) > 1e-12:
            spin_rate = math.degrees(phys.alpha_dot) + self.pendulum_pitch_rate_deg_s
            raise ParameterError(
                f"initial condition pendulum_pitch_rate_deg_s = {self.pendulum_pitch_rate_deg_s!r} is "
                f"impossible with a locked drive: the pendulum turns with the shell, at "
                f"{spin_rate:.6g} deg/s here; leave it unset"
            )
        if model.spec.tilt == "locked" and self.tilt_rate_deg_s != 0.0:
            raise ParameterError(
                f"initial condition tilt_rate_deg_s = {self.tilt_rate_deg_s!r} is impossible with a "
                "locked tilt: it must be 0"
            )
        return model.from_physical(phys, params)

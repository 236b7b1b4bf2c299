"""Steady motions: straight rolling and steady turning, solved by Newton's method on exact Jacobians.

Coordinates and signs (the analysis chart, :mod:`spherectl.model.charts`)
--------------------------------------------------------------------
The axle frame ``A = Rz(heading) Rx(lean)``: its x axis points the way the robot rolls, its y
axis is the drive shaft. The speeds are the shell's angular velocity in ``A``: ``lean_rate``,
``axle_rate`` (about the shaft) and ``normal_rate``. The centre moves horizontally along the
heading with the signed **forward speed** ``v = r (axle_rate cos(lean) - normal_rate sin(lean))``
(positive ``axle_rate`` rolls forward, towards +x of the axle frame). The **yaw rate** is
``heading_dot = normal_rate / cos(lean)``; positive is a left (counter-clockwise seen from
above) turn, and the signed **turn radius** is ``v / heading_dot``. The pendulum's absolute
pitch ``gamma`` is measured about the shaft like the spin: ``gamma < 0`` puts its centre of mass
ahead of the shell centre. The drive torque ``M1`` acts on the pendulum about the shaft and its
reaction on the shell; the tilt torque ``M2`` acts on the pendulum about its own x axis.

Steady motions
--------------
With an axisymmetric shell (``Ixx,s == Izz,s``) the position, heading and spin are cyclic, so a
steady motion is an *equilibrium of the reduced state*: constant lean, pitch and tilt, constant
speeds, ``lean_rate = pendulum_pitch_rate = tilt_rate = 0``. The five equations are the five
accelerations of the speeds (lean, axle, normal, pitch and tilt rates), all zero:

* **straight rolling** at speed ``v``: ``lean = tilt = normal_rate = 0``, ``axle_rate = v / r``.
  The remaining unknowns ``(gamma, M1)`` follow in closed form from two balances: the moment
  about the contact point of the whole robot, ``Mp g d sin(-gamma) = f3 r v`` (the pendulum's
  weight, displaced forward, reacts the rolling resistance), and the moment on the pendulum
  about the shaft, ``M1 = Mp g d sin(gamma) - f1 v / r``, i.e. ``M1 = -(f3 r + f1 / r) v``. The
  closed form is the initial guess; Newton's method on the model's exact equations refines and
  checks it. A speed with ``f3 r |v| >= Mp g d`` would need the pendulum at or beyond the
  horizontal: no steady rolling exists and :class:`SteadyMotionError` says so.
* **steady turning** at speed ``v`` with a given tilt ``beta`` (or a given turn radius, the tilt
  then an unknown): unknowns ``(lean, gamma, axle_rate, normal_rate, M1, M2)``; equations: the
  five accelerations and the forward speed (and the yaw rate ``= v / radius``). Solved by
  continuation from straight rolling in the tilt (or the curvature ``1/radius``) with Newton's
  method at each step.

Each solution is an :class:`OperatingPoint` carrying its residual: the largest acceleration of
the reduced state (1/s^2), normally below 1e-12.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..exceptions import ModelSpecError, NotAnEquilibriumError, ParameterError, SteadyMotionError, did_you_mean
from ..fileio import atomic_write_json
from ..model.params import PARAM_NAMES, RobotParams
from ..model.sphere import ModelSpec, build_model

__all__ = [
    "OperatingPoint",
    "SteadyMotionError",
    "NotAnEquilibriumError",
    "TILT_MODES",
    "straight_rolling",
    "steady_turn",
    "require_axisymmetric",
    "max_straight_speed",
]

TILT_MODES: tuple[str, ...] = ("locked", "passive", "servo", "torque")
"""Tilt joint modes for linearisation: ``locked`` (ideal lock at the operating tilt),
``passive`` (no motor, damping only), ``servo`` (``M2 = -kp (beta - ref) - kd beta_dot``) and
``torque`` (the tilt torque an input, for control design)."""

# unknowns z = (lean, pitch, tilt, axle_rate, normal_rate, drive_torque, tilt_torque)
_Z_NAMES = ("lean", "pendulum_pitch", "tilt", "axle_rate", "normal_rate", "drive_torque", "tilt_torque")
_ACCEL = ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")


@dataclass(frozen=True)
class OperatingPoint:
    """A steady motion in the analysis chart (see the module docstring for signs and units).

    Attributes
    ----------
    params : RobotParams
    kind : {"straight", "turn"}
    speed : float
        Signed forward speed of the shell centre [m/s].
    lean, pendulum_pitch, tilt : float
        [rad].
    axle_rate, normal_rate : float
        Shell angular velocity about the axle and about the axle frame's z axis [rad/s].
    drive_torque, tilt_torque : float
        Motor torques that hold the motion [N m] (the tilt torque is what a lock or a servo
        supplies; zero for straight rolling).
    residual : float
        Largest acceleration of the reduced state at the solution [1/s^2].
    iterations : int
        Newton iterations taken (all continuation steps together).
    """

    params: RobotParams
    kind: str
    speed: float
    lean: float
    pendulum_pitch: float
    tilt: float
    axle_rate: float
    normal_rate: float
    drive_torque: float
    tilt_torque: float
    residual: float
    iterations: int

    # ------------------------------------------------------------------ derived
    @property
    def yaw_rate(self) -> float:
        """Heading rate [rad/s], positive turning left."""
        return self.normal_rate / math.cos(self.lean)

    @property
    def spin_rate(self) -> float:
        """Spin rate of the shell about its axle, ``theta_dot`` [rad/s]."""
        return self.axle_rate - self.normal_rate * math.tan(self.lean)

    @property
    def turn_radius(self) -> float:
        """Signed turn radius of the centre's path [m] (``inf`` when rolling straight)."""
        return self.speed / self.yaw_rate if self.yaw_rate != 0.0 else math.inf

    # ------------------------------------------------------------------ model vectors
    def vectors(self, tilt_mode: str = "torque", *, servo_kp: float | None = None,
                servo_kd: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, u, c)`` of this motion for the analysis-chart model with a torque drive and
        the tilt joint in *tilt_mode* (position, heading and spin zero: the motion at t = 0).

        ``locked`` locks the tilt at :attr:`tilt`; ``servo`` takes the reference that makes the
        servo produce :attr:`tilt_torque`; ``passive`` needs a motion with no tilt torque.
        """
        check_tilt_mode(tilt_mode)
        model = build_model(ModelSpec(chart="analysis", drive="torque", tilt=tilt_mode))
        values = {"lean": self.lean, "pendulum_pitch": self.pendulum_pitch, "tilt": self.tilt,
                  "axle_rate": self.axle_rate, "normal_rate": self.normal_rate}
        x = np.array([values.get(name, 0.0) for name in model.state_names])
        c = np.zeros(0)
        u = [self.drive_torque]
        if tilt_mode == "torque":
            u.append(self.tilt_torque)
        elif tilt_mode == "locked":
            c = np.array([self.tilt])
        elif tilt_mode == "passive":
            scale = self.params.pendulum_mass * self.params.gravity * max(self.params.pendulum_offset, 1e-3)
            if abs(self.tilt_torque) > 1e-9 * scale:
                raise SteadyMotionError(
                    f"this {self.kind} motion needs a tilt torque of {self.tilt_torque:.6g} N m; a "
                    "passive tilt joint (no motor) cannot hold it, so it is no equilibrium of the "
                    "passive model: use tilt_mode 'locked', 'servo' or 'torque'"
                )
        else:  # servo
            kp, kd = check_servo_gains(servo_kp, servo_kd)
            u.append(self.tilt + self.tilt_torque / kp)
            c = np.array([kp, kd])
        return x, np.array(u, dtype=float), c

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict:
        """Plain dict (parameters as a dict; derived quantities included)."""
        data = asdict(self)
        data["params"] = self.params.to_dict()
        data.update(yaw_rate=self.yaw_rate, spin_rate=self.spin_rate,
                    turn_radius=None if math.isinf(self.turn_radius) else self.turn_radius)
        return data

    def summary(self) -> str:
        """A few readable lines."""
        return (f"{self.kind} motion at {self.speed:.6g} m/s: lean {math.degrees(self.lean):.4g} deg, "
                f"pendulum pitch {math.degrees(self.pendulum_pitch):.4g} deg, tilt "
                f"{math.degrees(self.tilt):.4g} deg, yaw rate {self.yaw_rate:.4g} rad/s, drive torque "
                f"{self.drive_torque:.4g} N m, tilt torque {self.tilt_torque:.4g} N m "
                f"(residual {self.residual:.1e} 1/s^2)")

    def save(self, path: str | Path) -> Path:
        """Write the operating point as JSON (atomically)."""
        return atomic_write_json(path, self.to_dict(), indent=2)


# ---------------------------------------------------------------------- checks
def check_tilt_mode(tilt_mode: str) -> None:
    """Raise :class:`ModelSpecError` unless *tilt_mode* is one of :data:`TILT_MODES`."""
    if tilt_mode not in TILT_MODES:
        raise ModelSpecError(f"tilt mode {tilt_mode!r} is not one of {', '.join(TILT_MODES)}"
                             f"{did_you_mean(str(tilt_mode), TILT_MODES)}")


def check_servo_gains(servo_kp, servo_kd) -> tuple[float, float]:
    """The servo gains as floats: ``kp > 0`` [N m/rad] and ``kd >= 0`` [N m s/rad] required."""
    if servo_kp is None or servo_kd is None:
        raise ParameterError("tilt mode 'servo' needs both servo gains: servo_kp [N m/rad] > 0 and "
                             "servo_kd [N m s/rad] >= 0 (--servo-kp and --servo-kd)")
    kp, kd = float(servo_kp), float(servo_kd)
    if not (math.isfinite(kp) and kp > 0):
        raise ParameterError(f"servo_kp = {servo_kp!r} is not allowed: it must be a finite number > 0 N m/rad")
    if not (math.isfinite(kd) and kd >= 0):
        raise ParameterError(f"servo_kd = {servo_kd!r} is not allowed: it must be a finite number >= 0 N m s/rad")
    return kp, kd


def require_axisymmetric(params: RobotParams) -> None:
    """Raise :class:`NotAnEquilibriumError` unless the shell is axisymmetric about its axle."""
    if not params.axisymmetric_shell:
        ixx, _, izz = params.shell_inertia
        raise NotAnEquilibriumError(
            f"shell_inertia = {params.shell_inertia!r} is not axisymmetric about the axle (Ixx = "
            f"{ixx:g} != Izz = {izz:g} kg m^2): the spin angle is then not cyclic, so steady rolling "
            "is a periodic orbit (period 2 pi / spin rate), not an equilibrium of the reduced "
            "state, and its eigenvalues would mean nothing. Its stability is given by the Floquet "
            "multipliers of the monodromy matrix over one spin period; set Ixx = Izz to use "
            "steady motions and linearisation"
        )


def _check_speed(speed) -> float:
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise ParameterError(f"speed = {speed!r} must be a number in m/s") from None
    if not math.isfinite(v):
        raise ParameterError(f"speed = {speed!r} must be a finite number in m/s")
    return v


def max_straight_speed(params: RobotParams) -> float:
    """Largest speed [m/s] of steady straight rolling: ``Mp g d / (f3 r)`` (inf without rolling
    damping), where the pendulum would have to stand horizontal."""
    p = params
    if p.rolling_damping == 0.0:
        return math.inf
    return p.pendulum_mass * p.gravity * p.pendulum_offset / (p.rolling_damping * p.shell_radius)


def straight_guess(params: RobotParams, speed: float) -> tuple[float, float]:
    """Closed-form ``(pendulum_pitch, drive_torque)`` of straight rolling (module docstring)."""
    p = params
    v = _check_speed(speed)
    weight_moment = p.pendulum_mass * p.gravity * p.pendulum_offset
    load = p.rolling_damping * p.shell_radius * v
    if abs(load) >= weight_moment:
        raise SteadyMotionError(
            f"speed = {v:g} m/s is not possible: the rolling resistance needs a moment f3 r v = "
            f"{abs(load):.6g} N m about the contact point, but the pendulum's weight can react at most "
            f"Mp g d = {weight_moment:.6g} N m (pendulum horizontal); |speed| must be below "
            f"{max_straight_speed(p):.6g} m/s for these parameters"
        )
    pitch = -math.asin(load / weight_moment) if weight_moment > 0 else 0.0
    torque = -(p.rolling_damping * p.shell_radius + p.drive_damping / p.shell_radius) * v
    return pitch, torque


# ---------------------------------------------------------------------- residual function
@functools.lru_cache(maxsize=None)
def _residual_function() -> ca.Function:
    """``(z[7], p[len(PARAM_NAMES)]) -> (accel[5], forward_speed, yaw_rate, J[7x7])`` on the torque-tilt model."""
    model = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
    z = ca.SX.sym("z", 7)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    values = dict(zip(_Z_NAMES, ca.vertsplit(z)))
    x = ca.vertcat(*[values.get(name, ca.SX(0)) for name in model.state_names])
    xdot = model.dynamics(x, ca.vertcat(values["drive_torque"], values["tilt_torque"]), p, ca.SX(0, 1))
    accel = ca.vertcat(*[xdot[model.index(name)] for name in _ACCEL])
    lean = values["lean"]
    forward = p[1] * (values["axle_rate"] * ca.cos(lean) - values["normal_rate"] * ca.sin(lean))
    yaw = values["normal_rate"] / ca.cos(lean)
    out = ca.vertcat(accel, forward, yaw)
    return ca.Function("steady_residual", [z, p], [accel, forward, yaw, ca.jacobian(out, z)],
                       ["z", "p"], ["accel", "forward_speed", "yaw_rate", "J"])


def _evaluate(z: np.ndarray, pvec: np.ndarray):
    accel, forward, yaw, jac = _residual_function()(z, pvec)
    return np.asarray(accel).ravel(), float(forward), float(yaw), np.asarray(jac)


def _newton(z, pvec, unknowns, equations, *, tol, max_iter):
    """Newton's method with backtracking on ``equations(z)`` over the entries *unknowns* of z.

    *equations* maps ``(accel, forward, yaw, J)`` to ``(F, dF/dz)``. Returns ``(z, |F|, its)``.
    """
    z = z.copy()
    f, jac = equations(*_evaluate(z, pvec))
    norm = float(np.max(np.abs(f)))
    for it in range(1, max_iter + 1):
        if norm < tol:
            return z, norm, it - 1
        try:
            step = np.linalg.solve(jac[:, unknowns], -f)
        except np.linalg.LinAlgError:
            return z, norm, it
        lam = 1.0
        while lam > 1e-4:
            trial = z.copy()
            trial[unknowns] += lam * step
            f_t, jac_t = equations(*_evaluate(trial, pvec))
            norm_t = float(np.max(np.abs(f_t)))
            if np.isfinite(norm_t) and norm_t < norm * (1 - 1e-4 * lam) + 1e-300:
                break
            lam /= 2
        else:
            return z, norm, it
        z, f, jac, norm = trial, f_t, jac_t, norm_t
    return z, norm, max_iter


def _point(params, kind, speed, z, residual, iterations) -> OperatingPoint:
    return OperatingPoint(params, kind, float(speed), float(z[0]), float(z[1]), float(z[2]), float(z[3]),
                          float(z[4]), float(z[5]), float(z[6]), float(residual), int(iterations))


# ---------------------------------------------------------------------- public solvers
def straight_rolling(params: RobotParams, speed: float, *, tol: float = 1e-12, max_iter: int = 20) -> OperatingPoint:
    """Steady straight rolling at *speed* [m/s] (signed; negative rolls backwards).

    Returns an :class:`OperatingPoint` with ``lean = tilt = 0``, the pendulum pitch and the
    drive torque that hold the speed against the dampers.

    Raises
    ------
    SteadyMotionError
        If the speed would need the pendulum at or beyond the horizontal, or Newton's method
        does not reach *tol*.
    NotAnEquilibriumError
        For a shell that is not axisymmetric about its axle.

    Examples
    --------
    >>> import spherectl as sc
    >>> op = sc.straight_rolling(sc.preset(), 2.0)
    >>> round(op.drive_torque, 6), op.residual < 1e-10
    (-0.9, True)
    """
    require_axisymmetric(params)
    v = _check_speed(speed)
    pitch, torque = straight_guess(params, v)
    z = np.array([0.0, pitch, 0.0, v / params.shell_radius, 0.0, torque, 0.0])

    def equations(accel, forward, yaw, jac):
        return np.array([accel[1], accel[3]]), jac[[1, 3], :]

    z, _, its = _newton(z, params.to_vector(), [1, 5], equations, tol=tol, max_iter=max_iter)
    residual = float(np.max(np.abs(_evaluate(z, params.to_vector())[0])))
    if not residual < tol * 100:
        raise SteadyMotionError(f"straight rolling at {v:g} m/s: Newton's method stopped at a residual of "
                                f"{residual:.3g} 1/s^2 (wanted {tol:g})")
    return _point(params, "straight", v, z, residual, its)


def steady_turn(params: RobotParams, speed: float, *, tilt: float | None = None, radius: float | None = None,
                steps: int = 16, tol: float = 1e-12, max_iter: int = 30) -> OperatingPoint:
    """Steady turning at *speed* [m/s] with a given *tilt* [rad] or a given signed *radius* [m].

    Exactly one of *tilt* and *radius* must be given. Positive radius turns left (yaw rate
    > 0). Solved by continuation from straight rolling in *steps* equal steps of the tilt (or
    of the curvature ``1 / radius``), Newton's method at each.

    Raises
    ------
    SteadyMotionError
        If the speed is impossible, the continuation fails (the turn lies beyond a fold or
        does not exist), or the solution puts the pendulum over the horizontal or the axle
        near vertical.
    ParameterError
        For a missing, doubled or out-of-range *tilt*/*radius*/*steps*.
    """
    require_axisymmetric(params)
    v = _check_speed(speed)
    if (tilt is None) == (radius is None):
        raise ParameterError("steady_turn needs exactly one of tilt [rad] and radius [m], got "
                             f"tilt={tilt!r}, radius={radius!r}")
    if not (isinstance(steps, int) and steps >= 1):
        raise ParameterError(f"steps = {steps!r} must be an integer >= 1")
    if v == 0.0:
        raise SteadyMotionError("speed = 0 m/s: a steady turn needs a nonzero speed (at rest nothing turns)")
    if tilt is not None:
        target = float(tilt)
        if not (math.isfinite(target) and abs(target) < math.pi / 2):
            raise ParameterError(f"tilt = {tilt!r} rad is not allowed: it must satisfy |tilt| < pi/2")
        unknowns = [0, 1, 3, 4, 5, 6]
    else:
        r_turn = float(radius)
        if not (math.isfinite(r_turn) and abs(r_turn) > params.shell_radius):
            raise ParameterError(f"radius = {radius!r} m is not allowed: it must be finite with |radius| > "
                                 f"shell_radius = {params.shell_radius:g} m")
        target = 1.0 / r_turn
        unknowns = [0, 1, 2, 3, 4, 5, 6]
    start = straight_rolling(params, v, tol=tol)
    pvec = params.to_vector()
    z = np.array([0.0, start.pendulum_pitch, 0.0, start.axle_rate, 0.0, start.drive_torque, 0.0])
    total = 0
    for k in range(1, steps + 1):
        value = target * k / steps
        if tilt is not None:
            z[2] = value

            def equations(accel, forward, yaw, jac, _v=v):
                return np.append(accel, forward - _v), jac[:6, :]
        else:
            def equations(accel, forward, yaw, jac, _v=v, _k=value):
                f = np.concatenate([accel, [forward - _v, yaw - _k * forward]])
                return f, np.vstack([jac[:6, :], jac[6, :] - _k * jac[5, :]])
        z, norm, its = _newton(z, pvec, unknowns, equations, tol=tol, max_iter=max_iter)
        total += its
        what = f"tilt = {math.degrees(value):.4g} deg" if tilt is not None else f"radius = {1 / value:.4g} m"
        if not norm < tol * 100:
            raise SteadyMotionError(
                f"no steady turn found at {v:g} m/s: the continuation from straight rolling failed at "
                f"{what} (step {k} of {steps}, residual {norm:.3g}); the turn may lie beyond a fold "
                "of the family of turns or not exist; try more steps or a gentler turn"
            )
        _check_turn_geometry(z, v, what)
    residual = float(np.max(np.abs(_evaluate(z, pvec)[0])))
    return _point(params, "turn", v, z, residual, total)


def _check_turn_geometry(z, v, what) -> None:
    lean, pitch, tilt = z[0], z[1], z[2]
    if abs(pitch) >= math.pi / 2:
        raise SteadyMotionError(f"a steady turn at {v:g} m/s with {what} needs the pendulum pitch at "
                                f"{math.degrees(pitch):.4g} deg, over the horizontal: the pendulum's "
                                "weight cannot react the drive torque this turn needs")
    if abs(tilt) >= math.pi / 2:
        raise SteadyMotionError(f"a steady turn at {v:g} m/s with {what} needs the tilt at "
                                f"{math.degrees(tilt):.4g} deg, the pendulum over the horizontal sideways")
    if abs(lean) >= math.radians(80):
        raise SteadyMotionError(f"a steady turn at {v:g} m/s with {what} needs a lean of "
                                f"{math.degrees(lean):.4g} deg: the axle nearly vertical (the analysis "
                                "chart is singular at 90 deg)")

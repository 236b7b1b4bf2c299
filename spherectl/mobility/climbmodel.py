"""The planar robot at a step: the manoeuvre, the equations of motion, contact forces and impacts.

The sphere, its pendulum and an optional dual CMG pair, pivoting on a step edge; the hybrid
simulation through floor, double and edge contact is :mod:`spherectl.mobility.stepclimb`.

Geometry and signs (one convention, the project's): world X forward, Z up, the axle along world +Y.
Every angle and rate is about +Y, right-handed: a positive shell rotation rolls the sphere towards
+X (clockwise in a side view with X to the right). The pendulum's absolute angle ``gamma`` puts its
centre of mass at ``c + d (-sin gamma, -cos gamma)``, so a pendulum swung forward and horizontal is
``gamma = -pi/2``. The step's edge is the point ``(0, h)``; the sphere starts on the floor behind it.

Coordinates ``q = (theta, gamma, delta)``: the shell's rotation, the pendulum's absolute angle, and
the gimbal angle of the CMG pair (the gimbals tilt by ``+delta`` and ``-delta``, driven in opposite
directions, so the pair's net momentum ``2 L sin(delta)`` lies along the axle and the motion stays
planar). The shell always turns about its contact point ``P`` without slip; with ``eps`` the angle
of ``c - P`` above the horizontal-backward direction, ``c - P = R (-cos eps, sin eps)`` and
``c_dot = R theta_dot (sin eps, cos eps)``. On the floor ``eps = pi/2`` (P below the centre); on the
edge ``eps = eps0 + theta - theta_touch`` with ``sin eps0 = (R - h) / R``; the climb is won when
``eps = pi/2`` (the centre above the edge).

Derivation (Lagrange with Routh reduction of the flywheel spins). Each flywheel (spin inertia
``Is``, transverse ``It``) sits on a gimbal whose axis is the pendulum's long axis; its spin axis is
``(cos d, sin d, 0)`` (``(-cos d, sin d, 0)`` for the other) in the pendulum frame, whose y axis is
the axle, and its gimbal turns at ``gamma_dot e_y +- delta_dot e_z``. Its absolute spin component is
``Is (phi_dot + gamma_dot sin delta)``; the spin angle ``phi`` is cyclic (no spin torque), so the
momentum ``L = Is (phi_dot + gamma_dot sin delta)`` is constant. Routh's function for the rest,

    R = T2 + 2 L sin(delta) gamma_dot - V,
    T2 = 1/2 (M R^2 + Isy) theta_dot^2 + Mp R d sin(gamma - eps) theta_dot gamma_dot
         + 1/2 (Mp d^2 + Ipy + 2 It cos^2 delta) gamma_dot^2 + It delta_dot^2,
    V  = M g c_z - Mp g d cos(gamma),   M = Ms + Mp,

gives Lagrange's equations ``d/dt dR/dq_dot - dR/dq = Q`` with ``k = d eps / d theta`` (0 on the
floor, 1 on the edge):

    theta: M11 th'' + M12 ga'' + Mp R d cos(ga - eps) ga'^2 + M g R cos(eps)             = Q_theta
    gamma: M12 th'' + M22 ga'' - k Mp R d cos(ga - eps) th'^2 - 4 It s c de' ga'
           + 2 L cos(delta) de' + Mp g d sin(ga)                                        = Q_gamma
    delta: 2 It de'' + 2 It s c ga'^2 - 2 L cos(delta) ga'                                = Q_delta

(``s, c = sin delta, cos delta``). The term ``2 L cos(delta) delta_dot`` is the pair's output torque
of eq. 3.13 acting on the pendulum, ``-2 L cos(delta) delta_dot``; ``-2 L cos(delta) gamma_dot`` is
the gimbal reaction of eq. 3.7. Both come from the one linear-in-velocity term of R and do no work:
with no motor and no damping, ``E = T2 + V`` is conserved (the spin energy ``L^2 / Is`` is constant).
Generalized forces: the drive torque ``tau_d`` on the pendulum, its reaction on the shell, drive
damping ``-f1 (gamma_dot - theta_dot)``, rolling resistance ``-f3 c_dot`` at the centre, and each
gimbal motor's torque ``tau_g`` (``Q_delta = 2 tau_g``; the pair's reactions cancel on the pendulum).

Contact force. Newton for the whole robot: ``F = M a_com + M g e_Z + f3 c_dot`` at the contact,
split into the normal ``N = F . n`` (``n = (c - P) / R``) and the friction ``F_t = F . t`` (``t`` along
``c_dot`` for ``theta_dot > 0``). On the edge, ``N < 0`` is loss of contact and ``|F_t| > mu N`` slip.
With floor and edge both touching (``"double"``) the shell is held still; it leaves the floor when
the floor would have to pull (``Lambda < 0`` below), and leaves the edge when the edge would.

Actuators: the pendulum and the gimbals are each either ``"free"`` (no motor) or ``"servo"`` (an
ideal computed-torque servo: the joint acceleration is set to the reference's plus a critically
damped PD correction, and the motor torque that produces it comes out of the equations).
Reaching the edge with speed is a plastic impact at the edge (the impulse from the full five-
coordinate mass matrix, :meth:`PlanarClimbModel.impact`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from ..exceptions import ParameterError
from ..model.params import RobotParams
from .cmg import CMGPair

__all__ = ["StepClimbSetup", "cmg_climb_setup", "static_friction_bound", "PlanarClimbModel"]

_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class StepClimbSetup:
    """A step and a manoeuvre for :func:`simulate_step_climb` (SI units, angles in rad).

    Attributes
    ----------
    step_height : float
        ``h`` [m], ``0 < h < shell_radius``.
    cmg : CMGPair or None
        The dual CMG pair on the pendulum; None for the pendulum alone.
    pendulum_angle : float
        Target absolute pendulum angle [rad]; ``-pi/2`` (default) holds it forward and horizontal.
    pendulum_start : float or None
        Initial pendulum angle [rad]; None starts at ``pendulum_angle`` (the quasi-static start).
    pendulum_ramp_time : float
        [s], the servo's reference moves from start to target along a quintic smoothstep.
    pendulum_mode : {"servo", "free"}
        Ideal servo on the pendulum's absolute angle, or no drive motor at all.
    gimbal_mode : {"servo", "free"}
        Ideal servo on the gimbal angle, or no gimbal motor (ignored without a CMG).
    gimbal_start, gimbal_end : float
        [rad], ``|delta| < pi/2``; the servo's reference moves the pair's net momentum
        ``2 L sin(delta)`` from the start to the end value along a quintic smoothstep.
    gimbal_sweep_time : float
        [s], ``> 0``, duration of the gimbal sweep.
    gimbal_delay : float
        [s], ``>= 0``, when the sweep starts.
    servo_bandwidth : float
        [rad/s], ``> 0``, natural frequency of the servos' critically damped error dynamics.
    friction : float or None
        ``mu`` at the edge; None never checks slip (infinite friction).
    start_gap : float
        [m], ``>= 0``, floor distance the shell must roll before it touches the edge (0: touching).
    start_speed : float
        [rad/s], initial shell rate (``theta_dot``); with ``start_gap = 0`` it must be 0.
    start_pendulum_rate, start_gimbal_rate : float
        [rad/s], initial joint rates.
    duration : float
        [s], ``> 0``, the longest simulated time.
    rtol : float
        Relative tolerance of the integrator (the absolute one is ``rtol / 100``).
    """

    step_height: float
    cmg: CMGPair | None = None
    pendulum_angle: float = -_HALF_PI
    pendulum_start: float | None = None
    pendulum_ramp_time: float = 0.0
    pendulum_mode: Literal["servo", "free"] = "servo"
    gimbal_mode: Literal["servo", "free"] = "servo"
    gimbal_start: float = 0.0
    gimbal_end: float = 0.0
    gimbal_sweep_time: float = 0.5
    gimbal_delay: float = 0.0
    servo_bandwidth: float = 60.0
    friction: float | None = None
    start_gap: float = 0.0
    start_speed: float = 0.0
    start_pendulum_rate: float = 0.0
    start_gimbal_rate: float = 0.0
    duration: float = 3.0
    rtol: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("pendulum_mode", "gimbal_mode"):
            if getattr(self, name) not in ("servo", "free"):
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be 'servo' or 'free'")
        for name in ("gimbal_start", "gimbal_end"):
            value = getattr(self, name)
            if not abs(value) < _HALF_PI:
                raise ParameterError(f"{name} = {value!r} rad must satisfy |{name}| < pi/2 (no output torque at 90 deg)")
        positive = ("gimbal_sweep_time", "servo_bandwidth", "duration", "rtol")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be > 0")
        for name in ("pendulum_ramp_time", "gimbal_delay", "start_gap"):
            if not getattr(self, name) >= 0.0:
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be >= 0")
        if self.friction is not None and not self.friction > 0.0:
            raise ParameterError(f"friction = {self.friction!r} must be > 0 (or None for no slip check)")
        if self.start_gap == 0.0 and self.start_speed != 0.0:
            raise ParameterError(
                f"start_speed = {self.start_speed!r} rad/s with start_gap = 0: a sphere touching the edge "
                "starts at rest; give start_gap > 0 for a rolling approach"
            )
        if self.cmg is not None and not isinstance(self.cmg, CMGPair):
            raise ParameterError(f"cmg = {self.cmg!r} must be a CMGPair or None")

    def replace(self, **changes) -> "StepClimbSetup":
        """A validated copy with *changes* applied (unknown names raise ParameterError)."""
        known = [f.name for f in fields(self)]
        for key in changes:
            if key not in known:
                raise ParameterError(f"unknown StepClimbSetup field {key!r}; fields: {', '.join(known)}")
        return dataclasses.replace(self, **changes)



def cmg_climb_setup(step_height: float, cmg: CMGPair | None, *, gimbal_amplitude: float = math.radians(15.0),
                    sweep_time: float = 0.8, duration: float = 2.5, friction: float | None = None) -> StepClimbSetup:
    """The CMG climb from rest used for the thesis's claims (figures 3-6 and 3-7).

    The sphere rests on the floor against the edge with the pendulum held forward and horizontal;
    the gimbals sweep from ``+gimbal_amplitude`` to ``-gimbal_amplitude``, moving the pair's net
    momentum from ``+2 L sin A`` to ``-2 L sin A`` along a quintic smoothstep (an angular impulse of
    ``4 L sin A`` pushing the sphere forward), while the drive servo keeps the pendulum horizontal.
    With ``cmg=None`` the same manoeuvre without the pair (the pendulum alone).

    Parameters
    ----------
    step_height : float
        [m].
    cmg : CMGPair or None
        The pair.
    gimbal_amplitude : float
        ``A`` [rad], ``0 < A < pi/2``; default 15 degrees.
    sweep_time : float
        [s], ``> 0``; default 0.8 s.
    duration : float
        [s], simulated time.
    friction : float or None
        ``mu`` at the edge, None for no slip check.

    Returns
    -------
    StepClimbSetup
    """
    if not 0.0 < gimbal_amplitude < _HALF_PI:
        raise ParameterError(f"gimbal_amplitude = {gimbal_amplitude!r} rad must satisfy 0 < gimbal_amplitude < pi/2")
    return StepClimbSetup(step_height=step_height, cmg=cmg, gimbal_start=gimbal_amplitude,
                          gimbal_end=-gimbal_amplitude, gimbal_sweep_time=sweep_time, duration=duration,
                          friction=friction)


def static_friction_bound(step_height: float, radius: float) -> float:
    """``|F_t| / N`` of a sphere resting on the edge alone with no acceleration, ``cot(eps0)`` [-].

    At lift-off from rest the edge carries the weight ``M g`` straight up; its components along the
    normal ``(-cos eps0, sin eps0)`` and the tangent give ``cot eps0 = sqrt(R^2 - (R - h)^2) / (R - h)``.
    A quasi-static climb needs at least this friction coefficient at the start.

    Parameters
    ----------
    step_height : float
        ``h`` [m], ``0 < h < R``.
    radius : float
        ``R`` [m], ``> 0``.

    Returns
    -------
    float
        [-].
    """
    if not radius > 0.0:
        raise ParameterError(f"radius = {radius!r} m must be > 0")
    if not 0.0 < step_height < radius:
        raise ParameterError(f"step_height = {step_height!r} m must satisfy 0 < step_height < radius = {radius!r} m")
    return math.sqrt(radius**2 - (radius - step_height) ** 2) / (radius - step_height)


# ---------------------------------------------------------------------- the model
class PlanarClimbModel:
    """Equations of motion, contact forces and impacts of the planar robot for one step (module docstring).

    Parameters
    ----------
    params : RobotParams
        The robot (its planar quantities: masses, ``shell_inertia[1]``, ``pendulum_inertia[1]``,
        ``pendulum_offset``, ``gravity``, ``drive_damping``, ``rolling_damping``).
    setup : StepClimbSetup
        The step and the manoeuvre.

    The state ``y`` is ``(theta, gamma, delta, theta_dot, gamma_dot, delta_dot)`` [rad, rad/s];
    a *phase* is ``"floor"``, ``"double"`` (floor and edge) or ``"edge"``.
    """

    def __init__(self, params: RobotParams, setup: StepClimbSetup):
        r, h = params.shell_radius, setup.step_height
        if not 0.0 < h < r:
            raise ParameterError(f"step_height = {h!r} m must satisfy 0 < step_height < shell_radius = {r!r} m")
        self.p, self.s = params, setup
        self.R, self.h = r, h
        self.Ms, self.Mp, self.d = params.shell_mass, params.pendulum_mass, params.pendulum_offset
        self.M = self.Ms + self.Mp
        self.Isy, self.Ipy = params.shell_inertia[1], params.pendulum_inertia[1]
        self.g, self.f1, self.f3 = params.gravity, params.drive_damping, params.rolling_damping
        cmg = setup.cmg
        self.L = 0.0 if cmg is None else cmg.momentum
        self.It = 0.0 if cmg is None else cmg.transverse_inertia
        self.eps0 = math.asin((r - h) / r)
        self.touch_x = -r * math.cos(self.eps0)
        self.centre_x0 = self.touch_x - setup.start_gap
        self.theta_touch = setup.start_gap / r
        self.gamma0 = setup.pendulum_angle if setup.pendulum_start is None else setup.pendulum_start
        self.gimbal_servo = cmg is not None and setup.gimbal_mode == "servo"
        self.pendulum_servo = setup.pendulum_mode == "servo"

    # ------------------------------------------------------------ kinematics
    def eps(self, theta: float, phase: str) -> float:
        """The contact angle ``eps`` [rad] of ``c - P`` above the horizontal-backward direction."""
        return _HALF_PI if phase == "floor" else self.eps0 + theta - self.theta_touch

    def centre(self, theta: float, phase: str) -> np.ndarray:
        """The shell centre ``(X, Z)`` [m] at shell rotation *theta* in *phase*."""
        if phase == "floor":
            return np.array([self.centre_x0 + self.R * theta, self.R])
        e = self.eps(theta, phase)
        return np.array([-self.R * math.cos(e), self.h + self.R * math.sin(e)])

    # ------------------------------------------------------------ references
    def pendulum_reference(self, t: float) -> tuple[float, float, float]:
        """The pendulum servo's reference angle [rad] and its first two derivatives at time *t* [s]."""
        g0, g1, T = self.gamma0, self.s.pendulum_angle, self.s.pendulum_ramp_time
        if T == 0.0:
            return g1, 0.0, 0.0
        s, ds, dds = _smoothstep(t / T)
        return g0 + (g1 - g0) * s, (g1 - g0) * ds / T, (g1 - g0) * dds / T**2

    def gimbal_reference(self, t: float) -> tuple[float, float, float]:
        """The gimbal servo's reference angle [rad] and its first two derivatives at time *t* [s]
        (the net momentum ``2 L sin(delta)`` moved along a quintic smoothstep)."""
        s0, s1 = math.sin(self.s.gimbal_start), math.sin(self.s.gimbal_end)
        T = self.s.gimbal_sweep_time
        u, du, ddu = _smoothstep((t - self.s.gimbal_delay) / T)
        S, dS, ddS = s0 + (s1 - s0) * u, (s1 - s0) * du / T, (s1 - s0) * ddu / T**2
        c = math.sqrt(1.0 - S * S)
        return math.asin(S), dS / c, ddS / c + dS * dS * S / c**3

    # ------------------------------------------------------------ dynamics
    def solve(self, t: float, y: np.ndarray, phase: str, lock: bool) -> dict:
        """Accelerations, motor torques and (if *lock*) the generalized force holding theta still."""
        theta, gamma, delta, wt, wg, wd = y
        e = self.eps(theta, phase)
        k = 0.0 if phase == "floor" else 1.0
        R, Mp, d, L, It = self.R, self.Mp, self.d, self.L, self.It
        sd, cd = math.sin(delta), math.cos(delta)
        m12 = Mp * R * d * math.sin(gamma - e)
        cge = Mp * R * d * math.cos(gamma - e)
        mass = np.array([
            [self.M * R * R + self.Isy, m12, 0.0],
            [m12, Mp * d * d + self.Ipy + 2.0 * It * cd * cd, 0.0],
            [0.0, 0.0, 2.0 * It if It > 0.0 else 1.0],
        ])
        alpha_dot = wg - wt
        rhs = np.array([
            -cge * wg * wg - self.M * self.g * R * math.cos(e) + self.f1 * alpha_dot - self.f3 * R * R * wt,
            k * cge * wt * wt + 4.0 * It * sd * cd * wd * wg - 2.0 * L * cd * wd - Mp * self.g * d * math.sin(gamma)
            - self.f1 * alpha_dot,
            (-2.0 * It * sd * cd * wg * wg + 2.0 * L * cd * wg) if It > 0.0 else 0.0,
        ])
        force_columns = (np.array([1.0, 0.0, 0.0]), np.array([-1.0, 1.0, 0.0]), np.array([0.0, 0.0, 2.0]))
        known = [None, None, None]
        if lock:
            known[0] = 0.0
        if self.pendulum_servo:
            ref, dref, ddref = self.pendulum_reference(t)
            known[1] = ddref + 2.0 * self.s.servo_bandwidth * (dref - wg) + self.s.servo_bandwidth**2 * (ref - gamma)
        if It == 0.0:
            known[2] = 0.0
        elif self.gimbal_servo:
            ref, dref, ddref = self.gimbal_reference(t)
            known[2] = ddref + 2.0 * self.s.servo_bandwidth * (dref - wd) + self.s.servo_bandwidth**2 * (ref - delta)
        A = mass.copy()
        b = rhs.copy()
        for j, a in enumerate(known):
            if a is not None:
                b -= mass[:, j] * a
                A[:, j] = -force_columns[j]
        z = np.linalg.solve(A, b)
        acc = np.array([z[j] if known[j] is None else known[j] for j in range(3)])
        loads = [0.0 if known[j] is None else z[j] for j in range(3)]
        if It == 0.0:
            loads[2] = 0.0
        return {"acc": acc, "hold": loads[0], "drive_torque": loads[1], "gimbal_torque": loads[2], "eps": e,
                "k": k, "mass": mass}

    def contact_force(self, y: np.ndarray, acc: np.ndarray, phase: str) -> tuple[float, float]:
        """(normal, friction) [N] at the single contact from Newton's law for the whole robot."""
        theta, gamma, _, wt, wg, _ = y
        e = self.eps(theta, phase)
        k = 0.0 if phase == "floor" else 1.0
        se, ce = math.sin(e), math.cos(e)
        tangent = np.array([se, ce])
        normal = np.array([-ce, se])
        c_dot = self.R * wt * tangent
        c_ddot = self.R * acc[0] * tangent + k * self.R * wt * wt * np.array([ce, -se])
        sg, cg = math.sin(gamma), math.cos(gamma)
        rel = self.d * np.array([-cg * acc[1] + sg * wg * wg, sg * acc[1] + cg * wg * wg])
        a_com = c_ddot + self.Mp / self.M * rel
        F = self.M * a_com + np.array([0.0, self.M * self.g]) + self.f3 * c_dot
        return float(F @ normal), float(F @ tangent)

    def energy(self, y: np.ndarray, phase: str) -> float:
        """``T2 + V`` [J]."""
        mass = self._mass(y, phase)
        q_dot = y[3:].copy()
        if self.It == 0.0:
            q_dot[2] = 0.0
        c_z = self.centre(y[0], phase)[1]
        return float(0.5 * q_dot @ mass @ q_dot + self.M * self.g * c_z - self.Mp * self.g * self.d * math.cos(y[1]))

    def _mass(self, y, phase):
        e = self.eps(y[0], phase)
        cd = math.cos(y[2])
        m12 = self.Mp * self.R * self.d * math.sin(y[1] - e)
        return np.array([
            [self.M * self.R**2 + self.Isy, m12, 0.0],
            [m12, self.Mp * self.d**2 + self.Ipy + 2.0 * self.It * cd * cd, 0.0],
            [0.0, 0.0, 2.0 * self.It],
        ])

    def full_mass(self, y: np.ndarray) -> np.ndarray:
        """Mass matrix of the unconstrained coordinates ``(c_x, c_z, theta, gamma, delta)``."""
        gamma, delta = y[1], y[2]
        a, b = -self.Mp * self.d * math.cos(gamma), self.Mp * self.d * math.sin(gamma)
        m = np.diag([self.M, self.M, self.Isy,
                     self.Mp * self.d**2 + self.Ipy + 2.0 * self.It * math.cos(delta) ** 2,
                     2.0 * self.It if self.It > 0.0 else 1.0])
        m[0, 3] = m[3, 0] = a
        m[1, 3] = m[3, 1] = b
        return m

    def impact(self, y: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plastic impact: velocities after the constraint *rows* (on the full velocities) hold."""
        v = np.concatenate([self.R * y[3] * np.array([1.0, 0.0]), y[3:]])
        m = self.full_mass(y)
        minv_at = np.linalg.solve(m, rows.T)
        impulse = -np.linalg.solve(rows @ minv_at, rows @ v)
        v_after = v + minv_at @ impulse
        return v_after, impulse

    def edge_rows(self) -> np.ndarray:
        """The velocity constraints of pivoting on the edge, rows on ``(c_x, c_z, theta, gamma, delta)`` rates."""
        se, ce = math.sin(self.eps0), math.cos(self.eps0)
        return np.array([[1.0, 0.0, -self.R * se, 0.0, 0.0], [0.0, 1.0, -self.R * ce, 0.0, 0.0]])



def _smoothstep(u: float) -> tuple[float, float, float]:
    """Quintic smoothstep and its first two derivatives in u (clamped outside [0, 1])."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (u**3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


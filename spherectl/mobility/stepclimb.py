"""Planar step climbing: the sphere, its pendulum and an optional dual CMG pair, pivoting on a step edge.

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
coordinate mass matrix), falling back onto the floor a plastic impact with both contacts.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from ..exceptions import ParameterError, SimulationError
from ..model.params import RobotParams
from .cmg import CMGPair

__all__ = [
    "StepClimbSetup",
    "StepClimbResult",
    "simulate_step_climb",
    "max_climbable_step",
    "cmg_climb_setup",
    "static_friction_bound",
    "OUTCOMES",
]

OUTCOMES = ("climbed", "no_climb", "lost_contact", "slipped")
"""Possible :attr:`StepClimbResult.outcome` values: the centre got above the edge; the time ran out
with the sphere not over the edge; the edge's normal force fell to zero; friction needed more than
``mu N``."""

_PHASES = ("floor", "double", "edge")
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
        import dataclasses

        return dataclasses.replace(self, **changes)


@dataclass
class StepClimbResult:
    """What happened in one climb (result of :func:`simulate_step_climb`).

    Attributes
    ----------
    outcome : str
        One of :data:`OUTCOMES`.
    step_height : float
        [m].
    climb_time : float or None
        [s], when the centre got above the edge (None unless climbed).
    liftoff_time : float or None
        [s], when the shell first left the floor and pivoted on the edge alone.
    required_friction : float
        ``max |F_t| / N`` over the edge-only contact [-] (nan if the shell never pivoted on it).
    required_friction_time : float
        [s], where that maximum occurs.
    min_normal_force : float
        [N], the least edge normal force while pivoting.
    peak_drive_torque, peak_gimbal_torque : float
        [N m], the largest |motor torque| of the drive and of each gimbal motor.
    events : list of (float, str)
        Phase changes and terminal events, in time order.
    time : ndarray
        [s], sample times.
    phase : ndarray of str
        ``"floor"``, ``"double"`` or ``"edge"`` at each sample.
    state : ndarray, shape (n, 6)
        ``theta, gamma, delta`` [rad] and their rates [rad/s].
    centre : ndarray, shape (n, 2)
        Shell centre ``(X, Z)`` [m].
    contact_angle : ndarray
        ``eps`` [rad] (``pi/2`` on the floor).
    normal_force, friction_force : ndarray
        [N] at the single contact (nan in double contact, where the split is indeterminate).
    drive_torque, gimbal_torque : ndarray
        [N m], motor torques (gimbal: each of the two motors).
    energy : ndarray
        [J], ``T2 + V`` (without the constant spin energy).
    input_power : ndarray
        [W], power of the motors and the damping, ``dE/dt`` away from impacts.
    params : RobotParams
        The robot.
    setup : StepClimbSetup
        The manoeuvre.
    """

    outcome: str
    step_height: float
    climb_time: float | None
    liftoff_time: float | None
    required_friction: float
    required_friction_time: float
    min_normal_force: float
    peak_drive_torque: float
    peak_gimbal_torque: float
    events: list
    time: np.ndarray = field(repr=False)
    phase: np.ndarray = field(repr=False)
    state: np.ndarray = field(repr=False)
    centre: np.ndarray = field(repr=False)
    contact_angle: np.ndarray = field(repr=False)
    normal_force: np.ndarray = field(repr=False)
    friction_force: np.ndarray = field(repr=False)
    drive_torque: np.ndarray = field(repr=False)
    gimbal_torque: np.ndarray = field(repr=False)
    energy: np.ndarray = field(repr=False)
    input_power: np.ndarray = field(repr=False)
    params: RobotParams = field(repr=False)
    setup: StepClimbSetup = field(repr=False)

    @property
    def climbed(self) -> bool:
        """True when the centre got above the edge."""
        return self.outcome == "climbed"

    def summary(self) -> dict:
        """The scalar results as a JSON-ready dict [SI]."""
        keys = ("outcome", "step_height", "climb_time", "liftoff_time", "required_friction",
                "required_friction_time", "min_normal_force", "peak_drive_torque", "peak_gimbal_torque")
        out = {k: _json_number(getattr(self, k)) for k in keys}
        out["events"] = [[float(t), kind] for t, kind in self.events]
        setup = asdict(self.setup)
        setup["cmg"] = None if self.setup.cmg is None else self.setup.cmg.to_dict()
        out["setup"] = {k: _json_number(v) if not isinstance(v, (dict, str)) else v for k, v in setup.items()}
        return out

    def plot(self, fig=None):
        """Plot contact angle, forces, friction ratio, torques and energy against time.

        Parameters
        ----------
        fig : matplotlib Figure, optional
            Figure to draw on; a new one if None.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if fig is None:
            fig = plt.figure(figsize=(9, 8))
        axes = fig.subplots(4, 1, sharex=True)
        t = self.time
        axes[0].plot(t, np.degrees(self.contact_angle), label="contact angle eps [deg]")
        axes[0].plot(t, np.degrees(self.state[:, 2]), label="gimbal angle [deg]")
        axes[0].axhline(90.0, color="k", lw=0.5)
        axes[1].plot(t, self.normal_force, label="normal N [N]")
        axes[1].plot(t, self.friction_force, label="friction F_t [N]")
        ratio = np.abs(self.friction_force) / np.where(self.normal_force > 0, self.normal_force, np.nan)
        twin = axes[1].twinx()
        twin.plot(t, ratio, "C3:", label="|F_t| / N")
        twin.set_ylabel("|F_t| / N")
        axes[2].plot(t, self.drive_torque, label="drive torque [N m]")
        axes[2].plot(t, self.gimbal_torque, label="gimbal torque, each [N m]")
        axes[3].plot(t, self.energy - self.energy[0], label="E - E(0) [J]")
        axes[3].set_xlabel("time [s]")
        for ax in axes:
            ax.legend(fontsize=8, loc="best")
            ax.grid(True, alpha=0.3)
        title = f"step {100 * self.step_height:.1f} cm: {self.outcome}"
        if self.climb_time is not None:
            title += f" in {self.climb_time:.2f} s"
        if math.isfinite(self.required_friction):
            title += f", needs mu >= {self.required_friction:.2f}"
        axes[0].set_title(title)
        return fig


# ---------------------------------------------------------------------- the model
class _PlanarModel:
    """Equations of motion, contact forces and impacts of the planar robot for one step."""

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
        return _HALF_PI if phase == "floor" else self.eps0 + theta - self.theta_touch

    def centre(self, theta: float, phase: str) -> np.ndarray:
        if phase == "floor":
            return np.array([self.centre_x0 + self.R * theta, self.R])
        e = self.eps(theta, phase)
        return np.array([-self.R * math.cos(e), self.h + self.R * math.sin(e)])

    # ------------------------------------------------------------ references
    def pendulum_reference(self, t: float) -> tuple[float, float, float]:
        g0, g1, T = self.gamma0, self.s.pendulum_angle, self.s.pendulum_ramp_time
        if T == 0.0:
            return g1, 0.0, 0.0
        s, ds, dds = _smoothstep(t / T)
        return g0 + (g1 - g0) * s, (g1 - g0) * ds / T, (g1 - g0) * dds / T**2

    def gimbal_reference(self, t: float) -> tuple[float, float, float]:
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
        se, ce = math.sin(self.eps0), math.cos(self.eps0)
        return np.array([[1.0, 0.0, -self.R * se, 0.0, 0.0], [0.0, 1.0, -self.R * ce, 0.0, 0.0]])


# ---------------------------------------------------------------------- simulation
def simulate_step_climb(params: RobotParams, setup: StepClimbSetup, *, samples_per_second: float = 400.0) -> StepClimbResult:
    """Simulate the planar robot at a step: rolling, touching the edge, pivoting, climbing or not.

    Parameters
    ----------
    params : RobotParams
        The robot; ``shell_inertia[1]``, ``pendulum_inertia[1]``, the masses, ``pendulum_offset``,
        ``gravity``, ``drive_damping`` and ``rolling_damping`` enter the planar model.
    setup : StepClimbSetup
        Step height, actuators and initial state.
    samples_per_second : float
        Density of the recorded samples [1/s] (the integrator's own steps are adaptive).

    Returns
    -------
    StepClimbResult

    Examples
    --------
    >>> from spherectl import preset
    >>> from spherectl.mobility import max_step_from_rest
    >>> p = preset("prototype")
    >>> h = 0.95 * max_step_from_rest(p.com_displacement, p.shell_radius)
    >>> simulate_step_climb(p, StepClimbSetup(step_height=h)).outcome
    'climbed'
    """
    if not samples_per_second > 0.0:
        raise ParameterError(f"samples_per_second = {samples_per_second!r} must be > 0")
    model = _PlanarModel(params, setup)
    gimbal0 = setup.gimbal_start if setup.cmg is not None else 0.0
    y = np.array([0.0, model.gamma0, gimbal0, setup.start_speed, setup.start_pendulum_rate,
                  setup.start_gimbal_rate if setup.cmg is not None else 0.0])
    phase = "floor" if setup.start_gap > 0.0 else "double"
    t, t_end = 0.0, setup.duration
    events: list[tuple[float, str]] = []
    pieces = []
    outcome, climb_time, liftoff_time = "no_climb", None, None
    max_ratio, max_ratio_time = -math.inf, math.nan
    for _ in range(200):
        phase = _settle_phase(model, t, y, phase, events)
        if phase == "edge" and liftoff_time is None:
            liftoff_time = t
        if phase == "edge":
            start_violation = _contact_violation(model, t, y)
            if start_violation is not None:
                events.append((t, start_violation))
                outcome = start_violation
                pieces.append((phase, t, t, lambda tt, y0=y.copy(): y0))
                break
        ev, names = _events(model, phase)
        sol = solve_ivp(lambda tt, yy: _rhs(model, tt, yy, phase), (t, t_end), y, method="DOP853",
                        rtol=setup.rtol, atol=setup.rtol * 1e-2, events=ev, dense_output=True)
        if sol.status == -1:
            raise SimulationError(f"step climb integration failed at t = {sol.t[-1]:.4g} s in phase {phase!r}: {sol.message}")
        t_stop = float(sol.t[-1])
        pieces.append((phase, t, t_stop, sol.sol))
        if phase == "edge":
            ratio, at = _max_friction_ratio(model, sol.sol, t, t_stop)
            if ratio > max_ratio:
                max_ratio, max_ratio_time = ratio, at
        hit = [(sol.t_events[i][0], names[i], sol.y_events[i][0]) for i in range(len(names)) if len(sol.t_events[i])]
        if not hit:
            break
        t, kind, y = min(hit, key=lambda item: item[0])
        t, y = float(t), np.array(y, dtype=float)
        events.append((t, kind))
        if kind in ("climbed", "lost_contact", "slipped"):
            outcome = kind
            climb_time = t if kind == "climbed" else None
            break
        if kind == "touch":
            model.theta_touch = y[0]
            y = _touch(model, y, events, t)
            phase = "edge" if y[3] > 0.0 else "double"
        elif kind == "fell_back":
            y = _land(model, y)
            phase = "double"
        elif kind == "liftoff":
            phase = "edge"
        elif kind == "roll_back":
            phase = "floor"
            model.centre_x0 = model.touch_x - model.R * (y[0])
            model.theta_touch = y[0]
    else:
        raise SimulationError("step climb: more than 200 contact changes (the contact chatters); shorten duration")
    return _assemble(model, pieces, events, outcome, climb_time, liftoff_time, max_ratio, max_ratio_time,
                     samples_per_second)


def max_climbable_step(params: RobotParams, setup: StepClimbSetup, *, low: float, high: float,
                       tolerance: float = 1e-4) -> float:
    """The tallest step the manoeuvre *setup* climbs, by bisection on the outcome [m].

    Parameters
    ----------
    params : RobotParams
        The robot.
    setup : StepClimbSetup
        The manoeuvre; its ``step_height`` is replaced.
    low, high : float
        [m], a height it climbs and one it does not (checked), ``0 < low < high < shell_radius``.
    tolerance : float
        [m], ``> 0``, width of the final bracket.

    Returns
    -------
    float
        The largest climbed height of the final bracket [m].
    """
    if not tolerance > 0.0:
        raise ParameterError(f"tolerance = {tolerance!r} m must be > 0")
    if not 0.0 < low < high < params.shell_radius:
        raise ParameterError(f"low = {low!r}, high = {high!r} must satisfy 0 < low < high < shell_radius = {params.shell_radius!r} m")
    climbs = lambda hh: simulate_step_climb(params, setup.replace(step_height=hh), samples_per_second=20.0).climbed
    if not climbs(low):
        raise ParameterError(f"low = {low!r} m: the manoeuvre does not climb it; give a lower bracket")
    if climbs(high):
        raise ParameterError(f"high = {high!r} m: the manoeuvre climbs it; give a higher bracket")
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if climbs(mid) else (low, mid)
    return low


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


# ---------------------------------------------------------------------- helpers
def _rhs(model: _PlanarModel, t: float, y: np.ndarray, phase: str) -> np.ndarray:
    acc = model.solve(t, y, phase, lock=(phase == "double"))["acc"]
    return np.concatenate([y[3:], acc])


def _hold_edge(model, t, y):
    """Generalized force the floor must give to keep the shell still on floor + edge (>= 0: pushes)."""
    return model.solve(t, y, "double", lock=True)["hold"]


def _hold_floor(model, t, y):
    """Generalized force the edge must give to keep the shell still, in floor kinematics (<= 0: pushes)."""
    return model.solve(t, y, "floor", lock=True)["hold"]


def _settle_phase(model, t, y, phase, events):
    """In double contact, leave at once if a contact would have to pull."""
    if phase != "double":
        return phase
    scale = model.M * model.g * model.R
    if _hold_edge(model, t, y) < -1e-12 * scale:
        events.append((t, "liftoff"))
        return "edge"
    if _hold_floor(model, t, y) > 1e-12 * scale:
        events.append((t, "roll_back"))
        model.centre_x0 = model.touch_x - model.R * y[0]
        model.theta_touch = y[0]
        return "floor"
    return phase


def _events(model: _PlanarModel, phase: str):
    names, funcs = [], []

    def add(name, func, direction):
        func.terminal, func.direction = True, direction
        names.append(name)
        funcs.append(func)

    if phase == "floor":
        add("touch", lambda t, y: model.centre(y[0], "floor")[0] - model.touch_x, 1.0)
    elif phase == "double":
        add("liftoff", lambda t, y: _hold_edge(model, t, y), -1.0)
        add("roll_back", lambda t, y: _hold_floor(model, t, y), 1.0)
    else:
        add("climbed", lambda t, y: model.eps(y[0], "edge") - _HALF_PI, 1.0)
        add("fell_back", lambda t, y: model.eps(y[0], "edge") - model.eps0, -1.0)

        def normal(t, y):
            return model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")[0]

        add("lost_contact", normal, -1.0)
        mu = model.s.friction
        if mu is not None:
            def slip_forward(t, y):
                n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
                return mu * n - f

            def slip_backward(t, y):
                n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
                return mu * n + f

            add("slipped", slip_forward, -1.0)
            add("slipped", slip_backward, -1.0)
    return funcs, names


def _contact_violation(model, t, y):
    """``"lost_contact"`` or ``"slipped"`` if the edge contact is already violated at (t, y), else None."""
    n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
    if n < 0.0:
        return "lost_contact"
    if model.s.friction is not None and abs(f) > model.s.friction * n:
        return "slipped"
    return None


def _touch(model, y, events, t):
    """Plastic impact at the edge from floor rolling; returns the state after it."""
    v_after, impulse = model.impact(y, model.edge_rows())
    y = y.copy()
    y[3:] = v_after[2:]
    if y[3] <= 0.0:
        return _land(model, y)
    normal = np.array([-math.cos(model.eps0), math.sin(model.eps0)])
    if impulse @ normal < 0.0:
        raise SimulationError(f"edge impact at t = {t:.4g} s needs a pulling impulse; the approach is not forward")
    return y


def _land(model, y):
    """Plastic impact onto floor and edge together: the shell stops; the joints keep their momenta."""
    rows = np.eye(5)[:3]
    v = np.concatenate([model.R * y[3] * np.array([math.sin(model.eps(y[0], "edge")), math.cos(model.eps(y[0], "edge"))]), y[3:]])
    m = model.full_mass(y)
    minv_at = np.linalg.solve(m, rows.T)
    impulse = -np.linalg.solve(rows @ minv_at, rows @ v)
    y = y.copy()
    y[3:] = (v + minv_at @ impulse)[2:]
    y[3] = 0.0
    return y


def _ratio(model, sol, t):
    y = sol(t)
    n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
    return abs(f) / n if n > 0.0 else math.inf


def _max_friction_ratio(model, sol, t0, t1):
    if t1 <= t0:
        return -math.inf, math.nan
    grid = np.linspace(t0, t1, 801)
    values = np.array([_ratio(model, sol, tt) for tt in grid])
    i = int(np.argmax(values))
    if not math.isfinite(values[i]):
        return values[i], grid[i]
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    if hi > lo:
        res = minimize_scalar(lambda tt: -_ratio(model, sol, tt), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10})
        if -res.fun > values[i]:
            return float(-res.fun), float(res.x)
    return float(values[i]), float(grid[i])


def _assemble(model, pieces, events, outcome, climb_time, liftoff_time, max_ratio, max_ratio_time, rate):
    rows = []
    for phase, t0, t1, sol in pieces:
        n = max(int(math.ceil((t1 - t0) * rate)), 2)
        for tt in np.linspace(t0, t1, n):
            y = sol(tt)
            out = model.solve(tt, y, phase, lock=(phase == "double"))
            if phase == "double":
                nf, ff = math.nan, math.nan
            else:
                nf, ff = model.contact_force(y, out["acc"], phase)
            alpha_dot = y[4] - y[3]
            power = (out["drive_torque"] * alpha_dot + 2.0 * out["gimbal_torque"] * y[5]
                     - model.f1 * alpha_dot**2 - model.f3 * (model.R * y[3]) ** 2)
            rows.append((tt, phase, y, model.centre(y[0], phase), out["eps"], nf, ff, out["drive_torque"],
                         out["gimbal_torque"], model.energy(y, phase), power))
    time = np.array([r[0] for r in rows])
    phases = np.array([r[1] for r in rows])
    normal = np.array([r[5] for r in rows])
    edge = phases == "edge"
    drive = np.array([r[7] for r in rows])
    gimbal = np.array([r[8] for r in rows])
    return StepClimbResult(
        outcome=outcome, step_height=model.h, climb_time=climb_time, liftoff_time=liftoff_time,
        required_friction=max_ratio if math.isfinite(max_ratio) else math.nan,
        required_friction_time=max_ratio_time,
        min_normal_force=float(np.nanmin(normal[edge])) if edge.any() else math.nan,
        peak_drive_torque=float(np.max(np.abs(drive))), peak_gimbal_torque=float(np.max(np.abs(gimbal))),
        events=list(events), time=time, phase=phases, state=np.array([r[2] for r in rows]),
        centre=np.array([r[3] for r in rows]), contact_angle=np.array([r[4] for r in rows]),
        normal_force=normal, friction_force=np.array([r[6] for r in rows]), drive_torque=drive,
        gimbal_torque=gimbal, energy=np.array([r[9] for r in rows]), input_power=np.array([r[10] for r in rows]),
        params=model.p, setup=model.s,
    )


def _smoothstep(u: float) -> tuple[float, float, float]:
    """Quintic smoothstep and its first two derivatives in u (clamped outside [0, 1])."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (u**3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def _json_number(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

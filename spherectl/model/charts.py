"""Coordinate charts: how a state vector describes the robot (DESIGN.md section 3).

Each chart names its coordinates ``q`` and speeds ``u``, gives the shell attitude, the centre,
the joint angles and the kinematic map ``qdot(q, u)`` as CasADi expressions, and converts a
:class:`PhysicalState` into its own state vector. The physics itself is in
:mod:`spherectl.model.physics`; every chart feeds the same physics.

``simulation``
    Position, unit quaternion (scalar first) of the shell, drive and tilt angles; speeds are the
    shell's angular velocity in the shell frame and the joint rates. No singular configuration.
    The quaternion rate carries a term ``k (1 - |q|^2) q`` (``k`` = 1 /s) that pulls its norm
    back to one; the attitude uses the normalised quaternion, so the term never changes physics.
``analysis``
    Position, heading ``psi`` about Z, lean ``phi`` about the once-turned x axis, spin ``theta``
    about the axle, pendulum absolute pitch ``gamma = theta + alpha``, tilt ``beta``:
    ``R_S = Rz(psi) Rx(phi) Ry(theta)``. Speeds are the shell's angular velocity in the
    non-spinning axle frame ``A = Rz(psi) Rx(phi)``, i.e. ``(lean rate, axle rate, normal
    rate) = (phi_dot, theta_dot + psi_dot sin(phi), psi_dot cos(phi))``, and the pendulum pitch
    and tilt rates. Position, heading and (for an axisymmetric shell) spin are cyclic. Singular
    only with the axle vertical (``phi = +-90 deg``).
``thesis``
    Appendix B exactly: ``q = (psi, theta, phi, x, y, alpha, beta)`` with
    ``R_S = Rz(psi) Ry(theta) Rx(phi)`` and the state ``(q, qdot)``; the rolling constraint is
    kept as two equations with multipliers. Singular at ``theta = +-90 deg`` (erratum 5).

``stand``
    The shell held fixed in a stand (issue 15): its attitude is the identity (axle along the world
    y axis, horizontal), its centre at height ``r``; only the pendulum's joints move,
    ``q = (drive_angle, tilt)``, ``u = (drive_rate, tilt_rate)`` (each only if its joint is free).
    No rolling constraint and no rolling or spin damping act (the shell does not move). The
    pendulum-alone experiment of thesis 5.3.1 and of RoboBall's stand log.

A locked joint (DESIGN.md section 4) removes its angle and rate from the state: the angle is the
constant ``<joint>_lock_angle``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .physics import SymbolicParams
from .rotations import (
    np_euler_zxy,
    np_euler_zyx,
    np_matrix_to_quat,
    np_rot_x,
    np_rot_y,
    np_rot_z,
    quat_multiply,
    quat_to_matrix,
    rot_x,
    rot_y,
    rot_z,
)

__all__ = ["Variable", "PhysicalState", "ChartSymbols", "CHARTS", "QUATERNION_NORM_GAIN"]

QUATERNION_NORM_GAIN = 1.0
"""Gain ``k`` [1/s] of the quaternion-norm correction in the simulation chart."""


@dataclass(frozen=True)
class Variable:
    """One entry of a state, input or constant vector: name, unit and meaning."""

    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class PhysicalState:
    """A chart-free description of the robot's state (world frame, SI units).

    ``centre`` is the shell centre's ground position ``(X, Y)`` [m]; ``shell_rotation`` maps
    shell-frame to world components; ``shell_omega`` is the shell's angular velocity in world
    components [rad/s]; the joint angles [rad] and rates [rad/s] are relative (alpha about the
    shell's y axis, beta about the pendulum's x axis). The centre velocity follows from the
    rolling constraint and is not part of the state. For a model with the CMG pair,
    ``gimbal_angle`` [rad], ``gimbal_rate`` [rad/s] and the rotors' absolute spin rates
    ``flywheel_spin`` [rad/s] (counter-rotating: ``(W, -W)``) complete the state.
    """

    centre: np.ndarray
    shell_rotation: np.ndarray
    shell_omega: np.ndarray
    alpha: float
    beta: float
    alpha_dot: float
    beta_dot: float
    gimbal_angle: float = 0.0
    gimbal_rate: float = 0.0
    flywheel_spin: tuple[float, float] = (0.0, 0.0)


@dataclass
class ChartSymbols:
    """What a chart hands to the derivation (see the module docstring)."""

    q: ca.SX
    u: ca.SX
    qdot: ca.SX
    shell_rotation: ca.SX
    centre: ca.SX
    alpha: ca.SX
    beta: ca.SX
    coordinates: list[Variable] = field(default_factory=list)
    speeds: list[Variable] = field(default_factory=list)


def _joint(free: bool, coordinate: Variable, speed: Variable, lock):
    """Symbols for a joint: ``(angle, rate, [coordinate], [speed])``; a locked joint's angle is
    the constant *lock* and its rate is zero."""
    if free:
        angle = ca.SX.sym(coordinate.name)
        rate = ca.SX.sym(speed.name)
        return angle, rate, [coordinate], [speed]
    return lock, ca.SX(0), [], []


_X = Variable("x", "m", "world X position of the shell centre")
_Y = Variable("y", "m", "world Y position of the shell centre")
_ALPHA = Variable("drive_angle", "rad", "drive joint angle alpha of the pendulum relative to the shell, about the axle")
_ALPHA_DOT = Variable("drive_rate", "rad/s", "drive joint rate alpha-dot")
_BETA = Variable("tilt", "rad", "tilt joint angle beta of the pendulum about its own x axis (steering)")
_BETA_DOT = Variable("tilt_rate", "rad/s", "tilt joint rate beta-dot")


# ====================================================================== simulation chart
def _simulation_symbols(P: SymbolicParams, drive_free, tilt_free, drive_lock, tilt_lock) -> ChartSymbols:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    quat = ca.SX.sym("quat", 4)
    omega_b = ca.SX.sym("omega_b", 3)
    alpha, alpha_dot, qa, ua = _joint(drive_free, _ALPHA, _ALPHA_DOT, drive_lock)
    beta, beta_dot, qb, ub = _joint(tilt_free, _BETA, _BETA_DOT, tilt_lock)
    rot = quat_to_matrix(quat)
    omega_w = rot @ omega_b
    v_c = P.r * ca.cross(omega_w, ca.vertcat(0, 0, 1))
    norm2 = ca.sumsqr(quat)
    quat_dot = 0.5 * quat_multiply(quat, ca.vertcat(0, omega_b)) + QUATERNION_NORM_GAIN * (1 - norm2) * quat
    joint_q = [s for s, free in ((alpha, drive_free), (beta, tilt_free)) if free]
    joint_u = [s for s, free in ((alpha_dot, drive_free), (beta_dot, tilt_free)) if free]
    q = ca.vertcat(x, y, quat, *joint_q)
    u = ca.vertcat(omega_b, *joint_u)
    qdot = ca.vertcat(v_c[0], v_c[1], quat_dot, *joint_u)
    coords = [_X, _Y] + [
        Variable(f"quat_{c}", "1", f"shell attitude quaternion, component {c} (scalar first, Hamilton)")
        for c in "wxyz"
    ] + qa + qb
    speeds = [
        Variable("omega_x", "rad/s", "shell angular velocity, shell-frame x component"),
        Variable("omega_y", "rad/s", "shell angular velocity, shell-frame y component (about the axle)"),
        Variable("omega_z", "rad/s", "shell angular velocity, shell-frame z component"),
    ] + ua + ub
    return ChartSymbols(q, u, qdot, rot, ca.vertcat(x, y, P.r), alpha, beta, coords, speeds)


def _simulation_from_physical(s: PhysicalState, drive_free, tilt_free) -> np.ndarray:
    quat = np_matrix_to_quat(s.shell_rotation)
    omega_b = s.shell_rotation.T @ np.asarray(s.shell_omega, dtype=float)
    q = [*s.centre, *quat] + ([s.alpha] if drive_free else []) + ([s.beta] if tilt_free else [])
    u = [*omega_b] + ([s.alpha_dot] if drive_free else []) + ([s.beta_dot] if tilt_free else [])
    return np.array(q + u, dtype=float)


# ====================================================================== analysis chart
def _analysis_symbols(P: SymbolicParams, drive_free, tilt_free, drive_lock, tilt_lock) -> ChartSymbols:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    psi, phi, theta = ca.SX.sym("heading"), ca.SX.sym("lean"), ca.SX.sym("spin")
    w = ca.SX.sym("omega_a", 3)
    gamma_var = Variable("pendulum_pitch", "rad", "pendulum absolute pitch gamma = spin + drive angle, about the axle")
    gamma_rate_var = Variable("pendulum_pitch_rate", "rad/s", "pendulum absolute pitch rate gamma-dot")
    gamma, gamma_dot, qg, ug = _joint(drive_free, gamma_var, gamma_rate_var, None)
    beta, beta_dot, qb, ub = _joint(tilt_free, _BETA, _BETA_DOT, tilt_lock)
    frame_a = rot_z(psi) @ rot_x(phi)
    rot = frame_a @ rot_y(theta)
    phi_dot = w[0]
    psi_dot = w[2] / ca.cos(phi)
    theta_dot = w[1] - w[2] * ca.tan(phi)
    v_c = P.r * ca.cross(frame_a @ w, ca.vertcat(0, 0, 1))
    alpha = gamma - theta if drive_free else drive_lock
    joint_q = ([gamma] if drive_free else []) + ([beta] if tilt_free else [])
    joint_u = ([gamma_dot] if drive_free else []) + ([beta_dot] if tilt_free else [])
    q = ca.vertcat(x, y, psi, phi, theta, *joint_q)
    u = ca.vertcat(w, *joint_u)
    qdot = ca.vertcat(v_c[0], v_c[1], psi_dot, phi_dot, theta_dot, *joint_u)
    coords = [
        _X,
        _Y,
        Variable("heading", "rad", "heading psi: rotation of the axle frame about the world Z axis"),
        Variable("lean", "rad", "lean phi of the axle about the once-turned x axis (positive: axle tip up, +Y side)"),
        Variable("spin", "rad", "spin theta of the shell about its axle"),
    ] + qg + qb
    speeds = [
        Variable("lean_rate", "rad/s", "shell angular velocity along the axle frame's x axis (= lean rate)"),
        Variable("axle_rate", "rad/s", "shell angular velocity along the axle (forward speed = r * axle_rate when upright)"),
        Variable("normal_rate", "rad/s", "shell angular velocity along the axle frame's z axis (= heading rate * cos(lean))"),
    ] + ug + ub
    return ChartSymbols(q, u, qdot, rot, ca.vertcat(x, y, P.r), alpha, beta, coords, speeds)


def _analysis_from_physical(s: PhysicalState, drive_free, tilt_free) -> np.ndarray:
    psi, phi, theta = np_euler_zxy(s.shell_rotation)
    frame_a = np_rot_z(psi) @ np_rot_x(phi)
    w = frame_a.T @ np.asarray(s.shell_omega, dtype=float)
    theta_dot = w[1] - w[2] * np.tan(phi)
    q = [*s.centre, psi, phi, theta]
    u = [*w]
    if drive_free:
        q.append(theta + s.alpha)
        u.append(theta_dot + s.alpha_dot)
    if tilt_free:
        q.append(s.beta)
        u.append(s.beta_dot)
    return np.array(q + u, dtype=float)


# ====================================================================== thesis chart
def _thesis_symbols(P: SymbolicParams, drive_free, tilt_free, drive_lock, tilt_lock) -> ChartSymbols:
    psi, theta, phi = ca.SX.sym("psi"), ca.SX.sym("theta"), ca.SX.sym("phi")
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    alpha, _, qa, _ = _joint(drive_free, _ALPHA, _ALPHA_DOT, drive_lock)
    beta, _, qb, _ = _joint(tilt_free, _BETA, _BETA_DOT, tilt_lock)
    joint_q = ([alpha] if drive_free else []) + ([beta] if tilt_free else [])
    q = ca.vertcat(psi, theta, phi, x, y, *joint_q)
    qd = ca.vertcat(*[ca.SX.sym(f"d_{q[i].name()}") for i in range(q.numel())])
    rot = rot_z(psi) @ rot_y(theta) @ rot_x(phi)
    coords = [
        Variable("psi", "rad", "ZYX Euler angle about Z (thesis q1)"),
        Variable("theta", "rad", "ZYX Euler angle about y' (thesis q2; the axle spin near upright)"),
        Variable("phi", "rad", "ZYX Euler angle about x'' (thesis q3)"),
        _X,
        _Y,
    ] + qa + qb
    speeds = [Variable(f"{v.name}_dot", v.unit + "/s", f"time derivative of {v.name}") for v in coords]
    return ChartSymbols(q, qd, qd, rot, ca.vertcat(x, y, P.r), alpha, beta, coords, speeds)


def _thesis_from_physical(s: PhysicalState, drive_free, tilt_free, radius: float) -> np.ndarray:
    psi, theta, phi = np_euler_zyx(s.shell_rotation)
    omega = np.asarray(s.shell_omega, dtype=float)
    axes = np.column_stack([[0.0, 0.0, 1.0], np_rot_z(psi)[:, 1], (np_rot_z(psi) @ np_rot_y(theta))[:, 0]])
    psi_dot, theta_dot, phi_dot = np.linalg.solve(axes, omega)
    v = radius * np.cross(omega, [0.0, 0.0, 1.0])
    q = [psi, theta, phi, *s.centre]
    qd = [psi_dot, theta_dot, phi_dot, v[0], v[1]]
    if drive_free:
        q.append(s.alpha)
        qd.append(s.alpha_dot)
    if tilt_free:
        q.append(s.beta)
        qd.append(s.beta_dot)
    return np.array(q + qd, dtype=float)


# ====================================================================== stand chart
def _stand_symbols(P: SymbolicParams, drive_free, tilt_free, drive_lock, tilt_lock) -> ChartSymbols:
    alpha, alpha_dot, qa, ua = _joint(drive_free, _ALPHA, _ALPHA_DOT, drive_lock)
    beta, beta_dot, qb, ub = _joint(tilt_free, _BETA, _BETA_DOT, tilt_lock)
    joint_q = [s for s, free in ((alpha, drive_free), (beta, tilt_free)) if free]
    joint_u = [s for s, free in ((alpha_dot, drive_free), (beta_dot, tilt_free)) if free]
    q = ca.vertcat(*joint_q) if joint_q else ca.SX(0, 1)
    u = ca.vertcat(*joint_u) if joint_u else ca.SX(0, 1)
    return ChartSymbols(q, u, u, ca.SX.eye(3), ca.vertcat(0, 0, P.r), alpha, beta, qa + qb, ua + ub)


def _stand_from_physical(s: PhysicalState, drive_free, tilt_free) -> np.ndarray:
    q = ([s.alpha] if drive_free else []) + ([s.beta] if tilt_free else [])
    u = ([s.alpha_dot] if drive_free else []) + ([s.beta_dot] if tilt_free else [])
    return np.array(q + u, dtype=float)


@dataclass(frozen=True)
class _Chart:
    name: str
    method: str  # "kane" or "lagrange"
    symbols: object
    from_physical: object
    needs_radius: bool = False


CHARTS: dict[str, _Chart] = {
    "simulation": _Chart("simulation", "kane", _simulation_symbols, _simulation_from_physical),
    "analysis": _Chart("analysis", "kane", _analysis_symbols, _analysis_from_physical),
    "thesis": _Chart("thesis", "lagrange", _thesis_symbols, _thesis_from_physical, needs_radius=True),
    "stand": _Chart("stand", "kane", _stand_symbols, _stand_from_physical),
}

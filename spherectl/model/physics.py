"""The one statement of the physics (DESIGN.md section 1), shared by every chart.

Two rigid bodies on flat, horizontal ground, world frame O with Z up:

* the **shell**: mass ``Ms``, centre of mass at its centre ``c`` (height ``r``), principal
  inertias ``Is`` in the shell frame S whose y axis is the drive shaft;
* the **pendulum**: joined at the shell centre by a drive joint (angle ``alpha`` about the shell
  y axis) followed by a tilt joint (angle ``beta`` about the resulting x axis), so its attitude is
  ``R_P = R_S Ry(alpha) Rx(beta)``; its centre of mass lies at ``c + R_P (0, 0, -d)``; principal
  inertias ``Ip`` about that centre of mass in the pendulum frame P.

A chart supplies the attitude ``R_S(q)``, the centre ``c(q)``, the joint angles ``alpha(q)``,
``beta(q)`` and the kinematic map ``qdot(q, u)``. Everything else is derived here *by
differentiation along the motion*, not typed in: angular velocities from
``skew(w) = Rdot R^T``, point velocities from ``pdot = dp/dq qdot``. Hence no chart can carry
its own, possibly wrong, velocity formula into the energy.

Loads (thesis 4.2.4, corrected as DESIGN.md section 2 says), each entered through its virtual
power, so that its generalized force on speed ``u_r`` is ``F . dv/du_r`` or ``M . dw/du_r``:

==============  ==================================================  ===========================
load            force / torque                                      acts on (velocity)
==============  ==================================================  ===========================
gravity         ``m g_vec`` on each centre of mass (``-g e_Z`` flat) ``v_c``, ``v_P``
drive motor     ``(M1 - f1 alpha_dot) e_yS`` on P, minus it on S     ``w_P - w_S``
tilt motor      ``(M2 - f2 beta_dot) e_xP`` on P, minus it on S      ``w_P - w_S``
rolling         ``-f3 v_c`` at the shell centre                      ``v_c``
spin            ``-f4 (w_S . e_Z) e_Z`` on the shell                 ``w_S``
==============  ==================================================  ===========================

The contact force does no work (the contact point has zero velocity) and never appears.
Energy: ``T = 1/2 Ms |v_c|^2 + 1/2 w_S.J_S w_S + 1/2 Mp |v_P|^2 + 1/2 w_P.J_P w_P`` with the
world-frame inertia tensors ``J = R I R^T``; ``V = g (Ms c_Z + Mp p_Z)`` (heights above the
ground).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .params import PARAM_NAMES
from .rotations import rot_x, rot_y, vee

__all__ = ["joint_friction", "tilt_stop_penetrations", "SymbolicParams", "Kinematics", "derive_kinematics", "gravity_vector", "time_derivative", "E_Z"]

E_Z = ca.DM([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SymbolicParams:
    """The robot parameters as CasADi symbols: one SX vector ``p`` in :data:`PARAM_NAMES` order whose
    elements are scalar symbols *named* after the parameters, so that every Function built on it
    shows the names (``model.dynamics.sx_in("p")`` prints ``[shell_mass, shell_radius, ...]``).
    The names change no generated C (symbols are addressed by position), hence no compiled cache."""

    p: ca.SX

    @classmethod
    def create(cls) -> "SymbolicParams":
        return cls(ca.vertcat(*[ca.SX.sym(name) for name in PARAM_NAMES]))

    ms = property(lambda self: self.p[0], doc="shell mass Ms [kg]")
    r = property(lambda self: self.p[1], doc="shell radius r [m]")
    shell_inertia = property(lambda self: self.p[2:5], doc="shell principal inertias [kg m^2], shell frame")
    mp = property(lambda self: self.p[5], doc="pendulum mass Mp [kg]")
    d = property(lambda self: self.p[6], doc="pendulum offset d [m]")
    pendulum_inertia = property(lambda self: self.p[7:10], doc="pendulum principal inertias [kg m^2], pendulum frame")
    g = property(lambda self: self.p[10], doc="gravity g [m/s^2]")
    f1 = property(lambda self: self.p[11], doc="drive damping f1 [N m s]")
    f2 = property(lambda self: self.p[12], doc="tilt damping f2 [N m s]")
    f3 = property(lambda self: self.p[13], doc="rolling damping f3 [N s/m]")
    f4 = property(lambda self: self.p[14], doc="spin damping f4 [N m s]")
    mh = property(lambda self: self.p[15], doc="hub mass [kg]")
    dh = property(lambda self: self.p[16], doc="hub centre-of-mass offset along -z_H [m]")
    hub_inertia = property(lambda self: self.p[17:20], doc="hub principal inertias [kg m^2], hub frame")
    shell_com = property(lambda self: self.p[20:23], doc="shell centre-of-mass offset [m], shell frame")
    drive_coulomb = property(lambda self: self.p[23], doc="drive Coulomb friction [N m]")
    tilt_coulomb = property(lambda self: self.p[24], doc="tilt Coulomb friction [N m]")
    drive_stiction = property(lambda self: self.p[25], doc="drive stiction excess [N m]")
    tilt_stiction = property(lambda self: self.p[26], doc="tilt stiction excess [N m]")
    friction_velocity = property(lambda self: self.p[27], doc="friction regularisation velocity [rad/s]")
    stribeck_velocity = property(lambda self: self.p[28], doc="Stribeck velocity [rad/s]")
    tilt_lower = property(lambda self: self.p[29], doc="tilt lower end stop [rad]")
    tilt_upper = property(lambda self: self.p[30], doc="tilt upper end stop [rad]")
    stop_k = property(lambda self: self.p[31], doc="end-stop stiffness [N m/rad]")
    stop_c = property(lambda self: self.p[32], doc="end-stop Hunt-Crossley damping [N m s/rad^2]")


def joint_friction(rate, viscous, coulomb, stiction, eps, stribeck):
    """Friction torque of a joint on its *rate* (opposing it is the caller's sign):
    ``f v + (Fc + Fs exp(-(v/v_s)^2)) tanh(v/v_eps)``. The ``tanh`` regularises the sign of ``v``
    (it reaches 0.76 of the Coulomb level at ``v = v_eps``, 0.995 at ``3 v_eps``) so the ODE stays
    smooth for the integrator and for exact Jacobians; the Gaussian Stribeck term makes the
    breakaway torque near rest ``Fc + Fs`` (stiction), falling to ``Fc`` above ``v_s``. With
    ``Fc = Fs = 0`` the added term is exactly zero."""
    return viscous * rate + (coulomb + stiction * ca.exp(-(rate / stribeck) ** 2)) * ca.tanh(rate / eps)


def tilt_stop_penetrations(P: "SymbolicParams", beta):
    """``(e_upper, e_lower) >= 0``: how far the tilt is beyond its upper and lower end stops."""
    return ca.fmax(beta - P.tilt_upper, 0), ca.fmax(P.tilt_lower - beta, 0)


@dataclass(frozen=True)
class Kinematics:
    """Positions, attitudes and velocities of both bodies as expressions of ``(q, u)``."""

    shell_rotation: ca.SX
    pendulum_rotation: ca.SX
    centre: ca.SX  # 3-vector, world
    pendulum_com: ca.SX  # 3-vector, world
    centre_velocity: ca.SX
    pendulum_velocity: ca.SX
    shell_omega: ca.SX  # angular velocity, world components
    pendulum_omega: ca.SX
    alpha: ca.SX
    beta: ca.SX
    alpha_dot: ca.SX
    beta_dot: ca.SX
    gravity: ca.SX  # gravitational acceleration vector, ground-frame components
    hub_rotation: ca.SX = None  # hub frame H = S Ry(alpha)
    hub_com: ca.SX = None
    hub_velocity: ca.SX = None
    hub_omega: ca.SX = None
    shell_com: ca.SX = None  # the shell's centre of mass (= centre when shell_com_offset = 0)
    shell_com_velocity: ca.SX = None

    @property
    def contact_point(self) -> ca.SX:
        """Lowest point of the shell (world), where it touches the ground."""
        return self.centre - ca.vertcat(0, 0, self.centre[2])

    def contact_velocity(self, r) -> ca.SX:
        """Velocity of the shell's material point at the contact: zero when rolling without slip."""
        return self.centre_velocity + ca.cross(self.shell_omega, -r * E_Z)

    # -------------------------------------------------------------- energy
    def kinetic_energy(self, P: SymbolicParams, *, thesis_pendulum_inertia: bool = False):
        """Total kinetic energy.

        With ``thesis_pendulum_inertia`` (erratum 1 of DESIGN.md) the pendulum's principal
        inertias weight the *shell-frame* components of its angular velocity, as appendix B does.
        """
        r_s, r_p = self.shell_rotation, self.pendulum_rotation
        w_s_body = r_s.T @ self.shell_omega
        r_weight = r_s if thesis_pendulum_inertia else r_p
        w_p_body = r_weight.T @ self.pendulum_omega
        t_shell = 0.5 * P.ms * ca.dot(self.shell_com_velocity, self.shell_com_velocity)
        t_shell += 0.5 * ca.dot(w_s_body, P.shell_inertia * w_s_body)
        t_pend = 0.5 * P.mp * ca.dot(self.pendulum_velocity, self.pendulum_velocity)
        t_pend += 0.5 * ca.dot(w_p_body, P.pendulum_inertia * w_p_body)
        w_h_body = self.hub_rotation.T @ self.hub_omega
        t_hub = 0.5 * P.mh * ca.dot(self.hub_velocity, self.hub_velocity)
        t_hub += 0.5 * ca.dot(w_h_body, P.hub_inertia * w_h_body)
        return t_shell + t_pend + t_hub

    def potential_energy(self, P: SymbolicParams):
        """Gravitational potential energy ``-(Ms c + Mp p_P) . g`` (on flat ground: the heights
        above the ground times the weights)."""
        return -ca.dot(P.ms * self.shell_com + P.mp * self.pendulum_com, self.gravity) - P.mh * ca.dot(
            self.hub_com, self.gravity)

    def stop_potential(self, P: SymbolicParams):
        """Elastic energy of the tilt end stops, ``k (e_upper^2 + e_lower^2) / 2`` [J]."""
        up, lo = tilt_stop_penetrations(P, self.beta)
        return 0.5 * P.stop_k * (up**2 + lo**2)

    # -------------------------------------------------------------- loads
    def joint_torques(self, P: SymbolicParams, drive_torque, tilt_torque):
        """Net non-conservative torques about the drive and tilt axes: motor torque minus joint
        friction (:func:`joint_friction`) and, on the tilt, the end stops' Hunt-Crossley damping."""
        up, lo = tilt_stop_penetrations(P, self.beta)
        drive = drive_torque - joint_friction(self.alpha_dot, P.f1, P.drive_coulomb, P.drive_stiction,
                                              P.friction_velocity, P.stribeck_velocity)
        tilt = tilt_torque - joint_friction(self.beta_dot, P.f2, P.tilt_coulomb, P.tilt_stiction,
                                            P.friction_velocity, P.stribeck_velocity)
        return drive, tilt - P.stop_c * (up + lo) * self.beta_dot

    def generalized_forces(
        self,
        P: SymbolicParams,
        speeds: ca.SX,
        drive_torque,
        tilt_torque,
        *,
        gravity: bool,
        drive_free: bool,
        tilt_free: bool,
        thesis_spin_damping=None,
    ) -> ca.SX:
        """Generalized active forces on *speeds* from their virtual power.

        ``gravity=False`` leaves gravity out (a Lagrangian method carries it in ``V``). A locked
        joint's torque is a constraint torque and does no work, so it is left out. The optional
        ``thesis_spin_damping`` is a vector that replaces the spin-damping term (erratum 2).
        """
        jac = lambda v: ca.jacobian(v, speeds)  # noqa: E731 - partial velocities
        relative_omega = self.pendulum_omega - self.shell_omega
        tau_drive, tau_tilt = self.joint_torques(P, drive_torque, tilt_torque)
        q_gen = ca.SX.zeros(speeds.numel(), 1)
        if gravity:
            q_gen += jac(self.shell_com_velocity).T @ (P.ms * self.gravity)
            q_gen += jac(self.pendulum_velocity).T @ (P.mp * self.gravity)
            q_gen += jac(self.hub_velocity).T @ (P.mh * self.gravity)
        if drive_free:
            axis = self.shell_rotation[:, 1]
            q_gen += jac(relative_omega).T @ (tau_drive * axis)
        if tilt_free:
            axis = self.pendulum_rotation[:, 0]
            if gravity:  # the end stops' springs are conservative: with gravity, outside V
                up, lo = tilt_stop_penetrations(P, self.beta)
                tau_tilt = tau_tilt - P.stop_k * (up - lo)
            q_gen += jac(relative_omega).T @ (tau_tilt * axis)
        q_gen += jac(self.centre_velocity).T @ (-P.f3 * self.centre_velocity)
        if thesis_spin_damping is None:
            omega_z = self.shell_omega[2]
            q_gen += jac(self.shell_omega).T @ (-P.f4 * omega_z * E_Z)
        else:
            q_gen += thesis_spin_damping
        return q_gen

    def input_power(self, drive_torque, tilt_torque, *, drive_free: bool, tilt_free: bool):
        """Power delivered by the motors [W]."""
        power = 0
        if drive_free:
            power += drive_torque * self.alpha_dot
        if tilt_free:
            power += tilt_torque * self.beta_dot
        return power

    def dissipated_power(self, P: SymbolicParams):
        """Power dissipated by the dampers, the joint friction and the end stops [W] (always >= 0)."""
        omega_z = self.shell_omega[2]
        tau_d, tau_t = self.joint_torques(P, 0, 0)
        return (
            -tau_d * self.alpha_dot
            - tau_t * self.beta_dot
            + P.f3 * ca.dot(self.centre_velocity, self.centre_velocity)
            + P.f4 * omega_z**2
        )


def time_derivative(expr, q, qdot):
    """``d expr / dt = (d expr / dq) qdot`` for an expression of the coordinates *q*."""
    shape = expr.shape
    return ca.reshape(ca.jtimes(ca.vec(expr), q, qdot), shape[0], shape[1])


def gravity_vector(P: SymbolicParams, incline=None):
    """Gravitational acceleration in ground-frame components.

    On flat ground ``(0, 0, -g)``. On a plane inclined by *incline* [rad] the ground frame is
    the plane's: X up the slope, Z normal to the plane, so ``g (-sin(incline), 0,
    -cos(incline))``: a robot rolling towards +X climbs.
    """
    if incline is None:
        return -P.g * E_Z
    return -P.g * ca.vertcat(ca.sin(incline), 0, ca.cos(incline))


def derive_kinematics(P: SymbolicParams, q, qdot, shell_rotation, centre, alpha, beta,
                      gravity=None, shell_com: bool = True) -> Kinematics:
    """Derive the bodies' kinematics from a chart's coordinates (see the module docstring);
    *gravity* is the vector of :func:`gravity_vector` (flat ground by default). With
    ``shell_com=False`` the shell's centre of mass is its centre whatever ``shell_com_offset``
    says (the thesis chart's default, see :class:`~spherectl.model.sphere.ModelSpec`)."""
    hub_rotation = shell_rotation @ rot_y(alpha)
    pendulum_rotation = hub_rotation @ rot_x(beta)
    pendulum_com = centre + pendulum_rotation @ ca.vertcat(0, 0, -P.d)
    hub_com = centre + hub_rotation @ ca.vertcat(0, 0, -P.dh)
    centre_velocity = time_derivative(centre, q, qdot)
    if shell_com:
        shell_com_point = centre + shell_rotation @ P.shell_com
        shell_com_velocity = centre_velocity + time_derivative(shell_rotation @ P.shell_com, q, qdot)
    else:
        shell_com_point, shell_com_velocity = centre, centre_velocity
    omega_s = vee(time_derivative(shell_rotation, q, qdot) @ shell_rotation.T)
    omega_p = vee(time_derivative(pendulum_rotation, q, qdot) @ pendulum_rotation.T)
    return Kinematics(
        shell_rotation=shell_rotation,
        pendulum_rotation=pendulum_rotation,
        centre=centre,
        pendulum_com=pendulum_com,
        centre_velocity=centre_velocity,
        pendulum_velocity=time_derivative(pendulum_com, q, qdot),
        shell_omega=omega_s,
        pendulum_omega=omega_p,
        alpha=alpha,
        beta=beta,
        alpha_dot=time_derivative(ca.SX(alpha), q, qdot),
        beta_dot=time_derivative(ca.SX(beta), q, qdot),
        gravity=-P.g * E_Z if gravity is None else gravity,
        hub_rotation=hub_rotation,
        hub_com=hub_com,
        hub_velocity=time_derivative(hub_com, q, qdot),
        hub_omega=vee(time_derivative(hub_rotation, q, qdot) @ hub_rotation.T),
        shell_com=shell_com_point,
        shell_com_velocity=shell_com_velocity,
    )

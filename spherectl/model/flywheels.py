"""The dual counter-rotating control-moment-gyroscope pair (thesis 3.1.3-3.2) as bodies of the
3D model.

Geometry (pendulum frame P; y is the axle). Two identical flywheel rotors sit at the pendulum's
centre of mass; their mass is part of ``pendulum_mass`` and their position adds nothing else.
Each rides on a gimbal whose axis is the pendulum's z axis; the gimbals are geared to turn in
opposite directions, by ``+delta`` and ``-delta``:

    R_G1 = R_P Rz(+delta),   R_G2 = R_P Rz(-delta),   spin axes s_i = R_Gi e_x.

At ``delta = 0`` both spin axes point along the pendulum's x axis. The rotors are axisymmetric
(spin inertia ``Is`` about ``s_i``, transverse inertia ``It``) and spin freely in their bearings;
their speeds are the *absolute* spin rates ``w_i = omega_Ri . s_i``, so that

    omega_Ri = omega_Gi - (omega_Gi . s_i) s_i + w_i s_i,

with the gimbal frames' angular velocities derived, as everywhere, from ``Rdot R^T``. Counter-
rotation means ``w_2 = -w_1``: the spin momenta ``Is w_1 s_1 + Is w_2 s_2 = 2 Is w_1 sin(delta)
e_yP`` cancel at ``delta = 0`` and grow along the axle as the gimbals turn; the torque on the
carrier is minus its rate, ``-2 L cos(delta) delta_dot`` about the axle (thesis 3.13, with
``L = Is w_1``).

Nothing here is a torque added by hand: the rotors are rigid bodies entered into Kane's
equations like the shell and the pendulum (:class:`spherectl.model.mechanics.Body`), whose inertia
tensor ``R_G diag(Is, It, It) R_G^T`` is the rotor's (axisymmetry makes it independent of the
spin angle, which therefore never appears). The gimbal motor's generalized torque has the virtual
power ``gimbal_torque * delta_dot``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .mechanics import Body
from .physics import time_derivative
from .rotations import rot_z, vee

__all__ = ["RotorPair", "rotor_pair"]


@dataclass(frozen=True)
class RotorPair:
    """Expressions of the two rotors along the motion."""

    gimbal_rotations: tuple[ca.SX, ca.SX]
    rotor_omegas: tuple[ca.SX, ca.SX]
    spin_axes: tuple[ca.SX, ca.SX]
    spin_inertia: ca.SX
    transverse_inertia: ca.SX

    def bodies(self) -> list[Body]:
        """The rotors as massless rigid bodies for Kane's method (their mass is in the pendulum)."""
        inertia = ca.vertcat(self.spin_inertia, self.transverse_inertia, self.transverse_inertia)
        zero = ca.SX.zeros(3, 1)
        return [Body(ca.SX(0), zero, w, r, inertia) for w, r in zip(self.rotor_omegas, self.gimbal_rotations)]

    def angular_momentum(self) -> ca.SX:
        """Net angular momentum of the two rotors about their centres, world components."""
        total = ca.SX.zeros(3, 1)
        for w, r in zip(self.rotor_omegas, self.gimbal_rotations):
            w_body = r.T @ w
            total += r @ ca.vertcat(self.spin_inertia * w_body[0], self.transverse_inertia * w_body[1],
                                    self.transverse_inertia * w_body[2])
        return total

    def kinetic_energy(self) -> ca.SX:
        """Kinetic energy of the two rotors' rotation."""
        inertia = ca.vertcat(self.spin_inertia, self.transverse_inertia, self.transverse_inertia)
        return sum(0.5 * ca.dot(r.T @ w, inertia * (r.T @ w)) for w, r in zip(self.rotor_omegas, self.gimbal_rotations))

    def spin_energy(self) -> ca.SX:
        """Kinetic energy of the rotors' spin alone, ``1/2 Is (w_1^2 + w_2^2)``."""
        return 0.5 * self.spin_inertia * sum(ca.dot(w, s) ** 2 for w, s in zip(self.rotor_omegas, self.spin_axes))


def rotor_pair(q, qdot, pendulum_rotation, delta, spin_rates, spin_inertia, transverse_inertia) -> RotorPair:
    """Build the rotor pair on a pendulum of attitude *pendulum_rotation* with gimbal angle
    *delta* and absolute spin rates ``spin_rates = (w_1, w_2)``; ``q, qdot`` are the model's
    coordinates and their rates (the gimbal angle among them unless it is locked)."""
    rotations = (pendulum_rotation @ rot_z(delta), pendulum_rotation @ rot_z(-delta))
    omegas, axes = [], []
    for rot, w in zip(rotations, spin_rates):
        omega_gimbal = vee(time_derivative(rot, q, qdot) @ rot.T)
        axis = rot[:, 0]
        omegas.append(omega_gimbal - ca.dot(omega_gimbal, axis) * axis + w * axis)
        axes.append(axis)
    return RotorPair(rotations, tuple(omegas), tuple(axes), spin_inertia, transverse_inertia)

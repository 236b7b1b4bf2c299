"""Two first-principles derivations of the equations of motion, written once for any chart.

**Kane's method (virtual power with independent speeds)** is the default. The rolling
constraint ``v_c = r w_S x e_Z`` is built into the kinematic map ``qdot = N(q) u``: the speeds
``u`` (shell angular velocity and joint rates) are independent, the centre velocity is not a
speed at all. With partial velocities ``V_i = dv_i/du`` and ``W_i = dw_i/du`` of each body,
d'Alembert's principle projected on the admissible motions gives

    sum_i [ m_i V_i^T a_i + W_i^T (J_i alpha_i + w_i x J_i w_i) ] = Q(q, u, tau)

with ``a_i = V_i udot + (dv_i/dq) qdot`` and ``alpha_i = W_i udot + (dw_i/dq) qdot``: a
linear system ``M(q) udot = Q - bias(q, u)`` for the accelerations, with no multipliers, no
algebraic equations and no drift off the constraint. It is chosen for the simulation and
analysis charts because it yields an ODE whose state is minimal and whose only singularities
are those of the chart itself.

**Lagrange's equations with multipliers** (thesis 4.2) are used for the thesis chart, as the
thesis did, and so also serve as an independent check of Kane's method:

    d/dt dL/dqdot - dL/dq = Q + A^T lambda,   A(q) qdot = 0,

the constraint differentiated once (``A qddot + Adot qdot = 0``) and the saddle-point system
solved for ``(qddot, lambda)`` together.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["Body", "kane_equations", "lagrange_equations", "ldl_solve"]


@dataclass(frozen=True)
class Body:
    """A rigid body for Kane's method, as expressions of ``(q, u)``: mass, centre-of-mass
    velocity and angular velocity (world components), attitude ``R`` (body to world) and the
    principal inertias about the centre of mass (body frame, a 3-vector)."""

    mass: ca.SX
    velocity: ca.SX
    omega: ca.SX
    rotation: ca.SX
    principal_inertia: ca.SX


def kane_equations(q, u, qdot, bodies, generalized_forces):
    """Return ``(M, rhs)`` with ``M(q) udot = rhs(q, u)``.

    Parameters
    ----------
    q, u : casadi.SX
        Coordinates and independent speeds.
    qdot : casadi.SX
        The kinematic map ``qdot(q, u)``.
    bodies : sequence of Body
    generalized_forces : casadi.SX
        Generalized active forces on ``u`` (from :meth:`Kinematics.generalized_forces`).
    """
    n = u.numel()
    mass_matrix = ca.SX.zeros(n, n)
    bias = ca.SX.zeros(n, 1)
    for body in bodies:
        v_partial = ca.jacobian(body.velocity, u)
        a_rest = ca.jtimes(body.velocity, q, qdot)
        mass_matrix += body.mass * v_partial.T @ v_partial
        bias += body.mass * v_partial.T @ a_rest
        # Rotational terms in the body frame, where the inertia is diagonal:
        # W^T (J alpha + w x J w) = (R^T W)^T (I R^T alpha + w_b x I w_b), J = R I R^T.
        rot_t = body.rotation.T
        w_partial = rot_t @ ca.jacobian(body.omega, u)
        alpha_rest = rot_t @ ca.jtimes(body.omega, q, qdot)
        w_body = rot_t @ body.omega
        inertia = body.principal_inertia
        mass_matrix += w_partial.T @ (inertia * w_partial)  # inertia broadcasts over the columns
        bias += w_partial.T @ (inertia * alpha_rest + ca.cross(w_body, inertia * w_body))
    return mass_matrix, generalized_forces - bias


def lagrange_equations(q, qd, lagrangian, generalized_forces, constraint):
    """Return ``(K, rhs)`` with ``K [qddot; lambda] = rhs``: Lagrange's equations with
    multipliers for the velocity constraint ``constraint(q, qd) = A(q) qd = 0``."""
    dl_dqd = ca.gradient(lagrangian, qd)
    mass_matrix = ca.jacobian(dl_dqd, qd)
    coupling = ca.jacobian(dl_dqd, q) @ qd
    b = generalized_forces + ca.gradient(lagrangian, q) - coupling
    a_matrix = ca.jacobian(constraint, qd)
    a_dot_qd = ca.jacobian(constraint, q) @ qd
    m = constraint.numel()
    kkt = ca.vertcat(
        ca.horzcat(mass_matrix, -a_matrix.T), ca.horzcat(a_matrix, ca.SX.zeros(m, m))
    )
    return kkt, ca.vertcat(b, -a_dot_qd)


def ldl_solve(a, b):
    """Solve ``a x = b`` for a symmetric positive definite *a* by a symbolic ``L D L^T``
    factorisation without pivoting.

    *b* may have several columns. Kane's generalized mass matrix is symmetric positive definite (it is the kinetic energy's
    Hessian in the speeds), so no pivoting is needed. Only the lower triangle of *a* is read,
    so the upper one is never evaluated; the expression is about a fifth shorter than CasADi's
    general symbolic QR.
    """
    n = a.shape[0]
    lower = [[None] * n for _ in range(n)]
    diag = [None] * n
    for j in range(n):
        diag[j] = a[j, j] - sum((lower[j][k] ** 2 * diag[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            lower[i][j] = (a[i, j] - sum((lower[i][k] * lower[j][k] * diag[k] for k in range(j)), ca.SX(0))) / diag[j]
    y = [None] * n
    for i in range(n):  # b[i, :]: a right-hand side of several columns is solved column by column
        y[i] = b[i, :] - sum((lower[i][k] * y[k] for k in range(i)), ca.SX(0))
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / diag[i] - sum((lower[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*x)

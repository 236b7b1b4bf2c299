"""A push as what it is: an unknown horizontal impulse at the shell centre, the jump of the estimator's speeds.

A horizontal impulse ``J = (Jx, Jy)`` [N s] (world frame) at the shell centre changes no coordinate
and jumps the generalized speeds ``u`` by the impulse-momentum balance of Kane's equations (the
rolling contact's impulse is a constraint impulse and drops out, as the contact force does)::

    M(q) du = V(q)' J,        M = d2T/du2,   V = d v_centre / du

with ``T`` the kinetic energy and ``v_centre`` the centre's world velocity, both linear (``V``) and
quadratic (``T``) in the speeds. :func:`impulse_jump` is this jump on the **analysis chart** (speeds
``lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, tilt_rate``), the same first-principles
balance as :func:`spherectl.control.verification.push_state` on the simulation chart (a change of
speeds ``u_a = T(q) u_s`` maps one into the other exactly: ``M_a^-1 V_a' = T M_s^-1 V_s'``;
``tests/test_estimation_jump.py`` checks the two to 1e-12).

:func:`impulse_jacobian` is ``B = dz+/dJ`` of the estimator state: ``M^-1 V'`` (its two horizontal
columns) on the rows of the five rate states, zero on every other state (angles, biases: an impulse
moves nothing in an instant). The jump is linear in ``J``, so ``B`` is exact, not a linearisation.

The EKF's push model (:class:`~spherectl.estimation.filters.ExtendedKalmanFilter`): on a detection
the prior gets the covariance of the unknown impulse, ``P += B Sigma_J B'``, ``Sigma_J = sigma_J^2
I_2`` (``[estimator] impulse_sigma``). Isotropic, so heading-invariant: ``B`` at heading ``psi`` is
``B(0) R(psi)'`` and ``B R' Sigma_J R B' = sigma_J^2 B B'`` (the estimator's heading is a dead
reckoning; the jump's covariance does not depend on it). **Timing**: the model takes the whole impulse as
arriving after the last sample and before this sample's measurement (the verification's pushes land exactly
on samples); a push between samples differs by the motion over the rest of that sample, second order in
``Ts``, which the process noise covers.
"""

from __future__ import annotations

import casadi as ca

from ..model.mechanics import ldl_solve
from ..model.params import PARAM_NAMES
from ..model.sphere import SphereModel
from .model import RATE_STATES, EstimatorModel

__all__ = ["impulse_jump", "impulse_jacobian", "IMPULSE_SPEEDS"]

IMPULSE_SPEEDS: tuple[str, ...] = RATE_STATES
"""The analysis chart's generalized speeds, the states an impulse jumps."""


def _mass_and_partials(analysis: SphereModel, x, p, c):
    """``(M, V)``: the generalized mass matrix ``d2T/du2`` (5 x 5) and the centre's partial velocities
    ``d v_centre/du`` (3 x 5) of the analysis chart at the state *x* (an SX expression)."""
    xs = ca.SX.sym("xs", analysis.nx)  # a free state: differentiate in its speeds, then evaluate at x
    us = ca.vertcat(*[xs[analysis.index(n)] for n in IMPULSE_SPEEDS])
    kinetic = analysis.energy(x=xs, p=p, c=c)["kinetic"]
    vel = analysis.kinematics(x=xs, p=p, c=c)["centre_velocity"]
    return ca.substitute([ca.hessian(kinetic, us)[0], ca.jacobian(vel, us)], [xs], [x])


def impulse_jump(analysis: SphereModel) -> ca.Function:
    """``(x, p, J) -> x+``: the analysis-chart state after the horizontal impulse ``J`` (2,) [N s]
    (world frame) at the shell centre (module docstring); coordinates unchanged."""
    x = ca.SX.sym("x", analysis.nx)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX(len(analysis.constants), 1)
    j = ca.SX.sym("J", 2)
    mass, partial = _mass_and_partials(analysis, x, p, c)
    du = ldl_solve(mass, partial[:2, :].T @ j)
    speeds = [analysis.index(n) for n in IMPULSE_SPEEDS]
    x_new = ca.vertcat(*[x[i] + (du[speeds.index(i)] if i in speeds else 0) for i in range(analysis.nx)])
    return ca.Function("impulse_jump", [x, p, j], [x_new], ["x", "p", "J"], ["x_next"])


def impulse_jacobian(model: EstimatorModel) -> ca.Function:
    """``(z, p) -> B`` (nz x 2): ``dz+/dJ`` of the estimator state *z* for a horizontal impulse at the
    shell centre (module docstring), an SX Function; the rows of the non-rate states are zero."""
    analysis = model.analysis
    z = ca.SX.sym("z", model.nz)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX(len(analysis.constants), 1)
    x = z[:12] if model.position else ca.vertcat(0, 0, z[:10])  # as EstimatorModel.to_analysis
    mass, partial = _mass_and_partials(analysis, x, p, c)
    gain = ldl_solve(mass, partial[:2, :].T)  # 5 x 2: M^-1 V' for the horizontal components
    rows = [ca.SX(1, 2)] * model.nz
    for k, name in enumerate(IMPULSE_SPEEDS):
        rows[model.index(name)] = gain[k, :]
    B = ca.densify(ca.vertcat(*rows))
    return ca.Function("impulse_jacobian", [z, p], ca.cse([B]), ["z", "p"], ["B"])

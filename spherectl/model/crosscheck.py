"""Independent sympy.physics.mechanics derivation, used to cross-check the CasADi model.

This module re-derives the equations of motion of the pendulum-driven spherical robot from
scratch with :class:`sympy.physics.mechanics.KanesMethod`, sharing no code with the CasADi
model (:mod:`spherectl.model.physics`, :mod:`spherectl.model.mechanics`, :mod:`spherectl.model.charts`).  It
is only meant for tests and benchmarks; sympy is an optional dependency
(``pip install 'spherectl[test]'``).

Model
-----
* World frame ``N`` (``N.z`` up), flat ground ``z = 0``.
* Shell ``S``: mass ``Ms``, radius ``r``, centre ``C = (x, y, r)``, principal inertias
  ``(Ixx_s, Iyy_s, Izz_s)`` about ``C`` in the shell frame; ``S.y`` is the drive shaft.
  Attitude ``R_S = Rz(psi) Rx(phi) Ry(theta)`` (heading, lean, spin; body-fixed Z-X-Y).
* Pendulum ``P``: ``R_P = R_S Ry(alpha) Rx(beta)``, centre of mass at ``C - d P.z``, mass
  ``Mp``, principal inertias ``(Ixx_p, Iyy_p, Izz_p)`` about its centre of mass in ``P``.
* Rolling without slip: ``v_C = r (w_S x N.z)`` (two nonholonomic constraints on
  ``xdot, ydot``).
* Real-robot extension (issue 15): a hub ``H`` (frame ``Pa = S`` turned by ``alpha`` about
  ``S.y``), mass ``Mh``, centre of mass at ``C - dh Pa.z``, principal inertias in ``Pa``; the
  shell's centre of mass at ``C + e`` (``e`` in ``S``); joint friction ``f v + (Fc + Fs
  exp(-(v/vs)^2)) tanh(v/veps)`` on both joint rates; tilt end stops ``-k e - c e betadot``
  beyond ``[lo, up]``.
* Loads: gravity on all bodies; the drive torque ``(M1 - friction) S.y`` acts on the hub and
  its reaction on the shell; the tilt torque ``(M2 - friction - stops) P.x`` on the pendulum and
  its reaction on the hub (loads on the bodies themselves, not through relative rates as the
  CasADi model enters them); rolling damping ``-f3 v_C`` at ``C``; spin damping
  ``-f4 (w_S . N.z) N.z`` on the shell.

State, parameters and inputs
----------------------------
``state = [x, y, psi, phi, theta, alpha, beta, psi_dot, phi_dot, theta_dot, alpha_dot,
beta_dot]``; ``params = [Ms, r, Ixx_s, Iyy_s, Izz_s, Mp, d, Ixx_p, Iyy_p, Izz_p, g, f1, f2,
f3, f4, ...]`` (the order of :data:`spherectl.PARAM_NAMES`, the extension included); ``torques = [M1, M2]``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = [
    "SympyRoute",
    "build_sympy_route",
    "STATE_NAMES",
    "N_STATE",
    "N_PARAMS",
    "route_state_from_analysis",
    "route_reduced_jacobian",
    "ROUTE_REDUCED_NAMES",
]

#: Names of the entries of the state vector used by :class:`SympyRoute`.
STATE_NAMES = (
    "x", "y", "psi", "phi", "theta", "alpha", "beta",
    "psi_dot", "phi_dot", "theta_dot", "alpha_dot", "beta_dot",
)
#: Length of the state vector.
N_STATE = 12
#: Length of the parameter vector.
N_PARAMS = 33


@dataclass
class SympyRoute:
    """Numerical evaluation of the sympy-derived equations of motion.

    Built by :func:`build_sympy_route`.  The Kane equations are kept in the form
    ``M(X) a = F(X)`` with ``a = d/dt [psi_dot, phi_dot, theta_dot, alpha_dot, beta_dot,
    xdot, ydot]`` (the five independent accelerations followed by the two dependent ones,
    the latter from the time derivative of the rolling constraint), where the dependent
    speeds ``xdot, ydot`` have been replaced by their constraint expressions so that
    ``M`` and ``F`` are functions of the 12-vector state ``X`` alone.

    Attributes
    ----------
    derive_seconds : float
        Wall time of the symbolic derivation (kinematics, ``KanesMethod`` and
        ``kanes_equations``).
    lambdify_seconds : float
        Wall time of building and lambdifying the numerical functions, including the
        symbolic Jacobians used by :meth:`jacobian`.
    jacobian_seconds : float
        Wall time of the symbolic differentiation (part of ``lambdify_seconds``).
    jacobian_method : str
        ``"symbolic"`` (lambdified symbolic Jacobians of ``M`` and ``F``) or
        ``"finite-difference"`` (central differences of :meth:`rhs`; used when the symbolic
        differentiation was skipped or would be too slow).
    """

    derive_seconds: float
    lambdify_seconds: float
    jacobian_seconds: float = 0.0
    jacobian_method: str = "symbolic"
    _mass: Callable[..., Any] = field(default=None, repr=False)
    _forcing: Callable[..., Any] = field(default=None, repr=False)
    _udep: Callable[..., Any] = field(default=None, repr=False)
    _jac_udep: Callable[..., Any] | None = field(default=None, repr=False)
    _jac_residual: Callable[..., Any] | None = field(default=None, repr=False)

    @staticmethod
    def _check(state, params, torques):
        x = np.asarray(state, dtype=float).reshape(-1)
        p = np.asarray(params, dtype=float).reshape(-1)
        t = np.asarray(torques, dtype=float).reshape(-1)
        if x.size != N_STATE or p.size != N_PARAMS or t.size != 2:
            raise ValueError(
                f"expected state (12), params ({N_PARAMS}), torques (2); got {x.size}, {p.size}, {t.size}"
            )
        return x, p, t

    def _accelerations(self, x, p, t):
        mass = np.asarray(self._mass(x, p, t), dtype=float)
        forcing = np.asarray(self._forcing(x, p, t), dtype=float).reshape(-1)
        return mass, np.linalg.solve(mass, forcing)

    def rhs(self, state, params, torques) -> np.ndarray:
        """Time derivative of the state.

        Parameters
        ----------
        state : array_like, shape (12,)
            ``[x, y, psi, phi, theta, alpha, beta, psi_dot, phi_dot, theta_dot, alpha_dot,
            beta_dot]``.
        params : array_like, shape (N_PARAMS,)
            ``[Ms, r, Ixx_s, Iyy_s, Izz_s, Mp, d, Ixx_p, Iyy_p, Izz_p, g, f1, f2, f3, f4, Mh, dh,
            Ixx_h, Iyy_h, Izz_h, ex, ey, ez, Fc_d, Fc_t, Fs_d, Fs_t, veps, vs, lo, up, k, c]``.
        torques : array_like, shape (2,)
            ``[M1, M2]`` (drive and tilt motor torques).

        Returns
        -------
        numpy.ndarray, shape (12,)
            ``d(state)/dt``; ``xdot, ydot`` come from the rolling constraint.
        """
        x, p, t = self._check(state, params, torques)
        _, acc = self._accelerations(x, p, t)
        udep = np.asarray(self._udep(x, p, t), dtype=float).reshape(-1)
        return np.concatenate([udep, x[7:], acc[:5]])

    def jacobian(self, state, params, torques) -> np.ndarray:
        """Jacobian of :meth:`rhs` with respect to the state.

        With ``jacobian_method == "symbolic"`` (the default), this is what a sympy user
        would do: the symbolic Jacobian ``dG/dX`` of the residual ``G(X, a) = F(X) - M(X) a``
        (``a`` a placeholder for the accelerations) is lambdified, and combined numerically
        as ``da/dX = M^-1 (dF/dX - dM/dX . a)``.  The rows of ``xdot, ydot`` use the
        lambdified Jacobian of the constraint solution.  With ``"finite-difference"`` it is
        central differences of :meth:`rhs` (step ``1e-6 * max(1, |X_i|)``).

        Parameters
        ----------
        state, params, torques : array_like
            As for :meth:`rhs`.

        Returns
        -------
        numpy.ndarray, shape (12, 12)
            ``J[i, j] = d rhs_i / d state_j``.
        """
        x, p, t = self._check(state, params, torques)
        if self._jac_residual is None or self._jac_udep is None:
            return finite_difference_jacobian(self.rhs, x, p, t)
        mass, acc = self._accelerations(x, p, t)
        dres = np.asarray(self._jac_residual(x, p, t, acc), dtype=float)  # 7 x 12
        dacc = np.linalg.solve(mass, dres)
        jac = np.zeros((N_STATE, N_STATE))
        jac[0:2, :] = np.asarray(self._jac_udep(x, p, t), dtype=float)
        jac[2:7, 7:12] = np.eye(5)
        jac[7:12, :] = dacc[:5, :]
        return jac


def finite_difference_jacobian(fun, state, params, torques, rel_step=1e-6) -> np.ndarray:
    """Central finite-difference Jacobian of ``fun(state, params, torques)`` w.r.t. *state*.

    Parameters
    ----------
    fun : callable
        Returns a 1-D array.
    state, params, torques : array_like
        Evaluation point.
    rel_step : float, optional
        The step for entry ``i`` is ``rel_step * max(1, |state_i|)``.

    Returns
    -------
    numpy.ndarray
        ``J[:, j] = (fun(x + h e_j) - fun(x - h e_j)) / (2 h)``.
    """
    x = np.asarray(state, dtype=float).reshape(-1)
    cols = []
    for j in range(x.size):
        h = rel_step * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        cols.append((np.asarray(fun(xp, params, torques)) - np.asarray(fun(xm, params, torques))) / (2 * h))
    return np.column_stack(cols)


def build_sympy_route(symbolic_jacobian: bool = True, jacobian_budget_s: float = 60.0) -> SympyRoute:
    """Derive the equations of motion with ``sympy.physics.mechanics`` and lambdify them.

    Parameters
    ----------
    symbolic_jacobian : bool, optional
        Differentiate ``M`` and ``F`` symbolically for :meth:`SympyRoute.jacobian`.  If
        False, or if the differentiation took longer than *jacobian_budget_s*, the Jacobian
        falls back to central finite differences of :meth:`SympyRoute.rhs`.
    jacobian_budget_s : float, optional
        Time budget (seconds) for the symbolic differentiation (checked after it ran; with
        the present model it takes well under a second).

    Returns
    -------
    SympyRoute

    Raises
    ------
    ImportError
        If sympy is not installed.
    """
    try:  # sympy is heavy (0.4 s) and optional (the test extra): imported only for the cross-check
        import sympy as sp
        from sympy.physics import mechanics as me  # (see above)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "spherectl.model.crosscheck needs sympy: pip install 'spherectl[test]'"
        ) from exc

    t0 = time.perf_counter()
    # --- symbols -------------------------------------------------------------------------
    x, y, psi, phi, theta, alpha, beta = me.dynamicsymbols("x y psi phi theta alpha beta")
    u1, u2, u3, u4, u5, ux, uy = me.dynamicsymbols("u1:6 ux uy")
    q = [x, y, psi, phi, theta, alpha, beta]
    u_ind = [u1, u2, u3, u4, u5]
    u_dep = [ux, uy]
    (Ms, r, Ixs, Iys, Izs, Mp, d, Ixp, Iyp, Izp, g, f1, f2, f3, f4) = sp.symbols(
        "Ms r Ixx_s Iyy_s Izz_s Mp d Ixx_p Iyy_p Izz_p g f1 f2 f3 f4", real=True
    )
    (Mh, dh, Ixh, Iyh, Izh, ex, ey, ez, fcd, fct, fsd, fst, veps, vs, lo, up, kst, cst) = sp.symbols(
        "Mh dh Ixx_h Iyy_h Izz_h ex ey ez Fc_d Fc_t Fs_d Fs_t veps vs lo up k_stop c_stop", real=True
    )
    params = [Ms, r, Ixs, Iys, Izs, Mp, d, Ixp, Iyp, Izp, g, f1, f2, f3, f4,
              Mh, dh, Ixh, Iyh, Izh, ex, ey, ez, fcd, fct, fsd, fst, veps, vs, lo, up, kst, cst]
    M1, M2 = sp.symbols("M1 M2", real=True)

    # --- kinematics ----------------------------------------------------------------------
    N = me.ReferenceFrame("N")
    S = me.ReferenceFrame("S")
    S.orient_body_fixed(N, (psi, phi, theta), "ZXY")  # N.dcm(S) = Rz(psi) Rx(phi) Ry(theta)
    Pa = me.ReferenceFrame("Pa")
    Pa.orient_axis(S, S.y, alpha)  # R = R_S Ry(alpha)
    P = me.ReferenceFrame("P")
    P.orient_axis(Pa, Pa.x, beta)  # R_P = R_S Ry(alpha) Rx(beta)
    # angular velocities in terms of the generalized speeds
    S.set_ang_vel(N, S.ang_vel_in(N).subs({psi.diff(): u1, phi.diff(): u2, theta.diff(): u3}))
    Pa.set_ang_vel(S, u4 * S.y)
    P.set_ang_vel(Pa, u5 * Pa.x)
    w_S = S.ang_vel_in(N)

    O = me.Point("O")
    O.set_vel(N, 0)
    C = O.locatenew("C", x * N.x + y * N.y + r * N.z)
    C.set_vel(N, ux * N.x + uy * N.y)
    Pc = C.locatenew("Pc", -d * P.z)
    Pc.v2pt_theory(C, N, P)

    roll = r * w_S.cross(N.z)
    vel_con = [ux - roll.dot(N.x), uy - roll.dot(N.y)]
    kd = [qi.diff() - ui for qi, ui in zip(q, [ux, uy] + u_ind)]

    Sc = C.locatenew("Sc", ex * S.x + ey * S.y + ez * S.z)
    Sc.v2pt_theory(C, N, S)
    Hc = C.locatenew("Hc", -dh * Pa.z)
    Hc.v2pt_theory(C, N, Pa)
    shell = me.RigidBody("shell", Sc, S, Ms, (me.inertia(S, Ixs, Iys, Izs), Sc))
    pend = me.RigidBody("pendulum", Pc, P, Mp, (me.inertia(P, Ixp, Iyp, Izp), Pc))
    hub = me.RigidBody("hub", Hc, Pa, Mh, (me.inertia(Pa, Ixh, Iyh, Izh), Hc))

    def friction(v, visc, fc, fs):
        return visc * v + (fc + fs * sp.exp(-(v / vs) ** 2)) * sp.tanh(v / veps)

    e_up, e_lo = sp.Max(beta - up, 0), sp.Max(lo - beta, 0)
    stops = kst * (e_up - e_lo) + cst * (e_up + e_lo) * u5
    drive_torque = (M1 - friction(u4, f1, fcd, fsd)) * S.y
    tilt_torque = (M2 - friction(u5, f2, fct, fst) - stops) * P.x
    loads = [
        (Sc, -Ms * g * N.z),
        (Pc, -Mp * g * N.z),
        (Hc, -Mh * g * N.z),
        (P, tilt_torque),
        (Pa, drive_torque - tilt_torque),
        (S, -drive_torque),
        (C, -f3 * C.vel(N)),
        (S, -f4 * w_S.dot(N.z) * N.z),
    ]
    kane = me.KanesMethod(
        N, q_ind=q, u_ind=u_ind, kd_eqs=kd, u_dependent=u_dep, velocity_constraints=vel_con
    )
    kane.kanes_equations([shell, pend, hub], loads)
    mass = kane.mass_matrix  # 7x7: 5 dynamic rows + 2 differentiated constraints
    forcing = kane.forcing
    derive_seconds = time.perf_counter() - t0

    # --- numerical functions -------------------------------------------------------------
    t1 = time.perf_counter()
    X = sp.symbols("X0:12", real=True)
    udep_sol = sp.Matrix([roll.dot(N.x), roll.dot(N.y)])
    to_state = dict(zip(q + u_ind, X))
    udep_X = udep_sol.xreplace(to_state)
    repl = dict(to_state)
    repl.update({ux: udep_X[0], uy: udep_X[1]})
    mass_X = mass.xreplace(repl)
    forcing_X = forcing.xreplace(repl)
    leftover = (mass_X.free_symbols | forcing_X.free_symbols) - set(X) - set(params) - {M1, M2}
    leftover |= {s for s in mass_X.atoms(sp.Function) | forcing_X.atoms(sp.Function)
                 if isinstance(s, sp.core.function.AppliedUndef)}
    if leftover:  # pragma: no cover - a derivation bug
        raise RuntimeError(f"unexpected symbols left in the equations: {leftover}")

    args = (list(X), params, [M1, M2])
    f_mass = sp.lambdify(args, mass_X, modules="numpy", cse=True)
    f_forcing = sp.lambdify(args, forcing_X, modules="numpy", cse=True)
    f_udep = sp.lambdify(args, udep_X, modules="numpy", cse=True)

    jac_seconds = 0.0
    f_jac_res = f_jac_udep = None
    method = "finite-difference"
    if symbolic_jacobian:
        tj = time.perf_counter()
        a = sp.symbols("a0:7", real=True)
        residual = forcing_X - mass_X * sp.Matrix(a)
        jac_res = residual.jacobian(X)
        jac_udep = udep_X.jacobian(X)
        jac_seconds = time.perf_counter() - tj
        if jac_seconds <= jacobian_budget_s:
            f_jac_res = sp.lambdify(args + (list(a),), jac_res, modules="numpy", cse=True)
            f_jac_udep = sp.lambdify(args, jac_udep, modules="numpy", cse=True)
            method = "symbolic"
    lambdify_seconds = time.perf_counter() - t1

    return SympyRoute(
        derive_seconds=derive_seconds,
        lambdify_seconds=lambdify_seconds,
        jacobian_seconds=jac_seconds,
        jacobian_method=method,
        _mass=f_mass,
        _forcing=f_forcing,
        _udep=f_udep,
        _jac_udep=f_jac_udep,
        _jac_residual=f_jac_res,
    )


# ---------------------------------------------------------------------- steady-motion helpers
#: The non-cyclic variables of this route's state about a steady motion: ``sigma = theta +
#: alpha`` is the pendulum's absolute pitch (the spin ``theta`` alone is cyclic for an
#: axisymmetric shell, ``alpha`` is not).
ROUTE_REDUCED_NAMES = ("phi", "sigma", "beta", "psi_dot", "phi_dot", "theta_dot", "sigma_dot", "beta_dot")


def route_state_from_analysis(x_analysis) -> np.ndarray:
    """This route's 12-entry state for a full analysis-chart state (torque drive and tilt).

    ``[x, y, heading, lean, spin, pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate,
    pendulum_pitch_rate, tilt_rate]`` -> ``[x, y, psi, phi, theta, alpha, beta, psi_dot,
    phi_dot, theta_dot, alpha_dot, beta_dot]`` with ``alpha = gamma - theta``, ``psi_dot =
    normal_rate / cos(phi)``, ``theta_dot = axle_rate - normal_rate tan(phi)``.
    """
    xa = np.asarray(x_analysis, dtype=float).reshape(-1)
    if xa.size != 12:
        raise ValueError(f"expected a 12-entry analysis-chart state, got {xa.size} entries")
    x, y, psi, phi, theta, gamma, beta, w1, w2, w3, gamma_dot, beta_dot = xa
    psi_dot = w3 / np.cos(phi)
    theta_dot = w2 - w3 * np.tan(phi)
    return np.array([x, y, psi, phi, theta, gamma - theta, beta, psi_dot, w1, theta_dot,
                     gamma_dot - theta_dot, beta_dot])


def route_reduced_jacobian(jacobian) -> tuple[np.ndarray, float]:
    """The Jacobian of this route restricted to :data:`ROUTE_REDUCED_NAMES`.

    The state is changed linearly to ``(x, y, psi, theta | phi, sigma, beta, rates with
    sigma_dot = theta_dot + alpha_dot)``; about a steady motion the rows of the reduced
    variables do not depend on ``x, y, psi, theta``. Returns the 8 x 8 block and the largest
    entry of the reduced rows in the cyclic columns (zero up to rounding).
    """
    jac = np.asarray(jacobian, dtype=float)
    t = np.zeros((12, 12))
    # new order: x, y, psi, theta, phi, sigma, beta, psi_dot, phi_dot, theta_dot, sigma_dot, beta_dot
    for new, old in enumerate([0, 1, 2, 4, 3]):
        t[new, old] = 1.0
    t[5, 4] = t[5, 5] = 1.0  # sigma = theta + alpha
    t[6, 6] = 1.0
    t[7, 7] = t[8, 8] = t[9, 9] = 1.0
    t[10, 9] = t[10, 10] = 1.0  # sigma_dot = theta_dot + alpha_dot
    t[11, 11] = 1.0
    jz = t @ jac @ np.linalg.inv(t)
    return jz[4:, 4:], float(np.max(np.abs(jz[4:, :4])))

"""The compiled Gauss-Newton route of the identification (issue 15, benchmark item): the residual and
its exact Jacobian from one C Function built on *forward sensitivities*, and a bounded
Levenberg-Marquardt iteration on numpy buffers bound to that Function.

Why (profile of the previous compiled route on the stand problem, one free swing of 261 samples,
four RK4 substeps, six unknowns): its C build of ``jacobian(r, z)`` of the MX single-shooting chain
took 4.8 ms per call, as long as the CasADi virtual machine takes for the residual alone (5.3 ms),
so the finite-difference baseline, seven residuals per iteration, was only about 4x slower; and
scipy's ``trf`` spent about as long again in its SVD and scaling per iteration as in the function.

Here one *sample step* is an SX Function ``(x, S, theta) -> (x+, S+)`` with ``x+ = Phi(x, theta)``
(``substeps`` RK4 steps of the model's dynamics) and ``S+ = Phi_x S + [Phi_theta, 0]``, ``S = dx /
d[theta, x0_estimated]`` (``S0 = [0, E]``, ``E`` the columns of the estimated initial states): the
chain rule applied to the same discrete map, so ``S`` is the exact derivative of the RK4 solution
(the same numbers as algorithmic differentiation of :meth:`Problem.single_shooting`, to rounding).
The steps of a segment run in one ``mapaccum`` loop (a C loop, not an unrolled chain: the C source
is kilobytes, built in seconds); the residual ``r = (y - C x - offset) w`` and its Jacobian ``J``
(offset columns ``-w``, prior rows ``1 / sigma``) are assembled in the same Function. The solver
calls it through a :meth:`casadi.Function.buffer` bound to numpy arrays (no conversion per call), and
solves ``(J^T J + lambda diag(J^T J)) dz = -J^T r`` on the unknowns that are not held at a bound.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.codegen import compile_functions
from .problem import Problem

__all__ = ["sensitivity_residual", "supports_sensitivities", "BoundResidual", "levenberg_marquardt"]


def supports_sensitivities(problem: Problem) -> bool:
    """Whether the model's dynamics are an SX Function (the stand chart; the ground's analysis chart is
    an MX Function with a numeric QR and takes the single-shooting route)."""
    return problem.model.dynamics.is_a("SXFunction")


def _step_function(problem: Problem) -> ca.Function:
    """``[x; vec(S); theta] -> ([x+; vec(S+); theta], [y; vec(dy/d)])`` for one sample."""
    model = problem.model
    nx, nfree, nest = model.nx, len(problem.free), len(problem.estimated_states)
    nd = nfree + nest
    x = ca.SX.sym("x", nx)
    sens = ca.SX.sym("S", nx, nd)
    theta = ca.SX.sym("theta", nfree)
    p = problem.p_of(theta)
    u = ca.DM.zeros(len(model.inputs), 1)
    c = ca.DM(np.asarray(problem.constants, dtype=float).reshape(-1, 1)) if len(problem.constants) else \
        ca.DM.zeros(0, 1)
    h = problem.dt / problem.substeps
    xs = x
    for _ in range(problem.substeps):
        k1 = model.dynamics(xs, u, p, c)
        k2 = model.dynamics(xs + h / 2 * k1, u, p, c)
        k3 = model.dynamics(xs + h / 2 * k2, u, p, c)
        k4 = model.dynamics(xs + h * k3, u, p, c)
        xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # one Jacobian with respect to [x; theta] (one sweep: 3244 instructions for the stand's step, against
    # 7608 for two separate ones), then the chain rule on the seeds
    jac = ca.jacobian(xs, ca.vertcat(x, theta))
    sens_next = jac[:, :nx] @ sens + ca.horzcat(jac[:, nx:], ca.SX.zeros(nx, nest))
    out = problem.out_idx
    state = ca.vertcat(x, ca.vec(sens), theta)
    outputs = [ca.vertcat(xs, ca.vec(sens_next), theta), ca.vertcat(x[out], ca.vec(sens[out, :]))]
    # common subexpressions of the RK4 stages and their derivatives merged (8 % fewer instructions)
    return ca.Function("sample_step", [state], [ca.cse(o) for o in outputs])


def sensitivity_residual(problem: Problem) -> ca.Function:
    """``z -> (r, J)`` with :meth:`Problem.single_shooting`'s ``z``, ``r`` and ``J`` (module docstring)."""
    model = problem.model
    nx, nfree, noff = model.nx, len(problem.free), len(problem.offsets)
    est = problem.estimated_states
    nest, nd = len(est), nfree + len(est)
    ny = len(problem.signals)
    nz = nfree + noff + nest * len(problem.segments)
    step = _step_function(problem)
    z = ca.MX.sym("z", nz)
    theta = z[:nfree]
    select = np.zeros((nx, nest))
    for j, i in enumerate(est):
        select[i, j] = 1.0
    rs, js = [], []
    for s_index, seg in enumerate(problem.segments):
        n = seg.y.shape[1]
        k = nfree + noff + s_index * nest
        keep = np.array(seg.x0_guess, dtype=float)
        keep[est] = 0.0
        x0 = ca.DM(keep) + ca.DM(select) @ z[k:k + nest]
        s0 = np.hstack([np.zeros((nx, nfree)), select])
        _, out = step.mapaccum("segment_steps", n)(ca.vertcat(x0, ca.DM(s0.ravel(order="F")), theta))
        for i, signal in enumerate(problem.signals):
            w = float(problem.weights[i])
            offset = 0
            if signal in problem.offsets:
                offset = z[nfree + problem.offsets.index(signal)]
            rs.append(((ca.DM(seg.y[i]).T - out[i, :] - offset) * w).T)
            dy = ca.horzcat(*[out[ny + i + ny * d, :].T for d in range(nd)]) * (-w)  # n x nd
            blocks = [dy[:, :nfree]]
            off_cols = np.zeros((n, noff))
            if signal in problem.offsets:
                off_cols[:, problem.offsets.index(signal)] = -w
            blocks.append(ca.DM(off_cols))
            for other in range(len(problem.segments)):
                blocks.append(dy[:, nfree:] if other == s_index else ca.DM.zeros(n, nest))
            js.append(ca.horzcat(*blocks))
    for j, f in enumerate(problem.free):
        if f.prior is not None:
            rs.append((theta[j] - f.prior[0]) / f.prior[1])
            row = np.zeros((1, nz))
            row[0, j] = 1.0 / f.prior[1]
            js.append(ca.DM(row))
    return ca.Function("residual_sensitivity", [z], [ca.vertcat(*rs), ca.vertcat(*js)], ["z"], ["r", "J"])


class BoundResidual:
    """A ``z -> (r, J)`` Function (compiled when asked, cached by the hash of its C source) called
    through a buffer bound to numpy arrays: :meth:`__call__` writes ``z`` and returns views of ``r``
    and ``J`` (overwritten by the next call: copy what must be kept)."""

    def __init__(self, fn: ca.Function, compiled: bool = True):
        if compiled:
            loaded, _, _ = compile_functions([fn], name="identify_sensitivity")
            fn = loaded[fn.name()]
        self.function = fn
        self.z = np.zeros(fn.size1_in(0))
        self.r = np.zeros(fn.size1_out(0))
        self._jt = np.zeros((fn.size2_out(1), fn.size1_out(1)))  # J column-major = J^T row-major
        self._buffer, self._trigger = fn.buffer()
        self._buffer.set_arg(0, memoryview(self.z))
        self._buffer.set_res(0, memoryview(self.r))
        self._buffer.set_res(1, memoryview(self._jt))
        self._fresh = False

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._fresh and np.array_equal(z, self.z):  # the point just evaluated (the solver's last)
            return self.r, self._jt.T
        self.z[:] = z
        self._trigger()
        self._fresh = True
        return self.r, self._jt.T


def levenberg_marquardt(fun: BoundResidual, z0, lower, upper, *, max_iter: int = 200, xtol: float = 1e-8,
                        ftol: float = 1e-15, gtol: float = 1e-10, damping: float = 1e-2, grow: float = 4.0,
                        shrink: float = 3.0):
    """Minimise ``|r(z)|^2 / 2`` within the bounds: Marquardt's scaled damping ``lambda diag(J^T J)``,
    the step projected onto the bounds and unknowns held at a bound (whose gradient pushes outward) left
    out. Stops as scipy's ``least_squares`` does: the step is below ``xtol (xtol + |z|)``, the cost falls
    by less than ``ftol`` of itself, or the largest scaled gradient is below ``gtol``. The defaults pin
    the unknowns, not the cost: on RoboBall's stand swing the viscous and Coulomb friction are so
    correlated that their last significant digits move the cost by a part in 1e11 (stopping on a cost
    change of 1e-10 left the Coulomb level 2e-6 off its optimum, stopping on a step of 1e-8 reaches it
    in 17 evaluations). Returns ``(z, cost, evaluations, converged)``."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    z = np.clip(np.asarray(z0, float), lower, upper)
    r, jac = fun(z)
    r, jac = r.copy(), jac.copy()
    cost, nfev, lam = 0.5 * float(r @ r), 1, damping
    for _ in range(max_iter):
        g = jac.T @ r
        hess = jac.T @ jac
        diag = np.maximum(np.diag(hess), 1e-30)
        free = ~(((z <= lower) & (g > 0)) | ((z >= upper) & (g < 0)))
        if np.max(np.abs(g[free]) / np.sqrt(diag[free]), initial=0.0) <= gtol * max(np.sqrt(2 * cost), 1e-300):
            return z, cost, nfev, True
        every = bool(free.all())
        while True:
            step = np.zeros_like(z)
            if every:
                step[:] = np.linalg.solve(hess + lam * np.diag(diag), -g)
            else:
                step[free] = np.linalg.solve(hess[np.ix_(free, free)] + lam * np.diag(diag[free]), -g[free])
            trial = np.clip(z + step, lower, upper)
            r_new, j_new = fun(trial)
            nfev += 1
            cost_new = 0.5 * float(r_new @ r_new)
            if np.isfinite(cost_new) and cost_new <= cost:
                break
            lam *= grow
            if lam > 1e16 or nfev >= max_iter:
                return z, cost, nfev, False
        moved = float(np.linalg.norm(trial - z))
        decrease = cost - cost_new
        z, cost = trial, cost_new
        r, jac = r_new.copy(), j_new.copy()
        lam = max(lam / shrink, 1e-12)
        if decrease <= ftol * cost or moved <= xtol * (xtol + float(np.linalg.norm(z))):
            return z, cost, nfev, True
        if nfev >= max_iter:
            return z, cost, nfev, False
    return z, cost, nfev, False

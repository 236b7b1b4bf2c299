"""The linear MPC's sparse QP: written once in cvxpy, solved through cvxpy or by OSQP directly.

The problem of :mod:`spherectl.control.mpc.base` with every predicted state a variable, stated in
cvxpy with parameters (DPP) on the LQR-prestabilised prediction ``u = -K x + v`` (``v`` the
decision, zero when the LQR is optimal), compiled once (:class:`SparseQp`). Routes:

``cvxpy``
    re-solved with warm start through cvxpy every step (``solver`` OSQP or Clarabel);
``cvxpy_rebuild``
    the same problem rebuilt from scratch every step (the baseline of the benchmark);
``osqp_direct``
    the problem data cvxpy compiled (its parameter-to-data map) applied to the new parameters and
    handed to one OSQP object with in-place updates (``update(q, l, u, Ax)``; ``Ax`` only when the
    scheduled model changed, so a constant speed costs no new factorisation), warm started from the
    previous solution, no cvxpy call per step (:class:`DirectOsqp`).

Every solve returns ``(u, status, iterations, solver_seconds)`` (``u`` None unless optimal) and
leaves the largest tilt/pitch slack of the prediction in the controller's ``_last_slack``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..lqr import N_INPUTS, N_STATES, STATE_INDEX

__all__ = ["SparseQp", "DirectOsqp"]


class SparseQp:
    """The sparse QP of one :class:`~spherectl.control.mpc.base.LinearMpc` in cvxpy (module docstring).

    Parameters
    ----------
    mpc : LinearMpc
        The controller (its horizon, weights, limits, sample time, solver settings).
    """

    def __init__(self, mpc):
        import cvxpy as cp  # heavy (0.5 s): only for the cvxpy and osqp_direct routes

        self.mpc = mpc
        n, nx, nu = mpc.horizon, N_STATES, N_INPUTS
        lim = mpc.limits
        par = {
            "Acl": cp.Parameter((nx, nx), name="Acl"), "Bd": cp.Parameter((nx, nu), name="Bd"),
            "K": cp.Parameter((nu, nx), name="K"),
            "Lp": cp.Parameter((nx, nx), name="Lp"), "terminal_target": cp.Parameter(nx, name="terminal_target"),
            "x_init": cp.Parameter(nx, name="x_init"), "xref": cp.Parameter((nx, n), name="xref"),
            "uref": cp.Parameter((nu, n), name="uref"), "c": cp.Parameter((nx, n), name="c"),
            "heading_weight": cp.Parameter(nonneg=True, name="heading_weight"),
            "heading_target": cp.Parameter(n, name="heading_target"),
            "u_lo": cp.Parameter((nu, n), name="u_lo"), "u_hi": cp.Parameter((nu, n), name="u_hi"),
            "u_prev": cp.Parameter(nu, name="u_prev"),
        }
        # pre-stabilised prediction: u = -K x + v, v the decision (zero when the LQR is optimal)
        x, v = cp.Variable((nx, n + 1), name="x"), cp.Variable((nu, n), name="v")
        u = v - par["K"] @ x[:, :-1]
        cons = [x[:, 0] == par["x_init"], x[:, 1:] == par["Acl"] @ x[:, :-1] + par["Bd"] @ v + par["c"],
                u >= par["u_lo"], u <= par["u_hi"]]
        cost = (cp.sum_squares(mpc._wx @ (x[:, :-1] - par["xref"])) + cp.sum_squares(mpc._wu @ (u - par["uref"]))
                + cp.sum_squares(par["heading_weight"] * x[STATE_INDEX["heading_error"], :-1] - par["heading_target"])
                + cp.sum_squares(par["Lp"] @ x[:, n] - par["terminal_target"]))
        rate = lim.torque_rate * mpc.sample_time
        for j in range(nu):
            if math.isfinite(rate[j]):
                du = cp.hstack([u[j, :1] - par["u_prev"][j:j + 1], u[j, 1:] - u[j, :-1]]) if n > 1 else \
                    u[j, :1] - par["u_prev"][j:j + 1]
                cons += [du <= rate[j], du >= -rate[j]]
        slacks = []
        for name, deg in (("tilt", lim.tilt_deg), ("pendulum_pitch", lim.pendulum_pitch_deg)):
            if math.isfinite(deg):  # exact-penalty soft constraints (spherectl.control.mpc.base)
                p_lo, p_hi = cp.Parameter(n, name=f"{name}_lo"), cp.Parameter(n, name=f"{name}_hi")
                par[f"{name}_lo"], par[f"{name}_hi"] = p_lo, p_hi
                s = cp.Variable(n, name=f"{name}_slack")  # s >= 0 as a constraint: keeps the variable's id
                slacks.append(s)
                cons += [x[STATE_INDEX[name], 1:] >= p_lo - s, x[STATE_INDEX[name], 1:] <= p_hi + s, s >= 0]
                cost = cost + lim.state_penalty_linear * cp.sum(s) + lim.state_penalty_quadratic * cp.sum_squares(s)
        if math.isfinite(lim.lean_deg):
            s = cp.Variable(n, name="lean_slack")
            p_lo, p_hi = cp.Parameter(n, name="lean_lo"), cp.Parameter(n, name="lean_hi")
            par["lean_lo"], par["lean_hi"] = p_lo, p_hi
            cons += [x[STATE_INDEX["lean"], 1:] >= p_lo - s, x[STATE_INDEX["lean"], 1:] <= p_hi + s, s >= 0]
            cost = cost + lim.lean_penalty_linear * cp.sum(s) + lim.lean_penalty_quadratic * cp.sum_squares(s)
        problem = cp.Problem(cp.Minimize(cost), cons)
        if not problem.is_dpp():  # pragma: no cover - a modelling bug
            raise RuntimeError("the MPC problem is not DPP")
        self.problem, self.par, self.x, self.v, self.slacks = problem, par, x, v, slacks

    def solve(self, values: dict, u_lqr: np.ndarray, *, warm_start: bool):
        """One step through cvxpy with the parameter *values*; ``(u, status, iterations, solver_seconds)``."""
        import cvxpy as cp  # heavy (0.5 s): only for the cvxpy routes

        mpc, problem, v = self.mpc, self.problem, self.v
        for name, value in values.items():
            self.par[name].value = value
        if mpc.solver == "osqp":
            opts = dict(solver=cp.OSQP, eps_abs=mpc.eps, eps_rel=mpc.eps, max_iter=mpc.max_iter, polishing=False,
                        **mpc.solver_options)
        else:
            opts = dict(solver=cp.CLARABEL, tol_gap_abs=mpc.eps, tol_gap_rel=mpc.eps, tol_feas=mpc.eps,
                        max_iter=mpc.max_iter, **mpc.solver_options)
        problem.solve(warm_start=warm_start, **opts)
        stats = problem.solver_stats
        status = _STATUS.get(problem.status, problem.status)
        iters = int(stats.num_iters or 0) if stats is not None else 0
        solver_seconds = float(stats.solve_time) if stats is not None and stats.solve_time is not None else math.nan
        if status != "optimal" or v.value is None:
            return None, status, iters, solver_seconds
        mpc._last_slack = max((float(np.max(sl.value)) for sl in self.slacks), default=0.0)
        return u_lqr + v.value[:, 0], status, iters, solver_seconds


class DirectOsqp:
    """OSQP fed from cvxpy's compiled problem data (its ``ParamConeProg``: the sparse map from
    the parameter vector to the constraint matrix, offsets and linear cost, as cvxpy 1.9 stores
    it), with a fixed sparsity pattern so that every step is ``update(q, l, u, Ax)`` and ``solve``.

    The map is built once: the nonzeros of cvxpy's ``[A | b]`` are labelled, the labels are
    carried through the conversion to OSQP's ``l <= A x <= u`` form, and every step multiplies
    cvxpy's reduced tensor by the parameter vector and scatters the values by label. The first
    step checks the result against cvxpy's own ``apply_parameters``.
    """

    def __init__(self, qp: SparseQp, values: dict):
        import cvxpy as cp  # heavy (0.5 s): only for the osqp_direct route
        import osqp  # only for the osqp_direct route

        problem, par, v, mpc = qp.problem, qp.par, qp.v, qp.mpc
        for name, value in values.items():
            par[name].value = value
        data, _, _ = problem.get_problem_data(cp.OSQP)
        pp = data["param_prob"]
        self.pp, self.n_eq, self.nvar = pp, int(data["dims"].zero), int(pp.x.size)
        self.cols = {name: (pp.param_id_to_col[p.id], p.size) for name, p in par.items()
                     if p.id in pp.param_id_to_col}  # a parameter no constraint uses is not in the data
        self.offset_col = pp.param_id_to_col[-1] if -1 in pp.param_id_to_col else pp.total_param_size
        off = pp.var_id_to_col[v.id]
        self.v_cols = slice(off, off + N_INPUTS)  # v[:, 0] (column-major: the first column's entries)
        self.slack_cols = [slice(pp.var_id_to_col[sl.id], pp.var_id_to_col[sl.id] + sl.size) for sl in qp.slacks]
        self.mpc = mpc
        ra = pp.reduced_A
        ra.cache(keep_zeros=True)
        indices, indptr, shape = ra.problem_data_index
        nnz = len(indices)
        labels = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), indices, indptr), shape=shape)
        ne, n = self.n_eq, self.nvar
        af, b = labels[:, :n], np.asarray(labels[:, n].todense()).ravel()
        a = sp.vstack([af[:ne], -af[ne:]], format="csc")
        a.sort_indices()
        self.a_src = np.abs(a.data).astype(np.int64) - 1
        self.a_sign = np.sign(a.data)
        self.b_src = b.astype(np.int64) - 1  # -1: no entry (zero offset)
        self.m = shape[0]
        self.pattern = a
        self.q_tensor = sp.csr_matrix(pp.q)
        reduced_p = pp.reduced_P
        reduced_p.cache(keep_zeros=True)
        p_mat, _ = reduced_p.get_matrix_from_tensor(self._vector(values), with_offset=False)
        if sp.csr_matrix(reduced_p.reduced_mat)[:, :-1].nnz and pp.total_param_size:
            raise RuntimeError("the MPC's quadratic cost depends on parameters; the direct route expects it constant")
        ax, q, lo, hi = self._data(values)
        # check against cvxpy's own application of the parameters, once
        pq, q_ref, _, af_ref, bg_ref = pp.apply_parameters(quad_obj=True, keep_zeros=True)
        a_ref = sp.vstack([af_ref[:ne], -af_ref[ne:]], format="csc")
        mine = sp.csc_matrix((ax, a.indices, a.indptr), shape=a.shape)
        if abs(mine - a_ref).max() > 1e-9 * max(1.0, abs(a_ref).max()) or np.max(np.abs(q - q_ref)) > 1e-9 * max(
                1.0, np.max(np.abs(q_ref))) or np.max(np.abs(hi - np.concatenate([-bg_ref[:ne], bg_ref[ne:]]))) > 1e-9:
            raise RuntimeError("the direct OSQP data disagree with cvxpy's; this cvxpy version stores its compiled "
                               "problem differently: use route='cvxpy'")  # pragma: no cover
        self.solver = osqp.OSQP()
        mat = sp.csc_matrix((ax, a.indices, a.indptr), shape=a.shape)
        self.solver.setup(_csc32(sp.triu(sp.csc_matrix(pq), format="csc")), q, _csc32(mat), lo, hi, verbose=False,
                          eps_abs=mpc.eps, eps_rel=mpc.eps, max_iter=mpc.max_iter, polishing=False,
                          warm_starting=True, **mpc.solver_options)
        self.first = True

    def _vector(self, values) -> np.ndarray:
        vec = np.zeros(self.pp.total_param_size + 1)
        for name, (col, size) in self.cols.items():
            vec[col:col + size] = np.asarray(values[name], dtype=float).ravel(order="F")
        vec[self.offset_col] = 1.0
        return vec

    def _data(self, values):
        vec = self._vector(values)
        flat = self.pp.reduced_A.reduced_mat @ vec
        ax = self.a_sign * flat[self.a_src]
        b = np.where(self.b_src >= 0, flat[np.maximum(self.b_src, 0)], 0.0)
        ne = self.n_eq
        q = (self.q_tensor @ vec)[:self.nvar]
        lo = np.concatenate([-b[:ne], np.full(self.m - ne, -np.inf)])
        hi = np.concatenate([-b[:ne], b[ne:]])
        return ax, q, lo, hi

    def solve(self, values, u_lqr):
        """One step: new data in place, warm-started solve; ``(u, status, iterations, solver_seconds)``."""
        ax, q, lo, hi = self._data(values)
        if self.first:
            self.first = False
        elif np.array_equal(ax, self.ax_last):  # same model: no new factorisation
            self.solver.update(q=q, l=lo, u=hi)
        else:
            self.solver.update(q=q, l=lo, u=hi, Ax=ax)
        self.ax_last = ax
        res = self.solver.solve(raise_error=False)
        status = _OSQP_STATUS.get(res.info.status, res.info.status)
        if status != "optimal":
            return None, status, int(res.info.iter), float(res.info.run_time)
        sol = np.asarray(res.x)
        self.mpc._last_slack = max((float(np.max(sol[c])) for c in self.slack_cols), default=0.0)
        return u_lqr + sol[self.v_cols], status, int(res.info.iter), float(res.info.run_time)


_STATUS = {"optimal": "optimal", "optimal_inaccurate": "optimal_inaccurate", "infeasible": "infeasible",
           "infeasible_inaccurate": "infeasible_inaccurate", "unbounded": "unbounded"}
_OSQP_STATUS = {"solved": "optimal", "solved inaccurate": "optimal_inaccurate", "primal infeasible": "infeasible",
                "primal infeasible inaccurate": "infeasible_inaccurate", "dual infeasible": "unbounded",
                "maximum iterations reached": "max_iterations", "run time limit reached": "time_limit"}


def _csc32(m):
    """A CSC matrix with 32-bit indices (what OSQP's setup takes)."""
    m = sp.csc_matrix(m)
    return sp.csc_matrix((m.data, m.indices.astype(np.int32), m.indptr.astype(np.int32)), shape=m.shape)

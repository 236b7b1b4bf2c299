"""The linear MPC's QP condensed onto the inputs and solved by a dense active-set method.

The sparse problem of :mod:`spherectl.control.mpc.sparse` carries every predicted state as a variable (about 460
variables and 1000 rows at horizon 30); OSQP's ADMM needs 25-500 iterations of ~50 us on it, which
sets its 2.5 ms median and 11 ms 95th percentile. Here the states are eliminated instead
(*condensing*): with the LQR-prestabilised prediction ``x[k+1] = Acl x[k] + Bd v[k] + c[k]``
(``Acl = Ad - Bd K``, ``u[k] = v[k] - K x[k]``)::

    X = G V + X0,   X0[0] = x_dev,  X0[k+1] = Acl X0[k] + c[k],   G[k, j] = Acl^(k-1-j) Bd  (j < k)
    U = Mu V + U0,  Mu = I - (I (x) K) G,  U0 = -(I (x) K) X0

so that the decision variables are the ``2 N`` input corrections ``V`` and the per-stage slacks of
the softened state limits, the cost ``|R V + r|^2 + rho_1 sum s + rho_2 |s|^2`` (``R`` stacks the
weighted stage, input, heading and terminal residuals) and every limit a dense row in ``V`` and
``s``. The problem is *the same QP* as the sparse route's (same cost, same constraints, same
solution up to the solvers' tolerances: tested); only its variables differ. Prestabilising keeps
``G`` well conditioned over the horizon (``Acl`` is stable where ``Ad`` is not).

The dense QP (63 variables -- 60 input corrections, one slack per softened limit, the largest
violation over the horizon -- and about 300 rows at horizon 30) goes to DAQP, a dual active-set
solver written for MPC, through its own Python binding (numpy arrays in place: CasADi's DAQP
plugin needs ~1 ms only to convert the dense matrices), warm-started from the previous step's
multipliers: one to a few active-set changes a step; the condensing is a few BLAS calls.

**Structured solve** (default from :data:`STRUCTURED_FROM` stages,
:mod:`~spherectl.control.mpc.structured`; ``structured=False`` keeps the route before it, to test against). For one prediction model the Hessian comes from a backward
recursion on the powers ``Acl^m Bd`` instead of ``2 R' R``, and DAQP is handed the QP in its LDP
form (``M = A L^-T`` from LAPACK's Cholesky factor and one triangular solve on the distinct rows)
instead of factoring ``H`` and forming ``M`` in its own loops -- 2.6 ms of a 2.9 ms DAQP solve at
horizon 60. The QP is the same; the torques agree with the route before to about 1e-12 N m.
For one prediction model (the linear MPC's) the step is formed by
:class:`~spherectl.control.mpc.ldp_step.LdpStep` in whole arrays -- the powers by doubling, the
recursion's sums in closed form, ``G`` and the rows copied out of views, no loop over the stages --
and the model's part (``L_V``, ``M``, ``G``) kept per quantised speed with ``model_key``: the
horizon-30 step 1.9-2.3x faster (CPU time) than the structured route before it and 2.6-2.7x than
the dense route of issue 19's filing on one BLAS thread (``benchmarks/RESULTS.md``, "Fourth session").

**Constraint tail.** The terminal cost ``x' P x`` is the LQR's cost-to-go *without* limits: a short
horizon may steer into states from which the LQR, after the horizon, would need more tilt than the
stop allows -- invisible to the prediction. With ``tail = T`` the softened state limits are also
imposed on ``T`` further stages along which the LQR alone acts (``v = 0``: ``x[N+j] = Acl^j x[N]``,
the last stage's model), the constraint-admissibility idea of dual-mode MPC (Gilbert and Tan
1991; Mayne et al. 2000). It adds rows, no variables, and no cost: with no limit active the
solution is still the LQR's. Measured on an unforeseen yaw-rate reversal at 2 m/s (+-15 deg/s,
the operating tilt jumping from +8.2 to -8.2 deg against a 12 deg stop): horizon 30 alone
oscillates at the stop and falls (lean 33.5 deg within 16 s), with a 30-stage tail it holds the
lean within 2.7 deg (``tests/test_mpc.py``); a 15-stage tail does not suffice.
"""

from __future__ import annotations

import math

import daqp
import numpy as np

from ...exceptions import ParameterError
from ..lqr import N_INPUTS, N_STATES, STATE_INDEX
from .ldp_step import DAQP_INFINITY, LdpStep, StepValues
from .structured import condensed_hessian, ldp_gradient, ldp_matrix, ldp_model, ldp_rows, solve_lower

__all__ = ["CONDENSED_SOLVERS", "PRIMAL_TOL", "STRUCTURED_FROM", "CondensedQp"]

CONDENSED_SOLVERS: tuple[str, ...] = ("daqp",)
"""Dense QP solvers of the ``condensed`` route."""

PRIMAL_TOL = 1e-9
"""DAQP's primal tolerance, the constraint violation it accepts (in each row's units: N m, rad). Its
default, 1e-6, left a tilt-limit row violated by 8.8e-7 rad at the optimum it returned, and the
solution's torque 6e-4 N m from the QP's exact solution (``tilt_limit_turn``, measured); at 1e-9 it
agrees with an exact active-set solution to 1e-12 N m (the exported C, :mod:`spherectl.export`)."""


STRUCTURED_FROM = 1
"""The horizon from which :class:`CondensedQp` takes the structured solve by default: every horizon.
With the structured route's per-stage loops (before :mod:`~spherectl.control.mpc.ldp_step`) it was
20 stages (closed-loop CPU time of the dense route over the structured one 0.90 at horizon 10, load
12); with the whole-array step the dense route takes 1.26, 1.28, 1.37 and 1.38 times the structured
one's CPU time at horizons 1, 3, 5 and 10 (``benchmarks/bench_step.py``'s ``mpc_structured``, the two
alternating, load 4.8), 1.19 to 2.6 at 10 to 60 (``--only structured``)."""


class CondensedQp:
    """The condensed QP of one :class:`~spherectl.control.mpc.base.LinearMpc` (module docstring).

    Parameters
    ----------
    mpc : LinearMpc
        The controller whose problem is condensed (its horizon, weights, limits, state indices).
    solver : str
        One of :data:`CONDENSED_SOLVERS`.
    iter_limit : int, optional
        DAQP's iteration limit (its default when None); a step that reaches it is not solved.
    tail : int
        Constraint-tail stages, >= 0 (module docstring): the softened state limits are also imposed
        on ``tail`` stages after the horizon, along which the LQR alone acts.
    structured : bool, optional
        True: the Hessian by the backward recursion and DAQP handed the LDP form
        (:mod:`~spherectl.control.mpc.structured`); False: ``2 R' R`` and DAQP's own factoring, the
        route before issue 19's structured solve (the same QP; kept to test against). None
        (default): structured from a horizon of :data:`STRUCTURED_FROM` stages.
    """

    def __init__(self, mpc, solver: str = "daqp", iter_limit: int | None = None, tail: int = 0,
                 structured: bool | None = None):
        if solver not in CONDENSED_SOLVERS:
            raise ParameterError(f"solver = {solver!r} is not one of {', '.join(CONDENSED_SOLVERS)}")
        self.mpc, self.solver_name = mpc, solver
        self.tail = int(tail)
        self.settings = {"primal_tol": PRIMAL_TOL, **({} if iter_limit is None else {"iter_limit": int(iter_limit)})}
        n, lim = mpc.horizon, mpc.limits
        self.n, self.nx, self.nu = n, N_STATES, N_INPUTS
        self.h = STATE_INDEX["heading_error"]
        self.rate = lim.torque_rate * mpc.sample_time
        self.rate_rows = [j for j in range(N_INPUTS) if math.isfinite(self.rate[j])]
        # softened limits, one slack each: (name, state index, linear, quadratic weight per stage)
        self.soft = []
        for name, deg in (("tilt", lim.tilt_deg), ("pendulum_pitch", lim.pendulum_pitch_deg)):
            if math.isfinite(deg):
                self.soft.append((name, STATE_INDEX[name], lim.state_penalty_linear, lim.state_penalty_quadratic))
        if math.isfinite(lim.lean_deg):
            self.soft.append(("lean", STATE_INDEX["lean"], lim.lean_penalty_linear, lim.lean_penalty_quadratic))
        # variables z = [s (ns), V (nu N)], the slacks first (DAQP's simple bounds): one per softened
        # limit over the horizon, and with a tail one more per limit over the tail -- its own, so that
        # a tail the LQR cannot keep within a limit does not relax that limit inside the horizon (a
        # shared slack let the pendulum swing to 50 deg in torque_limit_acceleration, measured)
        ns_h = len(self.soft)
        self.ns = ns_h * (2 if self.tail else 1)
        self.nv = N_INPUTS * n
        self.nz = self.ns + self.nv
        # a violation s at every stage of the horizon costs what the per-stage L1 + L2 penalty of the
        # sparse route charges; the tail's slack costs one stage's penalty, so that a tail the LQR
        # cannot keep within a limit (from rest, the LQR alone would swing the pendulum to 58 deg)
        # never buys its way out with a violation inside the horizon
        stages = [n] + ([1] if self.tail else [])
        self.h_slack = np.array([2.0 * m * q for m in stages for *_, q in self.soft])
        self.g_slack = np.array([m * lin for m in stages for *_, lin, _ in self.soft])
        self.state_slacks = [b for b, (name, *_) in enumerate(self.soft) if name != "lean"]  # the horizon's
        self.sqrt_h_slack = np.sqrt(self.h_slack)
        self.structured = (n >= STRUCTURED_FROM) if structured is None else bool(structured)
        self._identity = np.eye(self.nz)
        self.lam = None
        self.matrix_cache: dict = {}
        self._step: LdpStep | None = None

    # ------------------------------------------------------------------ condensing
    def _prediction(self, acl, bd, dev, c):
        """``G`` as (N+1, nx, nu N) and the free response ``X0`` as (N+1, nx); *acl* and *bd* are one
        model (2-D) or one per stage (3-D: a time-varying prediction, the nonlinear MPC's)."""
        n, nx, nu = self.n, self.nx, self.nu
        if acl.ndim == 2:
            acl, bd = np.broadcast_to(acl, (n, nx, nx)), np.broadcast_to(bd, (n, nx, nu))
        g = np.zeros((n + 1, nx, n * nu))
        x0 = np.empty((n + 1, nx))
        x0[0] = dev
        for k in range(n):  # G[k+1] = Acl[k] G[k] + Bd[k] in column block k
            g[k + 1, :, :k * nu] = acl[k] @ g[k, :, :k * nu]
            g[k + 1, :, k * nu:(k + 1) * nu] = bd[k]
            x0[k + 1] = acl[k] @ x0[k] + c[:, k]
        return g, x0

    def _toeplitz(self, acl, bd, k, wx):
        """For one model (2-D *acl*, *bd*): ``G`` over the horizon and the tail as (N+1+tail, nx, nu N),
        and ``(I (x) K) G``, ``(I (x) Wx) G`` over the horizon as (nu N, nu N), (nx N, nu N).

        Block ``j`` of stage ``k`` is ``Acl^(k-1-j) Bd`` for ``j < k`` and zero otherwise -- on the
        tail too, where ``v = 0`` continues ``x[k+1] = Acl x[k]`` -- so the ``N + tail`` powers
        ``Acl^m Bd`` (``m`` matrix products ``nx x nx`` by ``nx x nu``, the recursion of
        :meth:`_prediction`), and their products with ``K`` and ``Wx``, are gathered into place
        instead of multiplying ``N`` growing stage blocks. At horizon 60 with a 30-stage tail this
        took the condensing from 6 ms to about 1 ms a model (measured under load, one BLAS thread)."""
        n, nx, nu, t = self.n, self.nx, self.nu, self.tail
        powers = np.empty((n + t + 1, nx, nu))  # index 0: the zero block; m + 1: Acl^m Bd
        powers[0] = 0.0
        powers[1] = bd
        for m in range(2, n + t + 1):
            powers[m] = acl @ powers[m - 1]
        stage = np.arange(n + t + 1)[:, None]
        block = np.arange(n)[None, :]
        index = np.where(block < stage, stage - block, 0)  # (N+1+tail, N)

        def gather(p, stages):  # (stages, rows, nu N) from per-power blocks p (n+t+1, rows, nu)
            out = p[index[:stages]]  # (stages, N, rows, nu)
            return out.transpose(0, 2, 1, 3).reshape(stages, p.shape[1], n * nu)

        g_all = gather(powers, n + 1 + t)
        kg = gather(np.matmul(k, powers), n).reshape(n * nu, n * nu)
        rx = gather(np.matmul(wx, powers), n).reshape(n * nx, n * nu)
        return g_all, kg, rx, powers

    def data(self, values):
        """``(H, g, A, lba, uba)`` of the dense QP for the parameter values of the sparse problem.

        With ``values["model_key"]`` (a hashable naming the prediction model ``Acl, Bd, K, Lp`` and the
        heading weight, e.g. a quantised speed) the matrices that depend on the model alone -- ``G``,
        the residual rows, ``H`` and the constraint rows -- are computed once per key and kept
        (:attr:`matrix_cache`); a step then forms only the free response, the gradient and the
        bounds. Without it every step condenses afresh (the same arithmetic)."""
        return self._vectors(values, self._model_matrices(values))

    def _model_matrices(self, values):
        """The model's matrices of :meth:`data`, from :attr:`matrix_cache` where ``model_key`` names them
        (an entry the structured route made holds no dense matrices: they are made, not kept)."""
        key = values.get("model_key")
        mats = self.matrix_cache.get(key) if key is not None else None
        if mats is None or "a" not in mats:
            kept = mats is not None
            mats = self._matrices(values)
            if key is not None and not kept:
                self._keep(key, mats)
        return mats

    def _keep(self, key, mats) -> None:
        if len(self.matrix_cache) >= _CACHE_SIZE:
            self.matrix_cache.pop(next(iter(self.matrix_cache)))
        self.matrix_cache[key] = mats

    def _matrices(self, values):
        """The parts of the dense QP that depend on the prediction model alone (:meth:`data`)."""
        n, nx, nu = self.n, self.nx, self.nu
        mpc = self.mpc
        acl, bd, k = values["Acl"], values["Bd"], values["K"]
        wx, wu = mpc._wx, mpc._wu
        powers = None
        if acl.ndim == 2:  # one model: G is block Toeplitz (_toeplitz), the tail its continuation
            g_all, kg, rx, powers = self._toeplitz(acl, bd, k, wx)
            g, gt = g_all[:n + 1], g_all[n + 1:]
        else:
            g, _ = self._prediction(acl, bd, np.zeros(nx), np.zeros((nx, n)))
            gt, _ = self._tail(acl, g[n], np.zeros(nx), np.zeros(nx))
            kg = np.einsum("ij,kjl->kil", k, g[:n]).reshape(n * nu, n * nu)
            rx = np.einsum("ij,kjl->kil", wx, g[:n]).reshape(n * nx, n * nu)
        mu = np.eye(n * nu) - kg
        ru = np.matmul(wu, mu.reshape(n, nu, n * nu)).reshape(n * nu, n * nu)
        w = float(values["heading_weight"])
        rh = w * g[:n, self.h, :]
        lp = values["Lp"]
        rt = lp @ g[n]
        r = np.vstack([rx, ru, rh, rt])
        ns = self.ns
        hmat = np.zeros((self.nz, self.nz))
        if self.structured and powers is not None:  # the backward recursion (structured.py), not R' R
            hmat[ns:, ns:] = condensed_hessian(powers, acl, k, wx, wu, w, self.h, lp, n)
        else:
            hmat[ns:, ns:] = 2.0 * (r.T @ r)
        hmat[:ns, :ns] = np.diag(self.h_slack)
        ext = lambda m_: np.hstack([np.zeros((m_.shape[0], ns)), m_])  # noqa: E731
        rows = [ext(mu)]
        mu3 = mu.reshape(n, nu, n * nu)
        for j in self.rate_rows:
            d = mu3[:, j, :].copy()
            d[1:] -= mu3[:-1, j, :]
            rows.append(ext(d))
        ns_h = len(self.soft)
        for block, (name, idx, *_) in enumerate(self.soft):
            gs = np.vstack([g[1:, idx, :], gt[:, idx, :]])  # stages 1..n, then the LQR tail
            m_rows = gs.shape[0]
            eye = np.zeros((m_rows, ns))
            eye[:n, block] = 1.0
            if self.tail:
                eye[n:, ns_h + block] = 1.0  # the tail's own slack
            rows.append(np.hstack([-eye, gs]))  # x - s <= hi
            rows.append(np.hstack([eye, gs]))  # x + s >= lo
        return {"g": g, "gt": gt, "mu": mu, "r": r, "hmat": hmat, "a": np.vstack(rows), "acl": acl, "k": k,
                "lp": lp, "w": w}

    def _ldp(self, hvv, mu, g, gt):
        """The LDP form of the constraint rows *a* (:mod:`~spherectl.control.mpc.structured`): ``(L_V,
        M)`` with ``M = A L^-T``, the triangular solve on the distinct rows only (the input rows; the
        rate rows are their differences; each softened state's rows once for its two sides)."""
        distinct = [mu] + [np.vstack([g[1:, idx, :], gt[:, idx, :]]) for _, idx, *_ in self.soft]
        chol, solved = ldp_rows(hvv, np.vstack(distinct))
        return chol, ldp_matrix(self, solved)

    def _vectors(self, values, mats):
        """``(H, g, A, lba, uba)`` from the model's matrices *mats* (:meth:`_matrices`) and this step's
        state, references and bounds: the free response ``X0``, the gradient and the bounds."""
        x0, u0 = self._free_response(values, mats)
        self.last_prediction = (mats["g"], x0)
        n, nx, nu = self.n, self.nx, self.nu
        k, r = mats["k"], mats["r"]
        xref, uref = values["xref"].T, values["uref"].T  # (n, nx), (n, nu)
        wx, wu = self.mpc._wx, self.mpc._wu
        bx = ((x0[:n] - xref) @ wx.T).reshape(n * nx)
        bu = ((u0.reshape(n, nu) - uref) @ wu.T).reshape(n * nu)
        bh = mats["w"] * x0[:n, self.h] - values["heading_target"]
        bt = mats["lp"] @ x0[n] - values["terminal_target"]
        b = np.concatenate([bx, bu, bh, bt])
        gvec = np.concatenate([self.g_slack, 2.0 * (r.T @ b)])
        lo, hi = self._bounds(values, mats["acl"], x0, u0)
        return mats["hmat"], gvec, mats["a"], lo, hi

    def _free_response(self, values, mats):
        """The free response ``X0`` (N+1, nx) and the inputs ``U0`` (nu N) it implies (``-K X0``)."""
        n, nx, nu = self.n, self.nx, self.nu
        acl, k = mats["acl"], mats["k"]
        c = values["c"]
        x0 = np.empty((n + 1, nx))
        x0[0] = values["x_init"]
        if acl.ndim == 2:
            for j in range(n):
                x0[j + 1] = acl @ x0[j] + c[:, j]
        else:
            for j in range(n):
                x0[j + 1] = acl[j] @ x0[j] + c[:, j]
        return x0, -(x0[:n] @ k.T).reshape(n * nu)

    def _bounds(self, values, acl, x0, u0):
        """``(lba, uba)``: the slacks' simple bounds ``s >= 0`` first, then the rows' (:meth:`_matrices`)."""
        n, nu, ns = self.n, self.nu, self.ns
        c = values["c"]
        lo, hi = [np.zeros(ns)], [np.full(ns, np.inf)]
        lo.append(values["u_lo"].T.reshape(n * nu) - u0)
        hi.append(values["u_hi"].T.reshape(n * nu) - u0)
        u03 = u0.reshape(n, nu)
        steps = values.get("u_bar_steps")  # rates of a time-varying input linearisation point (NMPC)
        for j in self.rate_rows:
            off = u03[:, j].copy()
            off[1:] -= u03[:-1, j]
            off[0] -= values["u_prev"][j]
            if steps is not None:
                off += steps[j]
            lo.append(-self.rate[j] - off)
            hi.append(self.rate[j] - off)
        x0t = self._tail_free(acl, x0[n], c[:, -1])
        for name, idx, *_ in self.soft:
            off = np.concatenate([x0[1:, idx], x0t[:, idx]])
            m_rows = len(off)
            lo_b, hi_b = values[f"{name}_lo"], values[f"{name}_hi"]
            if self.tail:  # the tail keeps the last stage's bound
                lo_b = np.concatenate([lo_b, np.full(self.tail, lo_b[-1])])
                hi_b = np.concatenate([hi_b, np.full(self.tail, hi_b[-1])])
            lo.append(np.full(m_rows, -np.inf))
            hi.append(hi_b - off)
            lo.append(lo_b - off)
            hi.append(np.full(m_rows, np.inf))
        return np.concatenate(lo), np.concatenate(hi)

    def _ldp_data(self, values):
        """``(M, f, lba, uba, mats)``: the step's QP in the LDP form (:mod:`~spherectl.control.mpc.structured`),
        the bounds of the slacks' simple bounds scaled as ``y = L' z`` scales them."""
        key = values.get("model_key")
        mats = self.matrix_cache.get(key) if key is not None else None
        if mats is None or "m" not in mats:
            if values["Acl"].ndim == 2:  # one model: the structured matrices, no G, R or A
                mats = ldp_model(self, values)
            else:  # a per-stage model (the NMPC's): the dense matrices, then M = A L^-T
                mats = self._matrices(values)
                mats["chol"], mats["m"] = self._ldp(mats["hmat"][self.ns:, self.ns:], mats["mu"],
                                                    mats["g"], mats["gt"])
            if key is not None:
                self._keep(key, mats)
        x0, u0 = self._free_response(values, mats)
        self.last_prediction = (mats.get("g"), x0)
        self._last_model = mats
        if "g" in mats:
            _, gvec, _, lo, hi = self._vectors(values, mats)
            grad = gvec[self.ns:]
        else:
            grad = ldp_gradient(self, mats, x0, u0, values)
            lo, hi = self._bounds(values, mats["acl"], x0, u0)
        ns, sq = self.ns, self.sqrt_h_slack
        lo[:ns] *= sq
        hi[:ns] *= sq
        f = np.concatenate([self.g_slack / sq, solve_lower(mats["chol"], grad)])
        return mats["m"], f, lo, hi, mats

    def _tail_free(self, acl, x0_n, c_last):
        """The free response ``X0 (tail, nx)`` along the constraint tail (:meth:`_tail`)."""
        a = acl if acl.ndim == 2 else acl[-1]
        xt = np.empty((self.tail, self.nx))
        xk = x0_n
        for j in range(self.tail):
            xk = a @ xk + c_last
            xt[j] = xk
        return xt

    def _tail(self, acl, g_n, x0_n, c_last):
        """The constraint tail: ``tail`` further stages under the LQR alone (``v = 0``, the last
        stage's model and offset), as ``(G (tail, nx, nu N), X0 (tail, nx))``."""
        t = self.tail
        a = acl if acl.ndim == 2 else acl[-1]
        gt = np.empty((t, self.nx, g_n.shape[1]))
        xt = np.empty((t, self.nx))
        gk, xk = g_n, x0_n
        for j in range(t):
            gk, xk = a @ gk, a @ xk + c_last
            gt[j], xt[j] = gk, xk
        return gt, xt

    # ------------------------------------------------------------------ solve
    def solve_qp(self, values):
        """Solve the QP of *values*: ``(z, status, iterations, solver_seconds)`` with ``z = [s, V]``
        (None unless solved); :attr:`last_prediction` holds that step's ``(G, X0)`` (``G`` None on the
        structured route, which forms none)."""
        if self.structured and values["Acl"].ndim == 2 and values.get("u_bar_steps") is None:
            return self._solve_values_by_step(values)
        if self.structured:  # the LDP form: y = L' z (structured.py)
            m, f, lo, hi, mats = self._ldp_data(values)
            return self._daqp(self._identity, f, m, lo, hi, lambda y: np.concatenate(
                [y[:self.ns] / self.sqrt_h_slack, solve_lower(mats["chol"], y[self.ns:], transpose=True)]))
        hmat, gvec, a, lo, hi = self.data(values)
        return self._daqp(hmat, gvec, a, lo, hi, None)

    def _daqp(self, hmat, f, a, lo, hi, recover, clipped=False):
        """DAQP on ``min 1/2 y' H y + f' y, lo <= [y_s; A y] <= hi``, warm-started from the last
        multipliers; *recover* maps its solution to ``z`` (None: ``z = y``); bounds beyond DAQP's
        infinity are clipped to it unless *clipped* says they are."""
        big = DAQP_INFINITY
        kw = dict(self.settings) if self.lam is None else {"dual_start": self.lam, **self.settings}
        if not clipped:
            lo, hi = np.maximum(lo, -big), np.minimum(hi, big)
        y, _, flag, info = daqp.solve(hmat, f, a, hi, lo, np.zeros(len(hi), dtype=np.int32), **kw)
        iters, seconds = int(info.get("iterations", 0)), float(info.get("solve_time", math.nan))
        if flag != 1:
            self.lam = None
            return None, _DAQP_STATUS.get(int(flag), f"daqp exit flag {flag}"), iters, seconds
        self.lam = np.asarray(info["lam"], dtype=float)
        y = np.asarray(y, dtype=float)
        z = y if recover is None else recover(y)
        self.mpc._last_slack = max((float(z[b]) for b in self.state_slacks), default=0.0)
        return z, "optimal", iters, seconds

    # ------------------------------------------------------------------ one model, whole arrays (ldp_step.py)
    def ldp_step(self) -> LdpStep:
        """The :class:`~spherectl.control.mpc.ldp_step.LdpStep` of this QP (made once)."""
        if self._step is None:
            self._step = LdpStep(self)
        return self._step

    def step_model(self, key, acl, bd, k, p, w) -> dict:
        """:meth:`LdpStep.model <spherectl.control.mpc.ldp_step.LdpStep.model>` of ``(Acl, Bd, K, P, w)``,
        kept in :attr:`matrix_cache` under *key* where it is not None (a quantised speed); without a key
        in the step's scratch buffers, valid until the next model without one."""
        mats = self.matrix_cache.get(key) if key is not None else None
        if mats is None or "apow" not in mats:
            mats = self.ldp_step().model(acl, bd, k, p, w, kept=key is not None)
            if key is not None:
                self._keep(key, mats)
        return mats

    def solve_step(self, mats, x_init, c, xref, uref, heading_target, terminal_offset, u_lo, u_hi, u_prev,
                   soft_lo, soft_hi):
        """Solve this step's QP for the model part *mats* (:meth:`step_model`); the other arguments as
        :meth:`LdpStep.vectors <spherectl.control.mpc.ldp_step.LdpStep.vectors>` takes them. Returns
        what :meth:`solve_qp` returns."""
        step = self.ldp_step()
        f, lo, hi, x0 = step.vectors(mats, x_init, c, xref, uref, heading_target, terminal_offset, u_lo, u_hi,
                                     u_prev, soft_lo, soft_hi)
        self.last_prediction = (None, x0[:self.n + 1])
        self._last_model = mats
        return self._daqp(step.identity, f, mats["m"], lo, hi, lambda y: step.solution(mats, y), clipped=True)

    def _solve_values_by_step(self, values):
        """:meth:`solve_qp` for one model (2-D ``Acl``) through :meth:`solve_step`, from the parameter
        values of the sparse problem: a :class:`~spherectl.control.mpc.ldp_step.StepValues` (the
        linear MPC's), or a plain dict (``P = Lp' Lp`` unless it carries ``P``)."""
        if isinstance(values, StepValues):
            p = values["P"]
            mats = self.step_model(values.get("model_key"), values["Acl"], values["Bd"], values["K"], p,
                                   float(values["heading_weight"]))
            return self.solve_step(mats, values["x_init"], values["c"], values["xref"], values["uref"],
                                   values["heading_target"], p @ values["xref_end"], values.u_lo_row,
                                   values.u_hi_row, values["u_prev"], values.soft_lo_col, values.soft_hi_col)
        lp = values["Lp"]
        p = values.get("P")
        mats = self.step_model(values.get("model_key"), values["Acl"], values["Bd"], values["K"],
                               lp.T @ lp if p is None else p, float(values["heading_weight"]))
        n = self.n
        soft = [(values[f"{name}_lo"], values[f"{name}_hi"]) for name, *_ in self.soft]
        soft_lo = np.array([a for a, _ in soft]).reshape(len(soft), n)
        soft_hi = np.array([b for _, b in soft]).reshape(len(soft), n)
        return self.solve_step(mats, values["x_init"], values["c"], values["xref"], values["uref"],
                               values["heading_target"], lp.T @ values["terminal_target"], values["u_lo"].T,
                               values["u_hi"].T, values["u_prev"], soft_lo, soft_hi)

    def trajectories(self, z, k):
        """The predicted deviations ``(X (N+1, nx), U (N, nu))`` of a solution *z* of :meth:`solve_qp`
        (``U = V - K X``, *k* the prestabilising gain)."""
        g, x0 = self.last_prediction
        v = z[self.ns:]
        if g is None:  # the structured route keeps no G: X = X0 + the prediction of V from rest
            acl, bd = self._last_model["acl"], self._last_model["bd"]
            x = x0.copy()
            xv = np.zeros(self.nx)
            for j in range(self.n):
                xv = acl @ xv + bd @ v[j * self.nu:(j + 1) * self.nu]
                x[j + 1] += xv
            return x, v.reshape(self.n, self.nu) - x[:self.n] @ k.T
        x = g @ v + x0
        return x, v.reshape(self.n, self.nu) - x[:self.n] @ k.T

    def solve(self, values, u_lqr):
        """One linear-MPC step; ``(u, status, iterations, solver_seconds)`` as the other routes return."""
        z, status, iters, seconds = self.solve_qp(values)
        if z is None:
            return None, status, iters, seconds
        return u_lqr + z[self.ns:self.ns + self.nu], status, iters, seconds


_CACHE_SIZE = 512
"""Prediction models whose condensed matrices :class:`CondensedQp` keeps (the oldest dropped first)."""

_DAQP_STATUS = {2: "optimal_soft", -1: "infeasible", -2: "cycling", -3: "unbounded", -4: "max_iterations",
                -5: "nonconvex", -6: "overdetermined_initial_active_set"}

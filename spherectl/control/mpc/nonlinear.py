"""Nonlinear MPC on drive and tilt: CasADi multiple shooting on the analysis-chart model.

**Prediction model.** The analysis-chart equations (:func:`~spherectl.model.build_model` with
``chart="analysis"``, torque drive and tilt) in the states ``heading_error, lean,
pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, tilt_rate`` plus
the speed-error integral (the cyclic position and spin are left out: no equation depends on
them). One explicit RK4 step per sample interval ``Ts`` (``substeps`` steps per interval; collocation is not offered:
RK4 at 50 Hz is well inside the stability region of the fastest mode. The speed integrator is advanced
by the forward Euler rule the LQR uses, ``z[k+1] = z[k] + Ts (v[k] - v_ref[k])``, with the
nonlinear forward speed ``v = r (axle_rate cos(lean) - normal_rate sin(lean))``.

**Problem.** The linear MPC's (:mod:`spherectl.control.mpc.base`), stated on the nonlinear model: decision
variables the states at every node (multiple shooting: the continuity ``x[k+1] = F(x[k], u[k])``
is an equality constraint), the torques and the lean slack; the stage cost ``|x - r|^2_Qd + |u -
u_r|^2_Rd`` about the operating points of the stage references, the terminal cost ``|x[N] -
r[N]|^2_P`` with the LQR's Riccati solution at the measured speed, the same hard limits on the
torques, their rates, the tilt and the pendulum pitch (tightened by ``state_margin``) and the
same soft lean limit with its penalties. The tilt and pendulum-pitch limits are exact-penalty
soft constraints with the linear MPC's weights (``state_penalty_linear``,
``state_penalty_quadratic``; why: :mod:`spherectl.control.mpc.base`), so the NLP stays feasible when the
pendulum's momentum makes the tightened bound unreachable; the torques and their rates stay
hard. References along the horizon as in the linear MPC.

**Solvers** (:data:`NLP_SOLVERS`): ``ipopt`` (interior point, exact Hessian, warm-started primal
and dual) and ``sqp`` (CasADi's ``sqpmethod``, exact Hessian, with a QP solver: ``qrqp`` by
default, or ``osqp``), both warm-started from the previous solution shifted by one stage; and
``rti``, the real-time iteration (Diehl, Bock and Schloeder 2005): a Gauss-Newton SQP on the same
multiple-shooting NLP, ``iterations`` per step (1: the RTI scheme) from the previous solution
shifted by one stage, a cold start iterated to convergence. Each iteration linearises the RK4
step at every node -- ``F``, and its exact Jacobian by the chain rule through the four RK4 stages
from the analysis model's compiled ``dynamics`` and ``dynamics_jacobian`` mapped over the horizon
-- and solves the resulting QP (the cost is already least squares and the limits linear, so only
the dynamics are linearised) condensed onto the inputs with DAQP
(:class:`~spherectl.control.mpc.condensed.CondensedQp`, prestabilised by the LQR gain). Converged, it
equals IPOPT's solution (1e-5 N m, tested); one iteration a step costs 3.3 ms median at horizon
20 against IPOPT's 347 ms (``benchmarks/bench_mpc.py``). Its slacks are one per limit, as the
condensed linear route's. A
solve that does not converge (status not ``Solve_Succeeded`` / ``Solve_Succeeded``-like) falls
back to the saturated LQR and is recorded, as in the linear MPC.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ...exceptions import ParameterError, did_you_mean
from ...model.codegen import CompilerNotFoundError, compile_model
from ...model.sphere import ModelSpec, SphereModel, build_model
from ..lqr import N_INPUTS, N_STATES, STATE_INDEX
from ..schedule import GainSchedule
from .base import _MpcBase
from .condensed import CondensedQp
from .limits import MpcLimits
from .prediction import sqrt_psd

__all__ = ["NLP_SOLVERS", "NonlinearMpc"]

NLP_SOLVERS: tuple[str, ...] = ("ipopt", "sqp", "rti")
"""NLP solvers of the nonlinear MPC (module docstring)."""

_ANALYSIS_ROWS = ("heading", "lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                  "pendulum_pitch_rate", "tilt_rate")


class NonlinearMpc(_MpcBase):
    """Nonlinear MPC (module docstring) behind the :class:`~spherectl.simulation.controller.Controller` interface.

    Parameters
    ----------
    schedule : GainSchedule
        LQR schedule at the MPC's sample time (terminal cost, fallback, operating points).
    model : SphereModel
        Simulation-chart model it controls (torque drive and tilt).
    limits : MpcLimits
    horizon : int
        Stages ``N`` in [1, 500].
    solver : str
        One of :data:`NLP_SOLVERS`.
    qp_solver : str
        QP solver of ``sqp`` (``"qrqp"`` or ``"osqp"``).
    substeps : int
        RK4 steps per sample interval, >= 1.
    tol : float
        Convergence tolerance (IPOPT ``tol``; SQP ``tol_pr`` and ``tol_du``), > 0.
    max_iter : int
        Iteration limit, >= 1.
    compiled : bool
        Generate C for the NLP's functions and their derivatives and compile it (CasADi's
        ``jit`` with the system C compiler, ``-O1``: seconds at construction, ten times faster
        solves); False evaluates them in CasADi's virtual machine.

    Attributes
    ----------
    log : SolveLog
        One :class:`~spherectl.control.mpc.records.StepRecord` per call since :meth:`reset`.
    """

    _heading_about_turn = False  # the nonlinear model integrates the heading itself

    def __init__(self, schedule: GainSchedule, model: SphereModel, limits: MpcLimits, *, horizon: int = 20,
                 solver: str = "ipopt", qp_solver: str = "qrqp", substeps: int = 1, tol: float = 1e-6,
                 max_iter: int = 50, compiled: bool = True, iterations: int = 1):
        if solver not in NLP_SOLVERS:
            raise ParameterError(f"solver = {solver!r} is not one of {', '.join(NLP_SOLVERS)}"
                                 f"{did_you_mean(str(solver), NLP_SOLVERS)}")
        if qp_solver not in ("qrqp", "osqp"):
            raise ParameterError(f"qp_solver = {qp_solver!r} is not one of qrqp, osqp")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ParameterError(f"substeps = {substeps!r} must be an integer >= 1")
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
            raise ParameterError(f"tol = {tol!r} must be a finite number > 0")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ParameterError(f"max_iter = {max_iter!r} must be an integer >= 1")
        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or not 1 <= iterations <= 100:
            raise ParameterError(f"iterations = {iterations!r} must be an integer in [1, 100] (Gauss-Newton SQP "
                                 "iterations per step of solver 'rti')")
        self.solver_name, self.qp_solver, self.substeps = solver, qp_solver, int(substeps)
        self.tol, self.max_iter, self.iterations = float(tol), int(max_iter), int(iterations)
        self.compiled = bool(compiled)
        super().__init__(schedule, model, limits, horizon)
        weights = schedule.designs[0].weights
        ts = self.sample_time
        self._qd, self._rd = weights.Q * ts, weights.R * ts
        if solver == "rti":
            self._build_rti()
        else:
            self._build()

    # ------------------------------------------------------------------ problem
    def _build(self) -> None:
        n, ts, lim = self.horizon, self.sample_time, self.limits
        analysis = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
        names = analysis.state_names
        pvec = self.params.to_vector()
        radius = self.params.shell_radius
        z = ca.SX.sym("z", N_STATES)
        u = ca.SX.sym("u", N_INPUTS)
        vref = ca.SX.sym("vref")

        def plant_rate(zz, uu):
            full = [ca.SX(0)] * len(names)
            for name in _ANALYSIS_ROWS:
                full[names.index(name)] = zz[STATE_INDEX["heading_error" if name == "heading" else name]]
            xdot = analysis.dynamics(ca.vertcat(*full), uu, pvec, ca.DM.zeros(0, 1))
            out = [ca.SX(0)] * N_STATES
            for name in _ANALYSIS_ROWS:
                out[STATE_INDEX["heading_error" if name == "heading" else name]] = xdot[names.index(name)]
            return ca.vertcat(*out)

        h = ts / self.substeps
        zz = z
        for _ in range(self.substeps):
            k1 = plant_rate(zz, u)
            k2 = plant_rate(zz + 0.5 * h * k1, u)
            k3 = plant_rate(zz + 0.5 * h * k2, u)
            k4 = plant_rate(zz + h * k3, u)
            zz = zz + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        speed = radius * (z[STATE_INDEX["axle_rate"]] * ca.cos(z[STATE_INDEX["lean"]]) - z[STATE_INDEX["normal_rate"]] * ca.sin(z[STATE_INDEX["lean"]]))
        zz[STATE_INDEX["speed_error_integral"]] = z[STATE_INDEX["speed_error_integral"]] + ts * (speed - vref)
        step = ca.Function("step", [z, u, vref], [zz], ["z", "u", "vref"], ["z_next"])
        self.step_function = step

        soft = math.isfinite(lim.lean_deg)
        state_limits = [(name, deg) for name, deg in (("tilt", lim.tilt_deg), ("pendulum_pitch", lim.pendulum_pitch_deg))
                        if math.isfinite(deg)]
        n_slack = int(soft) + len(state_limits)  # slack rows: lean (if soft), then tilt, pitch
        sym = ca.MX.sym
        X, U = sym("X", N_STATES, n + 1), sym("U", N_INPUTS, n)
        S = sym("S", n_slack, n)
        # parameters: initial state, stage targets, torque targets, speed refs, previous input, P, heading weight
        p_z0, p_zref, p_uref = sym("z0", N_STATES), sym("zref", N_STATES, n + 1), sym("uref", N_INPUTS, n)
        p_vref, p_uprev, p_p, p_hw = sym("vref", 1, n), sym("uprev", N_INPUTS), sym("P", N_STATES, N_STATES), sym("hw")
        mask = np.ones(N_STATES)
        mask[STATE_INDEX["heading_error"]] = 0.0
        qd_rest = ca.DM(self._qd * np.outer(mask, mask))
        qh = float(self._qd[STATE_INDEX["heading_error"], STATE_INDEX["heading_error"]])
        e = X[:, :n] - p_zref[:, :n]
        du = U - p_uref
        cost = (ca.sum2(ca.sum1(e * ca.mtimes(qd_rest, e))) + qh * p_hw * ca.sumsqr(e[STATE_INDEX["heading_error"], :])
                + ca.sum2(ca.sum1(du * ca.mtimes(ca.DM(self._rd), du))))
        e_n = X[:, n] - p_zref[:, n]
        cost += ca.bilin(p_p, e_n, e_n)
        g = [ca.vec(X[:, 0] - p_z0), ca.vec(step.map(n)(X[:, :n], U, p_vref) - X[:, 1:])]
        lbg, ubg = [np.zeros(N_STATES * (n + 1))], [np.zeros(N_STATES * (n + 1))]
        rate = lim.torque_rate * ts
        for j in range(N_INPUTS):
            if math.isfinite(rate[j]):
                g.append(ca.vec(ca.horzcat(U[j, 0] - p_uprev[j], U[j, 1:] - U[j, :-1])))
                lbg.append(np.full(n, -rate[j]))
                ubg.append(np.full(n, rate[j]))
        if soft:
            lean, s_lean = X[STATE_INDEX["lean"], 1:].T, S[0, :].T
            bound = self.limits.tightened(lim.lean_deg)
            g += [lean - s_lean, -lean - s_lean]
            lbg += [np.full(2 * n, -np.inf)]
            ubg += [np.full(2 * n, bound)]
            cost += lim.lean_penalty_linear * ca.sum1(s_lean) + lim.lean_penalty_quadratic * ca.sumsqr(s_lean)
        for row, (name, deg) in enumerate(state_limits, start=int(soft)):
            value, s_row = X[STATE_INDEX[name], 1:].T, S[row, :].T
            g += [value - s_row, -value - s_row]
            lbg += [np.full(2 * n, -np.inf)]
            ubg += [np.full(2 * n, self.limits.tightened(deg))]
            cost += lim.state_penalty_linear * ca.sum1(s_row) + lim.state_penalty_quadratic * ca.sumsqr(s_row)
        g = ca.vertcat(*g)
        lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)
        w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(S))
        p = ca.vertcat(p_z0, ca.vec(p_zref), ca.vec(p_uref), ca.vec(p_vref), p_uprev, ca.vec(p_p), p_hw)
        nlp = {"x": w, "p": p, "f": cost, "g": g}
        jit = {"jit": True, "compiler": "shell", "jit_cleanup": True,
               "jit_options": {"flags": ["-O1"], "verbose": False}} if self.compiled else {}
        if self.solver_name == "ipopt":
            opts = {**jit, "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": self.tol,
                    "ipopt.max_iter": self.max_iter, "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                    "ipopt.mu_init": 1e-3, "ipopt.acceptable_tol": 1e-4}
            self._nlp = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        else:
            qp_opts = {"print_iter": False, "print_header": False, "print_info": False} if self.qp_solver == "qrqp" \
                else {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True}}
            opts = {**jit, "qpsol": self.qp_solver, "qpsol_options": {**qp_opts, "error_on_fail": False},
                    "print_time": False, "print_header": False, "print_iteration": False, "print_status": False,
                    "max_iter": self.max_iter, "tol_pr": self.tol, "tol_du": self.tol, "error_on_fail": False}
            self._nlp = ca.nlpsol("nmpc", "sqpmethod", nlp, opts)
        # variable bounds: torques (hard), slacks >= 0; states free (tilt and pitch: soft, above)
        lbx = -np.inf * np.ones((N_STATES, n + 1))
        ubx = np.inf * np.ones((N_STATES, n + 1))
        lbu = np.repeat(-lim.torque[:, None], n, axis=1)
        ubu = np.repeat(lim.torque[:, None], n, axis=1)
        self._lbw = np.concatenate([lbx.ravel(order="F"), lbu.ravel(order="F"), np.zeros(n_slack * n)])
        self._ubw = np.concatenate([ubx.ravel(order="F"), ubu.ravel(order="F"), np.full(n_slack * n, np.inf)])
        self._lbg, self._ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        self._nw = len(self._lbw)
        self._n_slack = n_slack
        self._state_slack_rows = slice(int(soft), n_slack)

    def _reset_solver(self) -> None:
        self._warm = None
        if getattr(self, "_qp", None) is not None:
            self._qp.lam = None

    # ------------------------------------------------------------------ solve
    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):
        if self.solver_name == "rti":
            return self._solve_rti(speed, dev, x0, u0, xref, uref, c, u_prev)
        n = self.horizon
        z0 = x0 + dev  # absolute, except heading_error and the integral (deviations by definition)
        zref = x0[:, None] + xref
        uabs = u0[:, None] + uref
        ts = self.sample_time
        # the integral's reference speed at each stage (c = Ts (v_ref[0] - v_ref[k]) in the linear model)
        vref = (self.table.shell_radius * x0[STATE_INDEX["axle_rate"]]) - c[STATE_INDEX["speed_error_integral"], :] / ts
        _, _, p_term, hw = self.models.at(speed)
        pvec = np.concatenate([z0, zref.ravel(order="F"), uabs.ravel(order="F"), vref, u_prev,
                               p_term.ravel(order="F"), [hw]])
        if self._warm is None:
            xg = np.repeat(z0[:, None], n + 1, axis=1)
            ug = np.repeat(np.clip(u0 - self.table.gain(speed) @ dev, -self.limits.torque, self.limits.torque)[:, None],
                           n, axis=1)
            w0 = np.concatenate([xg.ravel(order="F"), ug.ravel(order="F"), np.zeros(self._n_slack * n)])
            args = {}
        else:
            w_prev, lam_x, lam_g = self._warm
            w0 = self._shift(w_prev, z0)
            args = {"lam_x0": lam_x, "lam_g0": lam_g}
        w0 = np.clip(w0, self._lbw, self._ubw)
        sol = self._nlp(x0=w0, p=pvec, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg, **args)
        stats = self._nlp.stats()
        ok = bool(stats.get("success", False))
        status = "optimal" if ok else str(stats.get("return_status", "failed"))
        iterations = int(stats.get("iter_count", 0))
        seconds = float(stats.get("t_wall_total", math.nan))
        w = np.asarray(sol["x"]).ravel()
        if not ok:
            self._warm = None
            return None, status, iterations, seconds
        self._warm = (w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        u_first = w[N_STATES * (n + 1):N_STATES * (n + 1) + N_INPUTS]
        slack = w[(N_STATES + N_INPUTS) * n + N_STATES:].reshape((self._n_slack, n), order="F")[self._state_slack_rows]
        self._last_slack = float(np.max(slack)) if slack.size else 0.0
        return u_first, status, iterations, seconds

    def _shift(self, w: np.ndarray, z0: np.ndarray) -> np.ndarray:
        n = self.horizon
        xs = w[:N_STATES * (n + 1)].reshape((N_STATES, n + 1), order="F")
        us = w[N_STATES * (n + 1):N_STATES * (n + 1) + N_INPUTS * n].reshape((N_INPUTS, n), order="F")
        s = w[N_STATES * (n + 1) + N_INPUTS * n:].reshape((self._n_slack, n), order="F")
        xs = np.hstack([xs[:, 1:], xs[:, -1:]])
        xs[:, 0] = z0
        us = np.hstack([us[:, 1:], us[:, -1:]])
        s = np.hstack([s[:, 1:], s[:, -1:]])
        return np.concatenate([xs.ravel(order="F"), us.ravel(order="F"), s.ravel(order="F")])

    # ------------------------------------------------------------------ real-time iteration
    def _build_rti(self) -> None:
        """The Gauss-Newton SQP (module docstring): the analysis model's compiled ``dynamics`` and
        ``dynamics_jacobian``, mapped over the horizon, and the condensed QP."""
        if self.substeps != 1:
            raise ParameterError(f"substeps = {self.substeps} is not offered with solver 'rti' (one RK4 step per "
                                 "sample)")
        analysis = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
        names = analysis.state_names
        f, jac = analysis.dynamics, analysis.dynamics_jacobian
        if self.compiled:
            try:
                compiled = compile_model(analysis)
                f, jac = compiled.dynamics, compiled.dynamics_jacobian
            except CompilerNotFoundError:  # pragma: no cover - machines without a C compiler
                pass
        n = self.horizon
        self._f_map, self._j_map = f.map(n), jac.map(n)
        self.__dict__.pop("_rate_io", None)  # the buffers of the functions before
        self._full_rows = np.array([names.index(r) for r in _ANALYSIS_ROWS])  # analysis-state index of each row
        self._phys = np.array([STATE_INDEX["heading_error" if r == "heading" else r] for r in _ANALYSIS_ROWS])  # design index
        self._n_full = len(names)
        self._pvec = np.asarray(self.params.to_vector(), dtype=float)
        self._qp = CondensedQp(self, "daqp")
        self._warm = None

    def _rates(self, zp: np.ndarray, u: np.ndarray):
        """``(xdot (9, n), Jz (n, 9, 9), Ju (n, 9, 2))`` of the physical rows at the states *zp* (9, n).

        The mapped ``dynamics`` and ``dynamics_jacobian`` are evaluated through CasADi's buffer
        interface on arrays made once (:meth:`_rate_io`): the same functions on the same numbers as a
        call with numpy arguments, without converting them to and from ``DM`` four times a step."""
        io = self.__dict__.get("_rate_io") or self._rate_io()
        io["x"][:, self._full_rows] = zp.T  # column-major (nf, n): row k is node k's state
        io["u"][...] = u.T
        io["f"]()
        io["j"]()
        rows = self._full_rows
        a = io["A"].transpose(0, 2, 1)  # A (nf, n nf) column-major: [k, j, i] = A_k[i, j]
        b = io["B"].transpose(0, 2, 1)
        return io["xdot"].T[rows], a[:, rows][:, :, rows], b[:, rows]

    def _rate_io(self) -> dict:
        """The buffers of :meth:`_rates`: inputs and outputs as C arrays laid out as CasADi's column-major
        matrices (the parameters repeated on every node, as the mapped call broadcasts them), bound to
        the two functions' evaluation buffers (not pickled: made again on first use)."""
        n, nf = self.horizon, self._n_full
        io = {"x": np.zeros((n, nf)), "u": np.zeros((n, N_INPUTS)), "p": np.tile(self._pvec, (n, 1)),
              "xdot": np.zeros((n, nf)), "A": np.zeros((n, nf, nf)), "B": np.zeros((n, N_INPUTS, nf))}
        assert all(a.flags.c_contiguous for a in io.values())  # a buffer is read as its flat memory
        for fn, key, outputs in ((self._f_map, "f", ("xdot",)), (self._j_map, "j", ("A", "B"))):
            buf, evaluate = fn.buffer()
            for name in ("x", "u", "p"):  # "c", the constants, is empty (no buffer to bind)
                buf.set_arg(fn.index_in(name), memoryview(io[name].reshape(-1)))  # a flat view
            for name in outputs:
                buf.set_res(fn.index_out(name), memoryview(io[name].reshape(-1)))
            io[key], io[f"{key}_buffer"] = evaluate, buf
        self.__dict__["_rate_io"] = io
        return io

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_rate_io", None)  # CasADi's evaluation buffers do not pickle (made again on first use)
        return state

    def _step_linearised(self, z: np.ndarray, u: np.ndarray, vref: np.ndarray):
        """One RK4 step from every node and its exact derivative by the chain rule through the four
        stages: ``(F (10, n), A (n, 10, 10), B (n, 10, 2))`` (the integral row: forward Euler)."""
        h, n = self.sample_time, self.horizon
        phys = self._phys
        x = z[phys]
        nz = len(phys)
        eye = np.broadcast_to(np.hstack([np.eye(nz), np.zeros((nz, N_INPUTS))]), (n, nz, nz + N_INPUTS))
        ks, dks = [], []
        xs, dxs = x, eye
        for w in (0.5, 0.5, 1.0, None):  # the RK4 stages' step fractions (None: the last)
            k, jz, ju = self._rates(xs, u)
            dk = jz @ dxs
            dk[:, :, nz:] += ju
            ks.append(k)
            dks.append(dk)
            if w is not None:
                xs = x + w * h * k
                dxs = eye + w * h * dk
        fx = x + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        dfx = eye + h / 6.0 * (dks[0] + 2 * dks[1] + 2 * dks[2] + dks[3])
        f = np.empty((N_STATES, n))
        a = np.zeros((n, N_STATES, N_STATES))
        b = np.zeros((n, N_STATES, N_INPUTS))
        f[phys] = fx
        a[:, phys[:, None], phys[None, :]] = dfx[:, :, :nz]
        b[:, phys, :] = dfx[:, :, nz:]
        # speed-error integral: z+ = z + h (v - v_ref), v = r (axle_rate cos(lean) - normal_rate sin(lean))
        r = self.table.shell_radius
        i, lean, axle, normal = (STATE_INDEX["speed_error_integral"], STATE_INDEX["lean"], STATE_INDEX["axle_rate"], STATE_INDEX["normal_rate"])
        cl, sl = np.cos(z[lean]), np.sin(z[lean])
        v = r * (z[axle] * cl - z[normal] * sl)
        f[i] = z[i] + h * (v - vref)
        a[:, i, i] = 1.0
        a[:, i, lean] = h * r * (-z[axle] * sl - z[normal] * cl)
        a[:, i, axle] = h * r * cl
        a[:, i, normal] = -h * r * sl
        return f, a, b

    def _solve_rti(self, speed, dev, x0, u0, xref, uref, c, u_prev):
        n, ts = self.horizon, self.sample_time
        z0 = x0 + dev
        zref = x0[:, None] + xref
        uabs = u0[:, None] + uref
        vref = (self.table.shell_radius * x0[STATE_INDEX["axle_rate"]]) - c[STATE_INDEX["speed_error_integral"], :] / ts
        ad, bd, p_term, hw = self.models.at(speed)
        k = self.table.gain(speed)
        lp = sqrt_psd(p_term)
        w = hw * self._wh
        if self._warm is None:
            zbar = np.repeat(z0[:, None], n + 1, axis=1)
            ubar = np.repeat(np.clip(u0 - k @ dev, -self.limits.torque, self.limits.torque)[:, None], n, axis=1)
        else:  # the previous solution shifted by one stage
            zp, up = self._warm
            zbar = np.hstack([zp[:, 1:], zp[:, -1:]])
            ubar = np.hstack([up[:, 1:], up[:, -1:]])
        zbar[:, 0] = z0
        lim = self.limits.torque
        bounds = {name: self.limits.tightened(deg) for name, deg in (("tilt", self.limits.tilt_deg),
                                                               ("pendulum_pitch", self.limits.pendulum_pitch_deg),
                                                               ("lean", self.limits.lean_deg)) if math.isfinite(deg)}
        iterations, seconds = 0, 0.0
        # a cold start (no previous solution to shift) iterates to convergence, as real-time iteration
        # starts from a converged solution; afterwards `iterations` per step (1: the RTI scheme)
        cold = self._warm is None
        for _ in range(self.max_iter if cold else self.iterations):
            f, a, b = self._step_linearised(zbar[:, :n], ubar, vref)
            steps = np.zeros((N_INPUTS, n))
            steps[:, 1:] = np.diff(ubar, axis=1)
            values = {"Acl": a - b @ k, "Bd": b, "K": k, "Lp": lp, "terminal_target": lp @ (zref[:, n] - zbar[:, n]),
                      "x_init": np.zeros(N_STATES), "xref": (zref - zbar)[:, :n], "uref": uabs - ubar,
                      "c": f - zbar[:, 1:], "heading_weight": np.array(w),
                      "heading_target": w * (zref - zbar)[STATE_INDEX["heading_error"], :n],
                      "u_lo": -lim[:, None] - ubar, "u_hi": lim[:, None] - ubar, "u_prev": u_prev - ubar[:, 0],
                      "u_bar_steps": steps}
            for name, bound in bounds.items():
                values[f"{name}_lo"] = -bound - zbar[STATE_INDEX[name], 1:]
                values[f"{name}_hi"] = bound - zbar[STATE_INDEX[name], 1:]
            sol, status, qp_iters, qp_seconds = self._qp.solve_qp(values)
            iterations += qp_iters
            seconds += qp_seconds
            if sol is None:
                self._warm = None
                return None, status, iterations, seconds
            dz, du = self._qp.trajectories(sol, k)
            zbar = zbar + dz.T
            ubar = ubar + du.T
            if cold and max(np.max(np.abs(dz)), np.max(np.abs(du))) < self.tol:
                break
        self._warm = (zbar, ubar)
        return ubar[:, 0].copy(), "optimal", iterations, seconds

"""The MPC problems of spherectl written in do-mpc 5.1.2 (the fair peer of ``bench_mpc.py``, issue 19).

Both classes put do-mpc behind spherectl's controller interface by subclassing the MPC they mirror:
the measurement, the references along the horizon, the integrator, the fallback, the saturation and
the step log (wall time of the whole call, solver included) are spherectl's; only ``_solve`` is
do-mpc's ``MPC.make_step``. So each closed loop runs the same plant, the same references and the same
bookkeeping, and the step times differ only by the solver route.

**Same problem.** :class:`DoMpcNonlinear` states :class:`spherectl.control.mpc.nonlinear.NonlinearMpc`'s
IPOPT problem (multiple shooting on the RK4 step of the analysis-chart model, horizon ``N``) in
do-mpc's terms: a ``discrete`` model whose right-hand side is spherectl's own RK4 step function
(``NonlinearMpc.step_function``, the same CasADi expression), the stage cost
``|z - zref|^2_Qd(heading faded by hw) + |u - uref|^2_Rd`` and terminal ``|z_N - zref_N|^2_P`` with every
reference, ``P`` and ``hw`` as time-varying parameters (``tvp``), the torque limits as input bounds.
Two things do-mpc has no direct word for are written exactly, not approximated:

- the hard rate limit ``|u[k] - u[k-1]| <= rate Ts`` with ``u[-1]`` the input applied last: do-mpc's
  ``rterm`` only penalises the rate, so the state carries the previous input (``up[k+1] = u[k]``,
  ``up[0]`` = the input applied last) and two hard ``nl_cons`` bound ``u - up``;
- the soft state limits (lean; tilt, pendulum pitch: exact penalties) with spherectl's linear *and*
  quadratic slack cost on the states ``1..N``: do-mpc's own soft constraints cost the slack linearly
  and act on the states ``0..N-1``, so the slacks are extra inputs ``s >= 0`` costed in ``lterm``, and
  the constraint at stage ``k`` bounds the *next* state ``F(z[k], u[k])`` (= ``z[k+1]``).

IPOPT through do-mpc with do-mpc's defaults (MUMPS, no code generation, warm start from the previous
solution) except the tolerance, set to spherectl's IPOPT tolerance (``tol = 1e-6``), and printing off.

:class:`DoMpcLinear` is the linear MPC's sparse QP (:mod:`spherectl.control.mpc.sparse`: per-stage
slacks, the LQR's ``P`` through ``Lp``, the torque box about the operating torques) in do-mpc: a
``discrete`` model ``x+ = Ad x + Bd u + c`` with ``Ad`` (= ``Acl + Bd K``), ``Bd``, ``c`` and every
bound as ``tvp`` (the model is scheduled on the measured speed), solved by IPOPT (do-mpc's only NLP
solver for an MPC).
"""

from __future__ import annotations

import math
import warnings

import casadi as ca
import numpy as np

from spherectl.control.lqr import N_INPUTS, N_STATES, STATE_INDEX
from spherectl.control.mpc.base import LinearMpc
from spherectl.control.mpc.nonlinear import NonlinearMpc

with warnings.catch_warnings():  # do-mpc warns at import that its optional ONNX/OPC UA/torch parts are absent
    warnings.simplefilter("ignore")
    import do_mpc

__all__ = ["DoMpcNonlinear", "DoMpcLinear", "DO_MPC_VERSION"]

DO_MPC_VERSION = do_mpc.__version__


def _soft_limits(limits):
    """``[(state name, tightened bound [rad], linear, quadratic penalty)]`` in spherectl's slack order
    (lean first if soft, then tilt and pendulum pitch)."""
    out = []
    if math.isfinite(limits.lean_deg):
        out.append(("lean", limits.tightened(limits.lean_deg), limits.lean_penalty_linear, limits.lean_penalty_quadratic))
    for name, deg in (("tilt", limits.tilt_deg), ("pendulum_pitch", limits.pendulum_pitch_deg)):
        if math.isfinite(deg):
            out.append((name, limits.tightened(deg), limits.state_penalty_linear, limits.state_penalty_quadratic))
    return out


def _settings(mpc, horizon, ts, tol):
    mpc.settings.n_horizon = horizon
    mpc.settings.t_step = ts
    mpc.settings.n_robust = 0
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts.update({"ipopt.tol": tol})
    mpc.settings.supress_ipopt_output()


class DoMpcNonlinear(NonlinearMpc):
    """NonlinearMpc's IPOPT problem solved by do-mpc (module docstring). Arguments as NonlinearMpc's."""

    def __init__(self, schedule, model, limits, *, horizon=20, tol=1e-6):
        super().__init__(schedule, model, limits, horizon=horizon, solver="ipopt", tol=tol, compiled=False)
        n, ts, lim = self.horizon, self.sample_time, self.limits
        m = do_mpc.model.Model("discrete", "SX")
        z = m.set_variable("_x", "z", (N_STATES, 1))
        up = m.set_variable("_x", "up", (N_INPUTS, 1))
        u = m.set_variable("_u", "u", (N_INPUTS, 1))
        soft = _soft_limits(lim)
        s = m.set_variable("_u", "s", (len(soft), 1))
        zref = m.set_variable("_tvp", "zref", (N_STATES, 1))
        uref = m.set_variable("_tvp", "uref", (N_INPUTS, 1))
        vref = m.set_variable("_tvp", "vref")
        pvec = m.set_variable("_tvp", "P", (N_STATES * N_STATES, 1))
        hw = m.set_variable("_tvp", "hw")
        z_next = self.step_function(z, u, vref)
        m.set_rhs("z", z_next)
        m.set_rhs("up", u)
        m.setup()  # do-mpc replaces the symbols at setup: the costs and constraints take the model's own
        z, up, u, s = m.x["z"], m.x["up"], m.u["u"], m.u["s"]
        zref, uref, vref, pvec, hw = (m.tvp[name] for name in ("zref", "uref", "vref", "P", "hw"))
        z_next = self.step_function(z, u, vref)
        h = STATE_INDEX["heading_error"]
        mask = np.ones(N_STATES)
        mask[h] = 0.0
        qd_rest = ca.DM(self._qd * np.outer(mask, mask))
        e, du = z - zref, u - uref
        lterm = ca.bilin(qd_rest, e, e) + float(self._qd[h, h]) * hw * e[h] ** 2 + ca.bilin(ca.DM(self._rd), du, du)
        for j, (_, _, lin, quad) in enumerate(soft):
            lterm += lin * s[j] + quad * s[j] ** 2
        mterm = ca.bilin(ca.reshape(pvec, N_STATES, N_STATES), e, e)
        mpc = do_mpc.controller.MPC(m)
        _settings(mpc, n, ts, self.tol)
        mpc.set_objective(mterm=mterm, lterm=lterm)
        mpc.set_rterm(u=0.0, s=0.0)
        mpc.bounds["lower", "_u", "u"] = -lim.torque
        mpc.bounds["upper", "_u", "u"] = lim.torque
        mpc.bounds["lower", "_u", "s"] = np.zeros(len(soft))
        rate = lim.torque_rate * ts
        for j in range(N_INPUTS):
            if math.isfinite(rate[j]):
                mpc.set_nl_cons(f"rate_up_{j}", u[j] - up[j], ub=rate[j])
                mpc.set_nl_cons(f"rate_down_{j}", up[j] - u[j], ub=rate[j])
        for j, (name, bound, _, _) in enumerate(soft):
            value = z_next[STATE_INDEX[name]]  # the next state: spherectl bounds the states 1..N
            mpc.set_nl_cons(f"{name}_hi", value - s[j], ub=bound)
            mpc.set_nl_cons(f"{name}_lo", -value - s[j], ub=bound)
        self._tvp = mpc.get_tvp_template()
        mpc.set_tvp_fun(lambda t_now: self._tvp)
        mpc.setup()
        self._dompc, self._n_soft, self._started = mpc, len(soft), False

    def _reset_solver(self) -> None:
        super()._reset_solver()
        self._started = False

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):
        n, ts = self.horizon, self.sample_time
        z0 = x0 + dev
        zref = x0[:, None] + xref
        uabs = u0[:, None] + uref
        vref = (self.table.shell_radius * x0[STATE_INDEX["axle_rate"]]) - c[STATE_INDEX["speed_error_integral"], :] / ts
        _, _, p_term, hw = self.models.at(speed)
        tvp, pflat = self._tvp, p_term.ravel(order="F")
        for k in range(n + 1):
            tvp["_tvp", k, "zref"] = zref[:, k]
            tvp["_tvp", k, "uref"] = uabs[:, min(k, n - 1)]
            tvp["_tvp", k, "vref"] = vref[min(k, n - 1)]
            tvp["_tvp", k, "P"] = pflat
            tvp["_tvp", k, "hw"] = hw
        xa = np.concatenate([z0, u_prev])
        mpc = self._dompc
        if not self._started:  # the same cold start as NonlinearMpc's: every node at the measured state
            mpc.x0 = xa
            mpc.u0 = np.concatenate([np.clip(u0 - self.table.gain(speed) @ dev, -self.limits.torque,
                                             self.limits.torque), np.zeros(self._n_soft)])
            mpc.set_initial_guess()
            self._started = True
        out = mpc.make_step(xa).ravel()
        stats = mpc.solver_stats
        ok = bool(stats.get("success", False))
        return (out[:N_INPUTS] if ok else None, "optimal" if ok else str(stats.get("return_status", "failed")),
                int(stats.get("iter_count", 0)), float(stats.get("t_wall_total", math.nan)))


class DoMpcLinear(LinearMpc):
    """LinearMpc's sparse QP (route ``cvxpy``'s problem) solved by do-mpc with IPOPT (module docstring)."""

    def __init__(self, schedule, model, limits, *, horizon=30, tol=1e-6):
        super().__init__(schedule, model, limits, horizon=horizon, route="cvxpy", solver="osqp")
        n, ts, lim = self.horizon, self.sample_time, self.limits
        m = do_mpc.model.Model("discrete", "SX")
        x = m.set_variable("_x", "x", (N_STATES, 1))
        up = m.set_variable("_x", "up", (N_INPUTS, 1))
        u = m.set_variable("_u", "u", (N_INPUTS, 1))
        soft = _soft_limits(lim)
        s = m.set_variable("_u", "s", (len(soft), 1))
        tv = {name: m.set_variable("_tvp", name, shape) for name, shape in (
            ("Ad", (N_STATES * N_STATES, 1)), ("Bd", (N_STATES * N_INPUTS, 1)), ("c", (N_STATES, 1)),
            ("xref", (N_STATES, 1)), ("uref", (N_INPUTS, 1)), ("hw", (1, 1)), ("ht", (1, 1)),
            ("Lp", (N_STATES * N_STATES, 1)), ("tt", (N_STATES, 1)), ("u_lo", (N_INPUTS, 1)), ("u_hi", (N_INPUTS, 1)),
            ("s_lo", (len(soft), 1)), ("s_hi", (len(soft), 1)))}
        x_next = (ca.reshape(tv["Ad"], N_STATES, N_STATES) @ x + ca.reshape(tv["Bd"], N_STATES, N_INPUTS) @ u
                  + tv["c"])
        m.set_rhs("x", x_next)
        m.set_rhs("up", u)
        m.setup()  # do-mpc replaces the symbols at setup: the costs and constraints take the model's own
        x, up, u, s = m.x["x"], m.x["up"], m.u["u"], m.u["s"]
        tv = {name: m.tvp[name] for name in tv}
        x_next = (ca.reshape(tv["Ad"], N_STATES, N_STATES) @ x + ca.reshape(tv["Bd"], N_STATES, N_INPUTS) @ u
                  + tv["c"])
        wx, wu = ca.DM(self._wx), ca.DM(self._wu)
        h = STATE_INDEX["heading_error"]
        lterm = (ca.sumsqr(wx @ (x - tv["xref"])) + ca.sumsqr(wu @ (u - tv["uref"]))
                 + (tv["hw"] * x[h] - tv["ht"]) ** 2)
        for j, (_, _, lin, quad) in enumerate(soft):
            lterm += lin * s[j] + quad * s[j] ** 2
        mterm = ca.sumsqr(ca.reshape(tv["Lp"], N_STATES, N_STATES) @ x - tv["tt"])
        mpc = do_mpc.controller.MPC(m)
        _settings(mpc, n, ts, tol)
        mpc.set_objective(mterm=mterm, lterm=lterm)
        mpc.set_rterm(u=0.0, s=0.0)
        mpc.bounds["lower", "_u", "s"] = np.zeros(len(soft))
        mpc.set_nl_cons("u_hi", u - tv["u_hi"], ub=0.0)
        mpc.set_nl_cons("u_lo", tv["u_lo"] - u, ub=0.0)
        rate = lim.torque_rate * ts
        for j in range(N_INPUTS):
            if math.isfinite(rate[j]):
                mpc.set_nl_cons(f"rate_up_{j}", u[j] - up[j], ub=rate[j])
                mpc.set_nl_cons(f"rate_down_{j}", up[j] - u[j], ub=rate[j])
        for j, (name, _, _, _) in enumerate(soft):  # bounds on the next state, stages 1..N as the sparse QP's
            value = x_next[STATE_INDEX[name]]
            mpc.set_nl_cons(f"{name}_hi", value - s[j] - tv["s_hi"][j], ub=0.0)
            mpc.set_nl_cons(f"{name}_lo", tv["s_lo"][j] - value - s[j], ub=0.0)
        self._tvp = mpc.get_tvp_template()
        mpc.set_tvp_fun(lambda t_now: self._tvp)
        mpc.setup()
        self._dompc, self._soft, self._started = mpc, soft, False

    def _reset_solver(self) -> None:
        super()._reset_solver()
        self._started = False

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):
        n = self.horizon
        val = self._parameter_values(speed, dev, x0, u0, xref, uref, c, u_prev)
        ad = val["Acl"] + val["Bd"] @ val["K"]
        tvp = self._tvp
        for k in range(n + 1):
            kk = min(k, n - 1)
            tvp["_tvp", k, "Ad"] = ad.ravel(order="F")
            tvp["_tvp", k, "Bd"] = val["Bd"].ravel(order="F")
            tvp["_tvp", k, "c"] = val["c"][:, kk]
            tvp["_tvp", k, "xref"] = val["xref"][:, kk]
            tvp["_tvp", k, "uref"] = val["uref"][:, kk]
            tvp["_tvp", k, "hw"] = float(val["heading_weight"])
            tvp["_tvp", k, "ht"] = val["heading_target"][kk]
            tvp["_tvp", k, "Lp"] = val["Lp"].ravel(order="F")
            tvp["_tvp", k, "tt"] = val["terminal_target"]
            tvp["_tvp", k, "u_lo"] = val["u_lo"][:, kk]
            tvp["_tvp", k, "u_hi"] = val["u_hi"][:, kk]
            tvp["_tvp", k, "s_lo"] = [val[f"{name}_lo"][kk] for name, *_ in self._soft]
            tvp["_tvp", k, "s_hi"] = [val[f"{name}_hi"][kk] for name, *_ in self._soft]
        xa = np.concatenate([dev, val["u_prev"]])
        mpc = self._dompc
        if not self._started:
            mpc.x0 = xa
            mpc.u0 = np.concatenate([np.clip(-val["K"] @ dev, val["u_lo"][:, 0], val["u_hi"][:, 0]),
                                     np.zeros(len(self._soft))])
            mpc.set_initial_guess()
            self._started = True
        out = mpc.make_step(xa).ravel()
        stats = mpc.solver_stats
        ok = bool(stats.get("success", False))
        return (u0 + out[:N_INPUTS] if ok else None, "optimal" if ok else str(stats.get("return_status", "failed")),
                int(stats.get("iter_count", 0)), float(stats.get("t_wall_total", math.nan)))

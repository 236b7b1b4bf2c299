"""The condensed QP's structured solve against the route it replaced (issue 19).

:mod:`spherectl.control.mpc.structured`: the Hessian from the backward recursion instead of
``2 R' R``, and DAQP handed the LDP form ``M = A L^-T`` instead of factoring ``H`` itself. The QP
is the same, so the Hessian must equal ``2 R' R`` to rounding, every QP's solution the dense
route's to the solver's tolerance, and the closed-loop torques of a run in which the tilt limit
binds (horizons 30 and 60 with the design's 30-stage tail) the old route's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.condensed import STRUCTURED_FROM, CondensedQp
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.mpc.structured import condensed_hessian, ldp_gradient, ldp_model, ldp_rows


@pytest.fixture(scope="module")
def designed():
    config = load_mpc_config("controllers/mpc_cruise.toml")
    schedule, _ = design_mpc(sc.preset(), config)
    return config, schedule


def _values(mpc, speed, rng):
    n = mpc.horizon
    x0, u0 = mpc.table.trim(speed)
    dev = rng.normal(scale=0.05, size=10)
    xref = np.zeros((10, n + 1))
    xref[8] = rng.normal(scale=0.3)  # a heading target: the heading rows enter the gradient
    return mpc._parameter_values(speed, dev, x0, u0, xref, np.zeros((2, n)), np.zeros((10, n)), u0 + 0.1)


@pytest.mark.parametrize("horizon, tail", [(1, 0), (2, 0), (7, 3), (30, 30), (60, 30)])
def test_recursion_hessian_equals_r_transpose_r(designed, model, horizon, tail):
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=tail)
    new, old = CondensedQp(mpc, tail=tail, structured=True), CondensedQp(mpc, tail=tail, structured=False)
    rng = np.random.default_rng(horizon)
    for speed in (0.3, 2.0, 4.7):  # below the heading speed (fade 0), inside and at the grid's end
        values = _values(mpc, speed, rng)
        a, b = new._matrices(values), old._matrices(values)
        scale = float(np.max(np.abs(b["hmat"])))
        np.testing.assert_allclose(a["hmat"], b["hmat"], rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(a["a"], b["a"])
        # the LDP form without G, R or A: M [diag(sqrt h); L'] = A, L L' = H_V, the gradient 2 R' b
        ldp = ldp_model(new, values)
        ns = new.ns
        hvv = b["hmat"][ns:, ns:]
        back = np.hstack([ldp["m"][:, :ns] * np.sqrt(new.h_slack), ldp["m"][:, ns:] @ ldp["chol"].T])
        np.testing.assert_allclose(back, b["a"], rtol=0, atol=1e-10 * max(1.0, float(np.max(np.abs(b["a"])))))
        np.testing.assert_allclose(ldp["chol"] @ ldp["chol"].T, hvv, rtol=0, atol=1e-12 * scale)
        _, gvec, _, lo, hi = old._vectors(values, b)
        x0, u0 = new._free_response(values, ldp)
        grad = ldp_gradient(new, ldp, x0, u0, values)
        np.testing.assert_allclose(grad, gvec[ns:], rtol=0, atol=1e-11 * max(1.0, float(np.max(np.abs(gvec)))))
        assert float(np.max(np.abs(gvec[ns:]))) > 1e-4  # a gradient that is not zero
        lo2, hi2 = new._bounds(values, ldp["acl"], x0, u0)
        np.testing.assert_allclose(lo2, lo, rtol=0, atol=1e-13)
        np.testing.assert_allclose(hi2, hi, rtol=0, atol=1e-13)


def test_hessian_of_one_stage_by_hand():
    """N = 1: V = v_0 enters the cost as |Wu v_0|^2 (u_0 = v_0, x_0 carries no V) and through
    x_1 = Bd v_0 in the terminal cost: H = 2 (Ru + Bd' P Bd). Random matrices, not the robot's."""
    rng = np.random.default_rng(3)
    nx, nu = 4, 2
    acl, bd, k = rng.normal(size=(nx, nx)), rng.normal(size=(nx, nu)), rng.normal(size=(nu, nx))
    wx, wu, lp = rng.normal(size=(nx, nx)), rng.normal(size=(nu, nu)), rng.normal(size=(nx, nx))
    powers = np.stack([np.zeros((nx, nu)), bd])
    h = condensed_hessian(powers, acl, k, wx, wu, 0.7, 1, lp, 1)
    np.testing.assert_allclose(h, 2.0 * (wu.T @ wu + bd.T @ lp.T @ lp @ bd), rtol=1e-13)


def test_hessian_of_two_stages_by_hand():
    """N = 2, written out: x_1 = B v_0, u_1 = v_1 - K B v_0, x_2 = A B v_0 + B v_1."""
    rng = np.random.default_rng(5)
    nx, nu = 3, 1
    a, b, k = rng.normal(size=(nx, nx)), rng.normal(size=(nx, nu)), rng.normal(size=(nu, nx))
    wx, wu, lp = rng.normal(size=(nx, nx)), rng.normal(size=(nu, nu)), rng.normal(size=(nx, nx))
    w, hi = 0.4, 2
    eh = np.zeros((1, nx))
    eh[0, hi] = w
    # residual rows in (v_0, v_1): stage 0 -> Wu v_0; stage 1 -> Wx x_1, w x_1[h], Wu (v_1 - K x_1); terminal Lp x_2
    r = np.vstack([np.hstack([wu, np.zeros((nu, nu))]),
                   np.hstack([wx @ b, np.zeros((nx, nu))]), np.hstack([eh @ b, np.zeros((1, nu))]),
                   np.hstack([-wu @ k @ b, wu]), np.hstack([lp @ a @ b, lp @ b])])
    powers = np.stack([np.zeros((nx, nu)), b, a @ b])
    np.testing.assert_allclose(condensed_hessian(powers, a, k, wx, wu, w, hi, lp, 2), 2.0 * r.T @ r, rtol=1e-12)


def test_ldp_rows_carry_the_constraints_over():
    rng = np.random.default_rng(7)
    f = rng.normal(size=(6, 6))
    h = f @ f.T + np.eye(6)
    rows = rng.normal(size=(9, 6))
    chol, m = ldp_rows(h, rows)
    z = rng.normal(size=6)
    np.testing.assert_allclose(m @ (chol.T @ z), rows @ z, rtol=1e-12)  # the same constraint values at y = L' z
    np.testing.assert_allclose(chol @ chol.T, h, rtol=1e-13)


@pytest.mark.parametrize("horizon", [10, 60])
def test_every_qp_solution_equals_the_dense_routes(designed, model, horizon):
    """Single QPs, limits binding and not: the solutions agree to DAQP's tolerance (PRIMAL_TOL)."""
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=config.constraint_tail)
    rng = np.random.default_rng(11)
    active = 0
    for speed in (0.5, 2.0, 3.0, 4.5):
        for scale in (0.01, 0.3):  # small deviations: the LQR's solution; large: limits active
            values = _values(mpc, speed, rng)
            values["x_init"] = rng.normal(scale=scale, size=10)
            new = CondensedQp(mpc, tail=config.constraint_tail, structured=True)
            old = CondensedQp(mpc, tail=config.constraint_tail, structured=False)
            za, sa, *_ = new.solve_qp(values)
            zb, sb, *_ = old.solve_qp(values)
            assert sa == sb == "optimal"
            np.testing.assert_allclose(za, zb, rtol=0, atol=1e-7)
            active += int(np.count_nonzero(new.lam)) > 0
    assert active >= 2  # some of the QPs had active constraints


def test_the_default_is_structured_from_its_horizon(designed, model):
    """Structured at every horizon since the whole-array step (ldp_step.py) outran the dense route at 1..10."""
    config, schedule = designed
    assert STRUCTURED_FROM == 1
    for horizon, structured in ((1, True), (10, True), (19, True), (20, True), (60, True)):
        mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon)
        assert CondensedQp(mpc).structured is structured
        assert (horizon >= STRUCTURED_FROM) is structured


@pytest.mark.parametrize("horizon", [30, 60])
def test_closed_loop_torques_equal_the_dense_routes(designed, model, monkeypatch, horizon):
    """A 90 degree heading step at 3 m/s (the tilt limit binds) with the design's 30-stage tail."""
    config, schedule = designed
    params = sc.preset()
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)

    def ref(t):
        return sc.Reference(3.0, math.radians(90.0) if t >= 0.3 else 0.0)

    def run():
        mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=config.constraint_tail)
        traj = sc.Simulator(model, params).run(x0, 1.0, mpc, reference=ref)
        assert all(r.status == "optimal" for r in mpc.log.records)
        return traj.u

    u_new = run()
    original = CondensedQp.__init__
    monkeypatch.setattr(CondensedQp, "__init__", lambda self, *a, **kw: original(self, *a, **kw, structured=False))
    u_old = run()
    assert np.max(np.abs(u_new[:, 1])) > 0.5 * config.limits.torque[1]  # the tilt torque works hard
    np.testing.assert_allclose(u_new, u_old, rtol=0, atol=1e-7)

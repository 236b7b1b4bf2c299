"""The condensed QP's whole-array step (:mod:`spherectl.control.mpc.ldp_step`) against the dense route.

:class:`~spherectl.control.mpc.ldp_step.LdpStep` forms the LDP form of the condensed QP with the
stage loops replaced by doubling, closed-form Lyapunov sums and sliding-window views. Each piece is
held to the dense route of :class:`~spherectl.control.mpc.condensed.CondensedQp` (``structured=False``:
``G`` by the stage recursion, ``2 R' R``, the rows ``A``, the gradient ``2 R' b`` and the bounds): a
wrong power, a shifted Toeplitz window, a missing tail row or a sign of a slack entry changes
numbers these tests compare. The closed-loop torques against the route before issue 19 are in
``tests/test_mpc_structured.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import STATE_INDEX
from spherectl.control.mpc.condensed import CondensedQp
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.mpc.ldp_step import LdpStep, hessian_from_lyapunov, matrix_powers


@pytest.fixture(scope="module")
def designed():
    config = load_mpc_config("controllers/mpc_cruise.toml")
    schedule, _ = design_mpc(sc.preset(), config)
    return config, schedule


def _values(mpc, speed, rng, *, speed_steps=False):
    """Parameter values of the sparse problem at *speed*: a random deviation, a heading target, and with
    *speed_steps* a speed reference that changes along the horizon (offsets ``c`` on the integral)."""
    n = mpc.horizon
    x0, u0 = mpc.table.trim(speed)
    dev = rng.normal(scale=0.05, size=10)
    xref = np.zeros((10, n + 1))
    xref[STATE_INDEX["heading_error"]] = rng.normal(scale=0.3)
    c = np.zeros((10, n))
    if speed_steps:
        c[STATE_INDEX["speed_error_integral"]] = mpc.sample_time * rng.normal(scale=0.5, size=n)
    return mpc._parameter_values(speed, dev, x0, u0, xref, np.zeros((2, n)), c, u0 + 0.1)


def _dense(mpc, tail, values):
    old = CondensedQp(mpc, tail=tail, structured=False)
    mats = old._matrices(values)
    return old, mats, old._vectors(values, mats)


def test_matrix_powers_by_doubling_equal_repeated_products():
    rng = np.random.default_rng(1)
    a = rng.normal(scale=0.4, size=(5, 5))
    for count in (1, 2, 3, 4, 7, 16, 17, 61):
        powers = matrix_powers(a, count)
        assert powers.shape == (count, 5, 5)
        for m in range(count):
            np.testing.assert_allclose(powers[m], np.linalg.matrix_power(a, m), rtol=0, atol=1e-13)


def test_lyapunov_sums_equal_the_backward_recursion():
    """``Y_j = S_j Bd`` with ``S_(N-1) = P``, ``S_j = Q + A' S_(j+1) A``, written out as the recursion."""
    rng = np.random.default_rng(2)
    nx, nu, n = 4, 2, 9
    a, bd = rng.normal(scale=0.5, size=(nx, nx)), rng.normal(size=(nx, nu))
    q, p = rng.normal(size=(nx, nx)), rng.normal(size=(nx, nx))
    q, p = q @ q.T, p @ p.T
    apow = matrix_powers(a, n + 1)
    powers = np.concatenate([np.zeros((1, nx, nu)), apow[:n] @ bd])
    s, expected = p, np.empty((n, nx, nu))
    expected[n - 1] = p @ bd
    for j in range(n - 2, -1, -1):
        s = q + a.T @ s @ a
        expected[j] = s @ bd
    np.testing.assert_allclose(hessian_from_lyapunov(apow, powers, q, p, n), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("horizon, tail", [(1, 0), (2, 0), (2, 5), (7, 3), (30, 30), (60, 30)])
def test_model_part_equals_the_dense_route(designed, model, horizon, tail):
    """``L L' = H_V``, ``M [diag(sqrt h); L'] = A`` row for row (the input, rate, soft and tail rows) and
    ``G`` over the horizon, at speeds below the heading speed, inside and at the grid's end."""
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=tail)
    new = CondensedQp(mpc, tail=tail, structured=True)
    step = LdpStep(new)
    rng = np.random.default_rng(horizon + 10 * tail)
    for speed in (0.3, 2.0, 4.7):
        values = _values(mpc, speed, rng)
        _, dense, _ = _dense(mpc, tail, values)
        lp = values["Lp"]
        for kept in (True, False):
            mod = step.model(values["Acl"], values["Bd"], values["K"], lp.T @ lp, float(values["heading_weight"]),
                             kept=kept)
            ns = new.ns
            scale = float(np.max(np.abs(dense["hmat"])))
            np.testing.assert_allclose(mod["chol"] @ mod["chol"].T, dense["hmat"][ns:, ns:], rtol=0, atol=1e-12 * scale)
            back = np.hstack([mod["m"][:, :ns] * np.sqrt(new.h_slack), mod["m"][:, ns:] @ mod["chol"].T])
            assert back.shape == dense["a"].shape
            np.testing.assert_allclose(back, dense["a"], rtol=0, atol=1e-10 * max(1.0, float(np.max(np.abs(dense["a"])))))
            np.testing.assert_allclose(mod["g"], dense["g"][1:].reshape(horizon * 10, -1), rtol=0, atol=1e-13)


def test_kept_models_are_their_own_and_scratch_is_reused(designed, model):
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=12, constraint_tail=4)
    step = LdpStep(CondensedQp(mpc, tail=4, structured=True))
    args = [mpc._step_model(v)[:5] for v in (1.0, 3.0)]
    first = step.model(*args[0])
    m_first = first["m"].copy()
    scratch_a = step.model(*args[1], kept=False)
    scratch_b = step.model(*args[0], kept=False)
    assert scratch_a["m"] is scratch_b["m"]  # one scratch set
    np.testing.assert_array_equal(first["m"], m_first)  # a kept model is not overwritten by later ones
    np.testing.assert_array_equal(scratch_b["m"], first["m"])
    np.testing.assert_array_equal(scratch_b["chol"], first["chol"])
    assert not np.allclose(step.model(*args[1])["m"], first["m"])  # another speed, another model


@pytest.mark.parametrize("horizon, tail", [(1, 0), (7, 3), (30, 30)])
@pytest.mark.parametrize("offsets", ["none", "speed_steps", "general"])
def test_step_vectors_equal_the_dense_route(designed, model, horizon, tail, offsets):
    """The gradient (``L f_V = 2 R' b``), the bounds and the free response over the horizon and the tail,
    with no model offsets, the speed reference's offsets on the integral (the Toeplitz product) and
    offsets on other states too (the recursion)."""
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=tail)
    new = CondensedQp(mpc, tail=tail, structured=True)
    step = new.ldp_step()
    rng = np.random.default_rng(3 + horizon)
    for speed in (0.3, 2.5):
        values = _values(mpc, speed, rng, speed_steps=offsets == "speed_steps")
        if offsets == "general":
            values["c"] = rng.normal(scale=1e-3, size=values["c"].shape)
        for name, *_ in new.soft:  # bounds that differ stage by stage: the tail must keep the last one
            values[f"{name}_lo"] = values[f"{name}_lo"] - rng.uniform(0.0, 0.01, size=horizon)
            values[f"{name}_hi"] = values[f"{name}_hi"] + rng.uniform(0.0, 0.01, size=horizon)
        old, dense, (_, gvec, _, lo, hi) = _dense(mpc, tail, values)
        lp = values["Lp"]
        mod = step.model(values["Acl"], values["Bd"], values["K"], lp.T @ lp, float(values["heading_weight"]))
        soft_lo = np.array([values[f"{name}_lo"] for name, *_ in new.soft])
        soft_hi = np.array([values[f"{name}_hi"] for name, *_ in new.soft])
        f, lo2, hi2, x = step.vectors(mod, values["x_init"], values["c"], values["xref"], values["uref"],
                                      values["heading_target"], lp.T @ values["terminal_target"], values["u_lo"].T,
                                      values["u_hi"].T, values["u_prev"], soft_lo, soft_hi)
        ns = new.ns
        np.testing.assert_allclose(mod["chol"] @ f[ns:], gvec[ns:], rtol=0,
                                   atol=1e-11 * max(1.0, float(np.max(np.abs(gvec)))))
        assert float(np.max(np.abs(gvec[ns:]))) > 1e-4
        np.testing.assert_allclose(f[:ns] * np.sqrt(new.h_slack), new.g_slack, rtol=1e-14)
        x_old, _ = old._free_response(values, dense)
        np.testing.assert_allclose(x[:horizon + 1], x_old, rtol=0, atol=1e-13)
        if tail:
            x_tail = old._tail_free(values["Acl"], x_old[horizon], values["c"][:, -1])
            np.testing.assert_allclose(x[horizon + 1:], x_tail, rtol=0, atol=1e-13)
        big = 1e30
        lo, hi = np.maximum(lo, -big), np.minimum(hi, big)
        lo[:ns] *= np.sqrt(new.h_slack)
        hi[:ns] = np.minimum(hi[:ns] * np.sqrt(new.h_slack), big)
        np.testing.assert_allclose(lo2, lo, rtol=0, atol=1e-13)
        np.testing.assert_allclose(hi2, hi, rtol=0, atol=1e-13)


def test_one_bound_over_the_stages_equals_the_bound_per_stage(designed, model):
    """The controller hands each softened limit as one ``(nsoft, 1)`` column; the same bounds per stage
    give the same rows (the tail included)."""
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=10, constraint_tail=6)
    step = CondensedQp(mpc, tail=6, structured=True).ldp_step()
    rng = np.random.default_rng(9)
    values = _values(mpc, 2.0, rng)
    lp = values["Lp"]
    mod = step.model(values["Acl"], values["Bd"], values["K"], lp.T @ lp, float(values["heading_weight"]))
    lo_col, hi_col = -rng.uniform(0.1, 0.2, size=(step.nsoft, 1)), rng.uniform(0.1, 0.2, size=(step.nsoft, 1))
    common = (mod, values["x_init"], values["c"], values["xref"], values["uref"], values["heading_target"],
              lp.T @ values["terminal_target"], values["u_lo"].T, values["u_hi"].T, values["u_prev"])
    a = step.vectors(*common, lo_col, hi_col)
    b = step.vectors(*common, np.repeat(lo_col, 10, axis=1), np.repeat(hi_col, 10, axis=1))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_controller_step_equals_the_qp_of_its_parameter_values(designed, model):
    """``LinearMpc`` calls the whole-array step with the schedule interpolated on one stacked table and
    ``P`` instead of ``Lp``: its torques equal those of the dense QP of the same parameter values, on a
    state that drives the tilt torque onto its rate limit, with a previewed speed step (offsets ``c``)."""
    config, schedule = designed
    params = sc.preset()
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=30, constraint_tail=30)
    x = sc.InitialCondition(speed=2.0, lean_deg=8.0).state(model, params)
    reference = sc.previewed(lambda t: sc.Reference(2.0 if t < 0.2 else 2.6, math.radians(20.0)))
    captured = {}
    original = mpc._solve

    def keep(*args):
        captured["args"] = args
        return original(*args)

    mpc._solve = keep
    u = mpc(0.0, x, reference(0.0))
    t, speed, m, dev, x0, u0, xref, uref, c, u_prev = captured["args"]
    assert np.any(c != 0.0)  # the previewed speed step enters as offsets
    values = mpc._parameter_values(speed, dev, x0, u0, xref, uref, c, u_prev)
    dense = CondensedQp(mpc, tail=30, structured=False)
    z, status, *_ = dense.solve_qp(values)
    assert status == "optimal"
    u_dense = np.clip(u0 - values["K"] @ dev + z[dense.ns:dense.ns + 2], -config.limits.torque, config.limits.torque)
    np.testing.assert_allclose(u, u_dense, rtol=0, atol=1e-7)
    step = config.limits.torque_rate[1] * mpc.sample_time
    assert abs(abs(u[1] - u_prev[1]) - step) < 1e-7  # the tilt torque on its rate limit: not the LQR's law


def test_step_values_give_every_parameter_value_of_the_sparse_problem(designed, model):
    """What the controller hands the condensed QP (``StepValues``) reads, entry by entry, as
    ``_parameter_values`` (the lazy ``Lp``, terminal target and per-stage bounds included): a recorder
    of ``solve_qp``'s values (the dense ``data``) sees the QP of before."""
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=8, constraint_tail=5)
    mpc._condensed_qp()
    rng = np.random.default_rng(4)
    for speed in (0.3, 2.2):
        x0, u0 = mpc.table.trim(speed)
        args = (speed, rng.normal(scale=0.05, size=10), x0, u0, rng.normal(scale=0.1, size=(10, 9)),
                rng.normal(scale=0.1, size=(2, 8)), np.zeros((10, 8)), u0 + 0.2)
        plain, lazy = mpc._parameter_values(*args), mpc._step_values(*args)
        for key, value in plain.items():
            np.testing.assert_array_equal(np.asarray(lazy[key], dtype=float), np.asarray(value, dtype=float), err_msg=key)
        assert set(plain) <= set(lazy)
        with pytest.raises(KeyError):
            lazy["no_such_entry"]
        old = CondensedQp(mpc, tail=5, structured=False)
        for a, b in zip(old.data(dict(plain, model_key=None)), old.data(lazy)):
            np.testing.assert_array_equal(a, b)


def test_a_copied_or_pickled_step_still_forms_the_qp(designed, model):
    """The step's Toeplitz rows are views of its buffers; a pickled or deep-copied step (the scenario
    pool sends controllers to worker processes) must make them views of *its* buffers again, or it
    would copy out the numbers of the model it had when it was copied."""
    import copy
    import pickle

    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=9, constraint_tail=4)
    step = CondensedQp(mpc, tail=4, structured=True).ldp_step()
    first, second = mpc._step_model(1.0)[:5], mpc._step_model(3.5)[:5]
    step.model(*first, kept=False)  # the buffers now hold the first model
    expected = step.model(*second)
    for other in (pickle.loads(pickle.dumps(step)), copy.deepcopy(step)):
        got = other.model(*second)
        for key in ("m", "g", "chol"):
            np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
        assert np.shares_memory(other._g_view, other._rev)

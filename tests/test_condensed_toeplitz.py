"""The condensed QP's block-Toeplitz condensing against the stage recursion it replaced (issue 19).

For one prediction model the condensed matrices are now gathered from the powers ``Acl^m Bd``
(:meth:`CondensedQp._toeplitz`); a per-stage model (3-D ``Acl``, the nonlinear MPC's) still takes the
stage recursion ``G[k+1] = Acl[k] G[k] + Bd[k]`` and the tail's ``Acl^j G[N]``. Handing the same model
as N identical stages therefore runs the old arithmetic on the same QP: the two must agree to
rounding, and so must the MPC's torques along a closed-loop run in which the limits bind.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.condensed import CondensedQp
from spherectl.control.mpc.design import design_mpc, load_mpc_config


@pytest.fixture(scope="module")
def designed():
    config = load_mpc_config("controllers/mpc_cruise.toml")
    schedule, _ = design_mpc(sc.preset(), config)
    return config, schedule


def _values(mpc, speed, rng):
    acl, bd, k, lp, w, _ = mpc._prediction_model(speed)
    n = mpc.horizon
    x0, u0 = mpc.table.trim(speed)
    dev = rng.normal(scale=0.05, size=10)
    xref, uref, c = np.zeros((10, n + 1)), np.zeros((2, n)), np.zeros((10, n))
    return mpc._parameter_values(speed, dev, x0, u0, xref, uref, c, u0 + 0.1)


@pytest.mark.parametrize("horizon, tail", [(1, 0), (7, 0), (30, 30), (60, 30), (12, 3)])
def test_toeplitz_condensing_equals_the_stage_recursion(designed, model, horizon, tail):
    config, schedule = designed
    mpc = sc.LinearMpc(schedule, model, config.limits, horizon=horizon, constraint_tail=tail)
    qp = CondensedQp(mpc, tail=tail)
    rng = np.random.default_rng(horizon)
    for speed in (0.3, 2.0, 4.7):
        values = _values(mpc, speed, rng)
        staged = dict(values, Acl=np.broadcast_to(values["Acl"], (horizon, 10, 10)),
                      Bd=np.broadcast_to(values["Bd"], (horizon, 10, 2)))
        fast, slow = qp._matrices(values), qp._matrices(staged)
        for name in ("g", "r", "hmat", "a"):
            scale = max(1.0, float(np.max(np.abs(slow[name]))))
            np.testing.assert_allclose(fast[name], slow[name], rtol=0, atol=1e-12 * scale, err_msg=name)
        assert fast["a"].shape[0] == slow["a"].shape[0] > 0
        # G is the prediction: stage 1 is Bd in block 0, stage 2 is (Acl Bd, Bd)
        if horizon >= 2:
            np.testing.assert_allclose(fast["g"][1][:, :2], values["Bd"], atol=1e-15)
            np.testing.assert_allclose(fast["g"][2][:, :2], values["Acl"] @ values["Bd"], atol=1e-14)
            np.testing.assert_allclose(fast["g"][2][:, 2:4], values["Bd"], atol=1e-15)
            assert not np.any(fast["g"][1][:, 2:])


def test_closed_loop_torques_equal_the_stage_recursions(designed, model, monkeypatch):
    """A 90 degree heading step at 3 m/s (the tilt limit binds) with the design's tail."""
    config, schedule = designed
    params = sc.preset()
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)

    def ref(t):
        return sc.Reference(3.0, math.radians(90.0) if t >= 0.3 else 0.0)

    def run():
        mpc = sc.LinearMpc(schedule, model, config.limits, horizon=30, constraint_tail=config.constraint_tail)
        traj = sc.Simulator(model, params).run(x0, 1.0, mpc, reference=ref)
        return traj.u, mpc

    u_fast, mpc = run()
    assert all(r.status == "optimal" for r in mpc.log.records)
    original = CondensedQp._matrices

    def staged(self, values):
        n = self.n
        return original(self, dict(values, Acl=np.broadcast_to(values["Acl"], (n, 10, 10)),
                                   Bd=np.broadcast_to(values["Bd"], (n, 10, 2))))

    monkeypatch.setattr(CondensedQp, "_matrices", staged)
    u_slow, _ = run()
    assert np.max(np.abs(u_fast[:, 1])) > 0.5 * config.limits.torque[1]  # the tilt torque works hard
    np.testing.assert_allclose(u_fast, u_slow, rtol=0, atol=1e-7)

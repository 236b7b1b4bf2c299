"""benchmarks/dompc_peer.py states spherectl's MPC problems in do-mpc (the fair peer of bench_mpc.py,
issue 19): its first torques must be spherectl's on the same problem. Needs the bench extra (do-mpc)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc

pytest.importorskip("do_mpc")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from dompc_peer import DoMpcLinear, DoMpcNonlinear  # noqa: E402


@pytest.fixture(scope="module")
def problem():
    params = sc.preset()
    cfg = sc.load_mpc_config(Path(__file__).resolve().parent.parent / "controllers" / "mpc_cruise.toml")
    schedule, _ = sc.design_mpc(params, cfg)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    return params, cfg, schedule, model


@pytest.mark.parametrize("lean_deg, speed", [(5.0, 3.0), (-2.0, 1.5)])
def test_dompc_nmpc_first_torques_are_spherectl_ipopts(problem, lean_deg, speed):
    """From two initial states (from the 5 deg lean at 3 m/s the tilt torque sits at its 3 N m limit),
    both IPOPT solutions, at a tight tolerance, agree to 1e-6 N m."""
    params, cfg, schedule, model = problem
    x0 = sc.InitialCondition(speed=speed, lean_deg=lean_deg).state(model, params)
    ref = sc.Reference(speed, 0.0)
    # tight tolerances on both: the same problem must give the same optimum, not two nearby stopping points
    peer = DoMpcNonlinear(schedule, model, cfg.limits, horizon=10, tol=1e-10)
    ours = sc.NonlinearMpc(schedule, model, cfg.limits, horizon=10, solver="ipopt", compiled=False, tol=1e-10,
                           max_iter=200)
    u_peer, u_ours = peer(0.0, x0, ref), ours(0.0, x0, ref)
    assert peer.log.records[0].status == "optimal" and not peer.log.records[0].fallback
    np.testing.assert_allclose(u_peer, u_ours, atol=1e-6)
    assert np.max(np.abs(u_ours)) > 0.1  # a real torque, not a trivial zero


def test_dompc_linear_first_torques_are_the_sparse_qps(problem):
    params, cfg, schedule, model = problem
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    ref = sc.Reference(3.0, 0.0)
    peer = DoMpcLinear(schedule, model, cfg.limits, horizon=15)
    ours = sc.LinearMpc(schedule, model, cfg.limits, horizon=15, route="cvxpy", solver="clarabel", eps=1e-9)
    u_peer, u_ours = peer(0.0, x0, ref), ours(0.0, x0, ref)
    assert peer.log.records[0].status == "optimal"
    np.testing.assert_allclose(u_peer, u_ours, atol=1e-4)  # IPOPT stays ~4e-6 inside an active limit
    # a second step from the same state after the first: still the same problem (warm start, u_prev)
    u2_peer, u2_ours = peer(0.02, x0, ref), ours(0.02, x0, ref)
    np.testing.assert_allclose(u2_peer, u2_ours, atol=1e-4)

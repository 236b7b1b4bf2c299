"""Tests of the nonlinear MPC: agreement with the linear MPC near trim, limits, fallback, errors."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.base import LinearMpc
from spherectl.control.mpc.limits import MpcLimits
from spherectl.control.mpc.nonlinear import NonlinearMpc


@pytest.fixture(scope="module")
def schedule():
    cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0,
                              speeds=(0.0, 0.25, 1.0, 2.0, 3.0, 4.0))
    return sc.design_schedule(sc.preset(), cfg)


def test_nmpc_agrees_with_linear_mpc_for_small_deviations(schedule, model):
    # 0.2 deg of lean at 3 m/s: the nonlinear prediction differs from the linear one to second
    # order in the deviation, so the first torques agree to a small fraction of their size;
    # at 20 deg the nonlinear terms must show
    limits = MpcLimits(1e3, 1e3)
    lin = LinearMpc(schedule, model, limits, horizon=8, route="cvxpy", solver="clarabel", eps=1e-9)
    nl = NonlinearMpc(schedule, model, limits, horizon=8, solver="ipopt", tol=1e-10, compiled=False)
    ref = sc.Reference(3.0, 0.0)
    x_small = sc.InitialCondition(speed=3.0, lean_deg=0.2).state(model, sc.preset())
    u_lin, u_nl = lin(0.0, x_small, ref), nl(0.0, x_small, ref)
    assert nl.log.records[-1].status == "optimal"
    du = u_lin - schedule.table().trim(3.0)[1]
    assert np.max(np.abs(du)) > 0.05  # the deviation moves the torques
    np.testing.assert_allclose(u_nl, u_lin, atol=0.02 * np.max(np.abs(du)))
    lin.reset()
    nl.reset()
    x_big = sc.InitialCondition(speed=3.0, lean_deg=20.0).state(model, sc.preset())
    assert np.max(np.abs(nl(0.0, x_big, ref) - lin(0.0, x_big, ref))) > 0.05 * np.max(np.abs(lin(0.0, x_big, ref)))


def test_nmpc_sqp_matches_ipopt_and_falls_back(schedule, model):
    limits = MpcLimits(10.0, 10.0, tilt_deg=2.0)
    x0 = sc.InitialCondition(speed=2.0, lean_deg=1.0).state(model, sc.preset())
    ref = sc.Reference(2.0, 0.0)
    a = NonlinearMpc(schedule, model, limits, horizon=6, solver="ipopt", tol=1e-9, compiled=False)
    b = NonlinearMpc(schedule, model, limits, horizon=6, solver="sqp", tol=1e-9, compiled=False)
    np.testing.assert_allclose(a(0.0, x0, ref), b(0.0, x0, ref), atol=1e-4)
    # tilt beyond its limit: the exact penalty keeps the NLP feasible, the slack is recorded
    x_bad = sc.InitialCondition(speed=2.0, tilt_deg=8.0).state(model, sc.preset())
    a.reset()
    a(0.0, x_bad, ref)
    assert not a.log.records[0].fallback and a.log.records[0].state_slack > np.radians(5.0)
    # a solver that cannot converge (one iteration): saturated LQR, recorded
    c = NonlinearMpc(schedule, model, limits, horizon=6, solver="ipopt", max_iter=1, compiled=False)
    u = c(0.0, x_bad, ref)
    lqr = sc.ScheduledLqr(schedule.table(), model)
    assert c.log.records[0].fallback and c.log.records[0].reason
    np.testing.assert_allclose(u, lqr(0.0, x_bad, ref), atol=1e-12)


def test_nmpc_errors(schedule, model):
    limits = MpcLimits(10.0, 10.0)
    with pytest.raises(sc.ParameterError, match="solver = 'snopt' is not one of ipopt, sqp"):
        NonlinearMpc(schedule, model, limits, solver="snopt")
    with pytest.raises(sc.ParameterError, match="qp_solver = 'gurobi' is not one of qrqp, osqp"):
        NonlinearMpc(schedule, model, limits, qp_solver="gurobi")
    with pytest.raises(sc.ParameterError, match="substeps = 0 must be an integer >= 1"):
        NonlinearMpc(schedule, model, limits, substeps=0)


@pytest.mark.parametrize("case", ["free", "tilt_limit"])
def test_rti_converged_equals_ipopt(schedule, model, case):
    """The real-time iteration's Gauss-Newton SQP, iterated to convergence (its cold start), solves
    the same NLP as IPOPT: the cost is a sum of squares, the limits linear, only the dynamics are
    linearised, so the fixed point is the NLP's KKT point (the RK4 step's Jacobian by the chain rule
    is exact). One iteration from the cold guess is far off (2.3 N m at horizon 20 in the first case): the test
    would catch an RTI that stopped early or a wrong derivative."""
    if case == "free":
        limits = MpcLimits(10.0, 10.0, drive_torque_rate=150.0, tilt_torque_rate=150.0)
        x0 = sc.InitialCondition(speed=3.0, lean_deg=3.0, tilt_deg=2.0).state(model, sc.preset())
        ref = sc.Reference(3.0, 0.3, 0.2)
    else:  # the predicted tilt pressed against a 2 deg limit by a 90 deg heading step
        limits = MpcLimits(10.0, 10.0, tilt_deg=2.0)
        x0 = sc.InitialCondition(speed=3.0, tilt_deg=1.5).state(model, sc.preset())
        ref = sc.Reference(3.0, np.radians(90.0))
    ipopt = NonlinearMpc(schedule, model, limits, horizon=10, solver="ipopt", tol=1e-10, max_iter=200,
                         compiled=False)
    rti = NonlinearMpc(schedule, model, limits, horizon=10, solver="rti", tol=1e-9)
    u_ipopt, u_rti = ipopt(0.0, x0, ref), rti(0.0, x0, ref)
    assert ipopt.log.records[-1].status == rti.log.records[-1].status == "optimal"
    assert rti.log.records[-1].state_slack < 1e-8
    if case == "tilt_limit":
        free = NonlinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=10, solver="rti", tol=1e-9)
        assert np.max(np.abs(free(0.0, x0, ref) - u_rti)) > 0.5  # the limit binds
    np.testing.assert_allclose(u_rti, u_ipopt, atol=1e-5)
    one = NonlinearMpc(schedule, model, limits, horizon=10, solver="rti", max_iter=1)
    assert np.max(np.abs(one(0.0, x0, ref) - u_ipopt)) > 1e-3  # a single iteration from the cold guess is not


def test_rti_honours_hard_limits_in_closed_loop(schedule, model):
    # the linear MPC's test case: a 90 deg heading step at 3 m/s with a 12 deg tilt stop and
    # 150 N m/s torque rates, which the saturated LQR violates
    from spherectl.control.mpc.design import limit_violations

    limits = MpcLimits(10.0, 10.0, drive_torque_rate=150.0, tilt_torque_rate=150.0, tilt_deg=12.0,
                       pendulum_pitch_deg=30.0, lean_deg=10.0)
    sim = sc.Simulator(model, sc.preset(), options=sc.SimulationOptions(output_step=0.005))
    ref = sc.previewed(lambda t: sc.Reference(3.0, np.radians(90.0) if t >= 0.2 else 0.0))
    rti = NonlinearMpc(schedule, model, limits, horizon=20, solver="rti")
    traj = sim.run(sc.InitialCondition(speed=3.0).state(model, sc.preset()), 3.0, rti, reference=ref)
    m = limit_violations(traj, limits, rti.sample_time)
    assert traj.status == "completed" and m["hard_limits_honoured"], m["violations"]
    assert m["peak_tilt_deg"] > 0.8 * limits.tilt_deg and np.degrees(traj.signal("heading")[-1]) > 20.0
    assert not rti.log.fallbacks
    with pytest.raises(sc.ParameterError, match=r"iterations = 0 must be an integer in \[1, 100\]"):
        NonlinearMpc(schedule, model, limits, horizon=5, solver="rti", iterations=0)


def test_rti_rates_through_buffers_equal_the_mapped_call_bit_for_bit(schedule, model):
    """``_rates`` evaluates the mapped dynamics and Jacobian through CasADi's buffer interface: the
    same numbers, bit for bit, as calling the mapped Functions with numpy arguments (a wrong layout
    of the column-major buffers -- a transposed block, the parameters not repeated on every node --
    gives other numbers), also after a pickle round trip (the buffers are made again)."""
    nmpc = NonlinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=7, solver="rti", compiled=False)
    n, nf, rows = nmpc.horizon, nmpc._n_full, nmpc._full_rows
    rng = np.random.default_rng(3)

    def by_call(zp, u):
        full = np.zeros((nf, n))
        full[rows] = zp
        c = np.zeros((0, n))
        xdot = np.asarray(nmpc._f_map(full, u, nmpc._pvec, c))[rows]
        a, b = nmpc._j_map(full, u, nmpc._pvec, c)
        a = np.asarray(a).reshape(nf, n, nf).transpose(1, 0, 2)[:, rows][:, :, rows]
        b = np.asarray(b).reshape(nf, n, 2).transpose(1, 0, 2)[:, rows]
        return xdot, a, b

    copy = None
    for trial in range(20):
        zp, u = 0.3 * rng.normal(size=(len(rows), n)), rng.normal(size=(2, n))
        expected = by_call(zp, u)
        for got in (nmpc._rates(zp, u), copy._rates(zp, u) if copy is not None else nmpc._rates(zp, u)):
            for e, g in zip(expected, got):
                assert e.shape == g.shape
                assert np.array_equal(e, g) and np.all(np.signbit(e) == np.signbit(g))
        assert np.any(expected[1][1] != expected[1][0])  # the nodes differ: a node-mixing layout would show
        copy = pickle.loads(pickle.dumps(nmpc))

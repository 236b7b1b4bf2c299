"""The linear MPC's softened state limits, quantitatively, on every route, against an independent QP.

With a state already beyond its limit the violation is unavoidable and the penalty decides how
much of it the MPC keeps against the torque it spends. The documented problem
(:mod:`spherectl.control.mpc.base`, :mod:`spherectl.control.mpc.condensed`), written here again in
cvxpy from the public design data (the grid design's ``Ad``, ``Bd``, ``K``, ``P``, ``Q Ts``,
``R Ts``; limits tightened by ``state_margin``):

* sparse routes (``cvxpy``, ``osqp_direct``): one slack per stage ``k = 1..N``, each costing
  ``w1 s[k] + w2 s[k]^2``;
* ``condensed``: one slack per limit, the largest violation over the horizon, costing
  ``N (w1 s + w2 s^2)``;

(``w1, w2`` = ``state_penalty_linear, state_penalty_quadratic`` for tilt and pendulum pitch,
``lean_penalty_linear, lean_penalty_quadratic`` for the lean). At horizon 1 the three routes solve
the same QP: their first move, their recorded slack and the documented cost of their solution
must equal the independent optimum. At horizon 6 each route must equal its own formulation. The
weights are small enough that the violation is a trade-off (halving either weight moves the
optimum by far more than the tolerance, asserted), so a penalty of the wrong size cannot hide.
"""

from __future__ import annotations

import dataclasses
import math

import cvxpy as cp
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.condensed import PRIMAL_TOL
from spherectl.control import Reference, measure
from spherectl.control.lqr import DESIGN_STATES
from spherectl.control.mpc import CondensedQp, LinearMpc, MpcLimits, previewed

SPEED = 3.0
ROUTES = [("condensed", "daqp"), ("osqp_direct", "osqp"), ("cvxpy", "clarabel")]
TOL_U = 2e-5
"""[N m] agreement of first moves (the solvers run at 1e-9)."""

CASES = {
    # the state limited, its limit, the limit [deg], the initial state beyond it (above the upper
    # bound, or below the lower one), penalty weights (linear, quadratic)
    "tilt": ("tilt", "tilt_deg", 2.0, {"tilt_deg": 6.0}, (2.0, 10.0)),
    "tilt_below": ("tilt", "tilt_deg", 2.0, {"tilt_deg": -6.0}, (2.0, 10.0)),
    "pendulum_pitch": ("pendulum_pitch", "pendulum_pitch_deg", 3.0, {"pendulum_pitch_deg": 8.0}, (2.0, 10.0)),
    "lean": ("lean", "lean_deg", 1.0, {"lean_deg": 3.0}, (2.0, 10.0)),
    "lean_below": ("lean", "lean_deg", 1.0, {"lean_deg": -3.0}, (2.0, 10.0)),
}


@pytest.fixture(scope="module")
def schedule():
    cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0,
                              speeds=(0.0, 0.25, 1.0, 2.0, 3.0, 4.0))
    return sc.design_schedule(sc.preset(), cfg)


def _limits(case, w1, w2):
    state, field, deg, _, _ = CASES[case]
    if state == "lean":
        return MpcLimits(1e6, 1e6, lean_deg=deg, lean_penalty_linear=w1, lean_penalty_quadratic=w2)
    return MpcLimits(1e6, 1e6, **{field: deg}, state_penalty_linear=w1, state_penalty_quadratic=w2)


def _deviation(schedule, model, x):
    """The design-state deviation the MPC forms (heading reference 0, integrator 0)."""
    m = measure(x, model, sc.preset())
    x_trim, _ = schedule.table().trim(SPEED)
    dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x_trim
    dev[DESIGN_STATES.index("heading_error")] = m["heading"]
    dev[DESIGN_STATES.index("speed_error_integral")] = 0.0
    return dev, x_trim


def independent_qp(schedule, dev, x_trim, case, horizon, w1, w2, *, condensed, tail=0, tail_stages=1,
                   stage_speeds=None):
    """The documented QP written from the design data; ``(u0 + u[0], slack value(s), cost)``. With
    *tail* stages the limit also holds along ``x[N+j] = (Ad - Bd K)^j x[N]``, with its own slack
    at one stage's weight (condensed route only). *stage_speeds* (``N + 1`` of them): a previewed
    speed reference, whose stage operating points relative to the first stage's are the targets,
    and whose change feeds the integrator, ``c[k] = Ts (v_ref[0] - v_ref[k])``."""
    design = schedule.designs[list(schedule.speeds).index(SPEED)]
    ts = schedule.config.sample_time
    qd, rd = design.weights.Q * ts, design.weights.R * ts
    ad, bd, p = design.Ad, design.Bd, design.P_discrete
    _, u_trim = schedule.table().trim(SPEED)
    state, field, deg, _, _ = CASES[case]
    i = DESIGN_STATES.index(state)
    bound = math.radians(deg) * (1.0 - 0.05)  # the default state_margin
    n = horizon
    x, u = cp.Variable((n + 1, len(DESIGN_STATES))), cp.Variable((n, 2))
    s = cp.Variable(1 if condensed else n, nonneg=True)
    table = schedule.table()
    speeds = [SPEED] * (n + 1) if stage_speeds is None else list(stage_speeds)
    x_ref = np.array([table.trim(v)[0] - table.trim(speeds[0])[0] for v in speeds])
    u_ref = np.array([table.trim(v)[1] - table.trim(speeds[0])[1] for v in speeds])
    c = np.zeros((n, len(DESIGN_STATES)))
    c[:, DESIGN_STATES.index("speed_error_integral")] = [ts * (speeds[0] - v) for v in speeds[:n]]
    cons = [x[0] == dev]
    cost = 0
    for k in range(n):
        cons.append(x[k + 1] == ad @ x[k] + bd @ u[k] + c[k])
        cost += cp.quad_form(x[k] - x_ref[k], qd) + cp.quad_form(u[k] - u_ref[k], rd)
        sk = s[0] if condensed else s[k]
        cons += [x_trim[i] + x[k + 1, i] <= bound + sk, x_trim[i] + x[k + 1, i] >= -bound - sk]
    cost += cp.quad_form(x[n] - x_ref[n], 0.5 * (p + p.T))
    stages = n if condensed else 1
    penalty = stages * (w1 * cp.sum(s) + w2 * cp.sum_squares(s))
    if tail:
        acl = ad - bd @ design.K_discrete
        s_tail = cp.Variable(nonneg=True)
        x_tail = x[n]
        for _ in range(tail):
            x_tail = acl @ x_tail + c[n - 1]
            cons += [x_trim[i] + x_tail[i] <= bound + s_tail, x_trim[i] + x_tail[i] >= -bound - s_tail]
        penalty = penalty + tail_stages * (w1 * s_tail + w2 * cp.square(s_tail))
    prob = cp.Problem(cp.Minimize(cost + penalty), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return u_trim + u.value[0], np.asarray(s.value), float(prob.value)


def _x0(model, case):
    p = sc.preset()
    kw = dict(CASES[case][3])
    op = sc.straight_rolling(p, SPEED)
    kw.setdefault("pendulum_pitch_deg", math.degrees(op.pendulum_pitch))
    return sc.InitialCondition(speed=SPEED, **kw).state(model, p)


def _documented_cost_horizon_one(schedule, dev, x_trim, u, case, w1, w2):
    """The cost of the first move *u* at horizon 1, and its slack (the violation it leaves)."""
    design = schedule.designs[list(schedule.speeds).index(SPEED)]
    ts = schedule.config.sample_time
    _, u_trim = schedule.table().trim(SPEED)
    du = u - u_trim
    x1 = design.Ad @ dev + design.Bd @ du
    i = DESIGN_STATES.index(CASES[case][0])
    slack = max(0.0, abs(x_trim[i] + x1[i]) - math.radians(CASES[case][2]) * 0.95)
    cost = (dev @ design.weights.Q @ dev * ts + du @ design.weights.R @ du * ts + x1 @ design.P_discrete @ x1
            + w1 * slack + w2 * slack ** 2)
    return cost, slack


@pytest.mark.parametrize("case", sorted(CASES))
def test_horizon_one_routes_equal_the_documented_penalty(schedule, model, case):
    x0 = _x0(model, case)
    dev, x_trim = _deviation(schedule, model, x0)
    w1, w2 = CASES[case][4]
    u_ref, s_ref, cost_ref = independent_qp(schedule, dev, x_trim, case, 1, w1, w2, condensed=True)
    assert s_ref[0] > math.radians(1.0)  # an unavoidable violation, by more than a degree
    # the weights decide: halving either moves the optimum far beyond the tolerance
    for half in ((0.5 * w1, w2), (w1, 0.5 * w2)):
        u_half, _, _ = independent_qp(schedule, dev, x_trim, case, 1, *half, condensed=True)
        assert np.max(np.abs(u_half - u_ref)) > 100 * TOL_U
    for route, solver in ROUTES:
        mpc = LinearMpc(schedule, model, _limits(case, w1, w2), horizon=1, route=route, solver=solver, eps=1e-9,
                        max_iter=50000)
        u = mpc(0.0, x0, Reference(SPEED, 0.0))
        rec = mpc.log.records[-1]
        assert rec.status == "optimal" and not rec.fallback, route
        assert rec.iterations >= 1 and 0.0 < rec.solver_seconds < 1.0, route  # the solver's own report
        np.testing.assert_allclose(u, u_ref, atol=TOL_U, err_msg=route)
        cost, slack = _documented_cost_horizon_one(schedule, dev, x_trim, u, case, w1, w2)
        assert slack == pytest.approx(s_ref[0], abs=1e-6), route
        assert cost == pytest.approx(cost_ref, rel=1e-6), route
        # the recorded slack is that of the tilt and pitch limits only
        expected = 0.0 if CASES[case][0] == "lean" else s_ref[0]
        assert rec.state_slack == pytest.approx(expected, abs=1e-6), route


@pytest.mark.parametrize("case", ["tilt", "lean_below"])
def test_longer_horizon_each_route_solves_its_documented_problem(schedule, model, case):
    horizon = 6
    x0 = _x0(model, case)
    dev, x_trim = _deviation(schedule, model, x0)
    w1, w2 = CASES[case][4]
    per_stage = independent_qp(schedule, dev, x_trim, case, horizon, w1, w2, condensed=False)
    largest = independent_qp(schedule, dev, x_trim, case, horizon, w1, w2, condensed=True)
    assert np.max(np.abs(per_stage[0] - largest[0])) > 100 * TOL_U  # the two formulations differ here
    for route, solver in ROUTES:
        mpc = LinearMpc(schedule, model, _limits(case, w1, w2), horizon=horizon, route=route, solver=solver,
                        eps=1e-9, max_iter=50000)
        u = mpc(0.0, x0, Reference(SPEED, 0.0))
        rec = mpc.log.records[-1]
        assert rec.status == "optimal" and not rec.fallback, route
        u_ref, s_ref, _ = largest if route == "condensed" else per_stage
        np.testing.assert_allclose(u, u_ref, atol=TOL_U, err_msg=route)
        if CASES[case][0] != "lean":
            assert rec.state_slack == pytest.approx(float(np.max(s_ref)), abs=1e-6), route


def test_constraint_tail_slack_costs_one_stage(schedule, model):
    # tilt 6 deg against a 2 deg limit, horizon 3 and a 10-stage tail: the LQR continuation is still
    # beyond the limit after the horizon, so the tail's own slack is used and priced
    horizon, tail = 3, 10
    x0 = _x0(model, "tilt")
    dev, x_trim = _deviation(schedule, model, x0)
    w1, w2 = CASES["tilt"][4]
    u_ref, _, _ = independent_qp(schedule, dev, x_trim, "tilt", horizon, w1, w2, condensed=True, tail=tail)
    u_no_tail, _, _ = independent_qp(schedule, dev, x_trim, "tilt", horizon, w1, w2, condensed=True)
    u_heavy_tail, _, _ = independent_qp(schedule, dev, x_trim, "tilt", horizon, w1, w2, condensed=True, tail=tail,
                                        tail_stages=2)
    assert np.max(np.abs(u_ref - u_no_tail)) > 100 * TOL_U  # the tail matters
    assert np.max(np.abs(u_ref - u_heavy_tail)) > 100 * TOL_U  # and so does its weight
    mpc = LinearMpc(schedule, model, _limits("tilt", w1, w2), horizon=horizon, route="condensed", solver="daqp",
                    constraint_tail=tail)
    u = mpc(0.0, x0, Reference(SPEED, 0.0))
    assert mpc.log.records[-1].status == "optimal"
    np.testing.assert_allclose(u, u_ref, atol=TOL_U)


def test_condensed_qp_defaults_build_the_plain_problem(schedule, model):
    # built directly with its defaults: DAQP with its own iteration limit, no tail, one slack per
    # softened limit; the same problem as the MPC's own (tail 0) for the same step
    mpc = LinearMpc(schedule, model, MpcLimits(10.0, 10.0, tilt_deg=2.0, lean_deg=5.0), horizon=4)
    qp = CondensedQp(mpc)
    # DAQP with its own iteration limit and the route's primal tolerance (1e-9: at DAQP's 1e-6 a
    # tilt-limit row was left violated by 8.8e-7 rad, condensed.PRIMAL_TOL)
    assert PRIMAL_TOL == 1e-9
    assert qp.solver_name == "daqp" and qp.settings == {"primal_tol": PRIMAL_TOL} and qp.tail == 0
    assert qp.ns == 2 and qp.nz == 2 + 2 * 4
    assert CondensedQp(mpc, iter_limit=7, tail=3).settings == {"primal_tol": PRIMAL_TOL, "iter_limit": 7}
    assert CondensedQp(mpc, tail=3).ns == 4  # the tail's own slack per limit
    with pytest.raises(sc.ParameterError):
        CondensedQp(mpc, solver="osqp")


def test_previewed_speed_change_with_the_tail(schedule, model):
    # the speed reference steps 3 -> 4 m/s two stages ahead, the pendulum beyond its pitch limit:
    # stage targets, the integrator's offsets c[k] = Ts (v_ref[0] - v_ref[k]) along the horizon and
    # along the LQR tail (whose pitch the integrator drives), on every route
    horizon, tail = 4, 30
    x0 = _x0(model, "pendulum_pitch")
    dev, x_trim = _deviation(schedule, model, x0)
    w1, w2 = CASES["pendulum_pitch"][4]
    ts = schedule.config.sample_time
    reference = previewed(lambda t: Reference(SPEED if t < 1.5 * ts else 4.0, 0.0))
    stage_speeds = [SPEED, SPEED] + [4.0] * (horizon - 1)
    flat = independent_qp(schedule, dev, x_trim, "pendulum_pitch", horizon, w1, w2, condensed=True, tail=tail)[0]
    for route, solver in ROUTES:
        kw = {"constraint_tail": tail} if route == "condensed" else {}
        expected = independent_qp(schedule, dev, x_trim, "pendulum_pitch", horizon, w1, w2, condensed=route == "condensed",
                                  stage_speeds=stage_speeds, **({"tail": tail} if route == "condensed" else {}))[0]
        mpc = LinearMpc(schedule, model, _limits("pendulum_pitch", w1, w2), horizon=horizon, route=route, solver=solver,
                        eps=1e-9, max_iter=50000, **kw)
        u = mpc(0.0, x0, reference(0.0))
        assert mpc.log.records[-1].status == "optimal", route
        np.testing.assert_allclose(u, expected, atol=TOL_U, err_msg=route)
    assert np.max(np.abs(expected - flat)) > 100 * TOL_U  # the preview matters
    # and the tail's own offset does (measured 0.13 N m with the integrator's offset reversed there)

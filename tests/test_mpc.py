"""Tests of the linear MPC: LQR equivalence, stage-wise references, limits in closed loop, fallback, errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.base import LinearMpc
from spherectl.control.mpc.limits import MpcLimits
from spherectl.control.mpc.prediction import PreviewReference, previewed
from spherectl.control.mpc.design import MpcConfig, limit_violations, load_mpc_config

FREE = MpcLimits(1e6, 1e6)  # torque limits that never bind, nothing else limited


@pytest.fixture(scope="module")
def schedule():
    cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0,
                              speeds=(0.0, 0.25, 1.0, 2.0, 3.0, 4.0))
    return sc.design_schedule(sc.preset(), cfg)


def _state(model, **kw):
    return sc.InitialCondition(**kw).state(model, sc.preset())


@pytest.mark.parametrize("route,solver,tail", [("osqp_direct", "osqp", 0), ("cvxpy", "clarabel", 0),
                                               ("condensed", "daqp", 0), ("condensed", "daqp", 30)])
@pytest.mark.parametrize("yaw_rate", [0.0, 0.3])
def test_unconstrained_mpc_reproduces_the_lqr(schedule, model, route, solver, tail, yaw_rate):
    # Bellman: with the DARE solution P as terminal cost the finite-horizon optimum is u = -K x at
    # every stage, for any horizon; at a grid speed Ad, Bd, P and K are the grid design's exactly.
    # Tolerance 1e-4 N m: the solvers' tolerance (eps 1e-8) on torques of a few N m. In a turn
    # (yaw rate 0.3 rad/s, its operating point as feedforward) the heading target moves with the
    # turn the model's heading deviation is taken about: counting that turn twice in the targets
    # (as an earlier version did) moves them by up to 0.37 N m.
    lqr = sc.ScheduledLqr(schedule.table().replace(limits=(1e6, 1e6)), model)  # unsaturated LQR
    ref = sc.Reference(3.0, 0.2, yaw_rate)
    for x0 in (_state(model, speed=3.0, lean_deg=2.0), _state(model, speed=3.0, lean_deg=-1.0, tilt_deg=3.0)):
        for horizon in (3, 12):
            mpc = LinearMpc(schedule, model, FREE, horizon=horizon, route=route, solver=solver, eps=1e-8,
                            max_iter=20000, constraint_tail=tail)
            lqr.reset()
            u_lqr = lqr(0.0, x0, ref)
            u_mpc = mpc(0.0, x0, ref)
            assert mpc.log.records[-1].status == "optimal"
            assert np.max(np.abs(u_lqr)) > 0.5  # the state is far enough from trim for a real test
            np.testing.assert_allclose(u_mpc, u_lqr, atol=1e-4)


def test_terminal_cost_matters(schedule, model):
    # without the LQR's P (here: a short horizon with the terminal weight scaled away) the first
    # move differs from the LQR's: the equivalence above is not a coincidence of the weights
    x0 = _state(model, speed=3.0, lean_deg=2.0)
    mpc = LinearMpc(schedule, model, FREE, horizon=3, route="cvxpy", solver="clarabel", eps=1e-8)
    mpc.models = dataclasses.replace(mpc.models, P=mpc.models.P * 0.0)
    lqr = sc.ScheduledLqr(schedule.table().replace(limits=(1e6, 1e6)), model)
    assert np.max(np.abs(mpc(0.0, x0, sc.Reference(3.0, 0.0)) - lqr(0.0, x0, sc.Reference(3.0, 0.0)))) > 0.05


def test_reference_used_stage_by_stage(schedule, model):
    # a speed step 0.2 s ahead: with the preview the MPC acts now; repeating the first value
    # along the horizon (no preview) would leave it at the LQR's torque for holding 2 m/s
    x0 = _state(model, speed=2.0)
    fn = lambda t: sc.Reference(2.0 if t < 0.2 else 3.0, 0.0)  # noqa: E731
    mpc = LinearMpc(schedule, model, FREE, horizon=20, route="cvxpy", solver="clarabel", eps=1e-8)
    u_preview = mpc(0.0, x0, previewed(fn)(0.0))
    mpc.reset()
    u_flat = mpc(0.0, x0, sc.Reference(2.0, 0.0))
    lqr = sc.ScheduledLqr(schedule.table().replace(limits=(1e6, 1e6)), model)
    np.testing.assert_allclose(u_flat, lqr(0.0, x0, sc.Reference(2.0, 0.0)), atol=1e-4)
    assert u_preview[0] < u_flat[0] - 0.2  # more negative drive torque: starts accelerating forward early
    # and a heading reference ramp: stage k gets heading + yaw_rate k Ts
    mpc.reset()
    stages = mpc._stage_references(0.0, sc.Reference(2.0, 0.1, 0.5))
    assert [round(s.heading, 12) for s in stages[:3]] == [0.1, round(0.1 + 0.5 * 0.02, 12), round(0.1 + 1.0 * 0.02, 12)]


def test_hard_limits_honoured_in_nonlinear_closed_loop(schedule, model):
    # a 90 deg heading step at 3 m/s: the saturated LQR tilts past the 12 deg stop and changes the
    # tilt torque at 500 N m/s; the MPC keeps tilt, torques and torque rates within their hard
    # limits on the nonlinear plant, without falling back
    limits = MpcLimits(10.0, 10.0, drive_torque_rate=150.0, tilt_torque_rate=150.0, tilt_deg=12.0,
                       pendulum_pitch_deg=30.0, lean_deg=10.0)
    sim = sc.Simulator(model, sc.preset(), options=sc.SimulationOptions(output_step=0.005))
    ref = lambda t: sc.Reference(3.0, math.radians(90.0) if t >= 0.2 else 0.0)  # noqa: E731
    x0 = _state(model, speed=3.0)
    lqr = sc.ScheduledLqr(schedule.table(), model)
    t_lqr = sim.run(x0, 2.0, lqr, reference=ref)
    lqr_metrics = limit_violations(t_lqr, limits, 0.02)
    assert lqr_metrics["violations"]["tilt_deg"] > 0.5  # the limits really bind
    assert lqr_metrics["violations"]["tilt_torque_rate_nm_s"] > 100.0
    mpc = LinearMpc(schedule, model, limits, horizon=15)
    t_mpc = sim.run(x0, 2.0, mpc, reference=ref)
    m = limit_violations(t_mpc, limits, mpc.sample_time)
    assert t_mpc.status == "completed"
    assert m["hard_limits_honoured"], m["violations"]
    assert m["peak_tilt_deg"] > 0.8 * limits.tilt_deg  # it does use the tilt it may
    assert np.degrees(t_mpc.signal("heading")[-1]) > 10.0  # and turns (16 deg after 1.8 s)
    assert not mpc.log.fallbacks


def test_state_limits_are_exact_penalties(schedule, model):
    # a turn that presses the predicted tilt against its (tightened) limit: while the hard
    # problem is feasible, the L1-penalised soft problem returns its solution -- the slack is
    # zero and the torques do not depend on the penalty weights once they exceed the multiplier
    x0 = _state(model, speed=3.0, tilt_deg=1.5)
    ref = sc.Reference(3.0, math.radians(90.0))
    free = MpcLimits(10.0, 10.0)
    limited = [dataclasses.replace(free, tilt_deg=2.0, state_penalty_linear=w, state_penalty_quadratic=w)
               for w in (1e3, 1e6)]
    u_free = LinearMpc(schedule, model, free, horizon=15, route="cvxpy", solver="clarabel", eps=1e-9)(0.0, x0, ref)
    runs = []
    for lim in limited:
        mpc = LinearMpc(schedule, model, lim, horizon=15, route="cvxpy", solver="clarabel", eps=1e-9)
        runs.append((mpc(0.0, x0, ref), mpc.log.records[-1]))
    (u_a, rec_a), (u_b, rec_b) = runs
    assert rec_a.status == rec_b.status == "optimal" and not rec_a.fallback
    assert rec_a.state_slack < 1e-7 and rec_b.state_slack < 1e-7
    assert np.max(np.abs(u_a - u_free)) > 1.0  # the tilt limit does bind (10 N m unlimited, 5 N m here)
    np.testing.assert_allclose(u_a, u_b, atol=1e-5)


def test_unreachable_state_limit_stays_feasible_and_is_recorded(schedule, model):
    # tilt already beyond the tilt limit: no input brings it back in one sample; with hard state
    # constraints the QP would be infeasible and the step would go to the LQR; with the exact
    # penalty it is solved, the prediction's slack is recorded, and the MPC brings the tilt back
    limits = MpcLimits(10.0, 10.0, tilt_deg=2.0)
    mpc = LinearMpc(schedule, model, limits, horizon=10)
    x0 = _state(model, speed=2.0, tilt_deg=8.0)
    mpc(0.0, x0, sc.Reference(2.0, 0.0))
    rec = mpc.log.records[0]
    assert rec.status == "optimal" and not rec.fallback
    assert rec.state_slack > math.radians(5.0)  # 8 deg against 1.9 deg (2 deg less the 5 % margin)
    traj = sc.Simulator(model, sc.preset()).run(x0, 1.0, mpc, reference=sc.Reference(2.0, 0.0))
    assert traj.status == "completed" and abs(np.degrees(traj.signal("tilt")[-1])) < 2.0
    assert mpc.log.statistics()["steps_with_state_slack"] >= 1


@pytest.mark.parametrize("route,solver", [("condensed", "daqp"), ("osqp_direct", "osqp")])
def test_fallback_on_solver_failure_and_loop_continues(schedule, model, route, solver):
    # an iteration limit the solver cannot meet (DAQP from a cold start needs one iteration per
    # slack bound at zero, OSQP's ADMM far more): every step falls back to the saturated LQR, is
    # recorded with its reason, and the loop goes on
    limits = MpcLimits(10.0, 10.0, tilt_deg=12.0)
    mpc = LinearMpc(schedule, model, limits, horizon=10, max_iter=1, route=route, solver=solver)
    x0 = _state(model, speed=2.0, lean_deg=3.0)
    lqr = sc.ScheduledLqr(schedule.table(), model)
    u = mpc(0.0, x0, sc.Reference(2.0, 0.0))
    rec = mpc.log.records[0]
    assert rec.fallback and rec.status == "max_iterations" and "max_iterations" in rec.reason
    assert math.isnan(rec.state_slack)
    np.testing.assert_allclose(u, lqr(0.0, x0, sc.Reference(2.0, 0.0)), atol=1e-12)  # first step: no rate history
    traj = sc.Simulator(model, sc.preset()).run(x0, 1.0, mpc, reference=sc.Reference(2.0, 0.0))
    assert traj.status == "completed"
    stats = mpc.log.statistics()
    assert stats["steps"] == 50 and stats["fallbacks"] == 50
    assert stats["fallback_reasons"] == {"solver status max_iterations": 50}


def test_solver_error_falls_back(schedule, model):
    mpc = LinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=5)

    def broken(*args):
        raise RuntimeError("solver crashed")

    mpc._solve = broken
    u = mpc(0.0, _state(model, speed=1.0), sc.Reference(1.0, 0.0))
    assert np.all(np.isfinite(u)) and mpc.log.records[0].reason.startswith("solver error: RuntimeError")


def test_solve_log_statistics(schedule, model):
    mpc = LinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=5)
    for k in range(4):
        mpc(0.02 * k, _state(model, speed=1.0, lean_deg=1.0), sc.Reference(1.0, 0.0))
    st = mpc.log.statistics()
    assert st["steps"] == 4 and st["median_s"] <= st["p95_s"] <= st["max_s"]
    assert 0.0 <= st["share_over_sample_period"] <= 1.0 and st["statuses"] == {"optimal": 4}
    mpc.reset()
    assert len(mpc.log) == 0


def test_preview_reference_reads_as_reference(schedule, model):
    r = previewed(lambda t: sc.Reference(1.0 + t, None))(0.5)
    assert isinstance(r, PreviewReference) and r.speed == 1.5 and r.at(1.0).speed == 2.0
    assert sc.Reference.parse(r) is r  # the LQR reads it as a plain reference
    with pytest.raises(sc.ParameterError, match="must be a function of time"):
        previewed(3.0)


def test_errors(schedule, model):
    with pytest.raises(sc.ParameterError, match="route = 'osqp_fast' is not one of"):
        LinearMpc(schedule, model, FREE, route="osqp_fast")
    with pytest.raises(sc.ParameterError, match="solver = 'clarabel' is not allowed with route 'osqp_direct': "
                                                "it takes osqp"):
        LinearMpc(schedule, model, FREE, route="osqp_direct", solver="clarabel")
    with pytest.raises(sc.ParameterError, match="solver = 'osqp' is not allowed with route 'condensed': it takes daqp"):
        LinearMpc(schedule, model, FREE, route="condensed", solver="osqp")
    with pytest.raises(sc.ParameterError, match="constraint_tail = 5 needs route 'condensed'"):
        LinearMpc(schedule, model, FREE, route="cvxpy", solver="osqp", constraint_tail=5)
    with pytest.raises(sc.ParameterError, match=r"constraint_tail = -1 must be an integer number of stages"):
        LinearMpc(schedule, model, FREE, constraint_tail=-1)
    with pytest.raises(sc.ParameterError, match=r"horizon = 0 must be an integer"):
        LinearMpc(schedule, model, FREE, horizon=0)
    with pytest.raises(sc.ParameterError, match="simulation chart with torque drive and tilt"):
        LinearMpc(schedule, sc.build_model(sc.ModelSpec(chart="analysis")), FREE)
    with pytest.raises(sc.ParameterError, match=r"limit tilt_deg = -1.0 is not allowed"):
        MpcLimits(10.0, 10.0, tilt_deg=-1.0)
    with pytest.raises(sc.ParameterError, match="must be finite"):
        MpcLimits(math.inf, 10.0)
    with pytest.raises(sc.ParameterError, match="state_penalty_linear = 0.0 must be a finite number > 0"):
        MpcLimits(10.0, 10.0, state_penalty_linear=0.0)
    with pytest.raises(sc.ParameterError, match=r"state_margin = 0.7 must lie in \[0, 0.5\)"):
        MpcLimits(10.0, 10.0, state_margin=0.7)
    mpc = LinearMpc(schedule, model, FREE, horizon=3)
    with pytest.raises(sc.ParameterError, match="reference speed 9.0 m/s is outside the schedule's grid"):
        mpc(0.0, _state(model, speed=1.0), sc.Reference(9.0, 0.0))


def test_design_files_load(tmp_path):
    cfg = load_mpc_config("controllers/mpc_cruise.toml")
    assert cfg.kind == "linear" and cfg.horizon == 30 and cfg.limits.tilt_deg == 12.0 and cfg.lqr_file.exists()
    assert load_mpc_config("controllers/nmpc_track.toml").kind == "nonlinear"
    bad = tmp_path / "bad.toml"
    bad.write_text(open("controllers/mpc_cruise.toml").read().replace("tilt_deg = 12.0", "tilt_degree = 12.0"))
    with pytest.raises(sc.ParameterError, match=r"\[limits\] 'tilt_degree' is not a limit \(did you mean 'tilt_deg'"):
        load_mpc_config(bad)
    with pytest.raises(sc.ParameterError, match="kind = 'quadratic' is not one of linear, nonlinear"):
        MpcConfig("x", "quadratic", cfg.lqr_file, 50.0, 10, cfg.limits)
    with pytest.raises(sc.ParameterError, match="does not exist"):
        load_mpc_config(tmp_path / "missing.toml")


def test_saturated_speed_step_integrates_like_the_lqr(schedule, model):
    """Drive saturated during a speed step, no rate or state limit: the MPC's conditional
    integration must stop exactly when the LQR's does, although the QP leaves the active torque
    bound only to within its tolerance; the two closed loops then coincide. (Before the fix the
    MPC's integrator wound up and its steady-state error was 4x the LQR's.)"""
    from spherectl.control.verification import run_scenario_named

    torque_only = MpcLimits(10.0, 10.0)
    mpc = LinearMpc(schedule, model, torque_only, horizon=10, route="osqp_direct", solver="osqp")
    lqr = sc.ScheduledLqr(schedule.table().replace(limits=(10.0, 10.0)), model)
    runs = {}
    for name, controller in (("mpc", mpc), ("lqr", lqr)):
        outcome = run_scenario_named("speed_steps", controller, sc.preset(), steps=(1.0, 3.0), step_time=3.0)
        (traj,) = outcome.trajectories.values()
        runs[name] = (traj.t, traj.signal("forward_speed"))
    assert np.max(np.abs(runs["lqr"][1])) > 2.9  # the steps were really run
    t_lqr, v_lqr = runs["lqr"]
    t_mpc, v_mpc = runs["mpc"]
    np.testing.assert_allclose(np.interp(t_lqr, t_mpc, v_mpc), v_lqr, atol=2e-3)
    assert mpc.log.statistics()["fallbacks"] == 0


@pytest.mark.parametrize("case", ["tilt_limit", "rate_and_pitch_limits"])
def test_condensed_qp_solves_the_sparse_problem(schedule, model, case):
    """The condensed route eliminates the states; it must return the sparse problem's solution
    (cvxpy + Clarabel at 1e-9) when limits bind and the tightened limits are reachable (slack 0:
    the two routes' slacks differ only in how they spread an unavoidable violation)."""
    if case == "tilt_limit":  # a turn that presses the predicted tilt against a 2 deg limit
        lim = MpcLimits(10.0, 10.0, tilt_torque_rate=150.0, tilt_deg=2.0)
        x0, ref = _state(model, speed=3.0, tilt_deg=1.5), sc.Reference(3.0, math.radians(90.0))
    else:  # a speed step from 1 to 3 m/s: drive torque, its rate and the pendulum pitch bind
        lim = MpcLimits(10.0, 10.0, drive_torque_rate=150.0, pendulum_pitch_deg=8.0, lean_deg=10.0)
        x0, ref = _state(model, speed=1.0), sc.Reference(3.0, 0.0)
    sparse = LinearMpc(schedule, model, lim, horizon=15, route="cvxpy", solver="clarabel", eps=1e-9)
    dense = LinearMpc(schedule, model, lim, horizon=15, route="condensed", solver="daqp")
    unlimited = LinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=15, route="condensed", solver="daqp")
    u_sparse, u_dense, u_free = sparse(0.0, x0, ref), dense(0.0, x0, ref), unlimited(0.0, x0, ref)
    assert dense.log.records[-1].status == "optimal" and dense.log.records[-1].state_slack < 1e-9
    assert sparse.log.records[-1].state_slack < 1e-7
    assert np.max(np.abs(u_free - u_dense)) > 0.5  # the limits do change the torques
    np.testing.assert_allclose(u_dense, u_sparse, atol=1e-5)


def test_pitch_limited_speed_step_does_not_wind_up(schedule, model):
    """The pendulum-pitch limit holds the drive torque back on a 1 -> 3 m/s step (not torque
    saturation): the integrator must not gather the speed error meanwhile. Measured with the
    LQR's saturation-only clamp rule, in this test's 6 s steps: 0.049 m/s steady-state error; with
    integration conditional on the unconstrained law: 0.001."""
    from spherectl.control.verification import run_scenario_named

    lim = load_mpc_config("controllers/mpc_cruise.toml").limits
    mpc = LinearMpc(schedule, model, lim, horizon=30, route="condensed", solver="daqp")
    out = run_scenario_named("speed_steps", mpc, sc.preset(), steps=(1.0, 3.0), step_time=6.0)
    (traj,) = out.trajectories.values()
    assert np.degrees(np.max(np.abs(traj.signal("pendulum_pitch")))) > 28.0  # the pitch limit did bind
    assert abs(out.metrics["step_1_to_3"]["steady_state_error"]) < 0.015
    assert out.metrics["step_1_to_3"]["overshoot_pct"] < 15.0


def test_constraint_tail_keeps_an_unforeseen_turn_reversal_upright(schedule, model):
    """At 2 m/s the turn's yaw rate reverses from +15 to -15 deg/s without warning: the operating
    tilt jumps from +8.2 to -8.2 deg against a 12 deg stop. The horizon-30 MPC alone, pinned at the
    stop, believes the LQR after its horizon will finish the job beyond the stop; it oscillates
    with growing lean and loses the tilt limit (measured: lean 33.5 deg, tilt 51.7 deg within 16 s).
    Imposing the limits on 30 more stages of the LQR's own continuation (the constraint tail) makes
    it steer to states from which the LQR can keep them: lean 2.7 deg, tilt within its limit."""
    from spherectl.control.mpc.design import limit_violations

    lim = load_mpc_config("controllers/mpc_cruise.toml").limits
    rate = 2 * math.pi / 24

    def ref(t):
        return sc.Reference(2.0, rate * t, rate) if t < 4.0 else sc.Reference(2.0, rate * (8.0 - t), -rate)

    sim = sc.Simulator(model, sc.preset(), options=sc.SimulationOptions(lean_limit_deg=60.0, output_step=0.01))
    x0 = _state(model, speed=2.0)
    runs = {}
    for tail in (0, 30):
        mpc = LinearMpc(schedule, model, lim, horizon=30, constraint_tail=tail)
        traj = sim.run(x0, 20.0, mpc, reference=ref)
        runs[tail] = (traj, limit_violations(traj, lim, mpc.sample_time), mpc)
    traj, m, mpc = runs[0]
    assert np.degrees(np.max(np.abs(traj.signal("lean")))) > 20.0 and not m["hard_limits_honoured"]
    assert not mpc.log.fallbacks  # the MPC's own doing, not the fallback LQR's
    traj, m, mpc = runs[30]
    assert traj.status == "completed" and m["hard_limits_honoured"], m["violations"]
    assert np.degrees(np.max(np.abs(traj.signal("lean")))) < 5.0
    assert not mpc.log.fallbacks


def test_constraint_tail_does_not_relax_the_horizon(schedule, model):
    """From rest to 5 m/s: the LQR alone would swing the pendulum to 58 deg, so the tail's pitch limit
    cannot be met. The tail has its own slack at one stage's weight; a slack shared with the horizon
    let the in-horizon limit go as well (pendulum at 54 deg, measured). The hard limits must hold."""
    from spherectl.control.mpc.design import _run_one, design_mpc

    cfg = load_mpc_config("controllers/mpc_cruise.toml")
    lim = cfg.limits
    full, _ = design_mpc(sc.preset(), cfg)  # the design's grid reaches 6 m/s
    mpc = LinearMpc(full, model, lim, horizon=30, constraint_tail=30)
    m = _run_one(mpc, sc.preset(), "torque_limit_acceleration", lim)[0]  # (metrics, trajectory)
    assert m["status"] == "completed" and m["hard_limits_honoured"], m["violations"]
    assert 25.0 < m["peak_pendulum_pitch_deg"] < 30.0  # pressed against its limit, not past it
    assert mpc.log.statistics()["fallbacks"] == 0


def test_cached_condensing_is_todays_qp_at_the_quantised_speeds(schedule, model):
    """``model_quantum`` keeps the condensed matrices per quantised speed. At a multiple of the
    quantum the QP is today's (condensed afresh): same torques to the solver's precision, with the
    tilt limit and the constraint tail binding; a second step from the cache gives the first's."""
    lim = MpcLimits(10.0, 10.0, tilt_torque_rate=150.0, tilt_deg=2.0)
    x0, ref = _state(model, speed=3.0, tilt_deg=1.5), sc.Reference(3.0, math.radians(90.0))
    today = LinearMpc(schedule, model, lim, horizon=15, constraint_tail=30)
    cached = LinearMpc(schedule, model, lim, horizon=15, constraint_tail=30, model_quantum=0.01)
    unlimited = LinearMpc(schedule, model, MpcLimits(10.0, 10.0), horizon=15)
    u_today, u_cached, u_free = today(0.0, x0, ref), cached(0.0, x0, ref), unlimited(0.0, x0, ref)
    assert np.max(np.abs(u_free - u_today)) > 0.5  # the limits do bind
    np.testing.assert_allclose(u_cached, u_today, atol=1e-7)
    assert list(cached._matrix_cache) == [300]  # 3.00 m/s in steps of 0.01
    cached.reset()
    np.testing.assert_array_equal(cached(0.0, x0, ref), u_cached)  # from the cache, after a reset
    assert len(cached._matrix_cache) == 1


def test_cached_condensing_follows_todays_route_in_closed_loop(schedule, model):
    """On a 1 -> 3 m/s step with the pitch limit binding, the speed changes every step: the cached route
    predicts with the model at the nearest 0.01 m/s. Its closed loop must follow today's route (the
    model interpolated at the measured speed) within a small part of the figures, from a few hundred
    kept models rather than one condensing per step."""
    from spherectl.control.verification import run_scenario_named

    lim = load_mpc_config("controllers/mpc_cruise.toml").limits
    out = {}
    for q in (0.0, 0.01):
        mpc = LinearMpc(schedule, model, lim, horizon=30, constraint_tail=30, model_quantum=q)
        o = run_scenario_named("speed_steps", mpc, sc.preset(), steps=(1.0, 3.0), step_time=3.0)
        (traj,) = o.trajectories.values()
        out[q] = (o.metrics["step_1_to_3"], traj, mpc)
    (m0, t0, _), (m1, t1, mpc) = out[0.0], out[0.01]
    assert np.degrees(np.max(np.abs(t0.signal("pendulum_pitch")))) > 28.0  # the pitch limit binds
    steps = mpc.log.statistics()["steps"]
    assert 10 < len(mpc._matrix_cache) < steps / 2  # speeds 1..3 m/s: at most ~200 models for 150 steps each
    np.testing.assert_allclose(t1.signal("forward_speed"), t0.signal("forward_speed"), atol=5e-3)
    np.testing.assert_allclose(np.degrees(t1.signal("pendulum_pitch")), np.degrees(t0.signal("pendulum_pitch")), atol=0.2)
    assert m1["overshoot_pct"] == pytest.approx(m0["overshoot_pct"], abs=0.3)
    assert mpc.log.statistics()["fallbacks"] == 0


def test_model_quantum_errors(schedule, model):
    with pytest.raises(sc.ParameterError, match=r"model_quantum = -0.1 must be a speed in \[0, 1\] m/s"):
        LinearMpc(schedule, model, FREE, horizon=5, model_quantum=-0.1)
    with pytest.raises(sc.ParameterError, match=r"model_quantum = 0.01 needs route 'condensed'"):
        LinearMpc(schedule, model, FREE, horizon=5, route="cvxpy", solver="osqp", model_quantum=0.01)

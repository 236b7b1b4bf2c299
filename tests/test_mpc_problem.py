"""spherectl.control.mpc.problem: the MPC's QP written out, and the steps design.json records."""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.base import LinearMpc
from spherectl.control.mpc.prediction import previewed
from spherectl.control.mpc.design import LIMIT_SCENARIOS, _OPTIONS, _scenario, design_mpc, load_mpc_config
from spherectl.control.mpc.problem import check_step, design_check_steps, qp_description


@pytest.fixture(scope="module")
def designed():
    config = load_mpc_config("controllers/mpc_cruise.toml")
    schedule, mpc = design_mpc(sc.preset(), config)
    scenarios = [(name, ic, previewed(ref)) for name in LIMIT_SCENARIOS for ic, _, ref in [_scenario(name)]]
    return schedule, mpc, design_check_steps(mpc, sc.preset(), scenarios)


def test_recorded_first_steps_are_the_first_torques_of_the_runs(designed, model):
    """Each limit scenario's check step is the torque its closed-loop run applies first."""
    _, mpc, steps = designed
    params = sc.preset()
    by_label = {s["label"]: s for s in steps}
    for name in LIMIT_SCENARIOS:
        ic, _, ref = _scenario(name)
        traj = sc.Simulator(model, params, options=_OPTIONS).run(ic.state(model, params), 0.1, mpc,
                                                                 reference=previewed(ref))
        np.testing.assert_allclose(by_label[name]["torque"], traj.u[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(by_label[name]["measured"]["forward_speed"], ic.speed, atol=1e-12)


def test_the_bound_cases_are_decided_by_the_state_limits_inside_the_input_limits(designed):
    _, mpc, steps = designed
    rate = mpc.limits.torque_rate * mpc.sample_time
    for label in ("tilt_stop", "yaw_rate_reversal"):
        (s,) = [s for s in steps if s["label"] == label]
        u, u_prev = np.asarray(s["torque"]), np.asarray(s["u_prev"])
        assert s["status"] == "optimal" and not s["fallback"]
        assert np.all(np.abs(u) < mpc.limits.torque - 0.5) and np.all(np.abs(u - u_prev) < rate - 0.5), label
        assert abs(u[1] - s["unconstrained_torque"][1]) > 1.0, label  # the LQR would tilt on
    # the first steps of the acceleration scenarios are rate-limited from the operating torque
    (acc,) = [s for s in steps if s["label"] == "torque_limit_acceleration"]
    assert acc["torque"][0] == pytest.approx(acc["u0"][0] - rate[0], abs=1e-9)


def test_qp_description_holds_the_schedules_models_and_weights(designed):
    schedule, mpc, _ = designed
    qp = qp_description(mpc)
    assert qp["horizon"] == 30 and qp["constraint_tail"] == 30 and qp["sample_time"] == pytest.approx(0.02)
    for k, d in enumerate(schedule.designs):
        np.testing.assert_array_equal(qp["schedule"]["Ad"][k], d.Ad)
        np.testing.assert_array_equal(qp["schedule"]["P"][k], d.P_discrete)
        np.testing.assert_array_equal(qp["schedule"]["K"][k], d.K_discrete)
    w = schedule.designs[0].weights
    h = sc.DESIGN_STATES.index("heading_error")
    assert qp["weights"]["stage_heading"] == pytest.approx(w.Q[h, h] * 0.02)
    assert np.all(qp["weights"]["stage_state"][h] == 0.0)
    bounds = {s["state"]: s["bound_rad"] for s in qp["limits"]["softened"]}
    assert bounds == pytest.approx({"tilt": np.radians(12.0) * 0.95, "pendulum_pitch": np.radians(30.0) * 0.95,
                                    "lean": np.radians(10.0) * 0.95})


def test_only_the_condensed_route_is_written_out(designed, model):
    schedule, mpc, _ = designed
    sparse = LinearMpc(schedule, model, mpc.limits, horizon=5, route="cvxpy", solver="osqp")
    with pytest.raises(sc.ParameterError, match="route 'condensed'"):
        qp_description(sparse)
    # a check step leaves the controller as a reset leaves it
    check_step(mpc, sc.InitialCondition(speed=1.0).state(model, sc.preset()), sc.Reference(1.0, 0.0), u_prev=[0, 0])
    assert mpc.integral == 0.0 and len(mpc.log) == 0 and mpc._u_prev is None

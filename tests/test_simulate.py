"""Tests of the simulator, the initial conditions and the controller interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import COMPLEX_MOTION
from spherectl.model.integrator import integrate

LOCKED_TILT = sc.ModelSpec(chart="simulation", tilt="locked")


@pytest.fixture(scope="module")
def thesis():
    return sc.preset("thesis")


@pytest.fixture(scope="module")
def nutation_sim(thesis):
    model = sc.build_model(LOCKED_TILT)
    return model, sc.Simulator(model, thesis, {"tilt_lock_angle": 0.0}), sc.InitialCondition(lean_deg=1.0).state(model, thesis)


# ---------------------------------------------------------------------- initial conditions
def test_initial_condition_round_trips_a_tumbling_state(thesis):
    ic = sc.InitialCondition.from_physical(COMPLEX_MOTION, thesis)
    back = ic.physical(thesis)
    np.testing.assert_allclose(back.shell_rotation, COMPLEX_MOTION.shell_rotation, atol=1e-14)
    np.testing.assert_allclose(back.shell_omega, COMPLEX_MOTION.shell_omega, atol=1e-12)
    np.testing.assert_allclose([back.alpha, back.beta, back.alpha_dot, back.beta_dot],
                               [COMPLEX_MOTION.alpha, COMPLEX_MOTION.beta, COMPLEX_MOTION.alpha_dot,
                                COMPLEX_MOTION.beta_dot], atol=1e-12)


def test_initial_condition_gives_the_requested_motion_exactly(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    ic = sc.InitialCondition(speed=1.2, heading_deg=30.0, lean_deg=10.0, yaw_rate_deg_s=20.0, lean_rate_deg_s=-5.0,
                             pendulum_pitch_deg=-15.0, tilt_deg=4.0)
    traj = sc.Simulator(model, thesis).run(ic.state(model, thesis), 0.01)
    s = {k: v[0] for k, v in traj.signals.items()}
    assert s["forward_speed"] == pytest.approx(1.2, abs=1e-12)
    assert math.degrees(s["heading"]) == pytest.approx(30.0, abs=1e-10)
    assert math.degrees(s["lean"]) == pytest.approx(10.0, abs=1e-10)
    assert math.degrees(s["yaw_rate"]) == pytest.approx(20.0, abs=1e-10)
    assert math.degrees(s["pendulum_pitch"]) == pytest.approx(-15.0, abs=1e-10)
    assert s["constraint_residual"] < 1e-14
    # sideways velocity from the lean rate: -r * lean_rate
    v = traj.model.kinematics(x=traj.x[0], p=thesis.to_vector(), c=[])["centre_velocity"]
    lateral = float(-v[0] * math.sin(math.radians(30)) + v[1] * math.cos(math.radians(30)))
    assert lateral == pytest.approx(-thesis.shell_radius * math.radians(-5.0), abs=1e-12)


def test_impossible_initial_conditions_are_rejected(thesis):
    with pytest.raises(sc.ParameterError, match=r"lean_deg = 90.0 .*\|lean_deg\| <= 89"):
        sc.InitialCondition(lean_deg=90.0)
    with pytest.raises(sc.ParameterError, match="tilt_rate_deg_s = 3.0 is impossible with a locked tilt"):
        sc.InitialCondition(tilt_rate_deg_s=3.0).state(sc.build_model(LOCKED_TILT), thesis)
    locked = sc.build_model(sc.ModelSpec(chart="simulation", drive="locked", tilt="locked"))
    with pytest.raises(sc.ParameterError, match="pendulum_pitch_rate_deg_s = 0.0 is impossible with a locked drive"):
        sc.InitialCondition(speed=0.5, pendulum_pitch_rate_deg_s=0.0).state(locked, thesis)
    with pytest.raises(sc.ParameterError, match="speed = nan must be finite"):
        sc.InitialCondition(speed=float("nan"))
    with pytest.raises(sc.ParameterError, match="'sped' is not an initial-condition field .*did you mean 'speed'"):
        sc.InitialCondition.from_mapping({"sped": 1.0})


# ---------------------------------------------------------------------- agreement and convergence
def test_simulator_agrees_with_the_analysis_chart_before_the_flip(thesis, nutation_sim):
    """Two charts, two integrators: the same physical run for 1.5 s (lean stays small)."""
    model, sim, x0 = nutation_sim
    traj = sim.run(x0, 1.5, inputs=[-10.0])
    analysis = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked"))
    phys = sc.InitialCondition(lean_deg=1.0).physical(thesis)
    ref = integrate(analysis, analysis.from_physical(phys, thesis), [0.0, 1.5], thesis, u=[-10.0], c=[0.0],
                    rtol=1e-11, atol=1e-11)
    com_ref = ref.evaluate("geometry", "pendulum_com")[-1]
    com = np.asarray(model.geometry(x=traj.x[-1], p=thesis.to_vector(), c=[0.0])["pendulum_com"]).ravel()
    np.testing.assert_allclose(com, com_ref, atol=1e-6)


def test_rk4_converges_at_fourth_order(thesis, nutation_sim):
    """Classical RK4 with steps h, h/2, h/4: successive differences of the final state shrink by
    2^4 = 16. (CVODES varies its order, so its error has no fixed step exponent; a fixed-step
    method of known order makes the convergence test well defined.)"""
    model, _, x0 = nutation_sim
    finals = []
    for substeps in (1, 2, 4):
        opts = sc.SimulationOptions(method="rk4", output_step=0.01, rk4_substeps=substeps)
        sim = sc.Simulator(model, thesis, {"tilt_lock_angle": 0.0}, options=opts)
        finals.append(sim.run(x0, 1.0, inputs=[-10.0]).x[-1])
    ratio = np.linalg.norm(finals[0] - finals[1]) / np.linalg.norm(finals[1] - finals[2])
    assert 15.0 < ratio < 17.0


def test_cvodes_error_follows_the_tolerance(thesis, nutation_sim):
    """Tolerance proportionality: the global error against a tight reference scales roughly
    with the tolerance (a factor 100 in tolerance gives between 10 and 1000 in error)."""
    model, _, x0 = nutation_sim

    def final(tol):
        opts = sc.SimulationOptions(rtol=tol, atol=tol)
        return sc.Simulator(model, thesis, {"tilt_lock_angle": 0.0}, options=opts).run(x0, 2.0, inputs=[-10.0]).x[-1]

    ref = final(1e-12)
    e6, e8 = (np.linalg.norm(final(t) - ref) for t in (1e-6, 1e-8))
    assert 10.0 < e6 / e8 < 1000.0
    assert e8 < 1e-5


def test_time_function_input_matches_constant_input(thesis, nutation_sim):
    model, sim, x0 = nutation_sim
    a = sim.run(x0, 1.0, inputs=[-10.0])
    b = sim.run(x0, 1.0, inputs=lambda t: [-10.0])
    assert b.metadata["input_kind"] == "function of time"
    np.testing.assert_allclose(b.t, a.t, atol=1e-12)
    np.testing.assert_allclose(b.x[-1], a.x[-1], atol=1e-6)


# ---------------------------------------------------------------------- events and failures
def test_lean_limit_event_is_located_on_the_limit(nutation_sim):
    model, _, x0 = nutation_sim
    opts = sc.SimulationOptions(lean_limit_deg=45.0)
    traj = sc.Simulator(model, sc.preset(), {"tilt_lock_angle": 0.0}, options=opts).run(x0, 6.0, inputs=[-10.0])
    assert traj.status == "event" and "lean_limit" in traj.reason
    assert abs(math.degrees(traj.signal("lean")[-1])) == pytest.approx(45.0, abs=1e-6)
    assert traj.events[0].time == pytest.approx(traj.t[-1])
    assert np.all(np.abs(np.degrees(traj.signal("lean")[:-1])) < 45.0)


def test_pendulum_limit_event_marks_without_stopping(nutation_sim):
    model, _, x0 = nutation_sim
    opts = sc.SimulationOptions(pendulum_limit_deg=90.0, stop_at_events=False)
    traj = sc.Simulator(model, sc.preset(), {"tilt_lock_angle": 0.0}, options=opts).run(x0, 6.0, inputs=[-10.0])
    assert traj.status == "completed" and traj.t[-1] == pytest.approx(6.0)
    first = traj.events_named("pendulum_limit")[0]
    swing = np.interp(first.time, traj.t, traj.signal("pendulum_swing"))
    assert math.degrees(swing) == pytest.approx(90.0, abs=0.5)
    assert np.all(traj.signal("pendulum_swing")[traj.t < first.time - 0.01] < math.radians(90.0))


def test_an_initial_state_past_an_event_limit_is_an_error(nutation_sim):
    model, _, _ = nutation_sim
    x0 = sc.InitialCondition(lean_deg=50.0).state(model, sc.preset())
    opts = sc.SimulationOptions(lean_limit_deg=45.0)
    with pytest.raises(sc.SimulationError, match="already past the event 'lean_limit'"):
        sc.Simulator(model, sc.preset(), {"tilt_lock_angle": 0.0}, options=opts).run(x0, 1.0, inputs=[0.0])


def test_integrator_failure_returns_the_partial_trajectory(thesis):
    """A controller that suddenly commands an absurd torque: CVODES gives up within its step
    budget; the run reports it and keeps the trajectory up to the failing sample."""
    model = sc.build_model(sc.ModelSpec(chart="simulation"))

    class Wild(sc.Controller):
        sample_time = 0.01

        def __call__(self, t, x, reference):
            return [-1.0, 0.0] if t < 0.5 - 1e-9 else [1e300, 0.0]

    sim = sc.Simulator(model, thesis, options=sc.SimulationOptions(max_steps=2000))
    traj = sim.run(sc.InitialCondition().state(model, thesis), 2.0, inputs=Wild())
    assert traj.status == "failed"
    assert "integrator failure after t = 0.5 s" in traj.reason and "CV_TOO_MUCH_WORK" in traj.reason
    assert traj.t[-1] == pytest.approx(0.5) and len(traj.t) == 51
    assert np.all(np.isfinite(traj.x)) and traj.signal("forward_speed")[-1] > 0.0


def test_non_finite_input_function_fails_cleanly(thesis, nutation_sim):
    model, sim, x0 = nutation_sim
    traj = sim.run(x0, 1.0, inputs=lambda t: [-10.0 if t < 0.3 else float("nan")])
    assert traj.status == "failed"
    assert traj.t[-1] < 0.31 and np.all(np.isfinite(traj.x))


def test_controller_returning_nan_fails_with_the_partial_trajectory(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation"))

    class Broken(sc.Controller):
        sample_time = 0.01

        def __call__(self, t, x, reference):
            return [float("nan"), 0.0] if t >= 0.5 - 1e-9 else [-1.0, 0.0]

    traj = sc.Simulator(model, thesis).run(sc.InitialCondition().state(model, thesis), 2.0, inputs=Broken())
    assert traj.status == "failed" and "controller returned [nan, 0.0] at t = 0.5" in traj.reason
    assert traj.t[-1] == pytest.approx(0.5)
    assert len(traj.t) == 51


def test_only_a_non_finite_torque_counts_as_a_broken_controller(thesis):
    # the check is u.u finite, then element-wise when that overflows: a huge finite torque is the plant's
    # problem (the integrator's), an infinite one the controller's
    model = sc.build_model(sc.ModelSpec(chart="simulation"))

    class Returning(sc.Controller):
        sample_time = 0.01

        def __init__(self, value):
            self.value = value

        def __call__(self, t, x, reference):
            return [self.value, 0.0] if t >= 0.05 - 1e-9 else [0.0, 0.0]

    x0 = sc.InitialCondition().state(model, thesis)
    huge = sc.Simulator(model, thesis).run(x0, 0.2, inputs=Returning(1e200))
    assert "controller returned" not in huge.reason
    inf = sc.Simulator(model, thesis).run(x0, 0.2, inputs=Returning(-math.inf))
    assert inf.status == "failed" and "controller returned [-inf, 0.0] at t = 0.05" in inf.reason


def test_bad_options_and_constants_are_rejected(thesis):
    with pytest.raises(sc.SimulationError, match="method = 'adam' .*did you mean 'adams'"):
        sc.SimulationOptions(method="adam")
    with pytest.raises(sc.SimulationError, match=r"lean_limit_deg = 95 must lie in \(0, 90\)"):
        sc.SimulationOptions(lean_limit_deg=95)
    model = sc.build_model(LOCKED_TILT)
    with pytest.raises(sc.SimulationError, match="'tilt_lock' is not one of this model's"):
        sc.Simulator(model, thesis, {"tilt_lock": 0.0})
    with pytest.raises(sc.SimulationError, match="needs the constants"):
        sc.Simulator(model, thesis)


# ---------------------------------------------------------------------- controller in the loop
def test_controller_is_sampled_at_its_rate_with_zero_order_hold(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    calls = []

    class Recorder(sc.SpeedHoldPD):
        def __call__(self, t, x, reference):
            calls.append(t)
            return super().__call__(t, x, reference)

    ctl = Recorder(model, thesis, sample_time=0.02)
    traj = sc.Simulator(model, thesis).run(sc.InitialCondition(lean_deg=1.0).state(model, thesis), 6.0,
                                           inputs=ctl, reference=1.0)
    assert traj.status == "completed"
    np.testing.assert_allclose(calls, 0.02 * np.arange(300), atol=1e-12)
    # output every 0.01 s: two samples per controller period, same held input on both
    np.testing.assert_array_equal(traj.u[0:-1:2], traj.u[1::2])
    speed = traj.signal("forward_speed")[traj.t > 4.0]
    assert 0.7 < np.mean(speed) < 1.05  # proportional control: a small steady offset below 1 m/s


def test_damped_run_power_balance_holds(thesis):
    """With damping and torques, d(energy)/dt equals input minus dissipated power."""
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    ic = sc.InitialCondition.from_physical(COMPLEX_MOTION, thesis)
    traj = sc.Simulator(model, thesis).run(ic.state(model, thesis), 2.0, inputs=[1.0, 0.5])
    assert np.max(np.abs(traj.signal("power_balance_residual"))) < 1e-9
    assert np.max(np.abs(traj.signal("quaternion_norm_drift"))) < 1e-6

"""spherectl.interop.nlsys: the model as a python-control NonlinearIOSystem, for every chart and joint mode."""

from __future__ import annotations

import control
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.scheduled_lqr import measure
from spherectl.interop import MEASURED_SIGNALS, SIGNALS, to_nlsys
from tests.conftest import random_physical_state

# every joint mode on each joint of each chart, four models per chart
COMBOS = [("torque", "torque"), ("passive", "servo"), ("servo", "locked"), ("locked", "passive")]
CASES = [(chart, d, t) for chart in ("simulation", "analysis", "thesis") for d, t in COMBOS]


def _constants(model):
    values = {"drive_lock_angle": 0.3, "tilt_lock_angle": -0.1, "drive_servo_kp": 30.0, "drive_servo_kd": 2.0,
              "tilt_servo_kp": 20.0, "tilt_servo_kd": 1.0}
    return {n: values[n] for n in model.constant_names}


@pytest.mark.parametrize("chart,drive,tilt", CASES)
def test_names_and_derivative_equal_the_model_for_every_chart_and_joint_mode(chart, drive, tilt, thesis):
    model = sc.build_model(sc.ModelSpec(chart=chart, drive=drive, tilt=tilt))
    const = _constants(model)
    sys = to_nlsys(model, thesis, const)
    assert sys.state_labels == model.state_names and sys.input_labels == model.input_names
    assert sys.output_labels == model.state_names
    rng = np.random.default_rng(7)
    x = model.from_physical(random_physical_state(rng), thesis)
    u = rng.uniform(-3, 3, len(model.inputs))
    c = np.array([const[n] for n in model.constant_names])
    np.testing.assert_allclose(sys.dynamics(0.0, x, u), model.xdot(x, thesis, u, c), rtol=1e-13, atol=1e-13)
    # python-control's per-run params reach the dynamics by name: a heavier pendulum is another robot
    heavy = thesis.replace(pendulum_mass=12.0, spin_damping=2.0)
    got = sys.dynamics(0.0, x, u, params={"pendulum_mass": 12.0, "spin_damping": 2.0})
    np.testing.assert_allclose(got, model.xdot(x, heavy, u, c), rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(got - model.xdot(x, thesis, u, c))) > 1e-3
    if model.constant_names:  # the constants too (a stiffer servo, another lock angle)
        name = model.constant_names[0]
        bumped = dict(const, **{name: const[name] + 0.5})
        c2 = np.array([bumped[n] for n in model.constant_names])
        np.testing.assert_allclose(sys.dynamics(0.0, x, u, params={name: bumped[name]}),
                                   model.xdot(x, thesis, u, c2), rtol=1e-13, atol=1e-13)


def test_open_loop_response_equals_the_simulator(thesis, model):
    """python-control's integration (scipy DOP853) of to_nlsys against spherectl's CVODES run, the
    same constant torques from a leaning, rolling start: two integrators, one model."""
    x0 = sc.InitialCondition(speed=1.5, lean_deg=3.0, tilt_deg=2.0).state(model, thesis)
    u = np.array([-3.0, 0.5])
    t = np.linspace(0.0, 2.0, 201)
    resp = control.input_output_response(to_nlsys(model, thesis), t, np.tile(u[:, None], len(t)), x0,
                                         solve_ivp_method="DOP853", solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-11})
    traj = sc.Simulator(model, thesis, options=sc.SimulationOptions(rtol=1e-11, atol=1e-11, output_step=0.01)).run(
        x0, 2.0, u)
    assert traj.status == "completed"
    assert np.max(np.abs(resp.states.T - traj.x)) < 1e-7
    assert np.max(np.abs(traj.x[-1] - traj.x[0])) > 1.0  # it went somewhere (a frozen run would pass too)


def test_two_charts_give_the_same_measured_signals(thesis):
    """The simulation chart (quaternions) and the analysis chart (Euler angles) of the same physics,
    each simulated by python-control, through the measured outputs: the signal formulas of one chart
    against the states of the other."""
    sim = sc.build_model(sc.ModelSpec(chart="simulation"))
    ana = sc.build_model(sc.ModelSpec(chart="analysis"))
    ic = sc.InitialCondition(speed=2.0, lean_deg=4.0, lean_rate_deg_s=10.0, pendulum_pitch_deg=-5.0)
    t = np.linspace(0.0, 1.5, 151)
    u = np.tile(np.array([[-2.0], [1.0]]), len(t))
    opts = {"solve_ivp_method": "DOP853", "solve_ivp_kwargs": {"rtol": 1e-11, "atol": 1e-11}}
    a = control.input_output_response(to_nlsys(sim, thesis, outputs="measured"), t, u, ic.state(sim, thesis), **opts)
    b = control.input_output_response(to_nlsys(ana, thesis, outputs=list(MEASURED_SIGNALS)), t, u,
                                      ic.state(ana, thesis), **opts)
    assert a.output_labels == list(MEASURED_SIGNALS)
    # the analysis chart's pendulum_pitch and heading are its states (unwrapped); small here
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=0, atol=1e-7)
    lean = a.outputs[MEASURED_SIGNALS.index("lean")]
    assert np.ptp(lean) > np.radians(1.0)


def test_signals_equal_the_controllers_measurement_and_the_trajectory(thesis, model):
    rng = np.random.default_rng(3)
    names = list(MEASURED_SIGNALS) + ["yaw_rate", "spin", "drive_angle"]
    sys = to_nlsys(model, thesis, outputs=names)
    xs = np.array([model.from_physical(random_physical_state(rng), thesis) for _ in range(20)])
    traj = sc.Trajectory(model.spec, thesis, np.zeros(0), np.arange(20.0), xs, np.zeros((20, 2)), "completed", "")
    for k, x in enumerate(xs):
        y = dict(zip(names, sys.output(0.0, x, [0.0, 0.0])))
        m = measure(x, model, thesis)
        for n in MEASURED_SIGNALS:
            assert y[n] == pytest.approx(m[n], abs=1e-12), n
        assert y["forward_speed"] == pytest.approx(traj.signals["forward_speed"][k], abs=1e-12)
        assert y["yaw_rate"] == pytest.approx(traj.signals["yaw_rate"][k], abs=1e-10)
        assert y["spin"] == pytest.approx(traj.signals["shell_pitch"][k], abs=1e-12)
        assert np.cos(y["drive_angle"]) == pytest.approx(np.cos(traj.signals["drive_angle"][k]), abs=1e-12)


def test_python_control_linearize_agrees_with_the_exact_jacobian(thesis):
    """python-control's finite-difference linearisation of the wrapped system against CasADi's
    algorithmic derivative (dynamics_jacobian), at a rolling, leaning state."""
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked"))
    sys = to_nlsys(model, thesis, {"tilt_lock_angle": 0.0})
    x = sc.InitialCondition(speed=2.0, lean_deg=5.0, pendulum_pitch_deg=-8.0).state(model, thesis)
    u = np.array([-4.0])
    lin = control.linearize(sys, x, u, eps=1e-6, copy_names=True)
    a, b = (np.asarray(m) for m in model.dynamics_jacobian(x, u, thesis.to_vector(), [0.0]))
    # forward differences with a 1e-6 step: an error of order 1e-6 relative to the largest entry
    np.testing.assert_allclose(lin.A, a, rtol=0, atol=2e-5 * np.abs(a).max())
    np.testing.assert_allclose(lin.B, b, rtol=0, atol=2e-5 * np.abs(b).max())
    assert np.abs(a).max() > 1.0 and np.abs(b).max() > 0.1
    assert lin.state_labels == model.state_names


def test_cmg_and_incline_models_are_wrapped_with_their_constants(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation", cmg="torque", incline=True))
    const = {"cmg_spin_inertia": 0.01, "cmg_transverse_inertia": 0.005, "incline": 0.1}
    sys = to_nlsys(model, thesis, const)
    assert "gimbal_torque" in sys.input_labels and "flywheel_1_spin" in sys.state_labels
    x = sc.InitialCondition().state(model, thesis)
    u = np.zeros(len(model.inputs))
    c = np.array([const[n] for n in model.constant_names])
    np.testing.assert_allclose(sys.dynamics(0.0, x, u), model.xdot(x, thesis, u, c), rtol=1e-13, atol=1e-13)
    # on a 0.1 rad slope the robot at rest starts rolling down it: gravity along -X
    assert np.max(np.abs(sys.dynamics(0.0, x, u))) > 0.1


def test_signals_table_documents_every_measured_signal():
    for name in MEASURED_SIGNALS:
        unit, text = SIGNALS[name]
        assert unit in ("rad", "rad/s", "m/s") and text


def test_bad_input_names_the_field(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    with pytest.raises(sc.ParameterError, match=r"constants: this model needs \['tilt_lock_angle'\]"):
        to_nlsys(model, thesis)
    with pytest.raises(sc.ParameterError, match="constant 'tilt_lock' is not one of this model's.*did you mean"):
        to_nlsys(model, thesis, {"tilt_lock": 0.0})
    with pytest.raises(sc.ParameterError, match="output 'forward_sped' is not a state of this model or a signal"):
        to_nlsys(model, thesis, {"tilt_lock_angle": 0.0}, outputs=["forward_sped"])
    with pytest.raises(sc.ParameterError, match="params = .* must be a RobotParams"):
        to_nlsys(model, {"shell_mass": 1.0}, {"tilt_lock_angle": 0.0})

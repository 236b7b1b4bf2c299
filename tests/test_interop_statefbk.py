"""spherectl.interop.statefbk: the gain-scheduled LQR as python-control's gain-scheduled state feedback."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import DESIGN_STATES
from spherectl.interop import FEEDBACK_STATES, MEASURED_SIGNALS, closed_loop, schedule_reference, to_nlsys


@pytest.fixture(scope="module")
def table():
    config = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), heading_error_limit_deg=180.0)
    return sc.design_schedule(sc.preset(), config).table()


def _controller_inputs(ctrl, table, measured, ref):
    xd_ud = schedule_reference(table).output(0.0, [], [ref.speed, ref.heading, ref.yaw_rate])
    values = dict(zip([f"xd_{s}" for s in FEEDBACK_STATES] + ["ud_drive_torque", "ud_tilt_torque"], xd_ud))
    values.update({s: measured[s] for s in MEASURED_SIGNALS}, speed_ref=ref.speed)
    return np.array([values[n] for n in ctrl.input_labels])


@pytest.mark.parametrize("discrete", [True, False])
def test_torques_equal_the_scheduled_lqr(table, model, discrete):
    """At random states and references -- speeds below, inside and above the grid (held gains), turns
    with feedforward -- python-control's controller gives ScheduledLqr's first torque (integral 0)."""
    params = sc.preset()
    lqr = sc.ScheduledLqr(dataclasses.replace(table, limits=(1e9, 1e9)), model, discrete=discrete)
    ctrl = lqr.to_statefbk()
    assert ctrl.output_labels == ["drive_torque", "tilt_torque"] and ctrl.state_labels[-1].endswith(
        "speed_error_integral")
    rng = np.random.default_rng(11)
    speeds = []
    for _ in range(40):
        ic = sc.InitialCondition(speed=rng.uniform(-1.0, 8.0), lean_deg=rng.uniform(-10, 10),
                                 pendulum_pitch_deg=rng.uniform(-20, 20), tilt_deg=rng.uniform(-5, 5),
                                 lean_rate_deg_s=rng.uniform(-20, 20), heading_deg=rng.uniform(-20, 20))
        x = ic.state(model, params)
        ref = sc.Reference(rng.uniform(0.0, 6.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
        lqr.reset()
        expected = lqr(0.0, x, ref)
        m = sc.control.measure(x, model, params)
        got = ctrl.output(0.0, [0.0], _controller_inputs(ctrl, table, m, ref))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-10)
        speeds.append(m["forward_speed"])
    assert min(speeds) < 0.0 and max(speeds) > table.speeds[-1]  # the held ends were visited


def test_integral_state_enters_with_the_tables_gain(table, model):
    lqr = sc.ScheduledLqr(table, model)
    ctrl = lqr.to_statefbk()
    x = sc.InitialCondition(speed=2.0).state(model, sc.preset())
    m = sc.control.measure(x, model, sc.preset())
    u_in = _controller_inputs(ctrl, table, m, sc.Reference(2.0, 0.0))
    z = 0.3
    du = ctrl.output(0.0, [z], u_in) - ctrl.output(0.0, [0.0], u_in)
    np.testing.assert_allclose(du, -table.gain(m["forward_speed"])[:, DESIGN_STATES.index("speed_error_integral")] * z,
                               rtol=1e-12)
    # and the integrator integrates the speed error
    assert ctrl.dynamics(0.0, [z], u_in) == pytest.approx(m["forward_speed"] - 2.0, abs=1e-12)


def _spherectl_loop(params, model, rate, x0, duration, ref):
    config = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=rate,
                                 drive_torque_limit=1e3, tilt_torque_limit=1e3, anti_windup="none",
                                 heading_error_limit_deg=180.0)
    table = sc.design_schedule(params, config).table()
    traj = sc.Simulator(model, params, options=sc.SimulationOptions(rtol=1e-11, atol=1e-11, output_step=1.0 / rate)) \
        .run(x0, duration, sc.ScheduledLqr(table, model, discrete=False), reference=ref)
    assert traj.status == "completed"
    return table, traj


def test_round_trip_python_control_closed_loop_equals_spherectls(model):
    """python-control's own simulation (interconnect + input_output_response) of to_nlsys and the
    exported controller against spherectl's closed loop (Simulator + ScheduledLqr). The exported law
    is continuous, ScheduledLqr samples it (zero-order hold, forward-Euler integral): continuous
    gains, limits that never bind, no anti-windup, a 0.05 rad heading step, and sample rates of 500
    and 1000 Hz (250 Hz is not yet in the asymptotic range: the ratio there is 0.28). The difference halves with the sample time (first order, the sampling's own error),
    and after Richardson extrapolation (2 x(Ts/2) - x(Ts)) it is a few per cent of it: what is
    left is the second-order sampling error and the integrators' 1e-9..1e-11 tolerances."""
    params = sc.preset()
    x0 = sc.InitialCondition(speed=2.0, lean_deg=3.0).state(model, params)
    ref = sc.Reference(2.5, 0.05)
    duration = 2.0
    table, coarse = _spherectl_loop(params, model, 500.0, x0, duration, ref)
    _, fine = _spherectl_loop(params, model, 1000.0, x0, duration, ref)
    plant = to_nlsys(model, params, outputs="measured", name="plant")
    loop = closed_loop(plant, table, discrete=False)
    t = np.linspace(0.0, duration, 201)
    resp = control.input_output_response(loop, t, np.tile([[ref.speed], [ref.heading], [ref.yaw_rate]], len(t)),
                                         np.concatenate([x0, [0.0]]), solve_ivp_method="LSODA",
                                         solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-9})
    xs = np.asarray(resp.states)[:model.nx].T

    def at(traj):
        return traj.x[[int(np.argmin(np.abs(traj.t - s))) for s in t]]

    e_coarse, e_fine = np.abs(at(coarse) - xs).max(), np.abs(at(fine) - xs).max()
    e_extrapolated = np.abs(2.0 * at(fine) - at(coarse) - xs).max()
    assert 0.45 < e_fine / e_coarse < 0.55, (e_coarse, e_fine)
    assert e_extrapolated < 0.05 * e_fine, (e_fine, e_extrapolated)
    assert e_fine < 0.05  # [m, rad] over a run that rolls 4.5 m and swings the pendulum through 20 rad
    # the loop did something: the speed went from 2.0 to the reference (some overshoot left at 2 s)
    v = np.asarray(resp.outputs)[resp.output_labels.index("forward_speed")]
    assert v[0] == pytest.approx(2.0, abs=1e-9) and 2.45 < v[-1] < 2.65


def test_closed_loop_checks_its_plant(table, model):
    with pytest.raises(sc.ParameterError, match="plant must take the inputs"):
        closed_loop(to_nlsys(model, sc.preset()), table)

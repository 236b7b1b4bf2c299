"""Closed-loop verification on the nonlinear model (short horizons; the full runs are in the CLI)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.verification import mismatch_corners, run_scenario_named, settling_time, step_metrics
from spherectl.simulation.controller import Controller


@pytest.fixture(scope="module")
def schedule():
    return sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml"))


@pytest.fixture(scope="module")
def controller(schedule):
    return sc.ScheduledLqr(schedule.table(), sc.build_model(sc.ModelSpec(chart="simulation")))


def test_step_metrics_on_a_known_response():
    t = np.linspace(0, 20, 20001)
    zeta, wn = 0.5, 2.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    m = step_metrics(t, 2.0 + 3.0 * y, 2.0, 5.0, 0.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    assert settling_time(t, np.exp(-t), 0.1) == pytest.approx(math.log(10), abs=1e-3)
    assert settling_time(t, np.ones_like(t), 0.1) == math.inf


def test_cruise_lean_settles_where_open_loop_diverges(controller):
    p = sc.preset()
    o = run_scenario_named("cruise_lean", controller, p, duration=6.0)
    assert o.passed, o.metrics
    assert o.metrics["lean_settling_time_s"] < 4.0
    assert abs(o.metrics["final_lean_deg"]) < 0.05
    assert abs(o.metrics["final_speed_error_m_s"]) < 0.01
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    open_loop = sc.Simulator(model, p).run(sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, p), 3.0,
                                           [sc.straight_rolling(p, 3.0).drive_torque, 0.0])
    assert np.max(np.abs(open_loop.signal("lean"))) > math.radians(30)


def test_speed_steps_meet_criterion(controller):
    o = run_scenario_named("speed_steps", controller, sc.preset(), steps=(1.0, 3.0), step_time=6.0)
    assert o.passed, o.metrics
    for key in ("step_0_to_1", "step_1_to_3"):
        assert o.metrics[key]["overshoot_pct"] <= 20.0
        assert abs(o.metrics[key]["steady_state_error"]) <= 0.02


def test_heading_step_meets_criterion(controller):
    o = run_scenario_named("heading_step", controller, sc.preset(), duration=10.0)
    assert o.passed, o.metrics
    assert abs(o.metrics["final_heading_error_deg"]) < 1.0


def test_figure_eight_tracks_headings(controller):
    o = run_scenario_named("figure_eight", controller, sc.preset())
    assert o.passed, o.metrics
    assert o.metrics["peak_lean_deg"] < 10.0


def test_push_recovers(controller):
    o = run_scenario_named("push", controller, sc.preset(), times=(1.0, 5.0), duration=9.0)
    assert o.passed, o.metrics
    assert 0.5 < o.metrics["push_1"]["peak_lean_deg"] < 10.0  # the push did something


def test_push_times_outside_the_run_are_refused_before_simulating(controller):
    # a run that ends before the second push (duration 4 s, pushes at 2 and 8 s) once failed deep in the
    # settling-time computation with an IndexError
    with pytest.raises(ValueError, match=r"push times \[2.0, 8.0\] s must increase within \(0, duration = 4 s\)"):
        run_scenario_named("push", controller, sc.preset(), duration=4.0)


def test_a_run_that_ends_before_a_push_fails_the_scenario_instead_of_raising():
    # a latency sweep's push run that fell over before the second push once raised IndexError from the
    # empty window after it; the controller here breaks the run at 1 s, before both pushes
    class Breaks(Controller):
        sample_time = 0.02

        def __call__(self, t, x, reference):
            return np.zeros(2) if t < 1.0 else np.full(2, np.nan)

    o = run_scenario_named("push", Breaks(), sc.preset(), times=(2.0, 4.0), duration=5.0)
    assert not o.passed
    assert o.metrics["push_1"]["recovery_time_s"] == math.inf and o.metrics["push_2"]["recovery_time_s"] == math.inf
    assert settling_time([], [], 0.5) == math.inf


def test_push_is_the_constrained_impulse_response():
    p = sc.preset()
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    x = sc.InitialCondition(speed=1.0).state(model, p)
    j = np.array([0.0, 3.0])
    x1 = sc.push_state(model, p, x, j)
    kin = lambda s: np.asarray(model.kinematics(x=s, p=p.to_vector(), c=np.zeros(0))["centre_velocity"]).ravel()
    ke = lambda s: float(model.energy(x=s, p=p.to_vector(), c=np.zeros(0))["kinetic"])
    dv = kin(x1) - kin(x)
    # work of the impulse = J . (v_before + v_after) / 2 equals the kinetic energy change
    assert ke(x1) - ke(x) == pytest.approx(float(j @ (kin(x) + kin(x1))[:2]) / 2, rel=1e-9)
    assert dv[1] > 0 and abs(dv[1]) < 3.0 / p.total_mass  # rolling makes the robot heavier than its mass


def test_mismatch_corner_stays_stable(controller):
    corners = mismatch_corners(sc.preset())
    assert len(corners) == 8 and len({c[0] for c in corners}) == 8
    o = run_scenario_named("mismatch", controller, sc.preset(), duration=6.0,
                           corners=["mass+_inertia-_damping-", "mass-_inertia+_damping+"])
    assert o.passed and o.metrics["stable_corners"] == 2, o.metrics


def test_margins_and_report_files(schedule, controller, tmp_path):
    margins = sc.loop_margins(schedule, omega=np.logspace(-3, np.log10(0.999 * np.pi / 0.005), 300))
    assert len(margins) == len(schedule.designs)
    for m in margins:
        assert m["drive_torque"]["phase_margin_deg"] > 45.0
        assert m["tilt_torque"]["disk_margin"] > 0.5
    o = run_scenario_named("cruise_lean", controller, sc.preset(), duration=3.0)
    report = sc.VerificationReport("test", [o], margins)
    paths = report.save(tmp_path)
    data = json.loads(paths["verification"].read_text())
    assert data["scenarios"][0]["name"] == "cruise_lean" and "criterion" in data["scenarios"][0]
    assert paths["cruise_lean"].stat().st_size > 1000
    with pytest.raises(sc.ParameterError, match="did you mean 'push'"):
        run_scenario_named("pusj", controller, sc.preset())

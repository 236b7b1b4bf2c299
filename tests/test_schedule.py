"""Gain schedule, frozen-speed stability, the controller, anti-windup, design-file round trips."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import DESIGN_STATES
from spherectl.control.scheduled_lqr import measure
from spherectl.control.verification import run_scenario_named

CONFIG = "controllers/lqr_cruise.toml"


@pytest.fixture(scope="module")
def schedule():
    return sc.design_schedule(sc.preset(), sc.load_lqr_config(CONFIG))


def test_frozen_speed_closed_loop_stable_on_grid_and_midpoints(schedule):
    checks = schedule.stability()
    speeds = schedule.speeds
    assert len(checks) == 2 * len(speeds) - 1
    assert {c.where for c in checks} == {"grid", "midpoint"}
    for c in checks:
        assert c.max_real_continuous < -0.05, (c.speed, c.max_real_continuous)
        assert c.max_abs_discrete < 1.0 - 2e-4, (c.speed, c.max_abs_discrete)
        if c.speed >= 1.0:  # the open-loop nutation is unstable there
            assert np.max(c.eigenvalues_open_loop.real) > 0.5
    assert not checks[0].heading_included and all(c.heading_included for c in checks[1:])


def test_interpolation_between_grid_points(schedule):
    table = schedule.table()
    k1, k2 = schedule.designs[5].K_discrete, schedule.designs[6].K_discrete
    v1, v2 = schedule.speeds[5], schedule.speeds[6]
    np.testing.assert_allclose(table.gain(0.25 * v1 + 0.75 * v2), 0.25 * k1 + 0.75 * k2, rtol=1e-12)
    np.testing.assert_allclose(table.gain(100.0), schedule.designs[-1].K_discrete)
    x0, u0 = table.trim(3.0)
    op = sc.straight_rolling(sc.preset(), 3.0)
    assert x0[DESIGN_STATES.index("pendulum_pitch")] == pytest.approx(op.pendulum_pitch, rel=1e-12)
    assert u0[0] == pytest.approx(op.drive_torque, rel=1e-12)


def test_measure_agrees_with_analysis_chart(model):
    p = sc.preset()
    ic = sc.InitialCondition(speed=2.0, heading_deg=30, lean_deg=7, spin_deg=50, pendulum_pitch_deg=-12, tilt_deg=4,
                             lean_rate_deg_s=10, yaw_rate_deg_s=-20, pendulum_pitch_rate_deg_s=15, tilt_rate_deg_s=5)
    analysis = sc.build_model(sc.ModelSpec(chart="analysis"))
    xa = ic.state(analysis, p)
    m = measure(ic.state(model, p), model, p)
    for name in ("heading", "lean", "spin", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                 "pendulum_pitch_rate", "tilt_rate"):
        assert m[name] == pytest.approx(xa[analysis.index(name)], abs=1e-12), name
    assert m["forward_speed"] == pytest.approx(2.0, abs=1e-12)


def test_anti_windup_bounds_overshoot_of_saturated_step(schedule, model):
    """0 -> 5 m/s saturates the drive motor for about a second: with conditional integration the
    overshoot stays below 5 %; integrating through the saturation overshoots by more than 15 %."""
    p = sc.preset()
    runs = {}
    for mode in ("clamp", "none"):
        ctrl = sc.ScheduledLqr(schedule.table().replace(anti_windup=mode), model)
        o = run_scenario_named("speed_steps", ctrl, p, steps=(5.0,), step_time=6.0)
        runs[mode] = o.metrics["step_0_to_5"]
        assert o.metrics["peak_drive_torque_nm"] == pytest.approx(10.0)  # saturated
    assert runs["clamp"]["overshoot_pct"] < 5.0
    assert runs["none"]["overshoot_pct"] > 15.0
    assert abs(runs["clamp"]["steady_state_error"]) < 0.02


def test_controller_saturates_and_keeps_integrator(schedule, model):
    p = sc.preset()
    ctrl = sc.ScheduledLqr(schedule.table(), model)
    x = sc.InitialCondition(speed=1.0, lean_deg=20).state(model, p)
    u = ctrl(0.0, x, sc.Reference(1.0, 0.0))
    assert np.all(np.abs(u) <= 10.0) and abs(u[1]) == 10.0
    u = ctrl(0.005, sc.InitialCondition(speed=1.01).state(model, p), sc.Reference(1.0, 0.0))
    assert abs(u[0]) < 10.0
    assert ctrl.integral == pytest.approx(0.005 * 0.01, rel=1e-6)
    u = ctrl(0.01, sc.InitialCondition(speed=2.0).state(model, p), sc.Reference(1.0, 0.0))
    assert u[0] == 10.0  # too fast: full braking torque (positive drive torque rolls backwards)
    assert ctrl.integral == pytest.approx(0.005 * 0.01, rel=1e-6)  # clamped: no integration into saturation
    ctrl.reset()
    assert ctrl.integral == 0.0
    with pytest.raises(sc.ParameterError, match="outside the schedule's grid"):
        ctrl(0.0, x, 7.0)


@pytest.mark.parametrize("discrete", [True, False])
def test_control_law_by_hand(schedule, model, discrete):
    # u = u0(v_ref) - K(v) x_dev with x_dev by hand from measure(); the heading error clipped to
    # +-30 deg on either side; a heading reference of None holds the heading of the first call
    p = sc.preset()
    table = schedule.table().replace(limits=(1e6, 1e6))
    ctrl = sc.ScheduledLqr(table, model, discrete=discrete)
    lim = math.radians(30.0)

    def by_hand(x, v_ref, heading_ref):
        m = measure(x, model, p)
        x0, u0 = table.trim(v_ref)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[DESIGN_STATES.index("heading_error")] = np.clip(m["heading"] - heading_ref, -lim, lim)
        dev[DESIGN_STATES.index("speed_error_integral")] = 0.0
        return u0 - table.gain(m["forward_speed"], discrete=discrete) @ dev

    for heading_deg in (-60.0, -20.0, 20.0, 60.0):
        x = sc.InitialCondition(speed=2.2, heading_deg=heading_deg, lean_deg=1.0).state(model, p)
        ctrl.reset()
        np.testing.assert_allclose(ctrl(0.0, x, sc.Reference(2.5, 0.0)), by_hand(x, 2.5, 0.0), rtol=1e-12, atol=1e-12)
    x_first = sc.InitialCondition(speed=2.2, heading_deg=10.0).state(model, p)
    x_later = sc.InitialCondition(speed=2.2, heading_deg=25.0).state(model, p)
    ctrl.reset()
    np.testing.assert_allclose(ctrl(0.0, x_first, sc.Reference(2.2, None)), by_hand(x_first, 2.2, math.radians(10.0)),
                               rtol=1e-12, atol=1e-12)
    ctrl.integral = 0.0  # the by-hand law has no integral
    np.testing.assert_allclose(ctrl(0.005, x_later, sc.Reference(2.2, None)), by_hand(x_later, 2.2, math.radians(10.0)),
                               rtol=1e-12, atol=1e-12)
    # the two gains differ enough for the choice to show
    assert np.max(np.abs(table.gain(2.2) - table.gain(2.2, discrete=False))) > 1e-3


def test_reference_speed_range_is_the_grid_closed(schedule, model):
    # the grid's ends are references it takes (standstill and the top speed, 6 m/s); beyond them not
    ctrl = sc.ScheduledLqr(schedule.table(), model)
    x = sc.InitialCondition(speed=1.0).state(model, sc.preset())
    for speed in (0.0, 6.0):
        assert np.all(np.isfinite(ctrl(0.0, x, sc.Reference(speed, 0.0))))
    for speed in (-0.01, 6.01):
        with pytest.raises(sc.ParameterError):
            ctrl(0.0, x, sc.Reference(speed, 0.0))


@pytest.mark.parametrize("pitch_offset_deg, integrates", [(-20.0, True), (20.0, False)])
def test_clamp_stops_only_the_integration_into_saturation(schedule, model, pitch_offset_deg, integrates):
    # 0.1 m/s too slow with the pendulum 20 deg off its trim: the drive saturates at +10 N m (behind
    # the pendulum), where the integrator's step lowers the torque: it integrates; or at -10 N m,
    # where the step would push further into saturation: it does not
    p = sc.preset()
    ctrl = sc.ScheduledLqr(schedule.table(), model)
    pitch = math.degrees(sc.straight_rolling(p, 1.0).pendulum_pitch) + pitch_offset_deg
    u = ctrl(0.0, sc.InitialCondition(speed=0.9, pendulum_pitch_deg=pitch).state(model, p), sc.Reference(1.0, 0.0))
    assert abs(u[0]) == 10.0 and ctrl.saturated_samples == 1
    assert ctrl.integral == pytest.approx(0.005 * (0.9 - 1.0) if integrates else 0.0, rel=1e-9, abs=1e-15)
    ctrl(0.005, sc.InitialCondition(speed=1.0).state(model, p), sc.Reference(1.0, 0.0))  # unsaturated
    assert ctrl.saturated_samples == 1


def test_design_json_round_trip(schedule, model, tmp_path):
    path = schedule.save(tmp_path / "design.json")
    data = json.loads(path.read_text())
    assert data["state_names"] == list(DESIGN_STATES)
    assert data["input_names"] == ["drive_torque", "tilt_torque"]
    assert data["state_definitions"]["lean"]["unit"] == "rad"
    g = data["grid"][8]
    assert g["speed"] == schedule.speeds[8]
    np.testing.assert_array_equal(np.array(g["K_discrete"]), schedule.designs[8].K_discrete)
    assert g["operating_point"]["inputs"]["drive_torque"] == schedule.designs[8].operating_point.drive_torque
    assert data["all_stable"] is True
    table = sc.load_schedule(path)
    p = sc.preset()
    x = sc.InitialCondition(speed=2.3, lean_deg=3, heading_deg=10).state(model, p)
    a, b = sc.ScheduledLqr(schedule.table(), model), sc.ScheduledLqr(table, model)
    for t in (0.0, 0.005):
        np.testing.assert_array_equal(a(t, x, sc.Reference(2.5, 0.1, 0.05)), b(t, x, sc.Reference(2.5, 0.1, 0.05)))


def test_design_file_toml_round_trip(tmp_path):
    config = sc.load_lqr_config(CONFIG)
    path = config.save_toml(tmp_path / "copy.toml")
    assert sc.load_lqr_config(path) == config


@pytest.mark.parametrize("change, match", [
    ({"drive_torque_limit": 0.0}, r"drive_torque_limit = 0.0 N m is not allowed"),
    ({"tilt_torque_limit": math.inf}, r"tilt_torque_limit = inf N m is not allowed"),
    ({"speeds": (0.5, 1.0)}, r"must start at 0 m/s"),
    ({"speeds": (0.0, 2.0, 1.0)}, r"strictly increasing"),
    ({"sample_rate": -5}, r"sample_rate = -5"),
    ({"anti_windup": "clmap"}, r"did you mean 'clamp'"),
    ({"heading_min_speed": 9.0}, r"heading_min_speed = 9.0"),
])
def test_impossible_limits_rejected(change, match):
    config = sc.load_lqr_config(CONFIG)
    with pytest.raises(sc.ParameterError, match=match):
        dataclasses.replace(config, **change)


def test_unreachable_top_speed_rejected():
    config = sc.load_lqr_config(CONFIG)
    slow = sc.preset().replace(rolling_damping=50.0)  # max straight speed 1.18 m/s
    with pytest.raises(sc.ParameterError, match=r"top speed 6 m/s is not reachable"):
        sc.design_schedule(slow, config)


def test_bad_design_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[design]\nname = "x"\nsample_rat = 200\n[weights]\nQ = [[1]]\nR = [[1]]\n')
    with pytest.raises(sc.ParameterError, match="did you mean 'sample_rate'"):
        sc.load_lqr_config(bad)

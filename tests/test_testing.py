"""Tests of spherectl.testing (the assertions fail when they should and pass when they should)
and of the pytest plugin's fixtures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import spherectl as sc
from spherectl.exceptions import ParameterError
from spherectl.testing import (assert_closed_loop_meets, assert_onset_between, assert_stable,
                               assert_stable_over_speeds, describe_mode, frozen_speed_eigenvalues)


@pytest.fixture(scope="module")
def schedule():
    return sc.design_schedule(sc.preset("thesis"), sc.load_lqr_config("controllers/lqr_cruise.toml"))


@pytest.fixture(scope="module")
def open_loop_table(schedule):
    """A deliberately unstable design: the schedule with every gain zero (torques held at trim)."""
    t = schedule.table()
    return dataclasses.replace(t, K_discrete=np.zeros_like(t.K_discrete), K_continuous=np.zeros_like(t.K_continuous))


# ---------------------------------------------------------------------- plugin
def test_plugin_fixtures_are_the_presets(thesis_params, prototype_params, lqr_cruise_config):
    assert thesis_params == sc.preset("thesis")
    assert prototype_params == sc.preset("prototype")
    assert lqr_cruise_config == sc.load_lqr_config("controllers/lqr_cruise.toml")


# ---------------------------------------------------------------------- assert_stable
def test_assert_stable_passes_below_the_onset_and_fails_above(thesis_params):
    values = assert_stable(sc.straight_rolling(thesis_params, 0.05), tilt_mode="locked")
    assert np.max(values.real) < 0
    with pytest.raises(AssertionError, match=r"not stable at speed 3 m/s \(straight rolling, tilt locked\)") as info:
        assert_stable(sc.straight_rolling(thesis_params, 3.0), tilt_mode="locked")
    # the offending eigenvalue (growth 1.43 /s at 3 m/s) and its mode, lean and heading rates
    assert "eigenvalue 1.43" in str(info.value)
    assert "oscillatory mode" in str(info.value) and "lean_rate" in str(info.value)


def test_assert_stable_on_a_linear_model_and_matrices(thesis_params):
    lin = sc.linearise(sc.straight_rolling(thesis_params, 1.0), "servo", servo_kp=20.0, servo_kd=1.0)
    with pytest.raises(AssertionError, match=r"at speed 1 m/s .*tilt servo"):
        assert_stable(lin)
    assert_stable(np.diag([-1.0, -2.0]))
    with pytest.raises(AssertionError, match=r"eigenvalue 0\.5 1/s"):
        assert_stable(np.diag([-1.0, 0.5]))
    # the margin: -0.1 is stable but not by 0.2 1/s
    assert_stable(np.diag([-0.1]), margin=0.05)
    with pytest.raises(AssertionError, match=r"real part >= -0\.2 1/s \(margin 0\.2 1/s\)"):
        assert_stable(np.diag([-0.1]), margin=0.2)
    # a neutral eigenvalue (a family of steady motions) is left out
    assert_stable(np.diag([-1.0, 0.0]))


def test_assert_stable_input_errors_raise_parameter_error():
    with pytest.raises(ParameterError, match="must be square"):
        assert_stable(np.zeros((2, 3)))
    with pytest.raises(ParameterError, match=r"margin = -1 is not allowed"):
        assert_stable(np.diag([-1.0]), margin=-1)
    with pytest.raises(ParameterError, match="is not a LinearModel"):
        assert_stable({"A": 1})


def test_describe_mode_names_the_largest_rate_components():
    text = describe_mode(1 + 2j, [0.0, 0.5, 1.0, 0.2], ["lean", "lean_rate", "normal_rate", "tilt_rate"])
    assert text == "oscillatory mode (2 rad/s), mostly normal_rate 1.00, lean_rate 0.50, tilt_rate 0.20"
    # an integrator has no rate content: its own states are named
    assert describe_mode(0j, [0, 0, 1.0], ["lean_rate", "axle_rate", "heading_error"]).endswith("heading_error 1.00")


# ---------------------------------------------------------------------- onset
def test_assert_onset_between_passes_and_fails(thesis_params):
    onset = assert_onset_between(thesis_params, 0.06, 0.08, "locked")
    assert onset.label == "lean/nutation" and onset.direction == "loses stability"
    assert onset.speed == pytest.approx(sc.speed_sweep(thesis_params, np.linspace(0, 0.12, 201)).onset_speeds[0],
                                        abs=1e-6)
    with pytest.raises(AssertionError, match=r"tilt locked: onset speed 0\.072\d* m/s is outside \[0\.2, 0\.5\] m/s: "
                                             r"the lean/nutation mode loses stability there with eigenvalue"):
        assert_onset_between(thesis_params, 0.2, 0.5, "locked")


def test_assert_onset_between_without_an_onset_on_the_grid(thesis_params):
    # passive tilt: the onset (about 0.14 m/s) lies past a grid that ends at 0.1 m/s
    with pytest.raises(AssertionError, match=r"tilt passive: no onset between 0 and 0\.1 m/s, expected one in "
                                             r"\[0\.05, 0\.1\] m/s; at 0\.1 m/s the growth rate is -"):
        assert_onset_between(thesis_params, 0.05, 0.1, "passive", speeds=np.linspace(0, 0.1, 21))
    # a grid that starts unstable
    with pytest.raises(AssertionError, match=r"already unstable at the lowest speed 1 m/s"):
        assert_onset_between(thesis_params, 0.05, 0.1, speeds=np.linspace(1.0, 2.0, 5))
    with pytest.raises(ParameterError, match=r"high = 0\.1 m/s is below low = 0\.2 m/s"):
        assert_onset_between(thesis_params, 0.2, 0.1)


# ---------------------------------------------------------------------- over speeds
def test_frozen_speed_eigenvalues_agree_with_the_schedules_own_check(schedule):
    checks = schedule.stability()
    loops = frozen_speed_eigenvalues(schedule, [c.speed for c in checks])
    for c, lp in zip(checks, loops):
        assert lp.heading_included == c.heading_included
        assert lp.max_real_continuous == pytest.approx(c.max_real_continuous, rel=1e-9, abs=1e-12)
        assert lp.max_abs_discrete == pytest.approx(c.max_abs_discrete, rel=1e-12)


def test_assert_stable_over_speeds_passes_for_the_cruise_design(schedule):
    loops = assert_stable_over_speeds(schedule, np.linspace(0.0, 6.0, 13), margin=0.05)
    assert all(lp.max_real_continuous < -0.05 for lp in loops)


def test_assert_stable_over_speeds_fails_for_a_deliberately_unstable_design(open_loop_table, thesis_params):
    with pytest.raises(AssertionError, match=r"not stable with margin 0 1/s at 2 of 2 speeds: 1, 3 m/s") as info:
        assert_stable_over_speeds(open_loop_table, [1.0, 3.0], params=thesis_params)
    text = str(info.value)
    assert "at speed 3 m/s: largest real part 2.57" in text
    assert "eigenvalue 2.57" in text and "lean_rate" in text


def test_assert_stable_over_speeds_margin_and_a_single_gain(schedule):
    with pytest.raises(AssertionError, match=r"not stable with margin 10 1/s at 13 of 13 speeds"):
        assert_stable_over_speeds(schedule, np.linspace(0.0, 6.0, 13), margin=10.0)
    # the standstill design (no heading) applied at 3 m/s: its one gain does not hold the nutation
    with pytest.raises(AssertionError, match=r"at 1 of 2 speeds: 3 m/s"):
        assert_stable_over_speeds(schedule.designs[0], [0.0, 3.0])
    with pytest.raises(ParameterError, match="a ScheduleTable does not know its plant"):
        assert_stable_over_speeds(schedule.table(), [1.0])
    with pytest.raises(ParameterError, match="is not a GainSchedule"):
        assert_stable_over_speeds("lqr", [1.0])


# ---------------------------------------------------------------------- nonlinear closed loop
def test_assert_closed_loop_meets(schedule, open_loop_table, thesis_params):
    model = sc.build_model(sc.ModelSpec(chart="simulation", drive="torque", tilt="torque"))
    lqr = sc.ScheduledLqr(schedule.table(), model)
    outcome = assert_closed_loop_meets(lqr, thesis_params, "cruise_lean", duration=6.0,
                                       bounds={"peak_lean_deg": (None, 6.0)})
    assert outcome.passed
    with pytest.raises(AssertionError, match=r"scenario cruise_lean \(cruise at 3 m/s from a 5 deg lean.*\n.*"
                                             r"peak_lean_deg = 5 is outside \[-inf, 1\]"):
        assert_closed_loop_meets(lqr, thesis_params, "cruise_lean", duration=6.0,
                                 bounds={"peak_lean_deg": (None, 1.0)})
    # without feedback the nutation grows until the lean limit ends the run
    held = sc.ScheduledLqr(open_loop_table, model)
    with pytest.raises(AssertionError, match=r"criterion not met: lean settles within 0\.25 deg.*cruise: event"):
        assert_closed_loop_meets(held, thesis_params, "cruise_lean", duration=6.0)
    with pytest.raises(ParameterError, match=r"metric 'peak_lean' is not a metric of scenario cruise_lean "
                                             r"\(did you mean 'peak_lean_deg'\?\)"):
        assert_closed_loop_meets(lqr, thesis_params, "cruise_lean", duration=2.0, bounds={"peak_lean": (None, 6.0)})

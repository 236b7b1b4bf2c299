"""A user's test file: pin what the analysis of a design says, so a change that breaks it fails CI.

Copy this file into your own repository's tests. The fixtures ``thesis_params`` and
``lqr_cruise_config`` come from spherectl's pytest plugin (installed with spherectl, no
conftest needed); the assertions from :mod:`spherectl.testing`. Each failure message names the
speed, the offending eigenvalues and the mode.

Run:  python -m pytest examples/test_my_design.py -q
"""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.testing import (assert_closed_loop_meets, assert_onset_between, assert_stable,
                               assert_stable_over_speeds)


@pytest.fixture(scope="module")
def schedule(thesis_params, lqr_cruise_config):
    """My controller: the cruise LQR scheduled from standstill to 6 m/s."""
    return sc.design_schedule(thesis_params, lqr_cruise_config)


def test_slow_rolling_is_stable_without_feedback(thesis_params):
    # below the nutation onset the locked-tilt robot rolls straight on its own
    assert_stable(sc.straight_rolling(thesis_params, 0.05), tilt_mode="locked")


def test_nutation_sets_in_where_the_analysis_says(thesis_params):
    # the lean/nutation mode of the locked-tilt robot loses stability near 0.07 m/s
    onset = assert_onset_between(thesis_params, 0.06, 0.08, "locked")
    assert onset.label == "lean/nutation"


def test_a_heavier_pendulum_keeps_the_onset_low(thesis_params):
    assert_onset_between(thesis_params.replace(pendulum_mass=20.0), 0.0, 0.5, "locked")


def test_my_lqr_stabilises_every_speed_it_was_designed_for(schedule):
    assert_stable_over_speeds(schedule, np.linspace(0.0, 6.0, 25), margin=0.05)


def test_my_lqr_tolerates_a_lighter_pendulum(schedule, thesis_params):
    # the same gains on a plant with a 10 % lighter pendulum
    assert_stable_over_speeds(schedule, np.linspace(0.5, 6.0, 12), params=thesis_params.replace(pendulum_mass=13.5))


def test_my_lqr_removes_the_nutation_on_the_nonlinear_model(schedule, thesis_params):
    model = sc.build_model(sc.ModelSpec(chart="simulation", drive="torque", tilt="torque"))
    controller = sc.ScheduledLqr(schedule.table(), model)
    assert_closed_loop_meets(controller, thesis_params, "cruise_lean", duration=6.0,
                             bounds={"peak_lean_deg": (None, 6.0), "peak_tilt_torque_nm": (None, 10.0)})

"""Deliberately detuned controllers fail exactly the verification criteria they should.

The tuned cruise LQR passes every scenario run here; the same schedule

* without integral action (the speed-error integral's gain column zero) passes everything but the
  speed steps: with the operating torques as feedforward it holds a constant speed on the nominal
  plant to a few mm/s, but after the 1 -> 3 m/s step its steady-state error (mean over the step's
  last second) is 0.024 m/s, measured, outside the 0.02 m/s criterion (tuned: 0.004);
* with a tenth of the lean gain fails every scenario that starts from or produces a lean
  (cruise_lean, heading_step, push, mismatch) and still passes the speed steps, which never lean.

(A torque applied one sample late passes every criterion at 200 Hz with the measured margins,
and is caught sample by sample in ``tests/test_closed_loop_prediction.py``.) The scenarios are
shortened as in ``tests/test_verification.py``; each controller runs each scenario once.
"""

from __future__ import annotations

import dataclasses

import pytest

import spherectl as sc
from spherectl.control import ScheduledLqr
from spherectl.control.lqr import DESIGN_STATES
from spherectl.control.verification import run_scenario_named

SCENARIO_OPTIONS = {
    "cruise_lean": {"duration": 6.0},
    "speed_steps": {"steps": (1.0, 3.0), "step_time": 6.0},
    "heading_step": {"duration": 10.0},
    "push": {"times": (1.0, 5.0), "duration": 9.0},
    "mismatch": {"duration": 6.0, "corners": ["mass+_inertia-_damping-", "mass-_inertia+_damping+",
                                              "mass+_inertia+_damping+"]},
}

EXPECTED_FAILURES = {
    "tuned": set(),
    "no_integral_action": {"speed_steps"},
    "weak_lean_gain": {"cruise_lean", "heading_step", "push", "mismatch"},
}


def _scaled(table, state, factor):
    i = DESIGN_STATES.index(state)
    kd, kc = table.K_discrete.copy(), table.K_continuous.copy()
    kd[:, :, i] *= factor
    kc[:, :, i] *= factor
    return dataclasses.replace(table, K_discrete=kd, K_continuous=kc)


@pytest.fixture(scope="module")
def outcomes():
    p = sc.preset()
    table = sc.design_schedule(p, sc.load_lqr_config("controllers/lqr_cruise.toml")).table()
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    tables = {"tuned": table, "no_integral_action": _scaled(table, "speed_error_integral", 0.0),
              "weak_lean_gain": _scaled(table, "lean", 0.1)}
    return {name: {s: run_scenario_named(s, ScheduledLqr(t, model), p, **opts) for s, opts in SCENARIO_OPTIONS.items()}
            for name, t in tables.items()}


@pytest.mark.parametrize("controller", sorted(EXPECTED_FAILURES))
def test_fails_exactly_the_expected_criteria(outcomes, controller):
    failed = {s for s, o in outcomes[controller].items() if not o.passed}
    assert failed == EXPECTED_FAILURES[controller], {s: o.metrics for s, o in outcomes[controller].items()
                                                     if s in failed ^ EXPECTED_FAILURES[controller]}


def test_integral_action_removes_the_steady_state_speed_error(outcomes):
    tuned = outcomes["tuned"]["speed_steps"].metrics["step_1_to_3"]["steady_state_error"]
    detuned = outcomes["no_integral_action"]["speed_steps"].metrics["step_1_to_3"]["steady_state_error"]
    assert abs(tuned) < 0.005
    assert 0.022 < abs(detuned) < 0.03  # measured 0.0244: just outside the 0.02 m/s criterion
    # and the transient is the same loop otherwise: rise times within 10 %
    rise = [outcomes[c]["speed_steps"].metrics["step_1_to_3"]["rise_time_s"] for c in ("tuned", "no_integral_action")]
    assert rise[1] == pytest.approx(rise[0], rel=0.1)


def test_weak_lean_gain_lets_the_nutation_grow(outcomes):
    tuned, weak = outcomes["tuned"]["cruise_lean"], outcomes["weak_lean_gain"]["cruise_lean"]
    assert tuned.metrics["lean_settling_time_s"] < 3.0 and abs(tuned.metrics["final_lean_deg"]) < 0.05
    assert weak.trajectories["cruise"].status == "event"  # the lean limit (60 deg) ended the run
    assert weak.metrics["peak_lean_deg"] > 30.0

"""ScheduledLqr's compiled step (spherectl.control.lqr_step) against its Python-float step (issue 19).

The compiled law is the scalar law written in CasADi: the same operations in the same order, so the
two must agree to rounding (1e-12 N m) on every state -- across the speed grid's intervals (the
compiled step evaluates again when the speed leaves its interval), outside the grid (held gains),
with the angle wraps (pendulum pitch near +-180 deg), the held heading and the clamp rule.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr_step import _wrap as sx_wrap
from spherectl.control.scheduled_lqr import wrap_angle


@pytest.fixture(scope="module")
def table():
    return sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml")).table()


def test_sx_wrap_is_pythons_floored_wrap():
    a = ca.SX.sym("a")
    f = ca.Function("w", [a], [sx_wrap(a)])
    for v in (-7.0, -math.pi, -3.0, -1e-17, 0.0, 1e-17, 3.0, math.pi, 3.5, 7.0, 100.0, -100.0, 2 * math.pi):
        assert float(f(v)) == wrap_angle(v), v  # bit for bit


@pytest.mark.parametrize("discrete", [True, False])
def test_random_states_give_the_scalar_steps_torques(table, model, discrete):
    rng = np.random.default_rng(23)
    params = sc.preset()
    small = dataclasses.replace(table, limits=(0.5, 0.3))  # saturates often: the clamp rule decides
    for tab in (table, small):
        comp = sc.ScheduledLqr(tab, model, discrete=discrete)
        scal = sc.ScheduledLqr(tab, model, discrete=discrete, compiled=False)
        for _ in range(200):
            ic = sc.InitialCondition(speed=rng.uniform(-1.0, 8.0), lean_deg=rng.uniform(-10, 10),
                                     pendulum_pitch_deg=rng.uniform(-179, 179), tilt_deg=rng.uniform(-5, 5),
                                     lean_rate_deg_s=rng.uniform(-20, 20), heading_deg=rng.uniform(-179, 179))
            x = ic.state(model, params)
            heading = None if rng.uniform() < 0.3 else rng.uniform(-3.0, 3.0)
            ref = sc.Reference(rng.uniform(table.speeds[0], table.speeds[-1]), heading, rng.uniform(-0.3, 0.3))
            a, b = comp(0.0, x, ref), scal(0.0, x, ref)
            assert isinstance(a, np.ndarray) and a.shape == (2,)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
            assert comp.integral == pytest.approx(scal.integral, abs=1e-12)
        assert comp.saturated_samples == scal.saturated_samples
        assert comp._law.index >= 0


def test_closed_loop_across_the_grid_equals_the_scalar_step(table, model):
    """Accelerating from 0.5 to 5 m/s (many grid intervals), a heading step, a turn, saturating."""
    params = sc.preset()
    tab = dataclasses.replace(table, limits=(2.0, 1.0))
    x0 = sc.InitialCondition(speed=0.5, lean_deg=4.0).state(model, params)
    sim = sc.Simulator(model, params)

    def ref(t):
        return sc.Reference(min(5.0, 0.5 + 1.5 * t), 0.6 if t > 1.0 else None, 0.1 if t > 2.0 else 0.0)

    comp = sc.ScheduledLqr(tab, model)
    a = sim.run(x0, 4.0, comp, reference=ref)
    b = sim.run(x0, 4.0, sc.ScheduledLqr(tab, model, compiled=False), reference=ref)
    assert comp.saturated_samples > 0
    intervals = {comp._fast.weights(v)[0] for v in np.linspace(0.5, 5.0, 10)}
    assert len(intervals) > 2  # the reference crosses several grid intervals
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)


def test_a_speed_leaving_the_interval_is_evaluated_in_its_own(table, model):
    """The same controller at 0.6 m/s, then 4.9 m/s, then 0.6 again: each torque is the scalar step's."""
    params = sc.preset()
    comp, scal = sc.ScheduledLqr(table, model), sc.ScheduledLqr(table, model, compiled=False)
    seen = set()
    for v in (0.6, 4.9, 0.6, 9.0, -1.0, 2.5):
        x = sc.InitialCondition(speed=v, lean_deg=2.0).state(model, params)
        np.testing.assert_allclose(comp(0.0, x, sc.Reference(2.0, 0.0)), scal(0.0, x, sc.Reference(2.0, 0.0)),
                                   rtol=0, atol=1e-12)
        seen.add(comp._law.index)
    assert len(seen) >= 3


def test_a_pickled_controller_goes_on_as_the_original(table, model):
    """A process pool pickles controllers: the copy keeps the trim, interval, integrator and heading."""
    import pickle

    params = sc.preset()
    ctrl = sc.ScheduledLqr(table, model)
    x = sc.InitialCondition(speed=2.2, lean_deg=3.0).state(model, params)
    ref = sc.Reference(2.0, None, 0.05)
    for _ in range(3):
        ctrl(0.0, x, ref)
    copy = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_array_equal(copy(0.0, x, ref), ctrl(0.0, x, ref))
    assert copy.integral == ctrl.integral

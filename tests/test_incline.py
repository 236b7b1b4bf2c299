"""Inclines: the hold equilibrium below the limit incline and no hold above it, on the nonlinear
model; gravity tilted in every chart."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.incline import hold_on_incline, limit_incline
from spherectl.model.integrator import integrate

from .conftest import random_physical_state


def _rest_state(model, pitch):
    x = np.zeros(model.nx)
    x[model.index("pendulum_pitch")] = pitch
    return x


@pytest.mark.parametrize("preset", ["thesis", "prototype"])
@pytest.mark.parametrize("fraction", [0.3, 0.9, 0.999])
def test_robot_holds_station_below_the_limit(preset, fraction):
    params = sc.preset(preset)
    zeta = fraction * limit_incline(params)
    hold = hold_on_incline(params, zeta)
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked", incline=True))
    x0 = _rest_state(model, hold.pendulum_pitch)
    # an exact equilibrium of the nonlinear model: every rate and acceleration vanishes
    assert np.max(np.abs(model.xdot(x0, params, [hold.drive_torque], [0.0, zeta]))) < 1e-12
    assert hold.drive_torque == pytest.approx(-params.total_mass * params.gravity * params.shell_radius
                                              * math.sin(zeta), rel=1e-12)
    sol = integrate(model, x0, [0.0, 3.0], params, u=[hold.drive_torque], c=[0.0, zeta])
    assert abs(sol.signal("x")[-1]) < 1e-9


def test_limit_is_the_thesis_formula():
    params = sc.preset("prototype")
    assert limit_incline(params) == pytest.approx(math.asin(0.08 / 0.23), rel=1e-12)  # 20.4 deg, thesis: 20


def test_robot_cannot_hold_above_the_limit():
    params = sc.preset()
    zeta = 1.05 * limit_incline(params)
    with pytest.raises(sc.ParameterError, match=r"steeper than this robot can hold: the limit is asin\(x/r\) = 22.0"):
        hold_on_incline(params, zeta)
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked", incline=True))
    # the most the pendulum can do: horizontal, up the slope, held there by the largest torque its
    # weight can react; the robot still rolls down the slope
    best = -params.pendulum_mass * params.gravity * params.pendulum_offset
    x0 = _rest_state(model, zeta - math.pi / 2)
    sol = integrate(model, x0, np.linspace(0, 3, 7), params, u=[best], c=[0.0, zeta])
    assert np.all(np.diff(sol.signal("x")) < 0) and sol.signal("x")[-1] < -0.05
    # and just below the limit the same best case climbs
    zeta_ok = 0.95 * limit_incline(params)
    sol = integrate(model, _rest_state(model, zeta_ok - math.pi / 2), [0.0, 1.0], params, u=[best],
                    c=[0.0, zeta_ok])
    assert sol.signal("x")[-1] > 0


def test_incline_is_the_same_physics_in_every_chart():
    """Zero incline is flat ground; a nonzero incline moves all charts alike."""
    rng = np.random.default_rng(8)
    params = sc.preset()
    state = random_physical_state(rng, rate=2.0)
    finals = {}
    for chart in ("simulation", "analysis", "thesis"):
        flat = sc.build_model(sc.ModelSpec(chart=chart))
        sloped = sc.build_model(sc.ModelSpec(chart=chart, incline=True))
        x0 = sloped.from_physical(state, params)
        np.testing.assert_allclose(sloped.xdot(x0, params, [0.3, -0.2], [0.0]),
                                   flat.xdot(x0, params, [0.3, -0.2]), atol=1e-13)
        sol = integrate(sloped, x0, [0.0, 1.0], params, u=[0.3, -0.2], c=[0.25], rtol=1e-12, atol=1e-12)
        finals[chart] = (sol.evaluate("geometry", "shell_rotation")[-1], sol.evaluate("geometry", "pendulum_com")[-1])
    for chart in ("analysis", "thesis"):
        np.testing.assert_allclose(finals[chart][0], finals["simulation"][0], atol=1e-8)
        np.testing.assert_allclose(finals[chart][1], finals["simulation"][1], atol=1e-8)


def test_incline_errors():
    with pytest.raises(sc.ParameterError, match=r"incline = 2.0 rad must be finite and within"):
        hold_on_incline(sc.preset(), 2.0)
    with pytest.raises(sc.ModelSpecError, match=r"incline = 0.1 must be True or False"):
        sc.ModelSpec(incline=0.1)

"""CMG theory of thesis 3.1.4 (eqs. 3.2-3.13) and the prototype's flywheels of 3.2.1."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc


def test_prototype_flywheels_against_the_thesis_rounded_figures():
    figures = sc.prototype_cmg_figures()
    omega = 10000 * 2 * math.pi / 60
    assert figures["momentum_each"] == pytest.approx(0.01 * omega, rel=1e-12)
    assert figures["energy_each"] == pytest.approx(figures["momentum_each"] ** 2 / (2 * 0.01), rel=1e-12)
    assert figures["momentum_each"] == pytest.approx(10.472, abs=1e-3)
    assert figures["energy_each"] == pytest.approx(5483.1, abs=0.1)
    # one flywheel rounds to the thesis's 10 N m s and 5000 J (to one significant figure) ...
    assert round(figures["momentum_each"], -1) == 10.0 and round(figures["energy_each"], -3) == 5000.0
    # ... but the pair ("combined") holds about twice both
    assert figures["energy_pair"] / 5000.0 == pytest.approx(2.193, abs=1e-3)
    assert figures["momentum_pair"] / 10.0 == pytest.approx(2.094, abs=1e-3)
    assert "ONE flywheel" in figures["verdict"] and "not reproduced" in figures["verdict"]


def test_precession_and_tilt_rate_are_inverse_and_signed():
    L = sc.prototype_cmg().momentum
    assert sc.precession_torque(L, 2.0) == pytest.approx(-2.0 * L, rel=1e-12)
    assert sc.tilt_rate_for_torque(L, sc.precession_torque(L, 0.37)) == pytest.approx(0.37, rel=1e-12)


def test_pair_output_torque_falls_off_with_cos_tilt_eq_3_13():
    L, rate = 10.0, 1.5
    delta = np.linspace(-1.5, 1.5, 31)
    torque = sc.pair_output_torque(L, delta, rate)
    assert np.allclose(np.abs(torque), 2 * L * rate * np.cos(delta), rtol=1e-12)
    # the torque is minus the rate of change of the net momentum 2 L sin(delta)
    h = 1e-6
    numeric = -(sc.pair_momentum(L, delta + h * rate) - sc.pair_momentum(L, delta - h * rate)) / (2 * h)
    assert np.allclose(torque, numeric, rtol=1e-7, atol=1e-9)
    assert sc.pair_gimbal_rate_for_torque(L, float(torque[20]), float(delta[20])) == pytest.approx(rate, rel=1e-12)


@pytest.mark.parametrize("delta, rate, w_out", [(0.0, 1.0, 2.0), (0.7, -2.0, 0.5), (-1.2, 3.0, -4.0)])
def test_input_power_equals_output_power_eq_3_11(delta, rate, w_out):
    power = sc.pair_power(10.47, delta, rate, w_out)
    assert power.input_power == pytest.approx(power.output_power, rel=1e-12)
    assert power.gimbal_torque == pytest.approx(-10.47 * w_out * math.cos(delta), rel=1e-12)
    assert power.output_torque == pytest.approx(-2 * 10.47 * rate * math.cos(delta), rel=1e-12)


def test_planar_model_gives_eq_3_13_along_a_gimbal_sweep():
    """With the shell held on floor and edge and the pendulum held still, the drive motor balances
    gravity and the pair's torque: drive - Mp g d sin(gamma) = -(-2 L cos(delta) delta_dot)."""
    params = sc.preset("prototype")
    cmg = sc.prototype_cmg()
    # the pendulum 0.5 rad forward presses the shell on the edge; the peak CMG torque (25 N m) stays
    # below what tips the sphere over a 0.2 m edge (M g (sqrt(R^2 - (R - h)^2) - x sin 0.5) = 28 N m)
    setup = sc.StepClimbSetup(step_height=0.2, cmg=cmg, pendulum_angle=-0.5, gimbal_start=math.radians(70),
                              gimbal_end=math.radians(-70), gimbal_sweep_time=3.0, duration=3.0)
    result = sc.simulate_step_climb(params, setup, samples_per_second=100)
    assert set(result.phase) == {"double"}
    gamma, delta, delta_dot = result.state[:, 1], result.state[:, 2], result.state[:, 5]
    assert np.ptp(delta) == pytest.approx(math.radians(140), rel=1e-4)
    gravity = params.pendulum_mass * params.gravity * params.pendulum_offset * np.sin(gamma)
    expected = -sc.pair_output_torque(cmg.momentum, delta, delta_dot)
    assert np.max(np.abs(expected)) > 20.0
    assert np.allclose(result.drive_torque - gravity, expected, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: sc.flywheel_momentum(0.0, 100.0), r"spin_inertia = 0.0 must be > 0"),
        (lambda: sc.flywheel_energy(0.01, float("inf")), r"spin_rate = inf must be a finite number"),
        (lambda: sc.tilt_rate_for_torque(0.0, 1.0), r"momentum = 0.0 N m s"),
        (lambda: sc.pair_gimbal_rate_for_torque(10.0, 1.0, math.pi / 2), r"gimbal_angle = 1.57.* \|gimbal_angle\| < pi/2"),
        (lambda: sc.CMGPair(spin_inertia=0.01, spin_rate=100.0, transverse_inertia=0.0), r"transverse_inertia = 0.0"),
        (lambda: sc.rpm_to_rad_per_s("fast"), r"rpm = 'fast' must be a real number"),
    ],
)
def test_errors(call, message):
    with pytest.raises(sc.ParameterError, match=message):
        call()

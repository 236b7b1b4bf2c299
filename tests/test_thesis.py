"""Closed-form limits derived by hand, and the thesis's own checks (chapter 5.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import energy_conservation, errata_effects, linearise_at_rest, pendulum_period, undamped

from .conftest import random_params


def _two_dof_frequency(m11, m12, m22, k22):
    """Nonzero root of det(K - w^2 M) = 0 for M = [[m11, m12], [m12, m22]], K = diag(0, k22)."""
    return math.sqrt(k22 * m11 / (m11 * m22 - m12**2))


def _expected_frequencies(p: sc.RobotParams) -> dict[str, float]:
    """Small oscillations at rest, derived here from T and V of the planar motions.

    Pitch, pendulum free: rolling x = r theta, pendulum absolute pitch gamma,
      T = 1/2 [(Ms+Mp) r^2 + Iyy_s] theta'^2 - Mp r d theta' gamma' + 1/2 (Mp d^2 + Iyy_p) gamma'^2,
      V = 1/2 Mp g d gamma^2.
    Sideways, tilt free: the same with lean phi, absolute pendulum roll phi + beta and the x
    inertias. Sideways, tilt locked: one rigid body rocking about the contact,
      I = Ms r^2 + Ixx_s + Mp (r - d)^2 + Ixx_p, w^2 = Mp g d / I.
    Pitch, drive locked: the same about the axle with the y inertias.
    """
    ms, mp, r, d, g = p.shell_mass, p.pendulum_mass, p.shell_radius, p.pendulum_offset, p.gravity
    (ixs, iys, _), (ixp, iyp, _) = p.shell_inertia, p.pendulum_inertia
    k = mp * g * d
    return {
        "pitch_free": _two_dof_frequency((ms + mp) * r**2 + iys, -mp * r * d, mp * d**2 + iyp, k),
        "roll_free": _two_dof_frequency((ms + mp) * r**2 + ixs, -mp * r * d, mp * d**2 + ixp, k),
        "roll_locked": math.sqrt(k / (ms * r**2 + ixs + mp * (r - d) ** 2 + ixp)),
        "pitch_locked": math.sqrt(k / (ms * r**2 + iys + mp * (r - d) ** 2 + iyp)),
    }


def _frequencies(params, drive, tilt):
    eig = linearise_at_rest(undamped(params), sc.ModelSpec(chart="analysis", drive=drive, tilt=tilt))
    oscillating = eig[np.abs(eig.imag) > 1e-6]
    assert np.max(np.abs(oscillating.real)) < 1e-9  # undamped at rest: a centre, no growth or decay
    # the rest are the zero eigenvalues of rolling, heading and spin (a defective block computes
    # as +-sqrt(machine eps) scale, hence the loose bound)
    assert np.max(np.abs(eig[np.abs(eig.imag) <= 1e-6])) < 1e-6
    return np.sort(np.abs(oscillating.imag[oscillating.imag > 0]))


@pytest.mark.parametrize("seed", [None, 1, 2])
@pytest.mark.parametrize(
    "drive, tilt, expected",
    [
        ("passive", "locked", ["pitch_free", "roll_locked"]),
        ("passive", "passive", ["pitch_free", "roll_free"]),
        ("locked", "locked", ["pitch_locked", "roll_locked"]),
    ],
)
def test_small_oscillations_at_rest(seed, drive, tilt, expected):
    params = sc.preset() if seed is None else random_params(np.random.default_rng(seed))
    want = _expected_frequencies(undamped(params))
    got = _frequencies(params, drive, tilt)
    assert got.size == 2, got
    np.testing.assert_allclose(got, sorted(want[name] for name in expected), rtol=1e-10)


def test_stiff_tilt_servo_approaches_the_locked_tilt():
    params = sc.preset()
    model = sc.build_model(sc.ModelSpec(chart="analysis", drive="passive", tilt="servo"))
    import casadi as ca

    x = ca.SX.sym("x", model.nx)
    jac = ca.Function("a", [x], [ca.jacobian(model.dynamics(x, 0, undamped(params).to_vector(), [1e6, 0.0]), x)])
    eig = np.linalg.eigvals(np.array(jac(np.zeros(model.nx))))
    slow = np.sort(np.abs(eig.imag[(eig.imag > 1e-6) & (eig.imag < 50)]))
    want = _expected_frequencies(undamped(params))
    np.testing.assert_allclose(slow, sorted([want["pitch_free"], want["roll_locked"]]), rtol=1e-4)


def test_pendulum_period_5_3_1(thesis):
    """Shell held (very large mass), pendulum released 10 deg up, no damping: the thesis's 2.40 s
    (erratum 3: I_yy,p + Mp d^2 = 2.15 kg m^2) and the amplitude-corrected period."""
    result = pendulum_period(thesis)
    f = result.figures
    assert f["inertia_about_axle_kg_m2"] == pytest.approx(2.15)
    assert f["measured_period_s"] == pytest.approx(2.40, rel=5e-3)
    assert f["measured_period_s"] == pytest.approx(f["amplitude_corrected_formula_s"], rel=1e-5)
    # the amplitude correction is resolved: the small-amplitude formula is measurably off
    assert abs(f["measured_period_s"] - f["small_amplitude_formula_s"]) / f["small_amplitude_formula_s"] > 1e-3
    assert result.passed


def test_energy_5_3_2(thesis):
    result = energy_conservation(thesis, duration=10.0)
    assert result.passed and result.figures["max_relative_energy_drift"] < 1e-8


def test_errata_effects_are_measurable(thesis):
    result = errata_effects(thesis, duration=2.0)
    f = result.figures
    assert f["none"]["max_pendulum_com_deviation_m"] == 0.0
    assert f["pendulum_inertia"]["max_pendulum_com_deviation_m"] > 1e-3
    assert f["spin_damping"]["max_pendulum_com_deviation_m"] > 1e-3
    # erratum 1 breaks the conservation of the true energy, erratum 2 cannot (it is a damper)
    assert f["pendulum_inertia"]["undamped_true_energy_relative_drift"] > 1e-4
    assert f["spin_damping"]["undamped_true_energy_relative_drift"] < 1e-8
    assert result.passed

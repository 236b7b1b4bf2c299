"""The estimator model's two transition Jacobians (spherectl.estimation.model): ``"exact"`` is the derivative
of the Runge-Kutta step (checked against central differences), ``"linearised"`` is the Runge-Kutta step of
the model linearised at the sample's start (checked against the zero-order hold ``expm`` of the model's
own ``A, B``, an independent route), and the two agree exactly where the model's Jacobian does not change
along the step (straight rolling) and only to O(h^2) off it."""

import numpy as np
import pytest
import scipy.linalg

import spherectl as sc
from spherectl.estimation.config import EstimatorConfig, SensorConfig
from spherectl.estimation.model import estimator_model, spin_is_cyclic
from spherectl.estimation.sensors import sensor_function, sensor_jacobian
from spherectl.exceptions import ParameterError

P = sc.preset()
PV = P.to_vector()
TS = 0.005


def _state(speed, offset=0.0, seed=0):
    em = estimator_model(SensorConfig(), TS)
    x, u, _ = sc.straight_rolling(P, speed).vectors("torque")
    z = em.from_analysis(x)
    z[:10] += offset * np.random.default_rng(seed).standard_normal(10)
    return z, u


def _zoh(z, u):
    """``exp(A h)`` and ``int_0^h exp(A s) ds B`` of the analysis model's Jacobian at *z* (scipy's expm
    of the augmented matrix), restricted to the estimator's plant states."""
    em = estimator_model(SensorConfig(), TS)
    x = np.concatenate([[0.0, 0.0], z[:10]])
    A, B = (np.asarray(m) for m in em.analysis.dynamics_jacobian(x, u, PV, np.zeros(0)))
    A, B = A[2:, 2:], B[2:]
    M = np.zeros((12, 12))
    M[:10, :10], M[:10, 10:] = A * TS, B * TS
    E = scipy.linalg.expm(M)
    return E[:10, :10], E[:10, 10:]


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_linearised_jacobian_is_the_zero_order_hold_of_the_model_linearised_at_the_start(offset):
    z, u = _state(2.0, offset, seed=3)
    lin = estimator_model(SensorConfig(), TS, jacobian="linearised")
    F, G = (np.asarray(m) for m in lin.step_jacobian(z, u, PV))
    Fz, Gz = _zoh(z, u)
    # the fourth-order Taylor polynomial of expm: the remainder (hA)^5/120 is below 1e-7 of F - I here
    assert np.max(np.abs(F[:10, :10] - Fz)) < 1e-7 * np.max(np.abs(Fz - np.eye(10)))
    assert np.max(np.abs(G[:10] - Gz)) < 1e-7 * np.max(np.abs(Gz))
    # the bias states are random walks: identity, no input
    assert np.array_equal(F[10:, 10:], np.eye(3)) and not F[:10, 10:].any() and not F[10:, :10].any()
    assert not G[10:].any()


@pytest.mark.parametrize("speed", [0.5, 2.0, 5.0])
def test_both_jacobians_agree_at_straight_rolling_where_the_model_jacobian_is_constant_along_the_step(speed):
    z, u = _state(speed)
    exact = estimator_model(SensorConfig(), TS)
    lin = estimator_model(SensorConfig(), TS, jacobian="linearised")
    Fe, Ge = (np.asarray(m) for m in exact.step_jacobian(z, u, PV))
    Fl, Gl = (np.asarray(m) for m in lin.step_jacobian(z, u, PV))
    assert np.max(np.abs(Fe - Fl)) < 1e-12 and np.max(np.abs(Ge - Gl)) < 1e-12


def test_off_a_steady_motion_they_differ_by_the_second_order_term_only():
    z, u = _state(2.0, 0.1, seed=3)
    exact = estimator_model(SensorConfig(), TS)
    lin = estimator_model(SensorConfig(), TS, jacobian="linearised")
    Fe = np.asarray(exact.step_jacobian(z, u, PV)[0])[:10, :10]
    Fl = np.asarray(lin.step_jacobian(z, u, PV)[0])[:10, :10]
    rel = np.linalg.norm(Fe - Fl) / np.linalg.norm(Fe - np.eye(10))
    assert 1e-5 < rel < 1e-2, rel  # measured 1.3e-3: a real but small difference
    # halving the step shrinks the difference of F - I relative to its size by about 2 (O(h^2) over O(h))
    exact2 = estimator_model(SensorConfig(), TS / 2)
    lin2 = estimator_model(SensorConfig(), TS / 2, jacobian="linearised")
    Fe2 = np.asarray(exact2.step_jacobian(z, u, PV)[0])[:10, :10]
    Fl2 = np.asarray(lin2.step_jacobian(z, u, PV)[0])[:10, :10]
    rel2 = np.linalg.norm(Fe2 - Fl2) / np.linalg.norm(Fe2 - np.eye(10))
    assert 1.6 < rel / rel2 < 2.5, (rel, rel2)


def test_exact_jacobian_equals_central_differences_of_the_step():
    z, u = _state(2.0, 0.1, seed=5)
    exact = estimator_model(SensorConfig(), TS)
    F = np.asarray(exact.step_jacobian(z, u, PV)[0])
    eps = 1e-6
    fd = np.column_stack([
        (np.asarray(exact.step(z + eps * e, u, PV)).ravel() - np.asarray(exact.step(z - eps * e, u, PV)).ravel())
        / (2 * eps) for e in np.eye(z.size)])
    assert np.max(np.abs(F - fd)) < 1e-7


def test_transition_jacobian_is_a_checked_estimator_field():
    est = EstimatorConfig.from_tables({"transition_jacobian": "linearised"}, None)
    assert est.transition_jacobian == "linearised" and est.to_dict()["transition_jacobian"] == "linearised"
    with pytest.raises(ParameterError, match="transition_jacobian"):
        EstimatorConfig.from_tables({"transition_jacobian": "taylor"}, None)
    with pytest.raises(ValueError, match="jacobian = 'taylor'"):
        estimator_model(SensorConfig(), TS, jacobian="taylor")


@pytest.mark.parametrize("jacobian", ["exact", "linearised"])
@pytest.mark.parametrize("shell", ["asymmetric", "axisymmetric"])
def test_the_estimator_functions_leave_out_the_cyclic_coordinates_exactly(jacobian, shell):
    # The estimator's Functions evaluate the model with the heading set to 0 (a rotation about the vertical is a
    # symmetry of the robot on flat ground) and, for an axisymmetric shell (spin_is_cyclic), the spin in the
    # dynamics too. Checked against the model's own Functions at the true heading and spin -- the Runge-Kutta
    # step, the measurement (a shell IMU, which turns with the spin) and its Jacobian, the linearised F -- to
    # rounding; on a shell that is not axisymmetric the spin must stay (and the heading still goes).
    params = P.replace(shell_inertia=(0.31, 0.15, 0.22)) if shell == "asymmetric" else P
    cyclic_spin = spin_is_cyclic(params)
    assert cyclic_spin == (shell == "axisymmetric")
    pv = params.to_vector()
    sensors = SensorConfig(imu_body="shell", imu_position=(0.05, -0.02, 0.1))
    em = estimator_model(sensors, TS, jacobian=jacobian, cyclic_spin=cyclic_spin)
    rng = np.random.default_rng(11)
    c = np.zeros(0)
    dyn = lambda x, u: np.asarray(em.analysis.dynamics(x, u, pv, c)).ravel()  # noqa: E731
    for heading, spin in ((0.9, 2.2), (-2.4, -0.7)):
        z = np.concatenate([0.4 * rng.standard_normal(10), 0.01 * rng.standard_normal(3)])
        z[em.index("heading")], z[em.index("spin")] = heading, spin
        u = rng.standard_normal(2)
        x = np.concatenate([[0.0, 0.0], z[:10]])
        k1 = dyn(x, u)
        k2 = dyn(x + TS / 2 * k1, u)
        k3 = dyn(x + TS / 2 * k2, u)
        k4 = dyn(x + TS * k3, u)
        step = x + TS / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(np.asarray(em.step(z, u, pv)).ravel()[:10], step[2:], rtol=1e-13, atol=1e-13)
        y = np.asarray(sensor_function(em.analysis, sensors)(x, u, pv, c)[0]).ravel()
        y += np.concatenate([z[10:13], np.zeros(5)])
        np.testing.assert_allclose(np.asarray(em.measure(z, u, pv)).ravel(), y, rtol=1e-13, atol=1e-13)
        C = np.asarray(sensor_jacobian(em.analysis, sensors)(x, u, pv, c)[0])
        H = np.asarray(em.measure_jacobian(z, u, pv))
        np.testing.assert_allclose(H[:, :10], C[:, 2:], rtol=1e-12, atol=1e-12)
        assert not H[:, em.index("heading")].any() and np.abs(H[:, em.index("spin")]).max() > 0.1
        A = np.asarray(em.analysis.dynamics_jacobian(x, u, pv, c)[0])[2:, 2:] * TS
        assert (np.abs(A[:, em.index("spin")]).max() > 1e-6) == (shell == "asymmetric")
        if jacobian == "linearised":  # F = the Taylor polynomial of exp(hA) of the model's own A at the true state
            F = np.eye(10) + A + A @ A / 2 + A @ A @ A / 6 + A @ A @ A @ A / 24
            np.testing.assert_allclose(np.asarray(em.step_jacobian(z, u, pv)[0])[:10, :10], F, rtol=1e-12, atol=1e-13)

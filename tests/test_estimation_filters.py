"""Kalman filters: the EKF on a linear model is the discrete Kalman filter (python-control dlqe), the
steady-state gain is the DARE's, and the linear output-feedback loop separates (controller and observer
eigenvalues)."""

import casadi as ca
import control
import numpy as np
import pytest
import scipy.linalg

import spherectl as sc
from spherectl.estimation.config import SensorConfig
from spherectl.estimation.filters import (ExtendedKalmanFilter, SteadyStateFilter, ekf_functions, joseph_covariance,
                                         kalman_gain)
from spherectl.estimation.model import estimator_model

P = sc.preset()
PV = P.to_vector()


def _linear_functions(A, B, C):
    """The model Functions of a linear discrete model (z, u, p) -> A z + B u, (A, B), C z, C."""
    nz, nu = B.shape
    z, u, p = ca.SX.sym("z", nz), ca.SX.sym("u", nu), ca.SX.sym("p", 1)
    A_, B_, C_ = ca.DM(A), ca.DM(B), ca.DM(C)
    step = ca.Function("step", [z, u, p], [A_ @ z + B_ @ u])
    jac = ca.Function("step_jac", [z, u, p], [A_ + 0 * p, B_ + 0 * p])
    meas = ca.Function("meas", [z, u, p], [C_ @ z])
    meas_jac = ca.Function("measure_jac", [z, u, p], [C_ + 0 * p])
    return step, jac, meas, meas_jac


def _robot_linear(speed=2.0):
    """The robot's discrete estimator model at straight rolling, heading removed (not detectable)."""
    em = estimator_model(SensorConfig(), 0.005)
    x, u, _ = sc.straight_rolling(P, speed).vectors("torque")
    z = em.from_analysis(x)
    F, G = (np.asarray(m) for m in em.step_jacobian(z, u, PV))
    H = np.asarray(em.measure_jacobian(z, u, PV))
    keep = [i for i, n in enumerate(em.state_names) if n != "heading"]
    Q, R = em.process_covariance(0.5), em.measurement_covariance()
    return em, F[np.ix_(keep, keep)], G[keep], H[:, keep], Q[np.ix_(keep, keep)], R


def test_ekf_on_a_linear_model_converges_to_the_discrete_kalman_filter_of_dlqe():
    # a mass on a spring with a damper, position and velocity measured, a constant bias on the velocity sensor
    ts = 0.01
    Ac = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 0.0], [0.0, 0.0, 0.0]])
    A = scipy.linalg.expm(Ac * ts)
    B = np.array([[0.0], [ts], [0.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    Q = np.diag([1e-6, 1e-4, 1e-7])
    R = np.diag([1e-3, 4e-3])
    ekf = ExtendedKalmanFilter(ekf_functions(*_linear_functions(A, B, C)), [0.0], Q, R)
    ekf.reset(np.zeros(3), np.eye(3))
    for _ in range(6000):
        ekf.update([0.0, 0.0], [0.0])
        ekf.predict([0.0])
    L, Pd, _ = control.dlqe(A, np.eye(3), C, Q, R)
    P_prior = ekf.P
    K_filtered = P_prior @ C.T @ np.linalg.inv(C @ P_prior @ C.T + R)
    np.testing.assert_allclose(P_prior, Pd, rtol=1e-9, atol=1e-9 * np.abs(Pd).max())
    np.testing.assert_allclose(A @ K_filtered, L, rtol=1e-9, atol=1e-9 * np.abs(L).max())  # dlqe's predictor gain


def test_ekf_step_is_the_hand_kalman_step_on_a_linear_model():
    rng = np.random.default_rng(2)
    A = np.eye(3) + 0.01 * rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 1))
    C = rng.normal(size=(2, 3))
    Q, R = np.diag([1e-3, 2e-3, 3e-3]), np.diag([0.1, 0.2])
    P0 = np.diag([1.0, 2.0, 0.5])
    z0, y, u = rng.normal(size=3), rng.normal(size=2), np.array([0.3])
    ekf = ExtendedKalmanFilter(ekf_functions(*_linear_functions(A, B, C)), [0.0], Q, R)
    ekf.reset(z0, P0)
    ekf.update(y, u)
    K = P0 @ C.T @ np.linalg.inv(C @ P0 @ C.T + R)
    z1 = z0 + K @ (y - C @ z0)
    P1 = (np.eye(3) - K @ C) @ P0  # the simple form equals Joseph's at the optimal gain
    np.testing.assert_allclose(ekf.z, z1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ekf.P, P1, rtol=1e-10, atol=1e-12)
    assert ekf.nis() == pytest.approx(float((y - C @ z0) @ np.linalg.solve(C @ P0 @ C.T + R, y - C @ z0)), rel=1e-10)
    ekf.predict(u)
    np.testing.assert_allclose(ekf.z, A @ z1 + B @ u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ekf.P, A @ P1 @ A.T + Q, rtol=1e-10, atol=1e-12)


def test_the_multiplied_out_joseph_form_is_josephs_product_for_any_gain():
    # the update's covariance algebra P - K U - (U' - K S) K' against the product form computed in numpy, for the
    # optimal gain and for gains off it (where the short form P - K H P is wrong at first order)
    rng = np.random.default_rng(4)
    n, m = 7, 3
    X = rng.normal(size=(n, n))
    P0 = X @ X.T + n * np.eye(n)
    H = rng.normal(size=(m, n))
    H[:, 2] = 0.0  # a state no sensor sees
    R = np.diag([0.3, 0.1, 0.7])
    S = H @ P0 @ H.T + R
    K_opt = P0 @ H.T @ np.linalg.inv(S)
    for K in (K_opt, K_opt + 0.05 * rng.normal(size=(n, m)), rng.normal(size=(n, m))):
        IKH = np.eye(n) - K @ H
        joseph = IKH @ P0 @ IKH.T + K @ R @ K.T
        got = np.asarray(joseph_covariance(ca.DM(P0), ca.DM(K), ca.DM(H @ P0), ca.DM(S)))
        np.testing.assert_allclose(got, joseph, rtol=1e-12, atol=1e-12 * np.abs(joseph).max())
        assert np.array_equal(got, got.T)
    K = K_opt + 0.05 * rng.normal(size=(n, m))
    short = (np.eye(n) - K @ H) @ P0
    IKH = np.eye(n) - K @ H
    assert np.abs(short - (IKH @ P0 @ IKH.T + K @ R @ K.T)).max() > 1e-3  # the check above can tell them apart


def test_steady_state_gain_of_the_robot_equals_dlqe():
    _, F, _, H, Q, R = _robot_linear(2.0)
    K, Pp = kalman_gain(F, H, Q, R)
    L, Pd, _ = control.dlqe(F, np.eye(F.shape[0]), H, Q, R)
    np.testing.assert_allclose(Pp, Pd, rtol=1e-9, atol=1e-9 * np.abs(Pd).max())
    np.testing.assert_allclose(F @ K, L, rtol=1e-9, atol=1e-9 * np.abs(L).max())


def test_heading_is_not_detectable_so_the_full_riccati_equation_has_no_solution():
    em = estimator_model(SensorConfig(), 0.005)
    x, u, _ = sc.straight_rolling(P, 2.0).vectors("torque")
    z = em.from_analysis(x)
    F = np.asarray(em.step_jacobian(z, u, PV)[0])
    H = np.asarray(em.measure_jacobian(z, u, PV))
    with pytest.raises(ValueError, match="not detectable"):
        kalman_gain(F, H, em.process_covariance(0.5), em.measurement_covariance())
    keep = [i for i, n in enumerate(em.state_names) if n != "heading"]
    K, _ = kalman_gain(F, H, em.process_covariance(0.5), em.measurement_covariance(), keep=keep)
    assert np.all(K[em.index("heading")] == 0.0) and np.abs(K).max() > 0.0


def test_separation_of_the_linear_output_feedback_loop_run_by_the_filter_code():
    # the robot's discrete model at 2 m/s; a state-feedback gain on the plant states (the biases are not
    # controllable: their columns stay zero) and the steady-state Kalman gain; the loop is run by
    # SteadyStateFilter itself (update, control, predict), and its transition matrix, found by running
    # it from each basis vector of (x, z_prior), has the eigenvalues of F - G Kc and of F - F Kf H
    _, F, G, H, Q, R = _robot_linear(2.0)
    n = F.shape[0]
    plant = list(range(n - 3))
    Kc = np.zeros((2, n))
    Kc[:, plant], _, _ = control.dlqr(F[np.ix_(plant, plant)], G[plant], np.eye(len(plant)), np.eye(2))
    Kf, _ = kalman_gain(F, H, Q, R)
    step, _, meas, _ = _linear_functions(F, G, H)
    flt = SteadyStateFilter(step, meas, [0.0], [0.0, 1.0], np.array([Kf, Kf]), lambda z: 0.0)

    def loop(x, z_prior):
        flt.reset(z_prior)
        flt.update(H @ x, np.zeros(2))
        u = -Kc @ flt.z
        flt.predict(u)
        return np.concatenate([F @ x + G @ u, flt.z])

    M = np.column_stack([loop(e[:n], e[n:]) for e in np.eye(2 * n)])
    got = np.linalg.eigvals(M)
    want = np.concatenate([np.linalg.eigvals(F - G @ Kc), np.linalg.eigvals(F - F @ Kf @ H)])
    # match each wanted eigenvalue to the nearest one found, without replacement
    remaining = list(got)
    for w in want:
        j = int(np.argmin([abs(g - w) for g in remaining]))
        assert abs(remaining[j] - w) < 1e-9, (w, remaining[j])
        remaining.pop(j)
    assert np.max(np.abs(np.linalg.eigvals(F - F @ Kf @ H))) < 1.0  # the observer is stable

"""Observability: hand cases (double integrator, a bias beside a constant or a decaying rate) and the robot's table."""

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.estimation.config import SensorConfig
from spherectl.estimation.model import estimator_model
from spherectl.estimation.observability import observability, observability_table

TS = 0.01


def _double_integrator():
    return np.array([[1.0, TS], [0.0, 1.0]])


def test_double_integrator_with_position_measured_is_observable():
    row = observability(_double_integrator(), [[1.0, 0.0]], ["position", "velocity"], sample_time=TS)
    assert row.rank == 2 and row.unobservable == []
    # information of 1 s of position samples (R = 1): W = sum_k [1, k Ts]' [1, k Ts]; its eigenvalues by hand
    k = np.arange(100) * TS
    w = np.array([[100.0, k.sum()], [k.sum(), (k ** 2).sum()]])
    lam = np.linalg.eigvalsh(w)
    assert row.condition == pytest.approx(math.sqrt(lam[1] / lam[0]), rel=1e-9)
    assert row.weakest_sigma == pytest.approx(1 / math.sqrt(lam[0]), rel=1e-9)


def test_double_integrator_with_velocity_measured_loses_the_position():
    row = observability(_double_integrator(), [[0.0, 1.0]], ["position", "velocity"], sample_time=TS)
    assert row.rank == 1 and row.unobservable == [["position"]]


def test_a_bias_beside_a_constant_rate_is_unobservable_and_named_with_it():
    # y = rate + bias with both constant: only their sum is seen
    F = np.eye(2)
    row = observability(F, [[1.0, 1.0]], ["rate", "gyro_bias"], sample_time=TS)
    assert row.rank == 1 and row.unobservable == [["rate", "gyro_bias"]]
    # a rate that decays by its own dynamics (known) separates from a constant bias
    F = np.diag([math.exp(-2.0 * TS), 1.0])
    row = observability(F, [[1.0, 1.0]], ["rate", "gyro_bias"], sample_time=TS)
    assert row.rank == 2 and row.unobservable == []


def test_robot_without_compass_loses_exactly_position_and_heading_at_every_speed():
    rows = observability_table(sc.preset(), SensorConfig(), [0.0, 2.0, 5.0], 0.005)
    for row in rows:
        assert row.n_states == 18 and row.rank == 15
        assert row.unobservable == [["heading"], ["x"], ["y"]]
        assert math.isfinite(row.condition) and row.condition > 1.0
    assert rows[1].to_dict()["unobservable"] == [["heading"], ["x"], ["y"]]


def test_robot_without_the_drive_encoder_cannot_tell_the_spin():
    # the pendulum IMU does not turn with the shell: without the drive encoder's row nothing sees the spin angle
    em = estimator_model(SensorConfig(imu_body="pendulum"), 0.005)
    x, u, _ = sc.straight_rolling(sc.preset(), 2.0).vectors("torque")
    pv = sc.preset().to_vector()
    z = em.from_analysis(x)
    F = np.asarray(em.step_jacobian(z, u, pv)[0])
    H = np.asarray(em.measure_jacobian(z, u, pv))
    full = observability(F, H, em.state_names, sample_time=0.005)
    assert full.unobservable == [["heading"]]
    no_encoder = np.delete(H, em.measurement_names.index("drive_encoder"), axis=0)
    row = observability(F, no_encoder, em.state_names, sample_time=0.005)
    assert row.rank == em.nz - 2 and row.unobservable == [["heading"], ["spin"]]

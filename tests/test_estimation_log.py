"""The output-feedback loop's bookkeeping, bit for bit: the log's records computed when read against the
per-update formulas, and the loop's fused chart conversions against the generic chain."""

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.design import output_feedback
from spherectl.estimation.loop import EstimationLog, wrap_errors
from spherectl.estimation.noise import SensorStream
from spherectl.model.chart_maps import AnalysisToSimulation, SimulationToAnalysis
from spherectl.model.rotations import _np_matrix_to_quat, np_matrix_to_quat, np_quat_to_matrix, np_rot_x, np_rot_y, np_rot_z
from spherectl.model.sphere import ModelSpec, build_model, simulation_model

P = sc.preset()

NAMES = ["heading", "lean", "spin", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
         "pendulum_pitch_rate", "tilt_rate", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "drive_quantisation",
         "tilt_quantisation"]
MARGINAL = list(range(13))  # the NEES leaves the quantisation states out


def _bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()


def _records(rng, k):
    """*k* updates: estimates, truths (angle errors of many turns, some exact multiples of pi), covariances
    (positive definite, widely scaled), NIS."""
    n = len(NAMES)
    z = rng.standard_normal((k, n)) * np.exp(2 * rng.standard_normal(n))
    truth = z - rng.standard_normal((k, n)) * 1e-2
    truth[:, :5] += 2 * math.pi * rng.integers(-3, 4, (k, 5))
    truth[: k // 4, 0] = z[: k // 4, 0] - math.pi * rng.integers(-4, 5, k // 4)  # errors of exactly m pi
    a = rng.standard_normal((k, n, n)) * np.exp(rng.standard_normal(n))
    P = a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(n)
    return z, truth, P, rng.chisquare(8, k)


def _per_update(z, truth, P, m):
    """What the loop recorded at each update before the log computed its records when read."""
    e = wrap_errors(z - truth, NAMES)
    return (z - e, np.sqrt(np.maximum(np.diag(P), 0.0)),
            float(e[m] @ np.linalg.solve(P[np.ix_(m, m)], e[m])))


def test_the_log_read_at_once_has_the_bits_of_the_per_update_records():
    rng = np.random.default_rng(19)
    z, truth, P, nis = _records(rng, 600)
    log = EstimationLog(NAMES, MARGINAL)
    for k in range(len(z)):
        log.append(0.005 * k, z[k].copy(), truth[k].copy(), P[k].copy(), nis[k])
    a = log.arrays()
    ref = [_per_update(z[k], truth[k], P[k], MARGINAL) for k in range(len(z))]
    assert _bits(a["estimate"]) == _bits(z)
    assert _bits(a["truth"]) == _bits([r[0] for r in ref])
    assert _bits(a["error"]) == _bits([z[k] - r[0] for k, r in enumerate(ref)])
    assert _bits(a["sigma"]) == _bits([r[1] for r in ref])
    assert _bits(a["nees"]) == _bits([r[2] for r in ref])  # a summed-in-another-order dot (einsum) differs here
    assert _bits(a["nis"]) == _bits(nis)
    assert _bits(a["t"]) == _bits(0.005 * np.arange(len(z)))
    # the errors are the wrapped ones, the multiples of pi among them included (estimate minus the reported truth:
    # to the rounding of the estimate's size)
    assert np.all(np.abs(a["error"][:, :5]) <= math.pi + 1e-15 * (1.0 + np.abs(z[:, :5]) + np.abs(truth[:, :5])))
    assert np.any(np.abs(z[:, 0] - truth[:, 0]) > 3 * math.pi)


def test_the_log_of_a_constant_gain_filter_has_no_sigma_nees_or_nis_and_reads_again_after_more_updates():
    rng = np.random.default_rng(7)
    z, truth, P, nis = _records(rng, 20)
    log = EstimationLog(NAMES, MARGINAL)
    for k in range(10):
        log.append(0.01 * k, z[k].copy(), truth[k].copy(), None, nis[k])
    first = log.arrays()
    assert np.all(np.isnan(first["sigma"])) and np.all(np.isnan(first["nees"])) and np.all(np.isnan(first["nis"]))
    first["error"][:] = 0.0  # the caller's copy: the log's records stay
    for k in range(10, 20):
        log.append(0.01 * k, z[k].copy(), truth[k].copy(), P[k].copy(), nis[k])
    a = log.arrays()
    assert len(log) == 20 and a["nees"].shape == (20,)
    assert np.all(np.isnan(a["nees"][:10])) and np.all(np.isfinite(a["nees"][10:]))
    assert _bits(a["nees"][10:]) == _bits([_per_update(z[k], truth[k], P[k], MARGINAL)[2] for k in range(10, 20)])
    assert _bits(a["error"][:10]) != _bits(np.zeros((10, len(NAMES))))
    assert log.t == list(0.01 * np.arange(20)) and log.nees[10] == a["nees"][10]


def test_an_empty_log_reads_as_empty_arrays():
    a = EstimationLog(NAMES, MARGINAL).arrays()
    assert all(v.size == 0 for v in a.values())


# ---------------------------------------------------------------------- the fused chart conversions
def _rotation(rng):
    q = rng.standard_normal(4)
    return np_quat_to_matrix(q / np.linalg.norm(q))


def test_the_quaternion_of_a_matrix_on_python_floats_has_the_bits_of_the_numpy_route():
    rng = np.random.default_rng(3)
    mats = [_rotation(rng) for _ in range(20000)]
    # every branch of Shepperd's method: half turns about each axis and near them, with signed zeros
    for axis in range(3):
        for angle in (math.pi, math.pi - 1e-9, -math.pi + 1e-12, 0.0, 1e-300):
            v = np.zeros(3)
            v[axis] = angle
            mats.append(np_rot_z(v[2]) @ np_rot_y(v[1]) @ np_rot_x(v[0]))
    mats += [np.eye(3), -np.eye(3), np.diag([-0.0, 1.0, -0.0]), rng.standard_normal((3, 3)) * 10,
             np.asfortranarray(_rotation(rng))]
    mats += list(rng.standard_normal((2000, 3, 3)) * np.exp(rng.standard_normal((2000, 1, 1)) * 3))
    branches = set()
    for r in mats:
        fast, ref = np_matrix_to_quat(r), _np_matrix_to_quat(r)
        assert _bits(fast) == _bits(ref), r
        branches.add(int(np.argmax([np.trace(r), r[0, 0], r[1, 1], r[2, 2]])))
    assert branches == {0, 1, 2, 3}
    with np.errstate(all="ignore"):
        bad = np.array([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1.0]])
        assert _bits(np_matrix_to_quat(bad)) == _bits(_np_matrix_to_quat(bad))


@pytest.fixture(scope="module")
def models():
    return simulation_model(), build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))


def _simulation_states(rng, k):
    """Random simulation-chart states: unit and slightly denormalised quaternions, many-turn joint angles."""
    x = rng.standard_normal((k, 13)) * np.array([5, 5, 1, 1, 1, 1, 20, 0.5, 3, 3, 3, 10, 2])
    x[:, 2:6] /= np.linalg.norm(x[:, 2:6], axis=1, keepdims=True) * (1 + 1e-6 * rng.standard_normal((k, 1)))
    x[: k // 10, 2:6] = [1.0, 0.0, 0.0, 0.0]  # upright at rest, as every scenario starts
    x[: k // 20, 8:] = 0.0
    return x


def test_the_fused_conversions_have_the_bits_of_the_generic_chain(models):
    plant, analysis = models
    to_a, to_s = SimulationToAnalysis(plant, analysis, P), AnalysisToSimulation(plant, analysis, P)
    assert to_a.fused and to_s.fused
    read_s, read_a = plant.physical_reader(P), analysis.physical_reader(P)
    rng = np.random.default_rng(5)
    for x in _simulation_states(rng, 3000):
        xa = analysis.from_physical(read_s(x), P)
        assert _bits(to_a(x)) == _bits(xa), x
        assert _bits(to_s(xa)) == _bits(plant.from_physical(read_a(xa), P)), xa
        xa[0] = 0.0  # the estimator's analysis state (position not estimated) through the bound input
        to_s.input[:] = xa
        assert _bits(to_s.convert()) == _bits(plant.from_physical(read_a(xa), P))


def test_the_conversions_of_other_models_take_the_generic_chain(models):
    thesis, analysis = build_model(ModelSpec(chart="thesis")), models[1]
    to_a, to_s = SimulationToAnalysis(thesis, analysis, P), AnalysisToSimulation(thesis, analysis, P)
    assert not to_a.fused and not to_s.fused
    x = np.array([0.3, 0.1, -0.2, 0.5, -0.4, 1.5, 0.2, 0.3, -0.1, 0.2, 0.7, -0.5, 1.0, 0.4])
    xa = to_a(x)
    assert _bits(xa) == _bits(analysis.from_physical(thesis.physical_reader(P)(x), P))
    back = to_s(xa)
    np.testing.assert_allclose(back[:5], x[:5], rtol=0, atol=1e-12)  # the same attitude and centre
    assert _bits(back) == _bits(thesis.from_physical(analysis.physical_reader(P)(xa), P))


def test_the_loop_converts_the_truth_and_the_estimate_as_the_estimator_model_does():
    config = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    controller = sc.ScheduledLqr(sc.design_schedule(P, config).table(), simulation_model())
    loop = output_feedback(controller, P, config.estimator, speeds=config.speeds, seed=2)
    outcome = run_scenario_named("push", loop, P, duration=1.0, times=(0.3, 0.6))
    em, plant = loop.em, loop.plant
    read_s, read_a = plant.physical_reader(P), em.analysis.physical_reader(P)
    biases = np.concatenate([loop.stream.gyro_bias, loop.stream.accel_bias])[:loop._n_bias]
    states = outcome.trajectories["push"].x
    assert len(states) > 100
    for x in states:
        z = em.from_analysis(em.analysis.from_physical(read_s(x), P), biases)
        z[em.index("spin")] = z[em.index("pendulum_pitch")] - x[plant.index("drive_angle")]
        assert _bits(loop.true_estimator_state(x)) == _bits(z)
        z = z + 1e-3 * np.arange(z.size)  # an estimate off the truth
        assert _bits(loop.simulation_state(z)) == _bits(plant.from_physical(read_a(em.to_analysis(z)), P))


def test_the_sensor_stream_draws_and_quantises_as_the_per_step_formulas(models):
    # one draw per sample (noise, then the gyro's and the accelerometer's walks) against the three draws of
    # the module docstring, with the same seed: the same measurements, rounding errors and biases, bit for bit
    config = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    sensors = config.estimator.sensors
    stream = SensorStream(models[0], P, sensors, config.sample_time, seed=11)
    rng = np.random.default_rng(11)
    gyro, accel = rng.normal(0.0, sensors.gyro_initial_bias, 3), rng.normal(0.0, sensors.accel_initial_bias, 3)
    assert _bits(stream.gyro_bias) == _bits(gyro) and _bits(stream.accel_bias) == _bits(accel)
    lsb = np.array([sensors.gyro_lsb] * 3 + [sensors.accel_lsb] * 3 + [sensors.encoder_quantum] * 2)
    sigma = np.array([sensors.gyro_sigma()] * 3 + [sensors.accel_sigma()] * 3 + [0.0, 0.0])
    root = math.sqrt(sensors.sample_time)
    states = _simulation_states(np.random.default_rng(1), 200)
    for k in range(200 * stream.decimation):
        x, u = states[k // stream.decimation], np.array([0.3, -0.1]) * math.sin(k)
        got = stream.sample(k, x, u)
        if k % stream.decimation:
            continue
        y = stream.true_measurement(x, u)
        y[0:3] += gyro
        y[3:6] += accel
        y += sigma * rng.standard_normal(y.size)
        exact = y[6:8].copy()
        y = np.where(lsb > 0, np.round(y / np.where(lsb > 0, lsb, 1.0)) * lsb, y)
        gyro = gyro + sensors.gyro_bias_random_walk * root * rng.standard_normal(3)
        accel = accel + sensors.accel_bias_random_walk * root * rng.standard_normal(3)
        if stream.delay == 0:
            assert got[0] == k and _bits(got[1]) == _bits(y)
        assert _bits(stream.quantisation_error[k]) == _bits(y[6:8] - exact)
        assert _bits(stream.biases) == _bits(np.concatenate([gyro, accel]))
    assert np.any(np.abs(stream.gyro_bias - stream.bias_history[0][1]) > 0)  # the biases walked

"""Sensor models: closed forms at rest and in steady rolling, chart agreement, exact Jacobians, config errors."""

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr_config import load_lqr_config
from spherectl.control.schedule import design_schedule
from spherectl.control.scheduled_lqr import ScheduledLqr
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.config import EstimatorConfig, SensorConfig
from spherectl.estimation.noise import SensorStream, sample_schedule
from spherectl.estimation.sensors import measurement_names, sensor_function, sensor_jacobian
from spherectl.exceptions import ParameterError
from spherectl.model.sphere import ModelSpec, build_model, simulation_model
from spherectl.report.estimation import DEFAULT_IMU_DESIGN

P = sc.preset()
PV = P.to_vector()
G = P.gravity


def _analysis():
    return build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))


def _y(model, cfg, x, u):
    return np.asarray(sensor_function(model, cfg)(x, u, PV, np.zeros(len(model.constants)))[0]).ravel()


@pytest.mark.parametrize("spin", [0.0, 0.7, -2.0])
def test_accelerometer_at_rest_reads_plus_g_along_the_shell_up_axis(spin):
    # shell IMU at the centre, robot at rest with the pendulum hanging down (an equilibrium at any spin):
    # the specific force is R_S' (0, 0, g) = g (-sin(spin), 0, cos(spin)); the gyro reads zero
    model = _analysis()
    x = np.zeros(model.nx)
    x[model.index("spin")] = spin
    x[model.index("pendulum_pitch")] = 0.0
    y = _y(model, SensorConfig(imu_body="shell", imu_position=(0.0, 0.0, 0.0)), x, [0.0, 0.0])
    np.testing.assert_allclose(y[3:6], [-G * math.sin(spin), 0.0, G * math.cos(spin)], atol=1e-12)
    np.testing.assert_allclose(y[0:3], 0.0, atol=1e-14)
    assert y[6] == pytest.approx(-spin, abs=1e-14)  # drive angle alpha = gamma - theta


def test_pendulum_accelerometer_at_rest_reads_plus_g_along_the_pendulum_up_axis():
    model = simulation_model()
    x = np.zeros(model.nx)
    x[model.index("quat_w")] = 1.0
    y = _y(model, SensorConfig(imu_body="pendulum", imu_position=(0.02, -0.01, -0.08)), x, [0.0, 0.0])
    np.testing.assert_allclose(y[3:6], [0.0, 0.0, G], atol=1e-12)


@pytest.mark.parametrize("speed", [1.0, 3.0])
def test_shell_accelerometer_in_steady_rolling_reads_the_centripetal_term(speed):
    # straight rolling at v, spin angle 0: the shell turns about its y axis at w = v / r with the centre
    # moving at constant velocity, so the point p = (px, 0, pz) accelerates by -w^2 (px, 0, pz); the
    # specific force is that minus gravity: (-w^2 px, 0, g - w^2 pz); the gyro reads (0, w, 0)
    px, pz = 0.12, -0.05
    op = sc.straight_rolling(P, speed)
    x, u, _ = op.vectors("torque")
    w = speed / P.shell_radius
    assert op.axle_rate == pytest.approx(w, rel=1e-12)
    cfg = SensorConfig(imu_body="shell", imu_position=(px, 0.3, pz))
    y = _y(_analysis(), cfg, x, u)
    np.testing.assert_allclose(y[3:6], [-w ** 2 * px, 0.0, G - w ** 2 * pz], atol=1e-9)
    np.testing.assert_allclose(y[0:3], [0.0, w, 0.0], atol=1e-12)


def test_pendulum_accelerometer_in_a_steady_turn_sees_the_centripetal_acceleration():
    # in a steady turn the pendulum's attitude and the point's circle are constant: |f|^2 = g^2 + (a_c)^2
    # with a_c = v_P^2 / R_P the centripetal acceleration of the IMU point on its horizontal circle
    op = sc.steady_turn(P, 2.0, tilt=math.radians(8.0))
    x, u, _ = op.vectors("torque")
    model = _analysis()
    cfg = SensorConfig(imu_body="pendulum", imu_position=(0.0, 0.0, 0.0))  # at the shell centre
    y = _y(model, cfg, x, u)
    yaw = op.yaw_rate
    a_c = op.speed * yaw  # the centre moves on a circle at speed v with angular rate yaw: a = v * yaw
    assert float(np.linalg.norm(y[3:6])) == pytest.approx(math.hypot(G, a_c), rel=1e-9)


def test_both_charts_give_the_same_measurements_for_the_same_physical_state():
    rng = np.random.default_rng(3)
    analysis, sim = _analysis(), simulation_model()
    cfg = SensorConfig(imu_body="pendulum", imu_position=(0.03, 0.02, -0.06), current=True)
    for _ in range(3):
        xa = np.concatenate([[0.3, -0.2], rng.normal(0, 0.4, 5), rng.normal(0, 1.5, 5)])
        u = rng.normal(0, 3, 2)
        xs = sim.from_physical(analysis.to_physical(xa, P), P)
        ya, ys = _y(analysis, cfg, xa, u), _y(sim, cfg, xs, u)
        np.testing.assert_allclose(ya[:6], ys[:6], atol=1e-9)
        # encoders: the same angle up to whole turns of the multi-turn drive angle
        np.testing.assert_allclose(np.angle(np.exp(1j * (ya[6:8] - ys[6:8]))), 0.0, atol=1e-9)
        np.testing.assert_allclose(ya[8:], u / cfg.torque_constant, rtol=1e-14)


@pytest.mark.parametrize("body", ["shell", "pendulum"])
def test_sensor_jacobians_equal_finite_differences(body):
    model = _analysis()
    cfg = SensorConfig(imu_body=body, imu_position=(0.05, -0.02, -0.07))
    rng = np.random.default_rng(11)
    x = np.concatenate([[0.0, 0.0], rng.normal(0, 0.3, 5), rng.normal(0, 2.0, 5)])
    u = rng.normal(0, 2, 2)
    C, D = (np.asarray(m) for m in sensor_jacobian(model, cfg)(x, u, PV, []))
    h = 1e-6
    Cn = np.column_stack([(_y(model, cfg, x + h * e, u) - _y(model, cfg, x - h * e, u)) / (2 * h)
                          for e in np.eye(model.nx)])
    Dn = np.column_stack([(_y(model, cfg, x, u + h * e) - _y(model, cfg, x, u - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(C, Cn, atol=2e-6 * max(1.0, np.abs(C).max()))
    np.testing.assert_allclose(D, Dn, atol=2e-6 * max(1.0, np.abs(D).max()))
    assert np.abs(D[3:6]).max() > 1e-3  # the accelerometer sees the torques (through the accelerations)


def test_noise_figures_become_covariances_by_the_stated_convention():
    cfg = SensorConfig(sample_rate=100.0)
    var = cfg.measurement_variances()
    assert var[0] == pytest.approx(cfg.gyro_noise_density ** 2 * 100.0 + cfg.gyro_lsb ** 2 / 12, rel=1e-12)
    assert var[3] == pytest.approx(cfg.accel_noise_density ** 2 * 100.0 + cfg.accel_lsb ** 2 / 12, rel=1e-12)
    assert var[6] == pytest.approx((2 * math.pi / 4096) ** 2 / 12, rel=1e-12)
    assert measurement_names(cfg)[6:] == ["drive_encoder", "tilt_encoder"]


def test_sensor_stream_statistics_latency_and_quantisation():
    model = simulation_model()
    x = np.zeros(model.nx)
    x[model.index("quat_w")] = 1.0
    cfg = SensorConfig(latency=0.012, sample_rate=100.0, gyro_initial_bias=0.02, encoder_counts=1024)
    stream = SensorStream(model, P, cfg, 0.005, seed=5)
    assert (stream.decimation, stream.delay) == (2, 3)  # 12 ms rounds up to 3 samples of 5 ms
    got = [(k, stream.sample(k, x, [0.0, 0.0])) for k in range(2000)]
    arrived = [(k, a) for k, a in got if a is not None]
    assert arrived[0][0] == 3 and all(k - a[0] in (3, 4) for k, a in arrived)
    ys = np.array([a[1] for _, a in arrived])
    assert len(ys) == 999
    biases = np.array([b for _, b, _ in stream.bias_history])
    np.testing.assert_allclose((ys[:, :3] - biases[:999]).std(axis=0), cfg.gyro_sigma(), rtol=0.1)
    np.testing.assert_allclose(ys[:, 6:8], 0.0, atol=1e-15)  # exact zero angle: quantised to zero counts
    q = 2 * math.pi / 1024
    np.testing.assert_allclose(ys[:, 6:] / q, np.round(ys[:, 6:] / q), atol=1e-9)


def test_bad_sensor_and_estimator_tables_name_the_field():
    with pytest.raises(ParameterError, match=r"imu_body = 'hull'"):
        SensorConfig.from_mapping({"imu_body": "hull"})
    with pytest.raises(ParameterError, match=r"gyro_nois_density"):
        SensorConfig.from_mapping({"gyro_nois_density": 1e-4})
    with pytest.raises(ParameterError, match=r"encoder_counts"):
        SensorConfig.from_mapping({"encoder_counts": 2})
    with pytest.raises(ParameterError, match=r"kind"):
        EstimatorConfig.from_tables({"kind": "ukf"}, None)
    assert EstimatorConfig.from_tables(None, None) is None
    with pytest.raises(ParameterError, match=r"sample_rate = 70 Hz"):
        sample_schedule(SensorConfig(sample_rate=70.0), 0.005)


def test_the_streams_compiled_measurement_is_the_virtual_machines_bit_for_bit():
    """SensorStream evaluates the noise-free measurement as generated C (-O2): on the states of a
    closed-loop run (a push and its recovery, the torques the LQR applied and random ones) every
    entry equals the virtual machine's to the last bit -- the encoders and the quantisation round
    these values, so a last-bit change could move a count (the report's numbers would change)."""
    config = load_lqr_config(DEFAULT_IMU_DESIGN)
    model = simulation_model()
    sensors = config.estimator.sensors
    fast = SensorStream(model, P, sensors, config.sample_time)
    plain = SensorStream(model, P, sensors, config.sample_time, compiled=False)
    assert "sensors" in str(plain._fn) and fast._fn is not plain._fn  # two evaluations, one Function
    outcome = run_scenario_named("push", ScheduledLqr(design_schedule(P, config).table(), model), P)
    traj = next(iter(outcome.trajectories.values()))
    rng = np.random.default_rng(3)
    compared = 0
    for x, u in zip(traj.x, traj.u):
        for torque in (u, rng.normal(0.0, 2.0, u.size)):
            a, b = fast.true_measurement(x, torque), plain.true_measurement(x, torque)
            assert a.tobytes() == b.tobytes(), (x, torque, a - b)
            compared += 1
    assert compared > 5000 and np.ptp(traj.x[:, model.index("omega_x")]) > 0.1  # the push moved it

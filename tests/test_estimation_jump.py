"""The push model of the EKF: the jump of the analysis chart's speeds under a horizontal impulse at the shell
centre (spherectl.estimation.jump), against the simulation chart's push, a closed form, Kelvin's impulse theorem
and the filter's ekf_jump Function; the [estimator] impulse_sigma field."""

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.verification import push_state
from spherectl.estimation.config import EstimatorConfig, SensorConfig
from spherectl.estimation.design import build_filter, impulse_covariance
from spherectl.estimation.filters import ExtendedKalmanFilter, ekf_functions
from spherectl.estimation.jump import impulse_jacobian, impulse_jump
from spherectl.estimation.model import RATE_STATES, estimator_model
from spherectl.exceptions import ParameterError
from spherectl.model.params import PARAM_NAMES
from spherectl.model.sphere import ModelSpec, build_model, simulation_model

P = sc.preset()
SIM = simulation_model()
ANALYSIS = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
EM = estimator_model(SensorConfig(), 0.005)

# (InitialCondition, impulse J [N s]): upright cruise; leaning and turning with the pendulum swung and tilted
STATES = [
    (sc.InitialCondition(speed=2.0), (0.0, 4.0)),
    (sc.InitialCondition(speed=1.3, heading_deg=37.0, lean_deg=6.0, spin_deg=50.0, pendulum_pitch_deg=-12.0,
                         tilt_deg=9.0, lean_rate_deg_s=8.0, yaw_rate_deg_s=-15.0, pendulum_pitch_rate_deg_s=20.0,
                         tilt_rate_deg_s=-6.0), (-2.5, 1.7)),
    (sc.InitialCondition(speed=-0.7, heading_deg=-120.0, lean_deg=-11.0, spin_deg=-200.0, pendulum_pitch_deg=25.0,
                         tilt_deg=-14.0, yaw_rate_deg_s=30.0), (3.0, -0.4)),
]


def _analysis(x_sim, params=P):
    return ANALYSIS.from_physical(SIM.to_physical(x_sim, params), params)


@pytest.mark.parametrize("ic, J", STATES)
def test_the_analysis_chart_jump_equals_the_simulation_chart_push_through_the_chart_change(ic, J):
    # two derivations of the same impulse-momentum balance M du = V' J, in two charts' speeds (quaternion and
    # shell-frame rates vs lean/axle/normal rates and the absolute pendulum pitch rate): mapped through the chart
    # conversion they give the same physical state after the push
    x = ic.state(SIM, P)
    after_sim = _analysis(push_state(SIM, P, x, J))
    xa = _analysis(x)
    after = np.asarray(impulse_jump(ANALYSIS)(xa, P.to_vector(), J)).ravel()
    np.testing.assert_allclose(after, after_sim, rtol=0, atol=1e-12)
    assert np.max(np.abs(after - xa)) > 0.05  # the push moved the speeds
    speeds = [ANALYSIS.index(n) for n in RATE_STATES]
    np.testing.assert_array_equal(np.delete(after, speeds), np.delete(xa, speeds))  # coordinates unchanged
    # B = dz+/dJ of the estimator state: the jump on the rate rows, zero on the angles and the biases
    z = EM.from_analysis(xa)
    B = np.asarray(impulse_jacobian(EM)(z, P.to_vector()))
    assert B.shape == (EM.nz, 2)
    dz = EM.from_analysis(after) - z
    np.testing.assert_allclose(B @ np.asarray(J), dz, rtol=0, atol=1e-12)
    rates = [EM.index(n) for n in RATE_STATES]
    assert np.all(np.delete(B, rates, axis=0) == 0.0)


def test_a_push_at_rest_upright_with_the_pendulum_at_the_centre_is_the_rolling_sphere_closed_form():
    # pendulum mass at the shell centre: the free joints keep the pendulum from turning (no impulsive joint torque),
    # so it adds only its mass m_p to the centre's translation. Rolling without slip, v = r w: along the travel
    # (world X at heading 0) J r = (m r^2 + I_yy) w_axle; along the axle (world Y) the shell rolls sideways,
    # v_y = -r lean_rate: -J r = (m r^2 + I_xx) lean_rate, and the tilt joint turns back by as much. The pendulum's
    # inertia must not appear: two different ones give the same jump
    # (RobotParams refuses pendulum_offset = 0, a robot that cannot drive; the model's Functions take it)
    m, r = P.shell_mass + P.pendulum_mass, P.shell_radius
    ixx, iyy, _ = P.shell_inertia
    xa = np.zeros(ANALYSIS.nx)  # at rest, upright, the pendulum hanging, heading 0
    jump = impulse_jump(ANALYSIS)
    for inertia in ((2.0, 2.0, 3.0), (0.3, 0.7, 0.5)):
        pv = P.to_vector()
        pv[PARAM_NAMES.index("pendulum_offset")] = 0.0
        for axis, value in zip("xyz", inertia):
            pv[PARAM_NAMES.index(f"pendulum_inertia_{axis}{axis}")] = value
        forward = np.asarray(jump(xa, pv, [1.0, 0.0])).ravel() - xa
        side = np.asarray(jump(xa, pv, [0.0, 1.0])).ravel() - xa
        i = {n: ANALYSIS.index(n) for n in RATE_STATES}
        assert forward[i["axle_rate"]] == pytest.approx(r / (m * r * r + iyy), rel=1e-12)
        assert side[i["lean_rate"]] == pytest.approx(-r / (m * r * r + ixx), rel=1e-12)
        assert side[i["tilt_rate"]] == pytest.approx(r / (m * r * r + ixx), rel=1e-12)
        for key in ("lean_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate"):
            assert abs(forward[i[key]]) < 1e-14
        for key in ("axle_rate", "normal_rate", "pendulum_pitch_rate"):
            assert abs(side[i[key]]) < 1e-14


@pytest.mark.parametrize("ic, J", STATES)
def test_kelvins_impulse_theorem_the_energy_gained_is_the_impulse_times_the_mean_centre_velocity(ic, J):
    # for an impulsive jump of a system with a quadratic kinetic energy, T+ - T- = J . (v- + v+) / 2 (the work of the
    # impulse at the mean velocity of its point of application), from the energy and kinematics Functions alone
    xa = _analysis(ic.state(SIM, P))
    pv = P.to_vector()
    after = np.asarray(impulse_jump(ANALYSIS)(xa, pv, J)).ravel()

    def kinetic(x):
        return float(ANALYSIS.energy(x=x, p=pv, c=[])["kinetic"])

    def centre(x):
        return np.asarray(ANALYSIS.kinematics(x=x, p=pv, c=[])["centre_velocity"]).ravel()

    gained = kinetic(after) - kinetic(xa)
    work = float(np.dot(np.r_[J, 0.0], (centre(xa) + centre(after)) / 2))
    assert abs(gained) > 0.1
    assert gained == pytest.approx(work, rel=1e-12)


def test_the_jump_covariance_is_heading_invariant_for_an_isotropic_impulse():
    # B rotates with the heading (the impulse is in the world frame), B B' does not: the filter's dead-reckoned
    # heading does not enter its push model
    pv = P.to_vector()
    xa = _analysis(STATES[1][0].state(SIM, P))
    z = EM.from_analysis(xa)
    fn = impulse_jacobian(EM)
    B0 = np.asarray(fn(z, pv))
    z[EM.index("heading")] += 1.1
    B1 = np.asarray(fn(z, pv))
    assert np.max(np.abs(B1 - B0)) > 0.05
    np.testing.assert_allclose(B1 @ B1.T, B0 @ B0.T, rtol=0, atol=1e-14)
    c, s = math.cos(1.1), math.sin(1.1)
    np.testing.assert_allclose(B1, B0 @ np.array([[c, s], [-s, c]]), rtol=0, atol=1e-14)  # B(psi) = B(0) R(psi)'


def test_ekf_jump_adds_the_impulse_covariance_through_B():
    fns = ekf_functions(EM.step, EM.step_jacobian, EM.measure, EM.measure_jacobian, jump_jacobian=impulse_jacobian(EM))
    rng = np.random.default_rng(3)
    z = EM.from_analysis(_analysis(STATES[2][0].state(SIM, P)))
    A = rng.standard_normal((EM.nz, EM.nz))
    Pm = A @ A.T
    sigma = np.array([[4.0, 1.0], [1.0, 9.0]])
    out = np.asarray(fns["ekf_jump"](z, Pm, P.to_vector(), sigma))
    B = np.asarray(impulse_jacobian(EM)(z, P.to_vector()))
    np.testing.assert_allclose(out, Pm + B @ sigma @ B.T, rtol=1e-13, atol=1e-13)
    assert np.array_equal(out, out.T)


def test_the_filter_on_a_detected_push_updates_from_the_jumped_prior():
    # the measurement of the state just after a 4 N s sideways push, fused by a filter that had converged (the
    # prior's angle and rate sigmas 0.05 deg and 0.5 deg/s, a tenth of the start's): detected, and the update is
    # the one of the prior P + B Sigma_J B' (impulse_sigma 10 N s by default), not of P. (The pendulum barely
    # turns -- the tilt joint takes the shell's lean rate -- so the gyro sees 0.15 of the 0.84 rad/s.)
    config = EstimatorConfig()
    flt, em = build_filter(P, config, 0.005, compiled=False)
    x = STATES[0][0].state(SIM, P)
    z = em.from_analysis(_analysis(x))
    u = np.zeros(2)
    B = np.asarray(impulse_jacobian(em)(z, P.to_vector()))
    y = np.asarray(em.measure(z + B @ [0.0, 4.0], u, P.to_vector())).ravel()  # the state after a 4 N s push
    P0 = 0.01 * em.initial_covariance(config)
    flt.reset(z, P0)
    flt.update(y, u)
    assert (flt.inflations, flt.rejected) == (1, 0)
    np.testing.assert_allclose(impulse_covariance(config), 100.0 * np.eye(2))
    fns = ekf_functions(em.step, em.step_jacobian, em.measure, em.measure_jacobian)
    z_ref = np.asarray(fns["ekf_update"](z, P0 + B @ impulse_covariance(config) @ B.T, y, u, P.to_vector(),
                                         flt.R)[0]).ravel()
    np.testing.assert_allclose(flt.z, z_ref, rtol=0, atol=1e-12)
    # the update estimated the push: the rates within 3 of its sigmas of the pushed truth, which lies 12 of them
    # (lean rate 0.84 rad/s, sigma 0.068: one update resolves the impulse to about 0.3 N s) from the prior estimate
    rates = [em.index(n) for n in RATE_STATES]
    truth = z + B @ [0.0, 4.0]
    sigma = np.sqrt(np.diag(flt.P))
    assert np.all(np.abs(flt.z - truth)[rates] < 3 * sigma[rates]), ((flt.z - truth)[rates], sigma[rates])
    assert np.max(np.abs(truth - z)[rates] / sigma[rates]) > 10


def test_a_detection_no_impulse_explains_is_not_taken_for_a_push():
    # the drive and tilt encoders 20 counts off: an impulse moves no angle in an instant, so the jumped prior leaves
    # the NIS almost as high (its fall below the chi-square 0.999 quantile of 2 dof, the generalized likelihood
    # ratio of the jump): rejected, and the update is the one of the rates' prior scaled by NIS/m (a model error)
    config = EstimatorConfig()
    flt, em = build_filter(P, config, 0.005, compiled=False)
    z = em.from_analysis(_analysis(STATES[0][0].state(SIM, P)))
    u, pv = np.zeros(2), P.to_vector()
    y = np.asarray(em.measure(z, u, pv)).ravel()
    y[6:8] += 20 * config.sensors.encoder_quantum
    P0 = 0.01 * em.initial_covariance(config)
    flt.reset(z, P0)
    flt.update(y, u)
    assert (flt.inflations, flt.rejected) == (0, 1)
    fns = ekf_functions(em.step, em.step_jacobian, em.measure, em.measure_jacobian, jump_jacobian=impulse_jacobian(em))
    plain = fns["ekf_update"](z, P0, y, u, pv, flt.R)
    jumped = fns["ekf_update"](z, fns["ekf_jump"](z, P0, pv, impulse_covariance(config)), y, u, pv, flt.R)
    nis0, nis_jumped = float(plain[4]), float(jumped[4])
    assert nis0 > flt.threshold and nis0 - nis_jumped < flt.jump_threshold
    rates = [em.index(n) for n in RATE_STATES]
    scaled = P0.copy()
    scaled[np.ix_(rates, rates)] *= nis0 / em.ny
    np.testing.assert_allclose(flt.z, np.asarray(fns["ekf_update"](z, scaled, y, u, pv, flt.R)[0]).ravel(),
                               rtol=0, atol=1e-12)
    assert np.max(np.abs(flt.z - np.asarray(jumped[0]).ravel())) > 1e-3  # the jumped update would differ


def test_detection_without_a_jump_model_is_refused():
    fns = ekf_functions(EM.step, EM.step_jacobian, EM.measure, EM.measure_jacobian)
    Q, R = EM.process_covariance(0.005), EM.measurement_covariance()
    with pytest.raises(ValueError, match="ekf_jump"):
        ExtendedKalmanFilter(fns, P.to_vector(), Q, R, inflation_quantile=0.999)
    ExtendedKalmanFilter(fns, P.to_vector(), Q, R)  # no detection: no jump model needed


def test_impulse_sigma_is_an_estimator_field_checked_at_load(imu_design_variant):
    assert sc.load_lqr_config("controllers/lqr_cruise_imu.toml").estimator.impulse_sigma == 10.0
    with pytest.raises(ParameterError, match=r"bad.toml.*impulse_sigma.*-1"):
        sc.load_lqr_config(imu_design_variant("impulse_sigma = 10.0", "impulse_sigma = -1.0"))
    with pytest.raises(ParameterError, match=r"impulse_sigma"):
        sc.load_lqr_config(imu_design_variant("impulse_sigma = 10.0", 'impulse_sigma = "big"'))
    with pytest.raises(ParameterError, match=r"impulse_sigma = 0"):
        EstimatorConfig(impulse_sigma=0.0)

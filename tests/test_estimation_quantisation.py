"""The encoders' rounding errors as Gauss-Markov states (``[estimator] encoder_quantisation = "markov"``,
spherectl.estimation.model): the coefficient is the lag-1 correlation of the actual rounding of a steady travel,
the process keeps the stationary variance of the rounding's correlated part (with the white rest on R, q^2/12 in
all), and a filter on a held count no longer averages the count's
constant error down as white noise."""

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.config import EstimatorConfig, SensorConfig
from spherectl.estimation.design import build_filter, output_feedback
from spherectl.estimation.model import ENCODER_NOISE_FRACTION, QUANTISATION_STATES, estimator_model
from spherectl.exceptions import ParameterError
from spherectl.model.sphere import simulation_model
from spherectl.stability.steady import straight_rolling

P = sc.preset()
PV = P.to_vector()
TS = 0.005
Q = SensorConfig().encoder_quantum
V0 = Q ** 2 / 12.0  # the uniform rounding error's variance
VC = (1.0 - ENCODER_NOISE_FRACTION) * V0  # its correlated part, the state's (the rest is white, on R)


def _model(jacobian="linearised"):
    return estimator_model(SensorConfig(), TS, jacobian=jacobian, quantisation="markov")


def _state(em, v=2.0, tilt_rate=0.0):
    x, u, _ = straight_rolling(P, v).vectors("torque")
    z = em.from_analysis(x)
    z[em.index("tilt_rate")] = tilt_rate
    return z, u


def _travel(em, z, u):
    """The encoders' travel over one step, from the model's measurement (its rounding-error states are 0 in z)."""
    rows = [em.measurement_names.index(n) for n in ("drive_encoder", "tilt_encoder")]
    z = np.array(z, dtype=float)
    z[em.quantisation_indices] = 0.0
    z_next = np.asarray(em.step(z, u, PV)).ravel()
    return np.asarray(em.measure(z_next, u, PV)).ravel()[rows] - np.asarray(em.measure(z, u, PV)).ravel()[rows]


@pytest.mark.parametrize("jacobian", ["linearised", "exact"])
def test_the_state_is_the_documented_gauss_markov_process(jacobian):
    em = _model(jacobian)
    assert em.state_names[-2:] == list(QUANTISATION_STATES) and em.nees_indices == list(range(13))
    iq = em.quantisation_indices
    for v, tilt_rate in [(0.0, 0.0), (2.0, 0.0), (2.0, 0.05), (3.0, -0.4), (1.0, 2.0)]:
        z, u = _state(em, v, tilt_rate)
        z[iq] = [0.3 * Q, -0.2 * Q]
        d = _travel(em, z, u)
        f = d / Q - np.floor(d / Q)
        a = np.asarray(em.quantisation_coefficient(z, u, PV)).ravel()
        np.testing.assert_allclose(a, 1 - 6 * f * (1 - f), rtol=0, atol=1e-12)
        z_next = np.asarray(em.step(z, u, PV)).ravel()
        np.testing.assert_allclose(z_next[iq], a * z[iq], rtol=0, atol=1e-18)  # e[k+1] = a e[k]
        Qe = np.asarray(em.step_noise(z, u, PV))
        np.testing.assert_allclose(np.diag(Qe)[iq], (1 - a ** 2) * VC, rtol=1e-12, atol=0)
        assert np.count_nonzero(np.delete(Qe, iq, axis=0)) == 0 and np.count_nonzero(np.delete(Qe, iq, axis=1)) == 0
        np.testing.assert_allclose(a ** 2 * VC + np.diag(Qe)[iq], VC, rtol=1e-12)  # stationary: the correlated part
        F = np.asarray(em.step_jacobian(z, u, PV)[0])
        np.testing.assert_array_equal(F[np.ix_(iq, iq)], np.diag(a))  # the coefficient held, not differentiated
        assert np.count_nonzero(F[iq][:, :13]) == 0 and np.count_nonzero(F[:13][:, iq]) == 0
        H = np.asarray(em.measure_jacobian(z, u, PV))
        enc = [em.measurement_names.index(n) for n in ("drive_encoder", "tilt_encoder")]
        np.testing.assert_array_equal(H[np.ix_(enc, iq)], np.eye(2))  # on its encoder's row, nowhere else
        assert np.count_nonzero(np.delete(H, enc, axis=0)[:, iq]) == 0
    # the limits: standing still both encoders hold their count (a random constant, no new noise)
    z, u = _state(em, 0.0)
    np.testing.assert_array_equal(np.asarray(em.quantisation_coefficient(z, u, PV)).ravel(), [1.0, 1.0])
    assert np.count_nonzero(np.asarray(em.step_noise(z, u, PV))) == 0
    np.testing.assert_allclose(np.diag(em.initial_covariance(EstimatorConfig()))[iq], VC, rtol=1e-15)
    R = np.diag(em.measurement_covariance())
    np.testing.assert_allclose(R[6:8], ENCODER_NOISE_FRACTION * V0, rtol=1e-15)
    # the reading's variance as the model sees it, state plus white part, is the rounding's q^2/12
    np.testing.assert_allclose(np.diag(em.initial_covariance(EstimatorConfig()))[iq] + R[6:8], V0, rtol=1e-15)


def test_the_coefficient_is_the_correlation_of_the_actual_rounding_and_white_when_the_travel_is_spread():
    # the rounding of the sensor stream (numpy round to the quantum) of a steady travel d from a uniform phase:
    # the sample correlation of successive errors against the model's a at that travel, from slow tilts to the
    # drive's aliasing at 39 + 1/7 counts a sample and a whole count a sample (the same error every sample)
    em = _model()
    rng = np.random.default_rng(16)
    theta = rng.uniform(0.0, 1000.0 * Q, 200_000)
    err = lambda t: np.round(t / Q) * Q - t  # noqa: E731
    z, u = _state(em, 2.0)
    targets = [0.02, 1 / 7, 0.25, 0.5, 0.9, 39 + 1 / 7, 39.02, 1.0]
    for counts in targets:
        z[em.index("tilt_rate")] = counts * Q / TS
        d = _travel(em, z, u)[1]
        a = float(np.asarray(em.quantisation_coefficient(z, u, PV)).ravel()[1])
        measured = np.corrcoef(err(theta), err(theta + d))[0, 1]
        assert abs(measured - a) < 0.01, (counts, d / Q, a, measured)
    # a travel spread evenly over a count decorrelates (Widrow's limit: the white model): the mean of a is 0
    rates = (np.arange(400) + 0.5) / 400 * Q / TS + 3 * Q / TS
    mean_a = np.mean([float(np.asarray(em.quantisation_coefficient(np.where(np.arange(z.size) == em.index("tilt_rate"),
                                                                              r, z), u, PV)).ravel()[1])
                      for r in rates])
    assert abs(mean_a) < 0.02, mean_a  # the travel is r Ts to 1e-3 of a count: the average of 1 - 6f(1-f) over f


@pytest.mark.parametrize("quantisation, held", [("white", False), ("markov", True)])
def test_a_filter_on_a_held_count_no_longer_averages_the_tilts_variance_away(quantisation, held):
    # standing still, noise-free measurements: both encoders hold their count for 2 s (400 samples). Fused as white
    # (today's model) the count's constant error is averaged down (measured 0.08 q^2/12); as a Gauss-Markov state
    # with a = 1 its correlated part stays a random constant of variance (1 - phi) q^2/12 that no number of held
    # readings removes (measured 0.82 q^2/12; phi = 0.2)
    cfg = EstimatorConfig(encoder_quantisation=quantisation, transition_jacobian="linearised")
    flt, em = build_filter(P, cfg, TS, compiled=False)
    z, u = _state(em, 0.0)
    flt.reset(z, em.initial_covariance(cfg))
    for _ in range(400):
        flt.update(np.asarray(em.measure(z, u, PV)).ravel(), u)
        flt.predict(u)
    it = em.index("tilt")
    ratio = flt.P[it, it] / V0
    if held:
        assert ratio >= 1.0 - ENCODER_NOISE_FRACTION, ratio
        ie = em.index("tilt_quantisation")
        corr = flt.P[it, ie] / math.sqrt(flt.P[it, it] * flt.P[ie, ie])
        assert corr < -0.95, corr  # tilt + its rounding error known: the two individually only to the count
    else:
        assert ratio < 0.2, ratio


def test_the_loop_logs_the_rounding_errors_truth_and_the_marginal_nees():
    config = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    assert config.estimator.encoder_quantisation == "markov"
    controller = sc.ScheduledLqr(sc.design_schedule(P, config).table(), simulation_model())
    loop = output_feedback(controller, P, config.estimator, speeds=config.speeds, seed=5)
    posterior = []
    update = loop.filter.update
    loop.filter.update = lambda y, u: (update(y, u), posterior.append(loop.filter.P.copy()))
    run_scenario_named("cruise_lean", loop, P, duration=0.2)
    a = loop.log.arrays()
    iq, im = loop.em.quantisation_indices, loop.em.nees_indices
    truth = a["truth"][:, iq]
    assert np.all(np.abs(truth) <= Q / 2 + 1e-12) and np.ptp(truth[:, 0]) > 0.3 * Q  # the drive's error moves
    k = len(a["t"]) - 1
    np.testing.assert_allclose(truth[k], loop.stream.quantisation_error[k], rtol=0, atol=0)
    e, Pm = a["error"][k, im], posterior[k][np.ix_(im, im)]
    np.testing.assert_allclose(a["nees"][k], e @ np.linalg.solve(Pm, e), rtol=1e-12)
    full = a["error"][k] @ np.linalg.solve(posterior[k], a["error"][k])
    assert abs(full - a["nees"][k]) > 1e-6  # the marginal, not the NEES of all 15 states


def test_a_bad_quantisation_model_names_the_field(imu_design_variant):
    bad = imu_design_variant('encoder_quantisation = "markov"', 'encoder_quantisation = "pink"')
    with pytest.raises(ParameterError, match=r"bad.toml.*encoder_quantisation.*pink.*white, markov"):
        sc.load_lqr_config(bad)
    with pytest.raises(ParameterError, match=r"encoder_quantisation = 'gauss'"):
        EstimatorConfig(encoder_quantisation="gauss")
    assert EstimatorConfig().encoder_quantisation == "white"  # design files without the field: as before

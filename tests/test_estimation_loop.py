"""The output-feedback loop on the nonlinear plant: NEES/NIS consistency over Monte Carlo runs, a biased gyro
estimated within its covariance, the constant-gain filter in the loop, and the design files."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.output_feedback import monte_carlo_consistency
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.config import EstimatorConfig, SensorConfig
from spherectl.estimation.design import output_feedback
from spherectl.exceptions import ParameterError
from spherectl.model.sphere import simulation_model
from spherectl.simulation.controller import Controller
from spherectl.report.estimation import estimation_stage, push_consistency

P = sc.preset()


@pytest.fixture(scope="module")
def lqr():
    config = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    schedule = sc.design_schedule(P, config)
    return sc.ScheduledLqr(schedule.table(), simulation_model()), config


def test_nees_and_nis_inside_their_95_percent_bounds_when_the_truth_has_the_filters_process_noise(lqr):
    # the standard Monte Carlo check (10 seeds, 1 s of cruise_lean): at every update the NEES (NIS) averaged over
    # the runs lies inside chi2.ppf([.025, .975], N n) / N. The plant is driven by the white angular acceleration
    # the filter assumes (its process_noise, as jumps of the speeds between samples: the textbook check); on the
    # deterministic plant the filter is pessimistic by exactly that noise (docs/guide/estimation.md, measured:
    # mean ANEES 9.7 of 13, below the lower bound at 2/3 of the updates)
    controller, config = lqr
    est = config.estimator
    mc = monte_carlo_consistency(controller, P, est, scenario="cruise_lean", runs=10, speeds=config.speeds,
                                 duration=1.0, plant_process_noise=est.process_noise)
    assert mc["updates"] == 200 and mc["n_states"] == 13 and mc["n_measurements"] == 8
    lo, hi = mc["nees_bounds"]
    assert lo < 13 < hi and mc["nis_bounds"][0] < 8 < mc["nis_bounds"][1]
    anees, anis = np.array(mc["anees"]), np.array(mc["anis"])
    # the encoders' rounding errors are Gauss-Markov states of the filter (encoder_quantisation = "markov"), the
    # NEES the marginal over the 13 plant and bias states. Measured: ANEES mean 12.70 inside its bounds at 97 % of
    # the updates (below at 1 %), ANIS 7.62 inside at 92 % (a consistent filter: near 95 %). With the rounding fused as
    # white noise (the model before) ANEES 13.99 inside at only 80.5 %, above the bound at 18.5 % where the tilt holds
    # a count (docs/guide/estimation.md)
    assert config.estimator.encoder_quantisation == "markov"
    assert mc["anis_inside_95"] >= 0.90, anis.round(1).tolist()
    assert mc["nis_bounds"][0] <= mc["mean_anis"] <= mc["nis_bounds"][1]
    assert lo <= mc["mean_anees"] <= hi
    assert mc["anees_inside_95"] >= 0.95, anees.round(1).tolist()
    assert np.mean(anees < lo) <= 0.03 and np.mean(anees > hi) <= 0.03, anees.round(1).tolist()
    assert anees.max() <= 1.1 * hi, anees.round(1).tolist()


def test_mpc_imu_design_nees_and_nis_inside_their_95_percent_bounds():
    # controllers/mpc_cruise_imu.toml (50 Hz): the same check, 10 runs of 2 s (100 updates), the rounding errors as
    # Gauss-Markov states carrying 80 % of q^2/12, the white rest on R; measured ANEES 13.48 inside at 97 % (never
    # below), ANIS 7.71 inside at 92 %. With the white model ANEES 14.42 inside at 91 % (above at updates 66-78), ANIS at
    # 96 %; with the state carrying the whole q^2/12 and the white part on top, 91 % and 91 %; on the deterministic
    # plant ANEES 10.3, below the lower bound at 48 % of the updates
    config = load_mpc_config("controllers/mpc_cruise_imu.toml")
    schedule, mpc = design_mpc(P, config)
    est = config.estimator
    mc = monte_carlo_consistency(mpc, P, est, scenario="cruise_lean", runs=10, speeds=tuple(schedule.speeds),
                                 duration=2.0, plant_process_noise=est.process_noise)
    assert mc["updates"] == 100
    lo, hi = mc["nees_bounds"]
    anees = np.array(mc["anees"])
    assert est.encoder_quantisation == "markov" and mc["n_states"] == 13
    assert mc["anis_inside_95"] >= 0.90, mc["anis"]
    assert lo <= mc["mean_anees"] <= hi and mc["nis_bounds"][0] <= mc["mean_anis"] <= mc["nis_bounds"][1]
    assert np.mean(anees < lo) <= 0.03 and mc["anees_inside_95"] >= 0.93, anees.round(1).tolist()


def _push_consistency(controller, est, speeds, **options):
    """The Monte Carlo NEES/NIS check of the push scenario shortened to pushes at 0.5 and 1.5 s of 2.5 s, the truth
    driven by the filter's process noise; with the ANEES (ANIS) of the push updates and the five after each."""
    mc = monte_carlo_consistency(controller, P, est, scenario="push", runs=10, speeds=speeds, times=(0.5, 1.5),
                                 duration=2.5, plant_process_noise=est.process_noise, **options)
    k = [round(t * est.sensors.sample_rate) for t in (0.5, 1.5)]
    window = np.concatenate([np.arange(i, i + 6) for i in k])
    return mc, np.array(mc["anees"]), np.array(mc["anis"]), window


def test_push_nees_and_nis_inside_their_95_percent_bounds(lqr):
    # the push scenario's two 4 N s sideways impulses, 10 seeds. A detected push is modelled as what it is, an unknown
    # impulse at the shell centre (the prior gets B Sigma_J B', spherectl.estimation.jump), so the filter stays
    # consistent through it: the ANEES of the push update and of the five after it inside the bounds (within a
    # quarter above the upper one: a consistent filter has 5 % of its updates outside, 12 at once are not all inside
    # every time). Measured: the mean ANEES 15.9 (bounds 10.0-16.4), inside at 70 % of the updates, 12.9-14.1 at and
    # after the pushes; ANIS 7.9, inside at 95 %. The updates above the bound are those where an encoder's
    # quantisation error is not white (a count held by the upright tilt before the first push, the drive encoder
    # advancing a near-whole number of counts a sample before the second: 30 % of the updates above, the cruise
    # test's 19 %), which the next check takes out. The former NIS/m scaling of the rates' prior (3.9 for a 30-sigma
    # error): ANEES 994 and 1380 at the pushes, mean 29.8, inside at 41 %
    controller, config = lqr
    est = config.estimator
    mc, anees, anis, window = _push_consistency(controller, est, config.speeds)
    assert mc["updates"] == 500
    lo, hi = mc["nees_bounds"]
    assert np.all((anees[window] >= lo) & (anees[window] <= 1.25 * hi)), anees[window].round(1).tolist()
    assert lo <= anees[window].mean() <= hi and np.all(anis[window] <= 1.25 * mc["nis_bounds"][1]), \
        (anees[window].round(1).tolist(), anis[window].round(1).tolist())
    assert lo <= mc["mean_anees"] <= hi and mc["nis_bounds"][0] <= mc["mean_anis"] <= mc["nis_bounds"][1]
    # (the figures above are the white quantisation model's; with the encoder rounding-error states of the design,
    # measured: ANEES 12.22, inside at 97 %, below the lower bound at 3 %; ANIS 7.88, inside at 88.8 %)
    assert est.encoder_quantisation == "markov"
    assert mc["anis_inside_95"] >= 0.85, anis.round(1).tolist()
    assert mc["anees_inside_95"] >= 0.93 and np.mean(anees < lo) <= 0.06 and anees.max() <= 2.5 * hi, \
        anees.round(1).tolist()
    # the encoders' quantisation made white (2^20 counts a revolution): the push model alone, inside at nearly every
    # update (measured: ANEES inside at 95 %, mean 13.9, max 18.0 -- 16.6 the highest after a push --; ANIS inside at
    # 96 %). The former NIS/m scaling:
    # inside at 94 % too -- the pushes are 6 of 500 updates -- but ANEES 7822 and 9059 at the pushes, mean 47.8
    fine = dataclasses.replace(est, sensors=dataclasses.replace(est.sensors, encoder_counts=2 ** 20))
    mc, anees, anis, window = _push_consistency(controller, fine, config.speeds)
    lo, hi = mc["nees_bounds"]
    assert np.all(anees[window] <= 1.25 * hi) and lo <= anees[window].mean() <= hi, anees[window].round(1).tolist()
    assert np.all(anis[window] <= 1.25 * mc["nis_bounds"][1]), anis[window].round(1).tolist()
    assert lo <= mc["mean_anees"] <= hi and mc["nis_bounds"][0] <= mc["mean_anis"] <= mc["nis_bounds"][1]
    assert mc["anees_inside_95"] >= 0.9 and mc["anis_inside_95"] >= 0.85, \
        (anees.round(1).tolist(), anis.round(1).tolist())


def test_mpc_imu_design_push_nees_and_nis_inside_their_95_percent_bounds():
    # controllers/mpc_cruise_imu.toml (50 Hz, 125 updates), the same push check. Measured with the white quantisation
    # model: ANEES mean 14.2, inside at 92 %, 13.7-15.8 at the pushes and the five updates after; ANIS 7.9 inside at
    # 98 %; with the design's rounding-error states ANEES 13.01 inside at 98.4 %, ANIS 7.84 at 88 %. The former NIS/m scaling:
    # ANEES 205 and 348 at the pushes, 31-76 five updates later, mean 23.8, inside at 58 %
    config = load_mpc_config("controllers/mpc_cruise_imu.toml")
    schedule, mpc = design_mpc(P, config)
    mc, anees, anis, window = _push_consistency(mpc, config.estimator, tuple(schedule.speeds))
    assert mc["updates"] == 125
    lo, hi = mc["nees_bounds"]
    assert np.all((anees[window] >= lo) & (anees[window] <= 1.25 * hi)), anees[window].round(1).tolist()
    assert lo <= anees[window].mean() <= hi and np.all(anis[window] <= 1.25 * mc["nis_bounds"][1])
    assert lo <= mc["mean_anees"] <= hi and mc["nis_bounds"][0] <= mc["mean_anis"] <= mc["nis_bounds"][1]
    assert mc["anees_inside_95"] >= 0.93 and np.mean(anees < lo) <= 0.06, anees.round(1).tolist()
    assert mc["anis_inside_95"] >= 0.85, anis.round(1).tolist()


def test_plant_process_noise_jumps_exactly_the_analysis_speeds_and_the_simulator_applies_it(lqr):
    controller, config = lqr
    q = 0.3
    loop = output_feedback(controller, P, config.estimator, speeds=config.speeds, seed=3, plant_process_noise=q)
    x = sc.InitialCondition(speed=2.0, lean_deg=4.0, tilt_deg=3.0, pendulum_pitch_deg=-10.0, lean_rate_deg_s=4.0,
                            yaw_rate_deg_s=7.0).state(loop.plant, P)
    z0 = loop.true_estimator_state(x)
    loop.process_noise.reset()
    jumped = loop.process_noise(x)
    loop.process_noise.reset()
    w = q * math.sqrt(loop.sample_time) * loop.process_noise.rng.standard_normal(5)
    dz = loop.true_estimator_state(jumped) - z0
    speeds = [loop.em.index(n) for n in ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")]
    np.testing.assert_allclose(dz[speeds], w, atol=1e-12)  # exactly the speed block q^2 Ts of the filter's Q
    assert np.max(np.abs(np.delete(dz, speeds))) < 1e-12 and np.array_equal(jumped[:8], x[:8])

    class Zero(Controller):
        sample_time = 0.005

        def __call__(self, t, x, reference):
            return np.zeros(2)

    class Jumper(Zero):  # the plant's state replaced at the third sample
        def plant_disturbance(self, t, x):
            return jumped if abs(t - 3 * self.sample_time) < 1e-12 else None

    tr = sc.Simulator(loop.plant, P).run(x, 0.03, Jumper())
    i = int(np.argmin(np.abs(tr.t - 0.015)))
    np.testing.assert_array_equal(tr.x[i], jumped)  # recorded as the state at the sample, integrated on from it
    free = sc.Simulator(loop.plant, P).run(jumped, 0.015, Zero())
    np.testing.assert_allclose(tr.x[-1], free.x[-1], rtol=1e-6, atol=1e-9)


def test_a_biased_gyro_is_estimated_within_its_predicted_covariance(lqr):
    controller, config = lqr
    est = dataclasses.replace(config.estimator, sensors=dataclasses.replace(config.estimator.sensors,
                                                                              gyro_initial_bias=0.05))
    loop = output_feedback(controller, P, est, speeds=config.speeds, seed=4)
    outcome = run_scenario_named("cruise_lean", loop, P, duration=3.0)
    assert outcome.metrics["peak_lean_deg"] < 6.0
    true_bias = loop.stream.gyro_bias
    assert np.all(np.abs(true_bias) > 0.005)  # a bias worth estimating on every axis (seeded draw)
    a = loop.log.arrays()
    i = [loop.em.index(f"gyro_bias_{c}") for c in "xyz"]
    error, sigma = a["error"][-1, i], a["sigma"][-1, i]
    assert np.all(np.abs(error) < 3.0 * sigma), (error, sigma)
    assert np.all(sigma < 0.5 * 0.05)  # the filter learned: its sigma fell well below the turn-on sigma
    assert np.all(np.abs(error) < 0.2 * np.abs(true_bias).max())


def test_constant_gain_filter_in_the_loop_holds_the_cruise(lqr):
    controller, config = lqr
    loop = output_feedback(controller, P, dataclasses.replace(config.estimator, kind="steady"), speeds=config.speeds)
    outcome = run_scenario_named("cruise_lean", loop, P, duration=6.0)
    assert outcome.passed, outcome.metrics
    a = loop.log.arrays()
    lean = loop.em.index("lean")
    assert np.sqrt(np.mean(a["error"][100:, lean] ** 2)) < math.radians(0.2)


def test_latency_is_compensated_by_prediction(lqr):
    # 30 ms of latency (6 samples): the loop still settles the 5 deg lean at 3 m/s
    controller, config = lqr
    est = dataclasses.replace(config.estimator, sensors=dataclasses.replace(config.estimator.sensors, latency=0.03))
    loop = output_feedback(controller, P, est, speeds=config.speeds)
    assert loop.stream.delay == 6
    outcome = run_scenario_named("cruise_lean", loop, P, duration=6.0)
    assert outcome.passed, outcome.metrics


def test_design_files_with_and_without_an_estimator():
    assert sc.load_lqr_config("controllers/lqr_cruise.toml").estimator is None
    imu = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    assert imu.estimator.kind == "ekf" and imu.estimator.sensors.encoder_counts == 4096
    mpc = load_mpc_config("controllers/mpc_cruise_imu.toml")
    assert mpc.estimator.sensors.sample_rate == 50.0
    assert load_mpc_config("controllers/mpc_cruise.toml").estimator is None


def test_bad_estimator_tables_in_a_design_file_name_file_and_field(imu_design_variant):
    with pytest.raises(ParameterError, match=r"bad.toml.*imu_body"):
        sc.load_lqr_config(imu_design_variant('imu_body = "pendulum"', 'imu_body = "hull"'))
    with pytest.raises(ParameterError, match=r"unknown table \[estimater\].*estimator"):
        sc.load_lqr_config(imu_design_variant("[estimator]", "[estimater]"))


def test_sensor_defaults_are_the_documented_hardware_figures():
    s = SensorConfig()
    assert s.gyro_noise_density == pytest.approx(math.radians(0.014), rel=0.02)  # BMI088: 0.014 deg/s/sqrt(Hz)
    assert s.accel_noise_density == pytest.approx(175e-6 * 9.80665, rel=0.02)  # BMI088: 175 ug/sqrt(Hz)
    assert s.gyro_lsb == pytest.approx(math.radians(2000.0 / 32768.0), rel=0.01)
    assert s.accel_lsb == pytest.approx(16 * 9.80665 / 32768.0, rel=0.01)
    assert EstimatorConfig().sensors == s


def test_report_stage_shows_observability_error_band_and_both_modes():
    class _Progress:
        def total(self, n):
            self.n = n

        def step(self, text):
            pass

    out = estimation_stage(P, SimpleNamespace(scenarios=("cruise_lean",)), _Progress())
    assert [i.name for i in out.images] == ["estimation_error"] and out.images[0].data[:4] == b"\x89PNG"
    names = [c["name"] for c in out.criteria]
    assert names == ["observability", "LQR + EKF cruise_lean"]
    assert all(c["passed"] for c in out.criteria), out.criteria
    assert out.data["observability"]["2 m/s"]["unobservable"] == "heading, x, y"
    # the encoders' rounding-error states (encoder_quantisation = "markov"): observable through the dynamics while
    # the robot moves; standing still, where both counts hold, the spin and the lean/tilt split only to a count
    assert out.data["observability"]["2 m/s"]["rank"] == "17 of 20"
    assert out.data["observability"]["0 m/s"]["rank"] == "15 of 20"
    assert (out.data["observability"]["0 m/s"]["unobservable"]
            == "heading, lean+tilt+tilt_quantisation, spin+drive_quantisation, x, y")
    row = out.data["full_state_vs_output_feedback"]["cruise_lean"]
    assert row["full_state"] == "pass" and row["output_feedback"] == "pass" and " -> " in row["peak_lean_deg"]


def test_the_report_push_consistency_is_the_monte_carlo_check_and_can_fail(lqr):
    # the estimation stage's push check (its runs as jobs) gives monte_carlo_consistency's numbers; 2 seeds here
    # (the stage runs 10). Without push detection the ANEES at the pushes is far above its bound: the criterion fails
    class _Progress:
        def step(self, text):
            pass

    controller, config = lqr
    est = config.estimator
    data, criterion = push_consistency(controller, P, est, config.speeds, _Progress(), runs=2)
    mc = monte_carlo_consistency(controller, P, est, scenario="push", runs=2, speeds=config.speeds, times=(0.5, 1.5),
                                 duration=2.5, plant_process_noise=est.process_noise)
    assert data["ANEES mean"] == mc["mean_anees"] and data["ANIS inside"] == mc["anis_inside_95"]
    assert data["ANEES at the pushes"] == [mc["anees"][100], mc["anees"][300]] and data["updates"] == 500
    assert criterion["passed"], criterion
    blind = dataclasses.replace(est, inflation_quantile=None)
    data, criterion = push_consistency(controller, P, blind, config.speeds, _Progress(), runs=2)
    assert not criterion["passed"] and data["ANEES max after a push (6 updates)"] > 10 * data["ANEES 95 % bounds"][1]

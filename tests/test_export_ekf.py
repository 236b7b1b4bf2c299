"""The exported extended Kalman filter (``spherectl export c controllers/lqr_cruise_imu.toml``): built with the
system C compiler (-std=c99 -Wall -Wextra -Werror), loaded through ctypes, and checked against the Python filter
over a logged run of the nonlinear simulation; the exported LQR on the exported EKF's estimate (output feedback)
in the loop against the Python output-feedback controller."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.verification import run_scenario_named
from spherectl.data import builtin_path
from spherectl.estimation.design import impulse_covariance, output_feedback
from spherectl.estimation.filters import ekf_functions
from spherectl.estimation.jump import impulse_jacobian
from spherectl.estimation.model import RATE_STATES
from spherectl.estimation.loop import OutputFeedback
from spherectl.control.mpc.design import load_mpc_config
from spherectl.export import (ExportedEkf, ExportedLqr, ExportedMpc, ExportedOutputFeedback, RecordingController,
                              build_library, export_c)
from spherectl.model.sphere import simulation_model

from .export_helpers import needs_toolchain

pytestmark = needs_toolchain
P = sc.preset()
DESIGN = builtin_path("controllers", "lqr_cruise_imu.toml")


class RecordingFilter:
    """The Python filter, every call and the state after it recorded."""

    def __init__(self, inner):
        self.inner, self.calls, self.detections = inner, [], []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def _P(self):
        return np.array(getattr(self.inner, "P", np.nan))

    def reset(self, z0, P0):
        self.inner.reset(z0, P0)
        self.calls.append(("reset", (np.array(z0), np.array(P0)), self.inner.z.copy(), self._P()))

    def update(self, y, u_prev):
        before = getattr(self.inner, "inflations", 0)
        self.inner.update(y, u_prev)
        self.calls.append(("update", (np.array(y), np.array(u_prev)), self.inner.z.copy(), self._P()))
        self.detections.append(getattr(self.inner, "inflations", 0) > before)

    def predict(self, u):
        self.inner.predict(u)
        self.calls.append(("predict", (np.array(u),), self.inner.z.copy(), self._P()))

    def nis(self):
        return self.inner.nis()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("ekf") / "lqr_cruise_imu"
    result = export_c(DESIGN, P, out)
    lib = build_library(out, shared=True, build="build-double")
    return result, lib


def _c_filter(result, lib):
    em = result.estimator_model
    return ExportedEkf(lib, result.prefix, em.nz, len(em.measurement_names))


@pytest.fixture(scope="module")
def logged(exported):
    """The Python output-feedback loop on the cruise scenario, every filter call recorded."""
    result, _ = exported
    config = sc.load_lqr_config(DESIGN)
    loop = output_feedback(result.controller, P, config.estimator, speeds=config.speeds, seed=3)
    loop.filter = RecordingFilter(loop.filter)
    outcome = run_scenario_named("cruise_lean", loop, P, duration=2.0)
    return loop, outcome


def test_export_writes_the_estimator_into_the_library(exported):
    result, lib = exported
    names = {p.name for p in result.files}
    assert {"lqr_cruise_imu_ekf.h", "lqr_cruise_imu_ekf.c", "lqr_cruise_imu_estimator.c"} <= names
    manifest = json.loads((result.folder / "export.json").read_text())
    assert manifest["modules"] == ["lqr", "estimator", "ekf"]
    assert manifest["estimator"]["n_states"] == 15 and len(manifest["estimator"]["measurements"]) == 8
    source = (result.folder / "src" / "lqr_cruise_imu_ekf.c").read_text()
    generated = (result.folder / "src" / "lqr_cruise_imu_estimator.c").read_text()
    assert "malloc" not in source + generated and "static casadi_real work_w[SZ_W + 1];" in source
    assert "const lqr_cruise_imu_real lqr_cruise_imu_ekf_Q[225]" in source
    assert lib.is_file()


def test_c_ekf_equals_the_python_ekf_over_a_logged_cruise_run(exported, logged):
    result, lib = exported
    loop, outcome = logged
    calls = loop.filter.calls
    assert sum(c[0] == "update" for c in calls) == 400  # 2 s at 200 Hz
    c = _c_filter(result, lib)
    worst_z = worst_P = 0.0
    for kind, args, z, Pm in calls:
        getattr(c, kind)(*args)
        worst_z = max(worst_z, float(np.max(np.abs(c.z - z))))
        worst_P = max(worst_P, float(np.max(np.abs(c.P - Pm))))
    assert worst_z < 1e-9 and worst_P < 1e-9, (worst_z, worst_P)
    # the covariance moved (a filter that skipped the update would fail above, but say so)
    assert np.max(np.abs(calls[-1][3] - calls[0][3])) > 1e-4


def _first_update(logged):
    """The logged run's first ``reset`` and ``update`` calls of its filter."""
    calls = logged[0].filter.calls
    return next(c for c in calls if c[0] == "reset"), next(c for c in calls if c[0] == "update")


def _update_both(exported, logged, at, offset):
    """The Python filter of the logged run and the exported C filter, both reset to the run's first prior and
    updated with its first measurement, its entries *at* moved by *offset*: ``(result, python filter, C filter, (pushes, rejected)
    of the Python filter before, the reset call, (y, u_prev))``."""
    result, lib = exported
    reset, update = _first_update(logged)
    y, u_prev = update[1]
    y = y.copy()
    y[at] += offset
    py = logged[0].filter.inner
    counts = (py.inflations, py.rejected)
    c = _c_filter(result, lib)
    for flt in (py, c):
        flt.reset(*reset[1])
        flt.update(y, u_prev)
    return result, py, c, counts, reset, (y, u_prev)


def test_a_push_inflates_the_rates_in_c_as_in_python(exported, logged):
    # a measurement far off (every gyro axis 0.5 rad/s high): the NIS passes the 0.999 quantile and both filters
    # take it for a push -- the prior gets the unknown impulse's covariance P + B Sigma_J B' (the generated ekf_jump,
    # <prefix>_cs_jump in C) -- and redo the update
    result, py, c, (before, _), reset, (y_push, u_prev) = _update_both(exported, logged, slice(0, 3), 0.5)
    assert py.inflations == before + 1  # detected (the NIS reported is that of the redone update)
    assert np.max(np.abs(c.z - py.z)) < 1e-9 and np.max(np.abs(c.P - py.P)) < 1e-9
    assert abs(c.nis() - py.nis()) < 1e-9 * py.nis()
    # the jump itself: both equal the plain update of the prior P + B Sigma_J B', B = dz+/dJ of the estimator model
    # (spherectl.estimation.jump), Sigma_J = impulse_sigma^2 I
    em, (z0, P0) = result.estimator_model, reset[1]
    config = sc.load_lqr_config(DESIGN).estimator
    B = np.asarray(impulse_jacobian(em)(z0, py.p))
    fns = ekf_functions(em.step, em.step_jacobian, em.measure, em.measure_jacobian)
    jumped = fns["ekf_update"](z0, P0 + B @ impulse_covariance(config) @ B.T, y_push, u_prev, py.p, py.R)
    assert np.max(np.abs(c.z - np.asarray(jumped[0]).ravel())) < 1e-9
    assert np.max(np.abs(c.P - np.asarray(jumped[1]))) < 1e-9
    # which a filter without the detection, or with the former NIS/m scaling of the rates' prior, would miss
    plain = dataclasses.replace(config, inflation_quantile=None)
    other = output_feedback(result.controller, P, plain).filter
    other.reset(*reset[1])
    other.update(y_push, u_prev)
    assert np.max(np.abs(other.z - py.z)) > 1e-3
    rates = np.zeros((em.nz, em.nz))
    rates[[em.index(n) for n in RATE_STATES], [em.index(n) for n in RATE_STATES]] = 1.0
    first = fns["ekf_update"](z0, P0, y_push, u_prev, py.p, py.R)
    scaled = P0 + (float(first[4]) / em.ny - 1.0) * rates @ P0 @ rates
    assert np.max(np.abs(np.asarray(fns["ekf_update"](z0, scaled, y_push, u_prev, py.p, py.R)[0]).ravel() - c.z)) > 1e-3


def test_a_detection_that_is_no_push_scales_the_rates_in_c_as_in_python(exported, logged):
    # the encoders 20 counts off: detected, but no impulse explains it (an impulse moves no angle in an instant), so
    # both filters reject the jump and redo the update with the rates' prior scaled by NIS/m
    result, py, c, (pushes, rejected), reset, (y_bad, u_prev) = _update_both(exported, logged, slice(6, 8),
                                                                               20 * 2 * np.pi / 4096)
    assert (py.inflations, py.rejected) == (pushes, rejected + 1)
    assert np.max(np.abs(c.z - py.z)) < 1e-9 and np.max(np.abs(c.P - py.P)) < 1e-9
    assert abs(c.nis() - py.nis()) < 1e-9 * py.nis()
    em, (z0, P0) = result.estimator_model, reset[1]
    fns = ekf_functions(em.step, em.step_jacobian, em.measure, em.measure_jacobian)
    first = fns["ekf_update"](z0, P0, y_bad, u_prev, py.p, py.R)
    rates = [em.index(n) for n in RATE_STATES]
    scaled = np.array(P0)
    scaled[np.ix_(rates, rates)] *= float(first[4]) / em.ny
    assert np.max(np.abs(np.asarray(fns["ekf_update"](z0, scaled, y_bad, u_prev, py.p, py.R)[0]).ravel() - c.z)) < 1e-9


def test_fused_step_equals_update_then_predict(exported, logged):
    result, lib = exported
    loop, _ = logged
    calls = loop.filter.calls
    c_step, c_ref = _c_filter(result, lib), _c_filter(result, lib)
    first = next(i for i, c in enumerate(calls) if c[0] == "reset")
    for flt in (c_step, c_ref):
        flt.reset(*calls[first][1])
    i = first + 1
    steps = 0
    while i + 1 < len(calls) and steps < 100:
        if calls[i][0] == "update" and calls[i + 1][0] == "predict":
            (y, u_prev), (u,) = calls[i][1], calls[i + 1][1]
            est = c_step.step(y, u_prev, u)
            c_ref.update(y, u_prev)
            assert np.max(np.abs(est - c_ref.z)) < 1e-12
            c_ref.predict(u)
            assert np.max(np.abs(c_step.z - c_ref.z)) < 1e-12 and np.max(np.abs(c_step.P - c_ref.P)) < 1e-12
            assert np.max(np.abs(c_step.z - calls[i + 1][2])) < 1e-9
            steps += 1
            i += 2
        else:
            i += 1
    assert steps == 100


def test_c_output_feedback_torques_equal_the_python_ones(exported, logged):
    # the exported LQR on the exported EKF's estimate, in the nonlinear cruise scenario, against the Python
    # output-feedback loop of the same seed: the torques at every step to 1e-9 N m
    result, lib = exported
    loop, outcome = logged
    config = sc.load_lqr_config(DESIGN)
    c_ctrl = RecordingController(ExportedLqr(lib, result.prefix, simulation_model(), result.controller.sample_time))
    c_loop = OutputFeedback(c_ctrl, _c_filter(result, lib), loop.em, simulation_model(), P, config.estimator, seed=3)
    py_ctrl = RecordingController(result.controller)
    py_loop = output_feedback(py_ctrl, P, config.estimator, speeds=config.speeds, seed=3)
    c_out = run_scenario_named("cruise_lean", c_loop, P, duration=2.0)
    py_out = run_scenario_named("cruise_lean", py_loop, P, duration=2.0)
    u_c = np.array([r.torque for r in c_ctrl.records])
    u_py = np.array([r.torque for r in py_ctrl.records])
    assert u_c.shape == u_py.shape and len(u_c) >= 400
    assert np.max(np.abs(u_c - u_py)) < 1e-9, np.max(np.abs(u_c - u_py))
    assert np.max(np.abs(u_py)) > 0.1  # the torques did something
    assert c_out.passed == py_out.passed


def test_of_step_in_c_returns_the_python_output_feedback_torques(exported):
    # <prefix>_of_step (update, LQR on the estimate, predict: all in C, the estimate handed to the LQR in C)
    # fed the measurements of a Python output-feedback run of the push scenario: the torques of every step
    result, lib = exported
    config = sc.load_lqr_config(DESIGN)
    rec = RecordingController(result.controller)
    loop = output_feedback(rec, P, config.estimator, speeds=config.speeds, seed=5)
    loop.filter = RecordingFilter(loop.filter)
    run_scenario_named("push", loop, P, times=(1.0, 2.5), duration=3.5)
    calls = loop.filter.calls
    assert calls[0][0] == "reset" and len(rec.records) == sum(c[0] == "update" for c in calls) >= 600
    of = ExportedOutputFeedback(_c_filter(result, lib),
                                ExportedLqr(lib, result.prefix, simulation_model(), result.controller.sample_time))
    of.reset(*calls[0][1])
    updates = [c for c in calls if c[0] == "update"]
    u_c = np.array([of.step(r.t, upd[1][0], r.reference) for r, upd in zip(rec.records, updates)])
    u_py = np.array([r.torque for r in rec.records])
    # 1e-9 N m at every step, but for the few after a detected push: there the inflated update trusts the
    # accelerometer, which sees the torque just sent, so the output-feedback loop has a gain of about 20 a step
    # (torque -> estimate -> LQR -> torque) and the ~1e-13 N m by which the Python and C LQR-on-estimate
    # paths round apart grows to ~1e-9 N m in three steps (the two filters are bitwise equal on equal inputs:
    # test_c_ekf_equals_the_python_ekf_over_a_logged_cruise_run). There: 1e-9 of the torque.
    detected = np.array(loop.filter.detections, dtype=float)
    near_push = np.convolve(detected, np.ones(6), mode="full")[:detected.size] > 0  # a detection in the last 6
    tol = np.where(near_push, 1e-9 * np.maximum(1.0, np.abs(u_py).max(axis=1)), 1e-9)
    err = np.abs(u_c - u_py).max(axis=1)
    assert np.all(err < tol), (err.max(), err[~near_push].max())
    # (the design carries the encoders' rounding errors as states: a tilt count crossed while the count was held is
    # then an innovation of a whole count against a small predicted spread, and a few of those pass the detection
    # threshold too: 22 detections in this run, 16 % of the samples within 6 of one; 8 with the white model)
    assert near_push.sum() < 0.25 * near_push.size and err[~near_push].max() < 1e-9
    assert np.max(np.abs(u_py[:, 0])) > 1.0  # the push made the controller work
    assert loop.filter.inner.inflations >= 1  # and the filter detected it: the inflation path ran in C too
    assert np.max(np.abs(of.ekf.z - loop.filter.inner.z)) < 1e-9  # and the filter ended where Python's did
    # the wrong torques held in the update (u[k] instead of u[k-1]) would show: the accelerometer sees them
    bad = _c_filter(result, lib)
    bad.reset(*calls[0][1])
    for upd, u in zip(updates[:200], u_py[:200]):
        bad.update(upd[1][0], u)
        bad.predict(u)
    good = _c_filter(result, lib)
    good.reset(*calls[0][1])
    for upd, u in zip(updates[:200], u_py[:200]):
        good.update(*upd[1])
        good.predict(u)
    assert np.max(np.abs(bad.z - good.z)) > 1e-6


def test_the_constant_gain_filter_exports_and_equals_python(tmp_path):
    # [estimator] kind = "steady": the same API, the gain table in C; replayed on a logged Python run of
    # cruise_lean (2 s), the estimate after every call to 1e-9, and of_step's torques to 1e-9 N m
    path = tmp_path / "steady.toml"
    path.write_text(DESIGN.read_text().replace('kind = "ekf"', 'kind = "steady"'))
    result = export_c(path, P, tmp_path / "out")
    lib = build_library(result.folder, shared=True, build="build-double")
    config = sc.load_lqr_config(path)
    rec = RecordingController(result.controller)
    loop = output_feedback(rec, P, config.estimator, speeds=config.speeds, seed=3)
    loop.filter = RecordingFilter(loop.filter)
    run_scenario_named("cruise_lean", loop, P, duration=2.0)
    calls = loop.filter.calls
    c = _c_filter(result, lib)
    worst = 0.0
    for kind, args, z, _ in calls:
        getattr(c, kind)(*args)
        worst = max(worst, float(np.max(np.abs(c.z - z))))
    assert worst < 1e-9, worst
    of = ExportedOutputFeedback(_c_filter(result, lib),
                                ExportedLqr(lib, result.prefix, simulation_model(), result.controller.sample_time))
    of.reset(*calls[0][1])
    updates = [u for u in calls if u[0] == "update"]
    u_c = np.array([of.step(r.t, upd[1][0], r.reference) for r, upd in zip(rec.records, updates)])
    assert np.max(np.abs(u_c - np.array([r.torque for r in rec.records]))) < 1e-9
    # the gain varies with speed (a table held at one speed would differ at 3 m/s)
    g = loop.filter.inner.gains
    assert np.max(np.abs(g[0] - g[-1])) > 1e-3 * np.max(np.abs(g))
    header = (result.folder / "include" / f"{result.prefix}_ekf.h").read_text()
    assert "constant-gain (steady-state) filter" in header


def test_single_precision_builds_warning_free(exported):
    result, _ = exported
    lib = build_library(result.folder, precision="single")
    assert lib.is_file()


def test_mpc_of_step_in_c_returns_the_python_output_feedback_torques(tmp_path):
    # controllers/mpc_cruise_imu.toml: the exported MPC on the exported EKF's estimate (<prefix>_of_step: update,
    # the condensed QP on the estimate, predict -- all in C) fed the measurements of a Python output-feedback
    # run of the MPC: the torques of every step to the QP's tolerance, 1e-6 N m
    design = builtin_path("controllers", "mpc_cruise_imu.toml")
    result = export_c(design, P, tmp_path / "mpc_imu")
    assert result.manifest["modules"] == ["mpc", "estimator", "ekf"]
    header = (result.folder / "include" / "mpc_cruise_imu_ekf.h").read_text()
    assert "mpc_cruise_imu_of_step" in header and "const mpc_cruise_imu_reference *preview" in header
    lib = build_library(result.folder, shared=True, build="build-double")  # -std=c99 -Wall -Wextra -Werror
    config = load_mpc_config(design)
    rec = RecordingController(result.controller)
    loop = output_feedback(rec, P, config.estimator, speeds=tuple(result.schedule.speeds), seed=5)
    loop.filter = RecordingFilter(loop.filter)
    run_scenario_named("cruise_lean", loop, P, duration=1.5)
    calls = loop.filter.calls
    updates = [c for c in calls if c[0] == "update"]
    assert calls[0][0] == "reset" and len(rec.records) == len(updates) >= 70  # 50 Hz
    mpc = ExportedMpc(lib, result.prefix, simulation_model(), result.manifest["sample_time"],
                      horizon=result.manifest["horizon"])
    of = ExportedOutputFeedback(_c_filter(result, lib), mpc)
    of.reset(*calls[0][1])
    u_c = np.array([of.step(r.t, upd[1][0], r.reference) for r, upd in zip(rec.records, updates)])
    u_py = np.array([r.torque for r in rec.records])
    assert np.max(np.abs(u_c - u_py)) < 1e-6, np.max(np.abs(u_c - u_py))
    assert np.max(np.abs(u_py[:, 1])) > 0.5  # the 5 deg lean made the tilt torque work
    assert np.max(np.abs(of.ekf.z - loop.filter.inner.z)) < 1e-6  # the filter ended where Python's did
    assert set(of.codes) <= {0, 1}  # every step solved its QP or fell back to the LQR law, none refused
    # the estimate, not a measurement, drives the C MPC: the same calls with a biased estimate differ
    z_off = np.array(calls[0][1][0])
    z_off[1] += 0.02  # the lean estimate 1.1 deg off at the start
    of.reset(z_off, calls[0][1][1])
    u_off = np.array([of.step(r.t, upd[1][0], r.reference) for r, upd in zip(rec.records[:20], updates[:20])])
    assert np.max(np.abs(u_off - u_py[:20])) > 1e-3


def test_of_step_compensates_latency_and_slower_sensors_as_the_python_loop(tmp_path):
    # a 30 ms latency (6 controller samples) and a 100 Hz IMU on the 200 Hz LQR: of_step gets y only when a
    # measurement arrives (NULL otherwise), fuses it at its own time and predicts the estimate to now with
    # the torques sent since (ekf->pending), as OutputFeedback does: the torques of every step to 1e-9 N m
    text = DESIGN.read_text().replace("latency = 0.0 ", "latency = 0.03").replace(
        "sample_rate = 200.0               # [Hz] a divisor", "sample_rate = 100.0               # [Hz] a divisor")
    assert "latency = 0.03" in text and "sample_rate = 100.0               # [Hz] a divisor" in text
    path = tmp_path / "lqr_latency.toml"
    path.write_text(text)
    result = export_c(path, P, tmp_path / "out")
    header = (result.folder / "include" / f"{result.prefix}_ekf.h").read_text()
    assert "#define LQR_CRUISE_IMU_EKF_DELAY 6" in header
    lib = build_library(result.folder, shared=True, build="build-double")
    config = sc.load_lqr_config(path)
    rec = RecordingController(result.controller)
    loop = output_feedback(rec, P, config.estimator, speeds=config.speeds, seed=7)
    assert (loop.stream.delay, loop.stream.decimation) == (6, 2)
    loop.filter = RecordingFilter(loop.filter)
    arrivals = []
    sample = loop.stream.sample

    def recording_sample(k, x, u_prev):
        out = sample(k, x, u_prev)
        arrivals.append(None if out is None else np.array(out[1]))
        return out

    loop.stream.sample = recording_sample
    run_scenario_named("cruise_lean", loop, P, duration=1.5)
    assert len(arrivals) == len(rec.records) >= 300
    assert arrivals[:6] == [None] * 6 and arrivals[6] is not None and arrivals[7] is None  # delay 6, every 2nd
    of = ExportedOutputFeedback(_c_filter(result, lib),
                                ExportedLqr(lib, result.prefix, simulation_model(), result.controller.sample_time))
    of.reset(*loop.filter.calls[0][1])
    u_c = np.array([of.step(r.t, y, r.reference) for r, y in zip(rec.records, arrivals)])
    u_py = np.array([r.torque for r in rec.records])
    assert np.max(np.abs(u_c - u_py)) < 1e-9, np.max(np.abs(u_c - u_py))
    assert np.max(np.abs(u_py[:, 1])) > 0.5

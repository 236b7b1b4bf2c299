"""The exported gain-scheduled LQR (``spherectl export c controllers/lqr_cruise.toml``): called through its
header by a C harness written here (not through spherectl) against design.json's published tables,
and in the loop of every verification scenario against the Python controller."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

import spherectl as sc
from spherectl.control import verification
from spherectl.data import builtin_path
from spherectl.exceptions import ParameterError
from spherectl.export import ExportedLqr, RecordingController, build_library, export_c, replay, vectors_header
from spherectl.model.rotations import np_matrix_to_quat, np_rot_x, np_rot_y, np_rot_z
from spherectl.model.sphere import simulation_model

from .export_helpers import metric_differences, needs_toolchain, run_named

pytestmark = needs_toolchain

HARNESS = r"""
/* reads lines "law x0..x9 v v_ref yaw_rate" or "step q0 q1 q2 q3 w0 w1 w2 alpha beta alpha_dot beta_dot
 * v_ref heading yaw_rate", prints the two torques of lqr_cruise_law / of a first lqr_cruise_step */
#include <stdio.h>
#include <string.h>
#include "lqr_cruise.h"
int main(void)
{
    char kind[8];
    static lqr_cruise_state state;
    lqr_cruise_init(&state);
    while (scanf("%7s", kind) == 1) {
        lqr_cruise_reference ref;
        double u[2];
        int code, i;
        if (strcmp(kind, "law") == 0) {
            double x[10], v;
            for (i = 0; i < 10; ++i) if (scanf("%lf", &x[i]) != 1) return 2;
            if (scanf("%lf %lf %lf", &v, &ref.speed, &ref.yaw_rate) != 3) return 2;
            ref.heading = 0.0; ref.hold_heading = 0;
            code = lqr_cruise_law(x, v, &ref, u);
        } else {
            lqr_cruise_measurement y;
            for (i = 0; i < 4; ++i) if (scanf("%lf", &y.quat[i]) != 1) return 2;
            for (i = 0; i < 3; ++i) if (scanf("%lf", &y.omega[i]) != 1) return 2;
            if (scanf("%lf %lf %lf %lf", &y.drive_angle, &y.tilt, &y.drive_rate, &y.tilt_rate) != 4) return 2;
            if (scanf("%lf %lf %lf", &ref.speed, &ref.heading, &ref.yaw_rate) != 3) return 2;
            ref.hold_heading = 0;
            lqr_cruise_reset(&state);
            code = lqr_cruise_step(&state, 0.0, &y, &ref, u);
        }
        printf("%d %.17g %.17g\n", code, u[0], u[1]);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lqr_c") / "lqr"
    result = export_c(builtin_path("controllers", "lqr_cruise"), sc.preset(), folder)
    return result, build_library(folder, shared=True)


@pytest.fixture(scope="module")
def harness(exported, tmp_path_factory):
    result, _ = exported
    static = build_library(result.folder)
    src = tmp_path_factory.mktemp("harness") / "harness.c"
    src.write_text(HARNESS)
    exe = src.with_suffix("")
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{result.folder / 'include'}", str(src),
                    str(static), "-lm", "-o", str(exe)], check=True)

    def run(lines):
        out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
        rows = [line.split() for line in out.stdout.splitlines()]
        return np.array([int(r[0]) for r in rows]), np.array([[float(r[1]), float(r[2])] for r in rows])
    return run


def _published(folder):
    """design.json's table, read as plain arrays (no spherectl)."""
    t = json.loads((folder / "design.json").read_text())["table"]
    return {k: np.asarray(v, dtype=float) if isinstance(v, list) else v for k, v in t.items()}


def _law_numpy(tab, x, v, v_ref, yaw):
    """u = clip(u0(v_ref) - K(v) (x - x0(v_ref)), limits) by plain interpolation of the published tables."""
    g = tab["speeds"]
    interp = lambda table, s: np.array([np.interp(s, g, table[:, j]) for j in range(table.shape[1])])  # noqa: E731
    k = np.array([[np.interp(v, g, tab["K_discrete"][:, r, c]) for c in range(10)] for r in range(2)])
    x0 = np.zeros(10)
    x0[1] = np.interp(v_ref, g, tab["pendulum_pitch"])
    x0[4] = v_ref / tab["shell_radius"]
    u0 = np.array([np.interp(v_ref, g, tab["drive_torque"]), np.interp(v_ref, g, tab["tilt_torque"])])
    x0 = x0 + yaw * interp(tab["turn_state_slope"], v_ref)
    u0 = u0 + yaw * interp(tab["turn_input_slope"], v_ref)
    dev = np.asarray(x, dtype=float) - x0
    dev[1] = (dev[1] + math.pi) % (2 * math.pi) - math.pi
    dev[8] = np.clip(x[8], -tab["heading_error_limit"], tab["heading_error_limit"])
    dev[9] = x[9]
    lim = tab["limits"]
    return np.clip(u0 - k @ dev, -lim, lim)


def test_the_law_through_the_header_equals_the_published_tables_by_plain_interpolation(exported, harness):
    """Random design states, measured speeds (also beyond the grid: held), reference speeds and yaw
    rates: the C law equals numpy's interpolation of design.json's tables to 1e-9 N m, saturated or not."""
    result, _ = exported
    tab = _published(result.folder)
    rng = np.random.default_rng(17)
    cases, lines = [], []
    for _ in range(400):
        v_ref, v, yaw = rng.uniform(0.0, 6.0), rng.uniform(-0.5, 6.5), rng.uniform(-0.6, 0.6)
        scale = rng.choice([0.02, 1.0])  # near the operating point (linear range) or far (saturated)
        x = scale * np.array([rng.uniform(-0.3, 0.3), rng.uniform(-1.5, 1.5), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2),
                              rng.uniform(-2, 2), rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-2, 2),
                              rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5)])
        x[1] += np.interp(v_ref, tab["speeds"], tab["pendulum_pitch"])
        x[4] += v_ref / tab["shell_radius"]
        cases.append((x, v, v_ref, yaw))
        lines.append("law " + " ".join(repr(float(a)) for a in [*x, v, v_ref, yaw]))
    codes, torques = harness(lines)
    expected = np.array([_law_numpy(tab, *c) for c in cases])
    assert np.all(codes == 0)
    assert np.max(np.abs(torques - expected)) < 1e-9
    saturated = np.any(np.isclose(np.abs(expected), tab["limits"], rtol=0, atol=1e-12), axis=1)
    assert 20 < saturated.sum() < 380  # both the linear range and the saturation are exercised


def _measured_numpy(q, w, alpha, beta, alpha_dot, beta_dot, radius):
    """The design states of a measurement, from design.json's state definitions: R_S = Rz(heading)
    Rx(lean) Ry(spin) (ZXY), rates in the axle frame A = Rz(heading) Rx(lean), pitch = spin + alpha."""
    q = np.asarray(q, dtype=float) / np.linalg.norm(q)
    a, b, c, d = q
    rot = np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                    [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                    [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])
    lean = math.asin(rot[2, 1])
    heading = math.atan2(-rot[0, 1], rot[1, 1])
    spin = math.atan2(-rot[2, 0], rot[2, 2])
    wa = (np_rot_z(heading) @ np_rot_x(lean)).T @ rot @ np.asarray(w, dtype=float)
    pitch = (spin + alpha + math.pi) % (2 * math.pi) - math.pi
    pitch_rate = wa[1] - wa[2] * math.tan(lean) + alpha_dot
    speed = radius * (wa[1] * math.cos(lean) - wa[2] * math.sin(lean))
    return heading, np.array([lean, pitch, beta, wa[0], wa[1], wa[2], pitch_rate, beta_dot, 0.0, 0.0]), speed


def test_a_first_step_through_the_header_measures_as_design_json_defines_the_states(exported, harness):
    """Random attitudes, rates and joint states into the header's measurement struct: the first step
    after a reset (integral 0) gives the published law at the documented design states."""
    result, _ = exported
    tab = _published(result.folder)
    rng = np.random.default_rng(1)
    lines, expected = [], []
    for _ in range(200):
        heading, lean, spin = rng.uniform(-3, 3), rng.uniform(-0.4, 0.4), rng.uniform(-3, 3)
        q = np_matrix_to_quat(np_rot_z(heading) @ np_rot_x(lean) @ np_rot_y(spin)) * rng.uniform(0.9, 1.1)
        w = rng.uniform(-12, 12, 3) * rng.choice([0.1, 1.0])
        alpha, beta, alpha_dot, beta_dot = rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), rng.uniform(-2, 2)
        v_ref, heading_ref, yaw = rng.uniform(0, 6), rng.uniform(-3, 3), rng.uniform(-0.3, 0.3)
        h, x, v = _measured_numpy(q, w, alpha, beta, alpha_dot, beta_dot, tab["shell_radius"])
        x[8] = (h - heading_ref + math.pi) % (2 * math.pi) - math.pi
        expected.append(_law_numpy(tab, x, v, v_ref, yaw))
        lines.append("step " + " ".join(repr(float(a)) for a in [*q, *w, alpha, beta, alpha_dot, beta_dot, v_ref,
                                                                    heading_ref, yaw]))
    codes, torques = harness(lines)
    assert np.all(codes == 0)
    assert np.max(np.abs(torques - np.array(expected))) < 1e-9


@pytest.fixture(scope="module")
def recorded(exported):
    """``recorded(name)``: the Python LQR's recorded run of a scenario ``(passed, metrics, records)``, once."""
    result, _ = exported
    runs = {}

    def get(name):
        if name not in runs:
            python = RecordingController(result.controller)
            passed, metrics, _ = run_named(name, python, sc.preset())
            runs[name] = (passed, metrics, python.records)
        return runs[name]
    return get


@pytest.mark.parametrize("name", verification.SCENARIOS)
def test_every_verification_scenario_with_the_c_lqr_in_the_loop(exported, recorded, name):
    """The Python LQR in the loop, every call recorded and replayed through the C: torques equal to
    1e-9 N m at every step; the C LQR in the loop: the scenario's figures equal the Python run's."""
    result, lib = exported
    params = sc.preset()
    passed_py, metrics_py, records = recorded(name)
    c = ExportedLqr(lib, result.prefix, simulation_model(), result.manifest["sample_time"])
    torques = replay(c, records)
    expected = np.array([r.torque for r in records])
    assert len(records) > 200
    assert np.max(np.abs(torques - expected)) < 1e-9
    passed_c, metrics_c, _ = run_named(name, c, params)
    assert passed_c == passed_py
    assert not metric_differences(metrics_c, metrics_py)


def test_held_heading_and_refused_references_as_in_python(exported):
    result, lib = exported
    model = simulation_model()
    c = ExportedLqr(lib, result.prefix, model, result.manifest["sample_time"])
    python = RecordingController(result.controller)
    x0 = sc.InitialCondition(speed=2.0, lean_deg=3.0, heading_deg=20.0).state(model, sc.preset())
    traj = sc.Simulator(model, sc.preset()).run(x0, 1.5, python, reference=sc.Reference(2.5))  # heading held
    assert traj.status == "completed"
    assert np.max(np.abs(replay(c, python.records) - np.array([r.torque for r in python.records]))) < 1e-9
    for ctrl in (c, result.controller):
        with pytest.raises(ParameterError, match="outside"):
            ctrl(0.0, x0, sc.Reference(6.5, 0.0))
    bad = np.array(x0, dtype=float)
    bad[model.index("omega_x")] = math.nan
    with pytest.raises(ParameterError, match="non-finite"):
        c(0.0, bad, sc.Reference(2.0, 0.0))


TARGET_CHECK = r"""
/* what a firmware test on the target runs: replay the recorded vectors, report the worst difference */
#include <math.h>
#include <stdio.h>
#include "lqr_cruise.h"
#include "lqr_cruise_vectors.h"
int main(void)
{
    static lqr_cruise_state state;
    double worst = 0.0;
    int i, k;
    lqr_cruise_init(&state);
    for (i = 0; i < LQR_CRUISE_N_VECTORS; ++i) {
        lqr_cruise_measurement y;
        lqr_cruise_reference ref;
        lqr_cruise_real u[2];
        const double *m = lqr_cruise_vector_measurement[i];
        if (lqr_cruise_vector_reset[i]) lqr_cruise_reset(&state);
        for (k = 0; k < 4; ++k) y.quat[k] = m[k];
        for (k = 0; k < 3; ++k) y.omega[k] = m[4 + k];
        y.drive_angle = m[7]; y.tilt = m[8]; y.drive_rate = m[9]; y.tilt_rate = m[10];
        ref.speed = lqr_cruise_vector_reference[i][0]; ref.heading = lqr_cruise_vector_reference[i][1];
        ref.yaw_rate = lqr_cruise_vector_reference[i][2]; ref.hold_heading = lqr_cruise_vector_hold[i];
        if (lqr_cruise_step(&state, 0.0, &y, &ref, u) != LQR_CRUISE_OK) return 1;
        for (k = 0; k < 2; ++k)
            if (fabs(u[k] - lqr_cruise_vector_torque[i][k]) > worst) worst = fabs(u[k] - lqr_cruise_vector_torque[i][k]);
    }
    printf("%d %.3e\n", LQR_CRUISE_N_VECTORS, worst);
    return 0;
}
"""


def test_recorded_vectors_check_a_port_as_the_target_would(exported, recorded, tmp_path):
    """The vectors header of a recorded Python run, replayed by a stand-alone C check program (what
    the guide's target check runs): the largest torque difference it reports is below 1e-9 N m."""
    result, _ = exported
    model = simulation_model()
    (tmp_path / "lqr_cruise_vectors.h").write_text(
        vectors_header(recorded("heading_step")[2], prefix="lqr_cruise", model=model, sample_time=0.005, steps=600))
    (tmp_path / "check.c").write_text(TARGET_CHECK)
    static = build_library(result.folder)
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{result.folder / 'include'}", f"-I{tmp_path}",
                    str(tmp_path / "check.c"), str(static), "-lm", "-o", str(tmp_path / "check")], check=True)
    out = subprocess.run([str(tmp_path / "check")], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) == 600 and float(out[1]) < 1e-9

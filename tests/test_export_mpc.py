"""The exported linear MPC (``spherectl export c controllers/mpc_cruise.toml``): its QP solved by the
generated code in the loop of the design's verification and limit scenarios against the Python
condensed route (DAQP), the warm start, the fallback to the LQR law, refused inputs, single precision."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc import condensed, load_mpc_config
from spherectl.data import builtin_path
from spherectl.exceptions import ParameterError
from spherectl.export import ExportedMpc, RecordingController, build_library, export_c, replay, vectors_header
from spherectl.model.sphere import simulation_model

from .export_helpers import metric_differences, needs_toolchain, run_named

pytestmark = needs_toolchain

CONFIG = load_mpc_config(builtin_path("controllers", "mpc_cruise"))
SCENARIOS = CONFIG.scenarios + CONFIG.limit_scenarios


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mpc_c") / "mpc"
    result = export_c(builtin_path("controllers", "mpc_cruise"), sc.preset(), folder)
    return result, build_library(folder, shared=True)


@pytest.fixture(scope="module")
def recorded(exported):
    """``recorded(name)``: the Python MPC's recorded run of a scenario ``(passed, metrics, records)``, once."""
    result, _ = exported
    runs = {}

    def get(name):
        if name not in runs:
            python = RecordingController(result.controller)
            passed, metrics, _ = run_named(name, python, sc.preset(), CONFIG.limits)
            runs[name] = (passed, metrics, python.records, len(result.controller.log.fallbacks))
        return runs[name]
    return get


def _c(result, lib, **kw):
    return ExportedMpc(lib, result.prefix, simulation_model(), result.manifest["sample_time"],
                       horizon=result.manifest["horizon"], **kw)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_with_the_c_mpc_in_the_loop(exported, recorded, name):
    """The Python MPC in the loop, every call recorded and replayed through the C: torques equal to
    1e-6 N m at every step, no fallback in either; the C MPC in the loop: the scenario's figures (peak
    tilt and pitch, tracking, limit violations...) equal the Python run's."""
    result, lib = exported
    params = sc.preset()
    passed_py, metrics_py, records, fallbacks = recorded(name)
    assert fallbacks == 0
    c = _c(result, lib)
    torques = replay(c, records)
    expected = np.array([r.torque for r in records])
    assert len(records) > 200
    assert np.max(np.abs(torques - expected)) < 1e-6
    assert not any(i["fallback"] for i in c.infos)
    passed_c, metrics_c, _ = run_named(name, c, params, CONFIG.limits)
    assert passed_c == passed_py
    assert not metric_differences(metrics_c, metrics_py)


def test_warm_start_reuses_the_last_working_set(exported, recorded):
    """Against the tilt stop, steps with three or more active constraints finish in one iteration:
    only a warm working set does that (a cold start needs an iteration per constraint it activates)."""
    result, lib = exported
    c = _c(result, lib)
    replay(c, recorded("tilt_limit_turn")[2])
    active = np.array([i["active"] for i in c.infos])
    iterations = np.array([i["iterations"] for i in c.infos])
    assert np.sum((active >= 3) & (iterations == 1)) > 50
    assert np.max(active) >= 3


def test_an_unsolved_qp_falls_back_to_the_lqr_law_as_in_python(exported, monkeypatch):
    """With the iteration limit at 0 every C step falls back; with DAQP made to fail every Python step
    does: the torques (LQR law, rate and torque clips, integrator) still agree to 1e-9 N m."""
    result, _ = exported
    lib = build_library(result.folder, shared=True, cflags="-O2 -DMPC_CRUISE_MAX_ITER=0", build="build-no-iterations")
    monkeypatch.setattr(condensed.CondensedQp, "solve_qp",
                        lambda self, values: (None, "max_iterations", 0, math.nan))
    mpc = result.controller
    python = RecordingController(mpc)
    model = simulation_model()
    x0 = sc.InitialCondition(speed=2.0, lean_deg=3.0).state(model, sc.preset())
    sc.Simulator(model, sc.preset()).run(x0, 3.0, python, reference=lambda t: sc.Reference(2.0, 0.5 if t > 1 else 0.0))
    assert len(mpc.log.fallbacks) == len(mpc.log) == len(python.records)
    c = _c(result, lib)
    torques = replay(c, python.records)
    assert all(i["fallback"] and i["qp_status"] == -4 for i in c.infos)
    assert np.max(np.abs(torques - np.array([r.torque for r in python.records]))) < 1e-9


def test_refused_inputs_as_in_python(exported):
    result, lib = exported
    model = simulation_model()
    c = _c(result, lib)
    x0 = sc.InitialCondition(speed=2.0).state(model, sc.preset())
    for ctrl in (c, result.controller):
        ctrl.reset()
        with pytest.raises(ParameterError, match="outside"):
            ctrl(0.0, x0, sc.Reference(-0.5, 0.0))
    bad = np.array(x0, dtype=float)
    bad[model.index("quat_w")] = math.inf
    with pytest.raises(ParameterError, match="non-finite"):
        c(0.0, bad, sc.Reference(2.0, 0.0))


def test_single_precision_keeps_the_limits_within_a_hundredth_of_the_torque_limit(exported, recorded):
    """The float build in the loop where the tilt limit binds: the scenario still passes, its torques
    within 0.1 N m (1 % of the 10 N m limit) of the Python controller's at every step."""
    result, _ = exported
    lib = build_library(result.folder, shared=True, precision="single")
    c = _c(result, lib, precision="single")
    records = recorded("tilt_limit_turn")[2]
    torques = replay(c, records)
    assert 1e-6 < np.max(np.abs(torques - np.array([r.torque for r in records]))) < 0.1
    passed, metrics, _ = run_named("tilt_limit_turn", c, sc.preset(), CONFIG.limits)
    assert passed and metrics["peak_tilt_deg"] < CONFIG.limits.tilt_deg


MPC_TARGET_CHECK = r"""
#include <math.h>
#include <stdio.h>
#include "mpc_cruise.h"
#include "mpc_cruise_vectors.h"
static mpc_cruise_state mpc;
int main(void)
{
    double worst = 0.0;
    int i, k, previews = 0;
    mpc_cruise_init(&mpc);
    for (i = 0; i < MPC_CRUISE_N_VECTORS; ++i) {
        mpc_cruise_measurement y;
        mpc_cruise_reference ref, preview[MPC_CRUISE_HORIZON];
        mpc_cruise_real u[2];
        const double *m = mpc_cruise_vector_measurement[i];
        if (mpc_cruise_vector_reset[i]) mpc_cruise_reset(&mpc);
        for (k = 0; k < 4; ++k) y.quat[k] = m[k];
        for (k = 0; k < 3; ++k) y.omega[k] = m[4 + k];
        y.drive_angle = m[7]; y.tilt = m[8]; y.drive_rate = m[9]; y.tilt_rate = m[10];
        ref.speed = mpc_cruise_vector_reference[i][0]; ref.heading = mpc_cruise_vector_reference[i][1];
        ref.yaw_rate = mpc_cruise_vector_reference[i][2]; ref.hold_heading = mpc_cruise_vector_hold[i];
        for (k = 0; k < MPC_CRUISE_HORIZON; ++k) {
            preview[k].speed = mpc_cruise_vector_preview[i][k][0]; preview[k].heading = mpc_cruise_vector_preview[i][k][1];
            preview[k].yaw_rate = mpc_cruise_vector_preview[i][k][2];
            preview[k].hold_heading = (int)mpc_cruise_vector_preview[i][k][3];
        }
        previews += mpc_cruise_vector_has_preview[i];
        if (mpc_cruise_step(&mpc, 0.0, &y, &ref, mpc_cruise_vector_has_preview[i] ? preview : NULL, u) != MPC_CRUISE_OK)
            return 1;
        for (k = 0; k < 2; ++k)
            if (fabs(u[k] - mpc_cruise_vector_torque[i][k]) > worst) worst = fabs(u[k] - mpc_cruise_vector_torque[i][k]);
    }
    printf("%d %d %.3e\n", MPC_CRUISE_N_VECTORS, previews, worst);
    return 0;
}
"""


def test_recorded_vectors_with_previews_check_a_port_as_the_target_would(exported, tmp_path):
    """The figure-eight's previewed references in a vectors header, replayed by a stand-alone C check
    program through the MPC's step: every step solved, torques within 1e-6 N m of Python's."""
    result, _ = exported
    python = RecordingController(result.controller)
    model = simulation_model()
    x0 = sc.InitialCondition(speed=2.0).state(model, sc.preset())
    turn = lambda t: sc.Reference(2.0, 0.3 * max(0.0, t - 0.5), 0.3 if t > 0.5 else 0.0)  # noqa: E731
    sc.Simulator(model, sc.preset()).run(x0, 2.0, python, reference=sc.previewed(turn))
    (tmp_path / "mpc_cruise_vectors.h").write_text(vectors_header(
        python.records, prefix="mpc_cruise", model=model, sample_time=0.02, horizon=30))
    (tmp_path / "check.c").write_text(MPC_TARGET_CHECK)
    static = build_library(result.folder)
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{result.folder / 'include'}", f"-I{tmp_path}",
                    str(tmp_path / "check.c"), str(static), "-lm", "-o", str(tmp_path / "check")], check=True)
    out = subprocess.run([str(tmp_path / "check")], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) == len(python.records) == int(out[1]) and float(out[2]) < 1e-6

"""The exported linear MPC (``spherectl export c controllers/mpc_cruise.toml``): its QP solved by the
generated code in the loop of the design's verification and limit scenarios against the Python
condensed route (DAQP), the warm start, the fallback to the LQR law, refused inputs, single precision."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.mpc import condensed, load_mpc_config
from spherectl.data import builtin_path
from spherectl.exceptions import ParameterError
from spherectl.export import ExportedMpc, RecordingController, build_library, export_c, replay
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


def _c(result, lib, **kw):
    return ExportedMpc(lib, result.prefix, simulation_model(), result.manifest["sample_time"],
                       horizon=result.manifest["horizon"], **kw)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_with_the_c_mpc_in_the_loop(exported, name):
    """The Python MPC in the loop, every call recorded and replayed through the C: torques equal to
    1e-6 N m at every step, no fallback in either; the C MPC in the loop: the scenario's figures (peak
    tilt and pitch, tracking, limit violations...) equal the Python run's."""
    result, lib = exported
    params = sc.preset()
    mpc = result.controller
    python = RecordingController(mpc)
    passed_py, metrics_py, _ = run_named(name, python, params, CONFIG.limits)
    assert not mpc.log.fallbacks
    c = _c(result, lib)
    torques = replay(c, python.records)
    expected = np.array([r.torque for r in python.records])
    assert len(python.records) > 200
    assert np.max(np.abs(torques - expected)) < 1e-6
    assert not any(i["fallback"] for i in c.infos)
    passed_c, metrics_c, _ = run_named(name, c, params, CONFIG.limits)
    assert passed_c == passed_py
    assert not metric_differences(metrics_c, metrics_py)


def test_warm_start_reuses_the_last_working_set(exported):
    """Against the tilt stop, steps with three or more active constraints finish in one iteration:
    only a warm working set does that (a cold start needs an iteration per constraint it activates)."""
    result, lib = exported
    python = RecordingController(result.controller)
    run_named("tilt_limit_turn", python, sc.preset(), CONFIG.limits)
    c = _c(result, lib)
    replay(c, python.records)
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


def test_single_precision_keeps_the_limits_within_a_hundredth_of_the_torque_limit(exported):
    """The float build in the loop where the tilt limit binds: the scenario still passes, its torques
    within 0.1 N m (1 % of the 10 N m limit) of the Python controller's at every step."""
    result, _ = exported
    lib = build_library(result.folder, shared=True, precision="single")
    c = _c(result, lib, precision="single")
    python = RecordingController(result.controller)
    run_named("tilt_limit_turn", python, sc.preset(), CONFIG.limits)
    torques = replay(c, python.records)
    assert 1e-6 < np.max(np.abs(torques - np.array([r.torque for r in python.records]))) < 0.1
    passed, metrics, _ = run_named("tilt_limit_turn", c, sc.preset(), CONFIG.limits)
    assert passed and metrics["peak_tilt_deg"] < CONFIG.limits.tilt_deg

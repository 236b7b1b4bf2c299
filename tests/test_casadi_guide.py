"""docs/guide/casadi.md: the exported CasADi files and the Opti example, run as the page shows them."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import spherectl as sc
from spherectl.interop import to_nlsys

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "guide" / "casadi.md"
SPHERECTL = Path(sys.executable).with_name("spherectl")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", GUIDE.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("casadi_guide")
    (command,) = [b for b in _blocks("sh") if "--export" in b]
    args = command.split()
    assert args[0] == "spherectl"
    subprocess.run([str(SPHERECTL), *args[1:]], cwd=folder, check=True, capture_output=True, text=True)
    return folder


def test_saved_functions_carry_the_parameter_names_and_equal_the_model(exported):
    info = json.loads((exported / "model_files" / "model.json").read_text())
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked"))
    assert [s["name"] for s in info["state"]] == model.state_names
    assert [p["name"] for p in info["parameters"]] == list(sc.PARAM_NAMES)
    assert info["conventions"].startswith("spherectl-json-1")
    loaded = ca.Function.load(str(exported / "model_files" / "dynamics.casadi"))
    assert [str(s) for s in ca.vertsplit(loaded.sx_in("p"))] == list(sc.PARAM_NAMES)
    pack = ca.Function.load(str(exported / "model_files" / "parameters.casadi"))
    assert pack.name_in() == list(sc.PARAM_NAMES)
    p = np.asarray(pack(**info["parameter_values"])["p"]).ravel()
    np.testing.assert_array_equal(p, sc.preset().to_vector())
    assert sc.RobotParams.from_vector(p) == sc.preset()
    x = sc.InitialCondition(speed=1.0, lean_deg=3.0).state(model, sc.preset())
    np.testing.assert_array_equal(np.asarray(loaded(x, [-2.0], p, [0.0])).ravel(),
                                  model.xdot(x, sc.preset(), [-2.0], [0.0]))


def test_the_opti_example_runs_and_its_torques_drive_spherectls_simulation_there(exported):
    (code,) = [b for b in _blocks("python") if "ca.Opti()" in b]
    # a bare interpreter with no spherectl on its path: the example needs CasADi and numpy only
    assert "spherectl" not in code
    result = subprocess.run([sys.executable, "-I", "-c", code], cwd=exported, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    printed = re.search(r"cost ([\d.]+) N\^2 m\^2 s, peak torque ([\d.]+) N m, final x ([\d.]+) m", result.stdout)
    shown = re.search(r"cost ([\d.]+) N\^2 m\^2 s, peak torque ([\d.]+) N m, final x ([\d.]+) m", GUIDE.read_text())
    assert printed and shown
    np.testing.assert_allclose([float(v) for v in printed.groups()], [float(v) for v in shown.groups()], rtol=1e-3)
    solution = json.loads((exported / "ocp_solution.json").read_text())
    torques, dt = np.array(solution["drive_torque"]), solution["interval_s"]
    assert np.max(np.abs(torques)) == pytest.approx(10.0, abs=1e-6)  # the limit binds
    # replay on the simulation chart (quaternions, CVODES): the robot must end 0.5 m on, at rest
    params = sc.preset()
    model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    sim = sc.Simulator(model, params, {"tilt_lock_angle": 0.0},
                       options=sc.SimulationOptions(rtol=1e-10, atol=1e-10, output_step=dt))
    x = sc.InitialCondition().state(model, params)
    ocp = np.array(solution["states"])
    names = solution["state_names"]
    for k, tau in enumerate(torques):
        x = sim.run(x, dt, inputs=[tau]).x[-1]
        assert x[model.index("x")] == pytest.approx(ocp[k + 1, names.index("x")], abs=1e-5)
    signals = to_nlsys(model, params, {"tilt_lock_angle": 0.0},
                       outputs=["forward_speed", "pendulum_pitch", "pendulum_pitch_rate"]).output(0.0, x, [0.0])
    assert x[model.index("x")] == pytest.approx(0.5, abs=1e-5)
    np.testing.assert_allclose(signals, 0.0, atol=1e-4)  # at rest, the pendulum hanging

"""Grey-box identification (issue 15 items 4, 5, 7): synthetic data from the model itself, with known
parameters and noise, are recovered within their reported standard errors; study errors are named."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import spherectl as sc
from spherectl.identification.output import validate, write_identification
from spherectl.identification.problem import FreeParameter, Problem, SegmentData
from spherectl.identification.sensitivity import sensitivity_residual
from spherectl.identification.solve import fit_percent, identify, residual_function
from spherectl.identification.study import build_problem, load_study
from spherectl.model.integrator import integrate

TRUE = sc.preset("roboball").replace(tilt_damping=0.6, tilt_coulomb=0.3, pendulum_inertia=(0.55, 0.49888, 0.32633),
                                     friction_velocity=0.05)
SIGMA = 0.01
MODEL_SPEC = sc.ModelSpec(chart="stand", drive="locked", tilt="passive")


def _synthetic(seed, beta0=-1.1, duration=3.0, dt=0.02, offset=-0.03):
    """A free stand swing by CVODES (tolerance 1e-10; the fit uses RK4), sampled at dt, plus noise."""
    model = sc.build_model(MODEL_SPEC)
    t = np.arange(0.0, duration + 1e-9, dt)
    sol = integrate(model, [beta0, 0.0], t, TRUE, c=[0.0])
    rng = np.random.default_rng(seed)
    return t, sol.signal("tilt") + offset + SIGMA * rng.normal(size=t.size)


def _problem(t, y, free=None):
    model = sc.build_model(MODEL_SPEC)
    seg = SegmentData.from_log("synthetic", t, {"tilt": y}, ("tilt",), 0.02, 10, model, np.zeros(2))
    free = [FreeParameter("tilt_damping", 0.2, 0.0, 20.0), FreeParameter("tilt_coulomb", 0.6, 0.0, 20.0),
            FreeParameter("pendulum_inertia_xx", 0.44, 0.05, 3.0)] if free is None else free
    base = TRUE.replace(tilt_damping=1.0, tilt_coulomb=1.0, pendulum_inertia=(0.44235, 0.49888, 0.32633))
    return Problem(model, base, free, ["tilt"], [seg], {"tilt": SIGMA}, 0.02, 10, 4, np.array([0.0]))


def test_synthetic_parameters_are_recovered_within_their_standard_errors_over_seeds():
    truth = np.array([0.6, 0.3, 0.55])
    z = []
    for seed in range(4):
        res = identify(_problem(*_synthetic(seed)))
        assert res.status == "Solve_Succeeded"
        z.append((res.values - truth) / res.standard_errors)
        # the weighted residuals' spread is 1 (the noise we put in is the sigma we state), the fit near perfect
        assert res.residual_sigma == pytest.approx(1.0, rel=0.2)
        assert res.fits[0]["tilt"]["fit_percent"] > 97.0
        assert res.offsets["tilt"] == pytest.approx(-0.03, abs=4 * res.offset_errors["tilt"])
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z  # coverage: every estimate within 3 standard errors
    assert 0.2 < np.sqrt(np.mean(z**2)) < 2.0  # and the errors are not vastly over-stated either


def test_validation_reports_the_fit_without_fitting_and_a_wrong_robot_fits_worse():
    t, y = _synthetic(7)
    good = validate(Problem(sc.build_model(MODEL_SPEC), TRUE, [], ["tilt"], _problem(t, y).segments,
                            {"tilt": SIGMA}, 0.02, 10, 4, np.array([0.0])))
    wrong = validate(Problem(sc.build_model(MODEL_SPEC), TRUE.replace(tilt_coulomb=1.5), [], ["tilt"],
                             _problem(t, y).segments, {"tilt": SIGMA}, 0.02, 10, 4, np.array([0.0])))
    assert good.fits[0]["tilt"]["fit_percent"] > 97.0
    assert wrong.fits[0]["tilt"]["fit_percent"] < good.fits[0]["tilt"]["fit_percent"] - 10.0


def test_fit_percent_is_one_minus_nrmse():
    y = np.sin(np.linspace(0, 6, 50))
    assert fit_percent(y, y) == (0.0, 100.0)
    assert fit_percent(y, np.full_like(y, y.mean()))[1] == pytest.approx(0.0)
    assert fit_percent(y, y + 0.1)[0] == pytest.approx(0.1 * np.sqrt(50) / np.linalg.norm(y - y.mean()))


def _files(tmp_path, free_name="tilt_damping"):
    t, y = _synthetic(3)
    np.savetxt(tmp_path / "swing.csv", np.column_stack([t * 1000.0, y]), delimiter=",", header="ms,angle",
               comments="")
    (tmp_path / "swing.toml").write_text('[log]\nfile = "swing.csv"\ntime = "ms"\ntime_unit = "ms"\n'
                                         'experiment = "stand"\n[signals.tilt]\ncolumn = "angle"\n'
                                         '[[segments]]\nstart = 0.0\nend = 3.0\n')
    (tmp_path / "study.toml").write_text(
        '[study]\nexperiment = "stand"\npreset = "roboball"\noffsets = ["tilt"]\n'
        '[set]\nfriction_velocity = 0.05\npendulum_inertia = [0.55, 0.49888, 0.32633]\n'
        f'[free.{free_name}]\ninitial = 0.2\nlower = 0.0\nupper = 20.0\n'
        '[free.tilt_coulomb]\ninitial = 0.6\nlower = 0.0\nupper = 20.0\n'
        '[sigma]\ntilt = 0.01\n[[logs]]\nmapping = "swing.toml"\n')
    return tmp_path / "study.toml"


def test_study_file_to_identified_toml_usable_as_params(tmp_path):
    study = load_study(_files(tmp_path))
    problem = build_problem(study)
    res = identify(problem)
    paths = write_identification(problem, res, tmp_path / "out")
    fitted = sc.load_params(paths["params"])
    assert fitted.tilt_damping == pytest.approx(0.6, abs=3 * res.standard_errors[0])
    assert fitted.tilt_coulomb == pytest.approx(0.3, abs=3 * res.standard_errors[1])
    data = json.loads(paths["json"].read_text())
    assert set(data["parameters"]) == {"tilt_damping", "tilt_coulomb"}
    assert data["correlation"]["names"] == ["tilt_damping", "tilt_coulomb", "offset.tilt"]
    corr = np.array(data["correlation"]["matrix"])
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert paths["plot"].stat().st_size > 1000


def test_identify_errors_are_one_line_with_exit_status_2(tmp_path):
    study = _files(tmp_path, free_name="tilt_dampin")
    run = subprocess.run([sys.executable, "-m", "spherectl", "identify", str(study), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1
    assert "[free.tilt_dampin] is not a parameter (did you mean 'tilt_damping'?)" in run.stderr


def test_compiled_gauss_newton_reaches_the_same_optimum_as_the_virtual_machine(tmp_path, monkeypatch):
    """compiled=True evaluates the same r and J through C: same residual and Jacobian to rounding, the
    same optimum; a short, coarse problem keeps the C build small."""
    monkeypatch.setenv("SPHERECTL_CACHE", str(tmp_path))
    t, y = _synthetic(0, duration=1.0)
    model = sc.build_model(MODEL_SPEC)
    seg = SegmentData.from_log("short", t, {"tilt": y}, ("tilt",), 0.02, 5, model, np.zeros(2))
    free = [FreeParameter("tilt_damping", 0.2, 0.0, 20.0), FreeParameter("tilt_coulomb", 0.6, 0.0, 20.0)]
    problem = Problem(model, TRUE, free, ["tilt"], [seg], {"tilt": SIGMA}, 0.02, 5, 1, np.array([0.0]))
    z = np.array([0.4, 0.2, 0.01, -1.0, 0.1])
    r_vm, j_vm = (np.asarray(a) for a in residual_function(problem)(z))
    r_c, j_c = (np.asarray(a) for a in residual_function(problem, compiled=True)(z))
    assert np.max(np.abs(r_c - r_vm)) < 1e-9 * np.max(np.abs(r_vm))
    assert np.max(np.abs(j_c - j_vm)) < 1e-9 * np.max(np.abs(j_vm))
    assert j_vm.shape == (seg.y.shape[1], 5) and np.all(np.abs(j_vm[:, 0]).sum() > 0)
    vm, comp = identify(problem), identify(problem, compiled=True)
    assert comp.status == "Solve_Succeeded"
    # the compiled route (Levenberg-Marquardt to a relative step of 1e-8) and scipy's trf (stopping on a
    # cost change of 1e-10) meet within 1e-5; the compiled optimum is stationary to 1e-7 of |J| |r|
    np.testing.assert_allclose(comp.values, vm.values, rtol=1e-5)
    assert comp.cost == pytest.approx(vm.cost, rel=1e-9)
    def stationarity(point):
        r, jac = (np.asarray(a) for a in residual_function(problem)(point))
        return np.max(np.abs(jac.T @ r.ravel()) / (np.linalg.norm(jac, axis=0) * np.linalg.norm(r)))

    assert stationarity(np.concatenate([comp.values, list(comp.offsets.values()), comp.x0s[0]])) < 1e-7
    assert stationarity(z) > 1e-3  # the measure tells a start from an optimum
    with pytest.raises(sc.ParameterError, match="compiled = true is not allowed with method = 'ipopt'"):
        identify(problem, method="ipopt", compiled=True)


def test_simulated_outputs_from_the_residual_equal_a_fresh_simulation():
    """assemble_result takes the model's outputs from the residual (y - r / w); a fresh RK4 run of
    Problem.simulate from the same point gives the same curves, offsets included."""
    problem = _problem(*_synthetic(1))
    res = identify(problem)
    fresh = problem.simulate(res.values, list(res.offsets.values()), res.x0s)
    np.testing.assert_allclose(res.simulated[0], fresh[0], rtol=0, atol=1e-12)


def test_cli_identify_compiled_gives_the_same_fit(tmp_path):
    """``spherectl identify --compiled`` (C build of r and J) prints the same values as the default."""
    study = _files(tmp_path)
    text = study.read_text().replace('offsets = ["tilt"]\n', 'offsets = ["tilt"]\nsubsteps = 1\n')
    study.write_text(text)
    (tmp_path / "swing.toml").write_text((tmp_path / "swing.toml").read_text().replace("end = 3.0", "end = 1.0"))
    env = {**os.environ, "SPHERECTL_CACHE": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-m", "spherectl", "identify", str(study), "--out", str(tmp_path / k),
                            *flag], capture_output=True, text=True, env=env) for k, flag in (("a", []),
                                                                                            ("b", ["--compiled"]))]
    assert [r.returncode for r in runs] == [0, 0], runs[1].stderr
    values = [[line.split("=")[1].split("+-")[0].strip() for line in r.stdout.splitlines() if "+-" in line]
              for r in runs]
    assert len(values[0]) == 3
    np.testing.assert_allclose([float(v) for v in values[1]], [float(v) for v in values[0]], rtol=1e-5)
    assert (tmp_path / "cache").is_dir() and any((tmp_path / "cache").glob("identify_sensitivity_*.so"))


def test_compiled_route_respects_an_active_bound_as_scipy_does(tmp_path, monkeypatch):
    """An upper bound below the optimum of the viscous friction: the compiled Levenberg-Marquardt
    (spherectl.identification.sensitivity) holds it at the bound and finds the rest of the optimum
    that scipy's trf (same residual, exact Jacobian) finds there; and its residual and Jacobian equal
    the single-shooting Function's (algorithmic differentiation of the same RK4 chain) to rounding."""
    monkeypatch.setenv("SPHERECTL_CACHE", str(tmp_path))
    t, y = _synthetic(2, duration=1.5)
    model = sc.build_model(MODEL_SPEC)
    seg = SegmentData.from_log("short", t, {"tilt": y}, ("tilt",), 0.02, 5, model, np.zeros(2))
    free = [FreeParameter("tilt_damping", 0.2, 0.0, 0.4, prior=(0.5, 0.5)),
            FreeParameter("tilt_coulomb", 0.6, 0.0, 20.0)]
    problem = Problem(model, TRUE, free, ["tilt"], [seg], {"tilt": SIGMA}, 0.02, 5, 2, np.array([0.0]))
    z = np.array([0.3, 0.2, 0.01, -1.0, 0.1])
    r_s, j_s = (np.asarray(a) for a in sensitivity_residual(problem)(z))
    r_v, j_v = (np.asarray(a) for a in problem.single_shooting()(z))
    assert r_s.shape == r_v.shape == (seg.y.shape[1] + 1, 1)  # the prior's row too
    assert np.max(np.abs(r_s - r_v)) < 1e-12 * np.max(np.abs(r_v))
    assert np.max(np.abs(j_s - j_v)) < 1e-10 * np.max(np.abs(j_v))
    vm, comp = identify(problem), identify(problem, compiled=True)
    assert comp.values[0] == 0.4 and vm.values[0] == pytest.approx(0.4, abs=1e-9)  # true value 0.6: held
    assert comp.values[1] == pytest.approx(vm.values[1], rel=1e-5)
    assert comp.cost == pytest.approx(vm.cost, rel=1e-9)

"""Every script in analyses/ runs (quick mode) into a temporary folder and writes its results, and
the onset speeds it reports are the ones found independently (``tests/onset_reference.py``) and
the ones the README states."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc
from tests.onset_reference import first_onset, onset_crossings

ANALYSES = Path(__file__).resolve().parent.parent / "analyses"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ANALYSES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_nutation_sweep(tmp_path):
    report = _load("nutation_sweep").main(["--out", str(tmp_path), "--quick"])
    assert set(report["tilt_modes"]) == {"locked", "passive", "servo"}
    saved = json.loads((tmp_path / "nutation.json").read_text())
    assert saved["tilt_modes"]["locked"]["onsets"][0]["label"] == "lean/nutation"
    assert set(saved["tilt_modes"]["locked"]["without"]) == {"drive_damping", "tilt_damping", "rolling_damping",
                                                             "spin_damping"}
    for tilt in ("locked", "passive", "servo"):
        assert (tmp_path / tilt / "sweep.json").exists() and (tmp_path / tilt / "eigenvalues_vs_speed.png").exists()
    assert (tmp_path / "nutation.md").read_text().startswith("# Stability")
    # the onsets: README table (4 decimals) and the independent root of the growth rate
    p = sc.preset()
    readme = {"locked": 0.0720, "passive": 0.1435, "servo": 0.1613}
    for tilt, value in readme.items():
        gains = {"servo_kp": 20.0, "servo_kd": 1.0} if tilt == "servo" else {}
        first = saved["tilt_modes"][tilt]["onsets"][0]
        assert first["direction"] == "loses stability"
        assert first["speed"] == pytest.approx(value, abs=5e-5), tilt
        assert first["speed"] == pytest.approx(first_onset(p, tilt, 0.3, **gains), abs=1e-6), tilt
    # without the spin damping the locked-tilt robot is unstable only between 2.22 and 8.25 m/s
    spinless = saved["tilt_modes"]["locked"]["without"]["spin_damping"]["onsets"]
    found = [(o["speed"], o["direction"]) for o in spinless]
    reference = onset_crossings(p.replace(spin_damping=0.0), "locked", 0.002, 10.0, n=40)
    assert [d for _, d in found] == [d for _, d in reference] == ["loses stability", "regains stability"]
    np.testing.assert_allclose([v for v, _ in found], [v for v, _ in reference], atol=2e-5)
    np.testing.assert_allclose([v for v, _ in found], [2.22, 8.25], atol=5e-3)


def test_design_map(tmp_path):
    summary = _load("design_map").main(["--out", str(tmp_path), "--quick"])
    assert set(summary) == {"offset_vs_mass_ratio", "spin_damping_vs_inertia_ratio"}
    for name in summary:
        data = json.loads((tmp_path / f"{name}.json").read_text())
        assert data["kind"] == "parameter_map" and len(data["onset_speed"]) == 6
        assert (tmp_path / f"{name}.png").exists()
    # a point of the offset map, recomputed: pendulum_offset 0.095 m, mass ratio 13.2 at the
    # preset's total mass (16 kg)
    data = json.loads((tmp_path / "offset_vs_mass_ratio.json").read_text())
    offsets, ratios = data["axes"][0]["values"], data["axes"][1]["values"]
    assert offsets[2] == pytest.approx(0.095) and ratios[2] == pytest.approx(13.2)
    total = sc.preset().total_mass
    point = sc.preset().replace(pendulum_offset=0.095, pendulum_mass=total * 13.2 / 14.2, shell_mass=total / 14.2)
    assert data["onset_speed"][2][2] == pytest.approx(first_onset(point, "locked", 0.3), abs=1e-6)
    # the onset rises with the offset and with the mass ratio over the map (README: heavier, lower pendulum)
    onset = np.array(data["onset_speed"])
    assert np.all(np.diff(onset, axis=0) > 0) and np.all(np.diff(onset, axis=1) > 0)


def test_roboball_stand_extensions_pendulum_is_the_stand_model():
    """The offline pendulum of analyses/roboball_stand_extensions.py (variant ``none``) is spherectl's
    stand chart with the drive locked (CVODES, the stand-fitted robot), so its spring / load-friction
    variants extend the same model; and the spring variant moves the swing (it is not a no-op)."""
    from spherectl.model.integrator import integrate
    ext = _load("roboball_stand_extensions")
    theta = (0.53225, 0.51467, 0.38732, 0.0)
    robot = sc.preset("roboball").replace(tilt_damping=theta[1], tilt_coulomb=theta[2], friction_velocity=0.05,
                                          pendulum_inertia=(theta[0], 0.49888, 0.32633))
    model = sc.build_model(sc.ModelSpec(chart="stand", drive="locked", tilt="passive"))
    t = np.arange(150) * 0.02
    reference = integrate(model, [-1.2, 0.3], t, robot, c=[0.0], rtol=1e-10, atol=1e-10).signal("tilt")
    # 16 RK4 steps per sample: the same to 1e-8 (at the analysis's 4, 1.2e-5 rad: RK4's own error near the
    # Coulomb term's steep turn, the same in spherectl's identification)
    np.testing.assert_allclose(ext.simulate(theta, (-1.2, 0.3), t.size, "none", sub=16), reference, atol=1e-8)
    offline = ext.simulate(theta, (-1.2, 0.3), t.size, "none")
    assert np.max(np.abs(offline - reference)) < 3e-5
    assert np.max(np.abs(ext.simulate(theta[:3] + (5.0,), (-1.2, 0.3), t.size, "spring") - offline)) > 0.05


def test_estimation_sweep_latency_changes_the_loop_and_the_design_holds(tmp_path):
    """analyses/estimation_sweep.py on one rate and two latencies: the LQR + EKF design passes
    cruise_lean at 0 and 0.1 s of sensor latency (README, issue 16: compensated by prediction), the
    latency really reaches the loop (the metrics differ), and the JSON on disk is what it returned."""
    out = _load("estimation_sweep").main(["--out", str(tmp_path), "--only", "lqr", "--sample-rates", "50",
                                          "--scenarios", "cruise_lean", "--latencies", "0", "0.1"])
    sweep = out["lqr_cruise_imu"]
    assert [(g["sample_rate"], g["latency"]) for g in sweep["grid"]] == [(50.0, 0.0), (50.0, 0.1)]
    assert all(g["passed"]["cruise_lean"] for g in sweep["grid"])
    assert sweep["first_failing_latency"] == {"cruise_lean": {"50.0": None}}
    first, late = (g["metrics"]["cruise_lean"] for g in sweep["grid"])
    assert first.keys() == late.keys()
    assert max(abs(first[k] - late[k]) for k in first if first[k] is not None and late[k] is not None) > 1e-6
    saved = json.loads((tmp_path / "estimation_sweep.json").read_text())
    assert saved.pop("conventions").startswith("spherectl-json-1")
    assert saved == json.loads(json.dumps(out))

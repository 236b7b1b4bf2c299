"""Tests of the thesis scenarios (chapter 5.3): their measured figures, the scenario files and
their errors, the ``spherectl simulate`` command and ``analyses/thesis_chapter5.py``."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import COMPLEX_MOTION
from spherectl.cli import main
from spherectl.simulation.scenarios import fixed_pendulum_damping_ratio, fixed_pendulum_rocking_frequency

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results():
    return {name: sc.run_scenario(name) for name in sc.BUILTIN_SCENARIOS}


@pytest.mark.parametrize("name", sc.BUILTIN_SCENARIOS)
def test_builtin_scenarios_run_and_meet_their_tolerances(results, name):
    r = results[name]
    assert r.trajectory.status == "completed", r.trajectory.reason
    assert r.passed is not False, [f for f in r.figures if f.passed is False]


def test_pendulum_period_is_the_thesis_240_s(results):
    r = results["pendulum-period"]
    assert r.figure("period").value == pytest.approx(2.40, rel=5e-3)
    # and the exact large-amplitude period of the physical pendulum, to 1e-4
    exact = r.figure("period_vs_amplitude_corrected").reference
    assert r.figure("period").value == pytest.approx(exact, rel=1e-4)


def test_energy_scenario_is_the_checks_complex_motion_and_conserves_energy(results):
    r = results["energy"]
    phys = r.scenario.initial.physical(r.params)
    np.testing.assert_allclose(phys.shell_rotation, COMPLEX_MOTION.shell_rotation, atol=1e-12)
    np.testing.assert_allclose(phys.shell_omega, COMPLEX_MOTION.shell_omega, atol=1e-10)
    assert r.figure("max_relative_energy_drift").value < 1e-8
    assert r.figure("max_abs_lean").value > 60.0  # it is complex 3D motion, not plain rolling


def test_wobble_matches_the_rigid_rocking_closed_forms(results):
    r = results["wobble"]
    p = r.params
    # the closed form by hand for the thesis set: Mp g d / (Iyy_s + Iyy_p + Ms r^2 + Mp (r - d)^2)
    assert fixed_pendulum_rocking_frequency(p) == pytest.approx(math.sqrt(15 * 9.81 * 0.1 / (0.15 + 2 + 0.0625 + 0.3375)))
    assert r.figure("rocking_frequency").value == pytest.approx(fixed_pendulum_rocking_frequency(p), rel=2e-3)
    assert r.figure("damping_ratio").value == pytest.approx(fixed_pendulum_damping_ratio(p), rel=0.05)
    # undamped, the rocking keeps its amplitude; with ten times the rolling damping it decays faster
    heavy = sc.run_scenario("wobble", assignments=["rolling_damping=2.0"])
    assert heavy.figure("damping_ratio").value == pytest.approx(10 * r.figure("damping_ratio").value, rel=0.05)


def test_turn_wobble_turns_and_wobbles(results):
    r = results["turn-wobble"]
    s, t = r.trajectory.signals, r.trajectory.t
    window = t >= 0.5
    # the median turn radius, recomputed from the recorded path: forward speed from the centre's
    # displacement, yaw rate from the heading's, both by central differences (10 ms samples)
    heading = s["heading"]
    forward = np.gradient(s["x"], t) * np.cos(heading) + np.gradient(s["y"], t) * np.sin(heading)
    radius = forward / np.gradient(heading, t)
    assert r.figure("turn_radius_median").value == pytest.approx(float(np.median(radius[window])), rel=1e-3)
    assert r.figure("turn_radius_median").value == pytest.approx(2.28, abs=0.005)  # the README's figure
    # the wobble is the lean/nutation mode of the 5 deg turn: its frequency is that of the
    # linearisation about the steady turn at the window's median speed (measured 3.22 against
    # 3.13 rad/s; the speed grows from 0.3 to 1.85 m/s over the window, the mode's frequency with it
    # from 2.41 to 3.66 rad/s), well above the sideways rocking at rest (2.36 rad/s)
    speed = float(np.median(s["forward_speed"][window]))
    turn = sc.steady_turn(r.params, speed, tilt=math.radians(5.0))
    ev = np.linalg.eigvals(sc.linearise(turn, "locked").A)
    growing = ev[(ev.imag > 0) & (ev.real > 0)]
    assert len(growing) == 1  # the one unstable oscillatory mode: the nutation
    omega = r.figure("lean_oscillation_frequency").value
    assert omega == pytest.approx(float(growing[0].imag), rel=0.05)
    assert omega > 1.25 * r.figure("lean_oscillation_frequency").reference
    assert r.figure("lean_oscillation_amplitude").value > 1.0
    assert r.figure("curvature_oscillation").value > 0.1


def test_turn_measure_on_a_steady_turn_is_its_closed_form(tmp_path):
    """Started on the steady turn (tilt locked at 5 deg, 1 m/s, its drive torque held), the robot
    stays on it for the 2 s simulated: the turn radius measured is R = v / yaw_rate of the steady
    turn to 1e-7, and nothing wobbles."""
    p = sc.preset()
    turn = sc.steady_turn(p, 1.0, tilt=math.radians(5.0))
    assert turn.turn_radius == pytest.approx(turn.speed / turn.yaw_rate, rel=1e-12)
    path = tmp_path / "steady_turn.toml"
    path.write_text(f"""duration = 2.0
measure = "turn_wobble"
[model]
drive = "torque"
tilt = "locked"
[initial]
speed = {turn.speed!r}
lean_deg = {math.degrees(turn.lean)!r}
pendulum_pitch_deg = {math.degrees(turn.pendulum_pitch)!r}
tilt_deg = 5.0
yaw_rate_deg_s = {math.degrees(turn.yaw_rate)!r}
[inputs]
drive_torque = {turn.drive_torque!r}
[options]
rtol = 1e-10
atol = 1e-10
""")
    r = sc.run_scenario(path)
    assert r.trajectory.status == "completed"
    assert r.figure("turn_radius_median").value == pytest.approx(turn.turn_radius, rel=1e-7)
    assert r.figure("turn_radius_min").value == pytest.approx(turn.turn_radius, rel=1e-7)
    assert r.figure("curvature_oscillation").value < 1e-7
    assert r.figure("speed_oscillation").value < 1e-8
    assert r.figure("lean_oscillation_amplitude").value < 1e-6


def test_nutation_follows_the_axle_through_the_flip(results):
    r = results["nutation"]
    t45, t90 = r.figure("time_axle_45deg").value, r.figure("time_axle_vertical").value
    assert t45 is not None and t90 is not None and t90 > t45
    assert r.figure("lean_at_flip").value > 80.0
    s = r.trajectory.signals
    after = r.trajectory.t > t90 + 0.5
    # the run goes on past the flip with the constraint and the quaternion norm held
    assert r.trajectory.t[-1] == pytest.approx(r.scenario.duration)
    assert np.max(s["constraint_residual"]) < 1e-9
    assert np.max(np.abs(s["quaternion_norm_drift"])) < 1e-6
    assert np.max(np.abs(s["power_balance_residual"])) < 1e-6
    # the axle ends up reversed: its horizontal direction turned by more than 90 degrees
    assert np.cos(s["heading"][after][0] - s["heading"][0]) < 0


# ---------------------------------------------------------------------- scenario files
def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


BASE = 'duration = 1.0\nmeasure = "none"\n[model]\ntilt = "locked"\n[initial]\n'


@pytest.mark.parametrize("text, message", [
    ('durration = 1.0\n[initial]\n', r"unknown key 'durration' \(did you mean 'duration'\?\)"),
    ('duration = -1.0\n[initial]\n', r"duration = -1.0 must be a number of seconds > 0"),
    ('duration = 1.0\n', r"the \[initial\] table is missing"),
    ('duration = 1.0\nmeasure = "nutaton"\n[initial]\n', r"measure = 'nutaton' .*did you mean 'nutation'"),
    ('duration = 1.0\n[model]\ntilt = "lockd"\n[initial]\n', r"\[model\] tilt = 'lockd' .*did you mean 'locked'"),
    (BASE + '[inputs]\ntilt_torque = 1.0\n', r"\[inputs\] 'tilt_torque' is not an input of this model"),
    (BASE + 'leen_deg = 1.0\n', r"'leen_deg' is not an initial-condition field .*did you mean 'lean_deg'"),
    (BASE + '[options]\nrtoll = 1e-6\n', r"\[options\] 'rtoll' .*did you mean 'rtol'"),
    (BASE + '[options]\nrtol = -1.0\n', r"rtol = -1.0 must be a finite number > 0"),
    (BASE + '[parameters]\npendulum_mas = 3.0\n', r"'pendulum_mas' is not a robot parameter .*did you mean 'pendulum_mass'"),
    ('duration = 1.0\n[model]\ntilt = "servo"\n[initial]\n', r"\[constants\] is missing \['tilt_servo_kp', 'tilt_servo_kd'\]"),
    ('duration = 1.0\n[initial\n', r"not valid TOML"),
])
def test_bad_scenario_files_give_clear_errors(tmp_path, text, message):
    with pytest.raises(sc.ScenarioError, match=message):
        sc.load_scenario(_write(tmp_path, text))


def test_unknown_scenario_name_suggests_a_builtin():
    with pytest.raises(sc.ScenarioError, match=r"did you mean 'wobble'"):
        sc.load_scenario("wobbel")


# ---------------------------------------------------------------------- command line and analysis
def test_simulate_command_writes_its_outputs(tmp_path, capsys):
    assert main(["simulate", "wobble", "--out", str(tmp_path), "--no-animation", "--quiet",
                 "--set", "rolling_damping=0.4"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["parameters"]["rolling_damping"] == 0.4
    assert {f["name"] for f in summary["figures"]} >= {"rocking_frequency", "damping_ratio"}
    for name in ("trajectory.csv", "trajectory.npz", "time_histories.png", "path.png", "energy.png"):
        assert (tmp_path / name).exists()
    assert not (tmp_path / "animation.gif").exists()
    back = sc.load_trajectory(tmp_path / "trajectory.csv")
    assert back.params.rolling_damping == 0.4


def test_simulate_command_bad_input_exits_2(tmp_path, capsys):
    assert main(["simulate", "nutaton", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'nutation'" in err
    path = _write(tmp_path, 'duration = 1.0\n[initial]\nlean_deg = 95.0\n')
    assert main(["simulate", str(path), "--out", str(tmp_path)]) == 2
    assert "lean_deg = 95.0" in capsys.readouterr().err


def test_thesis_chapter5_analysis_runs(tmp_path):
    spec = importlib.util.spec_from_file_location("thesis_chapter5", ROOT / "analyses" / "thesis_chapter5.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    report = module.main(["--out", str(tmp_path)])
    assert report["all_met"]
    assert [s["scenario"] for s in report["scenarios"]] == list(sc.BUILTIN_SCENARIOS)
    text = (tmp_path / "report.md").read_text()
    assert "| period | 2.40" in text and "| NOT met |" not in text
    for name in sc.BUILTIN_SCENARIOS:
        assert (tmp_path / name / "summary.json").exists()

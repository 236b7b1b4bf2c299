"""Eigenvalue sweeps: agreement with single linearisations, tracking, onsets, maps, files, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import undamped
from spherectl.stability.modes import track_modes


def test_sweep_eigenvalues_are_those_of_linearise(thesis):
    speeds = np.linspace(0.0, 6.0, 25)
    sweep = sc.speed_sweep(thesis, speeds, "passive")
    assert sweep.residuals.max() < 1e-10
    for k in (0, 7, 24):
        single = np.sort_complex(sc.linearise(sc.straight_rolling(thesis, speeds[k]), "passive").eigenvalues())
        np.testing.assert_allclose(np.sort_complex(sweep.eigenvalues[k]), single, atol=1e-10)


def test_tracking_follows_continuity_not_sort_order():
    # two real eigenvalues that cross: sort order would swap them at the crossing
    s = np.linspace(-1, 1, 41)
    values = np.stack([s, -s], axis=1).astype(complex)
    vectors = np.tile(np.eye(2, dtype=complex), (41, 1, 1))
    shuffled = np.sort(values.real, axis=1).astype(complex)  # sorted: the labels swap at s = 0
    vecs = vectors.copy()
    vecs[s > 0] = vecs[s > 0][:, :, ::-1]
    tracked, _ = track_modes(shuffled, vecs)
    assert np.allclose(np.abs(np.diff(tracked[:, 0].real)), 0.05)  # each track keeps its slope
    assert np.allclose(np.abs(np.diff(tracked[:, 1].real)), 0.05)


@pytest.mark.parametrize("tilt_mode,gains", [("locked", {}), ("passive", {}), ("servo", {"servo_kp": 20.0, "servo_kd": 1.0})])
def test_onset_speed_is_a_root_of_the_growth_rate(thesis, tilt_mode, gains):
    sweep = sc.speed_sweep(thesis, np.linspace(0.0, 2.0, 41), tilt_mode, **gains)
    assert sweep.onset_speeds, "the thesis parameters lose stability at low speed in every tilt mode"
    first = sweep.onsets[0]
    assert first.direction == "loses stability"
    assert first.label == "lean/nutation"
    g = lambda v: sc.growth_rate(thesis, v, tilt_mode, **gains)  # noqa: E731
    assert g(first.speed - 1e-6) < 0 < g(first.speed + 1e-6)
    assert abs(first.eigenvalue.real) < 1e-6 and abs(first.eigenvalue.imag) > 0.1  # an oscillation (Hopf)
    # the crossing track is the most unstable one just above the onset
    k = int(np.searchsorted(sweep.speeds, first.speed))
    assert sweep.eigenvalues[k, first.mode].real == pytest.approx(sweep.growth_rates[k], rel=1e-12)
    assert sweep.mode_labels[first.mode] == "lean/nutation"
    # grid independence: a different grid finds the same onset to 1e-6 m/s
    other = sc.speed_sweep(thesis, np.linspace(0.01, 1.3, 17), tilt_mode, **gains)
    assert other.onset_speeds[0] == pytest.approx(first.speed, abs=1e-6)


def test_labels_at_rest(thesis):
    sweep = sc.speed_sweep(thesis, [0.0, 0.01], "locked")
    assert sorted(sweep.labels[0]) == sorted(["pitch wobble", "pitch wobble", "lean/nutation", "lean/nutation",
                                              "speed", "spin/heading"])
    servo = sc.speed_sweep(thesis, [0.0, 0.01], "servo", servo_kp=20.0, servo_kd=1.0)
    assert "tilt wobble" in servo.labels[0]


def test_no_damping_means_no_spurious_onsets(thesis):
    """Undamped: every real part is zero up to rounding; none may be reported as an onset."""
    sweep = sc.speed_sweep(undamped(thesis), np.linspace(0.0, 1.0, 30), "locked")
    assert "neutral" in sweep.labels[0]
    assert np.max(np.abs(sweep.eigenvalues.real)) < 1e-8
    assert sweep.onsets == []


def test_spin_damping_off_moves_the_onset(thesis):
    """Without spin damping the lean/nutation mode stays stable at low speed (a different picture)."""
    sweep = sc.speed_sweep(thesis.replace(spin_damping=0.0), np.linspace(0.0, 10.0, 101), "locked")
    assert sweep.onsets[0].speed > 1.0
    assert [o.direction for o in sweep.onsets] == ["loses stability", "regains stability"]


def test_parameter_map_agrees_with_speed_sweeps(thesis):
    offsets = np.array([0.06, 0.1, 0.15])
    spin = np.array([5.0, 10.0])
    speeds = np.linspace(0.0, 1.0, 21)
    result = sc.parameter_sweep(thesis, {"pendulum_offset": offsets, "spin_damping": spin}, speeds, "locked")
    assert result.onset_speed.shape == (3, 2)
    for i, d in enumerate(offsets):
        for j, f4 in enumerate(spin):
            ref = sc.speed_sweep(thesis.replace(pendulum_offset=d, spin_damping=f4), speeds, "locked")
            assert result.onset_speed[i, j] == pytest.approx(ref.onset_speeds[0], abs=1e-6)
            assert result.crossing_mode[i, j] == ref.onsets[0].label
    one = sc.parameter_sweep(thesis, [("mass_ratio", [5.0, 15.0])], speeds, "locked")
    assert one.onset_speed.shape == (2,)
    assert one.onset_speed[1] == pytest.approx(sc.speed_sweep(thesis, speeds, "locked").onset_speeds[0], abs=1e-6)


def test_parameter_axes(thesis):
    p = sc.apply_parameter(thesis, "mass_ratio", 3.0)
    assert p.total_mass == pytest.approx(thesis.total_mass) and p.pendulum_mass / p.shell_mass == pytest.approx(3.0)
    p = sc.apply_parameter(thesis, "shell_inertia_ratio", 1.5)
    assert p.shell_inertia == (0.25, 0.375, 0.25)
    assert sc.apply_parameter(thesis, "pendulum_inertia_yy", 1.5).pendulum_inertia == (2.0, 1.5, 3.0)
    assert sc.apply_parameter(thesis, "shell_inertia_transverse", 0.2).shell_inertia == (0.2, 0.15, 0.2)
    with pytest.raises(sc.ParameterError, match="unknown parameter axis 'pendulum_ofset'.*did you mean"):
        sc.apply_parameter(thesis, "pendulum_ofset", 0.1)
    with pytest.raises(sc.ParameterError, match="mass_ratio = -1.0 must be > 0"):
        sc.apply_parameter(thesis, "mass_ratio", -1.0)
    with pytest.raises(sc.NotAnEquilibriumError, match="not axisymmetric"):
        sc.parameter_sweep(thesis, {"shell_inertia_xx": [0.2]}, [0.0, 1.0], "locked")


def test_results_save_and_plot(tmp_path, thesis):
    sweep = sc.speed_sweep(thesis, np.linspace(0.0, 3.0, 31), "locked")
    paths = sweep.save(tmp_path)
    data = json.loads(paths["json"].read_text())
    for key in ("speeds", "eigenvalues", "modes", "onset_speeds", "parameters"):
        assert key in data
    assert len(data["eigenvalues"]) == 31 and len(data["eigenvalues"][0]) == 6
    assert data["onset_speeds"] == sorted(data["onset_speeds"])
    rows = paths["csv"].read_text().splitlines()
    assert len(rows) == 32 and rows[0].startswith("speed_m_s")
    assert not list(tmp_path.glob("*.tmp"))
    plots = sweep.plot(tmp_path)
    assert all(p.stat().st_size > 1000 for p in plots.values())
    m = sc.parameter_sweep(thesis, {"pendulum_offset": [0.06, 0.1, 0.14], "mass_ratio": [5, 10, 15]},
                           np.linspace(0, 1, 11), "locked")
    m.save(tmp_path)
    assert json.loads((tmp_path / "map.json").read_text())["kind"] == "parameter_map"
    assert m.plot(tmp_path).stat().st_size > 1000


def test_error_paths(thesis):
    with pytest.raises(sc.ParameterError, match="strictly increasing"):
        sc.speed_sweep(thesis, [1.0, 0.5], "locked")
    with pytest.raises(sc.ParameterError, match="at least two"):
        sc.speed_sweep(thesis, [1.0], "locked")
    with pytest.raises(sc.ParameterError, match="torque mode is for control design"):
        sc.speed_sweep(thesis, [0.0, 1.0], "torque")
    with pytest.raises(sc.ParameterError, match="needs both servo gains"):
        sc.speed_sweep(thesis, [0.0, 1.0], "servo")
    with pytest.raises(sc.ParameterError, match="apply to tilt mode 'servo' only"):
        sc.speed_sweep(thesis, [0.0, 1.0], "locked", servo_kp=1.0, servo_kd=0.0)
    with pytest.raises(sc.SteadyMotionError, match="not possible"):
        sc.speed_sweep(thesis, [0.0, 400.0], "locked")
    with pytest.raises(sc.ParameterError, match="one or two parameter axes"):
        sc.parameter_sweep(thesis, {}, [0.0, 1.0], "locked")
    with pytest.raises(sc.SteadyMotionError, match="narrow the speed range"):
        sc.parameter_sweep(thesis, {"pendulum_offset": [0.001]}, [0.0, 5.0], "locked")

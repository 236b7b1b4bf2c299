"""Tests of the trajectory result: signals, CSV/NPZ round trip, plots and the animation."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import spherectl as sc
import spherectl.simulation.trajectory as traj
from spherectl.simulation.animation import frame_states


@pytest.fixture(scope="module")
def trajectory():
    p = sc.preset("thesis")
    model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    sim = sc.Simulator(model, p, {"tilt_lock_angle": 0.0}, options=sc.SimulationOptions(lean_limit_deg=30.0))
    return sim.run(sc.InitialCondition(lean_deg=1.0).state(model, p), 5.0, inputs=[-10.0],
                   metadata={"scenario": "test"})


def test_signals_are_documented_and_complete(trajectory):
    assert set(trajectory.signals) == set(sc.SIGNALS)
    for name, (unit, description) in sc.SIGNALS.items():
        assert unit and description
        assert trajectory.signal(name).shape == trajectory.t.shape
    with pytest.raises(KeyError, match="did you mean 'lean'"):
        trajectory.signal("laen")
    assert np.all(np.isnan(trajectory.signal("tilt_torque")))  # locked tilt: no motor torque
    np.testing.assert_array_equal(trajectory.signal("drive_torque"), -10.0)


def test_costly_signals_wait_for_their_first_access_and_are_the_models_own(monkeypatch):
    """The energy, its balance residual and the contact speed are computed once, together, when one of
    them is first read (a verification scenario reads none of them), and they are the model's energy
    and constraint Functions at each sample."""
    p = sc.preset("thesis")
    model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    sim = sc.Simulator(model, p, {"tilt_lock_angle": 0.0})
    run = sim.run(sc.InitialCondition(speed=1.0, lean_deg=2.0).state(model, p), 0.5, inputs=[-2.0])
    calls = []
    real = traj._costly_signals
    monkeypatch.setattr(traj, "_costly_signals", lambda *a: calls.append(1) or real(*a))
    fresh = pickle.loads(pickle.dumps(run))  # a worker's copy computes its own signals
    for t in (run, fresh):
        calls.clear()
        s = t.signals
        assert [s[n].shape for n in ("lean", "heading", "forward_speed")] == [t.t.shape] * 3
        assert calls == [], "a cheap signal computed the costly ones"
        energy = s["energy"]
        assert calls == [1] and s["constraint_residual"].shape == t.t.shape and calls == [1]
        k = len(t.t) // 2
        c = np.array([0.0])
        assert energy[k] == pytest.approx(float(model.energy(x=t.x[k], p=p.to_vector(), c=c)["energy"]), rel=1e-12)
        contact = np.asarray(model.constraint(x=t.x[k], p=p.to_vector(), c=c)["contact_velocity"]).ravel()
        assert s["constraint_residual"][k] == pytest.approx(np.linalg.norm(contact), abs=1e-15)
        assert np.max(np.abs(s["power_balance_residual"])) < 1e-6  # exact dynamics: the energy balance holds
        assert list(s) == list(sc.SIGNALS) and len(s) == len(sc.SIGNALS)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip_through_files(trajectory, tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    (trajectory.to_csv if suffix == ".csv" else trajectory.to_npz)(path)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind
    back = sc.load_trajectory(path)
    np.testing.assert_array_equal(back.t, trajectory.t)
    np.testing.assert_array_equal(back.x, trajectory.x)
    np.testing.assert_array_equal(back.u, trajectory.u)
    assert (back.spec, back.params, back.status, back.reason) == (trajectory.spec, trajectory.params,
                                                                  trajectory.status, trajectory.reason)
    assert back.events == trajectory.events
    for name in sc.SIGNALS:
        np.testing.assert_array_equal(back.signal(name), trajectory.signal(name))
    meta = back.full_metadata()
    assert meta["versions"]["casadi"] and meta["run"]["scenario"] == "test"


def test_csv_has_units_header(trajectory, tmp_path):
    path = trajectory.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[1].split(",")
    assert header[0] == "time [s]" and "forward_speed [m/s]" in header and "state:quat_w [1]" in header
    assert "input:drive_torque [N m]" in header


def test_loading_a_wrong_file_is_a_clear_error(tmp_path):
    with pytest.raises(sc.SimulationError, match="does not exist"):
        sc.load_trajectory(tmp_path / "missing.csv")
    bad = tmp_path / "bad.txt"
    bad.write_text("x")
    with pytest.raises(sc.SimulationError, match="unknown trajectory format '.txt'"):
        sc.load_trajectory(bad)


def test_plots_are_written(trajectory, tmp_path):
    for method, name in ((trajectory.plot_time_histories, "th.png"), (trajectory.plot_path, "path.png"),
                         (trajectory.plot_energy, "energy.png")):
        path = method(tmp_path / name)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_frames_are_spline_interpolated(trajectory):
    times, states = frame_states(trajectory, 25.0)
    assert times[0] == 0.0 and times[-1] <= trajectory.t[-1] and np.allclose(np.diff(times), 0.04)
    q = trajectory.model.index("quat_w")
    np.testing.assert_allclose(np.linalg.norm(states[:, q:q + 4], axis=1), 1.0, atol=1e-14)
    # the spline passes through the samples: frame 25 is t = 1.0 s, sample 100 on the 0.01 s grid
    np.testing.assert_allclose(states[25], trajectory.x[100], atol=1e-9)


def test_animation_writes_a_gif(trajectory, tmp_path):
    from PIL import Image

    short = sc.Trajectory(trajectory.spec, trajectory.params, trajectory.constants, trajectory.t[:101],
                          trajectory.x[:101], trajectory.u[:101], "completed", "cut")
    written = sc.animate(short, tmp_path / "a.gif", fps=4.0, size=(2.5, 2.0), dpi=50)
    with Image.open(written[0]) as im:
        assert im.n_frames == 5  # 0, 0.25, ..., 1.0 s
    with pytest.raises(sc.SimulationError, match="must end in .gif"):
        sc.animate(short, tmp_path / "a.png")
    with pytest.raises(sc.SimulationError, match="exceed max_frames"):
        sc.animate(short, tmp_path / "b.gif", fps=1000.0)




def test_ground_grid_is_one_line_of_the_grid_segments_and_draws_as_one_line_each():
    """The GIF's ground grid is one polyline: every segment x = g and y = g from lo to hi, broken by NaN
    rows (never a segment joining two grid lines), and it draws as one line per segment did."""
    from mpl_toolkits.mplot3d.art3d import Line3D

    from spherectl.figures import new_figure
    from spherectl.simulation.animation import ground_grid_points

    grid = np.arange(-1.0, 2.01, 0.25)
    pts = ground_grid_points(grid, -1.0, 2.0)
    assert pts.shape == (6 * len(grid), 3)
    breaks = np.isnan(pts).all(axis=1)
    assert np.array_equal(breaks, np.tile([False, False, True], 2 * len(grid)))
    segments = pts[~breaks].reshape(-1, 2, 3)
    expected = {((g, -1.0), (g, 2.0)) for g in grid} | {((-1.0, g), (2.0, g)) for g in grid}
    assert {tuple(map(tuple, s[:, :2])) for s in segments} == expected and len(segments) == len(expected)
    assert np.all(segments[:, :, 2] == 0.0)

    def frame(one_line):
        fig, _ = new_figure(0, 0, figsize=(6.0, 4.8), dpi=70)
        ax = fig.add_subplot(111, projection="3d")
        ax.set_box_aspect((1, 1, 0.6))
        ax.set_axis_off()
        if one_line:
            ax.add_line(Line3D(*pts.T, color="0.8", lw=0.4))
        else:
            for s in segments:
                ax.plot(*s.T, color="0.8", lw=0.4)
        ax.set_xlim(-0.5, 1.0), ax.set_ylim(-0.5, 1.0), ax.set_zlim(0, 0.9)
        return np.asarray(_rgb(fig)).astype(int)

    one, each = frame(True), frame(False)
    drawn = (each < 250).any(axis=2)
    differ = np.abs(one - each).max(axis=2) > 0
    assert drawn.sum() > 3000  # the grid is there, in both (5350 pixels)
    assert differ.sum() < 0.15 * drawn.sum()  # the same lines: only crossings' antialiasing differs (274)
    assert abs(int((one < 250).any(axis=2).sum()) - int(drawn.sum())) < 0.05 * drawn.sum()


def _rgb(fig):
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    buf.seek(0)
    return Image.open(buf).convert("RGB")

"""Hidden-log readiness (issue 15): a log of the same robot that spherectl has never seen, with a mapping
written from its column names alone, reads, segments and validates as the shipped one does.

The "hidden" log is a transformed copy of RoboBall's stand log (``steering_static_stand_response.csv``):
other column names (with blanks, brackets, a byte-order mark and quotes), another column order,
extra columns (one of them text), time in milliseconds from another origin, another sample rate
(250 Hz by linear interpolation, quantised to 1 mrad like the original), the angle's sign flipped, a
semicolon-delimited variant, and only the last two releases (another segment of the run). Its mapping
gives only the file, the column names, units and sign, and a release detector with every setting at
its default; no segment times.
"""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.resources import files

import numpy as np
import pytest

import spherectl as sc
from spherectl.identification.logs import ReleaseDetector, detect_releases, read_log

DATA = files("spherectl.data") / "roboball"
STAND_FIT = {"tilt_damping": 0.51467, "tilt_coulomb": 0.38732, "pendulum_inertia": (0.53225, 0.49888, 0.32633),
             "friction_velocity": 0.05}
"""The stand identification's robot (stand_study.toml fitted on release 1, README issue-15 block)."""


def _hidden_copy(tmp_path, delimiter=","):
    raw = np.genfromtxt(DATA / "steering_static_stand_response.csv", delimiter=",", names=True)
    t, angle = raw["steer_timestamp"], raw["pend_angle"]
    keep = t >= 15.4  # releases 2 and 3 only (the pendulum at rest for a second before the first of them)
    grid = np.arange(t[keep][0], t[keep][-1], 1.0 / 250.0)
    flipped = -np.round(np.interp(grid, t, angle), 3)  # quantised to 1 mrad, the sign the other way round
    rng = np.random.default_rng(5)
    current = rng.normal(0.3, 0.05, grid.size)
    time_ms = (grid - grid[0]) * 1e3 + 86_400_000.0  # another origin
    sep = delimiter
    lines = [f'\ufeff"motor current [A]"{sep} steer angle (rad){sep}status{sep}Time [ms]']
    lines += [f"{c:.4f}{sep}{a:.3f}{sep}ok{sep}{tm:.3f}" for c, a, tm in zip(current, flipped, time_ms)]
    (tmp_path / "hidden.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    mapping = tmp_path / "hidden.toml"
    mapping.write_text('[log]\nfile = "hidden.csv"\ntime = "Time [ms]"\ntime_unit = "ms"\ntime_origin = "first"\n'
                       'experiment = "stand"\n\n[signals.tilt]\ncolumn = "steer angle (rad)"\nsign = -1.0\n\n'
                       '[release]\nsignal = "tilt"\n')
    return mapping, grid[0]


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_hidden_log_reads_and_finds_the_same_releases(tmp_path, delimiter):
    mapping, origin = _hidden_copy(tmp_path, delimiter)
    if delimiter == "\t":  # a tab-separated file named .tsv reads without a format key
        (tmp_path / "hidden.csv").rename(tmp_path / "hidden.tsv")
        mapping.write_text(mapping.read_text().replace('"hidden.csv"', '"hidden.tsv"'))
    hidden = read_log(mapping)
    shipped = read_log(DATA / "stand.toml")
    assert np.median(np.diff(hidden.t)) == pytest.approx(0.004, rel=1e-6)
    assert len(hidden.segments) == 2
    for seg, ref in zip(hidden.segments, shipped.segments[1:]):
        # the same free swings: started within two of the original's samples (about 12 ms each) ...
        assert seg.start + origin == pytest.approx(ref.start, abs=0.025)
        # ... and ended where the pendulum is still (the default still_time 0.5 s, the shipped mapping 0.4 s;
        # the last creeping swings of a few mrad make the end the least sharp figure)
        assert seg.end + origin == pytest.approx(ref.end, abs=0.6)
    t, v = hidden.window(hidden.segments[0])
    assert v["tilt"][0] == pytest.approx(-1.36, abs=0.01)  # the model's sign: the release from the negative side


def test_hidden_log_validates_as_the_shipped_log_does(tmp_path):
    """``spherectl validate`` of the stand-fitted robot on the hidden copy gives the fit % of the same
    releases in the shipped log to within 1.5 points (resampling, the detector's few milliseconds and
    its default end of the swing are all the difference)."""
    mapping, _ = _hidden_copy(tmp_path)
    params = tmp_path / "identified.toml"
    sc.save_params(sc.preset("roboball").replace(**STAND_FIT), params)
    fits = {}
    for label, log in (("hidden", mapping), ("shipped", DATA / "stand.toml")):
        run = subprocess.run([sys.executable, "-m", "spherectl", "validate", "--params", str(params), "--log", str(log),
                              "--offset", "tilt", "--out", str(tmp_path / label)], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        data = json.loads((tmp_path / label / "validation.json").read_text())
        fits[label] = [f["tilt"]["fit_percent"] for f in data["fit"]]
    assert len(fits["hidden"]) == 2 and len(fits["shipped"]) == 3
    np.testing.assert_allclose(fits["hidden"], fits["shipped"][1:], atol=1.5)
    assert min(fits["hidden"]) > 70.0  # the identified robot predicts the swings it was not fitted on


def test_hidden_log_errors_name_what_is_wrong(tmp_path):
    mapping, _ = _hidden_copy(tmp_path)
    mapping.write_text(mapping.read_text().replace('column = "steer angle (rad)"', 'column = "steer angle"'))
    with pytest.raises(sc.ParameterError, match=r"\[signals.tilt\] column = 'steer angle' is not a column of "
                                                 r"hidden.csv \(did you mean 'steer angle \(rad\)'\?\)"):
        read_log(mapping)
    mapping.write_text(mapping.read_text().replace('column = "steer angle"', 'column = "status"'))
    with pytest.raises(sc.ParameterError, match=r"0 rows where the time column 'Time \[ms\]' and every mapped column "
                                                 r"are numbers"):
        read_log(mapping)


def test_release_detector_on_the_ground_log():
    """On the ground log (steer held at its stop, then let go) the detector's onset is the shipped
    mapping's hand-set start (32.80 s); every segment it gives, at any setting, starts before it ends
    (a motion whose turning point lay in its still end once gave start > end)."""
    ground = read_log(DATA / "ground.toml")
    for start in ("onset", "first_extremum"):
        for signal in ("tilt", "lean"):
            segments = detect_releases(ground.t, ground.signals[signal], ReleaseDetector(signal, start=start))
            assert segments and all(s.start < s.end for s in segments)
    onset = detect_releases(ground.t, ground.signals["tilt"], ReleaseDetector("tilt", start="onset"))
    assert [s for s in onset if abs(s.start - 32.80) < 0.02]


def test_hidden_ground_log_with_other_columns_reads_the_same_signals(tmp_path):
    """A ground log with other column names and order, seconds from another origin, every second row
    (half the rate) and one column left out reads, with a mapping of its names alone, into the same
    model signals as the shipped ground log on the same window (the heading unwrapped)."""
    raw = np.genfromtxt(DATA / "data2-conv.csv", delimiter=",", names=True, deletechars="")
    keep = np.arange(0, raw.size, 2)
    t_s = raw["timestamp"][keep] * 1e-9 - raw["timestamp"][0] * 1e-9 + 1000.0
    cols = {"yaw [rad]": raw["ball_yaw.position"], "t (s)": None, "roll rate": raw["ball_roll.velocity"],
            "roll": raw["ball_roll.position"], "steer": raw["roll_joint.position"],
            "steer rate": raw["roll_joint.velocity"], "drive enc": raw["drive_shaft.position"]}
    names = list(cols)
    rows = [",".join(names)]
    for j, i in enumerate(keep):
        rows.append(",".join(f"{t_s[j]:.9f}" if n == "t (s)" else f"{cols[n][i]:.17g}" for n in names))
    (tmp_path / "g.csv").write_text("\n".join(rows) + "\n")
    mapping = tmp_path / "g.toml"
    mapping.write_text('[log]\nfile = "g.csv"\ntime = "t (s)"\ntime_origin = "first"\nexperiment = "ground"\n'
                       '[signals.lean]\ncolumn = "roll"\n[signals.lean_rate]\ncolumn = "roll rate"\n'
                       '[signals.tilt]\ncolumn = "steer"\n[signals.tilt_rate]\ncolumn = "steer rate"\n'
                       '[signals.heading]\ncolumn = "yaw [rad]"\nunwrap = true\n'
                       '[[segments]]\nstart = 32.8\nend = 35.8\n')
    hidden, shipped = read_log(mapping), read_log(DATA / "ground.toml")
    t_h, v_h = hidden.window(hidden.segments[0])
    t_s2, v_s = shipped.window(shipped.segments[0])
    assert 0.4 * t_s2.size < t_h.size < 0.6 * t_s2.size
    for name in ("lean", "lean_rate", "tilt", "tilt_rate", "heading"):
        np.testing.assert_allclose(v_h[name], np.interp(t_h, t_s2, v_s[name]), rtol=0, atol=1e-9)

"""Log mapping (issue 15 item 3): columns -> model signals, segments, the release detector, resampling."""

from __future__ import annotations

import math
from importlib.resources import files

import numpy as np
import pytest

import spherectl as sc
from spherectl.identification.logs import ReleaseDetector, detect_releases, load_log_mapping, read_log, resample

DATA = files("spherectl.data") / "roboball"


def _mapping(tmp_path, body, csv="t_ms,a,b\n0,1.0,3.0\n10,2.0,3.2\n20,4.0,-3.1\n", name="log.csv"):
    (tmp_path / name).write_text(csv)
    path = tmp_path / "map.toml"
    path.write_text(body)
    return path


BASE = '[log]\nfile = "log.csv"\ntime = "t_ms"\ntime_unit = "ms"\nexperiment = "stand"\n'


def test_sign_offset_wrap_time_unit_and_origin(tmp_path):
    body = BASE + ('time_origin = "first"\n[signals.tilt]\ncolumn = "a"\nsign = -2.0\noffset = 0.5\n'
                   '[signals.drive_angle]\ncolumn = "b"\noffset = 0.5\nwrap = true\n[[segments]]\nstart = 0.0\nend = 0.02\n')
    log = read_log(_mapping(tmp_path, body))
    np.testing.assert_allclose(log.t, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(log.signals["tilt"], [-1.5, -3.5, -7.5])
    np.testing.assert_allclose(log.signals["drive_angle"], [3.5 - 2 * math.pi, 3.7 - 2 * math.pi, -2.6])
    assert log.segments == [sc.identification.Segment(0.0, 0.02)]


def test_npz_logs_and_unwrap(tmp_path):
    t = np.linspace(0, 1, 11)
    heading = np.angle(np.exp(1j * 8 * t))  # wraps once
    np.savez(tmp_path / "log.npz", time=t * 1e9, yaw=heading)
    path = tmp_path / "m.toml"
    path.write_text('[log]\nfile = "log.npz"\ntime = "time"\ntime_unit = "ns"\nexperiment = "ground"\n'
                    '[signals.heading]\ncolumn = "yaw"\nunwrap = true\n[[segments]]\nstart = 0\nend = 1\n')
    log = read_log(path)
    np.testing.assert_allclose(log.signals["heading"], 8 * t, atol=1e-12)


@pytest.mark.parametrize("body,match", [
    (BASE.replace('time_unit = "ms"', 'time_unit = "min"') + '[signals.tilt]\ncolumn = "a"\n[[segments]]\nstart=0\nend=1\n',
     r"\[log\] time_unit = 'min'.*(s, ms, us, ns|'s', 'ms', 'us', 'ns')"),
    (BASE + '[signals.lean]\ncolumn = "a"\n[[segments]]\nstart=0\nend=1\n',
     r"\[signals.lean\] is not a stand signal; allowed: drive_angle, tilt, drive_rate, tilt_rate"),
    (BASE + '[signals.tilt]\ncolumn = "a"\nsign = "minus"\n[[segments]]\nstart=0\nend=1\n', r"\[signals.tilt\] sign = 'minus'"),
    (BASE + '[signals.tilt]\ncolumn = "a"\n[[segments]]\nstart=1\nend=0.5\n',
     r"\[segments\[0\]\] end = 0.5 s is not allowed: it must be > start = 1.0 s"),
    (BASE + '[signals.tilt]\ncolumn = "a"\n', r"give \[\[segments\]\] \(start, end\) or a \[release\] detector"),
    (BASE + '[signals.tilt]\ncolumn = "a"\n[release]\nsignal = "drive_angle"\n',
     r"\[release\] signal = 'drive_angle' is not allowed: it must be a mapped signal \(tilt\)"),
    (BASE.replace('experiment = "stand"', 'experiment = "orbit"') + '[signals.tilt]\ncolumn = "a"\n',
     r"\[log\] experiment = 'orbit'"),
])
def test_mapping_errors_name_field_value_and_allowed(tmp_path, body, match):
    with pytest.raises(sc.ParameterError, match=match):
        read_log(_mapping(tmp_path, body))


def test_a_missing_column_is_named_with_the_columns_there_are(tmp_path):
    body = BASE + '[signals.tilt]\ncolumn = "aa"\n[[segments]]\nstart=0\nend=1\n'
    with pytest.raises(sc.ParameterError, match=r"\[signals.tilt\] column = 'aa' is not a column of log.csv "
                                                 r"\(did you mean 'a'\?\); columns: t_ms, a, b"):
        read_log(_mapping(tmp_path, body))


def test_release_detector_on_a_synthetic_push_and_release():
    t = np.arange(0.0, 20.0, 0.01)
    y = np.zeros_like(t)
    push = (t >= 2.0) & (t < 3.0)
    y[push] = -0.8 * (t[push] - 2.0)  # pushed by hand to -0.8 rad ...
    free = t >= 3.0
    tau = t[free] - 3.0
    y[free] = -0.8 * np.exp(-tau / 1.0) * np.cos(2 * np.pi * tau)  # ... let go, a damped swing
    y[t > 9.0] = y[t <= 9.0][-1]
    det = ReleaseDetector("tilt", start="first_extremum", still_rate=0.05, still_time=0.4, min_amplitude=0.3)
    (seg,) = detect_releases(t, y, det)
    assert seg.start == pytest.approx(3.0, abs=0.03)
    assert 6.0 < seg.end < 9.5
    onset = detect_releases(t, y, ReleaseDetector("tilt", start="onset", still_time=0.4, min_amplitude=0.3))
    assert onset[0].start == pytest.approx(2.0, abs=0.03)


def test_roboball_stand_log_has_three_releases_and_the_ground_log_one_segment():
    stand = read_log(DATA / "stand.toml")
    starts = [s.start for s in stand.segments]
    assert len(starts) == 3 and [round(s) for s in starts] == [10, 18, 27]
    first = stand.window(stand.segments[0])[1]["tilt"]
    assert first[0] == pytest.approx(-1.223, abs=2e-3)  # where the hand let go, at the end of its hold at the top
    ground = read_log(DATA / "ground.toml")
    t, v = ground.window(ground.segments[0])
    assert v["tilt"][0] == pytest.approx(1.038, abs=0.01) and v["lean"][0] == pytest.approx(-0.40, abs=0.01)
    assert np.all(np.diff(ground.t) > 0)  # repeated time stamps dropped


def test_resample_is_linear_interpolation_on_a_uniform_grid():
    t = np.array([0.0, 0.1, 0.35, 0.4])
    grid, v = resample(t, {"a": 2 * t + 1}, 0.05)
    np.testing.assert_allclose(grid, np.arange(9) * 0.05)
    np.testing.assert_allclose(v["a"], 2 * grid + 1)
    with pytest.raises(sc.ParameterError, match="dt = 0.0 s is not allowed"):
        resample(t, {"a": t}, 0.0)
    assert load_log_mapping(DATA / "stand.toml").experiment == "stand"

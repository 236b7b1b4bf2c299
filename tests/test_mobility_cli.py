"""``spherectl mobility`` and the two analyses scripts (quick mode), end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from spherectl.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_mobility_command_writes_the_report(tmp_path, capsys):
    assert main(["mobility", "--preset", "prototype", "--out", str(tmp_path), "--quick"]) == 0
    data = json.loads((tmp_path / "mobility.json").read_text())
    assert data["limits"]["com_displacement"] == pytest.approx(0.08, rel=1e-12)
    assert round(data["limits"]["max_incline_deg"]) == 20
    assert [round(100 * data["thesis_reference"]["by_displacement_ratio"][k]["volume_fraction"])
            for k in ("1/3", "1/2", "2/3")] == [56, 34, 16]
    assert round(data["cmg"]["momentum_each"], -1) == 10.0 and data["cmg"]["energy_pair"] > 10000.0
    alone = data["pendulum_alone"]
    assert alone["at_0.98_max_step"]["outcome"] == "climbed" and alone["at_1.02_max_step"]["outcome"] == "no_climb"
    assert 0.95 < alone["simulated_over_closed_form"] <= 1.0
    climbs = {c["step_height"]: c for c in data["cmg_climbs"]}
    for h in (0.10, 0.13):
        assert climbs[h]["with_cmg"]["outcome"] == "climbed" and climbs[h]["without_cmg"]["outcome"] == "no_climb"
        assert climbs[h]["with_cmg"]["required_friction"] > climbs[h]["static_friction_bound"]
    for name in ("mobility_limits.png", "limit_geometry.png", "climb_100mm.png", "climb_130mm.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "climbed" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--gimbal-amplitude", "95"], "--gimbal-amplitude 95.0 must satisfy 0 < A < 90 degrees"),
        (["--sweep-time", "-1"], "--sweep-time -1.0 must be > 0 seconds"),
        (["--steps", "0.3"], "step_height = 0.3 m must satisfy 0 < step_height < shell_radius = 0.23 m"),
        (["--set", "pendulum_ofset=0.1"], "unknown parameter 'pendulum_ofset' (did you mean 'pendulum_offset'?)"),
    ],
)
def test_mobility_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    assert main(["mobility", "--preset", "prototype", "--out", str(tmp_path), "--quick", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "script, files",
    [
        ("mobility_limits.py", ["mobility_limits.json", "fig_2_16_volume.png", "fig_2_17.png", "fig_2_18.png"]),
        ("cmg_step_climb.py", ["cmg_step_climb.json", "step_130mm_timeseries.png", "hole_100mm_snapshots.png",
                               "climb_130mm.gif"]),
    ],
)
def test_analyses_scripts_run_in_quick_mode(script, files, tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "analyses" / script), "--out", str(tmp_path), "--quick"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in files:
        assert (tmp_path / name).stat().st_size > 500, name
    if script == "cmg_step_climb.py":
        data = json.loads((tmp_path / "cmg_step_climb.json").read_text())
        assert data["cmg"]["step_130mm"]["with_cmg"]["outcome"] == "climbed"
        assert data["pendulum_alone"]["1.02_max_step"]["outcome"] == "no_climb"
        assert (tmp_path / "climb_130mm.gif").read_bytes()[:6] == b"GIF89a"

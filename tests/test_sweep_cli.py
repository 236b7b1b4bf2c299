"""The ``spherectl sweep`` command."""

from __future__ import annotations

import json

import pytest

from spherectl.cli import main


def test_sweep_command_writes_results(tmp_path, capsys):
    assert main(["sweep", "--tilt", "locked", "--speeds", "0:2:21", "--set", "spin_damping=8",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["parameters"]["spin_damping"] == 8.0
    assert len(data["speeds"]) == 21 and data["onset_speeds"]
    for name in ("sweep.csv", "eigenvalues_vs_speed.png", "eigenvalue_loci.png"):
        assert (tmp_path / name).exists()
    assert "onset at" in capsys.readouterr().out


def test_sweep_command_map(tmp_path):
    assert main(["sweep", "--tilt", "servo", "--servo-kp", "20", "--servo-kd", "1", "--speeds", "0:1:11",
                 "--param", "pendulum_offset=0.06:0.14:3", "--param", "spin_damping=5:10:2", "--quiet",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["map"]["kind"] == "parameter_map"
    assert len(data["map"]["onset_speed"]) == 3 and len(data["map"]["onset_speed"][0]) == 2
    assert (tmp_path / "map.png").exists() and (tmp_path / "map.csv").exists()


@pytest.mark.parametrize("argv,message", [
    (["--tilt", "locked", "--speeds", "0:2"], "START:STOP:N"),
    (["--tilt", "locked", "--speeds", "2:0:5"], "greater than START"),
    (["--tilt", "locked", "--speeds", "0:2:x"], "N an integer"),
    (["--tilt", "locked", "--speeds", "0:2:1"], "at least 2"),
    (["--tilt", "servo", "--speeds", "0:2:5"], "needs both servo gains"),
    (["--tilt", "locked", "--speeds", "0:2:5", "--param", "pendulum_ofset=0.1:0.2:3"], "did you mean"),
    (["--tilt", "locked", "--speeds", "0:2:5", "--param", "pendulum_offset"], "AXIS=START:STOP:N"),
    (["--tilt", "locked", "--speeds", "0:2:5", "--param", "spin_damping=1:2:2", "--param",
      "spin_damping=1:3:2"], "must be different"),
    (["--tilt", "locked", "--speeds", "0:2:5", "--param", "spin_damping=1:2:2", "--param",
      "gravity=9:10:2", "--param", "shell_mass=1:2:2"], "one or two axes"),
    (["--tilt", "locked", "--speeds", "0:500:5"], "not possible"),
    (["--tilt", "locked", "--speeds", "0:2:5", "--set", "shell_inertia=0.2,0.15,0.25"], "Floquet"),
])
def test_sweep_command_errors(tmp_path, capsys, argv, message):
    assert main(["sweep", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1

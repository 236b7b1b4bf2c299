"""The ``spherectl sweep`` command: its onset speeds against the independent root of the growth
rate (``tests/onset_reference.py``), its files, its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import spherectl as sc
from spherectl.cli import main
from tests.onset_reference import first_onset, growth_rate


def test_sweep_command_writes_results(tmp_path, capsys):
    assert main(["sweep", "--tilt", "locked", "--speeds", "0:2:21", "--set", "spin_damping=8",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["parameters"]["spin_damping"] == 8.0
    assert len(data["speeds"]) == 21
    plant = sc.preset().replace(spin_damping=8.0)
    assert data["onset_speeds"][0] == pytest.approx(first_onset(plant, "locked", 0.3), abs=1e-6)
    assert data["onsets"][0]["direction"] == "loses stability"
    # the growth rates it writes are the linearisation's at each grid speed
    for k in (3, 10, 20):
        assert data["growth_rates"][k] == pytest.approx(growth_rate(plant, data["speeds"][k], "locked"), abs=1e-9)
    for name in ("sweep.csv", "eigenvalues_vs_speed.png", "eigenvalue_loci.png"):
        assert (tmp_path / name).exists()
    assert "onset at" in capsys.readouterr().out


def test_sweep_command_map(tmp_path):
    assert main(["sweep", "--tilt", "servo", "--servo-kp", "20", "--servo-kd", "1", "--speeds", "0:1:11",
                 "--param", "pendulum_offset=0.06:0.14:3", "--param", "spin_damping=5:10:2", "--quiet",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["map"]["kind"] == "parameter_map"
    onset = np.array(data["map"]["onset_speed"])
    assert onset.shape == (3, 2)
    assert [a["values"] for a in data["map"]["axes"]] == [pytest.approx([0.06, 0.1, 0.14]), pytest.approx([5.0, 10.0])]
    gains = {"servo_kp": 20.0, "servo_kd": 1.0}
    # the thesis design itself (offset 0.1 m, spin damping 10): the README's 0.1613 m/s
    assert onset[1, 1] == pytest.approx(0.1613, abs=5e-5)
    for i, j in ((0, 0), (1, 1), (2, 0)):
        plant = sc.preset().replace(pendulum_offset=[0.06, 0.1, 0.14][i], spin_damping=[5.0, 10.0][j])
        assert onset[i, j] == pytest.approx(first_onset(plant, "servo", 0.5, **gains), abs=1e-6), (i, j)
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

"""The spherectl command: the main job runs, and bad input ends in one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from spherectl.cli import main


def test_check_writes_results(tmp_path):
    assert main(["check", "--out", str(tmp_path), "--quiet"]) == 0
    data = json.loads((tmp_path / "checks.json").read_text())
    assert data["all_passed"] and data["parameters"]["pendulum_mass"] == 15.0
    assert {c["name"] for c in data["checks"]} == {"pendulum_period", "energy_conservation",
                                                   "small_oscillations", "errata_effects"}
    assert (tmp_path / "pendulum_period.png").stat().st_size > 1000


def test_params_preset_set_and_file(tmp_path, capsys):
    out = tmp_path / "robot.toml"
    assert main(["params", "--preset", "prototype", "--set", "pendulum_inertia=0.05,0.05,0.05",
                 "--out", str(out)]) == 0
    assert "pendulum_inertia   = [0.05, 0.05, 0.05]" in capsys.readouterr().out
    assert main(["params", "--params", str(out), "--set", "shell_mass=4"]) == 0
    text = capsys.readouterr().out
    assert "shell_mass         = 4.0" in text and "shell_radius       = 0.23" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["params", "--set", "pendulum_offset=0.3"], "pendulum_offset = 0.3 m puts the pendulum's centre of mass outside"),
        (["params", "--set", "pendulum_mas=3"], "unknown parameter 'pendulum_mas' (did you mean 'pendulum_mass'?)"),
        (["params", "--preset", "protoype"], "unknown preset 'protoype' (did you mean 'prototype'?)"),
        (["model", "--chart", "thesis", "--errata", "spin"], "errata entry 'spin' is unknown"),
        (["model", "--tilt", "lockd"], "tilt = 'lockd' is not a joint mode (did you mean 'locked'?)"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "spherectl.cli", "model", "--chart", "analysis", "--tilt", "locked"],
                          capture_output=True, text=True, check=True)
    assert "tilt_lock_angle" in proc.stdout and "pendulum_pitch" in proc.stdout

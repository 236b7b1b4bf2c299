"""The ``spherectl batch`` command."""

from __future__ import annotations

import json

import pytest

from spherectl.cli import main

STUDY = """\
name = "cli"
[space]
method = "grid"
[space.parameters]
pendulum_offset = { relative = 0.2, points = 3 }
spin_damping = { values = [5.0, 10.0] }
[task]
kind = "onset_speed"
tilt_mode = "passive"
speeds = { start = 0.0, stop = 1.0, num = 5 }
[figures]
keep = ["onset_speed", "onset_mode", "stable_over_range"]
"""


def test_batch_command_runs_and_resumes(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet",
                 "--set", "tilt_damping=0.2", "--criterion", "stable_over_range"]) == 0
    text = capsys.readouterr().out
    assert "study 'cli': 6 samples (grid) of task 'onset_speed'" in text
    assert "status: ok 6, failed 0, invalid 0" in text and "onset_speed: median" in text
    saved = json.loads((out / "study.json").read_text())
    assert saved["base"]["tilt_damping"] == 0.2
    lines = (out / "records.jsonl").read_text().splitlines()
    assert len(lines) == 6 and set(json.loads(lines[0])["figures"]) == {"onset_speed", "onset_mode", "stable_over_range"}
    assert (out / "failure_region.png").exists() and (out / "summary.json").exists()
    # again: nothing to run, the six records are resumed
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet", "--no-plots",
                 "--set", "tilt_damping=0.2"]) == 0
    assert "ran 0 samples" in capsys.readouterr().out
    # a different robot is a different study: refused, with exit status 2 and one line
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds another study" in err[0]


@pytest.mark.parametrize("text, args, message", [
    (STUDY.replace("method = \"grid\"", "method = \"grd\""), [], "did you mean 'grid'"),
    (STUDY.replace("spin_damping = {", "spin_dampng = {"), [], "did you mean 'spin_damping'"),
    (STUDY, ["--backend", "processes", "--scheduler", "tcp://127.0.0.1:1"], "needs --backend dask"),
    (STUDY, ["--backend", "inprocess", "--workers", "2"], "runs one sample at a time"),
    (STUDY, ["--workers", "0"], "--workers 0 must be at least 1"),
    (STUDY, ["--set", "pendulum_mas=3"], "did you mean 'pendulum_mass'"),
])
def test_batch_command_bad_input(tmp_path, capsys, text, args, message):
    study = tmp_path / "study.toml"
    study.write_text(text)
    assert main(["batch", str(study), "--out", str(tmp_path / "out"), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spherectl batch: error:") and message in err[0]


def test_example_study_file_loads():
    from pathlib import Path

    import spherectl as sc

    study = sc.load_study(Path(__file__).resolve().parent.parent / "analyses" / "studies" / "onset_robustness.toml")
    assert study.n_samples == 2000 and study.axes[0] == "pendulum_mass" and study.keep[0] == "onset_speed"

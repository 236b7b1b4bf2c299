"""The ``spherectl design lqr`` command."""

from __future__ import annotations

import json

import numpy as np

from spherectl.cli import main


def test_design_lqr_writes_design_and_verification(tmp_path, capsys):
    status = main(["design", "lqr", "controllers/lqr_cruise.toml", "--out", str(tmp_path),
                   "--scenarios", "cruise_lean"])
    assert status == 0
    design = json.loads((tmp_path / "design.json").read_text())
    assert design["grid"][0]["speed"] == 0.0 and design["grid"][-1]["speed"] == 6.0
    assert np.array(design["grid"][3]["K_discrete"]).shape == (2, 10)
    verification = json.loads((tmp_path / "verification.json").read_text())
    assert [s["name"] for s in verification["scenarios"]] == ["cruise_lean"]
    assert verification["all_passed"] is True
    assert (tmp_path / "eigenvalues_vs_speed.png").exists()
    assert "stable at every grid speed" in capsys.readouterr().out


def test_design_lqr_bad_input_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(open("controllers/lqr_cruise.toml").read().replace("drive_torque_limit = 10.0",
                                                                       "drive_torque_limit = -1.0"))
    assert main(["design", "lqr", str(bad), "--out", str(tmp_path), "--no-verify"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "drive_torque_limit = -1.0 N m is not allowed" in err[0]
    assert main(["design", "lqr", "controllers/lqr_cruise.toml", "--out", str(tmp_path), "--scenarios", "cruse"]) == 2

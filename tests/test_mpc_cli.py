"""Test of ``spherectl design mpc``: files written, limits honoured, solve-time statistics."""

from __future__ import annotations

import json

import pytest

import spherectl as sc
from spherectl.cli import main


def test_design_mpc_command(tmp_path):
    src = open("controllers/mpc_cruise.toml").read()
    src = src.replace('lqr_file = "lqr_cruise.toml"', 'lqr_file = "' + str((__import__("pathlib").Path(
        "controllers/lqr_cruise.toml")).resolve()) + '"')
    design = tmp_path / "mpc.toml"
    design.write_text(src)
    out = tmp_path / "out"
    status = main(["design", "mpc", str(design), "--out", str(out), "--scenarios", "--limit-scenarios",
                   "tilt_limit_turn"])
    ver = json.loads((out / "verification.json").read_text())
    des = json.loads((out / "design.json").read_text())
    assert des["format"] == "spherectl.mpc_design" and des["config"]["horizon"] == 30
    turn = ver["limit_scenarios"]["tilt_limit_turn"]
    assert turn["mpc"]["hard_limits_honoured"] and not turn["lqr"]["hard_limits_honoured"]
    assert turn["lqr"]["violations"]["tilt_deg"] > 0.5
    st = turn["mpc"]["solve_time"]
    assert st["steps"] == 400 and st["median_s"] <= st["p95_s"] <= st["max_s"]
    assert 0.0 <= st["share_over_sample_period"] <= 1.0
    assert (out / "limits_tilt_limit_turn.png").exists() and (out / "solve_times.png").exists()
    assert status == 0


def test_design_mpc_bad_scenario(tmp_path, capsys):
    status = main(["design", "mpc", "controllers/mpc_cruise.toml", "--out", str(tmp_path), "--scenarios",
                   "--limit-scenarios", "tilt_turn"])
    assert status == 2
    assert "limit scenario 'tilt_turn' is not one of" in capsys.readouterr().err
    with pytest.raises(sc.ParameterError, match="limit scenario 'tilt_turn' is not one of"):
        sc.MpcConfig("x", "linear", sc.load_mpc_config("controllers/mpc_cruise.toml").lqr_file, 50.0, 10,
                     sc.MpcLimits(10.0, 10.0), limit_scenarios=("tilt_turn",))

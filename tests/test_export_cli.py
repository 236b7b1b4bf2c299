"""The ``spherectl export c`` command: both designs (by path and by built-in name), --build, bad input."""

from __future__ import annotations

import json

import pytest

import spherectl as sc
from spherectl.cli import main
from spherectl.export.ccode import c_number
from spherectl.control import load_schedule

from .export_helpers import needs_toolchain


@needs_toolchain
def test_export_c_lqr_by_path_and_build(tmp_path, capsys):
    out = tmp_path / "lqr"
    assert main(["export", "c", "controllers/lqr_cruise.toml", "--out", str(out), "--build"]) == 0
    text = capsys.readouterr().out
    assert "exported lqr_cruise (gain-scheduled LQR, 200 Hz)" in text and "-Werror" in text
    assert (out / "build" / "liblqr_cruise.a").is_file()
    header = (out / "include" / "lqr_cruise.h").read_text()
    for api in ("void lqr_cruise_init(", "void lqr_cruise_reset(", "int lqr_cruise_step(", "NEGATIVE swings the pendulum"):
        assert api in header
    assert load_schedule(out / "design.json").K_discrete.shape == (15, 2, 10)


def test_export_c_mpc_by_builtin_name_with_a_parameter_change(tmp_path, capsys):
    out = tmp_path / "mpc"
    assert main(["export", "c", "mpc_cruise", "--set", "pendulum_mass=12", "--out", str(out), "--prefix", "mpc12"]) == 0
    assert "linear MPC, horizon 30, constraint tail 30, 50 Hz" in capsys.readouterr().out
    manifest = json.loads((out / "export.json").read_text())
    assert manifest["prefix"] == "mpc12" and (out / "include" / "mpc12.h").is_file()
    design = json.loads((out / "design.json").read_text())
    assert design["params"]["pendulum_mass"] == 12.0
    # the tables are the changed robot's: its operating pitch at 3 m/s, not the 15 kg robot's
    table = design["lqr_schedule"]["table"]
    i = table["speeds"].index(3.0)
    pitch = table["pendulum_pitch"][i]
    assert c_number(pitch) in (out / "src" / "mpc12_data.c").read_text()
    assert pitch == pytest.approx(sc.straight_rolling(sc.preset().replace(pendulum_mass=12.0), 3.0).pendulum_pitch,
                                  rel=1e-12)
    assert abs(pitch - sc.straight_rolling(sc.preset(), 3.0).pendulum_pitch) > 1e-3


def test_export_c_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["export", "c", "nmpc_track", "--out", str(tmp_path / "n")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "kind = 'nonlinear' cannot be exported" in err[0]
    assert main(["export", "c", "lqr_cruise", "--out", str(tmp_path / "x"), "--prefix", "2fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "prefix = '2fast' is not allowed" in err[0]
    assert main(["export", "c", "lqr_cruse", "--out", str(tmp_path / "y")]) == 2
    assert "neither a file nor a built-in" in capsys.readouterr().err

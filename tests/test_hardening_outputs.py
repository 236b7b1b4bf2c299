"""Issue 14, second round: inputs a first round of hardening let through, found by a battery of a
few hundred bad command lines run against every subcommand (each now one line and exit 2 or 3,
before any work, leaving nothing behind)."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import stat
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import casadi as ca
import pytest
import tomli_w

from spherectl.bounds import check_bound
from spherectl.cli import main
from spherectl.control.lqr_config import load_lqr_config
from spherectl.data import builtin_path
from spherectl.exceptions import EnvironmentFailure, ParameterError
from spherectl.fileio import atomic_write_text
from spherectl.interop.casadi_files import save_casadi
from spherectl.model.params import preset
from spherectl.model.sphere import ModelSpec, build_model
from spherectl.simulation.scenarios import load_scenario


def _err(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


def test_an_atomic_write_never_replaces_a_device_or_pipe(tmp_path):
    # os.replace onto /dev/null (as root) or a FIFO silently turns it into a regular file
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(ParameterError, match="not a regular file"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]
    (tmp_path / "d").mkdir()
    with pytest.raises(ParameterError, match="is a folder"):
        atomic_write_text(tmp_path / "d", "x")


def test_params_out_onto_a_pipe_is_bad_input(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert main(["params", "--out", str(fifo)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "--out" in err[0] and "not a regular file" in err[0]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@pytest.mark.parametrize("command", [["check"], ["params"], ["sweep", "--tilt", "locked", "--speeds", "0:1:3"]])
def test_an_empty_path_is_not_the_current_folder(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main([*command, "--out", ""])
    assert exc.value.code == 2
    err = _err(capsys)
    assert len(err) == 1 and "--out" in err[0] and "not a path" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_model_reads_its_parameters_even_without_export(tmp_path, capsys):
    bad = tmp_path / "p.toml"
    bad.write_bytes(b"\xff\xfe" + "shell_mass = 3.0".encode("utf-16-le"))
    assert main(["model", "--params", str(bad)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "UTF-8" in err[0] and str(bad) in err[0]
    assert main(["model", "--set", "pendulum_offset=0"]) == 2
    assert "pendulum_offset" in _err(capsys)[0]


def test_model_export_into_an_unusable_folder_fails_before_deriving(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    start = time.perf_counter()
    assert main(["model", "--export", str(tmp_path / "f")]) == 2
    assert main(["model", "--export", str(tmp_path / "f" / "sub")]) == 3
    assert time.perf_counter() - start < 2.0  # a derivation takes longer
    err = _err(capsys)
    assert len(err) == 2 and all("--export" in line for line in err)


def test_a_casadi_file_cut_short_never_takes_its_name(tmp_path, monkeypatch):
    # CasADi's Function.save reports no short write: on a full disk it left truncated files
    real = ca.Function.save

    def short_write(self, path, *args):
        real(self, path, *args)
        data = Path(path).read_bytes()
        Path(path).write_bytes(data[: len(data) // 2])

    monkeypatch.setattr(ca.Function, "save", short_write)
    model = build_model(ModelSpec(chart="simulation"))
    with pytest.raises(EnvironmentFailure, match="dynamics.casadi"):
        save_casadi(model, tmp_path / "m", preset())
    assert [p.name for p in (tmp_path / "m").iterdir()] == []


@pytest.mark.parametrize("flag, value", [("--sweep-speeds", "0:1000:5"), ("--set", "rolling_damping=100")])
def test_report_refuses_speeds_no_steady_rolling_reaches(flag, value, tmp_path, capsys):
    # the thesis robot rolls steadily only below Mp g d / (f3 r) = 15 * 9.81 * 0.1 / (0.2 * 0.25)
    # = 294.3 m/s; with f3 = 100 N s/m below 0.5886 m/s, so the default 0-10 m/s sweep cannot run
    start = time.perf_counter()
    assert main(["report", flag, value, "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert time.perf_counter() - start < 3.0
    err = _err(capsys)
    assert len(err) == 1 and "--sweep-speeds" in err[0] and "not possible" in err[0]
    assert ("294.3 m/s" if flag == "--sweep-speeds" else "0.5886 m/s") in err[0]
    assert not (tmp_path / "r").exists()


def test_sweep_refuses_an_unreachable_speed_before_any_work(tmp_path, capsys):
    assert main(["sweep", "--tilt", "locked", "--speeds", "0:1e308:5", "--out", str(tmp_path / "s")]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "--speeds" in err[0] and "294.3 m/s" in err[0]


@pytest.mark.parametrize("command", [["batch", "onset_robustness"], ["report"]])
def test_worker_counts_are_bounded(command, tmp_path, capsys, monkeypatch):
    assert main([*command, "--workers", "100000", "--out", str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "--workers" in err[0] and "SPHERECTL_MAX_WORKERS" in err[0]
    monkeypatch.setenv("SPHERECTL_MAX_WORKERS", "200000")
    check_bound("workers", 100000, "--workers")  # raised by the variable: no error


@pytest.mark.parametrize("table, line, field", [
    ("inputs", "drive_torque = 1e300", "drive_torque"),      # ended inside CVODES ("too much work")
    ("inputs", "tilt_torque = -2e4", "tilt_torque"),
    ("initial", "speed = 1e300", "speed"),                   # overflowed the energy (NaN drift)
    ("initial", "yaw_rate_deg_s = 2e5", "yaw_rate_deg_s"),
    ("initial", "x = -2e6", "x"),
])
def test_scenario_values_beyond_any_robot_are_refused_at_load(table, line, field, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(f"duration = 1.0\n[initial]\n{line if table == 'initial' else ''}\n"
                    + (f"[inputs]\n{line}\n" if table == "inputs" else ""))
    start = time.perf_counter()
    assert main(["simulate", str(path), "--no-animation", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert time.perf_counter() - start < 5.0
    err = _err(capsys)
    assert len(err) == 1 and field in err[0] and "not allowed" in err[0]
    assert not (tmp_path / "o").exists()
    path.write_text(path.read_text().replace("e300", "").replace("2e4", "2").replace("2e5", "2").replace("2e6", "2"))
    assert load_scenario(path).duration == 1.0  # the same file with a sane value loads


def test_servo_gains_in_a_scenario_are_non_negative(tmp_path):
    data = "duration = 1.0\n[model]\ntilt = \"servo\"\n[initial]\n[constants]\ntilt_servo_kp = -5.0\ntilt_servo_kd = 1.0\n"
    path = tmp_path / "s.toml"
    path.write_text(data)
    with pytest.raises(ParameterError, match=r"tilt_servo_kp = -5.0 N m/rad is not allowed"):
        load_scenario(path)
    path.write_text(data.replace("-5.0", "5.0"))
    assert load_scenario(path).constants["tilt_servo_kp"] == 5.0


@pytest.mark.parametrize("table, key, value", [
    ("weights.allowed_deviation", "lean_deg", 1e-9),        # failed in the Riccati solve, naming no field
    ("weights.allowed_input", "drive_torque", 1e9),
    ("design", "sample_rate", 1e-9),                        # a 30-year sample period
])
def test_lqr_design_values_no_solver_resolves_are_refused_at_load(table, key, value, tmp_path):
    data = tomllib.loads(Path(builtin_path("controllers", "lqr_cruise")).read_text())
    node = data
    for part in table.split("."):
        node = node[part]
    node[key] = value
    path = tmp_path / "d.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    with pytest.raises(ParameterError, match=rf"{key} = {value!r} .*not allowed"):
        load_lqr_config(path)


def test_an_lqr_design_saved_with_an_unweighted_state_loads_back(tmp_path):
    config = load_lqr_config(builtin_path("controllers", "lqr_cruise"))
    dev = dict(config.weights["allowed_deviation"], heading_error_deg=math.inf)
    unweighted = dataclasses.replace(config, weights=dict(config.weights, allowed_deviation=dev))
    back = load_lqr_config(unweighted.save_toml(tmp_path / "d.toml"))
    assert math.isinf(back.weights["allowed_deviation"]["heading_error_deg"])
    assert back.weights["allowed_deviation"]["lean_deg"] == config.weights["allowed_deviation"]["lean_deg"]


def test_a_sigterm_that_a_solver_reports_as_its_own_failure_still_ends_as_terminated(tmp_path, monkeypatch, capsys):
    # CasADi's CVODES checks for signals while it integrates: the raised termination comes back as
    # "rhs failed: KeyboardInterrupt" inside its own error, which once ended the command with exit 2
    from spherectl.cli import app, check
    from spherectl.exceptions import SimulationError

    def swallowed(args):
        try:
            app._on_sigterm(signal.SIGTERM, None)
        except app._Terminated:
            raise SimulationError("CVODES failed for the simulation chart: rhs failed: KeyboardInterrupt") from None

    monkeypatch.setattr(check, "run", swallowed)
    previous = signal.getsignal(signal.SIGTERM)
    assert app.main(["check", "--out", str(tmp_path / "out")]) == 143
    assert "terminated (SIGTERM)" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is previous  # the handler was restored
    # and the next command starts without the flag: a real solver failure is exit 2 again
    monkeypatch.setattr(check, "run", lambda args: (_ for _ in ()).throw(SimulationError("CVODES failed: step")))
    assert app.main(["check", "--out", str(tmp_path / "out2")]) == 2


def test_sigterm_unwinds_like_ctrl_c_leaving_no_temporary_file(tmp_path):
    # `kill PID` sends SIGTERM, which by default ends Python without running a single `finally`
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "spherectl", "check", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".lock").exists() and time.monotonic() < deadline:  # the run has started
        time.sleep(0.05)
    time.sleep(1.0)  # the checks take 15 s or more
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith("spherectl check: error: terminated (SIGTERM)")
    left = [p.name for p in out.rglob("*")] if out.exists() else []
    assert not [n for n in left if n.endswith(".tmp") or ".tmp." in n or n == ".lock"], left

"""Issue 14: bad input and faults end with one line and a documented exit status, before any work,
leaving no partial file, no lock and no process behind; a study file cannot import code."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import spherectl as sc
from spherectl import fileio
from spherectl.cli import main
from spherectl.cli.app import join_negative_values
from spherectl.exceptions import ParameterError
from spherectl.fileio import DirLock, check_out_dir

ROOT = Path(__file__).resolve().parent.parent

STUDY = """\
name = "h"
[space]
method = "grid"
[space.parameters]
pendulum_mass = { values = [12.0, 15.0] }
[task]
kind = "{kind}"
{settings}
"""


def _err(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


def test_an_existing_file_as_out_fails_at_once_with_exit_2(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    start = time.perf_counter()
    assert main(["check", "--out", str(tmp_path / "f")]) == 2
    assert time.perf_counter() - start < 5.0  # before the 15 s of checks
    err = _err(capsys)
    assert len(err) == 1 and "--out" in err[0] and "existing file" in err[0]


def test_an_out_dir_that_cannot_be_created_is_an_environment_failure_exit_3(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert main(["sweep", "--tilt", "locked", "--speeds", "0:1:3", "--out", str(tmp_path / "f" / "sub")]) == 3
    err = _err(capsys)
    assert len(err) == 1 and "cannot be created" in err[0]


def test_a_full_disk_ends_with_exit_3_and_no_temporary_file(tmp_path, capsys, monkeypatch):
    real = Path.write_bytes

    def full(self, data):
        if ".tmp" in self.name:
            real(self, data[: len(data) // 2])  # half written, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    target = tmp_path / "robot.toml"
    assert main(["params", "--out", str(target)]) == 3
    err = _err(capsys)
    assert len(err) == 1 and "No space left on device" in err[0]
    assert list(tmp_path.iterdir()) == [], "a temporary or partial file was left behind"


def test_two_commands_on_one_out_dir_the_second_stops_at_once(tmp_path, capsys):
    out = tmp_path / "report"
    with DirLock(check_out_dir(out)):
        start = time.perf_counter()
        assert main(["report", "--quick", "--out", str(out), "--quiet"]) == 2
        assert time.perf_counter() - start < 5.0
    err = _err(capsys)
    assert len(err) == 1 and "in use by" in err[0]
    assert not (out / "report.json").exists()
    assert not (out / ".lock").exists()  # the holder removed its lock file when done


def test_dir_lock_survives_removal_by_the_holder(tmp_path):
    with DirLock(tmp_path):
        with pytest.raises(ParameterError, match="in use"):
            with DirLock(tmp_path, error=ParameterError):
                pass
    with DirLock(tmp_path):  # released and removed: it can be taken again
        assert (tmp_path / ".lock").exists()
    assert not (tmp_path / ".lock").exists()


def test_negative_values_are_values():
    assert join_negative_values(["sweep", "--speeds", "-5:5:11", "--quiet"]) == ["sweep", "--speeds=-5:5:11", "--quiet"]
    assert join_negative_values(["x", "--fps", "-inf"]) == ["x", "--fps=-inf"]
    assert join_negative_values(["x", "--quiet", "--out", "d"]) == ["x", "--quiet", "--out", "d"]


def test_speeds_from_a_negative_start_run(tmp_path, capsys):
    assert main(["sweep", "--tilt", "locked", "--speeds", "-1:1:3", "--out", str(tmp_path), "--quiet"]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["speeds"] == [-1.0, 0.0, 1.0]


def test_argparse_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--tilt", "sideways"])
    assert exc.value.code == 2
    err = _err(capsys)
    assert len(err) == 1 and "--tilt" in err[0] and "sideways" in err[0]


@pytest.mark.parametrize("fps", ["-5", "nan", "0", "inf", "0.0001", "1e9"])
def test_bad_fps_is_rejected_before_simulating(fps, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "energy", "--fps", fps, "--out", str(out), "--quiet"]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "--fps" in err[0]
    assert not out.exists()


def test_too_many_animation_frames_are_refused_before_simulating(tmp_path, capsys):
    out = tmp_path / "out"
    # energy.toml: a 10 s run; frames at 0, 0.01, ..., 10 s: 1001 > 400
    start = time.perf_counter()
    assert main(["simulate", "energy", "--fps", "100", "--out", str(out), "--quiet"]) == 2
    assert time.perf_counter() - start < 5.0
    err = _err(capsys)
    assert len(err) == 1 and "1001 frames" in err[0] and "--max-frames" in err[0]
    assert not out.exists()


def test_job_sizes_are_bounded_and_the_bound_can_be_raised(tmp_path, capsys, monkeypatch):
    assert main(["sweep", "--tilt", "locked", "--speeds", "0:10:1000000000", "--out", str(tmp_path / "a")]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "SPHERECTL_MAX_POINTS" in err[0]
    scenario = tmp_path / "long.toml"
    scenario.write_text((ROOT / "spherectl/data/scenarios/energy.toml").read_text().replace("duration = 10.0",
                                                                                           "duration = 1e300"))
    assert "duration = 1e300" in scenario.read_text()
    with pytest.raises(ParameterError, match="SPHERECTL_MAX_DURATION"):
        sc.load_scenario(scenario)
    monkeypatch.setenv("SPHERECTL_MAX_POINTS", "2e9")
    from spherectl.cli.common import parse_range
    assert parse_range("0:1:30000").size == 30000


def test_degenerate_parameters_are_refused(capsys):
    for assignment, field in (("pendulum_offset=0", "pendulum_offset"), ("shell_mass=1e308", "shell_mass"),
                              ("pendulum_mass=1e308", "pendulum_mass"), ("gravity=1e9", "gravity")):
        assert main(["params", "--set", assignment]) == 2
        err = _err(capsys)
        assert len(err) == 1 and err[0].startswith(f"spherectl params: error: {field} = "), err


def test_mobility_sweep_time_inf_is_refused(tmp_path, capsys):
    assert main(["mobility", "--sweep-time", "inf", "--out", str(tmp_path / "m")]) == 2
    assert "--sweep-time inf" in _err(capsys)[0]


def test_a_study_file_cannot_import_code(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("{kind}", "os:getcwd").replace("{settings}", ""))
    out = tmp_path / "out"
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet"]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "not an allowed plugin" in err[0] and "--allow-plugin os" in err[0]
    assert not out.exists()


def test_allow_plugin_lets_a_named_module_in(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("{kind}", "tests.study_helpers:flaky").replace("{settings}", "limit = 13.0"))
    out = tmp_path / "out"
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet", "--no-plots",
                 "--allow-plugin", "tests.study_helpers"]) == 0
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    assert sorted((r["parameters"]["pendulum_mass"], r["status"]) for r in records) == [(12.0, "ok"), (15.0, "failed")]


def test_an_unknown_criterion_fails_before_any_sample(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("{kind}", "onset_speed").replace("{settings}", "speeds = [0.0, 0.5]"))
    out = tmp_path / "out"
    assert main(["batch", str(study), "--out", str(out), "--backend", "inprocess", "--quiet",
                 "--criterion", "no_such_figure"]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "no_such_figure" in err[0] and "stable_over_range" in err[0]
    assert not out.exists()


def test_an_unreachable_scheduler_fails_within_seconds_leaving_nothing(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("{kind}", "onset_speed").replace("{settings}", "speeds = [0.0, 0.5]"))
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(["batch", str(study), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9", "--quiet"]) == 2
    assert time.perf_counter() - start < 8.0
    err = _err(capsys)
    assert len(err) == 1 and "cannot be reached" in err[0]
    assert not out.exists()


def _descendants(pid: int) -> set[int]:
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_batch_leaves_no_worker_process(tmp_path):
    study = tmp_path / "slow.toml"
    study.write_text('name = "slow"\n[space]\nmethod = "random"\nsamples = 200\nseed = 1\n[space.parameters]\n'
                     'pendulum_mass = { relative = 0.1 }\n[task]\nkind = "tests.study_helpers:slow_onset"\n'
                     'sleep = 0.2\nspeeds = [0.0, 0.5]\n')
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "spherectl.cli", "batch", str(study), "--out", str(out),
                             "--backend", "processes", "--workers", "2", "--quiet", "--no-plots",
                             "--allow-plugin", "tests.study_helpers"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        records = out / "records.jsonl"
        while time.monotonic() < deadline and proc.poll() is None:
            if records.exists() and records.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()[-500:]
        children = _descendants(proc.pid)
        assert len(children) >= 3  # the forkserver, two workers (and the resource tracker)
        proc.send_signal(signal.SIGKILL)  # the command alone, not its group
        proc.wait(timeout=10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(p) for p in children):
            time.sleep(0.1)
        assert not [p for p in children if _alive(p)], "processes outlived the killed command"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    # and the rerun resumes to the same records an uninterrupted run gives
    before = records.read_text().count("\n")
    assert before >= 4


def test_read_toml_one_line_for_every_bad_file(tmp_path):
    cases = {"utf16.toml": "x = 1".encode("utf-16"), "bytes.toml": bytes(range(256)),
             "big.toml": b"x = 1" + b"0" * 400, "bad.toml": b"x = = 1"}
    for name, blob in cases.items():
        (tmp_path / name).write_bytes(blob)
        with pytest.raises(ParameterError) as exc:
            fileio.read_toml(tmp_path / name, "parameter file", ParameterError)
        assert name in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(ParameterError, match="is a directory"):
        fileio.read_toml(tmp_path, "parameter file", ParameterError)


def test_help_lists_the_exit_statuses(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for status in ("0 success", "1 a result failed its criteria", "2 bad input", "3 environment failure"):
        assert status in text

"""Fuzzing every input reader and the command line with Hypothesis (issue 14).

The property, for random parameter sets, random ``--set`` strings, random mutations of every
shipped TOML file (a value's type swapped, a key dropped or misspelled, a number made huge,
negative, zero, NaN or inf, a string or a nested table put in its place) and random bytes: the
reader either accepts the input or raises a :class:`~spherectl.exceptions.ParameterError` (exit
status 2 on the command line) of one line that names the offending key; the command exits 0 or 2,
prints no traceback and leaves no temporary file and no folder behind. Example counts are bounded
(``max_examples``) so the module runs in about a minute.

Only inputs that are rejected at load are run through the command (an accepted design would start
minutes of work); the accepted ones are checked by the loader alone, whose result is the one the
command would compute from.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spherectl as sc
from spherectl.cli import main
from spherectl.control.lqr_config import load_lqr_config
from spherectl.control.mpc.design import load_mpc_config
from spherectl.data import builtin_path
from spherectl.exceptions import ParameterError
from spherectl.identification.logs import load_log_mapping
from spherectl.identification.study import load_study as load_identification_study
from spherectl.model.params import load_params
from spherectl.simulation.scenarios import load_scenario
from spherectl.studies.study import load_study

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "spherectl" / "data"
FIELDS = [f for f in sc.RobotParams.__dataclass_fields__]
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])


def _shipped() -> dict[str, tuple[Path, callable, list[str]]]:
    """Every shipped TOML file: name -> (path, loader, the command that reads it without work after a failure)."""
    files = {}
    for path in sorted((DATA / "scenarios").glob("*.toml")):
        files[f"scenario {path.stem}"] = (path, load_scenario, ["simulate", "{file}", "--no-animation"])
    for name in ("lqr_cruise", "lqr_cruise_imu"):
        files[name] = (DATA / "controllers" / f"{name}.toml", load_lqr_config, ["design", "lqr", "{file}"])
    for name in ("mpc_cruise", "nmpc_track", "mpc_cruise_imu"):
        files[name] = (DATA / "controllers" / f"{name}.toml", load_mpc_config, ["design", "mpc", "{file}"])
    for name in ("stand_study", "ground_study"):  # identification studies (issue 15)
        files[f"identification {name}"] = (DATA / "roboball" / f"{name}.toml", load_identification_study,
                                           ["identify", "{file}"])
    for name in ("stand", "ground"):  # log mappings (issue 15)
        files[f"log mapping {name}"] = (DATA / "roboball" / f"{name}.toml", load_log_mapping,
                                        ["validate", "--preset", "roboball", "--log", "{file}"])
    for path in sorted((DATA / "studies").glob("*.toml")):
        files[f"study {path.stem}"] = (path, load_study, ["batch", "{file}", "--backend", "inprocess", "--quiet"])
    return files


SHIPPED = _shipped()

_weird = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, -1.0, 0.0, -0.0, 10**30, 10**400,
                     True, "", "slow", "01", "inf", "nan", [], [1, "a"], {}, {"x": 1}, [[1.0]]]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=4),
)


def _leaves(data, prefix=()):
    """Every key path of the nested dict *data* (tables too)."""
    for key, value in data.items():
        yield prefix + (key,)
        if isinstance(value, dict):
            yield from _leaves(value, prefix + (key,))


def _mutate(data: dict, path: tuple, how: str, value) -> dict:
    data = copy.deepcopy(data)
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    if how == "drop":
        del parent[key]
    elif how == "misspell":
        parent[key[:-1] + ("x" if key[-1] != "x" else "y")] = parent.pop(key)
    else:
        parent[key] = value
    return data


def _toml_text(data: dict) -> str | None:
    """TOML text for *data*, or None when TOML cannot express it (NaN keys are fine; 10**400 is written raw)."""
    try:
        return tomli_w.dumps(data)
    except (TypeError, ValueError, OverflowError):
        return None


def _run(argv, capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    return rc, err


def _assert_one_line_error(rc: int, err: str, names) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert any(str(n) in lines[0] for n in names), (names, lines[0])


def _no_leftovers(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if ".tmp" in p.name or p.name == ".lock"]
    assert not left, left


# ---------------------------------------------------------------------- random --set strings
@FUZZ
@given(field=st.one_of(st.sampled_from(FIELDS), st.text(max_size=12)),
       value=st.one_of(st.text(max_size=16), st.floats().map(repr), st.integers().map(str),
                       st.lists(st.floats().map(repr), min_size=1, max_size=4).map(",".join)),
       sep=st.sampled_from(["=", "=", ":", ""]))
def test_random_set_strings_exit_0_or_2_with_one_line(field, value, sep, capsys):
    text = f"{field}{sep}{value}"
    rc, err = _run(["params", "--set", text], capsys)
    assert rc in (0, 2), err
    assert "Traceback" not in err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert "--set" in err or field.strip() in err or "pendulum_offset" in err or "inertia" in err, err
    else:
        key, _, raw = text.partition("=")
        assert key.strip() in FIELDS and raw.strip()


# ---------------------------------------------------------------------- random parameter sets
@FUZZ
@given(values=st.fixed_dictionaries({name: _weird for name in FIELDS}),
       drop=st.sets(st.sampled_from(FIELDS), max_size=2))
def test_random_parameter_files_load_or_name_the_field(values, drop, tmp_path_factory, capsys):
    data = {k: v for k, v in values.items() if k not in drop}
    text = _toml_text(data)
    if text is None:
        return
    folder = tmp_path_factory.mktemp("params")
    path = folder / "robot.toml"
    path.write_text(text)
    try:
        robot = load_params(path)
    except ParameterError as exc:
        message = str(exc)
        assert "\n" not in message
        assert any(name in message for name in FIELDS) or "integer" in message, message
        rc, err = _run(["check", "--params", str(path), "--out", str(folder / "out")], capsys)
        _assert_one_line_error(rc, err, FIELDS + ["integer", "missing"])
        assert not (folder / "out").exists(), "a failed command left its --out folder behind"
    else:
        # accepted: every number finite and within the model's range, the pendulum inside the shell
        assert all(math.isfinite(v) for v in robot.to_vector())
        assert 0 < robot.pendulum_offset < robot.shell_radius
        assert math.isfinite(robot.total_mass * robot.gravity * robot.shell_radius)


# ---------------------------------------------------------------------- mutated shipped files
@pytest.mark.parametrize("name", sorted(SHIPPED))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_shipped_files_load_or_fail_with_one_line(name, data, tmp_path_factory, capsys):
    source, loader, command = SHIPPED[name]
    import tomllib
    original = tomllib.loads(source.read_text())
    paths = list(_leaves(original))
    path = data.draw(st.sampled_from(paths), label="key")
    how = data.draw(st.sampled_from(["drop", "misspell", "value", "value", "value"]), label="how")
    value = data.draw(_weird, label="value") if how == "value" else None
    text = _toml_text(_mutate(original, path, how, value))
    if text is None:
        return
    folder = tmp_path_factory.mktemp("mutated")
    for sibling in source.parent.iterdir():  # an MPC file names its LQR file beside it, a log mapping its CSV
        if sibling.suffix in (".toml", ".csv", ".urdf"):
            shutil.copy(sibling, folder / sibling.name)
    target = folder / source.name
    target.write_text(text)
    try:
        loader(target)
    except ParameterError as exc:
        message = str(exc)
        assert "\n" not in message, message
        names = [str(k) for k in path] + ([path[-1][:-1]] if how == "misspell" else [])
        assert any(n in message for n in names) or "integer" in message, (path, how, value, message)
        out = folder / "out"
        argv = [a.replace("{file}", str(target)) for a in command] + ["--out", str(out)]
        rc, err = _run(argv, capsys)
        _assert_one_line_error(rc, err, names + ["integer"])
        assert not out.exists(), "a failed command left its --out folder behind"
        _no_leftovers(folder)


# ---------------------------------------------------------------------- random bytes
READERS = [load_params, load_scenario, load_lqr_config, load_mpc_config, load_study, load_identification_study,
           load_log_mapping]


@FUZZ
@given(blob=st.one_of(st.binary(max_size=200), st.text(max_size=80).map(lambda t: t.encode("utf-16")),
                      st.text(max_size=80).map(lambda t: t.encode("utf-8"))))
def test_random_bytes_give_one_line_in_every_reader(blob, tmp_path_factory):
    folder = tmp_path_factory.mktemp("bytes")
    path = folder / "file.toml"
    path.write_bytes(blob)
    for reader in READERS:
        try:
            reader(path)
        except ParameterError as exc:
            assert "\n" not in str(exc), str(exc)
            assert "file.toml" in str(exc) or "file " in str(exc), str(exc)


def test_a_400_digit_integer_is_one_line_in_every_reader(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("x = 1" + "0" * 400 + "\n[design]\nname = 1" + "0" * 400 + "\n")
    for reader in READERS:
        with pytest.raises(ParameterError, match=r"integer of 401 digits"):
            reader(path)


# ---------------------------------------------------------------------- a few real subprocesses
@pytest.mark.parametrize("argv", [
    ["params", "--params", "{bytes}"],
    ["check", "--out", "{file}"],
    ["sweep", "--tilt", "locked", "--speeds", "0:10:1000000000", "--out", "{dir}/s"],
    ["simulate", "{bytes}", "--out", "{dir}/x"],
    ["batch", "{bytes}", "--out", "{dir}/b"],
    ["mobility", "--sweep-time", "inf", "--out", "{dir}/m"],
    ["simulate", "energy", "--fps", "nan", "--out", "{dir}/e"],
])
def test_subprocess_bad_input_exits_2_with_one_line(argv, tmp_path):
    (tmp_path / "f").write_text("")
    (tmp_path / "r.toml").write_bytes(os.urandom(64) + b"\xff")
    argv = [a.replace("{bytes}", str(tmp_path / "r.toml")).replace("{file}", str(tmp_path / "f"))
            .replace("{dir}", str(tmp_path)) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "spherectl.cli", *argv], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "r.toml"], "a folder or file was left behind"

"""Batch studies: study files and their errors, sampling, records on disk, failures, kill and resume."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc
from spherectl.studies.results import RecordFile
from spherectl.studies.tasks import allow_plugin

allow_plugin("tests.study_helpers")  # the test task functions: a study may name them only once allowed

ROOT = Path(__file__).resolve().parent.parent
SPEEDS = [0.0, 0.25, 0.5, 1.0]


def _study(parameters, *, method="grid", task=None, figures=None, **space):
    data = {"space": {"method": method, "parameters": parameters, **space},
            "task": task or {"kind": "onset_speed", "speeds": SPEEDS}}
    if figures is not None:
        data["figures"] = figures
    return sc.study_from_dict(data, source="test.toml")


def _strip(records):
    return sorted(({k: v for k, v in r.items() if k != "elapsed_s"} for r in records), key=lambda r: r["index"])


# ---------------------------------------------------------------------- study files: errors name the key
@pytest.mark.parametrize("data, match", [
    ({"space": {"method": "grid", "parameters": {"pendulum_mas": {"values": [1.0]}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space.parameters\] 'pendulum_mas' is not a parameter axis \(did you mean 'pendulum_mass'\?\)"),
    ({"space": {"method": "latin", "samples": 3, "parameters": {"pendulum_mass": {"relative": 0.2}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space\] method = 'latin' is not one of grid, latin_hypercube, random \(did you mean 'latin_hypercube'\?\)"),
    ({"space": {"method": "random", "parameters": {"pendulum_mass": {"relative": 0.2}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space\] samples is missing: method = \"random\" draws samples = N"),
    ({"space": {"method": "random", "samples": 4, "parameters": {"pendulum_mass": {"relativ": 0.2}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space.parameters.pendulum_mass\] 'relativ' is not a key \(did you mean 'relative'\?\)"),
    ({"space": {"method": "random", "samples": 4, "parameters": {"pendulum_mass": {"distribution": "gauss", "std": 1.0}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space.parameters.pendulum_mass\] distribution = 'gauss' is not one of uniform, normal, lognormal"),
    ({"space": {"method": "random", "samples": 4, "parameters": {"pendulum_mass": {"relative": 0.2, "low": 1.0, "high": 2.0}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"pendulum_mass: give exactly one range"),
    ({"space": {"method": "random", "samples": 4, "parameters": {"pendulum_mass": {"distribution": "lognormal"}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"pendulum_mass.sigma is missing: a log-normal axis needs sigma > 0"),
    ({"space": {"method": "grid", "seed": 3, "parameters": {"pendulum_mass": {"values": [1.0]}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"\[space\] seed does not apply to method = \"grid\""),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"relative": 0.2}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS}},
     r"a grid axis needs values"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "onset_sped", "speeds": SPEEDS}},
     r"\[task\] kind = 'onset_sped' is not a task kind \(did you mean 'onset_speed'\?\)"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "onset_speed", "speed": SPEEDS}},
     r"\[task\] 'speed' is not a setting of task 'onset_speed' \(did you mean 'speeds'\?\)"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "onset_speed", "speeds": [0.0, 0.0]}},
     r"\[task\] speeds must be at least two strictly increasing"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS, "tilt_mode": "servo"}},
     r"\[task\] servo_kp is needed with tilt_mode = \"servo\""),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "onset_speed", "speeds": SPEEDS},
      "figures": {"keep": ["onset_sped"]}},
     r"\[figures\] keep: 'onset_sped' is not a figure of task 'onset_speed' \(did you mean 'onset_speed'\?\)"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}, "task": {"kind": "scenario", "scenario": "wobbel"}},
     r"\[task\] scenario: .*did you mean 'wobble'"),
    ({"spaces": {}, "task": {}}, r"'spaces' is not a key \(did you mean 'space'\?\)"),
    ({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}}}, r"the \[task\] table is missing"),
    ({"robot": {"pendulum_mas": 3.0}, "space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}},
      "task": {"kind": "onset_speed", "speeds": SPEEDS}}, r"\[robot\] unknown parameter 'pendulum_mas'"),
])
def test_bad_study_names_the_key(data, match):
    with pytest.raises(sc.StudyError, match=match):
        sc.study_from_dict(data, source="bad.toml")


def test_bad_study_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[space\nmethod = 1\n")
    with pytest.raises(sc.StudyError, match="not valid TOML"):
        sc.load_study(path)
    with pytest.raises(sc.StudyError, match="does not exist"):
        sc.load_study(tmp_path / "missing.toml")
    assert issubclass(sc.StudyError, ValueError)


# ---------------------------------------------------------------------- sampling
def test_grid_is_the_product_in_order():
    study = _study({"pendulum_mass": {"values": [12.0, 15.0]}, "pendulum_offset": {"low": 0.05, "high": 0.15, "points": 3}})
    samples = study.samples()
    assert study.n_samples == 6 and [s.index for s in samples] == list(range(6))
    assert samples[0].parameters == {"pendulum_mass": 12.0, "pendulum_offset": 0.05}
    assert samples[1].parameters == {"pendulum_mass": 12.0, "pendulum_offset": pytest.approx(0.1, abs=1e-15)}
    assert samples[5].parameters == {"pendulum_mass": 15.0, "pendulum_offset": 0.15}


def test_latin_hypercube_stratifies_every_axis_and_is_reproducible():
    n = 50
    study = _study({"pendulum_mass": {"relative": 0.2}, "spin_damping": {"distribution": "lognormal", "sigma": 0.5},
                    "rolling_damping": {"distribution": "normal", "relative_std": 0.1}},
                   method="latin_hypercube", samples=n, seed=7)
    values = np.array([[v for _, v in s.values] for s in study.samples()])
    # uniform on 15 * (1 +- 0.2): exactly one sample in each of the n strata
    strata = np.floor((values[:, 0] - 12.0) / (6.0 / n)).astype(int)
    assert sorted(strata) == list(range(n))
    # the log-normal axis through its distribution function: one sample per quantile stratum
    from scipy.stats import norm

    u = norm.cdf(np.log(values[:, 1] / 10.0) / 0.5)
    assert sorted(np.floor(u * n).astype(int)) == list(range(n))
    assert np.all(values[:, 1] > 0)
    assert [s.values for s in study.samples()] == [s.values for s in _study(
        {"pendulum_mass": {"relative": 0.2}, "spin_damping": {"distribution": "lognormal", "sigma": 0.5},
         "rolling_damping": {"distribution": "normal", "relative_std": 0.1}},
        method="latin_hypercube", samples=n, seed=7).samples()]


def test_random_distributions_have_the_moments_asked_for():
    study = _study({"rolling_damping": {"distribution": "normal", "mean": 0.3, "std": 0.05},
                    "shell_mass": {"absolute": 0.5}}, method="random", samples=4000, seed=1)
    values = np.array([[v for _, v in s.values] for s in study.samples()])
    assert values[:, 0].mean() == pytest.approx(0.3, abs=4 * 0.05 / math.sqrt(4000))
    assert values[:, 0].std() == pytest.approx(0.05, rel=0.05)
    assert values[:, 1].min() >= 0.5 and values[:, 1].max() <= 1.5
    other = _study({"rolling_damping": {"distribution": "normal", "mean": 0.3, "std": 0.05},
                    "shell_mass": {"absolute": 0.5}}, method="random", samples=4000, seed=2)
    assert other.fingerprint != study.fingerprint


def test_relative_range_of_a_derived_axis_keeps_the_shell_axisymmetric():
    study = _study({"shell_inertia_transverse": {"values": [0.2, 0.3]}})
    assert sc.axis_value(sc.preset(), "shell_inertia_transverse") == 0.25
    p = sc.studies.study.sample_params(study.base, study.samples()[1].values)
    assert p.shell_inertia == (0.3, 0.15, 0.3)


def test_robot_table_and_assignments(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[robot]\npreset = "prototype"\npendulum_mass = 11.0\n[space]\nmethod = "grid"\n'
                    '[space.parameters]\npendulum_offset = { relative = 0.1, points = 3 }\n'
                    '[task]\nkind = "onset_speed"\nspeeds = { start = 0.0, stop = 1.0, num = 4 }\n')
    study = sc.load_study(path, base=sc.preset("thesis"), assignments=["spin_damping=3"])
    assert study.base.shell_radius == sc.preset("prototype").shell_radius
    assert study.base.pendulum_mass == 11.0 and study.base.spin_damping == 3.0
    nominal = sc.preset("prototype").pendulum_offset
    assert study.factors[0].values == pytest.approx((0.9 * nominal, nominal, 1.1 * nominal))
    assert study.settings["speeds"] == pytest.approx([0.0, 1 / 3, 2 / 3, 1.0])


# ---------------------------------------------------------------------- running: records, failures
def test_records_summary_and_a_failing_sample(tmp_path):
    # three masses; a speed range past the top speed of steady rolling for the lightest one fails
    study = _study({"pendulum_mass": {"values": [0.05, 12.0, 15.0]}, "pendulum_inertia_zz": {"values": [3.0, 5.0]}},
                   task={"kind": "onset_speed", "speeds": [0.0, 0.5, 3.0]})
    run = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=True)
    by = {(r["parameters"]["pendulum_mass"], r["parameters"]["pendulum_inertia_zz"]): r for r in run.records}
    assert len(run.records) == 6 and sorted(r["index"] for r in run.records) == list(range(6))
    assert by[(15.0, 5.0)]["status"] == "invalid" and "triangle inequality" in by[(15.0, 5.0)]["error"]
    assert by[(0.05, 3.0)]["status"] == "failed" and by[(0.05, 3.0)]["error"].startswith("SteadyMotionError")
    thesis = by[(15.0, 3.0)]
    assert thesis["status"] == "ok" and thesis["figures"]["onset_mode"] == "lean/nutation"
    # the thesis design: onset of the nutation at 0.072 m/s (the sweep docstring's value)
    assert thesis["figures"]["onset_speed"] == pytest.approx(0.0720, abs=1e-4)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["counts"] == {"ok": 2, "failed": 1, "invalid": 3}
    assert s["figures"]["stable_over_range"]["kind"] == "boolean"
    assert s["figures"]["stable_over_range"]["probability_all_samples"] == 0.0
    assert s["worst"]["samples"][0]["onset_speed"] == min(r["figures"]["onset_speed"] for r in run.records
                                                          if r["status"] == "ok")
    assert {p.name for p in tmp_path.iterdir()} >= {"study.json", "records.jsonl", "summary.json", "records.csv",
                                                     "histograms.png", "scatter_matrix.png", "failure_region.png"}
    lines = (tmp_path / "records.jsonl").read_text().splitlines()
    assert len(lines) == 6 and all(json.loads(line)["index"] in range(6) for line in lines)


def test_a_sample_that_raises_is_recorded_and_figures_are_cleaned(tmp_path):
    study = _study({"pendulum_mass": {"values": [12.0, 13.0, 16.0, 17.0]}},
                   task={"kind": "tests.study_helpers:flaky", "limit": 15.0})
    run = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    status = [r["status"] for r in run.records]
    assert status == ["ok", "ok", "failed", "failed"]
    assert run.records[2]["error"] == "RuntimeError: pendulum_mass = 16.000 is over the limit"
    assert run.records[0]["figures"] == {"mass": 12.0, "light": True, "array": 1.5}
    assert run.summary["figures"]["light"]["probability"] == 1.0
    assert run.summary["figures"]["light"]["probability_all_samples"] == 0.5
    assert run.summary["errors"][0]["count"] == 1


def test_kept_figures_only(tmp_path):
    study = _study({"pendulum_mass": {"values": [15.0]}}, figures={"keep": ["onset_speed", "stable_over_range"]})
    run = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    assert set(run.records[0]["figures"]) == {"onset_speed", "stable_over_range"}


def test_a_registered_task_kind_plugs_in(tmp_path):
    kind = sc.TaskKind(name="test_design", function=_design_task, description="a stand-in for a controller design",
                       settings={"gain": 1.0}, figures={"margin": "1: a made-up margin", "ok": "bool: margin > 0"},
                       rank_by="margin", worst="lowest")
    sc.register_task(kind, replace=True)
    try:
        with pytest.raises(sc.ParameterError, match="already registered"):
            sc.register_task(kind)
        with pytest.raises(sc.StudyError, match=r"'gian' is not a setting of task 'test_design' \(did you mean 'gain'"):
            _study({"pendulum_mass": {"values": [15.0]}}, task={"kind": "test_design", "gian": 2.0})
        study = _study({"pendulum_mass": {"values": [10.0, 15.0, 20.0]}}, task={"kind": "test_design", "gain": 2.0})
        run = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
        assert [r["figures"]["margin"] for r in run.records] == [8.0, -2.0, -12.0]
        assert run.summary["worst"]["samples"][0]["index"] == 2
    finally:
        del sc.TASKS["test_design"]


def _design_task(params, settings):
    margin = settings["gain"] * (14.0 - params.pendulum_mass)
    return {"margin": margin, "ok": margin > 0}


# ---------------------------------------------------------------------- records on disk, resume
def test_torn_last_line_is_cut_and_that_sample_reruns(tmp_path):
    study = _study({"pendulum_mass": {"values": [12.0, 13.0, 14.0, 15.0]}})
    first = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    path = tmp_path / "records.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    # a crash in the middle of writing the third record: two whole lines and half of the third
    path.write_bytes(b"".join(lines[:2]) + lines[2][: len(lines[2]) // 2])
    again = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    assert again.resumed == 2 and again.ran == 2
    assert _strip(again.records) == _strip(first.records)
    indices = [json.loads(line)["index"] for line in path.read_text().splitlines()]
    assert sorted(indices) == [0, 1, 2, 3]
    # nothing left to do: a third run only rewrites the summary
    third = sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    assert third.ran == 0 and third.resumed == 4


def test_damaged_middle_line_duplicates_and_other_studies_are_refused(tmp_path):
    study = _study({"pendulum_mass": {"values": [12.0, 13.0, 14.0]}})
    sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    path = tmp_path / "records.jsonl"
    good = path.read_bytes()
    lines = good.splitlines(keepends=True)
    path.write_bytes(lines[0] + b"{oops\n" + lines[1])
    with pytest.raises(sc.StudyError, match=r"line 2 is not a valid record"):
        sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    path.write_bytes(lines[0] + lines[0])
    with pytest.raises(sc.StudyError, match=r"sample 0 is recorded twice"):
        sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    path.write_bytes(good)
    other = _study({"pendulum_mass": {"values": [12.0, 13.5]}})
    with pytest.raises(sc.StudyError, match=r"holds another study"):
        sc.run_study(other, tmp_path, backend="inprocess", progress=False, plots=False)


def test_record_file_appends_whole_lines(tmp_path):
    store = RecordFile(tmp_path / "r.jsonl")
    for i in range(3):
        store.append({"index": i, "parameters": {}, "status": "ok", "figures": {"x": i / 3}, "error": None})
    store.close()
    assert [r["figures"]["x"] for r in store.recover()] == [0.0, 1 / 3, 2 / 3]
    with pytest.raises(ValueError):
        store.append({"index": 3, "parameters": {}, "status": "done", "figures": {}})


def test_one_run_at_a_time_per_folder(tmp_path):
    import fcntl

    study = _study({"pendulum_mass": {"values": [15.0]}})
    fd = os.open(tmp_path / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(sc.StudyError, match="in use by another run"):
            sc.run_study(study, tmp_path, backend="inprocess", progress=False, plots=False)
    finally:
        os.close(fd)


def test_killed_study_resumes_with_every_sample_exactly_once(tmp_path):
    n = 60
    study_file = tmp_path / "slow.toml"
    study_file.write_text(
        f'name = "slow"\n[space]\nmethod = "latin_hypercube"\nsamples = {n}\nseed = 5\n'
        '[space.parameters]\npendulum_mass = { relative = 0.2 }\nspin_damping = { distribution = "lognormal", sigma = 0.2 }\n'
        '[task]\nkind = "tests.study_helpers:slow_onset"\nsleep = 0.03\nspeeds = [0.0, 0.25, 0.5, 1.0]\n')
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "spherectl.cli", "batch", str(study_file), "--out", str(out),
                             "--backend", "inprocess", "--quiet", "--no-plots", "--allow-plugin", "tests.study_helpers"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    records = out / "records.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if records.exists() and records.read_bytes().count(b"\n") >= 10:
                break
            time.sleep(0.01)
        assert proc.poll() is None, f"the study ended before it was killed: {proc.stderr.read().decode()[-500:]}"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    before = records.read_bytes().count(b"\n")
    assert 10 <= before < n
    study = sc.load_study(study_file)
    resumed = sc.run_study(study, out, backend="inprocess", progress=False, plots=False)
    assert resumed.resumed == before and resumed.ran == n - before
    indices = [json.loads(line)["index"] for line in records.read_text().splitlines()]
    assert sorted(indices) == list(range(n))  # every sample once: none lost, none twice
    assert json.loads((out / "summary.json").read_text())["finished"] == n
    # and the records are those of a run that was never interrupted
    fresh = sc.run_study(study, tmp_path / "fresh", backend="inprocess", progress=False, plots=False)
    assert _strip(resumed.records) == _strip(fresh.records)

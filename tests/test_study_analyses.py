"""The batch-study analyses (robustness, design space) run in quick mode into a temporary folder."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

import spherectl as sc

ANALYSES = Path(__file__).resolve().parent.parent / "analyses"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ANALYSES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_design_space(tmp_path):
    summary = _load("design_space").main(["--out", str(tmp_path), "--quick"])
    assert summary["samples"] == 12 and sum(summary["counts"].values()) == 12
    assert set(summary["spearman_onset_vs_parameter"]) == {"pendulum_offset", "mass_ratio", "shell_inertia_ratio",
                                                           "spin_damping"}
    best = summary["highest_onset_designs"]
    assert best == sorted(best, key=lambda d: -d["onset_speed"])
    records = (tmp_path / "records.jsonl").read_text().splitlines()
    assert len(records) == 12
    for name in ("summary.json", "design_space.json", "histograms.png", "scatter_matrix.png", "failure_region.png"):
        assert (tmp_path / name).exists()


def test_robustness(tmp_path, capsys):
    report = _load("robustness").main(["--out", str(tmp_path), "--quick"])
    assert set(report["controllers"]) >= {"lqr", "speed_hold_pd"}
    lqr = report["controllers"]["lqr"]
    assert sum(lqr["counts"].values()) == 4
    assert set(lqr["criteria"]) == {"cruise_lean_passed", "all_passed"}
    for c in lqr["criteria"].values():
        assert 0.0 <= c["ci95"][0] <= c["probability"] <= c["ci95"][1] <= 1.0
    assert "all_criteria" in report["controllers"]["speed_hold_pd"]["criteria"]
    assert "mpc_verification" in sc.TASKS
    mpc = report["controllers"]["mpc"]
    assert sum(mpc["counts"].values()) == 4 and "cruise_lean_passed" in mpc["criteria"]
    saved = json.loads((tmp_path / "robustness.json").read_text())
    assert saved["uncertain_parameters"] == report["uncertain_parameters"]
    assert (tmp_path / "robustness.md").read_text().startswith("# Robustness")
    assert (tmp_path / "lqr" / "failure_region.png").exists()


def test_lqr_task_settings_errors_name_the_key():
    design = Path(__file__).resolve().parent.parent / "controllers" / "lqr_cruise.toml"
    with pytest.raises(sc.StudyError, match=r"\[task\] scenarios: 'cruise' is not a verification scenario \(did you "
                                            r"mean 'cruise_lean'\?\)"):
        sc.study_from_dict({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}},
                            "task": {"kind": "lqr_verification", "design": str(design), "scenarios": ["cruise"]}})
    with pytest.raises(sc.StudyError, match=r"\[task\] design: design file '.*nowhere.toml' does not exist"):
        sc.study_from_dict({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}},
                            "task": {"kind": "lqr_design", "design": "nowhere.toml"}})


def test_mpc_task_runs_and_names_bad_keys(tmp_path):
    design = Path(__file__).resolve().parent.parent / "controllers" / "mpc_cruise.toml"
    with pytest.raises(sc.StudyError, match=r"\[task\] design: design file '.*nowhere.toml' does not exist"):
        sc.study_from_dict({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [15.0]}}},
                            "task": {"kind": "mpc_verification", "design": "nowhere.toml"}})
    from spherectl.studies.controller_tasks import mpc_verification_task

    settings = {"design": str(design), "scenarios": ["cruise_lean"], "options": {"cruise_lean": {"duration": 3.0}},
                "design_for": "nominal"}
    out = mpc_verification_task(sc.preset().replace(pendulum_mass=13.0), settings, nominal=sc.preset())
    # a 13 kg pendulum against the nominal 15 kg design: the MPC settles the 5 deg lean (measured
    # 2.2 s) and never falls back to the LQR (the README's 1000-sample study: no fallbacks)
    assert out["cruise_lean_passed"] is True and out["all_passed"] is True
    assert out["cruise_lean.fallbacks"] == 0
    assert 1.0 < out["cruise_lean.lean_settling_time_s"] < 3.0
    assert out["cruise_lean.peak_lean_deg"] == pytest.approx(5.0, rel=1e-9)
    assert abs(out["cruise_lean.final_speed_error_m_s"]) < 0.01

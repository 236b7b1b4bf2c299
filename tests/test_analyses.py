"""Every script in analyses/ runs (quick mode) into a temporary folder and writes its results."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ANALYSES = Path(__file__).resolve().parent.parent / "analyses"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ANALYSES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_nutation_sweep(tmp_path):
    report = _load("nutation_sweep").main(["--out", str(tmp_path), "--quick"])
    assert set(report["tilt_modes"]) == {"locked", "passive", "servo"}
    saved = json.loads((tmp_path / "nutation.json").read_text())
    assert saved["tilt_modes"]["locked"]["onsets"][0]["label"] == "lean/nutation"
    assert set(saved["tilt_modes"]["locked"]["without"]) == {"drive_damping", "tilt_damping", "rolling_damping",
                                                             "spin_damping"}
    for tilt in ("locked", "passive", "servo"):
        assert (tmp_path / tilt / "sweep.json").exists() and (tmp_path / tilt / "eigenvalues_vs_speed.png").exists()
    assert (tmp_path / "nutation.md").read_text().startswith("# Stability")


def test_design_map(tmp_path):
    summary = _load("design_map").main(["--out", str(tmp_path), "--quick"])
    assert set(summary) == {"offset_vs_mass_ratio", "spin_damping_vs_inertia_ratio"}
    for name in summary:
        data = json.loads((tmp_path / f"{name}.json").read_text())
        assert data["kind"] == "parameter_map" and len(data["onset_speed"]) == 6
        assert (tmp_path / f"{name}.png").exists()

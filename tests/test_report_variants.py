"""Honest variants of the report (issue 18): thesis-quoted checks only on the thesis robot, the cache
key per input (one controller weight -> only the controller stage recomputes), a folder holding
another robot's report is not overwritten without --force, and two reports side by side."""

from __future__ import annotations

import dataclasses
import json

import pytest

import spherectl as sc
from spherectl.cli import main
from spherectl.exceptions import ParameterError
from spherectl.report import STAGES, ReportSettings, run_report
from spherectl.report import stages as st
from spherectl.report.compare import compare_reports
from spherectl.simulation.scenarios import run_scenario

_BY_NAME = {s.name: s for s in STAGES}
QUICK = ReportSettings.quick()
VARIANT = sc.preset("thesis").replace(pendulum_mass=12.0)


class _Quiet:
    def total(self, n):
        pass

    def step(self, text=""):
        pass


def test_thesis_robot_is_recognised_by_its_parameters():
    assert st.is_thesis_robot(sc.preset("thesis"))
    assert not st.is_thesis_robot(VARIANT)
    assert not st.is_thesis_robot(sc.preset("thesis").replace(spin_damping=10.5))
    assert not st.is_thesis_robot(sc.preset("prototype"))


@pytest.mark.parametrize("params, thesis", [(sc.preset("thesis"), True), (VARIANT, False)])
def test_pendulum_period_quoted_2_40_s_applies_to_the_thesis_robot_only(params, thesis):
    out = st.checks_stage(params, QUICK, _Quiet())
    by = {c["name"]: c for c in out.criteria}
    closed = by["check pendulum_period (closed form)"]
    quoted = by["check pendulum_period (thesis 2.40 s)"]
    assert closed["passed"] is True  # the closed form holds for every robot
    if thesis:
        assert quoted["passed"] is True and "not_applicable" not in quoted
    else:
        # Mp = 12 kg: T = 2 pi sqrt((2 + 12 * 0.01) / (12 * 9.81 * 0.1)) = 2.671 s, not the thesis's 2.40 s
        figures = next(c for c in out.data["checks"] if c["name"] == "pendulum_period")["figures"]
        assert figures["measured_period_s"] == pytest.approx(2.671, abs=2e-3)
        assert quoted["passed"] is None and quoted["not_applicable"] == "thesis values"
        assert "not applicable" in quoted["criterion"]
    assert all(c["passed"] is not False for c in out.criteria)
    assert out.data["thesis_robot"] is thesis


def test_thesis_quoted_scenario_figures_exist_and_are_not_applicable_on_a_variant(monkeypatch):
    for name, figures in st.THESIS_QUOTED.items():  # a renamed figure would silently escape the rule
        assert name in sc.simulation.BUILTIN
    assert {f.name for f in run_scenario("pendulum-period", VARIANT).figures} >= set(st.THESIS_QUOTED["pendulum-period"])
    monkeypatch.setattr(st, "BUILTIN", ("pendulum-period",))
    variant = st.scenarios_stage(VARIANT, ReportSettings.quick(thesis_scenarios=True), _Quiet())
    by = {c["name"]: c for c in variant.criteria}
    assert by["pendulum-period: period"]["passed"] is None
    assert by["pendulum-period: period"]["not_applicable"] == "thesis values"
    assert by["pendulum-period: period_vs_amplitude_corrected"]["passed"] is True  # closed form: still checked
    assert variant.data["scenarios"][0]["passed"] is True
    thesis = st.scenarios_stage(sc.preset("thesis"), ReportSettings.quick(thesis_scenarios=True), _Quiet())
    assert {c["name"]: c["passed"] for c in thesis.criteria}["pendulum-period: period"] is True


def test_one_controller_weight_recomputes_only_the_controller_stage(tmp_path):
    stages = [_BY_NAME[n] for n in ("model", "mobility", "sweep", "lqr")]
    settings = ReportSettings.quick(scenarios=("cruise_lean",), stability_speeds=(0.0, 6.0, 4), animation_seconds=0.0,
                                    replays=False, sweep_speeds=(0.0, 6.0, 13))
    first = run_report(sc.preset("thesis"), tmp_path, settings, progress=False, stages=stages)
    assert first.ran == ["model", "mobility", "sweep", "lqr"]
    design = settings.lqr_design
    weights = json.loads(json.dumps(design.weights))
    weights["allowed_deviation"]["lean_deg"] = 2 * weights["allowed_deviation"]["lean_deg"]
    heavier = dataclasses.replace(settings, lqr_design=dataclasses.replace(design, weights=weights))
    second = run_report(sc.preset("thesis"), tmp_path, heavier, progress=False, stages=stages)
    assert second.ran == ["lqr"] and second.reused == ["model", "mobility", "sweep"]
    assert second.record("lqr").key != first.record("lqr").key
    assert second.record("lqr").output.data["frozen_stability"] != first.record("lqr").output.data["frozen_stability"]


def test_a_variant_does_not_overwrite_another_robots_report(tmp_path, capsys):
    stages = [_BY_NAME["model"]]
    run_report(sc.preset("thesis"), tmp_path, QUICK, progress=False, stages=stages)
    before = (tmp_path / "report.json").read_text()
    with pytest.raises(ParameterError, match=r"another robot \(pendulum_mass 15.0 there, 12.0 here\).*--force"):
        run_report(VARIANT, tmp_path, QUICK, progress=False, stages=stages)
    assert (tmp_path / "report.json").read_text() == before
    run_report(sc.preset("thesis"), tmp_path, QUICK, progress=False, stages=stages)  # the same robot: fine
    forced = run_report(VARIANT, tmp_path, QUICK, progress=False, stages=stages, force=True)
    assert forced.ran == ["model"]
    assert json.loads((tmp_path / "report.json").read_text())["parameters"]["pendulum_mass"] == 12.0
    # the command line: exit status 2 with the one-line error
    assert main(["report", "--out", str(tmp_path), "--quick", "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err


def test_compare_puts_two_robots_side_by_side(tmp_path, capsys):
    stages = [_BY_NAME[n] for n in ("model", "mobility", "sweep")]
    settings = ReportSettings.quick(sweep_speeds=(0.0, 10.0, 41))
    run_report(sc.preset("thesis"), tmp_path / "a", settings, progress=False, stages=stages)
    run_report(VARIANT, tmp_path / "b", settings, progress=False, stages=stages)
    cmp = compare_reports(tmp_path / "a", tmp_path / "b")
    rows = {r["name"]: r for s in cmp["sections"] for r in s["rows"]}
    assert rows["pendulum_mass"]["differs"] and (rows["pendulum_mass"]["a"], rows["pendulum_mass"]["b"]) == (15.0, 12.0)
    assert not rows["shell_mass"]["differs"] and not rows["shell_radius"]["differs"]
    # a lighter pendulum lowers the centre-of-mass displacement: the incline limit differs
    assert rows["max_incline_deg"]["differs"] and rows["max_incline_deg"]["b"] < rows["max_incline_deg"]["a"]
    assert cmp["differences"] == sum(r["differs"] for r in rows.values())
    assert main(["report", "--compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c")]) == 0
    page = (tmp_path / "c" / "compare.html").read_text()
    assert page.count('class="diff"') == cmp["differences"]
    assert main(["report", "--compare", str(tmp_path / "a"), str(tmp_path / "nowhere"), "--out", str(tmp_path / "c")]) == 2
    assert "nowhere" in capsys.readouterr().err

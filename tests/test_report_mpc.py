"""The report's MPC section shows why the MPC exists: in the limit scenarios the saturated LQR breaks
the tilt and pendulum-pitch limits and the MPC keeps them (README results table), on the page as a
grid and dotted-limit figures."""

from __future__ import annotations

import base64
import gzip
import json
import re

import pytest

import spherectl as sc
from spherectl.report import ReportSettings
from spherectl.report import stages as st
from spherectl.report.html import _answers, _controller, _controllers_overlaid
from spherectl.report.plots import mpc_solve_time_spec
from spherectl.report.records import StageRecord


def _plotly_figures(fragment: str) -> dict:
    """The plotly figures of a page fragment (each packed as gzip + base64 by ``replay_html``) by div id."""
    found = re.findall(r'<script type="application/octet-stream" id="([^"]+)_data">([^<]+)</script>', fragment)
    return {div: json.loads(gzip.decompress(base64.b64decode(packed))) for div, packed in found}


class _Quiet:
    def total(self, n):
        pass

    def step(self, text=""):
        pass


@pytest.fixture(scope="module")
def mpc_output():
    settings = ReportSettings.quick(scenarios=("cruise_lean",), limit_scenarios=True, stability_speeds=(0.0, 6.0, 4),
                                    nmpc_scenarios=("cruise_lean",))
    return st.mpc_stage(sc.preset("thesis"), settings, _Quiet())


def test_mpc_keeps_the_limits_the_lqr_breaks(mpc_output):
    runs = mpc_output.data["limit_scenarios"]
    assert set(runs) == {"tilt_limit_turn", "torque_limit_acceleration", "pendulum_swing"}
    limits = mpc_output.data["design"]["limits"]
    for name, pair in runs.items():
        assert pair["mpc"]["hard_limits_honoured"], (name, pair["mpc"]["violations"])
        assert pair["mpc"]["peak_tilt_deg"] <= limits["tilt_deg"] + 1e-9
        assert pair["mpc"]["peak_pendulum_pitch_deg"] <= limits["pendulum_pitch_deg"] + 1e-9
    # the saturated LQR goes past the pendulum-pitch limit in the pendulum swing (README: 58 and 76 deg)
    assert runs["pendulum_swing"]["lqr"]["peak_pendulum_pitch_deg"] > limits["pendulum_pitch_deg"] + 5
    assert not runs["pendulum_swing"]["lqr"]["hard_limits_honoured"]
    by = {c["name"]: c for c in mpc_output.criteria}
    assert all(by[f"MPC limits {n}"]["passed"] for n in runs)
    names = [i.name for i in mpc_output.images]
    assert {f"limits_{n}" for n in runs} <= set(names)


def test_limit_grid_on_the_page(mpc_output):
    page = _controller(mpc_output.data)
    assert "Limit scenarios" in page
    assert page.count("<td>LQR</td>") == 3 and page.count("<td>MPC</td>") == 3
    assert "peak pendulum pitch [deg]" in page


def test_nonlinear_mpc_and_solve_times_in_the_mpc_section(mpc_output):
    nl = mpc_output.data["nonlinear"]
    assert nl["design"]["design_file"] == "nmpc_track.toml" and nl["design"]["horizon"] == 20
    stats = nl["solver"]["cruise_lean"]
    assert stats["steps"] == 500  # 10 s at 50 Hz: the log of this run, not of an earlier one
    assert sum(nl["solve_time_histograms"]["cruise_lean"]["counts"]) == stats["steps"]
    assert [s["name"] for s in nl["verification"]["scenarios"]] == ["cruise_lean"]
    by = {c["name"]: c for c in mpc_output.criteria}
    assert by["NMPC cruise_lean"]["passed"] and by["NMPC solver"]["passed"]
    # one solve-time figure for both MPCs: each scenario's histogram holds all its steps
    spec = mpc_solve_time_spec(mpc_output.data)
    counts = {s.label: sum(s.y) for s in spec.series if not s.label.startswith("sample period")}
    assert counts == {"linear MPC, cruise_lean": mpc_output.data["solver"]["cruise_lean"]["steps"],
                      "nonlinear MPC, cruise_lean": 500}
    names = [i.name for i in mpc_output.images]
    assert "solve_times" in names and "nmpc_verification_cruise_lean" in names
    page = _controller(mpc_output.data)
    assert "Nonlinear MPC (nmpc_track.toml)" in page and page.count("Solver statistics per scenario") == 2


def test_nonlinear_mpc_overlaid_and_answered_on_the_page(mpc_output):
    record = StageRecord("mpc", "MPC", "completed", "", "key", 1.0, False, mpc_output)
    figures = _plotly_figures(_controllers_overlaid([record]))
    lean = {t["name"] for t in figures["overlay_cruise_lean"]["data"]}
    assert {"MPC lean", "NMPC lean"} <= lean
    assert {"linear MPC, cruise_lean", "nonlinear MPC, cruise_lean"} <= {t["name"] for t in figures["solve_times"]["data"]}
    answers = _answers([record])
    assert "not computed by the report: <code>spherectl design mpc controllers/nmpc_track.toml" not in answers
    assert "1 of 1 verification scenarios pass (cruise_lean)" in answers
